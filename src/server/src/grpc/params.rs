//! Typed gRPC requests read as the parameter objects the HTTP API reads, so
//! both fronts share one set of names, defaults and checks (`convert`'s
//! ranges, the latents' and regions' four values). A field left unset is
//! left out of the object and takes the HTTP default.

use serde_json::{Map, Value};
use tonic::Status;

use super::pb;
use crate::ops::FrameInput;

/// The set fields of one request, as a JSON object; the first field that
/// cannot be written (a NaN, an unknown enum value) is kept as the error.
#[derive(Debug, Default)]
struct Fields {
    object: Map<String, Value>,
    error: Option<String>,
}

impl Fields {
    fn fail(&mut self, message: String) {
        self.error.get_or_insert(message);
    }

    /// Sets `key` when the value is given.
    fn set<T: Into<Value>>(&mut self, key: &str, value: Option<T>) {
        if let Some(v) = value {
            self.object.insert(key.to_string(), v.into());
        }
    }

    /// Sets `key` to a finite number when given; NaN and infinity fail.
    fn number(&mut self, key: &str, value: Option<f64>) {
        let Some(v) = value else { return };
        match serde_json::Number::from_f64(v) {
            Some(n) => {
                self.object.insert(key.to_string(), Value::Number(n));
            }
            None => self.fail(format!("{key} must be finite (no NaN or infinity), got {v}")),
        }
    }

    /// Sets `key` to an array of finite numbers when any are given.
    fn numbers(&mut self, key: &str, values: &[f32]) {
        if values.is_empty() {
            return;
        }
        let mut array = Vec::with_capacity(values.len());
        for &v in values {
            match serde_json::Number::from_f64(f64::from(v)) {
                Some(n) => array.push(Value::Number(n)),
                None => return self.fail(format!("{key} must be finite (no NaN or infinity)")),
            }
        }
        self.object.insert(key.to_string(), Value::Array(array));
    }

    /// Sets `key` to the name an enum value stands for (`None`: unset).
    fn name(&mut self, key: &str, name: Result<Option<String>, String>) {
        match name {
            Ok(name) => self.set(key, name),
            Err(message) => self.fail(message),
        }
    }

    /// The frame and the object, or `invalid_params` naming the bad field.
    fn finish(self, frame: pb::Frame) -> Result<FrameInput, Status> {
        match self.error {
            Some(message) => Err(Status::invalid_argument(format!("invalid_params: {message}"))),
            None => Ok(FrameInput {
                content_type: Some(frame.media_type),
                query: None,
                extra: self.object,
                body: frame.image.into(),
            }),
        }
    }
}

/// The fields every frame request shares, and its frame.
fn frame_fields(frame: Option<pb::Frame>) -> Result<(Fields, pb::Frame), Status> {
    let frame = frame.ok_or_else(|| Status::invalid_argument("invalid_image: the request has no frame"))?;
    let mut f = Fields::default();
    f.set("width", frame.width);
    f.set("height", frame.height);
    f.numbers("roi", &frame.roi);
    f.set("deadline_ms", frame.deadline_ms);
    f.set("best_so_far", frame.best_so_far);
    f.number("scale", frame.scale.map(f64::from));
    f.number("pixels_per_mm", frame.pixels_per_mm.map(f64::from));
    f.set("seed", frame.seed);
    Ok((f, frame))
}

fn unknown(field: &str, value: i32, kind: &str) -> String {
    format!("{field} {value} is not a {kind}")
}

fn refine_strategy(value: i32) -> Result<Option<String>, String> {
    use api::RefineStrategyName as N;
    let name = match pb::RefineStrategy::try_from(value) {
        Ok(pb::RefineStrategy::Unspecified) => return Ok(None),
        Ok(pb::RefineStrategy::CemWarm) => N::CemWarm,
        Ok(pb::RefineStrategy::Cem) => N::Cem,
        Ok(pb::RefineStrategy::Reconstruction) => N::Reconstruction,
        Ok(pb::RefineStrategy::None) => N::None,
        Err(_) => return Err(unknown("strategy", value, "RefineStrategy")),
    };
    Ok(Some(name.to_string()))
}

fn crop(value: i32) -> Result<Option<String>, String> {
    match pb::Crop::try_from(value) {
        Ok(pb::Crop::Unspecified) => Ok(None),
        Ok(pb::Crop::TemplateScale) => Ok(Some("template_scale".into())),
        Ok(pb::Crop::Box) => Ok(Some("box".into())),
        Err(_) => Err(unknown("crop", value, "Crop")),
    }
}

fn rank(value: i32) -> Result<Option<String>, String> {
    match pb::Rank::try_from(value) {
        Ok(pb::Rank::Unspecified) => Ok(None),
        Ok(pb::Rank::MatchTimesConfidence) => Ok(Some("match_times_confidence".into())),
        Ok(pb::Rank::Match) => Ok(Some("match".into())),
        Err(_) => Err(unknown("rank", value, "Rank")),
    }
}

fn update_strategy(value: i32, library_templates: Option<u32>) -> Result<Option<String>, String> {
    use api::UpdateStrategyName as N;
    let name = match (pb::UpdateStrategy::try_from(value), library_templates) {
        (Ok(pb::UpdateStrategy::Linear), Some(n)) if n > 0 => N::Linear(n as usize),
        (Ok(pb::UpdateStrategy::Linear), _) => {
            return Err("strategy LINEAR needs library_templates of at least 1".into())
        }
        (Ok(_), Some(_)) => return Err("library_templates is for strategy LINEAR alone".into()),
        (Ok(pb::UpdateStrategy::Unspecified), None) => return Ok(None),
        (Ok(pb::UpdateStrategy::Cem), None) => N::Cem,
        (Ok(pb::UpdateStrategy::CemWarm), None) => N::CemWarm,
        (Err(_), _) => return Err(unknown("strategy", value, "UpdateStrategy")),
    };
    Ok(Some(name.to_string()))
}

/// A `Refine` request as the frame and `RefineParams`' object.
pub(super) fn refine(r: pb::RefineRequest) -> Result<FrameInput, Status> {
    let (mut f, frame) = frame_fields(r.frame)?;
    f.name("strategy", refine_strategy(r.strategy));
    f.number("proposal_threshold", r.proposal_threshold.map(f64::from));
    f.number("accept_threshold", r.accept_threshold.map(f64::from));
    f.number("nms_iou", r.nms_iou.map(f64::from));
    f.set("margin", r.margin);
    f.name("crop", crop(r.crop));
    f.set("peaks", r.peaks);
    f.number("peak_seal", r.peak_seal.map(f64::from));
    f.set("samples", r.samples);
    f.number("det_ratio", r.det_ratio);
    f.set("max_iterations", r.max_iterations);
    f.set("return_templates", r.return_templates);
    f.name("rank", rank(r.rank));
    f.finish(frame)
}

/// An `UpdateTemplate` request as the frame and `TemplateParams`' object.
pub(super) fn template(r: pb::TemplateRequest) -> Result<FrameInput, Status> {
    let (mut f, frame) = frame_fields(r.frame)?;
    f.name("strategy", update_strategy(r.strategy, r.library_templates));
    f.numbers("latent", &r.latent);
    f.number("threshold", r.threshold.map(f64::from));
    f.set("samples", r.samples);
    f.number("det_ratio", r.det_ratio);
    f.set("max_iterations", r.max_iterations);
    f.set("return_template", r.return_template);
    f.set("past_edge_px", r.past_edge_px);
    f.finish(frame)
}

/// A `Match` request as the frame and `MatchParams`' object.
pub(super) fn matching(r: pb::MatchRequest) -> Result<FrameInput, Status> {
    let (mut f, frame) = frame_fields(r.frame)?;
    f.numbers("latent", &r.latent);
    f.number("threshold", r.threshold.map(f64::from));
    f.set("max_detections", r.max_detections);
    f.set("past_edge_px", r.past_edge_px);
    f.finish(frame)
}

/// A `Detect` request as the frame and `DetectParams`' object.
pub(super) fn detect(r: pb::DetectRequest) -> Result<FrameInput, Status> {
    let (mut f, frame) = frame_fields(r.frame)?;
    f.number("confidence", r.confidence.map(f64::from));
    f.number("nms_iou", r.nms_iou.map(f64::from));
    f.set("max_detections", r.max_detections);
    f.finish(frame)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image() -> pb::Frame {
        pb::Frame { image: vec![1, 2], media_type: "image/png".into(), ..pb::Frame::default() }
    }

    fn frame() -> Option<pb::Frame> {
        Some(image())
    }

    fn message(input: Result<FrameInput, Status>) -> String {
        let status = input.expect_err("refused");
        assert_eq!(status.code(), tonic::Code::InvalidArgument);
        status.message().to_string()
    }

    #[test]
    fn unset_fields_are_left_out_and_set_ones_keep_their_http_names() {
        let input = refine(pb::RefineRequest { frame: frame(), ..Default::default() }).expect("input");
        assert!(input.extra.is_empty());
        assert_eq!(input.content_type.as_deref(), Some("image/png"));
        let input = refine(pb::RefineRequest {
            frame: Some(pb::Frame { roi: vec![0.0, 1.0, 20.0, 30.0], seed: Some(4), ..image() }),
            strategy: pb::RefineStrategy::Reconstruction as i32,
            crop: pb::Crop::Box as i32,
            proposal_threshold: Some(0.25),
            ..Default::default()
        })
        .expect("input");
        let expected = serde_json::json!({
            "roi": [0.0, 1.0, 20.0, 30.0], "seed": 4, "strategy": "reconstruction",
            "crop": "box", "proposal_threshold": 0.25,
        });
        assert_eq!(Value::Object(input.extra), expected);
    }

    #[test]
    fn the_typed_object_reads_as_the_http_parameters() {
        let input = template(pb::TemplateRequest {
            frame: frame(),
            strategy: pb::UpdateStrategy::Linear as i32,
            library_templates: Some(150),
            latent: vec![0.5, -1.0, 0.0, 2.0],
            ..Default::default()
        })
        .expect("input");
        let params: api::TemplateParams = crate::input::typed_params(input.extra).expect("params");
        assert_eq!(params.strategy.as_deref(), Some("linear:150"));
        assert_eq!(params.latent, Some([0.5, -1.0, 0.0, 2.0]));
    }

    #[test]
    fn bad_fields_are_invalid_params_naming_the_field() {
        let nan =
            detect(pb::DetectRequest { frame: frame(), confidence: Some(f32::NAN), ..Default::default() });
        assert!(message(nan).starts_with("invalid_params: confidence must be finite"));
        let strategy = refine(pb::RefineRequest { frame: frame(), strategy: 9, ..Default::default() });
        assert!(message(strategy).contains("strategy 9 is not a RefineStrategy"));
        let linear = template(pb::TemplateRequest {
            frame: frame(),
            strategy: pb::UpdateStrategy::Linear as i32,
            ..Default::default()
        });
        assert!(message(linear).contains("needs library_templates"));
        let stray = template(pb::TemplateRequest {
            frame: frame(),
            library_templates: Some(3),
            ..Default::default()
        });
        assert!(message(stray).contains("for strategy LINEAR alone"));
        let roi = matching(pb::MatchRequest {
            frame: Some(pb::Frame { roi: vec![0.0, f32::INFINITY, 1.0, 1.0], ..image() }),
            ..Default::default()
        });
        assert!(message(roi).contains("roi must be finite"));
        let none = detect(pb::DetectRequest::default());
        assert!(message(none).starts_with("invalid_image"));
    }
}
