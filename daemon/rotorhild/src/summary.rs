//! The summary a run prints and writes (`--summary-json`).

use serde::Serialize;

use rotorhil_rt::command_check::Rejections;
use rotorhil_rt::histograms::Percentiles;
use rotorhil_rt::lockstep::ScheduledEvent;
use rotorhil_rt::stats::RunStats;

/// Latency percentiles per metric (ns, or steps for the command age).
#[derive(Debug, Clone, Serialize)]
pub struct Latency {
    pub step_compute_ns: Percentiles,
    pub wake_lateness_ns: Percentiles,
    pub command_latency_ns: Percentiles,
    pub command_age_steps: Percentiles,
    pub transport_send_ns: Percentiles,
    pub controller_response_ns: Percentiles,
}

/// What the transport to an external controller saw.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct TransportSummary {
    pub frames_published: u64,
    pub publish_failures: u64,
    pub commands_received: u64,
    pub wrong_version: u64,
    pub wait_timeouts: u64,
    /// CAN only: error frames received, and frames that were not valid commands.
    pub error_frames: u64,
    pub bad_frames: u64,
}

impl From<rotorhil_iceoryx2::TransportCounters> for TransportSummary {
    fn from(c: rotorhil_iceoryx2::TransportCounters) -> Self {
        TransportSummary {
            frames_published: c.frames_published,
            publish_failures: c.publish_failures,
            commands_received: c.commands_received,
            wrong_version: c.wrong_version,
            wait_timeouts: c.wait_timeouts,
            error_frames: 0,
            bad_frames: 0,
        }
    }
}

impl From<rotorhil_socketcan::CanCounters> for TransportSummary {
    fn from(c: rotorhil_socketcan::CanCounters) -> Self {
        TransportSummary {
            frames_published: c.frames_sent,
            publish_failures: c.send_failures,
            commands_received: c.commands_received,
            wrong_version: c.wrong_version,
            wait_timeouts: c.wait_timeouts,
            error_frames: c.error_frames,
            bad_frames: c.bad_frames,
        }
    }
}

/// Everything a run reports.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub mode: String,
    pub controller: String,
    /// Present with an external controller.
    pub transport: Option<TransportSummary>,
    pub plant: String,
    pub speed_rpm: f64,
    pub step_ns: u64,
    pub steps: u64,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub realtime_factor: f64,
    pub missed_deadlines: u64,
    pub late_commands: u64,
    /// Steps that applied the rig's missing-command action instead of holding.
    pub safe_action_steps: u64,
    pub rejected_commands: Rejections,
    /// Control-API lines refused (bad JSON, unknown command, out-of-range value).
    pub rejected_control_lines: u64,
    pub touchdown_contacts: u64,
    pub sensors: RunStats,
    pub peak_coil_current_a: f64,
    pub latency: Latency,
    pub sensor_digest: String,
    pub events: Vec<ScheduledEvent>,
    pub warnings: Vec<String>,
    /// With `--record`: steps written and lost, messages, file size.
    pub recording: Option<rotorhil_record::RecordingOutcome>,
    /// Peak resident memory of the daemon (VmHWM), bytes; 0 where /proc is not available.
    pub peak_rss_bytes: u64,
}

/// Peak resident set size of this process, from `/proc/self/status` (`VmHWM`, in kB).
pub fn peak_rss_bytes() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmHWM:"))
                .and_then(|l| l.split_whitespace().nth(1))
                .and_then(|kb| kb.parse::<u64>().ok())
        })
        .map_or(0, |kb| kb * 1024)
}
