//! Round-trip latency over iceoryx2, printed as percentiles:
//!
//! - **bare**: an iceoryx2 ping-pong between this process and a child, with the frames'
//!   payloads (112-byte sensor frame out, 40-byte command frame back) and nothing else;
//! - **rotorhil**: the real path, the daemon's transport publishing a sensor frame here and
//!   `rotorhil-ctrl` (controller B) in a child process answering it: sensor → controller →
//!   command.
//!
//! Each in two flavours: busy-poll, and blocking on the iceoryx2 event. Both sides of both
//! measurements wait the same way: `Listener::timed_wait` (1 ms on the daemon's end, 10 ms on
//! the echo's), a blocking `recvfrom` on the listener's unix datagram socket. The ratio
//! rotorhil / bare is the transport's own overhead.
//!
//! The event-wait figures depend on where the scheduler puts the two processes: on one CPU a
//! wake-up is a local context switch (~8 µs a round trip on a 2-vCPU VM); on two, each one
//! wakes a halted vCPU (~50–80 µs). `--pin same|split` fixes the placement for both
//! measurements, so runs compare like for like.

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
use rotorhil_rt::realtime::{now_ns, OverrunPolicy, RealtimeOptions};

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
    /// Measure over SocketCAN on this interface instead (e.g. vcan0, inside tools/vcan-vm).
    #[arg(long)]
    can: Option<String>,
    /// Internal: run as the bare CAN echo side on this interface.
    #[arg(long, hide = true)]
    can_pong: Option<String>,
    /// Measure one flavour only: `busy` (busy-poll) or `event` (event wait).
    #[arg(long, value_parser = ["busy", "event"])]
    only: Option<String>,
    /// Pin this process to CPU 0 and the echo / controller process to CPU 0 (`same`) or CPU 1
    /// (`split`). Busy-poll on one CPU is meaningless: use it with `--only event`.
    #[arg(long, value_parser = ["same", "split"])]
    pin: Option<String>,
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if let Some(prefix) = &args.pong {
        return pong(prefix, args.busy);
    }
    if let Some(iface) = &args.can_pong {
        return can_pong(iface);
    }
    if let Some(iface) = &args.can {
        let bare = can_bare_ping(iface, args.iterations)?;
        let ours = can_round_trip(iface, args.iterations)?;
        println!(
            "round trip over SocketCAN ({iface}, CAN FD), {} iterations each",
            args.iterations
        );
        print_line("bare raw-socket ping-pong, polling (64 B / 24 B)", &bare);
        print_line("rotorhil sensor→controller→command", &ours);
        println!(
            "  ratio rotorhil/bare: p50 {:.2}x  p99 {:.2}x",
            ours.value_at_quantile(0.5) as f64 / bare.value_at_quantile(0.5).max(1) as f64,
            ours.value_at_quantile(0.99) as f64 / bare.value_at_quantile(0.99).max(1) as f64
        );
        return Ok(());
    }
    let pin = match args.pin.as_deref() {
        Some("same") => Some(Pin { own: 0, child: 0 }),
        Some("split") => Some(Pin { own: 0, child: 1 }),
        _ => None,
    };
    if let Some(p) = pin {
        p.cpu(p.own)?;
    }
    println!(
        "round trip over iceoryx2, {} iterations each, this machine ({} CPUs){}",
        args.iterations,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        pin.map_or(String::new(), |p| format!(
            ", pinned: this process on CPU {}, the other on CPU {}",
            p.own, p.child
        ))
    );
    for busy in [true, false] {
        if args.only.as_deref().is_some_and(|o| (o == "busy") != busy) {
            continue;
        }
        let flavour = if busy { "busy-poll" } else { "event wait" };
        let bare = bare_ping(args.iterations, busy, pin)?;
        let ours = rotorhil_round_trip(args.iterations, busy, pin)?;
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

/// CPUs of this process and of the process it measures against.
#[derive(Debug, Clone, Copy)]
struct Pin {
    own: usize,
    child: usize,
}

impl Pin {
    fn cpu(&self, cpu: usize) -> anyhow::Result<()> {
        let report = rotorhil_rt::realtime::setup_current_thread(&RealtimeOptions {
            period_ns: 0,
            spin_ns: 0,
            fifo_priority: None,
            cpu: Some(cpu),
            lock_memory: false,
            overrun: OverrunPolicy::CountAndContinue,
            max_steps: None,
        });
        match report.warnings.iter().find(|w| w.contains("CPU")) {
            Some(w) => bail!("--pin: {w}"),
            None => Ok(()),
        }
    }

    /// Spawns `cmd` on the child's CPU (a child inherits the affinity of the thread that forks it).
    fn spawn(pin: Option<Pin>, cmd: &mut Command) -> anyhow::Result<Child> {
        let Some(p) = pin else {
            return Ok(cmd.spawn()?);
        };
        p.cpu(p.child)?;
        let child = cmd.spawn();
        p.cpu(p.own)?;
        Ok(child?)
    }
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
            // As `ControllerClient::next_frame` waits.
            let _ = ping_ready.timed_wait(|_| {}, Duration::from_millis(10));
        }
    }
}

fn bare_ping(iterations: u64, busy: bool, pin: Option<Pin>) -> anyhow::Result<Histogram<u64>> {
    let p = prefix(if busy { "bb" } else { "be" });
    let ports = bare_ports(&p)?;
    let mut cmd = Command::new(std::env::current_exe()?);
    cmd.args(["--pong", &p]).stdout(Stdio::null());
    if busy {
        cmd.arg("--busy");
    }
    let _child = KillOnDrop(Pin::spawn(pin, &mut cmd).context("starting the echo process")?);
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
                // As the daemon's `await_answer` waits.
                let _ = ports
                    .pong_ready
                    .timed_wait(|_| {}, Duration::from_millis(1));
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

/// The real path, timed: publish frame k through `transport` (the daemon's end), wait for the
/// answer to k; `warmup` round trips first, not recorded.
fn measure(
    transport: &mut dyn CommandSource,
    iterations: u64,
    warmup: u64,
) -> anyhow::Result<Histogram<u64>> {
    let mut sink = CommandSink::new(0, 2.5);
    let mut h = histogram();
    for k in 0..iterations + warmup {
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
        if k >= warmup {
            h.saturating_record(t1 - t0);
        }
    }
    Ok(h)
}

fn rotorhil_round_trip(
    iterations: u64,
    busy: bool,
    pin: Option<Pin>,
) -> anyhow::Result<Histogram<u64>> {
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
        Pin::spawn(pin, &mut cmd).with_context(|| format!("starting {}", ctrl.display()))?,
    );
    if !transport.wait_for_controller(Duration::from_secs(10)) {
        bail!("rotorhil-ctrl did not connect");
    }
    let h = measure(&mut transport, iterations, 1000)?;
    transport.publish_final(&SensorReadings::default());
    Ok(h)
}

fn fd_socket(iface: &str) -> anyhow::Result<socketcan::CanFdSocket> {
    use socketcan::Socket;
    socketcan::CanFdSocket::open(iface).with_context(|| format!("opening {iface}"))
}

fn fd_frame(id: u16, data: &[u8]) -> socketcan::CanFdFrame {
    use socketcan::EmbeddedFrame;
    let id = socketcan::Id::Standard(socketcan::StandardId::new(id).expect("11-bit id"));
    socketcan::CanFdFrame::new(id, data).expect("an FD payload")
}

/// The bare CAN echo: every 64-byte frame of id 0x110 answered with a 24-byte 0x210 frame
/// carrying its first 8 bytes. It polls a non-blocking socket and yields, exactly as
/// rotorhil's CAN ends do, so the two measurements wait the same way.
fn can_pong(iface: &str) -> anyhow::Result<()> {
    use socketcan::{EmbeddedFrame, Socket, SocketOptions};
    let s = fd_socket(iface)?;
    s.set_filters(&[socketcan::CanFilter::new(0x110, 0x7ff)])?;
    s.set_nonblocking(true)?;
    let mut idle = Instant::now();
    while idle.elapsed() < Duration::from_secs(5) {
        match s.read_frame() {
            Ok(f) => {
                let mut back = [0u8; 24];
                back[..8].copy_from_slice(&f.data()[..8]);
                s.write_frame(&fd_frame(0x210, &back))?;
                idle = Instant::now();
            }
            Err(_) => std::thread::yield_now(),
        }
    }
    Ok(())
}

fn can_bare_ping(iface: &str, iterations: u64) -> anyhow::Result<Histogram<u64>> {
    use socketcan::{EmbeddedFrame, Socket, SocketOptions};
    let s = fd_socket(iface)?;
    s.set_filters(&[socketcan::CanFilter::new(0x210, 0x7ff)])?;
    s.set_nonblocking(true)?;
    let _child = KillOnDrop(
        Command::new(std::env::current_exe()?)
            .args(["--can-pong", iface])
            .spawn()?,
    );
    std::thread::sleep(Duration::from_millis(500));
    let mut h = histogram();
    for k in 0..iterations + 100 {
        let mut out = [0u8; 64];
        out[..8].copy_from_slice(&k.to_le_bytes());
        let t0 = now_ns();
        s.write_frame(&fd_frame(0x110, &out))?;
        let start = Instant::now();
        loop {
            match s.read_frame() {
                Ok(f) if f.data()[..8] == k.to_le_bytes() => break,
                Ok(_) => {}
                Err(_) if start.elapsed() > Duration::from_secs(2) => bail!("no echo of {k}"),
                Err(_) => std::thread::yield_now(),
            }
        }
        if k >= 100 {
            h.saturating_record(now_ns() - t0);
        }
    }
    Ok(h)
}

fn can_round_trip(iface: &str, iterations: u64) -> anyhow::Result<Histogram<u64>> {
    use std::io::BufRead;
    let mut transport = rotorhil_socketcan::DaemonCan::open(
        iface,
        rotorhil_socketcan::Layout::Fd,
        1,
        Duration::from_secs(2),
    )?;
    let ctrl = std::env::current_exe()?.with_file_name("rotorhil-ctrl");
    let mut child = Command::new(&ctrl)
        .args([
            "--controller",
            "B",
            "--transport",
            &format!("can:{iface}"),
            "--timeout-s",
            "5",
        ])
        .stderr(Stdio::piped())
        .spawn()
        .with_context(|| format!("starting {}", ctrl.display()))?;
    let mut lines = std::io::BufReader::new(child.stderr.take().expect("stderr"));
    let mut line = String::new();
    while !line.contains("ready") {
        line.clear();
        if lines.read_line(&mut line)? == 0 {
            bail!("rotorhil-ctrl ended before it was ready");
        }
    }
    let _child = KillOnDrop(child);
    let h = measure(&mut transport, iterations, 100)?;
    transport.publish_final(iterations + 100);
    Ok(h)
}
