"""gymnasium ids of the locoref environments."""

from __future__ import annotations

import gymnasium as gym

ENV_IDS = {
    "locoref/Go2Structured-v0": "structured",
    "locoref/Go2Mpc-v0": "mpc",
    "locoref/Go2Joint-v0": "joint",
}


def register_envs() -> None:
    """Registers the single environments (and their vector entry point) with gymnasium."""
    for env_id, driver in ENV_IDS.items():
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point="locoref._single:Go2Env",
            vector_entry_point="locoref._vector:VectorEnv",
            kwargs={"driver": driver},
            disable_env_checker=False,
        )
