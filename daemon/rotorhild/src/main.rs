//! `rotorhild`: the plant daemon. Steps the rig's plant at its fixed step (50 µs) in lockstep
//! with a controller or on real-time deadlines, and reports what it measured.

mod args;
mod exit;
mod fault_at;
mod live;
mod lockstep_loop;
mod outputs;
mod print;
mod replay;
mod run;
mod signals;
mod source;
mod status;
mod summary;

use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let args = args::Args::parse();
    init_logging();
    match run::run(&args) {
        Ok(ended) => ended.code(),
        Err(e) => {
            eprintln!("rotorhild: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// `tracing` to stderr, `RUST_LOG` or info; colour only on a terminal.
fn init_logging() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info")),
        )
        .init();
}
