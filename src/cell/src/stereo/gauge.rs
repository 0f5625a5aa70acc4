//! A grasp point's height, from the stereo pair, above the plane the
//! hand-eye calibration's markers lie in: what turns a depth into a pick Z.
//!
//! The markers' plane is found in the left eye's coordinates from the
//! calibration itself: its pairs map marker pixels to robot XY on one
//! plane, so the homography from robot XY to the left eye's undistorted
//! image coordinates is `λ [r₁ r₂ t]`, the plane's axes and origin in
//! the camera's frame ([`MarkerPlane::from_pairs`]). No second
//! calibration is needed, and no texture on the table.
//!
//! Knowing that plane also bounds the search: a part lies between
//! [`HeightLimits::lowest_mm`] and [`HeightLimits::highest_mm`] of it, so
//! the disparity search covers only the depths along the pixel's ray that
//! those heights give (a few tens of pixels, not the hundreds of the
//! matcher's default range), and a depth outside them is refused as
//! [`DepthRefusal::Implausible`].

use image::GrayImage;

use super::calibration::{cross, dot, mul, norm, unit, Intrinsics, Rectified, StereoError};
use super::matching::{depth_at, DepthParams, DepthRefusal, FaceFit, GraspDepth};
use super::table::TablePlane;
use crate::calibration::{fit_matrix, MapKind, PointPair};

/// Largest relative difference between the lengths of the homography's two
/// axis columns (equal for a true plane seen by this camera).
const MAX_AXIS_MISMATCH: f64 = 0.05;

/// The markers' plane in the left eye's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerPlane {
    /// The plane (normal towards the camera; its `inliers` are the markers,
    /// its `rms_mm` the root-mean-square distance, mm, between where each
    /// marker's pixel sees the plane and the plane point its robot XY gives).
    pub plane: TablePlane,
    /// The robot's x and y axes on the plane, in the left eye's coordinates.
    pub axes: [[f64; 3]; 2],
    /// Where the robot's XY origin lies on the plane, left eye's coordinates, mm.
    pub origin: [f64; 3],
}

impl MarkerPlane {
    /// The plane from calibration `pairs` (pixels of the left eye's raw
    /// frame, robot XY, mm) and the left eye's intrinsics.
    pub fn from_pairs(pairs: &[PointPair], left: &Intrinsics) -> Result<Self, StereoError> {
        let degenerate = |m: String| StereoError::Degenerate(format!("the calibration's markers: {m}"));
        let swapped: Vec<PointPair> = pairs
            .iter()
            .map(|p| PointPair { pixel: p.robot_mm, robot_mm: left.from_pixel(p.pixel[0], p.pixel[1]) })
            .collect();
        let m = fit_matrix(MapKind::Homography, &swapped).map_err(|e| degenerate(e.to_string()))?;
        let column = |c: usize| [m[0][c], m[1][c], m[2][c]];
        let (n1, n2) = (norm(column(0)), norm(column(1)));
        let mismatch = (n1 - n2).abs() / (0.5 * (n1 + n2));
        if mismatch.is_nan() || mismatch > MAX_AXIS_MISMATCH {
            return Err(degenerate(format!(
                "their axes differ by {:.0} % in this camera's view (at most {:.0} %): the stereo calibration is not this camera's, or the markers do not lie on one plane",
                100.0 * mismatch,
                100.0 * MAX_AXIS_MISMATCH
            )));
        }
        // λ makes the axes unit length and puts the origin in front.
        let mut lambda = 2.0 / (n1 + n2);
        if m[2][2] * lambda < 0.0 {
            lambda = -lambda;
        }
        let scaled = |c: usize| column(c).map(|v| v * lambda);
        let (r1, r2, origin) = (scaled(0), scaled(1), scaled(2));
        let mut normal = unit(cross(r1, r2));
        let mut offset_mm = dot(normal, origin);
        // Towards the camera (the origin): n · (0 − origin) > 0.
        if offset_mm > 0.0 {
            normal = normal.map(|v| -v);
            offset_mm = -offset_mm;
        }
        let plane = TablePlane { normal, offset_mm, inliers: pairs.len(), rms_mm: 0.0 };
        let mut ss = 0.0;
        for p in pairs {
            let seen = plane.along_ray(left.from_pixel(p.pixel[0], p.pixel[1]), 0.0);
            let expected = [0, 1, 2].map(|i| r1[i] * p.robot_mm[0] + r2[i] * p.robot_mm[1] + origin[i]);
            ss += (0..3).map(|i| (seen[i] - expected[i]).powi(2)).sum::<f64>();
        }
        let rms_mm = (ss / pairs.len().max(1) as f64).sqrt();
        Ok(Self { plane: TablePlane { rms_mm, ..plane }, axes: [r1, r2], origin })
    }

    /// The robot XY of `point` (left eye's coordinates, mm): its foot on
    /// the plane in the robot's axes. For a point above the plane this is
    /// where it truly lies, not where its pixel's ray meets the plane (the
    /// pixel map's answer, off by perspective: about 2 mm at 7 mm up and
    /// 100 mm from the image centre of a camera 330 mm up).
    pub fn robot_xy(&self, point: [f64; 3]) -> [f64; 2] {
        let d = [0, 1, 2].map(|i| point[i] - self.origin[i]);
        self.axes.map(|axis| dot(axis, d) / dot(axis, axis))
    }
}

/// The heights a grasp point may have above the markers' plane, mm.
///
/// The default lowest height is the thinnest nut's, lying flat, below
/// markers that stand at an M8 nut's top (6.5 mm; the thinnest nuts are
/// 5 mm thick, 1.5 mm under them), less 2 mm for the error of the measure
/// (its 95th percentile at graspable nuts is under 1.8 mm): a height below
/// it is a bad match, and picking there presses the cup into the part.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeightLimits {
    /// Lowest (a flat part lies a little under the markers' plane when it
    /// is thinner than the markers stand).
    pub lowest_mm: f64,
    /// Highest (the top of the tallest pile a bin holds).
    pub highest_mm: f64,
}

impl Default for HeightLimits {
    fn default() -> Self {
        Self { lowest_mm: -3.5, highest_mm: 40.0 }
    }
}

/// A grasp point's height.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspHeight {
    /// Above the markers' plane, mm (robot z up, when the table is level).
    pub height_mm: f64,
    /// The point's robot XY, mm ([`MarkerPlane::robot_xy`]).
    pub robot_xy: [f64; 2],
    /// The top face's tilt from the markers' plane, degrees (`None` when
    /// the depth had no face normal).
    pub tilt_deg: Option<f64>,
    /// The depth it came from.
    pub depth: GraspDepth,
}

/// Measures grasp points' heights on stereo pairs of one camera.
#[derive(Debug, Clone)]
pub struct HeightGauge {
    rect: Rectified,
    markers: MarkerPlane,
    /// Where the workspace crop's pixel (0, 0) lies in the left eye's frame.
    crop_origin: [f64; 2],
    params: DepthParams,
    limits: HeightLimits,
}

impl HeightGauge {
    /// A gauge from the pair's rectification, the hand-eye calibration's
    /// `pairs` (pixels of the workspace crop whose corner lies at
    /// `crop_origin` in the left frame), the matcher's settings and the
    /// plausible heights.
    pub fn new(
        rect: Rectified,
        pairs: &[PointPair],
        crop_origin: [f64; 2],
        params: DepthParams,
        limits: HeightLimits,
    ) -> Result<Self, StereoError> {
        let raw: Vec<PointPair> = pairs
            .iter()
            .map(|p| PointPair { pixel: [p.pixel[0] + crop_origin[0], p.pixel[1] + crop_origin[1]], ..*p })
            .collect();
        let markers = MarkerPlane::from_pairs(&raw, &rect.calibration.left)?;
        Ok(Self { rect, markers, crop_origin, params, limits })
    }

    /// The matcher's settings (its depth range is set per grasp point).
    pub fn params(&self) -> &DepthParams {
        &self.params
    }

    /// The same gauge with the matcher's settings `params`.
    pub fn with_params(self, params: DepthParams) -> Self {
        Self { params, ..self }
    }

    /// Refuses a pair whose frames are of other sizes than the stereo
    /// calibration's.
    pub fn check_sizes(&self, left: [u32; 2], right: [u32; 2]) -> Result<(), StereoError> {
        self.rect.calibration.check_sizes(left, right)
    }

    /// The markers' plane it measures from.
    pub fn markers(&self) -> &MarkerPlane {
        &self.markers
    }

    /// The height at `grasp_px` of the workspace crop, from the raw left
    /// and right frames (with the face's tilt when the settings fit it).
    pub fn height_at(
        &self,
        left: &GrayImage,
        right: &GrayImage,
        grasp_px: [f32; 2],
    ) -> Result<GraspHeight, DepthRefusal> {
        self.measure(left, right, grasp_px, self.params.fit_face)
    }

    /// The height at `grasp_px` with the top face's tilt.
    pub fn height_and_tilt_at(
        &self,
        left: &GrayImage,
        right: &GrayImage,
        grasp_px: [f32; 2],
    ) -> Result<GraspHeight, DepthRefusal> {
        self.measure(left, right, grasp_px, true)
    }

    /// The height at `grasp_px` with the left-right check loosened to
    /// `max_left_right_px`: what the loop picks a candidate at whose match
    /// the strict check refused, rather than at the table plane's Z.
    pub fn loose_height_at(
        &self,
        left: &GrayImage,
        right: &GrayImage,
        grasp_px: [f32; 2],
        max_left_right_px: f64,
    ) -> Result<GraspHeight, DepthRefusal> {
        let params = DepthParams { max_left_right_px, ..self.params };
        self.measure_with(left, right, grasp_px, &params)
    }

    /// The height at a point of a survey grid (where a stir looks for a
    /// raised pile), matched with the default ring and uniqueness margin
    /// whatever the grasp settings: a grid point is not a nut's centre, and
    /// the wider ring, which takes in a nut's outline from off its centre,
    /// finds a stacked pair the grasp ring may refuse.
    pub fn survey_height_at(
        &self,
        left: &GrayImage,
        right: &GrayImage,
        at_px: [f32; 2],
    ) -> Result<GraspHeight, DepthRefusal> {
        let shipped = DepthParams::default();
        let params = DepthParams {
            outer_radius_mm: shipped.outer_radius_mm,
            min_uniqueness: shipped.min_uniqueness,
            fit_face: false,
            retry_ring: None,
            ..self.params
        };
        self.measure_with(left, right, at_px, &params)
    }

    fn measure(
        &self,
        left: &GrayImage,
        right: &GrayImage,
        grasp_px: [f32; 2],
        fit_face: bool,
    ) -> Result<GraspHeight, DepthRefusal> {
        self.measure_with(left, right, grasp_px, &DepthParams { fit_face, ..self.params })
    }

    fn measure_with(
        &self,
        left: &GrayImage,
        right: &GrayImage,
        grasp_px: [f32; 2],
        params: &DepthParams,
    ) -> Result<GraspHeight, DepthRefusal> {
        let raw =
            [f64::from(grasp_px[0]) + self.crop_origin[0], f64::from(grasp_px[1]) + self.crop_origin[1]];
        let ray = self.rect.calibration.left.from_pixel(raw[0], raw[1]);
        // The depths (along the rectified axis) of the lowest and highest
        // plausible point on this pixel's ray, with a margin for the ring.
        let depth = |h: f64| mul(&self.rect.rect, self.markers.plane.along_ray(ray, h))[2];
        let (near, far) = (depth(self.limits.highest_mm), depth(self.limits.lowest_mm));
        if !(near.is_finite() && far.is_finite() && near > 0.0) {
            return Err(DepthRefusal::OutOfView);
        }
        let params =
            DepthParams { min_depth_mm: near.min(far) - 2.0, max_depth_mm: near.max(far) + 2.0, ..*params };
        let depth = match (depth_at(&self.rect, left, right, raw, &params), params.retry_ring) {
            (Ok(depth), _) => depth,
            (Err(refused), None) => return Err(refused),
            // The first refusal is the one reported when the second ring
            // gives no depth either.
            (Err(refused), Some((outer_radius_mm, min_uniqueness))) => {
                let second = DepthParams { outer_radius_mm, min_uniqueness, retry_ring: None, ..params };
                depth_at(&self.rect, left, right, raw, &second).map_err(|_| refused)?
            }
        };
        let height_mm = self.markers.plane.height_mm(depth.point_mm);
        if !(self.limits.lowest_mm..=self.limits.highest_mm).contains(&height_mm) {
            return Err(DepthRefusal::Implausible { height_mm });
        }
        let tilt_deg = depth.face.map(|FaceFit { normal, .. }| {
            dot(normal, self.markers.plane.normal).abs().min(1.0).acos().to_degrees()
        });
        Ok(GraspHeight { height_mm, robot_xy: self.markers.robot_xy(depth.point_mm), tilt_deg, depth })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Markers on the plane 300 mm in front of a camera tilted 10° about
    /// its x axis, robot XY turned 90° from the camera's.
    fn markers(camera: &Intrinsics) -> (Vec<PointPair>, impl Fn([f64; 2]) -> [f64; 3]) {
        let (s, c) = 10f64.to_radians().sin_cos();
        let on_plane = move |[x, y]: [f64; 2]| {
            // Robot (x, y) → plane axes (−y, x), the plane tilted about x.
            let (px, py) = (-y, x);
            [px, py * c, 300.0 + py * s]
        };
        let mut pairs = Vec::new();
        for i in 0..4 {
            for j in 0..4 {
                let robot = [-60.0 + 40.0 * f64::from(i), -45.0 + 30.0 * f64::from(j)];
                let p = on_plane(robot);
                pairs.push(PointPair { pixel: camera.to_pixel(p[0] / p[2], p[1] / p[2]), robot_mm: robot });
            }
        }
        (pairs, on_plane)
    }

    #[test]
    fn the_markers_plane_comes_from_the_hand_eye_pairs() {
        let camera = Intrinsics { k1: -0.05, ..Intrinsics::pinhole(1000.0, 320.0, 240.0) };
        let (pairs, on_plane) = markers(&camera);
        let found = MarkerPlane::from_pairs(&pairs, &camera).expect("fits");
        assert!(found.plane.rms_mm < 1e-6, "{found:?}");
        let plane = found.plane;
        assert!(plane.height_mm(on_plane([10.0, 5.0])).abs() < 1e-6);
        // 12 mm up the normal, towards the camera.
        let p = on_plane([10.0, 5.0]);
        let lifted = [0, 1, 2].map(|i| p[i] + 12.0 * plane.normal[i]);
        assert!((plane.height_mm(lifted) - 12.0).abs() < 1e-6);
        assert!(plane.normal[2] < 0.0, "towards the camera: {plane:?}");
        // A point 12 mm up keeps the robot XY of its foot.
        let xy = found.robot_xy(lifted);
        assert!((xy[0] - 10.0).abs() < 1e-6 && (xy[1] - 5.0).abs() < 1e-6, "{xy:?}");
        // The point 12 mm up on the ray through a pixel.
        let ray = camera.from_pixel(300.0, 200.0);
        assert!((plane.height_mm(plane.along_ray(ray, 12.0)) - 12.0).abs() < 1e-6);
    }

    #[test]
    fn markers_seen_through_another_cameras_lens_are_refused() {
        let camera = Intrinsics::pinhole(1000.0, 320.0, 240.0);
        let (pairs, _) = markers(&camera);
        let wrong = Intrinsics { fx: 700.0, ..camera };
        let e = MarkerPlane::from_pairs(&pairs, &wrong).expect_err("axes stretched 30 %");
        assert!(e.to_string().contains("not this camera's"), "{e}");
    }
}
