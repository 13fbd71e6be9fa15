//! The controller's end: waits for sensor frames and sends commands, and [`AnswerTracker`],
//! which tells a controller which frames to answer (once per step, per run).

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rotorhil_protocol::{
    CommandFrame, SensorFrame, WaitMode, WaitPhase, PROTOCOL_VERSION, STATUS_FINAL, STATUS_LOCKSTEP,
};

use crate::{iox, node, Endpoint, OpenError, Services};

/// Errors of a controller client.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    #[error(transparent)]
    Open(#[from] OpenError),
    #[error("iceoryx2 receive failed: {0}")]
    Receive(String),
    #[error("iceoryx2 send failed: {0}")]
    Send(String),
}

/// A controller's connection to a daemon over iceoryx2.
pub struct ControllerClient {
    _node: Node<ipc::Service>,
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
    /// Frames of another protocol version, dropped.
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
    /// when none came. Lockstep frames ([`STATUS_LOCKSTEP`]) come in order,
    /// every one; of real-time frames only the newest queued one (the others are counted in
    /// `skipped`): a controller behind real time answers the frame its answer can still serve.
    pub fn next_frame(&mut self, timeout: Duration) -> Result<Option<SensorFrame>, ClientError> {
        if let Some(f) = self.held.take() {
            self.in_lockstep = f.status & STATUS_LOCKSTEP != 0;
            return Ok(Some(f));
        }
        let start = Instant::now();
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
                    continue;
                }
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

    /// Sends the command answering `answers_step`.
    pub fn send(
        &mut self,
        answers_step: u64,
        current_x_a: f64,
        current_y_a: f64,
    ) -> Result<(), ClientError> {
        self.send_frame(CommandFrame::new(
            answers_step,
            current_x_a,
            current_y_a,
            rotorhil_rt::realtime::now_ns(),
        ))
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
            version: PROTOCOL_VERSION,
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
