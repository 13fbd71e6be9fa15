//! The summary a run prints and writes (`--summary-json`).

use serde::Serialize;

use rotorhil_rt::command_check::Rejections;
use rotorhil_rt::histograms::Percentiles;
use rotorhil_rt::link_faults::FaultCounters;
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
    /// Commands of the transport's own frame type whose `version` is not 2 (on CAN: any frame
    /// from the controller with another version byte, e.g. a version-1 controller's).
    pub wrong_version: u64,
    /// Commands whose `axis_count` is not the manifest's.
    pub wrong_axis_count: u64,
    /// iceoryx2 only: commands of version-1 clients on the version-1 service, each answered
    /// by a refusal frame.
    pub v1_commands: u64,
    /// iceoryx2 only: refusal frames sent to version-1 clients (to their commands, and to each
    /// new version-1 subscriber).
    pub v1_refusals: u64,
    pub wait_timeouts: u64,
    /// iceoryx2 only: failed `sensors-ready` notifications.
    pub notify_failures: u64,
    /// Lost or gone controllers taken back by a fresh answer (both transports).
    pub peer_returns: u64,
    /// Frames re-offered during lockstep waits (both transports).
    pub frames_reoffered: u64,
    /// iceoryx2 only: the most command publishers seen at once.
    pub max_command_publishers: u64,
    /// CAN only: error frames received, and frames that were not valid commands.
    pub error_frames: u64,
    pub bad_frames: u64,
    /// CAN only, of `bad_frames`: commands of the other layout or longer than the layout.
    pub wrong_layout: u64,
    /// CAN only: later answers to a step that had its valid one (CAN has no sender identity:
    /// another node answering shows here); counted in `rejected_commands.duplicate_step`.
    pub duplicate_answers: u64,
    /// CAN only: HELLO frames of the start handshake.
    pub hellos_sent: u64,
    /// CAN only: commands of which only some frames came before a frame of another step
    /// (dropped).
    pub torn_commands: u64,
}

impl From<rotorhil_iceoryx2::TransportCounters> for TransportSummary {
    fn from(c: rotorhil_iceoryx2::TransportCounters) -> Self {
        TransportSummary {
            frames_published: c.frames_published,
            publish_failures: c.publish_failures,
            commands_received: c.commands_received,
            wrong_version: c.wrong_version,
            wrong_axis_count: c.wrong_axis_count,
            v1_commands: c.v1_commands,
            v1_refusals: c.v1_refusals,
            wait_timeouts: c.wait_timeouts,
            notify_failures: c.notify_failures,
            peer_returns: c.peer_returns,
            frames_reoffered: c.frames_reoffered,
            max_command_publishers: c.max_command_publishers,
            error_frames: 0,
            bad_frames: 0,
            wrong_layout: 0,
            duplicate_answers: 0,
            hellos_sent: 0,
            torn_commands: 0,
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
            wrong_axis_count: c.wrong_axis_count,
            v1_commands: 0,
            v1_refusals: 0,
            wait_timeouts: c.wait_timeouts,
            notify_failures: 0,
            peer_returns: c.taken_back,
            frames_reoffered: c.reoffers,
            max_command_publishers: 0,
            error_frames: c.error_frames,
            bad_frames: c.bad_frames,
            wrong_layout: c.wrong_layout,
            duplicate_answers: c.duplicate_answers,
            hellos_sent: c.hellos_sent,
            torn_commands: c.torn,
        }
    }
}

/// Commands the loop refused: the command checks' counts, and what the transport refused
/// before the checks (counted there, refused all the same).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct RejectedCommands {
    #[serde(flatten)]
    pub checks: Rejections,
    /// Commands of another protocol version: a wrong `version` field, or a version-1 client's
    /// command on the version-1 service (answered by a refusal, see docs/protocol.md).
    pub protocol_version: u64,
    /// Commands whose `axis_count` is not the manifest's.
    pub axis_count: u64,
    pub total: u64,
}

impl RejectedCommands {
    pub fn new(mut checks: Rejections, transport: Option<&TransportSummary>) -> Self {
        let protocol_version = transport.map_or(0, |t| t.wrong_version + t.v1_commands);
        let axis_count = transport.map_or(0, |t| t.wrong_axis_count);
        // CAN drops duplicate answers before the command checks see them.
        checks.duplicate_step += transport.map_or(0, |t| t.duplicate_answers);
        RejectedCommands {
            checks,
            protocol_version,
            axis_count,
            total: checks.total() + protocol_version + axis_count,
        }
    }
}

/// How the `--histograms` logs fared (the summary's percentiles come from the in-memory
/// totals, so they are complete either way).
#[derive(Debug, Clone, Serialize)]
pub struct HistogramLogs {
    pub dir: String,
    pub intervals_written: u64,
    pub intervals_lost: u64,
    pub error: Option<String>,
}

/// Everything a run reports.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub mode: String,
    /// Real time: the pacing that ran (`spin` or `sleep`, as `--pacing` decided); lockstep: null.
    pub pacing: Option<String>,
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
    pub rejected_commands: RejectedCommands,
    /// Control-API lines refused (bad JSON, unknown command, out-of-range value).
    pub rejected_control_lines: u64,
    pub touchdown_contacts: u64,
    pub sensors: RunStats,
    pub peak_coil_current_a: f64,
    pub latency: Latency,
    pub sensor_digest: String,
    pub events: Vec<ScheduledEvent>,
    /// Fault events applied, cleared and refused (by the loop, or as control-API requests),
    /// and what the link faults did (frames and commands dropped, frames duplicated, steps
    /// frozen).
    pub faults: FaultCounters,
    pub warnings: Vec<String>,
    /// The signal that ended the run (`SIGTERM`, `SIGHUP`, `SIGINT`), if one did.
    pub stopped_by_signal: Option<String>,
    /// With `--record` (never null then): steps written and lost, messages, file size, and the
    /// error if writing failed.
    pub recording: Option<rotorhil_record::RecordingOutcome>,
    /// With `--histograms`: intervals written and lost, and the error if writing failed.
    pub histograms: Option<HistogramLogs>,
    /// Peak resident memory of the daemon (VmHWM), bytes; 0 where /proc is not available.
    pub peak_rss_bytes: u64,
    /// The plant state became non-finite at this step and the run stopped (exit code 3).
    pub plant_fault: Option<rotorhil_rt::lockstep::PlantFault>,
    /// With `--live`: the decimated steps offered to the live view, sent, and dropped.
    pub live: Option<rotorhil_live::LiveOutcome>,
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

impl Summary {
    /// Warnings a reader of the summary must not miss: anything that means the run did not go
    /// as configured (commands missing or refused, the rotor touching down, an output lost).
    pub fn derived_warnings(&self) -> Vec<String> {
        let mut w = Vec::new();
        if self.safe_action_steps > 0 {
            w.push(format!(
                "{} steps applied the safe action (zero current) because commands were missing",
                self.safe_action_steps
            ));
        }
        if self.touchdown_contacts > 0 {
            w.push(format!(
                "{} touchdown contacts: the rotor touched its retainer bearings",
                self.touchdown_contacts
            ));
        }
        if self.faults.refused > 0 {
            w.push(format!(
                "{} fault requests were refused (see the control replies, or faults.refused)",
                self.faults.refused
            ));
        }
        if self.late_commands > 0 {
            w.push(format!(
                "{} of {} steps had no fresh command in time (late)",
                self.late_commands, self.steps
            ));
        }
        if let Some(t) = &self.transport {
            if t.wait_timeouts > 0 {
                w.push(format!(
                    "{} lockstep waits for the controller timed out",
                    t.wait_timeouts
                ));
            }
            if t.max_command_publishers > 1 {
                w.push(format!(
                    "{} processes published commands at once: only the first valid answer of each step was applied (see docs/protocol.md)",
                    t.max_command_publishers
                ));
            }
            if t.notify_failures > 0 {
                w.push(format!(
                    "{} sensors-ready notifications failed: a blocking controller may have woken late",
                    t.notify_failures
                ));
            }
        }
        if self.rejected_commands.total > 0 {
            w.push(format!(
                "{} commands were rejected (see rejected_commands)",
                self.rejected_commands.total
            ));
        }
        if let Some(r) = &self.recording {
            if let Some(e) = &r.error {
                w.push(format!(
                    "the recording failed: {e}; {} steps ({} batches) lost",
                    r.steps_lost, r.batches_lost
                ));
            } else if r.steps_lost > 0 {
                w.push(format!(
                    "the recording lost {} of {} steps (the writer fell behind)",
                    r.steps_lost,
                    r.steps_lost + r.steps_recorded
                ));
            }
        }
        if let Some(h) = &self.histograms {
            if let Some(e) = &h.error {
                w.push(format!(
                    "the histogram logs failed: {e}; {} intervals not written",
                    h.intervals_lost
                ));
            }
        }
        w
    }

    /// True when an output the run was asked for could not be written whole.
    pub fn output_failed(&self) -> bool {
        self.recording.as_ref().is_some_and(|r| r.error.is_some())
            || self.histograms.as_ref().is_some_and(|h| h.error.is_some())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrong_versions_and_axis_counts_count_as_rejected_commands() {
        let checks = Rejections {
            not_finite: 1,
            out_of_range: 1,
            future_step: 1,
            stale_step: 1,
            duplicate_step: 0,
        };
        let t = TransportSummary {
            frames_published: 10,
            publish_failures: 0,
            commands_received: 10,
            wrong_version: 2,
            wrong_axis_count: 5,
            v1_commands: 7,
            v1_refusals: 8,
            wait_timeouts: 0,
            error_frames: 0,
            bad_frames: 0,
            notify_failures: 0,
            peer_returns: 0,
            frames_reoffered: 0,
            max_command_publishers: 0,
            wrong_layout: 0,
            duplicate_answers: 3,
            hellos_sent: 0,
            torn_commands: 0,
        };
        let r = RejectedCommands::new(checks, Some(&t));
        // 4 checks + 2 wrong versions + 7 version-1 commands + 5 wrong axis counts + 3
        // duplicates CAN dropped before the checks.
        assert_eq!((r.protocol_version, r.axis_count, r.total), (9, 5, 21));
        assert_eq!(RejectedCommands::new(checks, None).total, 4);
        let json = serde_json::to_value(r).expect("json");
        assert_eq!(json["stale_step"], 1);
        assert_eq!(json["duplicate_step"], 3);
        assert_eq!(json["protocol_version"], 9);
        assert_eq!(json["axis_count"], 5);
    }
}
