//! `rotorhil export FILE --csv`: a recording as one CSV row per step, for spreadsheets.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;

#[derive(Debug, Clone, Args)]
pub struct ExportArgs {
    /// A recording written by `rotorhild --record`.
    pub file: PathBuf,
    /// Write CSV (the only format so far; required, so a later one does not change the meaning).
    #[arg(long, required = true)]
    pub csv: bool,
    /// Also the plant state of every step (one column per state).
    #[arg(long)]
    pub state: bool,
    /// Write here instead of standard output.
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
}

pub fn run(out: &mut String, args: &ExportArgs) -> anyhow::Result<()> {
    let rec = rotorhil_record::read(&args.file, args.state)?;
    let mut csv = String::from(
        "step,time_s,amb_x_m,amb_y_m,disk_x_m,disk_y_m,amb_x_code,amb_y_code,disk_x_code,disk_y_code,\
coil_current_x_a,coil_current_y_a,speed_rpm,rotor_angle_rad,in_contact,amb_enabled,\
command_x_a,command_y_a,injected_axis,injected_a",
    );
    if args.state {
        for i in 0..rec.info.state_count {
            write!(csv, ",x{i}")?;
        }
    }
    csv.push('\n');
    for (i, (s, c)) in rec.sensors.iter().zip(&rec.commands).enumerate() {
        write!(
            csv,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.step,
            s.time_ns as f64 * 1e-9,
            s.amb_x_m,
            s.amb_y_m,
            s.disk_x_m,
            s.disk_y_m,
            s.amb_x_code,
            s.amb_y_code,
            s.disk_x_code,
            s.disk_y_code,
            s.coil_current_x_a,
            s.coil_current_y_a,
            s.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
            s.rotor_angle_rad,
            u8::from(s.in_contact),
            u8::from(s.amb_enabled),
            c.current_x_a,
            c.current_y_a,
            match c.injected_axis {
                rotorhil_rt::lockstep::CurrentAxis::X => "x",
                rotorhil_rt::lockstep::CurrentAxis::Y => "y",
            },
            c.injected_a
        )?;
        if let Some(x) = rec.states.get(i) {
            for v in &x.x {
                write!(csv, ",{v}")?;
            }
        }
        csv.push('\n');
    }
    match &args.out {
        Some(p) => std::fs::write(p, csv).with_context(|| format!("writing {}", p.display()))?,
        None => out.push_str(&csv),
    }
    Ok(())
}
