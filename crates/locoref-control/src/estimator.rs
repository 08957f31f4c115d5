//! Base state estimation from what a robot measures: orientation and angular velocity from the
//! IMU, base position and velocity from a linear Kalman filter that integrates the IMU's
//! acceleration and corrects it with the leg kinematics of the feet in contact.
//!
//! The filter follows the linear position/velocity estimator of MIT Cheetah-Software
//! (Bledt et al., "MIT Cheetah 3: Design and Control of a Robust, Dynamic Quadruped Robot",
//! IROS 2018): state x = [p_w, v_w, p_foot,w × 4] (18), the prediction
//! p⁺ = p + Δt·v, v⁺ = v + Δt·(R_wb·f_b + g_w) from the accelerometer's specific force f_b, feet
//! fixed in the world; 28 measurements per tick: each foot's position relative to the base
//! (p_foot − p = R_wb·r_b(q), from the encoders), the base velocity that foot implies if it does
//! not slip (v = −(ω_w × r_w + R_wb·J_leg·q̇)), and its height (z = ground height). A foot that is
//! not trusted to be in contact (swing, or stance just begun or about to end) gets its foot
//! process noise and its measurement noise inflated, so it follows its kinematics and does not
//! pull the base. Fixed-size matrices: allocation-free at 500 Hz.

use crate::types::{RobotState, SensorReadings, GRAVITY, NLEGS};
use nalgebra::{Cholesky, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

const NX: usize = 18;
const NY: usize = 28;
type VecX = SVector<f64, NX>;
type MatX = SMatrix<f64, NX, NX>;
type VecY = SVector<f64, NY>;
type MatYX = SMatrix<f64, NY, NX>;
type MatY = SMatrix<f64, NY, NY>;

/// Noise parameters of the base position/velocity filter (standard deviations; continuous-time
/// process noise densities scale with √Δt).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorConfig {
    /// |g| (m/s²) the accelerometer's specific force is corrected by.
    pub gravity: f64,
    /// Process noise of the base position (m/√s).
    pub position_process_noise: f64,
    /// Process noise of the base velocity, the accelerometer's error density (m/s/√s).
    pub velocity_process_noise: f64,
    /// Process noise of a trusted foot's position (m/√s): slip.
    pub foot_process_noise: f64,
    /// Noise of a foot's kinematic position relative to the base (m).
    pub foot_position_noise: f64,
    /// Noise of the horizontal base velocity a stance foot implies (m/s).
    pub foot_velocity_noise: f64,
    /// Noise of the vertical base velocity a stance foot implies (m/s): larger, since a foot
    /// pressed into a compliant ground moves vertically through its stance.
    pub foot_vertical_velocity_noise: f64,
    /// Noise of a stance foot's height above the ground (m).
    pub foot_height_noise: f64,
    /// Factor on a foot's noises when it is not trusted at all (trust 0): 1 + (1 − trust)·this.
    pub untrusted_inflation: f64,
    /// Fraction of the stance phase over which trust ramps from 0 to 1 after touch-down and back
    /// to 0 before lift-off.
    pub trust_window: f64,
    /// Height of the ground under stance feet (m, world frame; flat ground), or with
    /// `ground_from_feet` the height assumed under every foot at a reset.
    pub ground_height: f64,
    /// Take the ground height under each stance foot from that foot itself (the trust-weighted
    /// mean of its kinematic height over the stance, lowered by `stance_foot_height`), not the
    /// flat `ground_height` (off: the paper-era filter, for flat ground only; not written when
    /// off).
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub ground_from_feet: bool,
    /// Height of a stance foot's point (the foot site, the sphere's centre) above the ground
    /// (m): 0.008 on the Go2 model's compliant contact in a 0.8 m/s trot (its 0.022 m sphere
    /// sinks ≈ 0.014 m); a rigid foot would give its radius.
    pub stance_foot_height: f64,
    /// Distance from a stance foot's centre to the point of it at rest on the ground (m): the
    /// kinematic velocity is that point's, v_centre − ω_calf × (r ẑ), not the centre's.
    pub foot_rolling_radius: f64,
    /// Initial standard deviation of the base velocity (m/s).
    pub initial_velocity_std: f64,
    /// Initial standard deviation of the base and foot positions (m).
    pub initial_position_std: f64,
    /// Impact detection (0: off, the paper-era filter): when the trusted stance feet's mean
    /// kinematic base velocity differs from the predicted one by more than this (m/s), the
    /// velocity covariance is inflated by the squared difference, so the legs' velocity
    /// dominates the accelerometer-propagated one after a push (an instantaneous velocity
    /// change is invisible to the accelerometer).
    pub impact_velocity_threshold: f64,
    /// Weight given to the vertical axis in the impact test's distance (the legs' vertical
    /// velocity is noisy on compliant ground): |d| = √(dx² + dy² + (w·dz)²).
    pub impact_vertical_weight: f64,
    /// Foot contact force (N) below which a scheduled stance foot is not trusted at all, when
    /// the readings carry foot force sensors (`SensorReadings::foot_force`; 0: the schedule
    /// alone decides, the paper-era filter).
    pub contact_force_threshold: f64,
    /// With foot force sensors: when every foot the schedule trusts to stand reads less than
    /// `contact_force_threshold` (the whole robot in the air, as after an upward push), the
    /// feet keep their schedule's trust, as without the sensors, so the ground stays within a
    /// leg's reach of the estimate instead of the estimate free-falling through it (off: no
    /// foot is trusted in flight; not written when off).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub airborne_schedule_trust: bool,
    /// With `airborne_schedule_trust`: the schedule's trust only for the vertical rows (each
    /// foot's height and its vertical offset from the base), the per-foot rule kept for the
    /// horizontal offsets and every velocity (the height cannot free-fall, a sliding foot's
    /// velocity stays untrusted; not written when off).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub airborne_vertical_only: bool,
    /// Contact trust from which a foot takes part in the impact test.
    pub impact_foot_trust: f64,
    /// Feet that must take part for an impact to be declared.
    pub impact_min_feet: u32,
    /// How far (a fraction of the mean difference's size) each foot's implied velocity may be
    /// from the feet's mean for them to agree on an impact.
    pub impact_agreement: f64,
}

impl Default for EstimatorConfig {
    fn default() -> Self {
        Self {
            gravity: GRAVITY,
            position_process_noise: 0.02,
            velocity_process_noise: 0.2,
            foot_process_noise: 0.02,
            foot_position_noise: 0.002,
            foot_velocity_noise: 0.2,
            foot_vertical_velocity_noise: 2.0,
            foot_height_noise: 0.005,
            untrusted_inflation: 1.0e4,
            trust_window: 0.2,
            ground_height: 0.0,
            ground_from_feet: false,
            stance_foot_height: 0.008,
            foot_rolling_radius: 0.008,
            initial_velocity_std: 0.5,
            initial_position_std: 0.05,
            impact_velocity_threshold: 0.0,
            impact_vertical_weight: 1.0,
            contact_force_threshold: 0.0,
            airborne_schedule_trust: false,
            airborne_vertical_only: false,
            impact_foot_trust: 0.5,
            impact_min_feet: 2,
            impact_agreement: 0.3,
        }
    }
}

impl EstimatorConfig {
    /// Checks that every noise is positive and finite and the trust window in (0, 0.5].
    pub fn validate(&self) -> Result<(), String> {
        for (name, v) in [
            ("gravity", self.gravity),
            ("position_process_noise", self.position_process_noise),
            ("velocity_process_noise", self.velocity_process_noise),
            ("foot_process_noise", self.foot_process_noise),
            ("foot_position_noise", self.foot_position_noise),
            ("foot_velocity_noise", self.foot_velocity_noise),
            (
                "foot_vertical_velocity_noise",
                self.foot_vertical_velocity_noise,
            ),
            ("foot_height_noise", self.foot_height_noise),
            ("initial_velocity_std", self.initial_velocity_std),
            ("initial_position_std", self.initial_position_std),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("env.estimator.{name} must be > 0, got {v}"));
            }
        }
        if !(self.untrusted_inflation.is_finite() && self.untrusted_inflation >= 0.0) {
            return Err(format!(
                "env.estimator.untrusted_inflation must be >= 0, got {}",
                self.untrusted_inflation
            ));
        }
        if !(self.trust_window > 0.0 && self.trust_window <= 0.5) {
            return Err(format!(
                "env.estimator.trust_window must be in (0, 0.5], got {}",
                self.trust_window
            ));
        }
        if !(self.foot_rolling_radius.is_finite() && self.foot_rolling_radius >= 0.0) {
            return Err(format!(
                "env.estimator.foot_rolling_radius must be >= 0, got {}",
                self.foot_rolling_radius
            ));
        }
        for (name, v) in [
            ("impact_velocity_threshold", self.impact_velocity_threshold),
            ("impact_vertical_weight", self.impact_vertical_weight),
            ("impact_foot_trust", self.impact_foot_trust),
            ("contact_force_threshold", self.contact_force_threshold),
            ("impact_agreement", self.impact_agreement),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("env.estimator.{name} must be >= 0, got {v}"));
            }
        }
        if self.airborne_schedule_trust && self.contact_force_threshold <= 0.0 {
            return Err(
                "env.estimator.airborne_schedule_trust needs foot force sensors read \
                 (env.estimator.contact_force_threshold > 0)"
                    .into(),
            );
        }
        if self.airborne_vertical_only && !self.airborne_schedule_trust {
            return Err(
                "env.estimator.airborne_vertical_only qualifies airborne_schedule_trust, which is off"
                    .into(),
            );
        }
        if !(self.ground_height.is_finite() && self.stance_foot_height.is_finite()) {
            return Err("env.estimator.ground_height and stance_foot_height must be finite".into());
        }
        Ok(())
    }

    /// Contact trust of a leg from the gait schedule and, when measured, its contact force:
    /// [`stance_trust`](Self::stance_trust), zeroed where the force sensor reads less than
    /// `contact_force_threshold` (a foot in the air while scheduled to stand).
    pub fn contact_trust(
        &self,
        in_stance: bool,
        stance_progress: f64,
        foot_force: Option<f64>,
    ) -> f64 {
        self.felt(self.stance_trust(in_stance, stance_progress), foot_force)
    }

    /// A schedule trust `t`, zeroed where the force sensor reads below the threshold.
    fn felt(&self, t: f64, foot_force: Option<f64>) -> f64 {
        match foot_force {
            Some(f) if self.contact_force_threshold > 0.0 && f < self.contact_force_threshold => {
                0.0
            }
            _ => t,
        }
    }

    /// Every leg's [`contact_trust`](Self::contact_trust) for the horizontal and velocity rows
    /// and for the vertical rows, except that with `airborne_schedule_trust`, when the
    /// schedule trusts some foot to stand and the force sensors zero every such foot (the
    /// robot in the air), each keeps its schedule's trust (for the vertical rows only with
    /// `airborne_vertical_only`).
    pub fn contact_trusts(
        &self,
        in_stance: [bool; NLEGS],
        stance_progress: [f64; NLEGS],
        foot_force: Option<[f64; NLEGS]>,
    ) -> ([f64; NLEGS], [f64; NLEGS]) {
        let schedule: [f64; NLEGS] =
            std::array::from_fn(|l| self.stance_trust(in_stance[l], stance_progress[l]));
        let felt: [f64; NLEGS] =
            std::array::from_fn(|l| self.felt(schedule[l], foot_force.map(|f| f[l])));
        let airborne = schedule.iter().any(|&t| t > 0.0) && felt.iter().all(|&t| t == 0.0);
        match (
            self.airborne_schedule_trust && airborne,
            self.airborne_vertical_only,
        ) {
            (false, _) => (felt, felt),
            (true, false) => (schedule, schedule),
            (true, true) => (felt, schedule),
        }
    }

    /// Contact trust of a leg from the gait schedule: 0 in swing; in stance (progress s in
    /// [0, 1]) a ramp min(s, 1 − s)/window, capped at 1.
    pub fn stance_trust(&self, in_stance: bool, stance_progress: f64) -> f64 {
        if !in_stance {
            return 0.0;
        }
        let s = stance_progress.clamp(0.0, 1.0);
        (s.min(1.0 - s) / self.trust_window).min(1.0)
    }
}

/// Each foot's position and velocity relative to the base origin, in world-aligned axes, from
/// the joint encoders, the IMU's orientation and gyroscope: r_w = R_wb·r_b(q) and
/// ṙ_w = ω_w × r_w + R_wb·J_leg(q)·q̇ (what a dynamics snapshot at the measured joints gives
/// as `foot_pos_w − pos_w` and `J·ν − v_w`).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LegKinematics {
    /// p_foot − p_base (m), paper leg order.
    pub foot_rel_w: [Vector3<f64>; NLEGS],
    /// d/dt (p_foot − p_base) (m/s), paper leg order.
    pub foot_rel_vel_w: [Vector3<f64>; NLEGS],
}

/// The linear Kalman filter of the base position and velocity (see the module docs).
#[derive(Debug, Clone)]
pub struct StateEstimator {
    cfg: EstimatorConfig,
    x: VecX,
    p: MatX,
    initialized: bool,
    /// Ticks whose update was skipped because the innovation covariance was not positive
    /// definite (numerical failure; the prediction is kept).
    skipped_updates: u64,
    /// Ticks at which an impact was detected (see `impact_velocity_threshold`).
    impacts: u64,
    /// Ground height under each foot (m, world; `ground_from_feet`): latched at touch-down.
    ground_w: [f64; NLEGS],
    /// Whether each foot was trusted at the last tick (a touch-down is the first trusted tick).
    trusted: [bool; NLEGS],
    /// Per foot over its current stance: Σ trust and Σ trust·(kinematic foot height).
    stance_sum: [[f64; 2]; NLEGS],
}

impl StateEstimator {
    /// A filter with `cfg`'s noises; call [`reset`](Self::reset) before the first step.
    pub fn new(cfg: &EstimatorConfig) -> Self {
        Self {
            cfg: cfg.clone(),
            x: VecX::zeros(),
            p: MatX::identity(),
            initialized: false,
            skipped_updates: 0,
            impacts: 0,
            ground_w: [cfg.ground_height; NLEGS],
            trusted: [false; NLEGS],
            stance_sum: [[0.0; 2]; NLEGS],
        }
    }

    /// The filter's parameters.
    pub fn config(&self) -> &EstimatorConfig {
        &self.cfg
    }

    /// Starts at base position `pos_w` and velocity `vel_w` with the feet where the kinematics
    /// put them, and the initial covariance of the configuration.
    pub fn reset(&mut self, pos_w: &Vector3<f64>, vel_w: &Vector3<f64>, kin: &LegKinematics) {
        self.x.fixed_rows_mut::<3>(0).copy_from(pos_w);
        self.x.fixed_rows_mut::<3>(3).copy_from(vel_w);
        for leg in 0..NLEGS {
            self.x
                .fixed_rows_mut::<3>(6 + 3 * leg)
                .copy_from(&(pos_w + kin.foot_rel_w[leg]));
        }
        let (sp, sv) = (self.cfg.initial_position_std, self.cfg.initial_velocity_std);
        self.p = MatX::zeros();
        for i in 0..NX {
            self.p[(i, i)] = if (3..6).contains(&i) {
                sv * sv
            } else {
                sp * sp
            };
        }
        self.initialized = true;
        self.skipped_updates = 0;
        self.impacts = 0;
        self.ground_w = [self.cfg.ground_height; NLEGS];
        self.trusted = [false; NLEGS];
        self.stance_sum = [[0.0; 2]; NLEGS];
    }

    /// Starts from the kinematics alone: horizontal position `xy`, zero velocity, height from
    /// the trusted feet standing on the ground (`ground_height − mean r_z`).
    pub fn reset_from_kinematics(&mut self, xy: [f64; 2], kin: &LegKinematics) {
        let z = self.cfg.ground_height + self.cfg.stance_foot_height
            - kin.foot_rel_w.iter().map(|r| r.z).sum::<f64>() / NLEGS as f64;
        self.reset(&Vector3::new(xy[0], xy[1], z), &Vector3::zeros(), kin);
    }

    /// Whether [`reset`](Self::reset) has been called.
    pub fn is_initialized(&self) -> bool {
        self.initialized
    }

    /// Estimated base position, world frame (m).
    pub fn position_w(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(0).into_owned()
    }

    /// Estimated base velocity, world frame (m/s).
    pub fn velocity_w(&self) -> Vector3<f64> {
        self.x.fixed_rows::<3>(3).into_owned()
    }

    /// Estimated position of a foot, world frame (m).
    pub fn foot_w(&self, leg: usize) -> Vector3<f64> {
        self.x.fixed_rows::<3>(6 + 3 * leg).into_owned()
    }

    /// Standard deviations of the base position and velocity estimates.
    pub fn std_devs(&self) -> (Vector3<f64>, Vector3<f64>) {
        let d = |i: usize| self.p[(i, i)].max(0.0).sqrt();
        (
            Vector3::new(d(0), d(1), d(2)),
            Vector3::new(d(3), d(4), d(5)),
        )
    }

    /// Updates that were skipped for a non-positive-definite innovation covariance.
    pub fn skipped_updates(&self) -> u64 {
        self.skipped_updates
    }

    /// The ground height (m, world) the filter assumes under each foot's last touch-down
    /// (`ground_from_feet`; otherwise `ground_height` for all).
    pub fn ground_heights_w(&self) -> [f64; NLEGS] {
        self.ground_w
    }

    /// Ticks since the last reset at which an impact inflated the velocity covariance.
    pub fn impacts(&self) -> u64 {
        self.impacts
    }

    /// One tick of `dt` seconds: predicts with the accelerometer reading (specific force,
    /// body frame) rotated by `readings`' orientation, then corrects with the feet's kinematics
    /// weighted by their contact `trust` in [0, 1]. Non-finite input leaves the estimate at its
    /// prediction from the last velocity (and returns `false`).
    pub fn step(
        &mut self,
        dt: f64,
        readings: &SensorReadings,
        kin: &LegKinematics,
        trust: &[f64; NLEGS],
    ) -> bool {
        self.step_split(dt, readings, kin, trust, trust)
    }

    /// [`step`](Self::step) with a separate contact trust for the vertical rows (each foot's
    /// height and its vertical offset from the base): `vertical` (see
    /// [`EstimatorConfig::contact_trusts`]).
    pub fn step_split(
        &mut self,
        dt: f64,
        readings: &SensorReadings,
        kin: &LegKinematics,
        trust: &[f64; NLEGS],
        vertical: &[f64; NLEGS],
    ) -> bool {
        debug_assert!(self.initialized, "StateEstimator::step before reset");
        let finite = readings.is_finite()
            && kin
                .foot_rel_w
                .iter()
                .chain(kin.foot_rel_vel_w.iter())
                .all(|v| v.iter().all(|x| x.is_finite()))
            && trust.iter().chain(vertical).all(|t| t.is_finite())
            && dt.is_finite()
            && dt > 0.0;
        let accel_w = if finite {
            readings.imu_quat_wb * readings.accel_b + Vector3::new(0.0, 0.0, -self.cfg.gravity)
        } else {
            Vector3::zeros()
        };
        self.predict(dt, &accel_w, trust, vertical);
        if finite {
            self.correct(kin, trust, vertical);
        }
        finite
    }

    fn inflation(&self, trust: f64) -> f64 {
        1.0 + (1.0 - trust.clamp(0.0, 1.0)) * self.cfg.untrusted_inflation
    }

    fn predict(
        &mut self,
        dt: f64,
        accel_w: &Vector3<f64>,
        trust: &[f64; NLEGS],
        vertical: &[f64; NLEGS],
    ) {
        // x⁺ = A x + B a: p += dt v (+ dt²/2 a), v += dt a; feet fixed.
        let v = self.velocity_w();
        for k in 0..3 {
            self.x[k] += dt * v[k] + 0.5 * dt * dt * accel_w[k];
            self.x[3 + k] += dt * accel_w[k];
        }
        // P⁺ = A P Aᵀ + Q with A = I + dt·E (E maps v into p): only the p rows and columns
        // change, so apply it in place instead of two dense products.
        for c in 0..NX {
            for k in 0..3 {
                let add = dt * self.p[(3 + k, c)];
                self.p[(k, c)] += add;
            }
        }
        for r in 0..NX {
            for k in 0..3 {
                let add = dt * self.p[(r, 3 + k)];
                self.p[(r, k)] += add;
            }
        }
        let c = &self.cfg;
        for k in 0..3 {
            self.p[(k, k)] += c.position_process_noise.powi(2) * dt;
            self.p[(3 + k, 3 + k)] += c.velocity_process_noise.powi(2) * dt;
        }
        for leg in 0..NLEGS {
            for k in 0..3 {
                let t = if k == 2 { vertical[leg] } else { trust[leg] };
                let i = 6 + 3 * leg + k;
                self.p[(i, i)] += c.foot_process_noise.powi(2) * dt * self.inflation(t);
            }
        }
    }

    /// The impact test (`impact_velocity_threshold`): every foot trusted to stand (trust at
    /// least `impact_foot_trust`, at least `impact_min_feet` of them) implies a base velocity
    /// farther than the threshold from the prediction, and they agree with their mean within
    /// `impact_agreement` of its size — a push moves the base against all planted feet alike,
    /// while a foot that lifts or slips early disagrees with the others. Then the velocity
    /// variances grow by the mean difference squared per axis, so the correction that follows
    /// moves the estimate most of the way to the legs' velocity at once.
    fn inflate_on_impact(&mut self, kin: &LegKinematics, trust: &[f64; NLEGS]) {
        let c = &self.cfg;
        if c.impact_velocity_threshold <= 0.0 {
            return;
        }
        let v = self.velocity_w();
        let norm = |d: &Vector3<f64>| {
            let wz = c.impact_vertical_weight * d.z;
            (d.x * d.x + d.y * d.y + wz * wz).sqrt()
        };
        let mut d = [Vector3::zeros(); NLEGS];
        let mut standing = [false; NLEGS];
        let mut n = 0usize;
        let mut mean = Vector3::zeros();
        for leg in 0..NLEGS {
            if trust[leg] >= c.impact_foot_trust {
                d[leg] = -kin.foot_rel_vel_w[leg] - v;
                if norm(&d[leg]) <= c.impact_velocity_threshold {
                    return;
                }
                standing[leg] = true;
                mean += d[leg];
                n += 1;
            }
        }
        if n == 0 || n < c.impact_min_feet as usize {
            return;
        }
        mean /= n as f64;
        let size = norm(&mean);
        for leg in 0..NLEGS {
            if standing[leg] && norm(&(d[leg] - mean)) > c.impact_agreement * size {
                return;
            }
        }
        for k in 0..3 {
            self.p[(3 + k, 3 + k)] += mean[k] * mean[k];
        }
        self.impacts += 1;
    }

    fn correct(&mut self, kin: &LegKinematics, trust: &[f64; NLEGS], vertical: &[f64; NLEGS]) {
        self.inflate_on_impact(kin, trust);
        let c = &self.cfg;
        let mut y = VecY::zeros();
        let mut h = MatYX::zeros();
        let mut r = MatY::zeros();
        for leg in 0..NLEGS {
            let f = 6 + 3 * leg;
            let s = self.inflation(trust[leg]);
            let sz = self.inflation(vertical[leg]);
            for k in 0..3 {
                // foot − base = r_w
                let i = 3 * leg + k;
                y[i] = kin.foot_rel_w[leg][k];
                h[(i, k)] = -1.0;
                h[(i, f + k)] = 1.0;
                r[(i, i)] = c.foot_position_noise.powi(2) * if k == 2 { sz } else { s };
                // base velocity = −ṙ_w (the foot does not slip)
                let i = 12 + 3 * leg + k;
                y[i] = -kin.foot_rel_vel_w[leg][k];
                h[(i, 3 + k)] = 1.0;
                let sv = if k == 2 {
                    c.foot_vertical_velocity_noise
                } else {
                    c.foot_velocity_noise
                };
                r[(i, i)] = sv * sv * s;
            }
            // foot height = ground height; for a foot not trusted to stand, blended towards its
            // own estimate, so a swing foot is not pulled to the ground
            let i = 24 + leg;
            let t = vertical[leg].clamp(0.0, 1.0);
            let ground = if c.ground_from_feet {
                // the ground is where the foot stands: the trust-weighted mean of its kinematic
                // height over this stance so far (from its first trusted tick), lowered by the
                // stance foot height — the stance's mean, as `stance_foot_height` is
                if t > 0.0 {
                    let z = self.x[2] + kin.foot_rel_w[leg].z;
                    if !self.trusted[leg] {
                        self.stance_sum[leg] = [0.0, 0.0];
                    }
                    self.stance_sum[leg][0] += t;
                    self.stance_sum[leg][1] += t * z;
                    self.ground_w[leg] =
                        self.stance_sum[leg][1] / self.stance_sum[leg][0] - c.stance_foot_height;
                }
                self.trusted[leg] = t > 0.0;
                self.ground_w[leg]
            } else {
                c.ground_height
            };
            y[i] = t * (ground + c.stance_foot_height) + (1.0 - t) * self.x[f + 2];
            h[(i, f + 2)] = 1.0;
            r[(i, i)] = c.foot_height_noise.powi(2) * sz;
        }
        let ph_t = self.p * h.transpose(); // 18 × 28
        let s = h * ph_t + r;
        let Some(chol) = Cholesky::new(s) else {
            self.skipped_updates += 1;
            return;
        };
        // K = P Hᵀ S⁻¹ (S symmetric): Kᵀ = S⁻¹ H P.
        let k_t = chol.solve(&ph_t.transpose());
        let innovation = y - h * self.x;
        self.x += k_t.transpose() * innovation;
        // P = (I − K H) P, symmetrized.
        let kh = k_t.transpose() * h;
        self.p -= kh * self.p;
        self.p = 0.5 * (self.p + self.p.transpose());
    }

    /// The state the controller and the policy read: the filter's position and velocity, the
    /// IMU's orientation and angular velocity, the encoders' joint positions and velocities.
    pub fn write_state(&self, readings: &SensorReadings, out: &mut RobotState) {
        out.pos_w = self.position_w();
        out.vel_w = self.velocity_w();
        out.quat_wb = readings.imu_quat_wb;
        out.omega_b = readings.gyro_b;
        out.q = readings.q;
        out.qd = readings.qd;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    /// The defaults with the scripted worlds' feet points on the ground itself.
    fn test_cfg() -> EstimatorConfig {
        EstimatorConfig {
            stance_foot_height: 0.0,
            ..EstimatorConfig::default()
        }
    }

    /// Nominal stance feet relative to the base, body frame (FR, FL, HR, HL).
    fn feet_b() -> [Vector3<f64>; 4] {
        [
            Vector3::new(0.19, -0.14, -0.30),
            Vector3::new(0.19, 0.14, -0.30),
            Vector3::new(-0.19, -0.14, -0.30),
            Vector3::new(-0.19, 0.14, -0.30),
        ]
    }

    fn standing_readings() -> SensorReadings {
        SensorReadings::default()
    }

    /// Scripted world: the base moves at constant `v` at height 0.30, the four feet stand
    /// still on the ground at their nominal places at t = 0.
    fn kinematics_at(t: f64, v: &Vector3<f64>) -> LegKinematics {
        let p = Vector3::new(0.0, 0.0, 0.30) + t * v;
        let base0 = Vector3::new(0.0, 0.0, 0.30);
        let mut k = LegKinematics::default();
        for (leg, fb) in feet_b().iter().enumerate() {
            let foot = base0 + fb;
            k.foot_rel_w[leg] = foot - p;
            k.foot_rel_vel_w[leg] = -v;
        }
        k
    }

    /// Scripted trot up a ramp of gradient `grad` at forward speed `v`: the base keeps 0.30 m
    /// above the ramp; diagonal pairs alternate every 0.25 s, a stance foot stays where it
    /// touched down (on the ramp), a swing foot moves in a straight line to its next touch-down
    /// 0.125 m ahead of its nominal place. Returns the base position and the kinematics at t,
    /// and each leg's (in stance, stance progress).
    fn ramp_trot(t: f64, v: f64, grad: f64) -> (Vector3<f64>, LegKinematics, [(bool, f64); 4]) {
        let half = 0.25;
        let ground = |x: f64| grad * x;
        let base = Vector3::new(v * t, 0.0, 0.30 + ground(v * t));
        let mut k = LegKinematics::default();
        let mut phase = [(false, 0.0); 4];
        for (leg, fb) in feet_b().iter().enumerate() {
            // FR + HL in stance in even half-cycles, FL + HR in odd ones
            let pair = usize::from(leg == 1 || leg == 2);
            let n = (t / half).floor() as i64;
            let u = t / half - n as f64;
            let stance = (n as usize + pair).is_multiple_of(2);
            // a foot touching down at time τ lands at its nominal place under the base at the
            // middle of the stance that follows: x = fb.x + v (τ + half/2)
            let foot_at = |touch: f64| {
                let x = fb.x + v * (touch + 0.5 * half);
                Vector3::new(x, fb.y, ground(x))
            };
            let foot = if stance {
                foot_at(n as f64 * half)
            } else {
                let (from, to) = (
                    foot_at((n - 1) as f64 * half),
                    foot_at((n + 1) as f64 * half),
                );
                let lift = Vector3::new(0.0, 0.0, 0.06 * (std::f64::consts::PI * u).sin());
                from + u * (to - from) + lift
            };
            let vel = if stance {
                Vector3::zeros()
            } else {
                let d = foot_at((n + 1) as f64 * half) - foot_at((n - 1) as f64 * half);
                let lift = 0.06 * std::f64::consts::PI / half * (std::f64::consts::PI * u).cos();
                d / half + Vector3::new(0.0, 0.0, lift)
            };
            let v_base = Vector3::new(v, 0.0, grad * v);
            k.foot_rel_w[leg] = foot - base;
            k.foot_rel_vel_w[leg] = vel - v_base;
            phase[leg] = (stance, u);
        }
        (base, k, phase)
    }

    #[test]
    fn ground_from_feet_tracks_the_height_up_a_ramp() {
        // 0.5 m/s up a 10° ramp for 3 s: the base climbs 0.26 m
        let (v, grad, dt) = (0.5, 10f64.to_radians().tan(), 0.002);
        let run = |from_feet: bool| {
            let cfg = EstimatorConfig {
                ground_from_feet: from_feet,
                ..test_cfg()
            };
            let mut est = StateEstimator::new(&cfg);
            let (p0, k0, _) = ramp_trot(0.0, v, grad);
            est.reset(&p0, &Vector3::new(v, 0.0, grad * v), &k0);
            let r = standing_readings(); // constant velocity: the accelerometer reads +g
            let mut worst: f64 = 0.0;
            for i in 1..=1500 {
                let t = i as f64 * dt;
                let (p, kin, phase) = ramp_trot(t, v, grad);
                let trust = phase.map(|(st, u)| cfg.stance_trust(st, u));
                assert!(est.step(dt, &r, &kin, &trust));
                worst = worst.max((est.position_w().z - p.z).abs());
            }
            let (p, _, _) = ramp_trot(1500.0 * dt, v, grad);
            (est.position_w().z - p.z, worst, est.ground_heights_w(), p)
        };
        let (err, worst, ground, p) = run(true);
        assert!(
            err.abs() < 0.01 && worst < 0.02,
            "error {err}, worst {worst}"
        );
        // the latched ground heights are the ramp's under the feet that last touched down
        for (leg, g) in ground.iter().enumerate() {
            let x_ramp = g / grad;
            assert!(
                (x_ramp - p.x).abs() < 0.5,
                "leg {leg}: ground {g} at x {}",
                p.x
            );
        }
        // the flat-ground filter is pulled down towards z = ground_height
        let (err_flat, _, ground_flat, _) = run(false);
        assert!(err_flat < -0.1, "flat-ground filter error {err_flat}");
        assert_eq!(ground_flat, [0.0; 4]);
    }

    #[test]
    fn ground_from_feet_changes_nothing_on_flat_ground() {
        // on flat ground every touch-down latches the ground it landed on: 0
        let (v, dt) = (0.5, 0.002);
        let mut states = Vec::new();
        for from_feet in [false, true] {
            let cfg = EstimatorConfig {
                ground_from_feet: from_feet,
                ..test_cfg()
            };
            let mut est = StateEstimator::new(&cfg);
            let (p0, k0, _) = ramp_trot(0.0, v, 0.0);
            est.reset(&p0, &Vector3::new(v, 0.0, 0.0), &k0);
            for i in 1..=500 {
                let (_, kin, phase) = ramp_trot(i as f64 * dt, v, 0.0);
                let trust = phase.map(|(st, u)| cfg.stance_trust(st, u));
                est.step(dt, &standing_readings(), &kin, &trust);
            }
            let g = est.ground_heights_w();
            assert!(
                g.iter().all(|g| g.abs() < 3e-3),
                "{g:?} {}",
                est.position_w()
            );
            states.push(est.position_w());
        }
        assert!((states[0] - states[1]).norm() < 3e-3, "{states:?}");
    }

    #[test]
    fn converges_to_the_scripted_velocity_and_height() {
        let cfg = test_cfg();
        let mut est = StateEstimator::new(&cfg);
        let v = Vector3::new(0.6, -0.2, 0.0);
        let dt = 0.002;
        // start wrong: at rest and 5 cm too low
        let k0 = kinematics_at(0.0, &v);
        est.reset(&Vector3::new(0.0, 0.0, 0.25), &Vector3::zeros(), &k0);
        let r = standing_readings();
        for i in 1..=250 {
            let kin = kinematics_at(i as f64 * dt, &v);
            assert!(est.step(dt, &r, &kin, &[1.0; 4]));
        }
        // 0.5 s later: velocity and height are the scripted ones
        assert!((est.velocity_w() - v).norm() < 1e-3, "{}", est.velocity_w());
        assert!(
            (est.position_w().z - 0.30).abs() < 1e-3,
            "{}",
            est.position_w()
        );
        let (sp, sv) = est.std_devs();
        assert!(sv.norm() < 0.1 && sp.z < 0.01, "{sp} {sv}");
        assert_eq!(est.skipped_updates(), 0);
    }

    #[test]
    fn a_constant_acceleration_is_tracked_with_legs_and_imu_agreeing() {
        // Base accelerating forward at 1 m/s² while the feet stay put: the accelerometer reads
        // a − g = (1, 0, 9.81) in a level body; the legs give v = a·t.
        let cfg = test_cfg();
        let mut est = StateEstimator::new(&cfg);
        let a = 1.0;
        let dt = 0.002;
        let base0 = Vector3::new(0.0, 0.0, 0.30);
        let kin = |t: f64| {
            let p = base0 + Vector3::new(0.5 * a * t * t, 0.0, 0.0);
            let v = Vector3::new(a * t, 0.0, 0.0);
            let mut k = LegKinematics::default();
            for (leg, fb) in feet_b().iter().enumerate() {
                k.foot_rel_w[leg] = base0 + fb - p;
                k.foot_rel_vel_w[leg] = -v;
            }
            k
        };
        est.reset(&base0, &Vector3::zeros(), &kin(0.0));
        let r = SensorReadings {
            accel_b: Vector3::new(a, 0.0, cfg.gravity),
            ..SensorReadings::default()
        };
        for i in 1..=500 {
            est.step(dt, &r, &kin(i as f64 * dt), &[1.0; 4]);
        }
        let t = 1.0;
        assert!(
            (est.velocity_w().x - a * t).abs() < 1e-3,
            "{}",
            est.velocity_w()
        );
        assert!((est.position_w().x - 0.5 * a * t * t).abs() < 1e-3);
    }

    #[test]
    fn an_untrusted_swinging_foot_does_not_pull_the_base() {
        let cfg = test_cfg();
        let mut est = StateEstimator::new(&cfg);
        let dt = 0.002;
        let still = Vector3::zeros();
        est.reset(
            &Vector3::new(0.0, 0.0, 0.30),
            &still,
            &kinematics_at(0.0, &still),
        );
        let r = standing_readings();
        for i in 1..=500 {
            let t = i as f64 * dt;
            let mut kin = kinematics_at(t, &still);
            // FR swings: lifted and moving forward fast, relative to a base at rest
            kin.foot_rel_w[0] += Vector3::new(0.3 * t, 0.0, 0.05);
            kin.foot_rel_vel_w[0] = Vector3::new(0.3, 0.0, 0.0);
            est.step(dt, &r, &kin, &[0.0, 1.0, 1.0, 1.0]);
        }
        assert!(est.velocity_w().norm() < 1e-3, "{}", est.velocity_w());
        assert!((est.position_w() - Vector3::new(0.0, 0.0, 0.30)).norm() < 1e-3);
        // and the swing foot's state follows its kinematics
        let want = Vector3::new(0.19 + 0.3, -0.14, 0.05);
        assert!((est.foot_w(0) - want).norm() < 2e-3, "{}", est.foot_w(0));
    }

    #[test]
    fn a_tilted_imu_rotates_the_specific_force_into_the_world() {
        // Standing still, pitched 0.2 rad: the accelerometer's +g is along the tilted body z.
        let cfg = test_cfg();
        let mut est = StateEstimator::new(&cfg);
        let quat = UnitQuaternion::from_euler_angles(0.0, 0.2, 0.0);
        let r = SensorReadings {
            imu_quat_wb: quat,
            accel_b: quat.inverse() * Vector3::new(0.0, 0.0, cfg.gravity),
            ..SensorReadings::default()
        };
        let still = Vector3::zeros();
        let kin = kinematics_at(0.0, &still);
        est.reset(&Vector3::new(0.0, 0.0, 0.30), &still, &kin);
        // no leg correction at all (all feet untrusted): the IMU alone must not drift
        for _ in 0..500 {
            est.step(0.002, &r, &kin, &[0.0; 4]);
        }
        assert!(est.velocity_w().norm() < 1e-9, "{}", est.velocity_w());
    }

    #[test]
    fn bad_input_keeps_the_prediction_and_says_so() {
        let cfg = test_cfg();
        let mut est = StateEstimator::new(&cfg);
        let still = Vector3::zeros();
        let kin = kinematics_at(0.0, &still);
        est.reset(&Vector3::new(0.0, 0.0, 0.30), &still, &kin);
        let mut r = standing_readings();
        r.q[3] = f64::NAN;
        assert!(!est.step(0.002, &r, &kin, &[1.0; 4]));
        assert!(est.position_w().iter().all(|x| x.is_finite()));
        assert!((est.position_w() - Vector3::new(0.0, 0.0, 0.30)).norm() < 1e-12);
        let mut bad = kin;
        bad.foot_rel_vel_w[2].y = f64::INFINITY;
        assert!(!est.step(0.002, &standing_readings(), &bad, &[1.0; 4]));
        assert!(est.velocity_w().iter().all(|x| x.is_finite()));
    }

    /// Scripted velocity jump: the base trots at `v0` on four fixed feet, then at `t_jump` its
    /// velocity jumps to `v1` (an instantaneous change: the accelerometer reads nothing); the
    /// legs' kinematics show the new velocity at once. Returns the velocity error 50 ms later.
    fn error_50ms_after_a_jump(cfg: &EstimatorConfig, v1: Vector3<f64>) -> (f64, u64) {
        let mut est = StateEstimator::new(cfg);
        let dt = 0.002;
        let v0 = Vector3::new(0.8, 0.0, 0.0);
        let base0 = Vector3::new(0.0, 0.0, 0.30);
        let t_jump = 1.0;
        let pos = |t: f64| {
            if t <= t_jump {
                base0 + t * v0
            } else {
                base0 + t_jump * v0 + (t - t_jump) * v1
            }
        };
        let kin = |t: f64| {
            let v = if t <= t_jump { v0 } else { v1 };
            let p = pos(t);
            let mut k = LegKinematics::default();
            for (leg, fb) in feet_b().iter().enumerate() {
                // feet planted where they stood at t = 0, shifted with the base until the jump
                // would be a walking gait; fixed feet keep the script exact
                k.foot_rel_w[leg] = base0 + fb - p;
                k.foot_rel_vel_w[leg] = -v;
            }
            k
        };
        est.reset(&base0, &v0, &kin(0.0));
        let r = standing_readings();
        let ticks = ((t_jump + 0.050) / dt).round() as usize;
        for i in 1..=ticks {
            est.step(dt, &r, &kin(i as f64 * dt), &[1.0; 4]);
        }
        ((est.velocity_w() - v1).norm(), est.impacts())
    }

    #[test]
    fn after_a_2_m_s_jump_the_legs_velocity_dominates_within_50_ms() {
        let on = EstimatorConfig {
            impact_velocity_threshold: 0.5,
            ..test_cfg()
        };
        for dv in [
            Vector3::new(2.0, 0.0, 0.0),
            Vector3::new(0.0, -2.0, 0.0),
            Vector3::new(0.0, 0.0, -2.0),
            Vector3::new(0.0, 0.0, 2.0),
        ] {
            let v1 = Vector3::new(0.8, 0.0, 0.0) + dv;
            let (err, impacts) = error_50ms_after_a_jump(&on, v1);
            assert!(err < 0.2, "jump {dv}: error {err} m/s after 50 ms");
            assert!(impacts >= 1, "jump {dv}: no impact detected");
            // without the impact test the filter is still far off (what the test guards)
            let (err_off, impacts_off) = error_50ms_after_a_jump(&test_cfg(), v1);
            assert!(err_off > 0.2, "jump {dv}: off error {err_off}");
            assert_eq!(impacts_off, 0);
        }
        // a trot with no jump raises no impact
        let (err, impacts) = error_50ms_after_a_jump(&on, Vector3::new(0.8, 0.0, 0.0));
        assert!(err < 1e-3 && impacts == 0, "{err} {impacts}");
        let bad = EstimatorConfig {
            impact_velocity_threshold: -1.0,
            ..test_cfg()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .contains("impact_velocity_threshold"));
    }

    #[test]
    fn trust_ramps_over_the_window_and_is_zero_in_swing() {
        let cfg = test_cfg();
        assert_eq!(cfg.stance_trust(false, 0.5), 0.0);
        assert_eq!(cfg.stance_trust(true, 0.0), 0.0);
        assert!((cfg.stance_trust(true, 0.1) - 0.5).abs() < 1e-12);
        assert_eq!(cfg.stance_trust(true, 0.5), 1.0);
        // a measured contact force only takes trust away, and only with a threshold set
        assert_eq!(cfg.contact_trust(true, 0.5, Some(0.0)), 1.0);
        let felt = EstimatorConfig {
            contact_force_threshold: 20.0,
            ..cfg.clone()
        };
        assert_eq!(felt.contact_trust(true, 0.5, Some(5.0)), 0.0);
        assert_eq!(felt.contact_trust(true, 0.5, Some(80.0)), 1.0);
        assert_eq!(felt.contact_trust(true, 0.5, None), 1.0);
        assert_eq!(felt.contact_trust(false, 0.5, Some(80.0)), 0.0);
        // in flight every scheduled stance foot reads nothing: off, none is trusted; with
        // airborne_schedule_trust, the schedule's trust comes back; one foot still loaded (a
        // foot lifted early, not a flight) keeps the per-foot rule
        let stance = [true, false, false, true];
        let progress = [0.5, 0.0, 0.0, 0.05];
        let flying = Some([2.0, 0.0, 1.0, 3.0]);
        assert_eq!(
            felt.contact_trusts(stance, progress, flying),
            ([0.0; 4], [0.0; 4])
        );
        let airborne = EstimatorConfig {
            airborne_schedule_trust: true,
            ..felt.clone()
        };
        assert!(airborne.validate().is_ok());
        let schedule = [1.0, 0.0, 0.0, 0.25];
        assert_eq!(
            airborne.contact_trusts(stance, progress, flying),
            (schedule, schedule)
        );
        let vertical = EstimatorConfig {
            airborne_vertical_only: true,
            ..airborne.clone()
        };
        assert_eq!(
            vertical.contact_trusts(stance, progress, flying),
            ([0.0; 4], schedule)
        );
        let one_down = Some([80.0, 0.0, 1.0, 3.0]);
        let felt_one = [1.0, 0.0, 0.0, 0.0];
        assert_eq!(
            airborne.contact_trusts(stance, progress, one_down),
            (felt_one, felt_one)
        );
        assert_eq!(
            vertical.contact_trusts(stance, progress, one_down),
            (felt_one, felt_one)
        );
        let e = EstimatorConfig {
            airborne_vertical_only: true,
            ..felt.clone()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("airborne_vertical_only"), "{e}");
        assert_eq!(
            airborne.contact_trusts(stance, progress, None),
            felt.contact_trusts(stance, progress, None)
        );
        let e = EstimatorConfig {
            airborne_schedule_trust: true,
            ..cfg.clone()
        }
        .validate()
        .unwrap_err();
        assert!(e.contains("airborne_schedule_trust"), "{e}");
        assert!((cfg.stance_trust(true, 0.95) - 0.25).abs() < 1e-12);
        assert!(cfg.validate().is_ok());
        let bad = EstimatorConfig {
            foot_velocity_noise: 0.0,
            ..cfg
        };
        assert!(bad.validate().unwrap_err().contains("foot_velocity_noise"));
    }
}
