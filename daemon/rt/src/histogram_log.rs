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
    handle: std::thread::JoinHandle<std::io::Result<Histograms>>,
}

/// Starts the writer (writing `.hlog` files into `dir` when given) and returns both sides.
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
    let dir = dir.map(Path::to_path_buf);
    if let Some(d) = &dir {
        std::fs::create_dir_all(d)?;
    }
    let handle = std::thread::Builder::new()
        .name("rotorhil-hlog".into())
        .spawn(move || write_intervals(dir, full_rx, spare_tx, latest))?;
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
    /// Waits for the writer and returns the run's totals.
    pub fn join(self) -> std::io::Result<Histograms> {
        self.handle
            .join()
            .map_err(|_| std::io::Error::other("the histogram writer panicked"))?
    }
}

fn write_intervals(
    dir: Option<PathBuf>,
    full: Receiver<Interval>,
    spares: Sender<Box<Histograms>>,
    latest: Option<Sender<IntervalLatency>>,
) -> std::io::Result<Histograms> {
    let mut totals = Histograms::new();
    let mut files = Vec::new();
    if let Some(d) = &dir {
        for m in Metric::ALL {
            files.push(BufWriter::new(File::create(
                d.join(format!("{}.hlog", m.name())),
            )?));
        }
    }
    let mut serializers: Vec<V2DeflateSerializer> =
        files.iter().map(|_| V2DeflateSerializer::new()).collect();
    let base = SystemTime::now();
    let mut writers = Vec::new();
    for ((file, ser), m) in files
        .iter_mut()
        .zip(serializers.iter_mut())
        .zip(Metric::ALL)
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
            .begin_log_with(file, ser)?;
        writers.push(w);
    }
    for mut interval in full {
        let h = &mut interval.histograms;
        for (w, m) in writers.iter_mut().zip(Metric::ALL) {
            w.write_histogram(
                h.get(m),
                Duration::from_nanos(interval.start_ns),
                Duration::from_nanos(interval.end_ns.saturating_sub(interval.start_ns)),
                Tag::new(m.name()),
            )
            .map_err(|e| std::io::Error::other(format!("{e}")))?;
        }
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
    for f in &mut files {
        f.flush()?;
    }
    Ok(totals)
}
