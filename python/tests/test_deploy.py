"""The deployable stack from Python, driving a world simulated by the ``mujoco`` package: only
the sensor readings and the joint commands cross between the two."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

import locoref
from locoref._deploy import PAPER_TO_MENAGERIE_LEG

GO2_XML = Path(__file__).resolve().parents[2] / "assets" / "go2" / "go2.xml"
# paper joint j = 3 * leg + k is MuJoCo joint 3 * PAPER_TO_MENAGERIE_LEG[leg] + k
PERM = np.array([3 * PAPER_TO_MENAGERIE_LEG[j // 3] + j % 3 for j in range(12)])


def standing_world():
    m = mujoco.MjModel.from_xml_path(str(GO2_XML))
    d = mujoco.MjData(m)
    d.qpos[3:7] = [1, 0, 0, 0]
    d.qpos[7:] = np.tile([0.0, 0.9, -1.8], 4)
    d.qpos[2] = 0.5
    mujoco.mj_kinematics(m, d)
    feet = [m.site(f"{leg}_foot").id for leg in ("FL", "FR", "RL", "RR")]
    lowest = min(d.site_xpos[i][2] for i in feet)
    d.qpos[2] += 0.024 - lowest  # sphere radius 0.022 + 2 mm
    mujoco.mj_forward(m, d)
    return m, d


def readings(m, d):
    s = lambda name: d.sensor(name).data.copy()  # noqa: E731
    legs = ("FL", "FR", "RL", "RR")
    q_mj = np.array([s(f"{l}_{k}_pos")[0] for l in legs for k in ("hip", "thigh", "calf")])
    qd_mj = np.array([s(f"{l}_{k}_vel")[0] for l in legs for k in ("hip", "thigh", "calf")])
    return dict(quat=s("imu_quat"), gyro=s("imu_gyro"), accel=s("imu_acc"),
                q=q_mj[PERM], qd=qd_mj[PERM])


def foot_forces(m, d):
    """The normal contact force on each foot (N, paper leg order FR, FL, HR, HL)."""
    feet = [m.geom(f"{leg}_foot").id for leg in ("FR", "FL", "RR", "RL")]
    f, c6 = np.zeros(4), np.zeros(6)
    for i in range(d.ncon):
        for k, g in enumerate(feet):
            if g in d.contact.geom[i]:
                mujoco.mj_contactForce(m, d, i, c6)
                f[k] += c6[0]
    return f


def drive(stack, m, d, seconds, command=(0.8, 0.0, 0.0), push=None, feet=False):
    speeds = []
    for k in range(int(round(seconds / m.opt.timestep))):
        t = k * m.opt.timestep
        if push is not None and abs(t - push[0]) < 0.5 * m.opt.timestep:
            rot = d.xquat[1]
            dv_w = np.zeros(3)
            mujoco.mju_rotVecQuat(dv_w, np.asarray(push[1], float), rot)
            d.qvel[:3] += dv_w
        r = readings(m, d)
        if feet:
            r["foot_force"] = foot_forces(m, d)
        cmd = stack.step(command=command, **r)
        assert cmd.controlled
        tau_paper = cmd.torques(d.qpos[7:][PERM], d.qvel[6:][PERM])
        ctrl = np.zeros(12)
        ctrl[PERM] = tau_paper
        d.ctrl[:] = ctrl  # the actuators clamp to their ranges
        mujoco.mj_step(m, d)
        if d.qpos[2] < 0.15:
            return False, float("nan")
        if t > 2.0:
            v_b = np.zeros(3)
            q_inv = np.zeros(4)
            mujoco.mju_negQuat(q_inv, d.qpos[3:7])
            mujoco.mju_rotVecQuat(v_b, d.qvel[:3], q_inv)
            speeds.append(v_b[0])
    return True, float(np.mean(speeds)) if speeds else float("nan")


@pytest.mark.parametrize("controller", ["backbone", "proposed", "proposed:robot"])
def test_the_stack_trots_a_mujoco_python_world_from_its_sensors(controller):
    stack = locoref.DeployStack(controller)
    # the robot policy's estimator reads the feet's contact sensors
    feet = controller == "proposed:robot"
    m, d = standing_world()
    ok, speed = drive(stack, m, d, 8.0, feet=feet)
    assert ok and abs(speed - 0.8) < 0.1, (ok, speed)
    est = stack.state
    assert abs(est["position_w"][2] - d.qpos[2]) < 0.02, (est, d.qpos[:3])
    stack.reset()
    m, d = standing_world()
    ok, _ = drive(stack, m, d, 4.0, push=(1.2, (0.0, 0.5, 0.0)), feet=feet)
    assert ok


def test_the_default_stack_is_the_robot_policy():
    assert locoref.DeployStack().controller == "proposed:robot"


def test_bad_readings_are_refused_or_damped():
    stack = locoref.DeployStack("backbone")
    m, d = standing_world()
    r = readings(m, d)
    with pytest.raises(ValueError, match="q must have 12 entries"):
        stack.step(**{**r, "q": r["q"][:11]})
    r["gyro"] = np.array([np.nan, 0.0, 0.0])
    cmd = stack.step(**r)
    assert not cmd.controlled and np.all(cmd.kp == 0) and np.all(cmd.tau_ff == 0)
    assert stack.rejected_steps == 1
    with pytest.raises(ValueError, match="mpc"):
        locoref.DeployStack("mpc")


def foot_forces(m, d):
    """The four feet's contact normal forces (N, paper leg order): the Go2's foot force sensors."""
    feet = [m.geom(f"{leg}_foot").id for leg in ("FL", "FR", "RL", "RR")]
    f_mj = np.zeros(4)
    wrench = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        for k, g in enumerate(feet):
            if g in (c.geom1, c.geom2):
                mujoco.mj_contactForce(m, d, i, wrench)
                f_mj[k] += abs(wrench[0])
    return f_mj[list(PAPER_TO_MENAGERIE_LEG)]


def test_foot_force_sensors_feed_the_estimator_and_bad_ones_are_refused():
    # the robot stack's estimator: a scheduled stance foot reading under 30 N is in the air
    stack = locoref.DeployStack("backbone", overrides=["env.estimator.contact_force_threshold=30"])
    m, d = standing_world()
    speeds = []
    for k in range(int(round(6.0 / m.opt.timestep))):
        cmd = stack.step(command=(0.8, 0.0, 0.0), foot_force=foot_forces(m, d), **readings(m, d))
        assert cmd.controlled
        ctrl = np.zeros(12)
        ctrl[PERM] = cmd.torques(d.qpos[7:][PERM], d.qvel[6:][PERM])
        d.ctrl[:] = ctrl
        mujoco.mj_step(m, d)
        assert d.qpos[2] > 0.15
        if k * m.opt.timestep > 2.0:
            speeds.append(d.qvel[0])
    assert abs(np.mean(speeds) - 0.8) < 0.1, np.mean(speeds)
    assert abs(stack.state["velocity_w"][0] - d.qvel[0]) < 0.2
    r = readings(m, d)
    with pytest.raises(ValueError, match="foot_force must have 4 entries"):
        stack.step(foot_force=[50.0, 50.0, 50.0], **r)
    bad = stack.step(foot_force=[50.0, np.nan, 50.0, 50.0], **r)
    assert not bad.controlled
