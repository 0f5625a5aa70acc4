//! `latentpick-server`: the detection server alone, as the server image
//! runs it. It links the engine, the models and the two fronts, and none of
//! the simulator, evaluation or plotting code of the `latentpick` lab binary
//! (whose `serve` runs the same [`server::serve`]).

use clap::{Parser, Subcommand};

/// latentpick's detection server: HTTP and gRPC over the engine.
#[derive(Debug, Parser)]
#[command(name = "latentpick-server", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Serve the engine over HTTP and gRPC (the default).
    Serve(server::ServeArgs),
    /// Exit 0 if a running server's /healthz answers 200 (the image's HEALTHCHECK).
    Healthcheck(server::healthcheck::HealthcheckArgs),
}

/// `serve`'s flags alone: their defaults and `LATENTPICK_*` environment,
/// for a bare `latentpick-server`.
#[derive(Debug, Parser)]
struct ServeDefaults {
    #[command(flatten)]
    serve: server::ServeArgs,
}

fn main() -> anyhow::Result<()> {
    let command = Cli::parse()
        .command
        .unwrap_or_else(|| Command::Serve(ServeDefaults::parse_from(["latentpick-server"]).serve));
    match command {
        Command::Serve(args) => {
            let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
            runtime.block_on(server::serve(args))
        }
        Command::Healthcheck(args) => server::healthcheck::run(&args),
    }
}
