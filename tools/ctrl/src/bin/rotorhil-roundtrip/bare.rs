//! The bare iceoryx2 ping-pong: this process publishes a 112-byte frame, a child echoes a
//! 40-byte one, nothing else. Both sides wait by the same [`WaitMode`] as rotorhil's ends do.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use rotorhil_iceoryx2::{CommandFrame, Endpoint, SensorFrame, WaitMode, WaitPhase};
use rotorhil_rt::realtime::now_ns;

use crate::cpu;
use crate::support::{histogram, prefix, Pin};

struct Ports {
    _node: Node<ipc::Service>,
    ping: iceoryx2::port::publisher::Publisher<ipc::Service, SensorFrame, ()>,
    pong: iceoryx2::port::subscriber::Subscriber<ipc::Service, CommandFrame, ()>,
    ping_ready: iceoryx2::port::notifier::Notifier<ipc::Service>,
    pong_ready: iceoryx2::port::listener::Listener<ipc::Service>,
}

fn node(prefix: &str) -> anyhow::Result<Node<ipc::Service>> {
    let config = rotorhil_iceoryx2::config(&Endpoint {
        rig: "bench".into(),
        prefix: prefix.into(),
    })?;
    NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| anyhow::anyhow!("{e:?}"))
}

fn name(s: &str) -> anyhow::Result<ServiceName> {
    ServiceName::new(s).map_err(|e| anyhow::anyhow!("{e:?}"))
}

macro_rules! iox {
    ($e:expr) => {
        $e.map_err(|e| anyhow::anyhow!("{e:?}"))?
    };
}

fn ports(prefix: &str) -> anyhow::Result<Ports> {
    let node = node(prefix)?;
    let ping = iox!(iox!(node
        .service_builder(&name("bench/ping")?)
        .publish_subscribe::<SensorFrame>()
        .open_or_create())
    .publisher_builder()
    .create());
    let pong = iox!(iox!(node
        .service_builder(&name("bench/pong")?)
        .publish_subscribe::<CommandFrame>()
        .open_or_create())
    .subscriber_builder()
    .create());
    let ping_ready = iox!(iox!(node
        .service_builder(&name("bench/ping-ready")?)
        .event()
        .open_or_create())
    .notifier_builder()
    .create());
    let pong_ready = iox!(iox!(node
        .service_builder(&name("bench/pong-ready")?)
        .event()
        .open_or_create())
    .listener_builder()
    .create());
    Ok(Ports {
        _node: node,
        ping,
        pong,
        ping_ready,
        pong_ready,
    })
}

/// The echo side: every ping frame answered at once with a command frame, waiting between
/// frames by `wait` (as `ControllerClient::next_frame` does: 10 ms slices once it blocks).
pub fn pong(prefix: &str, wait: WaitMode) -> anyhow::Result<()> {
    let node = node(prefix)?;
    let ping = iox!(iox!(node
        .service_builder(&name("bench/ping")?)
        .publish_subscribe::<SensorFrame>()
        .open_or_create())
    .subscriber_builder()
    .create());
    let pong = iox!(iox!(node
        .service_builder(&name("bench/pong")?)
        .publish_subscribe::<CommandFrame>()
        .open_or_create())
    .publisher_builder()
    .create());
    let ping_ready = iox!(iox!(node
        .service_builder(&name("bench/ping-ready")?)
        .event()
        .open_or_create())
    .listener_builder()
    .create());
    let pong_ready = iox!(iox!(node
        .service_builder(&name("bench/pong-ready")?)
        .event()
        .open_or_create())
    .notifier_builder()
    .create());
    let mut idle = Instant::now();
    loop {
        let mut got = false;
        while let Some(s) = iox!(ping.receive()) {
            got = true;
            let f = *s;
            iox!(pong.send_copy(CommandFrame::new(f.step, &[0.0, 0.0], 0)));
            let _ = pong_ready.notify();
        }
        if got {
            idle = Instant::now();
        } else if idle.elapsed() > Duration::from_secs(5) {
            return Ok(());
        }
        if !got {
            pause(wait, idle.elapsed(), || {
                let _ = ping_ready.timed_wait(|_| {}, Duration::from_millis(10));
            });
        }
    }
}

/// Round trips of the bare ping-pong, and the CPU each side used during them.
pub struct Measured {
    pub latency: Histogram<u64>,
    pub own: cpu::Used,
    pub echo: cpu::Used,
}

pub fn ping(iterations: u64, wait: WaitMode, pin: Option<Pin>) -> anyhow::Result<Measured> {
    let p = prefix(&format!("b{}", tag(wait)));
    let ports = ports(&p)?;
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.args(["--pong", &p, "--pong-wait", &wait.to_string()])
        .stdout(Stdio::null());
    let child = cpu::Timed::new(Pin::spawn(pin, &mut cmd).context("starting the echo process")?);
    let mut h = histogram();
    // Warm up until the echo answers, then measure.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut k = 0u64;
    let mut measured = 0;
    let (mut t_start, mut own_start) = (Instant::now(), cpu::own());
    while measured < iterations {
        if Instant::now() > deadline && measured == 0 {
            bail!("the echo process never answered");
        }
        if k == 1000 {
            (t_start, own_start) = (Instant::now(), cpu::own());
        }
        let t0 = now_ns();
        iox!(ports.ping.send_copy(SensorFrame {
            step: k,
            ..SensorFrame::default()
        }));
        let _ = ports.ping_ready.notify();
        let start = Instant::now();
        let mut answered = false;
        while start.elapsed() < Duration::from_millis(100) {
            if let Some(s) = iox!(ports.pong.receive()) {
                if s.answers_step == k {
                    answered = true;
                    break;
                }
                continue;
            }
            // As the daemon's `await_answer` waits.
            pause(wait, start.elapsed(), || {
                let _ = ports
                    .pong_ready
                    .timed_wait(|_| {}, Duration::from_millis(1));
            });
        }
        let t1 = now_ns();
        if answered && k >= 1000 {
            h.saturating_record(t1 - t0);
            measured += 1;
        }
        k += 1;
    }
    let own = cpu::Used {
        status: None,
        cpu: cpu::own().saturating_sub(own_start),
        wall: t_start.elapsed(),
    };
    // The echo ends 5 s after the last frame: kill it now (its CPU time is kept).
    let echo = child.reap(Instant::now());
    Ok(Measured {
        latency: h,
        own,
        echo,
    })
}

/// Between two polls, as rotorhil's ends pause: spin, yield, or `block()`.
fn pause(wait: WaitMode, waited: Duration, block: impl FnOnce()) {
    match wait.phase_at(waited.as_nanos() as u64) {
        WaitPhase::Spin => std::hint::spin_loop(),
        WaitPhase::Yield => std::thread::yield_now(),
        WaitPhase::Block => block(),
    }
}

/// A short tag of a mode for prefixes.
pub fn tag(wait: WaitMode) -> &'static str {
    match wait {
        WaitMode::Block => "k",
        WaitMode::Spin => "s",
        WaitMode::Hybrid { .. } => "h",
    }
}
