//! State, dynamics snapshot, command and reference types shared by the backbone's layers.
//!
//! Generalized velocities follow MuJoCo's free-joint convention, re-ordered to the paper's legs:
//! `[v_w (3, base-origin linear velocity, world), ω_b (3, body frame), q̇_j (12)]`, joints per leg
//! `[abduction, hip, knee]`, legs FR, FL, HR, HL.

use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector2, Vector3};

/// Number of generalized velocities of the floating-base quadruped (6 + 12).
pub const NV: usize = 18;
/// Number of actuated joints.
pub const NJ: usize = 12;
/// Number of legs.
pub const NLEGS: usize = 4;

/// Generalized-velocity-sized vector.
pub type VecV = SVector<f64, NV>;
/// Generalized mass-matrix-sized matrix.
pub type MatV = SMatrix<f64, NV, NV>;
/// A 3-row Jacobian with respect to the generalized velocities.
pub type Jac3 = SMatrix<f64, 3, NV>;

/// Magnitude of gravitational acceleration in the Go2 model, `opt.gravity` (m/s²).
pub const GRAVITY: f64 = 9.81;

/// What a Go2 measures every tick: the base IMU and the joint encoders (paper leg order).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorReadings {
    /// IMU orientation (its on-board fusion), body-to-world.
    pub imu_quat_wb: UnitQuaternion<f64>,
    /// Gyroscope: base angular velocity, body frame (rad/s).
    pub gyro_b: Vector3<f64>,
    /// Accelerometer: specific force a − g, body frame (m/s²; +9.81 along body z at rest).
    pub accel_b: Vector3<f64>,
    /// Joint encoder positions (rad).
    pub q: [f64; NJ],
    /// Joint encoder velocities (rad/s).
    pub qd: [f64; NJ],
    /// Foot contact force sensors, paper leg order (N; the Go2's `LowState.foot_force`),
    /// `None` where the robot or the simulation does not report them.
    pub foot_force: Option<[f64; NLEGS]>,
}

impl Default for SensorReadings {
    fn default() -> Self {
        Self {
            imu_quat_wb: UnitQuaternion::identity(),
            gyro_b: Vector3::zeros(),
            accel_b: Vector3::new(0.0, 0.0, crate::types::GRAVITY),
            q: [0.0; NJ],
            qd: [0.0; NJ],
            foot_force: None,
        }
    }
}

impl SensorReadings {
    /// Whether every reading is finite.
    pub fn is_finite(&self) -> bool {
        let q = self.imu_quat_wb.quaternion();
        [q.w, q.i, q.j, q.k].iter().all(|v| v.is_finite())
            && self
                .gyro_b
                .iter()
                .chain(self.accel_b.iter())
                .all(|v| v.is_finite())
            && self.q.iter().chain(self.qd.iter()).all(|v| v.is_finite())
            && self
                .foot_force
                .is_none_or(|f| f.iter().all(|v| v.is_finite()))
    }
}

/// Measured (or estimated, possibly noisy) robot state fed back to the controller every tick.
#[derive(Debug, Clone, PartialEq)]
pub struct RobotState {
    /// Base-origin position, world frame (m).
    pub pos_w: Vector3<f64>,
    /// Base orientation, body-to-world.
    pub quat_wb: UnitQuaternion<f64>,
    /// Base-origin linear velocity, world frame (m/s).
    pub vel_w: Vector3<f64>,
    /// Base angular velocity, body frame (rad/s).
    pub omega_b: Vector3<f64>,
    /// Joint positions, paper leg order, `[abduction, hip, knee]` per leg (rad).
    pub q: [f64; NJ],
    /// Joint velocities, same order (rad/s).
    pub qd: [f64; NJ],
}

impl Default for RobotState {
    fn default() -> Self {
        Self {
            pos_w: Vector3::zeros(),
            quat_wb: UnitQuaternion::identity(),
            vel_w: Vector3::zeros(),
            omega_b: Vector3::zeros(),
            q: [0.0; NJ],
            qd: [0.0; NJ],
        }
    }
}

impl RobotState {
    /// Generalized velocity q̇ = [v_w, ω_b, q̇_j].
    pub fn generalized_velocity(&self) -> VecV {
        let mut v = VecV::zeros();
        v.fixed_rows_mut::<3>(0).copy_from(&self.vel_w);
        v.fixed_rows_mut::<3>(3).copy_from(&self.omega_b);
        for j in 0..NJ {
            v[6 + j] = self.qd[j];
        }
        v
    }

    /// Roll, pitch, yaw (rad) of the base (ZYX Euler angles).
    pub fn rpy(&self) -> Vector3<f64> {
        let (r, p, y) = self.quat_wb.euler_angles();
        Vector3::new(r, p, y)
    }
}

/// Dynamics quantities at the measured state (paper eq. 7–8), evaluated by the simulator layer.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamicsSnapshot {
    /// Joint-space mass matrix M(q).
    pub mass_matrix: MatV,
    /// Bias forces h(q, q̇): Coriolis, centrifugal and gravity (MuJoCo's `qfrc_bias`), plus the
    /// model's viscous joint damping D q̇ so that the feed-forward torque compensates it.
    pub bias: VecV,
    /// Foot (sphere-centre) positions, world frame.
    pub foot_pos_w: [Vector3<f64>; NLEGS],
    /// Translational Jacobians of the foot centres (world-frame velocity per q̇).
    pub foot_jac: [Jac3; NLEGS],
    /// J̇ q̇ of the foot centres, world frame.
    pub foot_jdot_qdot: [Vector3<f64>; NLEGS],
    /// Rotational Jacobians of the calves (the foot spheres' bodies; world-frame angular
    /// velocity per q̇): how a stance foot rolls.
    pub calf_rot_jac: [Jac3; NLEGS],
}

impl Default for DynamicsSnapshot {
    fn default() -> Self {
        Self {
            mass_matrix: MatV::identity(),
            bias: VecV::zeros(),
            foot_pos_w: [Vector3::zeros(); NLEGS],
            foot_jac: [Jac3::zeros(); NLEGS],
            foot_jdot_qdot: [Vector3::zeros(); NLEGS],
            calf_rot_jac: [Jac3::zeros(); NLEGS],
        }
    }
}

/// External locomotion command (the user's or the episode's), body frame.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct Command {
    /// Forward velocity command v_x (m/s), body frame.
    pub vx: f64,
    /// Lateral velocity command v_y (m/s), body frame.
    pub vy: f64,
    /// Yaw-rate command ψ̇ (rad/s).
    pub yaw_rate: f64,
}

/// The policy's structured references (paper Table I, decoded to physical units).
///
/// Frames: velocity residuals are in the body frame (they modify the body-frame command);
/// stance forces and foothold residuals are in the yaw-aligned heading frame `_h` (world frame
/// rotated by the measured base yaw about z; equal to the world frame at zero yaw), so that a
/// policy's output means the same thing whatever the robot's heading.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct References {
    /// Body v_x, v_y residual added to the command (m/s), body frame.
    pub vel_residual_b: Vector2<f64>,
    /// Yaw-rate residual added to the command (rad/s).
    pub yaw_rate_residual: f64,
    /// Desired reaction force per leg (N), heading frame; applied to stance legs only.
    pub stance_force_h: [Vector3<f64>; NLEGS],
    /// Planar foothold residual Δp per leg (m), heading frame; added after the Raibert clip.
    pub foothold_residual_h: [Vector2<f64>; NLEGS],
    /// Body-height residual added to the nominal 0.32 m (m).
    pub height_residual: f64,
    /// Gait phase increment δθ per 2 ms tick.
    pub phase_increment: f64,
}

impl References {
    /// The neutral references a zero policy action decodes to: "the backbone".
    pub fn neutral(neutral_fz: f64, nominal_phase_increment: f64) -> Self {
        Self {
            vel_residual_b: Vector2::zeros(),
            yaw_rate_residual: 0.0,
            stance_force_h: [Vector3::new(0.0, 0.0, neutral_fz); NLEGS],
            foothold_residual_h: [Vector2::zeros(); NLEGS],
            height_residual: 0.0,
            phase_increment: nominal_phase_increment,
        }
    }
}

impl Default for References {
    fn default() -> Self {
        Self::neutral(125.0, 0.005)
    }
}
