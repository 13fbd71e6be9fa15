//! What the step loop tells the log: small step-stamped [`LoopEvent`]s, pushed by the RT side on
//! transitions (peer lost and back, safe action engaged and released, an overrun burst, a plant
//! fault, a touchdown contact) into a preallocated lock-free ring, and logged with `tracing` by
//! a thread that is not the loop's. The ring is allocated once, at creation: a push never
//! allocates, locks or blocks; a push into a full ring drops the event and counts it.

use std::fmt;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_queue::ArrayQueue;

/// Events the ring holds before it drops: a drain every 50 ms keeps far below it.
pub const LOOP_LOG_CAPACITY: usize = 4096;

/// Clean (on-time) steps that end an overrun burst.
pub const OVERRUN_BURST_END_CLEAN_STEPS: u64 = 1000;

/// One transition of the loop, at the step it happened.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LoopEvent {
    pub step: u64,
    pub kind: LoopEventKind,
}

/// What changed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoopEventKind {
    /// The first step whose command is late after answered ones (or at the start).
    PeerLost,
    /// The first answered step after late ones, with how many were late in between.
    PeerBack { late_steps: u64 },
    /// The missing-command action replaced the held command.
    SafeActionEngaged,
    /// Answers came back: the safe action ended after `steps` steps.
    SafeActionReleased { steps: u64 },
    /// The first missed deadline after a clean stretch.
    OverrunBurstBegan,
    /// [`OVERRUN_BURST_END_CLEAN_STEPS`] on-time steps ended a burst of `missed` deadlines.
    OverrunBurstEnded { missed: u64 },
    /// The plant state became non-finite; the run stops here.
    PlantFault,
    /// The rotor came into touchdown contact (the `contacts`-th time).
    TouchdownContact { contacts: u64 },
}

impl fmt::Display for LoopEvent {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let k = self.step;
        match self.kind {
            LoopEventKind::PeerLost => write!(f, "step {k}: controller lost (command late)"),
            LoopEventKind::PeerBack { late_steps } => {
                write!(f, "step {k}: controller back after {late_steps} late steps")
            }
            LoopEventKind::SafeActionEngaged => {
                write!(f, "step {k}: safe action engaged (commands missing)")
            }
            LoopEventKind::SafeActionReleased { steps } => {
                write!(f, "step {k}: safe action released after {steps} steps")
            }
            LoopEventKind::OverrunBurstBegan => write!(f, "step {k}: deadline missed"),
            LoopEventKind::OverrunBurstEnded { missed } => {
                write!(
                    f,
                    "step {k}: overrun burst ended, {missed} deadlines missed"
                )
            }
            LoopEventKind::PlantFault => {
                write!(f, "step {k}: plant state non-finite, the run stops")
            }
            LoopEventKind::TouchdownContact { contacts } => {
                write!(f, "step {k}: touchdown contact ({contacts} so far)")
            }
        }
    }
}

impl LoopEvent {
    /// Logs the event with `tracing`: a warning for what needs attention, info for the rest.
    pub fn log(&self) {
        match self.kind {
            LoopEventKind::PeerBack { .. }
            | LoopEventKind::SafeActionReleased { .. }
            | LoopEventKind::OverrunBurstEnded { .. } => {
                tracing::info!(target: "rotorhil::loop", "{self}")
            }
            LoopEventKind::PlantFault => {
                tracing::error!(target: "rotorhil::loop", "{self}")
            }
            _ => tracing::warn!(target: "rotorhil::loop", "{self}"),
        }
    }
}

/// The ring (see the module docs).
pub struct LoopLog {
    queue: ArrayQueue<LoopEvent>,
    dropped: AtomicU64,
}

impl LoopLog {
    pub fn new(capacity: usize) -> Arc<Self> {
        Arc::new(LoopLog {
            queue: ArrayQueue::new(capacity.max(1)),
            dropped: AtomicU64::new(0),
        })
    }

    /// From the loop: never allocates or blocks; a full ring drops the event and counts it.
    pub fn push(&self, step: u64, kind: LoopEventKind) {
        if self.queue.push(LoopEvent { step, kind }).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }

    /// Takes every event in the ring, oldest first.
    pub fn drain(&self, mut each: impl FnMut(LoopEvent)) {
        while let Some(e) = self.queue.pop() {
            each(e);
        }
    }

    /// Events dropped because the ring was full.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }
}

/// A thread that logs the ring's events every 50 ms until `stop`, then the rest and the count
/// of dropped ones. Join it after the loop has ended.
pub fn spawn_logger(log: Arc<LoopLog>, stop: Arc<AtomicBool>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        loop {
            let done = stop.load(Ordering::Acquire);
            log.drain(|e| e.log());
            if done {
                break;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let dropped = log.dropped();
        if dropped > 0 {
            tracing::warn!(
                target: "rotorhil::loop",
                "{dropped} loop events were dropped (the log ring was full)"
            );
        }
    })
}

/// Timely answers in a row after which a lost controller counts as back (50 ms at 50 µs).
pub const PEER_BACK_AFTER_ANSWERS: u64 = 1000;

/// Watches the loop's counters step by step and pushes a [`LoopEvent`] on each transition.
/// Plain counters in, no allocation: it lives in the [`crate::lockstep::Stepper`].
#[derive(Debug, Clone, Default)]
pub struct TransitionWatch {
    peer_lost: bool,
    late_at_loss: u64,
    /// While lost: the first answered step of the current clean stretch and its length.
    back_from: u64,
    clean_answers: u64,
    safe: bool,
    safe_at_start: u64,
    contacts: u64,
    in_burst: bool,
    burst_missed: u64,
    clean_steps: u64,
}

/// The counters the watch compares, after one step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepCounters {
    /// Whether this step needed a fresh answer (not held between strided answers).
    pub needed_answer: bool,
    pub late: u64,
    pub safe_action_steps: u64,
    pub touchdown_contacts: u64,
}

impl TransitionWatch {
    /// After step `k` with the counters `before` and `after` it.
    pub fn stepped(&mut self, log: &LoopLog, k: u64, before: StepCounters, after: StepCounters) {
        if after.needed_answer {
            let late = after.late > before.late;
            if late && !self.peer_lost {
                self.peer_lost = true;
                self.late_at_loss = before.late;
                self.clean_answers = 0;
                log.push(k, LoopEventKind::PeerLost);
            } else if late {
                self.clean_answers = 0;
            } else if self.peer_lost {
                // Back only after a clean stretch, stamped with its first step: a controller
                // that misses every few hundred steps is one episode in the log, not a
                // lost/back pair per late step.
                if self.clean_answers == 0 {
                    self.back_from = k;
                }
                self.clean_answers += 1;
                if self.clean_answers >= PEER_BACK_AFTER_ANSWERS {
                    self.peer_lost = false;
                    log.push(
                        self.back_from,
                        LoopEventKind::PeerBack {
                            late_steps: after.late - self.late_at_loss,
                        },
                    );
                }
            }
        }
        let safe = after.safe_action_steps > before.safe_action_steps;
        if safe && !self.safe {
            self.safe = true;
            self.safe_at_start = before.safe_action_steps;
            log.push(k, LoopEventKind::SafeActionEngaged);
        } else if !safe && self.safe {
            self.safe = false;
            log.push(
                k,
                LoopEventKind::SafeActionReleased {
                    steps: after.safe_action_steps - self.safe_at_start,
                },
            );
        }
        if after.touchdown_contacts > self.contacts {
            self.contacts = after.touchdown_contacts;
            log.push(
                k,
                LoopEventKind::TouchdownContact {
                    contacts: after.touchdown_contacts,
                },
            );
        }
    }

    /// After a real-time step `k`, whether its deadline was missed: bursts of misses.
    pub fn deadline(&mut self, log: &LoopLog, k: u64, missed: bool) {
        if missed {
            if !self.in_burst {
                self.in_burst = true;
                log.push(k, LoopEventKind::OverrunBurstBegan);
            }
            self.burst_missed += 1;
            self.clean_steps = 0;
        } else if self.in_burst {
            self.clean_steps += 1;
            if self.clean_steps >= OVERRUN_BURST_END_CLEAN_STEPS {
                self.end_burst(log, k);
            }
        }
    }

    /// Ends an open overrun burst (at the end of a run).
    pub fn end_burst(&mut self, log: &LoopLog, k: u64) {
        if self.in_burst {
            log.push(
                k,
                LoopEventKind::OverrunBurstEnded {
                    missed: self.burst_missed,
                },
            );
            self.in_burst = false;
            self.burst_missed = 0;
            self.clean_steps = 0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_ring_drops_and_counts() {
        let log = LoopLog::new(2);
        for k in 0..5 {
            log.push(k, LoopEventKind::PlantFault);
        }
        let mut got = Vec::new();
        log.drain(|e| got.push(e.step));
        assert_eq!(got, [0, 1]);
        assert_eq!(log.dropped(), 3);
    }

    #[test]
    fn overrun_bursts_begin_at_the_first_miss_and_end_with_a_count() {
        let log = LoopLog::new(16);
        let mut w = TransitionWatch::default();
        let mut k = 0;
        for missed in [false, true, true, false, true] {
            w.deadline(&log, k, missed);
            k += 1;
        }
        for _ in 0..OVERRUN_BURST_END_CLEAN_STEPS {
            w.deadline(&log, k, false);
            k += 1;
        }
        let mut got = Vec::new();
        log.drain(|e| got.push(e));
        assert_eq!(
            got,
            [
                LoopEvent {
                    step: 1,
                    kind: LoopEventKind::OverrunBurstBegan
                },
                LoopEvent {
                    step: 4 + OVERRUN_BURST_END_CLEAN_STEPS,
                    kind: LoopEventKind::OverrunBurstEnded { missed: 3 }
                },
            ]
        );
    }
}
