//! The camera: how a world point reaches a pixel and which ray a pixel sees.
//!
//! Two models. [`Camera::Overhead`] is the paper presets' camera: straight
//! down, orthographic, a fixed number of pixels per millimetre, so every
//! part is seen from directly above at the same size. [`Pinhole`] is a real
//! camera: a centre of projection at some height, a small tilt, a focal
//! length in pixels, a principal point that need not be the frame's centre
//! (the frame is a crop of a larger sensor) and Brown–Conrady radial
//! distortion; parts away from the optical axis show their sides, and
//! higher parts look larger. A stereo pair is two pinholes a baseline apart
//! along the camera's x axis ([`Pinhole::shifted`]).
//!
//! World coordinates are millimetres, x to the right of the image, y down
//! the image, z up from the table; pixel `(u, v)` has its centre at
//! `(u + 0.5, v + 0.5)`.

use crate::geometry::Vec3;

/// The ZED 2i's focal length at HD1080 (1920×1080 per eye), pixels: the
/// camera the paper mounts 0.33 m above the workspace.
pub const ZED2I_HD1080_FOCAL_PX: f64 = 1060.0;

/// The ZED 2i's stereo baseline, mm.
pub const ZED2I_BASELINE_MM: f64 = 120.0;

/// A pinhole camera with radial distortion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pinhole {
    /// Centre of projection, world mm.
    pub position: Vec3,
    /// The camera's x (image right), y (image down) and z (optical axis,
    /// forward) axes in world coordinates, unit length and orthogonal.
    pub axes: [Vec3; 3],
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x in the frame, pixels.
    pub cx: f64,
    /// Principal point y in the frame, pixels.
    pub cy: f64,
    /// Radial distortion coefficient of r² (negative: barrel).
    pub k1: f64,
    /// Radial distortion coefficient of r⁴.
    pub k2: f64,
}

/// How the frame is formed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Camera {
    /// Straight down, orthographic: world `(x, y)` mm is pixel `(x·ppm, y·ppm)`.
    Overhead {
        /// Pixels per millimetre.
        ppm: f64,
    },
    /// A real camera.
    Pinhole(Pinhole),
}

/// Rotation by `angle` radians about the unit `axis` (Rodrigues) applied to `v`.
fn rotate_about(v: Vec3, axis: Vec3, angle: f64) -> Vec3 {
    let (s, c) = angle.sin_cos();
    let cross =
        Vec3::new(axis.y * v.z - axis.z * v.y, axis.z * v.x - axis.x * v.z, axis.x * v.y - axis.y * v.x);
    v * c + cross * s + axis * (axis.dot(v) * (1.0 - c))
}

impl Pinhole {
    /// A camera at `position` looking straight down (image x along world x,
    /// image y along world y), then tilted by `tilt` radians about the
    /// horizontal axis at angle `tilt_axis`, with square pixels of focal
    /// length `focal_px` and no distortion.
    pub fn looking_down(
        position: Vec3,
        focal_px: f64,
        (cx, cy): (f64, f64),
        tilt: f64,
        tilt_axis: f64,
    ) -> Self {
        let axis = Vec3::new(tilt_axis.cos(), tilt_axis.sin(), 0.0);
        let axes = [Vec3::new(1.0, 0.0, 0.0), Vec3::new(0.0, 1.0, 0.0), Vec3::new(0.0, 0.0, -1.0)]
            .map(|a| rotate_about(a, axis, tilt));
        Self { position, axes, fx: focal_px, fy: focal_px, cx, cy, k1: 0.0, k2: 0.0 }
    }

    /// The same camera moved `baseline` mm along its own x axis: the right
    /// eye of a stereo pair whose left eye is `self`.
    pub fn shifted(&self, baseline: f64) -> Self {
        Self { position: self.position + self.axes[0] * baseline, ..*self }
    }

    /// Distorts normalised image coordinates.
    fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let f = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        (x * f, y * f)
    }

    /// Undoes [`Pinhole::distort`] by fixed-point iteration (exact for no
    /// distortion; converges for the mild distortion of real lenses).
    fn undistort(&self, xd: f64, yd: f64) -> (f64, f64) {
        if self.k1 == 0.0 && self.k2 == 0.0 {
            return (xd, yd);
        }
        let (mut x, mut y) = (xd, yd);
        for _ in 0..8 {
            let r2 = x * x + y * y;
            let f = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
            (x, y) = (xd / f, yd / f);
        }
        (x, y)
    }

    /// The unit direction (world) of the ray through frame point `(u, v)`.
    pub fn direction(&self, u: f64, v: f64) -> Vec3 {
        let (x, y) = self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        (self.axes[0] * x + self.axes[1] * y + self.axes[2]).normalized()
    }

    /// The frame point `(u, v)` where world point `p` appears, or `None`
    /// behind the camera.
    pub fn project(&self, p: Vec3) -> Option<[f64; 2]> {
        let d = p - self.position;
        let z = d.dot(self.axes[2]);
        if z <= 1e-9 {
            return None;
        }
        let (x, y) = self.distort(d.dot(self.axes[0]) / z, d.dot(self.axes[1]) / z);
        Some([self.cx + self.fx * x, self.cy + self.fy * y])
    }

    /// Where the ray through `(u, v)` meets the horizontal plane at height `z`.
    pub fn on_plane(&self, u: f64, v: f64, z: f64) -> Option<Vec3> {
        let d = self.direction(u, v);
        if d.z.abs() < 1e-12 {
            return None;
        }
        let t = (z - self.position.z) / d.z;
        (t > 0.0).then(|| self.position + d * t)
    }
}

impl Camera {
    /// The ray seen at frame point `(u, v)`: origin and unit direction.
    /// The overhead camera's rays start 1 m up.
    pub fn ray(&self, u: f64, v: f64) -> (Vec3, Vec3) {
        match self {
            Camera::Overhead { ppm } => (Vec3::new(u / ppm, v / ppm, 1000.0), Vec3::new(0.0, 0.0, -1.0)),
            Camera::Pinhole(p) => (p.position, p.direction(u, v)),
        }
    }

    /// The frame point where world point `p` appears (`None` behind a pinhole).
    pub fn project(&self, p: Vec3) -> Option<[f64; 2]> {
        match self {
            Camera::Overhead { ppm } => Some([p.x * ppm, p.y * ppm]),
            Camera::Pinhole(c) => c.project(p),
        }
    }

    /// Pixels per millimetre of a surface at height `z` facing the camera,
    /// at frame point `(u, v)`: measured by projecting a 1 mm step.
    pub fn pixels_per_mm_at(&self, u: f64, v: f64, z: f64) -> f64 {
        match self {
            Camera::Overhead { ppm } => *ppm,
            Camera::Pinhole(c) => {
                let Some(p) = c.on_plane(u, v, z) else { return 0.0 };
                let (a, b) = (c.project(p), c.project(p + Vec3::new(1.0, 0.0, 0.0)));
                let (a2, b2) = (a, c.project(p + Vec3::new(0.0, 1.0, 0.0)));
                match (a, b, a2, b2) {
                    (Some(a), Some(b), Some(_), Some(b2)) => {
                        let sx = (b[0] - a[0]).hypot(b[1] - a[1]);
                        let sy = (b2[0] - a[0]).hypot(b2[1] - a[1]);
                        (sx * sy).sqrt()
                    }
                    _ => 0.0,
                }
            }
        }
    }

    /// The frame pixels `(x0..x1, y0..y1)` of a `width × height` frame that
    /// hold everything of a sphere of `radius` around `centre` (plus a
    /// pixel), clipped to the frame.
    pub fn sphere_window(
        &self,
        centre: Vec3,
        radius: f64,
        width: usize,
        height: usize,
    ) -> (std::ops::Range<usize>, std::ops::Range<usize>) {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for k in 0..8 {
            let corner = |bit: usize| if k & bit == 0 { -radius } else { radius };
            let p = centre + Vec3::new(corner(1), corner(2), corner(4));
            let Some(q) = self.project(p) else { return (0..0, 0..0) };
            for i in 0..2 {
                lo[i] = lo[i].min(q[i]);
                hi[i] = hi[i].max(q[i]);
            }
        }
        let span = |lo: f64, hi: f64, limit: usize| {
            ((lo - 1.0).floor().max(0.0) as usize).min(limit)
                ..((hi + 1.0).ceil().max(0.0) as usize).min(limit)
        };
        (span(lo[0], hi[0], width), span(lo[1], hi[1], height))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(k1: f64) -> Pinhole {
        Pinhole {
            k1,
            ..Pinhole::looking_down(Vec3::new(100.0, 70.0, 330.0), 1060.0, (320.0, 240.0), 0.05, 0.7)
        }
    }

    #[test]
    fn a_pixel_ray_projects_back_to_its_pixel() {
        for k1 in [0.0, -0.2] {
            let c = camera(k1);
            for (u, v) in [(0.5, 0.5), (320.0, 240.0), (639.5, 479.5), (100.0, 400.0)] {
                let p = c.on_plane(u, v, 6.5).expect("the table is in front");
                let [pu, pv] = c.project(p).expect("in front");
                assert!(
                    (pu - u).abs() < 1e-6 && (pv - v).abs() < 1e-6,
                    "k1 {k1}: ({u}, {v}) -> ({pu}, {pv})"
                );
            }
        }
    }

    #[test]
    fn looking_straight_down_the_scale_is_focal_over_distance() {
        let c = Pinhole::looking_down(Vec3::new(0.0, 0.0, 330.0), 1060.0, (320.0, 240.0), 0.0, 0.0);
        let cam = Camera::Pinhole(c);
        let ppm = cam.pixels_per_mm_at(320.0, 240.0, 0.0);
        assert!((ppm - 1060.0 / 330.0).abs() < 1e-6, "{ppm}");
        assert!(cam.pixels_per_mm_at(320.0, 240.0, 30.0) > ppm, "higher parts look larger");
        let [u, v] = c.project(Vec3::new(10.0, -5.0, 0.0)).expect("in front");
        assert!((u - (320.0 + 10.0 * ppm)).abs() < 1e-9 && (v - (240.0 - 5.0 * ppm)).abs() < 1e-9);
        assert!(c.project(Vec3::new(0.0, 0.0, 400.0)).is_none(), "behind the camera");
        let right = c.shifted(ZED2I_BASELINE_MM);
        let [ur, _] = right.project(Vec3::new(10.0, -5.0, 0.0)).expect("in front");
        assert!((u - ur - 1060.0 * 120.0 / 330.0).abs() < 1e-6, "disparity f·B/Z");
    }

    #[test]
    fn the_sphere_window_holds_the_sphere() {
        let cam = Camera::Pinhole(camera(-0.1));
        let centre = Vec3::new(60.0, 50.0, 5.0);
        let (xs, ys) = cam.sphere_window(centre, 8.0, 640, 480);
        for k in 0..64 {
            let a = f64::from(k) * std::f64::consts::TAU / 64.0;
            let p = centre + Vec3::new(8.0 * a.cos(), 8.0 * a.sin(), 0.0);
            let [u, v] = cam.project(p).expect("in front");
            assert!(
                xs.contains(&(u as usize)) && ys.contains(&(v as usize)),
                "{u} {v} outside {xs:?} {ys:?}"
            );
        }
        let overhead = Camera::Overhead { ppm: 3.4 };
        assert_eq!(overhead.project(Vec3::new(10.0, 20.0, 3.0)), Some([34.0, 68.0]));
        let (o, d) = overhead.ray(34.0, 68.0);
        assert!((o.x - 10.0).abs() < 1e-12 && d.z == -1.0);
    }
}
