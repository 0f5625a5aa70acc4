//! Full-frame template matching (paper §4.1).

use std::time::Instant;

use kernels::boxes::BBox;
use kernels::image::{GrayImage, ImageView};
use kernels::peaks::{find_peaks, PeakParams};
use kernels::symmetry::{symmetry_centre, SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX};
use kernels::zncc::{disk_score, MatchContext};
use vision::{FrameView, Latent, TEMPLATE_SIDE};

use crate::frame::{check_scale, to_gray, to_template_scale};
use crate::timing::{self, Timings};
use crate::{Engine, EngineError, MATCH_THRESHOLD, SEAL_RADIUS_PX};

/// A template as a request names it.
#[derive(Debug, Clone, PartialEq)]
pub enum TemplateSpec {
    /// A point of the latent space, decoded by the VAE (how templates travel).
    Latent(Latent),
    /// Stored crop `i` of the template library.
    Library(usize),
    /// Explicit 64×64 gray pixels in 0..1.
    Pixels(GrayImage),
}

/// Settings of a match.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchParams {
    /// Lowest score reported (the paper's 0.68).
    pub threshold: f32,
    /// At most this many detections.
    pub max_detections: usize,
    /// Frame pixels per template pixel: the frame is resampled by `1/scale`
    /// before matching and boxes are mapped back. 1 for frames at the scale
    /// of the training crops (the simulator's 640×480).
    pub scale: f32,
    /// How far, in template pixels, a template's window may reach past the
    /// frame's edges, which are repeated there ([`MAX_PAST_EDGE_PX`] at
    /// most): with 0 only windows wholly inside are scored, so a part
    /// whose centre lies within half a template of the edge is never
    /// found; with 24 it is, to 8 pixels from the edge.
    pub past_edge_px: usize,
}

impl Default for MatchParams {
    fn default() -> Self {
        Self { threshold: MATCH_THRESHOLD, max_detections: 64, scale: 1.0, past_edge_px: 0 }
    }
}

/// The farthest a template's window may reach past the frame's edges
/// ([`MatchParams::past_edge_px`]): half a template, so a window's centre
/// stays inside the frame.
pub const MAX_PAST_EDGE_PX: usize = TEMPLATE_SIDE / 2;

/// A clear error for a `past_edge_px` over [`MAX_PAST_EDGE_PX`].
pub(crate) fn check_past_edge(past_edge_px: usize) -> Result<(), EngineError> {
    if past_edge_px > MAX_PAST_EDGE_PX {
        return Err(EngineError::Input(format!(
            "past_edge_px {past_edge_px} is over {MAX_PAST_EDGE_PX} (half a template)"
        )));
    }
    Ok(())
}

impl MatchParams {
    pub(crate) fn validate(&self) -> Result<(), EngineError> {
        if !(-1.0..=1.0).contains(&self.threshold) {
            return Err(EngineError::Input(format!("threshold {} is outside -1..=1", self.threshold)));
        }
        if self.max_detections == 0 || self.max_detections > 4096 {
            return Err(EngineError::Input("max_detections must be 1..=4096".into()));
        }
        check_past_edge(self.past_edge_px)?;
        check_scale(self.scale)
    }
}

/// One peak: where the template fits and how well.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchDetection {
    /// The template's footprint in frame pixels.
    pub bbox: BBox,
    /// ZNCC score in `[-1, 1]`.
    pub score: f32,
    /// ZNCC of the template and the frame over the seal disk alone
    /// ([`crate::SEAL_RADIUS_PX`] around the centre): low when another
    /// part lies over the grasp point even though the whole window matches.
    pub seal_score: f32,
}

impl MatchDetection {
    /// The pick target: the footprint's centre (the crops are grasp-centred).
    pub fn center(&self) -> (f32, f32) {
        self.bbox.center()
    }
}

/// The answer of [`Engine::match_template`].
#[derive(Debug, Clone, PartialEq)]
pub struct MatchOutcome {
    /// Every peak at or above the threshold, best first.
    pub detections: Vec<MatchDetection>,
    /// The best score anywhere in the frame (even below the threshold).
    pub best_score: f32,
    /// The 64×64 template that was matched.
    pub template: GrayImage,
    /// How point symmetric the template is ([`template_symmetry`]).
    pub template_symmetry: f32,
    /// Where the time went.
    pub timings: Timings,
}

/// How point symmetric `template` is about its centre: the ZNCC of its
/// middle 36 px with their own 180° rotation, about the best point within
/// 3 px of the window's centre, taken as it is or with the half darker (or
/// brighter) than its median clipped to the median, whichever is highest
/// ([`kernels::symmetry`]); in `[-1, 1]`. A template of a nut, washer or
/// coin seen square-on and centred scores 0.9 and over, a cast shadow
/// beside it included. One fitted to a tilted nut or a blur of several, or
/// whose part lies off its centre, scores far lower (0.2–0.6 in the
/// randomized style), and its peaks on flat nuts land beside them.
pub fn template_symmetry(template: ImageView<'_>) -> Result<f32, EngineError> {
    Ok(symmetry_centre(template, SYMMETRY_PATCH_PX, SYMMETRY_REACH_PX)?.score)
}

/// A frame prepared for matching: gray at template scale, grown by
/// `past_edge` repeated pixels on every side, with its ZNCC context.
/// Positions in `gray` and `context` are in the grown image; detections are
/// given back in frame pixels.
pub(crate) struct PreparedFrame {
    pub gray: GrayImage,
    pub context: MatchContext,
    pub scale: f32,
    past_edge: usize,
}

impl PreparedFrame {
    pub(crate) fn new(
        frame: &FrameView<'_>,
        scale: f32,
        past_edge_px: usize,
        timings: &mut Timings,
    ) -> Result<Self, EngineError> {
        check_scale(scale)?;
        check_past_edge(past_edge_px)?;
        let gray = grow_by_edge(to_template_scale(&to_gray(frame)?, scale), past_edge_px);
        let context = timings
            .time(timing::matching, || MatchContext::new(gray.view(), TEMPLATE_SIDE, TEMPLATE_SIDE))?;
        Ok(Self { gray, context, scale, past_edge: past_edge_px })
    }

    /// Peaks of one template, in frame pixels, with the best score anywhere.
    pub(crate) fn detections(
        &self,
        template: &GrayImage,
        threshold: f32,
        max_detections: usize,
    ) -> Result<(Vec<MatchDetection>, f32), EngineError> {
        let map = self.context.score_map(template.view())?;
        let best = map.best().score;
        let params = PeakParams {
            threshold,
            max_peaks: max_detections,
            ..PeakParams::for_template(TEMPLATE_SIDE, TEMPLATE_SIDE)
        };
        let detections = find_peaks(&map, &params)
            .into_iter()
            .map(|p| {
                let b = p.bbox(TEMPLATE_SIDE, TEMPLATE_SIDE);
                let window = self.gray.crop(p.x, p.y, TEMPLATE_SIDE, TEMPLATE_SIDE)?;
                let seal_score = disk_score(template.view(), window.view(), SEAL_RADIUS_PX)?;
                let (s, e) = (self.scale, self.past_edge as f32);
                let bbox = BBox::new((b.x1 - e) * s, (b.y1 - e) * s, (b.x2 - e) * s, (b.y2 - e) * s);
                Ok(MatchDetection { bbox, score: p.score, seal_score })
            })
            .collect::<Result<_, EngineError>>()?;
        Ok((detections, best))
    }
}

/// `image` with `by` pixels added on every side, each a copy of the
/// nearest edge pixel (`image` itself when `by` is 0).
fn grow_by_edge(image: GrayImage, by: usize) -> GrayImage {
    if by == 0 {
        return image;
    }
    let edge = by as f32;
    crate::frame::window(image.view(), -edge, -edge, image.width() + 2 * by, image.height() + 2 * by, 1.0)
}

impl Engine {
    /// The 64×64 pixels of a template spec.
    pub fn template_pixels(
        &self,
        spec: &TemplateSpec,
        timings: &mut Timings,
    ) -> Result<GrayImage, EngineError> {
        match spec {
            TemplateSpec::Latent(z) => {
                let templates =
                    timings.time(timing::decode, || self.models().decoder.decode(std::slice::from_ref(z)))?;
                Ok(GrayImage::new(TEMPLATE_SIDE, TEMPLATE_SIDE, templates.pixels().to_vec())?)
            }
            TemplateSpec::Library(i) => {
                let library = &self.models().library;
                if *i >= library.len() {
                    return Err(EngineError::Input(format!(
                        "library template {i} does not exist (the library holds {})",
                        library.len()
                    )));
                }
                let batch = library.first(i + 1)?;
                let view = batch.views()[*i];
                Ok(GrayImage::new(TEMPLATE_SIDE, TEMPLATE_SIDE, view.pixels().to_vec())?)
            }
            TemplateSpec::Pixels(image) => {
                if (image.width(), image.height()) != (TEMPLATE_SIDE, TEMPLATE_SIDE) {
                    return Err(EngineError::Input(format!(
                        "template pixels are {}x{}, expected {TEMPLATE_SIDE}x{TEMPLATE_SIDE}",
                        image.width(),
                        image.height()
                    )));
                }
                Ok(image.clone())
            }
        }
    }

    /// Every peak of `template` over `frame` at or above the threshold, best first;
    /// the first is the pick target.
    pub fn match_template(
        &self,
        frame: &FrameView<'_>,
        template: &TemplateSpec,
        params: &MatchParams,
    ) -> Result<MatchOutcome, EngineError> {
        let start = Instant::now();
        params.validate()?;
        let mut timings = Timings::default();
        let pixels = self.template_pixels(template, &mut timings)?;
        let prepared = PreparedFrame::new(frame, params.scale, params.past_edge_px, &mut timings)?;
        let (detections, best_score) = timings.time(timing::matching, || {
            prepared.detections(&pixels, params.threshold, params.max_detections)
        })?;
        let template_symmetry = timings.time(timing::matching, || template_symmetry(pixels.view()))?;
        timings.total = start.elapsed();
        Ok(MatchOutcome { detections, best_score, template: pixels, template_symmetry, timings })
    }
}
