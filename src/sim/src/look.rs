//! The appearance of a styled scene, drawn at random per scene: the camera,
//! the lights and the room the metal reflects, the bin floor, the parts'
//! finish and the camera's effects.
//!
//! Two families share one renderer ([`crate::shade`]) but draw from
//! disjoint sets:
//!
//! - [`Style::Randomized`], the training style: 1–4 lights of random
//!   direction, size, colour temperature and strength over a lit room;
//!   floors of foam, cardboard, a steel tray, wood or a plastic bin; steel
//!   and zinc finishes; mild lens distortion; exposure, white balance,
//!   gamma, vignetting, defocus, motion blur, shot and read noise and JPEG.
//! - [`Style::HeldOut`], never trained or tuned on: a ring light around the
//!   lens with a fluorescent tint, perforated-steel and terrazzo floors,
//!   yellow-zinc nuts, strong barrel distortion, lateral chromatic
//!   aberration and heavy JPEG.
//!
//! Every draw comes from the scene's seed, so a style and a seed give one
//! look.

use rand::Rng;

use crate::camera::{Pinhole, ZED2I_HD1080_FOCAL_PX};
use crate::geometry::Vec3;

/// How a scene is rendered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Style {
    /// The paper presets' look: the overhead camera over the sponge, as the
    /// shipped figures were made.
    Paper,
    /// The training distribution: everything drawn wide per scene.
    Randomized,
    /// The held-out family: lights, floors, finishes and lens never trained on.
    HeldOut,
}

impl Style {
    /// Every style, in a fixed order.
    pub const ALL: [Style; 3] = [Style::Paper, Style::Randomized, Style::HeldOut];

    /// The style's command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Style::Paper => "paper",
            Style::Randomized => "randomized",
            Style::HeldOut => "held_out",
        }
    }

    /// The style with this name.
    pub fn from_name(name: &str) -> Option<Style> {
        Style::ALL.into_iter().find(|s| s.name() == name)
    }
}

/// A distant light of some size: a lamp, a window, a softbox.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Light {
    /// Unit direction towards the light's centre.
    pub direction: Vec3,
    /// Angular radius, radians: 0 for a point, larger for softer shadows.
    pub radius: f64,
    /// Linear RGB irradiance on a surface facing it.
    pub color: [f64; 3],
}

/// A bright patch of the room that metal reflects (a ceiling fixture, a window).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Panel {
    /// Unit direction towards its centre.
    pub direction: Vec3,
    /// Angular radius, radians.
    pub radius: f64,
    /// Linear RGB radiance.
    pub color: [f64; 3],
}

/// The room around the bin as the parts see it: a sky-like dome (lighting
/// every surface, with occlusion) and bright panels (seen in reflections).
#[derive(Debug, Clone, PartialEq)]
pub struct Room {
    /// Radiance straight up.
    pub zenith: [f64; 3],
    /// Radiance at the horizon.
    pub horizon: [f64; 3],
    /// Radiance of the floor around the bin (what downward reflections see).
    pub ground: [f64; 3],
    /// Bright patches.
    pub panels: Vec<Panel>,
}

/// The bin floor's material families.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FloorFamily {
    /// Dark bumpy foam.
    Foam,
    /// Brown cardboard: mottled, fibrous, faint corrugation.
    Cardboard,
    /// A brushed steel tray.
    SteelTray,
    /// Wood with grain.
    Wood,
    /// A moulded plastic bin floor, fine texture.
    PlasticBin,
    /// Perforated steel plate (held out).
    PerforatedSteel,
    /// Speckled terrazzo (held out).
    Terrazzo,
}

impl FloorFamily {
    /// The floors the training style draws from.
    pub const TRAINING: [FloorFamily; 5] = [
        FloorFamily::Foam,
        FloorFamily::Cardboard,
        FloorFamily::SteelTray,
        FloorFamily::Wood,
        FloorFamily::PlasticBin,
    ];
    /// The floors only the held-out style has.
    pub const HELD_OUT: [FloorFamily; 2] = [FloorFamily::PerforatedSteel, FloorFamily::Terrazzo];
}

/// The bin floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Floor {
    /// Its family.
    pub family: FloorFamily,
    /// Main linear RGB albedo.
    pub color: [f64; 3],
    /// Second colour (grain, speckles, fibres).
    pub accent: [f64; 3],
    /// Feature size, mm.
    pub scale_mm: f64,
    /// Strength of the surface relief (normal tilt).
    pub bump: f64,
    /// Specular reflectance at normal incidence.
    pub f0: f64,
    /// Microfacet roughness (GGX alpha).
    pub roughness: f64,
    /// Direction of grain or brushing, radians.
    pub angle: f64,
    /// Texture seed.
    pub seed: u64,
}

/// A part's surface finish.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Finish {
    /// Diffuse linear RGB albedo.
    pub albedo: [f64; 3],
    /// Specular reflectance at normal incidence, RGB (tinted for coloured metal).
    pub f0: [f64; 3],
    /// Microfacet roughness (GGX alpha).
    pub roughness: f64,
    /// Strength of per-part blotches (oil, dirt, wear), 0..1.
    pub grime: f64,
    /// How much finish varies between parts of one bin, 0..1.
    pub variation: f64,
}

/// Nut geometry details drawn as surface relief.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NutDetail {
    /// Radius where the face's 30° chamfer begins, as a share of half the across-flats width.
    pub chamfer_start: f64,
    /// Width of the hole's countersink, mm.
    pub countersink_mm: f64,
    /// Thread pitch, mm.
    pub thread_pitch_mm: f64,
    /// Strength of the turning marks on the faces, 0..1.
    pub turning_marks: f64,
}

/// What the camera does to the light it gathers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Effects {
    /// Exposure multiplier.
    pub exposure: f64,
    /// Per-channel white-balance gains.
    pub white_balance: [f64; 3],
    /// Display gamma of the tone curve.
    pub gamma: f64,
    /// Contrast of the tone curve around mid-grey (1: none).
    pub contrast: f64,
    /// Vignetting: brightness falls by this share at the frame's corners.
    pub vignette: f64,
    /// Defocus blur, Gaussian sigma in pixels.
    pub defocus_px: f64,
    /// Motion blur length in pixels (0: none).
    pub motion_px: f64,
    /// Motion direction, radians.
    pub motion_angle: f64,
    /// Shot noise: variance per unit of linear signal.
    pub shot_noise: f64,
    /// Read noise, standard deviation in linear units.
    pub read_noise: f64,
    /// Lateral chromatic aberration: red and blue shift this many pixels
    /// (in opposite directions) at the frame's corners.
    pub chromatic_px: f64,
    /// JPEG quality of the camera's compression, if it compresses.
    pub jpeg_quality: Option<u8>,
}

/// Everything about a styled scene's appearance.
#[derive(Debug, Clone, PartialEq)]
pub struct Look {
    /// The style it was drawn from.
    pub style: Style,
    /// The camera.
    pub camera: Pinhole,
    /// The bin's floor as the frame sees it: `0..width` by `0..height` mm
    /// of table, the largest such rectangle inside the frame's footprint.
    pub bin_mm: (f64, f64),
    /// The lights.
    pub lights: Vec<Light>,
    /// The room.
    pub room: Room,
    /// The bin floor.
    pub floor: Floor,
    /// The nuts' finish.
    pub nut: Finish,
    /// The coins'.
    pub coin: Finish,
    /// The washers'.
    pub washer: Finish,
    /// The nuts' details.
    pub detail: NutDetail,
    /// The camera's effects.
    pub effects: Effects,
    /// Seed of per-pixel and per-part texture.
    pub seed: u64,
}

/// Linear RGB of a black body at `kelvin`, scaled to unit luminance
/// (Tanner Helland's fit, good to a few percent over 1500–15000 K).
pub fn color_temperature(kelvin: f64) -> [f64; 3] {
    let t = kelvin.clamp(1000.0, 15000.0) / 100.0;
    let r = if t <= 66.0 { 255.0 } else { 329.7 * (t - 60.0).powf(-0.1332) };
    let g = if t <= 66.0 { 99.47 * t.ln() - 161.12 } else { 288.12 * (t - 60.0).powf(-0.0755) };
    let b = if t >= 66.0 {
        255.0
    } else if t <= 19.0 {
        0.0
    } else {
        138.52 * (t - 10.0).ln() - 305.04
    };
    // sRGB-encoded fit, to linear.
    let lin = |c: f64| ((c / 255.0).clamp(0.0, 1.0)).powf(2.2);
    let rgb = [lin(r), lin(g), lin(b)];
    let y = 0.2126 * rgb[0] + 0.7152 * rgb[1] + 0.0722 * rgb[2];
    rgb.map(|c| c / y.max(1e-6))
}

/// A unit direction at `elevation` above the table and `azimuth` around it.
pub fn from_angles(elevation: f64, azimuth: f64) -> Vec3 {
    let (se, ce) = elevation.sin_cos();
    Vec3::new(ce * azimuth.cos(), ce * azimuth.sin(), se)
}

fn log_uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    rng.random_range(lo.ln()..hi.ln()).exp()
}

fn scale(c: [f64; 3], s: f64) -> [f64; 3] {
    c.map(|v| v * s)
}

/// A colour near grey `value` with channels off by up to `tint` (relative).
fn tinted(rng: &mut impl Rng, value: f64, tint: f64) -> [f64; 3] {
    [(); 3].map(|_| value * (1.0 + rng.random_range(-tint..=tint)))
}

/// A grey drawn from `lo..hi`, tinted as [`tinted`].
fn grey(rng: &mut impl Rng, lo: f64, hi: f64, tint: f64) -> [f64; 3] {
    let value = rng.random_range(lo..hi);
    tinted(rng, value, tint)
}

/// HSV (hue in degrees) to linear RGB.
pub fn hsv(h: f64, s: f64, v: f64) -> [f64; 3] {
    let h = h.rem_euclid(360.0) / 60.0;
    let c = v * s;
    let x = c * (1.0 - (h % 2.0 - 1.0).abs());
    let (r, g, b) = match h as u32 {
        0 => (c, x, 0.0),
        1 => (x, c, 0.0),
        2 => (0.0, c, x),
        3 => (0.0, x, c),
        4 => (x, 0.0, c),
        _ => (c, 0.0, x),
    };
    let m = v - c;
    [r + m, g + m, b + m]
}

impl Look {
    /// Draws a look of `style` for a `width × height` frame. The bin (where
    /// parts lie) is the table the frame sees, [`Look::bin_mm`].
    /// `Style::Paper` has no look; it is drawn as the training style.
    pub fn draw(style: Style, width: usize, height: usize, rng: &mut impl Rng) -> Look {
        let held_out = style == Style::HeldOut;
        let (camera, bin_mm) = draw_camera(held_out, width, height, rng);
        let lights = if held_out { ring_light(rng) } else { draw_lights(rng) };
        let room = draw_room(held_out, rng);
        let floor = draw_floor(held_out, rng);
        let nut = if held_out { yellow_zinc(rng) } else { steel(rng) };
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
        let effects = draw_effects(held_out, rng);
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
    if held_out {
        camera.k1 = rng.random_range(-0.28..-0.16);
        camera.k2 = rng.random_range(0.0..0.08);
    } else {
        camera.k1 = rng.random_range(-0.06..0.03);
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

/// 1–4 lights: the first the strongest; elevations 25–88°, sizes from a
/// bare bulb to a softbox, 2700–7500 K.
fn draw_lights(rng: &mut impl Rng) -> Vec<Light> {
    let count = rng.random_range(1..=4);
    (0..count)
        .map(|i| {
            let elevation = rng.random_range(25f64.to_radians()..88f64.to_radians());
            let strength = if i == 0 { rng.random_range(0.7..1.8) } else { rng.random_range(0.15..0.9) };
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

/// The held-out light: a ring of 12 small lamps around the lens (about
/// 10° off the optical axis), with a greenish fluorescent tint.
fn ring_light(rng: &mut impl Rng) -> Vec<Light> {
    let elevation = rng.random_range(78f64.to_radians()..84f64.to_radians());
    let strength = rng.random_range(0.9..1.5) / 12.0;
    let tint = [0.92, 1.06, 0.9];
    let phase = rng.random_range(0.0..std::f64::consts::TAU);
    (0..12)
        .map(|k| Light {
            direction: from_angles(elevation, phase + f64::from(k) * std::f64::consts::TAU / 12.0),
            radius: 0.01,
            color: tint.map(|c| c * strength),
        })
        .collect()
}

fn draw_room(held_out: bool, rng: &mut impl Rng) -> Room {
    let warmth = color_temperature(rng.random_range(3000.0..8000.0));
    let level = if held_out { rng.random_range(0.03..0.08) } else { log_uniform(rng, 0.04, 0.35) };
    let panels = if held_out { 0 } else { rng.random_range(0..=4) };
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

fn draw_floor(held_out: bool, rng: &mut impl Rng) -> Floor {
    let family = if held_out {
        FloorFamily::HELD_OUT[rng.random_range(0..FloorFamily::HELD_OUT.len())]
    } else {
        FloorFamily::TRAINING[rng.random_range(0..FloorFamily::TRAINING.len())]
    };
    let angle = rng.random_range(0.0..std::f64::consts::PI);
    let seed = rng.random();
    let base = Floor {
        family,
        color: [0.1; 3],
        accent: [0.05; 3],
        scale_mm: 2.0,
        bump: 0.3,
        f0: 0.04,
        roughness: 0.6,
        angle,
        seed,
    };
    match family {
        FloorFamily::Foam => {
            let v = log_uniform(rng, 0.02, 0.25);
            let c = hsv(rng.random_range(0.0..360.0), rng.random_range(0.0..0.35), v);
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.4..0.8)),
                scale_mm: rng.random_range(0.8..4.0),
                bump: rng.random_range(0.2..0.9),
                roughness: 0.8,
                ..base
            }
        }
        FloorFamily::Cardboard => {
            let c =
                hsv(rng.random_range(22.0..42.0), rng.random_range(0.35..0.65), rng.random_range(0.2..0.55));
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.6..0.9)),
                scale_mm: rng.random_range(4.0..12.0),
                bump: rng.random_range(0.02..0.15),
                roughness: 0.7,
                ..base
            }
        }
        FloorFamily::SteelTray => Floor {
            color: grey(rng, 0.05, 0.25, 0.04),
            accent: tinted(rng, 0.1, 0.02),
            scale_mm: rng.random_range(0.3..1.5),
            bump: rng.random_range(0.02..0.12),
            f0: rng.random_range(0.3..0.7),
            roughness: rng.random_range(0.12..0.5),
            ..base
        },
        FloorFamily::Wood => {
            let c =
                hsv(rng.random_range(20.0..45.0), rng.random_range(0.3..0.7), rng.random_range(0.15..0.6));
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.4..0.75)),
                scale_mm: rng.random_range(2.0..8.0),
                bump: rng.random_range(0.01..0.08),
                f0: 0.04,
                roughness: rng.random_range(0.3..0.7),
                ..base
            }
        }
        FloorFamily::PlasticBin => {
            let hue = [215.0, 0.0, 120.0, 50.0, 30.0, 200.0][rng.random_range(0..6)]
                + rng.random_range(-12.0..12.0);
            let (s, v) = match rng.random_range(0..4) {
                0 => (rng.random_range(0.0..0.1), rng.random_range(0.02..0.6)), // black, grey, white
                _ => (rng.random_range(0.4..0.9), rng.random_range(0.08..0.5)),
            };
            let c = hsv(hue, s, v);
            Floor {
                color: c,
                accent: scale(c, rng.random_range(0.85..0.97)),
                scale_mm: rng.random_range(0.3..1.2),
                bump: rng.random_range(0.05..0.3),
                f0: 0.045,
                roughness: rng.random_range(0.2..0.55),
                ..base
            }
        }
        FloorFamily::PerforatedSteel => Floor {
            color: grey(rng, 0.12, 0.3, 0.03),
            accent: [0.01; 3],
            scale_mm: rng.random_range(5.0..9.0),
            bump: 0.05,
            f0: rng.random_range(0.35..0.6),
            roughness: rng.random_range(0.2..0.45),
            ..base
        },
        FloorFamily::Terrazzo => {
            let c =
                hsv(rng.random_range(0.0..360.0), rng.random_range(0.0..0.2), rng.random_range(0.15..0.45));
            Floor {
                color: c,
                accent: hsv(
                    rng.random_range(0.0..360.0),
                    rng.random_range(0.0..0.5),
                    rng.random_range(0.02..0.7),
                ),
                scale_mm: rng.random_range(1.0..3.5),
                bump: 0.02,
                f0: 0.05,
                roughness: rng.random_range(0.15..0.4),
                ..base
            }
        }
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

/// The held-out finish: yellow zinc plating, golden and mottled.
fn yellow_zinc(rng: &mut impl Rng) -> Finish {
    Finish {
        albedo: scale([0.45, 0.36, 0.12], rng.random_range(0.5..1.0)),
        f0: scale([0.85, 0.7, 0.32], rng.random_range(0.75..1.0)),
        roughness: rng.random_range(0.25..0.5),
        grime: rng.random_range(0.4..0.8),
        variation: rng.random_range(0.2..0.5),
    }
}

fn draw_effects(held_out: bool, rng: &mut impl Rng) -> Effects {
    let jpeg = if held_out {
        Some(rng.random_range(30..=45))
    } else if rng.random_bool(0.6) {
        Some(rng.random_range(55..=95))
    } else {
        None
    };
    Effects {
        exposure: log_uniform(rng, 0.55, 1.6),
        white_balance: {
            // Auto white balance errs along the amber–blue axis, a little along green–magenta.
            let (warm, green) = (rng.random_range(-0.12..0.12), rng.random_range(-0.03..0.03));
            [1.0 + warm, 1.0 + green, 1.0 - warm]
        },
        gamma: rng.random_range(1.8..2.6),
        contrast: rng.random_range(0.8..1.25),
        vignette: rng.random_range(0.0..0.45),
        defocus_px: rng.random_range(0.3..1.4),
        motion_px: if rng.random_bool(0.25) { rng.random_range(1.0..4.0) } else { 0.0 },
        motion_angle: rng.random_range(0.0..std::f64::consts::PI),
        shot_noise: log_uniform(rng, 0.0003, 0.004),
        read_noise: log_uniform(rng, 0.002, 0.015),
        chromatic_px: if held_out { rng.random_range(0.8..1.6) } else { 0.0 },
        jpeg_quality: jpeg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn styles_round_trip_by_name() {
        for s in Style::ALL {
            assert_eq!(Style::from_name(s.name()), Some(s));
        }
        assert_eq!(Style::from_name("photoreal"), None);
    }

    #[test]
    fn colour_temperature_runs_from_warm_to_cool_at_unit_luminance() {
        let (warm, cool) = (color_temperature(2700.0), color_temperature(7500.0));
        assert!(warm[0] > warm[2] && cool[2] > cool[0] * 0.9);
        for c in [warm, cool] {
            let y = 0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2];
            assert!((y - 1.0).abs() < 1e-9);
        }
    }

    #[test]
    fn the_held_out_family_shares_no_floor_light_or_finish_with_training() {
        let (mut training, mut held) = (Vec::new(), Vec::new());
        for seed in 0..60 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            training.push(Look::draw(Style::Randomized, 640, 480, &mut rng));
            held.push(Look::draw(Style::HeldOut, 640, 480, &mut rng));
        }
        for l in &training {
            assert!(FloorFamily::TRAINING.contains(&l.floor.family));
            assert!((1..=4).contains(&l.lights.len()));
            assert!(l.camera.k1 > -0.1 && l.effects.chromatic_px == 0.0);
            assert!(l.nut.f0[2] > 0.3 && (l.nut.f0[0] - l.nut.f0[2]).abs() < 0.1 * l.nut.f0[0], "grey metal");
        }
        for l in &held {
            assert!(FloorFamily::HELD_OUT.contains(&l.floor.family));
            assert_eq!(l.lights.len(), 12, "the ring light");
            assert!(l.camera.k1 < -0.1 && l.effects.chromatic_px > 0.5);
            assert!(l.nut.f0[0] > 2.0 * l.nut.f0[2], "golden metal");
        }
        let families: std::collections::HashSet<_> =
            training.iter().map(|l| format!("{:?}", l.floor.family)).collect();
        assert_eq!(families.len(), 5, "every training floor is drawn");
    }

    #[test]
    fn the_bin_lies_inside_the_frame_from_280_to_400_mm() {
        for seed in 0..20 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            let look = Look::draw(
                if seed % 2 == 0 { Style::Randomized } else { Style::HeldOut },
                640,
                480,
                &mut rng,
            );
            let c = look.camera;
            assert!((280.0..400.0).contains(&c.position.z));
            let (w, h) = look.bin_mm;
            assert!(w > 120.0 && h > 90.0, "{w} x {h}");
            for p in [
                Vec3::new(0.0, 0.0, 0.0),
                Vec3::new(w, 0.0, 0.0),
                Vec3::new(0.0, h, 0.0),
                Vec3::new(w, h, 0.0),
            ] {
                let [u, v] = c.project(p).expect("in front");
                assert!((-0.01..640.01).contains(&u) && (-0.01..480.01).contains(&v), "{p:?} at ({u}, {v})");
            }
        }
    }
}
