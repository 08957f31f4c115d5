//! `locoref replay`: evaluation episodes are rerun exactly, a policy's action is recorded, the
//! files stay small, and the page plays in a real browser (headless Chromium, when installed).

use locoref_test_support::tempdir::fresh_pid_dir;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

mod common;
use common::ok;

const BIN: &str = env!("CARGO_BIN_EXE_locoref");

fn locoref(dir: &Path, args: &[&str]) -> Output {
    Command::new(BIN)
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn fails_with(out: &Output, says: &str) {
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "expected a failure saying {says}");
    assert!(e.contains(says), "expected '{says}' in: {e}");
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap()).unwrap()
}

#[test]
fn replay_reruns_evaluation_episodes_exactly() {
    let dir = fresh_pid_dir("locoref-replay-eval");
    ok(&locoref(
        &dir,
        &[
            "eval",
            "--controller",
            "mpc",
            "--grid",
            "quick",
            "--episodes",
            "2",
            "--no-extension",
            "--nominal",
            "0",
            "--threads",
            "2",
            "--out",
            "res",
        ],
    ));
    assert!(dir.join("res/eval-setup.json").is_file());
    let results = json(&dir.join("res/results.json"));
    let inst = &results["instances"][0];
    // every episode of two cells, a survival and falls among them, against the cache
    let mut replayed = 0;
    for cell in inst["cells"].as_array().unwrap() {
        let (d, m) = (
            cell["direction"].as_str().unwrap(),
            cell["magnitude"].as_f64().unwrap(),
        );
        if !(d == "left" && (m == 2.0 || m == 4.0)) {
            continue;
        }
        for ep in cell["outcomes"].as_array().unwrap() {
            let k = ep["index"].as_u64().unwrap().to_string();
            let cell_arg = format!("{d}:{m}");
            let text = ok(&locoref(
                &dir,
                &[
                    "replay",
                    "--from-eval",
                    "res",
                    "--cell",
                    &cell_arg,
                    "--episode",
                    &k,
                    "--out",
                    "ep.html",
                    "--json",
                    "ep.json",
                ],
            ));
            assert!(text.contains("(matches the cache)"), "{text}");
            let v = json(&dir.join("ep.json"));
            assert_eq!(v["matches_cache"], true);
            assert_eq!(v["cached"]["survived"], ep["survived"]);
            assert_eq!(v["replayed"]["survived"], ep["survived"]);
            assert_eq!(v["replayed"]["fall_reason"], ep["fall_reason"]);
            assert_eq!(v["replayed"]["fall_time"], ep["fall_time"]);
            assert_eq!(v["seed"], ep["seed"]);
            // the fall tick lies in the last policy step the cache counts; the frames run
            // at 100 Hz from 0 to it
            if let Some(tf) = ep["fall_time"].as_f64() {
                let tick = v["fall_tick_time"].as_f64().unwrap();
                assert!(
                    tick <= tf + 1e-9 && tick > tf - 0.01 - 1e-9,
                    "tick {tick}, fall {tf}"
                );
                let between = ((tick / 0.01) - (tick / 0.01).round()).abs() > 1e-6;
                let frames = (tick / 0.01 + 1e-6).floor() as u64 + 1 + u64::from(between);
                assert_eq!(v["frames"], frames, "{v}");
            }
            replayed += 1;
        }
    }
    assert_eq!(replayed, 4);
    // the first failure of every cell into a folder, with an index
    ok(&locoref(
        &dir,
        &[
            "replay",
            "--from-eval",
            "res",
            "--failures",
            "1",
            "--out",
            "fails",
        ],
    ));
    let index = json(&dir.join("fails/index.json"));
    let failing_cells = inst["cells"]
        .as_array()
        .unwrap()
        .iter()
        .chain(
            inst["undisturbed"]
                .as_object()
                .map(|_| &inst["undisturbed"]),
        )
        .filter(|c| c["survived"].as_u64() < c["episodes"].as_u64())
        .count();
    let rows = index["replays"].as_array().unwrap();
    assert_eq!(rows.len(), failing_cells);
    for r in rows {
        assert_eq!(r["matches_cache"], true);
        assert!(dir
            .join("fails")
            .join(r["file"].as_str().unwrap())
            .is_file());
    }
    // bad input names what is wrong
    let replay = |extra: &[&str]| {
        let mut a = vec!["replay", "--from-eval", "res"];
        a.extend_from_slice(extra);
        locoref(&dir, &a)
    };
    fails_with(
        &replay(&["--cell", "left:9", "--episode", "0"]),
        "has no cell left 9.000 m/s",
    );
    fails_with(
        &replay(&["--cell", "left:2", "--episode", "2"]),
        "out of range",
    );
    fails_with(
        &replay(&["--cell", "sideways:2", "--episode", "0"]),
        "unknown direction",
    );
    fails_with(&replay(&["--cell", "left:2"]), "--episode");
    fails_with(
        &replay(&[
            "--cell",
            "left:2",
            "--episode",
            "0",
            "--controller",
            "backbone",
        ]),
        "is not the one",
    );
    fails_with(
        &replay(&["--instance", "seed7", "--cell", "left:2", "--episode", "0"]),
        "--instance: seed7",
    );
    fails_with(
        &locoref(
            &dir,
            &[
                "replay",
                "--from-eval",
                "missing",
                "--cell",
                "left:2",
                "--episode",
                "0",
            ],
        ),
        "no such results folder",
    );
    fails_with(
        &locoref(&dir, &["replay", "--trajectory", "x.txt"]),
        ".json or .csv",
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A linear policy whose mean action is `bias` on every channel.
fn write_policy(path: &Path, bias: f32) {
    use locoref_env::action::ACTION_DIM;
    use locoref_env::env::OBS_DIM;
    let mut actor_params = vec![0.0f32; OBS_DIM * ACTION_DIM];
    actor_params.extend_from_slice(&[bias; ACTION_DIM]);
    locoref_rl::Checkpoint {
        actor_sizes: vec![OBS_DIM, ACTION_DIM],
        critic_sizes: vec![OBS_DIM, 1],
        actor_params,
        critic_params: vec![0.0; OBS_DIM + 1],
        log_std: vec![0.3f32.ln(); ACTION_DIM],
        normalizer: locoref_rl::RunningMeanStd::new(OBS_DIM, 10.0),
        metadata: serde_json::json!({"transitions": 1000}),
        extra: Default::default(),
        activation: Default::default(),
        action_bound: 1.0,
    }
    .save(path)
    .unwrap();
}

#[test]
fn replay_of_a_policy_records_its_action_and_a_10_s_file_is_under_2_mb() {
    let dir = fresh_pid_dir("locoref-replay-policy");
    write_policy(&dir.join("p.safetensors"), 0.02);
    let text = ok(&locoref(
        &dir,
        &[
            "replay",
            "--controller",
            "policy:p.safetensors",
            "--duration",
            "10",
            "--push",
            "0,0.5,0",
            "--out",
            "p.html",
            "--trajectory",
            "p.csv",
            "--json",
            "p.json",
        ],
    ));
    assert!(text.contains("wrote p.html"), "{text}");
    let v = json(&dir.join("p.json"));
    assert_eq!(v["survived"], true, "{v}");
    assert_eq!(v["frames"], 1001);
    let size = std::fs::metadata(dir.join("p.html")).unwrap().len();
    eprintln!("10 s policy replay: {size} bytes");
    assert!(size <= 2_000_000, "{size} bytes");
    assert_eq!(v["replay_bytes"], size);
    let csv = std::fs::read_to_string(dir.join("p.csv")).unwrap();
    let header = csv.lines().find(|l| !l.starts_with('#')).unwrap();
    let names: Vec<&str> = header.split(',').collect();
    assert_eq!(
        names.iter().filter(|n| n.starts_with("action_")).count(),
        25
    );
    // the clipped action the environment applied: the bias on every channel
    let row: Vec<&str> = csv
        .lines()
        .filter(|l| !l.starts_with('#'))
        .nth(500)
        .unwrap()
        .split(',')
        .collect();
    let a0 = names.iter().position(|n| *n == "action_00").unwrap();
    assert!(
        (row[a0].parse::<f64>().unwrap() - 0.02).abs() < 1e-6,
        "{}",
        row[a0]
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Chromium from $LOCOREF_CHROMIUM or the PATH.
fn chromium() -> Option<PathBuf> {
    if let Some(p) = std::env::var_os("LOCOREF_CHROMIUM") {
        return Some(PathBuf::from(p));
    }
    let path = std::env::var_os("PATH")?;
    ["chromium", "chromium-browser", "google-chrome"]
        .iter()
        .flat_map(|n| std::env::split_paths(&path).map(move |d| d.join(n)))
        .find(|p| p.is_file())
}

/// Chromium for the browser test `test`, or `None` after saying it is skipped (a failure
/// with LOCOREF_REQUIRE_CHROMIUM set, as in CI).
fn browser(test: &str) -> Option<PathBuf> {
    let found = chromium();
    if found.is_none() {
        if std::env::var_os("LOCOREF_REQUIRE_CHROMIUM").is_some() {
            panic!("LOCOREF_REQUIRE_CHROMIUM is set but no Chromium was found");
        }
        eprintln!(
            "SKIPPED {test}: no Chromium found (install the Debian package `chromium` or set \
             LOCOREF_CHROMIUM=/path/to/chromium)"
        );
    }
    found
}

/// Opens `html?selftest` in headless Chromium and returns the page's self-test report.
fn selftest(chrome: &Path, html: &Path, profile: &Path) -> serde_json::Value {
    let url = format!("file://{}?selftest", html.canonicalize().unwrap().display());
    let mut child = Command::new(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--enable-unsafe-swiftshader",
            "--use-angle=swiftshader",
            "--no-first-run",
            "--window-size=1280,800",
            "--virtual-time-budget=30000",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg("--dump-dom")
        .arg(&url)
        // the dump (about 1 MB) goes to files: a full pipe would stall the browser
        .stdout(std::fs::File::create(profile.with_extension("dom")).unwrap())
        .stderr(std::fs::File::create(profile.with_extension("err")).unwrap())
        .spawn()
        .unwrap();
    let start = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if start.elapsed() > Duration::from_secs(180) {
            child.kill().ok();
            panic!("Chromium did not finish within 180 s on {url}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let dom = std::fs::read_to_string(profile.with_extension("dom")).unwrap();
    let stderr = std::fs::read_to_string(profile.with_extension("err")).unwrap_or_default();
    let start = dom.find("<pre id=\"selftest-result\">").unwrap_or_else(|| {
        panic!(
            "no self-test result in the page ({url}); errors shown: {}\nstderr: {}",
            dom.split("<pre id=\"replay-errors\"")
                .nth(1)
                .unwrap_or("?")
                .chars()
                .take(2000)
                .collect::<String>(),
            stderr.chars().take(2000).collect::<String>()
        )
    }) + "<pre id=\"selftest-result\">".len();
    let end = start + dom[start..].find("</pre>").unwrap();
    let text = dom[start..end]
        .replace("&lt;", "<")
        .replace("&gt;", ">")
        .replace("&amp;", "&");
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"))
}

/// The self-test's checks of one page: no errors, a robot on the canvas at 0 and after
/// onset, the push arrow drawn, the timeline seeks and steps, playback advances, and the frame
/// count is the episode's.
fn check_page(r: &serde_json::Value, frames: u64, pushed: bool) {
    assert_eq!(r["errors"], serde_json::json!([]), "{r}");
    assert_eq!(r["frames"], frames, "{r}");
    assert!(r["robot_pixels_t0"].as_u64().unwrap() > 1000, "{r}");
    assert!(r["colours_t0"].as_u64().unwrap() > 10, "{r}");
    if pushed {
        assert!(r["robot_pixels_onset"].as_u64().unwrap() > 1000, "{r}");
        assert_eq!(r["push_arrow_visible"], true, "{r}");
        assert!(r["push_arrow_pixels"].as_u64().unwrap() > 50, "{r}");
    }
    let s = &r["seek"];
    assert_eq!(s["time"], s["requested"], "{r}");
    assert_eq!(s["frame"].as_u64().unwrap(), frames / 2, "{r}");
    assert!(
        (s["base_x_shown"].as_f64().unwrap() - s["base_x_expected"].as_f64().unwrap()).abs() < 1e-9
    );
    assert!(
        s["clock"]
            .as_str()
            .unwrap()
            .contains(&format!("frame {}/{frames}", frames / 2 + 1)),
        "{r}"
    );
    assert_eq!(r["step_next"]["to"], r["step_next"]["expected"], "{r}");
    assert_eq!(r["step_prev"]["to"], r["step_prev"]["expected"], "{r}");
    let play = &r["play"];
    assert!(
        (play["time"].as_f64().unwrap() - play["expected"].as_f64().unwrap()).abs() < 1e-6,
        "{r}"
    );
}

#[test]
fn replay_plays_in_headless_chromium() {
    let Some(chrome) = browser("replay_plays_in_headless_chromium") else {
        return;
    };
    let dir = fresh_pid_dir("locoref-replay-browser");
    write_policy(&dir.join("p.safetensors"), 0.0);
    let cases: [(&str, &[&str], bool); 3] = [
        (
            "backbone",
            &[
                "--controller",
                "backbone",
                "--duration",
                "3",
                "--push",
                "0,2.5,0",
            ],
            true,
        ),
        (
            "mpc_fall",
            &[
                "--controller",
                "mpc",
                "--duration",
                "3",
                "--push",
                "0,2.5,0",
            ],
            true,
        ),
        (
            "policy",
            &["--controller", "policy:p.safetensors", "--duration", "2"],
            false,
        ),
    ];
    for (name, args, pushed) in cases {
        let html = format!("{name}.html");
        let js = format!("{name}.json");
        let mut a = vec!["replay", "--out", &html, "--json", &js];
        a.extend_from_slice(args);
        ok(&locoref(&dir, &a));
        let v = json(&dir.join(&js));
        let frames = v["frames"].as_u64().unwrap();
        // the frame count of the episode: 100 Hz from 0, plus the fall tick if between frames
        let t = v["time"].as_f64().unwrap();
        let grid = (t / 0.01 + 1e-6).floor() as u64 + 1;
        let between = ((t / 0.01) - (t / 0.01).round()).abs() > 1e-6;
        assert_eq!(frames, grid + u64::from(between), "{name}: {v}");
        let r = selftest(
            &chrome,
            &dir.join(&html),
            &dir.join(format!("profile-{name}")),
        );
        eprintln!("{name}: {r}");
        check_page(&r, frames, pushed);
        assert_eq!(r["overlays"]["action"], name == "policy", "{r}");
        // the fall is marked with its criterion
        let banner = r["banner_at_end"].as_str().unwrap();
        if name == "mpc_fall" {
            assert_eq!(v["survived"], false);
            assert!(banner.starts_with("FELL at 1.452 s: |roll| >"), "{r}");
        } else {
            assert!(!banner.contains("FELL"), "{r}");
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// Names that would be markup if the page inserted them as HTML; each handler marks the body.
const PAYLOADS: [&str; 4] = [
    "<img src=x onerror=document.body.setAttribute('data-pwned','img')>",
    "<u style=font-size:40px;color:red>INJECTED</u>",
    "</script><script>document.body.setAttribute('data-pwned','script')</script>",
    "\"'><svg onload=document.body.setAttribute('data-pwned','svg')>",
];

/// The payloads joined into one name, and the same as path components (a `/` separates
/// folders, so `</script>` spans two of them).
fn payload_path(root: &Path) -> PathBuf {
    PAYLOADS
        .concat()
        .split('/')
        .fold(root.to_path_buf(), |p, c| p.join(c))
}

/// The page opened in Chromium: its self-test, and the body tag of the DOM afterwards.
fn page(chrome: &Path, html: &Path, profile: &Path) -> (serde_json::Value, String) {
    let r = selftest(chrome, html, profile);
    let dom = std::fs::read_to_string(profile.with_extension("dom")).unwrap();
    let body = dom
        .split("<body")
        .nth(1)
        .and_then(|b| b.split('>').next())
        .unwrap_or("")
        .to_string();
    (r, body)
}

#[test]
fn names_from_the_data_reach_the_replay_page_as_text() {
    let Some(chrome) = browser("names_from_the_data_reach_the_replay_page_as_text") else {
        return;
    };
    let dir = fresh_pid_dir("locoref-replay-names");
    // a plain page: how many scripts a replay has
    ok(&locoref(
        &dir,
        &["replay", "--duration", "0.5", "--out", "plain.html"],
    ));
    let (plain, _) = page(&chrome, &dir.join("plain.html"), &dir.join("profile-plain"));
    let scripts = plain["injected"]["scripts"].clone();
    // a policy whose path carries every payload
    let policy = payload_path(&dir.join("runs")).join("p.safetensors");
    std::fs::create_dir_all(policy.parent().unwrap()).unwrap();
    write_policy(&policy, 0.0);
    let controller = format!("policy:{}", policy.display());
    ok(&locoref(
        &dir,
        &[
            "replay",
            "--controller",
            &controller,
            "--duration",
            "0.5",
            "--out",
            "policy.html",
        ],
    ));
    // an evaluation whose set and instance names carry them
    let name = PAYLOADS[1].to_string() + PAYLOADS[3];
    let instance = PAYLOADS[0].to_string() + PAYLOADS[2];
    ok(&locoref(
        &dir,
        &[
            "eval",
            "--grid",
            "quick",
            "--episodes",
            "1",
            "--no-extension",
            "--nominal",
            "0",
            "--threads",
            "2",
            "--out",
            "ev",
            "--name",
            &name,
            "--instance",
            &instance,
        ],
    ));
    let md = std::fs::read_to_string(dir.join("ev/report.md")).unwrap();
    assert!(!md.contains("<img") && !md.contains("<svg"), "{md}");
    ok(&locoref(
        &dir,
        &[
            "replay",
            "--from-eval",
            "ev",
            "--instance",
            &instance,
            "--cell",
            "left:1",
            "--episode",
            "0",
            "--out",
            "eval.html",
        ],
    ));
    for (html, shown) in [
        ("policy.html", vec![PAYLOADS.concat()]),
        ("eval.html", vec![name.clone(), instance.clone()]),
    ] {
        let (r, body) = page(
            &chrome,
            &dir.join(html),
            &dir.join(format!("profile-{html}")),
        );
        assert_eq!(r["errors"], serde_json::json!([]), "{html}: {r}");
        assert!(
            !body.contains("data-pwned"),
            "{html}: a handler ran: <body{body}>"
        );
        assert_eq!(r["injected"]["elements"], 0, "{html}: {r}");
        assert_eq!(r["injected"]["scripts"], scripts, "{html}: {r}");
        let tags = r["header"]["tags"].as_array().unwrap();
        assert!(
            tags.iter()
                .all(|t| ["b", "sub", "span"].contains(&t.as_str().unwrap())),
            "{html}: {r}"
        );
        let text = r["header"]["text"].as_str().unwrap();
        for s in shown {
            assert!(
                text.contains(&s),
                "{html}: the header does not show {s:?} literally: {text}"
            );
        }
    }
    std::fs::remove_dir_all(&dir).ok();
}
