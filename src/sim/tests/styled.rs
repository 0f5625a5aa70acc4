//! Styled scenes (a pinhole camera, lights with shadows, drawn looks)
//! against their ground truth and the physics of the picture.

mod common;

use sim::camera::Camera;
use sim::export::{template_crops, to_gray, TEMPLATE_PIXELS_PER_MM};
use sim::geometry::{Pose, Vec3};
use sim::look::{Effects, Floor, FloorFamily, Light, Style};
use sim::parts::{Part, PartClass, PartKind, Surface};
use sim::render::{render, NO_PART};
use sim::scene::{Preset, Scene, SceneConfig};
use sim::truth::ground_truth;

fn styled(preset: Preset, style: Style, seed: u64) -> Scene {
    Scene::generate(SceneConfig::styled(preset, style, seed))
}

#[test]
fn a_style_and_a_seed_give_one_picture() {
    for style in [Style::Randomized, Style::HeldOut] {
        let a = render(&styled(Preset::Poses, style, 7));
        assert_eq!(a, render(&styled(Preset::Poses, style, 7)), "{style:?}");
        assert_ne!(a.rgb, render(&styled(Preset::Poses, style, 8)).rgb);
    }
    let paper = Scene::generate(SceneConfig::new(Preset::Poses, 7));
    assert!(paper.look.is_none() && matches!(paper.camera(), Camera::Overhead { .. }));
}

#[test]
fn visible_boxes_are_tight_and_grasp_points_lie_on_their_nuts() {
    let mut graspable = 0;
    for (preset, style, seed) in [(Preset::Overlap, Style::Randomized, 3), (Preset::Coins, Style::HeldOut, 4)]
    {
        let scene = styled(preset, style, seed);
        let frame = render(&scene);
        let truth = ground_truth(&scene, &frame);
        for t in &truth {
            let (bounds, count) = common::mask_bounds(&frame, t.index);
            assert_eq!(t.visible_box, bounds, "part {}", t.index);
            assert_eq!(t.visible_pixels, count);
            assert!(t.silhouette_pixels >= t.visible_pixels);
        }
        let camera = scene.camera();
        for t in truth.iter().filter(|t| t.graspable) {
            graspable += 1;
            assert_eq!(t.class, PartClass::Nut);
            let [gx, gy] = t.grasp_px;
            let ppm = camera.pixels_per_mm_at(gx, gy, t.grasp_mm[2]);
            // The metal ring around the hole (about 5 mm out) surrounds the grasp point.
            let ring = (0..16).filter(|k| {
                let a = f64::from(*k) * std::f64::consts::TAU / 16.0;
                let (x, y) = ((gx + 5.0 * ppm * a.cos()) as usize, (gy + 5.0 * ppm * a.sin()) as usize);
                x < frame.width && y < frame.height && frame.part_ids[y * frame.width + x] == t.index as u32
            });
            assert!(ring.count() >= 11, "{style:?} part {} is not around its grasp point", t.index);
        }
    }
    assert!(graspable >= 10, "{graspable} graspable nuts");
}

#[test]
fn off_axis_parts_show_their_sides_and_higher_parts_look_larger() {
    let scene = styled(Preset::Poses, Style::Randomized, 11);
    let Camera::Pinhole(camera) = scene.camera() else { panic!("a styled scene has a pinhole") };
    let below = camera.on_plane(camera.cx, camera.cy, 0.0).expect("the table");
    let corner = camera.on_plane(camera.cx + 420.0, camera.cy + 330.0, 0.0).expect("the table");
    let sides = |at: Vec3| {
        let nut =
            Part { kind: PartKind::M8_NUT, pose: Pose::new(at + Vec3::new(0.0, 0.0, 3.25), 0.3, 0.0, 0.0) };
        let cam = Camera::Pinhole(camera);
        let (xs, ys) = cam.sphere_window(nut.pose.position, nut.kind.bounding_radius(), 2000, 2000);
        let mut seen = (0, 0);
        for y in ys {
            for x in xs.clone() {
                let (o, d) = cam.ray(x as f64 + 0.5, y as f64 + 0.5);
                if let Some(hit) = nut.cast(o, d) {
                    seen.0 += 1;
                    seen.1 += usize::from(hit.surface == Surface::Side);
                }
            }
        }
        seen
    };
    let (centre, centre_sides) = sides(below);
    let (_, corner_sides) = sides(corner);
    assert!(
        centre_sides * 12 < centre,
        "below the principal point (the camera tilts up to 6°): {centre_sides} of {centre} side pixels"
    );
    assert!(
        corner_sides > 3 * centre_sides.max(5),
        "off axis: {corner_sides} against {centre_sides} side pixels"
    );
    let cam = scene.camera();
    assert!(
        cam.pixels_per_mm_at(camera.cx, camera.cy, 30.0)
            > cam.pixels_per_mm_at(camera.cx, camera.cy, 0.0) * 1.05
    );
}

#[test]
fn a_light_from_one_side_casts_the_part_s_shadow_to_the_other() {
    let mut scene = Scene::generate(SceneConfig {
        nuts: 0,
        ..SceneConfig::styled(Preset::Lighting, Style::Randomized, 5)
    });
    let (w_mm, h_mm) = scene.bin_mm;
    let centre = Vec3::new(w_mm / 2.0, h_mm / 2.0, 0.0);
    // A tall stack of coins: a cylinder 10 mm high, easy to reason about.
    scene.parts = (0..6)
        .map(|k| Part {
            kind: PartKind::YEN_100,
            pose: Pose::new(centre + Vec3::new(0.0, 0.0, 0.85 + 1.7 * f64::from(k)), 0.0, 0.0, 0.0),
        })
        .collect();
    let look = scene.look.as_mut().expect("styled");
    look.lights =
        vec![Light { direction: Vec3::new(1.0, 0.0, 1.0).normalized(), radius: 0.0, color: [1.0; 3] }];
    look.effects = Effects::neutral();
    // A plain floor, so that only the light changes it.
    look.floor =
        Floor { family: FloorFamily::Foam, color: [0.3; 3], accent: [0.3; 3], bump: 0.0, ..look.floor };
    let frame = render(&scene);
    let gray = to_gray(&frame);
    let cam = scene.camera();
    let at = |dx: f64| {
        let [u, v] = cam.project(centre + Vec3::new(dx, 0.0, 0.0)).expect("in view");
        let i = v as usize * frame.width + u as usize;
        assert_eq!(frame.part_ids[i], NO_PART, "floor at {dx}");
        f64::from(gray[i])
    };
    // Light from +x at 45°: the 10 mm stack shadows the floor 11.3–21 mm to its -x.
    let (lit, shadowed) = (at(16.0), at(-16.0));
    assert!(shadowed < lit * 0.75, "shadow {shadowed} against lit {lit}");
    assert!((at(30.0) - at(-30.0)).abs() < lit * 0.15, "far from the stack both sides are lit alike");
}

#[test]
fn crops_come_at_the_templates_scale_whatever_the_camera_height() {
    let mut scales = Vec::new();
    for seed in [2, 9, 14] {
        let scene = styled(Preset::Poses, Style::Randomized, seed);
        let frame = render(&scene);
        let truth = ground_truth(&scene, &frame);
        let crops = template_crops(&scene, &frame, &truth, 64);
        assert!(crops.len() >= 3, "seed {seed}");
        for c in &crops {
            assert_eq!(c.pixels.len(), 64 * 64);
            let t = truth.iter().find(|t| t.index == c.index).expect("its truth");
            let ppm = scene.camera().pixels_per_mm_at(t.grasp_px[0], t.grasp_px[1], t.grasp_mm[2]);
            let scale = ppm / TEMPLATE_PIXELS_PER_MM;
            scales.push(scale);
            // The nut's width across the crop's middle row, in crop pixels.
            let (left, top) = (t.grasp_px[0] - 32.0 * scale, t.grasp_px[1] - 32.0 * scale);
            let y = (top + 32.5 * scale) as usize;
            let on: Vec<usize> = (0..64)
                .filter(|&u| {
                    let x = (left + (u as f64 + 0.5) * scale) as usize;
                    frame.part_ids[y * frame.width + x] == c.index as u32
                })
                .collect();
            let span = (on.last().expect("metal") - on[0] + 1) as f64;
            let PartKind::HexNut { across_flats, .. } = scene.parts[c.index].kind else { panic!("a nut") };
            let (lo, hi) = (across_flats * 0.9, across_flats * 1.3); // flats to corners, plus a side in view
            let want = lo * TEMPLATE_PIXELS_PER_MM..hi * TEMPLATE_PIXELS_PER_MM;
            if t.tilt_deg < 10.0 {
                assert!(want.contains(&span), "seed {seed} part {}: {span} px, want {want:?}", c.index);
            }
        }
    }
    let (lo, hi) = scales.iter().fold((f64::MAX, f64::MIN), |(a, b), &s| (a.min(s), b.max(s)));
    assert!(hi - lo > 0.05, "cameras at different heights: scales {lo:.3}..{hi:.3}");
}
