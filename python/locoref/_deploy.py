"""The deployable 500 Hz controller: IMU and joint-encoder readings in, joint commands out."""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Optional, Sequence, Union

import numpy as np

from . import _native
from ._config import Overrides, config_path, override_list
from ._control import _controller_arg

PathLike = Union[str, os.PathLike]

#: The MuJoCo Menagerie leg (FL, FR, RL, RR) of each paper leg (FR, FL, HR, HL); the Go2 SDK
#: numbers its motors in the paper's order (FR_0 .. RL_2).
PAPER_TO_MENAGERIE_LEG = (1, 0, 3, 2)


@dataclass
class JointCommand:
    """One tick's motor command, paper joint order (FR, FL, HR, HL × abduction, hip, knee):
    the motor applies ``tau = tau_ff + kp * (q_des - q) + kd * (qd_des - qd)``."""

    tau_ff: np.ndarray
    q_des: np.ndarray
    qd_des: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    #: False when the readings were rejected (non-finite) and this is the damping command.
    controlled: bool

    def torques(self, q: Sequence[float], qd: Sequence[float]) -> np.ndarray:
        """The torques the motors apply at joint positions ``q`` and velocities ``qd``."""
        return self.tau_ff + self.kp * (self.q_des - np.asarray(q)) + self.kd * (
            self.qd_des - np.asarray(qd))


class DeployStack:
    """The controller as it would run on a Go2: state estimator, gait scheduler, footstep
    planner, WBIC and (for a policy) the learned supervisor at 100 Hz. The default,
    ``"proposed:robot"``, is the shipped policy made for running from sensors (seed 0
    fine-tuned with this estimator in the loop, payloads, friction, latency, motors and
    pushes randomized); ``"proposed"`` is the paper-world seed 0 (trained on noisy true
    state), ``"backbone"`` the model-based controller alone. ``step`` is called every 2 ms
    with the sensor readings; nothing of a simulator is read."""

    def __init__(self, controller: PathLike = "proposed:robot", *, config: Optional[PathLike] = None,
                 overrides: Overrides = None):
        c = _controller_arg(controller)
        self.controller = c
        self._native = _native.NativeDeployStack(c, config_path(config), override_list(overrides))

    def step(self, *, quat: Sequence[float], gyro: Sequence[float], accel: Sequence[float],
             q: Sequence[float], qd: Sequence[float],
             command: Sequence[float] = (0.8, 0.0, 0.0),
             foot_force: Optional[Sequence[float]] = None) -> JointCommand:
        """One tick. ``quat``: IMU orientation (w, x, y, z), body to world; ``gyro`` (rad/s)
        and ``accel`` (specific force, m/s², +9.81 along body z at rest) in the body frame;
        ``q``, ``qd``: 12 joint encoder readings, paper order; ``command``: (vx, vy, yaw rate);
        ``foot_force``: the four feet's contact forces (N, paper leg order), if measured: with
        ``env.estimator.contact_force_threshold`` set, a foot reading less is not trusted to
        stand."""
        as_list = lambda name, v: [float(x) for x in np.asarray(v, dtype=float).ravel()]  # noqa: E731
        tau_ff, q_des, qd_des, kp, kd, ok = self._native.step(
            as_list("quat", quat), as_list("gyro", gyro), as_list("accel", accel),
            as_list("q", q), as_list("qd", qd), as_list("command", command),
            None if foot_force is None else as_list("foot_force", foot_force))
        return JointCommand(np.array(tau_ff), np.array(q_des), np.array(qd_des), np.array(kp),
                            np.array(kd), bool(ok))

    def reset(self) -> None:
        """Starts over: gait phase 0; the estimator restarts from the next readings."""
        self._native.reset()

    @property
    def state(self) -> dict:
        """The estimated base state: position_w, velocity_w, quat_wb (w, x, y, z), omega_b."""
        p, v, quat, w = self._native.state
        return {"position_w": np.array(p), "velocity_w": np.array(v),
                "quat_wb": np.array(quat), "omega_b": np.array(w)}

    @property
    def rejected_steps(self) -> int:
        """Steps whose readings were rejected since construction."""
        return self._native.rejected_steps

    def __repr__(self) -> str:
        return f"DeployStack({self.controller!r})"
