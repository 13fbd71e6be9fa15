//! The messages of a recording, as JSON (exact: `f64`s are written shortest-round-trip and read
//! with `float_roundtrip`, so a value read back has the bits that were written).

use rotorhil_plant::plant::{Command, SensorReadings};
use rotorhil_rt::lockstep::{CurrentAxis, ScheduledEvent};
use serde::{Deserialize, Serialize};

/// One step's sensor frame: everything the plant's `sense` returned.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorMsg {
    pub step: u64,
    pub time_ns: u64,
    pub amb_x_m: f64,
    pub amb_y_m: f64,
    pub disk_x_m: f64,
    pub disk_y_m: f64,
    pub amb_x_code: i32,
    pub amb_y_code: i32,
    pub disk_x_code: i32,
    pub disk_y_code: i32,
    pub coil_current_x_a: f64,
    pub coil_current_y_a: f64,
    pub speed_rad_per_s: f64,
    pub rotor_angle_rad: f64,
    pub in_contact: bool,
    pub amb_enabled: bool,
}

impl From<&SensorReadings> for SensorMsg {
    fn from(r: &SensorReadings) -> Self {
        SensorMsg {
            step: r.step,
            time_ns: r.time_ns,
            amb_x_m: r.amb_x.value_m,
            amb_y_m: r.amb_y.value_m,
            disk_x_m: r.disk_x.value_m,
            disk_y_m: r.disk_y.value_m,
            amb_x_code: r.amb_x.code,
            amb_y_code: r.amb_y.code,
            disk_x_code: r.disk_x.code,
            disk_y_code: r.disk_y.code,
            coil_current_x_a: r.coil_current_x_a,
            coil_current_y_a: r.coil_current_y_a,
            speed_rad_per_s: r.speed_rad_per_s,
            rotor_angle_rad: r.rotor_angle_rad,
            in_contact: r.in_contact,
            amb_enabled: r.amb_enabled,
        }
    }
}

impl SensorMsg {
    /// Equal bit for bit (`==` would call `-0.0` and `0.0` equal).
    pub fn same_bits(&self, other: &SensorMsg) -> bool {
        let f = |m: &SensorMsg| {
            [
                m.amb_x_m,
                m.amb_y_m,
                m.disk_x_m,
                m.disk_y_m,
                m.coil_current_x_a,
                m.coil_current_y_a,
                m.speed_rad_per_s,
                m.rotor_angle_rad,
            ]
            .map(f64::to_bits)
        };
        let i = |m: &SensorMsg| {
            (
                m.step,
                m.time_ns,
                [m.amb_x_code, m.amb_y_code, m.disk_x_code, m.disk_y_code],
                m.in_contact,
                m.amb_enabled,
            )
        };
        f(self) == f(other) && i(self) == i(other)
    }
}

/// The command a step applied: the sink's (the controller's answer, held or the safe action),
/// and the current injected on top of it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandMsg {
    pub step: u64,
    pub current_x_a: f64,
    pub current_y_a: f64,
    pub injected_axis: CurrentAxis,
    pub injected_a: f64,
}

impl CommandMsg {
    pub fn new(step: u64, c: Command, (axis, w): (CurrentAxis, f64)) -> Self {
        CommandMsg {
            step,
            current_x_a: c.current_x_a,
            current_y_a: c.current_y_a,
            injected_axis: axis,
            injected_a: w,
        }
    }

    /// The sink's command (without the injection).
    pub fn command(&self) -> Command {
        Command {
            current_x_a: self.current_x_a,
            current_y_a: self.current_y_a,
        }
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
}

/// The format tag of [`RunInfo::format`].
pub const FORMAT: &str = "rotorhil-recording/1";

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

/// JSON schemas of the three topics, for viewers.
pub fn schemas() -> [(&'static str, &'static str, serde_json::Value); 3] {
    let sensors: serde_json::Map<String, serde_json::Value> = [
        "step",
        "time_ns",
        "amb_x_m",
        "amb_y_m",
        "disk_x_m",
        "disk_y_m",
        "amb_x_code",
        "amb_y_code",
        "disk_x_code",
        "disk_y_code",
        "coil_current_x_a",
        "coil_current_y_a",
        "speed_rad_per_s",
        "rotor_angle_rad",
    ]
    .into_iter()
    .map(|k| (k.to_owned(), number()))
    .chain(
        ["in_contact", "amb_enabled"]
            .into_iter()
            .map(|k| (k.to_owned(), serde_json::json!({"type": "boolean"}))),
    )
    .collect();
    [
        (
            "/rotorhil/sensors",
            "rotorhil.SensorFrame",
            serde_json::json!({"type": "object", "properties": sensors}),
        ),
        (
            "/rotorhil/command",
            "rotorhil.Command",
            serde_json::json!({"type": "object", "properties": {
                "step": number(), "current_x_a": number(), "current_y_a": number(),
                "injected_axis": {"type": "string", "enum": ["x", "y"]}, "injected_a": number()
            }}),
        ),
        (
            "/rotorhil/state",
            "rotorhil.PlantState",
            serde_json::json!({"type": "object", "properties": {
                "step": number(), "x": {"type": "array", "items": number()}
            }}),
        ),
    ]
}
