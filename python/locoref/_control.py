"""The controllers without RL, the evaluation protocol, and trained policies."""

from __future__ import annotations

import json
import os
from typing import Optional, Sequence, Union

import numpy as np

from . import _native
from ._config import Overrides, config_path, override_list

PathLike = Union[str, os.PathLike]


def _controller_arg(controller: PathLike, form: str = "episode") -> str:
    """The controller string in the grammar the CLI parses (the extension's, one definition):
    backbone, mpc, proposed[:sN|:robot|:local], policy:PATH or a checkpoint path."""
    return _native.controller_arg(os.fspath(controller), form)


#: How each option of ``locoref eval`` reaches `evaluate`: the keyword of another name, or
#: ``None`` with the reason it has none (checked against ``locoref eval --help`` in the tests).
EVAL_OPTIONS = {
    "controller": "controllers",
    "set": "overrides",
    "json": None,  # the summary is returned (and written to OUT/summary.json)
}


class Controller:
    """A controller as `locoref run` drives it: ``"backbone"`` (WBIC with neutral
    references), ``"mpc"`` (MPC+WBIC), ``"proposed"`` (the released policy the package
    carries, seed 0, from any directory; ``"proposed:s1"`` and ``"proposed:s2"`` the other two
    seeds; ``"proposed:robot"`` the one made for running from sensors), ``"proposed:local"``
    (the newest finished run of ``./reproduction/``) or a trained checkpoint path."""

    def __init__(self, controller: PathLike, *, config: Optional[PathLike] = None,
                 overrides: Overrides = None):
        self.controller = _controller_arg(controller)
        self.config = config_path(config)
        self.overrides = override_list(overrides)

    def episode(self, *, vx: float = 0.8, vy: float = 0.0, yaw_rate: float = 0.0,
                duration: float = 20.0, seed: int = 0,
                push: Optional[Sequence[float]] = None, push_time: float = 1.2) -> dict:
        """One episode from a randomized initial state; returns the figures of
        ``locoref run --json`` (survival, speeds, torques, attitude, CoT, ...). ``push``: a
        body-frame velocity change (m/s) at ``push_time`` (s)."""
        if push is not None:
            push = [float(x) for x in push]
            if len(push) != 3:
                raise ValueError(f"push must have 3 entries (dx, dy, dz), got {len(push)}")
        text = _native.run_episode(
            self.controller, float(vx), float(vy), float(yaw_rate), float(duration), int(seed),
            push, float(push_time), self.config, self.overrides,
        )
        return json.loads(text)

    run = episode

    def __repr__(self) -> str:
        return f"Controller({self.controller!r})"


def evaluate(controllers: Union[PathLike, Controller, Sequence[Union[PathLike, Controller]]],
             *, out: PathLike, grid: str = "quick", episodes: Optional[int] = None,
             no_extension: bool = False, name: Optional[str] = None,
             instance: Optional[str] = None, seed: int = 0, threads: Optional[int] = None,
             nominal: int = 5, config: Optional[PathLike] = None, overrides: Overrides = None,
             disturbance: str = "velocity_jump", directions: Optional[str] = None,
             durations: Sequence[float] = (), recovery: bool = False,
             shard: Optional[str] = None, merge: Sequence[PathLike] = (),
             progress: bool = True, terrain: Optional[str] = None) -> dict:
    """The disturbance-survival protocol (`locoref eval`): the grid for each controller
    instance (several policies form one result set), cached per cell in ``out`` like the CLI;
    returns the summary (grid survival, c50 per direction, undisturbed survival, wall time).
    Prints nothing on stdout (the report is ``out``/report.md); ``progress`` writes the CLI's
    progress lines to stderr, ``progress=False`` nothing at all.

    ``disturbance``: ``"velocity_jump"`` (eq. 10), ``"force_pulse"`` or ``"angular_jump"``
    (rotational kicks, magnitudes in rad/s); ``directions``: ``"cardinal"``,
    ``"horizontal:N"`` or body-frame vectors ``"x,y,z;x,y,z"``; ``durations``: a push-duration
    sweep of impulse-matched force pulses (one evaluation each in ``out/duration-<s>``);
    ``recovery``: measure the return to the commanded motion (`locoref eval --recovery`);
    ``terrain``: the ground in `locoref eval --terrain`'s short spelling (``"plane"``,
    ``"rough:0.02"``, ``"slope:-10"``, ``"steps:0.05"``), applied before ``overrides``.

    ``shard="K/N"`` runs only that share of the episodes (`locoref eval --shard`) and returns
    ``{"shard", "complete", "waiting_cells", ...}``; ``merge`` imports other eval folders'
    cells and shares first (`--merge`). `locoref.ray.evaluate` does both on a Ray cluster."""
    if isinstance(controllers, (str, os.PathLike, Controller)):
        controllers = [controllers]
    args = [c.controller if isinstance(c, Controller) else _controller_arg(c, "eval")
            for c in controllers]
    text = _native.evaluate(
        args, os.fspath(out), grid, episodes, no_extension, name, instance, int(seed), threads,
        int(nominal), config_path(config), override_list(overrides), disturbance,
        directions, [float(d) for d in durations], bool(recovery),
        None if shard is None else str(shard), [os.fspath(m) for m in merge], bool(progress),
        terrain,
    )
    return json.loads(text)


def report(results: Union[PathLike, Sequence[PathLike]], *, out: Optional[PathLike] = None) -> dict:
    """Result sets side by side (`locoref report`): per set the grid survival as mean ± sample
    SD across its instances (Table IV), c50 per direction and undisturbed survival; per
    instance its own grid survival, c50, the largest magnitude it survived at 100 % in every
    direction (``full_survival_through``) and its undisturbed episodes; the Markdown report
    under ``"markdown"``. With ``out``, comparison.md/.json and the figures (Fig. 4 with ± 1 SD
    bands, the c50-delta heatmap) are written there."""
    if isinstance(results, (str, os.PathLike)):
        results = [results]
    text = _native.report([os.fspath(r) for r in results],
                          None if out is None else os.fspath(out))
    return json.loads(text)


class Policy:
    """A trained checkpoint for someone else's loop: raw observations → deterministic actions
    (the actor mean, after the frozen observation normalizer, clipped to its bound)."""

    def __init__(self, native):
        self._p = native
        self.obs_dim = native.obs_dim
        self.action_dim = native.action_dim
        self.action_bound = native.action_bound
        self.metadata = json.loads(native.metadata_json)

    @classmethod
    def load(cls, path: PathLike, *, max_batch: int = 4096) -> "Policy":
        """Loads a `locoref train` checkpoint (.safetensors); ValueError if it is not one."""
        p = os.fspath(path)
        if not os.path.isfile(p):
            raise ValueError(f"checkpoint {p!r} does not exist")
        return cls(_native.NativePolicy(p, int(max_batch)))

    def act(self, obs) -> np.ndarray:
        """Actions for one observation (obs_dim,) or a batch (rows, obs_dim)."""
        o = np.asarray(obs)
        if o.dtype.kind != "f":
            raise ValueError(f"observations must be floating point, got dtype {o.dtype}")
        single = o.ndim == 1
        o2 = o[None, :] if single else o
        if o2.ndim != 2 or o2.shape[1] != self.obs_dim:
            raise ValueError(
                f"observations must have shape ({self.obs_dim},) or (rows, {self.obs_dim}), got {o.shape}"
            )
        a = self._p.act(np.ascontiguousarray(o2, dtype=np.float32))
        return a[0] if single else a

    def export_onnx(self, path: PathLike) -> dict:
        """Writes the policy as an ONNX model (what `locoref export --onnx` writes: raw
        observations "obs" float32 [N, obs_dim] → actions "action" float32 [N, action_dim], the
        normalizer and the action clip folded in); returns the model's metadata_props."""
        return json.loads(self._p.export_onnx(os.fspath(path)))

    __call__ = act
