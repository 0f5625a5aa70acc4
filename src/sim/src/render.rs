//! Rendering a scene: an orthographic camera looking straight down, a
//! z-buffer with the id of the part seen at every pixel, Lambert plus
//! Blinn–Phong shading from the main light (and the extra coloured one),
//! slight blur and sensor noise. 8-bit RGB out.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::geometry::Vec3;
use crate::parts::{Hit, PartClass, PartKind, Surface};
use crate::scene::Scene;

pub use crate::rendered::{Rendered, NO_PART};

/// Standard deviation of the sensor noise, in 8-bit levels.
const NOISE_LEVELS: f64 = 2.0;

/// How a surface reflects light.
struct Material {
    albedo: f64,
    specular: f64,
    shininess: f64,
}

fn material(class: PartClass) -> Material {
    match class {
        PartClass::Nut => Material { albedo: 0.52, specular: 0.42, shininess: 18.0 },
        PartClass::Coin => Material { albedo: 0.58, specular: 0.5, shininess: 12.0 },
        PartClass::Washer => Material { albedo: 0.46, specular: 0.7, shininess: 30.0 },
    }
}

/// Surface detail that changes brightness: chamfers, the hole's edge, a
/// coin's raised rim and relief.
fn detail(kind: &PartKind, hit: &Hit) -> f64 {
    let r = hit.local.x.hypot(hit.local.y);
    match (*kind, hit.surface) {
        (PartKind::HexNut { across_flats, hole, .. }, Surface::Face) => {
            let chamfer = if r > across_flats / 2.0 * 1.02 { 0.72 } else { 1.0 };
            let edge = if r < hole / 2.0 + 0.5 { 0.65 } else { 1.0 };
            chamfer * edge
        }
        (PartKind::Coin { diameter, .. }, Surface::Face) => {
            let angle = hit.local.y.atan2(hit.local.x);
            let rim = if r > diameter / 2.0 - 1.2 { 1.15 } else { 1.0 };
            rim * (0.9 + 0.1 * (r * 2.3).sin() * (angle * 6.0).cos())
        }
        (_, Surface::HoleWall) => 0.45,
        _ => 1.0,
    }
}

/// Main light: a white overhead source, slightly off-axis (the paper's
/// 1200 lux ring is approximated by one strong light plus ambient).
fn main_light() -> Vec3 {
    Vec3::new(-0.35, -0.45, 1.0).normalized()
}

fn shade(normal: Vec3, light: Vec3, m: &Material) -> (f64, f64) {
    let view = Vec3::new(0.0, 0.0, 1.0);
    let half = (light + view).normalized();
    let diffuse = normal.dot(light).max(0.0) * m.albedo;
    let specular = m.specular * normal.dot(half).max(0.0).powf(m.shininess);
    (diffuse, specular)
}

/// Height of the sponge on the pixel grid, from the scene's bump phases:
/// `0.6 sin(0.9x + p0) cos(0.8y + p1) + 0.4 sin(2.1x + 1.7y + p2) cos(2.6y + p3)`
/// (x, y in mm), evaluated through per-column and per-row tables.
fn sponge_heights(phase: &[f64; 4], w: usize, h: usize, ppm: f64) -> Vec<f64> {
    let mm = |i: usize| (i as f64 + 0.5) / ppm;
    let sx: Vec<f64> = (0..w).map(|x| (mm(x) * 0.9 + phase[0]).sin()).collect();
    let (s2, c2): (Vec<f64>, Vec<f64>) = (0..w).map(|x| (mm(x) * 2.1).sin_cos()).unzip();
    (0..h)
        .flat_map(|y| {
            let cy = (mm(y) * 0.8 + phase[1]).cos();
            let (sy, cyy) = (mm(y) * 1.7 + phase[2]).sin_cos();
            let c3 = (mm(y) * 2.6 + phase[3]).cos();
            let (sx, s2, c2) = (&sx, &s2, &c2);
            // sin(a + b) = sin a cos b + cos a sin b.
            (0..w).map(move |x| 0.6 * sx[x] * cy + 0.4 * (s2[x] * cyy + c2[x] * sy) * c3)
        })
        .collect()
}

/// The lit sponge at every pixel: heights on the pixel grid, normals from
/// their differences (one bump evaluation per pixel).
fn background(scene: &Scene) -> Vec<[f64; 3]> {
    let (w, h) = (scene.config.width, scene.config.height);
    let ppm = scene.config.pixels_per_mm();
    let p = &scene.background_phase;
    let heights = sponge_heights(p, w, h, ppm);
    let extra = scene.extra_light.map(|l| (l.direction.normalized(), l.color));
    (0..w * h)
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let (l, r) = (heights[y * w + x.saturating_sub(1)], heights[y * w + (x + 1).min(w - 1)]);
            let (u, d) = (heights[y.saturating_sub(1) * w + x], heights[(y + 1).min(h - 1) * w + x]);
            let (gx, gy) = ((r - l) * ppm / 2.0, (d - u) * ppm / 2.0);
            let normal = Vec3::new(-gx * 0.6, -gy * 0.6, 1.0).normalized();
            let v = 0.05 + 0.09 * normal.dot(main_light()).max(0.0);
            let lit =
                extra.map_or([0.0; 3], |(dir, color)| color.map(|c| c * normal.dot(dir).max(0.0) * 0.25));
            [v + lit[0], v + lit[1], v + lit[2]]
        })
        .collect()
}

/// Renders `scene`: the same scene always gives the same bytes. A styled
/// scene goes through its camera ([`crate::shade`]).
pub fn render(scene: &Scene) -> Rendered {
    if let Some(look) = &scene.look {
        return crate::shade::render_styled(scene, look);
    }
    let (w, h) = (scene.config.width, scene.config.height);
    let ppm = scene.config.pixels_per_mm();
    let mut height = vec![f64::NEG_INFINITY; w * h];
    let mut ids = vec![NO_PART; w * h];
    // The hit seen at each pixel, as an index into `hits` (only part pixels).
    let mut hit_at = vec![u32::MAX; w * h];
    let mut hits: Vec<Hit> = Vec::new();
    for (index, part) in scene.parts.iter().enumerate() {
        let (xs, ys) = part.pixel_window(ppm, w, h);
        for py in ys {
            for px in xs.clone() {
                let (xm, ym) = ((px as f64 + 0.5) / ppm, (py as f64 + 0.5) / ppm);
                if let Some(hit) = part.hit_from_above(xm, ym) {
                    let at = py * w + px;
                    if hit.z > height[at] {
                        height[at] = hit.z;
                        ids[at] = index as u32;
                        hit_at[at] = hits.len() as u32;
                        hits.push(hit);
                    }
                }
            }
        }
    }
    let sponge_colours = background(scene);
    let mut linear = vec![0.0f64; w * h * 3];
    for (at, px) in linear.chunks_exact_mut(3).enumerate() {
        let colour = match (ids[at], hits.get(hit_at[at] as usize)) {
            (id, Some(&hit)) if id != NO_PART => {
                let kind = scene.parts[id as usize].kind;
                let m = material(kind.class());
                let (d, s) = shade(hit.normal, main_light(), &m);
                let base = (0.06 + d + s) * detail(&kind, &hit);
                let extra = scene.extra_light.map_or([0.0; 3], |l| {
                    let (d2, s2) = shade(hit.normal, l.direction.normalized(), &m);
                    l.color.map(|c| c * (d2 + s2))
                });
                [base + extra[0], base + extra[1], base + extra[2]]
            }
            _ => sponge_colours[at],
        };
        px.copy_from_slice(&colour);
    }
    let blurred = blur(&linear, w, h);
    let mut rng = ChaCha8Rng::seed_from_u64(scene.config.seed ^ 0x5e45_0e15_e000_0001);
    let noise = Normal::new(0.0, NOISE_LEVELS).unwrap_or_else(|_| unreachable!("a positive deviation"));
    let rgb = blurred
        .iter()
        .map(|&v| (f64::from(v) * 255.0 + noise.sample(&mut rng)).round().clamp(0.0, 255.0) as u8)
        .collect();
    Rendered { width: w, height: h, rgb, part_ids: ids }
}

/// A separable `[1, 2, 1] / 4` blur of interleaved RGB: the lens's softness.
fn blur(src: &[f64], w: usize, h: usize) -> Vec<f32> {
    let stride = w * 3;
    let mut tmp = vec![0.0f32; src.len()];
    for (out, row) in tmp.chunks_exact_mut(stride).zip(src.chunks_exact(stride)) {
        for x in 0..w {
            let (l, r) = (x.saturating_sub(1), (x + 1).min(w - 1));
            for c in 0..3 {
                out[x * 3 + c] = ((row[l * 3 + c] + 2.0 * row[x * 3 + c] + row[r * 3 + c]) / 4.0) as f32;
            }
        }
    }
    let mut out = vec![0.0f32; src.len()];
    for y in 0..h {
        let (up, down) = (y.saturating_sub(1), (y + 1).min(h - 1));
        let (u, m, d) =
            (&tmp[up * stride..][..stride], &tmp[y * stride..][..stride], &tmp[down * stride..][..stride]);
        for (i, o) in out[y * stride..(y + 1) * stride].iter_mut().enumerate() {
            *o = (u[i] + 2.0 * m[i] + d[i]) / 4.0;
        }
    }
    out
}
