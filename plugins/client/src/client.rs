//! The controller's end: reads the manifest, waits for sensor frames and sends commands, and
//! [`AnswerTracker`], which tells a controller which frames to answer (once per step, per run).
//!
//! The manifest comes first: [`ControllerClient::manifest`] waits for it, and every frame is
//! checked against it (`manifest_id`). A frame of another protocol version stops the client
//! with [`ClientError::ProtocolVersion`] ("protocol version N, this client speaks 2"): it could
//! not be read, and waiting on would only end in a timeout that names no reason.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rotorhil_protocol::v2::{CommandFrame, Manifest, SensorFrame, PROTOCOL_VERSION};
use rotorhil_protocol::{WaitMode, WaitPhase, STATUS_FINAL, STATUS_LOCKSTEP};

use crate::clock::now_ns;
use crate::services::{iox, node, Endpoint, OpenError, Services};

/// Errors of a controller client.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error(transparent)]
    Open(#[from] OpenError),
    #[error("iceoryx2 receive failed: {0}")]
    Receive(String),
    #[error("iceoryx2 send failed: {0}")]
    Send(String),
    /// A frame or manifest of another protocol version.
    #[error("protocol version {theirs}, this client speaks {PROTOCOL_VERSION}")]
    ProtocolVersion { theirs: u16 },
    #[error("no manifest from rotorhild within {timeout:?} (the daemon publishes it on rotorhil/<rig>/v2/manifest when it starts)")]
    NoManifest { timeout: Duration },
    /// A frame of a manifest this client has not read, and none came with it.
    #[error("a sensor frame of manifest {frame:08x}, but the manifest read is {read:08x} (and no other came)")]
    ManifestMismatch { frame: u32, read: u32 },
    /// A command before the manifest was read: its axes are not known yet.
    #[error("no manifest read yet: a command needs the manifest's axes (read the manifest, or a frame, first)")]
    NoManifestRead,
    /// A command with another number of currents than the manifest's axes.
    #[error("a command of {sent} currents, but the manifest has {axes} axes")]
    AxisCount { sent: usize, axes: u8 },
}

/// How long a frame of an unknown manifest waits for that manifest to arrive (a restarted
/// daemon publishes it before its first frame, but on another service).
const MANIFEST_FOLLOW: Duration = Duration::from_millis(200);

/// A controller's connection to a daemon over iceoryx2.
pub struct ControllerClient {
    _node: Node<ipc::Service>,
    manifest_port: Subscriber<ipc::Service, Manifest, ()>,
    /// The manifest read (None before the first).
    manifest: Option<Manifest>,
    /// The manifest changed since [`Self::take_manifest_changed`] was last called.
    manifest_changed: bool,
    sensor_service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        SensorFrame,
        (),
    >,
    command_service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        CommandFrame,
        (),
    >,
    sensors: Subscriber<ipc::Service, SensorFrame, ()>,
    commands: Publisher<ipc::Service, CommandFrame, ()>,
    sensors_ready: Listener<ipc::Service>,
    commands_ready: Notifier<ipc::Service>,
    wait_mode: WaitMode,
    /// Frames of another protocol version (0: the first one is an error).
    pub wrong_version: u64,
    /// Real-time frames passed over because a newer one was already queued.
    pub skipped: u64,
    /// A frame drained behind the newest real-time one that must not be skipped (a lockstep
    /// or final frame), returned by the next call.
    held: Option<SensorFrame>,
    /// The last frame returned was a lockstep one: the daemon waits for the answer, so the
    /// next frame follows within microseconds (see [`WaitMode::between`]).
    in_lockstep: bool,
}

impl ControllerClient {
    /// Opens (or creates, if the daemon is not up yet) the services of `endpoint`; `wait_mode`
    /// says how [`Self::next_frame`] waits.
    pub fn open(endpoint: &Endpoint, name: &str, wait_mode: WaitMode) -> Result<Self, ClientError> {
        let node = node(endpoint, name)?;
        let services = Services::open(&node, endpoint)?;
        let manifest_port = services
            .manifest
            .subscriber_builder()
            .create()
            .map_err(iox("manifest subscriber"))?;
        let sensors = services
            .sensors
            .subscriber_builder()
            .create()
            .map_err(iox("sensor subscriber"))?;
        let commands = services
            .commands
            .publisher_builder()
            .create()
            .map_err(|e| match e {
                iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    OpenError::ControllerRunning {
                        prefix: endpoint.prefix.clone(),
                        rig: endpoint.rig.clone(),
                    }
                }
                e => iox("command publisher")(e),
            })?;
        let sensors_ready = services
            .sensors_ready
            .listener_builder()
            .create()
            .map_err(iox("sensors-ready listener"))?;
        let commands_ready = services
            .commands_ready
            .notifier_builder()
            .create()
            .map_err(iox("commands-ready notifier"))?;
        Ok(ControllerClient {
            _node: node,
            manifest_port,
            manifest: None,
            manifest_changed: false,
            sensor_service: services.sensors,
            command_service: services.commands,
            sensors,
            commands,
            sensors_ready,
            commands_ready,
            wait_mode,
            wrong_version: 0,
            skipped: 0,
            held: None,
            in_lockstep: false,
        })
    }

    /// The run's manifest, waiting up to `timeout` for the daemon to publish it (at once when
    /// it was read already).
    pub fn manifest(&mut self, timeout: Duration) -> Result<&Manifest, ClientError> {
        if self.manifest.is_none() {
            let start = Instant::now();
            while !self.poll_manifest()? {
                if start.elapsed() >= timeout {
                    return Err(ClientError::NoManifest { timeout });
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        Ok(self.manifest.as_ref().expect("read above"))
    }

    /// The manifest read so far.
    pub fn manifest_read(&self) -> Option<&Manifest> {
        self.manifest.as_ref()
    }

    /// True once after a new manifest replaced the one read (a daemon restarted with another
    /// rig): a controller then rebuilds itself for the new channels.
    pub fn take_manifest_changed(&mut self) -> bool {
        std::mem::take(&mut self.manifest_changed)
    }

    /// Takes the newest published manifest, if one came; whether one did.
    fn poll_manifest(&mut self) -> Result<bool, ClientError> {
        let mut got = false;
        while let Some(sample) = self
            .manifest_port
            .receive()
            .map_err(|e| ClientError::Receive(format!("{e:?}")))?
        {
            let m = *sample;
            if m.version != PROTOCOL_VERSION {
                return Err(ClientError::ProtocolVersion { theirs: m.version });
            }
            if self.manifest.is_some_and(|old| old.id != m.id) {
                self.manifest_changed = true;
            }
            self.manifest = Some(m);
            got = true;
        }
        Ok(got)
    }

    /// Checks `f` against the manifest read, following a new manifest for up to
    /// [`MANIFEST_FOLLOW`].
    fn check_manifest(&mut self, f: &SensorFrame) -> Result<(), ClientError> {
        let start = Instant::now();
        loop {
            match self.manifest {
                Some(m) if m.id == f.manifest_id => return Ok(()),
                _ if start.elapsed() >= MANIFEST_FOLLOW => {
                    return Err(ClientError::ManifestMismatch {
                        frame: f.manifest_id,
                        read: self.manifest.map_or(0, |m| m.id),
                    })
                }
                _ => {
                    if !self.poll_manifest()? {
                        std::thread::sleep(Duration::from_millis(1));
                    }
                }
            }
        }
    }

    /// Whether a daemon is on the services: its sensor publisher and command subscriber.
    pub fn daemon_connected(&self) -> bool {
        self.sensor_service.dynamic_config().number_of_publishers() >= 1
            && self
                .command_service
                .dynamic_config()
                .number_of_subscribers()
                >= 1
    }

    /// The next sensor frame, waiting up to `timeout` by the client's [`WaitMode`] (polling the
    /// subscriber for the spin budget, blocking on the `sensors-ready` event after it); `None`
    /// when none came (nor a manifest: no daemon). Reads the manifest first (within the same
    /// `timeout`), and checks every frame's version and `manifest_id`. Lockstep frames ([`STATUS_LOCKSTEP`]) come in order,
    /// every one; of real-time frames only the newest queued one (the others are counted in
    /// `skipped`): a controller behind real time answers the frame its answer can still serve.
    pub fn next_frame(&mut self, timeout: Duration) -> Result<Option<SensorFrame>, ClientError> {
        if let Some(f) = self.held.take() {
            self.in_lockstep = f.status & STATUS_LOCKSTEP != 0;
            return Ok(Some(f));
        }
        let start = Instant::now();
        if self.manifest.is_none() {
            match self.manifest(timeout) {
                // No daemon yet: no frame either.
                Err(ClientError::NoManifest { .. }) => return Ok(None),
                r => {
                    r?;
                }
            }
        }
        let mode = self.wait_mode.between(self.in_lockstep);
        loop {
            let mut newest: Option<SensorFrame> = None;
            while let Some(sample) = self
                .sensors
                .receive()
                .map_err(|e| ClientError::Receive(format!("{e:?}")))?
            {
                let f = *sample;
                if f.version != PROTOCOL_VERSION {
                    self.wrong_version += 1;
                    return Err(ClientError::ProtocolVersion { theirs: f.version });
                }
                self.check_manifest(&f)?;
                let in_order = f.status & (STATUS_LOCKSTEP | STATUS_FINAL) != 0;
                match newest {
                    None if in_order => {
                        self.in_lockstep = f.status & STATUS_LOCKSTEP != 0;
                        return Ok(Some(f));
                    }
                    None => newest = Some(f),
                    Some(_) if in_order => {
                        self.held = Some(f);
                        break;
                    }
                    Some(_) => {
                        self.skipped += 1;
                        newest = Some(f);
                    }
                }
            }
            if newest.is_some() {
                self.in_lockstep = false;
                return Ok(newest);
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Ok(None);
            }
            let waited_ns = u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX);
            let phase = mode.phase_at(waited_ns);
            if phase == WaitPhase::Spin {
                std::hint::spin_loop();
            } else if phase == WaitPhase::Yield {
                // A daemon on this CPU gets to run at once.
                std::thread::yield_now();
            } else {
                // The first block after a spin may return at once (notifications the spin did
                // not consume); the next one then waits.
                let _ = self
                    .sensors_ready
                    .timed_wait(|_| {}, left.min(Duration::from_millis(10)));
            }
        }
    }

    /// How [`Self::next_frame`] waits.
    pub fn wait_mode(&self) -> WaitMode {
        self.wait_mode
    }

    /// Sends a command frame as it is (any version: for tests of the daemon's checks).
    pub fn send_frame(&mut self, frame: CommandFrame) -> Result<(), ClientError> {
        self.commands
            .send_copy(frame)
            .map_err(|e| ClientError::Send(format!("{e:?}")))?;
        let _ = self.commands_ready.notify();
        Ok(())
    }

    /// Sends the command answering `answers_step`: one current per axis of the manifest, in
    /// its order (refused before it is sent when the count differs).
    pub fn send(&mut self, answers_step: u64, currents_a: &[f64]) -> Result<(), ClientError> {
        let axes = self.manifest.ok_or(ClientError::NoManifestRead)?.axis_count;
        if currents_a.len() != usize::from(axes) {
            return Err(ClientError::AxisCount {
                sent: currents_a.len(),
                axes,
            });
        }
        self.send_frame(CommandFrame::new(answers_step, currents_a, now_ns()))
    }
}

/// What a controller should do with a frame, from [`AnswerTracker::classify`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameKind {
    /// A step not answered yet in this run: step the controller and answer it.
    Answer,
    /// A step answered already (a re-offered or older frame): skip it.
    Repeat,
    /// The first frame of a new run (the daemon restarted: steps begin again): reset the
    /// controller's state, then answer it.
    NewRun { previous_run_id: u32 },
    /// The run's final frame: not a sample; the controller may exit.
    Final,
}

/// Which frames a controller answers: each step once, in order, per run. A frame whose
/// `run_id` differs from the one seen before starts a new run (what was answered is
/// forgotten); a `run_id` of 0 (a transport without one, such as CAN) never does.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct AnswerTracker {
    run_id: Option<u32>,
    last_answered: Option<u64>,
}

impl AnswerTracker {
    pub fn new() -> Self {
        Self::default()
    }

    /// What to do with `frame`; a frame classified [`FrameKind::Answer`] or
    /// [`FrameKind::NewRun`] counts as answered from now on.
    pub fn classify(&mut self, frame: &SensorFrame) -> FrameKind {
        let mut kind = FrameKind::Answer;
        if frame.run_id != 0 {
            match self.run_id {
                Some(old) if old != frame.run_id => {
                    kind = FrameKind::NewRun {
                        previous_run_id: old,
                    };
                    self.last_answered = None;
                }
                _ => {}
            }
            self.run_id = Some(frame.run_id);
        }
        if frame.status & STATUS_FINAL != 0 {
            return FrameKind::Final;
        }
        if kind == FrameKind::Answer && self.last_answered.is_some_and(|l| frame.step <= l) {
            return FrameKind::Repeat;
        }
        self.last_answered = Some(frame.step);
        kind
    }

    /// The run id of the frames seen (None before the first, or when they carry none).
    pub fn run_id(&self) -> Option<u32> {
        self.run_id
    }

    /// The step answered last in this run.
    pub fn last_answered(&self) -> Option<u64> {
        self.last_answered
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(run_id: u32, step: u64, status: u16) -> SensorFrame {
        SensorFrame {
            run_id,
            step,
            status,
            ..SensorFrame::default()
        }
    }

    #[test]
    fn each_step_is_answered_once_per_run_and_a_new_run_starts_over() {
        let mut t = AnswerTracker::new();
        let kinds: Vec<FrameKind> = [
            frame(7, 0, 0),
            frame(7, 1, 0),
            frame(7, 1, 0), // re-offered
            frame(7, 0, 0), // older
            frame(7, 2, 0),
            frame(9, 0, 0), // the daemon restarted
            frame(9, 1, 0),
            frame(9, 1, STATUS_FINAL),
        ]
        .iter()
        .map(|f| t.classify(f))
        .collect();
        assert_eq!(
            kinds,
            [
                FrameKind::Answer,
                FrameKind::Answer,
                FrameKind::Repeat,
                FrameKind::Repeat,
                FrameKind::Answer,
                FrameKind::NewRun { previous_run_id: 7 },
                FrameKind::Answer,
                FrameKind::Final,
            ]
        );
        assert_eq!((t.run_id(), t.last_answered()), (Some(9), Some(1)));
    }

    #[test]
    fn frames_without_a_run_id_never_start_a_new_run() {
        let mut t = AnswerTracker::new();
        assert_eq!(t.classify(&frame(0, 5, 0)), FrameKind::Answer);
        assert_eq!(t.classify(&frame(0, 0, 0)), FrameKind::Repeat);
    }
}
