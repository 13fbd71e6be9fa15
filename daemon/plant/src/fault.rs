//! Faults a test bench injects: what each one is, its parameters (SI units, units in the
//! names), and the range each parameter must lie in for a given rig.
//!
//! One type for every way a fault arrives (a scenario timeline, the control API,
//! `rotorhild --fault-at`, a recording's event log): [`Fault`] is what is applied,
//! [`FaultTarget`] is what a clear names. Sensor, amplifier and mechanical faults act on the
//! plant ([`crate::plant::Plant::apply_fault`]); link faults act on the loop between the plant
//! and the controller (the `rt` crate's stepper), so [`Fault::is_link`] tells them apart.
//!
//! The serde shape is flat and tagged by `fault`, e.g.
//! `{"fault": "sensor_offset", "channel": "amb_x", "offset_m": 2e-5}`; the same keys are what
//! `key=value` arguments give ([`Fault::from_args`]).

use serde::{Deserialize, Serialize};

pub use crate::fault_names::{ChannelName, FaultNames};
use crate::rig::Rig;

/// What a dropped-out sensor reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DropoutReads {
    /// Code 0 (a dead probe behind a bipolar converter).
    #[default]
    Zero,
    /// The converter's top code (a broken wire pulled up).
    RailHigh,
    /// The converter's bottom code.
    RailLow,
}

/// One coil of an axis's opposed pair: the one pulling the rotor toward +axis, or toward −axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Coil {
    Positive,
    Negative,
}

/// A fault (see the module docs). Each lasts until it is cleared (or its event's duration
/// ends); a second fault of the same kind on the same target replaces the first. Instant
/// faults ([`Fault::ForceImpulse`]) act once and have nothing to clear.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "fault", rename_all = "snake_case", deny_unknown_fields)]
pub enum Fault {
    // Sensors, per channel. They act on the analog value before the converter, except the
    // dropout (a converter code) and the delay (of the converted samples).
    /// The channel repeats the last sample it gave before the fault.
    SensorStuck { channel: ChannelName },
    /// A constant offset added to the channel (m).
    SensorOffset { channel: ChannelName, offset_m: f64 },
    /// An offset growing from 0 at the fault's step at this rate (m/s).
    SensorDrift {
        channel: ChannelName,
        drift_m_per_s: f64,
    },
    /// The channel's gain multiplied by this factor (1 = healthy).
    SensorGain { channel: ChannelName, factor: f64 },
    /// Extra white noise on the channel (m rms), from the fault generator (seeded from the
    /// rig's `plant.noise_seed`, apart from the sensors' own noise). With a duration: a burst.
    SensorNoise {
        channel: ChannelName,
        noise_rms_m: f64,
    },
    /// The channel reads a fixed converter code.
    SensorDropout {
        channel: ChannelName,
        #[serde(default)]
        reads: DropoutReads,
    },
    /// The channel's sign flipped (a probe wired the wrong way round).
    SensorSignFlip { channel: ChannelName },
    /// The channel's samples arrive this many steps late (on top of the loop's own delay).
    SensorDelay {
        channel: ChannelName,
        delay_steps: u32,
    },

    // Amplifier and AMB.
    /// One coil of an axis carries no current (a broken winding or a blown stage).
    CoilOpen { axis: ChannelName, coil: Coil },
    /// Every coil's current limit lowered to this (A).
    CurrentLimit { limit_a: f64 },
    /// The amplifiers' current bandwidth lowered to this (Hz).
    AmplifierBandwidth { bandwidth_hz: f64 },
    /// The bias current is gone; only the control current flows (the force becomes quadratic
    /// in it, and K_i and K_x vanish).
    BiasLoss {},
    /// The amplifiers lose power: every coil to zero, the rotor drops onto the touchdown
    /// bearing.
    PowerLoss {},

    // Mechanics.
    /// A hammer blow at a station (N·s, x and y): an instant velocity change.
    ForceImpulse {
        station: usize,
        impulse_x_n_s: f64,
        impulse_y_n_s: f64,
    },
    /// A constant force at a station (N), held until cleared.
    ForceStep {
        station: usize,
        force_x_n: f64,
        force_y_n: f64,
    },
    /// A sudden extra unbalance at the disk (blade loss): added to the present one.
    UnbalanceChange { magnitude_kg_m: f64, phase_deg: f64 },

    // Link between the plant and the controller (the same for internal and external ones).
    /// This fraction of sensor frames never reaches the controller (seeded draws).
    DropFrames { fraction: f64 },
    /// This fraction of the controller's commands is lost on the way back (seeded draws).
    DropCommands { fraction: f64 },
    /// Commands take this many more steps to reach the plant.
    CommandDelay { delay_steps: u32 },
    /// This fraction of sensor frames is delivered twice (seeded draws).
    DuplicateFrames { fraction: f64 },
    /// The controller keeps receiving the frame of the fault's step (values frozen; step and
    /// time go on).
    FreezeInput {},
}

/// The kinds of fault, by name: what a clear names (with its channel or axis).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FaultKind {
    SensorStuck,
    SensorOffset,
    SensorDrift,
    SensorGain,
    SensorNoise,
    SensorDropout,
    SensorSignFlip,
    SensorDelay,
    CoilOpen,
    CurrentLimit,
    AmplifierBandwidth,
    BiasLoss,
    PowerLoss,
    ForceImpulse,
    ForceStep,
    UnbalanceChange,
    DropFrames,
    DropCommands,
    CommandDelay,
    DuplicateFrames,
    FreezeInput,
    /// Every active fault (for a clear).
    All,
}

impl FaultKind {
    /// Whether this kind is per sensor channel.
    pub fn is_sensor(self) -> bool {
        use FaultKind::*;
        matches!(
            self,
            SensorStuck
                | SensorOffset
                | SensorDrift
                | SensorGain
                | SensorNoise
                | SensorDropout
                | SensorSignFlip
                | SensorDelay
        )
    }

    /// Whether this kind acts on the link between plant and controller.
    pub fn is_link(self) -> bool {
        use FaultKind::*;
        matches!(
            self,
            DropFrames | DropCommands | CommandDelay | DuplicateFrames | FreezeInput
        )
    }
}

/// What a clear names: a kind, and for sensor faults the channel, for an open coil the axis
/// (none: both). `{"fault": "all"}` clears everything.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultTarget {
    pub fault: FaultKind,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub channel: Option<ChannelName>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axis: Option<ChannelName>,
}

/// The longest extra sensor delay (steps): the plant keeps this many samples per channel.
pub const MAX_SENSOR_DELAY_STEPS: u32 = 64;

/// The longest extra command delay (steps), on top of the loop's input delay.
pub const MAX_COMMAND_DELAY_STEPS: u32 = 32;

/// The ranges a rig allows fault parameters in (see [`Fault::validate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultLimits {
    /// Stations are numbered 1..=this.
    pub station_count: usize,
    /// The loop's Nyquist frequency (Hz): a bandwidth at or above it cannot be resolved.
    pub nyquist_hz: f64,
    /// The amplifier's own coil current limit (A): a lowered limit lies in (0, this].
    pub current_limit_a: f64,
    /// Sensor offsets, drift over 1 s and noise are bounded by this many converter ranges.
    pub adc_range_m: f64,
    /// The largest force or impulse-per-step a station takes (N): see [`FaultLimits::from_rig`].
    pub max_force_n: f64,
    /// The largest extra unbalance (kg·m).
    pub max_unbalance_kg_m: f64,
    pub step_s: f64,
    /// The rig's sensor channels and AMB axes, by manifest name: what sensor and coil faults
    /// name, resolved to their index by [`Fault::resolve`].
    pub names: FaultNames,
}

/// Forces may be up to this many times the AMB's rated force (a shock the bearing cannot
/// hold, to watch the touchdown), but no more: far beyond, the linear model means nothing.
pub const FORCE_MULTIPLE_OF_RATED: f64 = 100.0;

impl FaultLimits {
    /// The limits of `rig`; `max_unbalance_kg_m` is the control API's limit (the caller has
    /// it from the rig's speed range and rated force).
    pub fn from_rig(rig: &Rig, max_unbalance_kg_m: f64) -> Self {
        let s = &rig.spec;
        let rated_n = s.rated_force_n();
        let step_s = s.rig.time_step_ns as f64 * 1e-9;
        FaultLimits {
            station_count: rig.rotor.stations.len(),
            nyquist_hz: 0.5 / step_s,
            current_limit_a: s
                .ambs()
                .map(|a| a.amplifier.current_limit_a)
                .fold(0.0, f64::max),
            adc_range_m: s.sensor.iter().map(|x| x.adc_range_m).fold(0.0, f64::max),
            max_force_n: FORCE_MULTIPLE_OF_RATED * rated_n.max(1.0),
            max_unbalance_kg_m,
            step_s,
            names: FaultNames::of(&crate::manifest::manifest(rig)),
        }
    }
}

/// `value` must be finite and in `[lo, hi]`; the error names the key, the value and the range.
fn check(key: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), String> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(format!(
            "{key} = {value:e}: expected {lo:e} to {hi:e}{unit}"
        ))
    }
}

impl Fault {
    /// The kind of this fault.
    pub fn kind(&self) -> FaultKind {
        use Fault::*;
        match self {
            SensorStuck { .. } => FaultKind::SensorStuck,
            SensorOffset { .. } => FaultKind::SensorOffset,
            SensorDrift { .. } => FaultKind::SensorDrift,
            SensorGain { .. } => FaultKind::SensorGain,
            SensorNoise { .. } => FaultKind::SensorNoise,
            SensorDropout { .. } => FaultKind::SensorDropout,
            SensorSignFlip { .. } => FaultKind::SensorSignFlip,
            SensorDelay { .. } => FaultKind::SensorDelay,
            CoilOpen { .. } => FaultKind::CoilOpen,
            CurrentLimit { .. } => FaultKind::CurrentLimit,
            AmplifierBandwidth { .. } => FaultKind::AmplifierBandwidth,
            BiasLoss {} => FaultKind::BiasLoss,
            PowerLoss {} => FaultKind::PowerLoss,
            ForceImpulse { .. } => FaultKind::ForceImpulse,
            ForceStep { .. } => FaultKind::ForceStep,
            UnbalanceChange { .. } => FaultKind::UnbalanceChange,
            DropFrames { .. } => FaultKind::DropFrames,
            DropCommands { .. } => FaultKind::DropCommands,
            CommandDelay { .. } => FaultKind::CommandDelay,
            DuplicateFrames { .. } => FaultKind::DuplicateFrames,
            FreezeInput {} => FaultKind::FreezeInput,
        }
    }

    /// Whether it acts on the link (the loop) rather than the plant.
    pub fn is_link(&self) -> bool {
        self.kind().is_link()
    }

    /// The sensor channel it acts on, if it is a sensor fault.
    pub fn channel(&self) -> Option<ChannelName> {
        use Fault::*;
        match *self {
            SensorStuck { channel }
            | SensorOffset { channel, .. }
            | SensorDrift { channel, .. }
            | SensorGain { channel, .. }
            | SensorNoise { channel, .. }
            | SensorDropout { channel, .. }
            | SensorSignFlip { channel }
            | SensorDelay { channel, .. } => Some(channel),
            _ => None,
        }
    }

    /// What a clear of this fault names.
    pub fn target(&self) -> FaultTarget {
        FaultTarget {
            fault: self.kind(),
            channel: self.channel(),
            axis: match *self {
                Fault::CoilOpen { axis, .. } => Some(axis),
                _ => None,
            },
        }
    }

    /// The sensor channel or AMB axis it names, mutable (for resolving it).
    fn name_mut(&mut self) -> Option<(&mut ChannelName, bool)> {
        use Fault::*;
        match self {
            SensorStuck { channel }
            | SensorOffset { channel, .. }
            | SensorDrift { channel, .. }
            | SensorGain { channel, .. }
            | SensorNoise { channel, .. }
            | SensorDropout { channel, .. }
            | SensorSignFlip { channel }
            | SensorDelay { channel, .. } => Some((channel, true)),
            CoilOpen { axis, .. } => Some((axis, false)),
            _ => None,
        }
    }

    /// Resolves the channel or axis it names against `names` (see
    /// [`crate::fault_names`]); the error names the value and lists the rig's names.
    pub fn resolve_names(&mut self, names: &FaultNames) -> Result<(), String> {
        let kind = self.kind();
        if let Some((n, sensor)) = self.name_mut() {
            *n = if sensor {
                n.resolve_sensor(names)
            } else {
                n.resolve_axis(names)
            }
            .map_err(|e| format!("{}: {e}", kind_name(kind)))?;
        }
        Ok(())
    }

    /// [`Fault::resolve_names`] without an error message: no allocation (the plant's own
    /// lookup, for a fault that reached it unresolved). False for an unknown name.
    pub fn resolve_quietly(&mut self, names: &FaultNames) -> bool {
        match self.name_mut() {
            None => true,
            Some((n, _)) if n.index().is_some() => true,
            Some((n, sensor)) => {
                let found = if sensor {
                    n.find_sensor(names)
                } else {
                    n.find_axis(names)
                };
                match found {
                    Some(r) => {
                        *n = r;
                        true
                    }
                    None => false,
                }
            }
        }
    }

    /// Checks every parameter against the rig's ranges and resolves the channel or axis it
    /// names to the rig's index: what every way a fault arrives calls before the loop sees it.
    /// The error names the key, the value and the range (a NaN or an infinity is always
    /// refused), or the unknown name and the rig's names.
    pub fn resolve(&mut self, limits: &FaultLimits) -> Result<(), String> {
        self.resolve_names(&limits.names)?;
        self.validate(limits)
    }

    /// Checks every parameter against the rig's ranges, and that the channel or axis it names
    /// is the rig's ([`Fault::resolve`] also records its index).
    pub fn validate(&self, limits: &FaultLimits) -> Result<(), String> {
        let a = limits.adc_range_m;
        use Fault::*;
        if self.channel().is_some() || matches!(self, CoilOpen { .. }) {
            let mut resolved = *self;
            resolved.resolve_names(&limits.names)?;
        }
        match *self {
            SensorStuck { .. } | SensorSignFlip { .. } | SensorDropout { .. } => Ok(()),
            BiasLoss {} | PowerLoss {} | FreezeInput {} | CoilOpen { .. } => Ok(()),
            SensorOffset { offset_m, .. } => {
                check("offset_m", offset_m, -a, a, " m (±the ADC range)")
            }
            SensorDrift { drift_m_per_s, .. } => check(
                "drift_m_per_s",
                drift_m_per_s,
                -a,
                a,
                " m/s (±the ADC range per second)",
            ),
            SensorGain { factor, .. } => check("factor", factor, -100.0, 100.0, ""),
            SensorNoise { noise_rms_m, .. } => check(
                "noise_rms_m",
                noise_rms_m,
                0.0,
                a,
                " m (up to the ADC range)",
            ),
            SensorDelay { delay_steps, .. } => check(
                "delay_steps",
                f64::from(delay_steps),
                0.0,
                f64::from(MAX_SENSOR_DELAY_STEPS),
                " steps",
            ),
            CurrentLimit { limit_a } => {
                if limit_a.is_finite() && limit_a > 0.0 && limit_a <= limits.current_limit_a {
                    Ok(())
                } else {
                    Err(format!(
                        "limit_a = {limit_a:e}: expected above 0 up to the amplifier's own {} A",
                        limits.current_limit_a
                    ))
                }
            }
            AmplifierBandwidth { bandwidth_hz } => {
                if bandwidth_hz.is_finite()
                    && bandwidth_hz > 0.0
                    && bandwidth_hz < limits.nyquist_hz
                {
                    Ok(())
                } else {
                    Err(format!(
                        "bandwidth_hz = {bandwidth_hz:e}: expected above 0 and below {} Hz (the loop's Nyquist frequency)",
                        limits.nyquist_hz
                    ))
                }
            }
            ForceImpulse {
                station,
                impulse_x_n_s,
                impulse_y_n_s,
            } => {
                check_station(station, limits)?;
                let max = limits.max_force_n * limits.step_s * 1000.0;
                check("impulse_x_n_s", impulse_x_n_s, -max, max, " N·s")?;
                check("impulse_y_n_s", impulse_y_n_s, -max, max, " N·s")
            }
            ForceStep {
                station,
                force_x_n,
                force_y_n,
            } => {
                check_station(station, limits)?;
                let max = limits.max_force_n;
                check("force_x_n", force_x_n, -max, max, " N")?;
                check("force_y_n", force_y_n, -max, max, " N")
            }
            UnbalanceChange {
                magnitude_kg_m,
                phase_deg,
            } => {
                check(
                    "magnitude_kg_m",
                    magnitude_kg_m,
                    0.0,
                    limits.max_unbalance_kg_m,
                    " kg·m",
                )?;
                check("phase_deg", phase_deg, -360.0, 360.0, " deg")
            }
            DropFrames { fraction } | DropCommands { fraction } | DuplicateFrames { fraction } => {
                check("fraction", fraction, 0.0, 1.0, "")
            }
            CommandDelay { delay_steps } => check(
                "delay_steps",
                f64::from(delay_steps),
                0.0,
                f64::from(MAX_COMMAND_DELAY_STEPS),
                " steps",
            ),
        }
    }

    /// A fault from a kind and `key=value` arguments (`rotorhil ctl fault`, `--fault-at`),
    /// read through the same serde shape as the JSON and TOML forms (numbers and names as
    /// typed). Unknown kinds or keys and missing parameters are errors naming them.
    pub fn from_args(kind: &str, args: &[&str]) -> Result<Fault, String> {
        let map = args_to_map("fault", kind, args)?;
        serde_json::from_value(serde_json::Value::Object(map))
            .map_err(|e| format!("fault {kind}: {e}"))
    }
}

impl FaultTarget {
    /// Every fault.
    pub const ALL: FaultTarget = FaultTarget {
        fault: FaultKind::All,
        channel: None,
        axis: None,
    };

    /// A clear target from a kind and `key=value` arguments (`channel=amb_x`, `axis=x`).
    pub fn from_args(kind: &str, args: &[&str]) -> Result<FaultTarget, String> {
        let map = args_to_map("fault", kind, args)?;
        let t: FaultTarget = serde_json::from_value(serde_json::Value::Object(map))
            .map_err(|e| format!("clear-fault {kind}: {e}"))?;
        t.validate()?;
        Ok(t)
    }

    /// A sensor kind needs its channel; nothing else takes one; only `coil_open` takes an axis.
    pub fn validate(&self) -> Result<(), String> {
        let k = self.fault;
        if k.is_sensor() && self.channel.is_none() {
            return Err(format!(
                "clear-fault {}: needs channel= (a sensor channel of the rig, e.g. amb_x)",
                kind_name(k)
            ));
        }
        if !k.is_sensor() && self.channel.is_some() {
            return Err(format!("clear-fault {}: takes no channel", kind_name(k)));
        }
        if k != FaultKind::CoilOpen && self.axis.is_some() {
            return Err(format!("clear-fault {}: takes no axis", kind_name(k)));
        }
        Ok(())
    }

    /// [`FaultTarget::validate`], and the channel or axis it names resolved against `names`
    /// (the error names the value and lists the rig's names).
    pub fn resolve(&mut self, names: &FaultNames) -> Result<(), String> {
        self.validate()?;
        let k = kind_name(self.fault);
        if let Some(c) = &mut self.channel {
            *c = c
                .resolve_sensor(names)
                .map_err(|e| format!("clear-fault {k}: {e}"))?;
        }
        if let Some(a) = &mut self.axis {
            *a = a
                .resolve_axis(names)
                .map_err(|e| format!("clear-fault {k}: {e}"))?;
        }
        Ok(())
    }

    /// [`FaultTarget::resolve`] without a message or allocation (the plant's own lookup);
    /// false for an unknown name.
    pub fn resolve_quietly(&mut self, names: &FaultNames) -> bool {
        let mut ok = true;
        if let Some(c) = &mut self.channel {
            match c.find_sensor(names) {
                Some(r) if c.index().is_none() => *c = r,
                None if c.index().is_none() => ok = false,
                _ => {}
            }
        }
        if let Some(a) = &mut self.axis {
            match a.find_axis(names) {
                Some(r) if a.index().is_none() => *a = r,
                None if a.index().is_none() => ok = false,
                _ => {}
            }
        }
        ok
    }

    /// Whether a fault is what this clear names.
    pub fn matches(&self, fault: &Fault) -> bool {
        self.covers(&fault.target())
    }

    /// Whether a clear of this covers the target `t` (of a fault, or a pending end): `all`
    /// covers everything, a kind without a channel (axis) every channel (axis) of it.
    pub fn covers(&self, t: &FaultTarget) -> bool {
        let same = |mine: &Option<ChannelName>, theirs: &Option<ChannelName>| match (mine, theirs) {
            (None, _) => true,
            (Some(m), Some(t)) => m.same_target(t),
            (Some(_), None) => false,
        };
        self.fault == FaultKind::All
            || (t.fault == self.fault
                && same(&self.channel, &t.channel)
                && same(&self.axis, &t.axis))
    }

    /// Whether both are the same target (kind, channel and axis; by index once resolved).
    pub fn same_target(&self, t: &FaultTarget) -> bool {
        let same = |a: &Option<ChannelName>, b: &Option<ChannelName>| match (a, b) {
            (None, None) => true,
            (Some(a), Some(b)) => a.same_target(b),
            _ => false,
        };
        self.fault == t.fault && same(&self.channel, &t.channel) && same(&self.axis, &t.axis)
    }
}

/// The snake-case name of a kind.
pub fn kind_name(k: FaultKind) -> String {
    serde_json::to_value(k)
        .ok()
        .and_then(|v| v.as_str().map(str::to_owned))
        .unwrap_or_default()
}

fn check_station(station: usize, limits: &FaultLimits) -> Result<(), String> {
    if (1..=limits.station_count).contains(&station) {
        Ok(())
    } else {
        Err(format!(
            "station = {station}: expected 1 to {} (the rotor's stations)",
            limits.station_count
        ))
    }
}

/// `tag=kind` plus `key=value` pairs as a JSON object; a value is a number if it reads as one,
/// else a string (`channel=amb_x`).
fn args_to_map(
    tag: &str,
    kind: &str,
    args: &[&str],
) -> Result<serde_json::Map<String, serde_json::Value>, String> {
    let mut map = serde_json::Map::new();
    map.insert(tag.to_owned(), serde_json::Value::String(kind.to_owned()));
    for arg in args {
        let (k, v) = arg
            .split_once('=')
            .ok_or_else(|| format!("{kind}: argument `{arg}` is not key=value"))?;
        if k.is_empty() || map.contains_key(k) {
            return Err(format!("{kind}: key `{k}` empty or given twice"));
        }
        let value = match v.parse::<f64>() {
            // JSON has no NaN or infinity: keep those as text, which serde then refuses
            // with the key's name.
            Ok(x) if x.is_finite() => {
                if let Ok(i) = v.parse::<u64>() {
                    serde_json::Value::from(i)
                } else {
                    serde_json::Value::from(x)
                }
            }
            _ => serde_json::Value::String(v.to_owned()),
        };
        map.insert(k.to_owned(), value);
    }
    Ok(map)
}

#[cfg(test)]
#[path = "fault_tests.rs"]
mod tests;
