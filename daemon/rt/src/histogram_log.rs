//! Histograms off the real-time thread: the loop records into one preallocated set; every
//! interval it swaps that set for an empty spare (never waiting: if no spare is back yet, the
//! interval just runs longer) and hands the full one over a bounded channel to a writer
//! thread. The writer appends the interval to one HdrHistogram interval log (`.hlog`) per
//! metric, adds it to the run's totals, publishes the interval's percentiles for the status
//! line, empties it and sends it back. Nothing is recorded twice and nothing is dropped.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use crossbeam_channel::{bounded, Receiver, Sender};
use hdrhistogram::serialization::interval_log::{IntervalLogWriterBuilder, Tag};
use hdrhistogram::serialization::V2DeflateSerializer;

use crate::histograms::{Histograms, Metric, Percentiles};

/// Sets in circulation: the active one, one being written, one spare.
const POOL: usize = 3;

/// One finished interval.
struct Interval {
    histograms: Box<Histograms>,
    start_ns: u64,
    end_ns: u64,
}

/// Percentiles of the newest interval, for the status line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IntervalLatency {
    pub wake_lateness_ns: Percentiles,
    pub step_compute_ns: Percentiles,
}

/// The loop's side.
pub struct HistogramRecorder {
    active: Box<Histograms>,
    spares: Receiver<Box<Histograms>>,
    full: Sender<Interval>,
    interval_ns: u64,
    interval_start_ns: u64,
    /// Intervals that ran long because no spare set was back in time.
    pub late_swaps: u64,
}

/// The writer's side: join it at the end for the totals.
pub struct HistogramWriter {
    handle: std::thread::JoinHandle<LogOutcome>,
}

/// What the writer did: the run's totals always (the summary's percentiles come from them,
/// so a full disk under `--histograms` does not cost the summary), and how the files fared.
#[derive(Debug, Clone)]
pub struct LogOutcome {
    pub totals: Histograms,
    /// Intervals appended to every `.hlog`, and intervals not written after a failure.
    pub intervals_written: u64,
    pub intervals_lost: u64,
    /// The first write error (naming the file); the files stop growing from there on.
    pub error: Option<String>,
}

/// Starts the writer and returns both sides. With `dir`, the directory (0700) and one `.hlog`
/// per metric (0600) are created here, before the run, so a refused path (a symlink, another
/// user's file) fails at once; writing happens on the writer thread.
pub fn start(
    dir: Option<&Path>,
    interval_ns: u64,
    latest: Option<Sender<IntervalLatency>>,
) -> std::io::Result<(HistogramRecorder, HistogramWriter)> {
    let (full_tx, full_rx) = bounded::<Interval>(POOL);
    let (spare_tx, spare_rx) = bounded::<Box<Histograms>>(POOL);
    for _ in 0..POOL - 1 {
        let _ = spare_tx.send(Box::new(Histograms::new()));
    }
    let mut files = Vec::new();
    if let Some(d) = dir {
        crate::output_file::create_dir(d)?;
        for m in Metric::ALL {
            let path = d.join(format!("{}.hlog", m.name()));
            let file = crate::output_file::create(&path)?;
            files.push((path, BufWriter::new(file)));
        }
    }
    let handle = std::thread::Builder::new()
        .name("rotorhil-hlog".into())
        .spawn(move || write_intervals(files, full_rx, spare_tx, latest))?;
    Ok((
        HistogramRecorder {
            active: Box::new(Histograms::new()),
            spares: spare_rx,
            full: full_tx,
            interval_ns,
            interval_start_ns: 0,
            late_swaps: 0,
        },
        HistogramWriter { handle },
    ))
}

impl HistogramRecorder {
    /// Records one value (never allocates).
    pub fn record(&mut self, metric: Metric, value: u64) {
        self.active.record(metric, value);
    }

    /// Records a transport's figures of one step.
    pub fn record_sample(&mut self, s: &crate::lockstep::LatencySample) {
        for (metric, value) in [
            (Metric::CommandLatency, s.command_latency_ns),
            (Metric::TransportSend, s.transport_send_ns),
            (Metric::ControllerResponse, s.controller_response_ns),
        ] {
            if let Some(v) = value {
                self.active.record(metric, v);
            }
        }
    }

    /// Swaps the set when the interval is over; `now_ns` counts from the run's start.
    pub fn maybe_rotate(&mut self, now_ns: u64) {
        if now_ns.saturating_sub(self.interval_start_ns) < self.interval_ns {
            return;
        }
        match self.spares.try_recv() {
            Ok(spare) => {
                let full = std::mem::replace(&mut self.active, spare);
                // Capacity POOL ≥ sets in circulation, so this never finds the channel full.
                let _ = self.full.try_send(Interval {
                    histograms: full,
                    start_ns: self.interval_start_ns,
                    end_ns: now_ns,
                });
                self.interval_start_ns = now_ns;
            }
            Err(_) => self.late_swaps += 1,
        }
    }

    /// Hands over the last interval and closes the channel.
    pub fn finish(self, now_ns: u64) {
        let _ = self.full.send(Interval {
            histograms: self.active,
            start_ns: self.interval_start_ns,
            end_ns: now_ns,
        });
    }
}

impl HistogramWriter {
    /// Waits for the writer: the run's totals and how writing the files went.
    pub fn join(self) -> LogOutcome {
        self.handle.join().unwrap_or_else(|_| LogOutcome {
            totals: Histograms::new(),
            intervals_written: 0,
            intervals_lost: 0,
            error: Some("the histogram writer panicked".to_owned()),
        })
    }
}

fn write_intervals(
    mut files: Vec<(PathBuf, BufWriter<File>)>,
    full: Receiver<Interval>,
    spares: Sender<Box<Histograms>>,
    latest: Option<Sender<IntervalLatency>>,
) -> LogOutcome {
    let mut totals = Histograms::new();
    let (mut written, mut lost) = (0u64, 0u64);
    let mut error: Option<String> = None;
    let paths: Vec<PathBuf> = files.iter().map(|(p, _)| p.clone()).collect();
    let fail = |i: usize, e: &dyn std::fmt::Display| format!("{}: {e}", paths[i].display());
    let mut serializers: Vec<V2DeflateSerializer> =
        files.iter().map(|_| V2DeflateSerializer::new()).collect();
    let base = SystemTime::now();
    let mut writers = Vec::new();
    for (i, (((_, file), ser), m)) in files
        .iter_mut()
        .zip(serializers.iter_mut())
        .zip(Metric::ALL)
        .enumerate()
    {
        let w = IntervalLogWriterBuilder::new()
            .add_comment(&format!(
                "rotorhild {} ({}), one interval per histogram_interval_s",
                m.name(),
                if m == Metric::CommandAge {
                    "steps"
                } else {
                    "ns"
                }
            ))
            .with_start_time(base)
            .with_base_time(base)
            .begin_log_with(file, ser);
        match w {
            Ok(w) => writers.push(w),
            Err(e) => {
                error.get_or_insert_with(|| fail(i, &e));
                break;
            }
        }
    }
    let logging = !paths.is_empty();
    for mut interval in full {
        let h = &mut interval.histograms;
        if logging && error.is_none() {
            for (i, (w, m)) in writers.iter_mut().zip(Metric::ALL).enumerate() {
                let r = w.write_histogram(
                    h.get(m),
                    Duration::from_nanos(interval.start_ns),
                    Duration::from_nanos(interval.end_ns.saturating_sub(interval.start_ns)),
                    Tag::new(m.name()),
                );
                if let Err(e) = r {
                    error = Some(fail(i, &e));
                    break;
                }
            }
        }
        if logging {
            if error.is_none() {
                written += 1;
            } else {
                lost += 1;
            }
        }
        // Totals and the status line go on whatever the files do.
        totals.add(h);
        if let Some(tx) = &latest {
            let _ = tx.try_send(IntervalLatency {
                wake_lateness_ns: h.percentiles(Metric::WakeLateness),
                step_compute_ns: h.percentiles(Metric::StepCompute),
            });
        }
        h.reset();
        // The recorder may have finished; then the set is simply dropped.
        let _ = spares.try_send(interval.histograms);
    }
    drop(writers);
    for (i, (_, f)) in files.iter_mut().enumerate() {
        if let Err(e) = f.flush().and_then(|()| f.get_ref().sync_all()) {
            if error.is_none() {
                // The last buffered intervals did not reach the disk.
                error = Some(fail(i, &e));
                lost += 1;
                written = written.saturating_sub(1);
            }
        }
    }
    LogOutcome {
        totals,
        intervals_written: written,
        intervals_lost: lost,
        error,
    }
}
