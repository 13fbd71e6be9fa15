//! `rotorhil bode`: the frequency response between two signals of the model, or with
//! `--sensitivity` the ISO 14839-3 sensitivity function of the closed loop.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use nalgebra::{Complex, DMatrix};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::{ControllerSpec, SisoStateSpace};
use rotorhil_plant::iso::StabilityBoundaries;
use rotorhil_plant::lti::{Lti, LtiError, Signal};
use rotorhil_rt::sensitivity::{peak, AxisStep, SensitivityPoint};

use crate::model_args::ModelArgs;
use crate::plot::{write_svg, Axis, Figure, Panel, Series, SeriesStyle};

#[derive(Debug, Clone, Args)]
pub struct BodeArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Input signal (amb-current-x|y: the current command, or the current injected on top of
    /// the controller in closed loop; disk-force-x|y).
    /// On any rig: current-<axis>, disk-force-x|y; the thesis rig's names are accepted.
    /// Default: the rig's first current axis (amb-current-x on the thesis rig).
    #[arg(long)]
    pub input: Option<String>,
    /// Output signal (amb-sensor-x|y, disk-probe-x|y, coil-current-x|y; on any rig the
    /// sensor's name from the rig file, coil-current-<axis>). Default: the rig's first sensor
    /// (amb-sensor-x on the thesis rig).
    #[arg(long)]
    pub output: Option<String>,
    /// Rotor speed (rpm).
    #[arg(long, default_value_t = 0.0)]
    pub speed_rpm: f64,
    /// Lowest frequency (Hz).
    #[arg(long, default_value_t = 1.0)]
    pub min_hz: f64,
    /// Highest frequency (Hz).
    #[arg(long, default_value_t = 2000.0)]
    pub max_hz: f64,
    /// Number of log-spaced frequencies.
    #[arg(long, default_value_t = 600)]
    pub points: usize,
    /// Write frequency_hz, magnitude (SI), magnitude_db, phase_deg as CSV.
    #[arg(long, value_name = "FILE")]
    pub csv: Option<PathBuf>,
    /// Write the Bode plot as SVG.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
    /// The ISO 14839-3 sensitivity function `(c + w)/w = 1/(1 + L)` on the axis of
    /// `--input` instead of `--output`/`--input` (needs `--closed-loop`): the continuous
    /// model beside the discrete loop the daemon steps, with peaks and zones.
    #[arg(long, requires = "closed_loop")]
    pub sensitivity: bool,
    /// With `--sensitivity`: also the sensitivity measured in a recording
    /// (`rotorhild --sine-sweep … --record FILE`), side by side.
    #[arg(long, value_name = "FILE.mcap", requires = "sensitivity")]
    pub recording: Option<PathBuf>,
}

/// `K(jω)` of a controller axis (the current it subtracts per metre).
fn siso_response(k: &SisoStateSpace, frequency_hz: f64) -> Complex<f64> {
    let n = k.a.nrows();
    let s = Complex::new(0.0, std::f64::consts::TAU * frequency_hz);
    let m = DMatrix::<Complex<f64>>::identity(n, n) * s - k.a.map(|v| Complex::new(v, 0.0));
    match m.lu().solve(&k.b.map(|v| Complex::new(v, 0.0))) {
        Some(x) => (k.c.map(|v| Complex::new(v, 0.0)) * x)[0] + k.d,
        None => Complex::new(f64::INFINITY, 0.0),
    }
}

/// The continuous model's sensitivity on current axis `axis` of `rig` (its index in the
/// rig's axis order), every loop closed: `S = u/w = 1 − K T` with `K` the axis's controller
/// (its section of `spec`) and `T` the closed loop's injected current → the axis's own sensor
/// response (`closed` from `Lti::closed_loop` with `spec`). No sampling or delay: the margin
/// an analogue controller with these gains would have.
pub(crate) fn continuous_sensitivity(
    closed: &Lti,
    spec: &ControllerSpec,
    rig: &rotorhil_plant::rig::Rig,
    axis: usize,
    speed_rad_per_s: f64,
    frequencies_hz: &[f64],
) -> Result<Vec<Complex<f64>>, LtiError> {
    let axes = rig.spec.amb_axes();
    let a = axes.get(axis).ok_or_else(|| {
        LtiError::Layout(format!(
            "current axis {axis} is beyond the rig's {} axes",
            axes.len()
        ))
    })?;
    let index =
        |k: usize| u8::try_from(k).map_err(|_| LtiError::Layout(format!("channel index {k}")));
    let k = spec
        .for_axis(&a.name, a.angle_rad)
        .state_space(spec.total_gain);
    let t = closed.frequency_response(
        Signal::Current(index(axis)?),
        Signal::Sensor(index(a.sensor)?),
        speed_rad_per_s,
        frequencies_hz,
    )?;
    Ok(t.into_iter()
        .zip(frequencies_hz)
        .map(|(t, &f)| Complex::new(1.0, 0.0) - siso_response(&k, f) * t)
        .collect())
}

/// One point of a frequency response.
struct ResponsePoint {
    frequency_hz: f64,
    magnitude: f64,
    phase_deg: f64,
}

impl BodeArgs {
    /// These arguments with the default signals of `lti`'s rig filled in: its first current
    /// axis and its first sensor (on the thesis rig current-amb_x and amb_x, the defaults of
    /// the first version), so `rotorhil bode` runs on any rig without naming channels.
    fn with_default_signals(&self, lti: &Lti) -> BodeArgs {
        let first = |list: &[Signal], want: fn(&Signal) -> bool| {
            list.iter()
                .copied()
                .find(want)
                .map(|s| lti.signal_name(s))
                .unwrap_or_default()
        };
        BodeArgs {
            input: self
                .input
                .clone()
                .or_else(|| Some(first(&lti.inputs, |s| matches!(s, Signal::Current(_))))),
            output: self
                .output
                .clone()
                .or_else(|| Some(first(&lti.outputs, |s| matches!(s, Signal::Sensor(_))))),
            ..self.clone()
        }
    }

    fn input(&self) -> &str {
        self.input.as_deref().unwrap_or_default()
    }

    fn output(&self) -> &str {
        self.output.as_deref().unwrap_or_default()
    }
}

pub fn run(out: &mut String, args: &BodeArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.min_hz.is_finite()
            && args.min_hz > 0.0
            && args.max_hz.is_finite()
            && args.max_hz > args.min_hz,
        "expected 0 < --min-hz < --max-hz, got {} and {}",
        args.min_hz,
        args.max_hz
    );
    anyhow::ensure!(
        args.points >= 2,
        "--points {} must be at least 2",
        args.points
    );
    anyhow::ensure!(
        args.speed_rpm.is_finite(),
        "--speed-rpm {} is not a finite number",
        args.speed_rpm
    );
    let built = args.model.build()?;
    let lti = built.lti_for_response()?;
    let args = &args.with_default_signals(&lti);
    let ratio = (args.max_hz / args.min_hz).powf(1.0 / (args.points - 1) as f64);
    let freqs: Vec<f64> = (0..args.points)
        .map(|k| args.min_hz * ratio.powi(k as i32))
        .collect();
    let input = lti
        .signal_by_name(args.input())
        .map_err(anyhow::Error::msg)?;
    let output = lti
        .signal_by_name(args.output())
        .map_err(anyhow::Error::msg)?;
    if args.sensitivity {
        return sensitivity(out, args, input, &built, &lti, &freqs);
    }
    let mut above_nyquist = 0;
    let (freqs, h) = if built.is_discrete() {
        let dl = built.discrete_loop(args.speed_rpm)?;
        let nyquist = dl.nyquist_hz();
        let (inside, outside): (Vec<f64>, Vec<f64>) =
            freqs.iter().copied().partition(|&f| f < nyquist);
        above_nyquist = outside.len();
        anyhow::ensure!(
            !inside.is_empty(),
            "--min-hz {} is at or above the Nyquist frequency of the discrete loop ({nyquist} Hz)",
            args.min_hz
        );
        let h = dl.frequency_response(input, output, &inside)?;
        (inside, h)
    } else {
        let h =
            lti.frequency_response(input, output, args.speed_rpm * RAD_PER_S_PER_RPM, &freqs)?;
        (freqs, h)
    };
    let points: Vec<ResponsePoint> = freqs
        .iter()
        .zip(&h)
        .map(|(&f, h)| ResponsePoint {
            frequency_hz: f,
            magnitude: h.norm(),
            phase_deg: h.arg().to_degrees(),
        })
        .collect();
    let unit = format!("{}/{}", output.unit(), input.unit());
    if let Some(path) = &args.csv {
        write_csv(path, &points, &unit)?;
    }
    if let Some(path) = &args.svg {
        write_svg(
            &figure(args, &points, &unit, &built.short, Vec::new()),
            path,
        )?;
    }
    writeln!(out, "{}", built.description)?;
    writeln!(out, "loop: {}", built.loop_info.description)?;
    writeln!(
        out,
        "{} -> {} at {} rpm, {} to {} Hz",
        args.input(),
        args.output(),
        args.speed_rpm,
        args.min_hz,
        args.max_hz
    )?;
    if above_nyquist > 0 {
        writeln!(
            out,
            "{above_nyquist} frequencies at or above the Nyquist frequency left out (not representable in the discrete loop)"
        )?;
    }
    let peaks = local_peaks(&points);
    writeln!(out, "resonance peaks (local maxima of |H|):")?;
    for p in peaks.iter().take(8) {
        writeln!(
            out,
            "  {:>9.2} Hz  {:>12.4e} {unit}  {:>8.1} dB  {:>7.1} deg",
            p.frequency_hz,
            p.magnitude,
            db(p.magnitude),
            p.phase_deg
        )?;
    }
    for path in [&args.csv, &args.svg].into_iter().flatten() {
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

/// `--sensitivity`: S of the continuous model (the curve, CSV and SVG), of the discrete loop
/// the daemon steps and, with `--recording`, measured; a peak and zone for each.
fn sensitivity(
    out: &mut String,
    args: &BodeArgs,
    input: Signal,
    built: &crate::model_args::BuiltModel,
    lti: &Lti,
    freqs: &[f64],
) -> anyhow::Result<()> {
    let crate::model_args::LoopKind::ClosedLoop(spec) = &built.loop_kind else {
        anyhow::bail!("--sensitivity needs --closed-loop A|B|FILE");
    };
    // Any current axis of the rig, in-process or measured off a recording.
    let Signal::Current(k) = input else {
        anyhow::bail!(
            "--sensitivity: --input {} is not a current axis (e.g. {}; the axis of the loop)",
            args.input(),
            lti.signal_name(Signal::Current(0))
        );
    };
    let plane = usize::from(k);
    let omega = args.speed_rpm * RAD_PER_S_PER_RPM;
    let cont: Vec<SensitivityPoint> =
        continuous_sensitivity(lti, spec, &built.rig, plane, omega, freqs)?
            .into_iter()
            .zip(freqs)
            .map(|(s, &f)| SensitivityPoint::new(f, s))
            .collect();
    // The discrete loop at the requested input delay (1 step unless `--discrete
    // --input-delay-steps` says otherwise), whether or not `--discrete` makes it the curve.
    let discrete = built.discrete_loop(args.speed_rpm)?;
    let nyquist = discrete.nyquist_hz();
    let mut disc = Vec::new();
    for &f in freqs.iter().filter(|&&f| f < nyquist) {
        disc.push(SensitivityPoint::new(f, discrete.sensitivity(plane, f)?));
    }
    let measured: Vec<SensitivityPoint> = match &args.recording {
        Some(path) => recorded_sensitivity(path, plane)?,
        None => Vec::new(),
    };
    let shown = if built.is_discrete() { &disc } else { &cont };
    let points: Vec<ResponsePoint> = shown
        .iter()
        .map(|p| ResponsePoint {
            frequency_hz: p.frequency_hz,
            magnitude: p.magnitude,
            phase_deg: p.phase_deg,
        })
        .collect();
    let unit = "A/A".to_owned();
    if let Some(path) = &args.csv {
        write_csv(path, &points, &unit)?;
    }
    if let Some(path) = &args.svg {
        let b = StabilityBoundaries::default();
        let (label, other) = if built.is_discrete() {
            ("continuous model (no sampling)".to_owned(), &cont)
        } else {
            (
                format!(
                    "discrete loop (ZOH, {}-step delay)",
                    discrete.input_delay_steps
                ),
                &disc,
            )
        };
        let mut extra = vec![Series {
            label,
            points: other
                .iter()
                .map(|p| (p.frequency_hz, p.magnitude_db))
                .collect(),
            style: SeriesStyle::Dashed,
        }];
        if !measured.is_empty() {
            extra.push(Series {
                label: "measured (recording)".to_owned(),
                points: measured
                    .iter()
                    .map(|p| (p.frequency_hz, p.magnitude_db))
                    .collect(),
                style: SeriesStyle::Markers,
            });
        }
        for (name, db) in [("A/B", b.a_b_db), ("B/C", b.b_c_db), ("C/D", b.c_d_db)] {
            extra.push(Series {
                label: format!("ISO 14839-3 zone {name}, {db} dB"),
                points: vec![(args.min_hz, db), (args.max_hz, db)],
                style: SeriesStyle::Dashed,
            });
        }
        write_svg(&figure(args, &points, &unit, &built.short, extra), path)?;
    }
    writeln!(out, "{}", built.description)?;
    writeln!(
        out,
        "loop: {} (the curve written); beside it: {}",
        built.loop_info.description,
        if built.is_discrete() {
            "the continuous model (ideal controller, no sampling, no delay)".to_owned()
        } else {
            format!(
                "the discrete loop (ZOH at the rig's step, input delay {} step)",
                discrete.input_delay_steps
            )
        }
    )?;
    writeln!(
        out,
        "sensitivity function (c + w)/w on {} at {} rpm, {} to {} Hz",
        args.input(),
        args.speed_rpm,
        args.min_hz,
        args.max_hz
    )?;
    writeln!(out, "ISO 14839-3 peak sensitivity:")?;
    let b = StabilityBoundaries::default();
    let in_band: Vec<f64> = freqs.iter().copied().filter(|&f| f < nyquist).collect();
    let peaks = [
        (
            "model, continuous",
            crate::sweep_cmd::model_peak(freqs, |f| {
                Ok(continuous_sensitivity(
                    lti, spec, &built.rig, plane, omega, f,
                )?)
            })?,
        ),
        (
            "model, discrete loop",
            crate::sweep_cmd::model_peak(&in_band, |f| {
                f.iter()
                    .map(|&f| Ok(discrete.sensitivity(plane, f)?))
                    .collect()
            })?,
        ),
        ("measured", peak(&measured, &b)),
    ];
    for (name, p) in peaks {
        if let Some(p) = p {
            writeln!(
                out,
                "  {name:<22} {:>7.2} dB ({:.3}) at {:>8.2} Hz  zone {}",
                p.magnitude_db, p.magnitude, p.frequency_hz, p.zone
            )?;
        }
    }
    for path in [&args.csv, &args.svg].into_iter().flatten() {
        writeln!(out, "wrote {}", path.display())?;
    }
    Ok(())
}

/// `S` measured in a recording of `rotorhild --sine-sweep`: its commands on current axis
/// `axis` (an index among the recording's manifest axes) and the plan its injection events
/// give ([`SinePlan::from_events`], the first half of each dwell left to settle), through
/// [`rotorhil_rt::sensitivity::measure`].
pub(crate) fn recorded_sensitivity(
    path: &std::path::Path,
    axis: usize,
) -> anyhow::Result<Vec<SensitivityPoint>> {
    let rec = rotorhil_record::read(path, false)
        .with_context(|| format!("reading {}", path.display()))?;
    let name = crate::sweep_cmd::recording_axis(&rec, axis, path)?;
    let plan = rotorhil_rt::sine_sweep::SinePlan::from_events(&rec.summary.events, name)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let data: Vec<AxisStep> = rec
        .commands
        .iter()
        .map(|c| AxisStep {
            step: c.step,
            command_a: c.current_a.get(axis).copied().unwrap_or(0.0),
            injected_a: if c.injected_axis as usize == axis {
                c.injected_a
            } else {
                0.0
            },
        })
        .collect();
    rotorhil_rt::sensitivity::measure(&data, &plan, rec.info.step_ns as f64 * 1e-9)
        .with_context(|| format!("measuring the sensitivity in {}", path.display()))
}

fn db(magnitude: f64) -> f64 {
    20.0 * magnitude.log10()
}

fn local_peaks(points: &[ResponsePoint]) -> Vec<&ResponsePoint> {
    points
        .windows(3)
        .filter(|w| w[1].magnitude > w[0].magnitude && w[1].magnitude >= w[2].magnitude)
        .map(|w| &w[1])
        .collect()
}

fn write_csv(path: &std::path::Path, points: &[ResponsePoint], unit: &str) -> anyhow::Result<()> {
    let mut out = String::from("frequency_hz,magnitude_");
    out.push_str(&unit.replace('/', "_per_"));
    out.push_str(",magnitude_db,phase_deg\n");
    for p in points {
        out.push_str(&format!(
            "{},{:e},{},{}\n",
            p.frequency_hz,
            p.magnitude,
            db(p.magnitude),
            p.phase_deg
        ));
    }
    let mut file =
        std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    file.write_all(out.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

fn figure(
    args: &BodeArgs,
    points: &[ResponsePoint],
    unit: &str,
    description: &str,
    extra_magnitude: Vec<Series>,
) -> Figure {
    let mag = points
        .iter()
        .map(|p| (p.frequency_hz, db(p.magnitude)))
        .collect();
    // Break the phase line where it wraps at ±180° so no vertical jump is drawn.
    let mut phase = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        if i > 0 && (p.phase_deg - points[i - 1].phase_deg).abs() > 180.0 {
            phase.push((p.frequency_hz, f64::NAN));
        }
        phase.push((p.frequency_hz, p.phase_deg));
    }
    let which = if args.model.discrete {
        "discrete loop"
    } else {
        "continuous model"
    };
    let label = if args.sensitivity {
        format!("sensitivity {}, {which}", args.input())
    } else {
        format!("{} -> {}, {which}", args.input(), args.output())
    };
    Figure {
        title: format!(
            "Frequency response at {} rpm — {description}",
            args.speed_rpm
        ),
        x: Axis {
            label: "Frequency (Hz)".to_owned(),
            log: true,
            range: Some((args.min_hz, args.max_hz)),
        },
        panels: vec![
            Panel {
                y: Axis {
                    label: format!("Magnitude (dB re 1 {unit})"),
                    log: false,
                    range: None,
                },
                series: [
                    vec![Series {
                        label: label.clone(),
                        points: mag,
                        style: SeriesStyle::Line,
                    }],
                    extra_magnitude,
                ]
                .concat(),
            },
            Panel {
                y: Axis {
                    label: "Phase (deg)".to_owned(),
                    log: false,
                    range: Some((-180.0, 180.0)),
                },
                series: vec![Series {
                    label,
                    points: phase,
                    style: SeriesStyle::Line,
                }],
            },
        ],
    }
}
