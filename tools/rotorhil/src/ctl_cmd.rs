//! `rotorhil ctl`: the control-API client of a running `rotorhild`.

use std::fmt::Write as _;
use std::io::{BufRead, BufReader, Read as _, Write as _};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{bail, Context};
use clap::{Args, Subcommand};
use rotorhil_plant::fault::{Fault, FaultTarget};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::control::socket_path;

/// The longest `--timeout-s`: a day (a longer wait is a mistake, and `Duration` has limits).
const MAX_TIMEOUT_S: f64 = 86_400.0;

/// A reply is one JSON line of well under 1 KiB; anything longer is not a daemon of ours.
const MAX_REPLY_BYTES: u64 = 64 * 1024;

#[derive(Debug, Clone, Args)]
pub struct CtlArgs {
    /// The daemon's socket (default: the rig's daemon.control_socket_path, else the daemon's
    /// per-instance default $XDG_RUNTIME_DIR/rotorhil/<rig>-<prefix>.sock, /run/rotorhil/ for
    /// root).
    #[arg(long, value_name = "PATH")]
    pub socket: Option<PathBuf>,
    /// Rig file whose name (and socket path, if it sets one) to use (default: the built-in rig).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The daemon's --iceoryx2-prefix, which names its default socket.
    #[arg(long, default_value = "rotorhil")]
    pub iceoryx2_prefix: String,
    /// Give up connecting, sending or waiting for the reply after this long (s).
    #[arg(long, default_value_t = 5.0, allow_negative_numbers = true)]
    pub timeout_s: f64,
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
    /// The axis as the rig's manifest names it (`amb2_x`; `x`/`y` on a rig with one AMB): the
    /// daemon resolves it and names its axes if it has no such one.
    Inject {
        axis: String,
        amplitude_a: f64,
        frequency_hz: f64,
    },
    /// Inject a fault: its kind and `key=value` parameters, e.g. `sensor_dropout channel=amb_x`
    /// or `force_impulse station=10 impulse_x_n_s=0.002 impulse_y_n_s=0` (the keys of
    /// docs/protocol.md); it lasts `--duration-s` or until cleared.
    Fault {
        kind: String,
        #[arg(value_name = "KEY=VALUE")]
        params: Vec<String>,
        /// End the fault after this long (s of simulated time).
        #[arg(long, allow_negative_numbers = true)]
        duration_s: Option<f64>,
    },
    /// Clear active faults of a kind (`all`: every one), with `channel=` for a sensor kind and
    /// optionally `axis=` for `coil_open`.
    ClearFault {
        kind: String,
        #[arg(value_name = "KEY=VALUE")]
        params: Vec<String>,
    },
    /// Send one JSON request line as it is.
    Raw { json: String },
}

/// The request line of `ctl fault` (read by the same parser as `rotorhild --fault-at`).
fn fault_line(
    kind: &str,
    params: &[String],
    duration_s: Option<f64>,
) -> anyhow::Result<serde_json::Value> {
    let params: Vec<&str> = params.iter().map(String::as_str).collect();
    let fault = Fault::from_args(kind, &params).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut line = serde_json::to_value(fault)?;
    line["cmd"] = "fault".into();
    if let Some(d) = duration_s {
        if !(d.is_finite() && d > 0.0) {
            bail!("--duration-s {d}: expected a positive number of seconds");
        }
        line["duration_s"] = d.into();
    }
    Ok(line)
}

/// The request line of `ctl clear-fault`.
fn clear_line(kind: &str, params: &[String]) -> anyhow::Result<serde_json::Value> {
    let params: Vec<&str> = params.iter().map(String::as_str).collect();
    let target = FaultTarget::from_args(kind, &params).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut line = serde_json::to_value(target)?;
    line["cmd"] = "clear_fault".into();
    Ok(line)
}

/// `--timeout-s` as a `Duration`: finite, above 0, at most a day.
fn timeout(seconds: f64) -> anyhow::Result<Duration> {
    if !(seconds.is_finite() && seconds > 0.0 && seconds <= MAX_TIMEOUT_S) {
        bail!("--timeout-s {seconds}: expected a number of seconds above 0 and at most {MAX_TIMEOUT_S} (a day)");
    }
    Ok(Duration::from_secs_f64(seconds))
}

/// The socket to talk to: `--socket`, the rig's, or the daemon's default for this rig and prefix.
fn socket(args: &CtlArgs) -> anyhow::Result<PathBuf> {
    if let Some(p) = &args.socket {
        return Ok(p.clone());
    }
    let rig = Rig::builtin_or_load(args.config.as_deref())?;
    if let Some(p) = rig.spec.daemon.control_socket_path {
        return Ok(p);
    }
    socket_path::default_socket_path(&rig.spec.rig.name, &args.iceoryx2_prefix).map_err(|e| {
        anyhow::anyhow!("{e}").context("finding the daemon's socket (or pass --socket PATH)")
    })
}

/// Connects within `limit`: a Unix connect blocks while the daemon's backlog is full, so it
/// runs on a helper thread that is abandoned on timeout.
fn connect(path: &Path, limit: Duration) -> anyhow::Result<UnixStream> {
    let (tx, rx) = std::sync::mpsc::channel();
    let target = path.to_owned();
    std::thread::spawn(move || {
        let _ = tx.send(UnixStream::connect(target));
    });
    let shown = path.display();
    match rx.recv_timeout(limit) {
        Ok(Ok(s)) => Ok(s),
        Ok(Err(e)) => Err(e).with_context(|| {
            format!("cannot connect to rotorhild at {shown} (is it running, with this rig and --iceoryx2-prefix?)")
        }),
        Err(_) => bail!(
            "connecting to rotorhild at {shown} timed out after {} s (--timeout-s)",
            limit.as_secs_f64()
        ),
    }
}

/// Refuses a socket served by another user: only we and root can have made it.
fn check_peer(stream: &UnixStream, path: &Path) -> anyhow::Result<()> {
    let me = socket_path::current_uid();
    let uid = socket_path::peer_uid(stream).with_context(|| {
        format!(
            "reading the credentials of the server on {}",
            path.display()
        )
    })?;
    if uid != me && uid != 0 {
        bail!(
            "{} is served by uid {uid}, not by you (uid {me}) or root: refusing to talk to a daemon you did not start",
            path.display()
        );
    }
    Ok(())
}

pub fn run(out: &mut String, args: &CtlArgs) -> anyhow::Result<()> {
    let limit = timeout(args.timeout_s)?;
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
        CtlRequest::Fault {
            kind,
            params,
            duration_s,
        } => fault_line(kind, params, *duration_s)?,
        CtlRequest::ClearFault { kind, params } => clear_line(kind, params)?,
        CtlRequest::Raw { json } => {
            serde_json::from_str(json).with_context(|| format!("`{json}` is not JSON"))?
        }
    };
    let path = socket(args)?;
    let mut stream = connect(&path, limit)?;
    check_peer(&stream, &path)?;
    stream.set_write_timeout(Some(limit))?;
    stream.set_read_timeout(Some(limit))?;
    let timed_out = |e: &std::io::Error| {
        matches!(
            e.kind(),
            std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
        )
    };
    if let Err(e) = writeln!(stream, "{line}") {
        if timed_out(&e) {
            bail!(
                "sending to rotorhild at {} timed out after {} s (--timeout-s)",
                path.display(),
                args.timeout_s
            );
        }
        return Err(e).with_context(|| format!("sending to rotorhild at {}", path.display()));
    }
    let mut reply = String::new();
    if let Err(e) = BufReader::new(stream.take(MAX_REPLY_BYTES)).read_line(&mut reply) {
        if timed_out(&e) {
            bail!(
                "rotorhild at {} did not answer within {} s (--timeout-s)",
                path.display(),
                args.timeout_s
            );
        }
        return Err(e).with_context(|| format!("reading the reply from {}", path.display()));
    }
    if reply.is_empty() {
        bail!(
            "rotorhild at {} closed the connection without an answer",
            path.display()
        );
    }
    let value: serde_json::Value = serde_json::from_str(reply.trim())
        .with_context(|| format!("bad reply `{}`", reply.trim()))?;
    writeln!(out, "{}", serde_json::to_string_pretty(&value)?)?;
    if value["ok"] != serde_json::Value::Bool(true) {
        bail!("rotorhild refused the request: {}", value["error"]);
    }
    Ok(())
}
