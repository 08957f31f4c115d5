//! `locoref eval` beyond the paper's grid: `--directions`, `--disturbance angular-jump`,
//! `--durations` and `--recovery` — each one command that shards, merges and resumes like the
//! paper's grid, with bad input refused naming the option.

use locoref_test_support::tempdir::unique_dir;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_locoref");

mod common;
use common::{cache_cells as cells, json, ok_eval as ok};

/// `locoref eval` of the backbone on the quick grid, one thread, no nominal trajectories.
fn eval(out: &Path, extra: &[&str]) -> Output {
    Command::new(BIN)
        .args(["eval", "--controller", "backbone", "--grid", "quick"])
        .args(["--nominal", "0", "--threads", "1", "--no-extension"])
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn horizontal_4_runs_exactly_the_paper_cells_forward_left_backward_right() {
    let d = unique_dir("locoref-beyond-h4");
    let (paper, h4) = (d.join("paper"), d.join("h4"));
    ok(eval(&paper, &["--episodes", "2"]));
    ok(eval(
        &h4,
        &["--episodes", "2", "--directions", "horizontal:4"],
    ));
    let p = json(&paper.join("results.json"));
    let h = json(&h4.join("results.json"));
    let names: Vec<&str> = h["instances"][0]["grid"]["directions"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(names, ["forward", "left", "backward", "right"]);
    // every cell of horizontal:4 is the paper run's cell, seeds and outcomes included
    let paper_cells = p["instances"][0]["cells"].as_array().unwrap();
    for c in h["instances"][0]["cells"].as_array().unwrap() {
        let twin = paper_cells
            .iter()
            .find(|pc| pc["direction"] == c["direction"] && pc["magnitude"] == c["magnitude"])
            .unwrap();
        assert_eq!(twin, c);
    }
    // and the cache files are byte-identical
    let pc = cells(&paper.join("cache"));
    for (name, bytes) in cells(&h4.join("cache")) {
        if name.ends_with(".controller.txt") {
            continue;
        }
        let twin = pc
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("{name}"));
        assert_eq!(&twin.1, &bytes, "{name}");
    }
    // `--directions cardinal` is the default, byte for byte
    let card = d.join("cardinal");
    ok(eval(
        &card,
        &["--episodes", "2", "--directions", "cardinal"],
    ));
    assert_eq!(
        std::fs::read(card.join("results.json")).unwrap(),
        std::fs::read(paper.join("results.json")).unwrap()
    );
    std::fs::remove_dir_all(&d).unwrap();
}

/// Shards 0/2 and 1/2 into `out`, repeated until complete, then the report.
fn sharded(out: &Path, extra: &[&str]) {
    for round in 0.. {
        assert!(round < 6, "the shards did not finish");
        let mut complete = true;
        for k in 0..2 {
            let st = out.with_extension(format!("shard{k}.json"));
            let mut args = extra.to_vec();
            let shard = format!("{k}/2");
            args.extend(["--shard", &shard, "--json", st.to_str().unwrap()]);
            ok(eval(out, &args));
            complete &= json(&st)["complete"] == true;
        }
        if complete {
            break;
        }
    }
    ok(eval(out, extra));
}

#[test]
fn rotational_kicks_with_recovery_shard_and_resume_to_the_single_run() {
    let d = unique_dir("locoref-beyond-angular");
    let args = [
        "--disturbance",
        "angular-jump",
        "--directions",
        "1,0,0;0,-1,0",
        "--episodes",
        "2",
        "--recovery",
    ];
    let single = d.join("single");
    let log = ok(eval(&single, &args));
    assert!(log.contains("rad/s"), "{log}");
    let results = std::fs::read(single.join("results.json")).unwrap();
    let v = json(&single.join("results.json"));
    let inst = &v["instances"][0];
    assert_eq!(
        inst["grid"]["magnitudes"],
        serde_json::json!([4.0, 8.0, 12.0, 16.0])
    );
    assert_eq!(inst["grid"]["directions"][0]["name"], "roll_pos");
    assert_eq!(inst["grid"]["directions"][1]["name"], "pitch_neg");
    // survivors carry recovery records, their cells the statistics
    let c = &inst["cells"][0];
    assert_eq!(c["survived"], 2);
    assert!(c["recovery"]["recovery_time"]["median"].as_f64().unwrap() >= 0.0);
    assert!(
        c["outcomes"][0]["recovery"]["peak_lateral"]
            .as_f64()
            .unwrap()
            >= 0.0
    );
    let report = std::fs::read_to_string(single.join("report.md")).unwrap();
    assert!(
        report.contains("## Return to the commanded motion"),
        "{report}"
    );
    assert!(single.join("recovery.png").exists());

    let shards = d.join("shards");
    sharded(&shards, &args);
    assert_eq!(std::fs::read(shards.join("results.json")).unwrap(), results);

    // killed after its first cells, then resumed: the same results
    let resumed = d.join("resumed");
    let mut child = Command::new(BIN)
        .args(["eval", "--controller", "backbone", "--grid", "quick"])
        .args(["--nominal", "0", "--threads", "1", "--no-extension"])
        .arg("--out")
        .arg(&resumed)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let cache = resumed.join("cache");
    let t0 = std::time::Instant::now();
    loop {
        let n = std::fs::read_dir(&cache)
            .map(|r| {
                r.filter(|e| {
                    e.as_ref()
                        .is_ok_and(|e| e.file_name().to_string_lossy().contains("__"))
                })
                .count()
            })
            .unwrap_or(0);
        if n >= 2 || t0.elapsed().as_secs() > 120 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !resumed.join("results.json").exists(),
        "the run finished before it was killed"
    );
    ok(eval(&resumed, &args));
    assert_eq!(
        std::fs::read(resumed.join("results.json")).unwrap(),
        results
    );

    // the recovery cells are another product: a survival-only cache is refused
    let e = eval(
        &single,
        &[
            "--disturbance",
            "angular-jump",
            "--directions",
            "1,0,0;0,-1,0",
            "--episodes",
            "2",
        ],
    );
    assert!(!e.status.success());
    assert!(String::from_utf8_lossy(&e.stderr).contains("another controller or configuration"));
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn a_duration_sweep_is_one_command_that_shards_like_the_grid() {
    let d = unique_dir("locoref-beyond-sweep");
    let args = [
        "--durations",
        "0.01,0.2",
        "--directions",
        "0,1,0",
        "--episodes",
        "1",
    ];
    let single = d.join("single");
    ok(eval(&single, &args));
    let sweep = json(&single.join("sweep.json"));
    let pts = sweep["points"].as_array().unwrap();
    assert_eq!(pts.len(), 2);
    assert_eq!(pts[0]["duration"], 0.01);
    assert_eq!(pts[1]["dir"], "duration-0.200");
    for p in pts {
        assert!(p["c50"][0]["direction"] == "left", "{p}");
    }
    assert!(single.join("c50_duration.png").exists());
    assert!(std::fs::read_to_string(single.join("report.md"))
        .unwrap()
        .contains("Push-duration sweep"));
    // each duration is a complete eval folder with its pulse in its configuration
    let setup = json(&single.join("duration-0.010").join("eval-setup.json"));
    let cfg = &setup["instances"][0]["config"]["env"]["disturbance"];
    assert_eq!(cfg["mode"], "force_pulse");
    assert_eq!(cfg["pulse_duration"], 0.01);

    let shards = d.join("shards");
    sharded(&shards, &args);
    for sub in ["duration-0.010", "duration-0.200"] {
        assert_eq!(
            std::fs::read(shards.join(sub).join("results.json")).unwrap(),
            std::fs::read(single.join(sub).join("results.json")).unwrap(),
            "{sub}"
        );
    }
    assert_eq!(
        std::fs::read(shards.join("sweep.json")).unwrap(),
        std::fs::read(single.join("sweep.json")).unwrap()
    );
    std::fs::remove_dir_all(&d).unwrap();
}

#[test]
fn bad_directions_and_durations_are_refused_naming_the_option() {
    let d = unique_dir("locoref-beyond-errors");
    for (args, option, needle) in [
        (
            vec!["--directions", "sideways"],
            "--directions",
            "three numbers",
        ),
        (vec!["--directions", "0,0,0"], "--directions", "zero"),
        (
            vec!["--directions", "horizontal:0"],
            "--directions",
            "at least 1",
        ),
        (
            vec![
                "--disturbance",
                "angular-jump",
                "--directions",
                "horizontal:8",
            ],
            "--directions",
            "rotational kick",
        ),
        (vec!["--durations", "0.1,-0.2"], "--durations", "-0.2"),
        (vec!["--durations", "0"], "--durations", "positive"),
        (
            vec!["--durations", "0.1", "--disturbance", "angular-jump"],
            "--durations",
            "angular-jump",
        ),
    ] {
        let o = eval(&d.join("x"), &args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(
            err.contains(option) && err.contains(needle),
            "{args:?}: {err}"
        );
    }
    assert!(!d.join("x").join("results.json").exists());
    std::fs::remove_dir_all(&d).ok();
}
