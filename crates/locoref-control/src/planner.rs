//! Raibert-style footstep planner (paper §II.D, eq. 4–6), after Kim et al.'s MPC+WBIC code.
//!
//! For each leg the touchdown target is the hip's predicted position at touchdown (eq. 4), plus a
//! clipped velocity-feedback correction r_R (eq. 5), plus the policy's planar residual Δp added
//! after the clip (eq. 6). The planner is re-evaluated every tick, so the swing trajectory's
//! target moves with the measured state. All functions are allocation-free.

use nalgebra::{Matrix3, Rotation3, Vector2, Vector3};

/// Footstep-planner parameters (paper §II.D); `Default` gives the paper's values.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct PlannerConfig {
    /// Velocity-error feedback gain k_v of eq. 5 (s); 0.03.
    pub k_v: f64,
    /// Componentwise bound p_max (m) on the Raibert correction r_R in eq. 6; 0.30.
    pub p_max: f64,
    /// World-frame touchdown height (m) of the foot's *contact point*; −0.003.
    ///
    /// This is the contact-point height, not the foot-sphere centre: a caller tracking the foot
    /// centre adds the foot radius.
    pub touchdown_height_w: f64,
    /// Gravitational acceleration g (m/s²) in the centrifugal term of eq. 5; 9.81.
    pub gravity: f64,
    /// Coefficient of the lateral capture term `c v_y T_st` of r_R,y (eq. 5's ½; the x term
    /// keeps ½). 0.5 (eq. 5), omitted from the serialized configuration at that value. Kim et
    /// al.'s code multiplies this term by its `dtMPC` (0.026 s), i.e. 0.013.
    #[serde(skip_serializing_if = "is_half")]
    pub lateral_velocity_gain: f64,
    /// Speed-proportional lateral offsets of the nominal footholds, per leg (FR, FL, HR, HL),
    /// body frame before the yaw correction: `Δy_ℓ = interleave_y[ℓ] · |v_x,cmd|` (m per m/s).
    /// Zero (eq. 4), omitted at that value. Kim et al.'s code: `interleave_y × interleave_gain`
    /// = (−0.08, 0.08, 0.02, −0.02) × (−0.2) = (0.016, −0.016, −0.004, 0.004).
    #[serde(skip_serializing_if = "is_zero4")]
    pub interleave_y: [f64; 4],
}

fn is_half(x: &f64) -> bool {
    *x == 0.5
}

fn is_zero4(x: &[f64; 4]) -> bool {
    x.iter().all(|v| *v == 0.0)
}

impl PlannerConfig {
    /// Checks the parameters: finite values, non-negative k_v and p_max, positive gravity.
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("k_v", self.k_v),
            ("p_max", self.p_max),
            ("lateral_velocity_gain", self.lateral_velocity_gain),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("planner: {name} must be finite and >= 0, got {v}"));
            }
        }
        if !(self.gravity.is_finite() && self.gravity > 0.0) {
            return Err(format!(
                "planner: gravity must be finite and > 0, got {}",
                self.gravity
            ));
        }
        if !self.touchdown_height_w.is_finite() || self.interleave_y.iter().any(|v| !v.is_finite())
        {
            return Err("planner: touchdown_height_w and interleave_y must be finite".into());
        }
        Ok(())
    }

    /// The nominal foothold offset of `leg` (body frame) for eq. 4: the hip offset `p_hip_b`
    /// shifted laterally by `interleave_y[leg] · |v_x,cmd|` (no shift at the default zeros).
    pub fn foothold_offset_b(
        &self,
        leg: usize,
        p_hip_b: &Vector3<f64>,
        v_cmd_b: &Vector3<f64>,
    ) -> Vector3<f64> {
        let dy = self.interleave_y[leg];
        if dy == 0.0 {
            *p_hip_b
        } else {
            p_hip_b + Vector3::new(0.0, dy * v_cmd_b.x.abs(), 0.0)
        }
    }
}

impl Default for PlannerConfig {
    fn default() -> Self {
        Self {
            k_v: 0.03,
            p_max: 0.30,
            touchdown_height_w: -0.003,
            gravity: 9.81,
            lateral_velocity_gain: 0.5,
            interleave_y: [0.0; 4],
        }
    }
}

/// Planar velocity with its z component dropped.
fn planar(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.x, v.y, 0.0)
}

/// Predicted foothold before feedback p̄_ℓ^w (eq. 4), world frame:
/// p_b + R_wb [R_z(−½ ψ̇^des T_st) p_hip^b + v_cmd^b t^rem].
///
/// Sign convention of the yaw term: eq. 4's R_z(·) is Kim et al.'s `coordinateRotation(Z, ·)`
/// (MIT Cheetah code, which also gives k_v = 0.03, p_max = 0.3 and the −0.003 m touchdown
/// height), a *coordinate* rotation equal to the transpose of the active rotation. The hip offset
/// is therefore actively rotated by **+½ ψ̇^des T_st** about body z — towards the turn, so the
/// foot lands under where the hip will be at mid-stance. The z component is that of the
/// prediction (callers use [`plan_foothold`] for the touchdown height).
pub fn nominal_foothold(
    p_base_w: &Vector3<f64>,
    r_wb: &Matrix3<f64>,
    p_hip_b: &Vector3<f64>,
    v_cmd_b: &Vector3<f64>,
    yaw_rate_des: f64,
    t_stance: f64,
    t_swing_remaining: f64,
) -> Vector3<f64> {
    let r_yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), 0.5 * yaw_rate_des * t_stance);
    p_base_w + r_wb * (r_yaw * p_hip_b + planar(v_cmd_b) * t_swing_remaining)
}

/// Unclipped planar Raibert correction r_R (eq. 5), world-frame xy; the lateral capture term's
/// coefficient is `cfg.lateral_velocity_gain` (eq. 5's ½ by default).
///
/// `v_base_w` is the measured and `v_cmd_w` the commanded base velocity (R_wb v_cmd^b), both in
/// the world frame; only their x, y components are used.
pub fn raibert_correction(
    cfg: &PlannerConfig,
    v_base_w: &Vector3<f64>,
    v_cmd_w: &Vector3<f64>,
    yaw_rate_des: f64,
    z_base: f64,
    t_stance: f64,
) -> Vector2<f64> {
    let (vx, vy) = (v_base_w.x, v_base_w.y);
    let c = z_base / (2.0 * cfg.gravity) * yaw_rate_des;
    Vector2::new(
        0.5 * vx * t_stance + cfg.k_v * (vx - v_cmd_w.x) + c * vy,
        cfg.lateral_velocity_gain * vy * t_stance + cfg.k_v * (vy - v_cmd_w.y) - c * vx,
    )
}

/// Clips r_R componentwise to [−p_max, p_max] (eq. 6).
pub fn clip_correction(cfg: &PlannerConfig, r: &Vector2<f64>) -> Vector2<f64> {
    let p = cfg.p_max.abs();
    Vector2::new(r.x.clamp(-p, p), r.y.clamp(-p, p))
}

/// Touchdown target p_ℓ^{w,*} (eq. 6), world frame: xy = p̄_xy + clip(r_R, ±p_max) + Δp (the
/// residual is added after the clip, so p_max bounds only the heuristic); z is the contact-point
/// touchdown height `cfg.touchdown_height_w`.
///
/// Arguments: base position `p_base_w` and orientation `r_wb` (body-to-world); the leg's hip
/// (nominal foothold) offset `p_hip_b`, body frame; commanded body velocity `v_cmd_b` (body
/// frame, z ignored) and yaw rate `yaw_rate_des`; measured base velocity `v_base_w` (world) and
/// height `z_base`; the scheduler's T_st `t_stance` and t_ℓ^rem = (1 − s_ℓ)T_sw
/// `t_swing_remaining`; the policy residual Δp `residual_w` (world-frame xy). See
/// [`nominal_foothold`] for the sign convention of the yaw-rate rotation.
#[allow(clippy::too_many_arguments)] // eq. 4–6 inputs, kept flat for the per-tick call site
pub fn plan_foothold(
    cfg: &PlannerConfig,
    p_base_w: &Vector3<f64>,
    r_wb: &Matrix3<f64>,
    p_hip_b: &Vector3<f64>,
    v_cmd_b: &Vector3<f64>,
    yaw_rate_des: f64,
    v_base_w: &Vector3<f64>,
    z_base: f64,
    t_stance: f64,
    t_swing_remaining: f64,
    residual_w: &Vector2<f64>,
) -> Vector3<f64> {
    let p_bar = nominal_foothold(
        p_base_w,
        r_wb,
        p_hip_b,
        v_cmd_b,
        yaw_rate_des,
        t_stance,
        t_swing_remaining,
    );
    let v_cmd_w = r_wb * planar(v_cmd_b);
    let r = raibert_correction(cfg, v_base_w, &v_cmd_w, yaw_rate_des, z_base, t_stance);
    let xy = p_bar.xy() + clip_correction(cfg, &r) + residual_w;
    Vector3::new(xy.x, xy.y, cfg.touchdown_height_w)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// Test-side bundle of `plan_foothold`'s per-leg inputs.
    #[derive(Clone, Copy)]
    struct Inputs {
        p_base_w: Vector3<f64>,
        r_wb: Matrix3<f64>,
        p_hip_b: Vector3<f64>,
        v_cmd_b: Vector3<f64>,
        yaw_rate_des: f64,
        v_base_w: Vector3<f64>,
        z_base: f64,
        t_stance: f64,
        t_swing_remaining: f64,
        residual_w: Vector2<f64>,
    }

    impl Default for Inputs {
        fn default() -> Self {
            Self {
                p_base_w: Vector3::zeros(),
                r_wb: Matrix3::identity(),
                p_hip_b: Vector3::zeros(),
                v_cmd_b: Vector3::zeros(),
                yaw_rate_des: 0.0,
                v_base_w: Vector3::zeros(),
                z_base: 0.0,
                t_stance: 0.0,
                t_swing_remaining: 0.0,
                residual_w: Vector2::zeros(),
            }
        }
    }

    fn plan(cfg: &PlannerConfig, i: &Inputs) -> Vector3<f64> {
        plan_foothold(
            cfg,
            &i.p_base_w,
            &i.r_wb,
            &i.p_hip_b,
            &i.v_cmd_b,
            i.yaw_rate_des,
            &i.v_base_w,
            i.z_base,
            i.t_stance,
            i.t_swing_remaining,
            &i.residual_w,
        )
    }

    fn close3(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
        (a - b).amax() <= tol
    }

    fn close2(a: &Vector2<f64>, b: &Vector2<f64>, tol: f64) -> bool {
        (a - b).amax() <= tol
    }

    fn yaw(psi: f64) -> Matrix3<f64> {
        *Rotation3::from_axis_angle(&Vector3::z_axis(), psi).matrix()
    }

    /// A Go2-like front-right hip offset and standing base.
    fn standing() -> Inputs {
        Inputs {
            p_base_w: Vector3::new(1.0, 2.0, 0.32),
            p_hip_b: Vector3::new(0.1934, -0.142, 0.0),
            z_base: 0.32,
            t_stance: 0.2,
            t_swing_remaining: 0.1,
            ..Inputs::default()
        }
    }

    #[test]
    fn default_config_is_the_papers() {
        let c = PlannerConfig::default();
        assert_eq!(c.k_v, 0.03);
        assert_eq!(c.p_max, 0.30);
        assert_eq!(c.touchdown_height_w, -0.003);
        assert_eq!(c.gravity, 9.81);
        let parsed: PlannerConfig = toml::from_str("k_v = 0.05").unwrap();
        assert_eq!(
            parsed,
            PlannerConfig {
                k_v: 0.05,
                ..PlannerConfig::default()
            }
        );
        assert!(toml::from_str::<PlannerConfig>("kv = 0.05").is_err());
    }

    #[test]
    fn standing_still_lands_under_the_hip() {
        let cfg = PlannerConfig::default();
        let inp = standing();
        let p = plan(&cfg, &inp);
        // p_b + R·p_hip with R = I; z is the touchdown height.
        let expect = Vector3::new(1.0 + 0.1934, 2.0 - 0.142, -0.003);
        assert!(close3(&p, &expect, 1e-15), "{p}");
    }

    #[test]
    fn pure_forward_velocity() {
        let cfg = PlannerConfig::default();
        // Commanded 0.8 m/s, measured 0.7 m/s forward.
        let inp = Inputs {
            v_cmd_b: Vector3::new(0.8, 0.0, 0.0),
            v_base_w: Vector3::new(0.7, 0.0, 0.0),
            ..standing()
        };
        let r = raibert_correction(&cfg, &inp.v_base_w, &inp.v_cmd_b, 0.0, 0.32, 0.2);
        // r_x = ½·0.7·0.2 + 0.03·(0.7 − 0.8) = 0.07 − 0.003 = 0.067; r_y = 0.
        assert!(close2(&r, &Vector2::new(0.067, 0.0), 1e-15), "{r}");
        let p = plan(&cfg, &inp);
        // x = 1 + 0.1934 + 0.8·0.1 (v_cmd t_rem) + 0.067
        let expect = Vector3::new(1.0 + 0.1934 + 0.08 + 0.067, 2.0 - 0.142, -0.003);
        assert!(close3(&p, &expect, 1e-12), "{p}");
    }

    #[test]
    fn lateral_velocity_term() {
        let cfg = PlannerConfig::default();
        let v = Vector3::new(0.0, -0.4, 0.0);
        let v_cmd = Vector3::new(0.0, 0.1, 0.0);
        let r = raibert_correction(&cfg, &v, &v_cmd, 0.0, 0.3, 0.2);
        // r_y = ½·(−0.4)·0.2 + 0.03·(−0.4 − 0.1) = −0.04 − 0.015 = −0.055
        assert!(close2(&r, &Vector2::new(0.0, -0.055), 1e-15), "{r}");
    }

    #[test]
    fn yaw_rate_centrifugal_term_signs() {
        let cfg = PlannerConfig::default();
        let (z, wz) = (0.3, 1.0);
        let c = z / (2.0 * 9.81) * wz; // 0.015290...
                                       // Forward motion while turning left (ψ̇ > 0): foot goes right (−y), outside the turn.
        let v = Vector3::new(0.5, 0.0, 0.0);
        let r = raibert_correction(&cfg, &v, &v, wz, z, 0.0);
        assert!(close2(&r, &Vector2::new(0.0, -c * 0.5), 1e-15), "{r}");
        assert!(r.y < 0.0);
        // Leftward motion while turning left: +x shift.
        let v = Vector3::new(0.0, 0.2, 0.0);
        let r = raibert_correction(&cfg, &v, &v, wz, z, 0.0);
        assert!(close2(&r, &Vector2::new(c * 0.2, 0.0), 1e-15), "{r}");
        assert!(r.x > 0.0);
        // Turning right flips both.
        let r = raibert_correction(
            &cfg,
            &Vector3::new(0.5, 0.2, 0.0),
            &Vector3::zeros(),
            -wz,
            z,
            0.0,
        );
        let expect = Vector2::new(0.03 * 0.5 - c * 0.2, 0.03 * 0.2 + c * 0.5);
        assert!(close2(&r, &expect, 1e-15), "{r}");
    }

    #[test]
    fn yaw_rate_rotates_hip_offset_towards_the_turn() {
        // ψ̇ T_st / 2 = 0.5 · 1.0 · 0.2 = 0.1 rad about body z (active, Kim et al.'s convention).
        let cfg = PlannerConfig::default();
        let inp = Inputs {
            yaw_rate_des: 1.0,
            t_swing_remaining: 0.0,
            ..standing()
        };
        let (s, c) = 0.1f64.sin_cos();
        let (hx, hy) = (0.1934, -0.142);
        let p = plan(&cfg, &inp);
        let expect = Vector3::new(1.0 + c * hx - s * hy, 2.0 + s * hx + c * hy, -0.003);
        assert!(close3(&p, &expect, 1e-15), "{p}");
        // Front-right hip moves forward-left (towards +y) when turning left.
        assert!(p.y > 2.0 - 0.142 && p.x > 1.0 + 0.1934);
    }

    #[test]
    fn clip_saturates_then_residual_is_added() {
        let cfg = PlannerConfig::default();
        // Large velocity error: r_x = ½·3·0.2 + 0.03·(3 − 0) = 0.39 → clipped to 0.30;
        // r_y = ½·(−3)·0.2 + 0.03·(−3) = −0.39 → −0.30.
        let inp = Inputs {
            p_base_w: Vector3::zeros(),
            p_hip_b: Vector3::zeros(),
            v_base_w: Vector3::new(3.0, -3.0, 0.0),
            t_stance: 0.2,
            z_base: 0.0,
            residual_w: Vector2::new(0.2, -0.2),
            ..Inputs::default()
        };
        let r = raibert_correction(&cfg, &inp.v_base_w, &Vector3::zeros(), 0.0, 0.0, 0.2);
        assert!(close2(&r, &Vector2::new(0.39, -0.39), 1e-15));
        assert_eq!(clip_correction(&cfg, &r), Vector2::new(0.30, -0.30));
        let p = plan(&cfg, &inp);
        // Clip then add: 0.30 + 0.2 = 0.5 (not clip(0.39 + 0.2) = 0.30).
        assert!(close3(&p, &Vector3::new(0.5, -0.5, -0.003), 1e-15), "{p}");
        // Within bounds the correction passes through unchanged.
        let small = Vector2::new(0.1, -0.29);
        assert_eq!(clip_correction(&cfg, &small), small);
    }

    #[test]
    fn rotated_base_yaw_90() {
        let cfg = PlannerConfig::default();
        // Base yawed +90°: body x = world y, body y = world −x.
        let r_wb = yaw(FRAC_PI_2);
        let inp = Inputs {
            r_wb,
            v_cmd_b: Vector3::new(0.5, 0.0, 0.0), // forward in body = +y world
            v_base_w: Vector3::new(0.0, 0.5, 0.0), // tracking exactly
            ..standing()
        };
        let p = plan(&cfg, &inp);
        // p̄ = p_b + R(p_hip + v_cmd t_rem): body (0.1934 + 0.05, −0.142) → world (0.142, 0.2434).
        // r_R: v_cmd^w = (0, 0.5): r_x = 0, r_y = ½·0.5·0.2 + 0 = 0.05.
        let expect = Vector3::new(1.0 + 0.142, 2.0 + 0.1934 + 0.05 + 0.05, -0.003);
        assert!(close3(&p, &expect, 1e-12), "{p}");
        // A body-frame command that is not tracked gives a world-frame velocity-error term.
        let lagging = Inputs {
            v_base_w: Vector3::zeros(),
            ..inp
        };
        let p2 = plan(&cfg, &lagging);
        // r_y = 0.03·(0 − 0.5) = −0.015 instead of +0.05.
        assert!((p2.y - (2.0 + 0.1934 + 0.05 - 0.015)).abs() < 1e-12, "{p2}");
        assert!((p2.x - (1.0 + 0.142)).abs() < 1e-12);
    }

    #[test]
    fn command_z_is_ignored() {
        let cfg = PlannerConfig::default();
        // Pitched base: a vertical command component must not leak into xy.
        let r_wb = *Rotation3::from_axis_angle(&Vector3::y_axis(), 0.3).matrix();
        let a = Inputs {
            r_wb,
            v_cmd_b: Vector3::new(0.4, 0.0, 0.0),
            ..standing()
        };
        let b = Inputs {
            v_cmd_b: Vector3::new(0.4, 0.0, 1.0),
            ..a
        };
        assert_eq!(plan(&cfg, &a), plan(&cfg, &b));
    }

    #[test]
    fn nominal_foothold_is_eq_4() {
        // p_b + R_wb (p_hip + v_cmd t_rem) without yaw; v_cmd z ignored.
        let r_wb = yaw(FRAC_PI_2);
        let p = nominal_foothold(
            &Vector3::new(1.0, 2.0, 0.3),
            &r_wb,
            &Vector3::new(0.2, -0.1, -0.3),
            &Vector3::new(0.5, 0.0, 9.0),
            0.0,
            0.2,
            0.1,
        );
        // body (0.2 + 0.05, −0.1, −0.3) → world (0.1, 0.25, −0.3)
        assert!(close3(&p, &Vector3::new(1.1, 2.25, 0.0), 1e-12), "{p}");
    }

    #[test]
    fn lateral_gain_scales_only_the_lateral_capture_term_and_interleave_shifts_the_hip() {
        let eq5 = PlannerConfig::default();
        let cheetah = PlannerConfig {
            lateral_velocity_gain: 0.013,
            interleave_y: [0.016, -0.016, -0.004, 0.004],
            ..PlannerConfig::default()
        };
        let v = Vector3::new(0.8, 0.5, 0.0);
        let v_cmd = Vector3::new(0.8, 0.0, 0.0);
        let (a, b) = (
            raibert_correction(&eq5, &v, &v_cmd, 0.1, 0.3, 0.2),
            raibert_correction(&cheetah, &v, &v_cmd, 0.1, 0.3, 0.2),
        );
        assert_eq!(a.x, b.x);
        // 0.5 · 0.5 · 0.2 = 0.05 against 0.013 · 0.5 · 0.2 = 0.0013
        assert!((a.y - b.y - (0.05 - 0.0013)).abs() < 1e-15, "{a} {b}");
        let hip = Vector3::new(0.19, -0.14, 0.0);
        assert_eq!(eq5.foothold_offset_b(0, &hip, &v_cmd), hip);
        // FR moves inwards (+y) by 0.016 · 0.8, HR outwards (−y) by 0.004 · |−0.8|
        let fr = cheetah.foothold_offset_b(0, &hip, &v_cmd);
        assert!(
            (fr - Vector3::new(0.19, -0.14 + 0.0128, 0.0)).norm() < 1e-15,
            "{fr}"
        );
        let hr = cheetah.foothold_offset_b(2, &hip, &-v_cmd);
        assert!(
            (hr - Vector3::new(0.19, -0.14 - 0.0032, 0.0)).norm() < 1e-15,
            "{hr}"
        );
        assert!(PlannerConfig {
            lateral_velocity_gain: -1.0,
            ..PlannerConfig::default()
        }
        .validate()
        .is_err());
    }
}
