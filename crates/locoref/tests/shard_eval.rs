//! `locoref eval --shard K/N` and `--merge`: a sharded grid equals the single-process grid.

use locoref_test_support::tempdir::unique_dir;
use std::path::Path;
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_locoref");

mod common;
use common::{json, ok_eval as ok};

/// The merged cell caches of an eval folder, name → bytes.
fn cells(out: &Path) -> Vec<(String, Vec<u8>)> {
    common::cache_cells(&out.join("cache"))
}

/// `locoref eval` of the backbone on the quick grid with 2 episodes per cell.
fn eval(out: &Path, extra: &[&str]) -> Output {
    Command::new(BIN)
        .args(["eval", "--controller", "backbone", "--grid", "quick"])
        .args(["--episodes", "2", "--nominal", "1", "--threads", "1"])
        .arg("--out")
        .arg(out)
        .args(extra)
        .output()
        .unwrap()
}

#[test]
fn sharded_grid_in_one_folder_and_merged_from_several_equal_the_single_run() {
    let d = unique_dir("locoref-shard-cli");
    let single = d.join("single");
    ok(eval(&single, &[]));
    let results = std::fs::read(single.join("results.json")).unwrap();

    // three shards, separate processes, one shared folder, repeated until none waits
    let shared = d.join("shared");
    let mut rounds = 0;
    loop {
        rounds += 1;
        assert!(rounds <= 12, "the shards did not finish");
        let mut complete = true;
        for k in 0..3 {
            let st = d.join(format!("shard{k}.json"));
            let log = ok(eval(
                &shared,
                &["--shard", &format!("{k}/3"), "--json", st.to_str().unwrap()],
            ));
            let v = json(&st);
            assert_eq!(v["shard"], format!("{k}/3"));
            if v["complete"] != true {
                complete = false;
                assert!(log.contains("wait for the"), "{log}");
                assert!(!v["waiting_cells"].as_array().unwrap().is_empty());
            }
        }
        assert!(
            !shared.join("results.json").exists(),
            "a shard writes no report"
        );
        if complete {
            break;
        }
    }
    ok(eval(&shared, &[]));
    assert_eq!(std::fs::read(shared.join("results.json")).unwrap(), results);
    assert_eq!(cells(&shared), cells(&single));

    // two shards in their own folders (no shared filesystem), merged into a third
    let (a, b, c) = (d.join("a"), d.join("b"), d.join("c"));
    ok(eval(&a, &["--shard", "0/2"]));
    ok(eval(&b, &["--shard", "1/2"]));
    let log = ok(eval(
        &c,
        &["--merge", a.to_str().unwrap(), b.to_str().unwrap()],
    ));
    assert!(log.contains("merged"), "{log}");
    assert_eq!(std::fs::read(c.join("results.json")).unwrap(), results);
    assert_eq!(cells(&c), cells(&single));
    std::fs::remove_dir_all(&d).unwrap();
}

/// Shard 0 of 8 of a one-episode quick grid into `out`.
fn one_share(out: &Path, controller: &[&str]) {
    let o = Command::new(BIN)
        .arg("eval")
        .args(controller)
        .args(["--grid", "quick", "--episodes", "1", "--no-extension"])
        .args([
            "--nominal",
            "0",
            "--threads",
            "1",
            "--shard",
            "0/8",
            "--out",
        ])
        .arg(out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn bad_shards_and_foreign_merges_are_refused_naming_them() {
    let d = unique_dir("locoref-shard-errors");
    let o = eval(&d.join("x"), &["--shard", "3/3"]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--shard") && e.contains("3/3"), "{e}");

    // a folder of another controller is not merged
    let other = d.join("mpc");
    one_share(&other, &["--controller", "mpc"]);
    let o = eval(&d.join("y"), &["--merge", other.to_str().unwrap()]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("holds no cells") && e.contains("backbone"),
        "{e}"
    );
    // the same instance name with another configuration is refused too
    one_share(
        &d.join("noiseless"),
        &[
            "--controller",
            "backbone",
            "--set",
            "env.noise.enabled=false",
        ],
    );
    let o = eval(
        &d.join("z"),
        &["--merge", d.join("noiseless").to_str().unwrap()],
    );
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("another controller or configuration"), "{e}");
    std::fs::remove_dir_all(&d).unwrap();
}
