//! `locoref go2`: the deployable stack for a controller reference, inside `locoref-go2`'s
//! state machine and 500 Hz DDS loop (all logic lives there; this resolves the controller
//! and formats the summary).

use crate::episode::deploy_stack;
use locoref_eval::controller::ControllerRef;
use locoref_go2::calibrate::foot_force_calibration;
use locoref_go2::log::read_log;
use locoref_go2::machine::Machine;
use locoref_go2::run::{run, RunOptions, RunSummary};
use locoref_go2::{Cause, FootForceConfig, Go2Config, Mode};
use locoref_model::Go2Model;
use std::path::{Path, PathBuf};

/// What `locoref go2` runs.
pub struct Go2Args {
    /// The controller (backbone, proposed, policy:PATH, …).
    pub controller: ControllerRef,
    /// The locoref configuration file.
    pub config: Option<PathBuf>,
    /// `--set` overrides.
    pub sets: Vec<String>,
    /// The `[go2]` file (default: the defaults, = configs/go2.toml).
    pub go2_config: Option<PathBuf>,
    /// Loop options.
    pub run: RunOptions,
}

/// Runs the loop; `on_notice` hears what the operator should know before it starts,
/// `on_change` the state machine's mode changes.
pub fn go2(
    a: &Go2Args,
    on_notice: &mut dyn FnMut(&str),
    on_change: &mut dyn FnMut(f64, Mode, Cause),
) -> Result<RunSummary, String> {
    let cfg = match &a.go2_config {
        Some(p) => Go2Config::load(p)?,
        None => Go2Config::default(),
    };
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let stack = deploy_stack(&model, &a.controller, a.config.as_deref(), &a.sets)?;
    if let Some(n) = foot_force_notice(stack.config(), &cfg) {
        on_notice(&n);
    }
    let mut machine = Machine::new(&cfg, stack, model.joint_range)?;
    run(&cfg, &mut machine, &a.run, on_change)
}

/// Whether the controller's estimator reads the feet's contact sensors and the robot's are
/// calibrated (`[go2.foot_force]`); a sentence when they do not match.
pub fn foot_force_notice(stack: &locoref_env::SimConfig, go2: &Go2Config) -> Option<String> {
    let threshold = stack.env.estimator.contact_force_threshold;
    match (threshold > 0.0, go2.foot_force.calibrated()) {
        (true, false) => Some(format!(
            "the controller's estimator reads foot contact (env.estimator.\
             contact_force_threshold = {threshold} N) but [go2.foot_force] is not calibrated: \
             it trusts the gait schedule alone (docs/go2.md, \"Foot force\")"
        )),
        (false, true) => Some(
            "[go2.foot_force] is calibrated but the controller's estimator does not read \
             foot contact (env.estimator.contact_force_threshold = 0): the readings are logged \
             only"
                .into(),
        ),
        _ => None,
    }
}

/// The foot sensors' calibration from a hung-up and a standing `--log`
/// ([`locoref_go2::calibrate::foot_force_calibration`]) for a robot of `mass` kg (default:
/// the model's); with the weight it assumed (N).
pub fn calibrate_feet(
    hung: &Path,
    standing: &Path,
    mass: Option<f64>,
) -> Result<(FootForceConfig, f64), String> {
    let mass = match mass {
        Some(m) if m.is_finite() && m > 0.0 => m,
        Some(m) => return Err(format!("--mass must be a positive number of kg, got {m}")),
        None => Go2Model::load_default()
            .map_err(|e| e.to_string())?
            .total_mass(),
    };
    let weight = mass * locoref_model::constants::GRAVITY;
    let (h, s) = (read_log(hung)?, read_log(standing)?);
    let c = foot_force_calibration(&h, &s, weight)
        .map_err(|e| format!("{} and {}: {e}", hung.display(), standing.display()))?;
    Ok((c, weight))
}

/// The summary as the command line prints it.
pub fn summary_text(s: &RunSummary) -> String {
    let mut out = format!(
        "ticks {}   commands sent {}   readings valid {}   rejected {}\n\
         final mode {} ({})\n",
        s.ticks,
        s.sent,
        s.valid,
        s.rejected,
        s.mode.name(),
        s.cause.name()
    );
    if let Some(r) = &s.sport_mode {
        out.push_str(&r.text());
        out.push('\n');
    }
    for (t, c) in &s.faults {
        out.push_str(&format!("safety: damping at {t:.3} s ({})\n", c.name()));
    }
    if let Some(t) = &s.timing {
        let ms = |v: [f64; 3]| format!("{:.3} / {:.3} / {:.3}", v[0] * 1e3, v[1] * 1e3, v[2] * 1e3);
        out.push_str(&format!(
            "loop period p50/p99/max (ms): {}\n\
             reading age at send, since receipt p50/p99/max (ms): {}\n\
             reading age at send, since the robot sent it p50/p99/max (ms): {}\n\
             tick compute p50/p99/max (ms): {}\n",
            ms(t.period),
            ms(t.age_rx),
            ms(t.age_src),
            ms(t.compute)
        ));
    }
    if let Some(p) = &s.log {
        out.push_str(&format!("log: {}\n", p.display()));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_mismatch_between_the_estimator_and_the_foot_sensors_calibration_is_told() {
        let mut stack = locoref_env::SimConfig::default();
        let mut go2 = Go2Config::default();
        assert_eq!(foot_force_notice(&stack, &go2), None, "neither");
        stack.env.estimator.contact_force_threshold = 30.0;
        let n = foot_force_notice(&stack, &go2).unwrap();
        assert!(n.contains("not calibrated") && n.contains("30 N"), "{n}");
        go2.foot_force.scale = [0.25; 4];
        assert_eq!(foot_force_notice(&stack, &go2), None, "both");
        stack.env.estimator.contact_force_threshold = 0.0;
        let n = foot_force_notice(&stack, &go2).unwrap();
        assert!(n.contains("logged only"), "{n}");
    }
}
