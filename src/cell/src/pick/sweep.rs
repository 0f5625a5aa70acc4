//! Where the loop sweeps the pile when a frame has nothing to pick, how
//! many sweeps it may still make, which failed spots a sweep gives
//! another chance, and when failures with no sweep left end the trial.

use super::config::{Mode, SWEEP_AIMS};
use super::height::survey;
use super::policy::{Answer, Candidate};
use super::sense::Frame;
use super::{Outcome, PickLoop};
use crate::camera::Camera;
use crate::detector::Detector;
use crate::robot::Robot;

/// A match's box this close to the frame's edge, pixels, is cut by it (a
/// window clamped inside the frame, or a box the edge cuts).
const EDGE_TOUCH_PX: f32 = 1.5;

/// A weak match this close to the calibrated workspace's edge, mm, is
/// swept along that edge with `pick.sweep_edge_inward`: an M8 nut is 13 mm
/// across its flats, so one leaning on the bin's wall has its centre
/// within about this of it.
const NEAR_WALL_MM: f64 = 15.0;

/// A stroke, `(from, to)`, robot coordinates, mm.
type Stroke = ([f64; 3], [f64; 3]);

/// A stroke and the pixel it was aimed at.
pub(super) type Aimed = (Stroke, [f32; 2]);

/// After this many sweeps in a row that moved nothing at their aims, the
/// frame's aims are not trusted and the next sweep stirs (set in advance:
/// one unmoved aim may be a part wedged against the wall, two in a row
/// say the matches are floor).
const STIR_AFTER_UNMOVED: u32 = 2;

/// The spacing, pixels, of the points a stir may be aimed at (about 9 mm
/// at 3.4 px/mm, under an M8 nut's 13 mm across its flats).
const STIR_GRID_PX: u32 = 32;

impl<C: Camera, R: Robot, D: Detector> PickLoop<C, R, D> {
    /// The pile was swept along `stroke` after the frame `image`: the
    /// failed spots get another chance (with `pick.stuck_until_changed`,
    /// only those in its reach where the next frame shows a change).
    pub(super) fn note_sweep(&mut self, image: &image::GrayImage, ((from, to), aim): Aimed) {
        if self.config.pick.stir_unmoved {
            self.spots.aimed_at(image, aim);
        }
        if !self.config.pick.stuck_until_changed {
            self.spots.pile_changed();
            return;
        }
        let reach = self.config.pick.sweep_length_mm;
        let calibration = &self.calibration;
        self.spots.swept(image, |px| {
            let p = calibration.pixel_to_robot([f64::from(px[0]), f64::from(px[1])]);
            distance_to_segment(p, [from[0], from[1]], [to[0], to[1]]) <= reach
        });
    }

    /// Whether this trial may still sweep the pile: `max_sweeps` not
    /// reached this trial, or since the last successful pick with
    /// `sweeps_restart_on_pick`.
    pub(super) fn sweeps_left(&self) -> bool {
        let spent = if self.config.pick.sweeps_restart_on_pick {
            self.counters.sweeps_since_pick
        } else {
            self.sweeps
        };
        spent < u64::from(self.config.pick.max_sweeps)
    }

    /// Counts an attempt's outcome: a success gives the sweep budget back
    /// (with `sweeps_restart_on_pick`) and starts the failure count
    /// afresh; a failure made with no sweep left adds to it.
    pub(super) fn count_outcome(&mut self, outcome: Outcome) {
        match outcome {
            Outcome::Success => {
                self.counters.sweeps_since_pick = 0;
                self.counters.failures_unswept = 0;
            }
            Outcome::Failure if !self.sweeps_left() => self.counters.failures_unswept += 1,
            Outcome::Failure | Outcome::Unverified | Outcome::RobotError => {}
        }
    }

    /// Why the trial ends after its last attempt, if it does: with
    /// `pick.halt_after_failures`, that many failed attempts in a row
    /// with no sweep left.
    pub(super) fn failure_halt(&self) -> Option<String> {
        let (failed, limit) = (self.counters.failures_unswept, self.config.pick.halt_after_failures);
        (limit > 0 && failed >= limit)
            .then(|| format!("{failed} failed attempts in a row with no sweep left"))
    }

    /// The sweep for a frame `image` with nothing to pick, from its
    /// `answer` ([`PickLoop::plan_sweep`]). With `pick.sweep_aims_from_search`
    /// in hybrid mode, a frame whose boxes passed the threshold and the
    /// seal floor, yet none was picked, is aimed by a full-frame template
    /// search's peaks instead (by its boxes where the search finds none,
    /// or fails: a sweep's aim is worth no trial), once
    /// `pick.sweep_aims_from_search_after` sweeps since the last pick have
    /// been made. With `pick.stir_unmoved`, aims where an earlier sweep
    /// moved nothing are passed over, and a frame left with none is stirred
    /// ([`PickLoop::stir`]). Depths a stir measures are timed into
    /// `depth_ms`.
    pub(super) async fn sweep_for(
        &mut self,
        frame: &Frame,
        answer: &Answer,
        depth_ms: &mut f64,
    ) -> Option<Aimed> {
        let image = &frame.image;
        // In hybrid mode a refine answer reaches a sweep only when a box
        // passed (otherwise the fallback search answered, `updated`).
        let boxes_passed = self.config.pick.mode == Mode::Hybrid && !answer.updated;
        let pick = &self.config.pick;
        let search_due = pick.sweep_aims_from_search
            && self.counters.sweeps_since_pick >= u64::from(pick.sweep_aims_from_search_after);
        if search_due && boxes_passed && !answer.candidates.is_empty() {
            match self.fallback_search(image, answer.latent).await {
                Ok(aims) if !aims.candidates.is_empty() => return self.sweep_live(frame, &aims, depth_ms),
                Ok(_) => {}
                Err(e) => tracing::warn!("template search for sweep aims failed, aiming at the boxes: {e}"),
            }
        }
        self.sweep_live(frame, answer, depth_ms)
    }

    /// [`PickLoop::plan_sweep`] over the aims of `answer` where no sweep
    /// was seen to move nothing; a stir when it had aims and all were such,
    /// when the last [`STIR_AFTER_UNMOVED`] sweeps moved nothing (and, in
    /// template mode, none of its aims reaches the pick threshold), or when
    /// no stroke reaches any of its aims.
    fn sweep_live(&mut self, frame: &Frame, answer: &Answer, depth_ms: &mut f64) -> Option<Aimed> {
        let image = &frame.image;
        if !self.config.pick.stir_unmoved {
            return self.plan_sweep(answer, image.dimensions());
        }
        let mut live = answer.clone();
        live.candidates.retain(|c| !self.spots.unmoved_aim(image, c.center));
        if self.spots.unmoved_in_a_row() >= STIR_AFTER_UNMOVED {
            // A weak match may be the floor. In template mode one that
            // reaches the pick threshold (0.68 unless calibrated; the fifth
            // family's floor facets match at 0.5-0.57) is a part the seal
            // check refused, covered or tilted, and stirs over bare floor
            // say nothing of it. Hybrid mode's calibrated threshold is
            // lower, and YOLO's boxes on those facets pass it: every aim
            // stays distrusted.
            if self.config.pick.mode == Mode::Template {
                let threshold = self.threshold(&answer.candidates);
                live.candidates.retain(|c| c.score >= threshold);
            } else {
                live.candidates.clear();
            }
        }
        let aimed = answer.candidates.is_empty() || !live.candidates.is_empty();
        match aimed.then(|| self.plan_sweep(&live, image.dimensions())).flatten() {
            None if !answer.candidates.is_empty() => self.stir(image, frame.eyes.as_ref(), depth_ms),
            planned => planned,
        }
    }

    /// A stroke through a point of the calibrated workspace in view, for a
    /// frame whose every aim a sweep was seen to leave as it was, or after
    /// [`STIR_AFTER_UNMOVED`] such sweeps in a row (a floor the template
    /// matches, with the parts it does not find elsewhere): with heights
    /// and `stereo.stir_at_raised`, the highest raised point
    /// ([`PickLoop::raised_point`]); else the point farthest from every
    /// sweep aim of the trial. Strokes turn as [`PickLoop::sweep_stroke`]'s
    /// do. `None` when no point fits. Its depths are timed into `depth_ms`.
    pub(super) fn stir(
        &self,
        image: &image::GrayImage,
        eyes: Option<&(image::GrayImage, image::GrayImage)>,
        depth_ms: &mut f64,
    ) -> Option<Aimed> {
        let points = self.stir_points(image.dimensions());
        let aims = self.spots.aims();
        // How far a grid point lies from the nearest aim so far, pixels.
        let clearance = |p: &[f32; 2]| {
            aims.iter().map(|a| (a[0] - p[0]).hypot(a[1] - p[1])).fold(f32::INFINITY, f32::min)
        };
        let farthest = || points.iter().copied().max_by(|a, b| clearance(&a.0).total_cmp(&clearance(&b.0)));
        let (px, mm) = self.raised_point(&points, image, eyes, depth_ms).or_else(farthest)?;
        Some((self.stroke_through(mm, (self.sweeps as f64 * 67.0).to_radians())?, px))
    }

    /// The points of a [`STIR_GRID_PX`] grid over a frame of `width` ×
    /// `height` that lie in the calibrated workspace: pixel and robot mm.
    fn stir_points(&self, (width, height): (u32, u32)) -> Vec<([f32; 2], [f64; 2])> {
        let z = self.config.pick_z_mm;
        let grid = (STIR_GRID_PX / 2..width).step_by(STIR_GRID_PX as usize).flat_map(|x| {
            (STIR_GRID_PX / 2..height).step_by(STIR_GRID_PX as usize).map(move |y| [x as f32, y as f32])
        });
        grid.filter_map(|px| {
            let mm = self.calibration.pixel_to_robot([f64::from(px[0]), f64::from(px[1])]);
            self.calibration.check(mm[0], mm[1], z).ok()?;
            Some((px, mm))
        })
        .collect()
    }

    /// With heights and `stereo.stir_at_raised`, the highest of `points`
    /// that the pair measures over `stereo.raised_mm` up and where no sweep
    /// was seen to move nothing (`image` still shows it as it was): a pile
    /// or a stacked pair stands there. Each depth is a survey's
    /// ([`crate::stereo::HeightGauge::survey_height_at`]: the default ring,
    /// whatever the grasp settings), timed into `depth_ms`.
    fn raised_point(
        &self,
        points: &[([f32; 2], [f64; 2])],
        image: &image::GrayImage,
        eyes: Option<&(image::GrayImage, image::GrayImage)>,
        depth_ms: &mut f64,
    ) -> Option<([f32; 2], [f64; 2])> {
        let (Some(heights), Some(eyes)) = (self.heights.as_ref(), eyes) else { return None };
        if !heights.policy.stir_at_raised {
            return None;
        }
        points
            .iter()
            .filter(|(px, _)| !self.spots.unmoved_aim(image, *px))
            .filter_map(|&(px, mm)| {
                let up = survey(&heights.gauge, eyes, px, depth_ms).ok()?.height_mm;
                (up > heights.policy.raised_mm).then_some((up, px, mm))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map(|(_, px, mm)| (px, mm))
    }

    /// The sweep for a frame of `frame_size` (width, height, pixels) with
    /// nothing to pick: through its weak matches
    /// ([`PickLoop::sweep_stroke`]), or, when it shows none, through those
    /// of the last frame that did, each once. Parts the frame's edge cuts
    /// (a stacked pair against the wall) or that the detector drops
    /// between frames stop showing, and a sweep where they were last seen
    /// moves them; a bin that is clear has few such aims left to spend.
    pub(super) fn plan_sweep(&mut self, answer: &Answer, frame_size: (u32, u32)) -> Option<Aimed> {
        if !answer.candidates.is_empty() {
            return self.sweep_stroke(&answer.candidates, self.sweeps, frame_size);
        }
        while !self.remembered_aims.is_empty() {
            let aim = self.remembered_aims.remove(0);
            if let Some(stroke) = self.sweep_stroke(&[aim], self.sweeps, frame_size) {
                return Some(stroke);
            }
        }
        None
    }

    /// A sweep stroke through one of the [`SWEEP_AIMS`] strongest weak
    /// matches, taken in turn (a part against the wall may not move, and
    /// the next one gets its turn): `sweep_length_mm` long, turned 67° more
    /// each time ([`PickLoop::stroke_through`]). With
    /// `pick.sweep_edge_inward`, a match the frame's edge cuts, or one near
    /// the workspace's edge, is swept along that edge instead
    /// ([`PickLoop::inward_line`]), or through its centre as before where
    /// no stroke along that edge fits the workspace (a match in the
    /// frame's corner, outside the calibrated area). `None` when there is
    /// nothing to aim at. An aim no stroke reaches (outside the calibrated
    /// workspace) passes its turn to the next: a sweep skipped there would
    /// be skipped again at the next frame, and the halt rule would end a
    /// trial that had other aims.
    pub(super) fn sweep_stroke(
        &self,
        candidates: &[Candidate],
        done: u64,
        frame_size: (u32, u32),
    ) -> Option<Aimed> {
        let aims = candidates.len().min(SWEEP_AIMS);
        (0..aims).find_map(|k| {
            let aim = &candidates[(done as usize + k) % aims];
            self.stroke_at(aim, done, frame_size).map(|stroke| (stroke, aim.center))
        })
    }

    /// [`PickLoop::sweep_stroke`]'s stroke for one aim.
    fn stroke_at(&self, aim: &Candidate, done: u64, frame_size: (u32, u32)) -> Option<Stroke> {
        let inward = self
            .config
            .pick
            .sweep_edge_inward
            .then(|| self.inward_line(aim, frame_size))
            .flatten()
            .and_then(|(point, angle)| self.stroke_through(point, angle));
        inward.or_else(|| {
            let centre =
                self.calibration.pixel_to_robot([f64::from(aim.center[0]), f64::from(aim.center[1])]);
            self.stroke_through(centre, (done as f64 * 67.0).to_radians())
        })
    }

    /// A stroke through the robot point `[cx, cy]` at `angle`:
    /// `sweep_length_mm` long, shortened until both ends lie in the
    /// calibrated workspace, or else from the point towards the middle of
    /// the workspace; `None` when neither fits.
    fn stroke_through(&self, [cx, cy]: [f64; 2], angle: f64) -> Option<Stroke> {
        let z = self.config.pick_z_mm;
        let mut half = self.config.pick.sweep_length_mm / 2.0;
        while half >= 5.0 {
            let from = [cx - half * angle.cos(), cy - half * angle.sin(), z];
            let to = [cx + half * angle.cos(), cy + half * angle.sin(), z];
            if self.calibration.check(from[0], from[1], z).is_ok()
                && self.calibration.check(to[0], to[1], z).is_ok()
            {
                return Some((from, to));
            }
            half *= 0.7;
        }
        // Near the wall: push from the aim point towards the middle of the workspace.
        let ws = &self.calibration.workspace_mm;
        let n = ws.len().max(1) as f64;
        let (mx, my) = ws.iter().fold((0.0, 0.0), |(a, b), p| (a + p[0] / n, b + p[1] / n));
        let (dx, dy) = (mx - cx, my - cy);
        let d = dx.hypot(dy);
        if d < 1e-6 {
            return None;
        }
        let length = self.config.pick.sweep_length_mm.min(d);
        let to = [cx + dx / d * length, cy + dy / d * length, z];
        let from = [cx, cy, z];
        (self.calibration.check(from[0], from[1], z).is_ok()
            && self.calibration.check(to[0], to[1], z).is_ok())
        .then_some((from, to))
    }

    /// The line (a robot point on it, mm, and its direction, radians) of
    /// a stroke that pushes `aim` inwards: along the frame's edge when it
    /// cuts the match's box ([`edge_line`]), else along the calibrated
    /// workspace's nearest edge when that lies within [`NEAR_WALL_MM`],
    /// halfway between the two (a part leaning on the bin's wall, which a
    /// stroke through it leaves there). `None` for a match clear of both.
    fn inward_line(&self, aim: &Candidate, frame_size: (u32, u32)) -> Option<([f64; 2], f64)> {
        let to_robot = |p: [f64; 2]| self.calibration.pixel_to_robot(p);
        if let Some((point, along)) = edge_line(aim, frame_size) {
            let a = to_robot(point);
            let b = to_robot([point[0] + along[0] * 10.0, point[1] + along[1] * 10.0]);
            return Some((a, (b[1] - a[1]).atan2(b[0] - a[0])));
        }
        let p = to_robot([f64::from(aim.center[0]), f64::from(aim.center[1])]);
        let ws = &self.calibration.workspace_mm;
        let wall = (0..ws.len())
            .map(|i| nearest_on_segment(p, ws[i], ws[(i + 1) % ws.len()]))
            .min_by(|a, b| distance(p, *a).total_cmp(&distance(p, *b)))?;
        let d = distance(p, wall);
        if !(1e-6..NEAR_WALL_MM).contains(&d) {
            return None;
        }
        let point = [(p[0] + wall[0]) / 2.0, (p[1] + wall[1]) / 2.0];
        Some((point, (wall[0] - p[0]).atan2(-(wall[1] - p[1]))))
    }
}

/// For a match whose box the edge of a frame of `(width, height)` cuts:
/// a line (a pixel on it and its unit direction) along that edge, a
/// quarter of the box outwards of the match's centre. A window held
/// inside the frame (or a box the edge cuts) is centred inwards of its
/// part, which lies between the centre and the edge: a stroke through the
/// centre pushes it outwards as often as not, and the bin's wall keeps
/// it there, where no whole window reaches it. A stroke along this line
/// has the part on its inner side and pushes it inwards. At a corner the
/// line runs across it. `None` for a match clear of the edges.
pub(super) fn edge_line(aim: &Candidate, (width, height): (u32, u32)) -> Option<([f64; 2], [f64; 2])> {
    let [x1, y1, x2, y2] = aim.bbox;
    let (w, h) = (width as f32, height as f32);
    let side = |low: bool, high: bool| f64::from(i8::from(high) - i8::from(low));
    let outward = [
        side(x1 <= EDGE_TOUCH_PX, x2 >= w - EDGE_TOUCH_PX),
        side(y1 <= EDGE_TOUCH_PX, y2 >= h - EDGE_TOUCH_PX),
    ];
    let norm = outward[0].hypot(outward[1]);
    if norm == 0.0 {
        return None;
    }
    let n = [outward[0] / norm, outward[1] / norm];
    let quarter = [f64::from(x2 - x1) / 4.0, f64::from(y2 - y1) / 4.0];
    let point = [f64::from(aim.center[0]) + n[0] * quarter[0], f64::from(aim.center[1]) + n[1] * quarter[1]];
    Some((point, [-n[1], n[0]]))
}

/// Distance from point `p` to the segment from `a` to `b`, mm.
pub(super) fn distance_to_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    distance(p, nearest_on_segment(p, a, b))
}

/// The point of the segment from `a` to `b` nearest to `p`.
fn nearest_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let length2 = dx * dx + dy * dy;
    let t = if length2 > 0.0 {
        (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    [a[0] + t * dx, a[1] + t * dy]
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_distance_to_a_stroke_is_to_its_nearest_point() {
        let (a, b) = ([0.0, 0.0], [40.0, 0.0]);
        assert_eq!(distance_to_segment([20.0, 10.0], a, b), 10.0, "beside its middle");
        assert_eq!(distance_to_segment([43.0, 4.0], a, b), 5.0, "past its end");
        assert_eq!(distance_to_segment([-3.0, 4.0], a, a), 5.0, "a stroke of no length");
    }

    fn window(center: [f32; 2], half: f32) -> Candidate {
        let [x, y] = center;
        Candidate {
            center,
            bbox: [x - half, y - half, x + half, y + half],
            score: 0.6,
            seal_score: None,
            confidence: None,
            template_symmetry: None,
        }
    }

    #[test]
    fn a_match_the_frames_edge_cuts_is_swept_along_that_edge_outside_its_centre() {
        // A 74 px window held inside a 640×480 frame at its bottom edge.
        let (point, along) = edge_line(&window([411.0, 442.5], 37.0), (640, 480)).expect("cut at the bottom");
        assert_eq!(point, [411.0, 442.5 + 18.5], "a quarter of the window below its centre");
        assert_eq!(along.map(f64::abs), [1.0, 0.0], "along the bottom edge");
        let (point, along) = edge_line(&window([37.0, 231.0], 37.0), (640, 480)).expect("cut at the left");
        assert_eq!(point, [18.5, 231.0]);
        assert_eq!(along.map(f64::abs), [0.0, 1.0]);
        let (point, along) = edge_line(&window([603.0, 37.0], 37.0), (640, 480)).expect("a corner");
        let s = std::f64::consts::FRAC_1_SQRT_2;
        assert!((point[0] - (603.0 + 18.5 * s)).abs() < 1e-9 && (point[1] - (37.0 - 18.5 * s)).abs() < 1e-9);
        assert!((along[0].abs() - s).abs() < 1e-9 && (along[1].abs() - s).abs() < 1e-9, "across the corner");
        assert_eq!(edge_line(&window([320.0, 240.0], 37.0), (640, 480)), None, "clear of every edge");
        assert_eq!(edge_line(&window([320.0, 441.0], 37.0), (640, 480)), None, "1.5 px short of the edge");
    }
}
