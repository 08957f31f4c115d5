"""locoref from Python: the Go2 controller-in-the-loop environments (gymnasium and
EnvPool-style APIs), the model-based controllers, the evaluation protocol and trained policies.

The extension links MuJoCo 3.17.0 from the installed ``mujoco`` package; it is loaded here
(before the extension) so that no separate set-up step is needed.
"""

from __future__ import annotations

import ctypes
import importlib.util
import os

__version__ = "0.1.0"

_MUJOCO_LIB = "libmujoco.so.3.17.0"


def _load_mujoco() -> str:
    spec = importlib.util.find_spec("mujoco")
    if spec is None or not spec.submodule_search_locations:
        raise ImportError("locoref needs the mujoco==3.17.0 package (pip install mujoco==3.17.0)")
    path = os.path.join(list(spec.submodule_search_locations)[0], _MUJOCO_LIB)
    if not os.path.exists(path):
        raise ImportError(
            f"locoref needs {_MUJOCO_LIB} from mujoco==3.17.0; the installed mujoco package "
            f"has none at {path} (another mujoco version?)"
        )
    ctypes.CDLL(path, mode=ctypes.RTLD_GLOBAL)
    return path


MUJOCO_LIBRARY = _load_mujoco()

from . import _native  # noqa: E402
from ._control import Controller, Policy, evaluate, report  # noqa: E402
from ._deploy import DeployStack, JointCommand  # noqa: E402
from ._vector import VectorEnv  # noqa: E402
from ._single import Go2Env  # noqa: E402
from .registration import register_envs  # noqa: E402

register_envs()

# the helpers used above are not part of the package's namespace
del ctypes, importlib, os, annotations

__all__ = ["VectorEnv", "Go2Env", "Controller", "Policy", "DeployStack", "JointCommand",
           "evaluate", "report", "register_envs", "MUJOCO_LIBRARY"]
