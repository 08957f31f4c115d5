//! The folder lock: `OUT/reproduce.lock` names the process that runs a plan (or a Ray
//! driver's tasks) and its current job(s); a lock is live while that very process runs.

use serde_json::{json, Value};
use std::path::Path;

/// Lock file naming the process that runs the plan and its current job.
pub const LOCK_FILE: &str = "reproduce.lock";

/// The lock file's process, if it is alive: (pid, current jobs, stopped by SIGSTOP). A Ray
/// driver's lock lists every job its tasks run (`jobs`); `locoref reproduce`'s names one (`job`).
/// A lock with the process's `start_time` is live while that very process runs; an older
/// lock without it, while its pid runs a command line naming locoref.
pub fn live_lock(out: &Path) -> Option<(u32, Vec<String>, bool)> {
    let v: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join(LOCK_FILE)).ok()?).ok()?;
    let pid = v["pid"].as_u64()? as u32;
    match v["start_time"].as_u64() {
        // the process's start time tells a reused pid apart (locks of this build on)
        Some(t) => {
            if proc_start_time(pid)? != t {
                return None;
            }
        }
        None => {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
            if !String::from_utf8_lossy(&cmdline).contains("locoref") {
                return None; // a stale lock whose pid was reused
            }
        }
    }
    let stopped = std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|s| {
            s.rsplit_once(')')
                .map(|(_, r)| r.trim_start().starts_with('T'))
        })
        .unwrap_or(false);
    let mut jobs: Vec<String> = v["jobs"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|j| j.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default();
    if let Some(j) = v["job"].as_str().filter(|j| !j.is_empty()) {
        jobs.insert(0, j.to_string());
    }
    Some((pid, jobs, stopped))
}

/// A process's start time (clock ticks after boot, field 22 of `/proc/PID/stat`).
pub fn proc_start_time(pid: u32) -> Option<u64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
    let (_, rest) = stat.rsplit_once(')')?;
    // fields after the command: state is field 3, so start time (22) is the 20th here
    rest.split_whitespace().nth(19)?.parse().ok()
}

/// Writes the lock naming this process (with its start time) and its current job.
pub fn write_lock(out: &Path, job: &str) -> Result<(), String> {
    let pid = std::process::id();
    crate::write_json_atomic(
        &out.join(LOCK_FILE),
        &json!({"pid": pid, "job": job, "start_time": proc_start_time(pid)}),
    )
}
