//! `locoref go2`: the deployable stack for a controller reference, inside `locoref-go2`'s
//! state machine and 500 Hz DDS loop (all logic lives there; this resolves the controller
//! and formats the summary).

use crate::episode::deploy_stack;
use locoref_eval::controller::ControllerRef;
use locoref_go2::machine::Machine;
use locoref_go2::run::{run, RunOptions, RunSummary};
use locoref_go2::{Cause, Go2Config, Mode};
use locoref_model::Go2Model;
use std::path::PathBuf;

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

/// Runs the loop; `on_change` hears the state machine's mode changes.
pub fn go2(a: &Go2Args, on_change: &mut dyn FnMut(f64, Mode, Cause)) -> Result<RunSummary, String> {
    let cfg = match &a.go2_config {
        Some(p) => Go2Config::load(p)?,
        None => Go2Config::default(),
    };
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let stack = deploy_stack(&model, &a.controller, a.config.as_deref(), &a.sets)?;
    let mut machine = Machine::new(&cfg, stack, model.joint_range)?;
    run(&cfg, &mut machine, &a.run, on_change)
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
