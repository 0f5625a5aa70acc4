//! The refinement itself: YOLO, the proposals' windows, their scoring by
//! each strategy, and the lockstep CEM.

use std::time::Instant;

use kernels::boxes::{BBox, Detection};
use kernels::cem::{Cem, CemParams, CemState, Gaussian};
use kernels::image::GrayImage;
use kernels::zncc::{disk_score, MatchContext};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use vision::{DecodeParams, FrameView, Latent, TEMPLATE_SIDE};

use crate::frame::{to_gray, window};
use crate::timing::{self, Timings};
use crate::update::{to_latent, to_latents};
use crate::{Engine, EngineError, SEAL_RADIUS_PX};

use super::*;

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
                    if params.ranking == Ranking::MatchTimesConfidence {
                        d.score = d.match_score.unwrap_or(d.score) * params.proposal_threshold;
                    }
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
                    past_edge_px: 0,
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
                let decides = scores[i].map_or(p.score, |s| s.score);
                let score = match (scores[i], params.ranking) {
                    (Some(s), Ranking::MatchTimesConfidence) => s.score * p.score,
                    _ => decides,
                };
                RefinedDetection {
                    bbox: p.bbox,
                    yolo_confidence: p.score,
                    match_score: scores[i].map(|s| s.score),
                    grasp_point: scores[i].map(|s| s.grasp),
                    seal_score: scores[i].map(|s| s.seal),
                    template_symmetry: scores[i].map(|s| s.symmetry),
                    score,
                    accepted: decides >= params.accept_threshold,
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
                let symmetry = crate::matching::template_symmetry(*view)?;
                Ok(WindowScore { score: best.score, seal, grasp, symmetry })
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
