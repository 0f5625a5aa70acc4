//! Frames for the loop: the camera's next frame (both eyes when the loop
//! measures heights), cropped to the workspace and checked against the
//! calibrations, with a failing camera retried.

use std::time::Instant;

use image::GrayImage;

use super::report::CellError;
use super::{Frame, PickLoop};
use crate::camera::{crop, Camera, CameraError};
use crate::detector::Detector;
use crate::robot::Robot;

impl<C: Camera, R: Robot, D: Detector> PickLoop<C, R, D> {
    /// The next workspace frame, retrying a failing camera up to
    /// `camera_retries` times.
    pub(super) async fn capture(&mut self) -> Result<Frame, CellError> {
        let mut failures = 0;
        loop {
            let started = Instant::now();
            let e = match self.grab() {
                Ok((image, eyes)) => return self.frame(image, eyes, started),
                Err(e) => e,
            };
            failures += 1;
            let message = e.to_string();
            self.update_status(|s| {
                s.camera_errors += 1;
                s.last_error = Some(message);
            });
            let fatal = matches!(e, CameraError::Exhausted(_) | CameraError::NoRightEye(_));
            if failures > self.config.camera_retries || fatal {
                return Err(CellError::Camera { attempts: failures, last: e });
            }
            tracing::warn!("camera: {e}; retrying");
            tokio::time::sleep(self.config.camera_retry_delay).await;
        }
    }

    /// The cropped workspace image, and both whole eyes when the loop
    /// measures heights.
    #[allow(clippy::type_complexity)]
    fn grab(&mut self) -> Result<(GrayImage, Option<(GrayImage, GrayImage)>), CameraError> {
        if self.heights.is_none() {
            let frame = self.camera.capture()?;
            let image = match self.config.crop {
                Some(rect) => crop(&frame, rect)?,
                None => frame,
            };
            return Ok((image, None));
        }
        let eyes = self.camera.capture_stereo()?;
        let image = match self.config.crop {
            Some(rect) => crop(&eyes.0, rect)?,
            None => eyes.0.clone(),
        };
        Ok((image, Some(eyes)))
    }

    /// A captured image as the trial's next frame, if it is the size the
    /// calibration was made for (and its eyes the stereo calibration's).
    fn frame(
        &mut self,
        image: GrayImage,
        eyes: Option<(GrayImage, GrayImage)>,
        started: Instant,
    ) -> Result<Frame, CellError> {
        let got = [image.width(), image.height()];
        if got != self.calibration.image_size {
            return Err(CellError::FrameSize { got, want: self.calibration.image_size });
        }
        if let (Some(h), Some((left, right))) = (&self.heights, &eyes) {
            let size = |eye: &GrayImage| [eye.width(), eye.height()];
            h.gauge.check_sizes(size(left), size(right)).map_err(CellError::Stereo)?;
        }
        self.seq += 1;
        let seq = self.seq;
        self.update_status(|s| s.frames = seq);
        Ok(Frame {
            seq,
            image,
            eyes,
            captured_at: Instant::now(),
            motion_epoch: self.motion_epoch,
            t_sense: started.elapsed().as_secs_f64(),
        })
    }
}
