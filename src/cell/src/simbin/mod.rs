//! The simulated bin: a [`sim`] scene that the simulated camera renders and
//! the simulated arm picks from. It knows the true camera-to-robot map (so
//! it can lay out calibration markers), decides each grasp from the
//! scene's ground truth, and counts what reached the container.

use image::GrayImage;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use sim::occlusion::Occluders;
use sim::render::{render, Rendered, NO_PART};
use sim::scene::{Scene, SceneConfig};
use sim::truth::ground_truth;

use crate::calibration::PointPair;
use dobot::simulated::Workcell;

mod config;
pub mod reach;
pub use config::{SimBinConfig, SimSection, BELLOWS_TRAVEL_MM, SPRING_TRAVEL_MM};

/// Height of the table (the bin's floor) in robot z, mm.
pub const TABLE_Z_MM: f64 = -55.0;

/// A rendered frame as the simulated camera delivers it: BT.601 gray.
pub fn gray_frame(r: &Rendered) -> GrayImage {
    let (w, h) = (r.width as u32, r.height as u32);
    GrayImage::from_raw(w, h, sim::export::to_gray(r)).unwrap_or_else(|| GrayImage::new(w, h))
}

/// Height above the table of the calibration markers on a styled bin's
/// (perspective) camera, mm: at about a nut's top, so the calibration's
/// plane is where picks happen.
pub const MARKER_HEIGHT_MM: f64 = 6.5;

/// Radius of the suction cup's seal on a part's face, mm.
pub const CUP_SEAL_RADIUS_MM: f64 = 6.0;

/// Largest share of the seal area that another part may cover.
pub const MAX_COVERED_SEAL: f64 = 0.1;

/// What happened at the last grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspOutcome {
    /// Whether a part was taken.
    pub success: bool,
    /// Why, in words.
    pub reason: String,
    /// Distance from the part's grasp point, mm, when a part was under the cup.
    pub distance_mm: Option<f64>,
}

/// The simulated bin.
#[derive(Debug)]
pub struct SimBin {
    scene: Scene,
    rendered: Option<Rendered>,
    /// The right eye's gray frame of the scene as it lies now.
    right: Option<GrayImage>,
    rng: ChaCha8Rng,
    config: SimBinConfig,
    initial_nuts: usize,
    held: Option<sim::parts::Part>,
    moved: usize,
    last: Option<GraspOutcome>,
    frames: u64,
}

/// The true map from workspace millimetres (the scene's frame) to robot
/// millimetres: the bin (of `bin_mm`, [`Scene::bin_mm`]) centred 220 mm in
/// front of the arm, turned 92°.
pub fn workspace_to_robot(bin_mm: (f64, f64), [x, y]: [f64; 2]) -> [f64; 2] {
    let (cx, cy) = (bin_mm.0 / 2.0, bin_mm.1 / 2.0);
    let (dx, dy) = (x - cx, y - cy);
    let t = 92f64.to_radians();
    [220.0 + t.cos() * dx - t.sin() * dy, t.sin() * dx + t.cos() * dy]
}

/// The inverse of [`workspace_to_robot`].
pub fn robot_to_workspace(bin_mm: (f64, f64), [x, y]: [f64; 2]) -> [f64; 2] {
    let (cx, cy) = (bin_mm.0 / 2.0, bin_mm.1 / 2.0);
    let (dx, dy) = (x - 220.0, y);
    let t = 92f64.to_radians();
    [cx + t.cos() * dx + t.sin() * dy, cy - t.sin() * dx + t.cos() * dy]
}

impl SimBin {
    /// A freshly filled bin.
    pub fn new(config: SimBinConfig) -> Result<Self, String> {
        let preset = config.preset()?;
        if config.width < 64 || config.height < 64 || config.width > 4096 || config.height > 4096 {
            return Err(format!("frame {}x{} outside 64..=4096", config.width, config.height));
        }
        let scene_config = SceneConfig {
            nuts: config.nuts,
            width: config.width,
            height: config.height,
            ..SceneConfig::styled(preset, config.style()?, config.seed)
        };
        let scene = Scene::generate(scene_config);
        let initial_nuts = Self::count_nuts(&scene);
        Ok(Self {
            scene,
            rendered: None,
            right: None,
            rng: ChaCha8Rng::seed_from_u64(config.seed ^ 0x5eed),
            config,
            initial_nuts,
            held: None,
            moved: 0,
            last: None,
            frames: 0,
        })
    }

    fn count_nuts(scene: &Scene) -> usize {
        scene.parts.iter().filter(|p| p.kind.class() == sim::parts::PartClass::Nut).count()
    }

    fn rendered(&mut self) -> &Rendered {
        self.rendered.get_or_insert_with(|| render(&self.scene))
    }

    /// The frame the camera sees now.
    pub fn capture(&mut self) -> GrayImage {
        self.frames += 1;
        gray_frame(self.rendered())
    }

    /// Both eyes of the bin's stereo camera as they see it now (`None` for
    /// the paper style's overhead camera, which has no second eye). The
    /// left frame is [`Self::capture`]'s; the right eye, with sensor noise
    /// of its own, is rendered once per change of the scene.
    pub fn capture_stereo(&mut self) -> Option<(GrayImage, GrayImage)> {
        if self.right.is_none() {
            self.right = Some(gray_frame(&sim::stereo::render_right(&self.scene)?));
        }
        let right = self.right.clone()?;
        Some((self.capture(), right))
    }

    /// Forgets the frames rendered of the scene before it changed.
    fn scene_changed(&mut self) {
        self.rendered = None;
        self.right = None;
    }

    /// The stereo rig of the bin's camera (`None` in the paper style).
    pub fn stereo_rig(&self) -> Option<sim::stereo::StereoRig> {
        sim::stereo::rig(&self.scene)
    }

    /// The scene as it lies now.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The ground truth of the scene as it lies now: each part's box,
    /// visible fraction, tilt, grasp point and whether it is graspable
    /// (rendered afresh; [`sim::truth::ground_truth`]).
    pub fn truth(&self) -> Vec<sim::truth::PartTruth> {
        ground_truth(&self.scene, &render(&self.scene))
    }

    /// Frames captured so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Nuts still in the bin.
    pub fn nuts_left(&self) -> usize {
        Self::count_nuts(&self.scene)
    }

    /// Nuts in the bin at the start.
    pub fn initial_nuts(&self) -> usize {
        self.initial_nuts
    }

    /// Nuts that reached the container.
    pub fn moved(&self) -> usize {
        self.moved
    }

    /// The last grasp's outcome, taken (so each is read once).
    pub fn take_outcome(&mut self) -> Option<GraspOutcome> {
        self.last.take()
    }

    /// Where pixel `(u, v)` sees the calibration plane, workspace mm: the
    /// table for the paper style's overhead camera, [`MARKER_HEIGHT_MM`]
    /// up for a styled bin's pinhole.
    fn pixel_to_workspace(&self, [u, v]: [f64; 2]) -> [f64; 2] {
        match self.scene.camera() {
            sim::camera::Camera::Overhead { ppm } => [u / ppm, v / ppm],
            sim::camera::Camera::Pinhole(c) => {
                let p = c.on_plane(u, v, MARKER_HEIGHT_MM).unwrap_or_default();
                [p.x, p.y]
            }
        }
    }

    /// Robot XY of a pixel, by the true map.
    pub fn pixel_to_robot(&self, pixel: [f64; 2]) -> [f64; 2] {
        workspace_to_robot(self.scene.bin_mm, self.pixel_to_workspace(pixel))
    }

    /// The bin's floor in robot XY, mm (corners in order), cut to the
    /// arm's reach ([`reach::clip_to_reach`]): the workspace an integrator
    /// gives the calibration, reaching past the markers, which sit inset
    /// from the bin's walls.
    pub fn floor_polygon(&self) -> Vec<[f64; 2]> {
        let (w, h) = self.scene.bin_mm;
        let floor =
            [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]].map(|c| workspace_to_robot(self.scene.bin_mm, c));
        reach::clip_to_reach(&floor)
    }

    /// Calibration markers on a `grid`×`grid` lattice inset `inset_px` from
    /// the edges, with the robot XY read off a jogged arm (`noise_mm`
    /// standard deviation per axis).
    pub fn marker_pairs(&self, grid: usize, inset_px: f64, noise_mm: f64, seed: u64) -> Vec<PointPair> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let normal = Normal::new(0.0, noise_mm.max(0.0)).ok();
        let (w, h) = (self.scene.config.width as f64, self.scene.config.height as f64);
        let steps = grid.max(2);
        let mut pairs = Vec::new();
        for j in 0..steps {
            for i in 0..steps {
                let u = inset_px + (w - 2.0 * inset_px) * i as f64 / (steps - 1) as f64;
                let v = inset_px + (h - 2.0 * inset_px) * j as f64 / (steps - 1) as f64;
                let [x, y] = self.pixel_to_robot([u, v]);
                let (nx, ny) = normal.map_or((0.0, 0.0), |n| (n.sample(&mut rng), n.sample(&mut rng)));
                pairs.push(PointPair { pixel: [u, v], robot_mm: [x + nx, y + ny] });
            }
        }
        pairs
    }

    fn grasp_at(&mut self, at: [f32; 3]) -> GraspOutcome {
        let miss =
            |reason: &str, distance_mm| GraspOutcome { success: false, reason: reason.into(), distance_mm };
        if self.held.is_some() {
            return miss("the effector already holds a part", None);
        }
        let [wx, wy] = robot_to_workspace(self.scene.bin_mm, [f64::from(at[0]), f64::from(at[1])]);
        if !self.inside_bin(wx, wy) {
            return miss("outside the bin", None);
        }
        let scene = self.scene.clone();
        let rendered = self.rendered().clone();
        let truth = ground_truth(&scene, &rendered);
        let near = |t: &&sim::truth::PartTruth| {
            t.visible_pixels > 0
                && (t.grasp_mm[0] - wx).hypot(t.grasp_mm[1] - wy) <= self.config.grasp_tolerance_mm
        };
        // The highest part whose grasp point is within reach of the cup, else
        // the part seen under it (a nut's grasp point is over its hole).
        let under =
            truth.iter().filter(near).max_by(|a, b| a.grasp_mm[2].total_cmp(&b.grasp_mm[2])).or_else(|| {
                let id = self.seen_from_above(&rendered, wx, wy)?;
                truth.get(id)
            });
        let Some(t) = under else { return miss("nothing under the cup", None) };
        let id = t.index;
        let distance = (t.grasp_mm[0] - wx).hypot(t.grasp_mm[1] - wy);
        let top_z = TABLE_Z_MM + t.grasp_mm[2];
        let z = f64::from(at[2]);
        let outcome = if z > top_z + 2.0 {
            miss("the cup stopped above the part", Some(distance))
        } else if z < top_z - self.config.cup_travel_mm {
            miss("the cup pressed past its travel", Some(distance))
        } else if t.class != sim::parts::PartClass::Nut {
            miss("not a nut", Some(distance))
        } else if t.tilt_deg > sim::truth::MAX_GRASP_TILT_DEG {
            miss("the nut is tilted too far", Some(distance))
        } else if self.covered_fraction(&rendered, t.index, [t.grasp_mm[0], t.grasp_mm[1]]) > MAX_COVERED_SEAL
        {
            miss("another part lies on it", Some(distance))
        } else if distance > self.config.grasp_tolerance_mm {
            miss("off the grasp point", Some(distance))
        } else if self.rng.random_bool(self.config.slip_probability.clamp(0.0, 1.0)) {
            miss("slipped", Some(distance))
        } else {
            GraspOutcome { success: true, reason: "grasped".into(), distance_mm: Some(distance) }
        };
        let index = id;
        if outcome.success {
            self.held = self.scene.pick(index, true, &mut self.rng);
        } else if outcome.reason == "another part lies on it" {
            // The cup comes down on the part on top and shoves it aside.
            if let Some(top) = self.top_cover(&rendered, index, [t.grasp_mm[0], t.grasp_mm[1]]) {
                let p = self.scene.parts[top].pose.position;
                let (dx, dy) = (p.x - t.grasp_mm[0], p.y - t.grasp_mm[1]);
                let norm = dx.hypot(dy).max(1e-6);
                let push = self.rng.random_range(8.0..12.0);
                self.scene.nudge(top, dx / norm * push, dy / norm * push, &mut self.rng);
            }
        } else {
            self.scene.pick(index, false, &mut self.rng);
        }
        self.scene_changed();
        outcome
    }
}

impl SimBin {
    /// Whether workspace point `(x, y)` mm lies inside the bin.
    fn inside_bin(&self, x: f64, y: f64) -> bool {
        match self.scene.camera() {
            // The paper style's bin is its frame (as it always was, in pixels).
            sim::camera::Camera::Overhead { ppm } => {
                let (px, py) = ((x * ppm).floor(), (y * ppm).floor());
                px >= 0.0
                    && py >= 0.0
                    && px < self.scene.config.width as f64
                    && py < self.scene.config.height as f64
            }
            sim::camera::Camera::Pinhole(_) => {
                let (w, h) = self.scene.bin_mm;
                (0.0..w).contains(&x) && (0.0..h).contains(&y)
            }
        }
    }

    /// The part seen first looking straight down at workspace `(x, y)`:
    /// the overhead frame's id there, or for a styled bin (whose frame is
    /// a perspective view) the pile itself.
    fn seen_from_above(&self, rendered: &Rendered, x: f64, y: f64) -> Option<usize> {
        match self.scene.camera() {
            sim::camera::Camera::Overhead { ppm } => {
                let (px, py) = ((x * ppm).floor(), (y * ppm).floor());
                if px < 0.0 || py < 0.0 || px >= rendered.width as f64 || py >= rendered.height as f64 {
                    return None;
                }
                let id = rendered.part_ids[py as usize * rendered.width + px as usize];
                (id != NO_PART).then_some(id as usize)
            }
            sim::camera::Camera::Pinhole(_) => Occluders::new(&self.scene.parts).top_at(x, y).map(|(i, _)| i),
        }
    }

    /// The part seen first from above at each sample point of part
    /// `index`'s face within the cup's seal radius of `centre_mm` (the
    /// disk, or with `square` the square around it): the overhead frame's
    /// pixel centres, or a 0.3 mm grid on a styled bin.
    fn seal_samples(
        &self,
        rendered: &Rendered,
        index: usize,
        centre_mm: [f64; 2],
        square: bool,
    ) -> Vec<Option<usize>> {
        let Some(part) = self.scene.parts.get(index) else { return Vec::new() };
        let overhead = match self.scene.camera() {
            sim::camera::Camera::Overhead { ppm } => Some(ppm),
            sim::camera::Camera::Pinhole(_) => None,
        };
        let step = overhead.map_or(0.3, |ppm| 1.0 / ppm);
        let occluders = Occluders::new(&self.scene.parts);
        let r = CUP_SEAL_RADIUS_MM;
        let cells =
            |c: f64| ((c - r) / step).floor().max(0.0) as usize..((c + r) / step).ceil().max(0.0) as usize;
        let mut out = Vec::new();
        for py in cells(centre_mm[1]) {
            for px in cells(centre_mm[0]) {
                if overhead.is_some() && (px >= rendered.width || py >= rendered.height) {
                    continue;
                }
                let (x, y) = ((px as f64 + 0.5) * step, (py as f64 + 0.5) * step);
                let outside = !square && (x - centre_mm[0]).hypot(y - centre_mm[1]) > r;
                if outside || part.hit_from_above(x, y).is_none() {
                    continue;
                }
                out.push(match overhead {
                    Some(_) => Some(rendered.part_ids[py * rendered.width + px])
                        .filter(|id| *id != NO_PART)
                        .map(|id| id as usize),
                    None => occluders.top_at(x, y).map(|(i, _)| i),
                });
            }
        }
        out
    }

    /// The part seen most over part `index`'s face near `centre_mm`, if any.
    fn top_cover(&self, rendered: &Rendered, index: usize, centre_mm: [f64; 2]) -> Option<usize> {
        let mut counts = std::collections::HashMap::<usize, usize>::new();
        for id in self.seal_samples(rendered, index, centre_mm, true).into_iter().flatten() {
            if id != index {
                *counts.entry(id).or_default() += 1;
            }
        }
        counts.into_iter().max_by_key(|(id, n)| (*n, *id)).map(|(id, _)| id)
    }

    /// Share of part `index`'s face within the cup's seal radius of
    /// `centre_mm` that another part covers (1.0 when none of it is face).
    fn covered_fraction(&self, rendered: &Rendered, index: usize, centre_mm: [f64; 2]) -> f64 {
        let samples = self.seal_samples(rendered, index, centre_mm, false);
        if samples.is_empty() {
            return 1.0;
        }
        samples.iter().filter(|id| **id != Some(index)).count() as f64 / samples.len() as f64
    }
}

/// Half-width of the swath a sweeping tool clears, mm.
pub const SWEEP_RADIUS_MM: f64 = 9.0;

impl Workcell for SimBin {
    fn swept(&mut self, from: [f32; 3], to: [f32; 3]) {
        // Only a tool low enough to touch the parts pushes them.
        if f64::from(from[2].max(to[2])) > TABLE_Z_MM + 25.0 {
            return;
        }
        let a = robot_to_workspace(self.scene.bin_mm, [f64::from(from[0]), f64::from(from[1])]);
        let b = robot_to_workspace(self.scene.bin_mm, [f64::from(to[0]), f64::from(to[1])]);
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let length = dx.hypot(dy);
        if length < 1e-6 {
            return;
        }
        let (ux, uy) = (dx / length, dy / length);
        // From the top of the pile down, so indices below stay valid.
        for index in (0..self.scene.parts.len()).rev() {
            let p = self.scene.parts[index].pose.position;
            let (rx, ry) = (p.x - a[0], p.y - a[1]);
            let along = rx * ux + ry * uy;
            let across = rx * -uy + ry * ux;
            if !(0.0..=length).contains(&along) || across.abs() > SWEEP_RADIUS_MM {
                continue;
            }
            // Pushed out of the swath, to the side it was on, and a little along.
            let side = if across >= 0.0 { 1.0 } else { -1.0 };
            let out = SWEEP_RADIUS_MM - across.abs() + self.rng.random_range(2.0..6.0);
            let forward = self.rng.random_range(0.0..4.0);
            self.scene.nudge(
                index,
                -uy * side * out + ux * forward,
                ux * side * out + uy * forward,
                &mut self.rng,
            );
        }
        self.scene_changed();
    }

    fn grasp(&mut self, at: [f32; 3]) {
        let outcome = self.grasp_at(at);
        tracing::debug!(?at, ?outcome, "simulated grasp");
        self.last = Some(outcome);
    }

    fn release(&mut self, at: [f32; 3]) {
        if let Some(part) = self.held.take() {
            let [wx, wy] = robot_to_workspace(self.scene.bin_mm, [f64::from(at[0]), f64::from(at[1])]);
            if self.inside_bin(wx, wy) {
                // Released over the bin: the part falls back in.
                self.scene.parts.push(part);
                self.scene_changed();
            } else if part.kind.class() == sim::parts::PartClass::Nut {
                self.moved += 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_true_map_round_trips_and_stays_in_reach() {
        let config = SceneConfig::new(sim::scene::Preset::Overlap, 1);
        for p in [[0.0, 0.0], [188.0, 141.0], [50.0, 100.0]] {
            let back = robot_to_workspace(config.size_mm(), workspace_to_robot(config.size_mm(), p));
            assert!((back[0] - p[0]).abs() < 1e-9 && (back[1] - p[1]).abs() < 1e-9);
            let r = workspace_to_robot(config.size_mm(), p);
            assert!((130.0..320.0).contains(&r[0].hypot(r[1])), "{r:?} reachable");
        }
    }

    #[test]
    fn grasping_a_graspable_nut_on_its_grasp_point_takes_it_to_the_container() {
        let mut bin =
            SimBin::new(SimBinConfig { slip_probability: 0.0, ..SimBinConfig::default() }).expect("bin");
        let scene = bin.scene.clone();
        let rendered = bin.rendered().clone();
        let t = ground_truth(&scene, &rendered).into_iter().find(|t| t.graspable).expect("a graspable nut");
        let ppm = scene.config.pixels_per_mm();
        let [x, y] = bin.pixel_to_robot([t.grasp_mm[0] * ppm, t.grasp_mm[1] * ppm]);
        let z = (TABLE_Z_MM + t.grasp_mm[2] - 3.0) as f32;
        bin.grasp([x as f32, y as f32, z]);
        let outcome = bin.take_outcome().expect("an outcome");
        assert!(outcome.success, "{outcome:?}");
        assert_eq!(bin.nuts_left(), 24);
        bin.release([200.0, 200.0, 0.0]);
        assert_eq!(bin.moved(), 1);
        // Nothing at the robot base's side of the table.
        bin.grasp([140.0, -90.0, -50.0]);
        assert!(!bin.take_outcome().expect("an outcome").success);
    }

    #[test]
    fn the_stock_cup_fails_where_the_spring_compensator_gives() {
        // A nut's top is at z; the table-plane pick comes down 10 mm lower.
        let pick_10mm_low = |travel| {
            let config =
                SimBinConfig { slip_probability: 0.0, cup_travel_mm: travel, ..SimBinConfig::default() };
            let mut bin = SimBin::new(config).expect("bin");
            let (scene, rendered) = (bin.scene.clone(), bin.rendered().clone());
            let t =
                ground_truth(&scene, &rendered).into_iter().find(|t| t.graspable).expect("a graspable nut");
            let ppm = scene.config.pixels_per_mm();
            let [x, y] = bin.pixel_to_robot([t.grasp_mm[0] * ppm, t.grasp_mm[1] * ppm]);
            bin.grasp([x as f32, y as f32, (TABLE_Z_MM + t.grasp_mm[2] - 10.0) as f32]);
            bin.take_outcome().expect("an outcome")
        };
        assert!(pick_10mm_low(SPRING_TRAVEL_MM).success);
        let stock = pick_10mm_low(BELLOWS_TRAVEL_MM);
        assert!(!stock.success && stock.reason.contains("past its travel"), "{stock:?}");
    }

    #[test]
    fn a_styled_bin_is_calibrated_through_its_camera_and_picked_by_the_pile() {
        let config =
            SimBinConfig { style: "held_out".into(), slip_probability: 0.0, ..SimBinConfig::default() };
        let mut bin = SimBin::new(config).expect("bin");
        assert!(bin.scene.look.is_some());
        let pairs = bin.marker_pairs(4, 24.0, 0.0, 1);
        let calibration = crate::calibration::Calibration::fit(
            crate::calibration::MapKind::Homography,
            &pairs,
            [640, 480],
            None,
            None,
            [-60.0, 100.0],
        )
        .expect("fits");
        // The held-out lens is distorted: a homography holds to a couple of millimetres.
        assert!(calibration.residuals.max_mm < 3.0, "{:?}", calibration.residuals);
        let camera = bin.scene.camera();
        let ppm = camera.pixels_per_mm_at(320.0, 240.0, MARKER_HEIGHT_MM);
        assert!(
            (calibration.pixels_per_mm() / ppm - 1.0).abs() < 0.03,
            "{} vs {ppm}",
            calibration.pixels_per_mm()
        );
        let scene = bin.scene.clone();
        let rendered = bin.rendered().clone();
        let truth = ground_truth(&scene, &rendered);
        let t =
            truth.iter().find(|t| t.graspable && t.grasp_mm[2] < 9.0).expect("a graspable nut on the table");
        let [x, y] = workspace_to_robot(scene.bin_mm, [t.grasp_mm[0], t.grasp_mm[1]]);
        bin.grasp([x as f32, y as f32, (TABLE_Z_MM + t.grasp_mm[2] - 3.0) as f32]);
        assert!(bin.take_outcome().expect("an outcome").success);
        // A nut another part lies on (over a fifth of the cup's seal, by
        // the pile, not by the view) is not taken.
        let overlap = SimBinConfig {
            style: "held_out".into(),
            preset: "overlap".into(),
            slip_probability: 0.0,
            ..SimBinConfig::default()
        };
        let mut fresh = SimBin::new(overlap).expect("bin");
        let (scene, rendered) = (fresh.scene.clone(), fresh.rendered().clone());
        let truth = ground_truth(&scene, &rendered);
        let covered = truth.iter().find(|c| {
            c.class == sim::parts::PartClass::Nut
                && fresh.covered_fraction(&rendered, c.index, [c.grasp_mm[0], c.grasp_mm[1]])
                    > 2.0 * MAX_COVERED_SEAL
        });
        let c = covered.expect("a covered nut in the held-out overlap bin of seed 1");
        let [x, y] = workspace_to_robot(scene.bin_mm, [c.grasp_mm[0], c.grasp_mm[1]]);
        fresh.grasp([x as f32, y as f32, (TABLE_Z_MM + c.grasp_mm[2] - 3.0) as f32]);
        let outcome = fresh.take_outcome().expect("an outcome");
        assert!(!outcome.success, "{outcome:?}");
        assert!(SimBin::new(SimBinConfig { style: "photoreal".into(), ..SimBinConfig::default() }).is_err());
    }
}
