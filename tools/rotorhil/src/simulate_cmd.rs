//! `rotorhil simulate`: unbalance runs at constant speeds (orbits, time responses, the Table
//! VIII cost) and a run-up through the critical speed, on the daemon's own plant step in
//! lockstep with the reference controller (`rotorhil_rt::unbalance_run`).

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::controller_bridge::internal_controller;
use rotorhil_rt::unbalance_run::{run_at_speed, run_up, EnvelopePoint, RunSettings, SpeedRun};
use serde::Serialize;

use crate::plot::{write_svg, Axis, Figure, Panel, Series, SeriesStyle};

#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller: A, B (Table VII, built in) or a controller file.
    #[arg(long, default_value = "B")]
    pub controller: String,
    /// Speeds to run at (rpm), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1000,1600,2000,2500")]
    pub speeds: Vec<f64>,
    /// Time to reach steady state at each speed (s).
    #[arg(long, default_value_t = 2.0, value_parser = |t: &str| rotorhil_rt::cli_values::seconds_in(t, 0.001..=3600.0))]
    pub settle_s: f64,
    /// Steady-state window recorded and costed (s; Table VIII: 100 ms).
    #[arg(long, default_value_t = 0.1, value_parser = |t: &str| rotorhil_rt::cli_values::seconds_in(t, 0.001..=600.0))]
    pub record_s: f64,
    /// Keep gravity (the thesis's simulations, on the linear model, had none; see the README).
    #[arg(long)]
    pub gravity: bool,
    /// Run-up: to this speed (rpm; 0 skips it).
    #[arg(long, default_value_t = 3000.0)]
    pub run_up_to_rpm: f64,
    /// Run-up acceleration (rpm/s).
    #[arg(long, default_value_t = 200.0, value_parser = |t: &str| rotorhil_rt::cli_values::number_in(t, 1.0..=1e6, "rpm/s"))]
    pub accel_rpm_per_s: f64,
    /// Cost weights of eq. 4.4 (x in µm, current in A).
    #[arg(long, default_value_t = 1.0)]
    pub w1: f64,
    #[arg(long, default_value_t = 19_000.0)]
    pub w2: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Write orbit, time-response and run-up plots (SVG) into this directory.
    #[arg(long, value_name = "DIR")]
    pub svg: Option<PathBuf>,
}

/// What `--json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct SimulateResult {
    pub controller: String,
    pub gravity: bool,
    pub runs: Vec<SpeedRun>,
    pub run_up: Vec<EnvelopePoint>,
    /// Speed of the largest AMB-sensor response in the run-up (rpm).
    pub run_up_peak_rpm: Option<f64>,
}

/// Table VIII, simulation columns, for the built-in controllers.
fn thesis_cost(controller: &str, rpm: f64) -> Option<f64> {
    let table: [(f64, f64, f64); 4] = [
        (1000.0, 0.0020, 0.1473),
        (1600.0, 0.0701, 7.7121),
        (2000.0, 0.2686, 15.0440),
        (2500.0, 0.0664, 4.4818),
    ];
    let row = table.iter().find(|r| (r.0 - rpm).abs() < 1e-9)?;
    match controller {
        "A" => Some(row.1),
        "B" => Some(row.2),
        _ => None,
    }
}

pub fn run(out: &mut String, args: &SimulateArgs) -> anyhow::Result<()> {
    let mut rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    // Not yet any rig: its orbits, Table VIII cost and run-up read amb_x, amb_y, disk_x, disk_y. Refused rather than mislabelled.
    rig.spec
        .has_thesis_layout()
        .map_err(|e| anyhow::anyhow!("rotorhil simulate runs rigs of the thesis layout only (its orbits, Table VIII cost and run-up read amb_x, amb_y, disk_x, disk_y): {e}"))?;
    if !args.gravity {
        rig.spec.rig.gravity_m_per_s2 = 0.0;
    }
    let max_rpm = rig.spec.plant.max_speed_rpm;
    for &rpm in &args.speeds {
        anyhow::ensure!(
            rpm.is_finite() && (0.0..=max_rpm).contains(&rpm),
            "--speeds: {rpm} rpm is outside 0 to {max_rpm} rpm (plant.max_speed_rpm)"
        );
    }
    for (name, v) in [
        ("--settle-s", args.settle_s),
        ("--record-s", args.record_s),
        ("--accel-rpm-per-s", args.accel_rpm_per_s),
    ] {
        anyhow::ensure!(v.is_finite() && v > 0.0, "{name} {v} must be positive");
    }
    anyhow::ensure!(
        args.run_up_to_rpm.is_finite() && (0.0..=max_rpm).contains(&args.run_up_to_rpm),
        "--run-up-to-rpm {} is outside 0 to {max_rpm} rpm",
        args.run_up_to_rpm
    );
    let spec = ControllerSpec::resolve(&args.controller).context("loading the controller")?;
    let plant = Plant::new(&rig, false).context("building the plant")?;
    let max_current = rig.max_control_current_a();
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let controller = || {
        internal_controller(&spec, &manifest, plant.step_s, max_current)
            .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))
    };
    let settings = RunSettings {
        settle_s: args.settle_s,
        record_s: args.record_s,
        w1: args.w1,
        w2: args.w2,
        max_current_a: max_current,
    };
    let mut runs = Vec::new();
    for &rpm in &args.speeds {
        runs.push(run_at_speed(&plant, controller()?, rpm, &settings));
    }
    let run_up = if args.run_up_to_rpm > 0.0 {
        run_up(
            &plant,
            controller()?,
            args.run_up_to_rpm,
            args.accel_rpm_per_s,
            0.1,
            max_current,
        )
    } else {
        Vec::new()
    };
    let run_up_peak_rpm = run_up
        .iter()
        .max_by(|a, b| a.amb_x_m.total_cmp(&b.amb_x_m))
        .map(|p| p.speed_rpm);
    let result = SimulateResult {
        controller: spec.name.clone(),
        gravity: args.gravity,
        runs,
        run_up,
        run_up_peak_rpm,
    };
    if let Some(dir) = &args.svg {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the plot directory {}", dir.display()))?;
        for r in &result.runs {
            write_svg(
                &orbit_figure(r, &spec.name),
                &dir.join(format!("orbit-{}rpm.svg", r.speed_rpm)),
            )?;
            write_svg(
                &time_figure(r, &spec.name),
                &dir.join(format!("time-{}rpm.svg", r.speed_rpm)),
            )?;
        }
        if !result.run_up.is_empty() {
            write_svg(&run_up_figure(&result), &dir.join("run-up.svg"))?;
        }
    }
    if args.json {
        out.push_str(&serde_json::to_string_pretty(&result)?);
        out.push('\n');
        return Ok(());
    }
    writeln!(
        out,
        "rotorhil simulate: controller {}, {}, {} s settle + {} s window, W1 {} W2 {}",
        spec.name,
        if args.gravity {
            "gravity on"
        } else {
            "no gravity"
        },
        args.settle_s,
        args.record_s,
        args.w1,
        args.w2
    )?;
    writeln!(
        out,
        "{:>7} {:>11} {:>11} {:>11} {:>11} {:>10} {:>10} {:>12}",
        "rpm", "AMB x µm", "AMB y µm", "disk x µm", "disk y µm", "J x", "J y", "Table VIII"
    )?;
    for r in &result.runs {
        writeln!(
            out,
            "{:>7} {:>11.3} {:>11.3} {:>11.3} {:>11.3} {:>10.4} {:>10.4} {:>12}",
            r.speed_rpm,
            r.amb_x.amplitude_m * 1e6,
            r.amb_y.amplitude_m * 1e6,
            r.disk_x.amplitude_m * 1e6,
            r.disk_y.amplitude_m * 1e6,
            r.cost_x,
            r.cost_y,
            thesis_cost(&spec.name, r.speed_rpm).map_or("-".to_owned(), |j| format!("{j}"))
        )?;
    }
    if let Some(peak) = result.run_up_peak_rpm {
        writeln!(
            out,
            "run-up to {} rpm at {} rpm/s: largest AMB-sensor response at {:.0} rpm",
            args.run_up_to_rpm, args.accel_rpm_per_s, peak
        )?;
    }
    Ok(())
}

fn line(label: &str, points: Vec<(f64, f64)>) -> Series {
    Series {
        label: label.to_owned(),
        points,
        style: SeriesStyle::Line,
    }
}

fn axis(label: &str) -> Axis {
    Axis {
        label: label.to_owned(),
        log: false,
        range: None,
    }
}

fn orbit_figure(r: &SpeedRun, controller: &str) -> Figure {
    let um = |v: f64| v * 1e6;
    Figure {
        title: format!("Orbits at {} rpm, controller {controller}", r.speed_rpm),
        x: axis("x [µm]"),
        panels: vec![Panel {
            y: axis("y [µm]"),
            series: vec![
                line(
                    "AMB sensor",
                    r.samples
                        .iter()
                        .map(|s| (um(s.amb_x_m), um(s.amb_y_m)))
                        .collect(),
                ),
                line(
                    "disk",
                    r.samples
                        .iter()
                        .map(|s| (um(s.disk_x_m), um(s.disk_y_m)))
                        .collect(),
                ),
            ],
        }],
    }
}

fn time_figure(r: &SpeedRun, controller: &str) -> Figure {
    let ms = |s: &rotorhil_rt::unbalance_run::Sample| s.time_s * 1e3;
    let ch = |f: fn(&rotorhil_rt::unbalance_run::Sample) -> f64| -> Vec<(f64, f64)> {
        r.samples.iter().map(|s| (ms(s), f(s) * 1e6)).collect()
    };
    Figure {
        title: format!(
            "Time response at {} rpm, controller {controller}",
            r.speed_rpm
        ),
        x: axis("time in the steady-state window [ms]"),
        panels: vec![
            Panel {
                y: axis("AMB sensor [µm]"),
                series: vec![line("x", ch(|s| s.amb_x_m)), line("y", ch(|s| s.amb_y_m))],
            },
            Panel {
                y: axis("disk [µm]"),
                series: vec![line("x", ch(|s| s.disk_x_m)), line("y", ch(|s| s.disk_y_m))],
            },
        ],
    }
}

fn run_up_figure(r: &SimulateResult) -> Figure {
    let ch = |f: fn(&EnvelopePoint) -> f64| -> Vec<(f64, f64)> {
        r.run_up.iter().map(|p| (p.speed_rpm, f(p) * 1e6)).collect()
    };
    Figure {
        title: format!(
            "Run-up, controller {}: largest response at {:.0} rpm",
            r.controller,
            r.run_up_peak_rpm.unwrap_or(f64::NAN)
        ),
        x: axis("speed [rpm]"),
        panels: vec![Panel {
            y: axis("response amplitude [µm]"),
            series: vec![
                line("AMB x", ch(|p| p.amb_x_m)),
                line("AMB y", ch(|p| p.amb_y_m)),
                line("disk x", ch(|p| p.disk_x_m)),
                line("disk y", ch(|p| p.disk_y_m)),
            ],
        }],
    }
}
