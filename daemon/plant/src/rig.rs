//! The rig description (`config/rk4-amb.toml`): a serde struct that mirrors the file, checked by
//! [`RigSpec::validate`] so that every bad value is reported with its key and its source.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::bounds::Bounds;
use crate::rotor_file::{self, RotorFileError, RotorSpec};

/// Most speed-grid points a rig may ask for (see [`RigSpec::validate`]): about 180 MB of ZOH
/// matrices for the reduced model.
pub const MAX_SPEED_GRID_POINTS: u64 = 10_000;

/// The built-in rig file, compiled in so every command works without `--config`.
pub const BUILTIN_RIG_TOML: &str = include_str!("../../../config/rk4-amb.toml");
/// The built-in rotor file (the thesis's Appendix A), referenced by the built-in rig.
pub const BUILTIN_ROTOR_FILE: &str = include_str!("../../../config/rk4-rotor.txt");
/// The name under which the built-in rig appears in messages.
pub const BUILTIN_RIG_SOURCE: &str = "<built-in config/rk4-amb.toml>";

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
    #[error("{source_name}: `{key}` = {value}: {expected}")]
    Invalid {
        source_name: String,
        key: &'static str,
        value: String,
        expected: String,
    },
    #[error("{source_name}: rotor file: {error}")]
    Rotor {
        source_name: String,
        error: RotorFileError,
    },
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
    pub rotor_file: PathBuf,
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

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bushing {
    pub station: usize,
    pub stiffness_x_n_per_m: f64,
    pub stiffness_y_n_per_m: f64,
    pub damping_x_n_s_per_m: f64,
    pub damping_y_n_s_per_m: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Amb {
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

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensor {
    pub station: usize,
    pub gain: f64,
    pub offset_m: f64,
    pub noise_rms_m: f64,
    pub adc_bits: u32,
    pub adc_range_m: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sensors {
    pub amb: Sensor,
    pub disk: Sensor,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Touchdown {
    pub station: usize,
    pub radial_clearance_m: f64,
    pub contact_stiffness_n_per_m: f64,
    pub contact_damping_n_s_per_m: f64,
    pub friction_coefficient: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Unbalance {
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
    pub reduction: Reduction,
    pub shaft_damping: ShaftDamping,
    pub bushing: Bushing,
    pub amb: Amb,
    pub amplifier: Amplifier,
    pub sensors: Sensors,
    pub touchdown: Touchdown,
    pub unbalance: Unbalance,
    pub three_mass: ThreeMass,
    pub plant: PlantStepping,
    pub daemon: Daemon,
}

/// A validated rig with its rotor file loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct Rig {
    /// Where the rig came from (a path or [`BUILTIN_RIG_SOURCE`]), for messages.
    pub source: String,
    pub spec: RigSpec,
    pub rotor: RotorSpec,
}

impl RigSpec {
    /// Parses a rig file's text; `source_name` is used in every error.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, RigError> {
        let spec: RigSpec = toml::from_str(text).map_err(|e| RigError::Toml {
            source_name: source_name.to_owned(),
            message: e.to_string(),
        })?;
        spec.validate(source_name)?;
        Ok(spec)
    }

    /// Checks every value's range (station numbers are checked against the rotor in
    /// [`Rig::from_parts`]). Each range is physical (see [`RigSpec::number_bounds`]), so that a
    /// rig that passes gives finite plant matrices.
    pub fn validate(&self, source_name: &str) -> Result<(), RigError> {
        let s = self;
        for (key, value, bounds) in self.number_bounds() {
            bounds.check(value).map_err(|expected| RigError::Invalid {
                source_name: source_name.to_owned(),
                key,
                value: crate::bounds::value_text(value),
                expected,
            })?;
        }
        let invalid = |key: &'static str, value: String, expected: &str| RigError::Invalid {
            source_name: source_name.to_owned(),
            key,
            value,
            expected: expected.to_owned(),
        };
        if s.rig.time_step_ns == 0 || s.rig.time_step_ns > 10_000_000 {
            return Err(invalid(
                "rig.time_step_ns",
                s.rig.time_step_ns.to_string(),
                "expected a step of 1 ns to 10 ms",
            ));
        }
        if !(1..=1000).contains(&s.plant.touchdown_substeps) {
            return Err(invalid(
                "plant.touchdown_substeps",
                s.plant.touchdown_substeps.to_string(),
                "expected 1 to 1000 sub-steps",
            ));
        }
        // Two grids of dense ZOH matrices: 601 points take about 11 MB for the reduced model.
        if s.plant.max_speed_rpm / s.plant.speed_grid_step_rpm > MAX_SPEED_GRID_POINTS as f64 {
            return Err(invalid(
                "plant.speed_grid_step_rpm",
                s.plant.speed_grid_step_rpm.to_string(),
                &format!("expected at most {MAX_SPEED_GRID_POINTS} grid points up to plant.max_speed_rpm (each holds two dense ZOH matrices: 601 points take 11 MB)"),
            ));
        }
        if !(1..=100_000).contains(&s.amb.coil_turns) {
            return Err(invalid(
                "amb.coil_turns",
                s.amb.coil_turns.to_string(),
                "expected 1 to 100 000 turns per coil",
            ));
        }
        for (key, bits) in [
            ("sensors.amb.adc_bits", s.sensors.amb.adc_bits),
            ("sensors.disk.adc_bits", s.sensors.disk.adc_bits),
        ] {
            if !(1..=32).contains(&bits) {
                return Err(invalid(key, bits.to_string(), "expected 1 to 32 bits"));
            }
        }
        if s.touchdown.radial_clearance_m >= s.amb.nominal_gap_m {
            return Err(invalid(
                "touchdown.radial_clearance_m",
                s.touchdown.radial_clearance_m.to_string(),
                &format!("expected less than amb.nominal_gap_m = {} (the backup bearing must catch the rotor before it touches the AMB)", s.amb.nominal_gap_m),
            ));
        }
        if s.amb.bias_current_a > s.amplifier.current_limit_a {
            return Err(invalid(
                "amb.bias_current_a",
                s.amb.bias_current_a.to_string(),
                &format!(
                    "expected at most amplifier.current_limit_a = {}",
                    s.amplifier.current_limit_a
                ),
            ));
        }
        Ok(())
    }

    /// Every number of the file with its physically meaningful range and the reason for it.
    /// The ranges are wide (a bench AMB rig to a large industrial machine) but finite, so no
    /// accepted value can overflow the plant's matrices or its step.
    pub fn number_bounds(&self) -> Vec<(&'static str, f64, Bounds)> {
        let s = self;
        let stiffness = Bounds::closed(
            0.0,
            1e10,
            "N/m: from no support to a rigid rolling-element bearing (1e8 to 1e9)",
        );
        let damping = Bounds::closed(
            0.0,
            1e6,
            "N·s/m: above the critical damping of 100 kg on 1e9 N/m (6e5)",
        );
        let mass = Bounds::closed(1e-6, 1e3, "kg: 1 mg up to a large industrial rotor");
        let shaft = Bounds::closed(1.0, 1e10, "N/m: a shaft section, up to a rigid one");
        let sensor = |gain, offset, noise, range| {
            [
                (
                    gain,
                    Bounds::closed(
                        -100.0,
                        100.0,
                        "a probe's calibration factor: 1 is ideal, negative an inverted probe",
                    ),
                ),
                (
                    offset,
                    Bounds::closed(-1.0, 1.0, "m: a probe offset, within a metre"),
                ),
                (
                    noise,
                    Bounds::closed(0.0, 1e-2, "m rms: up to 1 cm, beyond any useful probe"),
                ),
                (
                    range,
                    Bounds::closed(1e-9, 1.0, "m: the converter's ±range, 1 nm to 1 m"),
                ),
            ]
        };
        let amb_sensor = sensor(
            s.sensors.amb.gain,
            s.sensors.amb.offset_m,
            s.sensors.amb.noise_rms_m,
            s.sensors.amb.adc_range_m,
        );
        let disk_sensor = sensor(
            s.sensors.disk.gain,
            s.sensors.disk.offset_m,
            s.sensors.disk.noise_rms_m,
            s.sensors.disk.adc_range_m,
        );
        let mut v = vec![
            ("rig.poisson_ratio", s.rig.poisson_ratio, Bounds::open(0.0, 0.5, "an isotropic solid's ratio is below 0.5 (incompressible); metals are 0.25 to 0.35")),
            ("rig.gravity_m_per_s2", s.rig.gravity_m_per_s2, Bounds::closed(0.0, 100.0, "m/s²: 0 turns gravity off; up to about 10 g")),
            ("reduction.mode_cutoff_hz", s.reduction.mode_cutoff_hz, Bounds::closed(1.0, 1e6, "Hz: the rigid-body modes are always kept; modes above 1 MHz are far beyond any AMB loop")),
            ("shaft_damping.modal_damping_ratio", s.shaft_damping.modal_damping_ratio, Bounds::below(0.0, 1.0, "none up to just below critical damping")),
            ("bushing.stiffness_x_n_per_m", s.bushing.stiffness_x_n_per_m, stiffness),
            ("bushing.stiffness_y_n_per_m", s.bushing.stiffness_y_n_per_m, stiffness),
            ("bushing.damping_x_n_s_per_m", s.bushing.damping_x_n_s_per_m, damping),
            ("bushing.damping_y_n_s_per_m", s.bushing.damping_y_n_s_per_m, damping),
            ("amb.current_stiffness_n_per_a", s.amb.current_stiffness_n_per_a, Bounds::closed(1e-3, 1e4, "N/A: radial AMBs are 10 to 1000 N/A")),
            ("amb.position_stiffness_n_per_m", s.amb.position_stiffness_n_per_m, Bounds::below(-1e9, 0.0, "N/m: an AMB's position stiffness is negative; industrial ones are -1e5 to -1e7")),
            ("amb.pole_area_m2", s.amb.pole_area_m2, Bounds::closed(1e-8, 1.0, "m²: one pole face, 0.01 mm² to 1 m²")),
            ("amb.nominal_gap_m", s.amb.nominal_gap_m, Bounds::closed(1e-6, 1e-2, "m: radial AMB gaps are 0.2 to 2 mm")),
            ("amb.pole_angle_deg", s.amb.pole_angle_deg, Bounds::below(0.0, 90.0, "degrees from the force axis: at 90 the pair exerts no force along it")),
            ("amb.bias_current_a", s.amb.bias_current_a, Bounds::closed(1e-3, 1e3, "A: up to a large industrial amplifier")),
            ("amb.saturation_current_a", s.amb.saturation_current_a, Bounds::closed(1e-3, 1e3, "A: up to a large industrial amplifier")),
            ("amplifier.bandwidth_hz", s.amplifier.bandwidth_hz, Bounds::closed(1.0, 1e6, "Hz: a current loop from 1 Hz; above 1 MHz it outruns any PWM amplifier's switching")),
            ("amplifier.coil_resistance_ohm", s.amplifier.coil_resistance_ohm, Bounds::closed(1e-6, 1e3, "Ω: a coil quadrant, 1 µΩ to 1 kΩ")),
            ("amplifier.coil_inductance_h", s.amplifier.coil_inductance_h, Bounds::closed(1e-9, 100.0, "H: a coil quadrant, 1 nH to 100 H")),
            ("amplifier.supply_voltage_v", s.amplifier.supply_voltage_v, Bounds::closed(0.1, 1e4, "V: 0.1 V up to a medium-voltage drive")),
            ("amplifier.current_limit_a", s.amplifier.current_limit_a, Bounds::closed(1e-3, 1e3, "A: up to a large industrial amplifier")),
            ("touchdown.radial_clearance_m", s.touchdown.radial_clearance_m, Bounds::closed(1e-7, 1e-2, "m: a backup bearing's clearance, 0.1 µm to 10 mm, below the AMB gap")),
            ("touchdown.contact_stiffness_n_per_m", s.touchdown.contact_stiffness_n_per_m, Bounds::closed(1e3, 1e10, "N/m: a soft polymer liner up to a rigid steel backup bearing; stiff contacts need enough plant.touchdown_substeps, or the plant faults")),
            ("touchdown.contact_damping_n_s_per_m", s.touchdown.contact_damping_n_s_per_m, damping),
            ("touchdown.friction_coefficient", s.touchdown.friction_coefficient, Bounds::closed(0.0, 2.0, "dry friction coefficients are 0.05 to 1.5")),
            ("unbalance.magnitude_kg_m", s.unbalance.magnitude_kg_m, Bounds::closed(0.0, 1e-2, "kg·m: ISO 1940 grade G630 (crankshafts) for 10 kg at 15 000 rpm is 4e-3")),
            ("unbalance.phase_deg", s.unbalance.phase_deg, Bounds::closed(-360.0, 360.0, "degrees: one turn either way")),
            ("three_mass.left_mass_kg", s.three_mass.left_mass_kg, mass),
            ("three_mass.middle_mass_kg", s.three_mass.middle_mass_kg, mass),
            ("three_mass.right_mass_kg", s.three_mass.right_mass_kg, mass),
            ("three_mass.bushing_stiffness_n_per_m", s.three_mass.bushing_stiffness_n_per_m, stiffness),
            ("three_mass.bushing_damping_n_s_per_m", s.three_mass.bushing_damping_n_s_per_m, damping),
            ("three_mass.left_shaft_stiffness_n_per_m", s.three_mass.left_shaft_stiffness_n_per_m, shaft),
            ("three_mass.right_shaft_stiffness_n_per_m", s.three_mass.right_shaft_stiffness_n_per_m, shaft),
            ("three_mass.left_shaft_damping_n_s_per_m", s.three_mass.left_shaft_damping_n_s_per_m, damping),
            ("three_mass.right_shaft_damping_n_s_per_m", s.three_mass.right_shaft_damping_n_s_per_m, damping),
            ("plant.max_speed_rpm", s.plant.max_speed_rpm, Bounds::closed(1.0, 1e6, "rpm: the fastest levitated rotors turn about 5e5 rpm")),
            ("plant.speed_grid_step_rpm", s.plant.speed_grid_step_rpm, Bounds::closed(1e-3, 1e6, "rpm: a grid cell, at most the whole speed range")),
            ("daemon.histogram_interval_s", s.daemon.histogram_interval_s, Bounds::closed(1e-3, 86_400.0, "s: 1 ms to a day per .hlog interval")),
        ];
        let keys = [
            [
                "sensors.amb.gain",
                "sensors.amb.offset_m",
                "sensors.amb.noise_rms_m",
                "sensors.amb.adc_range_m",
            ],
            [
                "sensors.disk.gain",
                "sensors.disk.offset_m",
                "sensors.disk.noise_rms_m",
                "sensors.disk.adc_range_m",
            ],
        ];
        for (keys, values) in keys.into_iter().zip([amb_sensor, disk_sensor]) {
            for (key, (value, bounds)) in keys.into_iter().zip(values) {
                v.push((key, value, bounds));
            }
        }
        v
    }

    /// Every station key with its value, for the range check against the rotor file.
    fn station_keys(&self) -> [(&'static str, usize); 6] {
        let s = self;
        [
            ("bushing.station", s.bushing.station),
            ("amb.force_station", s.amb.force_station),
            ("sensors.amb.station", s.sensors.amb.station),
            ("sensors.disk.station", s.sensors.disk.station),
            ("touchdown.station", s.touchdown.station),
            ("unbalance.station", s.unbalance.station),
        ]
    }
}

impl Rig {
    /// The rig compiled into the binaries (`config/rk4-amb.toml` with `config/rk4-rotor.txt`).
    pub fn builtin() -> Result<Self, RigError> {
        let spec = RigSpec::parse(BUILTIN_RIG_TOML, BUILTIN_RIG_SOURCE)?;
        let rotor =
            rotor_file::parse_rotor_file(BUILTIN_ROTOR_FILE, "<built-in config/rk4-rotor.txt>")
                .map_err(|error| RigError::Rotor {
                    source_name: BUILTIN_RIG_SOURCE.to_owned(),
                    error,
                })?;
        Self::from_parts(BUILTIN_RIG_SOURCE.to_owned(), spec, rotor)
    }

    /// Loads a rig file and the rotor file it names (relative to the rig file's folder).
    pub fn load(path: &Path) -> Result<Self, RigError> {
        let text = crate::bounded_read::read_text(path, crate::bounded_read::MAX_TOML_FILE_BYTES)
            .map_err(|source| RigError::Io {
            path: path.to_owned(),
            source,
        })?;
        let source_name = path.display().to_string();
        let spec = RigSpec::parse(&text, &source_name)?;
        let rotor_path = path
            .parent()
            .unwrap_or(Path::new("."))
            .join(&spec.rig.rotor_file);
        let rotor = rotor_file::load_rotor_file(&rotor_path).map_err(|error| RigError::Rotor {
            source_name: source_name.clone(),
            error,
        })?;
        Self::from_parts(source_name, spec, rotor)
    }

    /// Joins a checked spec with its rotor, checking every station number against the rotor.
    pub fn from_parts(source: String, spec: RigSpec, rotor: RotorSpec) -> Result<Self, RigError> {
        let count = rotor.stations.len();
        for (key, station) in spec.station_keys() {
            if station == 0 || station > count {
                return Err(RigError::Invalid {
                    source_name: source,
                    key,
                    value: station.to_string(),
                    expected: format!(
                        "expected a station number 1..={count} of the rotor file {}",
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
}
