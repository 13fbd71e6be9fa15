//! The messages of a recording, as JSON (exact: `f64`s are written shortest-round-trip and read
//! with `float_roundtrip`, so a value read back has the bits that were written).

use rotorhil_plant::plant::Command;
use rotorhil_protocol::v2::{SensorFrame, MAX_AXES, MAX_SENSORS, PROTOCOL_VERSION};
use rotorhil_rt::lockstep::ScheduledEvent;
use rotorhil_rt::manifest_json::ManifestJson;
use serde::{Deserialize, Serialize};

/// One step's frame on `/rotorhil/sensors`: the v2 frame's deterministic fields and the array
/// entries in use (the run id and publish time are no part of a recording).
#[derive(Serialize)]
struct FrameJson<'a> {
    step: u64,
    sim_time_ns: u64,
    status: u16,
    manifest_id: u32,
    speed_rad_per_s: f64,
    rotor_angle_rad: f64,
    sensor_m: &'a [f64],
    sensor_code: &'a [i32],
    coil_current_a: &'a [f64],
}

/// [`FrameJson`] read back.
#[derive(Deserialize)]
struct FrameRead {
    step: u64,
    sim_time_ns: u64,
    status: u16,
    manifest_id: u32,
    speed_rad_per_s: f64,
    rotor_angle_rad: f64,
    sensor_m: Vec<f64>,
    sensor_code: Vec<i32>,
    coil_current_a: Vec<f64>,
}

/// Writes `f` as its `/rotorhil/sensors` message.
pub(crate) fn write_frame<W: std::io::Write>(w: W, f: &SensorFrame) -> serde_json::Result<()> {
    serde_json::to_writer(
        w,
        &FrameJson {
            step: f.step,
            sim_time_ns: f.sim_time_ns,
            status: f.status,
            manifest_id: f.manifest_id,
            speed_rad_per_s: f.speed_rad_per_s,
            rotor_angle_rad: f.rotor_angle_rad,
            sensor_m: f.sensors_m(),
            sensor_code: f.codes(),
            coil_current_a: f.currents_a(),
        },
    )
}

/// Reads a `/rotorhil/sensors` message back into the frame (`run_id` and the publish time
/// zero); an error says what does not fit.
pub(crate) fn read_frame(data: &[u8]) -> Result<SensorFrame, String> {
    let r: FrameRead = serde_json::from_slice(data).map_err(|e| e.to_string())?;
    let n = r.sensor_m.len();
    if n > MAX_SENSORS || r.sensor_code.len() != n || r.coil_current_a.len() > MAX_AXES {
        return Err(format!(
            "{n} sensor values, {} codes and {} currents (at most {MAX_SENSORS} sensors with a code each, and {MAX_AXES} currents)",
            r.sensor_code.len(),
            r.coil_current_a.len()
        ));
    }
    let mut f = SensorFrame {
        version: PROTOCOL_VERSION,
        status: r.status,
        step: r.step,
        sim_time_ns: r.sim_time_ns,
        sensor_count: n as u8,
        axis_count: r.coil_current_a.len() as u8,
        manifest_id: r.manifest_id,
        speed_rad_per_s: r.speed_rad_per_s,
        rotor_angle_rad: r.rotor_angle_rad,
        ..SensorFrame::default()
    };
    f.sensor_m[..n].copy_from_slice(&r.sensor_m);
    f.sensor_code[..n].copy_from_slice(&r.sensor_code);
    f.coil_current_a[..r.coil_current_a.len()].copy_from_slice(&r.coil_current_a);
    Ok(f)
}

/// The command a step applied: the sink's (the controller's answer, held or the safe action)
/// per AMB axis in manifest order, and the current injected on top of it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandMsg {
    pub step: u64,
    /// One current per axis of the rig (A), manifest axis order.
    pub current_a: Vec<f64>,
    /// The axis the injection acts on: its index among the manifest's axes (format 3
    /// recordings made before injections named any axis wrote `"x"` or `"y"`: read as 0, 1).
    #[serde(deserialize_with = "axis_index")]
    pub injected_axis: u32,
    pub injected_a: f64,
}

/// An axis index, or the `"x"`/`"y"` older recordings wrote for the first two.
fn axis_index<'de, D: serde::Deserializer<'de>>(d: D) -> Result<u32, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Axis {
        Index(u32),
        Name(String),
    }
    match Axis::deserialize(d)? {
        Axis::Index(i) => Ok(i),
        Axis::Name(n) => match n.as_str() {
            "x" => Ok(0),
            "y" => Ok(1),
            _ => Err(serde::de::Error::custom(format!(
                "injected_axis {n:?}: expected an axis index (or x, y)"
            ))),
        },
    }
}

impl CommandMsg {
    /// The message of `c`'s first `axis_count` axes (the writer serialises the same fields
    /// without the copy, `writer::CommandRef`).
    pub fn new(step: u64, c: Command, (axis, w): (usize, f64), axis_count: usize) -> Self {
        CommandMsg {
            step,
            current_a: c.current_a[..axis_count.min(c.current_a.len())].to_vec(),
            injected_axis: axis as u32,
            injected_a: w,
        }
    }

    /// The sink's command (without the injection).
    pub fn command(&self) -> Command {
        Command::from_currents(&self.current_a)
    }

    /// The injection: its axis's index in the manifest and its current (A).
    pub fn injection(&self) -> (usize, f64) {
        (self.injected_axis as usize, self.injected_a)
    }
}

/// The plant's linear state after step `step` (at `t_{step+1}`; `[q, q̇, i_x, i_y]`, modal for
/// the reduced model). A value that is not finite (a diverged plant) reads back as NaN.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateMsg {
    pub step: u64,
    #[serde(deserialize_with = "nullable_f64s")]
    pub x: Vec<f64>,
}

/// JSON has no NaN or infinity (serde_json writes `null`): read `null` as NaN.
fn nullable_f64s<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
    let v: Vec<Option<f64>> = Deserialize::deserialize(d)?;
    Ok(v.into_iter().map(|x| x.unwrap_or(f64::NAN)).collect())
}

/// What a run was, written at its start (metadata `rotorhil.run`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// `rotorhil-recording/1`.
    pub format: String,
    pub rig_source: String,
    /// BLAKE3 of the rig and rotor as parsed: a replay refuses another rig.
    pub rig_fingerprint: String,
    pub plant: String,
    pub step_ns: u64,
    pub speed_rpm: f64,
    pub input_delay_steps: u64,
    pub controller: String,
    pub mode: String,
    pub state_count: usize,
    /// What the frames' channels are; every frame's `manifest_id` is its id.
    pub manifest: ManifestJson,
    /// How the messages are encoded (format 2 had JSON only).
    #[serde(default = "Encoding::json")]
    pub message_encoding: Encoding,
    /// The plant state is written at every step that is a multiple of this (1: every step;
    /// format 2 wrote every step).
    #[serde(default = "one")]
    pub state_every_steps: u64,
    /// A keyframe (the plant's and the loop's state, to resume a replay from) is written at
    /// every step that is a multiple of this, from the first on (0: none; files before
    /// keyframes have none).
    #[serde(default)]
    pub keyframe_every_steps: u64,
}

/// The smallest keyframe interval (steps): a batch of the recorder holds room for every
/// keyframe its 2048 steps can carry, about 40 KB each.
pub const MIN_KEYFRAME_EVERY_STEPS: u64 = 100;

fn one() -> u64 {
    1
}

/// How a recording's messages are encoded: protobuf (`rotorhil-schema`, the default: about a
/// sixth of the bytes) or JSON (readable with any text tool). Both are exact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Encoding {
    #[default]
    Protobuf,
    Json,
}

impl Encoding {
    fn json() -> Self {
        Encoding::Json
    }

    /// The MCAP message encoding (and, for protobuf, schema encoding) name.
    pub fn mcap_name(self) -> &'static str {
        match self {
            Encoding::Protobuf => "protobuf",
            Encoding::Json => "json",
        }
    }
}

impl std::str::FromStr for Encoding {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "protobuf" => Ok(Encoding::Protobuf),
            "json" => Ok(Encoding::Json),
            _ => Err(format!("{s:?}: expected protobuf or json")),
        }
    }
}

/// The format tag of [`RunInfo::format`] (3: the message encoding and the state interval; 2:
/// protocol-2 frames and the run's manifest, JSON, state every step — still read).
pub const FORMAT: &str = "rotorhil-recording/3";
/// The older format this version still reads.
pub const FORMAT_2: &str = "rotorhil-recording/2";

/// What a run did, written at its end (metadata `rotorhil.summary`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub steps_recorded: u64,
    /// Steps the writer could not keep (no free batch): none may be missing for a replay.
    pub steps_lost: u64,
    pub sensor_digest: String,
    pub events: Vec<ScheduledEvent>,
    /// Events applied after the run's event log was full (not in `events`): a replay cannot
    /// re-apply them, so it refuses such a recording.
    #[serde(default)]
    pub unlogged_events: u64,
}

fn number() -> serde_json::Value {
    serde_json::json!({"type": "number"})
}

/// The topic of the keyframes.
pub const KEYFRAME_TOPIC: &str = "/rotorhil/keyframe";

/// JSON schemas of the four topics, for viewers.
pub fn schemas() -> [(&'static str, &'static str, serde_json::Value); 4] {
    let numbers = serde_json::json!({"type": "array", "items": number()});
    [
        (
            "/rotorhil/sensors",
            "rotorhil.SensorFrame.v2",
            serde_json::json!({"type": "object", "properties": {
                "step": number(), "sim_time_ns": number(), "status": number(),
                "manifest_id": number(), "speed_rad_per_s": number(),
                "rotor_angle_rad": number(), "sensor_m": numbers, "sensor_code": numbers,
                "coil_current_a": numbers
            }}),
        ),
        (
            "/rotorhil/command",
            "rotorhil.Command",
            serde_json::json!({"type": "object", "properties": {
                "step": number(), "current_a": {"type": "array", "items": number()},
                "injected_axis": {"type": "integer", "minimum": 0}, "injected_a": number()
            }}),
        ),
        (
            "/rotorhil/state",
            "rotorhil.PlantState",
            serde_json::json!({"type": "object", "properties": {
                "step": number(), "x": {"type": "array", "items": number()}
            }}),
        ),
        (
            KEYFRAME_TOPIC,
            "rotorhil.Keyframe",
            serde_json::json!({"type": "object", "properties": {
                "version": number(), "step": number(), "plant": {"type": "object"},
                "sink": {"type": "object"}, "injection": {"type": ["object", "null"]},
                "pending_clears": {"type": "array"}, "last_command_a": {"type": "array", "items": number()},
                "last_injection": {"type": "object"}, "steps": number(), "unlogged_events": number(),
                "controller": {"type": ["array", "null"]}
            }}),
        ),
    ]
}
