//! Disturbances of the world: the training schedule (`crate::pushes`: curriculum ceiling,
//! skips, directions, kinds) or one fixed disturbance per episode (repeated once with
//! `repeat_after`), applied as a velocity jump, an angular jump or a force pulse of matched
//! impulse.

use super::World;
use crate::config::DisturbanceMode;
use crate::pushes::{next_interval, sample_push, Push};
use nalgebra::Vector3;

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
        self.repeat_dv_b = None;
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
        let dt = self.cfg.controller.gait.dt;
        let push = if let Some(dv_b) = self.repeat_dv_b.take() {
            self.next_disturbance = f64::INFINITY;
            Some(Push {
                mode: dcfg.mode,
                vector_b: dv_b,
                pulse_ticks: dcfg.pulse_ticks(dt),
            })
        } else if let Some(d) = self.fixed_disturbance {
            if let Some(c) = d.at_gait_cycles {
                if self.plant.backbone().gait().progress() + 1e-9 < c {
                    return;
                }
            }
            self.next_disturbance = f64::INFINITY;
            self.disturbed_at = Some(self.time);
            if dcfg.repeat_after > 0.0 {
                self.next_disturbance = self.time + dcfg.repeat_after;
                self.repeat_dv_b = Some(d.dv_b * dcfg.repeat_sign);
            }
            Some(Push {
                mode: dcfg.mode,
                vector_b: d.dv_b,
                pulse_ticks: dcfg.pulse_ticks(dt),
            })
        } else {
            self.next_disturbance += next_interval(dcfg, &mut self.rng);
            let ceiling = dcfg.ceiling(global_transitions);
            sample_push(dcfg, ceiling, dt, &mut self.rng)
        };
        if let Some(p) = push {
            let dv_b = p.vector_b;
            self.step_dv_b = Some(dv_b);
            match p.mode {
                DisturbanceMode::VelocityJump => self.plant.sim.apply_velocity_change_b(&dv_b),
                DisturbanceMode::AngularJump => {
                    self.plant.sim.apply_angular_velocity_change_b(&dv_b)
                }
                DisturbanceMode::ForcePulse => {
                    // a whole number of ticks, the force scaled so that F·n·dt = m·Δv exactly
                    let ticks = p.pulse_ticks;
                    let dv_w = self.plant.state.quat_wb * dv_b;
                    let f_w = dv_w * (self.mass / (ticks as f64 * dt));
                    self.plant.sim.set_base_force_w(&f_w);
                    self.pulse_ticks_left = Some(ticks);
                }
            }
        }
    }
}
