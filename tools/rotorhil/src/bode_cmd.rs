//! `rotorhil bode`: the frequency response between two signals of the model.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::lti::Signal;

use crate::model_args::ModelArgs;
use crate::plot::{write_svg, Axis, Figure, Panel, Series, SeriesStyle};

#[derive(Debug, Clone, Args)]
pub struct BodeArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Input signal (amb-current-x|y: the current command, or the current injected on top of
    /// the controller in closed loop; disk-force-x|y).
    #[arg(long, default_value = "amb-current-x")]
    pub input: Signal,
    /// Output signal (amb-sensor-x|y, disk-probe-x|y, coil-current-x|y).
    #[arg(long, default_value = "amb-sensor-x")]
    pub output: Signal,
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
}

/// One point of a frequency response.
struct ResponsePoint {
    frequency_hz: f64,
    magnitude: f64,
    phase_deg: f64,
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
    let ratio = (args.max_hz / args.min_hz).powf(1.0 / (args.points - 1) as f64);
    let freqs: Vec<f64> = (0..args.points)
        .map(|k| args.min_hz * ratio.powi(k as i32))
        .collect();
    let h = lti.frequency_response(
        args.input,
        args.output,
        args.speed_rpm * RAD_PER_S_PER_RPM,
        &freqs,
    )?;
    let points: Vec<ResponsePoint> = freqs
        .iter()
        .zip(&h)
        .map(|(&f, h)| ResponsePoint {
            frequency_hz: f,
            magnitude: h.norm(),
            phase_deg: h.arg().to_degrees(),
        })
        .collect();
    let unit = format!("{}/{}", args.output.unit(), args.input.unit());
    if let Some(path) = &args.csv {
        write_csv(path, &points, &unit)?;
    }
    if let Some(path) = &args.svg {
        write_svg(&figure(args, &points, &unit, &built.short), path)?;
    }
    writeln!(out, "{}", built.description)?;
    writeln!(
        out,
        "{} -> {} at {} rpm, {} to {} Hz",
        args.input, args.output, args.speed_rpm, args.min_hz, args.max_hz
    )?;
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

fn figure(args: &BodeArgs, points: &[ResponsePoint], unit: &str, description: &str) -> Figure {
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
    let label = format!("{} -> {}", args.input, args.output);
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
                series: vec![Series {
                    label: label.clone(),
                    points: mag,
                    style: SeriesStyle::Line,
                }],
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
