//! `rotorhil sweep`: stepped-sine identification on the daemon's loop, like the rig's MBScope
//! analyser (`rotorhil_rt::sine_sweep`), plotted beside the model's `rotorhil bode` curve. Any
//! rig: the sine goes onto one current axis of the manifest (`--axis`), the response is read
//! at one of its sensor channels (`--output`, by default the axis's own sensor), both by name.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use nalgebra::Complex;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::iso::StabilityBoundaries;
use rotorhil_plant::lti::{Lti, Signal};
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::controller_bridge::internal_controller;
use rotorhil_rt::lockstep::ChannelName;
use rotorhil_rt::sensitivity::{peak, SensitivityPeak, SensitivityPoint};
use rotorhil_rt::sine_sweep::{run_sweep, DiscreteLoopModel, SweepPoint, SweepSettings};
use rotorhil_rt::unbalance_run::RunChannels;
use serde::Serialize;

use crate::plot::{write_svg, Axis, Figure, Panel, Series, SeriesStyle};

/// Which response to print and plot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopChoice {
    /// The output sensor per injected current (figs. 5.1, 5.2).
    Closed,
    /// The output sensor per applied command: at the axis's own sensor, the plant measured
    /// while levitated (fig. 2.12).
    Open,
    /// Applied command per injected current, `(c + w)/w = 1/(1 + L)`: the ISO 14839-3
    /// sensitivity function, whose peak is the stability margin.
    Sensitivity,
}

#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Controller in the loop: A, B, B2 (built in) or a controller file.
    #[arg(long, default_value = "B")]
    pub controller: String,
    /// Which response to print and plot (both are measured).
    #[arg(long = "loop", value_enum, default_value_t = LoopChoice::Closed)]
    pub loop_choice: LoopChoice,
    /// Current axis to inject on, by its manifest name (`rotorhil describe`; default the rig's
    /// first). `x` and `y` name the first and second axis, as `rotorhild --sine-sweep` and
    /// recordings do, unless the rig has axes of those names.
    #[arg(long, value_name = "AXIS")]
    pub axis: Option<String>,
    /// Sensor channel to read the closed- and open-loop response at, by its manifest name
    /// (default: the axis's own sensor). Not for `--loop sensitivity`, which is of the axis.
    #[arg(long, value_name = "SENSOR")]
    pub output: Option<String>,
    /// Injected amplitude (A).
    #[arg(long, default_value_t = 0.1)]
    pub amplitude_a: f64,
    #[arg(long, default_value_t = 10.0)]
    pub from_hz: f64,
    #[arg(long, default_value_t = 800.0)]
    pub to_hz: f64,
    /// Number of log-spaced frequencies.
    #[arg(long, default_value_t = 30)]
    pub points: usize,
    /// Rotor speed (rpm).
    #[arg(long, default_value_t = 0.0)]
    pub speed_rpm: f64,
    /// Settling time after each change of frequency (s).
    #[arg(long, default_value_t = 1.0, value_parser = |t: &str| rotorhil_rt::cli_values::seconds_in(t, 0.001..=3600.0))]
    pub settle_s: f64,
    /// Shortest measurement window (s; at least 10 periods).
    #[arg(long, default_value_t = 0.1, value_parser = |t: &str| rotorhil_rt::cli_values::seconds_in(t, 0.001..=600.0))]
    pub measure_s: f64,
    /// Keep the disk unbalance while rotating (its 1× response disturbs the measurement).
    #[arg(long)]
    pub keep_unbalance: bool,
    /// Read the response off a recording (`rotorhild --sine-sweep … --record FILE`) instead
    /// of running the sweep; its injections give the frequencies, its speed the model's speed.
    #[arg(long, value_name = "FILE.mcap")]
    pub recording: Option<PathBuf>,
    /// Write the points as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Draw measured beside model as an SVG Bode plot.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// One line of output: measured, the discrete loop's model, and the continuous model.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Row {
    pub frequency_hz: f64,
    pub measured_db: f64,
    pub measured_phase_deg: f64,
    pub model_discrete_db: f64,
    pub model_discrete_phase_deg: f64,
    pub model_continuous_db: f64,
    pub model_continuous_phase_deg: f64,
}

fn db(c: Complex<f64>) -> f64 {
    20.0 * c.norm().log10()
}

fn deg(c: Complex<f64>) -> f64 {
    c.arg().to_degrees()
}

pub fn run(out: &mut String, args: &SweepArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.from_hz.is_finite()
            && args.from_hz > 0.0
            && args.to_hz.is_finite()
            && args.to_hz > args.from_hz,
        "expected 0 < --from-hz < --to-hz, got {} and {}",
        args.from_hz,
        args.to_hz
    );
    anyhow::ensure!(
        args.points >= 2,
        "--points {} must be at least 2",
        args.points
    );
    for (name, v) in [
        ("--amplitude-a", args.amplitude_a),
        ("--settle-s", args.settle_s),
        ("--measure-s", args.measure_s),
    ] {
        anyhow::ensure!(v.is_finite() && v > 0.0, "{name} {v} must be positive");
    }
    let rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    let nyquist = 0.5e9 / rig.spec.rig.time_step_ns as f64;
    anyhow::ensure!(
        args.to_hz < nyquist,
        "--to-hz {} is at or above the loop's Nyquist frequency {nyquist} Hz",
        args.to_hz
    );
    let max_rpm = rig.spec.plant.max_speed_rpm;
    anyhow::ensure!(
        args.speed_rpm.is_finite() && (0.0..=max_rpm).contains(&args.speed_rpm),
        "--speed-rpm {} is outside 0 to {max_rpm} rpm",
        args.speed_rpm
    );
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let channels = RunChannels::of(&manifest);
    let axis = pick_axis(&channels, args.axis.as_deref())?;
    anyhow::ensure!(
        !(args.output.is_some() && args.loop_choice == LoopChoice::Sensitivity),
        "--output: the sensitivity is of the axis (applied command per injected current), not of a sensor"
    );
    let output = match &args.output {
        Some(name) => channels
            .sensor_index(name)
            .map_err(|e| anyhow::anyhow!("--output: {e}"))?,
        None => channels.axes[axis].sensor_index,
    };
    let (axis_name, output_name) = (
        channels.axes[axis].name.clone(),
        channels.sensors[output].name.clone(),
    );
    let spec = ControllerSpec::resolve(&args.controller).context("loading the controller")?;
    let plant = Plant::new(&rig, false).context("building the plant")?;
    let max_current = rig.max_control_current_a();
    let controller = internal_controller(&spec, &manifest, plant.step_s, max_current)
        .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))?;
    let ratio = (args.to_hz / args.from_hz).powf(1.0 / (args.points - 1) as f64);
    let frequencies: Vec<f64> = (0..args.points)
        .map(|k| args.from_hz * ratio.powi(k as i32))
        .collect();
    let (points, speed_rpm): (Vec<SweepPoint>, f64) = match &args.recording {
        Some(path) => (
            from_recording(path, axis, &manifest)?,
            recorded_speed(path)?,
        ),
        None => (
            run_sweep(
                &plant,
                controller.clone(),
                &SweepSettings {
                    axis,
                    amplitude_a: args.amplitude_a,
                    frequencies_hz: frequencies,
                    speed_rpm: args.speed_rpm,
                    settle_s: args.settle_s,
                    measure_s: args.measure_s,
                    max_current_a: max_current,
                    keep_unbalance: args.keep_unbalance,
                },
            )
            .map_err(|e| anyhow::anyhow!("--axis {axis_name}: {e}"))?,
            args.speed_rpm,
        ),
    };
    anyhow::ensure!(
        !points.is_empty(),
        "no sine injection on axis {axis_name} to measure (record a run with rotorhild --sine-sweep)"
    );
    let mech = MechanicalModel::finite_element(&rig, Supports::Supported, false)?;
    let closed_lti = Lti::closed_loop(&mech, &rig, &spec)?;
    // The continuous open loop is the plant with every loop open (`rotorhil bode`'s), while
    // the sweep's y/u has the other axes' loops closed: the two agree at the axis's own sensor
    // where nothing couples into it (the thesis rig at rest), not in general.
    let continuous = match args.loop_choice {
        LoopChoice::Closed | LoopChoice::Sensitivity => closed_lti.clone(),
        LoopChoice::Open => Lti::open_loop(&mech, &rig)?,
    };
    let discrete = DiscreteLoopModel::of_controller(&rig, &controller, speed_rpm)?;
    let model_at = |f: f64| -> anyhow::Result<Complex<f64>> {
        Ok(match args.loop_choice {
            LoopChoice::Closed => discrete.response(axis, output, f)?.0,
            LoopChoice::Open => discrete.response(axis, output, f)?.1,
            LoopChoice::Sensitivity => discrete.sensitivity(axis, f)?,
        })
    };
    let freqs: Vec<f64> = points.iter().map(|p| p.frequency_hz).collect();
    let omega = speed_rpm * RAD_PER_S_PER_RPM;
    let signal = |k: usize| u8::try_from(k).unwrap_or(u8::MAX);
    let cont_at = |freqs: &[f64]| -> anyhow::Result<Vec<Complex<f64>>> {
        Ok(match args.loop_choice {
            LoopChoice::Sensitivity => crate::bode_cmd::continuous_sensitivity(
                &closed_lti,
                &spec,
                &rig,
                axis,
                omega,
                freqs,
            )?,
            _ => continuous.frequency_response(
                Signal::Current(signal(axis)),
                Signal::Sensor(signal(output)),
                omega,
                freqs,
            )?,
        })
    };
    let cont = cont_at(&freqs)?;
    // The model curves of the plot, dense over the measured range.
    let (lo, hi) = (
        freqs[0].min(freqs[freqs.len() - 1]),
        freqs[0].max(freqs[freqs.len() - 1]),
    );
    let hi = if hi > lo { hi } else { lo * 1.01 };
    let dense: Vec<f64> = (0..400)
        .map(|k| lo * (hi / lo).powf(k as f64 / 399.0))
        .collect();
    let dense_cont = cont_at(&dense)?;
    let mut curves = Vec::with_capacity(dense.len());
    for (&f, c) in dense.iter().zip(dense_cont) {
        curves.push((f, model_at(f)?, c));
    }
    let mut rows = Vec::with_capacity(points.len());
    for (p, c) in points.iter().zip(cont) {
        let model = model_at(p.frequency_hz)?;
        let measured = match args.loop_choice {
            LoopChoice::Closed => p.closed_loop(output),
            LoopChoice::Open => p.open_loop(output),
            LoopChoice::Sensitivity => p.sensitivity(),
        };
        rows.push(Row {
            frequency_hz: p.frequency_hz,
            measured_db: db(measured),
            measured_phase_deg: deg(measured),
            model_discrete_db: db(model),
            model_discrete_phase_deg: deg(model),
            model_continuous_db: db(c),
            model_continuous_phase_deg: deg(c),
        });
    }
    let what = match args.loop_choice {
        LoopChoice::Closed => format!("closed loop, {output_name} / injected current"),
        LoopChoice::Open => format!("open loop, {output_name} / applied command"),
        LoopChoice::Sensitivity => "sensitivity, applied command / injected current".to_owned(),
    };
    let unit = match args.loop_choice {
        LoopChoice::Sensitivity => "dB re 1 A/A",
        _ => "dB re 1 m/A",
    };
    let margins = Margins::new(
        &points,
        &discrete,
        &closed_lti,
        &spec,
        &rig,
        axis,
        omega,
        &dense,
    )?;
    if let Some(path) = &args.csv {
        let mut csv = String::from("frequency_hz,measured_db,measured_phase_deg,model_discrete_db,model_discrete_phase_deg,model_continuous_db,model_continuous_phase_deg\n");
        for r in &rows {
            writeln!(
                csv,
                "{},{},{},{},{},{},{}",
                r.frequency_hz,
                r.measured_db,
                r.measured_phase_deg,
                r.model_discrete_db,
                r.model_discrete_phase_deg,
                r.model_continuous_db,
                r.model_continuous_phase_deg
            )?;
        }
        std::fs::write(path, csv).with_context(|| format!("writing {}", path.display()))?;
    }
    if let Some(path) = &args.svg {
        write_svg(
            &figure(&rows, &curves, &spec.name, &what, &axis_name, unit, args),
            path,
        )?;
    }
    if args.json {
        let v = serde_json::json!({
            "rig": rig.spec.rig.name,
            "controller": spec.name,
            "loop": args.loop_choice,
            "axis": axis_name,
            "output": match args.loop_choice {
                LoopChoice::Sensitivity => serde_json::Value::Null,
                _ => serde_json::Value::from(output_name.as_str()),
            },
            "speed_rpm": args.speed_rpm,
            "amplitude_a": args.amplitude_a,
            "unit": unit,
            "points": rows,
            "sensitivity_peak": margins,
        });
        out.push_str(&serde_json::to_string_pretty(&v)?);
        out.push('\n');
        return Ok(());
    }
    writeln!(
        out,
        "rotorhil sweep: {what} (axis {axis_name}), controller {}, {} A on {axis_name}, {} rpm; {unit}",
        spec.name, args.amplitude_a, args.speed_rpm
    )?;
    writeln!(
        out,
        "{:>10} {:>10} {:>9} {:>10} {:>9} {:>10} {:>9}",
        "Hz", "measured", "deg", "discrete", "deg", "continuous", "deg"
    )?;
    for r in &rows {
        writeln!(
            out,
            "{:>10.3} {:>10.3} {:>9.2} {:>10.3} {:>9.2} {:>10.3} {:>9.2}",
            r.frequency_hz,
            r.measured_db,
            r.measured_phase_deg,
            r.model_discrete_db,
            r.model_discrete_phase_deg,
            r.model_continuous_db,
            r.model_continuous_phase_deg
        )?;
    }
    margins.print(out, &axis_name)?;
    Ok(())
}

/// The current axis `name` names (default: the rig's first): a manifest axis name, or `x` /
/// `y` for the first / second axis (the spelling of `rotorhild --sine-sweep` and of
/// recordings) when no axis has that name. Anything else is an error listing the names.
fn pick_axis(channels: &RunChannels, name: Option<&str>) -> anyhow::Result<usize> {
    let Some(name) = name else {
        anyhow::ensure!(!channels.axes.is_empty(), "the rig has no current axis");
        return Ok(0);
    };
    match channels.axis_index(name) {
        Ok(k) => Ok(k),
        Err(_) if name == "x" && !channels.axes.is_empty() => Ok(0),
        Err(_) if name == "y" && channels.axes.len() > 1 => Ok(1),
        Err(e) => Err(anyhow::anyhow!("--axis: {e} (or x, y for the first two)")),
    }
}

/// Current axis `axis` of `rec`'s manifest by name, resolved as the recording's events are
/// (so an injection logged as `x` and one logged as `amb_x` are one axis of the thesis rig).
pub(crate) fn recording_axis(
    rec: &rotorhil_record::Recording,
    axis: usize,
    path: &std::path::Path,
) -> anyhow::Result<ChannelName> {
    let names = rotorhil_rt::lockstep::FaultNames::of(&rec.manifest);
    names.axis_name(axis).ok_or_else(|| {
        anyhow::anyhow!(
            "{}: the recording's rig {} has no current axis {axis} (its axes: {})",
            path.display(),
            names.rig_name(),
            names.axis_list()
        )
    })
}

/// The ISO 14839-3 peak sensitivity of one axis, measured and from the two models: the
/// measured peak is over the swept frequencies (`(y/w)/(y/u) = u/w` of each point), the
/// models' over the dense grid of the plot, so a coarse sweep can miss the peak the model
/// shows.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Margins {
    pub measured: Option<SensitivityPeak>,
    /// The loop the daemon steps: ZOH plant, discrete `G(z)`, one step of input delay.
    pub model_discrete: Option<SensitivityPeak>,
    /// The continuous model of `rotorhil bode` (no sampling, no delay).
    pub model_continuous: Option<SensitivityPeak>,
}

impl Margins {
    #[allow(clippy::too_many_arguments)]
    fn new(
        points: &[SweepPoint],
        discrete: &DiscreteLoopModel,
        closed: &Lti,
        spec: &ControllerSpec,
        rig: &Rig,
        axis: usize,
        omega: f64,
        dense: &[f64],
    ) -> anyhow::Result<Self> {
        let b = StabilityBoundaries::default();
        let measured: Vec<SensitivityPoint> = points
            .iter()
            .map(|p| SensitivityPoint::new(p.frequency_hz, p.sensitivity()))
            .collect();
        let disc = |f: &[f64]| -> anyhow::Result<Vec<Complex<f64>>> {
            f.iter()
                .map(|&f| Ok(discrete.sensitivity(axis, f)?))
                .collect()
        };
        let cont = |f: &[f64]| -> anyhow::Result<Vec<Complex<f64>>> {
            Ok(crate::bode_cmd::continuous_sensitivity(
                closed, spec, rig, axis, omega, f,
            )?)
        };
        Ok(Margins {
            measured: peak(&measured, &b),
            model_discrete: model_peak(dense, disc)?,
            model_continuous: model_peak(dense, cont)?,
        })
    }

    fn print(&self, out: &mut String, axis: &str) -> anyhow::Result<()> {
        writeln!(out, "ISO 14839-3 peak sensitivity, axis {axis}:")?;
        for (name, p) in [
            ("measured", self.measured),
            ("model, discrete loop", self.model_discrete),
            ("model, continuous", self.model_continuous),
        ] {
            if let Some(p) = p {
                writeln!(
                    out,
                    "  {name:<22} {:>7.2} dB ({:.3}) at {:>8.2} Hz  zone {}",
                    p.magnitude_db, p.magnitude, p.frequency_hz, p.zone
                )?;
            }
        }
        Ok(())
    }
}

/// A model curve point: frequency, discrete-loop and continuous responses.
type Curve = (f64, Complex<f64>, Complex<f64>);

fn recorded_speed(path: &std::path::Path) -> anyhow::Result<f64> {
    Ok(rotorhil_record::read(path, false)?.info.speed_rpm)
}

/// The sweep points of a recording's injections on `axis`, every sensor channel of
/// `manifest` (the rig the model is of: its channel count must be the recording's).
pub(crate) fn from_recording(
    path: &std::path::Path,
    axis: usize,
    manifest: &rotorhil_protocol::v2::Manifest,
) -> anyhow::Result<Vec<SweepPoint>> {
    let rec = rotorhil_record::read(path, false)?;
    anyhow::ensure!(
        rec.summary.steps_lost == 0,
        "{}: the recording lost {} steps; the fit needs every step",
        path.display(),
        rec.summary.steps_lost
    );
    let names = |m: &rotorhil_protocol::v2::Manifest| -> Vec<String> {
        m.sensors()
            .iter()
            .map(|c| rotorhil_protocol::v2::name_str(&c.name).to_owned())
            .collect()
    };
    anyhow::ensure!(
        names(&rec.manifest) == names(manifest),
        "{}: the recording's sensor channels ({}) are not the rig's ({}); pass its rig with --config",
        path.display(),
        names(&rec.manifest).join(", "),
        names(manifest).join(", ")
    );
    let channels = manifest.sensors().len();
    let sensors: Vec<Vec<f64>> = (0..channels)
        .map(|k| {
            rec.sensors
                .iter()
                .map(|s| s.sensor_m.get(k).copied().unwrap_or(f64::NAN))
                .collect()
        })
        .collect();
    let injected: Vec<f64> = rec
        .commands
        .iter()
        .map(|c| {
            if c.injected_axis as usize == axis {
                c.injected_a
            } else {
                0.0
            }
        })
        .collect();
    let applied: Vec<f64> = rec
        .commands
        .iter()
        .zip(&injected)
        .map(|(c, w)| c.current_a.get(axis).copied().unwrap_or(0.0) + w)
        .collect();
    let name = recording_axis(&rec, axis, path)?;
    Ok(rotorhil_rt::sine_sweep::analyse(
        &sensors,
        &applied,
        &injected,
        &rec.summary.events,
        name,
        rec.info.step_ns as f64 * 1e-9,
    ))
}

fn figure(
    rows: &[Row],
    curves: &[Curve],
    controller: &str,
    what: &str,
    axis_name: &str,
    unit: &str,
    args: &SweepArgs,
) -> Figure {
    let series = |label: &str, style, f: fn(&Row) -> f64| Series {
        label: label.to_owned(),
        points: rows.iter().map(|r| (r.frequency_hz, f(r))).collect(),
        style,
    };
    let curve = |label: &str, style, f: fn(&Curve) -> f64| Series {
        label: label.to_owned(),
        points: curves.iter().map(|c| (c.0, f(c))).collect(),
        style,
    };
    let axis = |label: &str, log| Axis {
        label: label.to_owned(),
        log,
        range: None,
    };
    Figure {
        title: format!(
            "Sine sweep on {axis_name}, {what}, controller {controller}, {} rpm",
            args.speed_rpm
        ),
        x: axis("Frequency [Hz]", true),
        panels: vec![
            Panel {
                y: axis(&format!("Magnitude [{unit}]"), false),
                series: [
                    vec![
                        series("sweep (measured)", SeriesStyle::Markers, |r| r.measured_db),
                        curve("model, discrete loop", SeriesStyle::Line, |c| db(c.1)),
                        curve(
                            "model, continuous (rotorhil bode)",
                            SeriesStyle::Dashed,
                            |c| db(c.2),
                        ),
                    ],
                    zone_lines(args.loop_choice, curves),
                ]
                .concat(),
            },
            Panel {
                y: axis("Phase [deg]", false),
                series: vec![
                    series("", SeriesStyle::Markers, |r| r.measured_phase_deg),
                    curve("", SeriesStyle::Line, |c| deg(c.1)),
                    curve("", SeriesStyle::Dashed, |c| deg(c.2)),
                ],
            },
        ],
    }
}

/// On a sensitivity plot, the ISO 14839-3 zone boundaries as dashed horizontal lines.
fn zone_lines(choice: LoopChoice, curves: &[Curve]) -> Vec<Series> {
    let (Some(first), Some(last)) = (curves.first(), curves.last()) else {
        return Vec::new();
    };
    if choice != LoopChoice::Sensitivity {
        return Vec::new();
    }
    let b = StabilityBoundaries::default();
    [("A/B", b.a_b_db), ("B/C", b.b_c_db), ("C/D", b.c_d_db)]
        .into_iter()
        .map(|(name, db)| Series {
            label: format!("ISO 14839-3 zone {name}, {db} dB"),
            points: vec![(first.0, db), (last.0, db)],
            style: SeriesStyle::Dashed,
        })
        .collect()
}

/// The peak of a model's sensitivity over `grid` (log-spaced, increasing), refined twice on
/// a 41-point grid around the largest point so a sharp resonance between grid points is
/// not underestimated.
pub(crate) fn model_peak(
    grid: &[f64],
    eval: impl Fn(&[f64]) -> anyhow::Result<Vec<Complex<f64>>>,
) -> anyhow::Result<Option<SensitivityPeak>> {
    let b = StabilityBoundaries::default();
    let points = |f: &[f64]| -> anyhow::Result<Vec<SensitivityPoint>> {
        Ok(eval(f)?
            .into_iter()
            .zip(f)
            .map(|(s, &f)| SensitivityPoint::new(f, s))
            .collect())
    };
    let mut best = peak(&points(grid)?, &b);
    let ratio = match grid {
        [a, b, ..] if *a > 0.0 && b > a => b / a,
        _ => return Ok(best),
    };
    let (lo_end, hi_end) = (grid[0], grid[grid.len() - 1]);
    let mut span = ratio;
    for _ in 0..2 {
        let Some(p) = best.filter(|p| p.magnitude.is_finite()) else {
            break;
        };
        let (lo, hi) = (
            (p.frequency_hz / span).max(lo_end),
            (p.frequency_hz * span).min(hi_end),
        );
        let local: Vec<f64> = (0..41)
            .map(|k| lo * (hi / lo).powf(k as f64 / 40.0))
            .collect();
        let found = peak(&points(&local)?, &b);
        if let Some(q) = found.filter(|q| q.magnitude >= p.magnitude) {
            best = Some(q);
        }
        span = span.powf(2.0 / 40.0).max(1.0 + 1e-9);
    }
    Ok(best)
}
