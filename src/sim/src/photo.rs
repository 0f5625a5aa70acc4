//! The camera's own effects on a linear RGB image, in the order a real
//! camera applies them: the lens (lateral chromatic aberration, defocus,
//! motion during the exposure, vignetting), the sensor (exposure, white
//! balance, shot and read noise), the tone curve (gamma, contrast) to
//! 8 bits, and JPEG compression.

use image::codecs::jpeg::JpegEncoder;
use image::{ImageDecoder, RgbImage};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::look::Effects;

/// Bilinear sample of channel `c` of interleaved RGB at `(x, y)` (pixel
/// centres at integers), the border repeated.
fn sample(src: &[f32], w: usize, h: usize, c: usize, x: f64, y: f64) -> f32 {
    let x = x.clamp(0.0, (w - 1) as f64);
    let y = y.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (x.floor() as usize, y.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = ((x - x0 as f64) as f32, (y - y0 as f64) as f32);
    let at = |x: usize, y: usize| src[(y * w + x) * 3 + c];
    let top = at(x0, y0) + (at(x1, y0) - at(x0, y0)) * fx;
    let bottom = at(x0, y1) + (at(x1, y1) - at(x0, y1)) * fx;
    top + (bottom - top) * fy
}

/// Red scaled out and blue in about the centre, by `px` at the corners.
fn chromatic(src: &[f32], w: usize, h: usize, px: f64) -> Vec<f32> {
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let k = px / cx.hypot(cy);
    let mut out = src.to_vec();
    for y in 0..h {
        for x in 0..w {
            let (dx, dy) = (x as f64 - cx, y as f64 - cy);
            let at = (y * w + x) * 3;
            out[at] = sample(src, w, h, 0, cx + dx * (1.0 - k), cy + dy * (1.0 - k));
            out[at + 2] = sample(src, w, h, 2, cx + dx * (1.0 + k), cy + dy * (1.0 + k));
        }
    }
    out
}

/// Separable Gaussian blur of interleaved RGB.
fn gaussian(src: &[f32], w: usize, h: usize, sigma: f64) -> Vec<f32> {
    if sigma < 0.05 {
        return src.to_vec();
    }
    let radius = (sigma * 3.0).ceil() as i64;
    let weights: Vec<f32> =
        (-radius..=radius).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let total: f32 = weights.iter().sum();
    let weights: Vec<f32> = weights.iter().map(|w| w / total).collect();
    let pass = |src: &[f32], horizontal: bool| {
        let mut out = vec![0.0f32; src.len()];
        for y in 0..h as i64 {
            for x in 0..w as i64 {
                let mut acc = [0.0f32; 3];
                for (k, wt) in weights.iter().enumerate() {
                    let o = k as i64 - radius;
                    let (sx, sy) = if horizontal {
                        ((x + o).clamp(0, w as i64 - 1), y)
                    } else {
                        (x, (y + o).clamp(0, h as i64 - 1))
                    };
                    let at = (sy as usize * w + sx as usize) * 3;
                    for c in 0..3 {
                        acc[c] += wt * src[at + c];
                    }
                }
                let at = (y as usize * w + x as usize) * 3;
                out[at..at + 3].copy_from_slice(&acc);
            }
        }
        out
    };
    pass(&pass(src, true), false)
}

/// Average along a line of `length` px at `angle`: the scene moving
/// during the exposure.
fn motion(src: &[f32], w: usize, h: usize, length: f64, angle: f64) -> Vec<f32> {
    if length < 0.5 {
        return src.to_vec();
    }
    let taps = (length.ceil() as usize + 1).max(2);
    let (dx, dy) = (angle.cos(), angle.sin());
    let mut out = vec![0.0f32; src.len()];
    for y in 0..h {
        for x in 0..w {
            for c in 0..3 {
                let mut acc = 0.0;
                for k in 0..taps {
                    let s = (k as f64 / (taps - 1) as f64 - 0.5) * length;
                    acc += sample(src, w, h, c, x as f64 + dx * s, y as f64 + dy * s);
                }
                out[(y * w + x) * 3 + c] = acc / taps as f32;
            }
        }
    }
    out
}

/// The radius of the camera's unsharp mask ([`Effects::sharpen`]), pixels.
const SHARPEN_SIGMA_PX: f64 = 1.2;

/// Develops linear RGB (`w × h`) into the 8-bit RGB the camera delivers;
/// `seed` draws the noise.
pub fn develop(linear: &[f32], w: usize, h: usize, fx: &Effects, seed: u64) -> Vec<u8> {
    let mut img =
        if fx.chromatic_px > 0.0 { chromatic(linear, w, h, fx.chromatic_px) } else { linear.to_vec() };
    img = gaussian(&img, w, h, fx.defocus_px);
    img = motion(&img, w, h, fx.motion_px, fx.motion_angle);
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x0bad_5eed);
    let (cx, cy) = ((w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0);
    let corner2 = cx * cx + cy * cy;
    let mut tone = Vec::with_capacity(img.len());
    for (i, v) in img.iter().enumerate() {
        let p = i / 3;
        let (dx, dy) = ((p % w) as f64 - cx, (p / w) as f64 - cy);
        let falloff = 1.0 - fx.vignette * (dx * dx + dy * dy) / corner2;
        let signal = (f64::from(*v) * fx.exposure * fx.white_balance[i % 3] * falloff).max(0.0);
        let sd = (fx.shot_noise * signal + fx.read_noise * fx.read_noise).sqrt();
        let z: f64 = StandardNormal.sample(&mut rng);
        let noisy = (signal + sd * z).max(0.0);
        tone.push((0.5 + (noisy.powf(1.0 / fx.gamma) - 0.5) * fx.contrast) as f32);
    }
    if fx.monochrome {
        for px in tone.chunks_exact_mut(3) {
            let y = 0.299 * px[0] + 0.587 * px[1] + 0.114 * px[2];
            px.fill(y);
        }
    }
    if fx.sharpen > 0.0 {
        let soft = gaussian(&tone, w, h, SHARPEN_SIGMA_PX);
        for (t, s) in tone.iter_mut().zip(&soft) {
            *t += fx.sharpen as f32 * (*t - s);
        }
    }
    let rgb = tone.iter().map(|t| (t * 255.0).round().clamp(0.0, 255.0) as u8).collect();
    match fx.jpeg_quality {
        Some(q) => jpeg_round_trip(rgb, w, h, q),
        None => rgb,
    }
}

/// `rgb` compressed to JPEG at `quality` and decoded again (unchanged if
/// the codec fails, which it does not for a well-formed buffer).
fn jpeg_round_trip(rgb: Vec<u8>, w: usize, h: usize, quality: u8) -> Vec<u8> {
    let Some(image) = RgbImage::from_raw(w as u32, h as u32, rgb.clone()) else { return rgb };
    let mut bytes = Vec::new();
    if JpegEncoder::new_with_quality(&mut bytes, quality.clamp(1, 100)).encode_image(&image).is_err() {
        return rgb;
    }
    let Ok(decoder) = image::codecs::jpeg::JpegDecoder::new(std::io::Cursor::new(bytes)) else { return rgb };
    let mut out = vec![0u8; decoder.total_bytes() as usize];
    match decoder.read_image(&mut out) {
        Ok(()) if out.len() == rgb.len() => out,
        _ => rgb,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn flat() -> Effects {
        Effects { gamma: 1.0, ..Effects::neutral() }
    }

    #[test]
    fn a_neutral_camera_only_quantises() {
        let linear: Vec<f32> = (0..8 * 6 * 3).map(|i| (i % 7) as f32 / 7.0).collect();
        let out = develop(&linear, 8, 6, &flat(), 1);
        for (o, l) in out.iter().zip(&linear) {
            assert_eq!(*o, (l * 255.0).round() as u8);
        }
    }

    #[test]
    fn each_effect_does_what_it_says() {
        let (w, h) = (32, 24);
        let mut linear = vec![0.25f32; w * h * 3];
        // A bright vertical bar.
        for y in 0..h {
            for c in 0..3 {
                linear[(y * w + 16) * 3 + c] = 1.0;
            }
        }
        let mean = |v: &[u8]| v.iter().map(|&x| f64::from(x)).sum::<f64>() / v.len() as f64;
        let base = develop(&linear, w, h, &flat(), 1);
        let brighter = develop(&linear, w, h, &Effects { exposure: 1.5, ..flat() }, 1);
        assert!(mean(&brighter) > mean(&base) * 1.3);
        let blurred = develop(&linear, w, h, &Effects { defocus_px: 1.5, ..flat() }, 1);
        assert!(blurred[(5 * w + 16) * 3] < 250 && blurred[(5 * w + 14) * 3] > base[(5 * w + 14) * 3]);
        let vignetted = develop(&linear, w, h, &Effects { vignette: 0.4, ..flat() }, 1);
        assert!(vignetted[0] < base[0] && vignetted[(12 * w + 15) * 3] >= base[(12 * w + 15) * 3] - 1);
        let noisy = develop(&linear, w, h, &Effects { read_noise: 0.02, ..flat() }, 1);
        assert!(noisy.iter().zip(&base).filter(|(a, b)| a != b).count() > w * h);
        assert_eq!(noisy, develop(&linear, w, h, &Effects { read_noise: 0.02, ..flat() }, 1), "seeded");
        let jpeg = develop(&linear, w, h, &Effects { jpeg_quality: Some(40), ..flat() }, 1);
        assert_eq!(jpeg.len(), base.len());
        assert_ne!(jpeg, base);
        let streaked = develop(&linear, w, h, &Effects { motion_px: 4.0, ..flat() }, 1);
        assert!(streaked[(5 * w + 18) * 3] > base[(5 * w + 18) * 3]);
        let fringed = develop(&linear, w, h, &Effects { chromatic_px: 2.0, ..flat() }, 1);
        let at = (2 * w + 16) * 3;
        assert!(fringed[at] != fringed[at + 2] || fringed[at + 3] != fringed[at + 5], "red and blue part");
        let tinted = Effects { white_balance: [1.2, 1.0, 0.8], ..flat() };
        let grey = develop(&linear, w, h, &Effects { monochrome: true, ..tinted }, 1);
        assert!(grey.chunks_exact(3).all(|p| p[0] == p[1] && p[1] == p[2]), "one channel");
        assert_ne!(develop(&linear, w, h, &tinted, 1)[0], develop(&linear, w, h, &tinted, 1)[2]);
        let sharp = develop(&linear, w, h, &Effects { sharpen: 1.0, ..flat() }, 1);
        let (beside, on) = ((5 * w + 14) * 3, (5 * w + 16) * 3);
        assert!(sharp[beside] < base[beside], "a dark halo beside the bar");
        assert_eq!(sharp[on], 255, "the bar itself stays bright");
    }
}
