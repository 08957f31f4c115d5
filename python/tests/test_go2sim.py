"""The Go2 simulator stand-in's own checks (it runs without the locoref extension): the CRC
equals the reference note's two worked values, the C struct images have SDK2's sizes, the
remote bytes follow SDK2's layout, and a message survives its JSON form. Skipped without
the cyclonedds package (scripts/setup-dds.sh installs 0.10.2), unless LOCOREF_REQUIRE_DDS=1."""

import importlib.util
import os
import pathlib
import struct

import pytest

if os.environ.get("LOCOREF_REQUIRE_DDS") == "1":
    import cyclonedds  # noqa: F401  (CI: fail, do not skip, without it)
else:
    pytest.importorskip("cyclonedds")
pytest.importorskip("mujoco")

_PATH = pathlib.Path(__file__).resolve().parents[1] / "locoref" / "go2sim.py"
_spec = importlib.util.spec_from_file_location("go2sim", _PATH)
go2sim = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(go2sim)


def test_the_crc_equals_the_worked_values():
    c = go2sim.empty_lowcmd()
    assert go2sim.lowcmd_crc(c) == 0x4B5A4880
    c.head = [0xFE, 0xEF]
    c.level_flag = 0xFF
    for m in c.motor_cmd:
        m.mode, m.q, m.dq = 1, go2sim.POS_STOP_F, go2sim.VEL_STOP_F
    assert go2sim.lowcmd_crc(c) == 0x06E577CD
    c.motor_cmd[5].kp = 1.0
    assert go2sim.lowcmd_crc(c) != 0x06E577CD


def test_c_images_and_cdr_sizes_are_sdk2s():
    assert go2sim.LOWCMD_C.size == 812 and go2sim.LOWSTATE_C.size == 1180
    assert len(go2sim.empty_lowcmd().serialize()) == 4 + 808


def test_remote_bytes_follow_the_sdk2_layout():
    b = go2sim.remote_bytes(1 << go2sim.BUTTONS["a"], {"ly": 0.4, "lx": -0.5})
    assert struct.unpack_from("<H", b, 2)[0] == 0x0100
    assert struct.unpack_from("<f", b, 20)[0] == pytest.approx(0.4)
    assert struct.unpack_from("<f", b, 4)[0] == -0.5


def test_a_lowstate_survives_its_json_form():
    s = go2sim.empty_lowstate()
    s.tick = 77
    s.motor_state[3].q = 1.25
    s.crc = go2sim.lowstate_crc(s)
    back = go2sim.from_dict(go2sim.LowState_, go2sim.to_dict(s))
    assert back == s and go2sim.lowstate_crc(back) == s.crc
