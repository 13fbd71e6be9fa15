//! The lockstep loop: no clock, each step waits for its command; as fast as the controller
//! answers. Stops after `limit` steps, when `links.stop` is set (checked every step, so a stop
//! signal ends the run at the next step boundary), and at a plant fault.

use std::time::Instant;

use rotorhil_plant::plant::PlantState;
use rotorhil_rt::histogram_log::HistogramRecorder;
use rotorhil_rt::histograms::Metric;
use rotorhil_rt::lockstep::{CommandSource, Stepper};
use rotorhil_rt::realtime::{now_ns, LoopLinks};

use crate::source::Source;

/// Runs up to `limit` steps; returns the steps done.
pub fn run(
    limit: u64,
    stepper: &mut Stepper<'_>,
    state: &mut PlantState,
    source: &mut Source,
    histograms: &mut HistogramRecorder,
    links: &LoopLinks<'_>,
    started: Instant,
) -> u64 {
    use std::sync::atomic::Ordering;
    let t_start = now_ns();
    // `started` and `now_ns` read the same clock (CLOCK_MONOTONIC): the wall time since
    // `started` is this offset plus the loop's own reading, one clock read per step fewer.
    let started_ns = started.elapsed().as_nanos() as u64;
    let mut k = 0;
    // The stop flag is read every step (one relaxed load): a step can take a whole
    // `--wait-timeout-s` with a controller that stalls, so checking every 1024th step could
    // hold a SIGTERM up for minutes.
    while k < limit && stepper.plant_fault_step().is_none() && !links.stop.load(Ordering::Relaxed) {
        links.before_step(stepper, state);
        let t0 = now_ns();
        let r = stepper.tick(state, source, &mut |_, _| {});
        let t1 = now_ns();
        histograms.record(Metric::StepCompute, t1 - t0);
        if let Some(age) = stepper.applied_age_steps() {
            histograms.record(Metric::CommandAge, age);
        }
        histograms.record_sample(&source.latency_sample());
        histograms.maybe_rotate(t1.saturating_sub(t_start));
        k += 1;
        links.after_step(
            k,
            &r,
            state,
            stepper,
            0,
            started_ns + t1.saturating_sub(t_start),
        );
    }
    k
}
