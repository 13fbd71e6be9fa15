//! `rotorhil ctl`: the control-API client of a running `rotorhild`.

use std::fmt::Write as _;
use std::io::{BufRead, BufReader, Write as _};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use rotorhil_plant::rig::Rig;

#[derive(Debug, Clone, Args)]
pub struct CtlArgs {
    /// The daemon's socket (default: the rig's daemon.control_socket_path).
    #[arg(long, value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Rig file whose socket path to use (default: the built-in rig).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    #[command(subcommand)]
    pub request: CtlRequest,
}

#[derive(Debug, Clone, Subcommand)]
pub enum CtlRequest {
    /// The newest snapshot of the run.
    Stats,
    /// Ramp to a speed (0 acceleration jumps).
    SetSpeed {
        speed_rpm: f64,
        #[arg(long, default_value_t = 0.0)]
        accel_rpm_per_s: f64,
    },
    /// Replace the disk unbalance.
    SetUnbalance {
        magnitude_kg_m: f64,
        #[arg(long, default_value_t = 0.0)]
        phase_deg: f64,
    },
    /// Switch the AMB on or off (off drops the rotor onto the touchdown bearing).
    Amb {
        #[arg(value_parser = ["on", "off"])]
        state: String,
    },
    /// Inject a sine current on top of one axis's command (amplitude 0 stops it), as the rig
    /// analyser does for a sine sweep; `rotorhil sweep` reads the response off a recording.
    Inject {
        #[arg(value_parser = ["x", "y"])]
        axis: String,
        amplitude_a: f64,
        frequency_hz: f64,
    },
    /// Send one JSON request line as it is.
    Raw { json: String },
}

pub fn run(out: &mut String, args: &CtlArgs) -> anyhow::Result<()> {
    let socket = match &args.socket {
        Some(p) => p.clone(),
        None => {
            Rig::builtin_or_load(args.config.as_deref())?
                .spec
                .daemon
                .control_socket_path
        }
    };
    let line = match &args.request {
        CtlRequest::Stats => serde_json::json!({"cmd": "stats"}),
        CtlRequest::SetSpeed {
            speed_rpm,
            accel_rpm_per_s,
        } => {
            serde_json::json!({"cmd": "set_speed", "speed_rpm": speed_rpm, "accel_rpm_per_s": accel_rpm_per_s})
        }
        CtlRequest::SetUnbalance {
            magnitude_kg_m,
            phase_deg,
        } => {
            serde_json::json!({"cmd": "set_unbalance", "magnitude_kg_m": magnitude_kg_m, "phase_deg": phase_deg})
        }
        CtlRequest::Amb { state } => serde_json::json!({"cmd": "amb", "enabled": state == "on"}),
        CtlRequest::Inject {
            axis,
            amplitude_a,
            frequency_hz,
        } => {
            serde_json::json!({"cmd": "inject", "axis": axis, "amplitude_a": amplitude_a, "frequency_hz": frequency_hz})
        }
        CtlRequest::Raw { json } => {
            serde_json::from_str(json).with_context(|| format!("`{json}` is not JSON"))?
        }
    };
    let mut stream = UnixStream::connect(&socket).with_context(|| {
        format!(
            "cannot connect to rotorhild at {} (is it running?)",
            socket.display()
        )
    })?;
    writeln!(stream, "{line}")?;
    let mut reply = String::new();
    BufReader::new(&stream)
        .read_line(&mut reply)
        .context("reading the reply")?;
    let value: serde_json::Value = serde_json::from_str(reply.trim())
        .with_context(|| format!("bad reply `{}`", reply.trim()))?;
    writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
    if value["ok"] != serde_json::Value::Bool(true) {
        bail!("rotorhild refused the request: {}", value["error"]);
    }
    Ok(())
}
