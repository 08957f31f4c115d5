//! The 500 Hz loop of `locoref go2`: polls `rt/lowstate`, validates each LowState, ticks the
//! state machine on every valid reading (or after `tick_timeout` without one), publishes the
//! LowCmd, logs the tick. Ctrl-C (SIGINT) or SIGTERM switches to damping and keeps sending it
//! for `exit_damping` s before returning, so the last command the robot holds is damping.
//! Keys on stdin (one per line) drive a desk test: `s` stand, `w` walk, `d` damp, `l` lie
//! down, `v VX VY YAW` set the command, `q` quit.

use crate::config::Go2Config;
use crate::crc::Crc;
use crate::log::{timing, LogRow, TickLog, Timing};
use crate::machine::{fill_lowcmd, Arrival, Cause, Machine, Mode, Reading, Reject, Request};
use crate::machine::{Validator, Walker};
use crate::msg::LowCmd;
use crate::rpc::Release;
use crate::transport::Transport;
use locoref_control::Command;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

/// Options of one run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// DDS domain (robot 0, simulator 1).
    pub domain: u16,
    /// Network interface (name or address).
    pub interface: String,
    /// Per-tick log file.
    pub log: Option<PathBuf>,
    /// Stop (as on Ctrl-C) after this many seconds.
    pub duration: Option<f64>,
    /// Read keys from stdin.
    pub keys: bool,
    /// Release the sport mode through the motion switcher before anything is sent.
    pub release_sport_mode: bool,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Ticks.
    pub ticks: u64,
    /// Commands sent.
    pub sent: u64,
    /// Valid readings.
    pub valid: u64,
    /// Rejected readings.
    pub rejected: u64,
    /// The mode at the end.
    pub mode: Mode,
    /// Its cause.
    pub cause: Cause,
    /// Every cause that sent the machine to passive by itself, with its time (s).
    pub faults: Vec<(f64, Cause)>,
    /// Loop timing (when logged).
    pub timing: Option<Timing>,
    /// The log written.
    pub log: Option<PathBuf>,
    /// How the release of the sport mode ended, when it was asked for.
    pub sport_mode: Option<Release>,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// A line of stdin.
enum Key {
    Request(Request),
    Command(Command),
    Quit,
}

fn parse_key(line: &str) -> Result<Key, String> {
    let w: Vec<&str> = line.split_whitespace().collect();
    match w.as_slice() {
        ["s"] => Ok(Key::Request(Request::Stand)),
        ["w"] => Ok(Key::Request(Request::Walk)),
        ["d"] => Ok(Key::Request(Request::Damp)),
        ["l"] => Ok(Key::Request(Request::LieDown)),
        ["q"] => Ok(Key::Quit),
        ["v", vx, vy, yaw] => {
            let p = |s: &str| {
                s.parse::<f64>()
                    .ok()
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| format!("not a finite number: {s:?}"))
            };
            Ok(Key::Command(Command {
                vx: p(vx)?,
                vy: p(vy)?,
                yaw_rate: p(yaw)?,
            }))
        }
        _ => Err(format!(
            "unknown key {line:?}: s stand, w walk, d damp, l lie down, v VX VY YAW, q quit"
        )),
    }
}

fn key_reader() -> mpsc::Receiver<Key> {
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let mut line = String::new();
        while {
            line.clear();
            std::io::stdin().read_line(&mut line).unwrap_or(0) > 0
        } {
            if line.trim().is_empty() {
                continue;
            }
            match parse_key(line.trim()) {
                Ok(k) => {
                    if tx.send(k).is_err() {
                        break;
                    }
                }
                Err(e) => eprintln!("locoref go2: {e}"),
            }
        }
    });
    rx
}

fn unix_now() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(f64::NAN, |d| d.as_secs_f64())
}

impl RunSummary {
    /// Nothing done yet, the machine in `mode` for `cause`.
    fn starting(mode: Mode, cause: Cause, sport_mode: Option<Release>) -> Self {
        Self {
            ticks: 0,
            sent: 0,
            valid: 0,
            rejected: 0,
            mode,
            cause,
            faults: Vec::new(),
            timing: None,
            log: None,
            sport_mode,
        }
    }
}

/// One poll's arrivals, in order: each valid reading with the time it was taken and its DDS
/// source time (NaN without one), or why it was rejected.
type Batch = Vec<Result<(Reading, Instant, f64), Reject>>;

/// Replaces `batch` with what one poll of `rt/lowstate` brought, each reading validated.
fn poll_batch(
    transport: &Transport,
    validator: &mut Validator,
    scratch: &mut Reading,
    batch: &mut Batch,
) {
    batch.clear();
    transport.poll(|r| match r.state {
        Ok(s) => batch.push(match validator.check(&s, scratch) {
            Ok(()) => Ok((*scratch, Instant::now(), r.source_time.unwrap_or(f64::NAN))),
            Err(e) => Err(e),
        }),
        Err(_) => batch.push(Err(Reject::Malformed)),
    });
}

/// Takes every key waiting: the last state request, and whether `q` came (commands go to the
/// machine as they come).
fn drain_keys<W: Walker>(
    keys: &mpsc::Receiver<Key>,
    machine: &mut Machine<W>,
) -> (Option<Request>, bool) {
    let (mut request, mut quit) = (None, false);
    while let Ok(key) = keys.try_recv() {
        match key {
            Key::Request(r) => request = Some(r),
            Key::Command(c) => machine.set_command(c),
            Key::Quit => quit = true,
        }
    }
    (request, quit)
}

/// Runs the loop until Ctrl-C, `q`, or `duration`; `on_change` hears every mode change.
pub fn run<W: Walker>(
    cfg: &Go2Config,
    machine: &mut Machine<W>,
    opts: &RunOptions,
    on_change: &mut dyn FnMut(f64, Mode, Cause),
) -> Result<RunSummary, String> {
    STOP.store(false, Ordering::SeqCst);
    install_signal_handlers();
    let transport = Transport::open(opts.domain, &opts.interface, cfg.state_queue)?;
    let sport_mode = if opts.release_sport_mode {
        let m = &cfg.motion_switcher;
        Some(transport.motion_switcher()?.release(
            Duration::from_secs_f64(m.timeout),
            Duration::from_secs_f64(m.settle),
            m.attempts,
        )?)
    } else {
        None
    };
    let mut log = opts.log.as_deref().map(TickLog::create).transpose()?;
    let keys = opts.keys.then(key_reader);
    let mut validator = Validator::new(&cfg.foot_force);
    let mut crc = Crc::default();
    let mut cmd = LowCmd::initial();
    let mut scratch = Reading::default();
    // what one poll brought, each ticked in order (capacity kept: no allocation per tick)
    let mut batch: Batch = Vec::with_capacity(cfg.state_queue.max(1) * 2);
    let (mut reading_rx, mut reading_src) = (Instant::now(), f64::NAN);
    let start = Instant::now();
    let mut last_tick = start;
    let mut exiting: Option<Instant> = None;
    let mut row = LogRow::default();
    let mut summary = RunSummary::starting(machine.mode(), machine.cause(), sport_mode);
    let (timeout, poll) = (
        Duration::from_secs_f64(cfg.tick_timeout),
        Duration::from_secs_f64(cfg.poll_interval),
    );
    let (mut mode, mut cause) = (machine.mode(), machine.cause());
    'outer: loop {
        poll_batch(&transport, &mut validator, &mut scratch, &mut batch);
        let now = Instant::now();
        if batch.is_empty() && now - last_tick < timeout {
            std::thread::sleep(poll);
            continue;
        }
        let valid = batch.iter().filter(|b| b.is_ok()).count();
        summary.valid += valid as u64;
        summary.rejected += (batch.len() - valid) as u64;
        // one tick per arrival, in order; without any (the tick timeout), one tick
        let n = batch.len().max(1);
        for i in 0..n {
            let now = Instant::now();
            let t = (now - start).as_secs_f64();
            let (request, quit) = keys
                .as_ref()
                .map_or((None, false), |k| drain_keys(k, machine));
            let timed_out = opts.duration.is_some_and(|d| t >= d);
            if exiting.is_none() && (STOP.load(Ordering::SeqCst) || quit || timed_out) {
                exiting = Some(now);
                machine.exit(t);
            }
            if let Some(e) = exiting {
                if machine.mode() == Mode::WaitForState
                    || (now - e).as_secs_f64() >= cfg.exit_damping
                {
                    break 'outer;
                }
            }
            let (arrival, arrival_name) = match batch.get(i) {
                Some(Ok((r, rx, src))) => {
                    (reading_rx, reading_src) = (*rx, *src);
                    (Arrival::Valid(r), "valid")
                }
                Some(Err(r)) => (Arrival::Rejected(*r), r.name()),
                None => (Arrival::Nothing, "none"),
            };
            let out = machine.tick(t, arrival, request).copied();
            let sent = match &out {
                Some(o) => {
                    fill_lowcmd(o, &mut cmd, &mut crc);
                    transport.send(&cmd)?;
                    summary.sent += 1;
                    true
                }
                None => false,
            };
            let done = Instant::now();
            summary.ticks += 1;
            if (machine.mode(), machine.cause()) != (mode, cause) {
                (mode, cause) = (machine.mode(), machine.cause());
                if cause.is_fault() {
                    summary.faults.push((t, cause));
                }
                on_change(t, mode, cause);
            }
            if let Some(l) = log.as_mut() {
                row.t = t;
                row.mode = mode;
                row.cause = cause;
                row.arrival = arrival_name;
                row.sent = sent;
                row.period = (now - last_tick).as_secs_f64();
                row.compute = (done - now).as_secs_f64();
                row.command = {
                    let c = machine.command();
                    [c.vx, c.vy, c.yaw_rate]
                };
                if let Some(r) = machine.reading() {
                    let ages = ((done - reading_rx).as_secs_f64(), unix_now() - reading_src);
                    row.set_reading(r, ages);
                }
                (row.est_pos, row.est_vel) = machine.walker().estimate();
                if let Some(o) = out {
                    row.out = o;
                }
                l.write(&row)?;
            }
            last_tick = now;
        }
    }
    summary.mode = machine.mode();
    summary.cause = machine.cause();
    if let Some(l) = log {
        let path = l.finish()?;
        summary.timing = Some(timing(&crate::log::read_log(&path)?));
        summary.log = Some(path);
    }
    Ok(summary)
}
