//! Protocol version 1, kept only to refuse its clients clearly.
//!
//! A version-1 client opens `rotorhil/<rig>/sensors` and `rotorhil/<rig>/commands` with the
//! version-1 types (`rotorhil::SensorFrame::v1`, `rotorhil::CommandFrame::v1`); version 2
//! lives under `rotorhil/<rig>/v2/…`, so the two never share a service (iceoryx2 refuses to
//! open a service with another payload type, which a client would see as an opaque error).
//! The daemon keeps the version-1 services open with exactly the settings version-1 clients
//! used, and:
//! - answers every version-1 command with a *refusal*: a version-1 frame whose `version` says
//!   2, with [`STATUS_FINAL`] (the run is over for that client) and every measurement zero;
//!   each such command is counted (`rejected_commands.protocol_version` in the summary);
//! - sends the same refusal when a new version-1 subscriber appears, since a version-1
//!   controller waits for a frame before it sends anything (counted in `v1_refusals`).
//!
//! A client of version 1 that checks the version then stops with "protocol version 2, this
//! client speaks 1" (the test client `rotorhil-v1-probe` does). Clients built before version 2
//! dropped frames of another version silently and stop with their own "no sensor frame"
//! timeout; the daemon's counters show them either way.

use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use rotorhil_protocol::{CommandFrame, SensorFrame, STATUS_FINAL};

use rotorhil_client::services::{event_service, iox, stream_service, Endpoint, OpenError};

/// The version-1 services of an endpoint, opened (or created) with version 1's settings.
pub struct Services {
    pub sensors: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        SensorFrame,
        (),
    >,
    pub commands: iceoryx2::service::port_factory::publish_subscribe::PortFactory<
        ipc::Service,
        CommandFrame,
        (),
    >,
    pub sensors_ready: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
    pub commands_ready: iceoryx2::service::port_factory::event::PortFactory<ipc::Service>,
}

impl Services {
    pub fn open(node: &Node<ipc::Service>, endpoint: &Endpoint) -> Result<Self, OpenError> {
        let name =
            |leaf: &str| ServiceName::new(&endpoint.service_v1(leaf)).map_err(iox("service name"));
        Ok(Services {
            sensors: stream_service(node, &name("sensors")?, "version-1 sensor service")?,
            commands: stream_service(node, &name("commands")?, "version-1 command service")?,
            sensors_ready: event_service(
                node,
                &name("sensors-ready")?,
                "version-1 sensors-ready event",
            )?,
            commands_ready: event_service(
                node,
                &name("commands-ready")?,
                "version-1 commands-ready event",
            )?,
        })
    }
}

/// The refusal a version-1 client gets: its own frame type, `version` 2, final.
pub fn refusal_frame(run_id: u32) -> SensorFrame {
    SensorFrame {
        version: rotorhil_protocol::v2::PROTOCOL_VERSION,
        status: STATUS_FINAL,
        run_id,
        ..SensorFrame::default()
    }
}

/// The message a version-1 client gives for a frame of `version` (see the module docs).
pub fn refusal_message(version: u16) -> String {
    format!(
        "protocol version {version}, this client speaks {}",
        rotorhil_protocol::PROTOCOL_VERSION
    )
}

/// What the daemon counted of version-1 clients.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RefusalCounters {
    /// Version-1 commands received (each answered by a refusal).
    pub commands: u64,
    /// Refusal frames sent (to commands and to new version-1 subscribers).
    pub refusals: u64,
}

/// The daemon's version-1 ports.
pub struct Refuser {
    services: Services,
    sensors: Publisher<ipc::Service, SensorFrame, ()>,
    commands: Subscriber<ipc::Service, CommandFrame, ()>,
    sensors_ready: Notifier<ipc::Service>,
    /// Version-1 sensor subscribers at the last check (our own ports are publishers).
    subscribers_seen: usize,
    run_id: u32,
    pub counters: RefusalCounters,
}

impl Refuser {
    /// Opens the version-1 services on `node`. Fails when they cannot be opened (e.g. a
    /// version-1 daemon publishes on them).
    pub fn open(
        node: &Node<ipc::Service>,
        endpoint: &Endpoint,
        run_id: u32,
    ) -> Result<Self, OpenError> {
        let services = Services::open(node, endpoint)?;
        let sensors = services
            .sensors
            .publisher_builder()
            .create()
            .map_err(iox("version-1 sensor publisher"))?;
        let commands = services
            .commands
            .subscriber_builder()
            .create()
            .map_err(iox("version-1 command subscriber"))?;
        let sensors_ready = services
            .sensors_ready
            .notifier_builder()
            .create()
            .map_err(iox("version-1 sensors-ready notifier"))?;
        Ok(Refuser {
            services,
            sensors,
            commands,
            sensors_ready,
            subscribers_seen: 0,
            run_id,
            counters: RefusalCounters::default(),
        })
    }

    /// Answers what version-1 clients did since the last call: every command received, and a
    /// new subscriber, get a refusal frame. Cheap when nothing happened (an atomic read of the
    /// subscriber count and an empty receive).
    pub fn check(&mut self) {
        let mut refuse = false;
        while let Ok(Some(_)) = self.commands.receive() {
            self.counters.commands += 1;
            refuse = true;
        }
        let subscribers = self
            .services
            .sensors
            .dynamic_config()
            .number_of_subscribers();
        if subscribers > self.subscribers_seen {
            refuse = true;
        }
        self.subscribers_seen = subscribers;
        if refuse && self.sensors.send_copy(refusal_frame(self.run_id)).is_ok() {
            self.counters.refusals += 1;
            let _ = self.sensors_ready.notify();
        }
    }
}
