//! `latentpick`: the command line of the latentpick detection service.
//!
//! Subcommands today: `demo` (the default job: the server and one
//! simulated cell clearing a bin), `tour` (the engine's procedures on one
//! simulated frame), `match` (ZNCC of a template over an image,
//! with its score map as `.npy`), `sim render` / `sim export` (simulated
//! bin scenes, their ground truth, and training data), `serve` (the
//! HTTP and gRPC server, as `latentpick-server serve`), `healthcheck` and
//! `eval` (the paper's experiments on the simulator). The server image runs
//! `latentpick-server`, which links none of the simulator, eval or plotting
//! code this binary carries.

mod demo;
mod eval;
mod imageio;
mod matching;
mod npy;
mod simulate;
mod tour;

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
    /// The default job: the server and one simulated cell clearing a bin of 25 nuts.
    Demo(demo::DemoArgs),
    /// Update a template by CEM, match it, and refine YOLO proposals on one simulated frame.
    Tour(tour::TourArgs),
    /// Match a template image over a frame image (OpenCV TM_CCOEFF_NORMED).
    Match(matching::MatchArgs),
    /// The bin-scene simulator.
    #[command(subcommand)]
    Sim(simulate::SimCommand),
    /// Serve the engine over HTTP.
    Serve(server::ServeArgs),
    /// The paper's experiments on the simulator: tables, JSON and plots.
    #[command(subcommand)]
    Eval(eval::EvalCommand),
    /// Exit 0 if a running server's /healthz answers 200 (the image's HEALTHCHECK).
    Healthcheck(server::healthcheck::HealthcheckArgs),
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.command.unwrap_or(Command::Demo(demo::DemoArgs::default())) {
        Command::Demo(args) => {
            let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            runtime.block_on(demo::run(args))
        }
        Command::Tour(args) => tour::run(&args),
        Command::Match(args) => matching::run(&args),
        Command::Sim(command) => simulate::run(&command),
        Command::Serve(args) => {
            let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            runtime.block_on(server::serve(args))
        }
        Command::Eval(command) => eval::run(&command),
        Command::Healthcheck(args) => server::healthcheck::run(&args),
    }
}
