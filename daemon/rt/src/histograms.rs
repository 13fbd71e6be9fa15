//! The latency histograms of a run: fixed bounds (1 ns to 10 s, 3 significant digits) so
//! recording never allocates, `saturating_record` so an outlier is clamped, not lost.
//! Written as HdrHistogram interval logs (`.hlog`, readable by HdrHistogram's own tools) and
//! summarised as percentiles.

use std::path::Path;

use hdrhistogram::serialization::interval_log::IntervalLogWriterBuilder;
use hdrhistogram::serialization::V2DeflateSerializer;
use hdrhistogram::Histogram;
use serde::Serialize;

/// Upper bound of every histogram: 10 s in ns.
const MAX_VALUE: u64 = 10_000_000_000;

/// One metric.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Metric {
    /// Time the plant step (and, in-process, the controller) took, ns.
    StepCompute,
    /// How late the loop woke after its deadline, ns.
    WakeLateness,
    /// Sensor publish to command arrival, ns.
    CommandLatency,
    /// Age of the applied command in steps.
    CommandAge,
    /// Time to hand the sensor frame to the transport, ns.
    TransportSend,
}

impl Metric {
    pub const ALL: [Metric; 5] = [
        Metric::StepCompute,
        Metric::WakeLateness,
        Metric::CommandLatency,
        Metric::CommandAge,
        Metric::TransportSend,
    ];

    /// File and JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Metric::StepCompute => "step_compute_ns",
            Metric::WakeLateness => "wake_lateness_ns",
            Metric::CommandLatency => "command_latency_ns",
            Metric::CommandAge => "command_age_steps",
            Metric::TransportSend => "transport_send_ns",
        }
    }
}

/// All metrics of a run.
#[derive(Debug, Clone)]
pub struct Histograms {
    pub h: [Histogram<u64>; 5],
}

/// Percentiles of one metric.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    pub count: u64,
    pub p50: u64,
    pub p90: u64,
    pub p99: u64,
    pub p999: u64,
    pub max: u64,
}

impl Default for Histograms {
    fn default() -> Self {
        Self::new()
    }
}

impl Histograms {
    /// Allocates every histogram up front.
    pub fn new() -> Self {
        let h =
            || Histogram::<u64>::new_with_bounds(1, MAX_VALUE, 3).expect("static bounds are valid");
        Histograms {
            h: [h(), h(), h(), h(), h()],
        }
    }

    /// Records one value (clamped into range; never allocates).
    pub fn record(&mut self, metric: Metric, value: u64) {
        self.h[metric as usize].saturating_record(value.max(1));
    }

    /// The histogram of a metric.
    pub fn get(&self, metric: Metric) -> &Histogram<u64> {
        &self.h[metric as usize]
    }

    /// Percentiles of a metric.
    pub fn percentiles(&self, metric: Metric) -> Percentiles {
        let h = self.get(metric);
        Percentiles {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p90: h.value_at_quantile(0.9),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }

    /// Writes one `.hlog` per metric into `dir` (one interval covering the run).
    pub fn write_logs(&self, dir: &Path, run_seconds: f64) -> std::io::Result<()> {
        std::fs::create_dir_all(dir)?;
        for m in Metric::ALL {
            let path = dir.join(format!("{}.hlog", m.name()));
            let mut file = std::io::BufWriter::new(std::fs::File::create(&path)?);
            let mut serializer = V2DeflateSerializer::new();
            let mut writer = IntervalLogWriterBuilder::new()
                .with_base_time(std::time::SystemTime::UNIX_EPOCH)
                .begin_log_with(&mut file, &mut serializer)
                .map_err(std::io::Error::other)?;
            writer
                .write_histogram(
                    self.get(m),
                    std::time::Duration::ZERO,
                    std::time::Duration::from_secs_f64(run_seconds.max(0.0)),
                    hdrhistogram::serialization::interval_log::Tag::new(m.name()),
                )
                .map_err(|e| std::io::Error::other(format!("{e:?}")))?;
        }
        Ok(())
    }
}
