//! `[stereo]`: picking each part at the height its stereo depth gives, and
//! the start-up that builds the [`HeightGauge`] from the camera's stereo
//! calibration and the hand-eye calibration.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use super::calibration::StereoCalibration;
use super::gauge::{HeightGauge, HeightLimits};
use super::matching::DepthParams;
use crate::calibration::Calibration;

/// What the loop does with a candidate whose height cannot be measured.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeightFallback {
    /// Pick it at `robot.pick_z_mm`, as without stereo, once no candidate
    /// of the frame with a height can be picked.
    FixedZ,
    /// Pass it over while a sweep can still change the pile (which moves
    /// a part off the frame's edge or out of a mismatch), then as
    /// `fixed_z`: for a cup without a compensator, which a fixed Z presses
    /// into a stacked part. The default since 2026-12-22 (with the stock
    /// cup it measured best; with the spring cup no worse, within a
    /// trial's spread: `models/eval/README.md`).
    #[default]
    FixedZAfterSweeps,
    /// Pass it over for the next candidate.
    Skip,
}

/// `[stereo]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StereoSection {
    /// Pick each part at `robot.pick_z_mm` plus its grasp point's height
    /// above the calibration markers' plane, measured on the stereo pair
    /// (off: every pick at `robot.pick_z_mm`).
    pub enabled: bool,
    /// The camera's stereo calibration: the ZED's factory file
    /// `SN<serial>.conf` or our JSON, for one eye's frame size (half a
    /// side-by-side frame). A simulated cell uses its camera's exact one
    /// when unset.
    pub calibration: Option<PathBuf>,
    /// A candidate without a height: `fixed_z` (picked at
    /// `robot.pick_z_mm` once no candidate with a height can be),
    /// `fixed_z_after_sweeps` (the same once no sweep is left) or `skip`
    /// (never picked).
    pub fallback: HeightFallback,
    /// Candidates scoring within this much of the best are taken top-most
    /// first (the pile's top layer comes off first); 0: by score only.
    pub prefer_top_within: f32,
    /// Lowest plausible height above the markers' plane, mm.
    pub lowest_mm: f64,
    /// Highest plausible height (the tallest pile), mm.
    pub highest_mm: f64,
    /// A candidate whose top face the stereo pair measures tilted more than
    /// this from the markers' plane, degrees, is passed over while a sweep
    /// can still change the pile (a suction cup does not seal on it); 90:
    /// never.
    pub max_tilt_deg: f64,
    /// A candidate refused a height only because its match, matched back
    /// from the right eye, lands more than the strict 1 px off its start,
    /// but within this many pixels, is picked where the fallback would
    /// pick it at the height of that match instead of `robot.pick_z_mm`
    /// (a disparity pixel is under 1 mm of depth at 330 mm); 0: off.
    pub loose_left_right_px: f64,
    /// Least share of a grasp ring that must lie in the frame for its
    /// part in view to be matched (a nut cut by the frame's edge).
    pub min_ring_in_view: f64,
    /// Outer radius of the matched grasp ring, mm (its inner one, 3 mm,
    /// lies inside an M8 nut's hole). The default, 7.5 mm, reaches the
    /// hexagon's corners; 6.5 mm with `min_uniqueness` 0.06 measured more
    /// nuts with smaller worst errors on the tuning seeds and the fifth
    /// held-out family (`models/eval/held_out_5/README.md`), but alone it
    /// left a fifth-family bin at 88 %; it is the default second ring
    /// instead (`retry_ring_outer_mm`).
    pub ring_outer_mm: f64,
    /// Least margin of the depth match's best score over its best more
    /// than 2 px of disparity away: a repeated texture matches at several.
    pub min_uniqueness: f32,
    /// Where the grasp ring gives no depth, a second ring of this outer
    /// radius, mm, is matched with `retry_min_uniqueness` (0: no second
    /// ring): the nuts one ring refuses, the other may not. The default,
    /// [`DEFAULT_RETRY_RING_OUTER_MM`], was chosen on the tuning seeds'
    /// depth table (94 % of their nuts measured against 88 %, no worse
    /// height; `models/eval/depth_ring/README.md`).
    pub retry_ring_outer_mm: f64,
    /// The second ring's least uniqueness margin.
    pub retry_min_uniqueness: f32,
    /// A candidate measured over `raised_mm` above the markers' plane
    /// whose depth match (one disparity over the whole ring) scores under
    /// this is passed over while a sweep can still change the pile: a nut
    /// leaning on another has a face whose disparity varies across the
    /// ring, which a flat nut on top does not. 0: off; the default,
    /// [`DEFAULT_MIN_RAISED_DEPTH_SCORE`], was chosen on tuning seeds.
    pub min_raised_depth_score: f32,
    /// The height over which `min_raised_depth_score` applies, mm: a nut
    /// lying on something rather than on the floor.
    pub raised_mm: f64,
    /// With `pick.stir_unmoved`, a stir goes through the highest point of
    /// the calibrated workspace in view (on its 32 px grid) that the pair
    /// measures over `raised_mm` up, and where no sweep was seen to move
    /// nothing: a pile or a stacked pair, which YOLO passes over and the
    /// template may not find. Where no point is raised, the stir goes
    /// through the point farthest from every aim, as without stereo. On by
    /// default since 2026-12-24: with `stir_unmoved`'s farthest-point
    /// stirs an in-style stacked bin stopped at 48 % cleared, its stacks
    /// never swept; with it every stacked bin cleared, and the fifth
    /// held-out family's `overlap` bins cleared 99.2 % against 91.2 %
    /// (`models/eval/stir_at_raised/`).
    pub stir_at_raised: bool,
    /// A candidate whose depth match lies at the farthest depth searched
    /// (under the lowest height a part's top can have: the floor, where no
    /// part lies) is never picked, not even at the fixed Z once sweeps are
    /// spent; the frame counts as having nothing to pick. Off: such a
    /// candidate is a fallback like any other without a height. On by
    /// default since 2026-12-24: a nut's top stands 6.5 mm over the floor,
    /// and the search reaches about 2 mm under the lowest plausible top.
    /// It never fired on the tuning seeds, in style or on the fourth
    /// family; on the fifth it ends emptied bins without three attempts at
    /// their floor (`models/eval/floor/README.md`).
    pub pass_over_floor: bool,
}

/// The default second ring's outer radius, mm (see
/// [`StereoSection::retry_ring_outer_mm`]; a default since 2026-12-24).
pub const DEFAULT_RETRY_RING_OUTER_MM: f64 = 6.5;

/// The default second ring's least uniqueness margin (see
/// [`StereoSection::retry_min_uniqueness`]).
pub const DEFAULT_RETRY_MIN_UNIQUENESS: f32 = 0.06;

/// The default loose left-right limit, pixels (see
/// [`StereoSection::loose_left_right_px`]).
pub const DEFAULT_LOOSE_LEFT_RIGHT_PX: f64 = 3.0;

impl Default for StereoSection {
    fn default() -> Self {
        let limits = HeightLimits::default();
        Self {
            enabled: false,
            calibration: None,
            fallback: HeightFallback::FixedZAfterSweeps,
            prefer_top_within: 0.05,
            lowest_mm: limits.lowest_mm,
            highest_mm: limits.highest_mm,
            max_tilt_deg: DEFAULT_MAX_TILT_DEG,
            loose_left_right_px: DEFAULT_LOOSE_LEFT_RIGHT_PX,
            min_ring_in_view: DepthParams::default().min_ring_in_view,
            ring_outer_mm: DepthParams::default().outer_radius_mm,
            min_uniqueness: DepthParams::default().min_uniqueness,
            retry_ring_outer_mm: DEFAULT_RETRY_RING_OUTER_MM,
            retry_min_uniqueness: DEFAULT_RETRY_MIN_UNIQUENESS,
            min_raised_depth_score: DEFAULT_MIN_RAISED_DEPTH_SCORE,
            raised_mm: DEFAULT_RAISED_MM,
            stir_at_raised: true,
            pass_over_floor: true,
        }
    }
}

/// How the loop uses heights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeightPolicy {
    /// A candidate without a height.
    pub fallback: HeightFallback,
    /// The score band taken top-most first.
    pub prefer_top_within: f32,
    /// Steepest measured tilt picked while sweeps are left, degrees.
    pub max_tilt_deg: f64,
    /// Largest left-right disagreement, pixels, at which a candidate the
    /// strict check refused is picked at its match's height (0: never).
    pub loose_left_right_px: f64,
    /// Least depth-match score of a raised candidate picked while sweeps
    /// are left (0: no check).
    pub min_raised_depth_score: f32,
    /// Heights over this are raised, mm.
    pub raised_mm: f64,
    /// Stir through the highest raised point ([`StereoSection::stir_at_raised`]).
    pub stir_at_raised: bool,
    /// Never pick where the depth match lies at the floor
    /// ([`StereoSection::pass_over_floor`]).
    pub pass_over_floor: bool,
}

/// The default least depth-match score of a raised candidate picked while
/// sweeps are left. On the tuning seeds (stacked bins, randomized, stock
/// cup, seeds 300 000–300 004) it gave 96.3 ± 3.7 % success against
/// 93.5 ± 5.1 % without; tilted failures over 3 mm matched at a median
/// 0.63–0.69, successes at those heights at 0.85–0.88.
pub const DEFAULT_MIN_RAISED_DEPTH_SCORE: f32 = 0.7;

/// The default height over which a candidate counts as raised, mm: half
/// an M8 nut's 6.5 mm thickness, over the height errors at floor nuts
/// (95th percentile under 1.5 mm).
pub const DEFAULT_RAISED_MM: f64 = 3.0;

/// The default steepest tilt, degrees: 90, no tilt check. On the tuning
/// seeds (stacked bins, randomized, stock cup, seeds 300 000–300 004) a
/// check at 25° gave 89.1 ± 7.1 % success and one at 30° 87.2 ± 10.3 %,
/// against 88.8 ± 8.8 % without: the measure finds nuts tilted 35° or
/// more, but reads some of the 25–35° ones that fail at 13–23°, and it
/// triples the depth time per attempt (4 → 14 ms).
pub const DEFAULT_MAX_TILT_DEG: f64 = 90.0;

impl StereoSection {
    /// Checks values that parse but cannot work.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.prefer_top_within.is_finite() && (0.0..=1.0).contains(&self.prefer_top_within)) {
            return Err(format!("stereo.prefer_top_within {} must lie in 0..=1", self.prefer_top_within));
        }
        if !(self.lowest_mm.is_finite() && self.highest_mm.is_finite() && self.lowest_mm < self.highest_mm) {
            return Err(format!(
                "stereo.lowest_mm {} must be finite and below stereo.highest_mm {}",
                self.lowest_mm, self.highest_mm
            ));
        }
        if !(self.max_tilt_deg.is_finite() && self.max_tilt_deg > 0.0 && self.max_tilt_deg <= 90.0) {
            return Err(format!("stereo.max_tilt_deg {} must lie in (0, 90]", self.max_tilt_deg));
        }
        if !(self.loose_left_right_px.is_finite() && (0.0..=10.0).contains(&self.loose_left_right_px)) {
            return Err(format!(
                "stereo.loose_left_right_px {} must lie in 0..=10",
                self.loose_left_right_px
            ));
        }
        if !(self.min_ring_in_view.is_finite() && self.min_ring_in_view > 0.0 && self.min_ring_in_view <= 1.0)
        {
            return Err(format!("stereo.min_ring_in_view {} must lie in (0, 1]", self.min_ring_in_view));
        }
        let inner = DepthParams::default().inner_radius_mm;
        if !(self.ring_outer_mm.is_finite() && self.ring_outer_mm > inner + 1.0 && self.ring_outer_mm <= 15.0)
        {
            return Err(format!(
                "stereo.ring_outer_mm {} must lie in ({}, 15]: over the ring's inner radius, {inner} mm, by more than 1 mm",
                self.ring_outer_mm,
                inner + 1.0
            ));
        }
        if !(self.min_uniqueness.is_finite() && (0.0..=1.0).contains(&self.min_uniqueness)) {
            return Err(format!("stereo.min_uniqueness {} must lie in 0..=1", self.min_uniqueness));
        }
        let retry = self.retry_ring_outer_mm;
        if !(retry == 0.0 || (retry.is_finite() && retry > inner + 1.0 && retry <= 15.0)) {
            return Err(format!(
                "stereo.retry_ring_outer_mm {retry} must be 0 (off) or lie in ({}, 15]",
                inner + 1.0
            ));
        }
        if !(self.retry_min_uniqueness.is_finite() && (0.0..=1.0).contains(&self.retry_min_uniqueness)) {
            return Err(format!(
                "stereo.retry_min_uniqueness {} must lie in 0..=1",
                self.retry_min_uniqueness
            ));
        }
        if !(self.min_raised_depth_score.is_finite() && (0.0..=1.0).contains(&self.min_raised_depth_score)) {
            return Err(format!(
                "stereo.min_raised_depth_score {} must lie in 0..=1 (0: off)",
                self.min_raised_depth_score
            ));
        }
        if !(self.raised_mm.is_finite() && self.raised_mm >= 0.0) {
            return Err(format!("stereo.raised_mm {} must be finite and not negative", self.raised_mm));
        }
        Ok(())
    }

    /// The plausible heights.
    pub fn limits(&self) -> HeightLimits {
        HeightLimits { lowest_mm: self.lowest_mm, highest_mm: self.highest_mm }
    }

    /// How the loop uses heights.
    pub fn policy(&self) -> HeightPolicy {
        HeightPolicy {
            fallback: self.fallback,
            prefer_top_within: self.prefer_top_within,
            max_tilt_deg: self.max_tilt_deg,
            loose_left_right_px: self.loose_left_right_px,
            min_raised_depth_score: self.min_raised_depth_score,
            raised_mm: self.raised_mm,
            stir_at_raised: self.stir_at_raised,
            pass_over_floor: self.pass_over_floor,
        }
    }

    /// The gauge of a camera whose eyes give frames of `eye_size`, from
    /// the calibration file and the hand-eye `calibration` (its pairs lie
    /// in the workspace crop `crop`): a clear error when the file is
    /// missing, unreadable, for another frame size, or not this camera's.
    pub fn gauge(
        &self,
        eye_size: [u32; 2],
        calibration: &Calibration,
        crop: Option<[u32; 4]>,
    ) -> anyhow::Result<HeightGauge> {
        let path = self.calibration.as_ref().ok_or_else(|| {
            anyhow::anyhow!("stereo.enabled needs stereo.calibration: the ZED's SN<serial>.conf or a stereo calibration JSON")
        })?;
        let stereo = StereoCalibration::load(path, eye_size)?;
        self.gauge_from(&stereo, calibration, crop)
    }

    /// The gauge from a stereo calibration already read.
    pub fn gauge_from(
        &self,
        stereo: &StereoCalibration,
        calibration: &Calibration,
        crop: Option<[u32; 4]>,
    ) -> anyhow::Result<HeightGauge> {
        let rect = stereo.rectify()?;
        let params = DepthParams {
            pixels_per_mm: calibration.pixels_per_mm(),
            min_ring_in_view: self.min_ring_in_view,
            outer_radius_mm: self.ring_outer_mm,
            min_uniqueness: self.min_uniqueness,
            retry_ring: (self.retry_ring_outer_mm > 0.0)
                .then_some((self.retry_ring_outer_mm, self.retry_min_uniqueness)),
            ..DepthParams::default()
        };
        let origin = crop.map_or([0.0, 0.0], |[x, y, _, _]| [f64::from(x), f64::from(y)]);
        let gauge = HeightGauge::new(rect, &calibration.pairs, origin, params, self.limits())?;
        let m = gauge.markers();
        tracing::info!(
            normal = ?m.plane.normal,
            distance_mm = -m.plane.offset_mm,
            rms_mm = m.plane.rms_mm,
            "stereo heights measured from the calibration markers' plane"
        );
        Ok(gauge)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn settings_that_parse_but_cannot_work_are_refused_by_name() {
        assert_eq!(StereoSection::default().validate(), Ok(()));
        let bad = [
            StereoSection { loose_left_right_px: -1.0, ..StereoSection::default() },
            StereoSection { loose_left_right_px: f64::NAN, ..StereoSection::default() },
            StereoSection { min_ring_in_view: 0.0, ..StereoSection::default() },
            StereoSection { min_ring_in_view: 1.5, ..StereoSection::default() },
            StereoSection { ring_outer_mm: 3.5, ..StereoSection::default() },
            StereoSection { ring_outer_mm: f64::INFINITY, ..StereoSection::default() },
            StereoSection { min_uniqueness: -0.1, ..StereoSection::default() },
            StereoSection { min_uniqueness: f32::NAN, ..StereoSection::default() },
            StereoSection { retry_ring_outer_mm: 2.0, ..StereoSection::default() },
            StereoSection { retry_min_uniqueness: 2.0, ..StereoSection::default() },
        ];
        for (section, name) in bad.iter().zip([
            "loose_left_right_px",
            "loose_left_right_px",
            "min_ring_in_view",
            "min_ring_in_view",
            "ring_outer_mm",
            "ring_outer_mm",
            "min_uniqueness",
            "min_uniqueness",
            "retry_ring_outer_mm",
            "retry_min_uniqueness",
        ]) {
            let e = section.validate().expect_err("refused");
            assert!(e.contains(name), "{e}");
        }
        let off = StereoSection { loose_left_right_px: 0.0, ..StereoSection::default() };
        assert_eq!(off.validate(), Ok(()), "0 turns the loose match off");
    }
}
