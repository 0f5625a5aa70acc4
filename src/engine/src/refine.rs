//! Hybrid refinement of YOLO proposals (paper §4.2) and its baselines.
//!
//! Each proposal above a low YOLO threshold gets a window of the gray frame
//! centred on its box, at the templates' scale: 64×64 pixels plus `margin`
//! on every side. A template is found for that window and its ZNCC (the best
//! over the margin's positions) replaces the YOLO confidence; boxes scoring
//! at least the acceptance threshold are kept. The CEM searches of all
//! proposals step in lockstep, so each step decodes every proposal's samples
//! in one decoder call.

use std::time::Instant;

use kernels::boxes::{BBox, Detection};
use kernels::cem::{Cem, CemParams, CemState, Gaussian};
use kernels::image::GrayImage;
use kernels::zncc::{disk_score, MatchContext};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vision::{DecodeParams, FrameView, Latent, TEMPLATE_SIDE};

use crate::frame::{check_scale, to_gray, window};
use crate::timing::{self, Timings};
use crate::update::{to_latent, to_latents, WarmStart};
use crate::{Engine, EngineError, ACCEPT_THRESHOLD, SEAL_RADIUS_PX};

/// How each proposal is scored.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RefineStrategy {
    /// CEM from N(0, I) with the paper's settings, against the proposal's window.
    Cem,
    /// CEM started at the encoder's latent of the window, with a smaller Σ₀ and fewer samples.
    CemWarm,
    /// The paper's §4.2.2 baseline: encode the window, decode μ, score that.
    Reconstruction,
    /// YOLO alone: the confidence is the score.
    None,
}

/// How a proposal's window is cut from the frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CropMode {
    /// A square at the templates' scale ([`RefineParams::scale`]) centred on
    /// the box: parts keep the size they have in the VAE's training crops,
    /// whatever the box's size. The default.
    TemplateScale,
    /// The paper's rule: the box (as a square of its longer side, centred)
    /// resized to 64×64, so the part fills the window.
    Box,
}

/// Settings of a refinement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineParams {
    /// How proposals are scored.
    pub strategy: RefineStrategy,
    /// YOLO confidence from which a box becomes a proposal (0.1).
    pub proposal_threshold: f32,
    /// YOLO NMS IoU.
    pub nms_iou: f32,
    /// At most this many proposals, best YOLO confidence first.
    pub max_proposals: usize,
    /// Score from which a refined box is accepted (the paper's 0.5).
    pub accept_threshold: f32,
    /// Extra template pixels around the 64×64 window on each side; the score is
    /// the best over the `(2·margin + 1)²` positions.
    pub margin: usize,
    /// Frame pixels per template pixel (see [`crate::MatchParams::scale`]).
    pub scale: f32,
    /// How windows are cut.
    pub crop: CropMode,
    /// CEM settings of the cold search (the paper's).
    pub cem: CemParams,
    /// How the warm start departs from `cem`.
    pub warm: WarmStart,
    /// Seed; proposal `i` uses `seed + i`.
    pub seed: u64,
    /// Stop the CEM searches between steps once this instant passes and
    /// answer with the best so far (the current means), flagged `partial`.
    pub deadline: Option<std::time::Instant>,
    /// Also propose where a full-frame template search peaks and no YOLO
    /// box lies (`None`: YOLO's proposals only, the paper's method).
    pub peak_proposals: Option<PeakProposals>,
}

/// Proposals beyond YOLO's: the template of the best accepted box (or, when
/// none is accepted, one found by CEM over the whole frame) is matched over
/// the frame, and every peak at or above the acceptance threshold whose
/// centre lies in no YOLO proposal becomes a nut-sized box, refined like
/// the others. A peak's box is accepted only if its seal score also
/// reaches `min_seal`: a nut under another part matches as well as a free
/// one over the whole window, and YOLO learned to pass those over.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeakProposals {
    /// Seal score a peak's box needs to be accepted.
    pub min_seal: f32,
    /// At most this many peaks are added.
    pub max_peaks: usize,
}

impl Default for PeakProposals {
    fn default() -> Self {
        Self { min_seal: 0.8, max_peaks: 32 }
    }
}

/// Where a refined box came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProposalSource {
    /// A YOLO box (or a caller's own proposal).
    Detector,
    /// A peak of the full-frame template search ([`PeakProposals`]).
    TemplatePeak,
}

/// Side of a template peak's box as a share of the template's: the nut's
/// across-corners width in the 64-pixel crops (about 45 px).
const PEAK_BOX_SHARE: f32 = 0.7;

impl Default for RefineParams {
    fn default() -> Self {
        Self {
            strategy: RefineStrategy::CemWarm,
            proposal_threshold: 0.1,
            nms_iou: 0.7,
            max_proposals: 100,
            accept_threshold: ACCEPT_THRESHOLD,
            margin: 0,
            scale: 1.0,
            crop: CropMode::TemplateScale,
            cem: CemParams::default(),
            warm: WarmStart::default(),
            seed: 0,
            deadline: None,
            peak_proposals: None,
        }
    }
}

impl RefineParams {
    fn validate(&self) -> Result<(), EngineError> {
        for (name, v) in [("proposal_threshold", self.proposal_threshold), ("nms_iou", self.nms_iou)] {
            if !(0.0..=1.0).contains(&v) {
                return Err(EngineError::Input(format!("{name} {v} is outside 0..=1")));
            }
        }
        if !(-1.0..=1.0).contains(&self.accept_threshold) {
            return Err(EngineError::Input(format!(
                "accept_threshold {} is outside -1..=1",
                self.accept_threshold
            )));
        }
        if self.margin > 32 {
            return Err(EngineError::Input(format!("margin {} is above 32 pixels", self.margin)));
        }
        if self.max_proposals == 0 || self.max_proposals > 1000 {
            return Err(EngineError::Input("max_proposals must be 1..=1000".into()));
        }
        if !(self.warm.variance.is_finite() && self.warm.variance > 0.0) {
            return Err(EngineError::Input(format!(
                "warm-start variance {} must be positive",
                self.warm.variance
            )));
        }
        check_scale(self.scale)
    }
}

/// One proposal after refinement.
#[derive(Debug, Clone, PartialEq)]
pub struct RefinedDetection {
    /// YOLO's box in frame pixels.
    pub bbox: BBox,
    /// YOLO's confidence.
    pub yolo_confidence: f32,
    /// The best template's ZNCC against the window (`None` for [`RefineStrategy::None`]).
    pub match_score: Option<f32>,
    /// Where the template sits best within [`ALIGN_PX`] template pixels of
    /// the box's centre, in frame pixels: the grasp point (the VAE's
    /// templates are centred on it). `None` for [`RefineStrategy::None`].
    pub grasp_point: Option<[f32; 2]>,
    /// The template's ZNCC over the suction cup's seal disk
    /// ([`crate::SEAL_RADIUS_PX`] around `grasp_point`): low when another
    /// part lies over the grasp point. `None` for [`RefineStrategy::None`].
    pub seal_score: Option<f32>,
    /// The score that decides: the match score, or YOLO's confidence without one.
    pub score: f32,
    /// Whether `score` reaches the acceptance threshold.
    pub accepted: bool,
    /// The template's latent (`None` for [`RefineStrategy::None`]).
    pub latent: Option<Latent>,
    /// CEM steps taken for this proposal.
    pub iterations: usize,
    /// YOLO's box, or a template peak's.
    pub source: ProposalSource,
}

/// The answer of [`Engine::refine`].
#[derive(Debug, Clone, PartialEq)]
pub struct RefineOutcome {
    /// Every proposal, best YOLO confidence first.
    pub detections: Vec<RefinedDetection>,
    /// Decoder calls made (all proposals share each CEM step's call).
    pub decoder_calls: usize,
    /// Whether the deadline cut the searches short (the scores are the best so far).
    pub partial: bool,
    /// Where the time went.
    pub timings: Timings,
}

impl RefineOutcome {
    /// The accepted detections, best score first.
    pub fn accepted(&self) -> Vec<&RefinedDetection> {
        let mut kept: Vec<_> = self.detections.iter().filter(|d| d.accepted).collect();
        kept.sort_by(|a, b| b.score.total_cmp(&a.score));
        kept
    }
}

/// A window's best match: its ZNCC, and the seal-disk ZNCC and grasp
/// point (frame pixels) of the template aligned near the box's centre.
#[derive(Debug, Clone, Copy)]
struct WindowScore {
    score: f32,
    seal: f32,
    grasp: [f32; 2],
}

/// Template pixels on each side of a box's centre over which the final
/// template is aligned for the seal check and the grasp point.
pub const ALIGN_PX: usize = 8;

/// One proposal's window and its matching context, and the wider window
/// the final template is aligned in.
struct Window {
    context: MatchContext,
    pixels: GrayImage,
    aligned: MatchContext,
    aligned_pixels: GrayImage,
    /// Frame pixels per window pixel.
    step: f32,
    /// The box's centre in frame pixels.
    centre: (f32, f32),
}

impl Engine {
    /// Detects with YOLO and re-scores every proposal.
    pub fn refine(&self, frame: &FrameView<'_>, params: &RefineParams) -> Result<RefineOutcome, EngineError> {
        let start = Instant::now();
        params.validate()?;
        let mut timings = Timings::default();
        let decode = DecodeParams {
            confidence: params.proposal_threshold,
            iou: params.nms_iou,
            max_detections: params.max_proposals,
        };
        let proposals = timings.time(timing::detect, || self.models().detector.detect(frame, &decode))?;
        let mut outcome = self.refine_proposals(frame, &proposals, params)?;
        if let (Some(peaks), true) = (params.peak_proposals, params.strategy != RefineStrategy::None) {
            let (extra, search) = self.peak_boxes(frame, &proposals, &outcome, params, &peaks)?;
            outcome.timings.add(&search);
            if !extra.is_empty() {
                let more = self.refine_proposals(frame, &extra, params)?;
                outcome.decoder_calls += more.decoder_calls;
                outcome.partial |= more.partial;
                outcome.timings.add(&more.timings);
                outcome.detections.extend(more.detections.into_iter().map(|mut d| {
                    d.source = ProposalSource::TemplatePeak;
                    d.accepted &= d.seal_score.is_some_and(|s| s >= peaks.min_seal);
                    d
                }));
            }
        }
        outcome.timings.detect = timings.detect;
        outcome.timings.total = start.elapsed();
        Ok(outcome)
    }

    /// The boxes of [`PeakProposals`]: peaks of the best accepted box's
    /// template (else a full-frame CEM search's) where no proposal lies.
    fn peak_boxes(
        &self,
        frame: &FrameView<'_>,
        proposals: &[Detection],
        refined: &RefineOutcome,
        params: &RefineParams,
        peaks: &PeakProposals,
    ) -> Result<(Vec<Detection>, Timings), EngineError> {
        let best = refined.accepted().first().and_then(|d| d.latent);
        let (found, timings) = match best {
            Some(latent) => {
                let match_params = crate::MatchParams {
                    threshold: params.accept_threshold,
                    max_detections: peaks.max_peaks + proposals.len(),
                    scale: params.scale,
                };
                let m = self.match_template(frame, &crate::TemplateSpec::Latent(latent), &match_params)?;
                (m.detections, m.timings)
            }
            None => {
                let update = crate::UpdateParams {
                    cem: params.cem,
                    threshold: params.accept_threshold,
                    scale: params.scale,
                    seed: params.seed,
                    deadline: params.deadline,
                    ..crate::UpdateParams::default()
                };
                let u = self.update_template(frame, &crate::UpdateStrategy::Cem, &update)?;
                (u.detections, u.timings)
            }
        };
        let half = PEAK_BOX_SHARE * TEMPLATE_SIDE as f32 * params.scale / 2.0;
        let covered = |(x, y): (f32, f32)| {
            proposals.iter().any(|p| p.bbox.x1 <= x && x <= p.bbox.x2 && p.bbox.y1 <= y && y <= p.bbox.y2)
        };
        let boxes = found
            .iter()
            .map(|p| p.center())
            .filter(|c| !covered(*c))
            .take(peaks.max_peaks)
            .map(|(x, y)| Detection {
                bbox: BBox::new(x - half, y - half, x + half, y + half),
                score: 0.0,
                class: 0,
            })
            .collect();
        Ok((boxes, timings))
    }

    /// Re-scores given proposals (YOLO's, or a caller's own boxes with their confidences).
    pub fn refine_proposals(
        &self,
        frame: &FrameView<'_>,
        proposals: &[Detection],
        params: &RefineParams,
    ) -> Result<RefineOutcome, EngineError> {
        let start = Instant::now();
        params.validate()?;
        let mut timings = Timings::default();
        if let Some(bad) = proposals
            .iter()
            .find(|p| ![p.bbox.x1, p.bbox.y1, p.bbox.x2, p.bbox.y2, p.score].iter().all(|v| v.is_finite()))
        {
            return Err(EngineError::Input(format!("proposal {bad:?} has a non-finite value")));
        }
        let boxes: Vec<BBox> = proposals.iter().map(|d| d.bbox).collect();
        let mut partial = false;
        let (scores, latents, iterations, decoder_calls) = match params.strategy {
            RefineStrategy::None => {
                (vec![None; boxes.len()], vec![None; boxes.len()], vec![0; boxes.len()], 0)
            }
            strategy => {
                let gray = to_gray(frame)?;
                let windows = timings.time(timing::matching, || self.windows(&gray, &boxes, params))?;
                self.score_windows(&windows, strategy, params, &mut timings, &mut partial)?
            }
        };
        let detections = proposals
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let score = scores[i].map_or(p.score, |s| s.score);
                RefinedDetection {
                    bbox: p.bbox,
                    yolo_confidence: p.score,
                    match_score: scores[i].map(|s| s.score),
                    grasp_point: scores[i].map(|s| s.grasp),
                    seal_score: scores[i].map(|s| s.seal),
                    score,
                    accepted: score >= params.accept_threshold,
                    latent: latents[i],
                    iterations: iterations[i],
                    source: ProposalSource::Detector,
                }
            })
            .collect();
        timings.total = start.elapsed();
        Ok(RefineOutcome { detections, decoder_calls, partial, timings })
    }

    /// Windows centred on each box, at template scale.
    fn windows(
        &self,
        gray: &GrayImage,
        boxes: &[BBox],
        params: &RefineParams,
    ) -> Result<Vec<Window>, EngineError> {
        let side = TEMPLATE_SIDE + 2 * params.margin;
        boxes
            .iter()
            .map(|b| {
                let (cx, cy) = b.center();
                // Frame pixels per window pixel.
                let step = match params.crop {
                    CropMode::TemplateScale => params.scale,
                    CropMode::Box => (b.width().max(b.height()) / TEMPLATE_SIDE as f32).max(1e-3),
                };
                let cut = |side: usize| {
                    let half = side as f32 * step / 2.0;
                    let pixels = window(gray.view(), cx - half, cy - half, side, side, step);
                    MatchContext::new(pixels.view(), TEMPLATE_SIDE, TEMPLATE_SIDE).map(|c| (c, pixels))
                };
                let (context, pixels) = cut(side)?;
                let (aligned, aligned_pixels) = cut(TEMPLATE_SIDE + 2 * ALIGN_PX)?;
                Ok(Window { context, pixels, aligned, aligned_pixels, step, centre: (cx, cy) })
            })
            .collect()
    }

    /// The best score (with its seal score) of each window's template, its
    /// latent, and the CEM steps taken.
    #[allow(clippy::type_complexity)]
    fn score_windows(
        &self,
        windows: &[Window],
        strategy: RefineStrategy,
        params: &RefineParams,
        timings: &mut Timings,
        partial: &mut bool,
    ) -> Result<(Vec<Option<WindowScore>>, Vec<Option<Latent>>, Vec<usize>, usize), EngineError> {
        let n = windows.len();
        if n == 0 {
            return Ok((Vec::new(), Vec::new(), Vec::new(), 0));
        }
        let margin = params.margin;
        let centre = |w: &Window| -> Result<GrayImage, EngineError> {
            Ok(w.pixels.crop(margin, margin, TEMPLATE_SIDE, TEMPLATE_SIDE)?)
        };
        let encode_all = |timings: &mut Timings| -> Result<Vec<Latent>, EngineError> {
            let mut crops = Vec::with_capacity(n * TEMPLATE_SIDE * TEMPLATE_SIDE);
            for w in windows {
                crops.extend_from_slice(centre(w)?.pixels());
            }
            let posteriors = timings.time(timing::encode, || self.models().encoder.encode(&crops))?;
            Ok(posteriors.iter().map(|p| p.mu).collect())
        };
        let mut decoder_calls = 0;
        let (finals, iterations) = match strategy {
            RefineStrategy::Reconstruction => (encode_all(timings)?, vec![0; n]),
            RefineStrategy::Cem | RefineStrategy::CemWarm => {
                let (cem_params, starts) = if strategy == RefineStrategy::CemWarm {
                    let mus = encode_all(timings)?;
                    let starts = mus
                        .iter()
                        .map(|mu| {
                            Gaussian::isotropic(
                                mu.iter().map(|&v| f64::from(v)).collect(),
                                params.warm.variance,
                            )
                            .map(Some)
                            .map_err(|e| EngineError::Search(e.to_string()))
                        })
                        .collect::<Result<Vec<_>, _>>()?;
                    (CemParams { samples: params.warm.samples, ..params.cem }, starts)
                } else {
                    (params.cem, vec![None; n])
                };
                let (means, steps, calls, cut) =
                    self.lockstep_cem(windows, cem_params, starts, params.seed, params.deadline, timings)?;
                *partial = cut;
                decoder_calls += calls;
                (means, steps)
            }
            RefineStrategy::None => unreachable!("handled by the caller"),
        };
        let templates = timings.time(timing::decode, || self.models().decoder.decode(&finals))?;
        decoder_calls += 1;
        let batch = templates.batch()?;
        let views = batch.views();
        let mut scores = Vec::with_capacity(n);
        for (w, view) in windows.iter().zip(&views) {
            let score = timings.time(timing::matching, || -> Result<WindowScore, EngineError> {
                let best = w.context.best(*view)?;
                // Where the template sits best near the box's centre: the
                // grasp point, and the seal disk around it.
                let at = w.aligned.best(*view)?;
                let matched = w.aligned_pixels.crop(at.x, at.y, TEMPLATE_SIDE, TEMPLATE_SIDE)?;
                let seal = disk_score(*view, matched.view(), SEAL_RADIUS_PX)?;
                let shift = |p: usize| (p as f32 - ALIGN_PX as f32) * w.step;
                let grasp = [w.centre.0 + shift(at.x), w.centre.1 + shift(at.y)];
                Ok(WindowScore { score: best.score, seal, grasp })
            })?;
            scores.push(Some(score));
        }
        Ok((scores, finals.into_iter().map(Some).collect(), iterations, decoder_calls))
    }

    /// Runs one CEM search per window, all stepping together: each step's
    /// samples of every unfinished search go to the decoder in one call.
    /// Returns the final means, the steps of each search, the decoder calls,
    /// and whether the deadline stopped them early.
    fn lockstep_cem(
        &self,
        windows: &[Window],
        params: CemParams,
        starts: Vec<Option<Gaussian>>,
        seed: u64,
        deadline: Option<Instant>,
        timings: &mut Timings,
    ) -> Result<(Vec<Latent>, Vec<usize>, usize, bool), EngineError> {
        let cem = Cem::new(params).map_err(|e| EngineError::Input(e.to_string()))?;
        let mut states: Vec<CemState> =
            starts.into_iter().map(|s| cem.init::<EngineError>(s)).collect::<Result<_, _>>()?;
        let mut rngs: Vec<ChaCha8Rng> =
            (0..windows.len()).map(|i| ChaCha8Rng::seed_from_u64(seed.wrapping_add(i as u64))).collect();
        let mut active: Vec<usize> = (0..windows.len()).collect();
        let mut calls = 0;
        let k = params.samples;
        let mut cut = false;
        while !active.is_empty() {
            if deadline.is_some_and(|d| Instant::now() >= d) {
                cut = true;
                break;
            }
            let points: Vec<Vec<f64>> = active.iter().map(|&i| cem.ask(&states[i], &mut rngs[i])).collect();
            let latents: Vec<Latent> = points.iter().flat_map(|p| to_latents(p)).collect();
            let templates = timings.time(timing::decode, || self.models().decoder.decode(&latents))?;
            calls += 1;
            let batch = templates.batch()?;
            let views = batch.views();
            for (slot, &i) in active.iter().enumerate() {
                let mine = &views[slot * k..(slot + 1) * k];
                let best = timings.time(timing::matching, || windows[i].context.best_batch(mine))?;
                let scores: Vec<f64> = best.iter().map(|b| f64::from(b.score)).collect();
                cem.tell::<EngineError>(&mut states[i], &points[slot], &scores)?;
            }
            active.retain(|&i| cem.stop_reason(&states[i]).is_none());
        }
        let means = states.iter().map(|s| to_latent(s.distribution.mean())).collect();
        let steps = states.iter().map(|s| s.iteration).collect();
        Ok((means, steps, calls, cut))
    }
}
