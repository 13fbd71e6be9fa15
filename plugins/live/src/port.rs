//! The real-time side of the live view: every `every`-th step is copied into a preallocated
//! lock-free queue ([`crossbeam_queue::ArrayQueue`]), never blocking nor allocating; a step the
//! live thread has not made room for is dropped and counted. The viewer can never slow the loop:
//! in lockstep too (unlike the recorder), because a viewer is not part of the run's result.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use crossbeam_queue::ArrayQueue;
use rotorhil_plant::plant::{Command, PlantState};
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_rt::lockstep::{ScheduledEvent, Stepper};
use rotorhil_rt::realtime::StepObserver;

/// Decimated steps the queue holds (2 s at the 1 kHz default): room for the live thread's
/// sleeps and a busy machine, a few MB preallocated.
pub const STEP_QUEUE: usize = 2048;
/// Applied events waiting for the live thread.
pub const EVENT_QUEUE: usize = 256;

/// One decimated step, copied by value (no heap).
#[derive(Clone, Copy)]
pub struct LiveStep {
    pub frame: SensorFrame,
    pub command: Command,
    pub injection: (usize, f64),
    pub missed_deadlines: u64,
    pub late_commands: u64,
    pub safe_action_steps: u64,
    pub rejected_commands: u64,
    /// CLOCK_MONOTONIC when the loop offered the step (for the viewer's end-to-end delay).
    pub loop_monotonic_ns: u64,
}

/// What the loop and the live thread share.
pub(crate) struct Shared {
    pub steps: ArrayQueue<LiveStep>,
    pub events: ArrayQueue<ScheduledEvent>,
    /// Mirrors of the port's counters, for the live thread's status messages.
    pub dropped_steps: AtomicU64,
    /// Set once the loop is over: the live thread drains the queues and stops.
    pub stop: AtomicBool,
    /// A viewer has subscribed to the sensor channel (for `--live-wait-s`).
    pub subscribed: AtomicBool,
}

impl Shared {
    pub fn new() -> Self {
        Shared {
            steps: ArrayQueue::new(STEP_QUEUE),
            events: ArrayQueue::new(EVENT_QUEUE),
            dropped_steps: AtomicU64::new(0),
            stop: AtomicBool::new(false),
            subscribed: AtomicBool::new(false),
        }
    }
}

/// The loop's end, a [`StepObserver`].
pub struct LivePort {
    pub(crate) shared: Arc<Shared>,
    every: u64,
    events_seen: usize,
    /// Decimated steps offered to the queue, and those dropped because it was full.
    pub offered_steps: u64,
    pub dropped_steps: u64,
    pub dropped_events: u64,
}

impl LivePort {
    pub(crate) fn new(shared: Arc<Shared>, every: u64) -> Self {
        LivePort {
            shared,
            every: every.max(1),
            events_seen: 0,
            offered_steps: 0,
            dropped_steps: 0,
            dropped_events: 0,
        }
    }

    /// Steps between two steps the viewer sees.
    pub fn every_steps(&self) -> u64 {
        self.every
    }

    /// Offers one step (if it is a decimated one) and any newly applied events.
    pub fn offer(&mut self, step: LiveStep, events: &[ScheduledEvent]) {
        while let Some(e) = events.get(self.events_seen) {
            if self.shared.events.push(*e).is_err() {
                self.dropped_events += 1;
            }
            self.events_seen += 1;
        }
        if !step.frame.step.is_multiple_of(self.every) {
            return;
        }
        self.offered_steps += 1;
        if self.shared.steps.push(step).is_err() {
            self.dropped_steps += 1;
            self.shared
                .dropped_steps
                .store(self.dropped_steps, Ordering::Relaxed);
        }
    }
}

impl StepObserver for LivePort {
    fn stepped(&mut self, frame: &SensorFrame, stepper: &Stepper<'_>, state: &PlantState) {
        self.stepped_missing(frame, stepper, state, 0);
    }

    fn stepped_missing(
        &mut self,
        frame: &SensorFrame,
        stepper: &Stepper<'_>,
        _state: &PlantState,
        missed_deadlines: u64,
    ) {
        // Only the decimated steps pay for the copy; the events are checked every step (a
        // length compare).
        if !frame.step.is_multiple_of(self.every)
            && stepper.applied_events().len() == self.events_seen
        {
            return;
        }
        let (command, injection) = stepper.last_command();
        let step = LiveStep {
            frame: *frame,
            command,
            injection,
            missed_deadlines,
            late_commands: stepper.late_commands(),
            safe_action_steps: stepper.safe_action_steps(),
            rejected_commands: stepper.rejections().total(),
            // A vDSO clock read, only on the decimated steps (and event steps).
            loop_monotonic_ns: rotorhil_rt::realtime::now_ns(),
        };
        self.offer(step, stepper.applied_events());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(k: u64) -> LiveStep {
        LiveStep {
            frame: SensorFrame {
                step: k,
                ..SensorFrame::default()
            },
            command: Command::default(),
            injection: (0, 0.0),
            missed_deadlines: 0,
            late_commands: 0,
            safe_action_steps: 0,
            rejected_commands: 0,
            loop_monotonic_ns: 0,
        }
    }

    /// Only every 20th step is queued; a full queue drops and counts instead of waiting.
    #[test]
    fn decimates_and_drops_when_full() {
        let shared = Arc::new(Shared::new());
        let mut port = LivePort::new(Arc::clone(&shared), 20);
        let n = 20 * (STEP_QUEUE as u64 + 10);
        for k in 0..n {
            port.offer(step(k), &[]);
        }
        assert_eq!(port.offered_steps, STEP_QUEUE as u64 + 10);
        assert_eq!(port.dropped_steps, 10);
        assert_eq!(shared.dropped_steps.load(Ordering::Relaxed), 10);
        assert_eq!(shared.steps.len(), STEP_QUEUE);
        assert_eq!(shared.steps.pop().unwrap().frame.step, 0);
        assert_eq!(shared.steps.pop().unwrap().frame.step, 20);
    }
}
