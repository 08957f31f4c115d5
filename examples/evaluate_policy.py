"""Evaluates a trained policy from Python: one undisturbed run, one pushed run, a quick grid,
and the policy acting in a Python loop.

    python examples/evaluate_policy.py CHECKPOINT [--out DIR] [--episodes 2]

CHECKPOINT: a `locoref train` checkpoint, e.g. the reproduction's newest
reproduction/proposed-s0/checkpoints/iter_*.safetensors.
"""

import argparse

import numpy as np

import locoref


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("checkpoint")
    ap.add_argument("--out", default="results/python-eval")
    ap.add_argument("--episodes", type=int, default=2, help="episodes per grid cell")
    args = ap.parse_args()
    ctrl = locoref.Controller(args.checkpoint)
    run = ctrl.episode(vx=0.8, duration=10.0, seed=0)
    print(f"{run['controller']}: 10 s at 0.8 m/s: survived {run['survived']}, "
          f"forward speed {run['mean_forward_speed']:.3f} m/s, CoT {run['cost_of_transport']:.2f}")
    pushed = ctrl.episode(vx=0.8, duration=5.0, seed=0, push=[0.0, 3.0, 0.0])
    print(f"3 m/s leftward push after 1.2 s: survived {pushed['survived']}")
    summary = locoref.evaluate(args.checkpoint, out=args.out, grid="quick",
                               episodes=args.episodes, nominal=1)
    print(f"quick grid ({args.episodes} episodes per cell): "
          f"{summary['grid_survival_percent']:.2f} % survival; results in {args.out}")
    # the same policy in a Python loop over the vector env (evaluation-like: no training pushes)
    policy = locoref.Policy.load(args.checkpoint)
    env = locoref.VectorEnv(8, seed=0, overrides={"env.disturbance.enabled": False})
    obs, _ = env.reset(seed=0)
    falls = 0
    for _ in range(500):
        obs, _, terminated, _, _ = env.step(policy.act(obs))
        falls += int(terminated.sum())
    print(f"Python loop: 8 envs × 5 s under the policy, {falls} falls")


if __name__ == "__main__":
    main()
