//! The bin-scene simulator: our camera, our bin and our data.
//!
//! Pure and synchronous. A [`scene::Scene`] is generated from a preset and a
//! seed (parts dropped so they pile, overlap and lean), [`render::render`]
//! ray-casts it into an 8-bit RGB frame with a per-pixel part id, and
//! [`truth::ground_truth`] derives each part's visible box, visible
//! fraction, top-most flag, grasp point and graspability from that id
//! buffer. The same preset and seed give byte-identical output.
//!
//! - [`geometry`]: vectors and rigid poses.
//! - [`parts`]: hex nuts, coins and washers, and exact ray casting.
//! - [`scene`]: presets for the paper's conditions and the piling model.
//! - [`render`]: shading, blur, sensor noise.
//! - [`truth`]: ground truth per part.
//! - [`export`]: YOLO labels and grasp-centred crops for training.

pub mod export;
pub mod geometry;
pub mod parts;
pub mod render;
pub mod scene;
pub mod truth;
