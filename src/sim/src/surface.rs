//! What the styled renderer's rays meet: each surface's material and
//! relief (chamfers, countersinks and threads on nuts, relief on coins)
//! and the floor families' textures.

use crate::geometry::Vec3;
use crate::look::{Floor, FloorFamily, Look};
use crate::noise::{cell_random, fbm, gradient_noise};
use crate::parts::{PartKind, RayHit, Surface};

/// An RGB colour scaled by `s`.
pub(crate) fn scaled(a: [f64; 3], s: f64) -> [f64; 3] {
    a.map(|v| v * s)
}

/// The colour `t` of the way from `a` to `b`.
pub(crate) fn mix(a: [f64; 3], b: [f64; 3], t: f64) -> [f64; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}

/// A surface point's material, in world coordinates.
pub(crate) struct Material {
    pub albedo: [f64; 3],
    pub f0: [f64; 3],
    pub roughness: f64,
    /// Shading normal (with relief).
    pub normal: Vec3,
}

/// The local shading normal of a part at `hit` (its relief) and a
/// brightness factor for its grooves.
pub(crate) fn relief(kind: &PartKind, hit: &RayHit, normal: Vec3, look: &Look, seed: u64) -> (Vec3, f64) {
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
pub(crate) fn floor_material(f: &Floor, x: f64, y: f64) -> Material {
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
        FloorFamily::Felt => {
            // Matted fibres: fine relief and short streaks in every direction.
            let h = |x: f64, y: f64| fbm(x / sc, y / sc, seed, 3, 0.6) * sc * 0.4;
            let (n, h0) = bumped(&h, f.bump);
            let streaks = gradient_noise(u / 0.15, v / 1.5, seed ^ 29) * 0.5
                + gradient_noise(v / 0.15, u / 1.5, seed ^ 31) * 0.5;
            plain(mix(f.accent, f.color, (0.6 + h0 / sc + 0.2 * streaks).clamp(0.0, 1.0)), n)
        }
        FloorFamily::PaintedSteel => {
            // Enamel over steel, chipped in blotches and scratched along
            // the grain, where the bare steel shows.
            let chip = fbm(x / sc, y / sc, seed, 4, 0.55);
            let scratch = gradient_noise(u / 60.0, v / 0.04, seed ^ 37).abs();
            if chip > 0.42 || scratch < 0.02 {
                Material { albedo: f.accent, f0: [0.5; 3], roughness: 0.35, normal: up }
            } else {
                let orange_peel = |x: f64, y: f64| fbm(x / 0.8, y / 0.8, seed ^ 41, 2, 0.5) * 0.1;
                let (n, _) = bumped(&orange_peel, f.bump);
                plain(scaled(f.color, 1.0 + 0.08 * fbm(x / 40.0, y / 40.0, seed ^ 43, 2, 0.5)), n)
            }
        }
        FloorFamily::Spangle => {
            // Zinc crystals: jittered points, one per cell, each nearest
            // region a crystal of its own shade, gloss and facet tilt,
            // with fine dendrites along its own direction.
            let (gx, gy) = ((x / sc).floor() as i64, (y / sc).floor() as i64);
            let mut nearest = (f64::MAX, 0, 0);
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let (cx, cy) = (gx + dx, gy + dy);
                    let px = (cx as f64 + cell_random(cx, cy, seed)) * sc;
                    let py = (cy as f64 + cell_random(cx, cy, seed ^ 1)) * sc;
                    let d = (x - px).hypot(y - py);
                    if d < nearest.0 {
                        nearest = (d, cx, cy);
                    }
                }
            }
            let (_, cx, cy) = nearest;
            let r = |k: u64| cell_random(cx, cy, seed ^ k);
            let turn = r(2) * std::f64::consts::PI;
            let dendrite = gradient_noise((x * turn.cos() + y * turn.sin()) / 0.4, 0.0, seed ^ 3) * 0.1;
            let facet = Vec3::new((r(4) - 0.5) * f.bump, (r(5) - 0.5) * f.bump, 1.0).normalized();
            Material {
                albedo: scaled(mix(f.color, f.accent, r(6)), 1.0 + dendrite),
                f0: [(f.f0 * (0.7 + 0.5 * r(7))).min(0.95); 3],
                roughness: (f.roughness * (0.6 + 0.8 * r(8))).clamp(0.05, 0.9),
                normal: facet,
            }
        }
        FloorFamily::Concrete => {
            // Cement mottle and sand grains, dark pits of trapped air, and
            // large oil stains `scale_mm` across.
            let h = |x: f64, y: f64| fbm(x / 0.6, y / 0.6, seed, 3, 0.5) * 0.15;
            let (n, _) = bumped(&h, f.bump);
            let mottle = fbm(x / 4.0, y / 4.0, seed ^ 5, 3, 0.5);
            let (gx, gy) = ((x / 1.5).floor() as i64, (y / 1.5).floor() as i64);
            let grain = cell_random(gx, gy, seed ^ 7) - 0.5;
            let pit = {
                let (px, py) = ((gx as f64 + 0.5) * 1.5, (gy as f64 + 0.5) * 1.5);
                cell_random(gx, gy, seed ^ 11) < 0.08
                    && (x - px).hypot(y - py) < 0.3 + 0.4 * cell_random(gx, gy, seed ^ 13)
            };
            let stain = ((fbm(x / sc, y / sc, seed ^ 17, 3, 0.5) - 0.2) / 0.25).clamp(0.0, 1.0);
            let albedo = scaled(f.color, 1.0 + 0.25 * mottle + 0.15 * grain);
            let albedo = if pit { f.accent } else { mix(albedo, f.accent, 0.7 * stain) };
            // Oil is glossier than the bare cement.
            let roughness = f.roughness - 0.45 * stain;
            Material { albedo, f0: [f.f0 + 0.02 * stain; 3], roughness, normal: n }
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
