//! The real path, timed step by step: the daemon's transport publishes a sensor frame here and
//! `rotorhil-ctrl` (controller B) in a child process answers it: sensor → controller → command.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use hdrhistogram::Histogram;
use rotorhil_iceoryx2::{DaemonTransport, Endpoint, WaitMode};
use rotorhil_protocol::{v2, STATUS_AMB_ENABLED};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::CommandSource;
use rotorhil_rt::realtime::now_ns;

use crate::cpu;
use crate::support::{histogram, prefix, Pin};

/// Publish frame k through `transport` (the daemon's end), wait for the answer to k; `warmup`
/// round trips first, not recorded. Returns the latencies and when the recorded part began
/// (with this process's CPU time then).
pub fn measure(
    transport: &mut dyn CommandSource,
    manifest: &v2::Manifest,
    iterations: u64,
    warmup: u64,
) -> anyhow::Result<(Histogram<u64>, Instant, std::time::Duration)> {
    let mut sink = CommandSink::new(0, 2.5);
    let mut h = histogram();
    let (mut t_start, mut own_start) = (Instant::now(), cpu::own());
    for k in 0..iterations + warmup {
        if k == warmup {
            (t_start, own_start) = (Instant::now(), cpu::own());
        }
        let r = v2::SensorFrame {
            step: k,
            sim_time_ns: k * 50_000,
            status: STATUS_AMB_ENABLED,
            // A frame of the run's manifest: a client checks its id and counts.
            sensor_count: manifest.sensor_count,
            axis_count: manifest.axis_count,
            manifest_id: manifest.id,
            ..v2::SensorFrame::default()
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
    Ok((h, t_start, own_start))
}

/// Round trips of the real path, the CPU each side used, and how many waits blocked.
pub struct Measured {
    pub latency: Histogram<u64>,
    pub own: cpu::Used,
    pub controller: cpu::Used,
    pub waits_blocked: u64,
}

pub fn round_trip(iterations: u64, wait: WaitMode, pin: Option<Pin>) -> anyhow::Result<Measured> {
    let p = prefix(&format!("r{}", crate::bare::tag(wait)));
    let endpoint = Endpoint {
        rig: "rk4".into(),
        prefix: p.clone(),
    };
    let manifest = rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin()?);
    let mut transport = DaemonTransport::open(&endpoint, &manifest, wait, Duration::from_secs(1))?;
    let ctrl = std::env::current_exe()?.with_file_name("rotorhil-ctrl");
    let mut cmd = Command::new(&ctrl);
    cmd.args([
        "--controller",
        "B",
        "--iceoryx2-prefix",
        &p,
        "--timeout-s",
        "5",
        "--wait",
        &wait.to_string(),
    ])
    .stderr(Stdio::null());
    let child = cpu::Timed::new(
        Pin::spawn(pin, &mut cmd).with_context(|| format!("starting {}", ctrl.display()))?,
    );
    if !transport.wait_for_controller(Duration::from_secs(10)) {
        bail!("rotorhil-ctrl did not connect");
    }
    let (latency, t_start, own_start) = measure(&mut transport, &manifest, iterations, 1000)?;
    let own = cpu::Used {
        status: None,
        cpu: cpu::own().saturating_sub(own_start),
        wall: t_start.elapsed(),
    };
    transport.publish_final(0);
    let controller = child.reap(Instant::now() + Duration::from_secs(5));
    Ok(Measured {
        latency,
        own,
        controller,
        waits_blocked: transport.counters.waits_blocked,
    })
}
