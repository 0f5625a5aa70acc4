//! How point symmetric a template is, and about which point.
//!
//! Hex nuts, washers and coins seen square-on look the same turned half a
//! turn about their centre, so a template of one matches its own 180°
//! rotation about the part's centre almost perfectly (ZNCC 0.9 and over),
//! whatever the shading. A cast shadow on one side breaks that, so each
//! patch is also scored with its dark half (and, apart, its bright half)
//! clipped to its median, and the best of the three counts. A template the
//! search fitted to a tilted nut, a nut's edge or a blur of several stays
//! asymmetric in all three: its best symmetry score is far lower (about
//! 0.5), and matched on flat nuts its peaks land beside them.

use crate::image::ImageView;
use crate::zncc::{finish_score, VARIANCE_FLOOR};
use crate::KernelError;

/// Side, in pixels, of the square patch rotated about each candidate centre
/// ([`symmetry_centre`]): 36 of a 64-pixel template, a nut's width at the
/// training crops' scale.
pub const SYMMETRY_PATCH_PX: usize = 36;

/// How far, in pixels, from the window's centre a centre of symmetry is
/// searched ([`symmetry_centre`]) when judging a template: 3, about 1 mm,
/// so a template whose part lies off its centre (and would aim beside the
/// parts it matches) scores low as well.
pub const SYMMETRY_REACH_PX: usize = 3;

/// A template's centre of point symmetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetryCentre {
    /// Pixels right of the window's centre.
    pub dx: i32,
    /// Pixels below the window's centre.
    pub dy: i32,
    /// ZNCC of the patch about `(dx, dy)` and its 180° rotation, in `[-1, 1]`
    /// (−1 when every patch is flat).
    pub score: f32,
    /// The same score about the window's centre itself.
    pub centred_score: f32,
}

/// The point within `reach` pixels (in x and in y) of `image`'s centre
/// `((w − 1)/2, (h − 1)/2)` about which a `patch`-pixel square best matches
/// its own 180° rotation (ZNCC); the centre itself wins ties. `image`'s
/// sides and `patch` must be even, and `patch + 2·reach` must fit in both.
pub fn symmetry_centre(
    image: ImageView<'_>,
    patch: usize,
    reach: usize,
) -> Result<SymmetryCentre, KernelError> {
    let (w, h) = (image.width(), image.height());
    let odd = |n: usize| !n.is_multiple_of(2);
    if odd(w) || odd(h) || odd(patch) || patch == 0 || patch + 2 * reach > w.min(h) {
        return Err(KernelError::SymmetrySearch { width: w, height: h, patch, reach });
    }
    let half = patch / 2;
    let reach = reach as i32;
    // A patch starting `half` before `w/2 + d` is centred at `(w − 1)/2 + d`.
    let score_about = |dx: i32, dy: i32| {
        let x0 = (w / 2 - half) as i32 + dx;
        let y0 = (h / 2 - half) as i32 + dy;
        patch_symmetry(image, x0 as usize, y0 as usize, patch)
    };
    let centred_score = score_about(0, 0);
    let mut best = SymmetryCentre { dx: 0, dy: 0, score: centred_score, centred_score };
    for dy in -reach..=reach {
        for dx in -reach..=reach {
            if (dx, dy) == (0, 0) {
                continue;
            }
            let score = score_about(dx, dy);
            if score > best.score {
                best = SymmetryCentre { dx, dy, score, centred_score };
            }
        }
    }
    Ok(best)
}

/// How point symmetric the `side`-square patch at `(x0, y0)` is: the best
/// of three ZNCCs with its 180° rotation, of the patch itself, of the patch
/// with every pixel darker than its median raised to the median, and of the
/// patch with every brighter pixel lowered to it; −1 when all are flat.
///
/// A centred part's cast shadow lies on one side of it and is darker than
/// the part and the floor alike, so it breaks the plain ZNCC's symmetry;
/// with the dark half clipped the shadow is gone and the bright part is
/// judged. The other clip does the same for a highlight beside a part that
/// is the dark half of its template. A tilted part's flank, or a blur of
/// several parts, stays asymmetric in all three.
fn patch_symmetry(image: ImageView<'_>, x0: usize, y0: usize, side: usize) -> f32 {
    let patch: Vec<f64> =
        (y0..y0 + side).flat_map(|y| image.row(y)[x0..x0 + side].iter().map(|&v| f64::from(v))).collect();
    let median = median(&patch);
    let dark_clipped: Vec<f64> = patch.iter().map(|&v| v.max(median)).collect();
    let bright_clipped: Vec<f64> = patch.iter().map(|&v| v.min(median)).collect();
    rotation_zncc(&patch).max(rotation_zncc(&dark_clipped)).max(rotation_zncc(&bright_clipped))
}

/// The median of `values` (the mean of the middle two when their count is
/// even); `values` is not empty.
fn median(values: &[f64]) -> f64 {
    let mut sorted = values.to_vec();
    let mid = sorted.len() / 2;
    let (below, upper, _) = sorted.select_nth_unstable_by(mid, f64::total_cmp);
    let upper = *upper;
    if values.len().is_multiple_of(2) {
        let lower = below.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        (lower + upper) / 2.0
    } else {
        upper
    }
}

/// ZNCC of a square patch, row-major in `patch`, and its 180° rotation; −1
/// when the patch is flat.
fn rotation_zncc(patch: &[f64]) -> f32 {
    // Row-major, the patch turned half a turn is the patch reversed.
    let n = patch.len() as f64;
    let mean = patch.iter().sum::<f64>() / n;
    let (num, var) = patch.iter().zip(patch.iter().rev()).fold((0.0, 0.0), |(num, var), (&a, &b)| {
        (num + (a - mean) * (b - mean), var + (a - mean) * (a - mean))
    });
    // The rotation holds the same pixels, so both variances are `var`.
    if var <= n * VARIANCE_FLOOR {
        return -1.0;
    }
    finish_score(num / var) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::image::GrayImage;

    /// A 64×64 hexagonal nut (with its hole) centred at `(cx, cy)`, lit
    /// from the left, on a mottled floor.
    fn nut_at(cx: f32, cy: f32) -> GrayImage {
        let mut pixels = Vec::with_capacity(64 * 64);
        for y in 0..64 {
            for x in 0..64 {
                let (u, v) = (x as f32 - cx, y as f32 - cy);
                let r = u.hypot(v);
                let angle = v.atan2(u);
                // A hexagon's edge distance at this angle, 14 px across flats.
                let sector = (angle.rem_euclid(std::f32::consts::FRAC_PI_3)) - std::f32::consts::FRAC_PI_6;
                let edge = 14.0 / sector.cos();
                let floor = 0.3 + 0.05 * ((x * 7 + y * 13) % 5) as f32 / 5.0;
                let metal = 0.75 - 0.004 * u;
                pixels.push(if r < 6.0 || r > edge { floor } else { metal });
            }
        }
        GrayImage::new(64, 64, pixels).expect("size")
    }

    #[test]
    fn a_centred_nut_stays_centred() {
        let s =
            symmetry_centre(nut_at(31.5, 31.5).view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX).expect("fits");
        assert_eq!((s.dx, s.dy), (0, 0), "{s:?}");
        assert!(s.score > 0.9, "{s:?}");
        assert_eq!(s.score, s.centred_score);
    }

    #[test]
    fn an_off_centre_nut_is_found_where_it_lies() {
        let s = symmetry_centre(nut_at(31.5 - 7.0, 31.5 + 4.0).view(), SYMMETRY_PATCH_PX, 10).expect("fits");
        assert_eq!((s.dx, s.dy), (-7, 4), "{s:?}");
        assert!(s.score > 0.9 && s.score > s.centred_score + 0.2, "{s:?}");
        // Searched only near the centre, as templates are judged, it scores low.
        let near =
            symmetry_centre(nut_at(31.5 - 7.0, 31.5 + 4.0).view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX)
                .expect("fits");
        assert!(near.score < 0.7, "{near:?}");
    }

    #[test]
    fn a_flat_or_anti_symmetric_template_scores_low() {
        let flat = GrayImage::filled(64, 64, 0.4).expect("size");
        let s = symmetry_centre(flat.view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX).expect("fits");
        assert_eq!(s.score, -1.0);
        // A ramp is anti-symmetric about every point.
        let ramp =
            GrayImage::new(64, 64, (0..64 * 64).map(|i| (i % 64) as f32 / 64.0).collect()).expect("size");
        let s = symmetry_centre(ramp.view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX).expect("fits");
        assert!(s.score < 0.0, "{s:?}");
    }

    #[test]
    fn a_nut_seen_with_its_flank_is_far_less_symmetric() {
        // A tilted nut: its top face, and a bright flank below it only.
        let mut pixels = nut_at(31.5, 27.5).pixels().to_vec();
        for y in 42..52 {
            for x in 18..46 {
                pixels[y * 64 + x] = 0.95;
            }
        }
        let tilted = GrayImage::new(64, 64, pixels).expect("size");
        let flat =
            symmetry_centre(nut_at(31.5, 31.5).view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX).expect("fits");
        let s = symmetry_centre(tilted.view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX).expect("fits");
        assert!(s.score < 0.75 && s.score < flat.score - 0.2, "tilted {s:?}, flat {flat:?}");
    }

    #[test]
    fn a_centred_nut_casting_a_shadow_stays_symmetric() {
        // On a bright floor, lit from the upper left, the nut casts a hard
        // shadow to its lower right: darker than the floor, on one side only.
        let unshadowed: Vec<f32> =
            nut_at(31.5, 31.5).pixels().iter().map(|&v| if v < 0.5 { v + 0.2 } else { v }).collect();
        let mut pixels = unshadowed.clone();
        for y in 6..64 {
            for x in 6..64 {
                let floor = unshadowed[y * 64 + x] < 0.6;
                let behind_metal = unshadowed[(y - 6) * 64 + (x - 6)] > 0.6;
                if floor && behind_metal {
                    pixels[y * 64 + x] = 0.08;
                }
            }
        }
        let shadowed = GrayImage::new(64, 64, pixels).expect("size");
        let s = symmetry_centre(shadowed.view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX).expect("fits");
        assert!(s.score > 0.85, "{s:?}");
        // Without the clip the shadow breaks the symmetry.
        let patch: Vec<f64> = (14..50)
            .flat_map(|y| shadowed.view().row(y)[14..50].iter().map(|&v| f64::from(v)).collect::<Vec<_>>())
            .collect();
        assert!(rotation_zncc(&patch) < 0.6, "plain {}", rotation_zncc(&patch));
    }

    #[test]
    fn a_dark_nut_on_a_bright_floor_is_judged_as_well() {
        let dark = GrayImage::new(64, 64, nut_at(31.5, 31.5).pixels().iter().map(|v| 1.0 - v).collect())
            .expect("size");
        let s = symmetry_centre(dark.view(), SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX).expect("fits");
        assert!(s.score > 0.9, "{s:?}");
    }

    #[test]
    fn the_median_of_an_even_count_is_the_mean_of_the_middle_two() {
        assert_eq!(median(&[4.0, 1.0, 3.0, 2.0]), 2.5);
        assert_eq!(median(&[5.0, 1.0, 3.0]), 3.0);
    }

    #[test]
    fn sizes_that_do_not_fit_are_refused() {
        let image = nut_at(31.5, 31.5);
        assert!(symmetry_centre(image.view(), 36, 15).is_err());
        assert!(symmetry_centre(image.view(), 35, 2).is_err());
        assert!(symmetry_centre(image.view(), 0, 2).is_err());
        let odd = GrayImage::filled(63, 64, 0.5).expect("size");
        assert!(symmetry_centre(odd.view(), 36, 2).is_err());
        assert!(symmetry_centre(image.view(), 64, 0).is_ok());
    }
}
