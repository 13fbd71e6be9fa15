//! The round trip over SocketCAN (inside tools/vcan-vm): a bare raw-socket ping-pong beside
//! rotorhil's CAN ends, each waiting by the same [`WaitMode`].

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use hdrhistogram::Histogram;
use rotorhil_iceoryx2::WaitMode;
use rotorhil_rt::realtime::now_ns;

use crate::support::{histogram, KillOnDrop};

fn fd_socket(iface: &str) -> anyhow::Result<socketcan::CanFdSocket> {
    use socketcan::Socket;
    socketcan::CanFdSocket::open(iface).with_context(|| format!("opening {iface}"))
}

fn fd_frame(id: u16, data: &[u8]) -> socketcan::CanFdFrame {
    use socketcan::EmbeddedFrame;
    let id = socketcan::Id::Standard(socketcan::StandardId::new(id).expect("11-bit id"));
    socketcan::CanFdFrame::new(id, data).expect("an FD payload")
}

/// One read of a non-blocking socket waiting by `wait`, as rotorhil's CAN ends wait: a
/// yielding read while spinning, a `poll(2)` of up to 1 ms past the budget.
fn read(
    s: &socketcan::CanFdSocket,
    wait: WaitMode,
    waited: Duration,
) -> Option<socketcan::CanAnyFrame> {
    use socketcan::Socket;
    if wait.spins_at(waited.as_nanos() as u64) {
        match s.read_frame() {
            Ok(f) => Some(f),
            Err(_) => {
                std::thread::yield_now();
                None
            }
        }
    } else {
        rotorhil_socketcan::read_blocking(s, Duration::from_millis(1))
    }
}

/// The bare CAN echo: every 64-byte frame of id 0x110 answered with a 24-byte 0x210 frame
/// carrying its first 8 bytes.
pub fn pong(iface: &str, wait: WaitMode) -> anyhow::Result<()> {
    use socketcan::{EmbeddedFrame, Socket, SocketOptions};
    let s = fd_socket(iface)?;
    s.set_filters(&[socketcan::CanFilter::new(0x110, 0x7ff)])?;
    s.set_nonblocking(true)?;
    let mut idle = Instant::now();
    while idle.elapsed() < Duration::from_secs(5) {
        if let Some(f) = read(&s, wait, idle.elapsed()) {
            let mut back = [0u8; 24];
            back[..8].copy_from_slice(&f.data()[..8]);
            s.write_frame(&fd_frame(0x210, &back))?;
            idle = Instant::now();
        }
    }
    Ok(())
}

pub fn bare_ping(iface: &str, iterations: u64, wait: WaitMode) -> anyhow::Result<Histogram<u64>> {
    use socketcan::{EmbeddedFrame, Socket, SocketOptions};
    let s = fd_socket(iface)?;
    s.set_filters(&[socketcan::CanFilter::new(0x210, 0x7ff)])?;
    s.set_nonblocking(true)?;
    let _child = KillOnDrop(
        Command::new(std::env::current_exe()?)
            .args(["--can-pong", iface, "--pong-wait", &wait.to_string()])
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
            match read(&s, wait, start.elapsed()) {
                Some(f) if f.data()[..8] == k.to_le_bytes() => break,
                _ if start.elapsed() > Duration::from_secs(2) => bail!("no echo of {k}"),
                _ => {}
            }
        }
        if k >= 100 {
            h.saturating_record(now_ns() - t0);
        }
    }
    Ok(h)
}

pub fn round_trip(iface: &str, iterations: u64, wait: WaitMode) -> anyhow::Result<Histogram<u64>> {
    use std::io::BufRead;
    let manifest = rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin()?);
    let mut transport = rotorhil_socketcan::DaemonCan::open(
        iface,
        rotorhil_socketcan::Layout::Fd,
        1,
        Duration::from_secs(2),
        &manifest,
    )?;
    transport.set_wait_mode(wait);
    let ctrl = std::env::current_exe()?.with_file_name("rotorhil-ctrl");
    let mut child = Command::new(&ctrl)
        .args([
            "--controller",
            "B",
            "--transport",
            &format!("can:{iface}"),
            "--timeout-s",
            "5",
            "--wait",
            &wait.to_string(),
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
    if !transport.wait_for_controller(Duration::from_secs(10)) {
        bail!("rotorhil-ctrl did not answer the HELLO");
    }
    let (h, _, _) = crate::transport::measure(&mut transport, &manifest, iterations, 100)?;
    transport.publish_final(iterations + 100);
    Ok(h)
}
