"""Stable-Baselines3's PPO (sbx, the JAX implementation) on the locoref pool, with the paper's
hyper-parameters — an outside check of `locoref train`'s PPO.

    pip install ./python sbx-rl
    python examples/sbx_ppo.py --out runs/sbx-s0 --transitions 1310720 --seed 0

The adapter `LocorefVecEnv` presents `locoref.VectorEnv` (same-step autoreset) through SB3's
`VecEnv` interface: `dones = terminated | truncated`, `infos[i]["terminal_observation"]` and
`infos[i]["TimeLimit.truncated"]` for ended episodes, so SB3 bootstraps truncations as the
paper's recipe does. `VecNormalize` normalizes observations (clip 10) and rewards (the
discounted return's running std, γ = 0.995), as configs/paper.toml's `sb3` recipe does.
Differences that remain (documented in docs/results/sbx-vs-locoref): sbx has no [0.05, 0.30]
bound on the policy std (it starts at 0.30 here and is free), and its networks are flax's.

Writes `metrics.jsonl` (one row per PPO iteration: transitions, mean reward per step, falls per
1000 transitions, mean episode length of the episodes that ended) in the layout of
`locoref train`'s metrics for the keys both have, so `examples/compare_sbx.py` can put them side
by side.
"""

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env import VecEnv, VecNormalize

import locoref


class LocorefVecEnv(VecEnv):
    """SB3 `VecEnv` over `locoref.VectorEnv` (same-step autoreset, the pool's own)."""

    def __init__(self, num_envs, *, seed=0, threads=0, overrides=None, config=None):
        self.env = locoref.VectorEnv(num_envs, seed=seed, threads=threads, overrides=overrides,
                                     config=config)
        self.render_mode = None
        super().__init__(num_envs, self.env.single_observation_space,
                         self.env.single_action_space)
        self._seed = seed
        self._actions = None
        self.falls = 0
        self.transitions = 0
        self.ended_lengths = []

    def reset(self):
        obs, _ = self.env.reset(seed=self._seed)
        return obs

    def step_async(self, actions):
        self._actions = np.clip(actions, -1.0, 1.0).astype(np.float32)

    def step_wait(self):
        obs, rew, term, trunc, infos = self.env.step(self._actions)
        dones = term | trunc
        self.falls += int(term.sum())
        self.transitions += self.num_envs
        out = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            out[i]["terminal_observation"] = infos["final_obs"][i]
            out[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            self.ended_lengths.append(int(infos["final_info"]["episode_length"][i]))
        return obs, rew.astype(np.float32), dones, out

    def close(self):
        self.env.close()

    def get_attr(self, attr_name, indices=None):
        return [getattr(self, attr_name)] * len(self._indices(indices))

    def set_attr(self, attr_name, value, indices=None):
        setattr(self, attr_name, value)

    def env_method(self, method_name, *args, indices=None, **kwargs):
        raise NotImplementedError("locoref environments have no per-env methods")

    def env_is_wrapped(self, wrapper_class, indices=None):
        return [False] * len(self._indices(indices))

    def seed(self, seed=None):
        self._seed = 0 if seed is None else int(seed)
        return [self._seed] * self.num_envs

    def _indices(self, indices):
        if indices is None:
            return range(self.num_envs)
        return [indices] if isinstance(indices, int) else indices


class Metrics(BaseCallback):
    """One metrics.jsonl row per rollout (PPO iteration)."""

    def __init__(self, venv: LocorefVecEnv, path: Path):
        super().__init__()
        self.venv, self.path = venv, path
        self.rewards, self.t0, self.it = [], time.time(), 0
        self.falls0 = 0

    def _on_step(self):
        # raw (unnormalized) rewards of the step
        self.rewards.append(float(np.mean(self.training_env.get_original_reward())))
        return True

    def _on_rollout_end(self):
        self.it += 1
        v = self.venv
        row = {
            "iteration": self.it,
            "transitions": v.transitions,
            "mean_reward": float(np.mean(self.rewards)) if self.rewards else None,
            "falls_per_1000_transitions": 1000.0 * (v.falls - self.falls0) / max(1, len(self.rewards) * v.num_envs),
            "episodes": len(v.ended_lengths),
            "mean_episode_length": float(np.mean(v.ended_lengths)) if v.ended_lengths else None,
            "wall_seconds": time.time() - self.t0,
        }
        self.falls0 = v.falls
        self.rewards, v.ended_lengths = [], []
        with self.path.open("a") as f:
            f.write(json.dumps(row) + "\n")
        print(f"it {row['iteration']:4d}  transitions {row['transitions']:9d}  reward "
              f"{row['mean_reward']:.4f}  falls/1k {row['falls_per_1000_transitions']:.3f}  "
              f"episodes {row['episodes']}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--transitions", type=int, default=1310720)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--envs", type=int, default=256)
    ap.add_argument("--threads", type=int, default=0)
    args = ap.parse_args()
    import jax.numpy as jnp
    from sbx import PPO

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.jsonl").write_text("")
    raw = LocorefVecEnv(args.envs, seed=args.seed, threads=args.threads)
    venv = VecNormalize(raw, norm_obs=True, norm_reward=True, clip_obs=10.0, clip_reward=10.0,
                        gamma=0.995)
    model = PPO(
        "MlpPolicy", venv, learning_rate=1e-5, n_steps=512, batch_size=1024, n_epochs=10,
        gamma=0.995, gae_lambda=0.97, clip_range=0.1, clip_range_vf=0.2, ent_coef=0.05,
        vf_coef=0.5, max_grad_norm=0.1, target_kl=0.01, seed=args.seed,
        policy_kwargs=dict(net_arch=dict(pi=[256, 128], vf=[256, 128]), activation_fn=jnp.tanh,
                           ortho_init=True, log_std_init=math.log(0.3)),
    )
    model.learn(total_timesteps=args.transitions, callback=Metrics(raw, out / "metrics.jsonl"))
    model.save(out / "sbx_ppo")


if __name__ == "__main__":
    main()
