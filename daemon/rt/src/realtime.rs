//! Real-time pacing: ticks on absolute deadlines `t₀ + k·T`, waited for as [`Wait`] says
//! (spinning on the clock, or `clock_nanosleep` with `TIMER_ABSTIME` then a short spin; see
//! [`crate::pacing`] for which and why), on a thread pinned to a CPU with memory locked and
//! timer slack minimised, each where the OS allows it (a warning where not; see
//! [`crate::rt_setup`]). A wake more than a period late is counted as a missed deadline; the
//! overrun policy says whether to go on.
//!
//! The step body is the lockstep one ([`Stepper::tick`]), so a run in which no command is late
//! gives the same frames, bit for bit, as a lockstep run with `d = 1`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use nix::sys::time::TimeSpec;
use nix::time::{clock_gettime, clock_nanosleep, ClockId, ClockNanosleepFlags};
use rotorhil_plant::plant::PlantState;
use rotorhil_protocol::v2::{SensorFrame, MAX_SENSORS};

use crate::control::{ControlPort, Snapshot};
use crate::histogram_log::HistogramRecorder;
use crate::histograms::Metric;
use crate::lockstep::{CommandSource, Stepper};
pub use crate::pacing::Wait;
pub use crate::rt_setup::setup_current_thread;
use crate::sensor_planes::Planes;

/// What to do when a deadline is missed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OverrunPolicy {
    CountAndContinue,
    Stop,
}

/// Real-time set-up wishes; each is tried and reported.
#[derive(Debug, Clone, PartialEq)]
pub struct RealtimeOptions {
    pub period_ns: u64,
    /// Sleep pacing: wake this early and spin the rest (0: pure sleep). Keep it small: a
    /// SCHED_FIFO thread that spins all the time is throttled by `sched_rt_runtime_us`.
    pub spin_ns: u64,
    /// SCHED_FIFO priority (1–99), or none to stay SCHED_OTHER.
    pub fifo_priority: Option<u8>,
    pub cpu: Option<usize>,
    pub lock_memory: bool,
    pub overrun: OverrunPolicy,
    /// Stop after this many steps (None: until `stop` is set).
    pub max_steps: Option<u64>,
}

/// What the real-time set-up achieved, as warnings for the user.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SetupReport {
    pub warnings: Vec<String>,
}

/// A snapshot for the status line, sent off the RT thread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Status {
    pub frame: SensorFrame,
    pub missed_deadlines: u64,
    pub wall_ns: u64,
    /// Largest |r| of each measurement plane ([`Planes`]) over the steps since the previous
    /// snapshot (m).
    pub window_max_m: [f64; MAX_SENSORS],
}

/// Counters of a real-time run.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RealtimeCounters {
    pub steps: u64,
    pub missed_deadlines: u64,
    pub wall_ns: u64,
}

/// Monotonic time in ns.
pub fn now_ns() -> u64 {
    match clock_gettime(ClockId::CLOCK_MONOTONIC) {
        Ok(t) => t.tv_sec() as u64 * 1_000_000_000 + t.tv_nsec() as u64,
        Err(_) => 0,
    }
}

fn sleep_until_ns(deadline_ns: u64) {
    let ts = TimeSpec::from(Duration::from_nanos(deadline_ns));
    // EINTR just wakes us early; the spin or the next deadline takes care of it.
    let _ = clock_nanosleep(
        ClockId::CLOCK_MONOTONIC,
        ClockNanosleepFlags::TIMER_ABSTIME,
        &ts,
    );
}

/// Waits for `deadline_ns` as `wait` says (sleeping to `spin_ns` before it first, or not at
/// all) and returns the wake time. Both the daemon's loop and the bare loop wait through here,
/// so they are compared like for like. No system call when spinning: the clock is the vDSO's.
fn wait_for(deadline_ns: u64, wait: Wait) -> u64 {
    if let Wait::Sleep { spin_ns } = wait {
        sleep_until_ns(deadline_ns.saturating_sub(spin_ns));
    }
    let mut woke = now_ns();
    while woke < deadline_ns {
        std::hint::spin_loop();
        woke = now_ns();
    }
    woke
}

/// Sees every step after it was stepped (a recorder): must neither block nor allocate.
pub trait StepObserver {
    /// `frame` was sensed at the start of the step; `state` is after it.
    fn stepped(&mut self, frame: &SensorFrame, stepper: &Stepper<'_>, state: &PlantState);

    /// [`StepObserver::stepped`] with the deadlines missed so far (0 in lockstep), which only
    /// the pacing loop knows: the live view shows them; a recorder needs only the step.
    fn stepped_missing(
        &mut self,
        frame: &SensorFrame,
        stepper: &Stepper<'_>,
        state: &PlantState,
        _missed_deadlines: u64,
    ) {
        self.stepped(frame, stepper, state);
    }
}

/// The loop's links to the other threads, each optional and none blocking.
pub struct LoopLinks<'a> {
    /// Sees every step (a recorder); a `RefCell` because the links are shared by reference.
    pub observer: Option<&'a std::cell::RefCell<dyn StepObserver + 'a>>,
    /// Receives a snapshot every `status_every` steps (dropped if the receiver is behind).
    pub status: Option<&'a crossbeam_channel::Sender<Status>>,
    /// The control API: serviced at every step boundary, fed snapshots for `stats`.
    pub control: Option<&'a ControlPort>,
    pub status_every: u64,
    pub stop: &'a AtomicBool,
    /// The measurement planes whose |r| the status line shows.
    pub planes: Planes,
    /// Largest squared |r| of each plane since the last snapshot (for [`Status::window_max_m`]).
    pub window_max_m2: std::cell::Cell<[f64; MAX_SENSORS]>,
}

impl LoopLinks<'_> {
    /// Called at every step boundary: control requests apply here.
    pub fn before_step(&self, stepper: &mut Stepper<'_>, state: &mut PlantState) {
        if let Some(c) = self.control {
            c.service(stepper, state);
        }
    }

    /// Called after step `k` (1-based count) with its frame.
    pub fn after_step(
        &self,
        k: u64,
        frame: &SensorFrame,
        state: &PlantState,
        stepper: &Stepper<'_>,
        missed: u64,
        wall_ns: u64,
    ) {
        if let Some(o) = self.observer {
            o.borrow_mut()
                .stepped_missing(frame, stepper, state, missed);
        }
        let mut window = self.window_max_m2.get();
        self.planes.track_max_r2(frame, &mut window);
        self.window_max_m2.set(window);
        // `rotorhil ctl stats` gets a fresh snapshot every few ms of simulated time, also in a
        // slow lockstep run (an emulated CAN bus steps a few hundred times a second); the offer
        // is a non-blocking swap of a small Copy value.
        if k.is_multiple_of(SNAPSHOT_EVERY_STEPS) {
            if let Some(c) = self.control {
                c.publish(Snapshot::new(
                    frame,
                    state,
                    missed,
                    stepper.rejections().total(),
                ));
            }
        }
        if self.status_every == 0 || !k.is_multiple_of(self.status_every) {
            return;
        }
        if let Some(tx) = self.status {
            let window = self.window_max_m2.replace([0.0; MAX_SENSORS]);
            let _ = tx.try_send(Status {
                frame: *frame,
                missed_deadlines: missed,
                wall_ns,
                window_max_m: window.map(f64::sqrt),
            });
        }
    }
}

/// Steps between two control-API snapshots (5 ms of simulated time at 50 µs).
pub const SNAPSHOT_EVERY_STEPS: u64 = 100;

/// Runs the stepper on deadlines, waited for as `wait` says, until `links.stop` (checked
/// every step, also when spinning), `max_steps` or a plant fault.
pub fn run_realtime(
    stepper: &mut Stepper<'_>,
    state: &mut PlantState,
    source: &mut dyn CommandSource,
    options: &RealtimeOptions,
    wait: Wait,
    histograms: &mut HistogramRecorder,
    links: &LoopLinks<'_>,
) -> RealtimeCounters {
    let period = options.period_ns;
    let start = now_ns() + period;
    let mut counters = RealtimeCounters::default();
    let mut k: u64 = 0;
    loop {
        if links.stop.load(Ordering::Relaxed) || options.max_steps.is_some_and(|m| k >= m) {
            break;
        }
        let deadline = start + k * period;
        let woke = wait_for(deadline, wait);
        let lateness = woke - deadline;
        histograms.record(Metric::WakeLateness, lateness);
        let missed = lateness > period;
        stepper.deadline(k, missed);
        if missed {
            counters.missed_deadlines += 1;
            if options.overrun == OverrunPolicy::Stop {
                break;
            }
        }
        links.before_step(stepper, state);
        let t0 = now_ns();
        let frame = stepper.tick(state, source, &mut |_, _| {});
        let t1 = now_ns();
        histograms.record(Metric::StepCompute, t1 - t0);
        if let Some(age) = stepper.applied_age_steps() {
            histograms.record(Metric::CommandAge, age);
        }
        histograms.record_sample(&source.latency_sample());
        histograms.maybe_rotate(t1.saturating_sub(start));
        k += 1;
        counters.steps = k;
        links.after_step(
            k,
            &frame,
            state,
            stepper,
            counters.missed_deadlines,
            t1.saturating_sub(start),
        );
        if stepper.plant_fault_step().is_some() {
            // The fault is in the stepper's outcome; the summary and recording still follow.
            break;
        }
    }
    stepper.end_of_run(k);
    counters.wall_ns = now_ns().saturating_sub(start);
    counters
}

/// The same pacing with no work: the machine's own wake-up figures, for comparison.
pub fn run_bare_loop(
    options: &RealtimeOptions,
    wait: Wait,
    steps: u64,
    histograms: &mut HistogramRecorder,
) -> RealtimeCounters {
    let period = options.period_ns;
    let start = now_ns() + period;
    let mut counters = RealtimeCounters::default();
    for k in 0..steps {
        let deadline = start + k * period;
        let woke = wait_for(deadline, wait);
        let lateness = woke - deadline;
        histograms.record(Metric::WakeLateness, lateness);
        histograms.maybe_rotate(woke.saturating_sub(start));
        if lateness > period {
            counters.missed_deadlines += 1;
        }
        counters.steps = k + 1;
    }
    counters.wall_ns = now_ns().saturating_sub(start);
    counters
}
