//! Live control (`--live-control`): the viewer's way into the control API.
//!
//! - The service [`SERVICE`] takes one request of the control API, in JSON, exactly the line
//!   `rotorhil ctl` sends (`{"cmd":"set_speed","speed_rpm":3000}`), and answers with the
//!   socket's reply (`{"ok":true,"applied_at_step":1234}`, `{"ok":false,"error":"speed_rpm =
//!   1e308: expected 0 to 15000 rpm"}`).
//! - The parameters [`PARAM_SPEED`] and [`PARAM_AMB`]: setting one sends the request it stands
//!   for (`set_speed` with no ramp, `amb`) the same way; getting one reads the plant's state
//!   from the steps the view gets; subscribers are told when it changes.
//!
//! Both go through the daemon's [`ControlHandle`]: the same parsing and limits as a socket
//! line, one change at a time to the loop's bounded queue, applied at a step boundary, logged
//! with the viewer's client id. The SDK calls the handlers on the server's runtime, which must
//! not block, so they only queue the request for one worker thread ([`VIEWER_QUEUE`] deep; a
//! request beyond is answered "busy" at once): a flood of requests costs a bounded queue and
//! the SDK's 32 outstanding calls per client, never the loop's time.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, PoisonError};
use std::thread::JoinHandle;
use std::time::Duration;

use bytes::Bytes;
use crossbeam_channel::{bounded, Receiver, RecvTimeoutError, Sender, TrySendError};
use foxglove::websocket::service::{Handler, Request, Responder, Service, ServiceSchema};
use foxglove::websocket::{
    AnyClient, GetParametersResponder, Parameter, ParameterHandler, ParameterValue,
    SetParametersResponder,
};
use foxglove::Schema;
use rotorhil_rt::control::{ControlHandle, EventLimits, MAX_INJECTION_A};

/// The control service's name.
pub const SERVICE: &str = "/rotorhil/control";
/// The speed parameter (rpm): setting it is `{"cmd":"set_speed","speed_rpm":V}` (a jump).
pub const PARAM_SPEED: &str = "speed_rpm";
/// The AMB parameter: setting it is `{"cmd":"amb","enabled":V}`.
pub const PARAM_AMB: &str = "amb_enabled";
/// Viewer requests waiting for the worker; one more is answered "busy" at once.
pub const VIEWER_QUEUE: usize = 16;

/// How often the idle worker looks at the stop flag.
const POLL: Duration = Duration::from_millis(50);

/// The plant's state the parameters show, from the newest step the view got.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Knobs {
    pub speed_rpm: f64,
    pub amb_enabled: bool,
}

impl Knobs {
    pub fn parameters(&self) -> Vec<Parameter> {
        vec![
            Parameter::float64(PARAM_SPEED, self.speed_rpm),
            Parameter::bool(PARAM_AMB, self.amb_enabled),
        ]
    }
}

/// One queued viewer request.
enum Job {
    Call {
        payload: Bytes,
        source: String,
        responder: Responder,
    },
    Set {
        sets: Vec<Set>,
        source: String,
        client: AnyClient,
        responder: SetParametersResponder,
    },
}

/// One parameter a viewer set: the request it stands for, or why there is none.
struct Set {
    name: String,
    value: Option<ParameterValue>,
    line: Result<String, String>,
}

impl Set {
    fn of(p: Parameter) -> Set {
        let line = match (p.name.as_str(), &p.value) {
            (_, None) => Err(format!("parameter {}: no value given", p.name)),
            (PARAM_SPEED, Some(v)) => {
                Ok(serde_json::json!({"cmd": "set_speed", "speed_rpm": v}).to_string())
            }
            (PARAM_AMB, Some(v)) => Ok(serde_json::json!({"cmd": "amb", "enabled": v}).to_string()),
            (other, _) => Err(format!(
                "no parameter `{other}` (rotorhild's: {PARAM_SPEED}, {PARAM_AMB})"
            )),
        };
        Set {
            name: p.name,
            value: p.value,
            line,
        }
    }

    /// What a refusal before the control API quotes as the request.
    fn shown(&self) -> String {
        let value = self
            .value
            .as_ref()
            .and_then(|v| serde_json::to_string(v).ok())
            .unwrap_or_else(|| "(none)".to_owned());
        format!("set parameter {} = {value}", self.name)
    }

    /// The parameter as applied (the value asked for: both are taken at once, no ramp).
    fn applied(&self) -> Option<Parameter> {
        match (self.name.as_str(), &self.value) {
            (PARAM_SPEED, Some(ParameterValue::Float64(v))) => {
                Some(Parameter::float64(PARAM_SPEED, *v))
            }
            (PARAM_SPEED, Some(ParameterValue::Integer(v))) => {
                Some(Parameter::float64(PARAM_SPEED, *v as f64))
            }
            (PARAM_AMB, Some(ParameterValue::Bool(b))) => Some(Parameter::bool(PARAM_AMB, *b)),
            _ => None,
        }
    }
}

/// What the handlers, the worker and the live thread share.
pub(crate) struct ViewerControl {
    handle: ControlHandle,
    jobs: Sender<Job>,
    /// The newest plant state the view saw (none before the first step).
    pub knobs: Mutex<Option<Knobs>>,
    /// Viewer requests received (service calls and parameter sets).
    pub requests: AtomicU64,
    /// Of those, refused at once because [`VIEWER_QUEUE`] requests were waiting.
    pub busy: AtomicU64,
}

fn busy_error() -> String {
    format!("busy: {VIEWER_QUEUE} viewer requests are waiting for the loop; try again")
}

impl ViewerControl {
    fn knobs(&self) -> Option<Knobs> {
        *self.knobs.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The parameters named (all for none), as the plant has them now.
    fn current(&self, names: &[String]) -> Vec<Parameter> {
        let Some(k) = self.knobs() else {
            return Vec::new();
        };
        k.parameters()
            .into_iter()
            .filter(|p| names.is_empty() || names.contains(&p.name))
            .collect()
    }

    /// Queues a job for the worker, or answers it "busy" (or "ended") at once.
    fn queue(&self, job: Job) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        let (job, why) = match self.jobs.try_send(job) {
            Ok(()) => return,
            Err(TrySendError::Full(job)) => {
                self.busy.fetch_add(1, Ordering::Relaxed);
                (job, busy_error())
            }
            Err(TrySendError::Disconnected(job)) => (job, "the run has ended".to_owned()),
        };
        self.refuse(job, &why);
    }

    fn refuse(&self, job: Job, why: &str) {
        match job {
            Job::Call {
                payload,
                source,
                responder,
            } => responder.respond_ok(self.handle.refuse(&payload, &source, why)),
            Job::Set {
                sets,
                source,
                client,
                responder,
            } => {
                for s in &sets {
                    let _ = self.handle.refuse(s.shown().as_bytes(), &source, why);
                }
                client.send_error(format!("rotorhild: {why}"));
                let names: Vec<String> = sets.into_iter().map(|s| s.name).collect();
                responder.respond(self.current(&names));
            }
        }
    }

    /// Answers one job through the control API (may wait for the loop).
    fn run(&self, job: Job) {
        match job {
            Job::Call {
                payload,
                source,
                responder,
            } => responder.respond_ok(self.handle.answer(&payload, &source)),
            Job::Set {
                sets,
                source,
                client,
                responder,
            } => {
                let mut values = Vec::new();
                for s in &sets {
                    let reply = match &s.line {
                        Ok(line) => self.handle.answer(line.as_bytes(), &source),
                        Err(why) => self.handle.refuse(s.shown().as_bytes(), &source, why),
                    };
                    let reply: serde_json::Value = serde_json::from_str(&reply).unwrap_or_default();
                    match s.applied().filter(|_| reply["ok"] == true) {
                        Some(p) => values.push(p),
                        None => {
                            let why = reply["error"].as_str().unwrap_or("refused");
                            client.send_error(format!("rotorhild: {}: {why}", s.name));
                            values.extend(self.current(std::slice::from_ref(&s.name)));
                        }
                    }
                }
                responder.respond(values);
            }
        }
    }
}

/// The service's handler: queues the call.
struct ControlService(Arc<ViewerControl>);

impl Handler for ControlService {
    fn call(&self, request: Request, responder: Responder) {
        let source = format!("viewer client {}", request.client_id());
        self.0.queue(Job::Call {
            payload: request.into_payload(),
            source,
            responder,
        });
    }
}

/// The parameters' handler: gets at once, queues sets.
struct Parameters(Arc<ViewerControl>);

impl ParameterHandler for Parameters {
    fn get(
        &self,
        _client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        responder.respond(self.0.current(&names));
    }

    fn set(
        &self,
        client: AnyClient,
        parameters: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let source = format!("viewer client {}", client.id());
        self.0.queue(Job::Set {
            sets: parameters.into_iter().map(Set::of).collect(),
            source,
            client,
            responder,
        });
    }
}

/// The worker and what the server is given.
pub(crate) struct Started {
    pub shared: Arc<ViewerControl>,
    pub service: Service,
    pub parameters: Arc<dyn ParameterHandler>,
    pub worker: JoinHandle<()>,
}

/// Starts the worker thread (before the real-time set-up, which moves it off the loop's CPU);
/// it stops when `stop` is set, answering what is still queued "the run has ended".
pub(crate) fn start(handle: ControlHandle, stop: Arc<AtomicBool>) -> std::io::Result<Started> {
    let (jobs, queued) = bounded(VIEWER_QUEUE);
    let limits = *handle.limits();
    let shared = Arc::new(ViewerControl {
        handle,
        jobs,
        knobs: Mutex::new(None),
        requests: AtomicU64::new(0),
        busy: AtomicU64::new(0),
    });
    let worker_shared = Arc::clone(&shared);
    let worker = std::thread::Builder::new()
        .name("rotorhil-live-ctl".to_owned())
        .spawn(move || work(&worker_shared, &queued, &stop))?;
    Ok(Started {
        service: service(Arc::clone(&shared), &limits),
        parameters: Arc::new(Parameters(Arc::clone(&shared))),
        shared,
        worker,
    })
}

fn work(ctl: &ViewerControl, queued: &Receiver<Job>, stop: &AtomicBool) {
    loop {
        match queued.recv_timeout(POLL) {
            Ok(job) => ctl.run(job),
            Err(RecvTimeoutError::Timeout) if stop.load(Ordering::Acquire) => break,
            Err(RecvTimeoutError::Timeout) => {}
            Err(RecvTimeoutError::Disconnected) => return,
        }
    }
    while let Ok(job) = queued.try_recv() {
        ctl.refuse(job, "the run has ended");
    }
}

/// The service, its request and reply described by JSON schemas with the rig's limits (the
/// daemon checks every value again: the schema is for the viewer's editor).
fn service(shared: Arc<ViewerControl>, limits: &EventLimits) -> Service {
    let schema = ServiceSchema::new("rotorhil.Control")
        .with_request(
            "json",
            Schema::new(
                "rotorhil.ControlRequest",
                "jsonschema",
                request_schema(limits).to_string().into_bytes(),
            ),
        )
        .with_response(
            "json",
            Schema::new(
                "rotorhil.ControlReply",
                "jsonschema",
                reply_schema().to_string().into_bytes(),
            ),
        );
    Service::builder(SERVICE, schema).handler(ControlService(shared))
}

fn number(lo: f64, hi: f64, what: &str) -> serde_json::Value {
    serde_json::json!({"type": "number", "minimum": lo, "maximum": hi, "description": what})
}

/// The request lines of the control API (docs/protocol.md), as a JSON schema.
pub fn request_schema(limits: &EventLimits) -> serde_json::Value {
    let l = &limits.request;
    let cmd = |name: &str, props: serde_json::Value, required: &[&str]| {
        let mut p = props;
        p["cmd"] = serde_json::json!({"const": name});
        let mut req = vec!["cmd"];
        req.extend_from_slice(required);
        serde_json::json!({
            "type": "object",
            "properties": p,
            "required": req,
            "additionalProperties": false,
        })
    };
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "rotorhil control request",
        "description": "One request of the control API, the line `rotorhil ctl` sends (docs/protocol.md); every value is checked against the rig's limits, and a refusal names the value",
        "oneOf": [
            cmd("set_speed", serde_json::json!({
                "speed_rpm": number(0.0, l.max_speed_rpm, "rpm"),
                "accel_rpm_per_s": number(0.0, l.max_accel_rpm_per_s, "rpm/s, 0 (the default) jumps"),
            }), &["speed_rpm"]),
            cmd("set_unbalance", serde_json::json!({
                "magnitude_kg_m": number(0.0, l.max_unbalance_kg_m, "kg·m"),
                "phase_deg": number(-360.0, 360.0, "deg"),
            }), &["magnitude_kg_m"]),
            cmd("amb", serde_json::json!({"enabled": {"type": "boolean"}}), &["enabled"]),
            cmd("inject", serde_json::json!({
                "axis": {"type": "string", "description": "an AMB axis of the rig's manifest (rotorhil describe)"},
                "amplitude_a": number(0.0, MAX_INJECTION_A, "A, 0 stops the injection"),
                "frequency_hz": {"type": "number", "minimum": 0.0, "exclusiveMaximum": l.max_injection_hz, "description": "Hz, below the loop's Nyquist frequency"},
            }), &["axis", "amplitude_a", "frequency_hz"]),
            {
                "type": "object",
                "description": "a fault, its keys flat beside cmd (docs/protocol.md, rotorhil ctl fault --help); duration_s: until cleared without one",
                "properties": {
                    "cmd": {"const": "fault"},
                    "fault": {"type": "string"},
                    "duration_s": {"type": "number", "exclusiveMinimum": 0.0},
                },
                "required": ["cmd", "fault"],
            },
            cmd("clear_fault", serde_json::json!({
                "fault": {"type": "string", "description": "a fault kind, or all"},
                "channel": {"type": "string"},
                "axis": {"type": "string"},
            }), &["fault"]),
            cmd("stats", serde_json::json!({}), &[]),
        ],
    })
}

/// The control API's reply, as a JSON schema.
pub fn reply_schema() -> serde_json::Value {
    serde_json::json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "rotorhil control reply",
        "description": "The control socket's reply: ok and the step a change was applied at, or the error naming the refused value, or the stats",
        "type": "object",
        "properties": {
            "ok": {"type": "boolean"},
            "applied_at_step": {"type": "integer"},
            "error": {"type": "string"},
            "stats": {"type": "object"},
        },
        "required": ["ok"],
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A parameter stands for the request line `rotorhil ctl` would send; what cannot be one
    /// is refused before the control API, naming the parameter.
    #[test]
    fn parameters_become_request_lines() {
        let line = |p: Parameter| Set::of(p).line;
        assert_eq!(
            line(Parameter::float64(PARAM_SPEED, 3000.5)),
            Ok(r#"{"cmd":"set_speed","speed_rpm":3000.5}"#.to_owned())
        );
        assert_eq!(
            line(Parameter::integer(PARAM_SPEED, 2500)),
            Ok(r#"{"cmd":"set_speed","speed_rpm":2500}"#.to_owned())
        );
        assert_eq!(
            line(Parameter::bool(PARAM_AMB, false)),
            Ok(r#"{"cmd":"amb","enabled":false}"#.to_owned())
        );
        // A wrong type goes through as written, for the control API to refuse by name.
        assert_eq!(
            line(Parameter::string(PARAM_AMB, "yes")),
            Ok(r#"{"cmd":"amb","enabled":"yes"}"#.to_owned())
        );
        let e = line(Parameter::float64("warp", 1.0)).unwrap_err();
        assert!(e.contains("no parameter `warp`"), "{e}");
        let e = line(Parameter::empty(PARAM_SPEED)).unwrap_err();
        assert!(e.contains("no value"), "{e}");
        assert_eq!(
            Set::of(Parameter::integer(PARAM_SPEED, 2500)).applied(),
            Some(Parameter::float64(PARAM_SPEED, 2500.0))
        );
        assert_eq!(
            Set::of(Parameter::float64("warp", 1.0)).shown(),
            "set parameter warp = 1.0"
        );
    }

    /// The schema the viewer's editor gets lists every request with the rig's limits.
    #[test]
    fn the_request_schema_has_every_command_and_the_rigs_limits() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let s = request_schema(&EventLimits::from_rig(&rig, 1));
        let cmds: Vec<&str> = s["oneOf"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["properties"]["cmd"]["const"].as_str().unwrap())
            .collect();
        assert_eq!(
            cmds,
            [
                "set_speed",
                "set_unbalance",
                "amb",
                "inject",
                "fault",
                "clear_fault",
                "stats"
            ]
        );
        assert_eq!(s["oneOf"][0]["properties"]["speed_rpm"]["maximum"], 15000.0);
        assert_eq!(reply_schema()["required"], serde_json::json!(["ok"]));
    }
}
