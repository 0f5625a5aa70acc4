//! Asking the detector about a frame: which operation each mode sends,
//! with which parameters, how the answers become [`Candidate`]s, and the
//! retries with backoff while the server is away.

use std::time::Instant;

use super::config::{pixels_per_mm_to_send, Mode, SWEEP_HINT_SCORE};
use super::policy::{Answer, Candidate};
use super::report::CellError;
use super::sense::Frame;
use super::PickLoop;
use crate::camera::Camera;
use crate::client::ClientError;
use crate::detector::Detector;
use crate::reference::best_finite;
use crate::robot::Robot;
use crate::status::CellState;
use image::GrayImage;

/// The answer to a frame, or word that it went stale while the server was away.
pub(super) enum Asked {
    Answer(Answer),
    Stale,
}

/// Candidates from full-frame matching peaks of a template of `symmetry`, best first.
fn peak_candidates(peaks: &[api::MatchPeak], symmetry: Option<f32>) -> Vec<Candidate> {
    let mut c: Vec<Candidate> =
        peaks.iter().map(|p| Candidate { template_symmetry: symmetry, ..Candidate::from_peak(p) }).collect();
    c.sort_by(|a, b| b.score.total_cmp(&a.score));
    c
}

/// A refined box as a candidate: at its template's aligned centre where the
/// server reports one, else the box's centre; a box the server did not
/// accept (below `threshold`, the one asked for), or whose template is not
/// `symmetric` enough, never counts as reaching it.
fn box_candidate(d: &api::RefinedDetection, threshold: f32, symmetric: bool) -> Candidate {
    let picks = d.accepted && symmetric;
    Candidate {
        center: d.grasp_point.unwrap_or([(d.bbox[0] + d.bbox[2]) / 2.0, (d.bbox[1] + d.bbox[3]) / 2.0]),
        bbox: d.bbox,
        score: if picks { d.score } else { d.score.min(threshold - f32::EPSILON) },
        seal_score: d.seal_score,
        confidence: Some(d.yolo_confidence),
        template_symmetry: d.template_symmetry,
    }
}

impl<C: Camera, R: Robot, D: Detector> PickLoop<C, R, D> {
    /// The parameters every request carries: the seed, varied by frame
    /// (`pick.seed`, 0 when unset, XOR the frame's number: a frame the loop
    /// sees again after a refused or stuck candidate is searched afresh
    /// rather than the same way), and the frame's scale.
    fn frame_params(&self) -> api::FrameParams {
        // Four decimals, as the cell has always sent it.
        let ppm = pixels_per_mm_to_send(self.config.pick.pixels_per_mm, self.calibration.pixels_per_mm())
            .map(|p| ((p * 1e4).round() / 1e4) as f32);
        api::FrameParams {
            seed: Some(self.config.pick.seed.unwrap_or(0) ^ self.seq),
            pixels_per_mm: ppm,
            ..Default::default()
        }
    }

    /// The lowest score worth reporting: weaker peaks come back too when
    /// sweeps are on, as they show where a pile is to sweep.
    fn report_from(&self) -> f32 {
        let threshold = self.request_threshold();
        if self.config.pick.max_sweeps > 0 {
            threshold.min(SWEEP_HINT_SCORE)
        } else {
            threshold
        }
    }

    async fn query(&mut self, image: &GrayImage) -> Result<Answer, ClientError> {
        match self.config.pick.mode {
            Mode::Hybrid => self.query_hybrid(image).await,
            Mode::Template => self.query_template(image).await,
        }
    }

    /// Hybrid mode: `/v1/refine`; when no box can be picked and sweeps are
    /// left, a full-frame template search whose peaks aim the sweep.
    async fn query_hybrid(&mut self, image: &GrayImage) -> Result<Answer, ClientError> {
        let asked = self.request_threshold();
        let params = api::RefineParams {
            frame: self.frame_params(),
            strategy: Some(self.config.pick.refine_strategy.to_string()),
            accept_threshold: Some(asked),
            // The loop's thresholds and calibrations are in match units.
            rank: Some("match".into()),
            ..Default::default()
        };
        let r = self.detector.refine(image, &params).await?;
        let keep_rejected = self.config.pick.max_sweeps > 0;
        // Accepted boxes not picked for their template's symmetry.
        let mut asymmetric = 0;
        let mut candidates: Vec<Candidate> = r
            .detections
            .iter()
            .filter(|d| d.accepted || keep_rejected)
            .map(|d| {
                let symmetric = self.symmetric_enough(d.template_symmetry);
                asymmetric += u64::from(d.accepted && !symmetric);
                box_candidate(d, asked, symmetric)
            })
            .collect();
        self.counters.asymmetric_templates += asymmetric;
        let order = self.config.pick.box_order;
        candidates.sort_by(|a, b| b.order_key(order).total_cmp(&a.order_key(order)));
        let best_score = best_finite(candidates.iter().map(|c| c.score));
        // The best accepted box's template: the warm start of a search for
        // sweep aims when no box can be picked.
        let latent = r
            .detections
            .iter()
            .filter(|d| d.accepted)
            .max_by(|a, b| a.score.total_cmp(&b.score))
            .and_then(|d| d.latent)
            .or(self.latent);
        let server_ms = r.timings.total_ms;
        let search = self.sweeps_left() || self.config.pick.fallback_pick_threshold.is_some();
        if self.any_pickable(&candidates) || !search {
            return Ok(Answer { candidates, latent, updated: false, best_score, server_ms });
        }
        let mut answer = self.fallback_search(image, latent).await?;
        answer.best_score = best_score;
        answer.server_ms += server_ms;
        Ok(answer)
    }

    /// Hybrid mode with no box to pick: YOLO proposes none (the nuts left
    /// are covered or tilted, which it was trained to pass over, or it
    /// misses them) or every box fails the seal check. A full-frame
    /// template search, warm from `latent`, shows where the nuts lie, so a
    /// sweep can free them; its peaks are aims only, unless
    /// `pick.fallback_pick_threshold` is set and they reach it.
    pub(super) async fn fallback_search(
        &mut self,
        image: &GrayImage,
        latent: Option<api::Latent>,
    ) -> Result<Answer, ClientError> {
        let below = self.aims_only_score();
        let aims = self.template_search(image, latent, SWEEP_HINT_SCORE).await?;
        let symmetric = self.symmetric_enough(aims.template_symmetry);
        let pick_from = self.config.pick.fallback_pick_threshold.filter(|_| symmetric);
        let candidates = aims
            .detections
            .iter()
            .map(|p| {
                let peak = Candidate { template_symmetry: aims.template_symmetry, ..Candidate::from_peak(p) };
                let picks = pick_from.is_some_and(|t| peak.score >= t);
                Candidate { score: if picks { peak.score } else { peak.score.min(below) }, ..peak }
            })
            .collect();
        Ok(Answer {
            candidates,
            latent: Some(aims.latent),
            updated: true,
            best_score: None,
            server_ms: aims.timings.total_ms,
        })
    }

    /// Whether any of `candidates` reaches the threshold and the seal floor.
    pub(super) fn any_pickable(&self, candidates: &[Candidate]) -> bool {
        let (threshold, floor) = (self.threshold(candidates), self.seal_floor(candidates));
        candidates.iter().any(|c| c.pickable(threshold, floor))
    }

    /// Template mode: `/v1/match` with the current template while it finds
    /// something to pick, else `/v1/template` for a new one on this frame;
    /// a new one too where the last frame's candidates that passed were all
    /// passed over (stuck spots, stereo's checks), since the same template
    /// would find the same ones again. A template found not symmetric
    /// enough (`pick.min_template_symmetry`) is not picked with, nor
    /// searched on from.
    async fn query_template(&mut self, image: &GrayImage) -> Result<Answer, ClientError> {
        let mut server_ms = 0.0;
        let mut warm = self.latent;
        let match_with = self.latent.filter(|_| !std::mem::take(&mut self.search_next));
        if let Some(z) = match_with {
            let params = api::MatchParams {
                frame: self.frame_params(),
                latent: Some(z),
                threshold: Some(self.report_from()),
                past_edge_px: Some(self.past_edge_px()),
                ..Default::default()
            };
            let r = self.detector.match_template(image, &params).await?;
            server_ms += r.timings.total_ms;
            let candidates = peak_candidates(&r.detections, r.template_symmetry);
            if !self.symmetric_enough(r.template_symmetry) {
                warm = None;
            } else if self.any_pickable(&candidates) {
                let best_score = Some(r.best_score);
                return Ok(Answer { candidates, latent: Some(z), updated: false, best_score, server_ms });
            }
        }
        let r = self.template_search(image, warm, self.report_from()).await?;
        let mut candidates = peak_candidates(&r.detections, r.template_symmetry);
        if !self.symmetric_enough(r.template_symmetry) {
            self.counters.asymmetric_templates += 1;
            let below = self.aims_only_score();
            candidates.iter_mut().for_each(|c| c.score = c.score.min(below));
        }
        Ok(Answer {
            candidates,
            latent: Some(r.latent),
            updated: true,
            best_score: Some(r.best_score),
            server_ms: server_ms + r.timings.total_ms,
        })
    }

    /// The highest score a candidate that may only aim sweeps keeps: under
    /// any threshold the calibration could set.
    fn aims_only_score(&self) -> f32 {
        self.request_threshold() - f32::EPSILON
    }

    /// Whether a template the server scores `symmetry` may be picked with
    /// (`pick.min_template_symmetry`); one from a server that reports no
    /// symmetry is.
    fn symmetric_enough(&self, symmetry: Option<f32>) -> bool {
        let min = self.config.pick.min_template_symmetry();
        min <= 0.0 || symmetry.is_none_or(|s| s >= min)
    }

    /// A template update on `image` (`/v1/template` with the configured
    /// strategy, warm from `latent` for `cem_warm`), reporting its peaks
    /// from `report_from`. (`&mut self`: the loop holds a judge that is
    /// `Send` but not `Sync`, so its futures may not share `&self`.)
    async fn template_search(
        &mut self,
        image: &GrayImage,
        latent: Option<api::Latent>,
        report_from: f32,
    ) -> Result<api::TemplateResponse, ClientError> {
        let strategy = self.config.pick.update_strategy;
        let params = api::TemplateParams {
            frame: self.frame_params(),
            strategy: Some(strategy.to_string()),
            threshold: Some(report_from),
            latent: latent.filter(|_| strategy == api::UpdateStrategyName::CemWarm),
            past_edge_px: Some(self.past_edge_px()),
            ..Default::default()
        };
        let r = self.detector.template(image, &params).await?;
        self.counters.template_updates += 1;
        self.update_status(|s| s.template_updates += 1);
        Ok(r)
    }

    /// How far the template searches' windows reach past the frame's
    /// edges: `pick.past_edge_px`, or `pick.past_edge_px_after_sweeps`
    /// where larger once no sweep is left (a nut in the frame's corner,
    /// which no window inside the frame reaches, is then found; before,
    /// such finds are often nuts leaning on the bin's wall, too tilted to
    /// seal).
    fn past_edge_px(&self) -> u32 {
        let pick = &self.config.pick;
        if self.sweeps_left() {
            pick.past_edge_px
        } else {
            pick.past_edge_px.max(pick.past_edge_px_after_sweeps)
        }
    }

    /// Asks the server about `frame`, retrying with backoff; `Stale` once
    /// the frame is too old to act on.
    pub(super) async fn ask(&mut self, frame: &Frame) -> Result<Asked, CellError> {
        let mut attempt = 0u32;
        let waiting_since = Instant::now();
        loop {
            let e = match self.query(&frame.image).await {
                Ok(answer) => {
                    self.update_status(|s| {
                        s.server_up = true;
                        if s.state == CellState::WaitingForServer {
                            s.state = CellState::Running;
                        }
                    });
                    return Ok(Asked::Answer(answer));
                }
                Err(e) if e.retryable() => e,
                Err(e) => return Err(CellError::Server(e)),
            };
            self.counters.server_retries += 1;
            let message = e.to_string();
            self.update_status(|s| {
                s.server_up = false;
                s.server_retries += 1;
                s.state = CellState::WaitingForServer;
                s.last_error = Some(message);
            });
            if waiting_since.elapsed() > self.config.server_patience {
                return Err(CellError::Server(e));
            }
            let delay = self.config.backoff.delay(attempt, &mut self.rng);
            tracing::warn!(retry_in_ms = delay.as_millis() as u64, "{e}");
            tokio::time::sleep(delay).await;
            attempt += 1;
            if frame.captured_at.elapsed() > self.config.max_frame_age() {
                return Ok(Asked::Stale);
            }
        }
    }
}
