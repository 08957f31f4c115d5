//! One function per subcommand: parse-level checks, one library call, printing.

use super::args::*;
use super::print::{print_eval_event, print_plan_event, print_replay_event, print_train_warning};
use crate::episode::{self, load_config, result_header, result_row};
use crate::write_json_atomic;
use indicatif::{ProgressBar, ProgressStyle};
use locoref_eval::controller::ControllerRef;
use locoref_eval::env_runner::ControllerKind;
use locoref_eval::job;
use locoref_model::Go2Model;
use locoref_rl::run::{self, SessionStart, TrainObserver, TrainRun, TrainStart, TrainWarning};
use locoref_rl::IterationStats;

fn e2s(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// `locoref run`.
pub fn run(a: RunArgs) -> Result<(), String> {
    let options: crate::EpisodeOptions = a.episode.into();
    let spec = options.spec().map_err(flag_error)?;
    let mut driven = episode::resolve(
        &options.controller(),
        options.config.as_deref(),
        &options.sets,
    )?;
    let model = Go2Model::load_default().map_err(e2s)?;
    let trace = a.trace;
    let t0 = std::time::Instant::now();
    let mut rows = String::new();
    if trace.is_some() {
        rows.push_str("t,x,y,z,vx_w,vy_w,vz_w,roll,pitch,yaw,c_fr,c_fl,c_hr,c_hl,fz_fr,fz_fl,fz_hr,fz_hl,z_des,tau_max\n");
    }
    // one row per 10 ms (every 5th tick, or every policy step)
    let mut next_row = 0.01;
    let r = episode::drive(&model, &mut driven, &spec, |plant, t| {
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
        locoref_eval::io::atomic_write(p, rows.as_bytes()).map_err(e2s)?;
    }
    println!(
        "controller: {}   command: vx={} vy={} yaw_rate={}   seed={}",
        driven.name, options.vx, options.vy, options.yaw_rate, options.seed
    );
    println!("{}", result_header());
    println!("{}", result_row("run", &r));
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
    if let Some(p) = a.json {
        write_json_atomic(&p, &episode::run_json(&driven.name, &r, &options, wall)?)?;
    }
    Ok(())
}

/// `locoref demo`.
pub fn demo(a: DemoArgs) -> Result<(), String> {
    let push = a.push;
    if !(push.is_finite() && push > 0.0) {
        return Err(format!(
            "--push must be a positive velocity change in m/s, got {push}"
        ));
    }
    let mut driven = episode::resolve(&a.controller, a.config.as_deref(), &[])?;
    let model = Go2Model::load_default().map_err(e2s)?;
    match &a.controller {
        ControllerRef::Fixed(ControllerKind::Mpc) => {
            println!("locoref demo: the MPC+WBIC baseline on the Go2")
        }
        ControllerRef::Fixed(_) => {
            println!("locoref demo: the model-based backbone (neutral references) on the Go2")
        }
        _ => println!(
            "locoref demo: the learned supervisor over the backbone on the Go2 ({}; observation noise on)",
            driven.name
        ),
    }
    println!("10 s trot at 0.8 m/s, then a {push} m/s push in each body direction after three gait cycles\n");
    println!("{}", result_header());
    let mut rows = Vec::new();
    for (key, label, spec) in episode::demo_episodes(a.seed, push) {
        let r = episode::drive(&model, &mut driven, &spec, |_, _| {});
        println!("{}", result_row(&label, &r));
        rows.push((key, r));
    }
    let survived = rows.iter().filter(|(_, r)| r.survived).count();
    println!("\n{survived}/{} episodes survived", rows.len());
    if let Some(p) = a.json {
        let mut v = serde_json::Map::new();
        for (k, r) in &rows {
            v.insert(k.clone(), serde_json::to_value(r).map_err(e2s)?);
        }
        v.insert("push_dv_m_s".to_string(), serde_json::json!(push));
        write_json_atomic(&p, &serde_json::Value::Object(v))?;
    }
    Ok(())
}

/// `locoref replay`.
pub fn replay(a: ReplayArgs) -> Result<(), String> {
    crate::replay::replay(
        crate::replay::ReplayArgs {
            run: a.run.into(),
            from_eval: a.from_eval,
            cell: a.cell,
            episode: a.episode,
            instance: a.instance,
            failures: a.failures,
            out: a.out,
            trajectory: a.trajectory,
            json: a.json,
            go2_log: a.go2_log,
        },
        &mut |e| print_replay_event(e),
    )
    .map_err(flag_error)
}

/// `locoref go2`.
pub fn go2(a: Go2Args) -> Result<(), String> {
    let (domain, interface) = if a.sim {
        (1, "lo".to_string())
    } else {
        (a.domain, a.interface.unwrap_or_default())
    };
    if let Some(d) = a.duration {
        if !(d.is_finite() && d > 0.0) {
            return Err(format!("--duration must be positive, got {d}"));
        }
    }
    let args = crate::go2::Go2Args {
        // the shipped policy made for running from sensors, as on the robot
        controller: a
            .controller
            .unwrap_or(locoref_eval::ControllerRef::Proposed(
                locoref_eval::controller::ShippedPolicy::Robot,
            )),
        config: a.config,
        sets: a.sets,
        go2_config: a.go2_config,
        run: locoref_go2::run::RunOptions {
            domain,
            interface: interface.clone(),
            log: a.log,
            duration: a.duration,
            keys: a.keys,
            release_sport_mode: a.release_sport_mode,
        },
    };
    if a.release_sport_mode {
        eprintln!(
            "locoref go2: releasing the sport mode through the motion switcher \
             (rt/api/motion_switcher) before anything is sent"
        );
    }
    eprintln!(
        "locoref go2: domain {domain} on {interface}; waiting for rt/lowstate (nothing is sent \
         before it). Remote: Start stand up, A walk, B damp, X lie down; Ctrl-C damps and exits."
    );
    let s = crate::go2::go2(
        &args,
        &mut |n| eprintln!("locoref go2: {n}"),
        &mut |t, mode, cause| eprintln!("[{t:8.3} s] {} ({})", mode.name(), cause.name()),
    )?;
    print!("{}", crate::go2::summary_text(&s));
    Ok(())
}

/// `locoref go2-calibrate`.
pub fn go2_calibrate(a: Go2CalibrateArgs) -> Result<(), String> {
    let (c, weight) = crate::go2::calibrate_feet(&a.hung, &a.standing, a.mass)?;
    eprintln!(
        "locoref go2-calibrate: offsets from {}, the scale from a {weight:.1} N robot standing \
         in {}; add this to the --go2-config file:",
        a.hung.display(),
        a.standing.display()
    );
    print!("{}", locoref_go2::calibrate::toml_section(&c));
    Ok(())
}

/// `locoref eval`.
pub fn eval(a: EvalArgs) -> Result<(), String> {
    let request = crate::eval::EvalRequest {
        controllers: a.controller,
        name: a.name,
        grid: a.grid,
        episodes: a.episodes,
        no_extension: a.no_extension,
        out: a.out,
        instance: a.instance,
        seed: a.seed,
        threads: a.threads,
        nominal: a.nominal,
        disturbance: a.disturbance,
        directions: a.directions,
        durations: a.durations,
        recovery: a.recovery,
        terrain: a.terrain,
        sets: a.sets,
        config: a.config,
        shard: a.shard,
        merge: a.merge,
    };
    let job = request.job().map_err(flag_error)?;
    let outcome =
        crate::eval::run_eval(&job, a.json.as_deref(), &print_eval_event).map_err(flag_error)?;
    print!("{}", outcome.text());
    Ok(())
}

/// An evaluation error as the command line words it: a setting the library names
/// (`threads`) becomes the flag that sets it (`--threads`).
pub fn flag_error(e: locoref_eval::EvalError) -> String {
    match e {
        locoref_eval::EvalError::InvalidArgument { name, reason } => {
            format!("{}: {reason}", setting_flag(name))
        }
        other => other.to_string(),
    }
}

/// The flag of a library setting: its name in kebab case, but `controllers`, which the
/// command line gives one `--controller` at a time.
fn setting_flag(setting: &str) -> String {
    match setting {
        "controllers" => "--controller".to_string(),
        "references" => "--reference".to_string(),
        s => format!("--{}", s.replace('_', "-")),
    }
}

/// The training progress bar (a terminal) or one line per iteration (a log).
struct TrainPrinter {
    bar: ProgressBar,
    quiet: bool,
}

impl TrainObserver for TrainPrinter {
    fn started(&mut self, s: &SessionStart) {
        print!("{}", s.text());
        let total = s.config.train.total_transitions;
        if !self.quiet {
            self.bar.set_length(total);
        }
        self.bar.set_position(s.transitions.min(total));
    }

    fn iteration(&mut self, s: &IterationStats, total: u64) {
        self.bar.set_position(s.transitions.min(total));
        self.bar.set_message(format!(
            "it {} | ep len {} | timeouts {} | reward {:.3} | kl {:.4} | lr {:.1e} | std {:.3} | {:.0} fps | update {:.1} s",
            s.iteration,
            s.mean_episode_length.map_or("-".into(), |v| format!("{v:.0}")),
            s.timeout_fraction.map_or("-".into(), |v| format!("{:.0}%", 100.0 * v)),
            s.mean_reward,
            s.kl,
            s.learning_rate,
            s.policy_std,
            s.env_fps,
            s.update_s
        ));
        if self.quiet {
            println!("{}", run::iteration_line(s));
        }
    }

    fn warning(&mut self, w: &TrainWarning) {
        self.bar.suspend(|| print_train_warning(w));
    }

    fn finished(&mut self) {
        self.bar.finish_and_clear();
    }
}

/// `locoref train`.
pub fn train(a: TrainArgs) -> Result<(), String> {
    let start = if a.resume {
        if a.config.is_some() {
            return Err(format!(
                "--resume reads the run's own {}; drop --config (use --set to change values)",
                a.out.join("config.toml").display()
            ));
        }
        TrainStart::Resume {
            sets: a.sets,
            threads: None,
            keep_checkpoints: None,
        }
    } else {
        TrainStart::New(load_config(a.config.as_deref())?.with_overrides(&a.sets)?)
    };
    // no terminal (a cluster log, a pipe): one line per iteration instead of a bar
    let quiet = a.quiet || !std::io::IsTerminal::is_terminal(&std::io::stderr());
    let bar = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::new(0)
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{bar:30} {pos}/{len} transitions  {msg}  elapsed {elapsed_precise}  eta {eta_precise}",
        )
        .map_err(e2s)?,
    );
    let run = TrainRun {
        out: a.out,
        seed: a.seed,
        start,
    };
    let outcome = run::train_run(&run, &mut TrainPrinter { bar, quiet })?;
    print!("{}", outcome.text());
    if let Some(p) = a.json {
        write_json_atomic(&p, &outcome.summary)?;
    }
    Ok(())
}

/// `locoref plot`.
pub fn plot(a: PlotArgs) -> Result<(), String> {
    let plot = if let [run] = a.runs.as_slice() {
        locoref_eval::training::plot_run(run, a.out.as_deref(), &a.references)
            .map_err(flag_error)?
    } else {
        let out = a.out.as_deref().ok_or_else(|| {
            format!(
                "--out is needed with several runs ({} given): their figure belongs to none of them",
                a.runs.len()
            )
        })?;
        let plot =
            locoref_eval::training::plot_runs(&a.runs, out, &a.references).map_err(flag_error)?;
        for r in &plot.without_progress {
            println!(
                "{}: no progress evaluation yet, left out of the robustness figure",
                r.display()
            );
        }
        plot
    };
    print!("{}", plot.staggered_text());
    for p in &plot.written {
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// `locoref compare-runs`.
pub fn compare_runs(a: CompareRunsArgs) -> Result<(), String> {
    let (md, summary) =
        locoref_eval::training::compare_runs(&a.runs, &a.out, a.window).map_err(flag_error)?;
    print!("{md}");
    println!(
        "wrote {}/comparison.{{md,json}} and training-comparison.{{png,svg}}",
        a.out.display()
    );
    if let Some(p) = a.json {
        write_json_atomic(&p, &summary)?;
    }
    Ok(())
}

/// `locoref report`.
pub fn report(a: ReportArgs) -> Result<(), String> {
    let (md, json) = job::compare_results(&a.results, a.out.as_deref())?;
    println!("{md}");
    if let Some(p) = a.json {
        write_json_atomic(&p, &json)?;
    }
    Ok(())
}

/// `locoref plot-terrain`.
pub fn plot_terrain(a: PlotTerrainArgs) -> Result<(), String> {
    use locoref_eval::plots::{plot_terrain, TerrainFigure};
    let text =
        locoref_io::read_text_limited(&a.figure, "terrain figure", locoref_io::MAX_JSON_FILE_BYTES)
            .map_err(|e| e.to_string())?;
    let fig: TerrainFigure =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", a.figure.display()))?;
    std::fs::create_dir_all(&a.out).map_err(|e| format!("{}: {e}", a.out.display()))?;
    for f in ["terrain.png", "terrain.svg"] {
        let p = a.out.join(f);
        plot_terrain(&fig, &p).map_err(|e| e.to_string())?;
        println!("wrote {}", p.display());
    }
    Ok(())
}

/// `locoref report-ablation`.
pub fn report_ablation(a: ReportAblationArgs) -> Result<(), String> {
    use locoref_eval::ablation::{ablation_study, PaperAblations};
    let paper = match &a.paper {
        Some(p) => PaperAblations::load(p),
        None => PaperAblations::builtin(),
    }
    .map_err(|e| e.to_string())?;
    let (md, study) = ablation_study(&a.reference, &a.arms, &paper, a.out.as_deref())
        .map_err(|e| e.to_string())?;
    println!("{md}");
    let pending: Vec<&str> = study
        .arms
        .iter()
        .filter(|r| r.status == "pending")
        .map(|r| r.label.as_str())
        .collect();
    println!(
        "{} of {} arms measured{}",
        study.arms.len() - pending.len(),
        study.arms.len(),
        if pending.is_empty() {
            String::new()
        } else {
            format!("; pending: {}", pending.join(", "))
        }
    );
    if let Some(dir) = &a.out {
        println!(
            "wrote {}/ablation.{{md,json}}, fig5_ablation.{{png,svg}}, fig6_nominal.{{png,svg}}",
            dir.display()
        );
    }
    if let Some(p) = a.json {
        write_json_atomic(
            &p,
            &serde_json::to_value(&study).map_err(|e| e.to_string())?,
        )?;
    }
    Ok(())
}

/// `locoref reproduce`.
pub fn reproduce(a: ReproduceArgs) -> Result<(), String> {
    crate::plan::reproduce(
        crate::plan::ReproduceArgs {
            plan: a.plan,
            out: a.out,
            threads: a.threads,
            nice: a.nice,
            status: a.status,
            json: a.json,
            only: a.only,
        },
        &print_plan_event,
    )
    .map_err(flag_error)
}

/// The checkpoint file of a `--policy` argument: `proposed`, `proposed:s<seed>`,
/// `proposed:robot`, `proposed:local` and `policy:PATH` as for `--controller`, anything else a file path.
fn policy_file(arg: &str) -> Result<std::path::PathBuf, String> {
    use locoref_eval::RefForm;
    if arg == "proposed" || arg.starts_with("proposed:") || arg.starts_with("policy:") {
        let forms = [RefForm::Proposed, RefForm::ProposedLocal, RefForm::Policy];
        let r = ControllerRef::parse_accepting(arg, &forms).map_err(|e| {
            if arg.starts_with(locoref_eval::controller::SHIPPED_SEED_PREFIX) {
                format!("--policy {e}")
            } else {
                format!(
                    "--policy must be a checkpoint file, proposed, proposed:s<seed>, \
                     proposed:robot, proposed:local or policy:PATH, got '{arg}'"
                )
            }
        })?;
        return Ok(r.policy_path()?.expect("policy forms name a file"));
    }
    Ok(std::path::PathBuf::from(arg))
}

/// `locoref act`.
pub fn act(a: ActArgs) -> Result<(), String> {
    let v = episode::act_json(&policy_file(&a.policy)?, &a.obs)?;
    match a.json {
        Some(p) => Ok(write_json_atomic(&p, &v)?),
        None => {
            println!("{v}");
            Ok(())
        }
    }
}

/// `locoref export`.
pub fn export(a: ExportArgs) -> Result<(), String> {
    let policy = policy_file(&a.policy)?;
    let m = locoref_rl::onnx::export_policy(&policy, &a.onnx).map_err(e2s)?;
    let hidden: Vec<String> = m.sizes[1..m.sizes.len() - 1]
        .iter()
        .map(|s| s.to_string())
        .collect();
    println!(
        "wrote {} ({} bytes, ONNX opset {}): obs float32 [N, {}] -> action float32 [N, {}], \
         hidden [{}] {}, normalizer and action clip folded in",
        a.onnx.display(),
        m.bytes.len(),
        locoref_rl::onnx::OPSET,
        m.obs_dim(),
        m.act_dim(),
        hidden.join(", "),
        m.activation.name()
    );
    Ok(())
}

/// `locoref config`.
pub fn config(a: ConfigArgs) -> Result<(), String> {
    let cfg = load_config(a.config.as_deref())?;
    print!("{}", toml::to_string(&cfg).map_err(e2s)?);
    Ok(())
}

/// `locoref bench env`.
pub fn bench_env(a: BenchEnvArgs) -> Result<(), String> {
    let cfg = load_config(a.config.as_deref())?;
    super::bench::env(&cfg, a.envs, a.steps, a.driver, a.json.as_deref())
}

/// `locoref bench train`.
pub fn bench_train(a: BenchTrainArgs) -> Result<(), String> {
    let cfg = load_config(a.config.as_deref())?.with_overrides(&a.sets)?;
    super::bench::train(&cfg, a.iterations, a.json.as_deref())
}

/// `locoref bench physics`.
pub fn bench_physics(a: BenchPhysicsArgs) -> Result<(), String> {
    let cfg = load_config(a.config.as_deref())?;
    super::bench::physics(&cfg, a.ticks, a.rounds, a.json.as_deref())
}

/// `locoref bench rollout`.
pub fn bench_rollout(a: BenchRolloutArgs) -> Result<(), String> {
    let cfg = load_config(a.config.as_deref())?;
    super::bench::rollout(
        &cfg,
        a.policy.as_deref(),
        a.envs,
        a.steps,
        a.seed,
        a.json.as_deref(),
    )
}

/// `locoref bench tick`.
pub fn bench_tick(a: BenchTickArgs) -> Result<(), String> {
    let mut cfg = load_config(a.config.as_deref())?;
    if let Some(k) = a.controller.fixed() {
        k.apply(&mut cfg);
    }
    super::bench::tick(&cfg, a.ticks, a.json.as_deref())
}

/// `locoref estimator`: the estimator's errors against the truth, nominal and after pushes.
pub fn estimator(a: EstimatorArgs) -> Result<(), String> {
    let controller = ControllerRef::parse_accepting(&a.controller, locoref_eval::RefForm::EPISODE)?;
    if matches!(controller.fixed(), Some(ControllerKind::Mpc)) {
        return Err("--controller: the estimator check runs the backbone or a policy".into());
    }
    let d = episode::resolve(&controller, a.config.as_deref(), &a.sets)?;
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let spec = locoref_eval::estimation::AccuracySpec {
        magnitudes: a.magnitudes.clone(),
        episodes: a.episodes,
        ..Default::default()
    };
    let rows = locoref_eval::estimation::estimator_accuracy(&model, &d.cfg, d.policy, &spec)
        .map_err(|e| format!("--magnitudes/--config: {e}"))?;
    println!(
        "locoref estimator: {} on the estimated state, {} episodes per condition, {:.1} m/s",
        d.name, spec.episodes, spec.vx
    );
    print!("{}", locoref_eval::estimation::accuracy_table(&rows));
    if let Some(p) = &a.json {
        let v = serde_json::json!({"controller": d.name, "episodes": spec.episodes, "vx": spec.vx,
            "duration": spec.duration, "push_time": spec.push_time, "rows": rows});
        write_json_atomic(p, &v)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::EvalRequest;
    use locoref_eval::env_runner::ControllerKind;
    use locoref_eval::EvalError;
    use std::path::PathBuf;

    /// Every setting an evaluation request can get wrong comes back under a flag that
    /// `locoref eval` has, and the message keeps the library's reason.
    #[test]
    fn eval_setting_errors_name_flags_that_eval_has() {
        let flags: Vec<String> = <EvalArgs as clap::Args>::augment_args(clap::Command::new("eval"))
            .get_arguments()
            .filter_map(|a| a.get_long().map(|l| format!("--{l}")))
            .collect();
        let base = || {
            let mut r = EvalRequest::new(
                vec![ControllerRef::Fixed(ControllerKind::Backbone)],
                PathBuf::from("unused"),
            );
            r.grid = "quick".into();
            r
        };
        let policy = ControllerRef::Policy(PathBuf::from("a.safetensors"));
        let bad: Vec<(&str, EvalRequest)> = vec![
            (
                "controllers",
                EvalRequest {
                    controllers: vec![],
                    ..base()
                },
            ),
            (
                "grid",
                EvalRequest {
                    grid: "huge".into(),
                    ..base()
                },
            ),
            (
                "episodes",
                EvalRequest {
                    episodes: Some(0),
                    ..base()
                },
            ),
            (
                "durations",
                EvalRequest {
                    durations: vec![-0.1],
                    ..base()
                },
            ),
            (
                "durations",
                EvalRequest {
                    durations: vec![0.1, 0.1],
                    ..base()
                },
            ),
            (
                "directions",
                EvalRequest {
                    directions: Some("sideways".into()),
                    ..base()
                },
            ),
            (
                "terrain",
                EvalRequest {
                    terrain: Some("hill:2".into()),
                    ..base()
                },
            ),
        ];
        let mut seen = Vec::new();
        for (setting, r) in bad {
            let e = r.job().unwrap_err();
            let EvalError::InvalidArgument { name, ref reason } = e else {
                panic!("{setting}: not a setting error: {e}");
            };
            assert_eq!(name, setting);
            let shown = flag_error(EvalError::setting(name, reason.clone()));
            let flag = shown.split(':').next().unwrap().to_string();
            assert!(
                flags.contains(&flag),
                "{shown}: {flag} is not a flag of eval ({flags:?})"
            );
            assert!(shown.ends_with(reason.as_str()), "{shown}");
            seen.push(flag);
        }
        // the job-level checks run before anything is simulated
        let job = |r: EvalRequest| r.job().unwrap();
        let run = |j| crate::eval::run_eval(&j, None, &|_| {}).unwrap_err();
        for (setting, e) in [
            (
                "threads",
                run(job(EvalRequest {
                    threads: Some(0),
                    ..base()
                })),
            ),
            (
                "controllers",
                run(job(EvalRequest {
                    controllers: vec![
                        ControllerRef::Fixed(ControllerKind::Backbone),
                        policy.clone(),
                    ],
                    ..base()
                })),
            ),
            (
                "instance",
                run(job(EvalRequest {
                    controllers: vec![policy.clone(), policy.clone()],
                    instance: Some("x".into()),
                    ..base()
                })),
            ),
        ] {
            let shown = flag_error(e);
            let flag = shown.split(':').next().unwrap().to_string();
            assert_eq!(flag, setting_flag(setting), "{shown}");
            assert!(flags.contains(&flag), "{shown}");
        }
        assert!(seen.contains(&"--controller".to_string()));
    }
}
