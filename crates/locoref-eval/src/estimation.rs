//! Accuracy of the base state estimator (`env.state = "estimated"`) against the simulator's
//! true state: nominal trotting and after pushes, per direction and magnitude.

use crate::grid::Direction;
use locoref_control::Command;
use locoref_env::config::StateSource;
use locoref_env::env::{LocoEnv, ResetOptions, ScheduledDisturbance, StepOutput};
use locoref_model::Go2Model;
use locoref_rl::{LocorefConfig, Policy};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

/// What [`estimator_accuracy`] runs.
#[derive(Debug, Clone, PartialEq)]
pub struct AccuracySpec {
    /// Push magnitudes (m/s) applied in each of the paper's six directions.
    pub magnitudes: Vec<f64>,
    /// Episodes (seeds) per condition.
    pub episodes: u32,
    /// Forward-speed command (m/s).
    pub vx: f64,
    /// Episode length (s).
    pub duration: f64,
    /// Push time (s).
    pub push_time: f64,
    /// Seconds after the push the "after push" error is taken over.
    pub after_push: f64,
    /// Errors are taken from this time on (s): the landing from the spawn height is left out.
    pub settle: f64,
    /// Velocity error (m/s) below which the estimate counts as recovered from a push.
    pub recovery_threshold: f64,
}

impl Default for AccuracySpec {
    fn default() -> Self {
        Self {
            magnitudes: vec![0.5, 1.0, 2.0],
            episodes: 5,
            vx: 0.8,
            duration: 6.0,
            push_time: 2.0,
            after_push: 1.0,
            settle: 1.0,
            recovery_threshold: 0.2,
        }
    }
}

/// The estimator's errors over the episodes of one condition (sampled every policy step,
/// 100 Hz, after the settling time; velocities in the true body frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccuracyRow {
    /// `nominal` or the push direction's name.
    pub condition: String,
    /// Push magnitude (m/s; 0 for nominal).
    pub magnitude: f64,
    /// Episodes run.
    pub episodes: u32,
    /// Episodes that did not fall.
    pub survived: u32,
    /// RMS of the body-velocity error over whole episodes (m/s; falls excluded from here on,
    /// all 0 when every episode fell).
    pub velocity_rms: f64,
    /// RMS per body axis (x, y, z) (m/s).
    pub velocity_rms_xyz: [f64; 3],
    /// RMS of the body-velocity error in the `after_push` seconds after the push (m/s).
    pub velocity_rms_after_push: Option<f64>,
    /// Time from the push until the body-velocity error first falls below
    /// `recovery_threshold`, mean over the surviving episodes (s; an episode that does not
    /// recover within `after_push` counts as `after_push`).
    pub recovery_mean: Option<f64>,
    /// The largest of those times (s).
    pub recovery_max: Option<f64>,
    /// Impacts the estimator detected per surviving episode (mean; 0 with the test off).
    pub impacts_per_episode: f64,
    /// Largest body-velocity error (m/s).
    pub velocity_max: f64,
    /// RMS of the height error (m).
    pub height_rms: f64,
    /// Largest |height error| (m).
    pub height_max: f64,
    /// Horizontal position drift at the episode's end, mean over episodes (m).
    pub horizontal_drift: f64,
}

/// Runs the nominal trot and the pushes of `spec` with `cfg` under the estimated state,
/// driven by `policy` (or the backbone's neutral references), and measures the estimate
/// against the truth.
pub fn estimator_accuracy(
    model: &Go2Model,
    cfg: &LocorefConfig,
    mut policy: Option<Policy>,
    spec: &AccuracySpec,
) -> Result<Vec<AccuracyRow>, String> {
    if spec.magnitudes.iter().any(|m| !(m.is_finite() && *m > 0.0)) {
        return Err("magnitudes must be positive".into());
    }
    if !(spec.recovery_threshold.is_finite() && spec.recovery_threshold > 0.0) {
        return Err(format!(
            "recovery_threshold must be > 0 m/s, got {}",
            spec.recovery_threshold
        ));
    }
    let mut cfg = cfg.clone();
    // evaluation conditions: no training pushes, nominal friction, phase 0
    cfg.env = cfg.env.for_evaluation();
    cfg.terrain = cfg.terrain.for_evaluation();
    cfg.env.state = StateSource::Estimated;
    cfg.env.time_limit = spec.duration + 1.0;
    cfg.env.validate()?;
    let mut conditions: Vec<(String, f64, Option<Vector3<f64>>)> =
        vec![("nominal".to_string(), 0.0, None)];
    for m in &spec.magnitudes {
        for d in Direction::ALL {
            let u = d.unit_vector();
            conditions.push((d.name(), *m, Some(Vector3::from(u) * *m)));
        }
    }
    let steps =
        (spec.duration / (cfg.controller.gait.dt * cfg.env.ticks_per_step as f64)).round() as usize;
    let mut rows = Vec::new();
    for (ci, (name, magnitude, dv)) in conditions.iter().enumerate() {
        let mut acc = Acc::default();
        let mut survived = 0;
        for e in 0..spec.episodes {
            let seed = 1_000 * ci as u64 + e as u64;
            let mut env = LocoEnv::new(model, &cfg, 0, seed);
            env.reset(&ResetOptions {
                command: Some(Command {
                    vx: spec.vx,
                    vy: 0.0,
                    yaw_rate: 0.0,
                }),
                disturbance: dv.map(|dv_b| ScheduledDisturbance {
                    time: spec.push_time,
                    dv_b,
                    at_gait_cycles: None,
                }),
                theta0: Some(0.0),
            });
            let start_xy = env.plant().state.pos_w.xy() - env.measured_state().pos_w.xy();
            let mut out = StepOutput::default();
            let mut action = vec![0.0f32; env.action_dim()];
            let mut ep = Acc::default();
            let mut fell = false;
            for _ in 0..steps {
                if let Some(p) = policy.as_mut() {
                    p.act(env.observation(), &mut action);
                }
                env.step(&action, 0, &mut out);
                if out.terminated {
                    fell = true;
                    break;
                }
                let t = env.time();
                if t < spec.settle {
                    continue;
                }
                let truth = &env.plant().state;
                let est = env.measured_state();
                let q_bw = truth.quat_wb.inverse();
                let ev = q_bw * (est.vel_w - truth.vel_w);
                let after =
                    dv.is_some() && t > spec.push_time && t <= spec.push_time + spec.after_push;
                if let Some(t_push) = env.disturbed_at().filter(|&tp| t > tp) {
                    if ep.recovered.is_none() && ev.norm() < spec.recovery_threshold {
                        ep.recovered = Some(t - t_push);
                    }
                }
                ep.add(&ev, est.pos_w.z - truth.pos_w.z, after);
            }
            if !fell {
                survived += 1;
                let truth = &env.plant().state;
                let drift = (env.measured_state().pos_w.xy() - truth.pos_w.xy() + start_xy).norm();
                ep.drift = drift;
                if dv.is_some() {
                    ep.recovery = Some(ep.recovered.unwrap_or(spec.after_push));
                }
                ep.impacts = env.estimation().map_or(0, |e| e.estimator().impacts());
                acc.merge(&ep);
            }
        }
        rows.push(acc.row(name.clone(), *magnitude, spec.episodes, survived));
    }
    Ok(rows)
}

#[derive(Default)]
struct Acc {
    n: usize,
    sq: [f64; 3],
    max_v: f64,
    n_after: usize,
    sq_after: f64,
    sq_z: f64,
    max_z: f64,
    drift: f64,
    drift_sum: f64,
    drift_n: usize,
    /// This episode's first time below the recovery threshold after the push.
    recovered: Option<f64>,
    /// This episode's recovery time (censored at the window).
    recovery: Option<f64>,
    recovery_sum: f64,
    recovery_max: f64,
    recovery_n: usize,
    /// This episode's detected impacts.
    impacts: u64,
    impacts_sum: u64,
}

impl Acc {
    fn add(&mut self, ev: &Vector3<f64>, ez: f64, after: bool) {
        self.n += 1;
        for k in 0..3 {
            self.sq[k] += ev[k] * ev[k];
        }
        self.max_v = self.max_v.max(ev.norm());
        if after {
            self.n_after += 1;
            self.sq_after += ev.norm_squared();
        }
        self.sq_z += ez * ez;
        self.max_z = self.max_z.max(ez.abs());
    }

    fn merge(&mut self, o: &Acc) {
        self.n += o.n;
        for k in 0..3 {
            self.sq[k] += o.sq[k];
        }
        self.max_v = self.max_v.max(o.max_v);
        self.n_after += o.n_after;
        self.sq_after += o.sq_after;
        self.sq_z += o.sq_z;
        self.max_z = self.max_z.max(o.max_z);
        self.drift_sum += o.drift;
        self.drift_n += 1;
        self.impacts_sum += o.impacts;
        if let Some(r) = o.recovery {
            self.recovery_sum += r;
            self.recovery_max = self.recovery_max.max(r);
            self.recovery_n += 1;
        }
    }

    fn row(&self, condition: String, magnitude: f64, episodes: u32, survived: u32) -> AccuracyRow {
        let n = self.n.max(1) as f64;
        let xyz = [
            (self.sq[0] / n).sqrt(),
            (self.sq[1] / n).sqrt(),
            (self.sq[2] / n).sqrt(),
        ];
        AccuracyRow {
            condition,
            magnitude,
            episodes,
            survived,
            velocity_rms: (self.sq.iter().sum::<f64>() / n).sqrt(),
            velocity_rms_xyz: xyz,
            velocity_rms_after_push: (self.n_after > 0)
                .then(|| (self.sq_after / self.n_after as f64).sqrt()),
            recovery_mean: (self.recovery_n > 0)
                .then(|| self.recovery_sum / self.recovery_n as f64),
            recovery_max: (self.recovery_n > 0).then_some(self.recovery_max),
            impacts_per_episode: self.impacts_sum as f64 / self.drift_n.max(1) as f64,
            velocity_max: self.max_v,
            height_rms: (self.sq_z / n).sqrt(),
            height_max: self.max_z,
            horizontal_drift: self.drift_sum / self.drift_n.max(1) as f64,
        }
    }
}

/// The rows as a Markdown table.
pub fn accuracy_table(rows: &[AccuracyRow]) -> String {
    let mut s = String::from(
        "| condition | Δv m/s | survived | v RMS m/s | x / y / z RMS | RMS 1 s after push | recovery mean / max ms | impacts | v max | height RMS mm | height max mm | xy drift m |\n|---|---:|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    for r in rows {
        if r.survived == 0 {
            s.push_str(&format!(
                "| {} | {:.1} | 0/{} | — | — | — | — | — | — | — | — | — |\n",
                r.condition, r.magnitude, r.episodes
            ));
            continue;
        }
        s.push_str(&format!(
            "| {} | {:.1} | {}/{} | {:.3} | {:.3} / {:.3} / {:.3} | {} | {} | {:.1} | {:.3} | {:.1} | {:.1} | {:.3} |\n",
            r.condition,
            r.magnitude,
            r.survived,
            r.episodes,
            r.velocity_rms,
            r.velocity_rms_xyz[0],
            r.velocity_rms_xyz[1],
            r.velocity_rms_xyz[2],
            r.velocity_rms_after_push
                .map_or("—".to_string(), |v| format!("{v:.3}")),
            match (r.recovery_mean, r.recovery_max) {
                (Some(m), Some(x)) => format!("{:.0} / {:.0}", 1e3 * m, 1e3 * x),
                _ => "—".to_string(),
            },
            r.impacts_per_episode,
            r.velocity_max,
            1e3 * r.height_rms,
            1e3 * r.height_max,
            r.horizontal_drift,
        ));
    }
    s
}
