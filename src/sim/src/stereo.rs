//! The right eye of a styled scene's stereo camera.
//!
//! The ZED 2i is two cameras [`ZED2I_BASELINE_MM`] apart along the image's
//! x axis, with the same lens and sensor. A styled scene's camera is the
//! left eye; [`render_right`] renders the same scene, lights and surfaces
//! from the camera moved along its own x axis, through the same effects,
//! with sensor noise of its own. The paper presets' orthographic overhead
//! camera has no second eye.
//!
//! A styled frame is the workspace's crop of the left eye's full frame
//! (a 640×480 crop of the 1080p image: about 1100 px focal length). In the
//! right eye the workspace lies a disparity `f·B/Z` (about 400 px at
//! 330 mm) further left, so the right crop is taken that many whole pixels
//! further left too: the right camera's principal point is moved by the
//! table's disparity at the principal point, rounded to a whole pixel.

use crate::camera::{Pinhole, ZED2I_BASELINE_MM};
use crate::look::Look;
use crate::render::Rendered;
use crate::scene::Scene;

/// How far the right eye's frame reaches beyond the left crop, on the side
/// where nearer points move (pixels): the camera delivers the whole right
/// eye, so a part at the left crop's edge, lying above the table, is still
/// in it.
pub const RIGHT_MARGIN_PX: usize = 96;

/// Mixed into the look's seed for the right eye's sensor noise.
const RIGHT_EYE_NOISE: u64 = 0x0052_4947_4854_0001;

/// A parallel stereo pair: two identical cameras, the right one `baseline_mm`
/// along the left one's x axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoRig {
    /// The left eye (the frame the cell detects in).
    pub left: Pinhole,
    /// The right eye.
    pub right: Pinhole,
    /// Distance between the centres of projection, mm.
    pub baseline_mm: f64,
    /// The right frame is this much wider than the left, on its left side.
    pub right_margin_px: usize,
}

impl StereoRig {
    /// The ZED 2i's pair around `left`.
    pub fn zed2i(left: Pinhole) -> Self {
        Self::with_baseline(left, ZED2I_BASELINE_MM)
    }

    /// A pair `baseline_mm` apart around `left`, the right eye cropped
    /// where the table under the left crop's centre lies in its frame.
    pub fn with_baseline(left: Pinhole, baseline_mm: f64) -> Self {
        let mut right = left.shifted(baseline_mm);
        // Distance along the optical axis to the table plane (z = 0).
        let axis = left.axes[2];
        if axis.z < -1e-9 && left.position.z > 0.0 {
            let table_depth = left.position.z / -axis.z;
            right.cx += (left.fx * baseline_mm / table_depth).round();
        }
        right.cx += RIGHT_MARGIN_PX as f64;
        Self { left, right, baseline_mm, right_margin_px: RIGHT_MARGIN_PX }
    }

    /// Where the right crop starts in the right eye's frame, relative to
    /// the left crop (pixels, whole): what the cell's stereo calibration
    /// calls the right camera's principal point offset.
    pub fn crop_offset_px(&self) -> f64 {
        self.right.cx - self.left.cx
    }

    /// How far world point `p` lies in front of the left eye, along its
    /// optical axis, mm: the depth a stereo match measures.
    pub fn depth_mm(&self, p: crate::geometry::Vec3) -> f64 {
        (p - self.left.position).dot(self.left.axes[2])
    }
}

/// The stereo rig of a styled scene (the ZED 2i around its camera), or
/// `None` for the presets' overhead camera.
pub fn rig(scene: &Scene) -> Option<StereoRig> {
    scene.look.as_ref().map(|look| StereoRig::zed2i(look.camera))
}

/// Renders the right eye of a styled scene's ZED 2i (`None` for an
/// unstyled scene): the left eye's look from [`StereoRig::right`], its
/// noise drawn afresh, [`RIGHT_MARGIN_PX`] wider than the left frame.
pub fn render_right(scene: &Scene) -> Option<Rendered> {
    let (look, rig) = (scene.look.as_ref()?, rig(scene)?);
    let right = Look { camera: rig.right, ..look.clone() };
    let mut wide = scene.clone();
    wide.config.width += rig.right_margin_px;
    let (linear, ids) = crate::shade::render_linear(&wide, &right);
    let (w, h) = (wide.config.width, wide.config.height);
    let rgb = crate::photo::develop(&linear, w, h, &look.effects, look.seed ^ RIGHT_EYE_NOISE);
    Some(Rendered { width: w, height: h, rgb, part_ids: ids })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::look::Style;
    use crate::scene::{Preset, SceneConfig};

    #[test]
    fn the_right_eye_sees_each_part_shifted_by_its_disparity() {
        let scene = Scene::generate(SceneConfig::styled(Preset::Poses, Style::Randomized, 7));
        assert!(render_right(&Scene::generate(SceneConfig::new(Preset::Poses, 7))).is_none());
        let rig = rig(&scene).expect("a styled scene has a pinhole camera");
        let left = crate::render::render(&scene);
        let right = render_right(&scene).expect("right eye");
        assert_ne!(left.rgb, right.rgb);
        let truth = crate::truth::ground_truth(&scene, &left);
        let nut = truth.iter().find(|t| t.graspable).expect("a graspable part");
        // A point on the nut's top face between its hole and its flats
        // (through the hole each eye sees something else).
        let p = crate::geometry::Vec3::new(nut.grasp_mm[0] + 5.0, nut.grasp_mm[1], nut.grasp_mm[2]);
        // Without the lens's distortion the pair is rectified: same row,
        // disparity f·B/Z.
        let pinhole = StereoRig::zed2i(Pinhole { k1: 0.0, k2: 0.0, ..rig.left });
        let [ul, vl] = pinhole.left.project(p).expect("in front");
        let [ur, vr] = pinhole.right.project(p).expect("in front");
        assert!((vl - vr).abs() < 1e-9, "a parallel pair: same row");
        let d = ul - ur + pinhole.crop_offset_px();
        assert!((d - rig.left.fx * rig.baseline_mm / rig.depth_mm(p)).abs() < 1e-9);
        assert!(
            d > 300.0 && (ul - ur + RIGHT_MARGIN_PX as f64).abs() < 60.0,
            "the crops overlap: {d} {ul} {ur}"
        );
        let [ul, vl] = rig.left.project(p).expect("in front");
        let [ur, vr] = rig.right.project(p).expect("in front");
        // The part seen there in the left eye is the one seen at its
        // disparity in the right.
        let at = |r: &Rendered, u: f64, v: f64| r.part_ids[v as usize * r.width + u as usize];
        assert_eq!(at(&left, ul, vl), nut.index as u32);
        assert_eq!(at(&right, ur, vr), nut.index as u32);
    }
}
