//! The documentation against the binary: the README stays a front door (at most 10 kB), every
//! `locoref` command in the shell examples of the README, `docs/cli.md` and the other guides
//! (`CHECKED_PAGES`) names a subcommand and flags that its `--help` lists, and every command of
//! the README is run: here (`readme_commands_run`, in the README's order, in one folder), or by
//! a named test or CI.

mod common;
use common::ok_as as ok;
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_locoref");

/// The README's size limit in bytes.
const README_MAX_BYTES: u64 = 10 * 1024;

/// The pages whose shell examples are checked against `--help`: the README, the manual, and the
/// other guides with command examples (a results page records the command of its day instead).
const CHECKED_PAGES: &[&str] = &[
    "README.md",
    "docs/cli.md",
    "docs/replay.md",
    "docs/cluster.md",
    "docs/jointspace.md",
    "docs/deploy.md",
    "docs/go2.md",
];

/// How `locoref train` commands of the README are run here: the README shows real sizes
/// (`configs/short.toml` is 2.1 M transitions), so the test appends these overrides, which
/// shrink the run to four 256-transition iterations of one epoch (the options and the run
/// folder's layout are the same; only the size changes). Every other README command runs
/// exactly as written, so it must be short (at most `COMMAND_LIMIT`): a grid with
/// `--grid quick --episodes 1 --no-extension --nominal 0`, a replay of a few seconds.
const SMALL_TRAIN: &[&str] = &[
    "--set",
    "train.total_transitions=1024",
    "--set",
    "train.envs=8",
    "--set",
    "train.rollout_steps=32",
    "--set",
    "train.minibatch=128",
    "--set",
    "train.epochs=1",
    "--set",
    "train.checkpoint_every=1",
];

/// A guard against a hung command, not a speed check (speed is measured by `locoref bench`):
/// the README's commands take seconds on a quiet machine, minutes on a loaded CI runner.
const COMMAND_LIMIT: Duration = Duration::from_secs(900);

/// README `locoref` commands too slow to run here, each with the test that runs it:
/// (the command exactly as the README writes it, test file under `crates/*/tests/`, test
/// function). None at present: every README command runs in `readme_commands_run`.
const RUN_ELSEWHERE: &[(&str, &str, &str)] = &[];

/// README commands that are not `locoref` calls, with the file that runs them and the line of
/// that file that does.
const RUN_BY_CI: &[(&str, &str, &str)] = &[
    // `.ci/run` ends with the suite; test.sh runs setup-mujoco.sh and the workspace tests
    ("bash scripts/test.sh", ".ci/run", "bash scripts/test.sh"),
];

/// README commands that are a script around one `locoref` call: (the command, the script, the
/// call it must still make, test file, the test function that makes the same call).
/// `scripts/demo.sh` runs `locoref demo` with the default push of 0.5 m/s, which
/// `demo_applies_the_push_it_is_given_and_refuses_a_bad_one` runs (`demo --push 0.5`).
const SCRIPT_AROUND: &[(&str, &str, &str, &str, &str)] = &[(
    "bash scripts/demo.sh",
    "scripts/demo.sh",
    "cargo run --release --locked -p locoref -- demo \"$@\"",
    "run_policy.rs",
    "demo_applies_the_push_it_is_given_and_refuses_a_bad_one",
)];

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .canonicalize()
        .unwrap()
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

/// One command line of a page's code blocks.
#[derive(Debug, Clone)]
struct Cmd {
    /// `file:line` of its first line.
    at: String,
    /// The words, after quote removal, of one command of the line (`;`, `&&`, `||` and `|`
    /// separate commands).
    words: Vec<String>,
}

impl Cmd {
    fn text(&self) -> String {
        self.words.join(" ")
    }

    /// A `locoref` call: the program is `locoref` or a path ending in `/locoref`.
    fn is_locoref(&self) -> bool {
        self.words
            .first()
            .is_some_and(|w| w == "locoref" || w.ends_with("/locoref"))
    }
}

/// The commands in the code blocks of a Markdown page, in order. In a block marked `sh`,
/// `bash`, `shell` or `console` every line is a command (a `$ ` prompt is dropped); in an
/// unmarked or `text` block, only the lines with a `$ ` prompt are (the others are the
/// output); blocks in other languages (python, rust, toml, ...) are skipped. A trailing `\`
/// continues a line; `#` starts a comment.
fn commands(name: &str, page: &str) -> Vec<Cmd> {
    let mut out = Vec::new();
    let mut block: Option<bool> = None; // Some(all lines are commands)
    let mut skip = false;
    let mut pending: Option<(usize, String)> = None;
    for (i, raw) in page.lines().enumerate() {
        let line = raw.trim_start();
        if let Some(lang) = line.strip_prefix("```") {
            if block.is_some() || skip {
                block = None;
                skip = false;
            } else {
                match lang.trim() {
                    "sh" | "bash" | "shell" | "console" => block = Some(true),
                    "" | "text" => block = Some(false),
                    _ => skip = true,
                }
            }
            pending = None;
            continue;
        }
        let Some(all) = block else { continue };
        let (start, mut text) = match pending.take() {
            Some((start, before)) => (start, before + " " + line),
            None => match line.strip_prefix("$ ") {
                Some(rest) => (i + 1, rest.to_string()),
                None if all => (i + 1, line.to_string()),
                None => continue,
            },
        };
        if let Some(cut) = text.strip_suffix('\\') {
            text = cut.to_string();
            pending = Some((start, text));
            continue;
        }
        for words in split_shell(&text) {
            out.push(Cmd {
                at: format!("{name}:{start}"),
                words,
            });
        }
    }
    out
}

/// Splits a shell line into commands of words: quotes removed, `#` comments dropped,
/// separated at `;`, `&&`, `||`, `|` and `&`; a redirection ends a command's words.
fn split_shell(line: &str) -> Vec<Vec<String>> {
    let mut commands = vec![Vec::new()];
    let mut word = String::new();
    let mut in_word = false;
    let mut redirected = false;
    let mut chars = line.chars().peekable();
    let end_word = |word: &mut String, in_word: &mut bool, cmds: &mut Vec<Vec<String>>, r: bool| {
        if *in_word && !r {
            cmds.last_mut().unwrap().push(std::mem::take(word));
        }
        word.clear();
        *in_word = false;
    };
    while let Some(c) = chars.next() {
        match c {
            '\'' | '"' => {
                in_word = true;
                for q in chars.by_ref() {
                    if q == c {
                        break;
                    }
                    word.push(q);
                }
            }
            '\\' => {
                in_word = true;
                if let Some(n) = chars.next() {
                    word.push(n);
                }
            }
            ' ' | '\t' => end_word(&mut word, &mut in_word, &mut commands, redirected),
            '#' if !in_word => break,
            ';' | '&' | '|' => {
                end_word(&mut word, &mut in_word, &mut commands, redirected);
                if chars.peek() == Some(&c) {
                    chars.next();
                }
                commands.push(Vec::new());
                redirected = false;
            }
            '>' | '<' => {
                // `2>` is a redirection too: drop the digits gathered so far
                if word.chars().all(|d| d.is_ascii_digit()) {
                    word.clear();
                    in_word = false;
                }
                end_word(&mut word, &mut in_word, &mut commands, redirected);
                redirected = true;
                // `>&2`, `2>&1`: the `&` belongs to the redirection
                if chars.peek() == Some(&'&') {
                    chars.next();
                }
            }
            _ => {
                in_word = true;
                word.push(c);
            }
        }
    }
    end_word(&mut word, &mut in_word, &mut commands, redirected);
    commands.retain(|c| !c.is_empty());
    commands
}

/// The options a `--help` text lists: the `-x` and `--long` at the start of its option lines.
fn help_flags(help: &str) -> Vec<String> {
    let mut flags = vec!["--help".to_string(), "-h".to_string()];
    for line in help.lines().map(str::trim_start) {
        if !line.starts_with('-') {
            continue;
        }
        for token in line.split_whitespace() {
            let t = token.trim_end_matches(',');
            if !(t.starts_with('-') || t.starts_with('<') || t.starts_with('[')) {
                break;
            }
            if t.starts_with('-') {
                flags.push(t.split(['=', '[', '<']).next().unwrap().to_string());
            }
        }
    }
    flags
}

/// The subcommands a `--help` text lists under `Commands:`.
fn help_subcommands(help: &str) -> Vec<String> {
    let mut subs = Vec::new();
    let mut inside = false;
    for line in help.lines() {
        if line.trim_end() == "Commands:" {
            inside = true;
        } else if inside {
            match line.strip_prefix("  ") {
                Some(rest) if !rest.starts_with(' ') => {
                    subs.push(rest.split_whitespace().next().unwrap_or("").to_string());
                }
                Some(_) => {}
                None => inside = false,
            }
        }
    }
    subs.retain(|s| !s.is_empty() && s != "help");
    subs
}

/// `--help` texts by subcommand path, or the error each printed.
type HelpCache = HashMap<Vec<String>, Result<String, String>>;

/// `--help` of the binary's subcommand path (cached), or the error it printed.
fn help(cache: &mut HelpCache, path: &[String]) -> Result<String, String> {
    cache
        .entry(path.to_vec())
        .or_insert_with(|| {
            let out = Command::new(BIN).args(path).arg("--help").output().unwrap();
            let text = String::from_utf8_lossy(&out.stdout).into_owned();
            if out.status.success() {
                Ok(text)
            } else {
                Err(String::from_utf8_lossy(&out.stderr).into_owned())
            }
        })
        .clone()
}

/// A word that is an option, not a value (`-0.2` and `-0.5,0,0` are values).
fn is_flag(word: &str) -> bool {
    let w = word.trim_start_matches('[');
    w.len() > 1
        && w.starts_with('-')
        && !w[1..].starts_with(|c: char| c.is_ascii_digit() || c == '.')
}

/// What is wrong with a `locoref` command against the binary's `--help`, if anything.
fn check_against_help(cache: &mut HelpCache, cmd: &Cmd) -> Option<String> {
    let words = &cmd.words[1..];
    // the subcommand path: words naming subcommands that the previous level lists
    let mut path: Vec<String> = Vec::new();
    let mut text = help(cache, &path).expect("locoref --help");
    for w in words {
        let subs = help_subcommands(&text);
        if subs.is_empty() {
            break;
        }
        if is_flag(w) {
            break;
        }
        if !subs.contains(w) {
            return Some(format!(
                "{}: `{}`: `{w}` is not a subcommand of `locoref {}` (it has {})",
                cmd.at,
                cmd.text(),
                path.join(" "),
                subs.join(", ")
            ));
        }
        path.push(w.clone());
        text = match help(cache, &path) {
            Ok(t) => t,
            Err(e) => {
                return Some(format!(
                    "{}: `locoref {} --help` fails: {e}",
                    cmd.at,
                    path.join(" ")
                ))
            }
        };
    }
    let known = help_flags(&text);
    let mut bad = Vec::new();
    for w in &words[path.len()..] {
        if w == "--" {
            break;
        }
        if is_flag(w) {
            let flag = w.trim_start_matches('[').split('=').next().unwrap();
            let flag = flag.trim_end_matches(']');
            if !known.iter().any(|k| k == flag) {
                bad.push(flag.to_string());
            }
        }
    }
    (!bad.is_empty()).then(|| {
        format!(
            "{}: `{}`: `locoref {} --help` does not list {}",
            cmd.at,
            cmd.text(),
            path.join(" "),
            bad.join(", ")
        )
    })
}

/// Whether a test function of that name exists in that file of some `crates/*/tests/`.
fn test_exists(file: &str, function: &str) -> bool {
    let crates = root().join("crates");
    std::fs::read_dir(&crates)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter_map(|e| std::fs::read_to_string(e.path().join("tests").join(file)).ok())
        .any(|src| src.contains(&format!("fn {function}(")))
}

/// Runs the binary in `dir` with a time limit.
fn run_limited(dir: &Path, args: &[String], what: &str) -> Output {
    let started = Instant::now();
    let mut child = Command::new(BIN)
        .args(args)
        .current_dir(dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // drain stdout on a thread so a chatty command cannot block on a full pipe
    let mut stdout = child.stdout.take().unwrap();
    let mut stderr = child.stderr.take().unwrap();
    let out_thread = std::thread::spawn(move || {
        let mut b = Vec::new();
        std::io::Read::read_to_end(&mut stdout, &mut b).ok();
        b
    });
    let err_thread = std::thread::spawn(move || {
        let mut b = Vec::new();
        std::io::Read::read_to_end(&mut stderr, &mut b).ok();
        b
    });
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > COMMAND_LIMIT {
            child.kill().ok();
            child.wait().ok();
            panic!(
                "{what} ran longer than {COMMAND_LIMIT:?} (hung?): README commands run in this \
                 test; make it smaller or list it in RUN_ELSEWHERE with the test that runs it"
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    eprintln!("{:6.1} s  {what}", started.elapsed().as_secs_f64());
    Output {
        status,
        stdout: out_thread.join().unwrap(),
        stderr: err_thread.join().unwrap(),
    }
}

#[test]
fn readme_is_at_most_10_kb() {
    let bytes = std::fs::metadata(root().join("README.md")).unwrap().len();
    assert!(
        bytes <= README_MAX_BYTES,
        "README.md is {bytes} bytes, over {README_MAX_BYTES}: the subcommand manual belongs \
         in docs/cli.md, the results in docs/results/README.md"
    );
}

#[test]
fn documented_subcommands_and_flags_exist() {
    let mut cache = HashMap::new();
    let mut problems = Vec::new();
    let mut checked = 0;
    for page in CHECKED_PAGES {
        let cmds: Vec<Cmd> = commands(page, &read(page))
            .into_iter()
            .filter(Cmd::is_locoref)
            .collect();
        assert!(!cmds.is_empty(), "{page}: no `locoref` commands found");
        for cmd in &cmds {
            checked += 1;
            problems.extend(check_against_help(&mut cache, cmd));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    eprintln!("{checked} documented commands match the binary's --help");
}

#[test]
fn readme_commands_run() {
    let readme = commands("README.md", &read("README.md"));
    // every README command is accounted for, and every list entry is still in the README
    for cmd in &readme {
        let text = cmd.text();
        let known = cmd.is_locoref()
            || RUN_BY_CI.iter().any(|(c, ..)| *c == text)
            || SCRIPT_AROUND.iter().any(|(c, ..)| *c == text);
        assert!(
            known,
            "{}: `{text}` is neither a `locoref` call nor listed in RUN_BY_CI or SCRIPT_AROUND",
            cmd.at
        );
    }
    let texts: Vec<String> = readme.iter().map(Cmd::text).collect();
    let listed = RUN_ELSEWHERE.iter().map(|(c, ..)| *c);
    let listed = listed.chain(RUN_BY_CI.iter().map(|(c, ..)| *c));
    for c in listed.chain(SCRIPT_AROUND.iter().map(|(c, ..)| *c)) {
        assert!(
            texts.iter().any(|t| t == c),
            "`{c}` is listed in this test but no longer in the README: drop it from the list"
        );
    }
    for (c, file, function) in RUN_ELSEWHERE {
        assert!(
            test_exists(file, function),
            "`{c}` is said to be run by {function} in crates/*/tests/{file}, which does not exist"
        );
    }
    for (c, file, line) in RUN_BY_CI {
        assert!(
            read(file).lines().any(|l| l.trim() == *line),
            "`{c}` is said to be run by {file}, which has no line `{line}`"
        );
    }

    for (c, script, needle, file, function) in SCRIPT_AROUND {
        assert!(
            read(script).contains(needle),
            "`{c}` is taken to run `{needle}`, which {script} no longer has"
        );
        assert!(
            test_exists(file, function),
            "`{c}` is said to be run by {function} in crates/*/tests/{file}, which does not exist"
        );
    }

    // run the rest in one folder, in the README's order (later commands read earlier outputs);
    // the paths the commands read from the repository are linked in
    let dir = std::env::temp_dir().join(format!("locoref-docs-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    for linked in ["configs", "reproduction"] {
        std::os::unix::fs::symlink(root().join(linked), dir.join(linked)).unwrap();
    }
    let started = Instant::now();
    let mut ran = 0;
    for cmd in readme.iter().filter(|c| c.is_locoref()) {
        let text = cmd.text();
        if RUN_ELSEWHERE.iter().any(|(c, ..)| *c == text) {
            continue;
        }
        let mut args = cmd.words[1..].to_vec();
        if args.first().map(String::as_str) == Some("train") {
            args.extend(SMALL_TRAIN.iter().map(|s| s.to_string()));
        }
        let what = format!("{}: `{text}`", cmd.at);
        ok(&what, &run_limited(&dir, &args, &what));
        // what it was told to write is there
        for pair in cmd.words.windows(2).filter(|p| p[0] == "--out") {
            assert!(dir.join(&pair[1]).exists(), "{what} wrote no {}", pair[1]);
        }
        ran += 1;
    }
    assert!(ran > 0, "no README command ran");
    eprintln!(
        "{ran} README commands ran in {:.1} s",
        started.elapsed().as_secs_f64()
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The checks above catch what they are for: a made-up flag or subcommand, flags of the
/// wrong level of a two-level subcommand, and a listed test that does not exist.
#[test]
fn the_checks_reject_what_does_not_exist() {
    let page = "text\n```sh\n$ locoref run --vy -0.2 --push=-0.5,0,0 --seed 0 \\\n    \
                --no-such-flag 1   # comment --also-not\nlocoref frobnicate --x\n```\n\
                ```\n$ locoref bench tick --json t.json && locoref bench tick --envs 8\n\
                locoref demo --not-a-command-this-is-output\n```\n```python\nlocoref --x\n```\n";
    let cmds = commands("page", page);
    let texts: Vec<String> = cmds.iter().map(Cmd::text).collect();
    assert_eq!(
        texts,
        [
            "locoref run --vy -0.2 --push=-0.5,0,0 --seed 0 --no-such-flag 1",
            "locoref frobnicate --x",
            "locoref bench tick --json t.json",
            "locoref bench tick --envs 8",
        ]
    );
    assert_eq!(cmds[0].at, "page:3");
    let mut cache = HashMap::new();
    let verdicts: Vec<Option<String>> = cmds
        .iter()
        .map(|c| check_against_help(&mut cache, c))
        .collect();
    // only the made-up flag: negative values and `--flag=value` are read as such
    let run = verdicts[0].as_deref().unwrap();
    assert!(
        run.ends_with("`locoref run --help` does not list --no-such-flag"),
        "{run}"
    );
    let sub = verdicts[1].as_deref().unwrap();
    assert!(sub.contains("`frobnicate` is not a subcommand"), "{sub}");
    assert_eq!(verdicts[2], None);
    // `--envs` is an option of `bench env`, not of `bench tick`
    let tick = verdicts[3].as_deref().unwrap();
    assert!(
        tick.contains("locoref bench tick --help") && tick.contains("--envs"),
        "{tick}"
    );
    assert!(test_exists(
        "replay.rs",
        "replay_reruns_evaluation_episodes_exactly"
    ));
    assert!(!test_exists("replay.rs", "no_such_test"));
}
