//! The daemon's end: publishes every sensor frame, receives commands, and plugs into the loop
//! as a [`CommandSource`].

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::prelude::*;
use rotorhil_protocol::v2::{CommandFrame, Manifest, SensorFrame, PROTOCOL_VERSION};
use rotorhil_protocol::{WaitMode, WaitPhase, STATUS_FINAL, STATUS_LOCKSTEP};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::CommandSource;
use rotorhil_rt::peer_wait::{Peer, PeerWait, StopWait};
use rotorhil_rt::realtime::now_ns;

use crate::v1::Refuser;
use rotorhil_client::services::{iox, node, Endpoint, OpenError, Services, BUFFER};

/// What the transport saw, beyond what the command sink counts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TransportCounters {
    pub frames_published: u64,
    pub publish_failures: u64,
    /// `sensors-ready` notifications that failed (a controller blocking on the event then wakes
    /// only by its own timeout).
    pub notify_failures: u64,
    pub commands_received: u64,
    /// Commands on the version-2 service whose `version` is not 2.
    pub wrong_version: u64,
    /// Commands whose `axis_count` is not the manifest's (rejected).
    pub wrong_axis_count: u64,
    /// Commands of version-1 clients, on the version-1 service (each answered by a refusal,
    /// see [`crate::v1`]).
    pub v1_commands: u64,
    /// Refusal frames sent to version-1 clients.
    pub v1_refusals: u64,
    /// Times the manifest was published (once per run; more would be a bug).
    pub manifests_published: u64,
    /// Lockstep waits that gave up because no answer came within `--wait-timeout-s` (see
    /// [`rotorhil_rt::peer_wait`]).
    pub wait_timeouts: u64,
    /// Lost or gone controllers taken back by a fresh answer.
    pub peer_returns: u64,
    /// Frames published again during a lockstep wait, for a controller that subscribed after
    /// they went out (a restarted one).
    pub frames_reoffered: u64,
    /// The most command publishers seen at once (1: one controller; more: see the policy in
    /// `docs/protocol.md`, the first valid answer of each step wins).
    pub max_command_publishers: u64,
    /// Lockstep waits for a live controller that went on past the spin budget and blocked on
    /// the `commands-ready` event (all of them with `--wait block`, none with `spin`): how
    /// often a hybrid wait gave the CPU back.
    pub waits_blocked: u64,
}

/// Re-offer the awaited frames this often while a lockstep wait goes on: a controller that
/// subscribed after they were published (history 0) gets them within this time.
const REOFFER_EVERY: Duration = Duration::from_millis(10);

/// The longest one block on `commands-ready` while a live controller's answer is awaited: the
/// wait wakes this often to check its deadline, the stop flag and the re-offer period.
const LIVE_BLOCK_SLICE: Duration = Duration::from_millis(1);

/// Steps between two checks of the number of command publishers outside a wait.
const PUBLISHER_CHECK_EVERY_STEPS: u64 = 1024;

/// Frames kept for re-offering (and their publish times, to time each answer).
const RECENT: usize = 64;

/// Steps between two looks at the side services outside a wait: version-1 clients to refuse,
/// and late manifest subscribers to hand the manifest's history to (3.2 ms at 50 µs).
const SIDE_CHECK_EVERY_STEPS: u64 = 64;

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
    /// The run's manifest, published once on `v2/manifest` (history 1).
    manifest: Manifest,
    manifest_port: Publisher<ipc::Service, Manifest, ()>,
    /// Refuses version-1 clients (None when the version-1 services could not be opened).
    v1: Option<Refuser>,
    sensors: Publisher<ipc::Service, SensorFrame, ()>,
    commands: Subscriber<ipc::Service, CommandFrame, ()>,
    sensors_ready: Notifier<ipc::Service>,
    commands_ready: Listener<ipc::Service>,
    /// How a wait for a live controller's answer waits (`--wait`).
    wait_mode: WaitMode,
    /// The lockstep wait rule, shared with the CAN transport.
    wait: PeerWait,
    /// A stop signal ends the waits (see [`Self::set_stop_flag`]).
    stop: StopWait,
    /// Frames carry [`STATUS_LOCKSTEP`].
    lockstep: bool,
    /// This run's id, in every frame (random, nonzero).
    run_id: u32,
    pub counters: TransportCounters,
    /// Sensor publish → command arrival of the newest answer (ns), for the histograms.
    pub last_command_latency_ns: Option<u64>,
    /// Sensor publish → the controller's stamped send time of the newest answer (ns).
    pub last_controller_response_ns: Option<u64>,
    /// Time the newest publish took (ns).
    pub last_send_ns: u64,
    /// The newest step published.
    newest_step: Option<u64>,
    /// Recent frames as published, by `step % RECENT`, to re-offer them and to time each
    /// answer against its frame.
    recent: [SensorFrame; RECENT],
}

impl DaemonTransport {
    /// Creates (or opens) the services of `endpoint` and publishes `manifest` (the rig's, from
    /// `rotorhil_plant::manifest`; every frame carries its id). `wait_timeout` bounds one lockstep wait
    /// (and is the reconnect budget until [`Self::set_reconnect_timeout`]); `wait_mode` says how
    /// a wait for a live controller waits (a lost or gone one is never spun for: see
    /// [`rotorhil_rt::peer_wait`]). Refuses to start when another daemon publishes on the same
    /// prefix and rig.
    pub fn open(
        endpoint: &Endpoint,
        manifest: &Manifest,
        wait_mode: WaitMode,
        wait_timeout: Duration,
    ) -> Result<Self, OpenError> {
        let node = node(endpoint, "rotorhild")?;
        let services = Services::open(&node, endpoint)?;
        let running = || OpenError::DaemonRunning {
            prefix: endpoint.prefix.clone(),
            rig: endpoint.rig.clone(),
        };
        let sensors = services
            .sensors
            .publisher_builder()
            .create()
            .map_err(|e| match e {
                iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    running()
                }
                e => iox("sensor publisher")(e),
            })?;
        // A service another client created may allow more than one publisher: count them.
        if services.sensors.dynamic_config().number_of_publishers() > 1 {
            return Err(running());
        }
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
        let manifest_port =
            services
                .manifest
                .publisher_builder()
                .create()
                .map_err(|e| {
                    match e {
                iceoryx2::port::publisher::PublisherCreateError::ExceedsMaxSupportedPublishers => {
                    running()
                }
                e => iox("manifest publisher")(e),
            }
                })?;
        manifest_port
            .send_copy(*manifest)
            .map_err(iox("manifest publish"))?;
        let run_id = new_run_id();
        let v1 = Refuser::open(&node, endpoint, run_id).ok();
        let (sensor_service, command_service) = (services.sensors, services.commands);
        Ok(DaemonTransport {
            sensor_service,
            command_service,
            manifest: *manifest,
            manifest_port,
            v1,
            sensors,
            commands,
            sensors_ready,
            commands_ready,
            wait_mode,
            wait: PeerWait::new(wait_timeout, wait_timeout),
            stop: StopWait::default(),
            _node: node,
            lockstep: false,
            run_id,
            counters: TransportCounters {
                manifests_published: 1,
                ..TransportCounters::default()
            },
            last_command_latency_ns: None,
            last_controller_response_ns: None,
            last_send_ns: 0,
            newest_step: None,
            recent: [SensorFrame {
                step: u64::MAX,
                ..SensorFrame::default()
            }; RECENT],
        })
    }

    /// Marks the frames of a lockstep run ([`STATUS_LOCKSTEP`]), so controllers answer every
    /// frame in order instead of skipping to the newest.
    pub fn set_lockstep(&mut self, lockstep: bool) {
        self.lockstep = lockstep;
    }

    /// How long a lost controller is waited for (re-offering the awaited frames) before the run
    /// steps on without it: the daemon passes its `--connect-timeout-s`.
    pub fn set_reconnect_timeout(&mut self, timeout: Duration) {
        self.wait.reconnect_timeout = timeout;
    }

    /// The flag a stop signal sets: [`Self::wait_for_controller`] and the hold of a lost
    /// controller return within a poll (~1 ms) once it is set, a live wait within
    /// [`rotorhil_rt::peer_wait::STOP_GRACE`], so a signal is not held up by `--wait-timeout-s`
    /// or `--connect-timeout-s`.
    pub fn set_stop_flag(&mut self, stop: Arc<AtomicBool>) {
        self.stop.set_flag(stop);
    }

    /// Where the daemon stands with its controller (lockstep).
    pub fn peer(&self) -> Peer {
        self.wait.peer
    }

    /// This run's id, as the frames carry it.
    pub fn run_id(&self) -> u32 {
        self.run_id
    }

    /// Waits until a controller is connected both ways (a sensor subscriber and a command
    /// publisher besides our own ports), so a lockstep run does not start before anyone listens.
    /// False after `timeout`, or at once on a stop signal.
    pub fn wait_for_controller(&mut self, timeout: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout && !self.stop.is_set() {
            self.check_side_services();
            let subscribers = self.sensor_service.dynamic_config().number_of_subscribers();
            let publishers = self.command_service.dynamic_config().number_of_publishers();
            if subscribers >= 1 && publishers >= 1 {
                return true;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        false
    }

    /// The manifest this transport published.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Publishes `frame` with `extra_status` bits (e.g. [`STATUS_FINAL`]), this run's id, the
    /// lockstep bit and the publish time, and notifies.
    pub fn publish(&mut self, frame: &SensorFrame, extra_status: u16) {
        let t0 = now_ns();
        let mut frame = *frame;
        frame.status |= extra_status;
        if self.lockstep {
            frame.status |= STATUS_LOCKSTEP;
        }
        frame.run_id = self.run_id;
        frame.publish_monotonic_ns = t0;
        if frame.status & STATUS_FINAL == 0 {
            self.recent[(frame.step % RECENT as u64) as usize] = frame;
            self.newest_step = Some(frame.step);
        }
        if self.send(frame) {
            self.counters.frames_published += 1;
        }
        self.last_send_ns = now_ns().saturating_sub(t0);
    }

    /// Refuses version-1 clients that came or spoke, and hands the manifest to subscribers that
    /// came after it was published (iceoryx2 delivers a history when the publisher updates its
    /// connections).
    fn check_side_services(&mut self) {
        let _ = self.manifest_port.update_connections();
        if let Some(v1) = &mut self.v1 {
            v1.check();
            self.counters.v1_commands = v1.counters.commands;
            self.counters.v1_refusals = v1.counters.refusals;
        }
    }

    /// Sends and notifies, counting failures; whether the frame went out.
    fn send(&mut self, frame: SensorFrame) -> bool {
        let sent = self.sensors.send_copy(frame).is_ok();
        if !sent {
            self.counters.publish_failures += 1;
        }
        if self.sensors_ready.notify().is_err() {
            self.counters.notify_failures += 1;
        }
        sent
    }

    /// Publishes again the kept frames from `from` to the newest, as they were (a controller
    /// treats a step it answered already as a repeat and skips it).
    fn reoffer(&mut self, from: u64, newest: u64) {
        let first = from.max(newest.saturating_sub(BUFFER as u64 - 1));
        for step in first..=newest {
            let frame = self.recent[(step % RECENT as u64) as usize];
            if frame.step == step && self.send(frame) {
                self.counters.frames_reoffered += 1;
            }
        }
    }

    /// Tells controllers the run is over (a frame with [`STATUS_FINAL`] carrying the run's
    /// last step count and the manifest's id and counts, every measurement zero), and warns
    /// about extra command publishers.
    pub fn publish_final(&mut self, step: u64) {
        let last = SensorFrame {
            step,
            sensor_count: self.manifest.sensor_count,
            axis_count: self.manifest.axis_count,
            manifest_id: self.manifest.id,
            ..SensorFrame::default()
        };
        self.publish(&last, STATUS_FINAL);
        self.check_side_services();
        if self.counters.max_command_publishers > 1 {
            eprintln!(
                "rotorhild: warning: {} controllers sent commands at once; the first valid answer of each step was applied, the others counted as duplicate_step",
                self.counters.max_command_publishers
            );
        }
    }

    fn count_command_publishers(&mut self) {
        let n = self.command_service.dynamic_config().number_of_publishers() as u64;
        self.counters.max_command_publishers = self.counters.max_command_publishers.max(n);
    }

    /// Moves every received command into the sink; any command makes a gone controller waited
    /// for again, and an accepted one takes a lost or gone controller back. Returns whether any
    /// command (even a rejected one) came.
    fn drain(&mut self, sink: &mut CommandSink) -> bool {
        let (before, accepted) = (self.counters.commands_received, sink.accepted());
        while let Ok(Some(sample)) = self.commands.receive() {
            let c = *sample;
            self.counters.commands_received += 1;
            if c.version != PROTOCOL_VERSION {
                self.counters.wrong_version += 1;
                continue;
            }
            if c.axis_count != self.manifest.axis_count {
                self.counters.wrong_axis_count += 1;
                continue;
            }
            let frame = &self.recent[(c.answers_step % RECENT as u64) as usize];
            if frame.step == c.answers_step {
                let published = frame.publish_monotonic_ns;
                self.last_command_latency_ns = Some(now_ns().saturating_sub(published));
                // 0: the controller does not stamp its commands.
                if c.send_monotonic_ns >= published {
                    self.last_controller_response_ns = Some(c.send_monotonic_ns - published);
                }
            }
            sink.submit(c.answers_step, rotorhil_rt::wire::command_v2(&c));
        }
        let heard = self.counters.commands_received > before;
        if heard {
            self.wait.heard();
        }
        if sink.accepted() > accepted {
            self.wait.answered();
            self.counters.peer_returns = self.wait.taken_back;
        }
        heard
    }
}

/// A run id: random from the OS, never 0 (0 means "no run id", as on CAN).
fn new_run_id() -> u32 {
    let id = getrandom::u32().unwrap_or_else(|_| {
        // No OS randomness: the clock still differs from one start to the next.
        (now_ns() ^ (now_ns() >> 32) ^ u64::from(std::process::id())) as u32
    });
    id.max(1)
}

impl DaemonTransport {
    /// [`CommandSource::on_frame`] on the frame of the step: publishes it, takes the commands
    /// that came, and looks at the side services now and then.
    fn on_frame_v2(&mut self, frame: &SensorFrame, sink: &mut CommandSink) {
        self.publish(frame, 0);
        self.drain(sink);
        if frame.step.is_multiple_of(PUBLISHER_CHECK_EVERY_STEPS) {
            self.count_command_publishers();
        }
        if frame.step.is_multiple_of(SIDE_CHECK_EVERY_STEPS) {
            self.check_side_services();
        }
    }
}

impl CommandSource for DaemonTransport {
    fn on_frame(&mut self, frame: &SensorFrame, sink: &mut CommandSink) {
        self.on_frame_v2(frame, sink);
    }

    /// Waits for the answer to `step` by [`rotorhil_rt::peer_wait`]'s rule (the same as CAN's),
    /// or until the controller has answered a newer step (it skipped this one and never will
    /// answer it), or until a stop signal. A live controller gets `--wait-timeout-s`; a lost
    /// one holds the step until its first fresh answer or the reconnect budget since the loss;
    /// a gone one is not waited for until it sends anything. While waiting, the frames from
    /// `step` on are offered again every [`REOFFER_EVERY`], for a controller that subscribed
    /// after they went out.
    fn await_answer(&mut self, step: u64, sink: &mut CommandSink) {
        let mut start = Instant::now();
        let mut reoffered = start;
        let mut blocked = false;
        loop {
            let was = self.wait.peer;
            self.drain(sink);
            if was != Peer::Live && self.wait.peer == Peer::Live {
                // Taken back: it gets a whole --wait-timeout-s for this step.
                start = Instant::now();
            }
            let passed = sink.newest_answered().is_some_and(|n| n > step);
            if sink.has_answer(step) || passed {
                return;
            }
            let Some(deadline) = self.wait.deadline(start) else {
                // Gone and silent: step on (a dead controller does not stall the run).
                return;
            };
            let now = Instant::now();
            if self.stop.ends_wait(self.wait.peer, start, now) {
                return;
            }
            if now >= deadline {
                self.wait.expired(now);
                self.counters.wait_timeouts = self.wait.wait_timeouts;
                return;
            }
            if now.duration_since(reoffered) >= REOFFER_EVERY {
                reoffered = now;
                self.count_command_publishers();
                self.check_side_services();
                if let Some(newest) = self.newest_step {
                    self.reoffer(step, newest);
                }
            }
            let waited_ns = u64::try_from(now.duration_since(start).as_nanos()).unwrap_or(u64::MAX);
            match (self.wait.poll_pause(), self.wait_mode.phase_at(waited_ns)) {
                // A live controller within the spin budget: poll again at once, or after
                // yielding the CPU (a controller on this CPU then runs at once).
                (None, WaitPhase::Spin) => std::hint::spin_loop(),
                (None, WaitPhase::Yield) => std::thread::yield_now(),
                // Blocks until a controller notifies (or the pause ends): past the budget, and
                // always while a lost controller is held for (never spun for). The first
                // block after a spin may return at once (notifications the spin did not
                // consume); the poll above then finds nothing and the next one blocks.
                (pause, _) => {
                    if pause.is_none() && !blocked {
                        blocked = true;
                        self.counters.waits_blocked += 1;
                    }
                    let pause = pause.unwrap_or(LIVE_BLOCK_SLICE);
                    let _ = self.commands_ready.timed_wait(|_| {}, pause);
                }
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
