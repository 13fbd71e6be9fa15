//! `rotorhild`: the plant daemon. Steps the rig's plant at its fixed step (50 µs) in lockstep
//! with a controller or on real-time deadlines, and reports what it measured.

mod args;
mod exit;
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
    match run::run(&args) {
        Ok(ended) => ended.code(),
        Err(e) => {
            eprintln!("rotorhild: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
