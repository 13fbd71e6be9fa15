//! The live view of a running `rotorhild` (`--live [ADDR]`): the Foxglove WebSocket protocol,
//! served with the maintainers' `foxglove` SDK from a thread off the real-time path, so the
//! Foxglove app (or any client of the protocol) shows the orbit, the currents and the counters
//! while the controller runs.
//!
//! The loop's side is a [`LivePort`], a `StepObserver` that copies every `every`-th step into a
//! preallocated lock-free queue and drops (and counts) what does not fit: it never blocks nor
//! allocates. The live thread ([`Live`]) drains the queue into channels whose messages are the
//! protobuf messages of `rotorhil-schema`, the ones recordings hold, decoded by any viewer from
//! the descriptor set in the channel's schema:
//!
//! | topic | schema | what |
//! |---|---|---|
//! | `/rotorhil/sensors` | `rotorhil.SensorFrame` | the decimated sensor frames |
//! | `/rotorhil/command` | `rotorhil.Command` | the command each of those steps applied |
//! | `/rotorhil/status` | `rotorhil.LiveStatus` | counters, last interval's latency (10 Hz) |
//! | `/rotorhil/events` | `foxglove.Log` | applied events (JSON text) |
//!
//! With `--live-control` the server also offers the control service `/rotorhil/control` and
//! the parameters `speed_rpm` and `amb_enabled`, answered through the daemon's control API
//! (`control` module). A message's timestamp is its simulated time. The server's info carries the run's manifest
//! (`rotorhil.manifest`, JSON) and the channels' metadata the names of their array entries.

mod control;
mod encode;
mod port;
mod server;

use std::net::SocketAddr;

pub use control::{
    reply_schema, request_schema, PARAM_AMB, PARAM_SPEED, SERVICE as CONTROL_SERVICE, VIEWER_QUEUE,
};
pub use encode::{Named, Proto};
pub use port::{LivePort, LiveStep, EVENT_QUEUE, STEP_QUEUE};
pub use server::{start, Live};

pub const TOPIC_SENSORS: &str = "/rotorhil/sensors";
pub const TOPIC_COMMAND: &str = "/rotorhil/command";
pub const TOPIC_STATUS: &str = "/rotorhil/status";
pub const TOPIC_EVENTS: &str = "/rotorhil/events";

/// The address `--live` binds without one: this machine only.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";
/// Steps a second the viewer gets by default (`--live-rate-hz`).
pub const DEFAULT_RATE_HZ: f64 = 1000.0;

/// What `--live` asked for.
#[derive(Debug, Clone)]
pub struct LiveOptions {
    pub addr: SocketAddr,
    /// Decimated steps a second (at most the loop's rate).
    pub rate_hz: f64,
    /// `--live-control`: the control API the viewer's service and parameters go through
    /// (none: the view is read-only, no service or parameter is advertised).
    pub control: Option<rotorhil_rt::control::ControlHandle>,
    /// The control API's record of answered requests, shown on `/rotorhil/events`.
    pub requests: Option<crossbeam_channel::Receiver<rotorhil_rt::control::RequestRecord>>,
}

#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    #[error("--live {addr}: cannot serve there: {detail}")]
    Bind { addr: SocketAddr, detail: String },
    #[error(
        "--live-rate-hz {rate_hz}: expected a rate above 0 and at most the loop's {step_hz} Hz"
    )]
    Rate { rate_hz: f64, step_hz: f64 },
    #[error("starting the live view's thread: {0}")]
    Runtime(std::io::Error),
}

/// The run summary's `live`: what the viewer was offered, what it got and what was dropped.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LiveOutcome {
    pub addr: String,
    pub rate_hz: f64,
    pub every_steps: u64,
    /// Decimated steps offered to the live thread's queue.
    pub steps_offered: u64,
    /// Steps the live thread handed to the server (each a sensor and a command message; the
    /// SDK then drops the oldest of a client's outbox past 1024 messages, which it logs).
    pub steps_sent: u64,
    /// Steps dropped on the loop's side because the queue was full.
    pub steps_dropped: u64,
    pub events_sent: u64,
    pub events_dropped: u64,
    /// Most viewers connected at once.
    pub max_clients: usize,
    /// `--live-control` was on (the control service and parameters were advertised).
    pub control: bool,
    /// Viewer requests received (service calls and parameter sets).
    pub viewer_requests: u64,
    /// Of those, refused at once because the viewer queue was full.
    pub viewer_busy: u64,
}

/// `--live [ADDR]`: an `IP:PORT` (a host name is refused, so what is exposed is explicit).
pub fn parse_addr(text: &str) -> Result<SocketAddr, String> {
    text.parse::<SocketAddr>().map_err(|_| {
        format!("`{text}` is not an IP:PORT address (e.g. {DEFAULT_ADDR}, or 0.0.0.0:8765 to serve every interface)")
    })
}
