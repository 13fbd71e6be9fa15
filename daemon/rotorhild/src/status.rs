//! The live status line, printed by its own thread from snapshots the loop sends it, so the
//! loop itself never prints.
//!
//! Each measurement plane's "|r|" (`amb`, `disk` on the RK-4 rig: the radial channels of a
//! station, see `rotorhil_rt::sensor_planes`) is the largest radius over the last status
//! interval (0.25 s of simulated time), which the loop tracks step by step: the orbit as it is now, not a
//! maximum that keeps the lift-off transient on screen for many seconds.

use std::io::Write;

use crossbeam_channel::Receiver;
use rotorhil_protocol::v2::Manifest;
use rotorhil_rt::histogram_log::IntervalLatency;
use rotorhil_rt::realtime::Status;
use rotorhil_rt::sensor_planes::Planes;

/// Prints one line per snapshot, overwriting itself, until the channel closes.
pub fn print_status(
    rx: Receiver<Status>,
    latency: Receiver<IntervalLatency>,
    step_ns: u64,
    manifest: &Manifest,
) {
    let planes = Planes::new(manifest);
    let mut last_latency: Option<IntervalLatency> = None;
    let mut out = std::io::stderr();
    for s in rx {
        while let Ok(l) = latency.try_recv() {
            last_latency = Some(l);
        }
        let _ = write!(
            out,
            "\r{}   ",
            status_line(&s, &planes, last_latency.as_ref(), step_ns)
        );
        let _ = out.flush();
    }
    let _ = writeln!(out);
}

/// One status line (without the carriage return): each measurement plane's |r| by its
/// label, and every axis's current.
pub fn status_line(
    s: &Status,
    planes: &Planes,
    latency: Option<&IntervalLatency>,
    step_ns: u64,
) -> String {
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
    let f = &s.frame;
    let sim_s = (f.step * step_ns) as f64 * 1e-9;
    let wall_s = s.wall_ns as f64 * 1e-9;
    let radii: String = (0..planes.count())
        .map(|j| {
            format!(
                "{} |r| {:7.2} µm  ",
                planes.label(j),
                s.window_max_m[j] * 1e6
            )
        })
        .collect();
    let coils: Vec<String> = f.currents_a().iter().map(|i| format!("{i:6.3}")).collect();
    format!(
        "sim {sim_s:9.2} s  wall {wall_s:9.2} s  speed {:7.0} rpm  {radii}coil {} A  {lat}  misses {}",
        f.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
        coils.join("/"),
        s.missed_deadlines
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_amb_radius_is_the_snapshot_window_not_the_run() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let planes = Planes::new(&rotorhil_plant::manifest::manifest(&rig));
        let mut window_max_m = [0.0; rotorhil_protocol::v2::MAX_SENSORS];
        window_max_m[..2].copy_from_slice(&[12.5e-6, 3.0e-6]);
        let s = Status {
            frame: rotorhil_protocol::v2::SensorFrame {
                axis_count: 2,
                coil_current_a: [0.25, -0.5, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                ..Default::default()
            },
            missed_deadlines: 0,
            wall_ns: 0,
            window_max_m,
        };
        let line = status_line(&s, &planes, None, 50_000);
        assert!(line.contains("amb |r|   12.50 µm"), "{line}");
        assert!(line.contains("disk |r|    3.00 µm"), "{line}");
        assert!(line.contains("coil  0.250/-0.500 A"), "{line}");
    }
}
