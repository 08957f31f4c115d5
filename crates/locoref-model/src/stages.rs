//! MuJoCo's own per-stage timers (`mjData.timer`), for profiles of where a physics step's
//! time goes. MuJoCo measures stages only while a timer callback (`mjcb_time`) is installed;
//! [`enable_stage_timers`] installs one for the whole process.

use mujoco_rs::mujoco_c as ffi;
use std::sync::OnceLock;
use std::time::Instant;

/// The stages MuJoCo times, in `mjtTimer` order.
pub const STAGES: [&str; 15] = [
    "step",
    "forward",
    "inverse",
    "position",
    "velocity",
    "actuation",
    "constraint",
    "advance",
    "pos_kinematics",
    "pos_inertia",
    "pos_collision",
    "pos_make",
    "pos_project",
    "col_broad",
    "col_narrow",
];

static EPOCH: OnceLock<Instant> = OnceLock::new();

/// Microseconds since the first call: the clock MuJoCo's timers read.
extern "C" fn clock_us() -> f64 {
    EPOCH.get_or_init(Instant::now).elapsed().as_secs_f64() * 1e6
}

/// Installs the process-wide timer callback, so that every later step times its stages
/// (µs). Timing costs a clock read per stage; results are otherwise unchanged.
pub fn enable_stage_timers() {
    EPOCH.get_or_init(Instant::now);
    // SAFETY: a plain function pointer written before the steps it serves; MuJoCo reads the
    // callback at each timed stage.
    unsafe {
        ffi::mjcb_time = Some(clock_us);
    }
}

/// The accumulated duration (µs) of each stage in `d` since its last reset (`mj_resetData`
/// clears them), in [`STAGES`] order.
pub fn stage_durations(d: &ffi::mjData) -> [f64; 15] {
    let mut out = [0.0; 15];
    for (o, t) in out.iter_mut().zip(d.timer.iter()) {
        *o = t.duration;
    }
    out
}
