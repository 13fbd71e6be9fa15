//! The daemon's end: publishes every sensor frame, receives commands, and plugs into the loop
//! as a [`CommandSource`].

use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rotorhil_plant::plant::{Command, SensorReadings};
use rotorhil_protocol::{CommandFrame, SensorFrame, PROTOCOL_VERSION, STATUS_FINAL};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::CommandSource;
use rotorhil_rt::realtime::now_ns;

use crate::{iox, node, Endpoint, OpenError, Services};

/// What the transport saw, beyond what the command sink counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TransportCounters {
    pub frames_published: u64,
    pub publish_failures: u64,
    pub commands_received: u64,
    pub wrong_version: u64,
    /// Lockstep waits that gave up because no answer came within the timeout.
    pub wait_timeouts: u64,
}

/// The daemon side of the iceoryx2 transport.
pub struct DaemonTransport {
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
    _node: Node<ipc::Service>,
    sensors: Publisher<ipc::Service, SensorFrame, ()>,
    commands: Subscriber<ipc::Service, CommandFrame, ()>,
    sensors_ready: Notifier<ipc::Service>,
    commands_ready: Listener<ipc::Service>,
    busy_poll: bool,
    wait_timeout: Duration,
    pub counters: TransportCounters,
    /// Sensor publish → command arrival of the newest answer (ns), for the histograms.
    pub last_command_latency_ns: Option<u64>,
    /// Sensor publish → the controller's stamped send time of the newest answer (ns).
    pub last_controller_response_ns: Option<u64>,
    /// Time the newest publish took (ns).
    pub last_send_ns: u64,
    /// The controller missed a wait: stop waiting for it until it answers again.
    peer_lost: bool,
    /// Publish time of recent steps, by `step % 64`, to time each answer against its frame.
    publish_ns: [(u64, u64); 64],
}

impl DaemonTransport {
    /// Creates (or opens) the services of `endpoint`. `wait_timeout` bounds a lockstep wait
    /// for a controller that has gone; `busy_poll` spins instead of blocking on the event.
    pub fn open(
        endpoint: &Endpoint,
        busy_poll: bool,
        wait_timeout: Duration,
    ) -> Result<Self, OpenError> {
        let node = node(endpoint, "rotorhild")?;
        let services = Services::open(&node, endpoint)?;
        let sensors = services
            .sensors
            .publisher_builder()
            .create()
            .map_err(iox("sensor publisher"))?;
        let commands = services
            .commands
            .subscriber_builder()
            .create()
            .map_err(iox("command subscriber"))?;
        let sensors_ready = services
            .sensors_ready
            .notifier_builder()
            .create()
            .map_err(iox("sensors-ready notifier"))?;
        let commands_ready = services
            .commands_ready
            .listener_builder()
            .create()
            .map_err(iox("commands-ready listener"))?;
        let (sensor_service, command_service) = (services.sensors, services.commands);
        Ok(DaemonTransport {
            sensor_service,
            command_service,
            _node: node,
            sensors,
            commands,
            sensors_ready,
            commands_ready,
            busy_poll,
            wait_timeout,
            counters: TransportCounters::default(),
            last_command_latency_ns: None,
            last_controller_response_ns: None,
            last_send_ns: 0,
            peer_lost: false,
            publish_ns: [(u64::MAX, 0); 64],
        })
    }

    /// Waits until a controller is connected both ways (a sensor subscriber and a command
    /// publisher besides our own ports), so a lockstep run does not start before anyone listens.
    pub fn wait_for_controller(&self, timeout: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout {
            let subscribers = self.sensor_service.dynamic_config().number_of_subscribers();
            let publishers = self.command_service.dynamic_config().number_of_publishers();
            if subscribers >= 1 && publishers >= 1 {
                return true;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        false
    }

    /// Publishes a frame (the status may carry [`STATUS_FINAL`]) and notifies.
    pub fn publish(&mut self, r: &SensorReadings, extra_status: u16) {
        let t0 = now_ns();
        self.publish_ns[(r.step % 64) as usize] = (r.step, t0);
        let frame = rotorhil_rt::wire::sensor_frame(r, extra_status, t0);
        match self.sensors.send_copy(frame) {
            Ok(_) => self.counters.frames_published += 1,
            Err(_) => self.counters.publish_failures += 1,
        }
        let _ = self.sensors_ready.notify();
        self.last_send_ns = now_ns().saturating_sub(t0);
    }

    /// Tells controllers the run is over (a frame with [`STATUS_FINAL`]).
    pub fn publish_final(&mut self, r: &SensorReadings) {
        self.publish(r, STATUS_FINAL);
    }

    /// Moves every received command into the sink.
    fn drain(&mut self, sink: &mut CommandSink) {
        while let Ok(Some(sample)) = self.commands.receive() {
            let c = *sample;
            self.counters.commands_received += 1;
            if c.version != PROTOCOL_VERSION {
                self.counters.wrong_version += 1;
                continue;
            }
            let (step, published) = self.publish_ns[(c.answers_step % 64) as usize];
            if step == c.answers_step {
                self.last_command_latency_ns = Some(now_ns().saturating_sub(published));
                // 0: the controller does not stamp its commands.
                if c.send_monotonic_ns >= published {
                    self.last_controller_response_ns = Some(c.send_monotonic_ns - published);
                }
            }
            sink.submit(
                c.answers_step,
                Command {
                    current_x_a: c.current_x_a,
                    current_y_a: c.current_y_a,
                },
            );
        }
    }
}

impl CommandSource for DaemonTransport {
    fn on_frame(&mut self, readings: &SensorReadings, sink: &mut CommandSink) {
        self.publish(readings, 0);
        self.drain(sink);
    }

    fn await_answer(&mut self, step: u64, sink: &mut CommandSink) {
        let start = Instant::now();
        loop {
            let before = self.counters.commands_received;
            self.drain(sink);
            if self.counters.commands_received > before {
                self.peer_lost = false;
            }
            if sink.has_answer(step) {
                return;
            }
            // A controller that timed out once is not waited for again until it answers:
            // the loop keeps stepping (commands counted late) and takes it back when it does.
            if self.peer_lost {
                return;
            }
            if start.elapsed() > self.wait_timeout {
                self.counters.wait_timeouts += 1;
                self.peer_lost = true;
                return;
            }
            if self.busy_poll {
                std::hint::spin_loop();
            } else {
                let _ = self
                    .commands_ready
                    .timed_wait(|_| {}, Duration::from_millis(1));
            }
        }
    }

    fn latency_sample(&mut self) -> rotorhil_rt::lockstep::LatencySample {
        rotorhil_rt::lockstep::LatencySample {
            command_latency_ns: self.last_command_latency_ns.take(),
            transport_send_ns: Some(self.last_send_ns),
            controller_response_ns: self.last_controller_response_ns.take(),
        }
    }
}
