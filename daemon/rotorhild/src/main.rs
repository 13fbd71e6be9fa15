//! `rotorhild`: the plant daemon. Steps the rig's plant at its fixed step (50 µs) in lockstep
//! with a controller or on real-time deadlines, and reports what it measured.

mod args;
mod replay;
mod run;
mod source;
mod status;
mod summary;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = args::Args::parse();
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
    match run::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        // The run ended on a plant fault, its summary written (see the README's exit codes).
        Err(e) if e.downcast_ref::<run::PlantFaulted>().is_some() => {
            eprintln!("rotorhild: {e:#}");
            ExitCode::from(3)
        }
        Err(e) => {
            eprintln!("rotorhild: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
