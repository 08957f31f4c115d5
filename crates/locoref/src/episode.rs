//! Single episodes of `run`, `demo` and `replay`: the controller resolved from its reference,
//! the episode driven (the 500 Hz backbone/MPC loop, or a policy through the environment's
//! 100 Hz steps) and its figures.

use locoref_control::Command;
use locoref_env::episode::{run_episode_observed, Disturbance, EpisodeResult, EpisodeSpec};
use locoref_eval::controller::{controller_config, load_policy, ControllerRef, LoadedPolicy};
use locoref_eval::env_runner::ControllerKind;
use locoref_eval::EvalError;
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

/// The commands an episode accepts: per axis, the range in which the backbone (neutral
/// references) still trots 10 s and tracks the command on flat ground, measured with
/// `locoref run --duration 10` (docs/cli.md, "Command range"): it falls at vx 2.5 and −2.0
/// m/s and at a 3 rad/s yaw rate. Extremes of several axes at once can still fail.
pub const COMMAND_LIMITS: CommandLimits = CommandLimits {
    vx: [-1.5, 2.0],
    vy: [-0.8, 0.8],
    yaw_rate: [-2.0, 2.0],
};

/// Closed ranges of the velocity command (m/s, m/s, rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandLimits {
    /// Forward velocity.
    pub vx: [f64; 2],
    /// Lateral velocity.
    pub vy: [f64; 2],
    /// Yaw rate.
    pub yaw_rate: [f64; 2],
}

/// The options of one episode (what `run` and `replay` share, and Python's `episode`).
#[derive(Debug, Clone)]
pub struct EpisodeOptions {
    /// The controller (default: the backbone).
    pub controller: Option<ControllerRef>,
    /// Forward velocity command (m/s).
    pub vx: f64,
    /// Lateral velocity command (m/s).
    pub vy: f64,
    /// Yaw-rate command (rad/s).
    pub yaw_rate: f64,
    /// Episode duration (s).
    pub duration: f64,
    /// Seed of the randomized initial state.
    pub seed: u64,
    /// Body-frame velocity change (m/s) ...
    pub push: Option<[f64; 3]>,
    /// ... applied at this time (s).
    pub push_time: f64,
    /// Configuration file (a policy: its training configuration when absent).
    pub config: Option<PathBuf>,
    /// `key=value` overrides.
    pub sets: Vec<String>,
}

impl Default for EpisodeOptions {
    fn default() -> Self {
        EpisodeOptions {
            controller: None,
            vx: 0.8,
            vy: 0.0,
            yaw_rate: 0.0,
            duration: 20.0,
            seed: 0,
            push: None,
            push_time: 1.2,
            config: None,
            sets: Vec::new(),
        }
    }
}

impl EpisodeOptions {
    /// The controller (default: the backbone).
    pub fn controller(&self) -> ControllerRef {
        self.controller
            .clone()
            .unwrap_or(ControllerRef::Fixed(ControllerKind::Backbone))
    }

    /// Checks the numbers and builds the episode.
    pub fn spec(&self) -> Result<EpisodeSpec, EvalError> {
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(EvalError::setting(
                "duration",
                format!(
                    "must be a positive number of seconds, got {}",
                    self.duration
                ),
            ));
        }
        if !self.push_time.is_finite() {
            return Err(EvalError::setting(
                "push_time",
                format!("must be finite, got {}", self.push_time),
            ));
        }
        let l = COMMAND_LIMITS;
        for (name, v, [lo, hi], unit) in [
            ("vx", self.vx, l.vx, "m/s"),
            ("vy", self.vy, l.vy, "m/s"),
            ("yaw_rate", self.yaw_rate, l.yaw_rate, "rad/s"),
        ] {
            if !v.is_finite() {
                return Err(EvalError::setting(name, format!("must be finite, got {v}")));
            }
            if !(lo..=hi).contains(&v) {
                return Err(EvalError::setting(
                    name,
                    format!(
                        "{v} {unit} is outside what the controller can follow: {lo} to {hi} {unit}"
                    ),
                ));
            }
        }
        Ok(EpisodeSpec {
            command: Command {
                vx: self.vx,
                vy: self.vy,
                yaw_rate: self.yaw_rate,
            },
            duration: self.duration,
            seed: self.seed,
            disturbance: self.push.map(|p| Disturbance {
                time: self.push_time,
                dv_b: Vector3::from(p),
            }),
            ..EpisodeSpec::default()
        })
    }
}

/// A resolved `run`/`demo` controller: display name, configuration and the policy, if any.
pub struct Driven {
    /// Display name.
    pub name: String,
    /// The configuration episodes run with.
    pub cfg: LocorefConfig,
    /// The policy supervising the backbone, if any.
    pub policy: Option<locoref_rl::Policy>,
}

/// Loads a configuration file, or the paper's defaults.
pub fn load_config(path: Option<&Path>) -> Result<LocorefConfig, String> {
    match path {
        Some(p) => LocorefConfig::load(p),
        None => Ok(LocorefConfig::default()),
    }
}

/// Loads the policy and the configuration the episodes run with (`config`: a configuration
/// file, `sets`: overrides on top of it or of a checkpoint's stored configuration).
pub fn resolve(
    controller: &ControllerRef,
    config: Option<&Path>,
    sets: &[String],
) -> Result<Driven, String> {
    let given = config.map(LocorefConfig::load).transpose()?;
    let Some(path) = controller.policy_path()? else {
        let kind = controller
            .fixed()
            .expect("a controller without a policy is fixed");
        let mut cfg = controller_config(given.as_ref(), None, sets, None)?;
        kind.apply(&mut cfg);
        return Ok(Driven {
            name: kind.name().to_string(),
            cfg,
            policy: None,
        });
    };
    let LoadedPolicy {
        metadata,
        policy,
        mut cfg,
        ..
    } = load_policy(&path, given.as_ref(), sets, None)?;
    // the policy sees what evaluation gives it: no training randomization, noise on
    cfg.env = cfg.env.for_evaluation();
    cfg.terrain = cfg.terrain.for_evaluation();
    cfg.env.driver = locoref_env::env::policy_driver(cfg.env.driver);
    let at = metadata.get("transitions").and_then(|v| v.as_u64());
    Ok(Driven {
        name: match at {
            Some(t) => format!(
                "policy {} ({:.1} M transitions)",
                path.display(),
                t as f64 / 1e6
            ),
            None => format!("policy {}", path.display()),
        },
        cfg,
        policy: Some(policy),
    })
}

/// One `run`/`demo` episode: the backbone/MPC loop, or the policy through the environment.
pub fn drive(
    model: &Go2Model,
    d: &mut Driven,
    spec: &EpisodeSpec,
    observe: impl FnMut(&locoref_env::episode::Plant, f64),
) -> EpisodeResult {
    match &mut d.policy {
        // The estimator sits in the environment's measurement path: the fixed controllers run
        // there too, with neutral references (what a zero action decodes to).
        None if d.cfg.env.state == locoref_env::config::StateSource::Estimated => {
            locoref_env::env::run_supervised_episode(
                model,
                &d.cfg,
                spec,
                &mut |_, a| a.fill(0.0),
                observe,
            )
        }
        None => run_episode_observed(model, &d.cfg, spec, observe),
        Some(p) => locoref_env::env::run_supervised_episode(
            model,
            &d.cfg,
            spec,
            &mut |o, a| p.act(o, a),
            observe,
        ),
    }
}

/// The figures `locoref run --json` writes: the episode's [`EpisodeResult`] with the
/// controller's name, the command, seed, duration and wall time.
pub fn run_json(
    name: &str,
    r: &EpisodeResult,
    episode: &EpisodeOptions,
    wall_seconds: f64,
) -> Result<serde_json::Value, String> {
    let mut v = serde_json::to_value(r).map_err(|e| e.to_string())?;
    v["controller"] = name.into();
    v["command"] =
        serde_json::json!({"vx": episode.vx, "vy": episode.vy, "yaw_rate": episode.yaw_rate});
    v["seed"] = episode.seed.into();
    v["duration"] = episode.duration.into();
    v["wall_seconds"] = wall_seconds.into();
    Ok(v)
}

/// One `locoref run` episode without printing: the controller resolved, the episode driven,
/// and its [`run_json`] figures returned.
pub fn run_figures(
    model: &Go2Model,
    episode: &EpisodeOptions,
) -> Result<serde_json::Value, String> {
    let spec = episode.spec()?;
    let mut driven = resolve(
        &episode.controller(),
        episode.config.as_deref(),
        &episode.sets,
    )?;
    let t0 = std::time::Instant::now();
    let r = drive(model, &mut driven, &spec, |_, _| {});
    run_json(&driven.name, &r, episode, t0.elapsed().as_secs_f64())
}

/// `locoref act`: the policy's deterministic actions for the observation rows in `obs_path`.
pub fn act_json(policy: &Path, obs_path: &Path) -> Result<serde_json::Value, String> {
    let ck =
        locoref_rl::Checkpoint::load(policy).map_err(|e| format!("{}: {e}", policy.display()))?;
    let text = locoref_io::read_text_limited(
        obs_path,
        "observation file",
        locoref_io::MAX_JSON_FILE_BYTES,
    )
    .map_err(|e| e.to_string())?;
    let rows: Vec<Vec<f32>> = serde_json::from_str(&text).map_err(|e| {
        format!(
            "{}: observations must be a JSON array of number rows: {e}",
            obs_path.display()
        )
    })?;
    let mut p = locoref_rl::Policy::from_checkpoint(&ck, 1)
        .map_err(|e| format!("{}: {e}", policy.display()))?;
    let (od, ad) = (p.obs_dim(), p.act_dim());
    let mut out = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        if r.len() != od {
            return Err(format!(
                "{}: row {i} has {} entries, the policy expects {od}",
                obs_path.display(),
                r.len()
            ));
        }
        let mut a = vec![0.0f32; ad];
        p.act(r, &mut a);
        out.push(a);
    }
    serde_json::to_value(out).map_err(|e| e.to_string())
}

/// The column header of the episode table `run`, `demo` and `replay` print.
pub fn result_header() -> String {
    format!(
        "{:<28} {:>9} {:>7} {:>8} {:>8} {:>8} {:>7} {:>7}",
        "episode", "outcome", "time s", "vx m/s", "vy m/s", "τrms Nm", "|roll|", "|pitch|"
    )
}

/// One row of that table.
pub fn result_row(label: &str, r: &EpisodeResult) -> String {
    format!(
        "{label:<28} {:>9} {:>7.2} {:>8.3} {:>8.3} {:>8.2} {:>7.3} {:>7.3}",
        if r.survived { "survived" } else { "FELL" },
        r.time,
        r.mean_forward_speed,
        r.mean_lateral_speed,
        r.torque_rms,
        r.max_abs_roll,
        r.max_abs_pitch
    )
}

/// The demo's six push directions in the body frame.
pub const DEMO_DIRECTIONS: [(&str, [f64; 3]); 6] = [
    ("forward", [1.0, 0.0, 0.0]),
    ("backward", [-1.0, 0.0, 0.0]),
    ("left", [0.0, 1.0, 0.0]),
    ("right", [0.0, -1.0, 0.0]),
    ("up", [0.0, 0.0, 1.0]),
    ("down", [0.0, 0.0, -1.0]),
];

/// The demo's episodes: a 10 s trot at 0.8 m/s, then one 6.7 s episode per direction with a
/// `push` m/s velocity change after three gait cycles (1.2 s). Labels and specs.
pub fn demo_episodes(seed: u64, push: f64) -> Vec<(String, String, EpisodeSpec)> {
    let mut v = vec![(
        "trot".to_string(),
        "trot 0.8 m/s".to_string(),
        EpisodeSpec {
            duration: 10.0,
            seed,
            ..EpisodeSpec::default()
        },
    )];
    for (i, (name, d)) in DEMO_DIRECTIONS.iter().enumerate() {
        v.push((
            format!("push_{name}"),
            format!("push {push} m/s {name}"),
            EpisodeSpec {
                duration: 1.2 + 5.5,
                seed: seed + 1 + i as u64,
                disturbance: Some(Disturbance {
                    time: 1.2,
                    dv_b: Vector3::from(*d) * push,
                }),
                ..EpisodeSpec::default()
            },
        ));
    }
    v
}

/// The deployable stack (`locoref_deploy::DeployStack`) for `controller` (`backbone`,
/// `proposed`, `proposed:local` or `policy:PATH`, a structured-action checkpoint), with the
/// configuration `resolve` gives it (a policy's stored training configuration unless
/// `config` is given) and the overrides `sets`.
pub fn deploy_stack(
    model: &Go2Model,
    controller: &ControllerRef,
    config: Option<&Path>,
    sets: &[String],
) -> Result<locoref_deploy::DeployStack, String> {
    if matches!(controller.fixed(), Some(ControllerKind::Mpc)) {
        return Err(
            "the deployable stack runs the backbone, supervised or not; mpc is a \
                    simulation baseline only"
                .into(),
        );
    }
    let d = resolve(controller, config, sets)?;
    locoref_deploy::DeployStack::new(model, &d.cfg, d.policy)
        .map_err(|e| format!("{}: {e}", d.name))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn commands_outside_the_followable_range_are_refused_with_the_range() {
        let ok = EpisodeOptions::default();
        assert!(ok.spec().is_ok());
        let e = EpisodeOptions {
            vx: 1e9,
            ..EpisodeOptions::default()
        }
        .spec()
        .unwrap_err();
        assert!(
            matches!(&e, EvalError::InvalidArgument { name: "vx", reason } if reason.contains("-1.5 to 2 m/s")),
            "{e}"
        );
        let e = EpisodeOptions {
            yaw_rate: -3.0,
            ..EpisodeOptions::default()
        }
        .spec()
        .unwrap_err();
        assert!(
            matches!(&e, EvalError::InvalidArgument { name: "yaw_rate", reason } if reason.contains("rad/s")),
            "{e}"
        );
        let e = EpisodeOptions {
            vy: f64::NAN,
            ..EpisodeOptions::default()
        }
        .spec()
        .unwrap_err();
        assert!(e.to_string().contains("finite"), "{e}");
    }

    #[test]
    fn the_demo_has_a_trot_and_six_pushes_after_three_gait_cycles() {
        let eps = demo_episodes(4, 2.0);
        assert_eq!(eps.len(), 7);
        assert_eq!(eps[0].2.duration, 10.0);
        let left = &eps[3].2;
        let d = left.disturbance.unwrap();
        assert_eq!((d.time, d.dv_b.y, left.seed), (1.2, 2.0, 7));
    }
}
