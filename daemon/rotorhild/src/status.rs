//! The live status line, printed by its own thread from snapshots the loop sends it, so the
//! loop itself never prints.

use std::io::Write;

use crossbeam_channel::Receiver;
use rotorhil_rt::histogram_log::IntervalLatency;
use rotorhil_rt::realtime::Status;

/// Prints one line per snapshot, overwriting itself, until the channel closes.
pub fn print_status(rx: Receiver<Status>, latency: Receiver<IntervalLatency>, step_ns: u64) {
    let mut last_latency: Option<IntervalLatency> = None;
    let mut window: Vec<(f64, f64)> = Vec::with_capacity(64);
    let mut out = std::io::stderr();
    for s in rx {
        while let Ok(l) = latency.try_recv() {
            last_latency = Some(l);
        }
        let lat = last_latency.map_or_else(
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
        let amb = r.amb_x.value_m.hypot(r.amb_y.value_m);
        let disk = r.disk_x.value_m.hypot(r.disk_y.value_m);
        if window.len() == 64 {
            window.remove(0);
        }
        window.push((amb, disk));
        let amb_max = window.iter().map(|w| w.0).fold(0.0, f64::max);
        let disk_max = window.iter().map(|w| w.1).fold(0.0, f64::max);
        let sim_s = (r.step * step_ns) as f64 * 1e-9;
        let wall_s = s.wall_ns as f64 * 1e-9;
        let _ = write!(
            out,
            "\rsim {sim_s:9.2} s  wall {wall_s:9.2} s  speed {:7.0} rpm  AMB |r| {:7.2} µm  disk |r| {:7.2} µm  coil {:6.3}/{:6.3} A  {lat}  misses {}   ",
            r.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
            amb_max * 1e6,
            disk_max * 1e6,
            r.coil_current_x_a,
            r.coil_current_y_a,
            s.missed_deadlines
        );
        let _ = out.flush();
    }
    let _ = writeln!(out);
}
