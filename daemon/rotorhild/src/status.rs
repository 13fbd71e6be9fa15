//! The live status line, printed by its own thread from snapshots the loop sends it, so the
//! loop itself never prints.
//!
//! "AMB |r|" and "disk |r|" are the largest radius over the last status interval (0.25 s of
//! simulated time), which the loop tracks step by step: the orbit as it is now, not a
//! maximum that keeps the lift-off transient on screen for many seconds.

use std::io::Write;

use crossbeam_channel::Receiver;
use rotorhil_rt::histogram_log::IntervalLatency;
use rotorhil_rt::realtime::Status;

/// Prints one line per snapshot, overwriting itself, until the channel closes.
pub fn print_status(rx: Receiver<Status>, latency: Receiver<IntervalLatency>, step_ns: u64) {
    let mut last_latency: Option<IntervalLatency> = None;
    let mut out = std::io::stderr();
    for s in rx {
        while let Ok(l) = latency.try_recv() {
            last_latency = Some(l);
        }
        let _ = write!(
            out,
            "\r{}   ",
            status_line(&s, last_latency.as_ref(), step_ns)
        );
        let _ = out.flush();
    }
    let _ = writeln!(out);
}

/// One status line (without the carriage return).
pub fn status_line(s: &Status, latency: Option<&IntervalLatency>, step_ns: u64) -> String {
    let lat = latency.map_or_else(
        || "latency -".to_owned(),
        |l| {
            format!(
                "wake p50/p99 {:.1}/{:.1} µs  step p50/p99 {:.1}/{:.1} µs",
                l.wake_lateness_ns.p50 as f64 / 1e3,
                l.wake_lateness_ns.p99 as f64 / 1e3,
                l.step_compute_ns.p50 as f64 / 1e3,
                l.step_compute_ns.p99 as f64 / 1e3
            )
        },
    );
    let r = &s.readings;
    let (amb_max, disk_max) = s.window_max_m;
    let sim_s = (r.step * step_ns) as f64 * 1e-9;
    let wall_s = s.wall_ns as f64 * 1e-9;
    format!(
        "sim {sim_s:9.2} s  wall {wall_s:9.2} s  speed {:7.0} rpm  AMB |r| {:7.2} µm  disk |r| {:7.2} µm  coil {:6.3}/{:6.3} A  {lat}  misses {}",
        r.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
        amb_max * 1e6,
        disk_max * 1e6,
        r.coil_current_x_a,
        r.coil_current_y_a,
        s.missed_deadlines
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_amb_radius_is_the_snapshot_window_not_the_run() {
        let s = Status {
            readings: Default::default(),
            missed_deadlines: 0,
            wall_ns: 0,
            window_max_m: (12.5e-6, 3.0e-6),
        };
        let line = status_line(&s, None, 50_000);
        assert!(line.contains("AMB |r|   12.50 µm"), "{line}");
        assert!(line.contains("disk |r|    3.00 µm"), "{line}");
    }
}
