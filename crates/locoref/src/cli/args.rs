//! The command line's arguments: one `clap::Args` struct per subcommand.

use locoref_env::config::{DisturbanceMode, Driver};
use locoref_eval::controller::{ControllerRef, RefForm};
use locoref_eval::Shard;
use std::path::PathBuf;

/// `--controller` of `run`, `demo` and `replay`.
fn episode_controller(s: &str) -> Result<ControllerRef, String> {
    ControllerRef::parse_accepting(s, RefForm::EPISODE)
}

/// `--controller` of `eval`.
fn eval_controller(s: &str) -> Result<ControllerRef, String> {
    ControllerRef::parse_accepting(s, RefForm::EVAL)
}

/// `--controller` of `bench tick`.
fn fixed_controller(s: &str) -> Result<ControllerRef, String> {
    ControllerRef::parse_accepting(s, RefForm::FIXED)
}

/// Parses an `env.driver` name.
fn parse_driver(s: &str) -> Result<Driver, String> {
    toml::Value::String(s.to_string())
        .try_into()
        .map_err(|_| format!("driver must be structured, mpc or joint, got '{s}'"))
}

/// Parses "dx,dy,dz".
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

/// The episode options `run` and `replay` share.
#[derive(clap::Args, Debug, Clone)]
pub struct EpisodeArgs {
    /// Controller to run: backbone, mpc, proposed (the shipped seed-0 policy; proposed:s1,
    /// proposed:s2 the other seeds; proposed:robot the one for running from sensors),
    /// proposed:local (the newest finished run of
    /// `reproduction/`) or policy:PATH (a `locoref train` checkpoint) [default: backbone].
    #[arg(long, value_parser = episode_controller)]
    pub controller: Option<ControllerRef>,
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

impl From<EpisodeArgs> for crate::EpisodeOptions {
    fn from(a: EpisodeArgs) -> Self {
        crate::EpisodeOptions {
            controller: a.controller,
            vx: a.vx,
            vy: a.vy,
            yaw_rate: a.yaw_rate,
            duration: a.duration,
            seed: a.seed,
            push: a.push,
            push_time: a.push_time,
            config: a.config,
            sets: a.sets,
        }
    }
}

/// `locoref demo`.
#[derive(clap::Args, Debug)]
pub struct DemoArgs {
    /// Controller to show: backbone, mpc, proposed or policy:PATH.
    #[arg(long, default_value = "backbone", value_parser = episode_controller)]
    pub controller: ControllerRef,
    /// Configuration file (TOML); default: the paper's values.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seed of the initial states.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Size of the instantaneous velocity change in each direction (m/s).
    #[arg(long, default_value_t = 0.5)]
    pub push: f64,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub episode: EpisodeArgs,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Write a 100 Hz CSV trace of base state, contacts, forces and torques.
    #[arg(long)]
    pub trace: Option<PathBuf>,
}

/// `locoref replay`.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    #[command(flatten)]
    pub run: EpisodeArgs,
    /// Rerun an episode of this `locoref eval` results folder instead (its controller and
    /// configuration come from the folder's eval-setup.json unless --controller, --config
    /// or --set are given).
    #[arg(long, value_name = "RESULTS_DIR",
          conflicts_with_all = ["vx", "vy", "yaw_rate", "duration", "seed", "push", "push_time"])]
    pub from_eval: Option<PathBuf>,
    /// Cell of --from-eval: DIRECTION:MAGNITUDE (e.g. left:3.5) or undisturbed.
    #[arg(long, requires = "from_eval")]
    pub cell: Option<String>,
    /// Episode index within the cell (0-based).
    #[arg(long, requires = "from_eval")]
    pub episode: Option<u32>,
    /// Instance of --from-eval (a training seed such as seed0; default: its only one).
    #[arg(long, requires = "from_eval")]
    pub instance: Option<String>,
    /// With --from-eval: replay the first K failed episodes of every cell into the folder
    /// --out (default replays/).
    #[arg(long, value_name = "K", requires = "from_eval", conflicts_with_all = ["cell", "episode"])]
    pub failures: Option<u32>,
    /// Output HTML file (default replay.html); a folder with --failures.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the recorded data as PATH.json or PATH.csv (schema: docs/replay.md).
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Write the episode's figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replay a `locoref go2` log (its CSV) instead of simulating an episode.
    #[arg(long, value_name = "LOG_CSV", conflicts_with_all = ["from_eval", "push"])]
    pub go2_log: Option<PathBuf>,
}

/// `locoref go2`.
#[derive(clap::Args, Debug)]
pub struct Go2Args {
    /// Controller: backbone, proposed:robot (the shipped policy for running from sensors),
    /// proposed (the paper-world seed 0; proposed:s1, proposed:s2), proposed:local or
    /// policy:PATH [default: proposed:robot].
    #[arg(long, value_parser = episode_controller)]
    pub controller: Option<ControllerRef>,
    /// The simulator stand-in's network: domain 1 on the loopback interface `lo`.
    #[arg(long, conflicts_with_all = ["domain", "interface"])]
    pub sim: bool,
    /// DDS domain (the robot's is 0).
    #[arg(long, default_value_t = 0)]
    pub domain: u16,
    /// Network interface wired to the robot (a name such as eth0, or its address).
    #[arg(long, required_unless_present = "sim")]
    pub interface: Option<String>,
    /// The `[go2]` configuration (watchdog, gains, guards, limits, remote); default: the
    /// values of configs/go2.toml.
    #[arg(long)]
    pub go2_config: Option<PathBuf>,
    /// Per-tick log (CSV; `locoref replay --go2-log` makes its replay).
    #[arg(long)]
    pub log: Option<PathBuf>,
    /// Stop (as on Ctrl-C: damping, then exit) after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Read keys from stdin, one per line: s stand, w walk, d damp, l lie down,
    /// v VX VY YAW_RATE, q quit.
    #[arg(long)]
    pub keys: bool,
    /// Before anything is sent, release the Go2's sport mode through the motion switcher
    /// (CheckMode, ReleaseMode until no mode is active; `[go2.motion_switcher]`). The robot
    /// should lie down or hang: released, its own locomotion stops holding it.
    #[arg(long)]
    pub release_sport_mode: bool,
    /// Controller configuration file (TOML); default: the paper's values (a policy: its
    /// training config).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a controller config value (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// `locoref go2-calibrate`.
#[derive(clap::Args, Debug)]
pub struct Go2CalibrateArgs {
    /// A `locoref go2 --log` of the robot hung up, every foot in the air (the offsets).
    #[arg(long)]
    pub hung: PathBuf,
    /// A `locoref go2 --log` of the robot standing still on flat ground in `stand` (the
    /// scale: the four feet carry the weight).
    #[arg(long)]
    pub standing: PathBuf,
    /// The robot's mass (kg) [default: the model's, 15.2 kg].
    #[arg(long)]
    pub mass: Option<f64>,
}

/// `locoref eval`.
#[derive(clap::Args, Debug)]
pub struct EvalArgs {
    /// Controller to evaluate: backbone, mpc, proposed (proposed:s0..s2, the shipped seeds;
    /// proposed:robot, the shipped policy for running from sensors) or policy:PATH (a `locoref train` checkpoint). Repeat with several policies (e.g. three
    /// training seeds) to evaluate them as the instances of one result set (mean ± SD across
    /// them).
    #[arg(long, default_value = "backbone", value_parser = eval_controller)]
    pub controller: Vec<ControllerRef>,
    /// Name of the result set (default: backbone, mpc_wbic, proposed, proposed_robot or
    /// policy).
    #[arg(long)]
    pub name: Option<String>,
    /// Grid preset: paper (6 × 10 magnitudes × 100 episodes + undisturbed) or quick.
    #[arg(long, default_value = "paper")]
    pub grid: String,
    /// Episodes per cell (overrides the preset).
    #[arg(long)]
    pub episodes: Option<u32>,
    /// Skip the c50 extension beyond the largest magnitude.
    #[arg(long)]
    pub no_extension: bool,
    /// Output folder (results.json, results.csv, report.md, figures, cell cache).
    #[arg(long)]
    pub out: PathBuf,
    /// Instance name (a training seed or the fixed controller's name).
    #[arg(long)]
    pub instance: Option<String>,
    /// Base seed of the episode seeds.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Worker threads (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Undisturbed full trajectories for the nominal characteristics.
    #[arg(long, default_value_t = 5)]
    pub nominal: u32,
    /// Disturbance: velocity-jump (eq. 10, the paper's protocol), force-pulse (constant
    /// 0.2 s force with F·Δt = m·Δv, the sensitivity mode) or angular-jump (an instantaneous
    /// change of the body-frame angular velocity about ± roll, pitch, yaw; magnitudes in rad/s).
    #[arg(long, value_enum, default_value = "velocity-jump")]
    pub disturbance: DisturbanceMode,
    /// Disturbance directions: cardinal (the paper's six; for angular-jump ± roll, pitch,
    /// yaw), horizontal:N (N pushes evenly spaced in the body's horizontal plane, from
    /// forward counter-clockwise) or body-frame vectors "x,y,z;x,y,z" (normalised).
    #[arg(long, value_name = "SET")]
    pub directions: Option<String>,
    /// Push-duration sweep: impulse-matched force pulses of these durations in seconds
    /// (e.g. 0.01,0.05,0.1,0.2,0.5), one evaluation each in OUT/duration-<s>/, and the c50
    /// against duration in OUT.
    #[arg(
        long,
        value_name = "S,S,...",
        value_delimiter = ',',
        allow_negative_numbers = true
    )]
    pub durations: Vec<f64>,
    /// Measure the return to the commanded motion in every surviving episode (recovery
    /// time, peak lateral displacement, final heading error).
    #[arg(long)]
    pub recovery: bool,
    /// The ground, short for its --set terrain.* overrides (applied before --set): plane,
    /// rough:A (A m of relief, peak to peak), slope:D (D degrees, negative: down), steps:H
    /// (H m risers, negative: down). See docs/terrain.md.
    #[arg(long, value_name = "SPEC", allow_hyphen_values = true)]
    pub terrain: Option<String>,
    /// Override a config value, e.g. --set env.noise.enabled=false (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Configuration file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the summary figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Run only shard K of N (episodes with index ≡ K mod N of each cell it needs next),
    /// e.g. 0/4, into the same cache; no report. Rerun the shards for each c50-extension
    /// step, then run without --shard for the report (identical to an unsharded run).
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    /// Import the cells and shard shares of these eval folders (e.g. shards run on other
    /// machines) into --out's cache first, then finish the grid and write the report.
    #[arg(long, value_name = "DIR", num_args = 1..)]
    pub merge: Vec<PathBuf>,
}

/// `locoref train`.
#[derive(clap::Args, Debug)]
pub struct TrainArgs {
    /// Configuration file (TOML); default: the paper's recipe (configs/paper.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value, e.g. --set train.envs=64 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Seed of the networks, the sampling and the environments.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Run folder (config.toml, metrics.jsonl, checkpoints/, final.safetensors).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the run in --out from its newest checkpoint.
    #[arg(long)]
    pub resume: bool,
    /// Print one line per iteration instead of a progress bar (automatic without a terminal).
    #[arg(long)]
    pub quiet: bool,
    /// Write the run summary as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref plot`.
#[derive(clap::Args, Debug)]
pub struct PlotArgs {
    /// Run folder(s) written by `locoref train`; several (e.g. the three seeds) are drawn in
    /// one figure, one colour per run, and need --out.
    #[arg(required = true, num_args = 1..)]
    pub runs: Vec<PathBuf>,
    /// Output folder (default with one run: the run folder).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// An eval results folder whose grid survival is drawn on the robustness curve (a run
    /// of `locoref reproduce` with progress evaluations), e.g. the backbone's quick grid.
    #[arg(long = "reference", value_name = "DIR")]
    pub references: Vec<PathBuf>,
}

/// `locoref compare-runs`.
#[derive(clap::Args, Debug)]
pub struct CompareRunsArgs {
    /// Run folders written by `locoref train` (same transitions per iteration).
    #[arg(required = true, num_args = 2..)]
    pub runs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long)]
    pub out: PathBuf,
    /// Iterations per table row.
    #[arg(long, default_value_t = 10)]
    pub window: usize,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref report`.
#[derive(clap::Args, Debug)]
pub struct ReportArgs {
    /// Result folders (or results.json files) written by `locoref eval`.
    #[arg(required = true)]
    pub results: Vec<PathBuf>,
    /// Folder for comparison.{md,json} and figures.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the figures as JSON (plain keys: per set and per instance) to this file.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
}

/// `locoref report-ablation`.
#[derive(clap::Args, Debug)]
pub struct ReportAblationArgs {
    /// Results folder of the unablated reference (written by `locoref eval`).
    pub reference: PathBuf,
    /// Results folders of the ablation arms; one without results.json yet is pending.
    #[arg(required = true)]
    pub arms: Vec<PathBuf>,
    /// Folder for ablation.{md,json}, fig5_ablation.{png,svg}, fig6_nominal.{png,svg}.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Also write the study (every arm beside the paper, the nominal episodes) as JSON.
    #[arg(long, value_name = "PATH")]
    pub json: Option<PathBuf>,
    /// The paper's ablation figures to compare against (default: the built-in
    /// configs/paper-ablations.toml).
    #[arg(long, value_name = "FILE")]
    pub paper: Option<PathBuf>,
}

/// `locoref plot-terrain`.
#[derive(clap::Args, Debug)]
pub struct PlotTerrainArgs {
    /// The figure's data: {"terrains": [...], "rows": [{"label", "grid", "undisturbed",
    /// "speed"}], "commanded_speed"} (experiments/terrain_table.py --figure).
    pub figure: PathBuf,
    /// Folder for terrain.png and terrain.svg.
    #[arg(long)]
    pub out: PathBuf,
}

/// `locoref reproduce`.
#[derive(clap::Args, Debug)]
pub struct ReproduceArgs {
    /// Plan file (TOML with [[job]] tables), e.g. configs/reproduce-paper.toml.
    #[arg(long)]
    pub plan: PathBuf,
    /// Output folder: one subfolder per job.
    #[arg(long)]
    pub out: PathBuf,
    /// Worker threads for training (train.threads) and evaluation (default: all cores).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Run at the lowest CPU priority (nice 19).
    #[arg(long)]
    pub nice: bool,
    /// Print the state of every job and exit; runs nothing.
    #[arg(long)]
    pub status: bool,
    /// Write the status as JSON (with --status), or the final status after a run.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Run only this job; its dependencies must be finished.
    #[arg(long)]
    pub only: Option<String>,
}

/// `locoref act`.
#[derive(clap::Args, Debug)]
pub struct ActArgs {
    /// The checkpoint: a safetensors file written by `locoref train`, `proposed` (the shipped
    /// seed-0 policy), `proposed:s1`, `proposed:s2`, `proposed:robot`, `proposed:local` or
    /// `policy:PATH`.
    #[arg(long)]
    pub policy: String,
    /// JSON file with the observations: an array of rows (each obs_dim numbers).
    #[arg(long)]
    pub obs: PathBuf,
    /// Write the actions here instead of stdout.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref estimator`.
#[derive(clap::Args, Debug)]
pub struct EstimatorArgs {
    /// Controller: backbone, proposed, proposed:local or policy:PATH.
    #[arg(long, default_value = "backbone")]
    pub controller: String,
    /// Push magnitudes (m/s), each in the six directions.
    #[arg(long, value_delimiter = ',', default_value = "0.5,1,2")]
    pub magnitudes: Vec<f64>,
    /// Episodes per condition.
    #[arg(long, default_value_t = 5)]
    pub episodes: u32,
    /// Configuration file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value, e.g. --set env.sensors.latency_ticks=2 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Write the rows as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref export`.
#[derive(clap::Args, Debug)]
pub struct ExportArgs {
    /// Write the policy as an ONNX model here (atomically).
    #[arg(long, value_name = "OUT")]
    pub onnx: PathBuf,
    /// The checkpoint: a safetensors file written by `locoref train`, `proposed` (the shipped
    /// seed-0 policy), `proposed:s1`, `proposed:s2`, `proposed:robot`, `proposed:local` or
    /// `policy:PATH`.
    #[arg(long, value_name = "POLICY")]
    pub policy: String,
}

/// `locoref config`.
#[derive(clap::Args, Debug)]
pub struct ConfigArgs {
    /// Configuration file to load and validate.
    #[arg(long)]
    pub config: Option<PathBuf>,
}

/// `locoref bench env`.
#[derive(clap::Args, Debug)]
pub struct BenchEnvArgs {
    /// Number of environments.
    #[arg(long, default_value_t = 256)]
    pub envs: usize,
    /// Measured synchronous steps per thread count.
    #[arg(long, default_value_t = 60)]
    pub steps: usize,
    /// Configuration file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The in-loop driver: structured, mpc, or joint (the joint-space baseline, measured
    /// beside the structured driver; its recipe is configs/jointspace.toml unless --config
    /// is a joint-space config).
    #[arg(long, value_parser = parse_driver)]
    pub driver: Option<Driver>,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref bench train`.
#[derive(clap::Args, Debug)]
pub struct BenchTrainArgs {
    /// Iterations to measure.
    #[arg(long, default_value_t = 1)]
    pub iterations: usize,
    /// Configuration file (TOML); default: the paper's recipe.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override a config value, e.g. --set train.threads=1 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref bench rollout`.
#[derive(clap::Args, Debug)]
pub struct BenchRolloutArgs {
    /// Configuration file (TOML), e.g. configs/jointspace.toml; default: the paper's recipe.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// A checkpoint to roll out (default: the recipe's initial policy, iteration 1).
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// Number of environments.
    #[arg(long, default_value_t = 16)]
    pub envs: usize,
    /// Transitions per environment.
    #[arg(long, default_value_t = 200)]
    pub steps: usize,
    /// Seed of the environments, the initial policy and the exploration noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref bench physics`.
#[derive(clap::Args, Debug)]
pub struct BenchPhysicsArgs {
    /// Ticks per setting per round.
    #[arg(long, default_value_t = 5000)]
    pub ticks: usize,
    /// Interleaved rounds.
    #[arg(long, default_value_t = 3)]
    pub rounds: usize,
    /// Configuration file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// `locoref bench tick`.
#[derive(clap::Args, Debug)]
pub struct BenchTickArgs {
    /// Controller to measure: backbone or mpc.
    #[arg(long, default_value = "backbone", value_parser = fixed_controller)]
    pub controller: ControllerRef,
    /// Number of measured ticks.
    #[arg(long, default_value_t = 20000)]
    pub ticks: usize,
    /// Configuration file (TOML).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write the figures as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
}
