//! Return to the commanded motion after a disturbance: recovery time, peak lateral displacement
//! from the pre-push path, final heading error — per surviving episode, and their medians and
//! 90th percentiles per cell. Survival stays the primary outcome; these describe how the
//! survivors recovered.

use serde::{Deserialize, Serialize};

/// Thresholds of "back to the commanded motion".
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RecoveryConfig {
    /// Band around the commanded forward speed (m/s).
    pub speed_tolerance: f64,
    /// Band around the commanded (zero) yaw rate (rad/s).
    pub yaw_rate_tolerance: f64,
    /// How long both must stay inside their bands (s).
    pub hold: f64,
    /// Trailing moving-average window applied to forward speed and yaw rate before the band
    /// test (s; 0 = the raw per-tick values). One gait cycle removes the trot's within-stride
    /// oscillation.
    pub smoothing: f64,
}

impl Default for RecoveryConfig {
    fn default() -> Self {
        Self {
            speed_tolerance: 0.1,
            yaw_rate_tolerance: 0.1,
            hold: 0.5,
            smoothing: 0.4,
        }
    }
}

impl RecoveryConfig {
    /// Checks that tolerances and the hold are positive and the smoothing non-negative.
    pub fn validate(&self) -> Result<(), String> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(pos(self.speed_tolerance) && pos(self.yaw_rate_tolerance) && pos(self.hold)) {
            return Err(format!(
                "recovery: speed_tolerance, yaw_rate_tolerance and hold must be positive, got {}, {}, {}",
                self.speed_tolerance, self.yaw_rate_tolerance, self.hold
            ));
        }
        if !(self.smoothing.is_finite() && self.smoothing >= 0.0) {
            return Err(format!(
                "recovery: smoothing must be ≥ 0 s, got {}",
                self.smoothing
            ));
        }
        Ok(())
    }
}

/// How one surviving episode returned to its command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RecoveryRecord {
    /// Seconds after onset from which forward speed and yaw rate stayed in their bands for the
    /// hold time; the window length when `censored`.
    pub recovery_time: f64,
    /// True when the robot never stayed in the bands for the hold time before the window ended.
    pub censored: bool,
    /// Largest distance of the base from the pre-push path (m): the line through the base
    /// position at onset along the heading at onset.
    pub peak_lateral: f64,
    /// Heading at the window's end minus the heading at onset, wrapped to [-π, π] (rad).
    pub final_heading_error: f64,
}

/// One sample of the base's motion (true state), world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionSample {
    /// Episode time (s).
    pub t: f64,
    /// Base position x, y (m).
    pub pos_xy_w: [f64; 2],
    /// Yaw (rad).
    pub yaw: f64,
    /// Speed along the heading (m/s).
    pub forward_speed: f64,
    /// World-z angular velocity (rad/s).
    pub yaw_rate: f64,
}

/// Trailing moving average over a fixed number of samples (preallocated ring).
#[derive(Debug, Clone)]
struct MovingAverage {
    ring: Vec<f64>,
    next: usize,
    len: usize,
    sum: f64,
}

impl MovingAverage {
    fn new(n: usize) -> Self {
        Self {
            ring: vec![0.0; n.max(1)],
            next: 0,
            len: 0,
            sum: 0.0,
        }
    }

    fn push(&mut self, v: f64) -> f64 {
        if self.len == self.ring.len() {
            self.sum -= self.ring[self.next];
        } else {
            self.len += 1;
        }
        self.ring[self.next] = v;
        self.sum += v;
        self.next = (self.next + 1) % self.ring.len();
        self.sum / self.len as f64
    }

    fn clear(&mut self) {
        self.next = 0;
        self.len = 0;
        self.sum = 0.0;
    }
}

fn wrap_angle(a: f64) -> f64 {
    let tau = std::f64::consts::TAU;
    let w = (a + std::f64::consts::PI).rem_euclid(tau) - std::f64::consts::PI;
    if w <= -std::f64::consts::PI {
        w + tau
    } else {
        w
    }
}

/// Measures recovery online from motion samples after onset; allocates only when built.
#[derive(Debug, Clone)]
pub struct RecoveryMeter {
    cfg: RecoveryConfig,
    command_vx: f64,
    onset: Option<MotionSample>,
    speed: MovingAverage,
    yaw_rate: MovingAverage,
    /// Start of the current run of in-band samples (s).
    run_start: Option<f64>,
    recovered_at: Option<f64>,
    peak_lateral: f64,
    last: Option<MotionSample>,
}

impl RecoveryMeter {
    /// A meter for samples `dt` seconds apart, commanded forward speed `command_vx`.
    pub fn new(cfg: RecoveryConfig, dt: f64, command_vx: f64) -> Self {
        let n = (cfg.smoothing / dt).round().max(1.0) as usize;
        Self {
            cfg,
            command_vx,
            onset: None,
            speed: MovingAverage::new(n),
            yaw_rate: MovingAverage::new(n),
            run_start: None,
            recovered_at: None,
            peak_lateral: 0.0,
            last: None,
        }
    }

    /// Starts the measurement at onset; `at_onset` is the state at the onset instant (the
    /// pre-push path and heading are taken from it).
    pub fn start(&mut self, at_onset: MotionSample, command_vx: f64) {
        self.command_vx = command_vx;
        self.onset = Some(at_onset);
        self.speed.clear();
        self.yaw_rate.clear();
        self.run_start = None;
        self.recovered_at = None;
        self.peak_lateral = 0.0;
        self.last = Some(at_onset);
    }

    /// Whether [`start`](Self::start) was called.
    pub fn started(&self) -> bool {
        self.onset.is_some()
    }

    /// Adds a sample after onset (ignored before [`start`](Self::start)).
    pub fn sample(&mut self, s: &MotionSample) {
        let Some(o) = self.onset else { return };
        let v = self.speed.push(s.forward_speed);
        let w = self.yaw_rate.push(s.yaw_rate);
        let (c, sn) = (o.yaw.cos(), o.yaw.sin());
        let (dx, dy) = (s.pos_xy_w[0] - o.pos_xy_w[0], s.pos_xy_w[1] - o.pos_xy_w[1]);
        self.peak_lateral = self.peak_lateral.max((c * dy - sn * dx).abs());
        self.last = Some(*s);
        if self.recovered_at.is_some() {
            return;
        }
        let inside = (v - self.command_vx).abs() <= self.cfg.speed_tolerance
            && w.abs() <= self.cfg.yaw_rate_tolerance;
        if !inside {
            self.run_start = None;
            return;
        }
        // the run starts at its first in-band sample
        let start = *self.run_start.get_or_insert(s.t);
        if s.t - start + 1e-9 >= self.cfg.hold {
            self.recovered_at = Some(start);
        }
    }

    /// The episode's record at the end of a window of `window` seconds after onset; `None`
    /// before [`start`](Self::start).
    pub fn finish(&self, window: f64) -> Option<RecoveryRecord> {
        let o = self.onset?;
        let last = self.last.unwrap_or(o);
        let (recovery_time, censored) = match self.recovered_at {
            Some(t) => ((t - o.t).max(0.0), false),
            None => (window, true),
        };
        Some(RecoveryRecord {
            recovery_time,
            censored,
            peak_lateral: self.peak_lateral,
            final_heading_error: wrap_angle(last.yaw - o.yaw),
        })
    }
}

/// Recovery of a scripted or recorded trajectory: `samples[0]` is the state at onset, the rest
/// the samples after it, `dt` apart.
pub fn recovery_from_samples(
    cfg: RecoveryConfig,
    dt: f64,
    command_vx: f64,
    window: f64,
    samples: &[MotionSample],
) -> Option<RecoveryRecord> {
    let (first, rest) = samples.split_first()?;
    let mut m = RecoveryMeter::new(cfg, dt, command_vx);
    m.start(*first, command_vx);
    for s in rest {
        m.sample(s);
    }
    m.finish(window)
}

/// Quantile `q` ∈ [0, 1] of `values` by linear interpolation between order statistics
/// (Hyndman & Fan type 7); `None` when empty.
pub fn quantile(values: &[f64], q: f64) -> Option<f64> {
    if values.is_empty() {
        return None;
    }
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * q.clamp(0.0, 1.0);
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    Some(v[lo] + (h - lo as f64) * (v[hi] - v[lo]))
}

/// Median and 90th percentile of one recovery measure over a cell's surviving episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quantiles {
    /// Median.
    pub median: f64,
    /// 90th percentile.
    pub p90: f64,
}

impl Quantiles {
    fn of(values: &[f64]) -> Option<Quantiles> {
        Some(Quantiles {
            median: quantile(values, 0.5)?,
            p90: quantile(values, 0.9)?,
        })
    }
}

/// Recovery statistics of one cell over its surviving episodes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CellRecovery {
    /// Surviving episodes measured.
    pub episodes: u32,
    /// Of them, censored (not recovered within the window).
    pub censored: u32,
    /// Recovery time (s; a censored episode counts as the window length, so a quantile that
    /// reaches a censored value is a lower bound).
    pub recovery_time: Quantiles,
    /// Whether the recovery-time median / 90th percentile fall on censored values.
    pub recovery_time_censored: [bool; 2],
    /// Peak lateral displacement from the pre-push path (m).
    pub peak_lateral: Quantiles,
    /// Absolute final heading error (rad).
    pub abs_final_heading_error: Quantiles,
}

impl CellRecovery {
    /// Statistics of `records`; `None` when there are none.
    pub fn from_records(records: &[RecoveryRecord]) -> Option<CellRecovery> {
        if records.is_empty() {
            return None;
        }
        let times: Vec<f64> = records.iter().map(|r| r.recovery_time).collect();
        let censored = records.iter().filter(|r| r.censored).count();
        // the quantile touches a censored value when its upper order statistic is one: sorted
        // with censored values (the window length, the largest possible) at the end
        let n = records.len();
        let touches = |q: f64| {
            let h = (n - 1) as f64 * q;
            h.ceil() as usize >= n - censored
        };
        Some(CellRecovery {
            episodes: n as u32,
            censored: censored as u32,
            recovery_time: Quantiles::of(&times)?,
            recovery_time_censored: [censored > 0 && touches(0.5), censored > 0 && touches(0.9)],
            peak_lateral: Quantiles::of(
                &records.iter().map(|r| r.peak_lateral).collect::<Vec<_>>(),
            )?,
            abs_final_heading_error: Quantiles::of(
                &records
                    .iter()
                    .map(|r| r.final_heading_error.abs())
                    .collect::<Vec<_>>(),
            )?,
        })
    }
}
