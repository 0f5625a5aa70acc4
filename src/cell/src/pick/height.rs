//! Pick heights from the stereo pair: which candidate goes first among
//! near-equal scores (the top-most), and the Z each is picked at.
//!
//! With a [`HeightGauge`], the candidates scoring within
//! `prefer_top_within` of the best (at most [`MAX_GAUGED`] of them) are
//! measured and taken highest first; a later candidate is measured only
//! when the loop reaches it. A candidate is picked at `robot.pick_z_mm`
//! plus its height above the calibration markers' plane. One without a
//! height falls back as [`HeightFallback`] says: `fixed_z` picks it at
//! `robot.pick_z_mm`, but only once no candidate of the frame with a
//! height can be picked (at a fixed Z a stock cup presses a stacked nut
//! past its travel); `fixed_z_after_sweeps` waits, besides, until no sweep
//! is left; `skip` never picks it. Before a candidate with a
//! height is picked, its top face's tilt is measured too
//! ([`HeightGauge::height_and_tilt_at`]); while a sweep can still change
//! the pile, one tilted past `stereo.max_tilt_deg` is passed over (a
//! suction cup does not seal on it, and a sweep may lay it flat). So is
//! one measured over `stereo.raised_mm` whose depth match scores under
//! `stereo.min_raised_depth_score` (0.7 by default): a nut leaning on
//! another, whose face's disparity changes across the ring.

use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::policy::Candidate;
use super::PickLoop;
use crate::camera::Camera;
use crate::detector::Detector;
use crate::robot::Robot;
use crate::stereo::{DepthRefusal, GraspHeight, HeightFallback, HeightGauge, HeightPolicy};

/// Most candidates measured before one is chosen (each costs a disparity
/// search of a few milliseconds).
pub const MAX_GAUGED: usize = 4;

/// How a pick's Z was had, as the data engine records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PickHeight {
    /// The grasp point's height above the markers' plane, mm (`None`:
    /// refused, picked at the fallback Z; with `refused` set, the height
    /// of a match only the strict left-right check refused).
    pub height_mm: Option<f64>,
    /// The depth match's normalised cross-correlation: its confidence.
    pub depth_score: Option<f32>,
    /// Its margin over the best match more than 2 px away.
    pub uniqueness: Option<f32>,
    /// Why the strict search gave no height.
    pub refused: Option<String>,
    /// The grasp point's robot XY from its 3-D point, mm, which the target
    /// takes instead of the pixel map's (right only on the markers' plane).
    #[serde(default)]
    pub robot_xy_mm: Option<[f64; 2]>,
    /// The top face's tilt from the markers' plane, degrees, when measured.
    #[serde(default)]
    pub tilt_deg: Option<f64>,
    /// Milliseconds spent measuring heights on this frame.
    pub depth_ms: f64,
}

/// The stereo side of a loop: the gauge and how its heights are used.
#[derive(Debug, Clone)]
pub struct Heights {
    /// Measures heights.
    pub gauge: HeightGauge,
    /// Uses them.
    pub policy: HeightPolicy,
}

/// A candidate in the order it is tried, with its height once measured.
pub(super) struct Ranked {
    pub index: usize,
    pub candidate: Candidate,
    pub height: Option<Result<GraspHeight, DepthRefusal>>,
}

impl<C: Camera, R: Robot, D: Detector> PickLoop<C, R, D> {
    /// The order in which `eligible` candidates (best score first) are
    /// tried: with heights, the near-best ones measured and highest first.
    pub(super) fn pick_order(
        &self,
        eligible: Vec<(usize, Candidate)>,
        eyes: Option<&(image::GrayImage, image::GrayImage)>,
        depth_ms: &mut f64,
    ) -> Vec<Ranked> {
        let mut ranked: Vec<Ranked> = eligible
            .into_iter()
            .map(|(index, candidate)| Ranked { index, candidate, height: None })
            .collect();
        let (Some(heights), Some(eyes)) = (self.heights.as_ref(), eyes) else { return ranked };
        let Some(best) = ranked.first().map(|r| r.candidate.score) else { return ranked };
        let band = ranked
            .iter()
            .take(MAX_GAUGED)
            .take_while(|r| r.candidate.score >= best - heights.policy.prefer_top_within)
            .count();
        for r in &mut ranked[..band.max(1)] {
            r.height = Some(measure(&heights.gauge, eyes, r.candidate.center, false, depth_ms));
        }
        let top = |r: &Ranked| match &r.height {
            Some(Ok(h)) => h.height_mm,
            _ => f64::NEG_INFINITY,
        };
        // Stable: equal heights (and refusals) keep their score order.
        ranked[..band.max(1)].sort_by(|a, b| top(b).total_cmp(&top(a)));
        ranked
    }

    /// The Z to pick `r` at, measuring it first if it was not, and what
    /// the records say of it.
    pub(super) fn pick_z(
        &self,
        r: &mut Ranked,
        eyes: Option<&(image::GrayImage, image::GrayImage)>,
        depth_ms: &mut f64,
    ) -> ZChoice {
        let (Some(heights), Some(eyes)) = (self.heights.as_ref(), eyes) else {
            return ZChoice::At(self.config.pick_z_mm, None, None);
        };
        let check_tilt = heights.policy.max_tilt_deg < 90.0 && self.sweeps_left();
        let measured_tilt = matches!(&r.height, Some(Ok(h)) if h.tilt_deg.is_some());
        if check_tilt && !measured_tilt && !matches!(&r.height, Some(Err(_))) {
            r.height = Some(measure(&heights.gauge, eyes, r.candidate.center, true, depth_ms));
        }
        let height = r
            .height
            .get_or_insert_with(|| measure(&heights.gauge, eyes, r.candidate.center, false, depth_ms));
        if let (true, Ok(GraspHeight { tilt_deg: Some(tilt), .. })) = (check_tilt, &*height) {
            if *tilt > heights.policy.max_tilt_deg {
                tracing::info!("passed over {:?}: its face is tilted {tilt:.0}°", r.candidate.center);
                return ZChoice::Tilted;
            }
        }
        if let Ok(h) = &*height {
            let policy = &heights.policy;
            if h.height_mm > policy.raised_mm
                && h.depth.score < policy.min_raised_depth_score
                && self.sweeps_left()
            {
                tracing::info!(
                    "passed over {:?}: {:.1} mm up, its depth match scores {:.2} (leaning?)",
                    r.candidate.center,
                    h.height_mm,
                    h.depth.score
                );
                return ZChoice::Leaning;
            }
        }
        match height {
            Ok(h) => ZChoice::At(
                self.config.pick_z_mm + h.height_mm,
                Some(h.robot_xy),
                Some(PickHeight {
                    height_mm: Some(h.height_mm),
                    depth_score: Some(h.depth.score),
                    uniqueness: Some(h.depth.uniqueness),
                    refused: None,
                    robot_xy_mm: Some(h.robot_xy),
                    tilt_deg: h.tilt_deg,
                    depth_ms: *depth_ms,
                }),
            ),
            Err(e) => {
                tracing::info!("no height at {:?}: {e}", r.candidate.center);
                let refusal = *e;
                if heights.policy.pass_over_floor && matches!(refusal, DepthRefusal::BelowLowest { .. }) {
                    return ZChoice::Floor;
                }
                match heights.policy.fallback {
                    HeightFallback::FixedZAfterSweeps if self.sweeps_left() => ZChoice::Skip,
                    HeightFallback::FixedZ | HeightFallback::FixedZAfterSweeps => {
                        let loose = loose_height(heights, eyes, r.candidate.center, refusal, depth_ms);
                        let z = self.config.pick_z_mm + loose.map_or(0.0, |h| h.height_mm);
                        ZChoice::Fallback(
                            z,
                            loose.map(|h| h.robot_xy),
                            PickHeight {
                                height_mm: loose.map(|h| h.height_mm),
                                depth_score: loose.map(|h| h.depth.score),
                                uniqueness: loose.map(|h| h.depth.uniqueness),
                                refused: Some(refusal.to_string()),
                                robot_xy_mm: loose.map(|h| h.robot_xy),
                                tilt_deg: None,
                                depth_ms: *depth_ms,
                            },
                        )
                    }
                    HeightFallback::Skip => ZChoice::Skip,
                }
            }
        }
    }
}

/// Where a candidate is to be picked.
pub(super) enum ZChoice {
    /// At this Z (its height's, or the fixed Z without stereo), at the
    /// robot XY its 3-D point gives when measured (else the pixel map's).
    At(f64, Option<[f64; 2]>, Option<PickHeight>),
    /// Once no candidate of the frame with a height can be picked: at this
    /// Z (the fixed Z, or a loose match's height at its robot XY).
    Fallback(f64, Option<[f64; 2]>, PickHeight),
    /// Not at all.
    Skip,
    /// Not now: its face is tilted past `stereo.max_tilt_deg`.
    Tilted,
    /// Not now: it is raised and its depth match scores under
    /// `stereo.min_raised_depth_score` (a nut leaning on another).
    Leaning,
    /// Not at all: the depth match lies at the floor
    /// ([`crate::stereo::StereoSection::pass_over_floor`]).
    Floor,
}

/// The height of a candidate that the strict left-right check refused
/// (`refusal`), with the check loosened to the policy's
/// `loose_left_right_px`; `None` for any other refusal, or when the
/// loose match fails too.
fn loose_height(
    heights: &Heights,
    (left, right): &(image::GrayImage, image::GrayImage),
    at: [f32; 2],
    refusal: DepthRefusal,
    depth_ms: &mut f64,
) -> Option<GraspHeight> {
    let loose = heights.policy.loose_left_right_px;
    match refusal {
        DepthRefusal::Inconsistent { left_right_px } if loose > 0.0 && left_right_px <= loose => {
            timed(depth_ms, || heights.gauge.loose_height_at(left, right, at, loose)).ok()
        }
        _ => None,
    }
}

/// One candidate's height (and its face's tilt when `with_tilt`), timed
/// into `depth_ms`.
pub(super) fn measure(
    gauge: &HeightGauge,
    (left, right): &(image::GrayImage, image::GrayImage),
    at: [f32; 2],
    with_tilt: bool,
    depth_ms: &mut f64,
) -> Result<GraspHeight, DepthRefusal> {
    timed(depth_ms, || {
        if with_tilt {
            gauge.height_and_tilt_at(left, right, at)
        } else {
            gauge.height_at(left, right, at)
        }
    })
}

/// The height at a survey grid point (`HeightGauge::survey_height_at`),
/// its milliseconds added to `depth_ms`.
pub(super) fn survey(
    gauge: &HeightGauge,
    (left, right): &(image::GrayImage, image::GrayImage),
    at: [f32; 2],
    depth_ms: &mut f64,
) -> Result<GraspHeight, DepthRefusal> {
    timed(depth_ms, || gauge.survey_height_at(left, right, at))
}

/// `measure()`'s result, its milliseconds added to `depth_ms`.
fn timed<T>(depth_ms: &mut f64, measure: impl FnOnce() -> T) -> T {
    let started = Instant::now();
    let result = measure();
    *depth_ms += started.elapsed().as_secs_f64() * 1e3;
    result
}
