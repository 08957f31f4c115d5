//! Disturbances of the world: the training schedule (curriculum ceiling, skips, six axis
//! directions) or one fixed disturbance per episode, applied as a velocity jump, an angular
//! jump or a force pulse of matched impulse.

use super::World;
use crate::config::DisturbanceMode;
use nalgebra::Vector3;
use rand::Rng;

/// An instantaneous or pulsed disturbance scheduled at a given time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScheduledDisturbance {
    /// Onset (s since episode start).
    pub time: f64,
    /// Body-frame velocity change Δv_b at onset (m/s).
    pub dv_b: Vector3<f64>,
    /// Onset by the controller's own scheduler instead of the clock: the first tick at which
    /// its gait has progressed this many cycles since reset (`time` is then ignored).
    pub at_gait_cycles: Option<f64>,
}

impl World {
    /// Replaces the episode's fixed disturbance; `None` leaves training disturbances to the
    /// schedule, if enabled (the next one after the current time).
    pub(crate) fn set_disturbance(&mut self, disturbance: Option<ScheduledDisturbance>) {
        self.fixed_disturbance = disturbance;
        self.disturbed_at = None;
        self.next_disturbance = match disturbance {
            Some(d) if d.at_gait_cycles.is_some() => f64::NEG_INFINITY,
            Some(d) => d.time,
            None if self.cfg.env.disturbance.enabled => {
                // The next scheduled training disturbance after the current time.
                let interval = self.cfg.env.disturbance.interval;
                ((self.time / interval).floor() + 1.0) * interval
            }
            None => f64::INFINITY,
        };
    }

    /// Applies a disturbance that is due: the fixed one (at its time or gait-cycle count) or
    /// the schedule's next (its magnitude under the curriculum ceiling at
    /// `global_transitions`).
    pub(crate) fn maybe_disturb(&mut self, global_transitions: u64) {
        if self.time + 1e-9 < self.next_disturbance {
            return;
        }
        let dcfg = &self.cfg.env.disturbance;
        let dv_b = if let Some(d) = self.fixed_disturbance {
            if let Some(c) = d.at_gait_cycles {
                if self.plant.backbone().gait().progress() + 1e-9 < c {
                    return;
                }
            }
            self.next_disturbance = f64::INFINITY;
            self.disturbed_at = Some(self.time);
            Some(d.dv_b)
        } else {
            self.next_disturbance += dcfg.interval;
            if self.rng.random_bool(dcfg.skip_probability) {
                None
            } else {
                let ceiling = dcfg.ceiling(global_transitions);
                let upper = self.rng.random_bool(dcfg.upper_half_probability);
                let u: f64 = self.rng.random_range(0.0..=1.0);
                let mag = if upper {
                    ceiling * (0.5 + 0.5 * u)
                } else {
                    ceiling * 0.5 * u
                };
                let dir = self.rng.random_range(0..6usize);
                let mut e = Vector3::zeros();
                e[dir / 2] = if dir % 2 == 0 { 1.0 } else { -1.0 };
                Some(e * mag)
            }
        };
        if let Some(dv_b) = dv_b {
            self.step_dv_b = Some(dv_b);
            match dcfg.mode {
                DisturbanceMode::VelocityJump => self.plant.sim.apply_velocity_change_b(&dv_b),
                DisturbanceMode::AngularJump => {
                    self.plant.sim.apply_angular_velocity_change_b(&dv_b)
                }
                DisturbanceMode::ForcePulse => {
                    // a whole number of ticks, the force scaled so that F·n·dt = m·Δv exactly
                    let dt = self.cfg.controller.gait.dt;
                    let ticks = dcfg.pulse_ticks(dt);
                    let dv_w = self.plant.state.quat_wb * dv_b;
                    let f_w = dv_w * (self.mass / (ticks as f64 * dt));
                    self.plant.sim.set_base_force_w(&f_w);
                    self.pulse_ticks_left = Some(ticks);
                }
            }
        }
    }
}
