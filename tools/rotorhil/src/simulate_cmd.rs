//! `rotorhil simulate`: unbalance runs at constant speeds (orbits, time responses, the Table
//! VIII cost) and a run-up through the critical speed, on the daemon's own plant step in
//! lockstep with the reference controller (`rotorhil_rt::unbalance_run`). Any rig: every
//! signal goes by its manifest name (sensor channels, current axes); the thesis rig's Table
//! VIII values are printed beside its costs for the built-in controllers A and B.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::controller_bridge::internal_controller;
use rotorhil_rt::unbalance_run::{
    envelope_peak, run_at_speed, run_up, AxisName, EnvelopePoint, OrbitPlane, RunChannels,
    RunSettings, SensorName, SpeedRun,
};
use serde::Serialize;

use crate::plot::{write_svg, Axis, Figure, Panel, Series, SeriesStyle};

#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller: A, B (Table VII, built in), B2 (built in, per axis) or a controller file.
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
    /// The sensor channel whose largest run-up response is reported (default: the sensor of
    /// the rig's first current axis; on the thesis rig amb_x).
    #[arg(long, value_name = "SENSOR")]
    pub peak_sensor: Option<String>,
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
    pub rig: String,
    pub controller: String,
    pub gravity: bool,
    /// The rig's sensor channels and current axes (each with the sensor its cost weighs).
    pub sensors: Vec<SensorName>,
    pub axes: Vec<AxisName>,
    pub runs: Vec<SpeedRun>,
    pub run_up: Vec<EnvelopePoint>,
    /// The sensor channel whose run-up peak is reported (`--peak-sensor`; by default the
    /// sensor of the rig's first current axis: on RK-4 amb_x, the AMB sensor).
    pub run_up_peak_sensor: String,
    /// Speed of that channel's largest response in the run-up (rpm).
    pub run_up_peak_rpm: Option<f64>,
}

/// Table VIII, simulation columns, for the built-in controllers on the thesis rig: one J per
/// speed, printed after the per-axis costs it compares with.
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
    // Table VIII is of the thesis rig: only there do its values stand beside the costs.
    let thesis_rig = rig.spec.has_thesis_layout().is_ok();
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
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let channels = RunChannels::of(&manifest);
    let peak_sensor = match &args.peak_sensor {
        Some(name) => channels
            .sensor_index(name)
            .map_err(|e| anyhow::anyhow!("--peak-sensor: {e}"))?,
        None => channels.axes.first().map_or(0, |a| a.sensor_index),
    };
    let spec = ControllerSpec::resolve(&args.controller).context("loading the controller")?;
    let plant = Plant::new(&rig, false).context("building the plant")?;
    let max_current = rig.max_control_current_a();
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
    let run_up_peak_rpm = envelope_peak(&run_up, peak_sensor).map(|p| p.speed_rpm);
    let result = SimulateResult {
        rig: rig.spec.rig.name.clone(),
        controller: spec.name.clone(),
        gravity: args.gravity,
        run_up_peak_sensor: channels
            .sensors
            .get(peak_sensor)
            .map(|s| s.name.clone())
            .unwrap_or_default(),
        sensors: channels.sensors.clone(),
        axes: channels.axes.clone(),
        runs,
        run_up,
        run_up_peak_rpm,
    };
    if let Some(dir) = &args.svg {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("creating the plot directory {}", dir.display()))?;
        let planes = channels.orbit_planes();
        for r in &result.runs {
            for plane in &planes {
                let (a, b) = (
                    &channels.sensors[plane.first].name,
                    &channels.sensors[plane.second].name,
                );
                write_svg(
                    &orbit_figure(r, &channels, plane, &spec.name),
                    &dir.join(format!("orbit-{}rpm-{a}-{b}.svg", r.speed_rpm)),
                )?;
            }
            write_svg(
                &time_figure(r, &channels, &planes, &spec.name),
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
        "rotorhil simulate: rig {}, controller {}, {}, {} s settle + {} s window, W1 {} W2 {}",
        result.rig,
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
    let pairs: Vec<String> = channels
        .axes
        .iter()
        .map(|a| format!("{} from {}", a.name, a.sensor))
        .collect();
    writeln!(
        out,
        "1× amplitude per sensor channel (µm); eq. 4.4 cost J per current axis, of its sensor and current: {}",
        pairs.join(", ")
    )?;
    let width = |label: &str| label.chars().count().max(10);
    let mut header = format!("{:>7}", "rpm");
    let mut labels: Vec<String> = channels
        .sensors
        .iter()
        .map(|c| format!("{} µm", c.name))
        .collect();
    labels.extend(channels.axes.iter().map(|a| format!("J {}", a.name)));
    for l in &labels {
        write!(header, " {l:>w$}", w = width(l))?;
    }
    if thesis_rig {
        write!(header, " {:>12}", "Table VIII")?;
    }
    writeln!(out, "{header}")?;
    for r in &result.runs {
        let mut row = format!("{:>7}", r.speed_rpm);
        let values = r
            .harmonics
            .iter()
            .map(|h| format!("{:.3}", h.value.amplitude_m * 1e6))
            .chain(r.axes.iter().map(|a| format!("{:.4}", a.value.cost)));
        for (v, l) in values.zip(&labels) {
            write!(row, " {v:>w$}", w = width(l))?;
        }
        if thesis_rig {
            let j = thesis_cost(&spec.name, r.speed_rpm).map_or("-".to_owned(), |j| format!("{j}"));
            write!(row, " {j:>12}")?;
        }
        writeln!(out, "{row}")?;
    }
    if let Some(peak) = result.run_up_peak_rpm {
        writeln!(
            out,
            "run-up to {} rpm at {} rpm/s: largest {} response at {:.0} rpm",
            args.run_up_to_rpm, args.accel_rpm_per_s, result.run_up_peak_sensor, peak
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

fn um(v: f64) -> f64 {
    v * 1e6
}

/// The orbit of one sensor plane: its first channel horizontal, the second (90° on)
/// vertical, each axis labelled with its channel.
fn orbit_figure(r: &SpeedRun, c: &RunChannels, plane: &OrbitPlane, controller: &str) -> Figure {
    let (a, b) = (&c.sensors[plane.first], &c.sensors[plane.second]);
    let w = &r.window;
    Figure {
        title: format!(
            "Orbit at station {} ({}, {}), {} rpm, controller {controller}",
            plane.station, a.name, b.name, r.speed_rpm
        ),
        x: axis(&format!("{} ({}°) [µm]", a.name, a.angle_deg)),
        panels: vec![Panel {
            y: axis(&format!("{} ({}°) [µm]", b.name, b.angle_deg)),
            series: vec![line(
                &format!("station {}", plane.station),
                w.sensor_m[plane.first]
                    .iter()
                    .zip(&w.sensor_m[plane.second])
                    .map(|(&x, &y)| (um(x), um(y)))
                    .collect(),
            )],
        }],
    }
}

/// The window against time: a panel per sensor plane (its two channels), one per channel in
/// no plane, and one of every axis's coil control current.
fn time_figure(r: &SpeedRun, c: &RunChannels, planes: &[OrbitPlane], controller: &str) -> Figure {
    let w = &r.window;
    let ms: Vec<f64> = w.time_s.iter().map(|t| t * 1e3).collect();
    let trace = |values: &[f64], scale: f64| -> Vec<(f64, f64)> {
        ms.iter()
            .copied()
            .zip(values.iter().map(|v| v * scale))
            .collect()
    };
    let sensor = |k: usize| line(&c.sensors[k].name, trace(&w.sensor_m[k], 1e6));
    let mut panels: Vec<Panel> = planes
        .iter()
        .map(|p| Panel {
            y: axis(&format!("station {} [µm]", p.station)),
            series: vec![sensor(p.first), sensor(p.second)],
        })
        .collect();
    for k in 0..c.sensors.len() {
        if !planes.iter().any(|p| p.first == k || p.second == k) {
            panels.push(Panel {
                y: axis(&format!("{} [µm]", c.sensors[k].name)),
                series: vec![sensor(k)],
            });
        }
    }
    panels.push(Panel {
        y: axis("coil control current [A]"),
        series: c
            .axes
            .iter()
            .zip(&w.current_a)
            .map(|(a, i)| line(&a.name, trace(i, 1.0)))
            .collect(),
    });
    Figure {
        title: format!(
            "Time response at {} rpm, controller {controller}",
            r.speed_rpm
        ),
        x: axis("time in the steady-state window [ms]"),
        panels,
    }
}

fn run_up_figure(r: &SimulateResult) -> Figure {
    Figure {
        title: format!(
            "Run-up, controller {}: largest {} response at {:.0} rpm",
            r.controller,
            r.run_up_peak_sensor,
            r.run_up_peak_rpm.unwrap_or(f64::NAN)
        ),
        x: axis("speed [rpm]"),
        panels: vec![Panel {
            y: axis("response amplitude, half peak-to-peak [µm]"),
            series: r
                .sensors
                .iter()
                .enumerate()
                .map(|(k, c)| {
                    line(
                        &c.name,
                        r.run_up
                            .iter()
                            .map(|p| {
                                (
                                    p.speed_rpm,
                                    p.half_peak_to_peak_m
                                        .get(k)
                                        .map_or(f64::NAN, |v| um(v.value)),
                                )
                            })
                            .collect(),
                    )
                })
                .collect(),
        }],
    }
}
