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
use crate::look::{Finish, Floor, FloorFamily, Look};
use crate::noise::{cell_random, fbm, gradient_noise};
use crate::occlusion::{Occluders, Visits};
use crate::parts::{PartClass, PartKind, RayHit, Surface};
use crate::render::{Rendered, NO_PART};
use crate::scene::Scene;

/// Sky rays per pixel.
const SKY_RAYS: usize = 8;

/// A surface point's material, in world coordinates.
struct Material {
    albedo: [f64; 3],
    f0: [f64; 3],
    roughness: f64,
    /// Shading normal (with relief).
    normal: Vec3,
}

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

fn scaled(a: [f64; 3], s: f64) -> [f64; 3] {
    a.map(|v| v * s)
}

fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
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

/// The local shading normal of a part at `hit` (its relief) and a
/// brightness factor for its grooves.
fn relief(kind: &PartKind, hit: &RayHit, normal: Vec3, look: &Look, seed: u64) -> (Vec3, f64) {
    let p = hit.local;
    let r = p.x.hypot(p.y).max(1e-9);
    let radial = Vec3::new(p.x / r, p.y / r, 0.0);
    let up = Vec3::new(0.0, 0.0, if p.z >= 0.0 { 1.0 } else { -1.0 });
    let d = look.detail;
    match (*kind, hit.surface) {
        (PartKind::HexNut { across_flats, hole, .. }, Surface::Face) => {
            if r > d.chamfer_start * across_flats / 2.0 {
                (up * 0.866 + radial * 0.5, 0.95)
            } else if r < hole / 2.0 + d.countersink_mm {
                (up * 0.707 - radial * 0.707, 0.8)
            } else {
                let ring = (std::f64::consts::TAU * r / 0.22).sin() * 0.06 * d.turning_marks;
                (up + radial * ring, 1.0)
            }
        }
        (PartKind::HexNut { .. } | PartKind::Washer { .. }, Surface::HoleWall) => {
            let theta = p.y.atan2(p.x);
            let thread =
                (std::f64::consts::TAU * (p.z / d.thread_pitch_mm + theta / std::f64::consts::TAU)).sin();
            let is_nut = matches!(kind, PartKind::HexNut { .. });
            let depth = if is_nut { 0.6 } else { 0.0 };
            (
                -radial + Vec3::new(0.0, 0.0, 1.0) * (depth * thread),
                if is_nut { 0.7 + 0.15 * thread } else { 0.8 },
            )
        }
        (PartKind::Coin { diameter, .. }, Surface::Face) => {
            let height = |x: f64, y: f64| coin_relief(x, y, diameter / 2.0, seed);
            let e = 0.05;
            let gx = (height(p.x + e, p.y) - height(p.x - e, p.y)) / (2.0 * e);
            let gy = (height(p.x, p.y + e) - height(p.x, p.y - e)) / (2.0 * e);
            (up + Vec3::new(-gx, -gy, 0.0) * up.z, 1.0)
        }
        (PartKind::Washer { .. }, Surface::Face) => {
            let ring = (std::f64::consts::TAU * r / 0.3).sin() * 0.04 * d.turning_marks;
            (up + radial * ring, 1.0)
        }
        (_, Surface::Side) => {
            let streak = gradient_noise(p.z * 3.0, p.x.atan2(p.y) * 9.0, seed) * 0.08;
            (normal + Vec3::new(0.0, 0.0, streak), 0.9)
        }
        _ => (normal, 1.0),
    }
}

/// Height of a coin's relief (mm) at local `(x, y)`: a raised rim, a ring
/// of lettering and a central motif.
fn coin_relief(x: f64, y: f64, radius: f64, seed: u64) -> f64 {
    let r = x.hypot(y);
    let theta = y.atan2(x);
    let smooth = |e0: f64, e1: f64, v: f64| ((v - e0) / (e1 - e0)).clamp(0.0, 1.0);
    let rim = 0.12 * smooth(radius - 1.6, radius - 1.2, r);
    let band = smooth(radius - 5.0, radius - 4.4, r) * (1.0 - smooth(radius - 2.4, radius - 1.8, r));
    let letters = 0.08 * band * (gradient_noise(theta * 14.0, r * 1.7, seed) > 0.1) as u8 as f64;
    let motif = 0.1
        * (1.0 - smooth(radius * 0.3, radius * 0.55, r))
        * ((theta * 5.0).cos() * (r * 1.3).sin()).max(0.0);
    rim + letters + motif
}

/// The floor's material at table point `(x, y)` mm.
fn floor_material(f: &Floor, x: f64, y: f64) -> Material {
    let (s, c) = f.angle.sin_cos();
    // Table millimetres to the floor's grain axes.
    let along = |x: f64, y: f64| (x * c + y * s, -x * s + y * c);
    let (u, v) = along(x, y);
    let seed = f.seed;
    let sc = f.scale_mm;
    let up = Vec3::new(0.0, 0.0, 1.0);
    let bumped = |h: &dyn Fn(f64, f64) -> f64, strength: f64| {
        let e = sc * 0.15;
        let h0 = h(x, y);
        let gx = (h(x + e, y) - h0) / e;
        let gy = (h(x, y + e) - h0) / e;
        (Vec3::new(-gx * strength, -gy * strength, 1.0).normalized(), h0)
    };
    let plain =
        |albedo: [f64; 3], normal: Vec3| Material { albedo, f0: [f.f0; 3], roughness: f.roughness, normal };
    match f.family {
        FloorFamily::Foam => {
            let h = |x: f64, y: f64| fbm(x / sc, y / sc, seed, 4, 0.55) * sc * 0.5;
            let (n, h0) = bumped(&h, f.bump);
            plain(mix(f.accent, f.color, (0.5 + h0 / sc).clamp(0.0, 1.0)), n)
        }
        FloorFamily::Cardboard => {
            let mottle = fbm(x / (sc * 4.0), y / (sc * 4.0), seed, 3, 0.5);
            let fibres = gradient_noise(u / 0.25, v / 6.0, seed ^ 7) * 0.5
                + gradient_noise(u / 0.12, v / 2.0, seed ^ 9) * 0.3;
            let ridge = (std::f64::consts::TAU * v / sc).sin();
            let n = (up + Vec3::new(-s, c, 0.0) * (ridge * f.bump)).normalized();
            let t = (0.5 + 0.45 * mottle + 0.15 * fibres).clamp(0.0, 1.0);
            plain(mix(f.accent, f.color, t), n)
        }
        FloorFamily::SteelTray => {
            let brushed = gradient_noise(u / 25.0, v / 0.08, seed) * 0.6
                + gradient_noise(u / 6.0, v / 0.03, seed ^ 3) * 0.4;
            let wear = fbm(x / 30.0, y / 30.0, seed ^ 5, 3, 0.5);
            let n = (up + Vec3::new(-s, c, 0.0) * (brushed * f.bump)).normalized();
            Material {
                albedo: scaled(f.color, 1.0 + 0.25 * wear),
                f0: [f.f0 * (1.0 + 0.1 * brushed); 3],
                roughness: (f.roughness * (1.0 + 0.4 * wear)).clamp(0.05, 0.9),
                normal: n,
            }
        }
        FloorFamily::Wood => {
            let d = v + 3.0 * fbm(u / 40.0, v / 40.0, seed, 3, 0.5) * sc;
            let ring = 0.5 + 0.5 * (std::f64::consts::TAU * d / sc).sin();
            let fibre = gradient_noise(u / 8.0, v / 0.15, seed ^ 11) * 0.15;
            let n = (up + Vec3::new(-s, c, 0.0) * (fibre * f.bump * 5.0)).normalized();
            plain(mix(f.color, f.accent, (ring.powi(3) + fibre).clamp(0.0, 1.0)), n)
        }
        FloorFamily::PlasticBin => {
            let h = |x: f64, y: f64| fbm(x / sc, y / sc, seed, 3, 0.5) * sc * 0.3;
            let (n, _) = bumped(&h, f.bump);
            let mottle = fbm(x / 40.0, y / 40.0, seed ^ 13, 2, 0.5);
            plain(mix(f.accent, f.color, (0.6 + 0.4 * mottle).clamp(0.0, 1.0)), n)
        }
        FloorFamily::PerforatedSteel => {
            // Holes of 45 % of the pitch on a staggered lattice.
            let pitch = sc;
            let row = (v / (pitch * 0.866)).round();
            let offset = if (row as i64).rem_euclid(2) == 1 { pitch / 2.0 } else { 0.0 };
            let col = ((u - offset) / pitch).round();
            let (hu, hv) = (col * pitch + offset, row * pitch * 0.866);
            let dist = (u - hu).hypot(v - hv);
            let brushed = gradient_noise(u / 20.0, v / 0.1, seed) * 0.5;
            if dist < pitch * 0.225 {
                Material { albedo: f.accent, f0: [0.02; 3], roughness: 0.9, normal: up }
            } else {
                let rim = if dist < pitch * 0.26 { 0.6 } else { 0.0 };
                let n = Vec3::new((u - hu) / dist.max(1e-6) * rim, (v - hv) / dist.max(1e-6) * rim, 1.0);
                Material {
                    albedo: scaled(f.color, 1.0 + 0.2 * brushed),
                    f0: [f.f0; 3],
                    roughness: f.roughness,
                    normal: n.normalized(),
                }
            }
        }
        FloorFamily::Terrazzo => {
            // Chips: jittered points, one per cell, of random size and shade.
            let (gx, gy) = ((x / sc).floor() as i64, (y / sc).floor() as i64);
            let mut chip: Option<f64> = None;
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (cx, cy) = (gx + dx, gy + dy);
                    let px = (cx as f64 + cell_random(cx, cy, seed)) * sc;
                    let py = (cy as f64 + cell_random(cx, cy, seed ^ 1)) * sc;
                    let radius = sc * (0.15 + 0.35 * cell_random(cx, cy, seed ^ 2));
                    if (x - px).hypot(y - py) < radius {
                        chip = Some(cell_random(cx, cy, seed ^ 3));
                    }
                }
            }
            let albedo = match chip {
                Some(shade) => scaled(f.accent, 0.4 + 1.2 * shade),
                None => scaled(f.color, 1.0 + 0.15 * fbm(x / 5.0, y / 5.0, seed ^ 4, 2, 0.5)),
            };
            plain(albedo, up)
        }
        FloorFamily::TreadPlate => {
            // Raised lozenges on a square lattice, alternately turned ±45°.
            let h = |x: f64, y: f64| {
                let (u, v) = along(x, y);
                let (i, j) = ((u / sc).floor(), (v / sc).floor());
                let (du, dv) = (u - (i + 0.5) * sc, v - (j + 0.5) * sc);
                let turn = if (i + j).rem_euclid(2.0) < 1.0 { 1.0 } else { -1.0 };
                let (a, b) = (
                    (du + turn * dv) / std::f64::consts::SQRT_2,
                    (dv - turn * du) / std::f64::consts::SQRT_2,
                );
                let r = (a / (0.36 * sc)).powi(2) + (b / (0.07 * sc)).powi(2);
                0.08 * sc * (1.0 - r).max(0.0).sqrt()
            };
            let (n, _) = bumped(&h, f.bump);
            let brushed = gradient_noise(u / 30.0, v / 0.1, seed) * 0.4;
            let wear = fbm(x / 25.0, y / 25.0, seed ^ 5, 3, 0.5);
            Material {
                albedo: scaled(f.color, 1.0 + 0.15 * brushed + 0.2 * wear),
                f0: [f.f0 * (1.0 + 0.08 * brushed); 3],
                roughness: (f.roughness * (1.0 + 0.5 * wear)).clamp(0.05, 0.9),
                normal: n,
            }
        }
        FloorFamily::RubberStuds => {
            // Round studs, 45 % of the pitch across, on a square lattice.
            let h = |x: f64, y: f64| {
                let (u, v) = along(x, y);
                let (du, dv) = (u - (u / sc).round() * sc, v - (v / sc).round() * sc);
                let r = du.hypot(dv) / (0.225 * sc);
                0.1 * sc * (1.0 - r * r).max(0.0).sqrt().min(0.6)
            };
            let (n, h0) = bumped(&h, f.bump);
            let dust = fbm(x / 12.0, y / 12.0, seed ^ 19, 3, 0.5);
            let albedo = mix(f.color, f.accent, (h0 / (0.06 * sc)).clamp(0.0, 1.0));
            plain(scaled(albedo, 1.0 + 0.25 * dust), n)
        }
        FloorFamily::WovenBelt => {
            // A plain weave: warp and weft threads alternately over and under.
            let h = |x: f64, y: f64| {
                let (u, v) = along(x, y);
                let (i, j) = ((u / sc).floor(), (v / sc).floor());
                let (fu, fv) = (u / sc - i, v / sc - j);
                let over_warp = (i + j).rem_euclid(2.0) < 1.0;
                let thread = |t: f64| (std::f64::consts::PI * t).sin();
                0.15 * sc * if over_warp { thread(fu) } else { thread(fv) }
            };
            let (n, h0) = bumped(&h, f.bump);
            let fibre = gradient_noise(u / 0.3, v / 0.3, seed ^ 23) * 0.1;
            plain(mix(f.accent, f.color, (h0 / (0.15 * sc) + fibre).clamp(0.0, 1.0)), n)
        }
        FloorFamily::CuttingMat => {
            // Thin printed lines every 10 mm, bold ones every 50 mm, over
            // the mat's faint knife scores and mottle.
            let line = |t: f64, pitch: f64, width: f64| -> f64 {
                let d = (t - (t / pitch).round() * pitch).abs();
                1.0 - ((d - width * 0.5) / 0.15).clamp(0.0, 1.0)
            };
            let ink = line(u, sc, 0.25).max(line(v, sc, 0.25)).max(line(u, sc * 5.0, 0.7)).max(line(
                v,
                sc * 5.0,
                0.7,
            ));
            let scores = gradient_noise(u / 40.0, v / 0.05, seed ^ 17).abs() * 0.15;
            let h = |x: f64, y: f64| fbm(x / 1.5, y / 1.5, seed, 2, 0.5) * 0.2;
            let (n, _) = bumped(&h, f.bump);
            let base = scaled(f.color, 1.0 + 0.1 * fbm(x / 30.0, y / 30.0, seed ^ 3, 2, 0.5) - scores);
            plain(mix(base, f.accent, ink), n)
        }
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
