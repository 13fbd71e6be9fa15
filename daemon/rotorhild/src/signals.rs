//! SIGTERM, SIGHUP and SIGINT end a run the way the end of `--duration` does: the loop stops
//! at the next step boundary it checks, the final frame goes out, every output is finished
//! and the summary printed and written, and the exit code is 0. systemd stops a service with
//! SIGTERM, a closed terminal sends SIGHUP, Ctrl-C sends SIGINT: none of them may cost the run.
//!
//! The handlers only set flags (async-signal-safe, via `signal-hook`). A second signal while
//! the first is being handled (finishing a large recording can take a while) exits at once
//! with the shell's code for that signal, 128 + number (130 for SIGINT, 143 for SIGTERM, 129
//! for SIGHUP), for an operator who really wants it gone; the outputs are then incomplete.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use anyhow::Context;
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};

/// The stop flag the loop polls, and which signal set it.
pub struct StopSignals {
    pub stop: Arc<AtomicBool>,
    signal: Arc<AtomicUsize>,
}

impl StopSignals {
    /// Installs the handlers (once per process, before anything the run must finish).
    pub fn install() -> anyhow::Result<Self> {
        let stop = Arc::new(AtomicBool::new(false));
        let signal = Arc::new(AtomicUsize::new(0));
        for sig in [SIGTERM, SIGHUP, SIGINT] {
            // Registered first, so it sees the flag as the previous signal left it: only a
            // second signal finds it set and exits.
            signal_hook::flag::register_conditional_shutdown(sig, 128 + sig, Arc::clone(&stop))
                .context("installing the signal handlers")?;
            signal_hook::flag::register_usize(sig, Arc::clone(&signal), sig as usize)
                .context("installing the signal handlers")?;
            signal_hook::flag::register(sig, Arc::clone(&stop))
                .context("installing the signal handlers")?;
        }
        Ok(StopSignals { stop, signal })
    }

    /// True once a stop signal arrived.
    pub fn stopped(&self) -> bool {
        self.stop.load(Ordering::Relaxed)
    }

    /// The signal that ended the run (`SIGTERM`, …), if one did.
    pub fn name(&self) -> Option<&'static str> {
        match self.signal.load(Ordering::Relaxed) as i32 {
            0 => None,
            SIGTERM => Some("SIGTERM"),
            SIGHUP => Some("SIGHUP"),
            SIGINT => Some("SIGINT"),
            _ => Some("a signal"),
        }
    }
}
