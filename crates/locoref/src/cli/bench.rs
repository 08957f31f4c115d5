//! `locoref bench tick`: per-tick cost of the controller against mj_step, in the same run.

use locoref_control::{Command, References};
use locoref_env::episode::Plant;
use locoref_model::stages::{enable_stage_timers, stage_durations, STAGES};
use locoref_model::Go2Model;
use locoref_rl::LocorefConfig;
use rand::SeedableRng;
use std::path::Path;
use std::time::Instant;

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[v.len() / 2]
}

fn pct(v: &[f64], p: f64) -> f64 {
    v[((v.len() - 1) as f64 * p) as usize]
}

/// The benchmarks' trot: a 0.8 m/s forward command with neutral references (125 N, nominal cadence).
fn trot_inputs(cfg: &LocorefConfig) -> (Command, References) {
    let cmd = Command {
        vx: 0.8,
        vy: 0.0,
        yaw_rate: 0.0,
    };
    let refs = References::neutral(125.0, cfg.controller.gait.nominal_phase_increment);
    (cmd, refs)
}

/// Measures dynamics evaluation, controller tick and mj_step separately on a trotting robot.
pub fn tick(cfg: &LocorefConfig, ticks: usize, json: Option<&Path>) -> Result<(), String> {
    if ticks < 100 {
        return Err(format!("--ticks must be at least 100, got {ticks}"));
    }
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let mut plant = Plant::new(&model, cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let (cmd, refs) = trot_inputs(cfg);
    let mut t_dyn = Vec::with_capacity(ticks);
    let mut t_ctl = Vec::with_capacity(ticks);
    let mut t_step = Vec::with_capacity(ticks);
    let mut t_mpc: Vec<f64> = Vec::with_capacity(ticks / 10 + 1);
    let mut last_solves = 0u64;
    plant.reset_random(cfg, &mut rng, 0.0);
    let warm = 500;
    let mut k = 0;
    while t_step.len() < ticks {
        plant.sim.read_state(&mut plant.state);
        let a = Instant::now();
        plant.dynamics.evaluate(&plant.state, &mut plant.snapshot);
        let b = Instant::now();
        let state = plant.state.clone();
        let tau = plant.control(&state, &cmd, &refs);
        let c = Instant::now();
        plant.sim.set_torques(&tau);
        plant.sim.step();
        let d = Instant::now();
        if let Some(m) = &plant.mpc {
            let st = m.mpc().stats();
            if st.solves > last_solves {
                last_solves = st.solves;
                if k >= warm {
                    t_mpc.push(st.solve_time_us);
                }
            }
        }
        if k >= warm {
            t_dyn.push((b - a).as_secs_f64() * 1e6);
            t_ctl.push((c - b).as_secs_f64() * 1e6);
            t_step.push((d - c).as_secs_f64() * 1e6);
        }
        k += 1;
        if k % 5000 == 0 {
            // Restart periodically so a fall never biases the figures.
            plant.reset_random(cfg, &mut rng, 0.0);
        }
    }
    let total: Vec<f64> = t_dyn.iter().zip(&t_ctl).map(|(a, b)| a + b).collect();
    let mut total_s = total.clone();
    let m_dyn = median(&mut t_dyn);
    let m_ctl = median(&mut t_ctl);
    let m_tot = median(&mut total_s);
    let m_step = median(&mut t_step);
    let p99_tot = pct(&total_s, 0.99);
    let p99_step = pct(&t_step, 0.99);
    println!(
        "bench tick: {ticks} ticks of a 0.8 m/s {:?} trot (after {warm} warm-up ticks)",
        cfg.env.driver
    );
    println!("{:<34} {:>10} {:>10}", "stage", "median µs", "p99 µs");
    println!(
        "{:<34} {:>10.2} {:>10}",
        "dynamics snapshot (M, h, J, J̇q̇)", m_dyn, ""
    );
    println!(
        "{:<34} {:>10.2} {:>10}",
        "controller tick (gait..WBIC, QP)", m_ctl, ""
    );
    println!(
        "{:<34} {:>10.2} {:>10.2}",
        "controller total", m_tot, p99_tot
    );
    println!("{:<34} {:>10.2} {:>10.2}", "mj_step", m_step, p99_step);
    println!(
        "ratio controller / mj_step (median): {:.3}   (goal ≤ 0.5)",
        m_tot / m_step
    );
    let mpc_figures = if t_mpc.is_empty() {
        None
    } else {
        let worst = t_mpc.iter().cloned().fold(0.0, f64::max);
        let med = median(&mut t_mpc);
        println!(
            "MPC solve (every 13 ticks, {} solves): median {med:.1} µs, worst {worst:.1} µs   (goal ≤ 200 µs / ≤ 1 ms)",
            t_mpc.len()
        );
        Some((med, worst, t_mpc.len()))
    };
    if let Some(p) = json {
        let v = serde_json::json!({
            "ticks": ticks,
            "dynamics_snapshot_median_us": m_dyn,
            "controller_tick_median_us": m_ctl,
            "controller_total_median_us": m_tot,
            "controller_total_p99_us": p99_tot,
            "mj_step_median_us": m_step,
            "mj_step_p99_us": p99_step,
            "ratio_controller_to_mj_step": m_tot / m_step,
            "mpc_solve_median_us": mpc_figures.map(|m| m.0),
            "mpc_solve_worst_us": mpc_figures.map(|m| m.1),
            "mpc_solves": mpc_figures.map(|m| m.2),
        });
        crate::write_json_atomic(p, &v)?;
    }
    Ok(())
}

/// Median and mean mj_step time (µs) over `ticks` ticks of a backbone trot (the physics
/// baseline: one robot, hot caches).
fn mj_step_us(model: &Go2Model, cfg: &LocorefConfig, ticks: usize) -> (f64, f64) {
    let mut plant = Plant::new(model, cfg);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    plant.reset_random(cfg, &mut rng, 0.0);
    let (cmd, refs) = trot_inputs(cfg);
    let mut t = Vec::with_capacity(ticks);
    for k in 0..ticks + 200 {
        plant.command(&cmd, &refs);
        let a = Instant::now();
        plant.sim.step();
        if k >= 200 {
            t.push(a.elapsed().as_secs_f64() * 1e6);
        }
    }
    let mean = t.iter().sum::<f64>() / t.len() as f64;
    (median(&mut t), mean)
}

/// Pool throughput with 1 and 2 worker threads, next to the physics ceiling of the same run:
/// T / (ticks_per_step × mean mj_step) transitions per second — the throughput of bare
/// mj_step on a trotting robot (the mean, because throughput is set by the mean cost; the
/// median-based figure is printed and saved too). With `driver = Some(Joint)` the joint-space
/// baseline's 10-tick transition is measured beside the structured driver in the same run.
pub fn env(
    cfg: &LocorefConfig,
    envs: usize,
    steps: usize,
    driver: Option<locoref_env::config::Driver>,
    json: Option<&Path>,
) -> Result<(), String> {
    use locoref_env::config::Driver;
    if envs == 0 || steps == 0 {
        return Err("--envs and --steps must be at least 1".into());
    }
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let runs: Vec<(&str, LocorefConfig)> = match driver {
        Some(Driver::Joint) => {
            let (structured, joint) = if cfg.env.driver == Driver::Joint {
                (LocorefConfig::default(), cfg.clone())
            } else {
                (cfg.clone(), LocorefConfig::jointspace_recipe())
            };
            vec![("structured", structured), ("joint", joint)]
        }
        Some(d) => {
            let mut c = cfg.clone();
            if c.env.driver != d {
                c.env.driver = d;
            }
            vec![(driver_label(d), c)]
        }
        None => vec![(driver_label(cfg.env.driver), cfg.clone())],
    };
    println!("bench env: {envs} environments, {steps} synchronous steps per thread count, zero action, undisturbed, observation noise on");
    println!(
        "{:<11} {:<8} {:>7} {:>14} {:>16} {:>18} {:>14} {:>14} {:>16} {:>14}",
        "driver",
        "threads",
        "ticks",
        "transitions/s",
        "ceiling trans/s",
        "fraction of ceiling",
        "(median-based)",
        "mj_step share",
        "in-pool step µs",
        "hot step mean µs"
    );
    let mut all = Vec::new();
    let mut at_two = Vec::new();
    for (label, cfg) in &runs {
        let (rows, tps) = env_driver(&model, label, cfg, envs, steps)?;
        println!(
            "{label}: scaling 1 → 2 threads {:.2}x   (goals: ≥ 0.6 of the ceiling, ≥ 1.8x scaling)",
            tps[1] / tps[0]
        );
        at_two.push((label.to_string(), tps[1]));
        all.push(serde_json::json!({
            "driver": label,
            "ticks_per_transition": cfg.env.ticks_per_step,
            "runs": rows,
            "scaling_1_to_2_threads": tps[1] / tps[0],
        }));
    }
    let ratio = (at_two.len() == 2).then(|| at_two[1].1 / at_two[0].1);
    if let Some(r) = ratio {
        println!(
            "{} / {} transitions/s at 2 threads: {r:.2}x",
            at_two[1].0, at_two[0].0
        );
    }
    if let Some(p) = json {
        let v = if all.len() == 1 {
            let mut one = all.remove(0);
            one["envs"] = serde_json::json!(envs);
            one["steps"] = serde_json::json!(steps);
            one
        } else {
            serde_json::json!({
                "envs": envs,
                "steps": steps,
                "drivers": all,
                "joint_over_structured_transitions_per_second_2_threads": ratio,
            })
        };
        crate::write_json_atomic(p, &v)?;
    }
    Ok(())
}

fn driver_label(d: locoref_env::config::Driver) -> &'static str {
    match d {
        locoref_env::config::Driver::Structured => "structured",
        locoref_env::config::Driver::Mpc => "mpc",
        locoref_env::config::Driver::Joint => "joint",
    }
}

/// One driver's pool throughput at 1 and 2 threads (rows as JSON, transitions/s).
fn env_driver(
    model: &Go2Model,
    label: &str,
    cfg: &LocorefConfig,
    envs: usize,
    steps: usize,
) -> Result<(Vec<serde_json::Value>, Vec<f64>), String> {
    use locoref_env::pool::EnvPool;
    // Undisturbed, nominal friction: the same trot as the physics baseline, so the figures
    // are stable (training disturbances change contact counts and with them mj_step's cost).
    let mut cfg = cfg.clone();
    cfg.env = cfg.env.for_evaluation();
    cfg.terrain = cfg.terrain.for_evaluation();
    let cfg = &cfg;
    let ticks = cfg.env.ticks_per_step as f64;
    let zeros = vec![0.0f32; envs * locoref_env::env::action_dim(cfg.env.driver)];
    let mut rows = Vec::new();
    let mut tps = Vec::new();
    // the physics baseline is a backbone trot whatever the driver
    let mut trot = cfg.clone();
    trot.env.driver = locoref_env::config::Driver::Structured;
    for threads in [1usize, 2] {
        let mut pool =
            EnvPool::new(model, cfg, envs, threads, envs, 0).map_err(|e| e.to_string())?;
        for _ in 0..5 {
            pool.step(&zeros).map_err(|e| e.to_string())?;
        }
        let (phys0, _) = pool.physics_time().map_err(|e| e.to_string())?;
        let t0 = Instant::now();
        for _ in 0..steps {
            pool.step(&zeros).map_err(|e| e.to_string())?;
        }
        let wall = t0.elapsed().as_secs_f64();
        let rate = (envs * steps) as f64 / wall;
        let (phys1, _) = pool.physics_time().map_err(|e| e.to_string())?;
        // share of the workers' time spent in mj_step inside the pool (same cache state)
        let in_situ = (phys1 - phys0) / (threads as f64 * wall);
        let in_situ_step_us = (phys1 - phys0) * 1e6 / (envs * steps) as f64 / ticks;
        drop(pool);
        let (step_us, step_mean_us) = mj_step_us(model, &trot, 5000);
        let ceiling = threads as f64 * 1e6 / (ticks * step_mean_us);
        let ceiling_median = threads as f64 * 1e6 / (ticks * step_us);
        println!(
            "{label:<11} {threads:<8} {ticks:>7} {rate:>14.0} {ceiling:>16.0} {:>18.3} {:>14.3} {in_situ:>14.3} {in_situ_step_us:>16.1} {step_mean_us:>14.1}",
            rate / ceiling,
            rate / ceiling_median
        );
        tps.push(rate);
        rows.push(serde_json::json!({
            "threads": threads,
            "transitions_per_second": rate,
            "mj_step_median_us": step_us,
            "physics_ceiling_transitions_per_second": ceiling,
            "fraction_of_ceiling": rate / ceiling,
            "median_based_ceiling_transitions_per_second": ceiling_median,
            "fraction_of_median_based_ceiling": rate / ceiling_median,
            "in_pool_mj_step_share": in_situ,
            "in_pool_mj_step_mean_us": in_situ_step_us,
            "hot_mj_step_mean_us": step_mean_us,
        }));
    }
    Ok((rows, tps))
}

/// PPO iterations of the configured recipe exactly as `locoref train` runs them: rollout time
/// (policy inference included, and its share outside the pool) next to the update time, the
/// update's phases, its GEMM rate against the machine's sgemm rate on the same shapes and
/// threads, and the projected wall time of the configured horizon.
pub fn train(cfg: &LocorefConfig, iterations: usize, json: Option<&Path>) -> Result<(), String> {
    if iterations == 0 {
        return Err("--iterations must be at least 1".into());
    }
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let tc = &cfg.train;
    let mut trainer = locoref_rl::Trainer::new(&model, cfg, 0)?;
    let (mb, per_epoch) = (
        tc.minibatch_size(),
        tc.batch_transitions().div_ceil(tc.minibatch_size()),
    );
    let (sa, sc) = trainer.network_sizes();
    let (sa, sc) = (sa.to_vec(), sc.to_vec());
    println!(
        "bench train: {} envs × {} steps = {} transitions per rollout; update {} epochs × {} minibatches of {} ({} minibatch steps at most, {} rows per thread); actor {:?}, critic {:?}, {:?}; {} threads",
        tc.envs,
        tc.rollout_steps,
        tc.batch_transitions(),
        tc.epochs,
        per_epoch,
        mb,
        tc.epochs * per_epoch,
        trainer.share_rows(),
        sa,
        sc,
        tc.activation,
        trainer.threads()
    );
    println!(
        "{:<9} {:>10} {:>13} {:>9} {:>6} {:>12} {:>9} {:>10}",
        "iteration",
        "rollout s",
        "outside pool",
        "update s",
        "steps",
        "update GFLOP/s",
        "update/it",
        "transitions/s"
    );
    let mut rows = Vec::new();
    let mut profiles = Vec::new();
    for _ in 0..iterations {
        let s = trainer.iterate()?;
        println!(
            "{:<9} {:>10.2} {:>12.1}% {:>9.2} {:>6} {:>14.1} {:>8.1}% {:>13.0}",
            s.iteration,
            s.rollout_s,
            100.0 * s.rollout_policy_s / s.rollout_s,
            s.update_s,
            s.minibatch_steps,
            s.update_gflops,
            100.0 * s.update_s / (s.rollout_s + s.update_s),
            s.env_fps
        );
        profiles.push(trainer.last_update_profile().clone());
        rows.push(s);
    }
    let m = TrainBenchMeans::of(&trainer, tc, &rows, &sa, &sc);
    let p = profiles.last().expect("one iteration at least");
    m.print(&trainer, p, tc);
    if let Some(path) = json {
        let v = serde_json::json!({
            "envs": tc.envs,
            "rollout_steps": tc.rollout_steps,
            "transitions_per_rollout": tc.batch_transitions(),
            "epochs": tc.epochs,
            "minibatch_size": mb,
            "minibatches_per_epoch": per_epoch,
            "rows_per_thread": m.share,
            "actor_sizes": sa,
            "critic_sizes": sc,
            "activation": format!("{:?}", tc.activation),
            "threads": trainer.threads(),
            "iterations": rows,
            "last_update_profile": p,
            "mean_rollout_seconds": m.rollout,
            "mean_rollout_outside_pool_seconds": m.outside,
            "mean_update_seconds": m.update,
            "mean_minibatch_steps": m.steps,
            "update_ms_per_minibatch_step": 1e3 * m.update / m.steps.max(1.0),
            "update_fraction_of_iteration": m.update / (m.rollout + m.update),
            "update_to_rollout_ratio": m.update / m.rollout,
            "update_gflops": m.gflops,
            "sgemm_gflops_same_shapes": m.peak,
            "update_fraction_of_sgemm_rate": m.gflops / m.peak,
            "projected_hours_for_horizon": m.projected / 3600.0,
            "horizon_transitions": tc.total_transitions,
        });
        crate::write_json_atomic(path, &v)?;
    }
    Ok(())
}

/// `bench train`'s means over its iterations, beside the machine's sgemm rate on the update's
/// shapes and the configured horizon's projected wall time.
struct TrainBenchMeans {
    /// Rollout seconds per iteration.
    rollout: f64,
    /// Of it, policy inference outside the pool (s).
    outside: f64,
    /// Update seconds per iteration.
    update: f64,
    /// The update's GEMM rate (GFLOP/s).
    gflops: f64,
    /// Minibatch steps per update.
    steps: f64,
    /// Rows per thread in the update's shares.
    share: usize,
    /// The machine's sgemm rate on the update's shapes and threads (GFLOP/s).
    peak: f64,
    /// Projected wall time of the configured horizon (s).
    projected: f64,
}

impl TrainBenchMeans {
    /// Means of the measured iterations; times the sgemm rate on the networks' shapes.
    fn of(
        trainer: &locoref_rl::Trainer,
        tc: &locoref_rl::TrainConfig,
        rows: &[locoref_rl::IterationStats],
        actor: &[usize],
        critic: &[usize],
    ) -> Self {
        let n = rows.len() as f64;
        let mean =
            |f: &dyn Fn(&locoref_rl::IterationStats) -> f64| rows.iter().map(f).sum::<f64>() / n;
        let (rollout, update) = (mean(&|s| s.rollout_s), mean(&|s| s.update_s));
        let share = trainer.share_rows();
        let mut shapes = locoref_rl::perf::mlp_train_gemms(actor, share);
        shapes.extend(locoref_rl::perf::mlp_train_gemms(critic, share));
        TrainBenchMeans {
            rollout,
            outside: mean(&|s| s.rollout_policy_s),
            update,
            gflops: mean(&|s| s.update_gflops),
            steps: mean(&|s| s.minibatch_steps as f64),
            share,
            peak: locoref_rl::perf::sgemm_rate(&shapes, trainer.threads(), 0.3),
            projected: tc.iterations() as f64 * (rollout + update),
        }
    }

    /// The summary lines: means, GEMM rate, the last update's phases, the projection.
    fn print(
        &self,
        trainer: &locoref_rl::Trainer,
        p: &locoref_rl::UpdateProfile,
        tc: &locoref_rl::TrainConfig,
    ) {
        let (rollout, outside, update) = (self.rollout, self.outside, self.update);
        println!(
            "mean: rollout {rollout:.2} s ({:.1} % outside the pool), update {update:.2} s ({:.2} ms per minibatch step), update/iteration {:.1} %",
            100.0 * outside / rollout,
            1e3 * update / self.steps.max(1.0),
            100.0 * update / (rollout + update)
        );
        println!(
            "update GEMM rate {:.1} GFLOP/s = {:.0} % of the sgemm rate on the same shapes ({} rows per thread) and {} threads, {:.1} GFLOP/s",
            self.gflops,
            100.0 * self.gflops / self.peak,
            self.share,
            trainer.threads(),
            self.peak
        );
        let per = |x: f64| 1e3 * x / p.steps.max(1) as f64;
        println!(
            "update phases per minibatch step (last iteration, ms): gather {:.2}, forward {:.2}, loss {:.2}, backward {:.2} (first share); parallel section {:.2}, serial section {:.2}, other {:.2}",
            per(p.gather_s),
            per(p.forward_s),
            per(p.loss_s),
            per(p.backward_s),
            per(p.parallel_s),
            per(p.serial_s),
            per(p.other_s)
        );
        println!(
            "projected wall time of {} iterations ({} transitions): {:.2} h",
            tc.iterations(),
            tc.total_transitions,
            self.projected / 3600.0
        );
    }
}

/// One contact/solver setting measured by `bench physics`.
struct PhysicsVariant {
    name: &'static str,
    sets: &'static [&'static str],
}

/// The settings `bench physics` compares with the configured (reference) one.
const PHYSICS_VARIANTS: &[PhysicsVariant] = &[
    PhysicsVariant {
        name: "configured",
        sets: &[],
    },
    PhysicsVariant {
        name: "foot_condim=4",
        sets: &["physics.foot_condim=4"],
    },
    PhysicsVariant {
        name: "foot_condim=3",
        sets: &["physics.foot_condim=3"],
    },
    PhysicsVariant {
        name: "cone=pyramidal",
        sets: &["physics.cone=\"pyramidal\""],
    },
    PhysicsVariant {
        name: "pyramidal, foot_condim=3",
        sets: &["physics.cone=\"pyramidal\"", "physics.foot_condim=3"],
    },
    PhysicsVariant {
        name: "impratio=1",
        sets: &["physics.impratio=1.0"],
    },
    PhysicsVariant {
        name: "tolerance=1e-6",
        sets: &["physics.tolerance=1e-6"],
    },
];

/// One setting's plant and what `bench physics` measured on it.
struct PhysicsRun {
    plant: Plant,
    rng: rand_chacha::ChaCha8Rng,
    k: usize,
    step_us: Vec<f64>,
    iterations: u64,
    nefc: u64,
    falls: usize,
}

/// Ticks between the pushes of `bench physics` (2 s).
const PHYSICS_PUSH_EVERY: usize = 1000;
/// The rotating pushes of `bench physics` (body-frame Δv, m/s).
const PHYSICS_PUSHES: [[f64; 3]; 6] = [
    [1.5, 0.0, 0.0],
    [0.0, 1.5, 0.0],
    [-1.5, 0.0, 0.0],
    [0.0, -1.5, 0.0],
    [0.0, 0.0, 1.5],
    [0.0, 0.0, -1.5],
];

impl PhysicsRun {
    /// `ticks` timed physics steps of the trot, pushed every 2 s, reset after a fall.
    fn round(&mut self, c: &LocorefConfig, cmd: &Command, refs: &References, ticks: usize) {
        for _ in 0..ticks {
            let p = &mut self.plant;
            if self.k % PHYSICS_PUSH_EVERY == PHYSICS_PUSH_EVERY / 2 {
                let dv = PHYSICS_PUSHES[(self.k / PHYSICS_PUSH_EVERY) % PHYSICS_PUSHES.len()];
                p.sim.apply_velocity_change_b(&nalgebra::Vector3::from(dv));
            }
            p.command(cmd, refs);
            let a = Instant::now();
            p.sim.step();
            self.step_us.push(a.elapsed().as_secs_f64() * 1e6);
            let d = p.sim.mj_data();
            let islands = d.nisland.max(1) as usize;
            self.iterations += d.solver_niter[..islands.min(20)]
                .iter()
                .map(|&n| n as u64)
                .sum::<u64>();
            self.nefc += d.nefc as u64;
            self.k += 1;
            if p.fall_reason(c).is_some() {
                self.falls += 1;
                p.reset_random(c, &mut self.rng, 0.0);
            }
        }
    }
}

/// mj_step cost and constraint-solver work of contact/solver settings on the same disturbed
/// trot: every variant runs the backbone in its own plant, in interleaved rounds (so machine
/// noise hits all alike), with a 1.5 m/s push in a rotating direction every 2 s.
pub fn physics(
    cfg: &LocorefConfig,
    ticks: usize,
    rounds: usize,
    json: Option<&Path>,
) -> Result<(), String> {
    if ticks < 1000 || rounds == 0 {
        return Err(format!(
            "--ticks must be at least 1000 and --rounds at least 1, got {ticks} and {rounds}"
        ));
    }
    let model = Go2Model::load_default().map_err(|e| e.to_string())?;
    let (cmd, refs) = trot_inputs(cfg);
    let mut runs = Vec::new();
    for v in PHYSICS_VARIANTS {
        let sets: Vec<String> = v.sets.iter().map(|s| s.to_string()).collect();
        let c = cfg.with_overrides(&sets)?;
        let mut plant = Plant::new(&model, &c);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        plant.reset_random(cfg, &mut rng, 0.0);
        runs.push((
            v,
            c,
            PhysicsRun {
                plant,
                rng,
                k: 0,
                step_us: Vec::with_capacity(ticks * rounds),
                iterations: 0,
                nefc: 0,
                falls: 0,
            },
        ));
    }
    for _ in 0..rounds {
        for (_, c, r) in runs.iter_mut() {
            r.round(c, &cmd, &refs, ticks);
        }
    }
    println!(
        "bench physics: {} ticks × {rounds} interleaved rounds per setting, backbone trot at 0.8 m/s, 1.5 m/s push every 2 s",
        ticks
    );
    println!(
        "{:<26} {:>12} {:>12} {:>16} {:>12} {:>10} {:>7}",
        "setting", "median µs", "mean µs", "mean vs config", "iterations", "rows", "falls"
    );
    let base_mean = {
        let r = &runs[0].2;
        r.step_us.iter().sum::<f64>() / r.step_us.len() as f64
    };
    let mut rows = Vec::new();
    for (v, _, r) in runs.iter_mut() {
        let n = r.step_us.len() as f64;
        let mean = r.step_us.iter().sum::<f64>() / n;
        let med = median(&mut r.step_us);
        let it = r.iterations as f64 / n;
        let rows_mean = r.nefc as f64 / n;
        println!(
            "{:<26} {:>12.2} {:>12.2} {:>15.2}× {:>12.2} {:>10.1} {:>7}",
            v.name,
            med,
            mean,
            base_mean / mean,
            it,
            rows_mean,
            r.falls
        );
        rows.push(serde_json::json!({
            "setting": v.name,
            "overrides": v.sets,
            "mj_step_median_us": med,
            "mj_step_mean_us": mean,
            "speedup_vs_configured_mean": base_mean / mean,
            "solver_iterations_mean": it,
            "constraint_rows_mean": rows_mean,
            "falls": r.falls,
        }));
    }
    println!("(speed-up = configured mean µs / setting mean µs, measured in this run)");
    if let Some(p) = json {
        let v = serde_json::json!({
            "ticks_per_round": ticks,
            "rounds": rounds,
            "settings": rows,
        });
        crate::write_json_atomic(p, &v)?;
    }
    Ok(())
}

/// Where a training transition's time goes, for one policy in the configured recipe's
/// training environment (disturbances, randomization and resets as in training), measured in
/// one thread over `envs` environments for `steps` transitions each: policy inference
/// (batched, with the Gaussian exploration of PPO at the policy's own std), the environment
/// step, and inside it MuJoCo's stages (`mjData.timer`), contacts, constraint rows and solver
/// iterations per physics step, and the episodes' resets. `policy`: a checkpoint, or `None`
/// for the recipe's initial policy (iteration 1).
pub fn rollout(
    cfg: &LocorefConfig,
    policy: Option<&Path>,
    envs: usize,
    steps: usize,
    seed: u64,
    json: Option<&Path>,
) -> Result<(), String> {
    if envs == 0 || steps == 0 {
        return Err("--envs and --steps must be at least 1".into());
    }
    let t = RolloutTally::measure(cfg, policy, envs, steps, seed)?;
    let n = (envs * steps) as f64;
    let per_tr = |s: f64| s * 1e6 / n;
    let step_us = t.stages[0] / n;
    let ticks_per_tr = t.ticks as f64 / n;
    let per_tick = |c: u64| c as f64 / t.ticks as f64;
    let episodes_per_1000 = t.episodes as f64 * 1000.0 / n;
    println!(
        "bench rollout: {} policy, {envs} environments × {steps} transitions, one thread, {ticks_per_tr:.1} physics steps per transition",
        if policy.is_some() { "checkpoint" } else { "initial (iteration 1)" }
    );
    println!("per transition (µs): inference {:.1}, environment step {:.1}, of which mj_step {step_us:.1} ({:.1} %), the rest (action interface, PD, observation, reward, resets) {:.1}",
        per_tr(t.infer_s), per_tr(t.env_s), 100.0 * step_us / per_tr(t.env_s), per_tr(t.env_s) - step_us);
    println!(
        "per physics step: {:.2} contacts, {:.1} constraint rows, {:.2} solver iterations; {episodes_per_1000:.2} episodes ended per 1000 transitions, a reset {:.0} µs",
        per_tick(t.contacts),
        per_tick(t.rows),
        per_tick(t.iterations),
        t.reset_us
    );
    println!("MuJoCo stages, µs per transition (share of mj_step):");
    for (i, name) in STAGES.iter().enumerate().skip(1) {
        if i == 2 {
            continue; // inverse dynamics: not run by mj_step
        }
        println!(
            "  {name:<15} {:>8.1}  {:>5.1} %",
            t.stages[i] / n,
            100.0 * t.stages[i] / t.stages[0].max(1e-12)
        );
    }
    if let Some(p) = json {
        let v = serde_json::json!({
            "policy": policy.map(|p| p.display().to_string()),
            "envs": envs,
            "steps": steps,
            "physics_steps_per_transition": ticks_per_tr,
            "inference_us_per_transition": per_tr(t.infer_s),
            "env_step_us_per_transition": per_tr(t.env_s),
            "mj_step_us_per_transition": step_us,
            "contacts_per_physics_step": per_tick(t.contacts),
            "constraint_rows_per_physics_step": per_tick(t.rows),
            "solver_iterations_per_physics_step": per_tick(t.iterations),
            "episodes_ended_per_1000_transitions": episodes_per_1000,
            "reset_us": t.reset_us,
            "stages_us_per_transition": STAGES.iter().zip(t.stages).map(|(k, v)| (k.to_string(), serde_json::json!(v / n))).collect::<serde_json::Map<_, _>>(),
        });
        crate::write_json_atomic(p, &v)?;
    }
    Ok(())
}

/// What `bench rollout` adds up over a rollout: seconds of inference and of environment
/// steps, MuJoCo's stage timers (s), physics steps, contacts, constraint rows, solver
/// iterations, ended episodes, and the cost of one reset (µs).
#[derive(Default)]
struct RolloutTally {
    stages: [f64; 15],
    infer_s: f64,
    env_s: f64,
    ticks: u64,
    contacts: u64,
    rows: u64,
    iterations: u64,
    episodes: u64,
    reset_us: f64,
}

impl RolloutTally {
    /// Rolls `envs` environments out for `steps` transitions each on one thread, the policy
    /// (a checkpoint, or a fresh one as at iteration 1) sampling with its exploration noise.
    fn measure(
        cfg: &LocorefConfig,
        policy: Option<&Path>,
        envs: usize,
        steps: usize,
        seed: u64,
    ) -> Result<Self, String> {
        use locoref_env::env::{LocoEnv, StepOutput};
        use rand::Rng;
        let model = Go2Model::load_default().map_err(|e| e.to_string())?;
        let ck = match policy {
            Some(p) => {
                locoref_rl::Checkpoint::load(p).map_err(|e| format!("{}: {e}", p.display()))?
            }
            None => locoref_rl::Trainer::new(&model, cfg, seed)?.checkpoint(serde_json::json!({})),
        };
        let mut pol = locoref_rl::Policy::from_checkpoint(&ck, envs).map_err(|e| e.to_string())?;
        let std: Vec<f32> = ck.log_std.iter().map(|l| l.exp()).collect();
        let (od, ad) = (pol.obs_dim(), pol.act_dim());
        enable_stage_timers();
        let mut pool: Vec<LocoEnv> = (0..envs)
            .map(|i| LocoEnv::new(&model, cfg, i, seed.wrapping_add(i as u64)))
            .collect();
        let mut outs: Vec<StepOutput> = (0..envs)
            .map(|_| StepOutput::for_driver(cfg.env.driver))
            .collect();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut obs = vec![0.0f32; envs * od];
        let mut act = vec![0.0f32; envs * ad];
        let mut prev: Vec<[f64; 15]> = pool
            .iter()
            .map(|e| stage_durations(e.plant().sim.mj_data()))
            .collect();
        let mut t = Self::default();
        for _ in 0..steps {
            for (k, e) in pool.iter().enumerate() {
                obs[k * od..(k + 1) * od].copy_from_slice(e.observation());
            }
            let t0 = Instant::now();
            pol.act(&obs, &mut act);
            for (k, a) in act.iter_mut().enumerate() {
                // Box–Muller: a standard normal draw
                let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-300), rng.random());
                let z = (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
                *a += std[k % ad] * z as f32;
            }
            t.infer_s += t0.elapsed().as_secs_f64();
            for (k, e) in pool.iter_mut().enumerate() {
                let p = &mut prev[k];
                let t0 = Instant::now();
                e.step_observed(&act[k * ad..(k + 1) * ad], 0, &mut outs[k], |plant, _| {
                    let d = plant.sim.mj_data();
                    let islands = (d.nisland.max(1) as usize).min(20);
                    let iterations = d.solver_niter[..islands].iter().map(|&n| n as u64).sum();
                    let counts = [d.ncon as u64, d.nefc as u64, iterations];
                    t.add_tick(stage_durations(d), counts, p)
                });
                t.env_s += t0.elapsed().as_secs_f64();
                if outs[k].terminated || outs[k].truncated {
                    t.episodes += 1;
                    *p = stage_durations(e.plant().sim.mj_data());
                }
            }
        }
        // the cost of a reset alone, on one environment
        let resets = 50;
        let t0 = Instant::now();
        for _ in 0..resets {
            pool[0].reset(&Default::default());
        }
        t.reset_us = t0.elapsed().as_secs_f64() * 1e6 / resets as f64;
        Ok(t)
    }

    /// One physics step: its stage timers `now` (the time since `prev`, the last reading,
    /// which it updates) and its [contacts, constraint rows, solver iterations].
    fn add_tick(&mut self, now: [f64; 15], counts: [u64; 3], prev: &mut [f64; 15]) {
        // a reset since the last reading cleared the timers: count from zero
        let reset = now[0] < prev[0];
        for i in 0..15 {
            self.stages[i] += if reset { now[i] } else { now[i] - prev[i] };
        }
        *prev = now;
        self.ticks += 1;
        self.contacts += counts[0];
        self.rows += counts[1];
        self.iterations += counts[2];
    }
}
