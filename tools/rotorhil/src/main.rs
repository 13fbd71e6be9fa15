//! `rotorhil`: analysis commands on the rig's plant model — modes, Campbell diagram, frequency
//! response — printing tables or JSON and drawing report-quality SVG plots.

mod bode_cmd;
mod campbell_cmd;
mod ctl_cmd;
mod dbc_cmd;
mod describe_cmd;
mod export_cmd;
mod heatmap;
mod latency_cmd;
mod model_args;
mod modes_cmd;
mod plot;
mod simulate_cmd;
mod sweep_cmd;
mod test_cmd;
mod tune_cmd;

use std::io::Write;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "rotorhil",
    version,
    about = "Analysis of the rotorhil rig: modes, Campbell diagram, frequency response, tuning"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Eigenvalues of the rig model as modes (frequency, damping, whirl).
    Modes(modes_cmd::ModesArgs),
    /// Whirl frequencies against speed, the 1× line and the critical speeds.
    Campbell(campbell_cmd::CampbellArgs),
    /// Frequency response between two signals (figs. 3.6, 3.12, 3.13 of the thesis).
    Bode(bode_cmd::BodeArgs),
    /// The rig's protocol-2 manifest: every channel of the frames, and the manifest id.
    Describe(describe_cmd::DescribeArgs),
    /// The DBC of the rig's CAN frames, generated from its manifest.
    Dbc(dbc_cmd::DbcArgs),
    /// Talk to a running rotorhild: speed, unbalance, AMB on/off, stats.
    Ctl(ctl_cmd::CtlArgs),
    /// Cost-function PD tuning over a K_P x K_D grid (thesis chapter 4).
    Tune(tune_cmd::TuneArgs),
    /// Unbalance runs on the daemon's plant: orbits, time responses, Table VIII cost, run-up.
    Simulate(simulate_cmd::SimulateArgs),
    /// Stepped-sine identification on the daemon's loop, beside the model (figs. 2.12, 5.1).
    Sweep(sweep_cmd::SweepArgs),
    /// A recording (rotorhild --record) as CSV.
    Export(export_cmd::ExportArgs),
    /// Latency percentiles and distribution plots from rotorhild's .hlog files.
    Latency(latency_cmd::LatencyArgs),
    /// Scenario files as test cases with verdicts: a table, results.json, JUnit, a report.
    Test(test_cmd::TestArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut out = String::new();
    let result = match cli.command {
        Command::Modes(args) => modes_cmd::run(&mut out, &args),
        Command::Campbell(args) => campbell_cmd::run(&mut out, &args),
        Command::Bode(args) => bode_cmd::run(&mut out, &args),
        Command::Describe(args) => describe_cmd::run(&mut out, &args),
        Command::Dbc(args) => dbc_cmd::run(&mut out, &args),
        Command::Ctl(args) => ctl_cmd::run(&mut out, &args),
        Command::Tune(args) => tune_cmd::run(&mut out, &args),
        Command::Simulate(args) => simulate_cmd::run(&mut out, &args),
        Command::Sweep(args) => sweep_cmd::run(&mut out, &args),
        Command::Export(args) => export_cmd::run(&mut out, &args),
        Command::Latency(args) => latency_cmd::run(&mut out, &args),
        Command::Test(args) => test_cmd::run(&mut out, &args),
    };
    // Whatever was produced is printed even on error; a closed pipe (`| head`) is not an error.
    let _ = std::io::stdout().write_all(out.as_bytes());
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rotorhil: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
