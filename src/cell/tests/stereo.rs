//! Depth at grasp points of simulated stereo pairs, against the simulator's truth.

use cell::stereo::{depth_at, DepthParams};
use sim::look::Style;
use sim::scene::{Preset, Scene, SceneConfig};

/// A styled scene seen by both eyes: the rig, the left frame (for its
/// truth), the rectification, both gray frames and the matcher's settings
/// at the scene's scale.
struct Pair {
    rig: sim::stereo::StereoRig,
    left: sim::render::Rendered,
    rect: cell::stereo::Rectified,
    gray: (image::GrayImage, image::GrayImage),
    params: DepthParams,
}

fn pair(scene: &Scene) -> Pair {
    let rig = sim::stereo::rig(scene).expect("styled");
    let left = sim::render::render(scene);
    let right = sim::stereo::render_right(scene).expect("right eye");
    let size = [left.width as u32, left.height as u32];
    let rect = cell::simcell::stereo_calibration(&rig, size).rectify().expect("rectifies");
    let ppm = scene.camera().pixels_per_mm_at(size[0] as f64 / 2.0, size[1] as f64 / 2.0, 0.0);
    let params = DepthParams { pixels_per_mm: ppm, ..DepthParams::default() };
    let gray = (cell::simbin::gray_frame(&left), cell::simbin::gray_frame(&right));
    Pair { rig, left, rect, gray, params }
}

#[test]
fn depth_at_graspable_nuts_matches_the_truth_to_a_millimetre() {
    let mut errors = Vec::new();
    for seed in [11, 12] {
        let scene = Scene::generate(SceneConfig::styled(Preset::Overlap, Style::Randomized, seed));
        let Pair { rig, left, rect, gray: (l, r), params } = pair(&scene);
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

#[test]
fn the_table_plane_from_a_piled_bin_gives_each_nut_its_height() {
    // A floor with texture to match (this seed's own is smooth plastic, on
    // which 88 of 144 lattice points had too little texture: a real cell
    // with such a floor needs textured markers for its table plane).
    let mut scene = Scene::generate(SceneConfig::styled(Preset::Overlap, Style::Randomized, 12));
    if let Some(look) = scene.look.as_mut() {
        look.floor.family = sim::look::FloorFamily::Terrazzo;
    }
    let Pair { left, rect, gray: (l, r), params, .. } = pair(&scene);
    let table = cell::stereo::TablePlane::from_stereo(&rect, &l, &r, 12, &params).expect("a plane");
    assert!(table.inliers >= 20 && table.rms_mm < 1.0, "{table:?}");
    let mut errors = Vec::new();
    for nut in sim::truth::ground_truth(&scene, &left).iter().filter(|t| t.graspable) {
        if let Ok(d) = depth_at(&rect, &l, &r, nut.grasp_px, &params) {
            // The table is the world's z = 0: the truth's z is the height.
            errors.push((table.height_mm(d.point_mm) - nut.grasp_mm[2]).abs());
        }
    }
    assert!(!errors.is_empty());
    assert!(errors.iter().all(|e| *e < 2.0), "height errors {errors:?} mm");
}

/// Height errors (measured − true, mm) at the graspable nuts of stacked
/// bins in `style`, through the gauge a simulated cell uses, and how many
/// nuts there were.
fn stacked_height_errors(style: &str, seeds: [u64; 2]) -> (Vec<f64>, usize, Vec<f64>) {
    use cell::calibration::{Calibration, MapKind};
    use cell::simbin::{SimBin, SimBinConfig, MARKER_HEIGHT_MM};
    let (mut errors, mut nuts, mut heights) = (Vec::new(), 0, Vec::new());
    for seed in seeds {
        let config =
            SimBinConfig { preset: "stacked".into(), style: style.into(), seed, ..SimBinConfig::default() };
        let mut bin = SimBin::new(config).expect("bin");
        let pairs = bin.marker_pairs(4, 24.0, 0.3, 7);
        let calibration =
            Calibration::fit(MapKind::Homography, &pairs, [640, 480], None, None, [-60.0, 120.0])
                .expect("calibrates");
        let gauge = cell::simcell::height_gauge(&bin, &calibration, &Default::default(), None)
            .expect("a styled bin has two eyes")
            .expect("the markers fit the camera");
        assert!(gauge.markers().plane.rms_mm < 1.0, "{:?}", gauge.markers());
        let (left, right) = bin.capture_stereo().expect("two eyes");
        let truth = bin.truth();
        for nut in truth.iter().filter(|t| t.graspable) {
            nuts += 1;
            let at = [nut.grasp_px[0] as f32, nut.grasp_px[1] as f32];
            if let Ok(h) = gauge.height_at(&left, &right, at) {
                errors.push(h.height_mm - (nut.grasp_mm[2] - MARKER_HEIGHT_MM));
                heights.push(nut.grasp_mm[2]);
                // Its robot XY from the 3-D point, against the truth.
                let [x, y] =
                    cell::simbin::workspace_to_robot(bin.scene().bin_mm, [nut.grasp_mm[0], nut.grasp_mm[1]]);
                let off = (h.robot_xy[0] - x).hypot(h.robot_xy[1] - y);
                assert!(off < 1.5, "{style}: robot XY {off:.2} mm off at a nut {:.1} mm up", nut.grasp_mm[2]);
            }
        }
    }
    (errors, nuts, heights)
}

#[test]
fn the_gauge_gives_stacked_nuts_their_height_in_and_out_of_style() {
    for style in ["randomized", "held_out"] {
        let (errors, nuts, heights) = stacked_height_errors(style, [21, 22]);
        assert!(errors.len() * 10 >= nuts * 7, "{style}: a height at {} of {nuts} nuts", errors.len());
        assert!(heights.iter().any(|z| *z > 11.0), "{style}: stacked nuts among them: {heights:?}");
        let mut abs: Vec<f64> = errors.iter().map(|e| e.abs()).collect();
        abs.sort_by(f64::total_cmp);
        assert!(abs[abs.len() / 2] < 1.5, "{style}: median height error over {abs:?}");
        assert!(abs.iter().all(|e| *e < 4.0), "{style}: height errors {abs:?} mm");
    }
}

/// A hand-made factory file listing FHD and HD.
const CONF: &str = include_str!("data/zed_hand_made.conf");

#[tokio::test]
async fn a_cell_with_stereo_refuses_to_start_without_a_calibration_for_its_frames() {
    use cell::calibration::{Calibration, MapKind, PointPair};
    use cell::stereo::StereoCalibration;
    let dir = tempfile::tempdir().expect("tempdir");
    // Markers on the table 330 mm under the HD left eye, as the HD file's
    // left eye sees them.
    let hd = StereoCalibration::from_zed_conf(CONF, [1280, 720]).expect("reads");
    let mut pairs = Vec::new();
    for i in 0..4 {
        for j in 0..4 {
            let [x, y] = [-120.0 + 80.0 * f64::from(i), -60.0 + 40.0 * f64::from(j)];
            pairs.push(PointPair { pixel: hd.left.to_pixel(x / 330.0, y / 330.0), robot_mm: [200.0 + y, x] });
        }
    }
    let calibration = Calibration::fit(MapKind::Homography, &pairs, [1280, 720], None, None, [-60.0, 120.0])
        .expect("calibrates");
    calibration.save(&dir.path().join("calibration.json")).expect("save");
    let start = |stereo: Option<&str>| {
        let mut config = cell::config::CellConfig::default();
        config.camera.source = format!("replay:{}", dir.path().join("no-frames").display());
        config.robot.port = "/dev/no-such-arm".into();
        config.status.addr = None;
        config.calibration.file = Some(dir.path().join("calibration.json"));
        config.stereo.enabled = true;
        config.stereo.calibration = stereo.map(|name| dir.path().join(name));
        async move { cell::daemon::run(&config, Default::default()).await.err().map(|e| format!("{e:#}")) }
    };
    let missing = start(None).await.expect("no stereo calibration");
    assert!(missing.contains("stereo.calibration"), "{missing}");
    let no_hd = CONF.replace("_HD", "_VGA");
    std::fs::write(dir.path().join("SN1.conf"), no_hd).expect("write");
    let other_size = start(Some("SN1.conf")).await.expect("a file for another resolution");
    assert!(other_size.contains("1280×720"), "{other_size}");
    let vga_json = StereoCalibration { image_size: [672, 376], ..hd.clone() };
    std::fs::write(dir.path().join("vga.json"), serde_json::to_string(&vga_json).expect("json"))
        .expect("write");
    let mismatched = start(Some("vga.json")).await.expect("a JSON for another size");
    assert!(mismatched.contains("[672, 376]"), "{mismatched}");
    // The right file passes the stereo checks; the missing replay
    // directory is what stops this cell.
    std::fs::write(dir.path().join("SN2.conf"), CONF).expect("write");
    let later = start(Some("SN2.conf")).await.expect("no frames");
    assert!(!later.contains("stereo") && later.contains("no-frames"), "{later}");
}

#[test]
fn the_gauge_measures_the_tilt_of_flat_and_tilted_nuts() {
    use cell::simbin::{SimBin, SimBinConfig};
    let (mut flat_errors, mut steep) = (Vec::new(), Vec::new());
    for seed in 21..27 {
        let config = SimBinConfig {
            preset: "poses".into(),
            style: "randomized".into(),
            seed,
            ..SimBinConfig::default()
        };
        let mut bin = SimBin::new(config).expect("bin");
        let calibration = cell::simcell::calibrate(&bin).expect("calibrates");
        let gauge = cell::simcell::height_gauge(&bin, &calibration, &Default::default(), None)
            .expect("two eyes")
            .expect("gauge");
        let (left, right) = bin.capture_stereo().expect("two eyes");
        let truth = bin.truth();
        for nut in truth.iter().filter(|t| {
            t.class == sim::parts::PartClass::Nut
                && t.top_most
                && t.visible_fraction >= sim::truth::MIN_VISIBLE_FRACTION
        }) {
            let at = [nut.grasp_px[0] as f32, nut.grasp_px[1] as f32];
            let Some(tilt) = gauge.height_and_tilt_at(&left, &right, at).ok().and_then(|h| h.tilt_deg) else {
                continue;
            };
            if nut.tilt_deg <= 10.0 {
                flat_errors.push((tilt - nut.tilt_deg).abs());
            } else if nut.tilt_deg >= 35.0 {
                steep.push(tilt);
            }
        }
    }
    flat_errors.sort_by(f64::total_cmp);
    steep.sort_by(f64::total_cmp);
    eprintln!("flat errors {flat_errors:?}\nsteep measured {steep:?}");
    assert!(flat_errors.len() >= 10 && steep.len() >= 3, "{} flat, {} steep", flat_errors.len(), steep.len());
    assert!(flat_errors[flat_errors.len() / 2] < 4.0, "flat nuts' tilt errors {flat_errors:?}");
    assert!(steep[steep.len() / 2] > 25.0, "nuts tilted 35° or more measured at {steep:?}");
}

#[test]
fn a_nut_cut_by_the_frames_lower_edge_is_matched_on_the_part_of_its_ring_in_view() {
    let scene = Scene::generate(SceneConfig::styled(Preset::Poses, Style::Randomized, 11));
    let Pair { rig, left, rect, gray: (l, r), params } = pair(&scene);
    let truths = sim::truth::ground_truth(&scene, &left);
    let mut measured = 0;
    for nut in truths.iter().filter(|t| t.graspable) {
        let [x, y, z] = nut.grasp_mm;
        let truth = rig.depth_mm(sim::geometry::Vec3::new(x, y, z));
        let whole = depth_at(&rect, &l, &r, nut.grasp_px, &params);
        let Ok(whole) = whole else { continue };
        // Both frames cut a fifth of the ring's outer radius under the grasp
        // point: about 45 % of the ring's pixels stay in view.
        let keep = (nut.grasp_px[1] + 0.2 * params.outer_radius_mm * params.pixels_per_mm) as u32;
        let cut = |image: &image::GrayImage| {
            image::imageops::crop_imm(image, 0, 0, image.width(), keep.min(image.height())).to_image()
        };
        let (lc, rc) = (cut(&l), cut(&r));
        // The depths the gauge searches at a nut on the table: heights of
        // -3.5 to 40 mm, with its 2 mm margins.
        let params = DepthParams { min_depth_mm: truth - 42.0, max_depth_mm: truth + 6.0, ..params };
        let strict = DepthParams { min_ring_in_view: 0.6, ..params };
        assert!(
            matches!(
                depth_at(&rect, &lc, &rc, nut.grasp_px, &strict),
                Err(cell::stereo::DepthRefusal::OutOfView)
            ),
            "under 60 % of the ring in view is refused at 0.6"
        );
        let lenient = DepthParams { min_ring_in_view: 0.4, ..params };
        if let Ok(d) = depth_at(&rect, &lc, &rc, nut.grasp_px, &lenient) {
            measured += 1;
            assert!(
                (d.depth_mm - truth).abs() < 2.5,
                "cut: {:.1} mm, whole: {:.1} mm, truth {truth:.1}",
                d.depth_mm,
                whole.depth_mm
            );
        }
    }
    assert!(measured >= 3, "cut rings measured: {measured}");
}

#[test]
fn the_stereo_sections_ring_and_uniqueness_reach_the_gauge() {
    use cell::calibration::{Calibration, MapKind};
    use cell::simbin::{SimBin, SimBinConfig, MARKER_HEIGHT_MM};
    let config = SimBinConfig {
        preset: "poses".into(),
        style: "randomized".into(),
        seed: 5,
        ..SimBinConfig::default()
    };
    let mut bin = SimBin::new(config).expect("bin");
    let pairs = bin.marker_pairs(4, 24.0, 0.3, 7);
    let calibration = Calibration::fit(MapKind::Homography, &pairs, [640, 480], None, None, [-60.0, 120.0])
        .expect("calibrates");
    let gauge = |section: &cell::stereo::StereoSection| {
        cell::simcell::height_gauge(&bin, &calibration, section, None).expect("two eyes").expect("gauge")
    };
    // The grasp ring alone, without the default second ring.
    let first_only = cell::stereo::StereoSection { retry_ring_outer_mm: 0.0, ..Default::default() };
    let (shipped, defaults) = (gauge(&first_only), gauge(&Default::default()));
    assert_eq!(
        defaults.params().retry_ring,
        Some((cell::stereo::DEFAULT_RETRY_RING_OUTER_MM, cell::stereo::DEFAULT_RETRY_MIN_UNIQUENESS))
    );
    let small =
        cell::stereo::StereoSection { ring_outer_mm: 6.5, min_uniqueness: 0.06, ..Default::default() };
    let small = gauge(&small);
    assert_eq!((small.params().outer_radius_mm, small.params().min_uniqueness), (6.5, 0.06));
    assert_eq!(shipped.params().outer_radius_mm, DepthParams::default().outer_radius_mm);
    // A grasp ring whose margin no match reaches, with and without the
    // shipped ring as its second.
    let refusing = cell::stereo::StereoSection { min_uniqueness: 1.0, ..first_only.clone() };
    let retried = cell::stereo::StereoSection {
        retry_ring_outer_mm: 7.5,
        retry_min_uniqueness: 0.02,
        ..refusing.clone()
    };
    let (refusing, retried) = (gauge(&refusing), gauge(&retried));
    let (left, right) = bin.capture_stereo().expect("two eyes");
    let truth = bin.truth();
    let (mut measured, mut differ) = (0, 0);
    for nut in truth.iter().filter(|t| t.graspable) {
        let at = [nut.grasp_px[0] as f32, nut.grasp_px[1] as f32];
        let (a, b) = (shipped.height_at(&left, &right, at), small.height_at(&left, &right, at));
        if let Ok(h) = &b {
            measured += 1;
            let error = h.height_mm - (nut.grasp_mm[2] - MARKER_HEIGHT_MM);
            assert!(error.abs() < 3.0, "the 6.5 mm ring is {error:.1} mm off");
        }
        differ += usize::from(a.map(|h| h.height_mm).ok() != b.map(|h| h.height_mm).ok());
    }
    assert!(measured >= 5, "the smaller ring measured {measured} graspable nuts");
    assert!(differ > 0, "the smaller ring matched exactly as the shipped one at every nut");
    // With the shipped ring second: every height is the second ring's,
    // and without it each is refused. The defaults keep every height the
    // grasp ring alone gives.
    for nut in truth.iter().filter(|t| t.graspable) {
        let at = [nut.grasp_px[0] as f32, nut.grasp_px[1] as f32];
        let shipped = shipped.height_at(&left, &right, at).map(|h| h.height_mm);
        if let Ok(h) = &shipped {
            assert_eq!(defaults.height_at(&left, &right, at).map(|h| h.height_mm).ok(), Some(*h));
        }
        assert_eq!(retried.height_at(&left, &right, at).map(|h| h.height_mm).ok(), shipped.ok());
        let refused = refusing.height_at(&left, &right, at).expect_err("no margin reaches 1");
        assert!(
            matches!(
                refused,
                cell::stereo::DepthRefusal::Ambiguous { .. } | cell::stereo::DepthRefusal::NoMatch { .. }
            ) || shipped.is_err(),
            "{refused:?}"
        );
    }
}

#[test]
fn bare_floor_is_refused_as_below_the_lowest_height_and_no_graspable_nut_is() {
    use cell::simbin::{SimBin, SimBinConfig};
    let config = SimBinConfig {
        preset: "overlap".into(),
        style: "randomized".into(),
        seed: 9,
        ..SimBinConfig::default()
    };
    let mut bin = SimBin::new(config).expect("bin");
    let calibration = cell::simcell::calibrate(&bin).expect("calibrates");
    let gauge = cell::simcell::height_gauge(&bin, &calibration, &Default::default(), None)
        .expect("two eyes")
        .expect("gauge");
    let (left, right) = bin.capture_stereo().expect("two eyes");
    let truth = bin.truth();
    let below = |at: [f32; 2]| {
        matches!(gauge.height_at(&left, &right, at), Err(cell::stereo::DepthRefusal::BelowLowest { .. }))
    };
    for nut in truth.iter().filter(|t| t.graspable) {
        assert!(!below([nut.grasp_px[0] as f32, nut.grasp_px[1] as f32]), "a graspable nut: {nut:?}");
    }
    // Grid points over 80 px (about 24 mm) from every part, inside the frame.
    let floor: Vec<[f32; 2]> = (2..19u32)
        .flat_map(|i| (2..14u32).map(move |j| [32.0 * i as f32, 32.0 * j as f32]))
        .filter(|p| {
            truth.iter().all(|t| (t.grasp_px[0] as f32 - p[0]).hypot(t.grasp_px[1] as f32 - p[1]) > 80.0)
        })
        .collect();
    assert!(floor.len() >= 10, "floor points: {}", floor.len());
    let refused = floor.iter().filter(|p| below(**p)).count();
    assert!(refused * 4 >= floor.len() * 3, "{refused} of {} floor points refused as below", floor.len());
}
