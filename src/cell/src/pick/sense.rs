//! Frames for the loop: the camera's next frame (both eyes when the loop
//! measures heights), cropped to the workspace and checked against the
//! calibrations, with a failing camera retried.

use std::time::Instant;

use image::GrayImage;

use super::report::CellError;
use super::PickLoop;
use crate::camera::{crop, Camera, CameraError};
use crate::detector::Detector;
use crate::robot::Robot;

/// A captured workspace frame.
pub(super) struct Frame {
    pub(super) seq: u64,
    pub(super) image: GrayImage,
    /// Both whole eyes, when the loop measures heights.
    pub(super) eyes: Option<(GrayImage, GrayImage)>,
    pub(super) captured_at: Instant,
    pub(super) motion_epoch: u64,
    pub(super) t_sense: f64,
}

impl<C: Camera, R: Robot, D: Detector> PickLoop<C, R, D> {
    /// The next workspace frame, retrying a failing camera up to
    /// `camera_retries` times.
    pub(super) async fn capture(&mut self) -> Result<Frame, CellError> {
        let mut failures = 0;
        loop {
            let started = Instant::now();
            let e = match self.grab().await {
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
    /// measures heights. The capture runs on the blocking pool: it waits on
    /// the device (or renders the simulated scene), which must not hold up
    /// the runtime's threads.
    async fn grab(&mut self) -> Result<Grabbed, CameraError> {
        let lost = |message: String| CameraError::Device { source_name: "camera".into(), message };
        let mut camera =
            self.camera.take().ok_or_else(|| lost("lost with an earlier capture thread".into()))?;
        let (rect, stereo) = (self.config.crop, self.heights.is_some());
        let (camera, grabbed) = tokio::task::spawn_blocking(move || {
            let grabbed = grab_from(&mut camera, rect, stereo);
            (camera, grabbed)
        })
        .await
        .map_err(|e| lost(format!("the capture thread failed: {e}")))?;
        self.camera = Some(camera);
        grabbed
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

/// The cropped workspace image, and both whole eyes when asked for.
type Grabbed = (GrayImage, Option<(GrayImage, GrayImage)>);

/// One capture from `camera`: the frame cropped to `rect`, and both whole
/// eyes when `stereo`.
fn grab_from<C: Camera>(
    camera: &mut C,
    rect: Option<[u32; 4]>,
    stereo: bool,
) -> Result<Grabbed, CameraError> {
    if !stereo {
        let frame = camera.capture()?;
        let image = match rect {
            Some(rect) => crop(&frame, rect)?,
            None => frame,
        };
        return Ok((image, None));
    }
    let eyes = camera.capture_stereo()?;
    let image = match rect {
        Some(rect) => crop(&eyes.0, rect)?,
        None => eyes.0.clone(),
    };
    Ok((image, Some(eyes)))
}
