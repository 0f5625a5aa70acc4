//! Scenes: which parts lie where, generated from a preset and a seed.
//!
//! Parts are dropped one at a time. Each samples the heights of what is
//! already there at its centre and around its rim, rests on the highest
//! support and leans towards the lowest, so parts pile, overlap and lean
//! on each other the way they do in a real bin.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::Camera;
use crate::geometry::{Pose, Vec3};
use crate::look::{from_angles, Light, Look, Style};
use crate::parts::{Part, PartKind};

mod support;
use support::{half_height, slide_to_rest, Support};
pub use support::{REPOSE_ANGLE, SETTLE_TOLERANCE_MM};

/// The paper's experimental conditions, plus distractor sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Varied poses: nuts scattered with random tilts, a few leaning steeply.
    Poses,
    /// Varying background appearance: nuts clustered so they overlap.
    Overlap,
    /// An extra coloured light besides the main one.
    Lighting,
    /// A nut pile with two 100-yen coins on it.
    Coins,
    /// A nut pile with washers among the nuts.
    Washers,
    /// Nuts stacked two and three high: most land flat on a nut already
    /// there, so the top layer lies 5–15 mm above the table (not one of
    /// the paper's conditions; for picking heights from depth).
    Stacked,
    /// Nuts poured in one to three tight groups: each lands beside a nut
    /// of its group, centres 1.0–1.25 widths apart, so most lie flat and
    /// touch their neighbours, as a pile poured from a scoop settles (not
    /// one of the paper's conditions; training data for crowded bins).
    Clustered,
}

impl Preset {
    /// Every preset, in a fixed order.
    pub const ALL: [Preset; 7] = [
        Preset::Poses,
        Preset::Overlap,
        Preset::Lighting,
        Preset::Coins,
        Preset::Washers,
        Preset::Stacked,
        Preset::Clustered,
    ];

    /// The preset's command-line name.
    pub fn name(self) -> &'static str {
        match self {
            Preset::Poses => "poses",
            Preset::Overlap => "overlap",
            Preset::Lighting => "lighting",
            Preset::Coins => "coins",
            Preset::Washers => "washers",
            Preset::Stacked => "stacked",
            Preset::Clustered => "clustered",
        }
    }

    /// The preset with this name.
    pub fn from_name(name: &str) -> Option<Preset> {
        Preset::ALL.into_iter().find(|p| p.name() == name)
    }
}

/// A light besides the main white one (the paper's lighting experiment).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtraLight {
    /// Direction towards the light (need not be unit length).
    pub direction: Vec3,
    /// Linear RGB colour and strength.
    pub color: [f64; 3],
}

/// Everything a scene is generated from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneConfig {
    /// The condition to simulate.
    pub preset: Preset,
    /// Seed of every random choice.
    pub seed: u64,
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Number of nuts.
    pub nuts: usize,
    /// The nut's shape and size.
    pub nut: PartKind,
    /// The coin's (in the `coins` preset).
    pub coin: PartKind,
    /// The washer's (in the `washers` preset).
    pub washer: PartKind,
    /// How it is rendered: the paper's overhead look, or a styled camera
    /// and appearance drawn from the seed ([`crate::look`]).
    pub style: Style,
}

impl SceneConfig {
    /// 640x480 with 25 nuts, the paper's trial size.
    pub fn new(preset: Preset, seed: u64) -> Self {
        Self {
            preset,
            seed,
            width: 640,
            height: 480,
            nuts: 25,
            nut: PartKind::M8_NUT,
            coin: PartKind::YEN_100,
            washer: PartKind::M8_WASHER,
            style: Style::Paper,
        }
    }

    /// The same, rendered in `style`.
    pub fn styled(preset: Preset, style: Style, seed: u64) -> Self {
        Self { style, ..Self::new(preset, seed) }
    }

    /// Pixels per millimetre of the paper style's overhead camera: a 13 mm
    /// nut spans about 45 px at 640x480, inside the paper's 64x64
    /// annotation window; other sizes scale with the width so the
    /// workspace stays the same. (A styled scene's scale is its camera's:
    /// [`Scene::camera`].)
    pub fn pixels_per_mm(&self) -> f64 {
        3.4 * self.width as f64 / 640.0
    }

    /// The paper style's bin width and height, mm (a styled scene's bin is
    /// what its camera sees: [`Scene::bin_mm`]).
    pub fn size_mm(&self) -> (f64, f64) {
        let ppm = self.pixels_per_mm();
        (self.width as f64 / ppm, self.height as f64 / ppm)
    }
}

/// A generated scene: the parts, the lighting and the background's phase.
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// What it was generated from.
    pub config: SceneConfig,
    /// The parts, in drop order (later parts lie on earlier ones).
    pub parts: Vec<Part>,
    /// The extra coloured light, if the preset has one.
    pub extra_light: Option<ExtraLight>,
    /// Phase of the sponge's bump pattern.
    pub background_phase: [f64; 4],
    /// The bin's width and height, mm: parts lie in `0..w` by `0..h`.
    pub bin_mm: (f64, f64),
    /// A styled scene's camera and appearance (`None` in the paper style).
    pub look: Option<Look>,
}

/// Salt of a styled scene's look, drawn apart from its parts.
const LOOK_SALT: u64 = 0x100c_5a17_0000_0017;

/// A uniform draw from `lo..hi`, or the middle when the range is empty (a
/// workspace narrower than a part).
fn uniform(rng: &mut impl Rng, lo: f64, hi: f64) -> f64 {
    if hi > lo {
        rng.random_range(lo..hi)
    } else {
        (lo + hi) / 2.0
    }
}

/// `v` kept within `lo..=hi`, or the middle when the range is empty.
fn keep_within(v: f64, lo: f64, hi: f64) -> f64 {
    if hi >= lo {
        v.clamp(lo, hi)
    } else {
        (lo + hi) / 2.0
    }
}

/// Highest point of the parts below `(x, y)`, or the table (0).
fn support_height(parts: &[Part], x: f64, y: f64) -> f64 {
    parts.iter().filter_map(|p| p.hit_from_above(x, y)).map(|h| h.z).fold(0.0, f64::max)
}

impl Scene {
    /// Generates the scene `config` describes; the same config always gives
    /// the same scene.
    pub fn generate(config: SceneConfig) -> Scene {
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let mut look_rng = ChaCha8Rng::seed_from_u64(config.seed ^ LOOK_SALT);
        let look = (config.style != Style::Paper)
            .then(|| Look::draw(config.style, config.width, config.height, &mut look_rng));
        let (w_mm, h_mm) = look.as_ref().map_or_else(|| config.size_mm(), |l| l.bin_mm);
        // A styled bin holds nuts of its own size around the configured one.
        let nut = if look.is_some() { vary_nut(config.nut, &mut look_rng) } else { config.nut };
        let mut kinds = vec![nut; config.nuts];
        match config.preset {
            Preset::Coins => kinds.extend([config.coin; 2]),
            Preset::Washers => kinds.extend(vec![config.washer; (config.nuts / 4).max(3)]),
            _ => {}
        }
        if config.preset == Preset::Washers {
            // Washers lie among the nuts, not only on top.
            for i in (1..kinds.len()).rev() {
                kinds.swap(i, rng.random_range(0..=i));
            }
        }
        let mut parts: Vec<Part> = Vec::with_capacity(kinds.len());
        let margin = 9.0;
        // The clustered preset's groups: the indices of the parts of each.
        let mut groups: Vec<Vec<usize>> = Vec::new();
        let group_count = if config.preset == Preset::Clustered { rng.random_range(1..=3) } else { 0 };
        for kind in kinds {
            // Stacks two and three high: on a flat nut of the first two layers.
            let bases: Vec<Pose> = match config.preset {
                Preset::Stacked => parts
                    .iter()
                    .map(|p| p.pose)
                    .filter(|p| p.tilt < 0.12 && p.position.z < 2.0 * kind.thickness())
                    .collect(),
                _ => Vec::new(),
            };
            let (x, y) = if !bases.is_empty() && rng.random_bool(0.6) {
                // On top of one of them, off its centre by under a millimetre.
                let anchor = bases[rng.random_range(0..bases.len())];
                let (angle, dist) =
                    (rng.random_range(0.0..std::f64::consts::TAU), rng.random_range(0.0..0.8));
                let (x, y) = (anchor.position.x + dist * angle.cos(), anchor.position.y + dist * angle.sin());
                // Turned 30° from the nut under it (where its corners
                // reach), so that the drop's rim samples land on that nut's
                // face and it rests flat on it.
                let yaw = anchor.yaw + std::f64::consts::FRAC_PI_6 + rng.random_range(-0.05..0.05);
                parts.push(Self::drop_part(&mut rng, &parts, kind, (x, y, Some(yaw)), config.preset, None));
                continue;
            } else if config.preset == Preset::Clustered {
                let (x, y, yaw) =
                    Self::clustered_place(&mut rng, &parts, &mut groups, group_count, kind, (w_mm, h_mm));
                parts.push(Self::drop_part(&mut rng, &parts, kind, (x, y, Some(yaw)), config.preset, None));
                continue;
            } else if config.preset == Preset::Overlap && !parts.is_empty() && rng.random_bool(0.7) {
                let anchor = parts[rng.random_range(0..parts.len())].pose.position;
                let (angle, dist) =
                    (rng.random_range(0.0..std::f64::consts::TAU), rng.random_range(6.0..12.0));
                (
                    keep_within(anchor.x + dist * angle.cos(), margin, w_mm - margin),
                    keep_within(anchor.y + dist * angle.sin(), margin, h_mm - margin),
                )
            } else {
                (uniform(&mut rng, margin, w_mm - margin), uniform(&mut rng, margin, h_mm - margin))
            };
            parts.push(Self::drop_part(&mut rng, &parts, kind, (x, y, None), config.preset, None));
        }
        let extra_light = (config.preset == Preset::Lighting).then(|| ExtraLight {
            direction: Vec3::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0), 0.8),
            color: [0.55, 0.32, 0.12],
        });
        let background_phase = [(); 4].map(|_| rng.random_range(0.0..std::f64::consts::TAU));
        let mut look = look;
        let extra_light = match look.as_mut() {
            // The lighting condition in a styled scene: a strong coloured lamp besides the look's.
            Some(look) => {
                if let Some(extra) = extra_light {
                    let hue = crate::look::hsv(look_rng.random_range(0.0..360.0), 0.8, 1.0);
                    let strength = look_rng.random_range(0.4..1.0);
                    look.lights.push(Light {
                        direction: from_angles(
                            look_rng.random_range(0.5..1.3),
                            extra.direction.y.atan2(extra.direction.x),
                        ),
                        radius: look_rng.random_range(0.01..0.2),
                        color: hue.map(|c| c * strength),
                    });
                }
                None
            }
            None => extra_light,
        };
        Scene { config, parts, extra_light, background_phase, bin_mm: (w_mm, h_mm), look }
    }

    /// The camera that sees the scene.
    pub fn camera(&self) -> Camera {
        match &self.look {
            Some(look) => Camera::Pinhole(look.camera),
            None => Camera::Overhead { ppm: self.config.pixels_per_mm() },
        }
    }

    /// The outcome of a grasp on part `index`: on success the part leaves
    /// the bin; on failure it and its neighbours are knocked a few
    /// millimetres and dropped again (in their old order). Either way,
    /// parts it held up fall ([`Scene::settle`]). `rng` makes the
    /// disturbance reproducible. Returns the part taken out, if any; an
    /// index past the end changes nothing.
    pub fn pick(&mut self, index: usize, success: bool, rng: &mut impl Rng) -> Option<Part> {
        if index >= self.parts.len() {
            return None;
        }
        if success {
            let taken = self.parts.remove(index);
            self.settle(&mut ChaCha8Rng::seed_from_u64(rng.random()));
            return Some(taken);
        }
        let centre = self.parts[index].pose.position;
        let (w_mm, h_mm) = self.bin_mm;
        let old = std::mem::take(&mut self.parts);
        let mut chacha = ChaCha8Rng::seed_from_u64(rng.random());
        for part in old {
            let p = part.pose.position;
            let near = (p.x - centre.x).hypot(p.y - centre.y) < 20.0;
            let (x, y) = if near {
                (
                    keep_within(p.x + chacha.random_range(-4.0..4.0), 9.0, w_mm - 9.0),
                    keep_within(p.y + chacha.random_range(-4.0..4.0), 9.0, h_mm - 9.0),
                )
            } else {
                (p.x, p.y)
            };
            let dropped = if near {
                Self::drop_part(
                    &mut chacha,
                    &self.parts,
                    part.kind,
                    (x, y, None),
                    self.config.preset,
                    Some((w_mm, h_mm)),
                )
            } else {
                part
            };
            self.parts.push(dropped);
        }
        self.settle(&mut chacha);
        None
    }

    /// Pushes part `index` by `(dx, dy)` mm (kept inside the bin) and lets it
    /// settle again on what lies there, the way a cup coming down on a
    /// stack shoves the top part off; parts that rested on it fall
    /// ([`Scene::settle`]). An index past the end changes nothing.
    pub fn nudge(&mut self, index: usize, dx: f64, dy: f64, rng: &mut impl Rng) {
        if index >= self.parts.len() {
            return;
        }
        let part = self.parts.remove(index);
        let (w_mm, h_mm) = self.bin_mm;
        let x = keep_within(part.pose.position.x + dx, 9.0, w_mm - 9.0);
        let y = keep_within(part.pose.position.y + dy, 9.0, h_mm - 9.0);
        let mut chacha = ChaCha8Rng::seed_from_u64(rng.random());
        let bin = Some((w_mm, h_mm));
        let moved =
            Self::drop_part(&mut chacha, &self.parts, part.kind, (x, y, None), self.config.preset, bin);
        self.parts.push(moved);
        self.settle(&mut chacha);
    }

    /// Where the clustered preset drops the next part (index `parts.len()`)
    /// of `kind` in a bin of `bin` mm, and turned how: a new group's first
    /// part anywhere until there are `group_count`, then beside a random
    /// member of a random group (centres 1.0–1.25 of the part's width
    /// apart, kept inside the bin), or one time in ten, anywhere on its
    /// own. Beside a group, up to eight places are drawn and the first
    /// where the part's rim rests level is taken (parts poured together
    /// shove each other flat rather than lean), else the last.
    fn clustered_place(
        rng: &mut ChaCha8Rng,
        parts: &[Part],
        groups: &mut Vec<Vec<usize>>,
        group_count: usize,
        kind: PartKind,
        (w_mm, h_mm): (f64, f64),
    ) -> (f64, f64, f64) {
        let margin = 9.0;
        let index = parts.len();
        let yaw = |rng: &mut ChaCha8Rng| rng.random_range(0.0..std::f64::consts::TAU);
        if groups.len() < group_count || rng.random_bool(0.1) {
            if groups.len() < group_count {
                groups.push(vec![index]);
            }
            return (uniform(rng, margin, w_mm - margin), uniform(rng, margin, h_mm - margin), yaw(rng));
        }
        let g = rng.random_range(0..groups.len());
        let width = kind.bounding_radius() * 3f64.sqrt();
        let mut place = (0.0, 0.0, 0.0);
        for _ in 0..8 {
            let anchor = parts[groups[g][rng.random_range(0..groups[g].len())]].pose.position;
            let (angle, dist) = (yaw(rng), width * rng.random_range(1.0..1.25));
            place = (
                keep_within(anchor.x + dist * angle.cos(), margin, w_mm - margin),
                keep_within(anchor.y + dist * angle.sin(), margin, h_mm - margin),
                yaw(rng),
            );
            if Support::under(parts, kind, place.0, place.1, place.2).rise < 0.3 {
                break;
            }
        }
        groups[g].push(index);
        place
    }

    /// Rests a part of `kind` at `(x, y)`, turned `yaw` (drawn when `None`),
    /// on what is already there. With
    /// `slide_within` (the bin's size, mm), a part landing on a slope
    /// steeper than [`REPOSE_ANGLE`] first slides down it, as a part moving
    /// in a running bin does; scenes are generated without sliding, so a
    /// seed's scene stays what it always was.
    fn drop_part(
        rng: &mut ChaCha8Rng,
        placed: &[Part],
        kind: PartKind,
        (x, y, yaw): (f64, f64, Option<f64>),
        preset: Preset,
        slide_within: Option<(f64, f64)>,
    ) -> Part {
        let yaw = yaw.unwrap_or_else(|| rng.random_range(0.0..std::f64::consts::TAU));
        let (x, y) = slide_within.map_or((x, y), |bin| slide_to_rest(placed, kind, x, y, yaw, bin));
        let support = Support::under(placed, kind, x, y, yaw);
        // Leaning on a neighbour: tilt so the part spans the height step.
        let mut tilt = support.slope(kind);
        // Bumps of the sponge add a little; the poses preset adds more.
        let jitter = if preset == Preset::Poses { 0.45 } else { 0.12 };
        tilt += rng.random_range(0.0..jitter);
        let standing =
            preset == Preset::Poses && kind.class() == crate::parts::PartClass::Nut && rng.random_bool(0.06);
        if standing {
            tilt = rng.random_range(1.3..1.5);
        }
        let tilt_axis = support.lean.map_or_else(
            || rng.random_range(0.0..std::f64::consts::TAU),
            |lean| lean - std::f64::consts::FRAC_PI_2,
        );
        // (The height uses the tilt before the cap, as scenes always have.)
        let z = support.base + half_height(kind, tilt);
        let pose = Pose::new(Vec3::new(x, y, z), yaw, tilt.min(1.5), tilt_axis);
        Part { kind, pose }
    }

    /// Lets every part that lost what held it up fall, as gravity would
    /// after a part is taken out or pushed away from under others: bottom
    /// up (parts are kept in drop order), a part that now lies more than
    /// [`SETTLE_TOLERANCE_MM`] above its rest on the parts below it is
    /// dropped again at its place. Every other part stays exactly as it is.
    fn settle(&mut self, rng: &mut ChaCha8Rng) {
        let bin = self.bin_mm;
        for i in 0..self.parts.len() {
            let part = self.parts[i];
            let p = part.pose;
            let below = &self.parts[..i];
            let rest = Support::under(below, part.kind, p.position.x, p.position.y, p.yaw).base;
            let base = p.position.z - half_height(part.kind, p.tilt);
            if base > rest + SETTLE_TOLERANCE_MM {
                let (x, y) = (p.position.x, p.position.y);
                self.parts[i] =
                    Self::drop_part(rng, below, part.kind, (x, y, None), self.config.preset, Some(bin));
            }
        }
    }
}

/// A nut like `nut` as one bin of another maker's might hold: across
/// flats ±8 %, thickness 42–62 % and hole 48–56 % of it (thin, regular and
/// heavy nuts around M8).
fn vary_nut(nut: PartKind, rng: &mut impl Rng) -> PartKind {
    match nut {
        PartKind::HexNut { across_flats, .. } => {
            let af = across_flats * rng.random_range(0.92..1.08);
            PartKind::HexNut {
                across_flats: af,
                thickness: af * rng.random_range(0.42..0.62),
                hole: af * rng.random_range(0.48..0.56),
            }
        }
        other => other,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_round_trip_by_name() {
        for p in Preset::ALL {
            assert_eq!(Preset::from_name(p.name()), Some(p));
        }
        assert_eq!(Preset::from_name("nope"), None);
    }

    #[test]
    fn same_config_same_scene_and_distractor_counts() {
        let a = Scene::generate(SceneConfig::new(Preset::Coins, 3));
        assert_eq!(a, Scene::generate(SceneConfig::new(Preset::Coins, 3)));
        assert_ne!(a, Scene::generate(SceneConfig::new(Preset::Coins, 4)));
        let coins = a.parts.iter().filter(|p| p.kind == PartKind::YEN_100).count();
        assert_eq!((a.parts.len(), coins), (27, 2));
        let m10 = PartKind::HexNut { across_flats: 17.0, thickness: 8.0, hole: 8.5 };
        let big = Scene::generate(SceneConfig { nut: m10, ..SceneConfig::new(Preset::Poses, 3) });
        assert!(big.parts.iter().all(|p| p.kind == m10));
        assert!(Scene::generate(SceneConfig::new(Preset::Lighting, 1)).extra_light.is_some());
    }

    #[test]
    fn picking_removes_exactly_that_part_and_failures_disturb_neighbours() {
        let mut scene = Scene::generate(SceneConfig::new(Preset::Poses, 2));
        let before = scene.parts.clone();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let taken = scene.pick(7, true, &mut rng).expect("index in range");
        assert_eq!(taken, before[7]);
        let mut rest = before.clone();
        rest.remove(7);
        assert_eq!(scene.parts.len(), rest.len());
        // Parts below it, and parts it did not hold up, stay exactly.
        assert_eq!(scene.parts[..7], rest[..7]);
        let unmoved = scene.parts.iter().zip(&rest).filter(|(a, b)| a == b).count();
        assert!(unmoved + 3 >= rest.len(), "only what rested on it fell: {unmoved} of {}", rest.len());
        let kept = scene.parts.clone();
        assert!(scene.pick(3, false, &mut rng).is_none());
        assert_eq!(scene.parts.len(), kept.len());
        assert_ne!(scene.parts[3], kept[3], "the missed part moved");
        let far = kept.iter().zip(&scene.parts).filter(|(a, b)| {
            (a.pose.position.x - kept[3].pose.position.x).hypot(a.pose.position.y - kept[3].pose.position.y)
                > 40.0
                && a == b
        });
        assert!(far.count() > 10, "parts far away stay put");
        assert!(scene.pick(999, true, &mut rng).is_none());
    }

    #[test]
    fn a_nudged_part_moves_by_the_push_and_settles_on_top() {
        let mut scene = Scene::generate(SceneConfig::new(Preset::Overlap, 4));
        let before = scene.parts[5];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        scene.nudge(5, 10.0, -3.0, &mut rng);
        assert_eq!(scene.parts.len(), 25);
        let after = *scene.parts.last().expect("re-dropped last");
        assert_eq!(after.kind, before.kind);
        assert!((after.pose.position.x - before.pose.position.x - 10.0).abs() < 1e-9);
        assert!((after.pose.position.y - before.pose.position.y + 3.0).abs() < 1e-9);
        assert!(!scene.parts[..24].contains(&before), "taken out of its old place");
        scene.nudge(99, 1.0, 1.0, &mut rng);
        assert_eq!(scene.parts.len(), 25);
    }

    #[test]
    fn generated_scenes_are_at_rest() {
        for preset in Preset::ALL {
            for seed in 0..20 {
                let scene = Scene::generate(SceneConfig::new(preset, seed));
                let mut settled = scene.clone();
                settled.settle(&mut ChaCha8Rng::seed_from_u64(0));
                assert_eq!(settled.parts, scene.parts, "{} seed {seed}", preset.name());
            }
        }
    }

    #[test]
    fn a_part_on_top_of_a_taken_one_falls_and_one_beside_it_stays() {
        let nut = PartKind::M8_NUT;
        let config = SceneConfig { nuts: 0, ..SceneConfig::new(Preset::Lighting, 1) };
        let mut scene = Scene::generate(config);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut drop = |scene: &mut Scene, x: f64, y: f64| {
            let part = Scene::drop_part(&mut rng, &scene.parts, nut, (x, y, None), Preset::Lighting, None);
            scene.parts.push(part);
        };
        drop(&mut scene, 60.0, 60.0); // 0: on the table
        drop(&mut scene, 120.0, 60.0); // 1: on the table, far away
        drop(&mut scene, 62.0, 61.0); // 2: on top of 0
        let (beside, on_top) = (scene.parts[1], scene.parts[2]);
        assert!(on_top.pose.position.z > scene.parts[0].pose.position.z + 3.0, "stacked");
        scene.pick(0, true, &mut ChaCha8Rng::seed_from_u64(4)).expect("taken");
        assert_eq!(scene.parts[0], beside, "the far part stays exactly");
        let fallen = scene.parts[1];
        assert_eq!((fallen.pose.position.x, fallen.pose.position.y), (62.0, 61.0), "falls straight down");
        assert!(fallen.pose.position.z < on_top.pose.position.z - 3.0, "{:?} fell", fallen.pose.position);
        assert!(fallen.pose.position.z < nut.thickness(), "onto the table");
    }

    #[test]
    fn a_part_moving_in_the_bin_slides_off_a_steep_stack() {
        let nut = PartKind::M8_NUT;
        let mut placed = Vec::new();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for k in 0..6 {
            // A tall, narrow stack, as generation may leave one.
            let offset = 1.5 * f64::from(k % 2);
            placed.push(Scene::drop_part(
                &mut rng,
                &placed,
                nut,
                (80.0 + offset, 80.0, None),
                Preset::Lighting,
                None,
            ));
        }
        let reach = nut.bounding_radius() * 0.8;
        let slope = |x: f64, y: f64, yaw: f64| Support::under(&placed, nut, x, y, yaw).slope(nut);
        let (mut steep, mut slid) = (0, 0);
        for seed in 0..20 {
            // On the stack's flank: steep ground under the rim.
            let (x, y) = (80.0 + reach * 1.1, 80.0);
            let mut r = ChaCha8Rng::seed_from_u64(seed);
            let yaw = ChaCha8Rng::seed_from_u64(seed).random_range(0.0..std::f64::consts::TAU);
            if slope(x, y, yaw) <= REPOSE_ANGLE {
                continue;
            }
            steep += 1;
            let part =
                Scene::drop_part(&mut r, &placed, nut, (x, y, None), Preset::Lighting, Some((188.0, 141.0)));
            let (px, py) = (part.pose.position.x, part.pose.position.y);
            assert!(slope(px, py, part.pose.yaw) <= REPOSE_ANGLE, "seed {seed}: rests at ({px}, {py})");
            slid += usize::from((px - x).hypot(py - y) > 1.0);
        }
        assert!(steep >= 5 && slid == steep, "{slid} of {steep} steep drops slid");
    }

    #[test]
    fn extreme_aspect_ratios_do_not_panic() {
        for (width, height) in [(4096, 64), (64, 4096), (64, 64)] {
            for preset in Preset::ALL {
                let mut scene =
                    Scene::generate(SceneConfig { width, height, nuts: 5, ..SceneConfig::new(preset, 1) });
                let mut rng = ChaCha8Rng::seed_from_u64(1);
                scene.pick(0, false, &mut rng);
                assert!(!scene.parts.is_empty());
            }
        }
    }

    #[test]
    fn clustered_nuts_touch_their_neighbours_and_mostly_lie_flat() {
        let (mut touching, mut flat, mut total) = (0, 0, 0);
        for seed in 0..10 {
            let scene = Scene::generate(SceneConfig::new(Preset::Clustered, seed));
            for (i, p) in scene.parts.iter().enumerate() {
                let nearest = scene
                    .parts
                    .iter()
                    .enumerate()
                    .filter(|&(j, _)| j != i)
                    .map(|(_, q)| {
                        (q.pose.position.x - p.pose.position.x).hypot(q.pose.position.y - p.pose.position.y)
                    })
                    .fold(f64::INFINITY, f64::min);
                touching += usize::from(nearest < 1.3 * 13.0);
                flat += usize::from(p.pose.tilt < 25f64.to_radians());
                total += 1;
            }
        }
        assert!(touching * 10 >= total * 8, "{touching} of {total} touch a neighbour");
        assert!(flat * 10 >= total * 6, "{flat} of {total} lie flat");
        let scattered = Scene::generate(SceneConfig::new(Preset::Lighting, 0));
        assert_ne!(scattered.parts, Scene::generate(SceneConfig::new(Preset::Clustered, 0)).parts);
    }

    #[test]
    fn parts_rest_on_what_is_below() {
        let scene = Scene::generate(SceneConfig::new(Preset::Overlap, 11));
        for p in &scene.parts {
            assert!(p.pose.position.z > 0.0 && p.pose.position.z < 60.0, "{:?}", p.pose.position);
        }
        assert!(scene.parts.iter().any(|p| p.pose.tilt > 0.2), "overlapping parts lean");
    }
}
