//! How a run ended, as the process's exit code (documented in the README, "Exit codes"):
//! - 0: the run completed (its steps or `--duration`, or stopped by SIGTERM/SIGHUP/SIGINT),
//!   every output written;
//! - 1: an error before or without a run (bad rig, refused path, no controller);
//! - 2: a bad command line (clap's usage error);
//! - 3: the plant state became non-finite and the run stopped at that step; the summary (with
//!   `plant_fault`), histograms and recording are written (3 wins over 4);
//! - 4: the run completed and everything else was written, but an output failed (a full
//!   disk under `--record`, `--histograms` or `--summary-json`): the summary says which.
//!
//! A second stop signal exits at once with 128 + its number (see `signals`).

use std::process::ExitCode;

/// The end of a run that got as far as its summary.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Ended {
    Completed,
    PlantFault,
    OutputFailed,
}

impl Ended {
    pub fn code(self) -> ExitCode {
        match self {
            Ended::Completed => ExitCode::SUCCESS,
            Ended::PlantFault => ExitCode::from(3),
            Ended::OutputFailed => ExitCode::from(4),
        }
    }
}
