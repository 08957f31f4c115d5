//! Continuous gait scheduler (paper §II.C, eq. 3).
//!
//! A single normalized phase θ ∈ [0, 1) advances by δθ per 500 Hz tick; each leg ℓ sees the
//! shifted phase θ_ℓ = mod(θ − o_ℓ, 1) and is scheduled in contact while θ_ℓ < d. With the
//! paper's offsets (0 for FR and HL, 0.5 for FL and HR) and duty d = 0.5 this is a diagonal trot;
//! the policy's phase action only changes the rate δθ ∈ [0, 0.01], never the contact order.
//!
//! Leg order is the paper's: 0 FR, 1 FL, 2 HR, 3 HL. Every per-tick method is allocation-free.

/// Number of legs the scheduler drives (FR, FL, HR, HL).
const NUM_LEGS: usize = 4;

/// Largest `f64` strictly below 1, used to keep progress variables in [0, 1).
const BELOW_ONE: f64 = 1.0 - f64::EPSILON / 2.0;

/// Gait-scheduler parameters (paper §II.C); `Default` gives the paper's values.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct GaitConfig {
    /// Control period of the scheduler update (s); 0.002 s for the 500 Hz loop.
    pub dt: f64,
    /// Nominal phase increment δθ per tick at neutral action a_θ = 0 (0.005 → 0.4 s cycle).
    ///
    /// The action map is δθ = nominal · (a_θ + 1), so δθ ∈ [0, 2 · nominal] = [0, 0.01]; `step`
    /// clamps to the same range.
    pub nominal_phase_increment: f64,
    /// Duty fraction d_ℓ = d (fraction of the cycle in stance), 0.5 in the paper; must be in (0, 1).
    pub duty: f64,
    /// Per-leg phase offsets o_ℓ, order FR, FL, HR, HL; the paper's trot is [0, 0.5, 0.5, 0].
    pub offsets: [f64; 4],
    /// Cap (s) on the stance/swing duration estimates T_st, T_sw (not in the paper).
    ///
    /// At δθ = 0 (policy pauses the gait) or a very slow rate, d·dt/δθ is infinite or huge; the
    /// estimates fed to the footstep planner (eq. 4–5) and the swing trajectory are saturated
    /// here instead. 1.0 s is 5× the neutral 0.2 s phase.
    pub max_phase_duration: f64,
}

impl Default for GaitConfig {
    fn default() -> Self {
        Self {
            dt: 0.002,
            nominal_phase_increment: 0.005,
            duty: 0.5,
            offsets: [0.0, 0.5, 0.5, 0.0],
            max_phase_duration: 1.0,
        }
    }
}

impl GaitConfig {
    /// Checks that the parameters define a valid schedule (positive dt, increment and cap,
    /// duty in (0, 1), finite offsets).
    pub fn validate(&self) -> Result<(), String> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(format!("gait: dt must be finite and > 0, got {}", self.dt));
        }
        if !(self.nominal_phase_increment.is_finite() && self.nominal_phase_increment > 0.0) {
            return Err(format!(
                "gait: nominal_phase_increment must be finite and > 0, got {}",
                self.nominal_phase_increment
            ));
        }
        if !(self.duty > 0.0 && self.duty < 1.0) {
            return Err(format!("gait: duty must be in (0, 1), got {}", self.duty));
        }
        if let Some(o) = self.offsets.iter().find(|o| !o.is_finite()) {
            return Err(format!("gait: offsets must be finite, got {o}"));
        }
        if !(self.max_phase_duration.is_finite() && self.max_phase_duration > 0.0) {
            return Err(format!(
                "gait: max_phase_duration must be finite and > 0, got {}",
                self.max_phase_duration
            ));
        }
        Ok(())
    }

    /// Largest admissible phase increment per tick, 2 · nominal (0.01 with the paper's values).
    pub fn max_phase_increment(&self) -> f64 {
        2.0 * self.nominal_phase_increment
    }
}

/// Decodes the policy's phase action: δθ = nominal · (a_θ + 1) with a_θ clipped to [−1, 1]
/// (eq. 3; 0.005 (a_θ + 1) with the paper's values, i.e. δθ ∈ [0, 0.01]).
///
/// A NaN action decodes to NaN, which [`GaitScheduler::step`] treats as a pause.
pub fn phase_increment_from_action(cfg: &GaitConfig, a_theta: f64) -> f64 {
    cfg.nominal_phase_increment * (a_theta.clamp(-1.0, 1.0) + 1.0)
}

/// Wraps `x` into [0, 1) (mod 1), mapping a rounded-up 1.0 to 0.0 and non-finite input to 0.0.
fn wrap_unit(x: f64) -> f64 {
    if !x.is_finite() {
        return 0.0;
    }
    let r = x.rem_euclid(1.0);
    if r >= 1.0 {
        0.0
    } else {
        r
    }
}

/// Continuous gait scheduler: normalized phase θ ∈ [0, 1), per-leg phases and scheduled contacts
/// (eq. 3), plus the stance/swing duration estimates the footstep planner needs.
#[derive(Debug, Clone, PartialEq)]
pub struct GaitScheduler {
    /// Parameters.
    cfg: GaitConfig,
    /// Phase offsets wrapped into [0, 1).
    offsets: [f64; NUM_LEGS],
    /// Current normalized phase θ_k ∈ [0, 1).
    theta: f64,
    /// Most recent (clamped) phase increment δθ, the current rate.
    delta_theta: f64,
    /// Gait cycles completed since the last reset (Σ δθ; unwrapped).
    progress: f64,
}

impl GaitScheduler {
    /// Creates a scheduler at θ = 0 advancing at the nominal rate.
    ///
    /// # Panics
    /// If `cfg` fails [`GaitConfig::validate`].
    pub fn new(cfg: GaitConfig) -> Self {
        if let Err(e) = cfg.validate() {
            panic!("invalid GaitConfig: {e}");
        }
        let offsets = cfg.offsets.map(wrap_unit);
        let delta_theta = cfg.nominal_phase_increment;
        Self {
            cfg,
            offsets,
            theta: 0.0,
            delta_theta,
            progress: 0.0,
        }
    }

    /// The scheduler's parameters.
    pub fn config(&self) -> &GaitConfig {
        &self.cfg
    }

    /// Restarts the schedule at phase θ_0 (wrapped into [0, 1); non-finite → 0) and resets the
    /// rate to the nominal δθ.
    pub fn reset(&mut self, theta0: f64) {
        self.theta = wrap_unit(theta0);
        self.delta_theta = self.cfg.nominal_phase_increment;
        self.progress = 0.0;
    }

    /// Advances one tick, θ_{k+1} = mod(θ_k + δθ_k, 1) (eq. 3), with δθ_k clamped to
    /// [0, 2 · nominal] = [0, 0.01]; δθ_k becomes the current rate. Non-finite δθ pauses (δθ = 0).
    pub fn step(&mut self, delta_theta: f64) {
        let d = if delta_theta.is_finite() {
            delta_theta.clamp(0.0, self.cfg.max_phase_increment())
        } else {
            0.0
        };
        self.delta_theta = d;
        self.theta = wrap_unit(self.theta + d);
        self.progress += d;
    }

    /// Gait cycles progressed since the last reset (the unwrapped Σ δθ): the scheduler's own
    /// clock, which the evaluation's onset rule counts ("after three cycles").
    pub fn progress(&self) -> f64 {
        self.progress
    }

    /// Current normalized phase θ_k ∈ [0, 1).
    pub fn phase(&self) -> f64 {
        self.theta
    }

    /// Current rate δθ per tick (the last clamped increment; nominal after `new`/`reset`).
    pub fn phase_increment(&self) -> f64 {
        self.delta_theta
    }

    /// Leg phase θ_ℓ = mod(θ − o_ℓ, 1) ∈ [0, 1) (eq. 3). Panics if `leg >= 4`.
    pub fn leg_phase(&self, leg: usize) -> f64 {
        wrap_unit(self.theta - self.offsets[leg])
    }

    /// Scheduled contact c_ℓ = 𝕀\[θ_ℓ < d\] (eq. 3). Panics if `leg >= 4`.
    pub fn contact(&self, leg: usize) -> bool {
        self.leg_phase(leg) < self.cfg.duty
    }

    /// Scheduled contacts c of all legs, order FR, FL, HR, HL.
    pub fn contacts(&self) -> [bool; 4] {
        [
            self.contact(0),
            self.contact(1),
            self.contact(2),
            self.contact(3),
        ]
    }

    /// Swing progress s_ℓ = (θ_ℓ − d)/(1 − d) ∈ [0, 1) in swing, 0 in stance. Panics if `leg >= 4`.
    pub fn swing_progress(&self, leg: usize) -> f64 {
        let th = self.leg_phase(leg);
        let d = self.cfg.duty;
        if th < d {
            0.0
        } else {
            ((th - d) / (1.0 - d)).clamp(0.0, BELOW_ONE)
        }
    }

    /// Stance progress θ_ℓ/d ∈ [0, 1) in stance, 0 in swing. Panics if `leg >= 4`.
    pub fn stance_progress(&self, leg: usize) -> f64 {
        let th = self.leg_phase(leg);
        let d = self.cfg.duty;
        if th < d {
            (th / d).clamp(0.0, BELOW_ONE)
        } else {
            0.0
        }
    }

    /// Mean swing phase s̄: mean of s_ℓ over the legs currently in swing, 0 if none swings.
    ///
    /// Feeds the policy observation (sin 2πs̄, cos 2πs̄) (Table II). In the paper's trot both
    /// swing legs share the same s_ℓ, so s̄ is the swing progress of the swinging diagonal.
    pub fn mean_swing_phase(&self) -> f64 {
        let mut sum = 0.0;
        let mut n = 0u32;
        for leg in 0..NUM_LEGS {
            if !self.contact(leg) {
                sum += self.swing_progress(leg);
                n += 1;
            }
        }
        if n == 0 {
            0.0
        } else {
            sum / f64::from(n)
        }
    }

    /// Duration (s) of `fraction` of a cycle at the current rate, capped at `cap`.
    fn capped_duration(&self, fraction: f64, cap: f64) -> f64 {
        if self.delta_theta > 0.0 {
            (fraction * self.cfg.dt / self.delta_theta).min(cap)
        } else {
            cap
        }
    }

    /// Stance-duration estimate T_st = d·dt/δθ (s) at the current rate, capped at
    /// `max_phase_duration` (the cap itself when paused). 0.2 s at the neutral rate.
    pub fn stance_duration(&self) -> f64 {
        self.capped_duration(self.cfg.duty, self.cfg.max_phase_duration)
    }

    /// Swing-duration estimate T_sw = (1 − d)·dt/δθ (s) at the current rate, capped at
    /// `max_phase_duration` (the cap itself when paused). 0.2 s at the neutral rate.
    pub fn swing_duration(&self) -> f64 {
        self.capped_duration(1.0 - self.cfg.duty, self.cfg.max_phase_duration)
    }

    /// Remaining swing time t_ℓ^rem = (1 − s_ℓ)·T_sw (s) used by eq. 4; a stance leg has its
    /// whole next swing ahead (s_ℓ = 0), so it gets T_sw. Panics if `leg >= 4`.
    pub fn swing_time_remaining(&self, leg: usize) -> f64 {
        (1.0 - self.swing_progress(leg)) * self.swing_duration()
    }

    /// Time derivative of swing progress ds_ℓ/dt = δθ/(dt·(1 − d)) (1/s); 0 when paused.
    ///
    /// Uncapped: it is the true rate, so the swing trajectory's velocity is consistent with how
    /// s_ℓ actually advances (at a pause the swing foot's reference velocity is zero).
    pub fn swing_rate(&self) -> f64 {
        self.delta_theta / (self.cfg.dt * (1.0 - self.cfg.duty))
    }

    /// Cycle time dt/δθ (s) at the current rate (0.4 s at neutral), capped at
    /// max_phase_duration / max(d, 1 − d): the cycle at which the longer phase estimate saturates
    /// (2 · max_phase_duration = T_st + T_sw at the cap for d = 0.5).
    pub fn cycle_time(&self) -> f64 {
        let longer = self.cfg.duty.max(1.0 - self.cfg.duty);
        self.capped_duration(1.0, self.cfg.max_phase_duration / longer)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FR: usize = 0;
    const FL: usize = 1;
    const HR: usize = 2;
    const HL: usize = 3;

    fn paper() -> GaitScheduler {
        GaitScheduler::new(GaitConfig::default())
    }

    #[test]
    fn default_config_is_the_papers() {
        let c = GaitConfig::default();
        assert_eq!(c.dt, 0.002);
        assert_eq!(c.nominal_phase_increment, 0.005);
        assert_eq!(c.duty, 0.5);
        assert_eq!(c.offsets, [0.0, 0.5, 0.5, 0.0]);
        assert_eq!(c.max_phase_increment(), 0.01);
        assert!(c.validate().is_ok());
    }

    #[test]
    fn validate_rejects_bad_configs() {
        let bad = [
            GaitConfig {
                dt: 0.0,
                ..GaitConfig::default()
            },
            GaitConfig {
                nominal_phase_increment: -0.1,
                ..GaitConfig::default()
            },
            GaitConfig {
                duty: 0.0,
                ..GaitConfig::default()
            },
            GaitConfig {
                duty: 1.0,
                ..GaitConfig::default()
            },
            GaitConfig {
                offsets: [0.0, f64::NAN, 0.5, 0.0],
                ..GaitConfig::default()
            },
            GaitConfig {
                max_phase_duration: 0.0,
                ..GaitConfig::default()
            },
        ];
        for c in bad {
            assert!(c.validate().is_err(), "{c:?}");
        }
    }

    #[test]
    #[should_panic(expected = "invalid GaitConfig")]
    fn new_panics_on_invalid_config() {
        let _ = GaitScheduler::new(GaitConfig {
            duty: 1.5,
            ..GaitConfig::default()
        });
    }

    #[test]
    fn action_decoding() {
        let c = GaitConfig::default();
        assert_eq!(phase_increment_from_action(&c, 0.0), 0.005);
        assert_eq!(phase_increment_from_action(&c, -1.0), 0.0);
        assert_eq!(phase_increment_from_action(&c, 1.0), 0.01);
        assert_eq!(phase_increment_from_action(&c, -3.0), 0.0);
        assert_eq!(phase_increment_from_action(&c, 7.0), 0.01);
        assert!((phase_increment_from_action(&c, 0.5) - 0.0075).abs() < 1e-15);
    }

    #[test]
    fn theta_wraps() {
        let mut g = paper();
        g.reset(0.998);
        g.step(0.005);
        assert!((g.phase() - 0.003).abs() < 1e-12, "{}", g.phase());
        g.reset(1.25);
        assert!((g.phase() - 0.25).abs() < 1e-15);
        g.reset(-0.25);
        assert!((g.phase() - 0.75).abs() < 1e-15);
        g.reset(f64::NAN);
        assert_eq!(g.phase(), 0.0);
        // Many steps at the maximum rate keep θ in [0, 1).
        for _ in 0..10_007 {
            g.step(0.01);
            assert!((0.0..1.0).contains(&g.phase()));
        }
    }

    #[test]
    fn step_clamps_increment() {
        let mut g = paper();
        g.step(0.5);
        assert_eq!(g.phase(), 0.01);
        assert_eq!(g.phase_increment(), 0.01);
        g.step(-0.3);
        assert_eq!(g.phase(), 0.01);
        assert_eq!(g.phase_increment(), 0.0);
        g.step(f64::NAN);
        assert_eq!(g.phase(), 0.01);
        assert_eq!(g.phase_increment(), 0.0);
        g.step(f64::INFINITY);
        assert_eq!(g.phase(), 0.01);
    }

    #[test]
    fn leg_phases_follow_offsets() {
        let mut g = paper();
        g.reset(0.2);
        assert!((g.leg_phase(FR) - 0.2).abs() < 1e-15);
        assert!((g.leg_phase(FL) - 0.7).abs() < 1e-15);
        assert!((g.leg_phase(HR) - 0.7).abs() < 1e-15);
        assert!((g.leg_phase(HL) - 0.2).abs() < 1e-15);
        // Odd offsets are wrapped.
        let cfg = GaitConfig {
            offsets: [1.25, -0.5, 0.0, 2.0],
            ..GaitConfig::default()
        };
        let mut g = GaitScheduler::new(cfg);
        g.reset(0.0);
        assert!((g.leg_phase(0) - 0.75).abs() < 1e-15);
        assert!((g.leg_phase(1) - 0.5).abs() < 1e-15);
        assert_eq!(g.leg_phase(2), 0.0);
        assert_eq!(g.leg_phase(3), 0.0);
    }

    #[test]
    fn contacts_at_quarter_phases() {
        let mut g = paper();
        // FR & HL stance for θ < 0.5, FL & HR stance otherwise.
        for (theta, expect) in [
            (0.0, [true, false, false, true]),
            (0.25, [true, false, false, true]),
            (0.5, [false, true, true, false]),
            (0.75, [false, true, true, false]),
        ] {
            g.reset(theta);
            assert_eq!(g.contacts(), expect, "θ = {theta}");
            for (leg, &c) in expect.iter().enumerate() {
                assert_eq!(g.contact(leg), c);
            }
        }
    }

    #[test]
    fn progress_values() {
        let mut g = paper();
        g.reset(0.25);
        // FR: θ_ℓ = 0.25 → stance progress 0.5; FL: θ_ℓ = 0.75 → swing progress 0.5.
        assert!((g.stance_progress(FR) - 0.5).abs() < 1e-15);
        assert_eq!(g.swing_progress(FR), 0.0);
        assert!((g.swing_progress(FL) - 0.5).abs() < 1e-15);
        assert_eq!(g.stance_progress(FL), 0.0);
        assert!((g.mean_swing_phase() - 0.5).abs() < 1e-15);
        g.reset(0.0);
        assert_eq!(g.stance_progress(FR), 0.0);
        assert_eq!(g.swing_progress(FL), 0.0);
        assert_eq!(g.swing_progress(HR), 0.0);
        assert!(g.contact(HL));
        // Progress always in [0, 1) over a cycle.
        for _ in 0..400 {
            g.step(0.0037);
            for leg in 0..4 {
                assert!((0.0..1.0).contains(&g.swing_progress(leg)));
                assert!((0.0..1.0).contains(&g.stance_progress(leg)));
            }
        }
    }

    #[test]
    fn mean_swing_phase_is_zero_without_swing_legs() {
        // All legs share offset 0 → all in stance for θ < d.
        let cfg = GaitConfig {
            offsets: [0.0; 4],
            ..GaitConfig::default()
        };
        let mut g = GaitScheduler::new(cfg);
        g.reset(0.3);
        assert_eq!(g.contacts(), [true; 4]);
        assert_eq!(g.mean_swing_phase(), 0.0);
        // Unequal swing progress is averaged.
        let cfg = GaitConfig {
            offsets: [0.0, 0.5, 0.6, 0.0],
            ..GaitConfig::default()
        };
        let mut g = GaitScheduler::new(cfg);
        g.reset(0.2); // θ_FL = 0.7 → s = 0.4, θ_HR = 0.6 → s = 0.2
        assert!((g.mean_swing_phase() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn neutral_cycle_is_200_ticks_and_0_4_s() {
        let c = GaitConfig::default();
        let mut g = GaitScheduler::new(c.clone());
        let d = phase_increment_from_action(&c, 0.0);
        let mut wraps = Vec::new();
        let mut prev = g.phase();
        for k in 1..=20_000usize {
            g.step(d);
            if g.phase() < prev {
                wraps.push(k);
            }
            // Contact switches exactly on the half-cycle ticks.
            let expect_first_half = (k % 200) < 100;
            assert_eq!(g.contact(FR), expect_first_half, "tick {k}");
            assert_eq!(g.contact(FL), !expect_first_half, "tick {k}");
            prev = g.phase();
        }
        assert_eq!(wraps.len(), 100);
        for (i, &k) in wraps.iter().enumerate() {
            assert_eq!(k, 200 * (i + 1));
        }
        assert!((200.0 * c.dt - 0.4).abs() < 1e-15);
        assert!((g.cycle_time() - 0.4).abs() < 1e-12);
    }

    #[test]
    fn neutral_durations_are_0_2_s() {
        let mut g = paper();
        // Nominal rate before the first step, too.
        assert!((g.stance_duration() - 0.2).abs() < 1e-12);
        g.step(0.005);
        assert!((g.stance_duration() - 0.2).abs() < 1e-12);
        assert!((g.swing_duration() - 0.2).abs() < 1e-12);
        assert!((g.swing_time_remaining(FR) - 0.2).abs() < 1e-12); // FR in stance
                                                                   // ds/dt = 1/T_sw = 5 /s.
        assert!((g.swing_rate() - 5.0).abs() < 1e-12);
        g.reset(0.75); // FR at s = 0.5 → 0.1 s remaining
        assert!((g.swing_time_remaining(FR) - 0.1).abs() < 1e-12);
    }

    #[test]
    fn pause_freezes_phase_and_caps_durations() {
        let mut g = paper();
        g.reset(0.3);
        let contacts = g.contacts();
        for _ in 0..1000 {
            g.step(0.0);
        }
        assert_eq!(g.phase(), 0.3);
        assert_eq!(g.contacts(), contacts);
        let cap = g.config().max_phase_duration;
        assert_eq!(g.stance_duration(), cap);
        assert_eq!(g.swing_duration(), cap);
        assert_eq!(g.cycle_time(), 2.0 * cap);
        assert_eq!(g.swing_rate(), 0.0);
        assert!(g.swing_time_remaining(FL).is_finite());
        // Very slow (but non-zero) rate is capped too.
        g.step(1e-9);
        assert_eq!(g.stance_duration(), cap);
        assert_eq!(g.swing_duration(), cap);
    }

    #[test]
    fn faster_rate_shortens_durations() {
        let mut g = paper();
        g.step(0.005);
        let (st0, sw0, cy0) = (g.stance_duration(), g.swing_duration(), g.cycle_time());
        g.step(0.01);
        assert!(g.stance_duration() < st0);
        assert!(g.swing_duration() < sw0);
        assert!(g.cycle_time() < cy0);
        assert!((g.stance_duration() - 0.1).abs() < 1e-12);
        assert!((g.swing_duration() - 0.1).abs() < 1e-12);
        assert!((g.cycle_time() - 0.2).abs() < 1e-12);
        assert!((g.swing_rate() - 10.0).abs() < 1e-12);
        g.step(0.0025);
        assert!((g.stance_duration() - 0.4).abs() < 1e-12);
    }

    #[test]
    fn swing_rate_matches_progress_derivative() {
        let mut g = paper();
        g.reset(0.6); // FR in swing
        let rate = 0.0063;
        let s0 = g.swing_progress(FR);
        g.step(rate);
        let s1 = g.swing_progress(FR);
        let fd = (s1 - s0) / g.config().dt;
        assert!(
            (fd - g.swing_rate()).abs() < 1e-9,
            "{fd} vs {}",
            g.swing_rate()
        );
    }

    #[test]
    fn asymmetric_duty_durations() {
        let cfg = GaitConfig {
            duty: 0.6,
            offsets: [0.0, 0.5, 0.5, 0.0],
            ..GaitConfig::default()
        };
        let mut g = GaitScheduler::new(cfg);
        g.step(0.005);
        assert!((g.stance_duration() - 0.24).abs() < 1e-12);
        assert!((g.swing_duration() - 0.16).abs() < 1e-12);
        g.step(0.0);
        assert_eq!(g.cycle_time(), 1.0 / 0.6);
    }

    #[test]
    fn config_serde_defaults_and_unknown_fields() {
        let c: GaitConfig = toml::from_str("duty = 0.6").unwrap();
        assert_eq!(
            c,
            GaitConfig {
                duty: 0.6,
                ..GaitConfig::default()
            }
        );
        assert!(toml::from_str::<GaitConfig>("dutty = 0.6").is_err());
        let s = toml::to_string(&GaitConfig::default()).unwrap();
        assert_eq!(
            toml::from_str::<GaitConfig>(&s).unwrap(),
            GaitConfig::default()
        );
    }
}
