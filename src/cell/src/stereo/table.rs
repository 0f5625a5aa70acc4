//! The table's plane in the left eye's coordinates, from stereo depths, and
//! the height of a point above it: what turns a depth into a pick Z.
//!
//! The plane is fitted to depths at a grid of pixels over the workspace.
//! Parts on the table stand above it, so the fit is repeated on the points
//! that lie within [`INLIER_MM`] of the last plane (starting from a fit to
//! all of them, then to the lowest half): the table wins as long as it is
//! most of what the grid sees.

use image::GrayImage;

use super::calibration::{dot, Rectified};
use super::matching::{depth_at, DepthParams};

/// Points farther than this from a plane are not the table, mm.
pub const INLIER_MM: f64 = 1.5;

/// A plane `n · X = d` (unit `n` pointing towards the camera), left eye's
/// coordinates, mm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TablePlane {
    /// Unit normal, towards the camera.
    pub normal: [f64; 3],
    /// `n · X` on the plane, mm.
    pub offset_mm: f64,
    /// Points the last fit used.
    pub inliers: usize,
    /// Their root-mean-square distance from the plane, mm.
    pub rms_mm: f64,
}

/// Solves the 3×3 system `a x = b` (Cramer's rule), `None` when singular.
fn solve3(a: [[f64; 3]; 3], b: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(a);
    if d.abs() < 1e-12 {
        return None;
    }
    Some(std::array::from_fn(|c| {
        let mut m = a;
        for (r, row) in m.iter_mut().enumerate() {
            row[c] = b[r];
        }
        det(m) / d
    }))
}

impl TablePlane {
    /// The least-squares plane `z = a·x + b·y + c` through `points` (the
    /// camera looks at the table, so z is a function of x and y), `None`
    /// for fewer than 3 points or a degenerate set.
    fn least_squares(points: &[[f64; 3]]) -> Option<Self> {
        if points.len() < 3 {
            return None;
        }
        let (mut a, mut b) = ([[0.0; 3]; 3], [0.0; 3]);
        for p in points {
            let row = [p[0], p[1], 1.0];
            for i in 0..3 {
                for j in 0..3 {
                    a[i][j] += row[i] * row[j];
                }
                b[i] += row[i] * p[2];
            }
        }
        let [ka, kb, kc] = solve3(a, b)?;
        // z = a x + b y + c  ⇔  (a, b, −1) · X = −c; towards the camera (−z).
        let n = (ka * ka + kb * kb + 1.0).sqrt();
        let normal = [ka / n, kb / n, -1.0 / n];
        let offset_mm = -kc / n;
        let mut plane = Self { normal, offset_mm, inliers: points.len(), rms_mm: 0.0 };
        let ss: f64 = points.iter().map(|p| plane.height_mm(*p).powi(2)).sum();
        plane.rms_mm = (ss / points.len() as f64).sqrt();
        Some(plane)
    }

    /// The table's plane through `points`, robust to parts standing on it.
    pub fn fit(points: &[[f64; 3]]) -> Option<Self> {
        let mut plane = Self::least_squares(points)?;
        // Parts lie above the table: start again from the lower half.
        let mut heights: Vec<(f64, [f64; 3])> = points.iter().map(|p| (plane.height_mm(*p), *p)).collect();
        heights.sort_by(|a, b| a.0.total_cmp(&b.0));
        let lower: Vec<[f64; 3]> = heights.iter().take(points.len().div_ceil(2)).map(|h| h.1).collect();
        plane = Self::least_squares(&lower)?;
        for _ in 0..5 {
            let near: Vec<[f64; 3]> =
                points.iter().copied().filter(|p| plane.height_mm(*p).abs() <= INLIER_MM).collect();
            let next = Self::least_squares(&near)?;
            if next.inliers == plane.inliers && (next.offset_mm - plane.offset_mm).abs() < 1e-6 {
                return Some(next);
            }
            plane = next;
        }
        Some(plane)
    }

    /// The table's plane from depths on a `grid`×`grid` lattice of pixels
    /// over a pair of frames (inset a tenth of the frame from its edges),
    /// with the matcher's settings `params`; `None` when fewer than 3
    /// lattice points give a depth.
    pub fn from_stereo(
        rect: &Rectified,
        left: &GrayImage,
        right: &GrayImage,
        grid: usize,
        params: &DepthParams,
    ) -> Option<Self> {
        let (w, h) = (f64::from(left.width()), f64::from(left.height()));
        let steps = grid.max(2);
        let mut points = Vec::new();
        for j in 0..steps {
            for i in 0..steps {
                let u = w * (0.1 + 0.8 * i as f64 / (steps - 1) as f64);
                let v = h * (0.1 + 0.8 * j as f64 / (steps - 1) as f64);
                if let Ok(d) = depth_at(rect, left, right, [u, v], params) {
                    points.push(d.point_mm);
                }
            }
        }
        Self::fit(&points)
    }

    /// The point `height_mm` above the plane on the ray through normalised
    /// image coordinates `ray` (left eye's coordinates, mm; not finite when
    /// the ray runs along the plane).
    pub fn along_ray(&self, ray: [f64; 2], height_mm: f64) -> [f64; 3] {
        let r = [ray[0], ray[1], 1.0];
        let s = (self.offset_mm + height_mm) / dot(self.normal, r);
        r.map(|v| v * s)
    }

    /// How far `point` (left eye's coordinates, mm) lies above the plane,
    /// towards the camera (negative below it).
    pub fn height_mm(&self, point: [f64; 3]) -> f64 {
        dot(self.normal, point) - self.offset_mm
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_finds_the_table_under_parts_standing_on_it() {
        // A table tilted 5° about x, 330 mm away; a third of the points on
        // parts 6–20 mm above it.
        let (s, c) = 5f64.to_radians().sin_cos();
        let on_table = |x: f64, y: f64| [x, y * c, 330.0 - y * s];
        let mut points = Vec::new();
        for i in 0..12 {
            for j in 0..12 {
                let (x, y) = (-90.0 + 15.0 * i as f64, -70.0 + 12.0 * j as f64);
                let mut p = on_table(x, y);
                if (i + j) % 3 == 0 {
                    // Up the table's normal, towards the camera.
                    let lift = 6.0 + (i % 4) as f64 * 4.0;
                    p = [p[0], p[1] - lift * s, p[2] - lift * c];
                }
                points.push(p);
            }
        }
        let plane = TablePlane::fit(&points).expect("fits");
        assert!(plane.rms_mm < 1e-6, "{plane:?}");
        assert!(plane.height_mm(on_table(10.0, 20.0)).abs() < 1e-6);
        let above = on_table(10.0, 20.0);
        let above = [above[0], above[1] - 12.0 * s, above[2] - 12.0 * c];
        assert!((plane.height_mm(above) - 12.0).abs() < 1e-6, "{}", plane.height_mm(above));
        assert!(TablePlane::fit(&points[..2]).is_none());
    }
}
