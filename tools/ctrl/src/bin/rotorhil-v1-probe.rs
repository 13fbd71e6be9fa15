//! `rotorhil-v1-probe`: a client of protocol version 1, kept to prove that the daemon refuses
//! such clients clearly (see `rotorhil_iceoryx2::v1`). It opens the version-1 services with the
//! version-1 types, as rotorhil-ctrl of version 1 did, and waits for a frame; with `--send` it
//! then sends one version-1 command (as a controller answering that frame would) and waits
//! for the answer to it. A frame of another
//! version ends it with "protocol version N, this client speaks 1" (exit status 2); a
//! version-1 frame (a version-1 daemon) with exit status 0.

use std::process::ExitCode;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rotorhil_iceoryx2::{v1, Endpoint};
use rotorhil_protocol::{CommandFrame, PROTOCOL_VERSION};

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let mut prefix = "rotorhil".to_owned();
    let mut rig = "rk4".to_owned();
    let mut send = false;
    let mut it = args.iter();
    while let Some(a) = it.next() {
        match a.as_str() {
            "--iceoryx2-prefix" => prefix = it.next().cloned().unwrap_or_default(),
            "--rig" => rig = it.next().cloned().unwrap_or_default(),
            "--send" => send = true,
            other => {
                eprintln!("rotorhil-v1-probe: error: unknown argument {other} (expected --iceoryx2-prefix P, --rig NAME, --send)");
                return ExitCode::from(64);
            }
        }
    }
    match probe(&Endpoint { rig, prefix }, send) {
        Ok(None) => {
            println!("rotorhil-v1-probe: a version-{PROTOCOL_VERSION} frame: the daemon speaks version 1");
            ExitCode::SUCCESS
        }
        Ok(Some(version)) => {
            eprintln!("rotorhil-v1-probe: error: {}", v1::refusal_message(version));
            ExitCode::from(2)
        }
        Err(e) => {
            eprintln!("rotorhil-v1-probe: error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// The version of the first frame when it is not 1 (None when it is).
fn probe(endpoint: &Endpoint, send: bool) -> Result<Option<u16>, String> {
    let config = rotorhil_iceoryx2::config(endpoint).map_err(|e| e.to_string())?;
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .map_err(|e| format!("node: {e:?}"))?;
    let services = v1::Services::open(&node, endpoint).map_err(|e| e.to_string())?;
    let sensors = services
        .sensors
        .subscriber_builder()
        .create()
        .map_err(|e| format!("subscriber: {e:?}"))?;
    let commands = services
        .commands
        .publisher_builder()
        .create()
        .map_err(|e| format!("publisher: {e:?}"))?;
    let next_frame = || -> Result<u16, String> {
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(10) {
            if let Some(f) = sensors.receive().map_err(|e| format!("receive: {e:?}"))? {
                return Ok(f.version);
            }
            std::thread::sleep(Duration::from_millis(1));
        }
        Err("no frame within 10 s".into())
    };
    let mut version = next_frame()?;
    if send {
        // The first frame says the daemon is up and its command subscriber exists (a command
        // sent before would be lost: no history). The daemon then reads the command from this
        // process's memory and answers it: that answer is waited for, so the process outlives
        // the reading.
        commands
            .send_copy(CommandFrame::new(0, 0.0, 0.0, 0))
            .map_err(|e| format!("send: {e:?}"))?;
        version = next_frame()?;
    }
    Ok((version != PROTOCOL_VERSION).then_some(version))
}
