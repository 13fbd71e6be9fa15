//! How long a lockstep step waits for the controller, and when a controller that missed a wait
//! is taken back: the one rule of every transport, in [`rotorhil_rt::peer_wait`] (shared with
//! the iceoryx2 transport, issue 9, items 13 and 14).
//!
//! In short: a wait past `--wait-timeout-s` makes one step late and the controller *lost*; the
//! next step is then held (its frame re-offered every [`crate::REOFFER_AFTER`]) until the first
//! fresh answer takes the controller back, or for up to `--connect-timeout-s` from the loss;
//! past that it is *gone* and the run steps on without waiting until it sends anything again.

pub use rotorhil_rt::peer_wait::{Peer, PeerWait, StopWait, NOT_LIVE_POLL_PAUSE, STOP_GRACE};

/// Between two polls of a lockstep wait: yield while the controller is live (the answer
/// latency of a live controller stays as it was), sleep [`NOT_LIVE_POLL_PAUSE`] while it is
/// not (a hold may last the whole reconnect budget and must not burn a core).
pub fn pause_between_polls(wait: &PeerWait) {
    match wait.poll_pause() {
        // Spin politely: a blocking read would need the socket switched per call.
        None => std::thread::yield_now(),
        Some(pause) => std::thread::sleep(pause),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_lost_controller_is_polled_with_sleeps_and_counted_when_taken_back() {
        let mut w = PeerWait::new(Duration::from_secs(1), Duration::from_secs(2));
        assert_eq!(w.poll_pause(), None, "live: yield, no sleep");
        w.expired(Instant::now());
        assert_eq!(w.poll_pause(), Some(NOT_LIVE_POLL_PAUSE));
        // Bounded: the pause is short against the 100 ms re-offer period and the budget.
        assert!(NOT_LIVE_POLL_PAUSE <= Duration::from_millis(1));
        assert!(NOT_LIVE_POLL_PAUSE >= Duration::from_micros(100));
        assert!(w.answered());
        assert_eq!((w.taken_back, w.wait_timeouts), (1, 1));
    }
}
