//! `latentpick`: the command line of the latentpick detection service.
//!
//! Subcommands today: `demo` (the default job: the kernels on a synthetic
//! bin) and `match` (ZNCC of a template over an image, with its score map
//! as `.npy`), `sim render` (a simulated bin scene and its ground truth).
//! `serve` and `eval` join as their crates land.

mod demo;
mod imageio;
mod matching;
mod npy;
mod simulate;
mod synthetic;

use clap::{Parser, Subcommand};

/// Template search in a VAE latent space for robotic bin picking.
#[derive(Debug, Parser)]
#[command(name = "latentpick", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Search a template for a synthetic bin with CEM + ZNCC and report detections.
    Demo(demo::DemoArgs),
    /// Match a template image over a frame image (OpenCV TM_CCOEFF_NORMED).
    Match(matching::MatchArgs),
    /// The bin-scene simulator.
    #[command(subcommand)]
    Sim(simulate::SimCommand),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Demo(demo::DemoArgs::default())) {
        Command::Demo(args) => demo::run(&args),
        Command::Match(args) => matching::run(&args),
        Command::Sim(command) => simulate::run(&command),
    }
}
