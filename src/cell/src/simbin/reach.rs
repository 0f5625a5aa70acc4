//! The part of a simulated bin the arm can reach: what the simulated
//! integrator marks as the workspace.
//!
//! A styled camera high over the table sees more table than the Magician
//! reaches (its XY radius runs from 130 to 320 mm): a 400 mm camera's
//! footprint puts the bin's far corners some 15 mm past the outer radius.
//! A real integrator draws the workspace inside the arm's reach, so a
//! target there is refused by the calibration (a clear error) instead of
//! raising the arm's limit alarm, which stops the cell.

/// Margin kept inside the arm's reach on each side, mm: the calibration's error.
pub const REACH_MARGIN_MM: f64 = 3.0;

/// The arm's reachable XY radius, mm: the simulated Magician's
/// ([`dobot::simulated::SimArmConfig`]'s `reach_mm`) less
/// [`REACH_MARGIN_MM`] on each side.
pub fn reach_mm() -> (f64, f64) {
    let (inner, outer) = dobot::simulated::SimArmConfig::default().reach_mm;
    (f64::from(inner) + REACH_MARGIN_MM, f64::from(outer) - REACH_MARGIN_MM)
}

/// Corners of the polygon inscribed in the outer reach circle.
const CIRCLE_SIDES: usize = 96;

/// `polygon` (convex, in order) clipped to the arm's reach: inside the
/// polygon inscribed in the outer circle, and in front of the line
/// `x =` the inner radius, beyond which every point clears the inner circle
/// (the bin lies in front of the arm, along +x).
pub fn clip_to_reach(polygon: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut clipped = polygon.to_vec();
    let (inner, outer) = reach_mm();
    let corner = |k: usize| {
        let a = k as f64 * std::f64::consts::TAU / CIRCLE_SIDES as f64;
        [outer * a.cos(), outer * a.sin()]
    };
    for k in 0..CIRCLE_SIDES {
        clipped = clip_by_edge(&clipped, corner(k), corner(k + 1));
    }
    clip_by_edge(&clipped, [inner, 1.0], [inner, 0.0])
}

/// Sutherland–Hodgman: the part of `polygon` left of the directed line
/// from `a` to `b`.
fn clip_by_edge(polygon: &[[f64; 2]], a: [f64; 2], b: [f64; 2]) -> Vec<[f64; 2]> {
    let side = |p: [f64; 2]| (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0]);
    let mut out = Vec::with_capacity(polygon.len() + 1);
    for (i, &p) in polygon.iter().enumerate() {
        let q = polygon[(i + 1) % polygon.len()];
        let (sp, sq) = (side(p), side(q));
        if sp >= 0.0 {
            out.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            let t = sp / (sp - sq);
            out.push([p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])]);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bin_past_the_reach_is_cut_to_it_and_one_inside_is_kept() {
        // 250 x 190 mm in front of the arm: its far corners at 338 mm.
        let big = [[125.0, -125.0], [315.0, -125.0], [315.0, 125.0], [125.0, 125.0]];
        let cut = clip_to_reach(&big);
        assert!(cut.len() > 4);
        for p in &cut {
            let r = p[0].hypot(p[1]);
            assert!(r <= reach_mm().1 + 1e-9 && p[0] >= reach_mm().0 - 1e-9, "{p:?} at {r}");
        }
        assert!(
            cut.iter().any(|p| (p[0] - 315.0).abs() < 1e-9 && p[1].abs() < 50.0),
            "the far edge's middle stays"
        );
        let small = [[150.0, -60.0], [280.0, -60.0], [280.0, 60.0], [150.0, 60.0]];
        assert_eq!(clip_to_reach(&small), small.to_vec());
    }
}
