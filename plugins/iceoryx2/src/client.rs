//! The controller's end: waits for sensor frames and sends commands.

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rotorhil_protocol::{CommandFrame, SensorFrame, PROTOCOL_VERSION};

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
    sensors: Subscriber<ipc::Service, SensorFrame, ()>,
    commands: Publisher<ipc::Service, CommandFrame, ()>,
    sensors_ready: Listener<ipc::Service>,
    commands_ready: Notifier<ipc::Service>,
    busy_poll: bool,
    /// Frames of another protocol version, dropped.
    pub wrong_version: u64,
}

impl ControllerClient {
    /// Opens (or creates, if the daemon is not up yet) the services of `endpoint`.
    pub fn open(endpoint: &Endpoint, name: &str, busy_poll: bool) -> Result<Self, ClientError> {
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
            .map_err(iox("command publisher"))?;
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
            sensors,
            commands,
            sensors_ready,
            commands_ready,
            busy_poll,
            wrong_version: 0,
        })
    }

    /// The next sensor frame in order, waiting up to `timeout` (blocking on the event, or
    /// spinning with `busy_poll`). `None` when none came.
    pub fn next_frame(&mut self, timeout: Duration) -> Result<Option<SensorFrame>, ClientError> {
        let start = Instant::now();
        loop {
            while let Some(sample) = self
                .sensors
                .receive()
                .map_err(|e| ClientError::Receive(format!("{e:?}")))?
            {
                let f = *sample;
                if f.version == PROTOCOL_VERSION {
                    return Ok(Some(f));
                }
                self.wrong_version += 1;
            }
            let left = timeout.saturating_sub(start.elapsed());
            if left.is_zero() {
                return Ok(None);
            }
            if self.busy_poll {
                std::hint::spin_loop();
            } else {
                let _ = self
                    .sensors_ready
                    .timed_wait(|_| {}, left.min(Duration::from_millis(10)));
            }
        }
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
