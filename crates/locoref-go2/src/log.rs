//! The per-tick log of `locoref go2`: one CSV row per control tick with the state machine's
//! mode and cause, what arrived, the reading used, the estimate, the velocity command, the
//! targets sent and the loop timing. Written to `PATH.partial` and renamed to `PATH` when the
//! run ends; `locoref replay --go2-log PATH` turns it into the HTML replay. Columns:
//! docs/go2.md.

use crate::joints::NJ;
use crate::machine::{Cause, Mode, Reading};
use locoref_deploy::JointCommand;
use std::fs::File;
use std::io::{BufRead, BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// One tick.
#[derive(Debug, Clone, PartialEq)]
pub struct LogRow {
    /// Time since the start (s).
    pub t: f64,
    /// Mode after the tick.
    pub mode: Mode,
    /// Its cause.
    pub cause: Cause,
    /// What arrived: "valid", "none", or the rejection ("bad_crc", "non_finite",
    /// "stale_tick", "malformed").
    pub arrival: &'static str,
    /// Whether a LowCmd was sent.
    pub sent: bool,
    /// Tick counter of the reading in use.
    pub tick: u32,
    /// Time since the reading in use was received (s).
    pub age_rx: f64,
    /// Time since the reading in use was sent by the robot (its DDS source timestamp; s;
    /// meaningful only with synchronized clocks, e.g. the stand-in on the same host; NaN
    /// without one).
    pub age_src: f64,
    /// Time since the previous tick (s).
    pub period: f64,
    /// Time the tick took from the reading to the send (s).
    pub compute: f64,
    /// Velocity command (vx, vy, yaw rate).
    pub command: [f64; 3],
    /// IMU quaternion (w, x, y, z).
    pub quat: [f64; 4],
    /// Gyroscope (rad/s).
    pub gyro: [f64; 3],
    /// Accelerometer (m/s²).
    pub accel: [f64; 3],
    /// Joint positions, paper order (rad).
    pub q: [f64; NJ],
    /// Joint velocities (rad/s).
    pub qd: [f64; NJ],
    /// Motor torque estimates (N·m).
    pub tau_est: [f64; NJ],
    /// Foot contact sensors as read (sensor units, feet FR, FL, RR, RL; NaN in a log written
    /// before they were logged).
    pub foot_raw: [f64; 4],
    /// Estimated base position, world (m).
    pub est_pos: [f64; 3],
    /// Estimated base velocity, world (m/s).
    pub est_vel: [f64; 3],
    /// The targets sent (clamped; paper order).
    pub out: JointCommand,
}

impl Default for LogRow {
    fn default() -> Self {
        Self {
            t: 0.0,
            mode: Mode::WaitForState,
            cause: Cause::Start,
            arrival: "none",
            sent: false,
            tick: 0,
            age_rx: f64::NAN,
            age_src: f64::NAN,
            period: f64::NAN,
            compute: f64::NAN,
            command: [0.0; 3],
            quat: [1.0, 0.0, 0.0, 0.0],
            gyro: [0.0; 3],
            accel: [0.0; 3],
            q: [0.0; NJ],
            qd: [0.0; NJ],
            tau_est: [0.0; NJ],
            foot_raw: [0.0; 4],
            est_pos: [0.0; 3],
            est_vel: [0.0; 3],
            out: JointCommand::default(),
        }
    }
}

impl LogRow {
    /// Copies the reading in use into its columns, with its ages `(since received, since
    /// sent)` in seconds.
    pub fn set_reading(&mut self, r: &Reading, (age_rx, age_src): (f64, f64)) {
        let s = &r.sensors;
        let q = s.imu_quat_wb.quaternion();
        self.tick = r.tick;
        self.age_rx = age_rx;
        self.age_src = age_src;
        self.quat = [q.w, q.i, q.j, q.k];
        self.gyro = [s.gyro_b.x, s.gyro_b.y, s.gyro_b.z];
        self.accel = [s.accel_b.x, s.accel_b.y, s.accel_b.z];
        self.q = s.q;
        self.qd = s.qd;
        self.tau_est = r.tau_est;
        self.foot_raw = r.foot_raw;
    }
}

/// The values of the `arrival` column.
pub const ARRIVALS: [&str; 6] = [
    "valid",
    "none",
    "bad_crc",
    "non_finite",
    "stale_tick",
    "malformed",
];

const SCALARS: [&str; 10] = [
    "t", "mode", "cause", "arrival", "sent", "tick", "age_rx", "age_src", "period", "compute",
];
const VECTORS: [(&str, usize); 15] = [
    ("cmd", 3),
    ("quat", 4),
    ("gyro", 3),
    ("accel", 3),
    ("q", NJ),
    ("qd", NJ),
    ("tau_est", NJ),
    (FOOT_RAW, 4),
    ("est_pos", 3),
    ("est_vel", 3),
    ("tau_ff", NJ),
    ("q_des", NJ),
    ("qd_des", NJ),
    ("kp", NJ),
    ("kd", NJ),
];

/// The columns of the foot sensors' readings (added after the first logs were written).
const FOOT_RAW: &str = "foot_raw";

/// The CSV header line (no newline).
pub fn header() -> String {
    header_of(true)
}

/// The header with or without the foot sensors' columns (a log written before them has none).
fn header_of(foot_raw: bool) -> String {
    let mut cols: Vec<String> = SCALARS.iter().map(|s| s.to_string()).collect();
    for (name, n) in VECTORS {
        if foot_raw || name != FOOT_RAW {
            cols.extend((0..n).map(|i| format!("{name}{i}")));
        }
    }
    cols.join(",")
}

/// Writes the log.
pub struct TickLog {
    out: BufWriter<File>,
    partial: PathBuf,
    path: PathBuf,
}

impl TickLog {
    /// Starts `path` (written as `path.partial` until [`Self::finish`]).
    pub fn create(path: &Path) -> Result<Self, String> {
        let mut partial = path.as_os_str().to_owned();
        partial.push(".partial");
        let partial = PathBuf::from(partial);
        let f = File::create(&partial)
            .map_err(|e| format!("cannot create {}: {e}", partial.display()))?;
        let mut out = BufWriter::with_capacity(1 << 16, f);
        writeln!(out, "{}", header()).map_err(|e| format!("{}: {e}", partial.display()))?;
        Ok(Self {
            out,
            partial,
            path: path.to_path_buf(),
        })
    }

    /// Appends one row (no allocation: formatted straight into the buffer).
    pub fn write(&mut self, r: &LogRow) -> Result<(), String> {
        self.write_row(r)
            .map_err(|e| format!("{}: {e}", self.partial.display()))
    }

    fn write_row(&mut self, r: &LogRow) -> std::io::Result<()> {
        let o = &mut self.out;
        write!(
            o,
            "{:.6},{},{},{},{},{},{:e},{:e},{:e},{:e}",
            r.t,
            r.mode.name(),
            r.cause.name(),
            r.arrival,
            r.sent as u8,
            r.tick,
            r.age_rx as f32,
            r.age_src as f32,
            r.period as f32,
            r.compute as f32
        )?;
        let c = &r.out;
        let vecs: [&[f64]; 15] = [
            &r.command,
            &r.quat,
            &r.gyro,
            &r.accel,
            &r.q,
            &r.qd,
            &r.tau_est,
            &r.foot_raw,
            &r.est_pos,
            &r.est_vel,
            &c.tau_ff,
            &c.q_des,
            &c.qd_des,
            &c.kp,
            &c.kd,
        ];
        for v in vecs {
            for x in v {
                write!(o, ",{}", *x as f32)?;
            }
        }
        writeln!(o)
    }

    /// Flushes and renames the file to its final name.
    pub fn finish(mut self) -> Result<PathBuf, String> {
        self.out
            .flush()
            .map_err(|e| format!("{}: {e}", self.partial.display()))?;
        std::fs::rename(&self.partial, &self.path).map_err(|e| {
            format!(
                "cannot rename {} to {}: {e}",
                self.partial.display(),
                self.path.display()
            )
        })?;
        Ok(self.path)
    }
}

fn parse_mode(s: &str) -> Option<Mode> {
    Mode::ALL.into_iter().find(|m| m.name() == s)
}

fn parse_cause(s: &str) -> Option<Cause> {
    Cause::ALL.into_iter().find(|m| m.name() == s)
}

/// Reads a log written by [`TickLog`] (also one written before the foot sensors' columns).
pub fn read_log(path: &Path) -> Result<Vec<LogRow>, String> {
    let f = File::open(path).map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let mut lines = BufReader::new(f).lines();
    let head = lines
        .next()
        .ok_or_else(|| format!("{}: empty file, not a locoref go2 log", path.display()))?
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let foot_raw = head == header();
    if !foot_raw && head != header_of(false) {
        return Err(format!(
            "{}: the header is not a locoref go2 log's (first columns {:?})",
            path.display(),
            head.split(',').take(4).collect::<Vec<_>>()
        ));
    }
    let mut rows = Vec::new();
    for (i, line) in lines.enumerate() {
        let line = line.map_err(|e| format!("{}: {e}", path.display()))?;
        let n = i + 2;
        let bad = |what: &str| format!("{} line {n}: {what}", path.display());
        let f: Vec<&str> = line.split(',').collect();
        let want = SCALARS.len() + VECTORS.iter().map(|v| v.1).sum::<usize>()
            - if foot_raw { 0 } else { 4 };
        if f.len() != want {
            return Err(bad(&format!("{} fields, the header has {want}", f.len())));
        }
        let num = |k: usize| -> Result<f64, String> {
            f[k].parse::<f64>()
                .map_err(|_| bad(&format!("column {k} is not a number: {:?}", f[k])))
        };
        let mut r = LogRow {
            t: num(0)?,
            mode: parse_mode(f[1]).ok_or_else(|| bad(&format!("unknown mode {:?}", f[1])))?,
            cause: parse_cause(f[2]).ok_or_else(|| bad(&format!("unknown cause {:?}", f[2])))?,
            arrival: ARRIVALS
                .into_iter()
                .find(|a| *a == f[3])
                .ok_or_else(|| bad(&format!("unknown arrival {:?}", f[3])))?,
            sent: f[4] == "1",
            tick: f[5].parse().map_err(|_| bad("tick is not an integer"))?,
            age_rx: num(6)?,
            age_src: num(7)?,
            period: num(8)?,
            compute: num(9)?,
            ..LogRow::default()
        };
        let mut k = SCALARS.len();
        let mut fill = |dst: &mut [f64]| -> Result<(), String> {
            for x in dst.iter_mut() {
                *x = num(k)?;
                k += 1;
            }
            Ok(())
        };
        fill(&mut r.command)?;
        fill(&mut r.quat)?;
        fill(&mut r.gyro)?;
        fill(&mut r.accel)?;
        fill(&mut r.q)?;
        fill(&mut r.qd)?;
        fill(&mut r.tau_est)?;
        if foot_raw {
            fill(&mut r.foot_raw)?;
        } else {
            r.foot_raw = [f64::NAN; 4];
        }
        fill(&mut r.est_pos)?;
        fill(&mut r.est_vel)?;
        fill(&mut r.out.tau_ff)?;
        fill(&mut r.out.q_des)?;
        fill(&mut r.out.qd_des)?;
        fill(&mut r.out.kp)?;
        fill(&mut r.out.kd)?;
        rows.push(r);
    }
    Ok(rows)
}

/// Loop timing over a log's ticks: period and reading-age percentiles (s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timing {
    /// Ticks counted.
    pub ticks: usize,
    /// Period p50, p99, max.
    pub period: [f64; 3],
    /// Age since receipt of the reading a command was computed from: p50, p99, max.
    pub age_rx: [f64; 3],
    /// Age since the robot sent it (source timestamp): p50, p99, max (NaN without).
    pub age_src: [f64; 3],
    /// Compute time p50, p99, max.
    pub compute: [f64; 3],
}

fn percentiles(mut v: Vec<f64>) -> [f64; 3] {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return [f64::NAN; 3];
    }
    v.sort_by(f64::total_cmp);
    let at = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
    [at(0.5), at(0.99), v[v.len() - 1]]
}

/// Timing of the rows with a command sent (from the second on: the first has no period);
/// the reading ages and compute times of the commands computed from a reading that arrived
/// for that tick.
pub fn timing(rows: &[LogRow]) -> Timing {
    let sent: Vec<&LogRow> = rows.iter().filter(|r| r.sent).skip(1).collect();
    let fresh: Vec<&&LogRow> = sent.iter().filter(|r| r.arrival == "valid").collect();
    Timing {
        ticks: sent.len(),
        period: percentiles(sent.iter().map(|r| r.period).collect()),
        age_rx: percentiles(fresh.iter().map(|r| r.age_rx).collect()),
        age_src: percentiles(fresh.iter().map(|r| r.age_src).collect()),
        compute: percentiles(fresh.iter().map(|r| r.compute).collect()),
    }
}
