//! The joint-space RL baseline's interface (paper Sec. III-C): a 50 Hz policy outputs 12
//! joint-position offsets about the recipe's default stance (× 0.25 rad), tracked by joint PD
//! (Kp 20, Kd 0.5) at every 2 ms physics step; the recipe's 48-D observation and its reward
//! terms (legged_gym / unitree_rl_gym's Go2 configuration). The numbers and their origin are
//! tabulated in `docs/jointspace.md`.

use crate::config::{JointConfig, JointRewardScales};
use locoref_control::types::{RobotState, NJ};
use locoref_model::constants::TORQUE_LIMITS;
use locoref_model::LegContacts;
use nalgebra::Vector3;

/// Observation dimension of the joint-space recipe.
pub const JOINT_OBS_DIM: usize = 48;
/// Action dimension: one position offset per joint (paper joint order).
pub const JOINT_ACTION_DIM: usize = 12;
/// Names of the observation blocks with their start index and length (legged_gym order).
pub const JOINT_OBS_LAYOUT: [(&str, usize, usize); 7] = [
    ("base_lin_vel_b_scaled", 0, 3),
    ("base_ang_vel_b_scaled", 3, 3),
    ("projected_gravity_b", 6, 3),
    ("commands_scaled", 9, 3),
    ("dof_pos_minus_default_scaled", 12, 12),
    ("dof_vel_scaled", 24, 12),
    ("last_actions", 36, 12),
];
/// Number of reward terms.
pub const JOINT_N_TERMS: usize = 15;
/// Reward term names, in [`JointRewardScales`] order.
pub const JOINT_TERM_NAMES: [&str; JOINT_N_TERMS] = [
    "tracking_lin_vel",
    "tracking_ang_vel",
    "lin_vel_z",
    "ang_vel_xy",
    "orientation",
    "torques",
    "dof_vel",
    "dof_acc",
    "base_height",
    "feet_air_time",
    "collision",
    "action_rate",
    "stand_still",
    "dof_pos_limits",
    "termination",
];

impl JointRewardScales {
    /// The weights in [`JOINT_TERM_NAMES`] order.
    pub fn as_array(&self) -> [f64; JOINT_N_TERMS] {
        [
            self.tracking_lin_vel,
            self.tracking_ang_vel,
            self.lin_vel_z,
            self.ang_vel_xy,
            self.orientation,
            self.torques,
            self.dof_vel,
            self.dof_acc,
            self.base_height,
            self.feet_air_time,
            self.collision,
            self.action_rate,
            self.stand_still,
            self.dof_pos_limits,
            self.termination,
        ]
    }
}

impl JointConfig {
    /// Default joint angles in paper joint order (12).
    pub fn default_q(&self) -> [f64; NJ] {
        let mut q = [0.0; NJ];
        for leg in 0..4 {
            q[3 * leg..3 * leg + 3].copy_from_slice(&self.default_angles[leg]);
        }
        q
    }

    /// Soft position limits: `soft_dof_pos_limit` of each range about its midpoint.
    pub fn soft_limits(&self, range: &[[f64; 2]; NJ]) -> [[f64; 2]; NJ] {
        let mut out = [[0.0; 2]; NJ];
        for j in 0..NJ {
            let [lo, hi] = range[j];
            let (m, r) = (0.5 * (lo + hi), hi - lo);
            out[j] = [
                m - 0.5 * r * self.soft_dof_pos_limit,
                m + 0.5 * r * self.soft_dof_pos_limit,
            ];
        }
        out
    }
}

/// Clips a raw policy output to ±`clip_actions` (the recipe's `clip_actions`); `None` names
/// the first non-finite channel.
pub fn clip_actions(raw: &[f32], clip: f64, out: &mut [f64; NJ]) -> Result<(), (usize, f32)> {
    debug_assert_eq!(raw.len(), NJ);
    for (j, (&a, o)) in raw.iter().zip(out.iter_mut()).enumerate() {
        if !a.is_finite() {
            return Err((j, a));
        }
        *o = (a as f64).clamp(-clip, clip);
    }
    Ok(())
}

/// Joint PD torques toward `default + action_scale · action`, clamped to the actuator limits:
/// τ = Kp (q_target − q) − Kd q̇.
pub fn pd_torques(
    cfg: &JointConfig,
    default_q: &[f64; NJ],
    actions: &[f64; NJ],
    q: &[f64; NJ],
    qd: &[f64; NJ],
) -> [f64; NJ] {
    let mut tau = [0.0; NJ];
    for j in 0..NJ {
        let target = default_q[j] + cfg.action_scale * actions[j];
        let t = cfg.kp * (target - q[j]) - cfg.kd * qd[j];
        let lim = TORQUE_LIMITS[j % 3];
        tau[j] = t.clamp(-lim, lim);
    }
    tau
}

/// Wraps an angle into (−π, π].
pub fn wrap_to_pi(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut x = (a + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    if x <= -std::f64::consts::PI {
        x += two_pi;
    }
    x
}

/// Writes the recipe's observation (unclipped values are clipped to ±`clip_observations`)
/// for the (noisy) measured state `s`, commands (v_x, v_y, ω_z) and the last clipped actions.
pub fn write_observation(
    cfg: &JointConfig,
    default_q: &[f64; NJ],
    s: &RobotState,
    commands: &[f64; 3],
    actions: &[f64; NJ],
    out: &mut [f32],
) {
    debug_assert_eq!(out.len(), JOINT_OBS_DIM);
    let q_bw = s.quat_wb.inverse();
    let v_b = q_bw * s.vel_w;
    let g_b = q_bw * Vector3::new(0.0, 0.0, -1.0);
    let c = cfg.clip_observations;
    let mut put = |i: usize, v: f64| out[i] = v.clamp(-c, c) as f32;
    for k in 0..3 {
        put(k, v_b[k] * cfg.scale_lin_vel);
        put(3 + k, s.omega_b[k] * cfg.scale_ang_vel);
        put(6 + k, g_b[k]);
    }
    put(9, commands[0] * cfg.scale_lin_vel);
    put(10, commands[1] * cfg.scale_lin_vel);
    put(11, commands[2] * cfg.scale_ang_vel);
    for j in 0..NJ {
        put(12 + j, (s.q[j] - default_q[j]) * cfg.scale_dof_pos);
        put(24 + j, s.qd[j] * cfg.scale_dof_vel);
        put(36 + j, actions[j]);
    }
}

/// What one policy step's reward reads (true state after the step).
#[derive(Debug, Clone)]
pub struct JointRewardInputs<'a> {
    /// The true state after the step.
    pub state: &'a RobotState,
    /// Commands (v_x, v_y, ω_z) in the body frame.
    pub commands: [f64; 3],
    /// Torques of the last physics step.
    pub tau: [f64; NJ],
    /// Joint velocities at the previous policy step.
    pub last_qd: [f64; NJ],
    /// Clipped actions of this step.
    pub actions: [f64; NJ],
    /// Clipped actions of the previous step.
    pub last_actions: [f64; NJ],
    /// The policy period (s).
    pub dt: f64,
    /// Contact forces after the step.
    pub contacts: &'a LegContacts,
    /// Soft joint limits.
    pub soft_limits: &'a [[f64; 2]; NJ],
    /// Default joint angles.
    pub default_q: &'a [f64; NJ],
}

/// Per-foot air-time bookkeeping of the feet_air_time term (legged_gym's filtered first
/// contact: a foot counts as touching when it does now or did at the previous step).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct AirTime {
    /// Time since each foot last touched the ground (s).
    pub air_time: [f64; 4],
    /// Raw contact at the previous step.
    pub last_contact: [bool; 4],
}

impl AirTime {
    /// Advances by one policy step with the feet's contact forces; returns
    /// Σ (t_air − 0.5) over feet whose filtered contact begins after an air phase.
    pub fn step(&mut self, contacts: &LegContacts, threshold: f64, dt: f64) -> f64 {
        let mut r = 0.0;
        for leg in 0..4 {
            let contact = contacts.foot_force_z[leg] > threshold;
            let filtered = contact || self.last_contact[leg];
            self.last_contact[leg] = contact;
            let first = self.air_time[leg] > 0.0 && filtered;
            self.air_time[leg] += dt;
            if first {
                r += self.air_time[leg] - 0.5;
            }
            if filtered {
                self.air_time[leg] = 0.0;
            }
        }
        r
    }
}

/// The recipe's reward of one step: each raw term times its weight times `dt`; the sum is
/// clipped at zero from below when `only_positive_rewards` is on. `air` is advanced. Returns
/// the total and the weighted terms (termination excluded; it is added at a fall).
pub fn reward(
    cfg: &JointConfig,
    r: &JointRewardInputs<'_>,
    air: &mut AirTime,
) -> (f64, [f64; JOINT_N_TERMS]) {
    let s = r.state;
    let q_bw = s.quat_wb.inverse();
    let v_b = q_bw * s.vel_w;
    let w_b = s.omega_b;
    let g_b = q_bw * Vector3::new(0.0, 0.0, -1.0);
    let sq = |x: f64| x * x;
    let cmd_xy = (sq(r.commands[0]) + sq(r.commands[1])).sqrt();
    let air_sum = air.step(r.contacts, cfg.foot_contact_force, r.dt);
    let mut raw = [0.0; JOINT_N_TERMS];
    raw[0] = (-(sq(r.commands[0] - v_b.x) + sq(r.commands[1] - v_b.y)) / cfg.tracking_sigma).exp();
    raw[1] = (-sq(r.commands[2] - w_b.z) / cfg.tracking_sigma).exp();
    raw[2] = sq(v_b.z);
    raw[3] = sq(w_b.x) + sq(w_b.y);
    raw[4] = sq(g_b.x) + sq(g_b.y);
    for j in 0..NJ {
        raw[5] += sq(r.tau[j]);
        raw[6] += sq(s.qd[j]);
        raw[7] += sq((r.last_qd[j] - s.qd[j]) / r.dt);
        raw[11] += sq(r.last_actions[j] - r.actions[j]);
        let [lo, hi] = r.soft_limits[j];
        raw[13] += (lo - s.q[j]).max(0.0) + (s.q[j] - hi).max(0.0);
        if cmd_xy < 0.1 {
            raw[12] += (s.q[j] - r.default_q[j]).abs();
        }
    }
    raw[8] = sq(s.pos_w.z - cfg.base_height_target);
    raw[9] = if cmd_xy > 0.1 { air_sum } else { 0.0 };
    raw[10] = (0..4)
        .map(|leg| {
            f64::from(r.contacts.thigh_force[leg] > cfg.collision_force)
                + f64::from(r.contacts.calf_force[leg] > cfg.collision_force)
        })
        .sum();
    let w = cfg.reward.as_array();
    let mut terms = [0.0; JOINT_N_TERMS];
    let mut total = 0.0;
    for k in 0..JOINT_N_TERMS - 1 {
        terms[k] = raw[k] * w[k] * r.dt;
        total += terms[k];
    }
    if cfg.only_positive_rewards {
        total = total.max(0.0);
    }
    (total, terms)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_to_pi_maps_into_the_half_open_interval() {
        use std::f64::consts::PI;
        for (a, want) in [
            (0.0, 0.0),
            (3.0 * PI / 2.0, -PI / 2.0),
            (-PI, PI),
            (7.0, 7.0 - 2.0 * PI),
        ] {
            assert!(
                (wrap_to_pi(a) - want).abs() < 1e-12,
                "{a}: {}",
                wrap_to_pi(a)
            );
        }
    }

    #[test]
    fn air_time_rewards_the_first_filtered_contact_after_an_air_phase() {
        let mut air = AirTime::default();
        let mut c = LegContacts::default();
        let dt = 0.02;
        // foot 0 in the air for 30 steps (0.6 s), then touches down
        let mut total = 0.0;
        for _ in 0..30 {
            total += air.step(&c, 1.0, dt);
        }
        assert_eq!(total, 0.0);
        c.foot_force_z[0] = 50.0;
        let r = air.step(&c, 1.0, dt);
        // the other three feet were airborne too: all four have air time 0.62 s but only
        // foot 0 touches
        assert!((r - (0.62 - 0.5)).abs() < 1e-9, "{r}");
        assert_eq!(air.air_time[0], 0.0);
        // staying in contact gives nothing more; lifting off, the filter keeps the foot
        // "in contact" for one more step
        assert_eq!(air.step(&c, 1.0, dt), 0.0);
        c.foot_force_z[0] = 0.0;
        assert_eq!(air.step(&c, 1.0, dt), 0.0);
        assert_eq!(air.air_time[0], 0.0);
        assert_eq!(air.step(&c, 1.0, dt), 0.0);
        assert!((air.air_time[0] - dt).abs() < 1e-12);
    }
}
