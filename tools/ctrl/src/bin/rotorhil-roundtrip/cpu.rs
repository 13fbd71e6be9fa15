//! CPU time of this process and of its reaped children (user + system), from getrusage(2) (through
//! libc: nix's `resource` feature would rebuild the workspace's nix for one call): the CPU use
//! per side that the wait modes trade against latency.

use std::process::{Child, ExitStatus};
use std::time::{Duration, Instant};

fn duration(t: libc::timeval) -> Duration {
    let us = t.tv_sec as i128 * 1_000_000 + t.tv_usec as i128;
    Duration::from_micros(u64::try_from(us).unwrap_or(0))
}

/// User + system time of `who` (`RUSAGE_SELF` or `RUSAGE_CHILDREN`); zero if the call fails.
#[allow(unsafe_code)]
fn usage(who: libc::c_int) -> Duration {
    let mut u = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes one rusage into the valid, writable buffer it is given, and
    // reads nothing else; the buffer is zeroed, so it is initialised whatever the result.
    let rc = unsafe { libc::getrusage(who, u.as_mut_ptr()) };
    // SAFETY: zero-initialised above (all-zero is a valid rusage) and written by the call.
    let u = unsafe { u.assume_init() };
    if rc != 0 {
        return Duration::ZERO;
    }
    duration(u.ru_utime) + duration(u.ru_stime)
}

/// CPU time this process has used so far.
pub fn own() -> Duration {
    usage(libc::RUSAGE_SELF)
}

/// CPU time of every child reaped so far (the kernel adds a child's usage when it is waited
/// for, so the difference around one `wait` is that child's).
pub fn children() -> Duration {
    usage(libc::RUSAGE_CHILDREN)
}

/// A child process, with what is needed to report its CPU use once it is reaped.
pub struct Timed {
    pub child: Child,
    pub started: Instant,
}

/// What a reaped child used.
#[derive(Debug, Clone, Copy)]
pub struct Used {
    pub status: Option<ExitStatus>,
    /// User + system CPU time.
    pub cpu: Duration,
    /// From spawn to reap.
    pub wall: Duration,
}

impl Used {
    /// CPU time as a percentage of the process's wall time (100 % = one busy core).
    pub fn percent(&self) -> f64 {
        100.0 * self.cpu.as_secs_f64() / self.wall.as_secs_f64().max(1e-9)
    }
}

impl Timed {
    pub fn new(child: Child) -> Self {
        Timed {
            child,
            started: Instant::now(),
        }
    }

    /// Waits for the child (killing it first after `deadline`) and measures its CPU time. Only
    /// one thread reaps children here, so the difference of [`children`] is this child's.
    pub fn reap(mut self, deadline: Instant) -> Used {
        let before = children();
        let status = loop {
            match self.child.try_wait() {
                Ok(Some(s)) => break Some(s),
                Ok(None) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(5));
                }
                _ => {
                    let _ = self.child.kill();
                    let _ = self.child.wait();
                    break None;
                }
            }
        };
        Used {
            status,
            cpu: children().saturating_sub(before),
            wall: self.started.elapsed(),
        }
    }
}
