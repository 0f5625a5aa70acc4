//! A stereo camera's calibration and the rectification it gives.
//!
//! **Reading the ZED's factory file.** `SN<serial>.conf` is an INI file
//! with a `[LEFT_CAM_<RES>]` and a `[RIGHT_CAM_<RES>]` section per
//! resolution (`fx fy cx cy k1 k2 p1 p2 k3`, pixels, Brown–Conrady
//! distortion) and a `[STEREO]` section with `Baseline`, `TY`, `TZ` (mm) and
//! `RX_<RES>`, `CV_<RES>`, `RZ_<RES>` (radians). We read `(Baseline, TY,
//! TZ)` as the right eye's centre in the left eye's coordinates (x right,
//! y down, z forward) and `(RX, CV, RZ)` as the Rodrigues vector of the
//! right eye's orientation in the left's. Resolutions per eye: 2K
//! 2208×1242, FHD 1920×1080, HD 1280×720, VGA 672×376.
//!
//! **Crops.** The cell detects in a crop of the left frame; the right crop
//! is taken where the same workspace lies in the right frame (a disparity
//! further left). A crop moves an eye's principal point and nothing else
//! ([`StereoCalibration::cropped`]).
//!
//! **Rectification** ([`Rectified`]) turns both eyes to one orientation
//! whose x axis runs along the baseline (Fusiello's construction: the new
//! z axis is the mean of the two optical axes made orthogonal to the
//! baseline), with one focal length, so that a point lies on the same row
//! of both rectified images and its depth is `f·B/d`. Nothing is remapped
//! as a whole image: the matcher samples the raw frames through
//! [`Rectified::left_raw`] and [`Rectified::right_raw`].

use std::collections::HashMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// What can be wrong with a stereo calibration.
#[derive(Debug, Error, PartialEq)]
pub enum StereoError {
    /// The file could not be read.
    #[error("stereo calibration {path}: {message}")]
    Read {
        /// The file.
        path: String,
        /// Why.
        message: String,
    },
    /// A key is missing or not a number.
    #[error("stereo calibration: [{section}] {key} is {problem}")]
    Field {
        /// The INI section.
        section: String,
        /// The key.
        key: String,
        /// `missing` or `not a number: ...`.
        problem: String,
    },
    /// The frames are not a size the calibration covers.
    #[error("stereo calibration: no resolution of {width}×{height} per eye (the ZED's are 2208×1242, 1920×1080, 1280×720 and 672×376)")]
    Resolution {
        /// Width asked for.
        width: u32,
        /// Height asked for.
        height: u32,
    },
    /// The factory file lists no calibration for the frames' resolution.
    #[error("stereo calibration: the file has no {name} section for {width}×{height} frames per eye (it lists: {listed}); set the camera to a resolution it has")]
    NoSection {
        /// The resolution's name in the file.
        name: String,
        /// Frame width per eye.
        width: u32,
        /// Frame height.
        height: u32,
        /// The resolutions it does list.
        listed: String,
    },
    /// The frames are not the size the calibration was made for.
    #[error("the stereo calibration is for {want:?} frames, the camera gives {got:?}: recalibrate or fix the crop")]
    FrameSize {
        /// The calibration's size.
        want: [u32; 2],
        /// The frames'.
        got: [u32; 2],
    },
    /// The values cannot describe a stereo pair.
    #[error("stereo calibration: {0}")]
    Degenerate(String),
}

/// One eye's pinhole intrinsics with Brown–Conrady distortion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Radial distortion of r².
    #[serde(default)]
    pub k1: f64,
    /// Radial distortion of r⁴.
    #[serde(default)]
    pub k2: f64,
    /// Tangential distortion.
    #[serde(default)]
    pub p1: f64,
    /// Tangential distortion.
    #[serde(default)]
    pub p2: f64,
    /// Radial distortion of r⁶.
    #[serde(default)]
    pub k3: f64,
}

impl Intrinsics {
    /// An undistorted pinhole.
    pub fn pinhole(f: f64, cx: f64, cy: f64) -> Self {
        Self { fx: f, fy: f, cx, cy, k1: 0.0, k2: 0.0, p1: 0.0, p2: 0.0, k3: 0.0 }
    }

    /// The pixel where normalised undistorted coordinates `(x, y)` appear.
    pub fn to_pixel(&self, x: f64, y: f64) -> [f64; 2] {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        [self.cx + self.fx * xd, self.cy + self.fy * yd]
    }

    /// The normalised undistorted coordinates seen at pixel `(u, v)`
    /// (fixed-point iteration, good for the mild distortion of real lenses).
    pub fn from_pixel(&self, u: f64, v: f64) -> [f64; 2] {
        let (xd, yd) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            (x, y) = ((xd - dx) / radial, (yd - dy) / radial);
        }
        [x, y]
    }

    fn check(&self, eye: &str) -> Result<(), StereoError> {
        let all = [self.fx, self.fy, self.cx, self.cy, self.k1, self.k2, self.p1, self.p2, self.k3];
        if !all.iter().all(|v| v.is_finite()) || self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(StereoError::Degenerate(format!(
                "the {eye} eye's intrinsics {self:?} are not a camera"
            )));
        }
        Ok(())
    }
}

/// A 3×3 matrix, rows.
pub type Mat3 = [[f64; 3]; 3];

pub(super) fn mul(m: &Mat3, v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|r| m[r][0] * v[0] + m[r][1] * v[1] + m[r][2] * v[2])
}

pub(super) fn transpose(m: &Mat3) -> Mat3 {
    std::array::from_fn(|r| std::array::from_fn(|c| m[c][r]))
}

pub(super) fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

pub(super) fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub(super) fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

pub(super) fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a);
    a.map(|v| v / n)
}

/// The rotation matrix of Rodrigues vector `r` (axis times angle, radians).
pub fn rodrigues(r: [f64; 3]) -> Mat3 {
    let theta = norm(r);
    if theta < 1e-12 {
        return [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
    }
    let [x, y, z] = r.map(|v| v / theta);
    let (s, c) = theta.sin_cos();
    let t = 1.0 - c;
    [
        [c + x * x * t, x * y * t - z * s, x * z * t + y * s],
        [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
        [z * x * t - y * s, z * y * t + x * s, c + z * z * t],
    ]
}

/// Both eyes of a stereo camera at one frame size.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StereoCalibration {
    /// Width and height of each eye's frame (or crop), pixels.
    pub image_size: [u32; 2],
    /// The left eye (the frame the cell detects in).
    pub left: Intrinsics,
    /// The right eye.
    pub right: Intrinsics,
    /// The right eye's axes in the left eye's coordinates (columns):
    /// `X_left = rotation · X_right + translation_mm`.
    pub rotation: Mat3,
    /// The right eye's centre in the left eye's coordinates, mm.
    pub translation_mm: [f64; 3],
    /// The right eye's frame size when it differs from `image_size` (a
    /// left crop beside a wider right frame); unset, the same.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub right_image_size: Option<[u32; 2]>,
}

/// The ZED's resolutions per eye and their names in its file.
const ZED_RESOLUTIONS: [(&str, [u32; 2]); 4] =
    [("2K", [2208, 1242]), ("FHD", [1920, 1080]), ("HD", [1280, 720]), ("VGA", [672, 376])];

/// `[section] key = value` of an INI text, sections and keys as written.
fn parse_ini(text: &str) -> HashMap<(String, String), String> {
    let mut section = String::new();
    let mut out = HashMap::new();
    for line in text.lines() {
        let line = line.split(['#', ';']).next().unwrap_or("").trim();
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            section = name.trim().to_string();
        } else if let Some((k, v)) = line.split_once('=') {
            out.insert((section.clone(), k.trim().to_string()), v.trim().to_string());
        }
    }
    out
}

impl StereoCalibration {
    /// Reads the ZED's factory file for frames of `image_size` per eye (one
    /// of its resolutions; crop afterwards with [`Self::cropped`]).
    pub fn from_zed_conf(text: &str, image_size: [u32; 2]) -> Result<Self, StereoError> {
        let (res, _) = ZED_RESOLUTIONS
            .iter()
            .find(|(_, size)| *size == image_size)
            .ok_or(StereoError::Resolution { width: image_size[0], height: image_size[1] })?;
        let ini = parse_ini(text);
        if !ini.keys().any(|(section, _)| *section == format!("LEFT_CAM_{res}")) {
            let listed: Vec<&str> = ZED_RESOLUTIONS
                .iter()
                .map(|(name, _)| *name)
                .filter(|name| ini.keys().any(|(section, _)| *section == format!("LEFT_CAM_{name}")))
                .collect();
            return Err(StereoError::NoSection {
                name: res.to_string(),
                width: image_size[0],
                height: image_size[1],
                listed: if listed.is_empty() { "none".into() } else { listed.join(", ") },
            });
        }
        let get = |section: &str, key: &str| -> Result<f64, StereoError> {
            let field =
                |problem: String| StereoError::Field { section: section.into(), key: key.into(), problem };
            let raw =
                ini.get(&(section.to_string(), key.to_string())).ok_or_else(|| field("missing".into()))?;
            raw.parse::<f64>().map_err(|_| field(format!("not a number: {raw:?}")))
        };
        let eye = |side: &str| -> Result<Intrinsics, StereoError> {
            let s = format!("{side}_CAM_{res}");
            let opt =
                |k: &str| if ini.contains_key(&(s.clone(), k.to_string())) { get(&s, k) } else { Ok(0.0) };
            Ok(Intrinsics {
                fx: get(&s, "fx")?,
                fy: get(&s, "fy")?,
                cx: get(&s, "cx")?,
                cy: get(&s, "cy")?,
                k1: opt("k1")?,
                k2: opt("k2")?,
                p1: opt("p1")?,
                p2: opt("p2")?,
                k3: opt("k3")?,
            })
        };
        let (left, right) = (eye("LEFT")?, eye("RIGHT")?);
        let rotation = rodrigues([
            get("STEREO", &format!("RX_{res}"))?,
            get("STEREO", &format!("CV_{res}"))?,
            get("STEREO", &format!("RZ_{res}"))?,
        ]);
        let translation_mm = [get("STEREO", "Baseline")?, get("STEREO", "TY")?, get("STEREO", "TZ")?];
        let c = Self { image_size, left, right, rotation, translation_mm, right_image_size: None };
        c.check()?;
        Ok(c)
    }

    /// Reads a calibration file: the ZED's `.conf` (for `image_size`), or
    /// our JSON (which must be for `image_size`).
    pub fn load(path: &Path, image_size: [u32; 2]) -> Result<Self, StereoError> {
        let read = |message: String| StereoError::Read { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| read(e.to_string()))?;
        if path.extension().is_some_and(|e| e == "json") {
            let c: Self = serde_json::from_str(&text).map_err(|e| read(e.to_string()))?;
            c.check()?;
            c.check_size(image_size)?;
            Ok(c)
        } else {
            Self::from_zed_conf(&text, image_size)
        }
    }

    /// The calibration of crops of `size` whose top-left corners lie at
    /// `left_origin` and `right_origin` in the eyes' frames.
    pub fn cropped(&self, left_origin: [f64; 2], right_origin: [f64; 2], size: [u32; 2]) -> Self {
        let shift = |i: &Intrinsics, o: [f64; 2]| Intrinsics { cx: i.cx - o[0], cy: i.cy - o[1], ..*i };
        Self {
            image_size: size,
            left: shift(&self.left, left_origin),
            right: shift(&self.right, right_origin),
            right_image_size: None,
            ..self.clone()
        }
    }

    /// Refuses frames of another size than the calibration's (the left
    /// eye's, and the right's where it differs).
    pub fn check_size(&self, got: [u32; 2]) -> Result<(), StereoError> {
        if got == self.image_size {
            Ok(())
        } else {
            Err(StereoError::FrameSize { want: self.image_size, got })
        }
    }

    /// Refuses a pair whose left or right frame is of another size than
    /// the calibration's.
    pub fn check_sizes(&self, left: [u32; 2], right: [u32; 2]) -> Result<(), StereoError> {
        self.check_size(left)?;
        let want = self.right_image_size.unwrap_or(self.image_size);
        if right == want {
            Ok(())
        } else {
            Err(StereoError::FrameSize { want, got: right })
        }
    }

    /// Checks the values describe two cameras some distance apart.
    fn check(&self) -> Result<(), StereoError> {
        self.left.check("left")?;
        self.right.check("right")?;
        let all = self.rotation.iter().flatten().chain(&self.translation_mm);
        if !all.into_iter().all(|v| v.is_finite()) {
            return Err(StereoError::Degenerate("the stereo pose is not finite".into()));
        }
        if norm(self.translation_mm) < 1.0 {
            return Err(StereoError::Degenerate(format!(
                "the baseline {:?} mm is under 1 mm",
                self.translation_mm
            )));
        }
        Ok(())
    }

    /// The rectification of this pair.
    pub fn rectify(&self) -> Result<Rectified, StereoError> {
        self.check()?;
        let e1 = unit(self.translation_mm);
        let z_right = [self.rotation[0][2], self.rotation[1][2], self.rotation[2][2]];
        let z_mean = [z_right[0], z_right[1], 1.0 + z_right[2]];
        let e2 = cross(z_mean, e1);
        if norm(e2) < 1e-6 {
            return Err(StereoError::Degenerate("the baseline runs along the optical axis".into()));
        }
        let e2 = unit(e2);
        let e3 = cross(e1, e2);
        let f = (self.left.fy + self.right.fy) / 2.0;
        Ok(Rectified {
            rect: [e1, e2, e3],
            f,
            cx_left: self.left.cx,
            cx_right: self.right.cx,
            cy: self.left.cy,
            baseline_mm: norm(self.translation_mm),
            calibration: self.clone(),
        })
    }
}

/// A rectified pair: where each rectified pixel lies in the raw frames.
#[derive(Debug, Clone, PartialEq)]
pub struct Rectified {
    /// Rows: the rectified axes in the left eye's coordinates
    /// (`X_rect = rect · X_left`).
    pub rect: Mat3,
    /// The rectified focal length, pixels.
    pub f: f64,
    /// The rectified left image's principal point x.
    pub cx_left: f64,
    /// The rectified right image's principal point x (a right crop's
    /// offset stays in it).
    pub cx_right: f64,
    /// Both rectified images' principal point y.
    pub cy: f64,
    /// The distance between the eyes, mm.
    pub baseline_mm: f64,
    /// What it was made from.
    pub calibration: StereoCalibration,
}

impl Rectified {
    fn ray(&self, u: f64, v: f64) -> [f64; 3] {
        mul(&transpose(&self.rect), [(u - self.cx_left) / self.f, (v - self.cy) / self.f, 1.0])
    }

    /// The raw left pixel seen at rectified left pixel `(u, v)`.
    pub fn left_raw(&self, u: f64, v: f64) -> [f64; 2] {
        let r = self.ray(u, v);
        self.calibration.left.to_pixel(r[0] / r[2], r[1] / r[2])
    }

    /// The raw right pixel seen at rectified right pixel `(u, v)`.
    pub fn right_raw(&self, u: f64, v: f64) -> [f64; 2] {
        let left = mul(&transpose(&self.rect), [(u - self.cx_right) / self.f, (v - self.cy) / self.f, 1.0]);
        let r = mul(&transpose(&self.calibration.rotation), left);
        self.calibration.right.to_pixel(r[0] / r[2], r[1] / r[2])
    }

    /// The rectified left pixel of raw left pixel `(u, v)`.
    pub fn left_rectified(&self, u: f64, v: f64) -> [f64; 2] {
        let [x, y] = self.calibration.left.from_pixel(u, v);
        let r = mul(&self.rect, [x, y, 1.0]);
        [self.cx_left + self.f * r[0] / r[2], self.cy + self.f * r[1] / r[2]]
    }

    /// Where in the rectified right image a point seen at rectified left
    /// pixel `(u, v)` with `disparity` lies (same row).
    pub fn right_of(&self, u: f64, disparity: f64) -> f64 {
        u - self.cx_left + self.cx_right - disparity
    }

    /// The disparity of a point `depth_mm` in front of the rectified pair.
    pub fn disparity_at(&self, depth_mm: f64) -> f64 {
        self.f * self.baseline_mm / depth_mm
    }

    /// The point (left eye's coordinates, mm) seen at rectified left pixel
    /// `(u, v)` with `disparity` pixels.
    pub fn point(&self, u: f64, v: f64, disparity: f64) -> [f64; 3] {
        let z = self.f * self.baseline_mm / disparity;
        let rectified = [(u - self.cx_left) * z / self.f, (v - self.cy) * z / self.f, z];
        mul(&transpose(&self.rect), rectified)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made factory file: FHD values as a ZED 2i lists them, with a
    /// small rotation, and HD values that differ.
    pub(crate) const CONF: &str = include_str!("../../tests/data/zed_hand_made.conf");

    #[test]
    fn the_factory_file_is_read_for_the_frames_resolution() {
        let fhd = StereoCalibration::from_zed_conf(CONF, [1920, 1080]).expect("FHD");
        assert_eq!(fhd.left.fx, 1060.5);
        assert_eq!((fhd.right.cx, fhd.right.k3), (955.1, -0.005));
        assert_eq!(fhd.translation_mm, [119.93, 0.21, -0.35]);
        let hd = StereoCalibration::from_zed_conf(CONF, [1280, 720]).expect("HD");
        assert_eq!((hd.left.fx, hd.left.k1), (530.2, 0.0), "absent distortion is none");
        let expected = rodrigues([-0.0012, 0.0031, 0.0007]);
        assert_eq!(fhd.rotation, expected);
        // A rotation matrix: orthonormal columns, and about the right axes.
        for i in 0..3 {
            for j in 0..3 {
                let dot: f64 = (0..3).map(|k| expected[k][i] * expected[k][j]).sum();
                assert!((dot - if i == j { 1.0 } else { 0.0 }).abs() < 1e-12);
            }
        }
        assert!(
            (expected[0][2] - 0.0031).abs() < 1e-5 && (expected[2][0] + 0.0031).abs() < 1e-5,
            "CV turns about y"
        );
    }

    #[test]
    fn a_missing_resolution_or_key_is_a_clear_error() {
        let e = StereoCalibration::from_zed_conf(CONF, [640, 480]).expect_err("not a ZED size");
        assert!(e.to_string().contains("640×480") && e.to_string().contains("1920×1080"), "{e}");
        let e = StereoCalibration::from_zed_conf(CONF, [672, 376]).expect_err("VGA not in the file");
        assert_eq!(
            e,
            StereoError::NoSection { name: "VGA".into(), width: 672, height: 376, listed: "FHD, HD".into() }
        );
        let no_fx = CONF.replace("fx = 530.2\n", "");
        let e = StereoCalibration::from_zed_conf(&no_fx, [1280, 720]).expect_err("no fx");
        assert_eq!(
            e,
            StereoError::Field { section: "LEFT_CAM_HD".into(), key: "fx".into(), problem: "missing".into() }
        );
        let broken = CONF.replace("TY = 0.21", "TY = zero");
        let e = StereoCalibration::from_zed_conf(&broken, [1920, 1080]).expect_err("not a number");
        assert!(e.to_string().contains("[STEREO] TY is not a number"), "{e}");
        let flat = CONF
            .replace("Baseline = 119.93", "Baseline = 0")
            .replace("TY = 0.21", "TY = 0")
            .replace("TZ = -0.35", "TZ = 0");
        assert!(matches!(
            StereoCalibration::from_zed_conf(&flat, [1920, 1080]),
            Err(StereoError::Degenerate(_))
        ));
        let c = StereoCalibration::from_zed_conf(CONF, [1920, 1080]).expect("FHD").cropped(
            [600.0, 300.0],
            [200.0, 300.0],
            [640, 480],
        );
        assert_eq!(c.check_size([640, 480]), Ok(()));
        assert!(c.check_size([1280, 720]).expect_err("another size").to_string().contains("recalibrate"));
    }

    #[test]
    fn distortion_round_trips() {
        let c = StereoCalibration::from_zed_conf(CONF, [1920, 1080]).expect("FHD");
        for (u, v) in [(10.0, 20.0), (962.0, 541.0), (1900.0, 1070.0)] {
            let [x, y] = c.left.from_pixel(u, v);
            let [u2, v2] = c.left.to_pixel(x, y);
            assert!((u - u2).abs() < 1e-6 && (v - v2).abs() < 1e-6, "{u},{v} → {u2},{v2}");
        }
    }

    #[test]
    fn a_point_projected_into_both_eyes_lands_on_one_rectified_row_at_its_depth() {
        let c = StereoCalibration::from_zed_conf(CONF, [1920, 1080]).expect("FHD");
        let r = c.rectify().expect("rectifies");
        for p in [[0.0, 0.0, 330.0], [60.0, -40.0, 300.0], [-90.0, 70.0, 380.0]] {
            // Project the point into each raw eye.
            let left_raw = c.left.to_pixel(p[0] / p[2], p[1] / p[2]);
            let in_right = mul(&transpose(&c.rotation), std::array::from_fn(|i| p[i] - c.translation_mm[i]));
            let right_raw = c.right.to_pixel(in_right[0] / in_right[2], in_right[1] / in_right[2]);
            let [ul, vl] = r.left_rectified(left_raw[0], left_raw[1]);
            let back = r.left_raw(ul, vl);
            assert!((back[0] - left_raw[0]).abs() < 1e-6 && (back[1] - left_raw[1]).abs() < 1e-6);
            // Search the rectified right row for the raw right pixel.
            let want = |d: f64| {
                let [u, v] = r.right_raw(r.right_of(ul, d), vl);
                (u - right_raw[0], v - right_raw[1])
            };
            let d = r.disparity_at(mul(&r.rect, p)[2]);
            let (du, dv) = want(d);
            assert!(du.abs() < 1e-6 && dv.abs() < 1e-6, "same row at f·B/Z: {du} {dv}");
            let q = r.point(ul, vl, d);
            assert!((0..3).all(|i| (q[i] - p[i]).abs() < 1e-6), "{q:?} {p:?}");
        }
    }
}
