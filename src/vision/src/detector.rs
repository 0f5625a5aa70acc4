//! YOLOv8n behind a session pool: frame in, boxes in frame pixels out.

use kernels::boxes::Detection;
use ort::session::Session;
use ort::value::TensorRef;

use crate::frame::FrameView;
use crate::letterbox::{letterbox_rgb8, to_chw_tensor};
use crate::manifest::{Manifest, Role};
use crate::models::{session_pool, SessionOptions};
use crate::pool::SessionPool;
use crate::yolo::{decode_output, DecodeParams};
use crate::VisionError;

/// Thresholds of the detector (see [`DecodeParams`]).
pub type DetectorConfig = DecodeParams;

/// The detector network and its input size.
#[derive(Debug)]
pub struct Detector {
    pool: SessionPool<Session>,
    input_side: usize,
}

impl Detector {
    /// The sessions (for [`crate::Models::on_each_session`]).
    pub(crate) fn pool(&self) -> &SessionPool<Session> {
        &self.pool
    }

    /// Loads the manifest's detector; its input must be a square `[1, 3, S, S]`.
    pub fn from_manifest(manifest: &Manifest, options: SessionOptions) -> Result<Self, VisionError> {
        let entry = manifest.entry(Role::Detector)?;
        let input_side = match entry.input_shape[..] {
            [Some(1), Some(3), Some(h), Some(w)] if h == w && h >= 32 => h,
            ref other => {
                return Err(VisionError::Manifest {
                    path: manifest.dir.join("manifest.json"),
                    reason: format!("detector input shape {other:?} is not [1, 3, S, S]"),
                })
            }
        };
        Ok(Self { pool: session_pool(manifest, Role::Detector, &options)?, input_side })
    }

    /// Side of the square network input.
    pub fn input_side(&self) -> usize {
        self.input_side
    }

    /// Runs the network on an already letterboxed `[1, 3, S, S]` tensor and returns the
    /// raw output's shape and values.
    pub fn run_tensor(&self, tensor: &[f32]) -> Result<(Vec<usize>, Vec<f32>), VisionError> {
        let side = self.input_side;
        if tensor.len() != 3 * side * side {
            return Err(VisionError::Input(format!(
                "detector tensor has {} values, expected 3x{side}x{side}",
                tensor.len()
            )));
        }
        self.pool.with(|session| {
            let input = TensorRef::from_array_view(([1, 3, side, side], tensor))
                .map_err(|e| VisionError::ort("detector", e))?;
            let outputs =
                session.run(ort::inputs!["images" => input]).map_err(|e| VisionError::ort("detector", e))?;
            let (shape, data) = outputs["output0"]
                .try_extract_tensor::<f32>()
                .map_err(|e| VisionError::ort("detector", e))?;
            let shape = shape.iter().map(|&d| usize::try_from(d).unwrap_or(0)).collect();
            Ok((shape, data.to_vec()))
        })
    }

    /// Detects objects in `frame`; boxes are in frame pixels, best first.
    pub fn detect(
        &self,
        frame: &FrameView<'_>,
        params: &DetectorConfig,
    ) -> Result<Vec<Detection>, VisionError> {
        params.validate()?;
        let (square, place) = letterbox_rgb8(frame, self.input_side);
        let (shape, data) = self.run_tensor(&to_chw_tensor(&square, self.input_side))?;
        decode_output(&shape, &data, &place, frame.width(), frame.height(), params)
    }
}
