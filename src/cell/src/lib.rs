//! latentpick's cell daemon: a light process on each picking cell that owns
//! the camera and the Dobot Magician and runs the pick loop against the
//! shared server. No ONNX Runtime and no model files: it only speaks HTTP.
//!
//! - [`camera`]: camera sources (replay, V4L2 / ZED 2i).
//! - The Magician's serial protocol and driver are the `dobot` crate.
//! - [`robot`]: the arm behind one trait; the JUMP pick.
//! - [`calibration`]: pixel → robot homography or affine map, workspace limits.
//! - [`client`]: the HTTP client of the server, with backoff.
//! - [`detector`]: what the loop asks of the server, as a trait; a scripted fake for tests.
//! - [`pick`]: the pick loop (template and hybrid modes) and trial figures.
//! - [`record`]: the data engine's records.
//! - [`reference`](mod@reference), [`seal`], [`threshold`]: the seal floor and the match
//!   threshold, calibrated from each trial's first frames.
//! - [`status`]: `/status` and `/metrics` of the cell.
//! - [`stereo`]: a grasp point's height from the camera's two images, and the
//!   `[stereo]` settings the loop picks at those heights with.
//! - [`config`]: the TOML configuration.
//! - [`daemon`]: running a cell from its configuration.
//!
//! With the `sim` feature (on by default; the hardware cell's image builds
//! without it):
//! - `simbin`: the simulated bin that the simulated camera and arm share.
//! - `simcell`: a whole simulated cell wired together, and its `[sim]`
//!   settings.

pub mod calibration;
pub mod camera;
pub mod client;
pub mod config;
pub mod daemon;
pub mod detector;
pub mod pick;
pub mod record;
pub mod reference;
pub mod robot;
pub mod seal;
#[cfg(feature = "sim")]
pub mod simbin;
#[cfg(feature = "sim")]
pub mod simcell;
pub mod status;
pub mod stereo;
pub mod threshold;
