"""`locoref.VectorEnv`: the controller-in-the-loop pool as a gymnasium vector environment."""

from __future__ import annotations

import os
from typing import Any, Optional

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode
from gymnasium.vector import VectorEnv as _GymVectorEnv
from gymnasium.vector.utils import batch_space

from . import _native
from ._config import Overrides, config_path, override_list, with_driver

FALL_REASONS = list(_native.FALL_REASONS)
# Observations are finite float32 (a non-finite state ends the episode as a fall).
OBS_BOUND = float(np.finfo(np.float32).max)


class _Buffers:
    """Preallocated outputs of one step (or one `recv` batch) of `rows` environments."""

    def __init__(self, rows: int, obs_dim: int, n_terms: int):
        self.obs = np.zeros((rows, obs_dim), np.float32)
        self.reward = np.zeros(rows, np.float32)
        self.terminated = np.zeros(rows, np.bool_)
        self.truncated = np.zeros(rows, np.bool_)
        self.final_obs = np.zeros((rows, obs_dim), np.float32)
        self.reward_terms = np.zeros((rows, n_terms), np.float32)
        self.fall = np.zeros(rows, np.uint8)
        self.disturbed = np.zeros(rows, np.bool_)
        self.dv_b = np.zeros((rows, 3), np.float32)
        self.episode_length = np.zeros(rows, np.uint32)
        self.episode_return = np.zeros(rows, np.float32)

    def args(self):
        return (
            self.obs, self.reward, self.terminated, self.truncated, self.final_obs,
            self.reward_terms, self.fall, self.disturbed, self.dv_b, self.episode_length,
            self.episode_return,
        )


def check_actions(actions: Any, rows: int, action_dim: int) -> np.ndarray:
    """A C-contiguous float32 (rows, action_dim) array, or a ValueError naming the expected
    shape and what was given."""
    a = np.asarray(actions)
    if a.dtype.kind != "f":
        raise ValueError(
            f"actions must be a floating-point array of shape ({rows}, {action_dim}), "
            f"got dtype {a.dtype}"
        )
    if a.shape != (rows, action_dim):
        raise ValueError(f"actions must have shape ({rows}, {action_dim}), got {a.shape}")
    return np.ascontiguousarray(a, dtype=np.float32)


class VectorEnv(_GymVectorEnv):
    """N Go2 environments driven by the model-based backbone (or MPC+WBIC, or joint PD for the
    joint-space baseline) and stepped by native worker threads with the GIL released.

    Autoreset follows ``metadata["autoreset_mode"]``: ``SAME_STEP`` (the pool's own, default)
    returns the next episode's first observation for an environment that ended, with the last
    one in ``infos["final_obs"]`` and its episode figures in ``infos["final_info"]``;
    ``NEXT_STEP`` returns the last observation and resets on the following step (whose action
    for that environment is ignored, reward 0). ``infos`` also carries the reward terms by name,
    the fall criterion (``"fall_reason"``, where terminated) and any disturbance applied during
    the step (``"disturbance_dv_b"``, body frame, m/s).

    With ``copy=True`` (default) the returned arrays are fresh; with ``copy=False`` they are the
    preallocated buffers, overwritten by the next step.
    """

    metadata = {"autoreset_mode": AutoresetMode.SAME_STEP, "render_modes": []}

    def __init__(
        self,
        num_envs: int,
        *,
        seed: int = 0,
        config: Optional[str | os.PathLike] = None,
        overrides: Overrides = None,
        threads: int = 0,
        driver: Optional[str] = "structured",
        autoreset_mode: AutoresetMode | str = AutoresetMode.SAME_STEP,
        batch_size: Optional[int] = None,
        copy: bool = True,
    ):
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer, got {num_envs!r}")
        mode = AutoresetMode(autoreset_mode)
        if mode not in (AutoresetMode.SAME_STEP, AutoresetMode.NEXT_STEP):
            raise ValueError(f"autoreset_mode must be SAME_STEP or NEXT_STEP, got {mode}")
        threads = int(threads) if threads else (os.cpu_count() or 1)
        self._env = _native.VecEnv(
            int(num_envs),
            int(seed),
            config_path(config),
            with_driver(override_list(overrides), driver),
            max(1, min(threads, int(num_envs))),
            batch_size,
        )
        self.num_envs = int(num_envs)
        self.metadata = dict(type(self).metadata, autoreset_mode=mode)
        self.autoreset_mode = mode
        self.copy = copy
        od, ad, bound = self._env.obs_dim, self._env.action_dim, self._env.action_bound
        self.single_observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (od,), np.float32)
        self.single_action_space = spaces.Box(-bound, bound, (ad,), np.float32)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.reward_term_names = list(self._env.reward_term_names)
        self.driver = self._env.driver
        self.policy_dt = self._env.policy_dt
        self._buf = _Buffers(self.num_envs, od, len(self.reward_term_names))
        self._recv_buf = _Buffers(self._env.batch_size, od, len(self.reward_term_names))
        self._recv_ids = np.zeros(self._env.batch_size, np.int64)
        self._pending = np.zeros(self.num_envs, np.bool_)
        self._reset_obs = np.zeros((self.num_envs, od), np.float32)
        self._all_ids = np.arange(self.num_envs, dtype=np.int64)

    # -- gymnasium API -------------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        """Starts every environment afresh; with an int ``seed`` exactly as a new pool with
        that seed. Returns ``(obs, infos)``."""
        if options:
            raise ValueError(f"reset options are not supported, got keys {sorted(options)}")
        if seed is not None and not isinstance(seed, (int, np.integer)):
            raise ValueError(f"seed must be an int or None (one seed seeds the pool), got {seed!r}")
        self._env.reset(self._buf.obs, None if seed is None else int(seed))
        self._pending[:] = False
        return self._out(self._buf.obs), {}

    def step(self, actions):
        a = check_actions(actions, self.num_envs, self.single_action_space.shape[0])
        b = self._buf
        if self.autoreset_mode == AutoresetMode.NEXT_STEP and self._pending.any():
            ids = np.flatnonzero(~self._pending).astype(np.int64)
            pending = self._pending.copy()
            self._env.step_envs(np.ascontiguousarray(a[ids]), ids, b.args())
            b.obs[pending] = self._reset_obs[pending]
            for arr in (b.reward, b.reward_terms, b.dv_b, b.episode_length, b.episode_return):
                arr[pending] = 0
            for arr in (b.terminated, b.truncated, b.disturbed):
                arr[pending] = False
            b.fall[pending] = 0
            self._pending[:] = False
        else:
            self._env.step(a, b.args())
        ended = b.terminated | b.truncated
        infos = self._infos(b, ended, self.num_envs)
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            if ended.any():
                self._reset_obs[ended] = b.obs[ended]
                b.obs[ended] = b.final_obs[ended]
                self._pending |= ended
                infos["episode_length"] = b.episode_length.astype(np.int64)
                infos["_episode_length"] = ended.copy()
                infos["episode_return"] = b.episode_return.copy()
                infos["_episode_return"] = ended.copy()
        else:
            self._final(infos, b, ended)
        return self._result(b, infos)

    def close_extras(self, **kwargs):
        self._env = None

    # -- EnvPool-style asynchronous API --------------------------------------------------
    def send(self, actions, env_ids=None):
        """Queues actions for ``env_ids`` (default: all) without waiting."""
        ids = self._all_ids if env_ids is None else np.asarray(env_ids)
        if ids.ndim != 1 or ids.dtype.kind not in "iu":
            raise ValueError(f"env_ids must be a 1-D integer array, got {ids!r}")
        ids = np.ascontiguousarray(ids, dtype=np.int64)
        a = check_actions(actions, len(ids), self.single_action_space.shape[0])
        self._env.send(a, ids)

    def recv(self):
        """Waits for the first ``batch_size`` finished environments: ``(obs, rewards,
        terminations, truncations, infos)`` with ``infos["env_id"]`` naming the rows (same-step
        autoreset, as the pool does)."""
        b = self._recv_buf
        self._env.recv(self._recv_ids, b.args())
        ended = b.terminated | b.truncated
        infos = self._infos(b, ended, len(self._recv_ids))
        infos["env_id"] = self._recv_ids.copy()
        self._final(infos, b, ended)
        return self._result(b, infos)

    # -- helpers -------------------------------------------------------------------------
    def _out(self, a: np.ndarray) -> np.ndarray:
        return a.copy() if self.copy else a

    def _result(self, b: _Buffers, infos: dict):
        return (self._out(b.obs), self._out(b.reward), self._out(b.terminated),
                self._out(b.truncated), infos)

    def _infos(self, b: _Buffers, ended: np.ndarray, rows: int) -> dict:
        every = np.ones(rows, np.bool_)
        terms = {name: b.reward_terms[:, k].copy() for k, name in enumerate(self.reward_term_names)}
        terms.update({"_" + name: every for name in self.reward_term_names})
        fall = np.array([FALL_REASONS[c] or None for c in b.fall], dtype=object)
        return {
            "reward_terms": terms,
            "_reward_terms": every,
            "fall_reason": fall,
            "_fall_reason": b.terminated.copy(),
            "disturbance_dv_b": b.dv_b.copy(),
            "_disturbance_dv_b": b.disturbed.copy(),
        }

    def _final(self, infos: dict, b: _Buffers, ended: np.ndarray):
        if not ended.any():
            return
        final_obs = np.full(len(ended), None, dtype=object)
        for i in np.flatnonzero(ended):
            final_obs[i] = b.final_obs[i].copy()
        infos["final_obs"] = final_obs
        infos["_final_obs"] = ended.copy()
        infos["final_info"] = {
            "episode_length": b.episode_length.astype(np.int64),
            "_episode_length": ended.copy(),
            "episode_return": b.episode_return.copy(),
            "_episode_return": ended.copy(),
            "fall_reason": infos["fall_reason"].copy(),
            "_fall_reason": b.terminated.copy(),
        }
        infos["_final_info"] = ended.copy()

    @property
    def global_transitions(self) -> int:
        """Transitions stepped so far (the disturbance curriculum's clock)."""
        return self._env.global_transitions

    def config_toml(self) -> str:
        """The full configuration the environments run with, as TOML."""
        return self._env.config_toml()
