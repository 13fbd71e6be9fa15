//! The latency histograms of a run: fixed bounds (1 ns to 10 s, 3 significant digits) so
//! recording never allocates, `saturating_record` so an outlier is clamped, not lost.
//! [`crate::histogram_log`] swaps them off the real-time thread and writes interval logs.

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
    /// Sensor publish to the controller's own send time (the command frame's
    /// `send_monotonic_ns`, the same `CLOCK_MONOTONIC`), ns: the controller's response alone,
    /// not delayed by the daemon noticing the command (which, in lockstep with d = 1, it does
    /// only after its own next step).
    ControllerResponse,
}

impl Metric {
    pub const ALL: [Metric; 6] = [
        Metric::StepCompute,
        Metric::WakeLateness,
        Metric::CommandLatency,
        Metric::CommandAge,
        Metric::TransportSend,
        Metric::ControllerResponse,
    ];

    /// File and JSON name.
    pub fn name(self) -> &'static str {
        match self {
            Metric::StepCompute => "step_compute_ns",
            Metric::WakeLateness => "wake_lateness_ns",
            Metric::CommandLatency => "command_latency_ns",
            Metric::CommandAge => "command_age_steps",
            Metric::TransportSend => "transport_send_ns",
            Metric::ControllerResponse => "controller_response_ns",
        }
    }
}

/// All metrics of a run.
#[derive(Debug, Clone)]
pub struct Histograms {
    pub h: [Histogram<u64>; 6],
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

impl Percentiles {
    /// The percentiles of `h`: the summary's and `rotorhil latency report`'s, so the two agree.
    pub fn of(h: &Histogram<u64>) -> Self {
        Percentiles {
            count: h.len(),
            p50: h.value_at_quantile(0.5),
            p90: h.value_at_quantile(0.9),
            p99: h.value_at_quantile(0.99),
            p999: h.value_at_quantile(0.999),
            max: h.max(),
        }
    }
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
            h: [h(), h(), h(), h(), h(), h()],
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
        Percentiles::of(self.get(metric))
    }

    /// Adds every metric of `other` (same bounds, so it never fails).
    pub fn add(&mut self, other: &Histograms) {
        for (a, b) in self.h.iter_mut().zip(&other.h) {
            let _ = a.add(b);
        }
    }

    /// Empties every metric, keeping the memory.
    pub fn reset(&mut self) {
        for h in &mut self.h {
            h.reset();
        }
    }
}
