//! The control API: JSON lines on a Unix socket (mode 0600), served off the real-time thread.
//!
//! A request that changes the run (`set_speed`, `set_unbalance`, `amb`, `inject`) is checked
//! against the rig's limits, handed to the loop over a bounded channel, applied at the next step
//! boundary, and answered with that step, which is also logged in the run's events so the run
//! can be replayed. `stats` answers with the newest snapshot the loop published. A bad line is
//! answered with its error and counted; it never reaches the loop.
//!
//! ```text
//! {"cmd":"set_speed","speed_rpm":3000,"accel_rpm_per_s":500}
//! {"cmd":"set_unbalance","magnitude_kg_m":2.3e-5,"phase_deg":0}
//! {"cmd":"amb","enabled":false}
//! {"cmd":"inject","axis":"x","amplitude_a":0.05,"frequency_hz":120}
//! {"cmd":"stats"}
//! ```
//!
//! - [`request`]: the request shapes and the range of every number;
//! - [`server`]: concurrent, bounded, time-limited clients that never hold up the daemon, and
//!   [`ControlHandle`], the same path for requests that do not come over the socket (the live
//!   view's `--live-control`); every answered change request is logged with its source
//!   (`tracing`, and [`RequestRecord`]s for the live view's events channel);
//! - [`socket_path`]: the per-instance default path and a claim that never removes a file that
//!   is not a dead socket of ours.

pub mod line_reader;
pub mod request;
pub mod server;
pub mod socket_path;

pub use line_reader::MAX_LINE_BYTES;
pub use request::{parse_request, EventLimits, Limits, Request, MAX_INJECTION_A};
pub use server::{ControlHandle, ControlServer, RequestRecord, MAX_CLIENTS};

use crossbeam_channel::{Receiver, Sender, TrySendError};
use rotorhil_plant::plant::PlantState;
use rotorhil_protocol::v2::{name_str, Manifest, SensorFrame};
use rotorhil_protocol::{STATUS_AMB_ENABLED, STATUS_IN_CONTACT};

use crate::lockstep::{Event, Stepper};

/// The newest state of the run, for `stats`: the step's frame and the loop's counters. The
/// server names the frame's channels by the run's manifest ([`Snapshot::to_json`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Snapshot {
    pub frame: SensorFrame,
    pub touchdown_contacts: u64,
    pub missed_deadlines: u64,
    pub rejected_commands: u64,
}

impl Snapshot {
    pub fn new(
        frame: &SensorFrame,
        state: &PlantState,
        missed_deadlines: u64,
        rejected_commands: u64,
    ) -> Self {
        Snapshot {
            frame: *frame,
            touchdown_contacts: state.touchdown_contacts,
            missed_deadlines,
            rejected_commands,
        }
    }

    /// The `stats` answer: step, time, speed, status, every sensor channel (m) and current
    /// axis (A) by its manifest name, the manifest id, and the counters.
    pub fn to_json(&self, manifest: &Manifest) -> serde_json::Value {
        let f = &self.frame;
        let sensors: serde_json::Map<String, serde_json::Value> = manifest
            .sensors()
            .iter()
            .zip(f.sensors_m())
            .map(|(c, v)| (name_str(&c.name).to_owned(), (*v).into()))
            .collect();
        let currents: serde_json::Map<String, serde_json::Value> = manifest
            .axes()
            .iter()
            .zip(f.currents_a())
            .map(|(c, v)| (name_str(&c.name).to_owned(), (*v).into()))
            .collect();
        serde_json::json!({
            "step": f.step,
            "sim_time_s": f.sim_time_ns as f64 * 1e-9,
            "speed_rpm": f.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
            "amb_enabled": f.status & STATUS_AMB_ENABLED != 0,
            "in_contact": f.status & STATUS_IN_CONTACT != 0,
            "touchdown_contacts": self.touchdown_contacts,
            "manifest_id": f.manifest_id,
            "sensor_m": sensors,
            "coil_current_a": currents,
            "missed_deadlines": self.missed_deadlines,
            "rejected_commands": self.rejected_commands,
        })
    }
}

/// The loop's side: drained once per step, never blocking, never allocating.
pub struct ControlPort {
    events: Receiver<(u64, Event)>,
    acks: Sender<(u64, u64)>,
    /// A one-slot channel that always holds the newest snapshot not yet taken.
    snapshots: Sender<Snapshot>,
    /// The loop's own end of that slot, to evict a snapshot nobody took.
    stale: Receiver<Snapshot>,
}

impl ControlPort {
    /// Applies every pending event at this step boundary and acknowledges it with the step.
    pub fn service(&self, stepper: &mut Stepper<'_>, state: &mut PlantState) {
        while let Ok((id, event)) = self.events.try_recv() {
            let step = stepper.apply_now(state, event);
            let _ = self.acks.try_send((id, step));
        }
    }

    /// Offers the newest snapshot, replacing one the server has not taken: `stats` answers
    /// the newest state, never the oldest unread one.
    pub fn publish(&self, snapshot: Snapshot) {
        if let Err(TrySendError::Full(snapshot)) = self.snapshots.try_send(snapshot) {
            let _ = self.stale.try_recv();
            let _ = self.snapshots.try_send(snapshot);
        }
    }
}
