//! An analytic stand-in for the VAE decoder and the camera, so the kernels
//! can be shown end to end before the models and the simulator exist.
//!
//! A 4-D "latent" draws a nut-like 64x64 template: a hexagon with a round
//! hole. `z[0]` sets the hexagon's size, `z[1]` the hole's, `z[2]` the
//! metal's brightness and `z[3]` the in-plane rotation; each through `tanh`,
//! so every latent gives a plausible part, like a VAE's latent space.

use std::f32::consts::PI;

use kernels::image::GrayImage;
use rand::Rng;
use rand_distr::{Distribution, Normal};

/// Side of a template, as the paper's annotation window.
pub const TEMPLATE: usize = 64;

/// Background gray level of the bin.
const BACKGROUND: f32 = 0.12;

/// Coverage of pixel `(x, y)` by a part centred at `(cx, cy)` with latent
/// `z`, and the part's shade there; `None` outside the part.
fn part_pixel(z: &[f64], x: f32, y: f32, cx: f32, cy: f32) -> Option<(f32, f32)> {
    let t = |i: usize| (z[i] as f32).tanh();
    let outer = 19.0 + 3.0 * t(0);
    let hole = 8.0 + 2.5 * t(1);
    let bright = 0.62 + 0.2 * t(2);
    let angle = PI / 6.0 * t(3);
    let (dx, dy) = (x - cx, y - cy);
    let r = (dx * dx + dy * dy).sqrt();
    let phi = dy.atan2(dx) - angle;
    let sector = PI / 3.0;
    let within = (phi.rem_euclid(sector) - sector / 2.0).cos();
    // Signed distances (in pixels) inside the hexagon and outside the hole.
    let inside_hex = outer * (PI / 6.0).cos() - r * within;
    let outside_hole = r - hole;
    let coverage = inside_hex.clamp(-0.5, 0.5).min(outside_hole.clamp(-0.5, 0.5)) + 0.5;
    (coverage > 0.0).then(|| {
        let shade =
            bright * (0.78 + 0.22 * (phi + angle - 0.7).cos()) + 0.15 * (1.0 - (r - hole) / outer).max(0.0);
        (coverage, shade.min(1.0))
    })
}

/// Draws the template of latent `z` into `out` (`TEMPLATE²` pixels).
pub fn render_template(z: &[f64], out: &mut [f32]) {
    let c = (TEMPLATE as f32 - 1.0) / 2.0;
    for (i, px) in out.iter_mut().enumerate().take(TEMPLATE * TEMPLATE) {
        let (x, y) = ((i % TEMPLATE) as f32, (i / TEMPLATE) as f32);
        *px = match part_pixel(z, x, y, c, c) {
            Some((coverage, shade)) => BACKGROUND + coverage * (shade - BACKGROUND),
            None => BACKGROUND,
        };
    }
}

/// A synthetic bin: the frame and the true part centres.
pub struct Scene {
    /// The camera frame.
    pub frame: GrayImage,
    /// Centre of every part, in pixels.
    pub centres: Vec<(f32, f32)>,
}

/// Renders `count` parts whose latents scatter around `typical` on a bumpy
/// dark background with sensor noise, at well-separated random places.
pub fn render_scene(rng: &mut impl Rng, width: usize, height: usize, count: usize, typical: &[f64]) -> Scene {
    let jitter = Normal::new(0.0, 0.15).unwrap_or_else(|_| unreachable!("0.15 is a valid deviation"));
    let noise = Normal::new(0.0f32, 0.015).unwrap_or_else(|_| unreachable!("0.015 is a valid deviation"));
    let mut centres: Vec<(f32, f32)> = Vec::new();
    let margin = TEMPLATE as f32 / 2.0 + 2.0;
    let mut attempts = 0;
    while centres.len() < count && attempts < 10_000 {
        attempts += 1;
        let c = (
            rng.random_range(margin..width as f32 - margin),
            rng.random_range(margin..height as f32 - margin),
        );
        if centres.iter().all(|o| (o.0 - c.0).hypot(o.1 - c.1) > 56.0) {
            centres.push(c);
        }
    }
    let latents: Vec<Vec<f64>> =
        centres.iter().map(|_| typical.iter().map(|t| t + jitter.sample(rng)).collect()).collect();
    let (p1, p2) = (rng.random_range(0.0..6.0f32), rng.random_range(0.0..6.0f32));
    let mut pixels = Vec::with_capacity(width * height);
    for i in 0..width * height {
        let (x, y) = ((i % width) as f32, (i / width) as f32);
        let bumps =
            0.04 * ((x * 0.09 + p1).sin() * (y * 0.07 + p2).cos() + 0.5 * (x * 0.23 + y * 0.19).sin());
        let mut v = BACKGROUND + bumps;
        for (c, z) in centres.iter().zip(&latents) {
            if (x - c.0).abs() < margin && (y - c.1).abs() < margin {
                if let Some((coverage, shade)) = part_pixel(z, x, y, c.0, c.1) {
                    v += coverage * (shade - v);
                }
            }
        }
        pixels.push((v + noise.sample(rng)).clamp(0.0, 1.0));
    }
    let frame =
        GrayImage::new(width, height, pixels).unwrap_or_else(|_| unreachable!("sizes match by construction"));
    Scene { frame, centres }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn template_is_a_ring_on_background() {
        let mut t = vec![0.0; TEMPLATE * TEMPLATE];
        render_template(&[0.0; 4], &mut t);
        let at = |x: usize, y: usize| t[y * TEMPLATE + x];
        assert!((at(0, 0) - BACKGROUND).abs() < 1e-6, "corner is background");
        assert!((at(32, 32) - BACKGROUND).abs() < 1e-6, "hole shows background");
        assert!(at(32, 18) > 0.4, "metal between hole and rim");
    }

    #[test]
    fn scene_places_separated_parts() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let scene = render_scene(&mut rng, 320, 240, 6, &[0.0; 4]);
        assert_eq!(scene.centres.len(), 6);
        assert_eq!((scene.frame.width(), scene.frame.height()), (320, 240));
    }
}
