//! Bézier swing-foot trajectory (paper §II.D): lift-off position to the planner's touchdown
//! target with 0.10 m clearance, world frame.
//!
//! Horizontal motion is a cubic Bézier with control points (p0, p0, pf, pf), i.e. the smoothstep
//! blend b(u) = 3u² − 2u³, so velocity is zero at lift-off and touchdown. Height rises p0_z → apex
//! over s ∈ [0, ½] and falls apex → pf_z over [½, 1], each half the same zero-end-velocity cubic,
//! with apex = max(p0_z, pf_z) + clearance. Evaluation is allocation-free.

use nalgebra::Vector3;

/// Swing-trajectory parameters (paper §II.D); `Default` gives the paper's values.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct SwingConfig {
    /// Swing apex clearance (m) above the higher of lift-off and touchdown; 0.10.
    pub clearance: f64,
}

impl Default for SwingConfig {
    fn default() -> Self {
        Self { clearance: 0.10 }
    }
}

/// Swing-foot reference at one instant: position, velocity, acceleration, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingSample {
    /// Foot position (m), world frame.
    pub pos_w: Vector3<f64>,
    /// Foot velocity (m/s), world frame.
    pub vel_w: Vector3<f64>,
    /// Foot acceleration (m/s²), world frame (at a constant swing rate ds/dt).
    pub acc_w: Vector3<f64>,
}

/// Cubic Bézier swing trajectory from lift-off p0_w to touchdown target pf_w, world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SwingTrajectory {
    /// Lift-off position (m), world frame.
    p0_w: Vector3<f64>,
    /// Touchdown target (m), world frame.
    pf_w: Vector3<f64>,
    /// Apex clearance (m).
    clearance: f64,
}

/// Smoothstep blend b(u) = 3u² − 2u³ (cubic Bézier with control points 0, 0, 1, 1) and its first
/// and second derivatives with respect to u.
fn blend(u: f64) -> (f64, f64, f64) {
    (u * u * (3.0 - 2.0 * u), 6.0 * u * (1.0 - u), 6.0 - 12.0 * u)
}

impl SwingTrajectory {
    /// Creates the trajectory from lift-off `p0_w` to target `pf_w` with apex `clearance` (m).
    pub fn new(p0_w: Vector3<f64>, pf_w: Vector3<f64>, clearance: f64) -> Self {
        Self {
            p0_w,
            pf_w,
            clearance,
        }
    }

    /// Creates the trajectory with the configured clearance.
    pub fn from_config(cfg: &SwingConfig, p0_w: Vector3<f64>, pf_w: Vector3<f64>) -> Self {
        Self::new(p0_w, pf_w, cfg.clearance)
    }

    /// Replaces the touchdown target (the planner re-plans it every tick); lift-off is kept.
    pub fn set_target(&mut self, pf_w: Vector3<f64>) {
        self.pf_w = pf_w;
    }

    /// Lift-off position p0 (m), world frame.
    pub fn start_w(&self) -> Vector3<f64> {
        self.p0_w
    }

    /// Touchdown target pf (m), world frame.
    pub fn target_w(&self) -> Vector3<f64> {
        self.pf_w
    }

    /// Apex clearance (m).
    pub fn clearance(&self) -> f64 {
        self.clearance
    }

    /// Apex height max(p0_z, pf_z) + clearance (m), world frame, reached at s = ½.
    pub fn apex_height_w(&self) -> f64 {
        self.p0_w.z.max(self.pf_w.z) + self.clearance
    }

    /// Position, velocity and acceleration at swing progress s with rate ds/dt (1/s, e.g.
    /// 1/T_sw or [`crate::gait::GaitScheduler::swing_rate`]): vel = dp/ds·ds/dt,
    /// acc = d²p/ds²·(ds/dt)² (constant rate).
    ///
    /// Outside [0, 1] s is clamped and the foot is held at rest at the endpoint (zero velocity
    /// and acceleration — the time derivatives of the clamped reference); NaN s counts as s < 0.
    pub fn evaluate(&self, s: f64, ds_dt: f64) -> SwingSample {
        if s.is_nan() || s < 0.0 {
            return Self::at_rest(self.p0_w);
        }
        if s > 1.0 {
            return Self::at_rest(self.pf_w);
        }

        // Horizontal: p0 + (pf − p0)·b(s).
        let (b, db, ddb) = blend(s);
        let d = self.pf_w - self.p0_w;

        // Vertical: two halves, u = 2s or 2s − 1 (du/ds = 2).
        let apex = self.apex_height_w();
        let (z_from, z_to, u) = if s <= 0.5 {
            (self.p0_w.z, apex, 2.0 * s)
        } else {
            (apex, self.pf_w.z, 2.0 * s - 1.0)
        };
        let (bz, dbz, ddbz) = blend(u);
        let dz = z_to - z_from;

        // Convex-combination form so both endpoints are reproduced exactly.
        let pos = Vector3::new(
            self.p0_w.x * (1.0 - b) + self.pf_w.x * b,
            self.p0_w.y * (1.0 - b) + self.pf_w.y * b,
            z_from * (1.0 - bz) + z_to * bz,
        );
        let dp_ds = Vector3::new(d.x * db, d.y * db, dz * dbz * 2.0);
        let d2p_ds2 = Vector3::new(d.x * ddb, d.y * ddb, dz * ddbz * 4.0);
        SwingSample {
            pos_w: pos,
            vel_w: dp_ds * ds_dt,
            acc_w: d2p_ds2 * (ds_dt * ds_dt),
        }
    }

    /// A sample holding the foot still at `p_w`.
    fn at_rest(p_w: Vector3<f64>) -> SwingSample {
        SwingSample {
            pos_w: p_w,
            vel_w: Vector3::zeros(),
            acc_w: Vector3::zeros(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn traj() -> SwingTrajectory {
        SwingTrajectory::new(
            Vector3::new(0.20, -0.15, -0.003),
            Vector3::new(0.35, -0.10, 0.02),
            0.10,
        )
    }

    #[test]
    fn default_config_is_the_papers() {
        assert_eq!(SwingConfig::default().clearance, 0.10);
        let c: SwingConfig = toml::from_str("clearance = 0.08").unwrap();
        assert_eq!(c.clearance, 0.08);
        assert!(toml::from_str::<SwingConfig>("height = 0.08").is_err());
        let t =
            SwingTrajectory::from_config(&SwingConfig::default(), Vector3::zeros(), Vector3::x());
        assert_eq!(t.clearance(), 0.10);
    }

    #[test]
    fn endpoints_are_exact() {
        let t = traj();
        assert_eq!(t.evaluate(0.0, 5.0).pos_w, t.start_w());
        assert_eq!(t.evaluate(1.0, 5.0).pos_w, t.target_w());
    }

    #[test]
    fn apex_at_half() {
        let t = traj();
        let p = t.evaluate(0.5, 5.0).pos_w;
        // apex = max(−0.003, 0.02) + 0.10 = 0.12
        assert!((p.z - 0.12).abs() < 1e-15, "{p}");
        assert!((t.apex_height_w() - 0.12).abs() < 1e-15);
        // Horizontal midpoint: b(½) = ½.
        assert!((p.x - 0.275).abs() < 1e-15 && (p.y + 0.125).abs() < 1e-15);
        // The apex is the highest point.
        for i in 0..=100 {
            let z = t.evaluate(f64::from(i) / 100.0, 5.0).pos_w.z;
            assert!(z <= 0.12 + 1e-15);
        }
        // Zero vertical velocity at the apex.
        assert!(t.evaluate(0.5, 5.0).vel_w.z.abs() < 1e-15);
    }

    #[test]
    fn zero_velocity_at_ends() {
        let t = traj();
        assert_eq!(t.evaluate(0.0, 5.0).vel_w, Vector3::zeros());
        assert_eq!(t.evaluate(1.0, 5.0).vel_w, Vector3::zeros());
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let t = traj();
        let rate = 5.0; // ds/dt = 1/T_sw, T_sw = 0.2 s
        let h = 1e-6; // time step (s)
        for &s in &[0.05, 0.2, 0.37, 0.49, 0.51, 0.63, 0.8, 0.95] {
            let ds = rate * h;
            let m = t.evaluate(s - ds, rate);
            let c = t.evaluate(s, rate);
            let p = t.evaluate(s + ds, rate);
            let vel_fd = (p.pos_w - m.pos_w) / (2.0 * h);
            let acc_fd = (p.pos_w - 2.0 * c.pos_w + m.pos_w) / (h * h);
            assert!(
                (vel_fd - c.vel_w).amax() < 1e-7,
                "s = {s}: {vel_fd} vs {}",
                c.vel_w
            );
            assert!(
                (acc_fd - c.acc_w).amax() < 1e-2,
                "s = {s}: {acc_fd} vs {}",
                c.acc_w
            );
            // Velocity is the finite difference of position; acceleration that of velocity.
            let acc_fd_v = (p.vel_w - m.vel_w) / (2.0 * h);
            assert!(
                (acc_fd_v - c.acc_w).amax() < 1e-6,
                "s = {s}: {acc_fd_v} vs {}",
                c.acc_w
            );
        }
    }

    #[test]
    fn velocity_scales_with_rate() {
        let t = traj();
        let a = t.evaluate(0.3, 5.0);
        let b = t.evaluate(0.3, 10.0);
        assert_eq!(a.pos_w, b.pos_w);
        assert!((b.vel_w - 2.0 * a.vel_w).amax() < 1e-15);
        assert!((b.acc_w - 4.0 * a.acc_w).amax() < 1e-12);
        // Paused gait: zero rate → zero velocity and acceleration.
        let z = t.evaluate(0.3, 0.0);
        assert_eq!(z.vel_w, Vector3::zeros());
        assert_eq!(z.acc_w, Vector3::zeros());
    }

    #[test]
    fn clamps_progress_outside_unit_interval() {
        let t = traj();
        for s in [-0.5, -1e-9, f64::NAN, f64::NEG_INFINITY] {
            let q = t.evaluate(s, 5.0);
            assert_eq!(q.pos_w, t.start_w(), "s = {s}");
            assert_eq!(q.vel_w, Vector3::zeros());
            assert_eq!(q.acc_w, Vector3::zeros());
        }
        for s in [1.0 + 1e-9, 1.7, f64::INFINITY] {
            let q = t.evaluate(s, 5.0);
            assert_eq!(q.pos_w, t.target_w(), "s = {s}");
            assert_eq!(q.vel_w, Vector3::zeros());
            assert_eq!(q.acc_w, Vector3::zeros());
        }
    }

    #[test]
    fn set_target_replans_the_remaining_swing() {
        let mut t = traj();
        let new_target = Vector3::new(0.40, -0.20, -0.003);
        t.set_target(new_target);
        assert_eq!(t.target_w(), new_target);
        assert_eq!(t.evaluate(1.0, 5.0).pos_w, new_target);
        assert_eq!(
            t.evaluate(0.0, 5.0).pos_w,
            Vector3::new(0.20, -0.15, -0.003)
        );
        // Apex is now max(−0.003, −0.003) + 0.1.
        assert!((t.evaluate(0.5, 5.0).pos_w.z - 0.097).abs() < 1e-15);
    }

    #[test]
    fn lower_target_descends_from_apex() {
        // Stepping down: apex is above lift-off.
        let t = SwingTrajectory::new(
            Vector3::new(0.0, 0.0, 0.05),
            Vector3::new(0.1, 0.0, -0.05),
            0.1,
        );
        assert!((t.apex_height_w() - 0.15).abs() < 1e-15);
        assert!((t.evaluate(0.5, 1.0).pos_w.z - 0.15).abs() < 1e-15);
        assert!((t.evaluate(1.0, 1.0).pos_w.z + 0.05).abs() < 1e-15);
        // Monotone rise then fall.
        let mut prev = t.evaluate(0.0, 1.0).pos_w.z;
        for i in 1..=50 {
            let z = t.evaluate(f64::from(i) / 100.0, 1.0).pos_w.z;
            assert!(z >= prev);
            prev = z;
        }
        for i in 51..=100 {
            let z = t.evaluate(f64::from(i) / 100.0, 1.0).pos_w.z;
            assert!(z <= prev);
            prev = z;
        }
    }
}
