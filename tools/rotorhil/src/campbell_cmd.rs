//! `rotorhil campbell`: whirl branches against speed, the 1× line, critical speeds.

use std::fmt::Write as _;
use std::path::PathBuf;

use clap::Args;
use rotorhil_plant::campbell::{campbell_of, CampbellOptions, DampedCampbell};
use rotorhil_plant::modes::{modes_kept, Mode, Whirl};
use serde::Serialize;

use crate::model_args::{LoopInfo, ModelArgs};
use crate::plot::{write_svg, Axis, Figure, Panel, Series, SeriesStyle};

#[derive(Debug, Clone, Args)]
pub struct CampbellArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Highest speed (rpm); the rig's motor reaches 15 000 rpm.
    #[arg(long, default_value_t = 15_000.0)]
    pub max_rpm: f64,
    /// Number of speeds from 0 to --max-rpm.
    #[arg(long, default_value_t = 300)]
    pub points: usize,
    /// Highest whirl frequency shown (Hz).
    #[arg(long, default_value_t = 1000.0)]
    pub max_hz: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write the diagram as SVG.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// The JSON report: the diagram's fields (`speeds_rpm`, `forward_hz`, `backward_hz`,
/// `critical_speeds`), the damping ratio beside every branch point, and which loop.
#[derive(Serialize)]
struct CampbellReport<'a> {
    model: &'a str,
    #[serde(rename = "loop")]
    loop_info: &'a LoopInfo,
    #[serde(flatten)]
    diagram: &'a DampedCampbell,
}

pub fn run(out: &mut String, args: &CampbellArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.max_rpm.is_finite() && args.max_rpm > 0.0,
        "--max-rpm {} must be a positive number",
        args.max_rpm
    );
    anyhow::ensure!(
        args.points >= 2,
        "--points {} must be at least 2",
        args.points
    );
    anyhow::ensure!(
        args.max_hz.is_finite() && args.max_hz > 0.0,
        "--max-hz {} must be a positive number",
        args.max_hz
    );
    let built = args.model.build()?;
    let options = CampbellOptions {
        max_speed_rpm: args.max_rpm,
        points: args.points,
        max_frequency_hz: args.max_hz,
        max_damping_ratio: 0.5,
    };
    let damped = if built.is_discrete() {
        campbell_of(&options, |omega| -> anyhow::Result<Vec<Mode>> {
            let rpm = omega / rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
            let found = built.discrete_loop(rpm)?.modes(0.0)?;
            Ok(found.modes.into_iter().map(|m| m.mode).collect())
        })?
    } else {
        let lti = built.lti_for_modes()?;
        campbell_of(&options, |omega| {
            modes_kept(&lti, omega, 0.0, |lambda| options.keeps_root(lambda))
        })?
    };
    let diagram = &damped.diagram;
    if let Some(path) = &args.svg {
        write_svg(&figure(diagram, &built.short), path)?;
    }
    if args.json {
        let report = CampbellReport {
            model: &built.description,
            loop_info: &built.loop_info,
            diagram: &damped,
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(());
    }
    writeln!(out, "{}", built.description)?;
    writeln!(out, "loop: {}", built.loop_info.description)?;
    writeln!(
        out,
        "{} speeds from 0 to {} rpm; {} forward and {} backward branches below {} Hz",
        diagram.speeds_rpm.len(),
        args.max_rpm,
        diagram.forward_hz.len(),
        diagram.backward_hz.len(),
        args.max_hz
    )?;
    writeln!(out, "critical speeds (crossings of the 1x line):")?;
    if diagram.critical_speeds.is_empty() {
        writeln!(out, "  none below {} rpm", args.max_rpm)?;
    }
    for c in &diagram.critical_speeds {
        let (whirl, zeta) = if c.whirl == Whirl::Forward {
            ("forward", &damped.forward_damping_ratio)
        } else {
            ("backward", &damped.backward_damping_ratio)
        };
        writeln!(
            out,
            "  {:>10.1} rpm  {:>8.2} Hz  {} branch {}, damping ratio {:.4}",
            c.speed_rpm,
            c.frequency_hz,
            whirl,
            c.branch + 1,
            damping_near(&diagram.speeds_rpm, &zeta[c.branch], c.speed_rpm)
        )?;
    }
    if let Some(path) = &args.svg {
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

/// The branch's damping ratio at the listed speed nearest `speed_rpm`.
fn damping_near(speeds_rpm: &[f64], zeta: &[f64], speed_rpm: f64) -> f64 {
    speeds_rpm
        .iter()
        .zip(zeta)
        .min_by(|p, q| (p.0 - speed_rpm).abs().total_cmp(&(q.0 - speed_rpm).abs()))
        .map_or(f64::NAN, |p| *p.1)
}

fn figure(d: &rotorhil_plant::campbell::Campbell, description: &str) -> Figure {
    let mut series = Vec::new();
    let branch_series = |branches: &[Vec<f64>], label: &str, style| {
        branches
            .iter()
            .enumerate()
            .map(|(i, f)| Series {
                label: if i == 0 {
                    label.to_owned()
                } else {
                    String::new()
                },
                points: d
                    .speeds_rpm
                    .iter()
                    .copied()
                    .zip(f.iter().copied())
                    .collect(),
                style,
            })
            .collect::<Vec<_>>()
    };
    series.extend(branch_series(
        &d.forward_hz,
        "forward whirl (solid)",
        SeriesStyle::Line,
    ));
    series.extend(branch_series(
        &d.backward_hz,
        "backward whirl (dashed)",
        SeriesStyle::Dashed,
    ));
    let max_rpm = d.speeds_rpm.last().copied().unwrap_or(0.0);
    series.push(Series {
        label: "1x (synchronous)".to_owned(),
        points: vec![(0.0, 0.0), (max_rpm, max_rpm / 60.0)],
        style: SeriesStyle::Dashed,
    });
    series.push(Series {
        label: "critical speeds".to_owned(),
        points: d
            .critical_speeds
            .iter()
            .map(|c| (c.speed_rpm, c.frequency_hz))
            .collect(),
        style: SeriesStyle::Markers,
    });
    Figure {
        title: format!("Campbell diagram: {description}"),
        x: Axis {
            label: "Rotor speed (rpm)".to_owned(),
            log: false,
            range: Some((0.0, max_rpm)),
        },
        panels: vec![Panel {
            y: Axis {
                label: "Whirl frequency (Hz)".to_owned(),
                log: false,
                range: None,
            },
            series,
        }],
    }
}
