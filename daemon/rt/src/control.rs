//! The control API: JSON lines on a Unix socket (mode 0600), served off the real-time thread.
//!
//! A request that changes the run (`set_speed`, `set_unbalance`, `amb`) is checked, handed to
//! the loop over a bounded channel, applied at the next step boundary, and answered with that
//! step, which is also logged in the run's events so the run can be replayed. `stats` answers
//! with the newest snapshot the loop published. A bad line is answered with its error and
//! counted; it never reaches the loop.
//!
//! ```text
//! {"cmd":"set_speed","speed_rpm":3000,"accel_rpm_per_s":500}
//! {"cmd":"set_unbalance","magnitude_kg_m":2.3e-5,"phase_deg":0}
//! {"cmd":"amb","enabled":false}
//! {"cmd":"inject","axis":"x","amplitude_a":0.05,"frequency_hz":120}
//! {"cmd":"stats"}
//! ```

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::PermissionsExt;
use std::os::unix::net::{UnixListener, UnixStream};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::{bounded, Receiver, Sender};
use rotorhil_plant::plant::{PlantState, SensorReadings};
use serde::{Deserialize, Serialize};

use crate::lockstep::{CurrentAxis, Event, Stepper};

/// One request line.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "cmd", rename_all = "snake_case", deny_unknown_fields)]
pub enum Request {
    SetSpeed {
        speed_rpm: f64,
        #[serde(default)]
        accel_rpm_per_s: f64,
    },
    SetUnbalance {
        magnitude_kg_m: f64,
        #[serde(default)]
        phase_deg: f64,
    },
    Amb {
        enabled: bool,
    },
    /// A sine current on top of one axis's command (amplitude 0 stops it).
    Inject {
        axis: CurrentAxis,
        amplitude_a: f64,
        frequency_hz: f64,
    },
    /// A struct variant, not a unit one, so serde refuses extra fields here too.
    Stats {},
}

/// The newest state of the run, for `stats`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Snapshot {
    pub step: u64,
    pub sim_time_s: f64,
    pub speed_rpm: f64,
    pub amb_enabled: bool,
    pub in_contact: bool,
    pub touchdown_contacts: u64,
    pub amb_sensor_x_m: f64,
    pub amb_sensor_y_m: f64,
    pub disk_probe_x_m: f64,
    pub disk_probe_y_m: f64,
    pub coil_current_x_a: f64,
    pub coil_current_y_a: f64,
    pub missed_deadlines: u64,
    pub rejected_commands: u64,
}

impl Snapshot {
    pub fn new(
        r: &SensorReadings,
        state: &PlantState,
        missed_deadlines: u64,
        rejected_commands: u64,
    ) -> Self {
        Snapshot {
            step: r.step,
            sim_time_s: r.time_ns as f64 * 1e-9,
            speed_rpm: r.speed_rad_per_s * 60.0 / std::f64::consts::TAU,
            amb_enabled: r.amb_enabled,
            in_contact: r.in_contact,
            touchdown_contacts: state.touchdown_contacts,
            amb_sensor_x_m: r.amb_x.value_m,
            amb_sensor_y_m: r.amb_y.value_m,
            disk_probe_x_m: r.disk_x.value_m,
            disk_probe_y_m: r.disk_y.value_m,
            coil_current_x_a: r.coil_current_x_a,
            coil_current_y_a: r.coil_current_y_a,
            missed_deadlines,
            rejected_commands,
        }
    }
}

/// Checks a request line; the error says what was wrong with which value.
/// What the rig allows a request to ask for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_speed_rpm: f64,
    /// The loop's Nyquist frequency: a faster sine would alias.
    pub max_injection_hz: f64,
}

pub fn parse_request(line: &str, limits: &Limits) -> Result<Request, String> {
    let max_speed_rpm = limits.max_speed_rpm;
    let req: Request = serde_json::from_str(line).map_err(|e| format!("bad request: {e}"))?;
    match req {
        Request::SetSpeed {
            speed_rpm,
            accel_rpm_per_s,
        } => {
            if !(speed_rpm.is_finite() && (0.0..=max_speed_rpm).contains(&speed_rpm)) {
                return Err(format!(
                    "speed_rpm = {speed_rpm}: expected 0 to {max_speed_rpm}"
                ));
            }
            if !(accel_rpm_per_s.is_finite() && accel_rpm_per_s >= 0.0) {
                return Err(format!(
                    "accel_rpm_per_s = {accel_rpm_per_s}: expected a finite number >= 0 (0 jumps)"
                ));
            }
        }
        Request::SetUnbalance {
            magnitude_kg_m,
            phase_deg,
        } => {
            if !(magnitude_kg_m.is_finite() && magnitude_kg_m >= 0.0) {
                return Err(format!(
                    "magnitude_kg_m = {magnitude_kg_m}: expected a finite number >= 0"
                ));
            }
            if !phase_deg.is_finite() {
                return Err(format!("phase_deg = {phase_deg}: expected a finite number"));
            }
        }
        Request::Inject {
            amplitude_a,
            frequency_hz,
            ..
        } => {
            if !(amplitude_a.is_finite() && (0.0..=MAX_INJECTION_A).contains(&amplitude_a)) {
                return Err(format!(
                    "amplitude_a = {amplitude_a}: expected 0 to {MAX_INJECTION_A} A"
                ));
            }
            if !(frequency_hz.is_finite()
                && frequency_hz >= 0.0
                && frequency_hz < limits.max_injection_hz)
            {
                return Err(format!(
                    "frequency_hz = {frequency_hz}: expected 0 to below {} Hz (the loop's Nyquist frequency)",
                    limits.max_injection_hz
                ));
            }
        }
        Request::Amb { .. } | Request::Stats {} => {}
    }
    Ok(req)
}

/// The largest injected current the API takes (A): the amplifier's whole control range.
pub const MAX_INJECTION_A: f64 = 2.5;

/// The loop's side: drained once per step, never blocking.
pub struct ControlPort {
    events: Receiver<(u64, Event)>,
    acks: Sender<(u64, u64)>,
    snapshots: Sender<Snapshot>,
}

impl ControlPort {
    /// Applies every pending event at this step boundary and acknowledges it with the step.
    pub fn service(&self, stepper: &mut Stepper<'_>, state: &mut PlantState) {
        while let Ok((id, event)) = self.events.try_recv() {
            let step = stepper.apply_now(state, event);
            let _ = self.acks.try_send((id, step));
        }
    }

    /// Offers the newest snapshot (dropped if the server has not taken the last one).
    pub fn publish(&self, snapshot: Snapshot) {
        let _ = self.snapshots.try_send(snapshot);
    }
}

/// The server's side, running on its own thread.
pub struct ControlServer {
    pub path: PathBuf,
    pub rejected_lines: Arc<AtomicU64>,
    handle: Option<std::thread::JoinHandle<()>>,
    stop: Arc<AtomicBool>,
}

impl ControlServer {
    /// Binds `path` (removing a stale socket left by a crashed run), sets mode 0600 and starts
    /// serving. Returns the server and the loop's port.
    pub fn start(path: &Path, limits: Limits) -> std::io::Result<(ControlServer, ControlPort)> {
        if path.exists() {
            // A socket nobody answers on is a leftover; a live one belongs to another daemon.
            if UnixStream::connect(path).is_ok() {
                return Err(std::io::Error::new(
                    std::io::ErrorKind::AddrInUse,
                    format!("{} is in use by another running daemon", path.display()),
                ));
            }
            std::fs::remove_file(path)?;
        }
        let listener = UnixListener::bind(path)?;
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o600))?;
        listener.set_nonblocking(true)?;
        let (event_tx, event_rx) = bounded(64);
        let (ack_tx, ack_rx) = bounded(64);
        let (snap_tx, snap_rx) = bounded(1);
        let rejected = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let worker = Worker {
            listener,
            events: event_tx,
            acks: ack_rx,
            snapshots: snap_rx,
            latest: Snapshot::default(),
            next_id: 0,
            rejected: Arc::clone(&rejected),
            stop: Arc::clone(&stop),
            limits,
        };
        let handle = std::thread::Builder::new()
            .name("rotorhil-control".into())
            .spawn(move || worker.run())?;
        Ok((
            ControlServer {
                path: path.to_owned(),
                rejected_lines: rejected,
                handle: Some(handle),
                stop,
            },
            ControlPort {
                events: event_rx,
                acks: ack_tx,
                snapshots: snap_tx,
            },
        ))
    }
}

impl Drop for ControlServer {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.handle.take() {
            let _ = h.join();
        }
        let _ = std::fs::remove_file(&self.path);
    }
}

struct Worker {
    listener: UnixListener,
    events: Sender<(u64, Event)>,
    acks: Receiver<(u64, u64)>,
    snapshots: Receiver<Snapshot>,
    latest: Snapshot,
    next_id: u64,
    rejected: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    limits: Limits,
}

impl Worker {
    fn run(mut self) {
        while !self.stop.load(Ordering::Relaxed) {
            match self.listener.accept() {
                Ok((stream, _)) => self.serve(stream),
                Err(_) => std::thread::sleep(Duration::from_millis(10)),
            }
        }
    }

    /// Serves one client line by line. Reads time out every 100 ms so a client that keeps its
    /// connection open never holds up the daemon's exit.
    fn serve(&mut self, stream: UnixStream) {
        let _ = stream.set_nonblocking(false);
        let _ = stream.set_read_timeout(Some(Duration::from_millis(100)));
        let Ok(mut writer) = stream.try_clone() else {
            return;
        };
        let mut reader = BufReader::new(stream);
        let mut line = String::new();
        while !self.stop.load(Ordering::Relaxed) {
            match reader.read_line(&mut line) {
                Ok(0) => break,
                Ok(_) => {
                    if !line.trim().is_empty() {
                        let reply = self.answer(line.trim());
                        if writeln!(writer, "{reply}").is_err() {
                            break;
                        }
                    }
                    line.clear();
                }
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    continue
                }
                Err(_) => break,
            }
        }
    }

    fn answer(&mut self, line: &str) -> String {
        while let Ok(s) = self.snapshots.try_recv() {
            self.latest = s;
        }
        let request = match parse_request(line, &self.limits) {
            Ok(r) => r,
            Err(e) => {
                self.rejected.fetch_add(1, Ordering::Relaxed);
                return serde_json::json!({"ok": false, "error": e}).to_string();
            }
        };
        let event = match request {
            Request::Stats {} => {
                return serde_json::json!({"ok": true, "stats": self.latest}).to_string()
            }
            Request::SetSpeed {
                speed_rpm,
                accel_rpm_per_s,
            } => Event::SetSpeed {
                speed_rpm,
                accel_rpm_per_s,
            },
            Request::SetUnbalance {
                magnitude_kg_m,
                phase_deg,
            } => Event::SetUnbalance {
                magnitude_kg_m,
                phase_deg,
            },
            Request::Amb { enabled } => Event::AmbEnabled { enabled },
            Request::Inject {
                axis,
                amplitude_a,
                frequency_hz,
            } => Event::InjectSine {
                axis,
                amplitude_a,
                frequency_hz,
            },
        };
        self.next_id += 1;
        let id = self.next_id;
        if self
            .events
            .send_timeout((id, event), Duration::from_secs(5))
            .is_err()
        {
            return serde_json::json!({"ok": false, "error": "the loop is not taking requests"})
                .to_string();
        }
        loop {
            match self.acks.recv_timeout(Duration::from_secs(5)) {
                Ok((ack, step)) if ack == id => return serde_json::json!({"ok": true, "applied_at_step": step}).to_string(),
                Ok(_) => continue,
                Err(_) => return serde_json::json!({"ok": false, "error": "queued, but the loop did not confirm within 5 s"}).to_string(),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const LIMITS: Limits = Limits {
        max_speed_rpm: 15000.0,
        max_injection_hz: 10_000.0,
    };

    #[test]
    fn requests_are_checked_value_by_value() {
        assert_eq!(
            parse_request(r#"{"cmd":"amb","enabled":false}"#, &LIMITS),
            Ok(Request::Amb { enabled: false })
        );
        assert!(
            parse_request(r#"{"cmd":"set_speed","speed_rpm":20000}"#, &LIMITS)
                .unwrap_err()
                .contains("speed_rpm = 20000")
        );
        assert!(parse_request(
            r#"{"cmd":"set_speed","speed_rpm":1000,"accel_rpm_per_s":-1}"#,
            &LIMITS
        )
        .unwrap_err()
        .contains("accel_rpm_per_s = -1"));
        assert!(
            parse_request(r#"{"cmd":"set_unbalance","magnitude_kg_m":-1}"#, &LIMITS)
                .unwrap_err()
                .contains("magnitude_kg_m")
        );
        assert!(parse_request(r#"{"cmd":"warp"}"#, &LIMITS)
            .unwrap_err()
            .contains("bad request"));
        assert!(parse_request("not json", &LIMITS).is_err());
        assert!(parse_request(r#"{"cmd":"stats","extra":1}"#, &LIMITS).is_err());
        assert_eq!(
            parse_request(
                r#"{"cmd":"inject","axis":"y","amplitude_a":0.1,"frequency_hz":120}"#,
                &LIMITS
            ),
            Ok(Request::Inject {
                axis: CurrentAxis::Y,
                amplitude_a: 0.1,
                frequency_hz: 120.0
            })
        );
        for (bad, named) in [
            (
                r#"{"cmd":"inject","axis":"x","amplitude_a":9,"frequency_hz":1}"#,
                "amplitude_a = 9",
            ),
            (
                r#"{"cmd":"inject","axis":"x","amplitude_a":0.1,"frequency_hz":-5}"#,
                "frequency_hz = -5",
            ),
            (
                r#"{"cmd":"inject","axis":"z","amplitude_a":0.1,"frequency_hz":5}"#,
                "bad request",
            ),
            (
                r#"{"cmd":"inject","axis":"x","amplitude_a":0.1,"frequency_hz":10000}"#,
                "Nyquist",
            ),
        ] {
            assert!(
                parse_request(bad, &LIMITS).unwrap_err().contains(named),
                "{bad}"
            );
        }
    }
}
