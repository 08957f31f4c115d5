//! The `locoref` binary's command line: the subcommands, dispatch, the exit status.

use super::args::*;
use super::commands;
use clap::{Parser, Subcommand};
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

#[derive(Subcommand)]
enum Cmd {
    /// Short showcase: the backbone trots, then survives a push in each of six directions.
    Demo(DemoArgs),
    /// Runs one episode and prints realized speed, survival, torque RMS and max |roll|/|pitch|.
    #[command(allow_negative_numbers = true)]
    Run(RunArgs),
    /// Runs one episode (the options of `run`), or reruns an evaluation episode exactly, and
    /// writes a self-contained HTML replay: the robot in 3-D, push, footholds, swing targets,
    /// WBIC forces, gait diagram, policy action, timeline and plots (no network needed).
    #[command(allow_negative_numbers = true)]
    Replay(ReplayArgs),
    /// Disturbance-survival evaluation on the paper's grid (resumable, parallel, deterministic).
    Eval(EvalArgs),
    /// PPO training of the structured-reference policy (progress bar, metrics log, checkpoints).
    Train(TrainArgs),
    /// Training curves of a run (episode length, timeout fraction, reward; Fig. 3) as PNG and SVG.
    Plot(PlotArgs),
    /// Compares training runs at equal transitions: falls per 1000 transitions, reward, clip
    /// fraction, approximate KL and explained variance per window and curriculum phase, with
    /// overlaid curves (comparison.{md,json}, training-comparison.{png,svg}).
    CompareRuns(CompareRunsArgs),
    /// Compares result sets side by side (Markdown to stdout; figures with --out).
    Report(ReportArgs),
    /// The channel-ablation study (Fig. 5, Fig. 6): every arm against the unablated reference
    /// beside the paper's numbers; arms not evaluated yet are listed as pending.
    ReportAblation(ReportAblationArgs),
    /// The terrain suite's figure (survival and tracked speed per terrain per controller) from
    /// the JSON experiments/terrain_table.py writes: terrain.{png,svg}.
    PlotTerrain(PlotTerrainArgs),
    /// Runs an experiment plan (train, eval and report jobs) resumably into --out.
    ///
    /// Rerun the same command after an interruption: finished jobs are skipped, a partial train
    /// job resumes from its newest checkpoint, a partial eval from its cell cache. kill -STOP /
    /// kill -CONT pause and continue safely; kill -9 loses at most one checkpoint interval.
    Reproduce(ReproduceArgs),
    /// Runs a trained policy on given observations: deterministic actions (the actor mean
    /// after the frozen normalizer), as JSON rows — to check a policy outside the simulator.
    Act(ActArgs),
    /// Exports a trained policy as an ONNX model: raw observations in, deterministic actions
    /// out, with the frozen observation normalizer and the action clip folded in.
    Export(ExportArgs),
    /// Prints the effective configuration as TOML (the defaults are the paper's values).
    Config(ConfigArgs),
    /// Accuracy of the base state estimator (env.state = "estimated") against the true state:
    /// nominal trot and pushes in the paper's six directions; the controller reads the estimate.
    Estimator(EstimatorArgs),
    /// Drives a Unitree Go2 (or the simulator stand-in, --sim) over the SDK2 low-level DDS
    /// interface: state machine from lying to walking and back, watchdog and guards, a log of
    /// every tick (docs/go2.md).
    Go2(Go2Args),
    /// Calibrates the Go2's foot contact sensors from two `locoref go2 --log` files (hung up,
    /// standing still): prints the `[go2.foot_force]` section for `--go2-config`.
    Go2Calibrate(Go2CalibrateArgs),
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCmd,
    },
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Pool throughput (transitions/s) with 1 and 2 threads against the physics ceiling.
    Env(BenchEnvArgs),
    /// Paper-size PPO iterations: rollout vs update time, projected wall time of the recipe.
    Train(BenchTrainArgs),
    /// mj_step cost and solver work of contact/solver settings ([physics]) on one pushed trot.
    Physics(BenchPhysicsArgs),
    /// Median µs per 500 Hz tick of the controller and of mj_step, and their ratio.
    Tick(BenchTickArgs),
    /// Where a training transition's time goes: inference, environment, MuJoCo's stages,
    /// contacts, solver iterations and resets, for the initial policy or a checkpoint.
    Rollout(BenchRolloutArgs),
}

fn dispatch(cmd: Cmd) -> Result<(), String> {
    use commands as c;
    match cmd {
        Cmd::Demo(a) => c::demo(a),
        Cmd::Run(a) => c::run(a),
        Cmd::Replay(a) => c::replay(a),
        Cmd::Eval(a) => c::eval(a),
        Cmd::Train(a) => c::train(a),
        Cmd::Plot(a) => c::plot(a),
        Cmd::CompareRuns(a) => c::compare_runs(a),
        Cmd::Report(a) => c::report(a),
        Cmd::ReportAblation(a) => c::report_ablation(a),
        Cmd::PlotTerrain(a) => c::plot_terrain(a),
        Cmd::Reproduce(a) => c::reproduce(a),
        Cmd::Act(a) => c::act(a),
        Cmd::Export(a) => c::export(a),
        Cmd::Config(a) => c::config(a),
        Cmd::Estimator(a) => c::estimator(a),
        Cmd::Go2(a) => c::go2(a),
        Cmd::Go2Calibrate(a) => c::go2_calibrate(a),
        Cmd::Bench { what } => match what {
            BenchCmd::Env(a) => c::bench_env(a),
            BenchCmd::Train(a) => c::bench_train(a),
            BenchCmd::Physics(a) => c::bench_physics(a),
            BenchCmd::Tick(a) => c::bench_tick(a),
            BenchCmd::Rollout(a) => c::bench_rollout(a),
        },
    }
}

/// The `locoref` binary: parses the command line, runs the subcommand, reports an error.
pub fn main() -> ExitCode {
    match dispatch(Cli::parse().cmd) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}
