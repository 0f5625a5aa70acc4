//! Rendered scenes against their ground truth.

mod common;

use sim::geometry::{Pose, Vec3};
use sim::parts::{Part, PartClass, PartKind};
use sim::render::{render, NO_PART};
use sim::scene::{Preset, Scene, SceneConfig};
use sim::truth::ground_truth;

#[test]
fn same_preset_and_seed_give_identical_bytes() {
    for preset in Preset::ALL {
        let config = SceneConfig::new(preset, 42);
        let (a, b) = (render(&Scene::generate(config)), render(&Scene::generate(config)));
        assert_eq!(a, b, "{preset:?}");
        let c = render(&Scene::generate(SceneConfig::new(preset, 43)));
        assert_ne!(a.rgb, c.rgb, "{preset:?}: another seed, another scene");
    }
}

#[test]
fn visible_boxes_are_tight_around_each_mask() {
    let scene = Scene::generate(SceneConfig::new(Preset::Overlap, 5));
    let frame = render(&scene);
    let truth = ground_truth(&scene, &frame);
    for t in &truth {
        let (bounds, count) = common::mask_bounds(&frame, t.index);
        assert_eq!(t.visible_box, bounds, "part {}", t.index);
        assert_eq!(t.visible_pixels, count);
        assert!(t.visible_fraction <= 1.0 && t.silhouette_pixels >= t.visible_pixels);
    }
    assert!(truth.iter().any(|t| t.visible_fraction < 0.9), "an overlap scene hides parts");
}

#[test]
fn grasp_points_lie_on_their_nuts() {
    let scene = Scene::generate(SceneConfig::new(Preset::Poses, 8));
    let frame = render(&scene);
    let truth = ground_truth(&scene, &frame);
    let graspable: Vec<_> = truth.iter().filter(|t| t.graspable).collect();
    assert!(graspable.len() >= 5, "only {} graspable nuts", graspable.len());
    for t in graspable {
        let [x1, y1, x2, y2] = t.visible_box.expect("graspable nuts are visible");
        let [gx, gy] = t.grasp_px;
        assert!(gx > x1 as f64 && gx < x2 as f64 && gy > y1 as f64 && gy < y2 as f64, "{t:?}");
        // The metal ring around the hole surrounds the grasp point.
        let ring = (0..16).filter(|k| {
            let a = f64::from(*k) * std::f64::consts::TAU / 16.0;
            let (x, y) = ((gx + 16.0 * a.cos()) as usize, (gy + 16.0 * a.sin()) as usize);
            frame.part_ids[y * frame.width + x] == t.index as u32
        });
        assert!(ring.count() >= 12, "part {} is not around its grasp point", t.index);
        assert_eq!(t.class, PartClass::Nut);
    }
}

#[test]
fn the_higher_part_occludes_the_lower() {
    let mut scene = Scene::generate(SceneConfig { nuts: 0, ..SceneConfig::new(Preset::Poses, 1) });
    let flat = |x: f64, z: f64| Part {
        kind: PartKind::M8_NUT,
        pose: Pose::new(Vec3::new(x, 60.0, z), 0.0, 0.0, 0.0),
    };
    // The second nut lies 8 mm to the right, 6.5 mm higher: on top.
    scene.parts = vec![flat(80.0, 3.25), flat(88.0, 9.75)];
    let frame = render(&scene);
    let ppm = scene.config.pixels_per_mm();
    // Nut 0's metal spans 83.4..86.5 mm in x, nut 1's left ring 81.5..84.6.
    let overlap = ((84.0 * ppm) as usize, (60.0 * ppm) as usize);
    assert_eq!(frame.part_ids[overlap.1 * frame.width + overlap.0], 1);
    let truth = ground_truth(&scene, &frame);
    assert!(truth[1].top_most && truth[1].visible_fraction == 1.0);
    assert!(!truth[0].top_most && truth[0].visible_fraction < 1.0);
    assert!(!truth[0].graspable && truth[1].graspable);
    // Through the top nut's hole (84.6..91.4 mm) we see the lower nut.
    let hole = ((85.5 * ppm) as usize, (60.0 * ppm) as usize);
    assert_eq!(frame.part_ids[hole.1 * frame.width + hole.0], 0);
    let table = ((89.0 * ppm) as usize, (60.0 * ppm) as usize);
    assert_eq!(frame.part_ids[table.1 * frame.width + table.0], NO_PART);
}

#[test]
fn crops_are_centred_on_their_nuts_and_labels_only_graspable_nuts() {
    let scene = Scene::generate(SceneConfig::new(Preset::Coins, 21));
    let frame = render(&scene);
    let truth = ground_truth(&scene, &frame);
    let crops = sim::export::grasp_crops(&frame, &truth, 64);
    assert!(!crops.is_empty());
    for crop in &crops {
        assert_eq!(crop.pixels.len(), 64 * 64);
        // The centre of the crop is the grasp point: the nut's metal ring
        // surrounds it at 16 px on every side.
        let ring = (0..16).filter(|k| {
            let a = f64::from(*k) * std::f64::consts::TAU / 16.0;
            let (x, y) =
                (crop.x + (32.0 + 16.0 * a.cos()) as usize, crop.y + (32.0 + 16.0 * a.sin()) as usize);
            frame.part_ids[y * frame.width + x] == crop.index as u32
        });
        assert!(ring.count() >= 12, "crop of part {} is off-centre", crop.index);
        assert!(truth[crop.index].graspable);
    }
    let labels = sim::export::yolo_labels(&truth, frame.width, frame.height);
    assert_eq!(labels.len(), truth.iter().filter(|t| t.graspable).count());
    assert!(truth.iter().any(|t| t.class == PartClass::Coin && !t.graspable));
    for line in labels {
        let fields: Vec<f64> = line.split(' ').map(|f| f.parse().expect("numbers")).collect();
        assert_eq!(fields[0], 0.0);
        assert!(fields[1..].iter().all(|v| (0.0..=1.0).contains(v)), "{line}");
    }
}

#[test]
fn a_stacked_bin_has_graspable_nuts_on_other_nuts() {
    let mut heights = Vec::new();
    for seed in [3, 4] {
        let scene = Scene::generate(SceneConfig::new(Preset::Stacked, seed));
        let truth = ground_truth(&scene, &render(&scene));
        heights.extend(truth.iter().filter(|t| t.graspable).map(|t| t.grasp_mm[2]));
    }
    let on_table = heights.iter().filter(|z| **z < 9.0).count();
    let stacked = heights.iter().filter(|z| **z > 11.0).count();
    assert!(on_table >= 2 && stacked >= 4, "graspable top faces at {heights:?} mm");
}
