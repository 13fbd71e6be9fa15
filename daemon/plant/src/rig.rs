//! The rig description (`config/rk4-amb.toml`, format in `docs/rig-file.md`): a serde struct
//! that mirrors the file, checked by [`RigSpec::validate`] so that every bad value is reported
//! with its file, line and key.
//!
//! The rig is a list of parts: `[[bearing]]` (a `linear` bearing with anisotropic, cross-coupled
//! stiffness and damping, or an `amb` with its current axes), `[[sensor]]` (one channel each),
//! `[[touchdown]]` (the backup bearing of a bearing) and `[[unbalance]]`. Each part has a name;
//! the keys of a part are addressed as `bearing.<name>.<key>` (see [`crate::rig_keys`]). The
//! rotor is the thesis rotor file (`rig.rotor_file`) or a `[rotor]` table in the rig file
//! ([`crate::rig_rotor`]).

use std::path::{Path, PathBuf};

use rotorhil_protocol::v2::{MAX_AXES, MAX_SENSORS};
use serde::Deserialize;

use crate::bounds::Bounds;
use crate::rig_rotor::RotorTable;
use crate::rotor_file::{self, RotorFileError, RotorSpec};

pub use crate::rig_layout::{AmbAxis, SensorChannel};

/// Most speed-grid points a rig may ask for (see [`RigSpec::validate`]): about 180 MB of ZOH
/// matrices for the reduced model.
pub const MAX_SPEED_GRID_POINTS: u64 = 10_000;

/// Most `[[bearing]]` entries: every frame carries at most [`MAX_AXES`] current axes (so at
/// most 8 single-axis AMBs); linear bearings only add stiffness, but a rotor with more than 64
/// supports is not a rotor-bearing system any more (and 64 keeps validation linear-time).
pub const MAX_BEARINGS: usize = 64;
/// Most `[[unbalance]]` entries: one per station of a 64-station rotor.
pub const MAX_UNBALANCES: usize = 64;

/// The built-in rig file, compiled in so every command works without `--config`.
pub const BUILTIN_RIG_TOML: &str = include_str!("../../../config/rk4-amb.toml");
/// The built-in rotor file (the thesis's Appendix A), referenced by the built-in rig.
pub const BUILTIN_ROTOR_FILE: &str = include_str!("../../../config/rk4-rotor.txt");
/// The name under which the built-in rig appears in messages.
pub const BUILTIN_RIG_SOURCE: &str = "<built-in config/rk4-amb.toml>";
/// The second built-in rig: the RK-4 rotor on two radial AMBs (its rotor is in the file).
pub const BUILTIN_TWO_AMB_RIG_TOML: &str = include_str!("../../../config/rk4-two-amb.toml");
/// The name under which the two-AMB rig appears in messages.
pub const BUILTIN_TWO_AMB_RIG_SOURCE: &str = "<built-in config/rk4-two-amb.toml>";

/// Errors of loading a rig: I/O, TOML syntax and schema, out-of-range values, the rotor file.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    #[error("cannot read rig file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{source_name}: {message}")]
    Toml {
        source_name: String,
        message: String,
    },
    #[error("{source_name}{}: `{key}` = {value}: {expected}", line_text(*line))]
    Invalid {
        source_name: String,
        /// The key as the campaigns address it (`bearing.amb.bias_current_a`).
        key: String,
        /// 1-based line of the key in the file, when known.
        line: Option<usize>,
        value: String,
        expected: String,
    },
    #[error("{source_name}: rotor file: {error}")]
    Rotor {
        source_name: String,
        error: RotorFileError,
    },
}

fn line_text(line: Option<usize>) -> String {
    line.map_or_else(String::new, |l| format!(", line {l}"))
}

impl RigError {
    /// Fills in the line of an [`RigError::Invalid`] key from the file's text.
    fn located(self, text: &str) -> Self {
        match self {
            RigError::Invalid {
                source_name,
                key,
                line: None,
                value,
                expected,
            } => RigError::Invalid {
                line: crate::rig_keys::line_of_key(text, &key),
                source_name,
                key,
                value,
                expected,
            },
            e => e,
        }
    }
}

/// Which AMB force model the plant steps with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AmbForceModel {
    /// `F = -K_x x + K_i I_c` (eq. 2.2).
    Linear,
    /// The opposed-pair law of eq. 2.1 with per-coil currents `I_b ± I_c` clamped at zero.
    ForceLaw,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSection {
    pub name: String,
    /// The thesis rotor file; exactly one of this and the `[rotor]` table.
    #[serde(default)]
    pub rotor_file: Option<PathBuf>,
    pub poisson_ratio: f64,
    pub time_step_ns: u64,
    pub gravity_m_per_s2: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Reduction {
    pub mode_cutoff_hz: f64,
    pub full_order: bool,
    /// Adds residual-flexibility (static-correction) modes at the stations where forces act
    /// and sensors read to the kept free-free modes (`crate::residual`). Off when absent.
    #[serde(default)]
    pub static_correction: bool,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ShaftDamping {
    pub modal_damping_ratio: f64,
}

/// A `[[bearing]]`: its kind decides its keys. Read through [`BearingRow`] (one flat table,
/// not serde's internally tagged enum, which buffers the entry and so loses toml's key names
/// and lines in its errors).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "BearingRow")]
pub enum Bearing {
    Linear(LinearBearing),
    Amb(Amb),
}

/// A `[[bearing]]` as written: every key of either kind, checked against its `kind` by
/// `TryFrom` (a missing key, or a key of the other kind, is an error naming it).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct BearingRow {
    name: String,
    kind: BearingKind,
    station: Option<usize>,
    kxx_n_per_m: Option<f64>,
    kxy_n_per_m: Option<f64>,
    kyx_n_per_m: Option<f64>,
    kyy_n_per_m: Option<f64>,
    cxx_n_s_per_m: Option<f64>,
    cxy_n_s_per_m: Option<f64>,
    cyx_n_s_per_m: Option<f64>,
    cyy_n_s_per_m: Option<f64>,
    force_station: Option<usize>,
    force_model: Option<AmbForceModel>,
    current_stiffness_n_per_a: Option<f64>,
    position_stiffness_n_per_m: Option<f64>,
    coil_turns: Option<u32>,
    pole_area_m2: Option<f64>,
    nominal_gap_m: Option<f64>,
    pole_angle_deg: Option<f64>,
    bias_current_a: Option<f64>,
    saturation_current_a: Option<f64>,
    axis_angles_deg: Option<Vec<f64>>,
    sensors: Option<Vec<String>>,
    amplifier: Option<Amplifier>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
enum BearingKind {
    Linear,
    Amb,
}

impl TryFrom<BearingRow> for Bearing {
    type Error = String;

    fn try_from(r: BearingRow) -> Result<Self, String> {
        let name = r.name.clone();
        let need = |key: &str, kind: &str| {
            format!("bearing `{name}` (kind = \"{kind}\"): missing key `{key}`")
        };
        macro_rules! req {
            ($f:ident, $kind:literal) => {
                r.$f.clone().ok_or_else(|| need(stringify!($f), $kind))?
            };
        }
        macro_rules! forbid {
            ($kind:literal, $($f:ident),*) => {
                $(if r.$f.is_some() {
                    return Err(format!(
                        "bearing `{name}`: key `{}` is not a key of kind = \"{}\"",
                        stringify!($f),
                        $kind
                    ));
                })*
            };
        }
        match r.kind {
            BearingKind::Linear => {
                forbid!(
                    "linear",
                    force_station,
                    force_model,
                    current_stiffness_n_per_a,
                    position_stiffness_n_per_m,
                    coil_turns,
                    pole_area_m2,
                    nominal_gap_m,
                    pole_angle_deg,
                    bias_current_a,
                    saturation_current_a,
                    axis_angles_deg,
                    sensors,
                    amplifier
                );
                Ok(Bearing::Linear(LinearBearing {
                    name: r.name.clone(),
                    station: req!(station, "linear"),
                    kxx_n_per_m: req!(kxx_n_per_m, "linear"),
                    kxy_n_per_m: r.kxy_n_per_m.unwrap_or(0.0),
                    kyx_n_per_m: r.kyx_n_per_m.unwrap_or(0.0),
                    kyy_n_per_m: req!(kyy_n_per_m, "linear"),
                    cxx_n_s_per_m: req!(cxx_n_s_per_m, "linear"),
                    cxy_n_s_per_m: r.cxy_n_s_per_m.unwrap_or(0.0),
                    cyx_n_s_per_m: r.cyx_n_s_per_m.unwrap_or(0.0),
                    cyy_n_s_per_m: req!(cyy_n_s_per_m, "linear"),
                }))
            }
            BearingKind::Amb => {
                forbid!(
                    "amb",
                    station,
                    kxx_n_per_m,
                    kxy_n_per_m,
                    kyx_n_per_m,
                    kyy_n_per_m,
                    cxx_n_s_per_m,
                    cxy_n_s_per_m,
                    cyx_n_s_per_m,
                    cyy_n_s_per_m
                );
                Ok(Bearing::Amb(Amb {
                    name: r.name.clone(),
                    force_station: req!(force_station, "amb"),
                    force_model: req!(force_model, "amb"),
                    current_stiffness_n_per_a: req!(current_stiffness_n_per_a, "amb"),
                    position_stiffness_n_per_m: req!(position_stiffness_n_per_m, "amb"),
                    coil_turns: req!(coil_turns, "amb"),
                    pole_area_m2: req!(pole_area_m2, "amb"),
                    nominal_gap_m: req!(nominal_gap_m, "amb"),
                    pole_angle_deg: req!(pole_angle_deg, "amb"),
                    bias_current_a: req!(bias_current_a, "amb"),
                    saturation_current_a: req!(saturation_current_a, "amb"),
                    axis_angles_deg: req!(axis_angles_deg, "amb"),
                    sensors: req!(sensors, "amb"),
                    amplifier: req!(amplifier, "amb"),
                }))
            }
        }
    }
}

impl Bearing {
    pub fn name(&self) -> &str {
        match self {
            Bearing::Linear(b) => &b.name,
            Bearing::Amb(a) => &a.name,
        }
    }

    /// The station its force acts at.
    pub fn station(&self) -> usize {
        match self {
            Bearing::Linear(b) => b.station,
            Bearing::Amb(a) => a.force_station,
        }
    }
}

/// A linear bearing: `F = −K u − C u̇` at a station, `u = (x, y)`, with anisotropic,
/// cross-coupled `K = [[kxx, kxy], [kyx, kyy]]` and `C` (e.g. a fluid-film or rolling-element
/// bearing, a bushing, a seal).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearBearing {
    pub name: String,
    pub station: usize,
    pub kxx_n_per_m: f64,
    #[serde(default)]
    pub kxy_n_per_m: f64,
    #[serde(default)]
    pub kyx_n_per_m: f64,
    pub kyy_n_per_m: f64,
    pub cxx_n_s_per_m: f64,
    #[serde(default)]
    pub cxy_n_s_per_m: f64,
    #[serde(default)]
    pub cyx_n_s_per_m: f64,
    pub cyy_n_s_per_m: f64,
}

/// A radial AMB: opposed coil pairs along each of its axes, each axis with its own current
/// command, amplifier and position sensor.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Amb {
    pub name: String,
    pub force_station: usize,
    pub force_model: AmbForceModel,
    pub current_stiffness_n_per_a: f64,
    pub position_stiffness_n_per_m: f64,
    pub coil_turns: u32,
    pub pole_area_m2: f64,
    pub nominal_gap_m: f64,
    pub pole_angle_deg: f64,
    pub bias_current_a: f64,
    pub saturation_current_a: f64,
    /// The direction of each current axis, degrees from x toward y (`[0.0, 90.0]`: x and y).
    pub axis_angles_deg: Vec<f64>,
    /// The position sensor of each axis, by `[[sensor]]` name, in axis order.
    pub sensors: Vec<String>,
    pub amplifier: Amplifier,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Amplifier {
    pub bandwidth_hz: f64,
    pub coil_resistance_ohm: f64,
    pub coil_inductance_h: f64,
    pub supply_voltage_v: f64,
    pub current_limit_a: f64,
}

/// One displacement channel: a probe at a station, reading along `angle_deg`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    pub name: String,
    pub station: usize,
    /// Direction it reads, degrees from x toward y (0: x, 90: y).
    pub angle_deg: f64,
    pub gain: f64,
    pub offset_m: f64,
    pub noise_rms_m: f64,
    pub adc_bits: u32,
    pub adc_range_m: f64,
}

/// The backup (touchdown) bearing of a bearing.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Touchdown {
    /// The `[[bearing]]` it backs up (its name); its keys are `touchdown.<bearing>.<key>`.
    pub bearing: String,
    pub station: usize,
    pub radial_clearance_m: f64,
    pub contact_stiffness_n_per_m: f64,
    pub contact_damping_n_s_per_m: f64,
    pub friction_coefficient: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Unbalance {
    pub name: String,
    pub station: usize,
    pub magnitude_kg_m: f64,
    pub phase_deg: f64,
}

/// Table III of the thesis: the approximate three-mass model.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ThreeMass {
    pub left_mass_kg: f64,
    pub middle_mass_kg: f64,
    pub right_mass_kg: f64,
    pub bushing_stiffness_n_per_m: f64,
    pub bushing_damping_n_s_per_m: f64,
    pub left_shaft_stiffness_n_per_m: f64,
    pub right_shaft_stiffness_n_per_m: f64,
    pub left_shaft_damping_n_s_per_m: f64,
    pub right_shaft_damping_n_s_per_m: f64,
}

/// How the daemon steps the plant.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantStepping {
    pub max_speed_rpm: f64,
    pub speed_grid_step_rpm: f64,
    pub touchdown_substeps: u32,
    pub noise_seed: u64,
}

/// What to do when a real-time deadline is missed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OverrunPolicy {
    /// Count the miss and go on.
    Count,
    /// Stop the run at the first miss.
    Stop,
}

/// What a step does once its commands have gone missing for too long.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MissingCommandAction {
    /// Keep applying the last good command.
    Hold,
    /// Apply zero control current.
    Zero,
}

/// Settings of the daemon around the plant.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Daemon {
    /// An explicit control socket; by default each instance has its own in the runtime
    /// directory (`rotorhil_rt::control::socket_path`).
    #[serde(default)]
    pub control_socket_path: Option<PathBuf>,
    pub overrun_policy: OverrunPolicy,
    pub missing_command_action: MissingCommandAction,
    pub missing_command_limit_steps: u64,
    pub histogram_interval_s: f64,
}

/// The whole rig file, as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigSpec {
    pub rig: RigSection,
    /// The rotor described in the rig file (instead of `rig.rotor_file`).
    #[serde(default)]
    pub rotor: Option<RotorTable>,
    pub reduction: Reduction,
    pub shaft_damping: ShaftDamping,
    #[serde(default)]
    pub bearing: Vec<Bearing>,
    #[serde(default)]
    pub sensor: Vec<Sensor>,
    #[serde(default)]
    pub touchdown: Vec<Touchdown>,
    #[serde(default)]
    pub unbalance: Vec<Unbalance>,
    /// Table III's three-mass approximation: only the thesis rig has one.
    #[serde(default)]
    pub three_mass: Option<ThreeMass>,
    pub plant: PlantStepping,
    pub daemon: Daemon,
}

/// A validated rig with its rotor loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Where the rig came from (a path or [`BUILTIN_RIG_SOURCE`]), for messages.
    pub source: String,
    pub spec: RigSpec,
    pub rotor: RotorSpec,
}

impl RigSpec {
    /// Parses a rig file's text; `source_name` is used in every error, with the line of the
    /// offending key.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, RigError> {
        crate::rig_keys::refuse_old_form(text, source_name)?;
        let spec: RigSpec = toml::from_str(text).map_err(|e| RigError::Toml {
            source_name: source_name.to_owned(),
            message: e.to_string(),
        })?;
        spec.validate(source_name).map_err(|e| e.located(text))?;
        Ok(spec)
    }

    /// The AMBs, in rig order.
    pub fn ambs(&self) -> impl Iterator<Item = &Amb> {
        self.bearing.iter().filter_map(|b| match b {
            Bearing::Amb(a) => Some(a),
            Bearing::Linear(_) => None,
        })
    }

    /// The linear bearings, in rig order.
    pub fn linear_bearings(&self) -> impl Iterator<Item = &LinearBearing> {
        self.bearing.iter().filter_map(|b| match b {
            Bearing::Linear(l) => Some(l),
            Bearing::Amb(_) => None,
        })
    }

    /// The `k`-th AMB (rig order), if there is one.
    pub fn amb(&self, k: usize) -> Option<&Amb> {
        self.ambs().nth(k)
    }

    /// The `k`-th AMB, to change (tests and campaigns).
    pub fn amb_mut(&mut self, k: usize) -> Option<&mut Amb> {
        self.bearing
            .iter_mut()
            .filter_map(|b| match b {
                Bearing::Amb(a) => Some(a),
                Bearing::Linear(_) => None,
            })
            .nth(k)
    }

    /// The `k`-th linear bearing, to change.
    pub fn linear_bearing_mut(&mut self, k: usize) -> Option<&mut LinearBearing> {
        self.bearing
            .iter_mut()
            .filter_map(|b| match b {
                Bearing::Linear(l) => Some(l),
                Bearing::Amb(_) => None,
            })
            .nth(k)
    }

    /// The sensor called `name`.
    pub fn sensor_named(&self, name: &str) -> Option<&Sensor> {
        self.sensor.iter().find(|s| s.name == name)
    }

    /// The sensor called `name`, to change.
    pub fn sensor_named_mut(&mut self, name: &str) -> Option<&mut Sensor> {
        self.sensor.iter_mut().find(|s| s.name == name)
    }

    /// Largest control current every AMB axis can take: each coil stays within
    /// `[0, current_limit_a]`, so `|i_c| ≤ current_limit_a − bias_current_a`; the smallest over
    /// the AMBs (0 for a rig without one).
    pub fn max_control_current_a(&self) -> f64 {
        self.ambs()
            .map(|a| a.amplifier.current_limit_a - a.bias_current_a)
            .reduce(f64::min)
            .unwrap_or(0.0)
    }

    /// The strongest AMB axis's rated force, `|K_i| · (current_limit_a − bias_current_a)`, N.
    pub fn rated_force_n(&self) -> f64 {
        self.ambs()
            .map(|a| {
                a.current_stiffness_n_per_a.abs()
                    * (a.amplifier.current_limit_a - a.bias_current_a).max(0.0)
            })
            .fold(0.0, f64::max)
    }

    /// The largest `|magnitude_kg_m|` of the rig's unbalances (0 without one).
    pub fn largest_unbalance_kg_m(&self) -> f64 {
        self.unbalance
            .iter()
            .map(|u| u.magnitude_kg_m.abs())
            .fold(0.0, f64::max)
    }

    /// Checks every value's range and every name (station numbers are checked against the
    /// rotor in [`Rig::from_parts`]). Each range is physical (see [`RigSpec::number_bounds`]),
    /// so that a rig that passes gives finite plant matrices.
    pub fn validate(&self, source_name: &str) -> Result<(), RigError> {
        let invalid = |key: String, value: String, expected: String| RigError::Invalid {
            source_name: source_name.to_owned(),
            key,
            line: None,
            value,
            expected,
        };
        crate::rig_keys::check_lists(self)
            .map_err(|(key, value, expected)| invalid(key, value, expected))?;
        for (key, value, bounds) in self.number_bounds() {
            bounds
                .check(value)
                .map_err(|expected| invalid(key, crate::bounds::value_text(value), expected))?;
        }
        let s = self;
        if s.rig.time_step_ns == 0 || s.rig.time_step_ns > 10_000_000 {
            return Err(invalid(
                "rig.time_step_ns".into(),
                s.rig.time_step_ns.to_string(),
                "expected a step of 1 ns to 10 ms".into(),
            ));
        }
        if !(1..=1000).contains(&s.plant.touchdown_substeps) {
            return Err(invalid(
                "plant.touchdown_substeps".into(),
                s.plant.touchdown_substeps.to_string(),
                "expected 1 to 1000 sub-steps".into(),
            ));
        }
        // Two grids of dense ZOH matrices: 601 points take about 11 MB for the reduced model.
        if s.plant.max_speed_rpm / s.plant.speed_grid_step_rpm > MAX_SPEED_GRID_POINTS as f64 {
            return Err(invalid(
                "plant.speed_grid_step_rpm".into(),
                s.plant.speed_grid_step_rpm.to_string(),
                format!("expected at most {MAX_SPEED_GRID_POINTS} grid points up to plant.max_speed_rpm (each holds two dense ZOH matrices: 601 points take 11 MB)"),
            ));
        }
        for a in s.ambs() {
            let key = |k: &str| format!("bearing.{}.{k}", a.name);
            if !(1..=100_000).contains(&a.coil_turns) {
                return Err(invalid(
                    key("coil_turns"),
                    a.coil_turns.to_string(),
                    "expected 1 to 100 000 turns per coil".into(),
                ));
            }
            if a.bias_current_a > a.amplifier.current_limit_a {
                return Err(invalid(
                    key("bias_current_a"),
                    a.bias_current_a.to_string(),
                    format!(
                        "expected at most {} = {}",
                        key("amplifier.current_limit_a"),
                        a.amplifier.current_limit_a
                    ),
                ));
            }
        }
        for sensor in &s.sensor {
            if !(1..=32).contains(&sensor.adc_bits) {
                return Err(invalid(
                    format!("sensor.{}.adc_bits", sensor.name),
                    sensor.adc_bits.to_string(),
                    "expected 1 to 32 bits".into(),
                ));
            }
        }
        for t in &s.touchdown {
            if let Some(a) = s.ambs().find(|a| a.name == t.bearing) {
                if t.radial_clearance_m >= a.nominal_gap_m {
                    return Err(invalid(
                        format!("touchdown.{}.radial_clearance_m", t.bearing),
                        t.radial_clearance_m.to_string(),
                        format!("expected less than bearing.{}.nominal_gap_m = {} (the backup bearing must catch the rotor before it touches the AMB)", a.name, a.nominal_gap_m),
                    ));
                }
            }
        }
        if let Some(table) = &s.rotor {
            table
                .validate()
                .map_err(|(key, value, expected)| invalid(key, value, expected))?;
        }
        Ok(())
    }

    /// Every number of the file with its physically meaningful range and the reason for it,
    /// keyed as the campaigns address it (`bearing.<name>.<key>`, `sensor.<name>.<key>`, …).
    /// The ranges are wide (a bench AMB rig to a large industrial machine) but finite, so no
    /// accepted value can overflow the plant's matrices or its step.
    pub fn number_bounds(&self) -> Vec<(String, f64, Bounds)> {
        let s = self;
        let stiffness = Bounds::closed(
            0.0,
            1e10,
            "N/m: from no support to a rigid rolling-element bearing (1e8 to 1e9)",
        );
        let cross_stiffness = Bounds::closed(
            -1e10,
            1e10,
            "N/m: a cross-coupled term (fluid film, seal) of either sign, up to a rigid bearing's stiffness",
        );
        let damping = Bounds::closed(
            0.0,
            1e6,
            "N·s/m: above the critical damping of 100 kg on 1e9 N/m (6e5)",
        );
        let cross_damping = Bounds::closed(
            -1e6,
            1e6,
            "N·s/m: a cross-coupled term of either sign, up to the direct terms' range",
        );
        let mass = Bounds::closed(1e-6, 1e3, "kg: 1 mg up to a large industrial rotor");
        let shaft = Bounds::closed(1.0, 1e10, "N/m: a shaft section, up to a rigid one");
        let angle = Bounds::closed(-360.0, 360.0, "degrees: one turn either way");
        let current = Bounds::closed(1e-3, 1e3, "A: up to a large industrial amplifier");
        let mut v: Vec<(String, f64, Bounds)> = vec![
            ("rig.poisson_ratio".into(), s.rig.poisson_ratio, Bounds::open(0.0, 0.5, "an isotropic solid's ratio is below 0.5 (incompressible); metals are 0.25 to 0.35")),
            ("rig.gravity_m_per_s2".into(), s.rig.gravity_m_per_s2, Bounds::closed(0.0, 100.0, "m/s²: 0 turns gravity off; up to about 10 g")),
            ("reduction.mode_cutoff_hz".into(), s.reduction.mode_cutoff_hz, Bounds::closed(1.0, 1e6, "Hz: the rigid-body modes are always kept; modes above 1 MHz are far beyond any AMB loop")),
            ("shaft_damping.modal_damping_ratio".into(), s.shaft_damping.modal_damping_ratio, Bounds::below(0.0, 1.0, "none up to just below critical damping")),
        ];
        for b in s.linear_bearings() {
            let k = |key: &str| format!("bearing.{}.{key}", b.name);
            v.extend([
                (k("kxx_n_per_m"), b.kxx_n_per_m, stiffness),
                (k("kxy_n_per_m"), b.kxy_n_per_m, cross_stiffness),
                (k("kyx_n_per_m"), b.kyx_n_per_m, cross_stiffness),
                (k("kyy_n_per_m"), b.kyy_n_per_m, stiffness),
                (k("cxx_n_s_per_m"), b.cxx_n_s_per_m, damping),
                (k("cxy_n_s_per_m"), b.cxy_n_s_per_m, cross_damping),
                (k("cyx_n_s_per_m"), b.cyx_n_s_per_m, cross_damping),
                (k("cyy_n_s_per_m"), b.cyy_n_s_per_m, damping),
            ]);
        }
        for a in s.ambs() {
            let k = |key: &str| format!("bearing.{}.{key}", a.name);
            v.extend([
                (k("current_stiffness_n_per_a"), a.current_stiffness_n_per_a, Bounds::closed(1e-3, 1e4, "N/A: radial AMBs are 10 to 1000 N/A")),
                (k("position_stiffness_n_per_m"), a.position_stiffness_n_per_m, Bounds::below(-1e9, 0.0, "N/m: an AMB's position stiffness is negative; industrial ones are -1e5 to -1e7")),
                (k("pole_area_m2"), a.pole_area_m2, Bounds::closed(1e-8, 1.0, "m²: one pole face, 0.01 mm² to 1 m²")),
                (k("nominal_gap_m"), a.nominal_gap_m, Bounds::closed(1e-6, 1e-2, "m: radial AMB gaps are 0.2 to 2 mm")),
                (k("pole_angle_deg"), a.pole_angle_deg, Bounds::below(0.0, 90.0, "degrees from the force axis: at 90 the pair exerts no force along it")),
                (k("bias_current_a"), a.bias_current_a, current),
                (k("saturation_current_a"), a.saturation_current_a, current),
                (k("amplifier.bandwidth_hz"), a.amplifier.bandwidth_hz, Bounds::closed(1.0, 1e6, "Hz: a current loop from 1 Hz; above 1 MHz it outruns any PWM amplifier's switching")),
                (k("amplifier.coil_resistance_ohm"), a.amplifier.coil_resistance_ohm, Bounds::closed(1e-6, 1e3, "Ω: a coil quadrant, 1 µΩ to 1 kΩ")),
                (k("amplifier.coil_inductance_h"), a.amplifier.coil_inductance_h, Bounds::closed(1e-9, 100.0, "H: a coil quadrant, 1 nH to 100 H")),
                (k("amplifier.supply_voltage_v"), a.amplifier.supply_voltage_v, Bounds::closed(0.1, 1e4, "V: 0.1 V up to a medium-voltage drive")),
                (k("amplifier.current_limit_a"), a.amplifier.current_limit_a, current),
            ]);
            for (i, &deg) in a.axis_angles_deg.iter().enumerate() {
                v.push((
                    format!("bearing.{}.axis_angles_deg[{i}]", a.name),
                    deg,
                    angle,
                ));
            }
        }
        for t in &s.touchdown {
            let k = |key: &str| format!("touchdown.{}.{key}", t.bearing);
            v.extend([
                (k("radial_clearance_m"), t.radial_clearance_m, Bounds::closed(1e-7, 1e-2, "m: a backup bearing's clearance, 0.1 µm to 10 mm, below the AMB gap")),
                (k("contact_stiffness_n_per_m"), t.contact_stiffness_n_per_m, Bounds::closed(1e3, 1e10, "N/m: a soft polymer liner up to a rigid steel backup bearing; stiff contacts need enough plant.touchdown_substeps, or the plant faults")),
                (k("contact_damping_n_s_per_m"), t.contact_damping_n_s_per_m, damping),
                (k("friction_coefficient"), t.friction_coefficient, Bounds::closed(0.0, 2.0, "dry friction coefficients are 0.05 to 1.5")),
            ]);
        }
        for u in &s.unbalance {
            let k = |key: &str| format!("unbalance.{}.{key}", u.name);
            v.extend([
                (
                    k("magnitude_kg_m"),
                    u.magnitude_kg_m,
                    Bounds::closed(
                        0.0,
                        1e-2,
                        "kg·m: ISO 1940 grade G630 (crankshafts) for 10 kg at 15 000 rpm is 4e-3",
                    ),
                ),
                (k("phase_deg"), u.phase_deg, angle),
            ]);
        }
        if let Some(t) = &s.three_mass {
            v.extend([
                ("three_mass.left_mass_kg".into(), t.left_mass_kg, mass),
                ("three_mass.middle_mass_kg".into(), t.middle_mass_kg, mass),
                ("three_mass.right_mass_kg".into(), t.right_mass_kg, mass),
                (
                    "three_mass.bushing_stiffness_n_per_m".into(),
                    t.bushing_stiffness_n_per_m,
                    stiffness,
                ),
                (
                    "three_mass.bushing_damping_n_s_per_m".into(),
                    t.bushing_damping_n_s_per_m,
                    damping,
                ),
                (
                    "three_mass.left_shaft_stiffness_n_per_m".into(),
                    t.left_shaft_stiffness_n_per_m,
                    shaft,
                ),
                (
                    "three_mass.right_shaft_stiffness_n_per_m".into(),
                    t.right_shaft_stiffness_n_per_m,
                    shaft,
                ),
                (
                    "three_mass.left_shaft_damping_n_s_per_m".into(),
                    t.left_shaft_damping_n_s_per_m,
                    damping,
                ),
                (
                    "three_mass.right_shaft_damping_n_s_per_m".into(),
                    t.right_shaft_damping_n_s_per_m,
                    damping,
                ),
            ]);
        }
        v.extend([
            (
                "plant.max_speed_rpm".into(),
                s.plant.max_speed_rpm,
                Bounds::closed(
                    1.0,
                    1e6,
                    "rpm: the fastest levitated rotors turn about 5e5 rpm",
                ),
            ),
            (
                "plant.speed_grid_step_rpm".into(),
                s.plant.speed_grid_step_rpm,
                Bounds::closed(1e-3, 1e6, "rpm: a grid cell, at most the whole speed range"),
            ),
            (
                "daemon.histogram_interval_s".into(),
                s.daemon.histogram_interval_s,
                Bounds::closed(1e-3, 86_400.0, "s: 1 ms to a day per .hlog interval"),
            ),
        ]);
        for sensor in &s.sensor {
            let k = |key: &str| format!("sensor.{}.{key}", sensor.name);
            v.extend([
                (k("angle_deg"), sensor.angle_deg, angle),
                (
                    k("gain"),
                    sensor.gain,
                    Bounds::closed(
                        -100.0,
                        100.0,
                        "a probe's calibration factor: 1 is ideal, negative an inverted probe",
                    ),
                ),
                (
                    k("offset_m"),
                    sensor.offset_m,
                    Bounds::closed(-1.0, 1.0, "m: a probe offset, within a metre"),
                ),
                (
                    k("noise_rms_m"),
                    sensor.noise_rms_m,
                    Bounds::closed(0.0, 1e-2, "m rms: up to 1 cm, beyond any useful probe"),
                ),
                (
                    k("adc_range_m"),
                    sensor.adc_range_m,
                    Bounds::closed(1e-9, 1.0, "m: the converter's ±range, 1 nm to 1 m"),
                ),
            ]);
        }
        if let Some(table) = &s.rotor {
            v.extend(table.number_bounds());
        }
        v
    }

    /// Every station key with its value, for the range check against the rotor.
    pub(crate) fn station_keys(&self) -> Vec<(String, usize)> {
        let s = self;
        let mut v = Vec::new();
        for b in &s.bearing {
            let key = match b {
                Bearing::Linear(_) => "station",
                Bearing::Amb(_) => "force_station",
            };
            v.push((format!("bearing.{}.{key}", b.name()), b.station()));
        }
        v.extend(
            s.sensor
                .iter()
                .map(|x| (format!("sensor.{}.station", x.name), x.station)),
        );
        v.extend(
            s.touchdown
                .iter()
                .map(|x| (format!("touchdown.{}.station", x.bearing), x.station)),
        );
        v.extend(
            s.unbalance
                .iter()
                .map(|x| (format!("unbalance.{}.station", x.name), x.station)),
        );
        v
    }
}

/// The built-in rigs' rotor file, whatever path they name (both name `rk4-rotor.txt`).
fn builtin_rotor(_: &Path) -> Result<(String, String), PathBuf> {
    Ok((
        BUILTIN_ROTOR_FILE.to_owned(),
        "<built-in config/rk4-rotor.txt>".to_owned(),
    ))
}

/// The limits on the lists, shared with [`crate::rig_keys::check_lists`].
pub(crate) const LIST_LIMITS: (usize, usize, usize) = (MAX_BEARINGS, MAX_SENSORS, MAX_AXES);

impl Rig {
    /// The rig compiled into the binaries (`config/rk4-amb.toml` with `config/rk4-rotor.txt`).
    pub fn builtin() -> Result<Self, RigError> {
        Self::from_text(BUILTIN_RIG_TOML, BUILTIN_RIG_SOURCE, builtin_rotor)
    }

    /// The second built-in rig (`config/rk4-two-amb.toml`): the RK-4 rotor on two radial AMBs.
    pub fn builtin_two_amb() -> Result<Self, RigError> {
        Self::from_text(
            BUILTIN_TWO_AMB_RIG_TOML,
            BUILTIN_TWO_AMB_RIG_SOURCE,
            builtin_rotor,
        )
    }

    /// A built-in rig by name: `rk4` or `rk4-two-amb`.
    pub fn builtin_named(name: &str) -> Option<Result<Self, RigError>> {
        match name {
            "rk4" => Some(Self::builtin()),
            "rk4-two-amb" => Some(Self::builtin_two_amb()),
            _ => None,
        }
    }

    /// Loads a rig file and its rotor: the rotor file it names (relative to the rig file's
    /// folder) or its `[rotor]` table.
    pub fn load(path: &Path) -> Result<Self, RigError> {
        let text = crate::bounded_read::read_text(path, crate::bounded_read::MAX_TOML_FILE_BYTES)
            .map_err(|source| RigError::Io {
            path: path.to_owned(),
            source,
        })?;
        let source_name = path.display().to_string();
        let folder = path.parent().unwrap_or(Path::new(".")).to_owned();
        Self::from_text(&text, &source_name, |rotor_file| {
            Err(folder.join(rotor_file))
        })
    }

    /// Parses a rig's text and loads its rotor; `rotor_text` gives the text and source name of
    /// a named rotor file (`Ok`), or the path to read it from (`Err`).
    fn from_text(
        text: &str,
        source_name: &str,
        rotor_text: impl Fn(&Path) -> Result<(String, String), PathBuf>,
    ) -> Result<Self, RigError> {
        let spec = RigSpec::parse(text, source_name)?;
        let rotor_error = |error| RigError::Rotor {
            source_name: source_name.to_owned(),
            error,
        };
        let rotor = match (&spec.rig.rotor_file, &spec.rotor) {
            (Some(file), None) => match rotor_text(file) {
                Ok((t, name)) => rotor_file::parse_rotor_file(&t, &name).map_err(rotor_error)?,
                Err(path) => rotor_file::load_rotor_file(&path).map_err(rotor_error)?,
            },
            (None, Some(table)) => table.to_rotor(source_name),
            (Some(_), Some(_)) | (None, None) => {
                return Err(RigError::Invalid {
                    source_name: source_name.to_owned(),
                    key: "rig.rotor_file".into(),
                    line: crate::rig_keys::line_of_key(text, "rig.rotor_file"),
                    value: format!("{:?}", spec.rig.rotor_file),
                    expected: "expected exactly one rotor: `rig.rotor_file` (the thesis rotor-file format) or a `[rotor]` table with `[[rotor.station]]` rows".into(),
                })
            }
        };
        Self::from_parts(source_name.to_owned(), spec, rotor).map_err(|e| e.located(text))
    }

    /// Joins a checked spec with its rotor, checking every station number against the rotor.
    pub fn from_parts(source: String, spec: RigSpec, rotor: RotorSpec) -> Result<Self, RigError> {
        let count = rotor.stations.len();
        for (key, station) in spec.station_keys() {
            if station == 0 || station > count {
                return Err(RigError::Invalid {
                    source_name: source,
                    key,
                    line: None,
                    value: station.to_string(),
                    expected: format!(
                        "expected a station number 1..={count} of the rotor {}",
                        rotor.source
                    ),
                });
            }
        }
        Ok(Rig {
            source,
            spec,
            rotor,
        })
    }

    /// The built-in rig, or the one at `path` when given.
    pub fn builtin_or_load(path: Option<&Path>) -> Result<Self, RigError> {
        match path {
            Some(p) => Self::load(p),
            None => Self::builtin(),
        }
    }

    /// See [`RigSpec::max_control_current_a`].
    pub fn max_control_current_a(&self) -> f64 {
        self.spec.max_control_current_a()
    }
}
