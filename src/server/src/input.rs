//! Request decoding: body and query to a frame and typed parameters.
//!
//! Bodies are one of
//! - `image/png` or `image/jpeg`: the encoded image;
//! - `application/octet-stream`: raw 8-bit gray, with `width` and `height`
//!   as parameters;
//! - `multipart/form-data`: an `image` part (PNG, JPEG, or raw gray as
//!   above) and an optional `params` part holding a JSON object.
//!
//! Parameters come from the query string and the `params` part (the part
//! wins on a key given twice). Query values are typed by their look (number,
//! `true`/`false`, else text) before the typed structs read them, so one set
//! of rules serves both. Unknown keys are rejected.

use std::io::Cursor;

use serde::de::DeserializeOwned;
use serde::Serialize;
use serde_json::{Map, Value};
use vision::frame::PixelFormat;

use crate::error::OpError;

/// Bounds on what a request may make us decode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Limits {
    /// Largest body, bytes.
    pub max_body_bytes: usize,
    /// Largest image side, pixels.
    pub max_side: u32,
    /// Largest image area, pixels.
    pub max_pixels: u64,
}

impl Default for Limits {
    /// 16 MiB bodies; images up to 8192 on a side and 40 megapixels.
    fn default() -> Self {
        Self { max_body_bytes: 16 << 20, max_side: 8192, max_pixels: 40_000_000 }
    }
}

/// A decoded frame that owns its pixels.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct OwnedFrame {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// Gray or RGB.
    pub format: PixelFormat,
    /// Row-major bytes.
    pub data: Vec<u8>,
}

impl OwnedFrame {
    /// A view for the engine.
    pub fn view(&self) -> Result<vision::FrameView<'_>, OpError> {
        vision::FrameView::new(self.width, self.height, self.format, &self.data)
            .map_err(|e| OpError::bad_request("invalid_image", e.to_string()))
    }

    /// The part inside `roi` (xyxy, pixels, rounded outwards), with its top-left offset.
    pub fn crop(&self, roi: [f32; 4]) -> Result<(OwnedFrame, (f32, f32)), OpError> {
        let [x1, y1, x2, y2] = roi;
        let (w, h) = (self.width as f32, self.height as f32);
        if !(0.0 <= x1 && x1 < x2 && x2 <= w && 0.0 <= y1 && y1 < y2 && y2 <= h) {
            return Err(OpError::invalid_params(format!(
                "roi {roi:?} is not a box inside the {}x{} frame",
                self.width, self.height
            )));
        }
        let (left, top) = (x1.floor() as usize, y1.floor() as usize);
        let (right, bottom) = ((x2.ceil() as usize).min(self.width), (y2.ceil() as usize).min(self.height));
        let channels = self.format.channels();
        let mut data = Vec::with_capacity((right - left) * (bottom - top) * channels);
        for row in top..bottom {
            let start = (row * self.width + left) * channels;
            data.extend_from_slice(&self.data[start..start + (right - left) * channels]);
        }
        let frame = OwnedFrame { width: right - left, height: bottom - top, format: self.format, data };
        Ok((frame, (left as f32, top as f32)))
    }
}

/// A query string as a JSON object, each value typed by its look.
pub fn query_object(query: Option<&str>) -> Result<Map<String, Value>, OpError> {
    let mut object = Map::new();
    let Some(query) = query.filter(|q| !q.is_empty()) else { return Ok(object) };
    let pairs: Vec<(String, String)> = serde_urlencoded::from_str(query)
        .map_err(|e| OpError::bad_request("invalid_query", e.to_string()))?;
    for (key, text) in pairs {
        let value = if let Ok(n) = text.parse::<i64>() {
            Value::from(n)
        } else if let Some(n) =
            text.parse::<f64>().ok().filter(|n| n.is_finite()).and_then(serde_json::Number::from_f64)
        {
            Value::Number(n)
        } else if text == "true" || text == "false" {
            Value::Bool(text == "true")
        } else {
            Value::String(text)
        };
        object.insert(key, value);
    }
    Ok(object)
}

/// Reads typed parameters from a JSON object, rejecting keys the type does not know.
pub fn typed_params<P: DeserializeOwned + Serialize + Default>(
    object: Map<String, Value>,
) -> Result<P, OpError> {
    let known = match serde_json::to_value(P::default()) {
        Ok(Value::Object(fields)) => fields,
        _ => return Err(OpError::internal("parameter type is not an object")),
    };
    if let Some(unknown) = object.keys().find(|k| !known.contains_key(*k)) {
        let mut names: Vec<_> = known.keys().map(String::as_str).collect();
        names.sort_unstable();
        return Err(OpError::invalid_params(format!(
            "unknown parameter {unknown:?}; known: {}",
            names.join(", ")
        )));
    }
    serde_json::from_value(Value::Object(object)).map_err(|e| OpError::invalid_params(e.to_string()))
}

/// The media type of a `Content-Type` value, lower-cased, without parameters.
fn media_type(content_type: &str) -> String {
    content_type.split(';').next().unwrap_or("").trim().to_ascii_lowercase()
}

/// Decodes PNG or JPEG bytes within the limits; a body cut short
/// ([`api::encoded`]) is refused before decoding.
pub fn decode_encoded(
    bytes: &[u8],
    format: image::ImageFormat,
    limits: &Limits,
) -> Result<OwnedFrame, OpError> {
    api::encoded::check_complete(bytes).map_err(|e| OpError::bad_request("invalid_image", e.to_string()))?;
    let mut reader = image::ImageReader::with_format(Cursor::new(bytes), format);
    let mut decoder_limits = image::Limits::default();
    decoder_limits.max_image_width = Some(limits.max_side);
    decoder_limits.max_image_height = Some(limits.max_side);
    decoder_limits.max_alloc = Some(limits.max_pixels.saturating_mul(4));
    reader.limits(decoder_limits);
    let decoded = reader.decode().map_err(|e| match e {
        image::ImageError::Limits(l) => {
            OpError::too_large("image_too_large", format!("image exceeds the decoding limits ({l})"))
        }
        other => {
            OpError::bad_request("invalid_image", format!("cannot decode the {format:?} image: {other}"))
        }
    })?;
    let (width, height) = (decoded.width() as usize, decoded.height() as usize);
    if (width as u64) * (height as u64) > limits.max_pixels {
        return Err(OpError::too_large(
            "image_too_large",
            format!("{width}x{height} is above {} pixels", limits.max_pixels),
        ));
    }
    let frame = if decoded.color().has_color() {
        OwnedFrame { width, height, format: PixelFormat::Rgb, data: decoded.into_rgb8().into_raw() }
    } else {
        OwnedFrame { width, height, format: PixelFormat::Gray, data: decoded.into_luma8().into_raw() }
    };
    Ok(frame)
}

/// Wraps raw 8-bit gray bytes whose size the parameters give.
pub fn decode_raw_gray(
    bytes: &[u8],
    params: &Map<String, Value>,
    limits: &Limits,
) -> Result<OwnedFrame, OpError> {
    let dim = |key: &str| -> Result<u64, OpError> {
        params.get(key).and_then(Value::as_u64).ok_or_else(|| {
            OpError::invalid_params(format!("a raw gray body needs the parameter {key} (a positive integer)"))
        })
    };
    let (width, height) = (dim("width")?, dim("height")?);
    if width == 0 || height == 0 {
        return Err(OpError::invalid_params("width and height must be positive"));
    }
    if width > u64::from(limits.max_side)
        || height > u64::from(limits.max_side)
        || width * height > limits.max_pixels
    {
        return Err(OpError::too_large("image_too_large", format!("{width}x{height} is above the limits")));
    }
    if bytes.len() as u64 != width * height {
        return Err(OpError::bad_request(
            "invalid_image",
            format!(
                "a {width}x{height} gray image has {} bytes; the body has {}",
                width * height,
                bytes.len()
            ),
        ));
    }
    Ok(OwnedFrame {
        width: width as usize,
        height: height as usize,
        format: PixelFormat::Gray,
        data: bytes.to_vec(),
    })
}

/// Decodes an image body of a single-part media type.
fn decode_image(
    media: &str,
    bytes: &[u8],
    params: &Map<String, Value>,
    limits: &Limits,
) -> Result<OwnedFrame, OpError> {
    if bytes.is_empty() {
        return Err(OpError::bad_request("invalid_image", "the image is empty"));
    }
    match media {
        "image/png" => decode_encoded(bytes, image::ImageFormat::Png, limits),
        "image/jpeg" | "image/jpg" => decode_encoded(bytes, image::ImageFormat::Jpeg, limits),
        "application/octet-stream" => decode_raw_gray(bytes, params, limits),
        other => Err(OpError::unsupported_media(format!(
            "media type {other:?}: send image/png, image/jpeg, application/octet-stream (raw gray) or multipart/form-data"
        ))),
    }
}

/// Splits a multipart body into its `image` part (bytes and media type) and its `params` object.
async fn read_multipart(
    content_type: &str,
    body: bytes::Bytes,
) -> Result<(Option<(String, bytes::Bytes)>, Map<String, Value>), OpError> {
    let boundary = multer::parse_boundary(content_type)
        .map_err(|e| OpError::bad_request("invalid_multipart", format!("no multipart boundary: {e}")))?;
    let stream = futures_util::stream::once(async move { Ok::<_, std::convert::Infallible>(body) });
    let mut multipart = multer::Multipart::new(stream, boundary);
    let bad = |e: multer::Error| OpError::bad_request("invalid_multipart", e.to_string());
    let (mut image, mut params) = (None, Map::new());
    while let Some(field) = multipart.next_field().await.map_err(bad)? {
        match field.name() {
            Some("image") => {
                let media = field
                    .content_type()
                    .map_or("application/octet-stream".to_string(), |m| m.essence_str().to_string());
                image = Some((media, field.bytes().await.map_err(bad)?));
            }
            Some("params") => {
                let text = field.bytes().await.map_err(bad)?;
                match serde_json::from_slice::<Value>(&text) {
                    Ok(Value::Object(object)) => params = object,
                    Ok(_) => {
                        return Err(OpError::bad_request(
                            "invalid_json",
                            "the params part must be a JSON object",
                        ))
                    }
                    Err(e) => {
                        return Err(OpError::bad_request("invalid_json", format!("the params part: {e}")))
                    }
                }
            }
            Some(other) => {
                return Err(OpError::bad_request(
                    "invalid_multipart",
                    format!("unexpected part {other:?}; send image and params"),
                ))
            }
            None => return Err(OpError::bad_request("invalid_multipart", "a part has no name")),
        }
    }
    Ok((image, params))
}

/// Decodes a whole request: the frame and its parameters of type `P`.
pub async fn decode_request<P: DeserializeOwned + Serialize + Default>(
    content_type: Option<&str>,
    query: Option<&str>,
    body: bytes::Bytes,
    limits: &Limits,
) -> Result<(OwnedFrame, P), OpError> {
    decode_request_with(content_type, query, Map::new(), body, limits).await
}

/// [`decode_request`] with parameters given beside the query (the gRPC front's typed fields);
/// they win over the query, and a multipart `params` part wins over both.
pub async fn decode_request_with<P: DeserializeOwned + Serialize + Default>(
    content_type: Option<&str>,
    query: Option<&str>,
    extra: Map<String, Value>,
    body: bytes::Bytes,
    limits: &Limits,
) -> Result<(OwnedFrame, P), OpError> {
    if body.len() > limits.max_body_bytes {
        return Err(OpError::too_large(
            "payload_too_large",
            format!("body above {} bytes", limits.max_body_bytes),
        ));
    }
    let mut params = query_object(query)?;
    params.extend(extra);
    let content_type = content_type.ok_or_else(|| OpError::unsupported_media("no Content-Type header"))?;
    let media = media_type(content_type);
    let (media, bytes) = if media == "multipart/form-data" {
        let (image, part_params) = read_multipart(content_type, body).await?;
        params.extend(part_params);
        image.ok_or_else(|| OpError::bad_request("invalid_multipart", "no image part"))?
    } else {
        (media, body)
    };
    // PNG and JPEG decoding is CPU work: off the async threads.
    let limits = *limits;
    let (frame, params) = tokio::task::spawn_blocking(move || {
        decode_image(&media, &bytes, &params, &limits).map(|f| (f, params))
    })
    .await
    .map_err(|_| OpError::internal("the image decoder failed"))??;
    Ok((frame, typed_params(params)?))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::ErrorKind;

    fn block_on<F: std::future::Future>(f: F) -> F::Output {
        tokio::runtime::Builder::new_current_thread().build().expect("runtime").block_on(f)
    }

    fn png(width: u32, height: u32) -> Vec<u8> {
        let img =
            image::GrayImage::from_fn(width, height, |x, y| image::Luma([((x * 7 + y * 3) % 256) as u8]));
        let mut out = Vec::new();
        img.write_to(&mut Cursor::new(&mut out), image::ImageFormat::Png).expect("encode");
        out
    }

    #[test]
    fn query_values_are_typed_by_their_look() {
        let q =
            query_object(Some("seed=3&scale=1.5&strategy=linear%3A150&return_template=true&latent=0,1,2,3"))
                .expect("query");
        assert_eq!(q["seed"], Value::from(3));
        assert_eq!(q["scale"], Value::from(1.5));
        assert_eq!(q["strategy"], Value::from("linear:150"));
        assert_eq!(q["return_template"], Value::from(true));
        let p: api::TemplateParams = typed_params(q).expect("typed");
        assert_eq!(p.latent, Some([0.0, 1.0, 2.0, 3.0]));
        assert_eq!(p.frame.seed, Some(3));
    }

    #[test]
    fn unknown_and_mistyped_parameters_are_422() {
        let e = typed_params::<api::RefineParams>(query_object(Some("stratgy=cem")).expect("q"))
            .expect_err("typo");
        assert_eq!((e.kind, e.code), (ErrorKind::InvalidParams, "invalid_params"));
        assert!(e.message.contains("stratgy"));
        let e = typed_params::<api::RefineParams>(query_object(Some("seed=-4")).expect("q"))
            .expect_err("negative");
        assert_eq!(e.kind, ErrorKind::InvalidParams);
        let e = typed_params::<api::MatchParams>(query_object(Some("latent=1,2,NaN,4")).expect("q"))
            .expect_err("nan");
        assert_eq!(e.kind, ErrorKind::InvalidParams);
    }

    #[test]
    fn png_raw_and_multipart_bodies_decode() {
        let limits = Limits::default();
        let (frame, _) = block_on(decode_request::<api::DetectParams>(
            Some("image/png"),
            None,
            png(80, 70).into(),
            &limits,
        ))
        .expect("png");
        assert_eq!((frame.width, frame.height, frame.format), (80, 70, PixelFormat::Gray));
        let (raw, _) = block_on(decode_request::<api::DetectParams>(
            Some("application/octet-stream"),
            Some("width=4&height=2"),
            vec![0u8; 8].into(),
            &limits,
        ))
        .expect("raw");
        assert_eq!((raw.width, raw.height), (4, 2));
        let body = [
            "--XB\r\nContent-Disposition: form-data; name=\"params\"\r\n\r\n{\"seed\": 9}\r\n",
            "--XB\r\nContent-Disposition: form-data; name=\"image\"; filename=\"f.png\"\r\nContent-Type: image/png\r\n\r\n",
        ]
        .concat();
        let mut bytes = body.into_bytes();
        bytes.extend(png(64, 64));
        bytes.extend_from_slice(b"\r\n--XB--\r\n");
        let (frame, params) = block_on(decode_request::<api::RefineParams>(
            Some("multipart/form-data; boundary=XB"),
            Some("seed=1"),
            bytes.into(),
            &limits,
        ))
        .expect("multipart");
        assert_eq!((frame.width, params.frame.seed), (64, Some(9)));
    }

    #[test]
    fn frames_cut_short_are_refused_and_whole_ones_decode() {
        let limits = Limits::default();
        let img = image::RgbImage::from_fn(96, 64, |x, y| image::Rgb([(x * 2) as u8, (y * 3) as u8, 90]));
        let mut jpeg = Vec::new();
        img.write_to(&mut Cursor::new(&mut jpeg), image::ImageFormat::Jpeg).expect("encode");
        let png = png(96, 64);
        let decode = |ct: &str, body: &[u8]| {
            block_on(decode_request::<api::DetectParams>(Some(ct), None, body.to_vec().into(), &limits))
        };
        assert_eq!(decode("image/jpeg", &jpeg).expect("whole JPEG").0.width, 96);
        assert_eq!(decode("image/png", &png).expect("whole PNG").0.height, 64);
        for cut in [jpeg.len() / 2, jpeg.len() - 2] {
            let err = decode("image/jpeg", &jpeg[..cut]).expect_err("a JPEG cut short");
            assert_eq!((err.kind, err.code), (ErrorKind::Malformed, "invalid_image"), "cut at {cut}");
        }
        let err = decode("image/png", &png[..png.len() - 12]).expect_err("a PNG without IEND");
        assert_eq!(err.code, "invalid_image");
    }

    #[test]
    fn bad_bodies_get_the_right_status() {
        let limits = Limits { max_body_bytes: 1000, max_side: 100, max_pixels: 5000 };
        let run = |ct: Option<&str>, q: Option<&str>, body: Vec<u8>| {
            block_on(decode_request::<api::DetectParams>(ct, q, body.into(), &limits)).expect_err("bad")
        };
        assert_eq!(run(Some("image/png"), None, vec![0u8; 2000]).kind, ErrorKind::TooLarge);
        assert_eq!(run(Some("image/png"), None, b"not a png".to_vec()).code, "invalid_image");
        assert_eq!(run(Some("image/png"), None, png(101, 10)).kind, ErrorKind::TooLarge);
        assert_eq!(run(Some("image/png"), None, png(80, 80)).kind, ErrorKind::TooLarge);
        assert_eq!(run(Some("image/gif"), None, vec![1]).kind, ErrorKind::UnsupportedMedia);
        assert_eq!(run(None, None, vec![1]).kind, ErrorKind::UnsupportedMedia);
        assert_eq!(run(Some("application/octet-stream"), None, vec![1; 8]).kind, ErrorKind::InvalidParams);
        assert_eq!(
            run(Some("application/octet-stream"), Some("width=4&height=3"), vec![1; 8]).code,
            "invalid_image"
        );
        assert_eq!(
            run(Some("multipart/form-data; boundary=Q"), None, b"garbage".to_vec()).code,
            "invalid_multipart"
        );
        assert_eq!(run(Some("multipart/form-data"), None, b"x".to_vec()).code, "invalid_multipart");
        assert_eq!(run(Some("image/png"), None, Vec::new()).code, "invalid_image");
        let truncated = png(50, 50)[..60].to_vec();
        assert_eq!(run(Some("image/png"), None, truncated).code, "invalid_image");
    }

    #[test]
    fn roi_crops_inside_the_frame_only() {
        let frame = OwnedFrame { width: 4, height: 3, format: PixelFormat::Gray, data: (0..12).collect() };
        let (crop, offset) = frame.crop([1.0, 1.0, 3.0, 3.0]).expect("crop");
        assert_eq!(
            (crop.width, crop.height, crop.data.clone(), offset),
            (2, 2, vec![5, 6, 9, 10], (1.0, 1.0))
        );
        for bad in
            [[0.0, 0.0, 5.0, 3.0], [2.0, 0.0, 1.0, 3.0], [-1.0, 0.0, 2.0, 2.0], [f32::NAN, 0.0, 2.0, 2.0]]
        {
            assert_eq!(frame.crop(bad).expect_err("outside").kind, ErrorKind::InvalidParams);
        }
    }
}
