//! `rotorhil latency report|compare`: percentiles per metric from the daemon's HdrHistogram
//! interval logs (`rotorhild --histograms DIR`), and the percentile-distribution plot
//! (HdrHistogram's own: value against 1/(1 − percentile) on a log axis).
//!
//! A log's intervals are added into one histogram per file, as the daemon adds them into its
//! summary's totals, so the report's percentiles equal the summary's.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use hdrhistogram::Histogram;
use rotorhil_rt::histograms::Percentiles;
use rotorhil_rt::hlog_read::read_interval_log;
use serde::Serialize;

use crate::plot::{write_svg, Axis, Figure, Panel, Series, SeriesStyle};

#[derive(Debug, Clone, Args)]
pub struct LatencyArgs {
    #[command(subcommand)]
    pub command: LatencyCommand,
}

#[derive(Debug, Clone, Subcommand)]
pub enum LatencyCommand {
    /// Percentiles of every metric in a directory of .hlog files (or of one file).
    Report {
        /// A `--histograms` directory or one `.hlog` file.
        path: PathBuf,
        /// Print JSON.
        #[arg(long)]
        json: bool,
        /// Draw the percentile distribution (one panel per metric) as SVG.
        #[arg(long, value_name = "FILE")]
        svg: Option<PathBuf>,
    },
    /// Two runs side by side (e.g. two controller implementations): metrics found in both.
    Compare {
        a: PathBuf,
        b: PathBuf,
        #[arg(long)]
        json: bool,
        #[arg(long, value_name = "FILE")]
        svg: Option<PathBuf>,
    },
}

/// The percentiles of one metric, in its own unit (ns, or steps for `command_age_steps`),
/// computed as the daemon's summary computes them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MetricPercentiles {
    #[serde(flatten)]
    pub percentiles: Percentiles,
    pub intervals: u64,
}

/// One metric of one run.
pub struct Metric {
    pub name: String,
    pub histogram: Histogram<u64>,
    pub intervals: u64,
}

impl Metric {
    fn percentiles(&self) -> MetricPercentiles {
        MetricPercentiles {
            percentiles: Percentiles::of(&self.histogram),
            intervals: self.intervals,
        }
    }

    /// `(1/(1 − q), value)` points of the distribution, HdrHistogram's plot.
    fn distribution(&self, scale: f64) -> Vec<(f64, f64)> {
        // The last quantile is 1 (1/(1 − q) infinite): it is drawn at q = 1 − 1/count, the
        // finest percentile the samples resolve.
        let n = self.histogram.len().max(2) as f64;
        let finest = 1.0 - 1.0 / n;
        self.histogram
            .iter_quantiles(2)
            .map(|v| {
                let q = v.quantile_iterated_to().min(finest);
                (1.0 / (1.0 - q), v.value_iterated_to() as f64 * scale)
            })
            .collect()
    }
}

/// Reads one interval log: every interval added into one histogram. Bounded: every length
/// read from the file is limited ([`rotorhil_rt::hlog_read`]), the error names file and line.
pub fn read_log(path: &Path) -> anyhow::Result<Metric> {
    let log = read_interval_log(path)?;
    let name = path.file_stem().map_or_else(
        || path.display().to_string(),
        |s| s.to_string_lossy().into_owned(),
    );
    Ok(Metric {
        name,
        histogram: log.histogram,
        intervals: log.intervals,
    })
}

/// Every `.hlog` of a directory (sorted by name), or the one file given.
pub fn read_run(path: &Path) -> anyhow::Result<Vec<Metric>> {
    if path.is_file() {
        return Ok(vec![read_log(path)?]);
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(path)
        .with_context(|| format!("reading the directory {}", path.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "hlog"))
        .collect();
    files.sort();
    if files.is_empty() {
        bail!(
            "{}: no .hlog files here (write them with rotorhild --histograms DIR)",
            path.display()
        );
    }
    files.iter().map(|f| read_log(f)).collect()
}

/// Values in ns are shown in µs; steps stay steps.
fn unit(name: &str) -> (&'static str, f64) {
    if name.ends_with("_ns") {
        ("µs", 1e-3)
    } else {
        ("", 1.0)
    }
}

fn fmt(v: u64, scale: f64) -> String {
    if scale == 1.0 {
        v.to_string()
    } else {
        format!("{:.2}", v as f64 * scale)
    }
}

fn row(out: &mut String, label: &str, name: &str, p: &MetricPercentiles) -> std::fmt::Result {
    let (u, s) = unit(name);
    let p = &p.percentiles;
    writeln!(
        out,
        "{label:<34} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10} {u}",
        p.count,
        fmt(p.p50, s),
        fmt(p.p90, s),
        fmt(p.p99, s),
        fmt(p.p999, s),
        fmt(p.max, s)
    )
}

fn header(out: &mut String) -> std::fmt::Result {
    writeln!(
        out,
        "{:<34} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
        "metric", "count", "p50", "p90", "p99", "p99.9", "max"
    )
}

fn panel(name: &str, series: Vec<Series>) -> Panel {
    let (u, _) = unit(name);
    Panel {
        y: Axis {
            label: match name.strip_suffix("_ns") {
                Some(base) => format!("{base} [{u}]"),
                None => name.to_owned(),
            },
            // Latencies span decades; a count of steps does not.
            log: !u.is_empty(),
            range: None,
        },
        series,
    }
}

fn figure(title: String, panels: Vec<Panel>) -> Figure {
    Figure {
        title,
        x: Axis {
            label: "percentile, as 1/(1 − p): 10 = 90 %, 100 = 99 %, 1000 = 99.9 %".to_owned(),
            log: true,
            range: None,
        },
        panels,
    }
}

pub fn run(out: &mut String, args: &LatencyArgs) -> anyhow::Result<()> {
    match &args.command {
        LatencyCommand::Report { path, json, svg } => {
            let run = read_run(path)?;
            if let Some(file) = svg {
                let panels = run
                    .iter()
                    .filter(|m| !m.histogram.is_empty())
                    .map(|m| {
                        let (_, s) = unit(&m.name);
                        panel(
                            &m.name,
                            vec![Series {
                                label: String::new(),
                                points: m.distribution(s),
                                style: SeriesStyle::Line,
                            }],
                        )
                    })
                    .collect();
                write_svg(
                    &figure(format!("Latency distribution, {}", path.display()), panels),
                    file,
                )?;
            }
            if *json {
                let map: serde_json::Map<String, serde_json::Value> = run
                    .iter()
                    .map(|m| {
                        (
                            m.name.clone(),
                            serde_json::to_value(m.percentiles()).expect("serialises"),
                        )
                    })
                    .collect();
                out.push_str(&serde_json::to_string_pretty(&map)?);
                out.push('\n');
                return Ok(());
            }
            writeln!(out, "rotorhil latency report: {}", path.display())?;
            header(out)?;
            for m in &run {
                row(out, &m.name, &m.name, &m.percentiles())?;
            }
        }
        LatencyCommand::Compare { a, b, json, svg } => {
            let (ra, rb) = (read_run(a)?, read_run(b)?);
            let pairs: Vec<(&Metric, &Metric)> = ra
                .iter()
                .filter_map(|m| rb.iter().find(|n| n.name == m.name).map(|n| (m, n)))
                .collect();
            if pairs.is_empty() {
                bail!(
                    "{} and {} have no metric in common",
                    a.display(),
                    b.display()
                );
            }
            if let Some(file) = svg {
                let panels = pairs
                    .iter()
                    .filter(|(m, n)| !m.histogram.is_empty() && !n.histogram.is_empty())
                    .map(|(m, n)| {
                        let (_, s) = unit(&m.name);
                        panel(
                            &m.name,
                            vec![
                                Series {
                                    label: format!("A: {}", a.display()),
                                    points: m.distribution(s),
                                    style: SeriesStyle::Line,
                                },
                                Series {
                                    label: format!("B: {}", b.display()),
                                    points: n.distribution(s),
                                    style: SeriesStyle::Dashed,
                                },
                            ],
                        )
                    })
                    .collect();
                write_svg(
                    &figure("Latency distributions, A against B".to_owned(), panels),
                    file,
                )?;
            }
            if *json {
                let map: serde_json::Map<String, serde_json::Value> = pairs
                    .iter()
                    .map(|(m, n)| {
                        (
                            m.name.clone(),
                            serde_json::json!({"a": m.percentiles(), "b": n.percentiles()}),
                        )
                    })
                    .collect();
                out.push_str(&serde_json::to_string_pretty(&map)?);
                out.push('\n');
                return Ok(());
            }
            writeln!(
                out,
                "rotorhil latency compare: A = {}, B = {}",
                a.display(),
                b.display()
            )?;
            header(out)?;
            for (m, n) in &pairs {
                row(out, &format!("{} (A)", m.name), &m.name, &m.percentiles())?;
                row(out, &format!("{} (B)", n.name), &n.name, &n.percentiles())?;
                let (pa, pb) = (m.percentiles().percentiles, n.percentiles().percentiles);
                let ratio = |x: u64, y: u64| {
                    if pa.count == 0 || pb.count == 0 || x == 0 {
                        "-".to_owned()
                    } else {
                        format!("{:.2}x", y as f64 / x as f64)
                    }
                };
                writeln!(
                    out,
                    "{:<34} {:>10} {:>10} {:>10} {:>10} {:>10} {:>10}",
                    "  B / A",
                    "",
                    ratio(pa.p50, pb.p50),
                    ratio(pa.p90, pb.p90),
                    ratio(pa.p99, pb.p99),
                    ratio(pa.p999, pb.p999),
                    ratio(pa.max, pb.max)
                )?;
            }
        }
    }
    Ok(())
}
