//! The thin client of rotorhil: what a controller process or a firmware links, and nothing of
//! the simulator (no plant, no real-time loop, no TOML, nalgebra, hdrhistogram, blake3 or
//! thread-priority; test `the_client_depends_on_nothing_of_the_simulator`):
//! - the frames and the manifest of protocol 2 ([`SensorFrame`], [`CommandFrame`],
//!   [`Manifest`], from `rotorhil-protocol`);
//! - the iceoryx2 client end, [`ControllerClient`] (reads the manifest, waits for frames by a
//!   [`WaitMode`], sends commands) and [`AnswerTracker`];
//! - the reference controller over a manifest, [`AxesController`], and the built-in
//!   controllers as data ([`builtin`], from `rotorhil-controller`);
//! - with the `can` feature (off by default), the SocketCAN client end (`can`,
//!   `rotorhil-socketcan` without its daemon end).
//!
//! The daemon's end (`rotorhil-iceoryx2`) builds on this crate's [`services`]: one copy of the
//! service settings both ends must agree on.
//!
//! iceoryx2 is pinned to 0.10.0, like the Python wheel a Python controller must use: versions
//! do not interoperate.
//!
//! Services of protocol version 2, for a rig named `<rig>` (`rotorhil/<rig>/v2/…`):
//! - `v2/manifest`: publish-subscribe of [`Manifest`], history 1. The daemon publishes its
//!   rig's manifest once, when it opens the transport; a controller that subscribes later
//!   still gets it (the history), and reads it before the first frame. (A service attribute
//!   would not do: iceoryx2 allows 8 attributes of 256 bytes, the manifest has 1 448.)
//! - `v2/sensors`: publish-subscribe of [`SensorFrame`] (`rotorhil::SensorFrame::v2`).
//!   Latest-value semantics: safe overflow, a small subscriber buffer, no history, so the
//!   daemon never blocks. One publisher: a second daemon on the same prefix and rig is refused.
//!   Every frame carries the manifest's id in `manifest_id`.
//! - `v2/commands`: publish-subscribe of [`CommandFrame`], the same way back. One publisher:
//!   a second controller is refused when it opens (and, should a service created by another
//!   client allow more, the daemon counts the extra publishers and takes the first valid
//!   answer of each step). A command whose `axis_count` is not the manifest's is rejected and
//!   counted.
//! - `v2/sensors-ready` and `v2/commands-ready`: events. Each side notifies after publishing,
//!   so the other can block on a listener (or a WaitSet it attaches the listener to) instead
//!   of spinning. Each end waits by a [`WaitMode`]: `block`, `spin`, or `hybrid` (spin for a
//!   budget, then block; the lockstep default). A notification costs a system call only when
//!   the listener has consumed the previous one (iceoryx2 keeps a notified state in shared
//!   memory), so while both ends spin, notifying is an atomic operation, and a hybrid end that
//!   blocks is still woken.
//!
//! The version-1 services (`rotorhil/<rig>/sensors`, `commands`, `sensors-ready`) stay open
//! on the daemon with the version-1 types, only to refuse version-1 clients
//! (`rotorhil_iceoryx2::v1`).
//!
//! Every process uses the configuration built by [`config`] (a per-run prefix isolates
//! parallel runs and tests) and cleans up the resources of crashed nodes when it starts.

mod client;
pub mod clock;
mod foreign_files;
pub mod services;

pub use client::{AnswerTracker, ClientError, ControllerClient, FrameKind};
pub use rotorhil_controller::{builtin, AxesController, AxesError, TableController};
pub use rotorhil_protocol::v2;
pub use rotorhil_protocol::v2::{CommandFrame, Manifest, SensorFrame, PROTOCOL_VERSION};
pub use rotorhil_protocol::{
    WaitMode, WaitPhase, WaitSpecError, STATUS_AMB_ENABLED, STATUS_FINAL, STATUS_IN_CONTACT,
    STATUS_LOCKSTEP,
};
pub use services::{config, Endpoint, OpenError};

/// The SocketCAN client end (`rotorhil-socketcan` without its daemon end).
#[cfg(feature = "can")]
pub use rotorhil_socketcan as can;
