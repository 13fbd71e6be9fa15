//! SIGTERM, SIGHUP and SIGINT end a run the way the end of `--duration` does: the loop stops
//! at the next step boundary it checks, the final frame goes out, every output is finished
//! and the summary printed and written, and the exit code is 0. systemd stops a service with
//! SIGTERM, a closed terminal sends SIGHUP, Ctrl-C sends SIGINT: none of them may cost the run.
//!
//! The handlers only record the signal (async-signal-safe, via `signal-hook`'s iterator); one
//! thread of ours reads them in order and sets the stop flag. A second signal while
//! the first is being handled (finishing a large recording can take a while) exits at once
//! with the shell's code for that signal, 128 + number (130 for SIGINT, 143 for SIGTERM, 129
//! for SIGHUP), for an operator who really wants it gone; the outputs are then incomplete.

use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::Arc;

use anyhow::Context;
use signal_hook::consts::{SIGHUP, SIGINT, SIGTERM};
use signal_hook::iterator::Signals;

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
        let mut incoming =
            Signals::new([SIGTERM, SIGHUP, SIGINT]).context("installing the signal handlers")?;
        let (stop_w, signal_w) = (Arc::clone(&stop), Arc::clone(&signal));
        std::thread::Builder::new()
            .name("rotorhil-signals".into())
            .spawn(move || {
                // One thread takes the signals one after another, so "the second" is well
                // defined. The handlers signal-hook installs have an empty sa_mask: a SIGINT
                // sent right after a SIGTERM could run nested inside the SIGTERM handler (or on
                // another thread) before that one stored the stop flag, so a flag-checking
                // handler let both pass as the first and the run ended with 0 (seen in CI).
                let mut first = true;
                for sig in incoming.forever() {
                    if !first {
                        signal_hook::low_level::exit(128 + sig);
                    }
                    first = false;
                    signal_w.store(sig as usize, Ordering::SeqCst);
                    stop_w.store(true, Ordering::SeqCst);
                }
            })
            .context("starting the signal thread")?;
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
