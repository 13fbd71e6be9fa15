//! How long a lockstep step waits for the controller, and when a controller that missed a wait
//! is taken back: the same rule as the iceoryx2 transport's (issue 9, item 13).
//!
//! - **Live**: a step waits up to `--wait-timeout-s` for its answer. Past it the step goes on
//!   with the held command (counted late and in `wait_timeouts`), and the controller is *lost*.
//! - **Lost**: the daemon does not race on through unanswered steps (a paused controller would
//!   come back to thousands of steps it never saw). It holds the next awaited step, re-offering
//!   its frame, until the controller answers, or for up to the reconnect budget
//!   (`--connect-timeout-s`, the time a controller may take to come up at all).
//! - **Gone**: past that budget the run steps on without waiting (each step late), so a dead
//!   controller cannot hang an unattended run.
//!
//! From Lost or Gone the controller is taken back on its **first fresh answer** (a valid answer
//! the command sink accepted), wherever it is read: in the wait or between two steps.

use std::time::{Duration, Instant};

/// Where the daemon stands with its controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Peer {
    Live,
    /// Missed a wait at this instant.
    Lost {
        since: Instant,
    },
    /// Did not come back within the reconnect budget.
    Gone,
}

/// The wait rule of a lockstep run (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerWait {
    pub peer: Peer,
    pub wait_timeout: Duration,
    pub reconnect_timeout: Duration,
    /// Waits that ran out (Live → Lost).
    pub wait_timeouts: u64,
    /// Times a lost or gone controller was taken back.
    pub taken_back: u64,
}

impl PeerWait {
    pub fn new(wait_timeout: Duration, reconnect_timeout: Duration) -> Self {
        PeerWait {
            peer: Peer::Live,
            wait_timeout,
            reconnect_timeout,
            wait_timeouts: 0,
            taken_back: 0,
        }
    }

    /// Until when a wait that began at `wait_start` may go on; `None`: do not wait.
    pub fn deadline(&self, wait_start: Instant) -> Option<Instant> {
        match self.peer {
            Peer::Live => Some(wait_start + self.wait_timeout),
            Peer::Lost { since } => Some(since + self.reconnect_timeout),
            Peer::Gone => None,
        }
    }

    /// The wait ran past its deadline at `now`.
    pub fn expired(&mut self, now: Instant) {
        self.peer = match self.peer {
            Peer::Live => {
                self.wait_timeouts += 1;
                Peer::Lost { since: now }
            }
            Peer::Lost { .. } | Peer::Gone => Peer::Gone,
        };
    }

    /// A fresh answer came. True if that took a lost or gone controller back (a wait in
    /// progress then starts its `--wait-timeout-s` afresh).
    pub fn answered(&mut self) -> bool {
        let back = self.peer != Peer::Live;
        if back {
            self.taken_back += 1;
            self.peer = Peer::Live;
        }
        back
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: Duration = Duration::from_secs(1);

    #[test]
    fn a_missed_wait_holds_the_next_step_up_to_the_reconnect_budget_then_steps_on() {
        let t0 = Instant::now();
        let mut w = PeerWait::new(2 * S, 30 * S);
        assert_eq!(w.deadline(t0), Some(t0 + 2 * S));
        w.expired(t0 + 2 * S);
        assert_eq!(w.wait_timeouts, 1);
        // Lost: the next step (whenever its wait begins) is held until 30 s after the loss,
        // not let through at once.
        assert_eq!(w.deadline(t0 + 3 * S), Some(t0 + 32 * S));
        w.expired(t0 + 32 * S);
        assert_eq!(w.peer, Peer::Gone);
        assert_eq!(w.deadline(t0 + 40 * S), None, "gone: no more waiting");
        assert_eq!(w.wait_timeouts, 1, "one timeout, not one per step");
    }

    #[test]
    fn the_first_fresh_answer_takes_the_controller_back_from_lost_or_gone() {
        let t0 = Instant::now();
        let mut w = PeerWait::new(2 * S, 30 * S);
        assert!(!w.answered(), "live stays live");
        w.expired(t0);
        assert!(w.answered());
        assert_eq!(w.deadline(t0 + S), Some(t0 + 3 * S), "live again");
        w.expired(t0);
        w.expired(t0 + 30 * S);
        assert_eq!(w.peer, Peer::Gone);
        assert!(w.answered());
        assert_eq!((w.peer, w.taken_back, w.wait_timeouts), (Peer::Live, 2, 2));
    }
}
