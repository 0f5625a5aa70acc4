//! The bin-scene simulator: our camera, our bin and our data.
//!
//! Pure and synchronous. A [`scene::Scene`] is generated from a preset and a
//! seed (parts dropped so they pile, overlap and lean), [`render::render`]
//! ray-casts it into an 8-bit RGB frame with a per-pixel part id, and
//! [`truth::ground_truth`] derives each part's visible box, visible
//! fraction, top-most flag, grasp point and graspability from that id
//! buffer. The same preset and seed give byte-identical output.
//!
//! A scene's [`look::Style`] says how it is seen: the paper presets'
//! overhead camera over the sponge (`paper`, unchanged), or a pinhole
//! camera with lights, floors, finishes and camera effects drawn at random
//! per scene (`randomized`, the training style; `held_out`, a family never
//! trained on), rendered by [`shade`] with shadows and reflections.
//!
//! - [`geometry`]: vectors and rigid poses.
//! - [`camera`]: the overhead and pinhole cameras (distortion, stereo offset).
//! - [`parts`]: hex nuts, coins and washers, and exact ray casting.
//! - [`occlusion`]: a grid over the parts for shadow, sky and "what is on top" rays.
//! - [`scene`]: presets for the paper's conditions and the piling model.
//! - [`look`]: the styles' random draws of camera, lights, floor, finishes, effects.
//! - [`noise`]: procedural gradient noise for textures.
//! - [`render`]: the paper style's shading, blur and sensor noise; dispatch.
//! - [`rendered`]: the frame and part ids both renderers give.
//! - [`shade`]: the styled renderer.
//! - [`stereo`]: the right eye of a styled scene's ZED 2i.
//! - [`photo`]: camera effects (lens, sensor, tone curve, JPEG).
//! - [`truth`]: ground truth per part.
//! - [`export`]: YOLO labels and grasp-centred crops for training.

pub mod camera;
pub mod export;
pub mod geometry;
pub mod look;
pub mod noise;
pub mod occlusion;
pub mod parts;
pub mod photo;
pub mod render;
pub mod rendered;
pub mod scene;
pub mod shade;
pub mod stereo;
mod surface;
pub mod truth;
