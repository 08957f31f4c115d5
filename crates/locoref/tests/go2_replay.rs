//! `locoref replay --go2-log` turns a `locoref go2` log into the usual replay without DDS:
//! a synthetic log (standing, then walking forward along the estimate) gives one frame per
//! 10 ms with the robot where the estimate and the encoders put it, feet on the floor; a
//! guard's damping is the replay's "fall"; a file that is not a log is an error naming it.

use locoref_go2::log::{LogRow, TickLog};
use locoref_go2::{Cause, Mode};
use std::process::Command;

fn stance() -> [f64; 12] {
    let (hip, knee) = locoref_model::constants::nominal_leg_angles(0.32);
    std::array::from_fn(|j| [0.0, hip, knee][j % 3])
}

#[test]
fn a_go2_log_becomes_a_replay() {
    let dir = locoref_test_support::tempdir::fresh_pid_dir("locoref-go2-replay");
    let log = dir.join("log.csv");
    let mut w = TickLog::create(&log).unwrap();
    let n = 1500; // 3 s at 500 Hz
    for k in 0..n {
        let t = k as f64 * 0.002;
        let walking = t >= 1.0;
        let row = LogRow {
            t,
            mode: if k == n - 1 {
                Mode::Passive
            } else if walking {
                Mode::Walk
            } else {
                Mode::Stand
            },
            cause: if k == n - 1 {
                Cause::Tilt
            } else {
                Cause::Operator
            },
            arrival: "valid",
            sent: true,
            tick: k as u32 + 1,
            q: stance(),
            est_pos: [if walking { 0.8 * (t - 1.0) } else { 0.0 }, 0.0, 0.32],
            est_vel: [if walking { 0.8 } else { 0.0 }, 0.0, 0.0],
            command: [0.8, 0.0, 0.0],
            ..LogRow::default()
        };
        w.write(&row).unwrap();
    }
    w.finish().unwrap();
    let html = dir.join("replay.html");
    let traj = dir.join("traj.json");
    let out = Command::new(env!("CARGO_BIN_EXE_locoref"))
        .args(["replay", "--go2-log"])
        .arg(&log)
        .arg("--out")
        .arg(&html)
        .arg("--trajectory")
        .arg(&traj)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("safety damping") && stdout.contains("tilt"),
        "{stdout}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&traj).unwrap()).unwrap();
    let meta = &v["meta"];
    // one frame per 10 ms (0 .. 2.99 s), then the last tick (2.998 s)
    assert_eq!(meta["frames"], 301, "frames");
    let cols: Vec<&str> = v["columns"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    let col = |name: &str| cols.iter().position(|c| *c == name);
    let rows = v["rows"].as_array().unwrap();
    let at = |row: usize, name: &str| rows[row][col(name).unwrap()].as_f64().unwrap();
    // the base follows the estimate while walking (0.8 m/s from 1 s; held before)
    let x_end = at(rows.len() - 2, "base_x_w");
    assert!((x_end - 0.8 * 1.99).abs() < 1e-3, "base x {x_end}");
    assert_eq!(at(50, "base_x_w"), 0.0);
    // the feet stand on the floor, the base at the stance height above them
    for leg in ["FR", "FL", "HR", "HL"] {
        let z = at(100, &format!("foot_{leg}_z_w"));
        assert!((z - 0.022).abs() < 1e-3, "{leg} foot z {z}");
    }
    let zb = at(100, "base_z_w");
    assert!((zb - 0.32).abs() < 0.01, "base z {zb}");
    assert_eq!(meta["survived"], false);
    assert_eq!(meta["fall"]["reason"], "tilt");
    let text = std::fs::read_to_string(&html).unwrap();
    assert!(text.contains("locoref go2 log"));
    let bad = dir.join("bad.csv");
    std::fs::write(&bad, "not,a,log\n").unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_locoref"))
        .args(["replay", "--go2-log"])
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("bad.csv"));
}
