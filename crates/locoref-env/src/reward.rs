//! The training reward (paper eq. 2, Table III): R = Σ wᵢ exp(−pᵢ), −10 on a fall.
//!
//! Readings of Table III (its absolute-value bars were lost in the paper's text) under lateral
//! and yaw commands, chosen to be consistent with the command:
//! - velocities are expressed in the commanded-heading frame (world rotated by the integrated
//!   yaw command ψ_c); v_x is compared with the commanded v_x, v_y with the commanded v_y;
//! - y_b^w is the lateral offset of the base from the commanded path (the planar motion the
//!   command integrates to from the episode's start pose), in the commanded-heading frame;
//! - the angular-velocity term penalizes ω minus the commanded yaw rate (world frame);
//! - q_0, the neutral orientation, is the yaw-only rotation at the measured yaw, so the
//!   orientation term penalizes roll and pitch, not heading (heading is the path's job);
//! - z^ref is the nominal 0.32 m (not including the policy's height residual);
//! - the linear acceleration is the finite difference of the world velocity over one policy step.

use crate::action::{ACTION_DIM, FZ_CHANNELS, PHASE_CHANNEL};
use nalgebra::{UnitQuaternion, Vector3};

/// Number of reward terms.
pub const N_TERMS: usize = 10;
/// Term names in Table III order.
pub const TERM_NAMES: [&str; N_TERMS] = [
    "v_x",
    "straightness",
    "v_z",
    "linear_acceleration",
    "height",
    "angular_velocity",
    "orientation",
    "action_variation",
    "phase_progression",
    "action_magnitude",
];
/// Term weights wᵢ in Table III order.
pub const WEIGHTS: [f64; N_TERMS] = [0.25, 0.15, 0.10, 0.025, 0.35, 0.025, 0.15, 0.10, 0.05, 0.05];

/// What the reward needs about one policy step (true state, not the noisy measurement).
#[derive(Debug, Clone, PartialEq)]
pub struct RewardInputs {
    /// Base velocity, world frame (m/s).
    pub vel_w: Vector3<f64>,
    /// Base velocity one policy step earlier, world frame (m/s).
    pub prev_vel_w: Vector3<f64>,
    /// Policy step duration (s).
    pub dt: f64,
    /// Base angular velocity, world frame (rad/s).
    pub omega_w: Vector3<f64>,
    /// Base orientation.
    pub quat_wb: UnitQuaternion<f64>,
    /// Base height (m).
    pub z: f64,
    /// Reference height z^ref (m).
    pub z_ref: f64,
    /// Commanded heading ψ_c (rad).
    pub heading_cmd: f64,
    /// Lateral offset of the base from the commanded path, heading frame (m).
    pub path_offset_y: f64,
    /// Commanded forward, lateral velocity (m/s) and yaw rate (rad/s).
    pub cmd: [f64; 3],
    /// This step's clipped action.
    pub action: [f64; ACTION_DIM],
    /// The previous step's clipped action.
    pub prev_action: [f64; ACTION_DIM],
}

/// Penalties pᵢ in Table III order.
pub fn penalties(r: &RewardInputs) -> [f64; N_TERMS] {
    let heading = UnitQuaternion::from_euler_angles(0.0, 0.0, r.heading_cmd);
    let v_h = heading.inverse() * r.vel_w;
    let acc = (r.vel_w - r.prev_vel_w) / r.dt;
    let omega_err = r.omega_w - Vector3::new(0.0, 0.0, r.cmd[2]);
    let yaw = r.quat_wb.euler_angles().2;
    let q0 = UnitQuaternion::from_euler_angles(0.0, 0.0, yaw);
    let dot = r.quat_wb.coords.dot(&q0.coords).abs().min(1.0);
    let dvar: f64 = r
        .action
        .iter()
        .zip(&r.prev_action)
        .map(|(a, b)| (a - b) * (a - b))
        .sum();
    let mag: f64 = (0..PHASE_CHANNEL)
        .filter(|i| !FZ_CHANNELS.contains(i))
        .map(|i| r.action[i] * r.action[i])
        .sum();
    [
        3.0 * (v_h.x - r.cmd[0]).abs(),
        5.0 * r.path_offset_y.abs() + 3.0 * (v_h.y - r.cmd[1]).abs(),
        3.0 * r.vel_w.z.abs(),
        acc.norm_squared(),
        20.0 * (r.z - r.z_ref).abs(),
        omega_err.norm_squared(),
        50.0 * (1.0 - dot),
        3.0 * dvar,
        (r.action[PHASE_CHANNEL] + 1.0).max(0.0),
        mag,
    ]
}

/// The healthy-state reward Σ wᵢ exp(−pᵢ); also returns the weighted terms.
pub fn reward(r: &RewardInputs) -> (f64, [f64; N_TERMS]) {
    let p = penalties(r);
    let mut terms = [0.0; N_TERMS];
    for i in 0..N_TERMS {
        terms[i] = WEIGHTS[i] * (-p[i]).exp();
    }
    (terms.iter().sum(), terms)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn base() -> RewardInputs {
        RewardInputs {
            vel_w: Vector3::new(0.8, 0.0, 0.0),
            prev_vel_w: Vector3::new(0.8, 0.0, 0.0),
            dt: 0.01,
            omega_w: Vector3::zeros(),
            quat_wb: UnitQuaternion::identity(),
            z: 0.32,
            z_ref: 0.32,
            heading_cmd: 0.0,
            path_offset_y: 0.0,
            cmd: [0.8, 0.0, 0.0],
            action: [0.0; ACTION_DIM],
            prev_action: [0.0; ACTION_DIM],
        }
    }

    fn close(a: f64, b: f64) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }

    #[test]
    fn perfect_tracking_with_zero_action_gets_all_weights_but_the_phase_term() {
        let (r, terms) = reward(&base());
        // a_θ = 0 ⇒ p = 1 for the phase term; everything else is exactly zero penalty.
        for i in 0..N_TERMS {
            let want = if i == 8 {
                WEIGHTS[i] * (-1.0f64).exp()
            } else {
                WEIGHTS[i]
            };
            close(terms[i], want);
        }
        close(r, 1.25 - 0.05 + 0.05 * (-1.0f64).exp());
    }

    #[test]
    fn each_term_at_a_hand_built_state() {
        let mut s = base();
        s.vel_w = Vector3::new(0.6, 0.1, -0.2);
        s.prev_vel_w = Vector3::new(0.5, 0.1, -0.2);
        s.omega_w = Vector3::new(0.3, 0.0, 0.4);
        s.cmd = [0.8, 0.0, 0.2];
        s.quat_wb = UnitQuaternion::from_euler_angles(0.2, 0.0, 0.5);
        s.z = 0.30;
        s.path_offset_y = -0.04;
        s.action[0] = 0.5;
        s.action[5] = 0.9; // f_z: not in the magnitude set
        s.action[24] = -0.5;
        s.prev_action[0] = 0.1;
        let p = penalties(&s);
        // Heading 0: v_h = v_w.
        close(p[0], 3.0 * 0.2);
        close(p[1], 5.0 * 0.04 + 3.0 * 0.1);
        close(p[2], 3.0 * 0.2);
        close(p[3], (0.1f64 / 0.01).powi(2));
        close(p[4], 20.0 * 0.02);
        close(p[5], 0.3 * 0.3 + 0.2 * 0.2);
        close(p[6], 50.0 * (1.0 - (0.1f64).cos()));
        close(p[7], 3.0 * (0.4 * 0.4 + 0.9 * 0.9 + 0.5 * 0.5));
        close(p[8], 0.5);
        close(p[9], 0.25);
    }

    #[test]
    fn velocities_are_measured_in_the_commanded_heading() {
        let mut s = base();
        let psi = 1.0f64;
        s.heading_cmd = psi;
        s.vel_w = Vector3::new(0.8 * psi.cos(), 0.8 * psi.sin(), 0.0);
        s.prev_vel_w = s.vel_w;
        s.quat_wb = UnitQuaternion::from_euler_angles(0.0, 0.0, psi);
        let p = penalties(&s);
        assert!(
            p[0].abs() < 1e-12 && p[1].abs() < 1e-12 && p[6].abs() < 1e-12,
            "{p:?}"
        );
    }
}
