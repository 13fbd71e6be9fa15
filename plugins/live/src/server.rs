//! The live thread: a Foxglove WebSocket server (the maintainers' SDK, on a runtime of its own
//! with one worker) and a drain loop that turns the queued steps into channel messages. It runs
//! beside the loop and stops after it: the loop only ever touches the queue.

use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, PoisonError};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use crossbeam_channel::{Receiver, Sender};
use foxglove::schemas::{log::Level, Log, Timestamp};
use foxglove::websocket::{ChannelView, Client, ServerListener};
use foxglove::{Channel, Context, WebSocketServer};
use rotorhil_rt::control::RequestRecord;
use rotorhil_rt::histogram_log::IntervalLatency;
use rotorhil_rt::histograms::Percentiles;
use rotorhil_rt::lockstep::ScheduledEvent;
use rotorhil_rt::manifest_json::ManifestJson;
use rotorhil_schema::pb;

use crate::control::{Knobs, ViewerControl};
use crate::encode::Proto;
use crate::port::{LivePort, LiveStep, Shared};
use crate::{
    LiveError, LiveOptions, LiveOutcome, TOPIC_COMMAND, TOPIC_EVENTS, TOPIC_SENSORS, TOPIC_STATUS,
};

/// How long the drain loop sleeps when the queue is empty: the viewer's added delay.
const POLL: Duration = Duration::from_millis(1);
/// Decimated steps between two status messages (10 Hz of simulated time at 1 kHz).
const STATUS_EVERY: u64 = 100;
/// How long the end of a run waits for the viewers' connections to close.
const SHUTDOWN_GRACE: Duration = Duration::from_millis(500);
/// Messages a client's outbox holds before the SDK drops its oldest (a stalled viewer costs
/// at most this many encoded messages).
const CLIENT_BACKLOG: usize = 1024;

/// Notes a subscription to the sensor channel (for `--live-wait-s`).
struct Listener(Arc<Shared>);

impl ServerListener for Listener {
    fn on_subscribe(&self, client: Client, channel: ChannelView) {
        tracing::info!(client = ?client.id(), topic = channel.topic(), "live view: subscribed");
        if channel.topic() == TOPIC_SENSORS {
            self.0.subscribed.store(true, Ordering::Release);
        }
    }
}

/// The channels of one run, in their own SDK context (nothing else logs to this server).
struct Channels {
    sensors: Channel<Proto<pb::SensorFrame>>,
    command: Channel<Proto<pb::Command>>,
    status: Channel<Proto<pb::LiveStatus>>,
    events: Channel<Log>,
}

impl Channels {
    fn new(ctx: &Arc<Context>, manifest: &ManifestJson) -> Self {
        let names = |v: Vec<&str>| v.join(",");
        let sensor_names = names(manifest.sensors.iter().map(|s| s.name.as_str()).collect());
        let axis_names = names(manifest.axes.iter().map(|a| a.name.as_str()).collect());
        Channels {
            sensors: ctx
                .channel_builder(TOPIC_SENSORS)
                .add_metadata("sensor_m", &sensor_names)
                .add_metadata("coil_current_a", &axis_names)
                .build(),
            command: ctx
                .channel_builder(TOPIC_COMMAND)
                .add_metadata("current_a", &axis_names)
                .build(),
            status: ctx.channel_builder(TOPIC_STATUS).build(),
            events: ctx.channel_builder(TOPIC_EVENTS).build(),
        }
    }
}

/// The live thread's handle: stop it after the loop.
pub struct Live {
    shared: Arc<Shared>,
    thread: JoinHandle<Counts>,
    control: Option<Control>,
    addr: SocketAddr,
    every: u64,
    rate_hz: f64,
}

/// `--live-control`'s worker.
struct Control {
    shared: Arc<ViewerControl>,
    stop: Arc<AtomicBool>,
    worker: JoinHandle<()>,
}

/// What the drain loop logs and tells besides the steps.
struct Extras {
    requests: Option<Receiver<RequestRecord>>,
    control: Option<Arc<ViewerControl>>,
}

#[derive(Default)]
struct Counts {
    sent_steps: u64,
    events: u64,
    max_clients: usize,
}

/// Binds the server (errors name the address) and starts the live thread. `latency` receives
/// the histogram writer's interval percentiles; each is forwarded to `forward` (the status
/// printer's channel) untouched.
pub fn start(
    options: &LiveOptions,
    manifest: &ManifestJson,
    latency: Option<(Receiver<IntervalLatency>, Sender<IntervalLatency>)>,
) -> Result<(LivePort, Live), LiveError> {
    let step_hz = 1e9 / manifest.step_ns as f64;
    if !(options.rate_hz.is_finite() && options.rate_hz > 0.0 && options.rate_hz <= step_hz) {
        return Err(LiveError::Rate {
            rate_hz: options.rate_hz,
            step_hz,
        });
    }
    let every = (step_hz / options.rate_hz).round().max(1.0) as u64;
    let step_ns = manifest.step_ns;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .thread_name("rotorhil-live-io")
        .enable_all()
        .build()
        .map_err(LiveError::Runtime)?;
    let shared = Arc::new(Shared::new());
    let ctx = Context::new();
    let channels = Channels::new(&ctx, manifest);
    let manifest_text = serde_json::to_string(manifest).unwrap_or_default();
    let info = HashMap::from([
        ("rotorhil.manifest".to_owned(), manifest_text),
        (
            "rotorhil.rate_hz".to_owned(),
            format!("{}", step_hz / every as f64),
        ),
    ]);
    let mut server = WebSocketServer::new()
        .name("rotorhild")
        .bind(options.addr.ip().to_string(), options.addr.port())
        .context(&ctx)
        .server_info(info)
        .message_backlog_size(CLIENT_BACKLOG)
        .listener(Arc::new(Listener(Arc::clone(&shared))))
        .tokio_runtime(runtime.handle());
    let control = match &options.control {
        Some(handle) => {
            let stop = Arc::new(AtomicBool::new(false));
            let started = crate::control::start(handle.clone(), Arc::clone(&stop))
                .map_err(LiveError::Runtime)?;
            // The service declares its JSON request; the server's list says so too, for a
            // client that picks the encoding from there.
            server = server
                .services([started.service])
                .supported_encodings(["json"])
                .parameter_handler(started.parameters);
            Some(Control {
                shared: started.shared,
                stop,
                worker: started.worker,
            })
        }
        None => None,
    };
    let extras = Extras {
        requests: options.requests.clone(),
        control: control.as_ref().map(|c| Arc::clone(&c.shared)),
    };
    let handle = runtime.block_on(server.start()).map_err(|e| {
        if let Some(c) = &control {
            c.stop.store(true, Ordering::Release);
        }
        LiveError::Bind {
            addr: options.addr,
            detail: e.to_string(),
        }
    })?;
    let addr = SocketAddr::new(options.addr.ip(), handle.port());
    tracing::info!(
        %addr,
        every,
        control = control.is_some(),
        "live view: serving the Foxglove WebSocket protocol"
    );
    let thread_shared = Arc::clone(&shared);
    let thread = std::thread::Builder::new()
        .name("rotorhil-live".to_owned())
        .spawn(move || {
            // The channels log through the context only while it lives.
            let _ctx = ctx;
            let counts = drain(
                &thread_shared,
                &channels,
                latency,
                &extras,
                every,
                step_ns,
                &handle,
            );
            // The clients are told the server is going. A stalled one never takes the close
            // frame: past the grace its task is aborted (dropping the shutdown handle).
            runtime.block_on(async {
                let _ = tokio::time::timeout(SHUTDOWN_GRACE, handle.stop().wait()).await;
            });
            runtime.shutdown_timeout(Duration::from_secs(1));
            counts
        })
        .map_err(LiveError::Runtime)?;
    let port = LivePort::new(Arc::clone(&shared), every);
    Ok((
        port,
        Live {
            shared,
            thread,
            control,
            addr,
            every,
            rate_hz: step_hz / every as f64,
        },
    ))
}

impl Live {
    /// The address the server listens on (the port the OS chose, for port 0).
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Waits until a viewer subscribes to the sensor channel, up to `timeout` or until `stop`.
    pub fn wait_for_subscriber(
        &self,
        timeout: Duration,
        stop: &std::sync::atomic::AtomicBool,
    ) -> bool {
        let deadline = Instant::now() + timeout;
        while !self.shared.subscribed.load(Ordering::Acquire) {
            if Instant::now() >= deadline || stop.load(Ordering::Relaxed) {
                return false;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        true
    }

    /// Stops the live thread once it has sent what is queued, and reports.
    pub fn finish(self, port: LivePort) -> LiveOutcome {
        self.shared.stop.store(true, Ordering::Release);
        let counts = self.thread.join().unwrap_or_else(|_| {
            tracing::error!("the live thread panicked");
            Counts::default()
        });
        let control_on = self.control.is_some();
        let (viewer_requests, viewer_busy) = match self.control {
            Some(c) => {
                c.stop.store(true, Ordering::Release);
                if c.worker.join().is_err() {
                    tracing::error!("the live control worker panicked");
                }
                (
                    c.shared.requests.load(Ordering::Relaxed),
                    c.shared.busy.load(Ordering::Relaxed),
                )
            }
            None => (0, 0),
        };
        LiveOutcome {
            addr: self.addr.to_string(),
            rate_hz: self.rate_hz,
            every_steps: self.every,
            steps_offered: port.offered_steps,
            steps_sent: counts.sent_steps,
            steps_dropped: port.dropped_steps,
            events_sent: counts.events,
            events_dropped: port.dropped_events,
            max_clients: counts.max_clients,
            control: control_on,
            viewer_requests,
            viewer_busy,
        }
    }
}

fn percentiles(p: &Percentiles) -> pb::Percentiles {
    pb::Percentiles {
        count: p.count,
        p50: p.p50,
        p90: p.p90,
        p99: p.p99,
        p999: p.p999,
        max: p.max,
    }
}

/// Reusable messages: the drain loop allocates only while they grow.
#[derive(Default)]
struct Messages {
    frame: Proto<pb::SensorFrame>,
    command: Proto<pb::Command>,
    status: Proto<pb::LiveStatus>,
}

impl Messages {
    fn step(&mut self, c: &Channels, s: &LiveStep) {
        let t = s.frame.sim_time_ns;
        rotorhil_schema::frame_to_pb(&s.frame, &mut self.frame.0);
        c.sensors.log_with_time(&self.frame, t);
        let axes = usize::from(s.frame.axis_count).min(s.command.current_a.len());
        let m = &mut self.command.0;
        m.current_a.clear();
        m.current_a.extend_from_slice(&s.command.current_a[..axes]);
        m.injected_axis = s.injection.0 as u32;
        m.injected_a = Some(s.injection.1);
        c.command.log_with_time(&self.command, t);
        let st = &mut self.status.0;
        st.step = s.frame.step;
        st.missed_deadlines = s.missed_deadlines;
        st.late_commands = s.late_commands;
        st.safe_action_steps = s.safe_action_steps;
        st.rejected_commands = s.rejected_commands;
        st.loop_monotonic_ns = s.loop_monotonic_ns;
    }

    fn status(&mut self, c: &Channels, shared: &Shared, t: u64) {
        self.status.0.live_dropped_steps = shared.dropped_steps.load(Ordering::Relaxed);
        c.status.log_with_time(&self.status, t);
    }
}

fn event_log(e: &ScheduledEvent, step_ns: u64) -> Log {
    let t = e.step.saturating_mul(step_ns);
    Log {
        timestamp: Some(Timestamp::new(
            (t / 1_000_000_000) as u32,
            (t % 1_000_000_000) as u32,
        )),
        level: Level::Info as i32,
        message: serde_json::to_string(e).unwrap_or_else(|_| format!("{e:?}")),
        name: "rotorhild".to_owned(),
        file: String::new(),
        line: 0,
    }
}

/// A request the control API answered, as a log line: JSON of its source, the request and
/// the step it was applied at or the error.
fn request_log(r: &RequestRecord, t: u64) -> Log {
    Log {
        timestamp: Some(Timestamp::new(
            (t / 1_000_000_000) as u32,
            (t % 1_000_000_000) as u32,
        )),
        level: if r.error.is_none() {
            Level::Info
        } else {
            Level::Warning
        } as i32,
        message: serde_json::to_string(r).unwrap_or_else(|_| format!("{r:?}")),
        name: "rotorhild.control".to_owned(),
        file: String::new(),
        line: 0,
    }
}

fn knobs(f: &rotorhil_protocol::v2::SensorFrame) -> Knobs {
    Knobs {
        speed_rpm: f.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
        amb_enabled: f.status & rotorhil_protocol::STATUS_AMB_ENABLED != 0,
    }
}

fn drain(
    shared: &Shared,
    c: &Channels,
    latency: Option<(Receiver<IntervalLatency>, Sender<IntervalLatency>)>,
    extras: &Extras,
    every: u64,
    step_ns: u64,
    server: &foxglove::WebSocketServerHandle,
) -> Counts {
    let mut counts = Counts::default();
    let mut m = Messages::default();
    let mut last_t = 0;
    let (mut known, mut published) = (None, None);
    loop {
        counts.max_clients = counts.max_clients.max(server.client_count());
        // Read before draining: a stop seen here means everything queued is already there.
        let stopping = shared.stop.load(Ordering::Acquire);
        if let Some((rx, forward)) = &latency {
            while let Ok(l) = rx.try_recv() {
                m.status.0.step_compute_ns = Some(percentiles(&l.step_compute_ns));
                m.status.0.wake_lateness_ns = Some(percentiles(&l.wake_lateness_ns));
                let _ = forward.try_send(l);
            }
        }
        while let Some(e) = shared.events.pop() {
            c.events
                .log_with_time(&event_log(&e, step_ns), e.step.saturating_mul(step_ns));
            counts.events += 1;
        }
        while let Some(s) = shared.steps.pop() {
            m.step(c, &s);
            last_t = s.frame.sim_time_ns;
            counts.sent_steps += 1;
            let status = (s.frame.step / every).is_multiple_of(STATUS_EVERY);
            if status {
                m.status(c, shared, last_t);
            }
            if let Some(ctl) = &extras.control {
                let k = knobs(&s.frame);
                if known != Some(k) {
                    known = Some(k);
                    *ctl.knobs.lock().unwrap_or_else(PoisonError::into_inner) = known;
                }
                // Parameter subscribers hear of a change at the status messages' 10 Hz.
                if (status || published.is_none()) && published != known {
                    server.publish_parameter_values(k.parameters());
                    published = known;
                }
            }
        }
        if let Some(rx) = &extras.requests {
            while let Ok(r) = rx.try_recv() {
                let t = r
                    .applied_at_step
                    .map_or(last_t, |k| k.saturating_mul(step_ns));
                c.events.log_with_time(&request_log(&r, t), t);
                counts.events += 1;
            }
        }
        if stopping {
            m.status(c, shared, last_t);
            return counts;
        }
        std::thread::sleep(POLL);
    }
}
