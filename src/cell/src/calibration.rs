//! Camera-to-robot calibration for a camera looking down on a flat
//! workspace: a homography (≥ 4 point pairs) or an affine map (≥ 3) from
//! workspace-image pixels to robot millimetres, fitted by least squares,
//! with residuals and a leave-one-out check in mm. A calibration is saved
//! with the image size and crop it belongs to, and refuses targets outside
//! the calibrated workspace polygon or the Z limits.

use std::path::Path;

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// One correspondence: a pixel of the (cropped) workspace image and the
/// robot's XY at that point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PointPair {
    /// Pixel `(u, v)` in the cropped workspace image.
    pub pixel: [f64; 2],
    /// Robot `(x, y)`, mm.
    pub robot_mm: [f64; 2],
}

/// The kind of map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MapKind {
    /// Eight degrees of freedom; needs four pairs.
    Homography,
    /// Six degrees of freedom; needs three pairs.
    Affine,
}

impl MapKind {
    /// Fewest pairs that determine the map.
    pub fn min_pairs(self) -> usize {
        match self {
            MapKind::Homography => 4,
            MapKind::Affine => 3,
        }
    }
}

/// How well the map fits its points, in mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Residuals {
    /// Root mean square over the fitted points.
    pub rms_mm: f64,
    /// Largest over the fitted points.
    pub max_mm: f64,
    /// Largest error at a point left out of the fit (leave-one-out), when
    /// there are more pairs than the minimum.
    pub held_out_max_mm: Option<f64>,
}

/// Why a calibration cannot be made or used.
#[derive(Debug, Error, PartialEq)]
pub enum CalibrationError {
    /// Too few point pairs.
    #[error("a {kind:?} needs at least {need} point pairs, got {got}")]
    TooFewPairs {
        /// Map kind.
        kind: MapKind,
        /// Pairs needed.
        need: usize,
        /// Pairs given.
        got: usize,
    },
    /// The points are collinear or repeated.
    #[error("the point pairs do not determine a map (collinear or repeated points)")]
    Degenerate,
    /// A coordinate is NaN or infinite.
    #[error("point pair {0} has a non-finite coordinate")]
    NonFinite(usize),
    /// The file cannot be read or written.
    #[error("calibration file {path}: {message}")]
    File {
        /// The file.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// Why a target is refused.
#[derive(Debug, Error, PartialEq)]
pub enum TargetError {
    /// Off the calibrated workspace polygon.
    #[error("({x:.1}, {y:.1}) mm is outside the calibrated workspace")]
    OutsideWorkspace {
        /// Robot x, mm.
        x: f64,
        /// Robot y, mm.
        y: f64,
    },
    /// Z outside the limits.
    #[error("z = {z:.1} mm is outside the limits {min:.1}..{max:.1} mm")]
    OutsideZ {
        /// Requested z.
        z: f64,
        /// Lowest allowed.
        min: f64,
        /// Highest allowed.
        max: f64,
    },
    /// The pixel is outside the image the calibration belongs to.
    #[error("pixel ({u:.1}, {v:.1}) is outside the {width}x{height} workspace image")]
    OutsideImage {
        /// Pixel u.
        u: f64,
        /// Pixel v.
        v: f64,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
    },
    /// NaN or infinite input.
    #[error("the target has a non-finite coordinate")]
    NonFinite,
}

/// A fitted pixel→robot map with the frame it belongs to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Homography or affine.
    pub kind: MapKind,
    /// Row-major 3×3 matrix: `[x, y, w]ᵀ = M [u, v, 1]ᵀ`, robot = (x/w, y/w).
    pub matrix: [[f64; 3]; 3],
    /// Size of the cropped workspace image the pixels are in.
    pub image_size: [u32; 2],
    /// Crop `[x, y, width, height]` of the camera frame, if any.
    pub crop: Option<[u32; 4]>,
    /// The calibrated workspace, a polygon in robot mm (by default the
    /// convex hull of the calibration points).
    pub workspace_mm: Vec<[f64; 2]>,
    /// Lowest and highest z a target may have, mm.
    pub z_limits_mm: [f64; 2],
    /// Fit quality.
    pub residuals: Residuals,
    /// The pairs it was fitted from.
    pub pairs: Vec<PointPair>,
}

#[allow(clippy::needless_range_loop)] // index arithmetic reads as the algebra does
/// Solves the square system `a x = b` by Gaussian elimination with partial pivoting.
fn solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for col in 0..n {
        let pivot = (col..n).max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))?;
        if a[pivot][col].abs() < 1e-12 {
            return None;
        }
        a.swap(col, pivot);
        b.swap(col, pivot);
        for row in col + 1..n {
            let f = a[row][col] / a[col][col];
            for k in col..n {
                a[row][k] -= f * a[col][k];
            }
            b[row] -= f * b[col];
        }
    }
    let mut x = vec![0.0; n];
    for row in (0..n).rev() {
        let s: f64 = (row + 1..n).map(|k| a[row][k] * x[k]).sum();
        x[row] = (b[row] - s) / a[row][row];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

#[allow(clippy::needless_range_loop)]
/// Least squares `min |A x − b|` through the normal equations.
fn least_squares(rows: &[Vec<f64>], rhs: &[f64]) -> Option<Vec<f64>> {
    let n = rows.first()?.len();
    let mut ata = vec![vec![0.0; n]; n];
    let mut atb = vec![0.0; n];
    for (row, &y) in rows.iter().zip(rhs) {
        for i in 0..n {
            atb[i] += row[i] * y;
            for j in 0..n {
                ata[i][j] += row[i] * row[j];
            }
        }
    }
    solve(ata, atb)
}

/// A similarity that moves points to zero mean and √2 mean distance (Hartley).
fn normaliser(points: &[[f64; 2]]) -> [[f64; 3]; 3] {
    let n = points.len() as f64;
    let (mx, my) = points.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0] / n, b + p[1] / n));
    let mean_dist = points.iter().map(|p| (p[0] - mx).hypot(p[1] - my)).sum::<f64>() / n;
    let s = if mean_dist > 1e-12 { std::f64::consts::SQRT_2 / mean_dist } else { 1.0 };
    [[s, 0.0, -s * mx], [0.0, s, -s * my], [0.0, 0.0, 1.0]]
}

#[allow(clippy::needless_range_loop)]
fn mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            out[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    out
}

fn invert_similarity(t: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let s = t[0][0];
    [[1.0 / s, 0.0, -t[0][2] / s], [0.0, 1.0 / s, -t[1][2] / s], [0.0, 0.0, 1.0]]
}

/// Applies a 3×3 map to a point.
pub fn apply(m: &[[f64; 3]; 3], [u, v]: [f64; 2]) -> [f64; 2] {
    let x = m[0][0] * u + m[0][1] * v + m[0][2];
    let y = m[1][0] * u + m[1][1] * v + m[1][2];
    let w = m[2][0] * u + m[2][1] * v + m[2][2];
    [x / w, y / w]
}

/// Fits the map of `kind` to `pairs` by least squares on normalised points.
pub fn fit_matrix(kind: MapKind, pairs: &[PointPair]) -> Result<[[f64; 3]; 3], CalibrationError> {
    if pairs.len() < kind.min_pairs() {
        return Err(CalibrationError::TooFewPairs { kind, need: kind.min_pairs(), got: pairs.len() });
    }
    if let Some(i) = pairs.iter().position(|p| !p.pixel.iter().chain(&p.robot_mm).all(|v| v.is_finite())) {
        return Err(CalibrationError::NonFinite(i));
    }
    let src: Vec<[f64; 2]> = pairs.iter().map(|p| p.pixel).collect();
    let dst: Vec<[f64; 2]> = pairs.iter().map(|p| p.robot_mm).collect();
    let (ts, td) = (normaliser(&src), normaliser(&dst));
    let mut rows = Vec::new();
    let mut rhs = Vec::new();
    for (s, d) in src.iter().zip(&dst) {
        let [u, v] = apply(&ts, *s);
        let [x, y] = apply(&td, *d);
        match kind {
            MapKind::Homography => {
                rows.push(vec![u, v, 1.0, 0.0, 0.0, 0.0, -u * x, -v * x]);
                rhs.push(x);
                rows.push(vec![0.0, 0.0, 0.0, u, v, 1.0, -u * y, -v * y]);
                rhs.push(y);
            }
            MapKind::Affine => {
                rows.push(vec![u, v, 1.0, 0.0, 0.0, 0.0]);
                rhs.push(x);
                rows.push(vec![0.0, 0.0, 0.0, u, v, 1.0]);
                rhs.push(y);
            }
        }
    }
    let h = least_squares(&rows, &rhs).ok_or(CalibrationError::Degenerate)?;
    let normalised = match kind {
        MapKind::Homography => [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [h[6], h[7], 1.0]],
        MapKind::Affine => [[h[0], h[1], h[2]], [h[3], h[4], h[5]], [0.0, 0.0, 1.0]],
    };
    let mut m = mul(&invert_similarity(&td), &mul(&normalised, &ts));
    let scale = m[2][2];
    if scale.abs() < 1e-12 || !scale.is_finite() {
        return Err(CalibrationError::Degenerate);
    }
    for row in &mut m {
        for v in row.iter_mut() {
            *v /= scale;
        }
    }
    // A homography from near-collinear points fits but is wild; check the
    // pixel points span an area.
    if convex_hull(&src).len() < 3 {
        return Err(CalibrationError::Degenerate);
    }
    Ok(m)
}

/// Convex hull (counter-clockwise, no collinear points) by the monotone chain.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross =
        |o: [f64; 2], a: [f64; 2], b: [f64; 2]| (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0]);
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for pass in 0..2 {
        let start = hull.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> =
            if pass == 0 { Box::new(p.iter()) } else { Box::new(p.iter().rev()) };
        for &q in iter {
            while hull.len() >= start + 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 1e-9 {
                hull.pop();
            }
            hull.push(q);
        }
        hull.pop();
    }
    hull
}

/// Whether `p` lies inside or on the polygon (even–odd rule, edges count as inside).
pub fn inside_polygon(polygon: &[[f64; 2]], p: [f64; 2]) -> bool {
    if polygon.len() < 3 {
        return false;
    }
    let mut inside = false;
    for i in 0..polygon.len() {
        let (a, b) = (polygon[i], polygon[(i + 1) % polygon.len()]);
        // On the edge (within 1e-6 mm) counts as inside.
        let cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
        let within = (p[0] - a[0]) * (p[0] - b[0]) <= 1e-9 && (p[1] - a[1]) * (p[1] - b[1]) <= 1e-9;
        if cross.abs() < 1e-6 && within {
            return true;
        }
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

fn errors_mm(m: &[[f64; 3]; 3], pairs: &[PointPair]) -> Vec<f64> {
    pairs
        .iter()
        .map(|p| {
            let q = apply(m, p.pixel);
            (q[0] - p.robot_mm[0]).hypot(q[1] - p.robot_mm[1])
        })
        .collect()
}

impl Calibration {
    /// Fits a calibration and measures it. The workspace is the convex hull
    /// of the robot points unless `workspace_mm` names one.
    pub fn fit(
        kind: MapKind,
        pairs: &[PointPair],
        image_size: [u32; 2],
        crop: Option<[u32; 4]>,
        workspace_mm: Option<Vec<[f64; 2]>>,
        z_limits_mm: [f64; 2],
    ) -> Result<Calibration, CalibrationError> {
        let matrix = fit_matrix(kind, pairs)?;
        let errors = errors_mm(&matrix, pairs);
        let rms_mm = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
        let max_mm = errors.iter().copied().fold(0.0, f64::max);
        let held_out_max_mm = (pairs.len() > kind.min_pairs())
            .then(|| {
                (0..pairs.len())
                    .filter_map(|i| {
                        let rest: Vec<PointPair> =
                            pairs.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, p)| *p).collect();
                        let m = fit_matrix(kind, &rest).ok()?;
                        errors_mm(&m, &pairs[i..=i]).first().copied()
                    })
                    .fold(0.0, f64::max)
            })
            .filter(|v: &f64| v.is_finite());
        let robot: Vec<[f64; 2]> = pairs.iter().map(|p| p.robot_mm).collect();
        let workspace_mm = workspace_mm.unwrap_or_else(|| convex_hull(&robot));
        Ok(Calibration {
            kind,
            matrix,
            image_size,
            crop,
            workspace_mm,
            z_limits_mm,
            residuals: Residuals { rms_mm, max_mm, held_out_max_mm },
            pairs: pairs.to_vec(),
        })
    }

    /// Robot XY of a workspace pixel (no checks).
    pub fn pixel_to_robot(&self, pixel: [f64; 2]) -> [f64; 2] {
        apply(&self.matrix, pixel)
    }

    /// Pixels per millimetre of the calibrated plane at the workspace
    /// image's centre: one over the square root of the area in mm² that one
    /// pixel there maps to.
    pub fn pixels_per_mm(&self) -> f64 {
        let [w, h] = self.image_size.map(f64::from);
        let (u, v) = (w / 2.0, h / 2.0);
        let [x0, y0] = self.pixel_to_robot([u, v]);
        let [xu, yu] = self.pixel_to_robot([u + 1.0, v]);
        let [xv, yv] = self.pixel_to_robot([u, v + 1.0]);
        let area = ((xu - x0) * (yv - y0) - (xv - x0) * (yu - y0)).abs();
        if area > 0.0 && area.is_finite() {
            1.0 / area.sqrt()
        } else {
            0.0
        }
    }

    /// The robot target for a pixel at height `z`, refused when the pixel is
    /// off the image, the point is off the calibrated workspace, or `z` is
    /// outside the limits.
    pub fn target(&self, pixel: [f64; 2], z: f64) -> Result<[f64; 3], TargetError> {
        if !pixel.iter().all(|v| v.is_finite()) || !z.is_finite() {
            return Err(TargetError::NonFinite);
        }
        let [w, h] = self.image_size;
        if pixel[0] < 0.0 || pixel[1] < 0.0 || pixel[0] > f64::from(w) || pixel[1] > f64::from(h) {
            return Err(TargetError::OutsideImage { u: pixel[0], v: pixel[1], width: w, height: h });
        }
        let [x, y] = self.pixel_to_robot(pixel);
        self.check(x, y, z)?;
        Ok([x, y, z])
    }

    /// Refuses a robot point outside the workspace polygon or the Z limits.
    pub fn check(&self, x: f64, y: f64, z: f64) -> Result<(), TargetError> {
        if ![x, y, z].iter().all(|v| v.is_finite()) {
            return Err(TargetError::NonFinite);
        }
        if !inside_polygon(&self.workspace_mm, [x, y]) {
            return Err(TargetError::OutsideWorkspace { x, y });
        }
        let [min, max] = self.z_limits_mm;
        if z < min || z > max {
            return Err(TargetError::OutsideZ { z, min, max });
        }
        Ok(())
    }

    /// Reads a calibration saved by [`Calibration::save`].
    pub fn load(path: &Path) -> Result<Calibration, CalibrationError> {
        let file_error =
            |message: String| CalibrationError::File { path: path.display().to_string(), message };
        let text = std::fs::read_to_string(path).map_err(|e| file_error(e.to_string()))?;
        let c: Calibration = serde_json::from_str(&text).map_err(|e| file_error(e.to_string()))?;
        if !c.matrix.iter().flatten().all(|v| v.is_finite()) || c.workspace_mm.len() < 3 {
            return Err(file_error("matrix not finite or workspace polygon under 3 points".into()));
        }
        Ok(c)
    }

    /// Writes the calibration as JSON (atomically: a temporary file renamed).
    pub fn save(&self, path: &Path) -> Result<(), CalibrationError> {
        let file_error =
            |message: String| CalibrationError::File { path: path.display().to_string(), message };
        let text = serde_json::to_string_pretty(self).map_err(|e| file_error(e.to_string()))?;
        let tmp = path.with_extension("json.tmp");
        std::fs::write(&tmp, text).map_err(|e| file_error(e.to_string()))?;
        std::fs::rename(&tmp, path).map_err(|e| file_error(e.to_string()))
    }
}

/// Reads point pairs from CSV lines `u,v,x,y` (a header line and `#`
/// comments are skipped).
pub fn read_pairs(text: &str) -> Result<Vec<PointPair>, String> {
    let mut pairs = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let numbers: Result<Vec<f64>, _> = fields.iter().map(|f| f.parse::<f64>()).collect();
        match numbers {
            Ok(v) if v.len() == 4 => pairs.push(PointPair { pixel: [v[0], v[1]], robot_mm: [v[2], v[3]] }),
            Err(_) if n == 0 && pairs.is_empty() => continue, // a header
            _ => return Err(format!("line {}: expected u,v,x,y numbers, got {line:?}", n + 1)),
        }
    }
    Ok(pairs)
}

#[cfg(test)]
mod tests {
    #[test]
    fn pixels_per_mm_is_the_map_s_local_scale() {
        let pairs: Vec<PointPair> = [[0.0, 0.0], [640.0, 0.0], [0.0, 480.0], [640.0, 480.0], [320.0, 100.0]]
            .iter()
            .map(|&[u, v]| PointPair { pixel: [u, v], robot_mm: [200.0 + v / 3.4, -u / 3.4] })
            .collect();
        let c = super::Calibration::fit(MapKind::Affine, &pairs, [640, 480], None, None, [-60.0, 60.0])
            .expect("fits");
        assert!((c.pixels_per_mm() - 3.4).abs() < 1e-6, "{}", c.pixels_per_mm());
    }

    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    fn truth_homography() -> [[f64; 3]; 3] {
        [[0.02, 0.29, 150.0], [0.30, -0.015, -95.0], [2e-4, -3e-4, 1.0]]
    }

    fn noisy_pairs(m: &[[f64; 3]; 3], n: usize, noise_mm: f64, seed: u64) -> Vec<PointPair> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, noise_mm).expect("sigma");
        (0..n)
            .map(|_| {
                let pixel = [rng.random_range(0.0..640.0), rng.random_range(0.0..480.0)];
                let [x, y] = apply(m, pixel);
                PointPair { pixel, robot_mm: [x + normal.sample(&mut rng), y + normal.sample(&mut rng)] }
            })
            .collect()
    }

    #[test]
    fn recovers_a_known_homography_from_noisy_points() {
        let truth = truth_homography();
        let pairs = noisy_pairs(&truth, 12, 0.3, 1);
        let c = Calibration::fit(MapKind::Homography, &pairs, [640, 480], None, None, [-60.0, 40.0])
            .expect("fits");
        for pixel in [[320.0, 240.0], [10.0, 10.0], [630.0, 470.0], [100.0, 400.0]] {
            let (a, b) = (c.pixel_to_robot(pixel), apply(&truth, pixel));
            let err = (a[0] - b[0]).hypot(a[1] - b[1]);
            assert!(err < 1.0, "error {err:.3} mm at {pixel:?}");
        }
        assert!(c.residuals.rms_mm > 0.1 && c.residuals.rms_mm < 0.6, "{:?}", c.residuals);
        let held = c.residuals.held_out_max_mm.expect("more pairs than the minimum");
        assert!(held >= c.residuals.max_mm * 0.9 && held < 3.0, "{:?}", c.residuals);
    }

    #[test]
    fn affine_fits_an_affine_map_exactly_and_a_homography_only_roughly() {
        let affine = [[0.0, 0.3, 150.0], [0.3, 0.0, -95.0], [0.0, 0.0, 1.0]];
        let pairs = noisy_pairs(&affine, 3, 1e-9, 2);
        let c =
            Calibration::fit(MapKind::Affine, &pairs, [640, 480], None, None, [-60.0, 40.0]).expect("fits");
        assert!(c.residuals.max_mm < 1e-6);
        assert_eq!(c.residuals.held_out_max_mm, None, "three pairs leave none out");
        let skewed = noisy_pairs(&truth_homography(), 10, 0.0, 3);
        let a =
            Calibration::fit(MapKind::Affine, &skewed, [640, 480], None, None, [-60.0, 40.0]).expect("fits");
        let h = Calibration::fit(MapKind::Homography, &skewed, [640, 480], None, None, [-60.0, 40.0])
            .expect("fits");
        assert!(h.residuals.max_mm < 1e-6 && a.residuals.max_mm > 0.5, "{:?} {:?}", h.residuals, a.residuals);
    }

    #[test]
    fn refuses_too_few_degenerate_and_non_finite_pairs() {
        let pairs = noisy_pairs(&truth_homography(), 3, 0.0, 4);
        assert_eq!(
            fit_matrix(MapKind::Homography, &pairs),
            Err(CalibrationError::TooFewPairs { kind: MapKind::Homography, need: 4, got: 3 })
        );
        let line: Vec<PointPair> = (0..6)
            .map(|i| PointPair {
                pixel: [f64::from(i) * 10.0, f64::from(i) * 5.0],
                robot_mm: [f64::from(i), 0.0],
            })
            .collect();
        assert_eq!(fit_matrix(MapKind::Homography, &line), Err(CalibrationError::Degenerate));
        let mut bad = noisy_pairs(&truth_homography(), 5, 0.0, 5);
        bad[2].robot_mm[1] = f64::NAN;
        assert_eq!(fit_matrix(MapKind::Affine, &bad), Err(CalibrationError::NonFinite(2)));
    }

    #[test]
    fn targets_outside_the_workspace_or_z_limits_are_refused() {
        let truth = truth_homography();
        let corners = [[40.0, 40.0], [600.0, 40.0], [600.0, 440.0], [40.0, 440.0], [320.0, 240.0]];
        let pairs: Vec<PointPair> =
            corners.iter().map(|&p| PointPair { pixel: p, robot_mm: apply(&truth, p) }).collect();
        let c = Calibration::fit(MapKind::Homography, &pairs, [640, 480], None, None, [-60.0, 40.0])
            .expect("fits");
        assert_eq!(c.workspace_mm.len(), 4, "the centre point is inside the hull");
        let t = c.target([320.0, 240.0], -50.0).expect("inside");
        assert!((t[0] - apply(&truth, [320.0, 240.0])[0]).abs() < 1e-6);
        assert!(matches!(c.target([20.0, 240.0], -50.0), Err(TargetError::OutsideWorkspace { .. })));
        assert!(matches!(c.target([320.0, 240.0], -70.0), Err(TargetError::OutsideZ { .. })));
        assert!(matches!(c.target([320.0, 240.0], 41.0), Err(TargetError::OutsideZ { .. })));
        assert!(matches!(c.target([700.0, 240.0], 0.0), Err(TargetError::OutsideImage { .. })));
        assert_eq!(c.target([f64::NAN, 1.0], 0.0), Err(TargetError::NonFinite));
        assert!(c.check(0.0, 0.0, 0.0).is_err(), "the robot base is not in the workspace");
    }

    #[test]
    fn saved_calibrations_load_back_and_pair_files_parse() {
        let pairs = noisy_pairs(&truth_homography(), 6, 0.2, 6);
        let c = Calibration::fit(
            MapKind::Homography,
            &pairs,
            [640, 480],
            Some([0, 0, 640, 480]),
            None,
            [-60.0, 40.0],
        )
        .expect("fits");
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("calibration.json");
        c.save(&path).expect("saves");
        let back = Calibration::load(&path).expect("loads");
        assert_eq!(
            (back.kind, back.image_size, back.crop, back.z_limits_mm),
            (c.kind, c.image_size, c.crop, c.z_limits_mm)
        );
        for (a, b) in back.matrix.iter().flatten().zip(c.matrix.iter().flatten()) {
            assert!((a - b).abs() <= 1e-12 * b.abs().max(1.0), "{a} vs {b}");
        }
        assert_eq!(back.workspace_mm.len(), c.workspace_mm.len());
        std::fs::write(&path, "{\"kind\": \"homography\"}").expect("write");
        assert!(matches!(Calibration::load(&path), Err(CalibrationError::File { .. })));
        let parsed = read_pairs("u,v,x,y\n# marker 1\n1,2,3,4\n 5, 6, 7.5, -8\n").expect("parses");
        assert_eq!(parsed.len(), 2);
        assert_eq!(parsed[1].robot_mm, [7.5, -8.0]);
        assert!(read_pairs("1,2,3\n").is_err());
    }

    #[test]
    fn polygon_membership() {
        let square = [[0.0, 0.0], [10.0, 0.0], [10.0, 10.0], [0.0, 10.0]];
        assert!(inside_polygon(&square, [5.0, 5.0]));
        assert!(inside_polygon(&square, [10.0, 5.0]), "edges count");
        assert!(!inside_polygon(&square, [10.1, 5.0]));
        assert!(!inside_polygon(&square[..2], [5.0, 0.0]), "a segment has no inside");
    }
}
