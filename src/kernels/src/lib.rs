//! Pure, synchronous numeric kernels for latentpick.
//!
//! This crate holds the inner loops of the paper's method and the geometry
//! around it, free of I/O, async runtimes and serialisation:
//!
//! - [`image`]: the gray image type every kernel works on (f32, built from 8-bit data).
//! - [`zncc`]: zero-mean normalised cross-correlation with OpenCV's
//!   `TM_CCOEFF_NORMED` definition. A [`zncc::MatchContext`] is built once per
//!   frame and template size and scores many templates against that frame
//!   (FFT or direct dot products, chosen by cost), in parallel with rayon.
//! - [`peaks`]: local maxima of a score map with template-sized suppression,
//!   so one frame yields many detections, best first.
//! - [`cem`]: the Cross-Entropy Method over a batch objective, as a pure step
//!   over a state with the random number generator passed in.
//! - [`symmetry`]: how point symmetric a template is about a point near its
//!   centre (a centred part's is; a blur's or an off-centre fit's is not).
//! - [`boxes`]: axis-aligned boxes, IoU and class-aware non-maximum suppression.
//! - [`ap`]: PASCAL VOC all-point-interpolated average precision.
//!
//! Every fast path has a plain reference implementation beside it
//! ([`zncc::reference`]) that the property tests compare against.

pub mod ap;
pub mod boxes;
pub mod cem;
mod error;
pub mod image;
pub mod peaks;
pub mod symmetry;
pub mod zncc;

pub use error::KernelError;
