//! The Dobot Magician: its serial frame, commands, the driver, and a
//! simulated arm that speaks the same protocol (over a pipe or a
//! pseudo-terminal).

pub mod client;
pub mod codec;
pub mod protocol;
#[cfg(unix)]
pub mod pty;
pub mod simulated;

pub use client::{DriverTimeouts, Effector, LinkStats, Magician, RobotError};
pub use protocol::{MotionParams, Pose, PtpMode};
