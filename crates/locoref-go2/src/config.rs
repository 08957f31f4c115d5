//! The `[go2]` configuration section (`configs/go2.toml`): timing, the watchdog, gains of the
//! scripted motions, the safety guards, the motor limits and the remote's command range.
//! Every field has a default; a file may set any subset.

use serde::{Deserialize, Serialize};
use std::path::Path;

/// The remote's mapping to the velocity command.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct JoystickConfig {
    /// Stick deflection below which an axis reads 0.
    pub deadband: f64,
    /// vx at full back / full forward deflection (m/s): locoref's command range.
    pub vx_range: [f64; 2],
    /// vy at full right / full left deflection (m/s).
    pub vy_range: [f64; 2],
    /// Yaw rate at full right / full left deflection (rad/s).
    pub yaw_rate_range: [f64; 2],
}

impl Default for JoystickConfig {
    fn default() -> Self {
        Self {
            deadband: 0.05,
            vx_range: [-1.5, 2.0],
            vy_range: [-0.8, 0.8],
            yaw_rate_range: [-2.0, 2.0],
        }
    }
}

/// The motion switcher calls that release the sport mode (`--release-sport-mode`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionSwitcherConfig {
    /// How long one call waits for its answer (s; SDK2's low-level examples set 5).
    pub timeout: f64,
    /// Wait after each ReleaseMode before checking again (s; SDK2's examples sleep 5).
    pub settle: f64,
    /// ReleaseMode calls before giving up.
    pub attempts: u32,
}

impl Default for MotionSwitcherConfig {
    fn default() -> Self {
        Self {
            timeout: 5.0,
            settle: 5.0,
            attempts: 6,
        }
    }
}

/// How `LowState.foot_force` (the feet's contact sensors: int16 in the sensor's own units,
/// feet FR, FL, RR, RL) becomes the normal force the state estimator reads (N):
/// `scale × (reading − offset)` per foot, at least 0. Uncalibrated (every scale 0, the
/// default) no foot force reaches the estimator, which then trusts the gait schedule alone.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FootForceConfig {
    /// Newtons per sensor unit, per foot (all 0: not calibrated).
    pub scale: [f64; 4],
    /// The reading of an unloaded foot (sensor units), per foot.
    pub offset: [f64; 4],
}

impl FootForceConfig {
    /// Whether a calibration is set (the readings go to the estimator).
    pub fn calibrated(&self) -> bool {
        self.scale.iter().any(|s| *s != 0.0)
    }

    /// The four normal forces (N, ≥ 0) of raw readings, or `None` uncalibrated.
    pub fn newtons(&self, raw: &[i16; 4]) -> Option<[f64; 4]> {
        self.calibrated().then(|| {
            std::array::from_fn(|i| (self.scale[i] * (f64::from(raw[i]) - self.offset[i])).max(0.0))
        })
    }

    /// Rejects a partial or non-positive calibration, naming the field.
    fn validate(&self) -> Result<(), String> {
        if self.calibrated() && !self.scale.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(format!(
                "go2.foot_force.scale must be four positive newtons per sensor unit (or all 0: \
                 uncalibrated), got {:?}",
                self.scale
            ));
        }
        if !self.offset.iter().all(|o| o.is_finite()) {
            return Err(format!(
                "go2.foot_force.offset must be finite, got {:?}",
                self.offset
            ));
        }
        Ok(())
    }
}

/// Everything `locoref go2` needs beyond the controller's own configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Go2Config {
    /// Control period (s): one command per LowState at the robot's 500 Hz.
    pub period: f64,
    /// With no LowState for this long after a tick (s), the loop ticks anyway (repeating the
    /// last command, or damping once the watchdog fires).
    pub tick_timeout: f64,
    /// Watchdog: with no valid LowState for longer than this (s), the machine goes to damping.
    pub watchdog: f64,
    /// Joint damping of the passive state (N·m·s/rad; kp is 0).
    pub damping_kd: f64,
    /// Position gain of stand-up, stand and lie-down (N·m/rad).
    pub pose_kp: f64,
    /// Velocity gain of stand-up, stand and lie-down (N·m·s/rad).
    pub pose_kd: f64,
    /// Duration of the stand-up interpolation from the measured pose to the stance (s).
    pub stand_duration: f64,
    /// Duration of the lie-down interpolation to the lying pose (s).
    pub lie_duration: f64,
    /// The lying pose per leg (hip, thigh, calf; rad): Unitree's stand example's start pose.
    pub lie_pose: [f64; 3],
    /// Stance base height the stand-up targets (m); the leg angles put the feet under the
    /// thighs at this height.
    pub stand_height: f64,
    /// Tilt guard: the angle between body z and world z above which the machine damps (rad).
    pub max_tilt: f64,
    /// Height guard while walking: estimated base height below which the machine damps (m).
    pub min_height: f64,
    /// Joint-limit guard: how far beyond a joint's range a measured position may be (rad).
    pub joint_limit_margin: f64,
    /// Torque guard: commanded torque above this multiple of the motor's limit ...
    pub torque_guard_ratio: f64,
    /// ... for longer than this (s) sends the machine to damping.
    pub torque_guard_time: f64,
    /// Rejected LowStates in a row (bad CRC, non-finite, stale tick, malformed) after which
    /// the machine damps even if the watchdog has not fired.
    pub max_rejected_in_row: u32,
    /// Motor torque limits per joint kind (hip, thigh, calf; N·m). Defaults: the model's
    /// (Unitree's MJCF: 23.7, 23.7, 45.43); Unitree's URDF gives the calf 35.55.
    pub torque_limit: [f64; 3],
    /// Motor velocity limits per joint kind (rad/s; Unitree's URDF).
    pub velocity_limit: [f64; 3],
    /// On Ctrl-C, how long damping commands are sent before the process exits (s).
    pub exit_damping: f64,
    /// LowStates the DDS reader keeps between polls (each is a tick of its own).
    pub state_queue: usize,
    /// How long the transport sleeps between polls for a LowState (s).
    pub poll_interval: f64,
    /// The remote.
    pub joystick: JoystickConfig,
    /// Releasing the sport mode.
    pub motion_switcher: MotionSwitcherConfig,
    /// The foot contact sensors' calibration.
    pub foot_force: FootForceConfig,
}

impl Default for Go2Config {
    fn default() -> Self {
        Self {
            period: 0.002,
            tick_timeout: 0.0025,
            watchdog: 0.02,
            damping_kd: 3.0,
            pose_kp: 60.0,
            pose_kd: 5.0,
            stand_duration: 2.0,
            lie_duration: 2.0,
            lie_pose: [0.0, 1.36, -2.65],
            stand_height: locoref_model::constants::NOMINAL_HEIGHT,
            max_tilt: 0.8,
            min_height: 0.15,
            joint_limit_margin: 0.1,
            torque_guard_ratio: 1.5,
            torque_guard_time: 0.1,
            max_rejected_in_row: 10,
            torque_limit: locoref_model::constants::TORQUE_LIMITS,
            velocity_limit: [30.1, 30.1, 20.07],
            exit_damping: 0.2,
            state_queue: 10,
            poll_interval: 0.0001,
            joystick: JoystickConfig::default(),
            motion_switcher: MotionSwitcherConfig::default(),
            foot_force: FootForceConfig::default(),
        }
    }
}

/// A file with a `[go2]` table (and possibly others, which are ignored).
#[derive(Deserialize)]
struct File {
    #[serde(default)]
    go2: Option<Go2Config>,
}

impl Go2Config {
    /// Reads the `[go2]` section of a TOML file (defaults for what it omits).
    pub fn load(path: &Path) -> Result<Self, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        Self::parse(&text).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses TOML text with a `[go2]` section.
    pub fn parse(text: &str) -> Result<Self, String> {
        let f: File = toml::from_str(text).map_err(|e| e.to_string())?;
        let c = f.go2.unwrap_or_default();
        c.validate()?;
        Ok(c)
    }

    /// Rejects values that make no sense, naming the field.
    pub fn validate(&self) -> Result<(), String> {
        let pos = [
            ("period", self.period),
            ("tick_timeout", self.tick_timeout),
            ("watchdog", self.watchdog),
            ("stand_duration", self.stand_duration),
            ("lie_duration", self.lie_duration),
            ("stand_height", self.stand_height),
            ("max_tilt", self.max_tilt),
            ("torque_guard_ratio", self.torque_guard_ratio),
            ("poll_interval", self.poll_interval),
        ];
        for (name, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("go2.{name} must be positive and finite, got {v}"));
            }
        }
        let nonneg = [
            ("damping_kd", self.damping_kd),
            ("pose_kp", self.pose_kp),
            ("pose_kd", self.pose_kd),
            ("min_height", self.min_height),
            ("joint_limit_margin", self.joint_limit_margin),
            ("torque_guard_time", self.torque_guard_time),
            ("exit_damping", self.exit_damping),
        ];
        for (name, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("go2.{name} must be ≥ 0 and finite, got {v}"));
            }
        }
        if self.state_queue == 0 {
            return Err("go2.state_queue must be at least 1".into());
        }
        if self.watchdog < self.period {
            return Err(format!(
                "go2.watchdog ({} s) must be at least one period ({} s)",
                self.watchdog, self.period
            ));
        }
        for (name, l) in [
            ("torque_limit", self.torque_limit),
            ("velocity_limit", self.velocity_limit),
        ] {
            if l.iter().any(|v| !(v.is_finite() && *v > 0.0)) {
                return Err(format!("go2.{name} must be positive and finite, got {l:?}"));
            }
        }
        if self.lie_pose.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "go2.lie_pose must be finite, got {:?}",
                self.lie_pose
            ));
        }
        let j = &self.joystick;
        if !(0.0..1.0).contains(&j.deadband) {
            return Err(format!(
                "go2.joystick.deadband must be in [0, 1), got {}",
                j.deadband
            ));
        }
        for (name, [lo, hi]) in [
            ("vx_range", j.vx_range),
            ("vy_range", j.vy_range),
            ("yaw_rate_range", j.yaw_rate_range),
        ] {
            if !(lo.is_finite() && hi.is_finite() && lo <= 0.0 && hi >= 0.0) {
                return Err(format!(
                    "go2.joystick.{name} must be [low ≤ 0, high ≥ 0], got [{lo}, {hi}]"
                ));
            }
        }
        let m = &self.motion_switcher;
        for (name, v) in [("timeout", m.timeout), ("settle", m.settle)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!(
                    "go2.motion_switcher.{name} must be a positive number of seconds, got {v}"
                ));
            }
        }
        if m.attempts == 0 {
            return Err("go2.motion_switcher.attempts must be at least 1".into());
        }
        self.foot_force.validate()
    }

    /// Ticks of the watchdog time (rounded up).
    pub fn watchdog_ticks(&self) -> u64 {
        (self.watchdog / self.period - 1e-9).ceil() as u64
    }
}
