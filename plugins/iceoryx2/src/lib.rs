//! The daemon's end of rotorhil over iceoryx2: [`DaemonTransport`] publishes the manifest and
//! the sensor frames and takes the commands, and [`v1`] refuses version-1 clients. The
//! services, their settings and the controller's end live in the thin client crate
//! `rotorhil-client` (what a controller or a firmware links, without the plant or the
//! real-time loop; its crate docs describe the services); this crate opens the same services
//! through `rotorhil_client::services` and re-exports the client's types, so the daemon and
//! the tests that run both ends name them from here.
//!
//! iceoryx2 is pinned to 0.10.0, like the Python wheel a Python controller must use: versions
//! do not interoperate.

mod daemon;
pub mod v1;

pub use daemon::{DaemonTransport, TransportCounters};
pub use rotorhil_client::services::{config, Endpoint, OpenError};
pub use rotorhil_client::{
    AnswerTracker, ClientError, CommandFrame, ControllerClient, FrameKind, Manifest, SensorFrame,
    WaitMode, WaitPhase, WaitSpecError, PROTOCOL_VERSION, STATUS_AMB_ENABLED, STATUS_FINAL,
    STATUS_IN_CONTACT, STATUS_LOCKSTEP,
};
