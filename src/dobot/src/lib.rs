//! The Dobot Magician over its serial link: the frame ([`codec`]), the
//! commands ([`protocol`]) and an async driver ([`client`]) for any byte
//! stream (a USB serial port, a pipe). With the `sim` feature, a simulated
//! arm that speaks the same protocol ([`simulated`]) and serves it on a
//! pseudo-terminal ([`pty`]), for the lab and the tests; the hardware cell
//! builds without it.
//!
//! The protocol follows the Dobot Magician communication protocol (see
//! `shared/DOBOT.md`): `AA AA len id ctrl params checksum`, queued commands
//! answered with a 64-bit queue index.

pub mod client;
pub mod codec;
pub mod protocol;
#[cfg(all(unix, feature = "sim"))]
pub mod pty;
#[cfg(feature = "sim")]
pub mod simulated;

pub use client::{DriverTimeouts, Effector, LinkStats, Magician, RobotError};
pub use protocol::{MotionParams, Pose, PtpMode};
