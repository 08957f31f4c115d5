"""PEP 517 backend: maturin, after pointing the MuJoCo link step at a libmujoco.so.

`mujoco-rs` links against `libmujoco.so` in `MUJOCO_DYNAMIC_LINK_DIR`. Inside the repository
that is `third_party/mujoco/lib` (scripts/setup-mujoco.sh); otherwise the `mujoco==3.17.0`
wheel in the build environment provides `libmujoco.so.3.17.0`, linked into a temporary
directory as `libmujoco.so`. At run time the extension loads the same library from the
installed `mujoco` package (rpath `$ORIGIN/../mujoco`, and an explicit load in `__init__`).
"""

import importlib.util
import os
import tempfile
from pathlib import Path

import maturin
from maturin import get_requires_for_build_sdist, get_requires_for_build_wheel  # noqa: F401
from maturin import prepare_metadata_for_build_wheel, build_sdist  # noqa: F401

LIB = "libmujoco.so.3.17.0"


def _link_dir():
    if os.environ.get("MUJOCO_DYNAMIC_LINK_DIR"):
        return
    repo = Path(__file__).resolve().parents[2]
    local = repo / "third_party" / "mujoco" / "lib"
    if (local / "libmujoco.so").exists() and (local / LIB).exists():
        os.environ["MUJOCO_DYNAMIC_LINK_DIR"] = str(local)
        return
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise RuntimeError("building locoref needs mujoco==3.17.0 in the build environment")
    lib = Path(list(spec.submodule_search_locations)[0]) / LIB
    if not lib.exists():
        raise RuntimeError(f"the mujoco package has no {LIB} at {lib}")
    tmp = Path(tempfile.mkdtemp(prefix="locoref-mujoco-link-"))
    (tmp / "libmujoco.so").symlink_to(lib)
    (tmp / LIB).symlink_to(lib)
    os.environ["MUJOCO_DYNAMIC_LINK_DIR"] = str(tmp)


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    _link_dir()
    return maturin.build_wheel(wheel_directory, config_settings, metadata_directory)


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    _link_dir()
    return maturin.build_editable(wheel_directory, config_settings, metadata_directory)


def get_requires_for_build_editable(config_settings=None):
    return maturin.get_requires_for_build_editable(config_settings)


def prepare_metadata_for_build_editable(metadata_directory, config_settings=None):
    return maturin.prepare_metadata_for_build_editable(metadata_directory, config_settings)
