//! `latentpick`: the command line of the latentpick detection service.
//!
//! Subcommands today: `demo` (the default job: the shipped models and the
//! engine on one simulated bin), `match` (ZNCC of a template over an image,
//! with its score map as `.npy`), and `sim render` / `sim export` (simulated
//! bin scenes, their ground truth, and training data), and `serve` (the
//! HTTP server). `eval` joins with its issue.

mod demo;
mod imageio;
mod matching;
mod npy;
mod simulate;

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
    /// Update a template by CEM, match it, and refine YOLO proposals on a simulated bin.
    Demo(demo::DemoArgs),
    /// Match a template image over a frame image (OpenCV TM_CCOEFF_NORMED).
    Match(matching::MatchArgs),
    /// The bin-scene simulator.
    #[command(subcommand)]
    Sim(simulate::SimCommand),
    /// Serve the engine over HTTP.
    Serve(server::ServeArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Demo(demo::DemoArgs::default())) {
        Command::Demo(args) => demo::run(&args),
        Command::Match(args) => matching::run(&args),
        Command::Sim(command) => simulate::run(&command),
        Command::Serve(args) => {
            let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            runtime.block_on(server::serve(args))
        }
    }
}
