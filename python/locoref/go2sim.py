"""A simulator stand-in for a Unitree Go2 on DDS, the way unitree_mujoco serves the SDK2
ecosystem: a MuJoCo world of the Go2 that publishes ``rt/lowstate`` (``LowState_``: IMU,
encoders, motor torques, foot contact sensors, tick, remote, CRC) at 500 Hz and applies each ``rt/lowcmd``
(``LowCmd_``) as the motors do, tau = tau_ff + kp (q* - q) + kd (dq* - dq), clamped to the
motors' range; a LowCmd with a wrong CRC is dropped, as the robot drops it. It can start
lying down, script the remote (button presses, sticks), push the body, and add latency,
jitter and drops to either direction.

Run it as ``python -m locoref.go2sim`` (installed package) or ``python
python/locoref/go2sim.py`` from a checkout (it needs only numpy, mujoco and cyclonedds
0.10.2, the robot's DDS version: scripts/setup-dds.sh). Domain 1 on ``lo`` by default, as
unitree_mujoco. See docs/go2.md.
"""


import argparse
import dataclasses
import json
import math
import os
import random
import signal
import struct
import sys
import time
import zlib
from typing import List, Optional, Tuple

import numpy as np

# --- the SDK2 types (unitree_go::msg::dds_), field order and types as SDK2 declares them ------

from cyclonedds.idl import IdlStruct
from cyclonedds.idl import annotations as annotate
from cyclonedds.idl import types as t

NUM_MOTORS = 20
POS_STOP_F = 2.146e9
VEL_STOP_F = 16000.0


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorCmd_(IdlStruct, typename="unitree_go.msg.dds_.MotorCmd_"):
    mode: t.uint8
    q: t.float32
    dq: t.float32
    tau: t.float32
    kp: t.float32
    kd: t.float32
    reserve: t.array[t.uint32, 3]


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class BmsCmd_(IdlStruct, typename="unitree_go.msg.dds_.BmsCmd_"):
    off: t.uint8
    reserve: t.array[t.uint8, 3]


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class LowCmd_(IdlStruct, typename="unitree_go.msg.dds_.LowCmd_"):
    head: t.array[t.uint8, 2]
    level_flag: t.uint8
    frame_reserve: t.uint8
    sn: t.array[t.uint32, 2]
    version: t.array[t.uint32, 2]
    bandwidth: t.uint16
    motor_cmd: t.array[MotorCmd_, 20]
    bms_cmd: BmsCmd_
    wireless_remote: t.array[t.uint8, 40]
    led: t.array[t.uint8, 12]
    fan: t.array[t.uint8, 2]
    gpio: t.uint8
    reserve: t.uint32
    crc: t.uint32


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class IMUState_(IdlStruct, typename="unitree_go.msg.dds_.IMUState_"):
    quaternion: t.array[t.float32, 4]
    gyroscope: t.array[t.float32, 3]
    accelerometer: t.array[t.float32, 3]
    rpy: t.array[t.float32, 3]
    temperature: t.uint8


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class MotorState_(IdlStruct, typename="unitree_go.msg.dds_.MotorState_"):
    mode: t.uint8
    q: t.float32
    dq: t.float32
    ddq: t.float32
    tau_est: t.float32
    q_raw: t.float32
    dq_raw: t.float32
    ddq_raw: t.float32
    temperature: t.uint8
    lost: t.uint32
    reserve: t.array[t.uint32, 2]


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class BmsState_(IdlStruct, typename="unitree_go.msg.dds_.BmsState_"):
    version_high: t.uint8
    version_low: t.uint8
    status: t.uint8
    soc: t.uint8
    current: t.int32
    cycle: t.uint16
    bq_ntc: t.array[t.uint8, 2]
    mcu_ntc: t.array[t.uint8, 2]
    cell_vol: t.array[t.uint16, 15]


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class LowState_(IdlStruct, typename="unitree_go.msg.dds_.LowState_"):
    head: t.array[t.uint8, 2]
    level_flag: t.uint8
    frame_reserve: t.uint8
    sn: t.array[t.uint32, 2]
    version: t.array[t.uint32, 2]
    bandwidth: t.uint16
    imu_state: IMUState_
    motor_state: t.array[MotorState_, 20]
    bms_state: BmsState_
    foot_force: t.array[t.int16, 4]
    foot_force_est: t.array[t.int16, 4]
    tick: t.uint32
    wireless_remote: t.array[t.uint8, 40]
    bit_flag: t.uint8
    adc_reel: t.float32
    temperature_ntc1: t.uint8
    temperature_ntc2: t.uint8
    power_v: t.float32
    power_a: t.float32
    fan_frequency: t.array[t.uint16, 4]
    reserve: t.uint32
    crc: t.uint32


# --- Unitree's RPC types (unitree_api::msg::dds_), for the motion switcher ---------------------


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestIdentity_(IdlStruct, typename="unitree_api.msg.dds_.RequestIdentity_"):
    id: t.int64
    api_id: t.int64


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestLease_(IdlStruct, typename="unitree_api.msg.dds_.RequestLease_"):
    id: t.int64


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestPolicy_(IdlStruct, typename="unitree_api.msg.dds_.RequestPolicy_"):
    priority: t.int32
    noreply: bool


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class RequestHeader_(IdlStruct, typename="unitree_api.msg.dds_.RequestHeader_"):
    identity: RequestIdentity_
    lease: RequestLease_
    policy: RequestPolicy_


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class Request_(IdlStruct, typename="unitree_api.msg.dds_.Request_"):
    header: RequestHeader_
    parameter: str
    binary: t.sequence[t.uint8]


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class ResponseStatus_(IdlStruct, typename="unitree_api.msg.dds_.ResponseStatus_"):
    code: t.int32


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class ResponseHeader_(IdlStruct, typename="unitree_api.msg.dds_.ResponseHeader_"):
    identity: RequestIdentity_
    status: ResponseStatus_


@dataclasses.dataclass
@annotate.final
@annotate.autoid("sequential")
class Response_(IdlStruct, typename="unitree_api.msg.dds_.Response_"):
    header: ResponseHeader_
    data: str
    binary: t.sequence[t.uint8]


API_CHECK_MODE, API_SELECT_MODE, API_RELEASE_MODE = 1001, 1002, 1003
#: the status code of an API the stand-in's switcher does not serve
CODE_NOT_SERVED = 3203


class MotionSwitcher:
    """A stand-in for the Go2's motion switcher service (``rt/api/motion_switcher/*``):
    CheckMode answers the active mode (``{"form": "0", "name": ...}``), ReleaseMode releases
    it after ``release_delay`` s of simulated time, SelectMode activates a mode by name. While
    a mode is active the robot's own locomotion holds the motors: the stand-in applies no
    LowCmd (it counts them as ``cmd_sport_mode``)."""

    def __init__(self, dp, active: str, release_delay: float):
        from cyclonedds.pub import DataWriter
        from cyclonedds.sub import DataReader
        from cyclonedds.topic import Topic
        self.reader = DataReader(dp, Topic(dp, "rt/api/motion_switcher/request", Request_))
        self.writer = DataWriter(dp, Topic(dp, "rt/api/motion_switcher/response", Response_))
        self.active = active
        self.release_delay = release_delay
        self.release_at: Optional[float] = None
        self.calls: List[list] = []

    def serve(self, now: float) -> None:
        if self.release_at is not None and now >= self.release_at:
            self.active, self.release_at = "", None
            self.calls.append([now, "released"])
        for r in self.reader.take(N=10):
            if not isinstance(r, Request_):
                continue
            api = r.header.identity.api_id
            self.calls.append([now, api])
            code, data = 0, ""
            if api == API_CHECK_MODE:
                data = json.dumps({"form": "0", "name": self.active})
            elif api == API_RELEASE_MODE:
                if self.active and self.release_at is None:
                    self.release_at = now + self.release_delay
            elif api == API_SELECT_MODE:
                self.active = json.loads(r.parameter or "{}").get("name", "")
            else:
                code = CODE_NOT_SERVED
            if not r.header.policy.noreply:
                self.writer.write(Response_(
                    ResponseHeader_(RequestIdentity_(r.header.identity.id, api),
                                    ResponseStatus_(code)), data, []))


# --- the CRC: SDK2's crc32_core over the C struct image's little-endian words but the last ---

# C struct images (little-endian, natural alignment; padding zero)
LOWCMD_C = struct.Struct("<4B4IH2x" + "B3x5f3I" * NUM_MOTORS + "4B" + "40B12B2BBx" + "2I")
LOWSTATE_C = struct.Struct(
    "<4B4IH2x" + "4f3f3f3fB3x" + "B3x7fB3xI2I" * NUM_MOTORS + "4BiH2B2B15H" + "4h4hI" + "40B"
    + "B3xf2B2xff4HII")
assert LOWCMD_C.size == 812 and LOWSTATE_C.size == 1180

_REVERSE_BITS = bytes(int(f"{i:08b}"[::-1], 2) for i in range(256))


def _reverse32(x: int) -> int:
    return int(f"{x:032b}"[::-1], 2)


def crc32_core(image: bytes) -> int:
    """SDK2's ``crc32_core`` over all but the last 32-bit little-endian word of ``image``
    (polynomial 0x04C11DB7, initial 0xFFFFFFFF, MSB first, no reflection, no final XOR).
    Computed as CRC-32/MPEG-2 of the byte-swapped words, through zlib's reflected CRC-32 on
    bit-reversed bytes (the same register, mirrored)."""
    n = len(image) // 4 - 1
    be = np.frombuffer(image[: 4 * n], dtype="<u4").astype(">u4").tobytes()
    return _reverse32(zlib.crc32(be.translate(_REVERSE_BITS)) ^ 0xFFFFFFFF)


def lowcmd_values(c: LowCmd_) -> list:
    v = [*c.head, c.level_flag, c.frame_reserve, *c.sn, *c.version, c.bandwidth]
    for m in c.motor_cmd:
        v += [m.mode, m.q, m.dq, m.tau, m.kp, m.kd, *m.reserve]
    v += [c.bms_cmd.off, *c.bms_cmd.reserve, *c.wireless_remote, *c.led, *c.fan, c.gpio,
          c.reserve, c.crc]
    return v


def lowcmd_crc(c: LowCmd_) -> int:
    return crc32_core(LOWCMD_C.pack(*lowcmd_values(c)))


def lowstate_values(s: LowState_) -> list:
    i = s.imu_state
    v = [*s.head, s.level_flag, s.frame_reserve, *s.sn, *s.version, s.bandwidth,
         *i.quaternion, *i.gyroscope, *i.accelerometer, *i.rpy, i.temperature]
    for m in s.motor_state:
        v += [m.mode, m.q, m.dq, m.ddq, m.tau_est, m.q_raw, m.dq_raw, m.ddq_raw, m.temperature,
              m.lost, *m.reserve]
    b = s.bms_state
    v += [b.version_high, b.version_low, b.status, b.soc, b.current, b.cycle, *b.bq_ntc,
          *b.mcu_ntc, *b.cell_vol]
    v += [*s.foot_force, *s.foot_force_est, s.tick, *s.wireless_remote, s.bit_flag, s.adc_reel,
          s.temperature_ntc1, s.temperature_ntc2, s.power_v, s.power_a, *s.fan_frequency,
          s.reserve, s.crc]
    return v


def lowstate_crc(s: LowState_) -> int:
    return crc32_core(LOWSTATE_C.pack(*lowstate_values(s)))


def empty_lowstate() -> LowState_:
    return LowState_(
        head=[0xFE, 0xEF], level_flag=0xFF, frame_reserve=0, sn=[0, 0], version=[0, 0],
        bandwidth=0,
        imu_state=IMUState_([1.0, 0.0, 0.0, 0.0], [0.0] * 3, [0.0] * 3, [0.0] * 3, 0),
        motor_state=[MotorState_(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0, 0, [0, 0])
                     for _ in range(NUM_MOTORS)],
        bms_state=BmsState_(0, 0, 0, 0, 0, 0, [0, 0], [0, 0], [0] * 15),
        foot_force=[0] * 4, foot_force_est=[0] * 4, tick=0, wireless_remote=[0] * 40,
        bit_flag=0, adc_reel=0.0, temperature_ntc1=0, temperature_ntc2=0, power_v=0.0,
        power_a=0.0, fan_frequency=[0] * 4, reserve=0, crc=0)


def empty_lowcmd() -> LowCmd_:
    return LowCmd_(
        head=[0, 0], level_flag=0, frame_reserve=0, sn=[0, 0], version=[0, 0], bandwidth=0,
        motor_cmd=[MotorCmd_(0, 0.0, 0.0, 0.0, 0.0, 0.0, [0, 0, 0]) for _ in range(NUM_MOTORS)],
        bms_cmd=BmsCmd_(0, [0, 0, 0]), wireless_remote=[0] * 40, led=[0] * 12, fan=[0, 0],
        gpio=0, reserve=0, crc=0)


def to_dict(x):
    """A message as plain JSON values, field by field."""
    if dataclasses.is_dataclass(x):
        return {f.name: to_dict(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, (bytes, bytearray)):
        return list(x)
    if isinstance(x, (list, tuple)):
        return [to_dict(v) for v in x]
    return x


def from_dict(cls, d):
    """The inverse of :func:`to_dict` for the message classes above."""
    out = {}
    for f in dataclasses.fields(cls):
        v = d[f.name]
        inner = {"motor_cmd": MotorCmd_, "bms_cmd": BmsCmd_, "imu_state": IMUState_,
                 "motor_state": MotorState_, "bms_state": BmsState_}.get(f.name)
        if inner is not None:
            v = [from_dict(inner, e) for e in v] if isinstance(v, list) else from_dict(inner, v)
        out[f.name] = v
    return cls(**out)


# --- the world -------------------------------------------------------------------------------

UNITREE_LEGS = ("FR", "FL", "RR", "RL")
KINDS = ("hip", "thigh", "calf")
BUTTONS = {"r1": 0, "l1": 1, "start": 2, "select": 3, "r2": 4, "l2": 5, "f1": 6, "f2": 7,
           "a": 8, "b": 9, "x": 10, "y": 11, "up": 12, "right": 13, "down": 14, "left": 15}
LIE_POSE = (0.0, 1.36, -2.65)


def default_model() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    for p in (os.path.join(here, "..", "..", "assets", "go2", "go2.xml"),
              os.path.join(here, "assets", "go2", "go2.xml")):
        if os.path.isfile(p):
            return os.path.normpath(p)
    return ""


def parse_events(specs: List[str], what: str) -> List[Tuple[float, str]]:
    out = []
    for s in specs:
        at, sep, rest = s.partition(":")
        try:
            tt = float(at)
        except ValueError:
            tt = float("nan")
        if not sep or not math.isfinite(tt) or not rest:
            raise SystemExit(f"go2sim: --{what} {s!r}: expected TIME:VALUE")
        out.append((tt, rest))
    return sorted(out)


class Sim:
    def __init__(self, a):
        import mujoco
        self.mj = mujoco
        if not a.model or not os.path.isfile(a.model):
            raise SystemExit(f"go2sim: no model at {a.model!r}: pass --model PATH/go2.xml")
        self.m = mujoco.MjModel.from_xml_path(a.model)
        self.d = mujoco.MjData(self.m)
        self.dt = self.m.opt.timestep
        m = self.m
        self.qadr = np.zeros(12, dtype=int)
        self.vadr = np.zeros(12, dtype=int)
        self.act = np.zeros(12, dtype=int)
        self.lim = np.zeros(12)
        for i in range(12):
            name = f"{UNITREE_LEGS[i // 3]}_{KINDS[i % 3]}"
            j = m.joint(name + "_joint")
            self.qadr[i] = j.qposadr[0]
            self.vadr[i] = j.dofadr[0]
            act = m.actuator(name)
            self.act[i] = act.id
            self.lim[i] = act.ctrlrange[1]
        s = lambda n: m.sensor(n).adr[0]  # noqa: E731
        self.s_quat, self.s_gyro, self.s_acc = s("imu_quat"), s("imu_gyro"), s("imu_acc")
        self.feet = [m.geom(f"{leg}_foot").id for leg in UNITREE_LEGS]
        # foot_force = offset + normal force / scale, as int16 (a sensor in its own units)
        self.foot_scale, self.foot_offset = a.foot_force_scale, a.foot_force_offset
        self.cmd = None  # (q, dq, tau, kp, kd, servo) arrays of the held command

    def start(self, lying: bool):
        d, mj = self.d, self.mj
        mj.mj_resetData(self.m, d)
        if lying:
            q = np.array([LIE_POSE[i % 3] for i in range(12)])
            d.qpos[2] = 0.12
        else:
            from math import acos
            h = 0.32 - 0.022
            a = acos(h / (2 * 0.213))
            q = np.array([(0.0, a, -2 * a)[i % 3] for i in range(12)])
            d.qpos[2] = 0.33
        d.qpos[self.qadr] = q
        # settle on the ground with the pose held softly, then let go
        for _ in range(int(0.5 / self.dt)):
            qq, qv = d.qpos[self.qadr], d.qvel[self.vadr]
            d.ctrl[self.act] = np.clip(30.0 * (q - qq) - 1.0 * qv, -self.lim, self.lim)
            mj.mj_step(self.m, d)
        d.ctrl[:] = 0.0
        d.time = 0.0

    def apply(self):
        d = self.d
        if self.cmd is None:
            d.ctrl[self.act] = 0.0
            return
        qs, dqs, tau, kp, kd, servo = self.cmd
        q, dq = d.qpos[self.qadr], d.qvel[self.vadr]
        u = tau + kp * (qs - q) + kd * (dqs - dq)
        d.ctrl[self.act] = np.where(servo, np.clip(u, -self.lim, self.lim), 0.0)

    def hold(self, c: LowCmd_):
        mc = c.motor_cmd
        f = lambda k: np.array([getattr(mc[i], k) for i in range(12)], dtype=float)  # noqa
        servo = np.array([mc[i].mode == 1 for i in range(12)])
        self.cmd = (f("q"), f("dq"), f("tau"), f("kp"), f("kd"), servo)

    def push(self, dv_b):
        quat = self.d.qpos[3:7]
        dv_w = np.zeros(3)
        self.mj.mju_rotVecQuat(dv_w, np.asarray(dv_b, float), quat)
        self.d.qvel[0:3] += dv_w

    def foot_forces(self) -> np.ndarray:
        """The normal contact force on each foot (N, Unitree's leg order FR, FL, RR, RL)."""
        d, f, c6 = self.d, np.zeros(4), np.zeros(6)
        for i in range(d.ncon):
            pair = d.contact.geom[i]
            for k, g in enumerate(self.feet):
                if g in pair:
                    self.mj.mj_contactForce(self.m, d, i, c6)
                    f[k] += c6[0]
        return f

    def fill(self, s: LowState_, tick: int, remote: bytes):
        d = self.d
        sd = d.sensordata
        im = s.imu_state
        im.quaternion = [float(x) for x in sd[self.s_quat:self.s_quat + 4]]
        im.gyroscope = [float(x) for x in sd[self.s_gyro:self.s_gyro + 3]]
        im.accelerometer = [float(x) for x in sd[self.s_acc:self.s_acc + 3]]
        w, x, y, z = im.quaternion
        im.rpy = [math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y)),
                  math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x)))),
                  math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))]
        q, dq = d.qpos[self.qadr], d.qvel[self.vadr]
        tau = d.ctrl[self.act]
        for i in range(12):
            ms = s.motor_state[i]
            ms.mode = 1
            ms.q = ms.q_raw = float(q[i])
            ms.dq = ms.dq_raw = float(dq[i])
            ms.tau_est = float(tau[i])
        counts = self.foot_offset + self.foot_forces() / self.foot_scale
        s.foot_force = [int(max(-32768, min(32767, round(c)))) for c in counts]
        s.tick = tick & 0xFFFFFFFF
        s.wireless_remote = list(remote)
        s.crc = lowstate_crc(s)

    def truth(self) -> list:
        d = self.d
        quat = d.qpos[3:7].copy()
        neg = np.zeros(4)
        self.mj.mju_negQuat(neg, quat)
        v_b = np.zeros(3)
        self.mj.mju_rotVecQuat(v_b, d.qvel[0:3].copy(), neg)
        w, x, y, z = quat
        roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
        yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
        return [*d.qpos[0:3], *v_b, roll, pitch, yaw]


def remote_bytes(buttons: int, sticks: dict) -> bytes:
    b = bytearray(40)
    b[2:4] = struct.pack("<H", buttons)
    for key, at in (("lx", 4), ("rx", 8), ("ry", 12), ("l2", 16), ("ly", 20)):
        b[at:at + 4] = struct.pack("<f", sticks.get(key, 0.0))
    return bytes(b)


def loopback_uri() -> str:
    return ('<CycloneDDS><Domain Id="any"><General><Interfaces><NetworkInterface name="lo"/>'
            '</Interfaces></General><Discovery><ParticipantIndex>auto</ParticipantIndex>'
            '</Discovery></Domain></CycloneDDS>')


def write_json_atomic(path: str, obj) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as f:
        json.dump(obj, f, indent=1)
    os.replace(tmp, path)


def main(argv: Optional[List[str]] = None) -> int:
    p = argparse.ArgumentParser(prog="python -m locoref.go2sim", description=__doc__.split("\n\n")[0])
    p.add_argument("--domain", type=int, default=1, help="DDS domain (default 1, the simulator's)")
    p.add_argument("--model", default=default_model(), help="Go2 MJCF (default: the repository's assets/go2/go2.xml)")
    p.add_argument("--start", choices=("lying", "standing"), default="lying")
    p.add_argument("--duration", type=float, default=None, help="stop after this much simulated time (s)")
    p.add_argument("--press", action="append", default=[], metavar="T:BUTTON",
                   help="press a remote button (start, a, b, x, ...) at time T for --press-time s")
    p.add_argument("--press-time", type=float, default=0.1)
    p.add_argument("--stick", action="append", default=[], metavar="T:AXIS=V[,AXIS=V]",
                   help="set remote sticks (lx, ly, rx, ry) from time T on")
    p.add_argument("--push", action="append", default=[], metavar="T:DVX,DVY,DVZ",
                   help="add a body-frame velocity change (m/s) at time T")
    p.add_argument("--state-delay", type=float, default=0.0,
                   help="LowState latency (ticks of 2 ms; a fraction alternates the ticks "
                        "below and above, e.g. 2.5 = 2, 3, 2, 3, ...: 5 ms on average)")
    p.add_argument("--state-jitter", type=int, default=0, help="extra random LowState latency, 0..N ticks")
    p.add_argument("--state-drop", type=float, default=0.0, help="probability of dropping a LowState")
    p.add_argument("--cmd-delay", type=int, default=0, help="LowCmd latency (ticks)")
    p.add_argument("--cmd-drop", type=float, default=0.0, help="probability of dropping a LowCmd")
    p.add_argument("--stop-publishing", type=float, default=None, metavar="T",
                   help="stop publishing LowState at time T (the robot goes silent)")
    p.add_argument("--inject", action="append", default=[], metavar="T:KIND",
                   help="at time T publish one bad LowState instead of the good one: nan, crc, tick")
    p.add_argument("--sigint", default=None, metavar="PID@T",
                   help="send SIGINT to process PID at simulated time T (a test's Ctrl-C)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--truth", default=None, help="CSV of the true base state, 100 Hz")
    p.add_argument("--summary", default=None, help="JSON summary written at exit")
    p.add_argument("--no-realtime", action="store_true", help="do not pace to the wall clock")
    p.add_argument("--lockstep", action="store_true",
                   help="after publishing a LowState, wait (up to --lockstep-timeout) for the "
                        "LowCmd that answers it before stepping: latency is then exactly the "
                        "configured one however loaded the machine is (simulated time may run "
                        "slower than the wall clock)")
    p.add_argument("--lockstep-timeout", type=float, default=0.05)
    p.add_argument("--publish-json", default=None, metavar="PATH",
                   help="round-trip check: publish the LowState in PATH (JSON) every tick and "
                        "write the first LowCmd received to --dump, then exit")
    p.add_argument("--dump", default=None, metavar="PATH")
    p.add_argument("--sport-mode", default=None, metavar="NAME",
                   help="serve a motion switcher with this mode active (e.g. normal): no LowCmd "
                        "is applied until a client releases it")
    p.add_argument("--release-delay", type=float, default=0.5,
                   help="simulated seconds a ReleaseMode takes (default 0.5)")
    p.add_argument("--foot-force-scale", type=float, default=1.0, metavar="N",
                   help="newtons per unit of LowState.foot_force (default 1)")
    p.add_argument("--foot-force-offset", type=float, default=0.0, metavar="UNITS",
                   help="LowState.foot_force of an unloaded foot (default 0)")
    a = p.parse_args(argv)
    if not (math.isfinite(a.foot_force_scale) and a.foot_force_scale > 0):
        raise SystemExit(f"go2sim: --foot-force-scale must be positive, got {a.foot_force_scale}")
    os.environ.setdefault("CYCLONEDDS_URI", loopback_uri())

    from cyclonedds.domain import DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    stop = {"now": False}

    def on_signal(*_):
        stop["now"] = True

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)

    dp = DomainParticipant(a.domain)
    writer = DataWriter(dp, Topic(dp, "rt/lowstate", LowState_))
    reader = DataReader(dp, Topic(dp, "rt/lowcmd", LowCmd_))
    switcher = None if a.sport_mode is None else MotionSwitcher(dp, a.sport_mode,
                                                                a.release_delay)

    if a.publish_json:
        with open(a.publish_json) as f:
            msg = from_dict(LowState_, json.load(f))
        deadline = time.monotonic() + (a.duration or 30.0)
        while not stop["now"] and time.monotonic() < deadline:
            writer.write(msg)
            got = reader.take(N=10)
            if got:
                write_json_atomic(a.dump, {"lowcmd": to_dict(got[-1]),
                                           "crc_ok": lowcmd_crc(got[-1]) == got[-1].crc})
                # keep publishing a moment so the peer sees the state too
                end = time.monotonic() + 1.0
                while time.monotonic() < end:
                    writer.write(msg)
                    time.sleep(0.01)
                return 0
            time.sleep(0.01)
        print("go2sim: no LowCmd received", file=sys.stderr)
        return 1

    sigint = None
    if a.sigint:
        pid, _, at = a.sigint.partition("@")
        sigint = (int(pid), float(at))
    rng = random.Random(a.seed)
    sim = Sim(a)
    sim.start(a.start == "lying")
    presses = [(tt, v.lower()) for tt, v in parse_events(a.press, "press")]
    for _, b in presses:
        if b not in BUTTONS:
            raise SystemExit(f"go2sim: unknown button {b!r}; one of {', '.join(BUTTONS)}")
    sticks_ev = []
    for tt, v in parse_events(a.stick, "stick"):
        d = {}
        for kv in v.split(","):
            k, _, x = kv.partition("=")
            if k not in ("lx", "ly", "rx", "ry"):
                raise SystemExit(f"go2sim: --stick {v!r}: axes are lx, ly, rx, ry")
            d[k] = float(x)
        sticks_ev.append((tt, d))
    pushes = []
    for tt, v in parse_events(a.push, "push"):
        dv = [float(x) for x in v.split(",")]
        if len(dv) != 3:
            raise SystemExit(f"go2sim: --push {v!r}: expected DVX,DVY,DVZ")
        pushes.append((tt, dv))
    injects = parse_events(a.inject, "inject")
    for _, k in injects:
        if k not in ("nan", "crc", "tick"):
            raise SystemExit(f"go2sim: --inject kind {k!r}: nan, crc or tick")

    truth = open(a.truth + ".partial", "w") if a.truth else None
    if truth:
        truth.write("t,x,y,z,vx_b,vy_b,vz_b,roll,pitch,yaw,publishing\n")
    stats = {"published": 0, "cmd_received": 0, "cmd_bad_crc": 0, "cmd_dropped": 0,
             "cmd_applied": 0, "state_dropped": 0, "injected": [], "pushes": [],
             "max_lag_s": 0.0, "last_cmd": None, "max_kp_applied": 0.0,
             "cmd_sport_mode": 0}
    state_queue: List[Tuple[int, LowState_]] = []
    cmd_queue: List[Tuple[int, LowCmd_]] = []
    sticks: dict = {}
    pending_cmds: list = []
    stats["lockstep_timeouts"] = 0
    step = 0
    tick = 0
    connected = not a.lockstep
    while not stop["now"] and not connected:
        # lockstep: the clock starts with the controller's first LowCmd; until then the robot
        # lies still and its state is published at the robot's rate
        s = empty_lowstate()
        tick += 1
        sim.fill(s, tick, remote_bytes(0, {}))
        writer.write(s)
        stats["published"] += 1
        time.sleep(sim.dt)
        if switcher:
            switcher.serve(0.0)
            if switcher.release_at is not None:
                switcher.release_at = 0.0  # no simulated time passes before the first LowCmd
        got = [c for c in reader.take(N=100) if isinstance(c, LowCmd_)]
        if got:
            pending_cmds.extend(got)
            connected = True
    answering = True
    delay_acc = 0.0
    wall0 = time.perf_counter()
    while not stop["now"]:
        tt = step * sim.dt
        if a.duration is not None and tt >= a.duration:
            break
        # commands that arrived: CRC checked like the robot; optional drop and latency
        incoming = pending_cmds + reader.take(N=100)
        pending_cmds = []
        if switcher:
            switcher.serve(tt)
        answering = answering or any(isinstance(c, LowCmd_) for c in incoming)
        for c in incoming:
            if not isinstance(c, LowCmd_):
                continue  # an InvalidSample: the writer went away
            stats["cmd_received"] += 1
            if lowcmd_crc(c) != c.crc:
                stats["cmd_bad_crc"] += 1
                continue
            if switcher and switcher.active:
                stats["cmd_sport_mode"] += 1
                continue
            if a.cmd_drop and rng.random() < a.cmd_drop:
                stats["cmd_dropped"] += 1
                continue
            cmd_queue.append((step + a.cmd_delay, c))
        ready = [c for at, c in cmd_queue if at <= step]
        if ready:
            c = ready[-1]
            sim.hold(c)
            stats["cmd_applied"] += 1
            stats["last_cmd"] = {k: [getattr(c.motor_cmd[i], k) for i in range(12)]
                                 for k in ("mode", "q", "dq", "tau", "kp", "kd")}
            stats["max_kp_applied"] = max(stats["max_kp_applied"],
                                          max(c.motor_cmd[i].kp for i in range(12)))
            cmd_queue = [(at, c) for at, c in cmd_queue if at > step]
        if sigint and tt >= sigint[1]:
            os.kill(sigint[0], signal.SIGINT)
            stats["sigint_at"] = tt
            sigint = None
        while pushes and pushes[0][0] <= tt:
            _, dv = pushes.pop(0)
            sim.push(dv)
            stats["pushes"].append([tt, dv])
        sim.apply()
        sim.mj.mj_step(sim.m, sim.d)
        step += 1
        tt = step * sim.dt
        # the remote
        buttons = 0
        for at, b in presses:
            if at <= tt < at + a.press_time:
                buttons |= 1 << BUTTONS[b]
        while sticks_ev and sticks_ev[0][0] <= tt:
            sticks.update(sticks_ev.pop(0)[1])
        publishing = a.stop_publishing is None or tt < a.stop_publishing
        if publishing:
            s = empty_lowstate()
            tick += 1
            sim.fill(s, tick, remote_bytes(buttons, sticks))
            while injects and injects[0][0] <= tt:
                kind = injects.pop(0)[1]
                if kind == "nan":
                    s.motor_state[1].q = float("nan")
                    s.crc = lowstate_crc(s)
                elif kind == "crc":
                    s.crc ^= 0x1
                else:  # a repeated (stale) tick
                    s.tick = max(0, tick - 1)
                    s.crc = lowstate_crc(s)
                stats["injected"].append([tt, kind])
            if a.state_drop and rng.random() < a.state_drop:
                stats["state_dropped"] += 1
            else:
                whole = int(a.state_delay)
                delay_acc += a.state_delay - whole
                extra = 1 if delay_acc >= 1.0 - 1e-9 else 0
                delay_acc -= extra
                delay = whole + extra + (rng.randint(0, a.state_jitter) if a.state_jitter else 0)
                state_queue.append((step + delay, s))
        due = [x for x in state_queue if x[0] <= step]
        if due:
            state_queue = [x for x in state_queue if x[0] > step]
            for _, s in due:
                writer.write(s)
                stats["published"] += 1
            if a.lockstep and answering:
                deadline = time.perf_counter() + a.lockstep_timeout
                while time.perf_counter() < deadline:
                    got = [c for c in reader.take(N=100) if isinstance(c, LowCmd_)]
                    if got:
                        pending_cmds.extend(got)
                        break
                    time.sleep(0.00005)
                else:
                    # the controller stopped answering: run free until it answers again
                    stats["lockstep_timeouts"] += 1
                    answering = False
        if truth and step % 5 == 0:
            truth.write(",".join(f"{v:.6g}" for v in [tt, *sim.truth()]) + f",{int(publishing)}\n")
        if not a.no_realtime:
            lag = time.perf_counter() - wall0 - tt
            stats["max_lag_s"] = max(stats["max_lag_s"], lag)
            if lag < 0:
                time.sleep(-lag)
            elif a.lockstep:
                wall0 += lag  # in lockstep simulated time may fall behind: do not catch up

    stats["steps"] = step
    stats["sim_time"] = step * sim.dt
    stats["final"] = dict(zip(("x", "y", "z", "vx_b", "vy_b", "vz_b", "roll", "pitch", "yaw"),
                              sim.truth()))
    stats["final_q"] = [float(x) for x in sim.d.qpos[sim.qadr]]
    if switcher:
        stats["motion_switcher"] = {"calls": switcher.calls, "active": switcher.active}
    if truth:
        truth.close()
        os.replace(a.truth + ".partial", a.truth)
    if a.summary:
        write_json_atomic(a.summary, stats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
