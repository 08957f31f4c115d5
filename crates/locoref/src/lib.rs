//! `locoref`: the command-line interface (demo, run, train, eval, replay, reproduce, bench)
//! as a library, so that other front ends (the Python package) run the same code paths; the
//! `locoref` binary is [`cli_main`].

pub mod bench;
pub mod evalcmd;
pub mod replay;
pub mod reproduce;
pub mod traincmd;

use clap::{Parser, Subcommand, ValueEnum};
use locoref_control::Command;
use locoref_env::episode::{run_episode_observed, Disturbance, EpisodeResult, EpisodeSpec};
use locoref_env::LocorefConfig;
use locoref_model::Go2Model;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "locoref",
    version,
    about = "Learned supervision of model-based quadruped locomotion (Go2, MuJoCo)"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

/// Controllers that can drive the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ControllerKind {
    /// The model-based backbone with neutral references (zero policy action).
    Backbone,
    /// The MPC+WBIC baseline: convex MPC reaction forces into the same WBIC.
    Mpc,
}

impl ControllerKind {
    /// Sets the configuration's in-loop driver for this controller.
    pub fn apply(self, cfg: &mut LocorefConfig) {
        cfg.env.driver = match self {
            ControllerKind::Backbone => locoref_env::config::Driver::Structured,
            ControllerKind::Mpc => locoref_env::config::Driver::Mpc,
        };
    }

    /// Display name.
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Backbone => "backbone",
            ControllerKind::Mpc => "mpc_wbic",
        }
    }
}

/// What `run` and `demo` drive the robot with: a fixed controller, a trained policy
/// supervising the backbone, or the latest finished proposed run of the reproduction.
#[derive(Debug, Clone, PartialEq)]
pub enum RunController {
    /// The backbone or MPC+WBIC.
    Fixed(ControllerKind),
    /// A `locoref train` checkpoint (its stored configuration unless --config is given).
    Policy(PathBuf),
    /// `reproduction/proposed-s*/final.safetensors`, the newest finished one.
    Proposed,
}

impl std::str::FromStr for RunController {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "backbone" => Ok(Self::Fixed(ControllerKind::Backbone)),
            "mpc" => Ok(Self::Fixed(ControllerKind::Mpc)),
            "proposed" => Ok(Self::Proposed),
            _ => match s.strip_prefix("policy:") {
                Some(p) if !p.is_empty() => Ok(Self::Policy(PathBuf::from(p))),
                _ => Err(format!(
                    "controller must be backbone, mpc, proposed or policy:PATH, got '{s}'"
                )),
            },
        }
    }
}

/// The finished proposed run `--controller proposed` uses: the newest
/// `reproduction/proposed-s*/final.safetensors` (written when a seed reaches its horizon).
pub fn proposed_policy() -> Result<PathBuf, String> {
    let root = Path::new("reproduction");
    let mut found: Vec<(std::time::SystemTime, PathBuf)> = std::fs::read_dir(root)
        .into_iter()
        .flatten()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("proposed-s"))
        .map(|e| e.path().join("final.safetensors"))
        .filter_map(|p| Some((std::fs::metadata(&p).ok()?.modified().ok()?, p)))
        .collect();
    found.sort();
    found.pop().map(|(_, p)| p).ok_or_else(|| {
        "no finished proposed run under reproduction/ yet (`locoref reproduce --plan \
         configs/reproduce-paper.toml --out reproduction` writes proposed-s0/final.safetensors \
         at 85 M transitions; `--status` shows how far it is). Meanwhile pass a checkpoint, e.g. \
         --controller policy:reproduction/proposed-s0/progress/10.48576M/policy.safetensors"
            .to_string()
    })
}

/// Parses an `env.driver` name.
fn parse_driver(s: &str) -> Result<locoref_env::config::Driver, String> {
    toml::Value::String(s.to_string())
        .try_into()
        .map_err(|_| format!("driver must be structured, mpc or joint, got '{s}'"))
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

impl RunController {
    /// Loads the policy and the configuration the episodes run with (`config`: --config,
    /// `sets`: --set overrides on top of it or of a checkpoint's stored configuration).
    pub fn resolve(&self, config: &Option<PathBuf>, sets: &[String]) -> Result<Driven, String> {
        let path = match self {
            RunController::Fixed(k) => {
                let mut cfg = load_config(config)?.with_overrides(sets)?;
                k.apply(&mut cfg);
                return Ok(Driven {
                    name: k.name().to_string(),
                    cfg,
                    policy: None,
                });
            }
            RunController::Policy(p) => p.clone(),
            RunController::Proposed => proposed_policy()?,
        };
        let ck =
            locoref_rl::Checkpoint::load(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut cfg: LocorefConfig = match (config, ck.metadata.get("config")) {
            (Some(_), _) | (None, None) => load_config(config)?,
            (None, Some(v)) => serde_json::from_value::<LocorefConfig>(v.clone()).map_err(|e| {
                format!(
                    "{}: the stored training config does not load: {e}",
                    path.display()
                )
            })?,
        }
        .with_overrides(sets)?;
        // the policy sees what evaluation gives it: no training randomization, noise on
        cfg.env = cfg.env.for_evaluation();
        cfg.env.driver = locoref_env::env::policy_driver(cfg.env.driver);
        ck.expect_dims(
            locoref_env::env::obs_dim(cfg.env.driver),
            locoref_env::env::action_dim(cfg.env.driver),
        )
        .map_err(|e| format!("{} (env.driver {:?}): {e}", path.display(), cfg.env.driver))?;
        let policy = locoref_rl::Policy::from_checkpoint(&ck, 1)
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let at = ck.metadata.get("transitions").and_then(|v| v.as_u64());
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
}

/// One `run`/`demo` episode: the backbone/MPC loop, or the policy through the environment.
pub fn drive(
    model: &Go2Model,
    d: &mut Driven,
    spec: &EpisodeSpec,
    observe: impl FnMut(&locoref_env::episode::Plant, f64),
) -> locoref_env::episode::EpisodeResult {
    match &mut d.policy {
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

/// The episode options `run` and `replay` share.
#[derive(clap::Args, Debug, Clone)]
pub struct EpisodeArgs {
    /// Controller to run: backbone, mpc, proposed (the latest finished proposed run of
    /// `reproduction/`) or policy:PATH (a `locoref train` checkpoint) [default: backbone].
    #[arg(long)]
    pub controller: Option<RunController>,
    /// Forward velocity command (m/s).
    #[arg(long, default_value_t = 0.8)]
    pub vx: f64,
    /// Lateral velocity command (m/s).
    #[arg(long, default_value_t = 0.0)]
    pub vy: f64,
    /// Yaw-rate command (rad/s).
    #[arg(long, default_value_t = 0.0)]
    pub yaw_rate: f64,
    /// Episode duration (s).
    #[arg(long, default_value_t = 20.0)]
    pub duration: f64,
    /// Seed of the randomized initial state.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Optional push: body-frame velocity change "dx,dy,dz" (m/s) ...
    #[arg(long, value_parser = parse_vec3, allow_hyphen_values = true)]
    pub push: Option<[f64; 3]>,
    /// ... applied at this time (s); default after three gait cycles.
    #[arg(long, default_value_t = 1.2)]
    pub push_time: f64,
    /// Configuration file (TOML); default: the paper's values (a policy: its training config).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value, e.g. --set env.noise.enabled=false (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

impl EpisodeArgs {
    /// The controller (default: the backbone).
    pub fn controller(&self) -> RunController {
        self.controller
            .clone()
            .unwrap_or(RunController::Fixed(ControllerKind::Backbone))
    }

    /// Checks the numbers and builds the episode.
    pub fn spec(&self) -> Result<EpisodeSpec, String> {
        if !(self.duration.is_finite() && self.duration > 0.0) {
            return Err(format!(
                "--duration must be a positive number of seconds, got {}",
                self.duration
            ));
        }
        for (name, v) in [
            ("--vx", self.vx),
            ("--vy", self.vy),
            ("--yaw-rate", self.yaw_rate),
            ("--push-time", self.push_time),
        ] {
            if !v.is_finite() {
                return Err(format!("{name} must be finite, got {v}"));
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

/// The figures `locoref run --json` writes: the episode's [`EpisodeResult`] with the
/// controller's name, the command, seed, duration and wall time.
pub fn run_json(
    name: &str,
    r: &EpisodeResult,
    episode: &EpisodeArgs,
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
pub fn run_figures(model: &Go2Model, episode: &EpisodeArgs) -> Result<serde_json::Value, String> {
    let spec = episode.spec()?;
    let mut driven = episode
        .controller()
        .resolve(&episode.config, &episode.sets)?;
    let t0 = std::time::Instant::now();
    let r = drive(model, &mut driven, &spec, |_, _| {});
    run_json(&driven.name, &r, episode, t0.elapsed().as_secs_f64())
}

/// `locoref act`: the policy's deterministic actions for the observation rows in `obs_path`.
pub fn act_json(policy: &Path, obs_path: &Path) -> Result<serde_json::Value, String> {
    let ck =
        locoref_rl::Checkpoint::load(policy).map_err(|e| format!("{}: {e}", policy.display()))?;
    let text = std::fs::read_to_string(obs_path)
        .map_err(|e| format!("cannot read {}: {e}", obs_path.display()))?;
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

/// How the evaluation disturbance is applied.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
enum DisturbanceArg {
    /// Instantaneous base-velocity change v⁺ = v⁻ + R_wb Δv_b (eq. 10).
    VelocityJump,
    /// Constant base force for the pulse duration with F·Δt = m·Δv.
    ForcePulse,
}

#[derive(Subcommand)]
enum Cmd {
    /// Short showcase: the backbone trots, then survives a push in each of six directions.
    Demo {
        /// Controller to show: backbone, mpc, proposed or policy:PATH.
        #[arg(long, default_value = "backbone")]
        controller: RunController,
        /// Configuration file (TOML); default: the paper's values.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Seed of the initial states.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Size of the instantaneous velocity change in each direction (m/s).
        #[arg(long, default_value_t = 0.5)]
        push: f64,
        /// Write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Runs one episode and prints realized speed, survival, torque RMS and max |roll|/|pitch|.
    #[command(allow_negative_numbers = true)]
    Run {
        #[command(flatten)]
        episode: EpisodeArgs,
        /// Write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Write a 100 Hz CSV trace of base state, contacts, forces and torques.
        #[arg(long)]
        trace: Option<PathBuf>,
    },
    /// Runs one episode (the options of `run`), or reruns an evaluation episode exactly, and
    /// writes a self-contained HTML replay: the robot in 3-D, push, footholds, swing targets,
    /// WBIC forces, gait diagram, policy action, timeline and plots (no network needed).
    #[command(allow_negative_numbers = true)]
    Replay {
        #[command(flatten)]
        run: EpisodeArgs,
        /// Rerun an episode of this `locoref eval` results folder instead (its controller and
        /// configuration come from the folder's eval-setup.json unless --controller, --config
        /// or --set are given).
        #[arg(long, value_name = "RESULTS_DIR",
              conflicts_with_all = ["vx", "vy", "yaw_rate", "duration", "seed", "push", "push_time"])]
        from_eval: Option<PathBuf>,
        /// Cell of --from-eval: DIRECTION:MAGNITUDE (e.g. left:3.5) or undisturbed.
        #[arg(long, requires = "from_eval")]
        cell: Option<String>,
        /// Episode index within the cell (0-based).
        #[arg(long, requires = "from_eval")]
        episode: Option<u32>,
        /// Instance of --from-eval (a training seed such as seed0; default: its only one).
        #[arg(long, requires = "from_eval")]
        instance: Option<String>,
        /// With --from-eval: replay the first K failed episodes of every cell into the folder
        /// --out (default replays/).
        #[arg(long, value_name = "K", requires = "from_eval", conflicts_with_all = ["cell", "episode"])]
        failures: Option<u32>,
        /// Output HTML file (default replay.html); a folder with --failures.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Also write the recorded data as PATH.json or PATH.csv (schema: docs/replay.md).
        #[arg(long)]
        trajectory: Option<PathBuf>,
        /// Write the episode's figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Disturbance-survival evaluation on the paper's grid (resumable, parallel, deterministic).
    Eval {
        /// Controller to evaluate: backbone, mpc or policy:PATH (a `locoref train` checkpoint).
        /// Repeat with several policies (e.g. three training seeds) to evaluate them as the
        /// instances of one result set (mean ± SD across them).
        #[arg(long, default_value = "backbone")]
        controller: Vec<evalcmd::ControllerSpec>,
        /// Name of the result set (default: backbone, mpc_wbic or policy).
        #[arg(long)]
        name: Option<String>,
        /// Grid preset: paper (6 × 10 magnitudes × 100 episodes + undisturbed) or quick.
        #[arg(long, default_value = "paper")]
        grid: String,
        /// Episodes per cell (overrides the preset).
        #[arg(long)]
        episodes: Option<u32>,
        /// Skip the c50 extension beyond the largest magnitude.
        #[arg(long)]
        no_extension: bool,
        /// Output folder (results.json, results.csv, report.md, figures, cell cache).
        #[arg(long)]
        out: PathBuf,
        /// Instance name (a training seed or the fixed controller's name).
        #[arg(long)]
        instance: Option<String>,
        /// Base seed of the episode seeds.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Undisturbed full trajectories for the nominal characteristics.
        #[arg(long, default_value_t = 5)]
        nominal: u32,
        /// Disturbance: velocity-jump (eq. 10, the paper's protocol) or force-pulse
        /// (constant 0.2 s force with F·Δt = m·Δv, the sensitivity mode).
        #[arg(long, value_enum, default_value = "velocity-jump")]
        disturbance: DisturbanceArg,
        /// Override a config value, e.g. --set env.noise.enabled=false (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Configuration file (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Write the summary figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Run only shard K of N (episodes with index ≡ K mod N of each cell it needs next),
        /// e.g. 0/4, into the same cache; no report. Rerun the shards for each c50-extension
        /// step, then run without --shard for the report (identical to an unsharded run).
        #[arg(long, value_name = "K/N")]
        shard: Option<locoref_eval::Shard>,
        /// Import the cells and shard shares of these eval folders (e.g. shards run on other
        /// machines) into --out's cache first, then finish the grid and write the report.
        #[arg(long, value_name = "DIR", num_args = 1..)]
        merge: Vec<PathBuf>,
    },
    /// PPO training of the structured-reference policy (progress bar, metrics log, checkpoints).
    Train {
        /// Configuration file (TOML); default: the paper's recipe (configs/paper.toml).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override a config value, e.g. --set train.envs=64 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Seed of the networks, the sampling and the environments.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Run folder (config.toml, metrics.jsonl, checkpoints/, final.safetensors).
        #[arg(long)]
        out: PathBuf,
        /// Continue the run in --out from its newest checkpoint.
        #[arg(long)]
        resume: bool,
        /// Print one line per iteration instead of a progress bar (automatic without a terminal).
        #[arg(long)]
        quiet: bool,
        /// Write the run summary as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Training curves of a run (episode length, timeout fraction, reward; Fig. 3) as PNG and SVG.
    Plot {
        /// Run folder written by `locoref train`.
        run: PathBuf,
        /// Output folder (default: the run folder).
        #[arg(long)]
        out: Option<PathBuf>,
        /// An eval results folder whose grid survival is drawn on the robustness curve (a run
        /// of `locoref reproduce` with progress evaluations), e.g. the backbone's quick grid.
        #[arg(long = "reference", value_name = "DIR")]
        references: Vec<PathBuf>,
    },
    /// Compares training runs at equal transitions: falls per 1000 transitions, reward, clip
    /// fraction, approximate KL and explained variance per window and curriculum phase, with
    /// overlaid curves (comparison.{md,json}, training-comparison.{png,svg}).
    CompareRuns {
        /// Run folders written by `locoref train` (same transitions per iteration).
        #[arg(required = true, num_args = 2..)]
        runs: Vec<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Iterations per table row.
        #[arg(long, default_value_t = 10)]
        window: usize,
        /// Write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Compares result sets side by side (Markdown to stdout; figures with --out).
    Report {
        /// Result folders (or results.json files) written by `locoref eval`.
        #[arg(required = true)]
        results: Vec<PathBuf>,
        /// Folder for comparison.md and figures.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Runs an experiment plan (train, eval and report jobs) resumably into --out.
    ///
    /// Rerun the same command after an interruption: finished jobs are skipped, a partial train
    /// job resumes from its newest checkpoint, a partial eval from its cell cache. kill -STOP /
    /// kill -CONT pause and continue safely; kill -9 loses at most one checkpoint interval.
    Reproduce {
        /// Plan file (TOML with [[job]] tables), e.g. configs/reproduce-paper.toml.
        #[arg(long)]
        plan: PathBuf,
        /// Output folder: one subfolder per job.
        #[arg(long)]
        out: PathBuf,
        /// Worker threads for training (train.threads) and evaluation (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Run at the lowest CPU priority (nice 19).
        #[arg(long)]
        nice: bool,
        /// Print the state of every job and exit; runs nothing.
        #[arg(long)]
        status: bool,
        /// Write the status as JSON (with --status), or the final status after a run.
        #[arg(long)]
        json: Option<PathBuf>,
        /// Run only this job; its dependencies must be finished.
        #[arg(long)]
        only: Option<String>,
    },
    /// Runs a trained policy on given observations: deterministic actions (the actor mean
    /// after the frozen normalizer), as JSON rows — to check a policy outside the simulator.
    Act {
        /// The checkpoint (safetensors written by `locoref train`).
        #[arg(long)]
        policy: PathBuf,
        /// JSON file with the observations: an array of rows (each obs_dim numbers).
        #[arg(long)]
        obs: PathBuf,
        /// Write the actions here instead of stdout.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Prints the effective configuration as TOML (the defaults are the paper's values).
    Config {
        /// Configuration file to load and validate.
        #[arg(long)]
        config: Option<PathBuf>,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Pool throughput (transitions/s) with 1 and 2 threads against the physics ceiling.
    Env {
        /// Number of environments.
        #[arg(long, default_value_t = 256)]
        envs: usize,
        /// Measured synchronous steps per thread count.
        #[arg(long, default_value_t = 60)]
        steps: usize,
        /// Configuration file (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// The in-loop driver: structured, mpc, or joint (the joint-space baseline, measured
        /// beside the structured driver; its recipe is configs/jointspace.toml unless --config
        /// is a joint-space config).
        #[arg(long, value_parser = parse_driver)]
        driver: Option<locoref_env::config::Driver>,
        /// Write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Paper-size PPO iterations: rollout vs update time, projected wall time of the recipe.
    Train {
        /// Iterations to measure.
        #[arg(long, default_value_t = 1)]
        iterations: usize,
        /// Configuration file (TOML); default: the paper's recipe.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Override a config value, e.g. --set train.threads=1 (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        sets: Vec<String>,
        /// Write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// mj_step cost and solver work of contact/solver settings ([physics]) on one pushed trot.
    Physics {
        /// Ticks per setting per round.
        #[arg(long, default_value_t = 5000)]
        ticks: usize,
        /// Interleaved rounds.
        #[arg(long, default_value_t = 3)]
        rounds: usize,
        /// Configuration file (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
    /// Median µs per 500 Hz tick of the controller and of mj_step, and their ratio.
    Tick {
        /// Controller to measure.
        #[arg(long, value_enum, default_value = "backbone")]
        controller: ControllerKind,
        /// Number of measured ticks.
        #[arg(long, default_value_t = 20000)]
        ticks: usize,
        /// Configuration file (TOML).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Write the figures as JSON.
        #[arg(long)]
        json: Option<PathBuf>,
    },
}

fn parse_vec3(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').collect();
    if parts.len() != 3 {
        return Err(format!(
            "expected three comma-separated numbers like 0.5,0,0, got '{s}'"
        ));
    }
    let mut out = [0.0; 3];
    for (o, p) in out.iter_mut().zip(parts) {
        *o = p
            .trim()
            .parse::<f64>()
            .map_err(|_| format!("'{p}' is not a number"))?;
        if !o.is_finite() {
            return Err(format!("'{p}' is not finite"));
        }
    }
    Ok(out)
}

fn load_config(path: &Option<PathBuf>) -> Result<LocorefConfig, String> {
    match path {
        Some(p) => LocorefConfig::load(p),
        None => Ok(LocorefConfig::default()),
    }
}

/// Writes JSON atomically (temp file + rename).
pub(crate) fn write_json_atomic(path: &Path, value: &serde_json::Value) -> Result<(), String> {
    let text = serde_json::to_string_pretty(value).map_err(|e| e.to_string())? + "\n";
    locoref_eval::io::atomic_write(path, text.as_bytes()).map_err(|e| e.to_string())
}

pub(crate) fn print_result(label: &str, r: &EpisodeResult) {
    println!(
        "{label:<28} {:>9} {:>7.2} {:>8.3} {:>8.3} {:>8.2} {:>7.3} {:>7.3}",
        if r.survived { "survived" } else { "FELL" },
        r.time,
        r.mean_forward_speed,
        r.mean_lateral_speed,
        r.torque_rms,
        r.max_abs_roll,
        r.max_abs_pitch
    );
}

pub(crate) fn header() {
    println!(
        "{:<28} {:>9} {:>7} {:>8} {:>8} {:>8} {:>7} {:>7}",
        "episode", "outcome", "time s", "vx m/s", "vy m/s", "τrms Nm", "|roll|", "|pitch|"
    );
}

fn run() -> Result<(), String> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Run {
            episode,
            json,
            trace,
        } => {
            let spec = episode.spec()?;
            let mut driven = episode
                .controller()
                .resolve(&episode.config, &episode.sets)?;
            let model = Go2Model::load_default().map_err(|e| e.to_string())?;
            let (vx, vy, yaw_rate, seed) = (episode.vx, episode.vy, episode.yaw_rate, episode.seed);
            let t0 = std::time::Instant::now();
            let mut rows = String::new();
            if trace.is_some() {
                rows.push_str("t,x,y,z,vx_w,vy_w,vz_w,roll,pitch,yaw,c_fr,c_fl,c_hr,c_hl,fz_fr,fz_fl,fz_hr,fz_hl,z_des,tau_max\n");
            }
            // one row per 10 ms (every 5th tick, or every policy step)
            let mut next_row = 0.01;
            let r = drive(&model, &mut driven, &spec, |plant, t| {
                if trace.is_none() || t + 1e-9 < next_row {
                    return;
                }
                next_row += 0.01;
                let s = plant.sim.state();
                let rpy = s.rpy();
                let out = plant.backbone().wbic_output();
                let info = plant.backbone().info();
                let c = info.contact.map(u8::from);
                let tau_max = out.tau.iter().fold(0.0f64, |m, t| m.max(t.abs()));
                rows.push_str(&format!(
                    "{t:.3},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3},{:.4},{:.4},{:.4},{},{},{},{},{:.1},{:.1},{:.1},{:.1},{:.3},{:.2}\n",
                    s.pos_w.x, s.pos_w.y, s.pos_w.z, s.vel_w.x, s.vel_w.y, s.vel_w.z, rpy.x, rpy.y, rpy.z,
                    c[0], c[1], c[2], c[3], out.f_w[0].z, out.f_w[1].z, out.f_w[2].z, out.f_w[3].z,
                    info.body_pos_des_w.z, tau_max
                ));
            });
            let wall = t0.elapsed().as_secs_f64();
            if let Some(p) = &trace {
                locoref_eval::io::atomic_write(p, rows.as_bytes()).map_err(|e| e.to_string())?;
            }
            println!(
                "controller: {}   command: vx={vx} vy={vy} yaw_rate={yaw_rate}   seed={seed}",
                driven.name
            );
            header();
            print_result("run", &r);
            if let Some(reason) = r.fall_reason {
                println!("fall criterion: {reason:?}");
            }
            println!(
                "mean yaw rate {:.3} rad/s, mean |height error| {:.4} m, CoT {:.3}, QP failures {:.2}%, wall {:.2} s ({:.1}x real time)",
                r.mean_yaw_rate,
                r.mean_height_error,
                r.cost_of_transport,
                100.0 * r.qp_failure_fraction,
                wall,
                r.time / wall
            );
            if let Some(p) = json {
                write_json_atomic(&p, &run_json(&driven.name, &r, &episode, wall)?)?;
            }
            Ok(())
        }
        Cmd::Replay {
            run,
            from_eval,
            cell,
            episode,
            instance,
            failures,
            out,
            trajectory,
            json,
        } => replay::replay(replay::ReplayArgs {
            run,
            from_eval,
            cell,
            episode,
            instance,
            failures,
            out,
            trajectory,
            json,
        }),
        Cmd::Demo {
            controller,
            config,
            seed,
            push,
            json,
        } => {
            if !(push.is_finite() && push > 0.0) {
                return Err(format!(
                    "--push must be a positive velocity change in m/s, got {push}"
                ));
            }
            let mut driven = controller.resolve(&config, &[])?;
            let model = Go2Model::load_default().map_err(|e| e.to_string())?;
            match &controller {
                RunController::Fixed(ControllerKind::Backbone) => println!(
                    "locoref demo: the model-based backbone (neutral references) on the Go2"
                ),
                RunController::Fixed(ControllerKind::Mpc) => {
                    println!("locoref demo: the MPC+WBIC baseline on the Go2")
                }
                _ => println!(
                    "locoref demo: the learned supervisor over the backbone on the Go2 ({}; observation noise on)",
                    driven.name
                ),
            }
            println!("10 s trot at 0.8 m/s, then a {push} m/s push in each body direction after three gait cycles\n");
            header();
            let mut rows = Vec::new();
            let trot = EpisodeSpec {
                duration: 10.0,
                seed,
                ..EpisodeSpec::default()
            };
            let r = drive(&model, &mut driven, &trot, |_, _| {});
            print_result("trot 0.8 m/s", &r);
            rows.push(("trot".to_string(), r));
            let dirs = [
                ("forward", [1.0, 0.0, 0.0]),
                ("backward", [-1.0, 0.0, 0.0]),
                ("left", [0.0, 1.0, 0.0]),
                ("right", [0.0, -1.0, 0.0]),
                ("up", [0.0, 0.0, 1.0]),
                ("down", [0.0, 0.0, -1.0]),
            ];
            for (i, (name, d)) in dirs.iter().enumerate() {
                let spec = EpisodeSpec {
                    duration: 1.2 + 5.5,
                    seed: seed + 1 + i as u64,
                    disturbance: Some(Disturbance {
                        time: 1.2,
                        dv_b: Vector3::from(*d) * push,
                    }),
                    ..EpisodeSpec::default()
                };
                let r = drive(&model, &mut driven, &spec, |_, _| {});
                print_result(&format!("push {push} m/s {name}"), &r);
                rows.push((format!("push_{name}"), r));
            }
            let survived = rows.iter().filter(|(_, r)| r.survived).count();
            println!("\n{survived}/{} episodes survived", rows.len());
            if let Some(p) = json {
                let mut v: serde_json::Map<String, serde_json::Value> = rows
                    .iter()
                    .map(|(k, r)| (k.clone(), serde_json::to_value(r).unwrap()))
                    .collect();
                v.insert("push_dv_m_s".to_string(), serde_json::json!(push));
                write_json_atomic(&p, &serde_json::Value::Object(v))?;
            }
            Ok(())
        }
        Cmd::Eval {
            controller,
            name,
            grid,
            episodes,
            no_extension,
            out,
            instance,
            seed,
            threads,
            nominal,
            disturbance,
            sets,
            config,
            json,
            shard,
            merge,
        } => {
            let cfg = match &config {
                Some(p) => Some(LocorefConfig::load(p)?),
                None => None,
            };
            let mut sets = sets;
            sets.push(evalcmd::disturbance_mode_set(
                disturbance == DisturbanceArg::ForcePulse,
            ));
            evalcmd::eval(evalcmd::EvalArgs {
                controller,
                name,
                grid,
                episodes,
                no_extension,
                out,
                instance,
                seed,
                threads,
                nominal,
                cfg,
                sets,
                json,
                shard,
                merge,
            })
        }
        Cmd::Train {
            config,
            sets,
            seed,
            out,
            resume,
            quiet,
            json,
        } => traincmd::train(traincmd::TrainArgs {
            config,
            sets,
            seed,
            out,
            resume,
            json,
            quiet,
        }),
        Cmd::Reproduce {
            plan,
            out,
            threads,
            nice,
            status,
            json,
            only,
        } => reproduce::reproduce(reproduce::ReproduceArgs {
            plan,
            out,
            threads,
            nice,
            status,
            json,
            only,
        }),
        Cmd::Plot {
            run,
            out,
            references,
        } => traincmd::plot(&run, out.as_deref(), &references),
        Cmd::CompareRuns {
            runs,
            out,
            window,
            json,
        } => traincmd::compare_runs(&runs, &out, window, json.as_deref()),
        Cmd::Report { results, out } => evalcmd::report(&results, out.as_deref()),
        Cmd::Act { policy, obs, json } => {
            let v = act_json(&policy, &obs)?;
            match json {
                Some(p) => write_json_atomic(&p, &v),
                None => {
                    println!("{v}");
                    Ok(())
                }
            }
        }
        Cmd::Config { config } => {
            let cfg = load_config(&config)?;
            print!("{}", toml::to_string(&cfg).map_err(|e| e.to_string())?);
            Ok(())
        }
        Cmd::Bench {
            what:
                BenchCmd::Env {
                    envs,
                    steps,
                    config,
                    driver,
                    json,
                },
        } => {
            let cfg = load_config(&config)?;
            bench::env(&cfg, envs, steps, driver, json.as_deref())
        }
        Cmd::Bench {
            what:
                BenchCmd::Train {
                    iterations,
                    config,
                    sets,
                    json,
                },
        } => {
            let cfg = load_config(&config)?.with_overrides(&sets)?;
            bench::train(&cfg, iterations, json.as_deref())
        }
        Cmd::Bench {
            what:
                BenchCmd::Physics {
                    ticks,
                    rounds,
                    config,
                    json,
                },
        } => {
            let cfg = load_config(&config)?;
            bench::physics(&cfg, ticks, rounds, json.as_deref())
        }
        Cmd::Bench {
            what:
                BenchCmd::Tick {
                    controller,
                    ticks,
                    config,
                    json,
                },
        } => {
            let mut cfg = load_config(&config)?;
            controller.apply(&mut cfg);
            bench::tick(&cfg, ticks, json.as_deref())
        }
    }
}

/// The `locoref` binary: parses the command line, runs the subcommand, reports an error.
pub fn cli_main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
