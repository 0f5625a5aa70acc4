//! The appearance of a styled scene, drawn at random per scene: the camera,
//! the lights and the room the metal reflects, the bin floor, the parts'
//! finish and the camera's effects.
//!
//! Three families share one renderer ([`crate::shade`]) but draw from
//! disjoint sets:
//!
//! - [`Style::Randomized`], the training style: 1–4 lights of random
//!   direction (10–88° up), size, colour temperature and strength, a
//!   ring light of 6–16 lamps around the lens, or two saturated LED
//!   panels, over a lit room; floors of foam, cardboard, a steel tray,
//!   wood, a plastic bin, perforated steel, terrazzo, diamond tread plate,
//!   a gridded cutting mat, a studded rubber mat or a woven belt; bright or
//!   dull steel and zinc, yellow and blue zinc, black oxide, matte
//!   galvanised; barrel to
//!   pincushion distortion; exposure, white balance, gamma, vignetting,
//!   defocus, motion blur, chromatic aberration, shot and read noise,
//!   colour or monochrome sensors, the camera's sharpening and JPEG down
//!   to quality 25.
//! - [`Style::HeldOut`], never trained or tuned on, and chosen before any
//!   model saw the training style's present range (the fourth such
//!   family): a machine-vision dome (five to seven large soft white lamps
//!   and a bright room, nearly shadowless), pale felt and chipped
//!   safety-painted steel floors, mirror-polished stainless nuts, and a
//!   bright, soft-focus camera without compression.
//! - [`Style::HeldOutFifth`] (`held_out_5`), the fifth held-out family,
//!   drawn on 2026-12-24 before any model, threshold or option had seen
//!   it, after the fourth had been looked at while models and options were
//!   chosen: overhead fluorescent tubes (two or three rows of small
//!   green-tinged cool-white lamps), spangled galvanised sheet and stained,
//!   pitted concrete floors, bead-blasted stainless nuts (bright, fully
//!   matte), and a cheap camera's tone curve: steep gamma and contrast
//!   with strong sharpening.
//!
//! Each held-out family serves once. The first (a ring light, perforated
//! steel and terrazzo, yellow zinc, strong barrel distortion, chromatic
//! aberration, heavy JPEG), the second (one low raking light, tread plate
//! and cutting mat, black oxide, pincushion, a monochrome sensor with
//! sharpening) and the third (two panels of saturated red, green or blue
//! LEDs, studded rubber mats and woven belts, matte galvanised nuts, heavy
//! vignetting, an underexposed noisy sensor) measured models that had not
//! seen them, and then joined the training style: a family the models
//! failed on marks what the training style must cover, and stops being a
//! fair test once it is covered.

//! Every draw comes from the scene's seed, so a style and a seed give one
//! look.

mod draw;
mod draws;
mod floors;

use crate::camera::Pinhole;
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
    /// The fifth held-out family, drawn blind: never trained, tuned or
    /// chosen on, apart from the fourth as well as from training.
    HeldOutFifth,
}

impl Style {
    /// Every style, in a fixed order.
    pub const ALL: [Style; 4] = [Style::Paper, Style::Randomized, Style::HeldOut, Style::HeldOutFifth];

    /// The style's command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Style::Paper => "paper",
            Style::Randomized => "randomized",
            Style::HeldOut => "held_out",
            Style::HeldOutFifth => "held_out_5",
        }
    }

    /// The style with this name.
    pub fn from_name(name: &str) -> Option<Style> {
        Style::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The style with this name, or an error naming every style there is.
    pub fn parse(name: &str) -> Result<Style, String> {
        Style::from_name(name).ok_or_else(|| {
            let names: Vec<_> = Style::ALL.iter().map(|s| s.name()).collect();
            format!("unknown style {name:?}: use one of {}", names.join(", "))
        })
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
    /// Perforated steel plate.
    PerforatedSteel,
    /// Speckled terrazzo.
    Terrazzo,
    /// Aluminium diamond tread plate.
    TreadPlate,
    /// A self-healing cutting mat with its printed grid.
    CuttingMat,
    /// A rubber mat with round studs.
    RubberStuds,
    /// A coarse woven belt.
    WovenBelt,
    /// Pale felt (held out).
    Felt,
    /// Glossy safety-painted steel, chipped (held out).
    PaintedSteel,
    /// Hot-dip galvanised sheet with its crystal spangle (the fifth held-out family).
    Spangle,
    /// Stained, pitted concrete (the fifth held-out family).
    Concrete,
}

impl FloorFamily {
    /// The floors the training style draws from.
    pub const TRAINING: [FloorFamily; 11] = [
        FloorFamily::Foam,
        FloorFamily::Cardboard,
        FloorFamily::SteelTray,
        FloorFamily::Wood,
        FloorFamily::PlasticBin,
        FloorFamily::PerforatedSteel,
        FloorFamily::Terrazzo,
        FloorFamily::TreadPlate,
        FloorFamily::CuttingMat,
        FloorFamily::RubberStuds,
        FloorFamily::WovenBelt,
    ];
    /// The floors only the held-out style has.
    pub const HELD_OUT: [FloorFamily; 2] = [FloorFamily::Felt, FloorFamily::PaintedSteel];
    /// The floors only the fifth held-out family has.
    pub const HELD_OUT_FIFTH: [FloorFamily; 2] = [FloorFamily::Spangle, FloorFamily::Concrete];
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
    /// A monochrome sensor: every channel carries the luminance.
    pub monochrome: bool,
    /// The camera's unsharp-mask sharpening: this share of the detail
    /// (the image minus its 1.2 px blur) is added back (0: none).
    pub sharpen: f64,
    /// JPEG quality of the camera's compression, if it compresses.
    pub jpeg_quality: Option<u8>,
}

impl Effects {
    /// A camera that changes nothing but quantisation: exposure 1, neutral
    /// white balance and contrast, the sRGB-like gamma 2.2, no vignetting,
    /// blur, noise, aberration, sharpening or JPEG.
    pub fn neutral() -> Self {
        Self {
            exposure: 1.0,
            white_balance: [1.0; 3],
            gamma: 2.2,
            contrast: 1.0,
            vignette: 0.0,
            defocus_px: 0.0,
            motion_px: 0.0,
            motion_angle: 0.0,
            shot_noise: 0.0,
            read_noise: 0.0,
            chromatic_px: 0.0,
            monochrome: false,
            sharpen: 0.0,
            jpeg_quality: None,
        }
    }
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
        let error = Style::parse("photoreal").expect_err("no such style");
        assert!(Style::ALL.iter().all(|s| error.contains(s.name())), "{error}");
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
        for seed in 0..120 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            training.push(Look::draw(Style::Randomized, 640, 480, &mut rng));
            held.push(Look::draw(Style::HeldOut, 640, 480, &mut rng));
        }
        let saturation = |c: [f64; 3]| {
            let (lo, hi) =
                (c.iter().cloned().fold(f64::MAX, f64::min), c.iter().cloned().fold(0.0, f64::max));
            1.0 - lo / hi
        };
        for l in &training {
            assert!(FloorFamily::TRAINING.contains(&l.floor.family));
            assert!(l.lights.iter().all(|light| light.radius <= 0.3), "lamps to softboxes, no dome");
            assert!(l.nut.roughness >= 0.06, "no mirror polish");
            assert!(l.effects.exposure <= 1.6 && l.effects.defocus_px <= 1.4);
        }
        for l in &held {
            assert!(FloorFamily::HELD_OUT.contains(&l.floor.family));
            assert!((5..=7).contains(&l.lights.len()), "a dome of large lamps");
            assert!(l.lights.iter().all(|light| light.radius >= 0.4 && saturation(light.color) < 0.5));
            assert!(l.nut.roughness < 0.05, "mirror-polished");
            assert!(l.effects.defocus_px >= 1.6 && l.effects.jpeg_quality.is_none());
        }
        // The third held-out family, in the training style since.
        assert!(training
            .iter()
            .any(|l| l.lights.len() == 2 && l.lights.iter().all(|x| saturation(x.color) > 0.95)));
        assert!(training.iter().any(|l| l.nut.roughness >= 0.6));
        assert!(training.iter().any(|l| l.effects.vignette > 0.5 && l.effects.exposure < 0.55));
        let families: std::collections::HashSet<_> =
            training.iter().map(|l| format!("{:?}", l.floor.family)).collect();
        assert_eq!(families.len(), FloorFamily::TRAINING.len(), "every training floor is drawn");
        assert!(training.iter().any(|l| l.lights.len() > 4), "ring lights among the training lights");
        assert!(training.iter().any(|l| l.effects.chromatic_px > 0.5 && l.camera.k1 < -0.1));
        assert!(
            training.iter().any(|l| l.effects.monochrome) && training.iter().any(|l| l.effects.sharpen > 0.0)
        );
        assert!(training.iter().any(|l| l.camera.k1 > 0.03), "pincushion");
        assert!(training.iter().any(|l| l.nut.f0.iter().all(|&f| f < 0.3)), "dark finishes");
        let low = 25f64.to_radians().sin();
        assert!(
            training.iter().any(|l| l.lights.iter().any(|light| light.direction.z < low)),
            "raking light"
        );
    }

    #[test]
    fn the_fifth_held_out_family_shares_no_floor_light_finish_or_tone_curve_with_the_others() {
        let (mut others, mut fifth) = (Vec::new(), Vec::new());
        for seed in 0..120 {
            let mut rng = ChaCha8Rng::seed_from_u64(seed);
            others.push(Look::draw(Style::Randomized, 640, 480, &mut rng));
            others.push(Look::draw(Style::HeldOut, 640, 480, &mut rng));
            fifth.push(Look::draw(Style::HeldOutFifth, 640, 480, &mut rng));
        }
        for l in &others {
            assert!(!FloorFamily::HELD_OUT_FIFTH.contains(&l.floor.family));
            assert!(l.nut.roughness < 0.9, "no bead-blasted finish");
            assert!(l.effects.gamma <= 2.6 && l.effects.contrast <= 1.25 && l.effects.sharpen <= 1.5);
        }
        for l in &fifth {
            assert!(FloorFamily::HELD_OUT_FIFTH.contains(&l.floor.family));
            assert!([10, 15].contains(&l.lights.len()), "two or three tubes of five lamps");
            let warmest = color_temperature(3800.0);
            assert!(
                l.lights
                    .iter()
                    .all(|x| x.radius <= 0.06 && x.color[1] / x.color[0] > warmest[1] / warmest[0]),
                "small lamps, greener than the warmest white drawn"
            );
            assert!(l.nut.roughness >= 0.9 && l.nut.albedo[0] >= 0.38, "bright and matte");
            assert!(l.effects.gamma > 2.6 && l.effects.contrast > 1.25 && l.effects.sharpen > 1.5);
        }
        let families: std::collections::HashSet<_> = fifth.iter().map(|l| l.floor.family as u8).collect();
        assert_eq!(families.len(), FloorFamily::HELD_OUT_FIFTH.len(), "both floors are drawn");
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
