//! The draws behind [`Look::draw`]: each part of a look from the scene's
//! random stream, the training style's ranges and the held-out style's.

use rand::Rng;

use super::*;
use crate::camera::{Pinhole, ZED2I_HD1080_FOCAL_PX};
use crate::geometry::Vec3;

use super::draws::{grey, log_uniform, scale, tinted};
use super::floors::draw_floor;

impl Look {
    /// Draws a look of `style` for a `width × height` frame. The bin (where
    /// parts lie) is the table the frame sees, [`Look::bin_mm`].
    /// `Style::Paper` has no look; it is drawn as the training style.
    pub fn draw(style: Style, width: usize, height: usize, rng: &mut impl Rng) -> Look {
        let held_out = style == Style::HeldOut;
        let fifth = style == Style::HeldOutFifth;
        let (camera, bin_mm) = draw_camera(held_out || fifth, width, height, rng);
        let lights = if held_out {
            dome_light(rng)
        } else if fifth {
            fluorescent_tubes(rng)
        } else {
            match rng.random_range(0..20) {
                0..=4 => ring_light(rng),
                5..=7 => led_panels(rng),
                _ => draw_lights(rng),
            }
        };
        let room = draw_room(held_out, rng);
        let floor = draw_floor(style, rng);
        let nut = if held_out {
            polished_stainless(rng)
        } else if fifth {
            bead_blasted(rng)
        } else {
            nut_finish(rng)
        };
        let coin = match rng.random_range(0..3) {
            0 => Finish { albedo: tinted(rng, 0.35, 0.03), f0: tinted(rng, 0.65, 0.03), ..steel(rng) },
            1 => Finish { albedo: [0.35, 0.22, 0.08], f0: [0.85, 0.62, 0.3], ..steel(rng) },
            _ => Finish { albedo: [0.3, 0.12, 0.07], f0: [0.9, 0.5, 0.35], ..steel(rng) },
        };
        let washer = steel(rng);
        let detail = NutDetail {
            chamfer_start: rng.random_range(0.88..0.99),
            countersink_mm: rng.random_range(0.2..0.9),
            thread_pitch_mm: rng.random_range(1.0..1.5),
            turning_marks: rng.random_range(0.0..1.0),
        };
        let effects = if fifth { cheap_camera(rng) } else { draw_effects(held_out, rng) };
        Look {
            style,
            camera,
            bin_mm,
            lights,
            room,
            floor,
            nut,
            coin,
            washer,
            detail,
            effects,
            seed: rng.random(),
        }
    }
}

/// The camera: 280–400 mm above the table, tilted up to 6°, the ZED 2i's
/// focal length at HD1080 ±7 %, the frame a crop of the sensor whose
/// principal point lies up to 160 px off its centre. Returns it with the
/// bin it sees: the table rectangle inside the frame's footprint, moved to
/// start at the world origin.
fn draw_camera(held_out: bool, width: usize, height: usize, rng: &mut impl Rng) -> (Pinhole, (f64, f64)) {
    let height_mm = rng.random_range(280.0..400.0);
    let focal = ZED2I_HD1080_FOCAL_PX * rng.random_range(0.93..1.07) * width as f64 / 640.0;
    let off = 160.0 * width as f64 / 640.0;
    let principal = (
        width as f64 / 2.0 + rng.random_range(-off..off),
        height as f64 / 2.0 + rng.random_range(-off * 0.75..off * 0.75),
    );
    let tilt = rng.random_range(0.0..6f64.to_radians());
    let tilt_axis = rng.random_range(0.0..std::f64::consts::TAU);
    let mut camera = Pinhole::looking_down(Vec3::new(0.0, 0.0, height_mm), focal, principal, tilt, tilt_axis);
    camera.fy = camera.fx * rng.random_range(0.995..1.005);
    match rng.random_range(0..20) {
        _ if held_out => camera.k1 = rng.random_range(-0.06..0.03),
        0..=6 => {
            camera.k1 = rng.random_range(-0.3..-0.06);
            camera.k2 = rng.random_range(0.0..0.08);
        }
        // Pincushion, as a telephoto-ish lens shows.
        7..=9 => camera.k1 = rng.random_range(0.03..0.12),
        _ => camera.k1 = rng.random_range(-0.06..0.03),
    }
    let (w, h) = (width as f64, height as f64);
    let seen = |u: f64, v: f64| camera.on_plane(u, v, 0.0).unwrap_or_default();
    // The frame's edges, sampled finely (a distorted footprint's edges curve).
    let along = |k: usize| k as f64 / 32.0;
    let edge = |f: &dyn Fn(f64) -> Vec3| (0..=32).map(|k| f(along(k))).collect::<Vec<_>>();
    let x0 = edge(&|t| seen(0.0, t * h)).iter().map(|p| p.x).fold(f64::MIN, f64::max);
    let x1 = edge(&|t| seen(w, t * h)).iter().map(|p| p.x).fold(f64::MAX, f64::min);
    let y0 = edge(&|t| seen(t * w, 0.0)).iter().map(|p| p.y).fold(f64::MIN, f64::max);
    let y1 = edge(&|t| seen(t * w, h)).iter().map(|p| p.y).fold(f64::MAX, f64::min);
    camera.position = camera.position - Vec3::new(x0, y0, 0.0);
    (camera, ((x1 - x0).max(1.0), (y1 - y0).max(1.0)))
}

/// 1–4 lights: the first the strongest; elevations 10–88° (a fifth of
/// them raking, below 25°), sizes from a bare bulb to a softbox, 2700–7500 K.
fn draw_lights(rng: &mut impl Rng) -> Vec<Light> {
    let count = rng.random_range(1..=4);
    (0..count)
        .map(|i| {
            let elevation = if rng.random_bool(0.2) {
                rng.random_range(10f64.to_radians()..25f64.to_radians())
            } else {
                rng.random_range(25f64.to_radians()..88f64.to_radians())
            };
            let strength = if i == 0 { rng.random_range(0.7..2.4) } else { rng.random_range(0.15..0.9) };
            let kelvin = rng.random_range(2700.0..7500.0);
            let tint = tinted(rng, 1.0, 0.04);
            let color = color_temperature(kelvin);
            Light {
                direction: from_angles(elevation, rng.random_range(0.0..std::f64::consts::TAU)),
                radius: log_uniform(rng, 0.004, 0.3),
                color: [0, 1, 2].map(|c| color[c] * tint[c] * strength),
            }
        })
        .collect()
}

/// A ring of 6–16 small lamps around the lens (6–20° off the optical
/// axis), tinted anywhere from warm to fluorescent green.
fn ring_light(rng: &mut impl Rng) -> Vec<Light> {
    let lamps = rng.random_range(6..=16);
    let elevation = rng.random_range(70f64.to_radians()..84f64.to_radians());
    let strength = rng.random_range(0.8..1.8) / f64::from(lamps);
    let white = color_temperature(rng.random_range(3500.0..7000.0));
    let green = rng.random_range(0.0..0.12);
    let tint = [white[0] * (1.0 - green), white[1] * (1.0 + green), white[2] * (1.0 - green)];
    let phase = rng.random_range(0.0..std::f64::consts::TAU);
    (0..lamps)
        .map(|k| Light {
            direction: from_angles(
                elevation,
                phase + f64::from(k) * std::f64::consts::TAU / f64::from(lamps),
            ),
            radius: rng.random_range(0.005..0.03),
            color: tint.map(|c| c * strength),
        })
        .collect()
}

/// Two diffuse panels of machine-vision LEDs, both of one saturated
/// colour (red, green or blue), 40–80° up on either side (the third
/// held-out family's light, in the training style since).
fn led_panels(rng: &mut impl Rng) -> Vec<Light> {
    let colour = [[1.0, 0.03, 0.01], [0.03, 1.0, 0.04], [0.02, 0.12, 1.0]][rng.random_range(0..3)];
    let azimuth = rng.random_range(0.0..std::f64::consts::TAU);
    (0..2)
        .map(|k| Light {
            direction: from_angles(
                rng.random_range(40f64.to_radians()..80f64.to_radians()),
                azimuth + f64::from(k) * std::f64::consts::PI,
            ),
            radius: rng.random_range(0.08..0.25),
            color: colour.map(|c| c * rng.random_range(0.8..1.4)),
        })
        .collect()
}

/// The held-out light: a machine-vision dome, as five to seven large,
/// soft, white lamps (each 23–34° in radius) around and above the bin,
/// 35–90° up, nearly shadowless.
fn dome_light(rng: &mut impl Rng) -> Vec<Light> {
    let lamps = rng.random_range(5..=7);
    let white = color_temperature(rng.random_range(5000.0..6500.0));
    let strength = rng.random_range(0.8..1.3) / f64::from(lamps);
    let phase = rng.random_range(0.0..std::f64::consts::TAU);
    (0..lamps)
        .map(|k| Light {
            direction: if k == 0 {
                from_angles(rng.random_range(80f64.to_radians()..90f64.to_radians()), phase)
            } else {
                from_angles(
                    rng.random_range(35f64.to_radians()..60f64.to_radians()),
                    phase + f64::from(k) * std::f64::consts::TAU / f64::from(lamps - 1),
                )
            },
            radius: rng.random_range(0.4..0.6),
            color: white.map(|c| c * strength),
        })
        .collect()
}

/// The fifth held-out family's light: two or three overhead fluorescent
/// tubes, each a row of five small lamps 4° apart, 50–85° up, cool white
/// with the green cast of fluorescent phosphors.
fn fluorescent_tubes(rng: &mut impl Rng) -> Vec<Light> {
    let tubes = rng.random_range(2..=3);
    let white = color_temperature(rng.random_range(3800.0..4600.0));
    let green = rng.random_range(0.06..0.15);
    let tint = [white[0] * (1.0 - green), white[1] * (1.0 + green), white[2] * (1.0 - green)];
    let strength = rng.random_range(0.9..1.6) / f64::from(tubes * 5);
    let along = rng.random_range(0.0..std::f64::consts::TAU);
    let axis = Vec3::new(along.cos(), along.sin(), 0.0);
    let mut lamps = Vec::new();
    for _ in 0..tubes {
        let centre = from_angles(
            rng.random_range(50f64.to_radians()..85f64.to_radians()),
            rng.random_range(0.0..std::f64::consts::TAU),
        );
        let radius = rng.random_range(0.03..0.06);
        for k in -2..=2 {
            lamps.push(Light {
                direction: (centre + axis * (f64::from(k) * 4f64.to_radians())).normalized(),
                radius,
                color: tint.map(|c| c * strength),
            });
        }
    }
    lamps
}

fn draw_room(held_out: bool, rng: &mut impl Rng) -> Room {
    let warmth = color_temperature(rng.random_range(3000.0..8000.0));
    // The held-out dome's inside is bright all round, and the polished
    // nuts mirror it.
    let level = if held_out { rng.random_range(0.25..0.45) } else { log_uniform(rng, 0.03, 0.35) };
    let panels = if held_out { rng.random_range(6..=10) } else { rng.random_range(0..=4) };
    Room {
        zenith: scale(warmth, level),
        horizon: scale(warmth, level * rng.random_range(0.3..0.9)),
        ground: scale(warmth, level * rng.random_range(0.1..0.5)),
        panels: (0..panels)
            .map(|_| Panel {
                direction: from_angles(
                    rng.random_range(30f64.to_radians()..90f64.to_radians()),
                    rng.random_range(0.0..std::f64::consts::TAU),
                ),
                radius: rng.random_range(0.08..0.45),
                color: scale(color_temperature(rng.random_range(3500.0..7000.0)), log_uniform(rng, 0.3, 3.0)),
            })
            .collect(),
    }
}

/// A nut's finish in the training style: three in seven bright or dull
/// steel and zinc, a seventh each yellow zinc, blue-passivated zinc, black
/// oxide and matte hot-dip galvanised.
fn nut_finish(rng: &mut impl Rng) -> Finish {
    match rng.random_range(0..7) {
        0 => yellow_zinc(rng),
        1 => Finish { f0: [0.5, 0.58, 0.72].map(|c| c * rng.random_range(0.8..1.1)), ..steel(rng) },
        2 => black_oxide(rng),
        3 => galvanised(rng),
        _ => steel(rng),
    }
}

/// Bright or dull steel and zinc: grey diffuse, strong grey specular.
fn steel(rng: &mut impl Rng) -> Finish {
    Finish {
        albedo: grey(rng, 0.06, 0.4, 0.04),
        f0: grey(rng, 0.35, 0.85, 0.05),
        roughness: log_uniform(rng, 0.06, 0.55),
        grime: rng.random_range(0.0..0.6),
        variation: rng.random_range(0.0..0.5),
    }
}

/// Yellow zinc plating, golden and mottled.
fn yellow_zinc(rng: &mut impl Rng) -> Finish {
    Finish {
        albedo: scale([0.45, 0.36, 0.12], rng.random_range(0.5..1.0)),
        f0: scale([0.85, 0.7, 0.32], rng.random_range(0.75..1.0)),
        roughness: rng.random_range(0.25..0.5),
        grime: rng.random_range(0.4..0.8),
        variation: rng.random_range(0.2..0.5),
    }
}

/// Hot-dip galvanised, matte grey zinc (the third held-out family's finish).
fn galvanised(rng: &mut impl Rng) -> Finish {
    Finish {
        albedo: grey(rng, 0.2, 0.35, 0.03),
        f0: grey(rng, 0.25, 0.4, 0.03),
        roughness: rng.random_range(0.6..0.9),
        grime: rng.random_range(0.3..0.7),
        variation: rng.random_range(0.1..0.4),
    }
}

/// The held-out finish: mirror-polished stainless steel, clean.
fn polished_stainless(rng: &mut impl Rng) -> Finish {
    Finish {
        albedo: grey(rng, 0.03, 0.08, 0.02),
        f0: grey(rng, 0.55, 0.75, 0.02),
        roughness: rng.random_range(0.015..0.045),
        grime: rng.random_range(0.0..0.15),
        variation: rng.random_range(0.0..0.15),
    }
}

/// The fifth held-out family's finish: bead-blasted stainless steel,
/// bright and fully matte.
fn bead_blasted(rng: &mut impl Rng) -> Finish {
    Finish {
        albedo: grey(rng, 0.4, 0.55, 0.02),
        f0: grey(rng, 0.3, 0.45, 0.02),
        roughness: rng.random_range(0.9..1.0),
        grime: rng.random_range(0.0..0.2),
        variation: rng.random_range(0.0..0.2),
    }
}

/// Black oxide, dark and dull with a faint sheen.
fn black_oxide(rng: &mut impl Rng) -> Finish {
    Finish {
        albedo: grey(rng, 0.02, 0.05, 0.05),
        f0: grey(rng, 0.12, 0.22, 0.05),
        roughness: rng.random_range(0.25..0.5),
        grime: rng.random_range(0.2..0.5),
        variation: rng.random_range(0.1..0.3),
    }
}

fn draw_effects(held_out: bool, rng: &mut impl Rng) -> Effects {
    // The held-out camera: bright, soft focus, no compression, aberration
    // or sharpening.
    let jpeg = if held_out {
        None
    } else if rng.random_bool(0.7) {
        Some(rng.random_range(25..=95))
    } else {
        None
    };
    Effects {
        exposure: if held_out { rng.random_range(1.1..1.5) } else { log_uniform(rng, 0.4, 1.6) },
        white_balance: {
            // Auto white balance errs along the amber–blue axis, a little along green–magenta.
            let (warm, green) = (rng.random_range(-0.12..0.12), rng.random_range(-0.03..0.03));
            [1.0 + warm, 1.0 + green, 1.0 - warm]
        },
        gamma: rng.random_range(1.8..2.6),
        contrast: rng.random_range(0.8..1.25),
        vignette: if held_out { rng.random_range(0.0..0.15) } else { rng.random_range(0.0..0.7) },
        defocus_px: if held_out { rng.random_range(1.6..2.4) } else { rng.random_range(0.3..1.4) },
        motion_px: if !held_out && rng.random_bool(0.25) { rng.random_range(1.0..4.0) } else { 0.0 },
        motion_angle: rng.random_range(0.0..std::f64::consts::PI),
        shot_noise: log_uniform(rng, 0.0003, 0.004),
        read_noise: log_uniform(rng, 0.002, if held_out { 0.015 } else { 0.04 }),
        chromatic_px: if !held_out && rng.random_bool(0.35) { rng.random_range(0.3..1.6) } else { 0.0 },
        monochrome: !held_out && rng.random_bool(0.2),
        sharpen: if !held_out && rng.random_bool(0.3) { rng.random_range(0.3..1.5) } else { 0.0 },
        jpeg_quality: jpeg,
    }
}

/// The fifth held-out family's camera: a cheap sensor's tone curve, with a
/// steep gamma (2.7–3.1) and contrast (1.3–1.5) and strong sharpening
/// (1.8–2.5), beyond the training style's ranges; some vignetting and
/// light JPEG, no motion blur or aberration.
fn cheap_camera(rng: &mut impl Rng) -> Effects {
    Effects {
        exposure: rng.random_range(0.7..1.0),
        white_balance: {
            let warm = rng.random_range(-0.08..0.08);
            [1.0 + warm, 1.0, 1.0 - warm]
        },
        gamma: rng.random_range(2.7..3.1),
        contrast: rng.random_range(1.3..1.5),
        vignette: rng.random_range(0.1..0.3),
        defocus_px: rng.random_range(0.3..0.8),
        motion_px: 0.0,
        motion_angle: 0.0,
        shot_noise: log_uniform(rng, 0.0003, 0.004),
        read_noise: log_uniform(rng, 0.002, 0.02),
        chromatic_px: 0.0,
        monochrome: false,
        sharpen: rng.random_range(1.8..2.5),
        jpeg_quality: Some(rng.random_range(85..=95)),
    }
}
