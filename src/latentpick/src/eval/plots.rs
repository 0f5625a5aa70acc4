//! The evaluation's figures, as SVG: precision–recall curves, match score
//! per pick cycle (one panel per condition), the CEM trajectory in latent
//! space (Fig. 9) and the templates decoded along it (Fig. 10).

use std::path::Path;

use anyhow::Context;
use base64::Engine as _;
use kernels::ap::PrCurve;
use kernels::image::GrayImage;
use plotters::coord::Shift;
use plotters::prelude::*;

/// A plotters error as ours.
fn plot_error(e: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("plot: {e}")
}

/// Creates the folder `path` will be written in.
fn create_parent(path: &Path) -> anyhow::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    }
    Ok(())
}

/// Creates `path`'s folder and a white SVG canvas of `size` on it.
fn canvas(path: &Path, size: (u32, u32)) -> anyhow::Result<DrawingArea<SVGBackend<'_>, Shift>> {
    create_parent(path)?;
    let root = SVGBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(plot_error)?;
    Ok(root)
}

/// Writes the canvas out.
fn finish(root: &DrawingArea<SVGBackend<'_>, Shift>, path: &Path) -> anyhow::Result<()> {
    root.present().map_err(|e| anyhow::anyhow!("plot {}: {e}", path.display()))
}

/// A chart with a caption and room for both axes' labels.
fn chart_builder<'a, 'b>(
    area: &'a DrawingArea<SVGBackend<'b>, Shift>,
    caption: &str,
    caption_size: u32,
) -> ChartBuilder<'a, 'b, SVGBackend<'b>> {
    let mut builder = ChartBuilder::on(area);
    builder
        .caption(caption, ("sans-serif", caption_size))
        .margin(12)
        .x_label_area_size(36)
        .y_label_area_size(44);
    builder
}

/// Precision–recall curves, one line per method.
pub fn pr_curves(path: &Path, title: &str, curves: &[(String, PrCurve)]) -> anyhow::Result<()> {
    let root = canvas(path, (640, 480))?;
    let mut chart =
        chart_builder(&root, title, 18).build_cartesian_2d(0.0f64..1.0, 0.0f64..1.02).map_err(plot_error)?;
    chart.configure_mesh().x_desc("recall").y_desc("precision").draw().map_err(plot_error)?;
    for (i, (name, c)) in curves.iter().enumerate() {
        let color = Palette99::pick(i).to_rgba();
        let points: Vec<(f64, f64)> = std::iter::once((0.0, c.precision.first().copied().unwrap_or(1.0)))
            .chain(c.recall.iter().copied().zip(c.precision.iter().copied()))
            .collect();
        chart
            .draw_series(LineSeries::new(points, color.stroke_width(2)))
            .map_err(plot_error)?
            .label(format!("{name} (AP {:.3})", c.ap))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .draw()
        .map_err(plot_error)?;
    finish(&root, path)
}

/// One panel of [`score_per_cycle`]: a condition and, per strategy, the
/// (score of the picked candidate, whether the template was updated) of
/// each cycle.
pub struct Panel {
    /// The condition, as the panel's caption.
    pub title: String,
    /// (strategy, cycles).
    pub series: Vec<(String, Vec<(f64, bool)>)>,
}

/// Match score per pick cycle: one panel per condition, one line per
/// strategy, template updates marked with a dot.
pub fn score_per_cycle(path: &Path, panels: &[Panel]) -> anyhow::Result<()> {
    let rows = panels.len().max(1);
    let root = canvas(path, (900, 300 * rows as u32))?;
    let cycles = panels.iter().flat_map(|p| &p.series).map(|s| s.1.len()).max().unwrap_or(1).max(2);
    for (panel, area) in panels.iter().zip(root.split_evenly((rows, 1))) {
        let caption =
            format!("{}: ZNCC of the picked candidate per cycle (dots: template updated)", panel.title);
        let mut chart = chart_builder(&area, &caption, 15)
            .build_cartesian_2d(1.0f64..cycles as f64, 0.5f64..1.01)
            .map_err(plot_error)?;
        chart.configure_mesh().x_desc("pick cycle").y_desc("ZNCC").draw().map_err(plot_error)?;
        for (i, (name, points)) in panel.series.iter().enumerate() {
            let color = Palette99::pick(i).to_rgba();
            let finite = || points.iter().enumerate().filter(|(_, p)| p.0.is_finite());
            let line: Vec<(f64, f64)> = finite().map(|(k, p)| ((k + 1) as f64, p.0)).collect();
            chart
                .draw_series(LineSeries::new(line, color.stroke_width(1)))
                .map_err(plot_error)?
                .label(name.clone())
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2)));
            let updates = finite()
                .filter(|(_, p)| p.1)
                .map(|(k, p)| Circle::new(((k + 1) as f64, p.0), 3, color.filled()));
            chart.draw_series(updates).map_err(plot_error)?;
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 11))
            .draw()
            .map_err(plot_error)?;
    }
    finish(&root, path)
}

/// One point of a CEM trajectory: the sampling distribution's mean and
/// covariance (row-major, `dim × dim`).
#[derive(Debug, Clone)]
pub struct Step {
    /// μ.
    pub mean: Vec<f64>,
    /// Σ.
    pub covariance: Vec<f64>,
}

/// Points of the 1-σ ellipse of the marginal of `step` on dimensions `(i, j)`.
fn ellipse(step: &Step, i: usize, j: usize) -> Vec<(f64, f64)> {
    let dim = step.mean.len();
    let (a, b, c) =
        (step.covariance[i * dim + i], step.covariance[i * dim + j], step.covariance[j * dim + j]);
    // Eigen-decomposition of [[a, b], [b, c]].
    let half_trace = (a + c) / 2.0;
    let spread = (((a - c) / 2.0).powi(2) + b * b).sqrt();
    let (major, minor) = ((half_trace + spread).max(0.0).sqrt(), (half_trace - spread).max(0.0).sqrt());
    let angle = 0.5 * (2.0 * b).atan2(a - c);
    (0..=48)
        .map(|k| {
            let t = std::f64::consts::TAU * f64::from(k) / 48.0;
            let (u, v) = (major * t.cos(), minor * t.sin());
            (
                step.mean[i] + u * angle.cos() - v * angle.sin(),
                step.mean[j] + u * angle.sin() + v * angle.cos(),
            )
        })
        .collect()
}

/// Fig. 9: the CEM trajectory in latent space, one panel per pair of
/// dimensions (z1–z2, z3–z4, …): the mean of each step joined by a line
/// over its 1-σ sampling range, the start green, the finish a red star.
/// `marked` (a step index) gets a black ring, e.g. where the paper's rule stops.
pub fn trajectory(path: &Path, title: &str, steps: &[Step], marked: Option<usize>) -> anyhow::Result<()> {
    let dim = steps.first().map_or(0, |s| s.mean.len());
    anyhow::ensure!(dim >= 2, "a trajectory needs at least 2 dimensions");
    let pairs: Vec<(usize, usize)> = (0..dim / 2).map(|p| (2 * p, 2 * p + 1)).collect();
    let root = canvas(path, (520 * pairs.len() as u32, 540))?;
    let (header, body) = root.split_vertically(30);
    header
        .draw(&Text::new(title.to_string(), (12, 8), ("sans-serif", 16).into_font()))
        .map_err(plot_error)?;
    for (&(i, j), area) in pairs.iter().zip(body.split_evenly((1, pairs.len()))) {
        let ellipses: Vec<Vec<(f64, f64)>> = steps.iter().map(|s| ellipse(s, i, j)).collect();
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for &(x, y) in ellipses.iter().flatten() {
            lo = [lo[0].min(x), lo[1].min(y)];
            hi = [hi[0].max(x), hi[1].max(y)];
        }
        let pad = |l: f64, h: f64| {
            let m = 0.05 * (h - l).max(1e-3);
            (l - m)..(h + m)
        };
        let caption = format!("z{} – z{}", i + 1, j + 1);
        let mut chart = chart_builder(&area, &caption, 15)
            .build_cartesian_2d(pad(lo[0], hi[0]), pad(lo[1], hi[1]))
            .map_err(plot_error)?;
        chart
            .configure_mesh()
            .x_desc(format!("z{}", i + 1))
            .y_desc(format!("z{}", j + 1))
            .draw()
            .map_err(plot_error)?;
        let range = RGBColor(70, 110, 200);
        for points in &ellipses {
            chart.draw_series(LineSeries::new(points.clone(), range.mix(0.35))).map_err(plot_error)?;
        }
        let means: Vec<(f64, f64)> = steps.iter().map(|s| (s.mean[i], s.mean[j])).collect();
        chart.draw_series(LineSeries::new(means.clone(), BLACK.stroke_width(2))).map_err(plot_error)?;
        chart.draw_series(means.iter().map(|&p| Circle::new(p, 3, BLACK.filled()))).map_err(plot_error)?;
        if let Some(&start) = means.first() {
            chart.draw_series(std::iter::once(Circle::new(start, 7, GREEN.filled()))).map_err(plot_error)?;
        }
        if let Some(&p) = marked.and_then(|k| means.get(k)) {
            chart
                .draw_series(std::iter::once(Circle::new(p, 9, BLACK.stroke_width(2))))
                .map_err(plot_error)?;
        }
        if let Some(&finish) = means.last() {
            let star = EmptyElement::at(finish) + Polygon::new(star_points(10.0), RED.filled());
            chart.draw_series(std::iter::once(star)).map_err(plot_error)?;
        }
    }
    finish(&root, path)
}

/// A five-pointed star of outer radius `r` pixels around (0, 0).
fn star_points(r: f64) -> Vec<(i32, i32)> {
    (0..10)
        .map(|k| {
            let radius = if k % 2 == 0 { r } else { r * 0.45 };
            let t = std::f64::consts::PI * f64::from(k) / 5.0 - std::f64::consts::FRAC_PI_2;
            ((radius * t.cos()).round() as i32, (radius * t.sin()).round() as i32)
        })
        .collect()
}

/// One tile of [`template_strip`]: a gray image and the two lines under it.
pub struct Tile {
    /// The image (64×64 templates; any size is drawn into the same square).
    pub image: GrayImage,
    /// First caption line, e.g. "step 3".
    pub label: String,
    /// Second caption line, e.g. "ZNCC 0.912".
    pub detail: String,
}

/// Fig. 10: a row of images with captions, as an SVG that embeds each
/// image as a PNG (drawn pixelated, 2× size).
pub fn template_strip(path: &Path, title: &str, tiles: &[Tile]) -> anyhow::Result<()> {
    const SIDE: usize = 128;
    const GAP: usize = 12;
    let width = GAP + tiles.len() * (SIDE + GAP);
    let height = 40 + SIDE + 48;
    let mut svg = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{width}\" height=\"{height}\" viewBox=\"0 0 {width} {height}\">\n\
         <rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n\
         <text x=\"{GAP}\" y=\"24\" font-family=\"sans-serif\" font-size=\"16\">{}</text>\n",
        xml_escape(title)
    );
    for (k, tile) in tiles.iter().enumerate() {
        let x = GAP + k * (SIDE + GAP);
        let png = png_bytes(&tile.image)?;
        let data = base64::engine::general_purpose::STANDARD.encode(png);
        svg.push_str(&format!(
            "<image x=\"{x}\" y=\"36\" width=\"{SIDE}\" height=\"{SIDE}\" style=\"image-rendering:pixelated\" \
             href=\"data:image/png;base64,{data}\"/>\n\
             <text x=\"{cx}\" y=\"{l1}\" text-anchor=\"middle\" font-family=\"sans-serif\" font-size=\"13\">{}</text>\n\
             <text x=\"{cx}\" y=\"{l2}\" text-anchor=\"middle\" font-family=\"sans-serif\" font-size=\"13\">{}</text>\n",
            xml_escape(&tile.label),
            xml_escape(&tile.detail),
            cx = x + SIDE / 2,
            l1 = 36 + SIDE + 18,
            l2 = 36 + SIDE + 36,
        ));
    }
    svg.push_str("</svg>\n");
    create_parent(path)?;
    std::fs::write(path, svg).with_context(|| format!("cannot write {}", path.display()))
}

/// `image` as an 8-bit gray PNG file's bytes.
fn png_bytes(image: &GrayImage) -> anyhow::Result<Vec<u8>> {
    let (w, h) = (image.width() as u32, image.height() as u32);
    let buffer = image::GrayImage::from_raw(w, h, image.to_luma8()).context("image buffer size")?;
    let mut bytes = std::io::Cursor::new(Vec::new());
    buffer.write_to(&mut bytes, image::ImageFormat::Png).context("encoding a PNG")?;
    Ok(bytes.into_inner())
}

/// `text` safe inside SVG markup.
fn xml_escape(text: &str) -> String {
    text.replace('&', "&amp;").replace('<', "&lt;").replace('>', "&gt;").replace('"', "&quot;")
}

/// Panels of the score-per-cycle plot from a picking.json document: one per
/// condition, in the order the rows name them.
pub(super) fn picking_panels(doc: &serde_json::Value) -> anyhow::Result<Vec<Panel>> {
    let rows = doc["rows"].as_array().context("picking.json has no rows")?;
    let mut panels: Vec<Panel> = Vec::new();
    for row in rows {
        let (Some(condition), Some(strategy)) = (row["condition"].as_str(), row["strategy"].as_str()) else {
            anyhow::bail!("a picking.json row lacks its condition or strategy: {row}");
        };
        let cycles = row["score_per_cycle_first_trial"]
            .as_array()
            .map(|cycles| {
                cycles
                    .iter()
                    .map(|c| (c[0].as_f64().unwrap_or(f64::NAN), c[1].as_bool().unwrap_or(false)))
                    .collect()
            })
            .unwrap_or_default();
        match panels.iter_mut().find(|p| p.title == condition) {
            Some(panel) => panel.series.push((strategy.to_string(), cycles)),
            None => panels
                .push(Panel { title: condition.to_string(), series: vec![(strategy.to_string(), cycles)] }),
        }
    }
    Ok(panels)
}

#[cfg(test)]
mod tests {
    use super::*;
    use kernels::ap::{average_precision, ImageResult};
    use kernels::boxes::BBox;

    #[test]
    fn a_cycle_plot_has_one_panel_per_condition() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("cycles.svg");
        let panels = vec![
            Panel {
                title: "lighting".into(),
                series: vec![(
                    "cem".into(),
                    vec![(0.9, true), (0.85, false), (f64::NAN, false), (0.8, true)],
                )],
            },
            Panel { title: "overlap".into(), series: vec![("linear:150".into(), vec![(0.7, false)])] },
        ];
        score_per_cycle(&path, &panels).expect("plot");
        let svg = std::fs::read_to_string(&path).expect("svg");
        assert!(svg.contains("lighting: ZNCC") && svg.contains("overlap: ZNCC"), "one caption per panel");
        assert!(svg.contains("linear:150") && svg.matches("<circle").count() >= 2, "two update marks");
    }

    #[test]
    fn a_pr_plot_is_written_as_svg() {
        let dir = tempfile::tempdir().expect("tempdir");
        let gt = vec![BBox::new(0.0, 0.0, 10.0, 10.0), BBox::new(20.0, 20.0, 30.0, 30.0)];
        let image = ImageResult {
            detections: vec![
                (BBox::new(0.0, 0.0, 10.0, 10.0), 0.9),
                (BBox::new(50.0, 50.0, 60.0, 60.0), 0.5),
            ],
            ground_truth: gt,
        };
        let curve = average_precision(&[image], 0.5).expect("curve");
        let path = dir.path().join("pr.svg");
        pr_curves(&path, "test", &[("m".into(), curve)]).expect("plot");
        let svg = std::fs::read_to_string(&path).expect("svg");
        assert!(
            svg.starts_with("<svg") && svg.contains("recall") && svg.contains("AP 0.500"),
            "{}",
            &svg[..200]
        );
    }

    #[test]
    fn an_ellipse_follows_the_covariance() {
        // Σ = diag(4, 1) on (z1, z2): semi-axes 2 along z1 and 1 along z2.
        let step = Step { mean: vec![1.0, -1.0], covariance: vec![4.0, 0.0, 0.0, 1.0] };
        let points = ellipse(&step, 0, 1);
        let max_x = points.iter().map(|p| p.0).fold(f64::NEG_INFINITY, f64::max);
        let max_y = points.iter().map(|p| p.1).fold(f64::NEG_INFINITY, f64::max);
        assert!((max_x - 3.0).abs() < 1e-9 && (max_y - 0.0).abs() < 1e-2, "{max_x} {max_y}");
        // A correlated Σ tilts the ellipse: its points satisfy dᵀ Σ⁻¹ d = 1.
        let step = Step { mean: vec![0.0, 0.0], covariance: vec![2.0, 0.8, 0.8, 1.0] };
        let det = 2.0 * 1.0 - 0.8 * 0.8;
        for (x, y) in ellipse(&step, 0, 1) {
            let q = (1.0 * x * x - 2.0 * 0.8 * x * y + 2.0 * y * y) / det;
            assert!((q - 1.0).abs() < 1e-9, "q = {q}");
        }
    }

    #[test]
    fn a_trajectory_and_a_strip_are_written() {
        let dir = tempfile::tempdir().expect("tempdir");
        let steps: Vec<Step> = (0..4)
            .map(|k| {
                let s = 0.5f64.powi(k);
                Step {
                    mean: vec![0.1 * f64::from(k); 4],
                    covariance: (0..16).map(|e| if e % 5 == 0 { s } else { 0.0 }).collect(),
                }
            })
            .collect();
        let path = dir.path().join("trajectory.svg");
        trajectory(&path, "search <test>", &steps, Some(1)).expect("plot");
        let svg = std::fs::read_to_string(&path).expect("svg");
        assert!(svg.contains("z1 – z2") && svg.contains("z3 – z4"), "two panels");
        assert!(svg.contains("&lt;test&gt;"), "the title is escaped");
        let image =
            GrayImage::new(64, 64, (0..4096).map(|i| (i % 64) as f32 / 63.0).collect()).expect("image");
        let tiles: Vec<Tile> = (0..3)
            .map(|k| Tile { image: image.clone(), label: format!("step {k}"), detail: "ZNCC 0.5".into() })
            .collect();
        let path = dir.path().join("strip.svg");
        template_strip(&path, "templates & scores", &tiles).expect("strip");
        let svg = std::fs::read_to_string(&path).expect("svg");
        assert_eq!(svg.matches("data:image/png;base64,").count(), 3);
        assert!(svg.contains("templates &amp; scores") && svg.contains("step 2"));
        let encoded = svg.split("base64,").nth(1).and_then(|s| s.split('"').next()).expect("an image");
        let png = base64::engine::general_purpose::STANDARD.decode(encoded).expect("base64");
        let decoded = image::load_from_memory(&png).expect("a PNG").to_luma8();
        assert_eq!((decoded.width(), decoded.height()), (64, 64));
        assert_eq!(decoded.get_pixel(63, 0).0[0], 255);
    }
}
