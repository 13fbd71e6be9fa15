//! The services of an endpoint with the one set of settings both ends must agree on: the
//! iceoryx2 configuration of a prefix, the node, the five protocol-2 services, and the stream
//! and event builders the daemon's version-1 services use too. Public because the daemon's
//! end (`rotorhil-iceoryx2`) opens the same services through them: one copy of the settings.

use iceoryx2::prelude::*;

use crate::foreign_files;
use rotorhil_protocol::v2::{CommandFrame, Manifest, SensorFrame};

/// Errors of opening the iceoryx2 side of either end.
#[derive(Debug, thiserror::Error)]
pub enum OpenError {
    #[error("iceoryx2: {what}: {detail}")]
    Iceoryx2 { what: &'static str, detail: String },
    /// Another daemon publishes the sensor frames of this prefix and rig already.
    #[error("another rotorhild already runs with --iceoryx2-prefix {prefix} and rig {rig} (the service rotorhil/{rig}/v2/sensors has a publisher): stop it, or give this run another --iceoryx2-prefix")]
    DaemonRunning { prefix: String, rig: String },
    /// Another controller sends the commands of this prefix and rig already.
    #[error("another controller already sends commands to the daemon of --iceoryx2-prefix {prefix} and rig {rig} (the service rotorhil/{rig}/v2/commands allows one publisher): stop it first; one daemon takes one controller")]
    ControllerRunning { prefix: String, rig: String },
    /// The node could not be created, and files of the prefix that another user owns are the
    /// likely reason (iceoryx2 shares its management files between all users).
    #[error("iceoryx2: node: {detail}: {}", foreign_files::advice(.prefix, .files))]
    Blocked {
        detail: String,
        prefix: String,
        files: Vec<foreign_files::ForeignFile>,
    },
}

/// Maps an iceoryx2 error of `what` into [`OpenError::Iceoryx2`].
pub fn iox<E: core::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> OpenError {
    move |e| OpenError::Iceoryx2 {
        what,
        detail: format!("{e:?}"),
    }
}

/// Where the services of a run live.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    /// The rig's name (`rig.name` of the rig file).
    pub rig: String,
    /// iceoryx2's `global.prefix`: runs with different prefixes never see each other.
    pub prefix: String,
}

impl Endpoint {
    /// The name of a protocol-2 service (`leaf`: `sensors`, `manifest`, …).
    pub fn service(&self, leaf: &str) -> String {
        format!("rotorhil/{}/v2/{leaf}", self.rig)
    }

    /// The name of a protocol-1 service, as version-1 clients open it.
    pub fn service_v1(&self, leaf: &str) -> String {
        format!("rotorhil/{}/{leaf}", self.rig)
    }
}

/// The iceoryx2 configuration of an endpoint: the defaults with the endpoint's prefix, dead
/// nodes cleaned up on creation and destruction.
pub fn config(endpoint: &Endpoint) -> Result<Config, OpenError> {
    let mut config = Config::default();
    config.global.prefix = FileName::new(endpoint.prefix.as_bytes()).map_err(iox("prefix"))?;
    config.global.node.cleanup_dead_nodes_on_creation = true;
    config.global.node.cleanup_dead_nodes_on_destruction = true;
    Ok(config)
}

/// A node of an endpoint; stale resources of crashed processes are removed first.
pub fn node(endpoint: &Endpoint, name: &str) -> Result<Node<ipc::Service>, OpenError> {
    let config = config(endpoint)?;
    let node = NodeBuilder::new()
        .name(&NodeName::new(name).map_err(iox("node name"))?)
        .config(&config)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(|e| {
            let files = foreign_files::of_prefix(&endpoint.prefix, &config);
            if files.is_empty() {
                iox("node")(e)
            } else {
                OpenError::Blocked {
                    detail: format!("{e:?}"),
                    prefix: endpoint.prefix.clone(),
                    files,
                }
            }
        })?;
    let _ = node.try_cleanup_dead_nodes();
    Ok(node)
}

/// The five services of an endpoint, opened (or created) with the one set of settings both
/// ends must agree on.
pub struct Services {
    pub manifest:
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, Manifest, ()>,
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
            |leaf: &str| ServiceName::new(&endpoint.service(leaf)).map_err(iox("service name"));
        Ok(Services {
            manifest: node
                .service_builder(&name("manifest")?)
                .publish_subscribe::<Manifest>()
                .enable_safe_overflow(true)
                .subscriber_max_buffer_size(1)
                .history_size(1)
                .max_publishers(1)
                .open_or_create()
                .map_err(iox("manifest service"))?,
            sensors: stream_service(node, &name("sensors")?, "sensor service")?,
            commands: stream_service(node, &name("commands")?, "command service")?,
            sensors_ready: event_service(node, &name("sensors-ready")?, "sensors-ready event")?,
            commands_ready: event_service(node, &name("commands-ready")?, "commands-ready event")?,
        })
    }
}

/// A frame stream (sensors or commands, of either protocol version) with the settings every
/// end uses: safe overflow, [`BUFFER`] samples per subscriber, no history, one publisher.
pub fn stream_service<T: core::fmt::Debug + ZeroCopySend>(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    what: &'static str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    OpenError,
> {
    node.service_builder(name)
        .publish_subscribe::<T>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(BUFFER)
        .history_size(0)
        .max_publishers(1)
        .open_or_create()
        .map_err(iox(what))
}

/// An event service (`sensors-ready`, `commands-ready`).
pub fn event_service(
    node: &Node<ipc::Service>,
    name: &ServiceName,
    what: &'static str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, OpenError> {
    node.service_builder(name)
        .event()
        .open_or_create()
        .map_err(iox(what))
}

/// Subscriber buffer of both streams: a controller a few steps behind still gets every frame,
/// and a burst of several commands per step (retries, garbage) is seen and counted whole.
pub const BUFFER: usize = 16;
