//! The styled renderer: a pinhole camera's rays against the parts and the
//! bin floor, lit by a [`Look`]'s lights and room.
//!
//! Per pixel: the first surface along the camera ray (a z-buffer over each
//! part's projected window, the floor behind), its material and relief
//! (chamfers, countersinks and threads on nuts, relief on coins, the
//! floor's texture), then
//! - each light: Lambert plus a GGX highlight with Schlick's Fresnel, its
//!   visibility from 1–4 shadow rays spread over the light's disc, so large
//!   lights cast soft shadows;
//! - the room's dome: 8 sky rays, each occluded by the pile, which gives
//!   contact shadows and darkening inside the pile;
//! - the room in reflection: one mirror ray, which sees another part, the
//!   floor around the bin or the room's panels blurred by the roughness.
//!
//! Ray directions are jittered per pixel from the look's seed; the camera's
//! effects ([`crate::photo`]) then blur, expose, add noise and compress.
//! The same scene always gives the same bytes.

use crate::camera::Camera;
use crate::geometry::Vec3;
use crate::look::{Finish, Look};
use crate::noise::{cell_random, fbm};
use crate::occlusion::{Occluders, Visits};
use crate::parts::{PartClass, RayHit};
use crate::rendered::{Rendered, NO_PART};
use crate::scene::Scene;
use crate::surface::{floor_material, mix, relief, scaled, Material};

/// Sky rays per pixel.
const SKY_RAYS: usize = 8;

/// A small per-pixel random stream (SplitMix64).
struct Jitter(u64);

impl Jitter {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn mul(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

fn cross(a: Vec3, b: Vec3) -> Vec3 {
    Vec3::new(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x)
}

/// Two unit vectors completing `n` to an orthonormal basis.
fn basis(n: Vec3) -> (Vec3, Vec3) {
    let helper = if n.z.abs() < 0.9 { Vec3::new(0.0, 0.0, 1.0) } else { Vec3::new(1.0, 0.0, 0.0) };
    let t = cross(helper, n).normalized();
    (t, cross(n, t))
}

/// A direction within about `radius` radians of unit `centre`, from two
/// uniforms (a square's point folded into the disc, no trigonometry).
fn in_cone(centre: Vec3, radius: f64, a: f64, b: f64) -> Vec3 {
    if radius <= 0.0 {
        return centre;
    }
    let (t1, t2) = basis(centre);
    let (x, y) = (2.0 * a - 1.0, 2.0 * b - 1.0);
    // Shirley–Chiu's concentric map, squared off: keeps the spread uniform enough.
    let scale = radius * x.abs().max(y.abs()) / (x * x + y * y).sqrt().max(1e-12);
    (centre + t1 * (x * scale) + t2 * (y * scale)).normalized()
}

/// Schlick's Fresnel.
fn fresnel(f0: [f64; 3], cos: f64) -> [f64; 3] {
    let k = (1.0 - cos.clamp(0.0, 1.0)).powi(5);
    f0.map(|f| f + (1.0 - f) * k)
}

/// GGX highlight of a light towards `l`, times π (the renderer folds π
/// into irradiance), as outgoing radiance per unit irradiance.
fn ggx(n: Vec3, v: Vec3, l: Vec3, alpha: f64, f0: [f64; 3]) -> [f64; 3] {
    let (nl, nv) = (n.dot(l), n.dot(v));
    if nl <= 0.0 || nv <= 0.0 {
        return [0.0; 3];
    }
    let h = (l + v).normalized();
    let nh = n.dot(h).max(0.0);
    let a2 = alpha * alpha;
    let d = a2 / ((nh * nh * (a2 - 1.0) + 1.0).powi(2)).max(1e-12);
    let k = alpha / 2.0;
    let g = nl / (nl * (1.0 - k) + k) * nv / (nv * (1.0 - k) + k);
    scaled(fresnel(f0, v.dot(h)), d * g / (4.0 * nv))
}

impl crate::look::Room {
    /// Radiance seen towards unit `dir`, blurred over `spread` radians.
    fn radiance(&self, dir: Vec3, spread: f64) -> [f64; 3] {
        if dir.z <= 0.0 {
            return self.ground;
        }
        let mut c = mix(self.horizon, self.zenith, dir.z.sqrt());
        for p in &self.panels {
            // The angle to the panel's centre, from 1 − cos ≈ θ²/2.
            let angle = (2.0 * (1.0 - dir.dot(p.direction)).max(0.0)).sqrt();
            let width = p.radius + spread;
            let edge = (width - angle) / (0.15 * width + 0.01);
            if edge > 0.0 {
                let inside = edge.min(1.0);
                c = add(c, scaled(p.color, inside * (p.radius / width).powi(2)));
            }
        }
        c
    }
}

/// Everything one frame's shading needs.
struct Shader<'a> {
    scene: &'a Scene,
    look: &'a Look,
    occluders: Occluders<'a>,
    /// cos and sin of k golden angles, k < [`SKY_RAYS`]: the sky rays' turns.
    turns: [(f64, f64); SKY_RAYS],
}

impl Shader<'_> {
    /// Outgoing radiance towards the camera from a surface at `point`
    /// (geometric normal `geometric`) with `material`, seen along `view`
    /// (unit, from the camera).
    fn radiance(
        &self,
        point: Vec3,
        geometric: Vec3,
        m: &Material,
        view: Vec3,
        jitter: &mut Jitter,
        visits: &mut Visits,
    ) -> [f64; 3] {
        let v = -view;
        let n = if m.normal.dot(v) > 0.0 { m.normal } else { geometric };
        let origin = point + geometric * 0.02;
        let mut out = [0.0; 3];
        for light in &self.look.lights {
            let nl = n.dot(light.direction);
            if nl <= 0.0 {
                continue;
            }
            let rays = if light.radius < 0.02 { 1 } else { 3 };
            let lit = (0..rays)
                .filter(|_| {
                    let d = in_cone(light.direction, light.radius, jitter.next(), jitter.next());
                    d.dot(geometric) > 0.0 && !self.occluders.blocked(origin, d, visits)
                })
                .count();
            if lit == 0 {
                continue;
            }
            let alpha = (m.roughness * m.roughness + light.radius * light.radius).sqrt().max(0.02);
            let brdf = add(m.albedo, ggx(n, v, light.direction, alpha, m.f0));
            out = add(out, scaled(mul(light.color, brdf), nl * lit as f64 / rays as f64));
        }
        // The room's dome, cosine-weighted about the vertical, occluded by the pile.
        let mut sky = [0.0; 3];
        // Stratified in height, at the golden angle around, the whole set turned per pixel.
        let (spin_s, spin_c) = (std::f64::consts::TAU * jitter.next()).sin_cos();
        for (k, (gc, gs)) in self.turns.iter().enumerate() {
            let u = (k as f64 + jitter.next()) / SKY_RAYS as f64;
            let (cos_t, sin_t) = ((1.0 - u).sqrt(), u.sqrt());
            let (c, s) = (gc * spin_c - gs * spin_s, gs * spin_c + gc * spin_s);
            let d = Vec3::new(sin_t * c, sin_t * s, cos_t);
            let nd = n.dot(d);
            if nd <= 0.0 || d.dot(geometric) <= 0.0 || self.occluders.blocked(origin, d, visits) {
                continue;
            }
            sky = add(sky, scaled(self.look.room.radiance(d, 0.6), nd / cos_t.max(0.15)));
        }
        out = add(out, mul(m.albedo, scaled(sky, 1.0 / SKY_RAYS as f64)));
        // The room (or a neighbour) in reflection.
        let nv = n.dot(v).max(1e-3);
        let mirror = (view - n * (2.0 * view.dot(n))).normalized();
        let spread = m.roughness * 1.2;
        let r = in_cone(mirror, spread * 0.5, jitter.next(), jitter.next());
        let seen = if r.z <= 0.0 || r.dot(geometric) <= 0.0 {
            self.look.room.ground
        } else if self.occluders.blocked(origin, r, visits) {
            // Another part: about as bright as a lit dull metal.
            scaled(self.look.lights.iter().fold([0.0; 3], |a, l| add(a, l.color)), 0.06)
        } else {
            self.look.room.radiance(r, spread)
        };
        add(out, mul(fresnel(m.f0, nv), seen))
    }

    /// The material of part `index` where `hit` found it.
    fn part_material(&self, index: usize, hit: &RayHit) -> Material {
        let part = &self.scene.parts[index];
        let look = self.look;
        let finish: &Finish = match part.kind.class() {
            PartClass::Nut => &look.nut,
            PartClass::Coin => &look.coin,
            PartClass::Washer => &look.washer,
        };
        let seed = look.seed ^ (index as u64).wrapping_mul(0x2545_F491_4F6C_DD1D);
        let vary = |k: i64| 1.0 + finish.variation * (cell_random(index as i64, k, look.seed) - 0.5);
        let p = hit.local;
        let blotch = fbm(p.x / 2.5 + p.z, p.y / 2.5 - p.z, seed, 3, 0.5);
        let grime = 1.0 - 0.45 * finish.grime * blotch.max(0.0);
        let mut albedo = scaled(finish.albedo, vary(1) * grime);
        let roughness = (finish.roughness * vary(2) + 0.25 * finish.grime * blotch.abs()).clamp(0.03, 0.9);
        let f0 = scaled(finish.f0, vary(3).min(1.1) * (0.85 + 0.15 * grime));
        let local_normal = part.pose.unrotate(hit.normal);
        let (relief, shade) = relief(&part.kind, hit, local_normal, look, seed);
        albedo = scaled(albedo, shade);
        Material { albedo, f0, roughness, normal: part.pose.rotate(relief).normalized() }
    }

    /// The floor's material at table point `(x, y)`.
    fn floor_material(&self, x: f64, y: f64) -> Material {
        floor_material(&self.look.floor, x, y)
    }
}

/// Renders a styled `scene` (one with a look) into linear RGB and part
/// ids, before the camera's effects.
pub(crate) fn render_linear(scene: &Scene, look: &Look) -> (Vec<f32>, Vec<u32>) {
    let (w, h) = (scene.config.width, scene.config.height);
    let camera = Camera::Pinhole(look.camera);
    let origin = look.camera.position;
    let dirs: Vec<Vec3> =
        (0..w * h).map(|i| look.camera.direction((i % w) as f64 + 0.5, (i / w) as f64 + 0.5)).collect();
    let mut depth = vec![f64::INFINITY; w * h];
    let mut ids = vec![NO_PART; w * h];
    let mut hits: Vec<Option<RayHit>> = vec![None; w * h];
    for (index, part) in scene.parts.iter().enumerate() {
        let (xs, ys) = camera.sphere_window(part.pose.position, part.kind.bounding_radius(), w, h);
        for py in ys {
            for px in xs.clone() {
                let at = py * w + px;
                if let Some(hit) = part.cast(origin, dirs[at]) {
                    if hit.t < depth[at] {
                        depth[at] = hit.t;
                        ids[at] = index as u32;
                        hits[at] = Some(hit);
                    }
                }
            }
        }
    }
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    let turns = std::array::from_fn(|k| (k as f64 * golden).sin_cos()).map(|(s, c)| (c, s));
    let shader = Shader { scene, look, occluders: Occluders::new(&scene.parts), turns };
    let mut visits = Visits::default();
    let mut linear = vec![0.0f32; w * h * 3];
    for (at, px) in linear.chunks_exact_mut(3).enumerate() {
        let mut jitter = Jitter(look.seed ^ (at as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93));
        let view = dirs[at];
        let colour = match (ids[at], hits[at]) {
            (id, Some(hit)) if id != NO_PART => {
                let m = shader.part_material(id as usize, &hit);
                let point = origin + view * hit.t;
                shader.radiance(point, hit.normal, &m, view, &mut jitter, &mut visits)
            }
            _ if view.z < -1e-9 => {
                let t = -origin.z / view.z;
                let point = origin + view * t;
                let m = shader.floor_material(point.x, point.y);
                shader.radiance(point, Vec3::new(0.0, 0.0, 1.0), &m, view, &mut jitter, &mut visits)
            }
            _ => look.room.horizon,
        };
        for (o, c) in px.iter_mut().zip(colour) {
            *o = c as f32;
        }
    }
    (linear, ids)
}

/// Renders a styled `scene` through its camera's effects.
pub fn render_styled(scene: &Scene, look: &Look) -> Rendered {
    let (linear, ids) = render_linear(scene, look);
    let (w, h) = (scene.config.width, scene.config.height);
    let rgb = crate::photo::develop(&linear, w, h, &look.effects, look.seed);
    Rendered { width: w, height: h, rgb, part_ids: ids }
}
