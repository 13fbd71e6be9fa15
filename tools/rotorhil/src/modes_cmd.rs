//! `rotorhil modes`: the eigenvalues of the model as a table or JSON.

use clap::Args;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::modes::{modes, Mode, Whirl};
use serde::Serialize;
use std::fmt::Write as _;

use crate::model_args::ModelArgs;

#[derive(Debug, Clone, Args)]
pub struct ModesArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Rotor speed (rpm).
    #[arg(long, default_value_t = 0.0)]
    pub speed_rpm: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct ModesReport<'a> {
    model: &'a str,
    speed_rpm: f64,
    modes: &'a [Mode],
}

pub fn run(out: &mut String, args: &ModesArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.speed_rpm.is_finite(),
        "--speed-rpm {} is not a finite number",
        args.speed_rpm
    );
    let built = args.model.build()?;
    let lti = built.lti_for_modes()?;
    let ms = modes(&lti, args.speed_rpm * RAD_PER_S_PER_RPM)?;
    if args.json {
        let report = ModesReport {
            model: &built.description,
            speed_rpm: args.speed_rpm,
            modes: &ms,
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(());
    }
    writeln!(out, "{}", built.description)?;
    writeln!(
        out,
        "{} states, speed {} rpm",
        lti.state_count(),
        args.speed_rpm
    )?;
    writeln!(
        out,
        "{:>4} {:>14} {:>14} {:>10} {:>14} {:>9} {:>6}",
        "#", "frequency_hz", "natural_hz", "damping", "growth_per_s", "whirl", "rigid"
    )?;
    for (i, m) in ms.iter().enumerate() {
        let whirl = match m.whirl {
            Whirl::Forward => "forward",
            Whirl::Backward => "backward",
            Whirl::None => "-",
        };
        let note = if m.growth_rate_per_s > 0.0 {
            "  UNSTABLE"
        } else {
            ""
        };
        writeln!(
            out,
            "{:>4} {:>14.3} {:>14.3} {:>10.4} {:>14.3} {:>9} {:>6}{}",
            i + 1,
            m.frequency_hz,
            m.natural_frequency_hz,
            m.damping_ratio,
            m.growth_rate_per_s,
            whirl,
            if m.rigid { "yes" } else { "" },
            note
        )?;
    }
    Ok(())
}
