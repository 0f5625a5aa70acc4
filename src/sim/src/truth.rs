//! Ground truth per part, from the scene and its rendered id buffer.

use crate::occlusion::Occluders;
use crate::parts::{Part, PartClass};
use crate::render::Rendered;
use crate::scene::Scene;

/// Largest tilt at which the nut gripper can still grasp, degrees.
pub const MAX_GRASP_TILT_DEG: f64 = 25.0;

/// Smallest visible share of a nut's silhouette for it to be graspable.
pub const MIN_VISIBLE_FRACTION: f64 = 0.85;

/// What is true of one part in one rendered frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PartTruth {
    /// Index in the scene's part list.
    pub index: usize,
    /// Nut, coin or washer.
    pub class: PartClass,
    /// Centre in workspace millimetres `(x, y, z)`.
    pub position_mm: [f64; 3],
    /// In-plane rotation, degrees.
    pub yaw_deg: f64,
    /// Angle between the part's axis and the vertical, degrees.
    pub tilt_deg: f64,
    /// Direction in the table plane of the axis the part is tilted about, degrees.
    pub tilt_axis_deg: f64,
    /// Box of the visible pixels `[x1, y1, x2, y2]` (x2, y2 exclusive), if any is visible.
    pub visible_box: Option<[usize; 4]>,
    /// Pixels where this part is seen.
    pub visible_pixels: usize,
    /// Pixels its silhouette would cover with nothing in front of it.
    pub silhouette_pixels: usize,
    /// `visible_pixels / silhouette_pixels`.
    pub visible_fraction: f64,
    /// Whether nothing lies on it around its grasp point.
    pub top_most: bool,
    /// The grasp point (centre of the top face) in pixels.
    pub grasp_px: [f64; 2],
    /// The grasp point in workspace millimetres `(x, y, z)`.
    pub grasp_mm: [f64; 3],
    /// A nut the gripper can take: top-most, visible enough, not tilted too far.
    pub graspable: bool,
}

/// What a frame shows of one part.
struct Seen {
    bounds: Option<[usize; 4]>,
    visible: usize,
    silhouette: usize,
    top_most: bool,
}

/// Part `index`'s truth from what the frame shows of it, its grasp point
/// `top` (workspace mm) seen at `grasp_px` (NaN where the camera cannot).
fn part_truth(
    index: usize,
    part: &Part,
    seen: Seen,
    grasp_px: [f64; 2],
    top: crate::geometry::Vec3,
) -> PartTruth {
    let Seen { bounds, visible, silhouette, top_most } = seen;
    let visible_fraction = if silhouette > 0 { visible as f64 / silhouette as f64 } else { 0.0 };
    let tilt_deg = part.pose.tilt.to_degrees();
    let class = part.kind.class();
    PartTruth {
        index,
        class,
        position_mm: [part.pose.position.x, part.pose.position.y, part.pose.position.z],
        yaw_deg: part.pose.yaw.to_degrees(),
        tilt_deg,
        tilt_axis_deg: part.pose.tilt_axis.to_degrees(),
        visible_box: bounds,
        visible_pixels: visible,
        silhouette_pixels: silhouette,
        visible_fraction,
        top_most,
        grasp_px,
        grasp_mm: [top.x, top.y, top.z],
        graspable: class == PartClass::Nut
            && top_most
            && visible_fraction >= MIN_VISIBLE_FRACTION
            && tilt_deg <= MAX_GRASP_TILT_DEG
            && grasp_px.iter().all(|v| v.is_finite()),
    }
}

/// Ground truth of every part of `scene` as `rendered` shows it. A styled
/// scene is seen through its pinhole camera, and whether a part is
/// top-most is asked of the pile itself (nothing above its face within
/// the gripper's reach, looking straight down), not of the view.
pub fn ground_truth(scene: &Scene, rendered: &Rendered) -> Vec<PartTruth> {
    if scene.look.is_some() {
        return styled_truth(scene, rendered);
    }
    let (w, h) = (rendered.width, rendered.height);
    let ppm = scene.config.pixels_per_mm();
    scene
        .parts
        .iter()
        .enumerate()
        .map(|(index, part)| {
            let top = part.pose.position + part.pose.axis() * (part.kind.thickness() / 2.0);
            let grasp_px = [top.x * ppm, top.y * ppm];
            let grip_radius = part.kind.bounding_radius() * 0.8 * ppm;
            let (xs, ys) = part.pixel_window(ppm, w, h);
            let (mut silhouette, mut visible, mut covered_near_grasp) = (0, 0, false);
            let mut bounds: Option<[usize; 4]> = None;
            for py in ys {
                for px in xs.clone() {
                    let (xm, ym) = ((px as f64 + 0.5) / ppm, (py as f64 + 0.5) / ppm);
                    if part.hit_from_above(xm, ym).is_none() {
                        continue;
                    }
                    silhouette += 1;
                    let id = rendered.part_ids[py * w + px];
                    if id == index as u32 {
                        visible += 1;
                        let b = bounds.get_or_insert([px, py, px + 1, py + 1]);
                        *b = [b[0].min(px), b[1].min(py), b[2].max(px + 1), b[3].max(py + 1)];
                    } else if (px as f64 + 0.5 - grasp_px[0]).hypot(py as f64 + 0.5 - grasp_px[1])
                        <= grip_radius
                    {
                        covered_near_grasp = true;
                    }
                }
            }
            let seen = Seen { bounds, visible, silhouette, top_most: !covered_near_grasp && visible > 0 };
            part_truth(index, part, seen, grasp_px, top)
        })
        .collect()
}

/// Spacing of the table grid on which the styled truth asks what lies on a part, mm.
const TOP_SAMPLE_MM: f64 = 0.3;

/// Whether another part lies over `part` (index `index`) within `radius`
/// mm of the table point `centre`, looking straight down.
pub fn covered_near(
    occluders: &Occluders<'_>,
    index: usize,
    part: &Part,
    centre: [f64; 2],
    radius: f64,
) -> bool {
    let steps = (radius / TOP_SAMPLE_MM).ceil() as i64;
    for j in -steps..=steps {
        for i in -steps..=steps {
            let (dx, dy) = (i as f64 * TOP_SAMPLE_MM, j as f64 * TOP_SAMPLE_MM);
            if dx.hypot(dy) > radius {
                continue;
            }
            let (x, y) = (centre[0] + dx, centre[1] + dy);
            if part.hit_from_above(x, y).is_none() {
                continue;
            }
            if occluders.top_at(x, y).is_some_and(|(top, _)| top != index) {
                return true;
            }
        }
    }
    false
}

fn styled_truth(scene: &Scene, rendered: &Rendered) -> Vec<PartTruth> {
    let (w, h) = (rendered.width, rendered.height);
    let camera = scene.camera();
    let occluders = Occluders::new(&scene.parts);
    scene
        .parts
        .iter()
        .enumerate()
        .map(|(index, part)| {
            let top = part.pose.position + part.pose.axis() * (part.kind.thickness() / 2.0);
            let grasp_px = camera.project(top).unwrap_or([f64::NAN; 2]);
            let (xs, ys) = camera.sphere_window(part.pose.position, part.kind.bounding_radius(), w, h);
            let (mut silhouette, mut visible) = (0, 0);
            let mut bounds: Option<[usize; 4]> = None;
            for py in ys {
                for px in xs.clone() {
                    let (origin, dir) = camera.ray(px as f64 + 0.5, py as f64 + 0.5);
                    if part.cast(origin, dir).is_none() {
                        continue;
                    }
                    silhouette += 1;
                    if rendered.part_ids[py * w + px] == index as u32 {
                        visible += 1;
                        let b = bounds.get_or_insert([px, py, px + 1, py + 1]);
                        *b = [b[0].min(px), b[1].min(py), b[2].max(px + 1), b[3].max(py + 1)];
                    }
                }
            }
            let reach = part.kind.bounding_radius() * 0.8;
            let top_most = visible > 0 && !covered_near(&occluders, index, part, [top.x, top.y], reach);
            part_truth(index, part, Seen { bounds, visible, silhouette, top_most }, grasp_px, top)
        })
        .collect()
}
