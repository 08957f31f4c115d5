"""A random-action rollout of the structured Go2 pool from Python, with episode statistics.

    python examples/random_rollout.py [--envs 16] [--steps 300] [--driver structured]
"""

import argparse

import numpy as np
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import locoref


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=16)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--driver", default="structured", choices=["structured", "mpc", "joint"])
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    env = RecordEpisodeStatistics(locoref.VectorEnv(args.envs, seed=args.seed, driver=args.driver))
    env.action_space.seed(args.seed)
    obs, _ = env.reset(seed=args.seed)
    falls, pushes = {}, 0
    for _ in range(args.steps):
        obs, reward, terminated, truncated, infos = env.step(0.3 * env.action_space.sample())
        pushes += int(infos["_disturbance_dv_b"].sum())
        for i in np.flatnonzero(terminated):
            falls[infos["fall_reason"][i]] = falls.get(infos["fall_reason"][i], 0) + 1
    seconds = args.steps * env.unwrapped.policy_dt
    print(f"{args.envs} envs × {args.steps} steps ({seconds:.1f} s each) of 0.3 × uniform random "
          f"{env.single_action_space.shape[0]}-D actions, driver {args.driver}")
    print(f"episodes ended: {len(env.return_queue)}, falls by criterion: {falls or 'none'}, "
          f"training pushes applied: {pushes}")
    if env.return_queue:
        print(f"mean episode return {np.mean(env.return_queue):.2f}, "
              f"mean length {np.mean(env.length_queue):.0f} steps")


if __name__ == "__main__":
    main()
