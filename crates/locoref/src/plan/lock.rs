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
    .map_err(String::from)
}

/// The live holder of `out`'s lock other than this process: its pid, current jobs and
/// whether it is stopped (SIGSTOP).
pub fn other_holder(out: &Path) -> Option<(u32, Vec<String>, bool)> {
    live_lock(out).filter(|l| l.0 != std::process::id())
}

/// Writes the lock of a driver that runs several jobs at once (a Ray driver): this process,
/// its start time, the `jobs` it runs now, plus the `extra` fields (e.g. driver and host).
pub fn write_driver_lock(out: &Path, jobs: &[String], extra: &Value) -> Result<(), String> {
    let pid = std::process::id();
    let mut v = json!({"pid": pid, "job": "", "jobs": jobs, "start_time": proc_start_time(pid)});
    if let (Some(m), Some(e)) = (v.as_object_mut(), extra.as_object()) {
        for (k, x) in e {
            m.entry(k.clone()).or_insert_with(|| x.clone());
        }
    }
    Ok(crate::write_json_atomic(&out.join(LOCK_FILE), &v)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lock_is_live_while_its_process_runs_and_this_process_is_not_another_holder() {
        let dir = std::env::temp_dir().join(format!("locoref-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        write_driver_lock(&dir, &["a".into(), "b".into()], &json!({"driver": "test"})).unwrap();
        let (pid, jobs, stopped) = live_lock(&dir).unwrap();
        assert_eq!(
            (pid, jobs, stopped),
            (std::process::id(), vec!["a".into(), "b".into()], false)
        );
        assert!(other_holder(&dir).is_none());
        // a lock whose start time is not its pid's is stale (a reused pid)
        let v: Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap()).unwrap();
        assert_eq!(v["driver"], "test");
        let stale = json!({"pid": 1, "job": "x", "start_time": 1u64 << 60});
        std::fs::write(dir.join(LOCK_FILE), stale.to_string()).unwrap();
        assert!(live_lock(&dir).is_none());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
