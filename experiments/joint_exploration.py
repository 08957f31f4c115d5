"""How far the joint-space recipe's initial exploration moves a standing Go2 on our plant.

At the start of training the recipe's policy is (nearly) zero-mean Gaussian noise with std 1.0
on the 12 joint offsets (× 0.25 rad, a new draw every 20 ms). This script applies exactly that
to 64 environments of `configs/jointspace-short.toml` (training pushes and measurement noise
off, so the figures are the true state) for 3 s and reports the mean joint speed, the mean
planar base speed and the recipe's feet-air-time term per step (Σ (t_air − 0.5) over feet
that land, × weight 1.0 × 0.02 s: each landing after a short lift-off adds ≈ −0.01, so its size
counts lift-offs), for the shared plant and two variants: no joint damping or friction (the
source recipe's URDF joints) and the shared plant with Kp 50 (go2_mjx.xml's actuators).

    pip install ./python && python experiments/joint_exploration.py
"""

import numpy as np

import locoref

VARIANTS = {
    "shared plant (damping 2, frictionloss 0.2), Kp 20": [],
    "no joint damping or friction, Kp 20": [
        "physics.joint_damping=0.0",
        "physics.joint_frictionloss=0.0",
    ],
    "shared plant, Kp 50": ["env.joint.kp=50.0"],
}
ENVS, STEPS, SETTLE = 64, 150, 25


def measure(overrides):
    env = locoref.VectorEnv(
        ENVS,
        seed=1,
        config="configs/jointspace-short.toml",
        overrides=overrides + ["env.joint.push_interval=0.0", "env.noise.enabled=false"],
        driver="joint",
        threads=1,
    )
    env.reset(seed=1)
    rng = np.random.default_rng(0)
    qd, v, air, falls = [], [], [], 0
    for t in range(STEPS):
        a = rng.normal(size=(ENVS, 12)).astype(np.float32)
        obs, _, term, _, info = env.step(a)
        falls += int(term.sum())
        if t >= SETTLE:
            qd.append(np.abs(obs[:, 24:36] / 0.05).mean())
            v.append(np.linalg.norm(obs[:, 0:2] / 2.0, axis=1).mean())
            air.append(np.mean(info["reward_terms"]["feet_air_time"]))
    env.close()
    return np.mean(qd), np.mean(v), np.mean(air), falls


def main():
    print("| plant | mean joint speed (rad/s) | mean planar base speed (m/s) "
          "| feet-air-time term per step | falls |")
    print("|---|---:|---:|---:|---:|")
    for name, overrides in VARIANTS.items():
        qd, v, air, falls = measure(overrides)
        print(f"| {name} | {qd:.2f} | {v:.3f} | {air:.2e} | {falls} |")


if __name__ == "__main__":
    main()
