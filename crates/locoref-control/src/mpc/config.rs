//! [`MpcConfig`]: the convex MPC's horizon, weights, limits and rigid-body parameters.

use super::NX;
use crate::planner::PlannerConfig;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

fn is_false(b: &bool) -> bool {
    !*b
}

/// Cheetah-Software's "integral-esque" pitch and roll compensation (`ConvexMPCLocomotion::run`,
/// every control tick): with v the measured base velocity in the heading frame,
/// `I_θ += dt (0 − θ) / v_x` while `|v_x| > min_speed_x` and `I_φ += dt (0 − φ) / v_y` while
/// `|v_y| > min_speed_y`, both clamped to ±`integral_limit`; the MPC's pitch and roll references
/// are then `v_x I_θ` and `v_y I_φ`. `Default` gives the reference's constants (dimensionless as
/// the code uses them; unscaled for the Go2: they act on measured angles and speeds, not on
/// masses or lengths).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RpyCompensation {
    /// Forward speed (m/s) above which the pitch integral runs; 0.2 (reference).
    pub min_speed_x: f64,
    /// Lateral speed (m/s) above which the roll integral runs; 0.1 (reference).
    pub min_speed_y: f64,
    /// Bound on both integrals (rad per m/s); 0.25 (reference).
    pub integral_limit: f64,
}

impl Default for RpyCompensation {
    fn default() -> Self {
        Self {
            min_speed_x: 0.2,
            min_speed_y: 0.1,
            integral_limit: 0.25,
        }
    }
}

/// Convex-MPC parameters; `Default` gives the reference values (MIT Mini Cheetah software,
/// adapted to the Go2 as documented per field).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpcConfig {
    /// Prediction horizon N (steps); 10.
    pub horizon: usize,
    /// Controller ticks between MPC solves; 13, i.e. dt_MPC = 13 × 0.002 s = 0.026 s (~38 Hz).
    pub iterations_between_mpc: usize,
    /// Diagonal state weights Q for (roll, pitch, yaw | p_x, p_y, p_z | ω_x, ω_y, ω_z | v_x, v_y,
    /// v_z); the reference's (0.25, 0.25, 10 | 2, 2, 50 | 0, 0, 0.3 | 0.2, 0.2, 0.1).
    pub weights: [f64; 12],
    /// Force regularisation α; 4e-5.
    pub alpha: f64,
    /// Turn the commanded velocity with the yaw reference over the horizon (v_ref,k =
    /// R_z(ψ̇ t_k) v_cmd,w, p_ref its integral) instead of holding the world velocity of the solve
    /// time as the reference does; then the plan includes the centripetal force of a turn.
    /// Default false (the reference's): in the loop it changed nothing measurable (heading-frame
    /// lateral drift 0.044 m/s either way at 0.5 m/s and 0.2 rad/s with WBIC weight 0.1).
    pub turn_reference: bool,
    /// Regularise `α ‖f − f_w‖²` about the weight share `f_w = (0, 0, m g / n_k)` of the n_k
    /// stance feet of each step instead of the reference's `α ‖f‖²` (H is unchanged; only the
    /// gradient shifts by `−2α f_w`). With `α ‖f‖²` the last steps' forces, which barely affect
    /// the predicted states, are pulled towards zero and the first step over-compensates: standing
    /// at the reference the first-step forces sum to 1.15 m g (172 N for 149 N). Default true.
    pub regularize_about_weight: bool,
    /// Friction-pyramid coefficient μ; 0.45 (the paper's).
    pub mu: f64,
    /// Normal-force bound per stance foot (N); 200 N ≈ 1.34 m g, the reference's ratio
    /// (120 N for the 9 kg Mini Cheetah) scaled to the 15.2 kg Go2 and ≈ 2.7× the 75 N a trot
    /// stance leg carries.
    pub f_max: f64,
    /// Total mass m (kg) of the Go2 model.
    pub mass: f64,
    /// Composite (base plus legs) inertia about the CoM at the nominal stance, body frame (kg·m²),
    /// row-major.
    pub inertia_b: [[f64; 3]; 3],
    /// CoM position relative to the base origin, body frame (m).
    pub com_offset_b: [f64; 3],
    /// Gravitational acceleration (m/s²).
    pub gravity: f64,
    // --- Fidelity to Cheetah-Software's `ConvexMPCLocomotion` (issue 46). Every key below is
    // omitted from the serialized configuration at its default, which is today's behaviour, so
    // configurations and plan fingerprints written before these keys existed are unchanged.
    /// The MPC baseline's own gait cycle (s), replacing the backbone's `dt / nominal_phase_increment`
    /// (0.4 s) in this controller only. Reference: the trot is `horizonLength = 10` segments of
    /// `iterationsBetweenMPC = 13` ticks at 2 ms, i.e. 0.26 s, so that every contact switch falls
    /// on a segment (solve) boundary. Default: unset (the backbone's cycle).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gait_cycle: Option<f64>,
    /// Also solve at every tick whose scheduled contacts differ from those of the last solve
    /// (and restart the `iterations_between_mpc` count there), so that no leg is ever in stance
    /// without an MPC force and no swing leg keeps one. With `gait_cycle` = horizon ×
    /// iterations_between_mpc × dt this reproduces the reference's segment-locked solves (its
    /// `iterationCounter % iterationsBetweenMPC` and gait phase share one counter). Default false.
    #[serde(skip_serializing_if = "is_false")]
    pub solve_on_contact_switch: bool,
    /// Reference's position reference: the commanded world velocity is integrated every tick
    /// into a desired position, which at each solve is clamped to ±`controller.body
    /// .max_position_error` (0.1 m, the reference's `max_pos_error`) of the measured CoM, and
    /// the horizon's position references start there (step k at `p_des + k dt_MPC v_cmd`).
    /// Default false: the reference restarts at the measured CoM every solve.
    #[serde(skip_serializing_if = "is_false")]
    pub integrate_position_reference: bool,
    /// Reference's pitch/roll compensation of the roll and pitch references (see
    /// [`RpyCompensation`]). Default unset: zero roll and pitch references.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rpy_compensation: Option<RpyCompensation>,
    /// Swing apex clearance (m) of this controller, replacing `controller.swing.clearance`
    /// (0.10). Reference: `footSwingTrajectories[i].setHeight(.06)` (apex 0.06 m above lift-off),
    /// unscaled: the Go2's thigh and calf (0.213 m each) are as long as the Mini Cheetah's
    /// (0.209 / 0.195 m). Default unset (the backbone's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub swing_clearance: Option<f64>,
    /// Footstep planner of this controller, replacing `controller.planner` (used for the swing
    /// targets and the horizon's contact points). The reference's lateral terms are
    /// `lateral_velocity_gain` = 0.5 × dt_MPC = 0.013 (its `pfy_rel` multiplies the lateral
    /// capture term `0.5 v_y T_st` by `dtMPC`) and `interleave_y`. Default unset (the backbone's).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub planner: Option<PlannerConfig>,
}

impl Default for MpcConfig {
    fn default() -> Self {
        Self {
            horizon: 10,
            iterations_between_mpc: 13,
            weights: [
                0.25, 0.25, 10.0, 2.0, 2.0, 50.0, 0.0, 0.0, 0.3, 0.2, 0.2, 0.1,
            ],
            alpha: 4e-5,
            turn_reference: false,
            regularize_about_weight: true,
            mu: 0.45,
            f_max: 200.0,
            mass: 15.206408,
            inertia_b: [
                [0.183913, 0.000122, -0.017459],
                [0.000122, 0.493874, -0.000031],
                [-0.017459, -0.000031, 0.531887],
            ],
            com_offset_b: [-0.00123, 0.0, -0.02404],
            gravity: 9.81,
            gait_cycle: None,
            solve_on_contact_switch: false,
            integrate_position_reference: false,
            rpy_compensation: None,
            swing_clearance: None,
            planner: None,
        }
    }
}

impl MpcConfig {
    /// Checks the parameters: positive horizon and solve period, finite non-negative weights,
    /// positive α, μ, f_max, mass and gravity, and a symmetric positive-definite inertia.
    pub fn validate(&self) -> Result<(), String> {
        if self.horizon == 0 {
            return Err("mpc: horizon must be >= 1".into());
        }
        if self.iterations_between_mpc == 0 {
            return Err("mpc: iterations_between_mpc must be >= 1".into());
        }
        if let Some(w) = self.weights.iter().find(|w| !(w.is_finite() && **w >= 0.0)) {
            return Err(format!("mpc: weights must be finite and >= 0, got {w}"));
        }
        for (name, v) in [
            ("alpha", self.alpha),
            ("mu", self.mu),
            ("f_max", self.f_max),
            ("mass", self.mass),
            ("gravity", self.gravity),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("mpc: {name} must be finite and > 0, got {v}"));
            }
        }
        let i = self.inertia_b();
        if (i - i.transpose()).amax() > 1e-9 * i.amax() || i.cholesky().is_none() {
            return Err(format!(
                "mpc: inertia_b must be symmetric positive definite, got {i}"
            ));
        }
        if self.com_offset_b.iter().any(|c| !c.is_finite()) {
            return Err("mpc: com_offset_b must be finite".into());
        }
        for (name, v) in [
            ("gait_cycle", self.gait_cycle),
            ("swing_clearance", self.swing_clearance),
        ] {
            if let Some(v) = v {
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!("mpc: {name} must be finite and > 0, got {v}"));
                }
            }
        }
        if let Some(c) = &self.rpy_compensation {
            for (name, v) in [
                ("min_speed_x", c.min_speed_x),
                ("min_speed_y", c.min_speed_y),
                ("integral_limit", c.integral_limit),
            ] {
                if !(v.is_finite() && v > 0.0) {
                    return Err(format!(
                        "mpc: rpy_compensation.{name} must be finite and > 0, got {v}"
                    ));
                }
            }
        }
        if let Some(p) = &self.planner {
            p.validate().map_err(|e| format!("mpc: planner: {e}"))?;
        }
        Ok(())
    }

    /// The body-frame inertia as a matrix.
    pub fn inertia_b(&self) -> Matrix3<f64> {
        let r = &self.inertia_b;
        Matrix3::new(
            r[0][0], r[0][1], r[0][2], r[1][0], r[1][1], r[1][2], r[2][0], r[2][1], r[2][2],
        )
    }

    /// The CoM offset from the base origin, body frame.
    pub fn com_offset_b(&self) -> Vector3<f64> {
        Vector3::from(self.com_offset_b)
    }

    /// The 13 diagonal weights of Q, the gravity state's weight being 0.
    pub fn state_weights(&self) -> [f64; NX] {
        let mut q = [0.0; NX];
        q[..12].copy_from_slice(&self.weights);
        q
    }
}
