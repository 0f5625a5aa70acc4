//! `latentpick eval depth`: depth from the simulated ZED 2i's two images at
//! the graspable nuts, against the simulator's truth (issue: pick height
//! from the stereo pair).
//!
//! Each scene is a simulated cell's bin seen by both eyes ([`sim::stereo`]),
//! calibrated from markers as the cell is ([`cell::simcell::calibrate`]);
//! each graspable nut's grasp point (its truth, moved by a random
//! detection error of `--grasp-jitter-px`) goes through the cell's height
//! gauge ([`cell::stereo::HeightGauge`]: the disparity search bounded to the
//! heights a part can have above the markers' plane) with the rig's exact
//! stereo calibration. Two errors: the measured depth along the left eye's
//! optical axis minus the true depth of the nut's top-face centre, and the
//! measured height above the markers' plane minus the true one (what the
//! pick's Z is made of). In style (`randomized`, the training style) and
//! out of style (`held_out`, never trained or tuned on); the stereo
//! settings were chosen on randomized scenes of other seeds. A second
//! table gives the top face's tilt ([`cell::stereo::FaceFit`]) at the same
//! nuts and at the nuts the gripper cannot take only for their tilt.

use std::time::Instant;

use anyhow::Context;
use clap::Args;
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use serde_json::json;
use sim::look::Style;
use sim::scene::Preset;

use super::{command_line, in_style, write, CommonArgs};

/// `latentpick eval depth` flags.
#[derive(Debug, Clone, Args)]
pub struct DepthArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Styles (those with a pinhole camera: randomized, held_out,
    /// held_out_5).
    #[arg(long, value_delimiter = ',', default_value = "randomized,held_out")]
    pub styles: Vec<String>,
    /// Bin presets (`overlap` piles nuts on each other, `stacked` puts them
    /// two and three high).
    #[arg(long, value_delimiter = ',', default_value = "overlap,poses,stacked")]
    pub conditions: Vec<String>,
    /// Standard deviation of the grasp point's detection error, pixels.
    #[arg(long, default_value_t = 1.0)]
    pub grasp_jitter_px: f64,
    /// Lowest match score the search accepts (the cell's default unless set).
    #[arg(long)]
    pub min_score: Option<f32>,
    /// Largest left-right disagreement the search accepts, pixels (the
    /// cell's default unless set).
    #[arg(long)]
    pub max_left_right_px: Option<f64>,
    /// The depth match's ring (the cell's unless set).
    #[command(flatten)]
    pub ring: super::RingArgs,
    /// The tilt past which the loop passes a nut over, degrees, for the
    /// tilt table's counts (the cell's `stereo.max_tilt_deg` unless set).
    #[arg(long)]
    pub max_tilt_deg: Option<f64>,
}

/// A nut's true tilt and the one measured (if any), degrees.
type TiltPair = (f64, Option<f64>);

/// What one style and condition measured.
#[derive(Debug, Default)]
struct Tally {
    nuts: usize,
    errors: Vec<f64>,
    height_errors: Vec<f64>,
    refusals: std::collections::BTreeMap<&'static str, usize>,
    /// Each refusal as the cell would log it.
    refused: Vec<String>,
    millis: Vec<f64>,
    /// (true tilt, measured tilt) at every top-most nut seen enough,
    /// graspable or tilted past the gripper's limit, degrees.
    tilts: Vec<TiltPair>,
    /// Milliseconds per height with its tilt.
    tilt_millis: Vec<f64>,
}

/// The `q` quantile (0–1) of sorted `v`, nearest rank.
fn quantile(v: &[f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
}

/// The cell's `[stereo]` section with the flags' ring and uniqueness,
/// checked as the cell checks it.
fn stereo_section(args: &DepthArgs) -> anyhow::Result<cell::stereo::StereoSection> {
    let mut section = cell::stereo::StereoSection::default();
    args.ring.apply(&mut section);
    section.validate().map_err(|e| anyhow::anyhow!("eval depth: {e}"))?;
    Ok(section)
}

/// Measures one bin into `tally`.
fn measure(
    bin: &cell::simbin::SimBin,
    args: &DepthArgs,
    section: &cell::stereo::StereoSection,
    jitter: &Normal<f64>,
    rng: &mut rand_chacha::ChaCha8Rng,
    tilt_rng: &mut rand_chacha::ChaCha8Rng,
    tally: &mut Tally,
) -> anyhow::Result<()> {
    let scene = bin.scene();
    let rig = bin.stereo_rig().context("the style has no pinhole camera")?;
    let calibration = cell::simcell::calibrate(bin).map_err(|e| anyhow::anyhow!(e))?;
    let gauge = cell::simcell::height_gauge(bin, &calibration, section, None).context("no right eye")??;
    let params = cell::stereo::DepthParams {
        min_score: args.min_score.unwrap_or(gauge.params().min_score),
        max_left_right_px: args.max_left_right_px.unwrap_or(gauge.params().max_left_right_px),
        ..*gauge.params()
    };
    let gauge = gauge.with_params(params);
    let left = sim::render::render(scene);
    let right = sim::stereo::render_right(scene).context("no right eye")?;
    let (l, r) = (cell::simbin::gray_frame(&left), cell::simbin::gray_frame(&right));
    let truths = sim::truth::ground_truth(scene, &left);
    // Nuts the gripper could take but for their tilt: the tilt measure's
    // other half (it should find them too steep).
    for nut in truths.iter().filter(|t| {
        t.class == sim::parts::PartClass::Nut
            && !t.graspable
            && t.top_most
            && t.visible_fraction >= sim::truth::MIN_VISIBLE_FRACTION
            && t.tilt_deg > sim::truth::MAX_GRASP_TILT_DEG
    }) {
        // Their own random stream, so the depth table's draws are as before.
        let at = [nut.grasp_px[0] + jitter.sample(tilt_rng), nut.grasp_px[1] + jitter.sample(tilt_rng)];
        let got = gauge.height_and_tilt_at(&l, &r, [at[0] as f32, at[1] as f32]);
        tally.tilts.push((nut.tilt_deg, got.ok().and_then(|h| h.tilt_deg)));
    }
    for nut in truths.iter().filter(|t| t.graspable && t.class == sim::parts::PartClass::Nut) {
        tally.nuts += 1;
        let [x, y, z] = nut.grasp_mm;
        let truth = rig.depth_mm(sim::geometry::Vec3::new(x, y, z));
        let at = [nut.grasp_px[0] + jitter.sample(rng), nut.grasp_px[1] + jitter.sample(rng)];
        let started = Instant::now();
        let got = gauge.height_at(&l, &r, [at[0] as f32, at[1] as f32]);
        tally.millis.push(started.elapsed().as_secs_f64() * 1e3);
        match got {
            Ok(h) => {
                let started = Instant::now();
                let tilted = gauge.height_and_tilt_at(&l, &r, [at[0] as f32, at[1] as f32]);
                tally.tilt_millis.push(started.elapsed().as_secs_f64() * 1e3);
                tally.tilts.push((nut.tilt_deg, tilted.ok().and_then(|t| t.tilt_deg)));
                tally.errors.push(h.depth.depth_mm - truth);
                tally.height_errors.push(h.height_mm - (z - cell::simbin::MARKER_HEIGHT_MM));
            }
            Err(e) => {
                *tally.refusals.entry(e.kind()).or_default() += 1;
                tally.refused.push(e.to_string());
            }
        }
    }
    Ok(())
}

/// Runs `latentpick eval depth`.
pub fn run(args: &DepthArgs) -> anyhow::Result<()> {
    let scenes = args.common.trials(10, 2);
    let section = stereo_section(args)?;
    let jitter = Normal::new(0.0, args.grasp_jitter_px.max(0.0)).context("--grasp-jitter-px")?;
    let mut table = String::from(
        "| style | in style? | condition | scenes | graspable nuts | depth given | median abs error | 95th percentile | worst | mean error (bias) | height: median abs error | height: 95th percentile | height: worst | refused (why) | ms per depth (median, one core) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    let limit = args.max_tilt_deg.unwrap_or(cell::stereo::settings::DEFAULT_MAX_TILT_DEG);
    let mut tilt_table = format!(
        "| style | in style? | condition | graspable nuts measured | tilt: median abs error | 95th percentile | graspable measured over {limit}° (passed over) | nuts tilted past {max}° (top-most, in view) | of them measured over {limit}° | of them without a height | ms per height with its tilt (median, one core) |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        max = sim::truth::MAX_GRASP_TILT_DEG,
    );
    let mut rows = Vec::new();
    for style_name in &args.styles {
        let style = Style::parse(style_name).map_err(anyhow::Error::msg)?;
        for condition in &args.conditions {
            let preset =
                Preset::from_name(condition).with_context(|| format!("unknown condition {condition:?}"))?;
            let mut tally = Tally::default();
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.common.seed ^ 0xde97);
            let mut tilt_rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.common.seed ^ 0x7117);
            for t in 0..scenes {
                let config = cell::simbin::SimBinConfig {
                    preset: preset.name().into(),
                    style: style.name().into(),
                    seed: args.common.seed + t as u64,
                    ..Default::default()
                };
                let bin = cell::simbin::SimBin::new(config).map_err(|e| anyhow::anyhow!(e))?;
                measure(&bin, args, &section, &jitter, &mut rng, &mut tilt_rng, &mut tally)?;
            }
            let mut abs: Vec<f64> = tally.errors.iter().map(|e| e.abs()).collect();
            abs.sort_by(f64::total_cmp);
            let mut ms = tally.millis.clone();
            ms.sort_by(f64::total_cmp);
            let bias = tally.errors.iter().sum::<f64>() / tally.errors.len().max(1) as f64;
            let (median, p95, ms_median) = (quantile(&abs, 0.5), quantile(&abs, 0.95), quantile(&ms, 0.5));
            let worst = abs.last().copied().unwrap_or(f64::NAN);
            let mut height_abs: Vec<f64> = tally.height_errors.iter().map(|e| e.abs()).collect();
            height_abs.sort_by(f64::total_cmp);
            let (h_median, h_p95) = (quantile(&height_abs, 0.5), quantile(&height_abs, 0.95));
            let h_worst = height_abs.last().copied().unwrap_or(f64::NAN);
            let refused: Vec<String> = tally.refusals.iter().map(|(k, n)| format!("{n} {k}")).collect();
            let given = tally.errors.len();
            let trained_on = if in_style(style_name) { "yes" } else { "no" };
            table.push_str(&format!(
                "| {style_name} | {trained_on} | {condition} | {scenes} | {} | {given} ({:.0} %) | {median:.2} mm | {p95:.2} mm | {worst:.1} mm | {bias:+.2} mm | {h_median:.2} mm | {h_p95:.2} mm | {h_worst:.1} mm | {} | {ms_median:.1} |\n",
                tally.nuts,
                100.0 * given as f64 / tally.nuts.max(1) as f64,
                if refused.is_empty() { "none".to_string() } else { refused.join(", ") },
            ));
            let (flat, steep): (Vec<TiltPair>, Vec<TiltPair>) =
                tally.tilts.iter().copied().partition(|(truth, _)| *truth <= sim::truth::MAX_GRASP_TILT_DEG);
            let mut tilt_abs: Vec<f64> = flat.iter().filter_map(|(t, m)| m.map(|m| (m - t).abs())).collect();
            tilt_abs.sort_by(f64::total_cmp);
            let mut tilt_ms = tally.tilt_millis.clone();
            tilt_ms.sort_by(f64::total_cmp);
            let over = |v: &[TiltPair]| v.iter().filter(|(_, m)| m.is_some_and(|m| m > limit)).count();
            tilt_table.push_str(&format!(
                "| {style_name} | {trained_on} | {condition} | {} | {:.1}° | {:.1}° | {} | {} | {} | {} | {:.1} |\n",
                tilt_abs.len(),
                quantile(&tilt_abs, 0.5),
                quantile(&tilt_abs, 0.95),
                over(&flat),
                steep.len(),
                over(&steep),
                steep.iter().filter(|(_, m)| m.is_none()).count(),
                quantile(&tilt_ms, 0.5),
            ));
            rows.push(json!({
                "style": style_name, "condition": condition, "scenes": scenes, "nuts": tally.nuts,
                "errors_mm": tally.errors, "height_errors_mm": tally.height_errors, "height_median_abs_mm": h_median, "height_p95_abs_mm": h_p95, "refusals": tally.refusals, "refused": tally.refused, "median_abs_mm": median, "p95_abs_mm": p95,
                "bias_mm": bias, "ms_per_depth": tally.millis, "tilts_deg": tally.tilts, "ms_per_height_with_tilt": tally.tilt_millis,
            }));
        }
    }
    let command = command_line();
    let limits = cell::stereo::HeightLimits::default();
    let md = format!(
        "# Depth at graspable nuts from the stereo pair\n\n`{command}`\n\nThe simulated ZED 2i (120 mm baseline; 640×480 crops of each eye, about 1100 px focal length), \
         each graspable nut's grasp point moved by a detection error of σ = {} px, measured by the cell's height gauge (a grasp ring of {inner}–{outer} mm radius matched with a uniqueness margin of at least {uniq}{retry}; the disparity search bounded to heights of {} to {} mm above the calibration markers' plane, the plane found from the cell's own hand-eye calibration); \
         depth error = measured − true depth of the nut's top-face centre along the left eye's axis; height error = measured − true height of that point above the markers' plane, what the pick's Z is made of.\n\n{table}\n\n\
         ## The top face's tilt\n\nThe same nuts' tilt from the markers' plane, measured by matching the grasp ring with a disparity slope (the loop measures it only for the candidate it is about to pick, and passes over one tilted past `stereo.max_tilt_deg` while a sweep is left), against the truth; \
         and the nuts the gripper cannot take only for their tilt (top-most, at least {visible:.0} % in view, tilted past {max}°), which the measure should find too steep.\n\n{tilt_table}",
        args.grasp_jitter_px,
        limits.lowest_mm,
        limits.highest_mm,
        visible = 100.0 * sim::truth::MIN_VISIBLE_FRACTION,
        max = sim::truth::MAX_GRASP_TILT_DEG,
        inner = cell::stereo::DepthParams::default().inner_radius_mm,
        outer = section.ring_outer_mm,
        uniq = section.min_uniqueness,
        retry = if section.retry_ring_outer_mm > 0.0 {
            format!(
                ", and where it gives none a {} mm ring with a margin of {}",
                section.retry_ring_outer_mm, section.retry_min_uniqueness
            )
        } else {
            String::new()
        },
    );
    print!("{md}");
    write(&args.common.out, "depth.md", &md)?;
    let doc = json!({
        "command": command, "grasp_jitter_px": args.grasp_jitter_px,
        "ring_outer_mm": section.ring_outer_mm, "min_uniqueness": section.min_uniqueness, "rows": rows,
    });
    write(&args.common.out, "depth.json", &serde_json::to_string_pretty(&doc)?)?;
    Ok(())
}
