//! Training and evaluation data from rendered scenes: YOLO labels of the
//! graspable nuts (the paper's labelling rule), and 64x64 gray crops centred
//! on their grasp points (the VAE's training set). Pure: the caller writes
//! the files.

use crate::render::Rendered;
use crate::scene::Scene;
use crate::truth::PartTruth;

/// Pixels per millimetre of the templates: the paper style's overhead
/// scale at 640×480, where the shipped VAE's crops were cut. Crops of a
/// styled scene are resampled to it ([`template_crops`]).
pub const TEMPLATE_PIXELS_PER_MM: f64 = 3.4;

/// BT.601 luma of interleaved RGB, as OpenCV's `cvtColor` computes it.
pub fn to_gray(rendered: &Rendered) -> Vec<u8> {
    rendered
        .rgb
        .chunks_exact(3)
        .map(|c| (0.299 * f64::from(c[0]) + 0.587 * f64::from(c[1]) + 0.114 * f64::from(c[2])).round() as u8)
        .collect()
}

/// A square gray crop around a grasp point.
#[derive(Debug, Clone, PartialEq)]
pub struct GraspCrop {
    /// The part it shows.
    pub index: usize,
    /// Left edge in the frame.
    pub x: usize,
    /// Top edge in the frame.
    pub y: usize,
    /// Side in pixels.
    pub size: usize,
    /// Row-major 8-bit gray pixels, `size * size`.
    pub pixels: Vec<u8>,
}

/// `size x size` gray crops centred on the grasp point of every graspable
/// nut whose window lies inside the frame, as the paper annotated them.
pub fn grasp_crops(rendered: &Rendered, truth: &[PartTruth], size: usize) -> Vec<GraspCrop> {
    let gray = to_gray(rendered);
    let (w, h) = (rendered.width, rendered.height);
    truth
        .iter()
        .filter(|t| t.graspable)
        .filter_map(|t| {
            let x = (t.grasp_px[0] - size as f64 / 2.0).round();
            let y = (t.grasp_px[1] - size as f64 / 2.0).round();
            let inside = x >= 0.0 && y >= 0.0 && x as usize + size <= w && y as usize + size <= h;
            inside.then(|| {
                let (x, y) = (x as usize, y as usize);
                let pixels = (y..y + size)
                    .flat_map(|row| gray[row * w + x..row * w + x + size].iter().copied())
                    .collect();
                GraspCrop { index: t.index, x, y, size, pixels }
            })
        })
        .collect()
}

/// `size x size` gray crops at the templates' scale centred on the grasp
/// point of every graspable nut whose window lies inside the frame: the
/// paper style's are plain cuts ([`grasp_crops`]); a styled scene's are
/// resampled (bilinear, as the engine cuts its windows) from a square of
/// `size · s` frame pixels, `s` being the camera's pixels per millimetre
/// at the grasp point over [`TEMPLATE_PIXELS_PER_MM`].
pub fn template_crops(
    scene: &Scene,
    rendered: &Rendered,
    truth: &[PartTruth],
    size: usize,
) -> Vec<GraspCrop> {
    if scene.look.is_none() {
        return grasp_crops(rendered, truth, size);
    }
    let gray = to_gray(rendered);
    let (w, h) = (rendered.width, rendered.height);
    let camera = scene.camera();
    let sample = |x: f64, y: f64| {
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let at = |xi: f64, yi: f64| f64::from(gray[yi as usize * w + xi as usize]);
        let (x0c, y0c) = (x0.clamp(0.0, (w - 1) as f64), y0.clamp(0.0, (h - 1) as f64));
        let (x1c, y1c) = ((x0 + 1.0).clamp(0.0, (w - 1) as f64), (y0 + 1.0).clamp(0.0, (h - 1) as f64));
        let top = at(x0c, y0c) + (at(x1c, y0c) - at(x0c, y0c)) * fx;
        let bottom = at(x0c, y1c) + (at(x1c, y1c) - at(x0c, y1c)) * fx;
        top + (bottom - top) * fy
    };
    truth
        .iter()
        .filter(|t| t.graspable)
        .filter_map(|t| {
            let [gx, gy] = t.grasp_px;
            let scale = camera.pixels_per_mm_at(gx, gy, t.grasp_mm[2]) / TEMPLATE_PIXELS_PER_MM;
            let side = size as f64 * scale;
            let (left, top) = (gx - side / 2.0, gy - side / 2.0);
            let inside = left >= 0.0 && top >= 0.0 && left + side <= w as f64 && top + side <= h as f64;
            inside.then(|| {
                let pixels = (0..size * size)
                    .map(|i| {
                        let (u, v) = ((i % size) as f64, (i / size) as f64);
                        let value = sample(left + (u + 0.5) * scale - 0.5, top + (v + 0.5) * scale - 0.5);
                        value.round().clamp(0.0, 255.0) as u8
                    })
                    .collect();
                GraspCrop { index: t.index, x: left.round() as usize, y: top.round() as usize, size, pixels }
            })
        })
        .collect()
}

/// YOLO label lines (`class cx cy w h`, normalised) for the graspable nuts'
/// visible boxes; class 0 is `nut`. Coins, washers and ungraspable nuts get
/// no label: the detector never learns the distractors.
pub fn yolo_labels(truth: &[PartTruth], width: usize, height: usize) -> Vec<String> {
    let (w, h) = (width as f64, height as f64);
    truth
        .iter()
        .filter(|t| t.graspable)
        .filter_map(|t| t.visible_box)
        .map(|[x1, y1, x2, y2]| {
            let (bw, bh) = ((x2 - x1) as f64, (y2 - y1) as f64);
            let (cx, cy) = (x1 as f64 + bw / 2.0, y1 as f64 + bh / 2.0);
            format!("0 {:.6} {:.6} {:.6} {:.6}", cx / w, cy / h, bw / w, bh / h)
        })
        .collect()
}
