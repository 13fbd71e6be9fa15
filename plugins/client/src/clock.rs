//! The client's clock: `CLOCK_MONOTONIC` in ns, the clock the daemon stamps its frames with
//! and reads a command's `send_monotonic_ns` against (so both ends must read the same clock;
//! the daemon's copy is `rotorhil_rt::realtime::now_ns`). The one clock of the client side.

/// Monotonic time in ns (`CLOCK_MONOTONIC`); 0 if the clock cannot be read.
pub fn now_ns() -> u64 {
    let mut t = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `t` is a valid, writable timespec; clock_gettime writes only into it.
    #[allow(unsafe_code)]
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut t) };
    if rc != 0 {
        return 0;
    }
    (t.tv_sec as u64)
        .saturating_mul(1_000_000_000)
        .saturating_add(t.tv_nsec as u64)
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_clock_reads_and_never_goes_back() {
        let a = super::now_ns();
        std::thread::sleep(std::time::Duration::from_millis(5));
        let b = super::now_ns();
        assert!(a > 0, "CLOCK_MONOTONIC read as 0");
        assert!(
            b - a >= 5_000_000,
            "{a} then {b}: a 5 ms sleep took {} ns",
            b - a
        );
    }
}
