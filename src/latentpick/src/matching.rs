//! `latentpick match`: a template over a frame, peaks to stdout, the score
//! map optionally as `.npy` (used by the OpenCV cross-check).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use kernels::peaks::{find_peaks, PeakParams};
use kernels::zncc::{MatchContext, Method};

/// Arguments of `latentpick match`.
#[derive(Debug, Args)]
pub struct MatchArgs {
    /// The frame image (PNG, JPEG or PNM).
    #[arg(long)]
    frame: PathBuf,
    /// The template image; must fit inside the frame.
    #[arg(long)]
    template: PathBuf,
    /// Lowest score reported as a peak.
    #[arg(long, default_value_t = 0.68)]
    threshold: f32,
    /// At most this many peaks.
    #[arg(long, default_value_t = 50)]
    max_peaks: usize,
    /// How to correlate: auto, fft or direct.
    #[arg(long, default_value = "auto", value_parser = parse_method)]
    method: Method,
    /// Write the full score map here as a NumPy `.npy` array.
    #[arg(long)]
    map_out: Option<PathBuf>,
}

fn parse_method(text: &str) -> Result<Method, String> {
    match text {
        "auto" => Ok(Method::Auto),
        "fft" => Ok(Method::Fft),
        "direct" => Ok(Method::Direct),
        other => Err(format!("unknown method {other:?}: use auto, fft or direct")),
    }
}

/// Runs the subcommand.
pub fn run(args: &MatchArgs) -> anyhow::Result<()> {
    let frame = crate::imageio::load_gray(&args.frame)?;
    let template = crate::imageio::load_gray(&args.template)?;
    let (tw, th) = (template.width(), template.height());
    let ctx =
        MatchContext::with_method(frame.view(), tw, th, args.method).context("cannot match these images")?;
    let map = ctx.score_map(template.view())?;
    let params = PeakParams { threshold: args.threshold, window: (tw, th), max_peaks: args.max_peaks };
    let peaks = find_peaks(&map, &params);
    println!("frame {}x{}, template {tw}x{th}, method {}", frame.width(), frame.height(), ctx.method());
    let best = map.best();
    println!("best {:.6} at ({}, {})", best.score, best.x, best.y);
    println!("{} peaks >= {}", peaks.len(), args.threshold);
    for p in &peaks {
        let (cx, cy) = p.center(tw, th);
        println!("  {:.6} at ({}, {}), centre ({cx:.1}, {cy:.1})", p.score, p.x, p.y);
    }
    if let Some(path) = &args.map_out {
        let file =
            std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        crate::npy::write_f32(std::io::BufWriter::new(file), map.width(), map.height(), map.scores())
            .with_context(|| format!("cannot write {}", path.display()))?;
    }
    Ok(())
}
