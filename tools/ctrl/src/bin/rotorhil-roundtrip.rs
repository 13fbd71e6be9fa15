//! Round-trip latency over iceoryx2, printed as percentiles:
//!
//! - **bare**: an iceoryx2 ping-pong between this process and a child, with the frames'
//!   payloads (112-byte sensor frame out, 40-byte command frame back) and nothing else;
//! - **rotorhil**: the real path, the daemon's transport publishing a sensor frame here and
//!   `rotorhil-ctrl` (controller B) in a child process answering it: sensor → controller →
//!   command.
//!
//! Each in two flavours: busy-poll, and blocking on the iceoryx2 event (the WaitSet path).
//! The ratio rotorhil / bare is the transport's own overhead.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use clap::Parser;
use hdrhistogram::Histogram;
use iceoryx2::prelude::*;
use rotorhil_iceoryx2::{CommandFrame, DaemonTransport, Endpoint, SensorFrame};
use rotorhil_plant::plant::SensorReadings;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::CommandSource;
use rotorhil_rt::realtime::now_ns;

#[derive(Debug, Parser)]
#[command(
    name = "rotorhil-roundtrip",
    about = "Round-trip latency over iceoryx2: rotorhil's transport beside a bare ping-pong"
)]
struct Args {
    /// Round trips per measurement.
    #[arg(long, default_value_t = 20_000)]
    iterations: u64,
    /// Internal: run as the bare ping-pong's echo side under this prefix.
    #[arg(long, hide = true)]
    pong: Option<String>,
    /// Internal: the echo side busy-polls.
    #[arg(long, hide = true)]
    busy: bool,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if let Some(prefix) = &args.pong {
        return pong(prefix, args.busy);
    }
    println!(
        "round trip over iceoryx2, {} iterations each, this machine ({} CPUs)",
        args.iterations,
        std::thread::available_parallelism().map_or(0, |n| n.get())
    );
    for busy in [true, false] {
        let flavour = if busy { "busy-poll" } else { "event wait" };
        let bare = bare_ping(args.iterations, busy)?;
        let ours = rotorhil_round_trip(args.iterations, busy)?;
        print_line(&format!("bare ping-pong, {flavour}"), &bare);
        print_line(
            &format!("rotorhil sensor→controller→command, {flavour}"),
            &ours,
        );
        println!(
            "  ratio rotorhil/bare: p50 {:.2}x  p99 {:.2}x",
            ours.value_at_quantile(0.5) as f64 / bare.value_at_quantile(0.5).max(1) as f64,
            ours.value_at_quantile(0.99) as f64 / bare.value_at_quantile(0.99).max(1) as f64
        );
    }
    Ok(())
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 10_000_000_000, 3).expect("static bounds")
}

fn print_line(name: &str, h: &Histogram<u64>) {
    println!(
        "{name:<48} p50 {:>7.2} µs  p90 {:>7.2} µs  p99 {:>7.2} µs  p99.9 {:>8.2} µs  max {:>9.2} µs",
        h.value_at_quantile(0.5) as f64 / 1e3,
        h.value_at_quantile(0.9) as f64 / 1e3,
        h.value_at_quantile(0.99) as f64 / 1e3,
        h.value_at_quantile(0.999) as f64 / 1e3,
        h.max() as f64 / 1e3
    );
}

fn prefix(tag: &str) -> String {
    format!("rtbench{}{tag}", std::process::id())
}

struct KillOnDrop(Child);
impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

struct BarePorts {
    _node: Node<ipc::Service>,
    ping: iceoryx2::port::publisher::Publisher<ipc::Service, SensorFrame, ()>,
    pong: iceoryx2::port::subscriber::Subscriber<ipc::Service, CommandFrame, ()>,
    ping_ready: iceoryx2::port::notifier::Notifier<ipc::Service>,
    pong_ready: iceoryx2::port::listener::Listener<ipc::Service>,
}

fn bare_node(prefix: &str) -> anyhow::Result<Node<ipc::Service>> {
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

fn bare_ports(prefix: &str) -> anyhow::Result<BarePorts> {
    let node = bare_node(prefix)?;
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
    Ok(BarePorts {
        _node: node,
        ping,
        pong,
        ping_ready,
        pong_ready,
    })
}

/// The echo side: every ping frame answered at once with a command frame.
fn pong(prefix: &str, busy: bool) -> anyhow::Result<()> {
    let node = bare_node(prefix)?;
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
            iox!(pong.send_copy(CommandFrame::new(f.step, 0.0, 0.0, 0)));
            let _ = pong_ready.notify();
        }
        if got {
            idle = Instant::now();
        } else if idle.elapsed() > Duration::from_secs(5) {
            return Ok(());
        }
        if !busy {
            let _ = ping_ready.timed_wait(|_| {}, Duration::from_millis(10));
        }
    }
}

fn bare_ping(iterations: u64, busy: bool) -> anyhow::Result<Histogram<u64>> {
    let p = prefix(if busy { "bb" } else { "be" });
    let ports = bare_ports(&p)?;
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.args(["--pong", &p]).stdout(Stdio::null());
    if busy {
        cmd.arg("--busy");
    }
    let _child = KillOnDrop(cmd.spawn().context("starting the echo process")?);
    let mut h = histogram();
    // Warm up until the echo answers, then measure.
    let deadline = Instant::now() + Duration::from_secs(10);
    let mut k = 0u64;
    let mut measured = 0;
    while measured < iterations {
        if Instant::now() > deadline && measured == 0 {
            bail!("the echo process never answered");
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
            if !busy {
                let _ = ports
                    .pong_ready
                    .timed_wait(|_| {}, Duration::from_millis(10));
            }
        }
        let t1 = now_ns();
        if answered && k >= 1000 {
            h.saturating_record(t1 - t0);
            measured += 1;
        }
        k += 1;
    }
    Ok(h)
}

fn rotorhil_round_trip(iterations: u64, busy: bool) -> anyhow::Result<Histogram<u64>> {
    let p = prefix(if busy { "rb" } else { "re" });
    let endpoint = Endpoint {
        rig: "rk4".into(),
        prefix: p.clone(),
    };
    let mut transport = DaemonTransport::open(&endpoint, busy, Duration::from_secs(1))?;
    let ctrl = std::env::current_exe()?.with_file_name("rotorhil-ctrl");
    let mut cmd = Command::new(&ctrl);
    cmd.args([
        "--controller",
        "B",
        "--iceoryx2-prefix",
        &p,
        "--timeout-s",
        "5",
    ])
    .stderr(Stdio::null());
    if busy {
        cmd.arg("--busy-poll");
    }
    let _child = KillOnDrop(
        cmd.spawn()
            .with_context(|| format!("starting {}", ctrl.display()))?,
    );
    if !transport.wait_for_controller(Duration::from_secs(10)) {
        bail!("rotorhil-ctrl did not connect");
    }
    let mut sink = CommandSink::new(0, 2.5);
    let mut h = histogram();
    for k in 0..iterations + 1000 {
        let r = SensorReadings {
            step: k,
            time_ns: k * 50_000,
            amb_enabled: true,
            ..SensorReadings::default()
        };
        let t0 = now_ns();
        sink.published(k);
        transport.on_frame(&r, &mut sink);
        if !sink.has_answer(k) {
            transport.await_answer(k, &mut sink);
        }
        let t1 = now_ns();
        if !sink.has_answer(k) {
            bail!("no answer to step {k}");
        }
        let _ = sink.command_for(k);
        if k >= 1000 {
            h.saturating_record(t1 - t0);
        }
    }
    transport.publish_final(&SensorReadings::default());
    Ok(h)
}
