//! How long a lockstep step waits for the controller, and when a controller that missed a wait
//! is taken back: the one rule of every transport, in [`rotorhil_rt::peer_wait`] (shared with
//! the iceoryx2 transport, issue 9, items 13 and 14).
//!
//! In short: a wait past `--wait-timeout-s` makes one step late and the controller *lost*; the
//! next step is then held (its frame re-offered every [`crate::REOFFER_AFTER`]) until the first
//! fresh answer takes the controller back, or for up to `--connect-timeout-s` from the loss;
//! past that it is *gone* and the run steps on without waiting until it sends anything again.

pub use rotorhil_rt::peer_wait::{Peer, PeerWait, StopWait, NOT_LIVE_POLL_PAUSE, STOP_GRACE};

use std::time::Duration;

use rotorhil_protocol::WaitMode;
use socketcan::{CanAnyFrame, CanFdSocket};

pub use crate::read_blocking;

/// The longest one blocking read of a wait: the wait wakes this often to check its deadline,
/// the stop flag and the re-offer period (poll(2)'s timeout is in whole ms).
pub const BLOCK_SLICE: Duration = Duration::from_millis(1);

/// What a wait does between two reads of its non-blocking socket.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pause {
    /// Yield and read again (spinning, politely: each read is a system call anyway, and on
    /// one CPU the peer gets to run).
    Spin,
    /// Block in `poll(2)` on the socket for a frame, up to this long.
    Block(Duration),
    /// Sleep this long: a controller that is not live is never spun for.
    Sleep(Duration),
}

/// Between two polls of a lockstep wait that has gone on for `waited_ns`: spin while the
/// controller is live and `mode` still spins, block on the socket past the spin budget,
/// sleep [`NOT_LIVE_POLL_PAUSE`] while the controller is not live (a hold may last the whole
/// reconnect budget and must not burn a core).
pub fn pause(wait: &PeerWait, mode: WaitMode, waited_ns: u64) -> Pause {
    match wait.poll_pause() {
        None if mode.spins_at(waited_ns) => Pause::Spin,
        None => Pause::Block(BLOCK_SLICE),
        Some(p) => Pause::Sleep(p),
    }
}

/// Does `p` on `socket`. A blocking pause returns as soon as a frame is there, with that
/// frame (read, so the caller handles it before reading on); the others return none.
pub fn take(p: Pause, socket: &CanFdSocket) -> Option<CanAnyFrame> {
    match p {
        Pause::Spin => {
            std::thread::yield_now();
            None
        }
        Pause::Sleep(d) => {
            std::thread::sleep(d);
            None
        }
        Pause::Block(d) => read_blocking(socket, d),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::{Duration, Instant};

    #[test]
    fn a_lost_controller_is_polled_with_sleeps_and_counted_when_taken_back() {
        let mut w = PeerWait::new(Duration::from_secs(1), Duration::from_secs(2));
        assert_eq!(pause(&w, WaitMode::Spin, 0), Pause::Spin, "live: spin");
        w.expired(Instant::now());
        for mode in [WaitMode::Spin, WaitMode::Block, WaitMode::DEFAULT] {
            assert_eq!(
                pause(&w, mode, 0),
                Pause::Sleep(NOT_LIVE_POLL_PAUSE),
                "{mode}"
            );
        }
        // Bounded: the pause is short against the 100 ms re-offer period and the budget.
        assert!(NOT_LIVE_POLL_PAUSE <= Duration::from_millis(1));
        assert!(NOT_LIVE_POLL_PAUSE >= Duration::from_micros(100));
        assert!(w.answered());
        assert_eq!((w.taken_back, w.wait_timeouts), (1, 1));
    }

    #[test]
    fn a_hybrid_wait_for_a_live_controller_spins_its_budget_then_blocks_on_the_socket() {
        let w = PeerWait::new(Duration::from_secs(1), Duration::from_secs(2));
        let h = WaitMode::Hybrid { spin_ns: 50_000 };
        assert_eq!(pause(&w, h, 49_999), Pause::Spin);
        assert_eq!(pause(&w, h, 50_000), Pause::Block(BLOCK_SLICE));
        assert_eq!(pause(&w, WaitMode::Block, 0), Pause::Block(BLOCK_SLICE));
        assert_eq!(pause(&w, WaitMode::Spin, u64::MAX), Pause::Spin);
    }
}
