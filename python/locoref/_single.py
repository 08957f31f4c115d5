"""`locoref.Go2Env`: one controller-in-the-loop Go2 as a `gymnasium.Env`."""

from __future__ import annotations

import os
from typing import Optional

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _native
from ._config import Overrides, config_path, override_list, with_driver
from ._vector import FALL_REASONS, OBS_BOUND, _Buffers, check_actions


class Go2Env(gym.Env):
    """One Go2 environment: the structured 25-D action through the WBIC backbone (or the MPC
    driver, or the joint-space recipe's 12 joint offsets). No autoreset: after ``terminated``
    (a fall) or ``truncated`` (the time limit), call ``reset``. Episodes start at t = 0 (the
    pool's staggered start, ``env.random_initial_time``, is off unless overridden)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        *,
        driver: Optional[str] = "structured",
        config: Optional[str | os.PathLike] = None,
        overrides: Overrides = None,
        seed: int = 0,
    ):
        sets = ["env.random_initial_time=false"] + override_list(overrides)
        self._env = _native.VecEnv(1, int(seed), config_path(config), with_driver(sets, driver), 1, None)
        od, ad, bound = self._env.obs_dim, self._env.action_dim, self._env.action_bound
        self.observation_space = spaces.Box(-OBS_BOUND, OBS_BOUND, (od,), np.float32)
        self.action_space = spaces.Box(-bound, bound, (ad,), np.float32)
        self.reward_term_names = list(self._env.reward_term_names)
        self._buf = _Buffers(1, od, len(self.reward_term_names))
        self._ended = False

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset options are not supported, got keys {sorted(options)}")
        if seed is None:
            self._env.reset(self._buf.obs, None)
        else:
            self._env.reset(self._buf.obs, int(seed))
        self._ended = False
        return self._buf.obs[0].copy(), {}

    def step(self, action):
        a = check_actions(np.asarray(action)[None, ...] if np.ndim(action) == 1 else action, 1,
                          self.action_space.shape[0])
        if self._ended:
            raise RuntimeError("the episode has ended: call reset() before step()")
        b = self._buf
        self._env.step(a, b.args())
        terminated, truncated = bool(b.terminated[0]), bool(b.truncated[0])
        self._ended = terminated or truncated
        obs = (b.final_obs if self._ended else b.obs)[0].copy()
        info = {
            "reward_terms": {n: float(b.reward_terms[0, k]) for k, n in enumerate(self.reward_term_names)},
            "fall_reason": FALL_REASONS[b.fall[0]] or None,
            "disturbed": bool(b.disturbed[0]),
            "disturbance_dv_b": b.dv_b[0].copy(),
        }
        if self._ended:
            info["episode_length"] = int(b.episode_length[0])
            info["episode_return"] = float(b.episode_return[0])
        return obs, float(b.reward[0]), terminated, truncated, info
