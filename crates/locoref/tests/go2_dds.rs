//! `locoref go2` end to end over loopback DDS: two processes, the controller (this crate's
//! binary) and the simulator stand-in (`python/locoref/go2sim.py`: MuJoCo, cyclonedds
//! 0.10.2), started, stopped and bounded in time here. From lying down the robot stands up,
//! walks 10 s at 0.8 ± 0.1 m/s on the remote's command, survives the demo's six 0.5 m/s
//! pushes, is damped and lies down (backbone and the shipped policy); the stand-in going
//! silent gives damping within the watchdog time; bad LowStates never reach the controller;
//! Ctrl-C leaves the last command damping. The stand-in runs in lockstep (each LowState waits
//! for its answer), so the latency is the configured one however busy the machine is.
//! Skipped without cyclonedds 0.10.2 for Python, failed instead under LOCOREF_REQUIRE_DDS=1.

use locoref_go2::log::{read_log, LogRow, TickLog};
use locoref_go2::machine::is_damping;
use locoref_go2::{Cause, Go2Config, Mode};
use locoref_test_support::dds::{dds_python, go2sim_script};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The scenarios share the machine's two cores: one at a time.
static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());

/// A child process killed when dropped (a failed assertion leaves nothing running).
struct Proc(Child, &'static str);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    /// Waits up to `limit` for the exit; panics (killing it) past that.
    fn wait(&mut self, limit: Duration) -> std::process::ExitStatus {
        let t0 = Instant::now();
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return s;
            }
            assert!(t0.elapsed() < limit, "{} ran longer than {limit:?}", self.1);
            std::thread::sleep(Duration::from_millis(20));
        }
    }
}

/// A sport mode the stand-in's motion switcher starts with and `locoref go2
/// --release-sport-mode` releases (`[go2.motion_switcher]` settle 0.3 s).
const SPORT_MODE: &str = "normal";

fn go2(
    domain: u16,
    controller: &str,
    log: &Path,
    dir: &Path,
    watchdog: Option<f64>,
    release_sport_mode: bool,
    feet: bool,
) -> Proc {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_locoref"));
    cmd.args(["go2", "--interface", "lo", "--domain", &domain.to_string()]);
    let mut toml = String::new();
    if let Some(w) = watchdog {
        toml.push_str(&format!("[go2]\nwatchdog = {w}\n"));
    }
    if release_sport_mode {
        toml.push_str("[go2.motion_switcher]\nsettle = 0.3\n");
        cmd.arg("--release-sport-mode");
    }
    if feet {
        // the stand-in's foot sensors (FOOT_SENSOR_ARGS), calibrated
        toml.push_str(
            "[go2.foot_force]\nscale = [4.0, 4.0, 4.0, 4.0]\noffset = [20.0, 20.0, 20.0, 20.0]\n",
        );
    }
    if !toml.is_empty() {
        let cfg = dir.join("go2.toml");
        std::fs::write(&cfg, toml).unwrap();
        cmd.arg("--go2-config").arg(cfg);
    }
    let child = cmd
        .args(["--controller", controller, "--log"])
        .arg(log)
        .stdout(std::fs::File::create(dir.join("go2.out")).unwrap())
        .stderr(std::fs::File::create(dir.join("go2.err")).unwrap())
        .spawn()
        .expect("locoref go2 starts");
    Proc(child, "locoref go2")
}

fn sim(python: &Path, domain: u16, dir: &Path, args: &[String]) -> Proc {
    let child = Command::new(python)
        .arg(go2sim_script())
        .args(["--domain", &domain.to_string(), "--lockstep"])
        .arg("--truth")
        .arg(dir.join("truth.csv"))
        .arg("--summary")
        .arg(dir.join("summary.json"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(dir.join("sim.err")).unwrap())
        .spawn()
        .expect("the stand-in starts");
    Proc(child, "go2sim")
}

/// Runs one scenario: the controller (with a watchdog of `watchdog` s if given), then the
/// stand-in with `args` (and a SIGINT to the controller at simulated time `sigint_at`); both
/// must end in `limit`.
#[allow(clippy::too_many_arguments)]
fn scenario(
    python: &Path,
    name: &str,
    domain: u16,
    controller: &str,
    watchdog: Option<f64>,
    args: &[&str],
    sigint_at: f64,
    limit: Duration,
) -> (PathBuf, Vec<LogRow>, serde_json::Value, Vec<Vec<f64>>) {
    let dir = locoref_test_support::tempdir::fresh_pid_dir(&format!("locoref-go2-{name}"));
    let log = dir.join("log.csv");
    let sport_mode = args.contains(&"--sport-mode");
    let feet = args.contains(&FOOT_SENSOR_ARGS[0]);
    let mut c = go2(domain, controller, &log, &dir, watchdog, sport_mode, feet);
    let mut args: Vec<String> = args.iter().map(|s| s.to_string()).collect();
    args.push("--sigint".into());
    args.push(format!("{}@{sigint_at}", c.0.id()));
    let mut s = sim(python, domain, &dir, &args);
    let st = s.wait(limit);
    let err = |f: &str| std::fs::read_to_string(dir.join(f)).unwrap_or_default();
    assert!(st.success(), "go2sim failed: {}", err("sim.err"));
    let ct = c.wait(Duration::from_secs(10));
    assert!(ct.success(), "locoref go2 failed: {}", err("go2.err"));
    let rows = read_log(&log).unwrap();
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let truth = std::fs::read_to_string(dir.join("truth.csv")).unwrap();
    let truth = truth
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (dir, rows, summary, truth)
}

/// Runs the locoref binary with `args`; its stdout, after checking that it succeeded.
fn locoref_succeeds(args: &[&std::ffi::OsStr]) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_locoref"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The stand-in's foot sensors: units of 4 N from 20 (an unloaded foot).
const FOOT_SENSOR_ARGS: [&str; 4] = ["--foot-force-scale", "4", "--foot-force-offset", "20"];

/// Truth columns: t,x,y,z,vx_b,vy_b,vz_b,roll,pitch,yaw,publishing.
const T: usize = 0;
const Z: usize = 3;
const VX: usize = 4;
const ROLL: usize = 7;
const PITCH: usize = 8;

fn modes(rows: &[LogRow]) -> Vec<(Mode, Cause)> {
    let mut out: Vec<(Mode, Cause)> = Vec::new();
    for r in rows.iter().filter(|r| r.mode != Mode::WaitForState) {
        if out.last() != Some(&(r.mode, r.cause)) {
            out.push((r.mode, r.cause));
        }
    }
    out
}

/// The walking scenarios' watchdog (s): in lockstep a stall of the stand-in's process (this
/// machine's other load) stalls its physics too, so a longer watchdog changes nothing
/// physical; the default one is tested on its own below.
const WALK_WATCHDOG: f64 = 0.25;

/// `sport_mode`: the stand-in starts with its sport mode active (no LowCmd applied) and
/// locoref releases it first.
fn stand_walk_push_lie(controller: &str, domain: u16, sport_mode: bool) {
    let Some(py) = dds_python("stand_walk_push_lie") else {
        return;
    };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // stand up at 1 s (2 s), walk at 4 s on the left stick (0.4 × 2.0 m/s = 0.8 m/s), the six
    // pushes from 17 s every 2 s, stick back at 28 s, damp (B) at 28.5 s, lie down (X) at 29 s
    let mut args = vec![
        "--start",
        "lying",
        "--duration",
        "31.5",
        "--press",
        "1:start",
        "--press",
        "4:a",
        "--stick",
        "4:ly=0.4",
        "--push",
        "17:0.5,0,0",
        "--push",
        "19:-0.5,0,0",
        "--push",
        "21:0,0.5,0",
        "--push",
        "23:0,-0.5,0",
        "--push",
        "25:0,0,0.5",
        "--push",
        "27:0,0,-0.5",
        "--stick",
        "28:ly=0",
        "--press",
        "28.5:b",
        "--press",
        "29:x",
    ];
    args.extend(FOOT_SENSOR_ARGS);
    if sport_mode {
        args.extend(["--sport-mode", SPORT_MODE]);
    }
    let (dir, rows, summary, truth) = scenario(
        &py,
        &format!("walk-{}", controller.replace(':', "-")),
        domain,
        controller,
        Some(WALK_WATCHDOG),
        &args,
        31.2,
        Duration::from_secs(150),
    );
    let seq = modes(&rows);
    let expected = [
        (Mode::Passive, Cause::Start),
        (Mode::StandUp, Cause::Operator),
        (Mode::Stand, Cause::Done),
        (Mode::Walk, Cause::Operator),
        (Mode::Passive, Cause::Operator),
        (Mode::LieDown, Cause::Operator),
        (Mode::Passive, Cause::Done),
    ];
    assert_eq!(&seq[..expected.len()], &expected, "modes {seq:?}");
    assert!(
        rows.iter().all(|r| !r.cause.is_fault()),
        "a guard fired: {seq:?}"
    );
    let walk: Vec<&Vec<f64>> = truth
        .iter()
        .filter(|r| (6.0..16.0).contains(&r[T]))
        .collect();
    let speed = walk.iter().map(|r| r[VX]).sum::<f64>() / walk.len() as f64;
    assert!(
        (speed - 0.8).abs() <= 0.1,
        "{controller}: mean forward speed {speed:.3} m/s over 6-16 s ({})",
        dir.display()
    );
    assert_eq!(summary["pushes"].as_array().unwrap().len(), 6);
    for r in truth.iter().filter(|r| (4.5..28.5).contains(&r[T])) {
        assert!(
            r[Z] > 0.2 && r[ROLL].abs() < 0.6 && r[PITCH].abs() < 0.6,
            "{controller}: fell at {} s (z {:.3}, roll {:.2}, pitch {:.2})",
            r[T],
            r[Z],
            r[ROLL],
            r[PITCH]
        );
    }
    let f = &summary["final"];
    assert!(
        f["z"].as_f64().unwrap() < 0.15
            && f["roll"].as_f64().unwrap().abs() < 0.3
            && f["pitch"].as_f64().unwrap().abs() < 0.3,
        "{controller}: not lying upright at the end: {f}"
    );
    assert_eq!(summary["cmd_bad_crc"], 0, "every LowCmd had the right CRC");
    if sport_mode {
        // released before the first LowCmd: none was held back, the switcher was asked
        assert_eq!(summary["cmd_sport_mode"], 0, "{summary}");
        assert_eq!(summary["motion_switcher"]["active"], "", "{summary}");
        let out = std::fs::read_to_string(dir.join("go2.out")).unwrap();
        assert!(
            out.contains(&format!("mode {SPORT_MODE:?} released")),
            "{out}"
        );
    }
    // standing still, the foot sensors (as logged) carry the robot's weight: 15.2 kg
    let stand_t0 = rows.iter().find(|r| r.mode == Mode::Stand).unwrap().t;
    let stood: Vec<f64> = rows
        .iter()
        .filter(|r| r.mode == Mode::Stand && r.t > stand_t0 + 0.5 && r.arrival == "valid")
        .map(|r| r.foot_raw.iter().map(|c| 4.0 * (c - 20.0)).sum())
        .collect();
    let weight = stood.iter().sum::<f64>() / stood.len() as f64;
    assert!(
        stood.len() > 100 && (weight - 15.2 * 9.81).abs() < 0.1 * 15.2 * 9.81,
        "{controller}: the feet carry {weight:.1} N standing ({} rows)",
        stood.len()
    );
    // go2-calibrate recovers the stand-in's sensors from this log and one hung up (all feet
    // at their offset: written here, the stand-in cannot hang)
    let hung = dir.join("hung.csv");
    let mut h = TickLog::create(&hung).unwrap();
    for _ in 0..200 {
        h.write(&LogRow {
            arrival: "valid",
            foot_raw: [20.0; 4],
            ..LogRow::default()
        })
        .unwrap();
    }
    h.finish().unwrap();
    let out = locoref_succeeds(&[
        "go2-calibrate".as_ref(),
        "--hung".as_ref(),
        hung.as_os_str(),
        "--standing".as_ref(),
        dir.join("log.csv").as_os_str(),
    ]);
    let cal = Go2Config::parse(&out).unwrap().foot_force;
    assert_eq!(cal.offset, [20.0; 4]);
    assert!(
        cal.scale.iter().all(|s| (s - 4.0).abs() < 0.4),
        "{controller}: calibrated {cal:?}, the stand-in's sensors are 4 N per unit"
    );
    // the last command (after Ctrl-C) is damping
    let last = rows.last().unwrap();
    assert_eq!((last.mode, last.cause), (Mode::Passive, Cause::Exit));
    assert!(is_damping(&last.out));
    if controller == "backbone" {
        // the log becomes the usual replay
        let html = dir.join("replay.html");
        locoref_succeeds(&[
            "replay".as_ref(),
            "--go2-log".as_ref(),
            dir.join("log.csv").as_os_str(),
            "--out".as_ref(),
            html.as_os_str(),
        ]);
        let text = std::fs::read_to_string(&html).unwrap();
        assert!(text.contains("locoref go2 log") && text.len() > 10_000);
    }
}

#[test]
fn the_backbone_stands_walks_survives_the_pushes_and_lies_down_over_dds_after_the_sport_mode_is_released(
) {
    stand_walk_push_lie("backbone", 61, true);
}

#[test]
fn the_robot_policy_stands_walks_survives_the_pushes_and_lies_down_over_dds_from_calibrated_feet() {
    stand_walk_push_lie("proposed:robot", 62, false);
}

#[test]
fn silence_damps_within_the_watchdog_time_and_bad_readings_never_count() {
    let Some(py) = dds_python("watchdog") else {
        return;
    };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    // a watchdog of 0.1 s here (the default 20 ms is tested exactly on the state machine):
    // the stand-in, a Python process on a shared machine, sometimes pauses 15-20 ms itself
    let cfg = Go2Config {
        watchdog: 0.1,
        ..Go2Config::default()
    };
    let args = [
        "--start",
        "lying",
        "--duration",
        "5",
        "--press",
        "0.2:start",
        "--inject",
        "2.6:nan",
        "--inject",
        "2.8:crc",
        "--inject",
        "3.0:tick",
        "--stop-publishing",
        "3.5",
    ];
    // lockstep waits for no answer once the stand-in is silent: the controller's clock runs on
    let (_dir, rows, summary, _) = scenario(
        &py,
        "watchdog",
        63,
        "backbone",
        Some(cfg.watchdog),
        &args,
        4.8,
        Duration::from_secs(60),
    );
    assert_eq!(summary["injected"].as_array().unwrap().len(), 3);
    for kind in ["non_finite", "bad_crc", "stale_tick"] {
        let r = rows.iter().find(|r| r.arrival == kind);
        let r = r.unwrap_or_else(|| panic!("no {kind} reading in the log"));
        assert_eq!(r.mode, Mode::Stand, "one bad reading does not damp");
    }
    assert!(rows
        .iter()
        .all(|r| r.q.iter().chain(&r.qd).all(|v| v.is_finite())));
    let last_valid = rows.iter().rev().find(|r| r.arrival == "valid").unwrap().t;
    let after: Vec<&LogRow> = rows.iter().filter(|r| r.t > last_valid).collect();
    // every tick within the watchdog time repeats the stance; the first one past it damps,
    // and so does every later one
    for r in &after {
        if r.t - last_valid <= cfg.watchdog {
            assert_eq!(r.mode, Mode::Stand, "damped {} s after", r.t - last_valid);
        } else {
            assert_eq!(
                r.mode,
                Mode::Passive,
                "{} s after the last reading",
                r.t - last_valid
            );
            assert!(is_damping(&r.out) && r.sent);
        }
    }
    let damped = after
        .iter()
        .find(|r| r.mode == Mode::Passive)
        .expect("damping after the silence");
    assert_eq!(damped.cause, Cause::Watchdog);
    // ticks come every tick_timeout at most without readings; the bound allows for the
    // scheduling delay of a busy machine
    let slack = 0.03;
    assert!(
        damped.t - last_valid <= cfg.watchdog + cfg.tick_timeout + slack,
        "damping {:.4} s after the last reading (watchdog {} s)",
        damped.t - last_valid,
        cfg.watchdog
    );
}

#[test]
fn ctrl_c_while_standing_leaves_the_last_command_damping() {
    let Some(py) = dds_python("ctrl_c") else {
        return;
    };
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let args = [
        "--start",
        "lying",
        "--duration",
        "4.5",
        "--press",
        "0.2:start",
    ];
    let (_dir, rows, summary, _) = scenario(
        &py,
        "ctrl-c",
        64,
        "backbone",
        None,
        &args,
        3.0,
        Duration::from_secs(60),
    );
    assert!(
        rows.iter().any(|r| r.mode == Mode::Stand),
        "it stood before Ctrl-C"
    );
    // nothing is sent before the first valid LowState, damping right after it
    let first_valid = rows.iter().position(|r| r.arrival == "valid").unwrap();
    assert!(rows[..first_valid].iter().all(|r| !r.sent));
    assert!(rows[first_valid].sent && is_damping(&rows[first_valid].out));
    let last = rows.last().unwrap();
    assert_eq!((last.mode, last.cause), (Mode::Passive, Cause::Exit));
    // what the stand-in holds: the last LowCmd it applied
    let c = &summary["last_cmd"];
    for j in 0..12 {
        assert_eq!(c["kp"][j].as_f64().unwrap(), 0.0, "kp of motor {j}");
        assert_eq!(c["tau"][j].as_f64().unwrap(), 0.0, "tau of motor {j}");
        assert!(c["kd"][j].as_f64().unwrap() > 0.0, "kd of motor {j}");
    }
}
