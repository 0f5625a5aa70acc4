//! Depth at grasp points of simulated stereo pairs, against the simulator's truth.

use cell::stereo::{depth_at, DepthParams};
use sim::look::Style;
use sim::scene::{Preset, Scene, SceneConfig};

fn gray(r: &sim::render::Rendered) -> image::GrayImage {
    let rgb = image::RgbImage::from_raw(r.width as u32, r.height as u32, r.rgb.clone()).expect("rgb");
    image::DynamicImage::ImageRgb8(rgb).into_luma8()
}

#[test]
fn depth_at_graspable_nuts_matches_the_truth_to_a_millimetre() {
    let mut errors = Vec::new();
    for seed in [11, 12] {
        let scene = Scene::generate(SceneConfig::styled(Preset::Overlap, Style::Randomized, seed));
        let rig = sim::stereo::rig(&scene).expect("styled");
        let left = sim::render::render(&scene);
        let right = sim::stereo::render_right(&scene).expect("right eye");
        let size = [left.width as u32, left.height as u32];
        let rect = cell::simcell::stereo_calibration(&rig, size).rectify().expect("rectifies");
        let ppm = scene.camera().pixels_per_mm_at(size[0] as f64 / 2.0, size[1] as f64 / 2.0, 0.0);
        let params = DepthParams { pixels_per_mm: ppm, ..DepthParams::default() };
        let (l, r) = (gray(&left), gray(&right));
        for nut in sim::truth::ground_truth(&scene, &left).iter().filter(|t| t.graspable) {
            let [x, y, z] = nut.grasp_mm;
            let truth = rig.depth_mm(sim::geometry::Vec3::new(x, y, z));
            if let Ok(d) = depth_at(&rect, &l, &r, nut.grasp_px, &params) {
                errors.push((d.depth_mm - truth).abs());
            }
        }
    }
    errors.sort_by(f64::total_cmp);
    assert!(errors.len() >= 5, "depth at most graspable nuts: {}", errors.len());
    assert!(errors.iter().all(|e| *e < 4.0), "{errors:?}");
    let median = errors[errors.len() / 2];
    assert!(median < 1.0, "median error {median:.2} mm over {errors:?}");
}
