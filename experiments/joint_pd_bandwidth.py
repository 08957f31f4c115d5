"""How well the joint-space recipe's PD (Kp 20, Kd 0.5) makes a Go2 leg follow a sinusoidal
target on our plant (assets/go2/go2.xml: Menagerie's joint damping 2, frictionloss 0.2,
armature 0.01) against the same leg without joint damping and friction (the source recipe's
Isaac Gym URDF joints). Base in the air, gravity off; thigh and calf targets 0.25 rad sine;
prints the thigh's amplitude ratio (actual / target) per frequency; the last column is our
plant with the stiffer PD that Menagerie's MJX variant of the same model (go2_mjx.xml: the same
damping 2, position actuators Kp 50, Kd 0.5) pairs with it.

    pip install mujoco==3.17.0 numpy && python experiments/joint_pd_bandwidth.py
"""

from pathlib import Path

import mujoco
import numpy as np

XML = Path(__file__).resolve().parents[1] / "assets" / "go2" / "go2.xml"
# default stance in MuJoCo's leg order (FL, FR, RL, RR): hip ±0.1, thigh 0.8/1.0, calf -1.5
Q0 = np.array([0.1, 0.8, -1.5, -0.1, 0.8, -1.5, 0.1, 1.0, -1.5, -0.1, 1.0, -1.5])
LIMITS = np.array([23.7, 23.7, 45.43] * 4)


def amplitude_ratio(m, d, f, damping, frictionloss, kp=20.0, kd=0.5, a=0.25):
    m.dof_damping[6:] = damping
    m.dof_frictionloss[6:] = frictionloss
    mujoco.mj_resetData(m, d)
    d.qpos[2] = 1.0
    d.qpos[7:] = Q0
    mujoco.mj_forward(m, d)
    dt = m.opt.timestep
    xs = []
    for k in range(int(4.0 / dt)):
        t = k * dt
        target = Q0.copy()
        target[1] += a * np.sin(2 * np.pi * f * t)
        target[2] += a * np.sin(2 * np.pi * f * t)
        d.ctrl[:] = np.clip(kp * (target - d.qpos[7:]) - kd * d.qvel[6:], -LIMITS, LIMITS)
        mujoco.mj_step(m, d)
        if t > 2.0:
            xs.append(d.qpos[7 + 1] - Q0[1])
    return (max(xs) - min(xs)) / 2 / a


def main():
    m = mujoco.MjModel.from_xml_path(str(XML))
    m.opt.gravity[:] = 0
    d = mujoco.MjData(m)
    print("| target frequency | our plant (damping 2, frictionloss 0.2) | damping 0.1 | no damping or friction "
          "| our plant, Kp 50 / Kd 0.5 (go2_mjx.xml's actuators) |")
    print("|---:|---:|---:|---:|---:|")
    for f in (1.0, 2.0, 3.0, 5.0):
        r = [amplitude_ratio(m, d, f, *p) for p in ((2.0, 0.2), (0.1, 0.2), (0.0, 0.0))]
        r.append(amplitude_ratio(m, d, f, 2.0, 0.2, kp=50.0))
        print(f"| {f:.0f} Hz | {r[0]:.2f} | {r[1]:.2f} | {r[2]:.2f} | {r[3]:.2f} |")


if __name__ == "__main__":
    main()
