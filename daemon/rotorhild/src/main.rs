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
    match run::run(&args) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rotorhild: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
