//! The terminal summary: what an operator reads when the run ends, so everything that says
//! the run did not go as configured (late or refused commands, safe-action steps, wait
//! timeouts, touchdowns, lost outputs) is on it, not only in the JSON.

use std::io::Write;

use crate::summary::Summary;

/// Prints the summary on stdout (errors writing it are ignored: stdout may be closed).
pub fn print_summary(s: &Summary) {
    let mut out = Vec::new();
    let _ = write_summary(&mut out, s);
    let _ = std::io::stdout().write_all(&out);
    let _ = std::io::stdout().flush();
}

/// The real-time factor with three significant digits, so a slow run reads `0.0312x`, not
/// `0.0x`.
fn realtime_factor(f: f64) -> String {
    if f >= 100.0 || f == 0.0 || !f.is_finite() {
        format!("{f:.0}x")
    } else {
        let decimals = (2 - f.log10().floor() as i32).max(0) as usize;
        format!("{f:.decimals$}x")
    }
}

/// The summary's lines.
pub fn write_summary(out: &mut impl Write, s: &Summary) -> std::io::Result<()> {
    writeln!(out, "rotorhild: {} steps ({:.3} s simulated) in {:.3} s wall: {} real time, mode {}, controller {}", s.steps, s.sim_time_s, s.wall_time_s, realtime_factor(s.realtime_factor), s.mode, s.controller)?;
    if let Some(sig) = &s.stopped_by_signal {
        writeln!(out, "  stopped by {sig}")?;
    }
    if let Some(f) = &s.plant_fault {
        writeln!(out, "  PLANT FAULT at step {}: {}", f.step, f.detail)?;
    }
    writeln!(out, "  plant: {}", s.plant)?;
    writeln!(
        out,
        "  max |value| {}; peak coil current {:.3} A; touchdown contacts {}",
        s.sensors
            .channels
            .iter()
            .map(|(name, c)| format!("{name} {:.3} µm", c.max_abs_m * 1e6))
            .collect::<Vec<_>>()
            .join(", "),
        s.peak_coil_current_a,
        s.touchdown_contacts
    )?;
    let p = &s.latency.step_compute_ns;
    writeln!(
        out,
        "  step compute p50 {} ns p99 {} ns max {} ns",
        p.p50, p.p99, p.max
    )?;
    if s.mode == "realtime" {
        let w = &s.latency.wake_lateness_ns;
        writeln!(
            out,
            "  wake lateness p50 {} ns p99 {} ns max {} ns; missed deadlines {}",
            w.p50, w.p99, w.max, s.missed_deadlines
        )?;
    }
    writeln!(
        out,
        "  late commands {}; safe-action steps {}; wait timeouts {}",
        s.late_commands,
        s.safe_action_steps,
        s.transport.map_or(0, |t| t.wait_timeouts)
    )?;
    if let Some(t) = &s.transport {
        writeln!(
            out,
            "  transport: {} frames published ({} failed), {} commands received, {} wrong version, {} error frames, {} bad frames",
            t.frames_published,
            t.publish_failures,
            t.commands_received,
            t.wrong_version,
            t.error_frames,
            t.bad_frames
        )?;
        if t.v1_refusals + t.v1_commands > 0 {
            writeln!(
                out,
                "  protocol version 1 clients refused: {} refusal frames sent, {} version-1 commands",
                t.v1_refusals, t.v1_commands
            )?;
        }
    }
    writeln!(
        out,
        "  peak resident memory {:.1} MB",
        s.peak_rss_bytes as f64 / 1e6
    )?;
    if let Some(r) = &s.recording {
        writeln!(
            out,
            "  recording: {} steps ({} lost, {} batches lost), {} messages, {:.1} MB ({:.2} MB per simulated second)",
            r.steps_recorded,
            r.steps_lost,
            r.batches_lost,
            r.messages,
            r.bytes as f64 / 1e6,
            if s.sim_time_s > 0.0 { r.bytes as f64 / 1e6 / s.sim_time_s } else { 0.0 }
        )?;
        if let Some(e) = &r.error {
            writeln!(out, "  recording FAILED: {e}")?;
        }
    }
    if let Some(l) = &s.live {
        writeln!(
            out,
            "  live view ws://{}: {} of {} steps sent at {} Hz ({} dropped), {} events, up to {} viewer(s)",
            l.addr, l.steps_sent, l.steps_offered, l.rate_hz, l.steps_dropped, l.events_sent, l.max_clients
        )?;
        if l.control {
            writeln!(
                out,
                "  live control: {} viewer request(s), {} refused as busy",
                l.viewer_requests, l.viewer_busy
            )?;
        }
    }
    if let Some(h) = &s.histograms {
        writeln!(
            out,
            "  histograms: {} intervals written to {} ({} lost)",
            h.intervals_written, h.dir, h.intervals_lost
        )?;
        if let Some(e) = &h.error {
            writeln!(out, "  histograms FAILED: {e}")?;
        }
    }
    let f = &s.faults;
    if f.applied + f.cleared + f.refused > 0 {
        writeln!(
            out,
            "  faults: {} applied, {} cleared, {} refused; link: {} frames dropped, {} commands dropped, {} frames duplicated, {} steps frozen",
            f.applied,
            f.cleared,
            f.refused,
            f.dropped_frames,
            f.dropped_commands,
            f.duplicated_frames,
            f.frozen_steps
        )?;
    }
    let r = &s.rejected_commands;
    writeln!(
        out,
        "  rejected commands {} (not finite {}, out of range {}, future step {}, stale step {}, duplicate step {}, protocol version {}, axis count {}); sensor_digest {}",
        r.total,
        r.checks.not_finite,
        r.checks.out_of_range,
        r.checks.future_step,
        r.checks.stale_step,
        r.checks.duplicate_step,
        r.protocol_version,
        r.axis_count,
        s.sensor_digest
    )?;
    for w in &s.warnings {
        writeln!(out, "  warning: {w}")?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::realtime_factor;

    #[test]
    fn a_slow_run_keeps_its_real_time_factor_readable() {
        assert_eq!(realtime_factor(0.0312), "0.0312x");
        assert_eq!(realtime_factor(0.5), "0.500x");
        assert_eq!(realtime_factor(6.25), "6.25x");
        assert_eq!(realtime_factor(31.4), "31.4x");
        assert_eq!(realtime_factor(1234.0), "1234x");
    }
}
