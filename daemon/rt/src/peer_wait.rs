//! How long a lockstep step waits for an external controller, and when a controller that
//! missed a wait is taken back: one rule for every transport (iceoryx2 and SocketCAN, issue 9,
//! items 13 and 14).
//!
//! - **Live**: a step waits up to `--wait-timeout-s` for its answer. Past it the step goes on
//!   with the held command (counted late and in `wait_timeouts`), and the controller is *lost*.
//! - **Lost**: the daemon does not race on through unanswered steps (a paused controller would
//!   come back to thousands of steps it never saw). It holds the next awaited step, re-offering
//!   its frame, until the controller answers, or for up to the reconnect budget
//!   (`--connect-timeout-s`, the time a controller may take to come up at all) counted from the
//!   loss.
//! - **Gone**: past that budget the run steps on without waiting (each step late), so a dead
//!   controller cannot hang an unattended run.
//! - **Heard**: a gone controller sent something (any command, even a stale or rejected one):
//!   the waits are normal again (`--wait-timeout-s`), so it can catch up with the run. A wait
//!   that runs out then makes it gone again at once (it had its reconnect budget already).
//!
//! From Lost, Gone or Heard the controller is taken back (`peer_returns`) on its **first fresh
//! answer** (a valid answer the command sink accepted), wherever it is read: in the wait or
//! between two steps.
//!
//! A transport's wait polls; [`PeerWait::poll_pause`] says how long to sleep between two polls
//! (not at all while the controller is live, to keep the answer latency; a little while it is
//! not, so a long hold does not burn a core).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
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
    /// Was gone and has sent something since: waited for normally again.
    Heard,
}

/// How long a wait sleeps between two polls while the controller is not live.
pub const NOT_LIVE_POLL_PAUSE: Duration = Duration::from_micros(200);

/// The wait rule of a lockstep run (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PeerWait {
    pub peer: Peer,
    pub wait_timeout: Duration,
    pub reconnect_timeout: Duration,
    /// Waits that ran out (Live or Heard → Lost or Gone).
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
            Peer::Live | Peer::Heard => Some(wait_start + self.wait_timeout),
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
            Peer::Heard => {
                self.wait_timeouts += 1;
                Peer::Gone
            }
            Peer::Lost { .. } | Peer::Gone => Peer::Gone,
        };
    }

    /// Some command came (valid or not): a gone controller is waited for again.
    pub fn heard(&mut self) {
        if self.peer == Peer::Gone {
            self.peer = Peer::Heard;
        }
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

    /// How long to sleep between two polls of a wait: `None` (spin or yield) while the
    /// controller is live, [`NOT_LIVE_POLL_PAUSE`] while it is not (a hold may last the whole
    /// reconnect budget).
    pub fn poll_pause(&self) -> Option<Duration> {
        match self.peer {
            Peer::Live => None,
            Peer::Lost { .. } | Peer::Gone | Peer::Heard => Some(NOT_LIVE_POLL_PAUSE),
        }
    }
}

/// After a stop signal, how long one wait may still go on for a live controller. The loop
/// reads the stop flag only every 1024 steps, so a wait that ended at once would make up to
/// 1023 final steps late although the controller answers them in microseconds; a controller
/// that does not answer within this costs it once, and no wait after it waits at all.
pub const STOP_GRACE: Duration = Duration::from_millis(10);

/// The stop signals' flag as a transport's waits see it (see [`StopWait::ends_wait`]).
#[derive(Debug, Clone, Default)]
pub struct StopWait {
    flag: Arc<AtomicBool>,
    /// A wait ended by the stop: from now on every wait ends at once.
    given_up: bool,
}

impl StopWait {
    /// Watches `flag` (set by a stop signal) instead of the never-set default.
    pub fn set_flag(&mut self, flag: Arc<AtomicBool>) {
        self.flag = flag;
    }

    /// The stop flag is set.
    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::Relaxed)
    }

    /// Whether a wait that began at `wait_start` ends at `now` because of a stop: at once
    /// unless the controller is live, else after [`STOP_GRACE`]; and once one wait ended so,
    /// every later one at once.
    pub fn ends_wait(&mut self, peer: Peer, wait_start: Instant, now: Instant) -> bool {
        if !self.is_set() {
            return false;
        }
        if self.given_up || peer != Peer::Live || now.duration_since(wait_start) >= STOP_GRACE {
            self.given_up = true;
        }
        self.given_up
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

    #[test]
    fn a_gone_controller_that_sends_anything_is_waited_for_normally_again() {
        let t0 = Instant::now();
        let mut w = PeerWait::new(2 * S, 30 * S);
        w.heard();
        assert_eq!(
            w.peer,
            Peer::Live,
            "hearing a live controller changes nothing"
        );
        w.expired(t0);
        w.heard();
        assert!(
            matches!(w.peer, Peer::Lost { .. }),
            "lost: still held on the budget"
        );
        w.expired(t0 + 30 * S);
        w.heard();
        assert_eq!(w.peer, Peer::Heard);
        assert_eq!(w.deadline(t0 + 50 * S), Some(t0 + 52 * S), "a normal wait");
        // Its wait runs out: gone again at once, no second reconnect budget.
        w.expired(t0 + 52 * S);
        assert_eq!((w.peer, w.wait_timeouts), (Peer::Gone, 2));
        assert_eq!(w.deadline(t0 + 53 * S), None);
        // It speaks again, and then answers: taken back.
        w.heard();
        assert!(w.answered());
        assert_eq!((w.peer, w.taken_back), (Peer::Live, 1));
    }

    #[test]
    fn only_a_controller_that_is_not_live_makes_the_wait_sleep_between_polls() {
        let t0 = Instant::now();
        let mut w = PeerWait::new(2 * S, 30 * S);
        assert_eq!(w.poll_pause(), None, "live: answer latency first");
        w.expired(t0);
        assert_eq!(w.poll_pause(), Some(NOT_LIVE_POLL_PAUSE), "lost");
        w.expired(t0 + 30 * S);
        assert_eq!(w.poll_pause(), Some(NOT_LIVE_POLL_PAUSE), "gone");
        w.heard();
        assert_eq!(w.poll_pause(), Some(NOT_LIVE_POLL_PAUSE), "heard");
        w.answered();
        assert_eq!(w.poll_pause(), None, "back");
    }

    #[test]
    fn a_stop_ends_a_silent_wait_after_the_grace_and_every_wait_after_it_at_once() {
        let t0 = Instant::now();
        let mut stop = StopWait::default();
        let flag = Arc::new(AtomicBool::new(false));
        stop.set_flag(Arc::clone(&flag));
        assert!(
            !stop.ends_wait(Peer::Live, t0, t0 + 100 * S),
            "no stop: the rule decides"
        );
        flag.store(true, Ordering::Relaxed);
        assert!(
            !stop.ends_wait(Peer::Live, t0, t0 + STOP_GRACE / 2),
            "a live controller still gets its answer in"
        );
        assert!(stop.ends_wait(Peer::Live, t0, t0 + STOP_GRACE));
        assert!(
            stop.ends_wait(Peer::Live, t0 + S, t0 + S),
            "given up: the next wait ends at once"
        );
    }

    #[test]
    fn a_stop_ends_the_hold_of_a_lost_controller_at_once() {
        let t0 = Instant::now();
        let mut stop = StopWait::default();
        let flag = Arc::new(AtomicBool::new(true));
        stop.set_flag(flag);
        assert!(stop.ends_wait(Peer::Lost { since: t0 }, t0, t0));
        let mut other = StopWait::default();
        other.set_flag(Arc::new(AtomicBool::new(true)));
        assert!(other.ends_wait(Peer::Gone, t0, t0));
        assert!(
            !StopWait::default().is_set(),
            "the default flag is never set"
        );
    }
}
