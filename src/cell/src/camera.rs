//! Camera sources behind one trait: a directory of images (replay), a V4L2
//! / UVC device (the ZED 2i's side-by-side YUYV frames, left half); the
//! simulated bin's camera is `simcell::SimCamera`. Frames come out gray;
//! the workspace crop is applied after.

use std::path::{Path, PathBuf};

use image::GrayImage;
use thiserror::Error;

/// Why a frame could not be had.
#[derive(Debug, Error)]
pub enum CameraError {
    /// The device or file could not be read.
    #[error("camera {source_name}: {message}")]
    Device {
        /// Which camera.
        source_name: String,
        /// What went wrong.
        message: String,
    },
    /// A replay ran out of images.
    #[error("the replay directory {0} has no more images")]
    Exhausted(String),
    /// The crop does not fit the frame.
    #[error("crop {crop:?} does not fit a {width}x{height} frame")]
    Crop {
        /// The crop `[x, y, width, height]`.
        crop: [u32; 4],
        /// Frame width.
        width: u32,
        /// Frame height.
        height: u32,
    },
    /// Frame bytes do not match the format.
    #[error("frame of {got} bytes does not hold {width}x{height} YUYV (needs {need})")]
    Format {
        /// Bytes received.
        got: usize,
        /// Bytes needed.
        need: usize,
        /// Width.
        width: u32,
        /// Height.
        height: u32,
    },
    /// Stereo depth was asked of a source with one eye.
    #[error("camera {0} has no right eye: stereo needs a side-by-side source (camera.side_by_side) or the simulated bin's pinhole camera (a styled sim.bin.style)")]
    NoRightEye(String),
}

/// A source of gray frames. The pick loop captures on the blocking pool
/// (`spawn_blocking`), so a capture may wait on its device.
pub trait Camera: Send + 'static {
    /// The next frame (a stereo camera's left eye).
    fn capture(&mut self) -> Result<GrayImage, CameraError>;
    /// What the source is, for logs and status.
    fn describe(&self) -> String;
    /// The next frame of both eyes, `(left, right)`, each whole (the
    /// workspace crop applies to the left one afterwards). By default a
    /// source has one eye.
    fn capture_stereo(&mut self) -> Result<(GrayImage, GrayImage), CameraError> {
        Err(CameraError::NoRightEye(self.describe()))
    }
}

/// The two halves of a side-by-side stereo frame, `(left, right)`.
pub fn split_side_by_side(frame: &GrayImage) -> Result<(GrayImage, GrayImage), CameraError> {
    let (w, h) = (frame.width() / 2, frame.height());
    Ok((crop(frame, [0, 0, w, h])?, crop(frame, [w, 0, w, h])?))
}

/// Cuts `[x, y, width, height]` out of `frame`.
pub fn crop(frame: &GrayImage, rect: [u32; 4]) -> Result<GrayImage, CameraError> {
    let [x, y, w, h] = rect;
    let fits = w > 0
        && h > 0
        && x.checked_add(w).is_some_and(|r| r <= frame.width())
        && y.checked_add(h).is_some_and(|b| b <= frame.height());
    if !fits {
        return Err(CameraError::Crop { crop: rect, width: frame.width(), height: frame.height() });
    }
    Ok(image::imageops::crop_imm(frame, x, y, w, h).to_image())
}

/// The luma of a packed YUYV frame (`Y0 U Y1 V`); with `left_half`, only
/// the left half of a side-by-side stereo frame.
pub fn yuyv_to_gray(
    data: &[u8],
    width: u32,
    height: u32,
    stride: u32,
    left_half: bool,
) -> Result<GrayImage, CameraError> {
    let stride = stride.max(width * 2) as usize;
    let need = stride * height as usize;
    if data.len() < need || !width.is_multiple_of(2) {
        return Err(CameraError::Format { got: data.len(), need, width, height });
    }
    let out_w = if left_half { width / 2 } else { width };
    let mut out = Vec::with_capacity(out_w as usize * height as usize);
    for row in data.chunks(stride).take(height as usize) {
        out.extend(row.iter().step_by(2).take(out_w as usize));
    }
    GrayImage::from_raw(out_w, height, out).ok_or(CameraError::Format {
        got: data.len(),
        need,
        width,
        height,
    })
}

/// Replays the images of a directory in name order.
#[derive(Debug)]
pub struct ReplayCamera {
    dir: PathBuf,
    files: Vec<PathBuf>,
    next: usize,
    repeat: bool,
    side_by_side: bool,
}

impl ReplayCamera {
    /// Reads each image as a side-by-side stereo pair (a ZED 2i
    /// recording): [`Camera::capture`] gives its left half.
    pub fn side_by_side(self, side_by_side: bool) -> Self {
        Self { side_by_side, ..self }
    }

    fn next_image(&mut self) -> Result<GrayImage, CameraError> {
        if self.next >= self.files.len() {
            if !self.repeat {
                return Err(CameraError::Exhausted(self.dir.display().to_string()));
            }
            self.next = 0;
        }
        let path = &self.files[self.next];
        self.next += 1;
        let device =
            |message: String| CameraError::Device { source_name: path.display().to_string(), message };
        let bytes = std::fs::read(path).map_err(|e| device(e.to_string()))?;
        // A frame file cut short (a copy still being written, a full disk)
        // decodes into a partly grey picture; refuse it instead.
        api::encoded::check_complete(&bytes).map_err(|e| device(e.to_string()))?;
        let image = image::load_from_memory(&bytes).map_err(|e| device(e.to_string()))?;
        Ok(image.into_luma8())
    }

    /// The PNG, JPEG and PGM files of `dir`; with `repeat`, starts over at the end.
    pub fn open(dir: &Path, repeat: bool) -> Result<Self, CameraError> {
        let device =
            |message: String| CameraError::Device { source_name: dir.display().to_string(), message };
        let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
            .map_err(|e| device(e.to_string()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                    matches!(e.to_ascii_lowercase().as_str(), "png" | "jpg" | "jpeg" | "pgm" | "ppm")
                })
            })
            .collect();
        files.sort();
        if files.is_empty() {
            return Err(device("no .png, .jpg or .pgm images".into()));
        }
        Ok(Self { dir: dir.to_path_buf(), files, next: 0, repeat, side_by_side: false })
    }
}

impl Camera for ReplayCamera {
    fn capture(&mut self) -> Result<GrayImage, CameraError> {
        let image = self.next_image()?;
        if self.side_by_side {
            return Ok(split_side_by_side(&image)?.0);
        }
        Ok(image)
    }

    fn capture_stereo(&mut self) -> Result<(GrayImage, GrayImage), CameraError> {
        if !self.side_by_side {
            return Err(CameraError::NoRightEye(self.describe()));
        }
        split_side_by_side(&self.next_image()?)
    }

    fn describe(&self) -> String {
        format!("replay:{}", self.dir.display())
    }
}

/// A V4L2 / UVC device streaming YUYV (memory-mapped buffers).
pub struct V4l2Camera {
    path: PathBuf,
    stream: linuxvideo::stream::ReadStream,
    width: u32,
    height: u32,
    stride: u32,
    side_by_side: bool,
}

impl std::fmt::Debug for V4l2Camera {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("V4l2Camera")
            .field("path", &self.path)
            .field("size", &(self.width, self.height))
            .finish()
    }
}

impl V4l2Camera {
    /// Opens `path` and negotiates YUYV at `width`×`height` (the driver may
    /// pick the nearest size it has). `side_by_side` keeps the left half of
    /// a stereo frame (the ZED 2i: 2560×720 gives a 1280×720 left image).
    pub fn open(path: &Path, width: u32, height: u32, side_by_side: bool) -> Result<Self, CameraError> {
        use linuxvideo::format::{PixFormat, PixelFormat};
        let device_error = |e: std::io::Error| CameraError::Device {
            source_name: path.display().to_string(),
            message: e.to_string(),
        };
        let device = linuxvideo::Device::open(path).map_err(device_error)?;
        let capture =
            device.video_capture(PixFormat::new(width, height, PixelFormat::YUYV)).map_err(device_error)?;
        let format = capture.format();
        if format.pixel_format() != PixelFormat::YUYV {
            return Err(CameraError::Device {
                source_name: path.display().to_string(),
                message: format!("the device offers {:?}, not YUYV", format.pixel_format()),
            });
        }
        let (width, height, stride) = (format.width(), format.height(), format.bytes_per_line());
        let stream = capture.into_stream().map_err(device_error)?;
        Ok(Self { path: path.to_path_buf(), stream, width, height, stride, side_by_side })
    }
}

impl V4l2Camera {
    /// The next frame's luma, the left half only with `left_half`.
    fn dequeue(&mut self, left_half: bool) -> Result<GrayImage, CameraError> {
        let (w, h, stride) = (self.width, self.height, self.stride);
        let path = self.path.display().to_string();
        self.stream
            .dequeue(|buffer| {
                if buffer.is_error() {
                    return Err(std::io::Error::other("the driver flagged the buffer as corrupt"));
                }
                yuyv_to_gray(&buffer, w, h, stride, left_half).map_err(std::io::Error::other)
            })
            .map_err(|e| CameraError::Device { source_name: path, message: e.to_string() })
    }
}

impl Camera for V4l2Camera {
    fn capture(&mut self) -> Result<GrayImage, CameraError> {
        self.dequeue(self.side_by_side)
    }

    fn capture_stereo(&mut self) -> Result<(GrayImage, GrayImage), CameraError> {
        if !self.side_by_side {
            return Err(CameraError::NoRightEye(self.describe()));
        }
        split_side_by_side(&self.dequeue(false)?)
    }

    fn describe(&self) -> String {
        format!(
            "v4l2:{} {}x{} yuyv{}",
            self.path.display(),
            self.width,
            self.height,
            if self.side_by_side { " left half" } else { "" }
        )
    }
}

impl<C: Camera + ?Sized> Camera for Box<C> {
    fn capture(&mut self) -> Result<GrayImage, CameraError> {
        (**self).capture()
    }

    fn describe(&self) -> String {
        (**self).describe()
    }

    fn capture_stereo(&mut self) -> Result<(GrayImage, GrayImage), CameraError> {
        (**self).capture_stereo()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yuyv_keeps_luma_and_the_left_half_of_side_by_side_frames() {
        // 4x2 YUYV: Y values 10,20,30,40 / 50,60,70,80 with chroma 128, stride padded by 4.
        let rows = [
            [10u8, 128, 20, 128, 30, 128, 40, 128, 0, 0, 0, 0],
            [50, 128, 60, 128, 70, 128, 80, 128, 0, 0, 0, 0],
        ];
        let data: Vec<u8> = rows.concat();
        let full = yuyv_to_gray(&data, 4, 2, 12, false).expect("fits");
        assert_eq!(full.into_raw(), vec![10, 20, 30, 40, 50, 60, 70, 80]);
        let left = yuyv_to_gray(&data, 4, 2, 12, true).expect("fits");
        assert_eq!((left.width(), left.into_raw()), (2, vec![10, 20, 50, 60]));
        assert!(matches!(yuyv_to_gray(&data[..10], 4, 2, 12, false), Err(CameraError::Format { .. })));
    }

    #[test]
    fn a_side_by_side_replay_gives_both_eyes() {
        let dir = tempfile::tempdir().expect("tempdir");
        let pair = GrayImage::from_fn(8, 2, |x, _| image::Luma([if x < 4 { 10 } else { 200 }]));
        pair.save(dir.path().join("a.png")).expect("save");
        let mut mono = ReplayCamera::open(dir.path(), true).expect("opens");
        assert!(matches!(mono.capture_stereo(), Err(CameraError::NoRightEye(_))));
        let mut stereo = ReplayCamera::open(dir.path(), true).expect("opens").side_by_side(true);
        let left = stereo.capture().expect("left");
        assert_eq!((left.width(), left[(0, 0)].0[0]), (4, 10));
        let (l, r) = stereo.capture_stereo().expect("both");
        assert_eq!(
            (l.dimensions(), r.dimensions(), l[(3, 1)].0[0], r[(0, 0)].0[0]),
            ((4, 2), (4, 2), 10, 200)
        );
    }

    #[test]
    fn crop_checks_bounds() {
        let frame = GrayImage::from_fn(8, 6, |x, y| image::Luma([(x + 10 * y) as u8]));
        let c = crop(&frame, [2, 1, 3, 2]).expect("fits");
        assert_eq!(c.into_raw(), vec![12, 13, 14, 22, 23, 24]);
        assert!(crop(&frame, [6, 0, 3, 1]).is_err());
        assert!(crop(&frame, [0, 0, 0, 1]).is_err());
        assert!(crop(&frame, [u32::MAX, 0, 2, 1]).is_err());
    }

    #[test]
    fn replay_reads_in_name_order_and_ends_or_repeats() {
        let dir = tempfile::tempdir().expect("tempdir");
        for (name, v) in [("b.png", 20u8), ("a.png", 10), ("c.txt", 0)] {
            if name.ends_with(".png") {
                GrayImage::from_pixel(4, 4, image::Luma([v])).save(dir.path().join(name)).expect("save");
            } else {
                std::fs::write(dir.path().join(name), "not an image").expect("write");
            }
        }
        let mut once = ReplayCamera::open(dir.path(), false).expect("opens");
        assert_eq!(once.capture().expect("a")[(0, 0)].0[0], 10);
        assert_eq!(once.capture().expect("b")[(0, 0)].0[0], 20);
        assert!(matches!(once.capture(), Err(CameraError::Exhausted(_))));
        let mut looping = ReplayCamera::open(dir.path(), true).expect("opens");
        for _ in 0..3 {
            looping.capture().expect("repeats");
        }
        std::fs::write(dir.path().join("d.png"), "corrupt").expect("write");
        let mut corrupt = ReplayCamera::open(dir.path(), false).expect("opens");
        corrupt.capture().expect("a");
        corrupt.capture().expect("b");
        assert!(matches!(corrupt.capture(), Err(CameraError::Device { .. })));
        let empty = tempfile::tempdir().expect("tempdir");
        assert!(ReplayCamera::open(empty.path(), false).is_err());
    }

    #[test]
    fn replay_refuses_a_frame_file_cut_short() {
        let dir = tempfile::tempdir().expect("tempdir");
        let frame = GrayImage::from_fn(64, 48, |x, y| image::Luma([(x * 3 + y) as u8]));
        frame.save(dir.path().join("a.jpg")).expect("save");
        let jpeg = std::fs::read(dir.path().join("a.jpg")).expect("read");
        std::fs::write(dir.path().join("b.jpg"), &jpeg[..jpeg.len() / 2]).expect("write");
        let mut camera = ReplayCamera::open(dir.path(), false).expect("opens");
        assert_eq!(camera.capture().expect("the whole frame").dimensions(), (64, 48));
        match camera.capture() {
            Err(CameraError::Device { message, .. }) => {
                assert!(message.contains("cut short") || message.contains("ends at"), "{message}")
            }
            other => panic!("a half frame was read: {other:?}"),
        }
    }

    #[test]
    fn a_missing_v4l2_device_is_a_clear_error() {
        let e = V4l2Camera::open(Path::new("/dev/no-such-video"), 640, 480, false).expect_err("no device");
        assert!(e.to_string().contains("/dev/no-such-video"), "{e}");
    }
}
