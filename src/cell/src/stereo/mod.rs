//! Depth at a detection from the camera's two images (the ZED 2i reaches
//! us over plain UVC, the two eyes side by side; its SDK needs CUDA).
//!
//! - [`calibration`]: both eyes' intrinsics and the right eye's pose in the
//!   left's, read from the ZED's factory file (`SN<serial>.conf`) or our
//!   JSON; the rectification of a pair from them.
//! - [`matching`]: a disparity search at one grasp point, never a
//!   full-frame depth map, with its confidence.
//! - [`table`]: the table's plane from depths over the workspace, and a
//!   point's height above it.
//! - [`settings`]: the `[stereo]` section and the gauge it builds.
//! - [`gauge`]: a grasp point's height above the hand-eye calibration's
//!   markers' plane (found from the calibration itself), with the
//!   disparity search bounded to the heights a part can have.
//!
//! The server never sees the right image: depth is the cell's.

pub mod calibration;
pub mod gauge;
pub mod matching;
pub mod settings;
pub mod table;

pub use calibration::{Intrinsics, Rectified, StereoCalibration, StereoError};
pub use gauge::{GraspHeight, HeightGauge, HeightLimits, MarkerPlane};
pub use matching::{depth_at, DepthParams, DepthRefusal, FaceFit, GraspDepth};
pub use settings::{
    HeightFallback, HeightPolicy, StereoSection, DEFAULT_RETRY_MIN_UNIQUENESS, DEFAULT_RETRY_RING_OUTER_MM,
};
pub use table::TablePlane;
