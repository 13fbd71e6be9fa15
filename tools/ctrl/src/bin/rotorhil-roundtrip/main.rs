//! `rotorhil-roundtrip`: how fast an external controller can close the loop, for each wait mode
//! (`block`, `spin`, `hybrid`; see `docs/protocol.md`, "Waiting"), in one run:
//!
//! - **bare**: an iceoryx2 ping-pong between this process and a child, with the frames'
//!   payloads (112-byte sensor frame out, 40-byte command frame back) and nothing else;
//! - **rotorhil**: the real path, the daemon's transport publishing a sensor frame here and
//!   `rotorhil-ctrl` (controller B) in a child process answering it: sensor → controller →
//!   command. The ratio rotorhil / bare is the transport's own overhead;
//! - **lockstep**: whole runs of `rotorhild --mode lockstep --controller external` against
//!   `rotorhil-ctrl`, the C firmware and the Python controller, with the real-time factor and
//!   the CPU time of each side (see [`lockstep`]).
//!
//! Both sides of every measurement wait the same way. Past a spin budget (or at once with
//! `block`) that is `Listener::timed_wait`, a blocking `recvfrom` on the listener's unix
//! datagram socket. Its cost depends on where the scheduler puts the two processes: on one CPU
//! a wake-up is a local context switch (~8 µs a round trip on a 2-vCPU VM); on two, each one
//! wakes a halted vCPU (~50–80 µs). `--pin same|split` fixes the placement for the round trips,
//! so runs compare like for like (spinning on one CPU is meaningless: `--waits block` there).

mod bare;
mod can;
mod cpu;
mod lockstep;
mod support;
mod transport;

use clap::Parser;
use rotorhil_iceoryx2::WaitMode;

use crate::support::{loadavg, print_line, Pin};

#[derive(Debug, Parser)]
#[command(
    name = "rotorhil-roundtrip",
    about = "Round trips and lockstep runs over iceoryx2 for each wait mode: rotorhil beside a bare ping-pong"
)]
struct Args {
    /// Round trips per measurement.
    #[arg(long, default_value_t = 20_000)]
    iterations: u64,
    /// The wait modes to measure, comma-separated (block, spin, hybrid, hybrid:<N>us).
    #[arg(long, value_delimiter = ',', default_value = "block,spin,hybrid", value_parser = wait_mode)]
    waits: Vec<WaitMode>,
    /// Simulated seconds of each lockstep run.
    #[arg(long, default_value_t = 10.0)]
    duration_s: f64,
    /// The external controllers of the lockstep runs, comma-separated (ctrl, firmware, python);
    /// one that is not built or installed is skipped with a note.
    #[arg(long, value_delimiter = ',', default_value = "ctrl,firmware,python", value_parser = lockstep::Controller::parse)]
    controllers: Vec<lockstep::Controller>,
    /// Only the round trips (no lockstep runs).
    #[arg(long, conflicts_with = "lockstep_only")]
    no_lockstep: bool,
    /// Only the lockstep runs (no round trips).
    #[arg(long)]
    lockstep_only: bool,
    /// The Python interpreter of the Python controller.
    #[arg(long, default_value = "python3")]
    python: String,
    /// Pin this process to CPU 0 and the echo / controller process to CPU 0 (`same`) or CPU 1
    /// (`split`), for the round trips.
    #[arg(long, value_parser = ["same", "split"])]
    pin: Option<String>,
    /// Measure over SocketCAN on this interface instead (e.g. vcan0, inside tools/vcan-vm).
    #[arg(long)]
    can: Option<String>,
    /// Internal: run as the bare ping-pong's echo side under this prefix.
    #[arg(long, hide = true)]
    pong: Option<String>,
    /// Internal: run as the bare CAN echo side on this interface.
    #[arg(long, hide = true)]
    can_pong: Option<String>,
    /// Internal: how the echo side waits.
    #[arg(long, hide = true, default_value_t = WaitMode::DEFAULT, value_parser = wait_mode)]
    pong_wait: WaitMode,
}

/// The one wait-spec parser of every end (`rotorhil_protocol::wait`).
fn wait_mode(s: &str) -> Result<WaitMode, String> {
    WaitMode::parse(s).map_err(|e| e.to_string())
}

fn ratio_line(ours: &hdrhistogram::Histogram<u64>, bare: &hdrhistogram::Histogram<u64>) {
    println!(
        "  ratio rotorhil/bare: p50 {:.2}x  p99 {:.2}x",
        ours.value_at_quantile(0.5) as f64 / bare.value_at_quantile(0.5).max(1) as f64,
        ours.value_at_quantile(0.99) as f64 / bare.value_at_quantile(0.99).max(1) as f64
    );
}

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    if let Some(prefix) = &args.pong {
        return bare::pong(prefix, args.pong_wait);
    }
    if let Some(iface) = &args.can_pong {
        return can::pong(iface, args.pong_wait);
    }
    if let Some(iface) = &args.can {
        println!(
            "round trip over SocketCAN ({iface}, CAN FD), {} iterations each, loadavg {}",
            args.iterations,
            loadavg()
        );
        for &wait in &args.waits {
            let bare = can::bare_ping(iface, args.iterations, wait)?;
            let ours = can::round_trip(iface, args.iterations, wait)?;
            print_line(&format!("bare raw-socket ping-pong, {wait}"), &bare);
            print_line(
                &format!("rotorhil sensor→controller→command, {wait}"),
                &ours,
            );
            ratio_line(&ours, &bare);
        }
        return Ok(());
    }
    if !args.lockstep_only {
        round_trips(&args)?;
    }
    if !args.no_lockstep {
        let programs = lockstep::Programs::beside_this(args.python.clone())?;
        lockstep::bench(&programs, args.duration_s, &args.waits, &args.controllers)?;
    }
    Ok(())
}

fn round_trips(args: &Args) -> anyhow::Result<()> {
    let pin = match args.pin.as_deref() {
        Some("same") => Some(Pin { own: 0, child: 0 }),
        Some("split") => Some(Pin { own: 0, child: 1 }),
        _ => None,
    };
    if let Some(p) = pin {
        p.cpu(p.own)?;
    }
    println!(
        "round trip over iceoryx2, {} iterations each, this machine ({} CPUs){}, loadavg {}",
        args.iterations,
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        pin.map_or(String::new(), |p| format!(
            ", pinned: this process on CPU {}, the other on CPU {}",
            p.own, p.child
        )),
        loadavg()
    );
    println!("  CPU: user+sys of each side over its measured wall time (100 % = one core)");
    for &wait in &args.waits {
        let bare = bare::ping(args.iterations, wait, pin)?;
        let ours = transport::round_trip(args.iterations, wait, pin)?;
        print_line(&format!("bare ping-pong, {wait}"), &bare.latency);
        println!(
            "  CPU: ping {:.0} %, echo {:.0} % (its whole life)",
            bare.own.percent(),
            bare.echo.percent()
        );
        print_line(
            &format!("rotorhil sensor→controller→command, {wait}"),
            &ours.latency,
        );
        println!(
            "  CPU: daemon end {:.0} %, rotorhil-ctrl {:.0} % (its whole life); waits that blocked: {} of {}",
            ours.own.percent(),
            ours.controller.percent(),
            ours.waits_blocked,
            args.iterations + 1000
        );
        ratio_line(&ours.latency, &bare.latency);
    }
    Ok(())
}
