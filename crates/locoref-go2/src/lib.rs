//! locoref on a real Unitree Go2: the SDK2 low-level interface and the glue a robot needs
//! around the deployable stack (`locoref-deploy`).
//!
//! - [`msg`], [`wire`], [`crc`]: `LowCmd_` / `LowState_` exactly as SDK2 declares them, their
//!   XCDR1 payload and the CRC the robot checks.
//! - [`joints`], [`joystick`]: Unitree's motor order and the remote in `wireless_remote`.
//! - [`machine`]: the state machine (wait → passive → stand up → walk → passive → lie down)
//!   and the safety that acts by itself, as pure logic.
//! - [`transport`]: the DDS participant (rustdds): `rt/lowstate` in, `rt/lowcmd` out, and
//!   the [`rpc`] client that releases the sport mode through the motion switcher.
//! - [`run`]: the 500 Hz loop joining them, with Ctrl-C handling and [`log`] of every tick.
//!
//! See docs/go2.md.

#![allow(clippy::needless_range_loop)]

pub mod calibrate;
pub mod config;
pub mod crc;
pub mod joints;
pub mod joystick;
pub mod log;
pub mod machine;
pub mod msg;
pub mod rpc;
pub mod run;
pub mod transport;
pub mod wire;

pub use config::{FootForceConfig, Go2Config, JoystickConfig, MotionSwitcherConfig};
pub use machine::{Arrival, Cause, Machine, Mode, Reading, Reject, Request, Validator, Walker};
pub use msg::{LowCmd, LowState};
pub use wire::Message;
