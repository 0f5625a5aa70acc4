//! The disparity search at one grasp point.
//!
//! A nut's grasp point is the middle of its hole, where each eye sees
//! something else (the floor through the hole, from two viewpoints 120 mm
//! apart). The search matches a ring around it instead, from inside the
//! hole's edge to the hexagon's corners, so that the top face's two
//! outlines (its strongest texture) are in it: the pixels between
//! [`DepthParams::inner_radius_mm`] and [`DepthParams::outer_radius_mm`]
//! of the rectified left image, against
//! the same ring in the rectified right image at each whole disparity the
//! depth limits allow, by normalised cross-correlation. A tilted face's
//! ring is symmetric about its centre, so its best single disparity is the
//! centre's. The best disparity is refined by a parabola through its
//! neighbours' scores.
//!
//! A ring cut by the left frame's edge is matched on its part in view
//! when that is at least [`DepthParams::min_ring_in_view`] of it. The answer is refused ([`DepthRefusal`]) when
//! less of the ring is in the left frame, when it leaves the right frame
//! at the best disparity, when it has too little texture to match (gray-level spread under
//! `min_texture`), when the best score is under `min_score`, when a
//! second, distant disparity scores nearly as well (`min_uniqueness`),
//! when the best lies at the farthest depth searched (the surface there is
//! lower than any part's top: the floor), or when matching the right ring
//! back along the left row does not land within `max_left_right_px` of
//! where it started (left-right consistency).

use image::GrayImage;

use super::calibration::Rectified;

mod refusal;
mod tilt;

pub use refusal::DepthRefusal;
pub use tilt::FaceFit;

/// The search's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthParams {
    /// Nearest depth searched, mm along the rectified axis.
    pub min_depth_mm: f64,
    /// Farthest depth searched, mm.
    pub max_depth_mm: f64,
    /// Inner radius of the matched ring, mm: inside an M8 nut's hole
    /// (radius 4.2 mm), so that the hole's edge is matched.
    pub inner_radius_mm: f64,
    /// Outer radius, mm: at its hexagon's corners (7.5 mm), so that its
    /// outline is matched. (The face between hole and flats alone, tried
    /// first, has 2–6 gray levels of texture and matched in 1 of 6 nuts.)
    pub outer_radius_mm: f64,
    /// The rectified left image's pixels per mm near the grasp point.
    pub pixels_per_mm: f64,
    /// Lowest acceptable best score. The two eyes see a metal part's
    /// highlights differently, so true matches can score low; 0.3 was
    /// chosen on randomized scenes of tuning seeds 300 000–300 005: at 0.5,
    /// 11 of 90 nuts were refused for a weak match; at 0.3, 4 of them got a
    /// depth and the 95th percentile error stayed under 2 mm, though the
    /// worst rose from 3.4 to 13.2 mm.
    pub min_score: f32,
    /// Lowest gray-level standard deviation over the left ring.
    pub min_texture: f32,
    /// Least margin of the best score over any disparity more than 2 px away.
    pub min_uniqueness: f32,
    /// Largest left-right disagreement, pixels.
    pub max_left_right_px: f64,
    /// Least share of the ring that must lie in the left frame: a nut cut
    /// by the frame's edge is matched on what of its ring is in view.
    pub min_ring_in_view: f64,
    /// Fit the top face's plane too ([`GraspDepth::face`]; about 3 ms more).
    pub fit_face: bool,
    /// A second ring (its outer radius, mm, and least uniqueness margin)
    /// that the gauge matches where this one gives no depth; `None`: none.
    pub retry_ring: Option<(f64, f32)>,
}

impl Default for DepthParams {
    fn default() -> Self {
        Self {
            min_depth_mm: 150.0,
            max_depth_mm: 600.0,
            inner_radius_mm: 3.0,
            outer_radius_mm: 7.5,
            pixels_per_mm: 3.4,
            min_score: 0.3,
            min_texture: 2.0,
            min_uniqueness: 0.02,
            max_left_right_px: 1.0,
            min_ring_in_view: 0.6,
            fit_face: false,
            retry_ring: None,
        }
    }
}

/// A depth measured at a grasp point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspDepth {
    /// The top face's centre in the left eye's coordinates, mm.
    pub point_mm: [f64; 3],
    /// Its depth along the left eye's optical axis, mm.
    pub depth_mm: f64,
    /// The disparity, pixels (sub-pixel).
    pub disparity_px: f64,
    /// The best match's normalised cross-correlation.
    pub score: f32,
    /// Its margin over the best match more than 2 px away.
    pub uniqueness: f32,
    /// The left ring's gray-level standard deviation.
    pub texture: f32,
    /// The top face's plane, from the ring matched with a disparity slope
    /// ([`tilt`]); `None` unless [`DepthParams::fit_face`], or when the
    /// ring left the right strip at every slope.
    pub face: Option<FaceFit>,
}

/// Bilinear gray level at `(u, v)`, or `None` outside the image.
fn sample(image: &GrayImage, [u, v]: [f64; 2]) -> Option<f32> {
    let (w, h) = (image.width() as f64, image.height() as f64);
    let (x, y) = (u - 0.5, v - 0.5);
    if !(x >= 0.0 && y >= 0.0 && x <= w - 1.0 && y <= h - 1.0) {
        return None;
    }
    let (x0, y0) = (x.floor() as u32, y.floor() as u32);
    let (x1, y1) = ((x0 + 1).min(image.width() - 1), (y0 + 1).min(image.height() - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let p = |x, y| f32::from(image.get_pixel(x, y).0[0]);
    let top = p(x0, y0) * (1.0 - fx) + p(x1, y0) * fx;
    let bottom = p(x0, y1) * (1.0 - fx) + p(x1, y1) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// Mean and standard deviation.
fn mean_sd(v: &[f32]) -> (f32, f32) {
    let n = v.len() as f32;
    let mean = v.iter().sum::<f32>() / n;
    let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f32>() / n;
    (mean, var.sqrt())
}

/// Normalised cross-correlation of `a` (zero-mean, `a_norm` its norm) and `b`.
fn zncc(a: &[f32], a_norm: f32, b: impl Iterator<Item = f32> + Clone) -> f32 {
    let n = a.len() as f32;
    let mean_b = b.clone().sum::<f32>() / n;
    let (mut dot, mut bb) = (0.0f32, 0.0f32);
    for (x, y) in a.iter().zip(b) {
        let y = y - mean_b;
        dot += x * y;
        bb += y * y;
    }
    let denom = a_norm * bb.sqrt();
    if denom > 1e-6 {
        dot / denom
    } else {
        0.0
    }
}

/// A rectified strip of one eye: rows `v0 - r ..= v0 + r`, columns at
/// whole-pixel steps from `u_start`; NaN where it leaves the frame.
struct Strip {
    values: Vec<f32>,
    width: usize,
}

impl Strip {
    fn sample(
        image: &GrayImage,
        raw: impl Fn(f64, f64) -> [f64; 2],
        (u_start, v0): (f64, f64),
        width: usize,
        r: i64,
    ) -> Self {
        let mut values = Vec::with_capacity(width * (2 * r as usize + 1));
        for dy in -r..=r {
            for j in 0..width {
                values.push(sample(image, raw(u_start + j as f64, v0 + dy as f64)).unwrap_or(f32::NAN));
            }
        }
        Self { values, width }
    }

    fn at(&self, row: usize, col: usize) -> f32 {
        self.values[row * self.width + col]
    }
}

/// The matched ring: its pixels' offsets `(dx, dy)` from its centre, and
/// its half-width `r` (a strip has `2r + 1` rows, its centre on the middle one).
struct Ring {
    offsets: Vec<(i64, i64)>,
    r: i64,
}

impl Ring {
    fn new(params: &DepthParams) -> Self {
        let (inner, outer) =
            (params.inner_radius_mm * params.pixels_per_mm, params.outer_radius_mm * params.pixels_per_mm);
        let r = outer.ceil() as i64;
        let offsets = (-r..=r)
            .flat_map(|dy| (-r..=r).map(move |dx| (dx, dy)))
            .filter(|&(dx, dy)| {
                let d = ((dx * dx + dy * dy) as f64).sqrt();
                d >= inner && d <= outer
            })
            .collect();
        Self { offsets, r }
    }

    /// The ring's values in `strip` with its centre on column `centre`.
    fn values<'a>(&'a self, strip: &'a Strip, centre: i64) -> impl Iterator<Item = f32> + Clone + 'a {
        self.offsets.iter().map(move |&(dx, dy)| strip.at((dy + self.r) as usize, (centre + dx) as usize))
    }

    /// The ring cut to its pixels inside the frame of `strip` (centred on
    /// column `r`) on rows where `other` (the right strip) has any pixel
    /// in its frame, with their values; `None` when under `min_share` of
    /// it is.
    fn in_view(&self, strip: &Strip, other: &Strip, min_share: f64) -> Option<(Ring, Vec<f32>)> {
        let row_in_view: Vec<bool> = (0..=2 * self.r as usize)
            .map(|row| (0..other.width).any(|col| !other.at(row, col).is_nan()))
            .collect();
        let (offsets, values): (Vec<(i64, i64)>, Vec<f32>) = self
            .offsets
            .iter()
            .zip(self.values(strip, self.r))
            .filter(|((_, dy), v)| !v.is_nan() && row_in_view[(dy + self.r) as usize])
            .map(|(o, v)| (*o, v))
            .unzip();
        let enough = offsets.len() as f64 >= min_share * self.offsets.len() as f64;
        (enough && !offsets.is_empty()).then_some((Ring { offsets, r: self.r }, values))
    }

    /// Its width in strip columns, beyond the shifts searched.
    fn width(&self) -> usize {
        2 * self.r as usize
    }
}

/// Ring values less their mean, and their norm.
struct Template {
    values: Vec<f32>,
    norm: f32,
}

impl Template {
    fn new(raw: &[f32], mean: f32) -> Self {
        let values: Vec<f32> = raw.iter().map(|v| v - mean).collect();
        let norm = values.iter().map(|v| v * v).sum::<f32>().sqrt();
        Self { values, norm }
    }

    /// Scores against `strip` at each column shift `0..shifts`: shift `s`
    /// puts the ring's centre on column `r + s`. NaN where the ring leaves
    /// the frame.
    fn scores_along(&self, strip: &Strip, ring: &Ring, shifts: usize) -> Vec<f32> {
        (0..shifts)
            .map(|s| {
                let values = ring.values(strip, ring.r + s as i64);
                if values.clone().any(f32::is_nan) {
                    f32::NAN
                } else {
                    zncc(&self.values, self.norm, values)
                }
            })
            .collect()
    }
}

/// Where the best score of a disparity search lies.
enum Best {
    /// Inside the shifts in view: its index, and the best score more
    /// than 2 away from it.
    Inside(usize, f32),
    /// At the last shift searched (the lowest height: the true match may
    /// lie lower still): its index.
    AtLowest(usize),
    /// Every shift left the frame, or the best lies next to one that did,
    /// or at the first shift (the highest height).
    Unknown,
}

/// The best score of `scores` (shift `s` is disparity `d_hi − s`, so the
/// last shift is the farthest depth searched).
fn best_and_rival(scores: &[f32]) -> Best {
    let Some((best, _)) =
        scores.iter().enumerate().filter(|(_, s)| !s.is_nan()).max_by(|a, b| a.1.total_cmp(b.1))
    else {
        return Best::Unknown;
    };
    let in_view = |i: Option<usize>| i.and_then(|i| scores.get(i)).is_some_and(|s| !s.is_nan());
    if best + 1 == scores.len() && in_view(best.checked_sub(1)) {
        return Best::AtLowest(best);
    }
    if !in_view(best.checked_sub(1)) || !in_view(Some(best + 1)) {
        return Best::Unknown;
    }
    let rival = scores
        .iter()
        .enumerate()
        .filter(|(i, s)| i.abs_diff(best) > 2 && !s.is_nan())
        .map(|(_, s)| *s)
        .fold(f32::NEG_INFINITY, f32::max);
    Best::Inside(best, rival)
}

/// How many whole disparities `d_lo..=d_hi` holds (at least one).
fn disparity_span(d_lo: i64, d_hi: i64) -> usize {
    (d_hi - d_lo + 1).max(1) as usize
}

/// One search: the pair, the ring, and the whole disparities the depth
/// limits allow.
struct Search<'a> {
    rect: &'a Rectified,
    ring: Ring,
    d_lo: i64,
    d_hi: i64,
    params: &'a DepthParams,
}

impl Search<'_> {
    /// How many disparities are searched.
    fn span(&self) -> usize {
        disparity_span(self.d_lo, self.d_hi)
    }

    /// Matches the right ring found at whole disparity `d` (in
    /// `right_strip`, whose shift `s` is disparity `d_hi − s`) back along
    /// the left row over the searched disparities; it must land within
    /// `max_left_right_px` of the start at `(ul, vl)`.
    fn left_right_check(
        &self,
        left: &GrayImage,
        right_strip: &Strip,
        (ul, vl): (f64, f64),
        d: i64,
    ) -> Result<(), DepthRefusal> {
        let (ring, r) = (&self.ring, self.ring.r);
        let raw: Vec<f32> = ring.values(right_strip, r + (self.d_hi - d)).collect();
        let (mean, _) = mean_sd(&raw);
        let template = Template::new(&raw, mean);
        // Left positions ul + (e − d) for disparities e in d_lo..=d_hi: column
        // j of the strip is ul + (d_lo − d) − r + j.
        let u_start = ul + (self.d_lo - d) as f64 - r as f64;
        let strip = Strip::sample(
            left,
            |u, v| self.rect.left_raw(u, v),
            (u_start, vl),
            self.span() + ring.width(),
            r,
        );
        let scores = template.scores_along(&strip, ring, self.span());
        let Best::Inside(best, _) = best_and_rival(&scores) else {
            return Err(DepthRefusal::Inconsistent { left_right_px: f64::INFINITY });
        };
        let off = ((self.d_lo + best as i64) - d) as f64;
        if off.abs() > self.params.max_left_right_px {
            return Err(DepthRefusal::Inconsistent { left_right_px: off.abs() });
        }
        Ok(())
    }
}

/// The depth at raw left pixel `grasp_px` of a rectified pair's raw frames.
pub fn depth_at(
    rect: &Rectified,
    left: &GrayImage,
    right: &GrayImage,
    grasp_px: [f64; 2],
    params: &DepthParams,
) -> Result<GraspDepth, DepthRefusal> {
    let [ul, vl] = rect.left_rectified(grasp_px[0], grasp_px[1]);
    let full = Ring::new(params);
    let r = full.r;
    // The left ring: the part of it in the frame, when that is most of it
    // (a nut at the frame's edge).
    let left_strip =
        Strip::sample(left, |u, v| rect.left_raw(u, v), (ul - r as f64, vl), full.width() + 1, r);
    let (d_lo, d_hi) = (
        rect.disparity_at(params.max_depth_mm).floor() as i64,
        rect.disparity_at(params.min_depth_mm).ceil() as i64,
    );
    let span = disparity_span(d_lo, d_hi);
    // The right strip: column j is rectified right u = right_of(ul, d_hi) − r + j,
    // so the ring at disparity d, offset dx, is column dx + r + (d_hi − d).
    let u_start = rect.right_of(ul, d_hi as f64) - r as f64;
    let right_strip =
        Strip::sample(right, |u, v| rect.right_raw(u, v), (u_start, vl), span + full.width(), r);
    // The left ring: the part of it in the frame and on rows the right
    // frame has too, when that is enough of it (a nut at the frame's edge;
    // the eyes' rows differ a little after rectification).
    let (ring, raw) =
        full.in_view(&left_strip, &right_strip, params.min_ring_in_view).ok_or(DepthRefusal::OutOfView)?;
    let search = Search { rect, ring, d_lo, d_hi, params };
    let ring = &search.ring;
    let (mean, texture) = mean_sd(&raw);
    if texture < params.min_texture {
        return Err(DepthRefusal::LowTexture { texture });
    }
    let template = Template::new(&raw, mean);
    // Shift s is disparity d_hi − s.
    let scores = template.scores_along(&right_strip, ring, span);
    let (s_best, rival) = match best_and_rival(&scores) {
        Best::Inside(best, rival) => (best, Some(rival)),
        Best::AtLowest(best) => (best, None),
        Best::Unknown => return Err(DepthRefusal::OutOfView),
    };
    let score = scores[s_best];
    if score < params.min_score {
        return Err(DepthRefusal::NoMatch { score });
    }
    // A good match at the farthest depth searched: the surface is lower.
    let Some(rival) = rival else { return Err(DepthRefusal::BelowLowest { score }) };
    let uniqueness = if rival.is_finite() { score - rival } else { 1.0 };
    if uniqueness < params.min_uniqueness {
        return Err(DepthRefusal::Ambiguous { uniqueness });
    }
    // Sub-pixel: a parabola through the neighbours (in shift, which runs
    // against disparity; both are in view).
    let (a, c) = (scores[s_best - 1], scores[s_best + 1]);
    let curvature = a - 2.0 * score + c;
    let offset = if curvature < 0.0 { f64::from(0.5 * (a - c) / curvature).clamp(-0.5, 0.5) } else { 0.0 };
    let d_best = d_hi - s_best as i64;
    search.left_right_check(left, &right_strip, (ul, vl), d_best)?;
    let disparity = d_best as f64 - offset;
    let point_mm = rect.point(ul, vl, disparity);
    let face = params
        .fit_face
        .then(|| {
            let (template, template_norm) = template.strided(tilt::PIXEL_STRIDE);
            tilt::Matched {
                rect,
                ring,
                template,
                template_norm,
                right_strip: &right_strip,
                centre: (ul, vl),
                d_hi,
                s_best: s_best as f64 + offset,
            }
            .face()
        })
        .flatten();
    Ok(GraspDepth {
        point_mm,
        depth_mm: point_mm[2],
        disparity_px: disparity,
        score,
        uniqueness,
        texture,
        face,
    })
}
