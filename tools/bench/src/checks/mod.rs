//! The checks a scenario can ask for, one family per file. Each check is an evaluator fed the
//! recording one step at a time ([`Frame`]), so memory stays bounded by its plot envelope,
//! and finished with the run's summary JSON ([`Context`]).

mod counters;
mod current;
mod digest;
mod displacement;
mod envelope;
mod iso_zone;
mod settle;
mod signal;
mod stability;
mod touchdown;

use rotorhil_protocol::v2::{MAX_AXES, MAX_SENSORS};
use serde::Deserialize;

pub use counters::{Counter, LatencyMetric, Percentile};
pub use envelope::{Envelope, MAX_TRACE_POINTS};
pub use signal::{Resolved, Signal};

use crate::result::CheckResult;

/// One `[[check]]` table, tagged by `kind`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum CheckSpec {
    /// max / rms / peak-to-peak of a signal over a window ≤ `limit_m`.
    Displacement {
        signal: Signal,
        stat: displacement::Stat,
        #[serde(default)]
        from_s: f64,
        to_s: Option<f64>,
        limit_m: f64,
    },
    /// The ISO 14839-2 vibration zone of the largest radial displacement ≤ `zone`.
    Iso14839_2Zone {
        #[serde(default = "default_zone_signal")]
        signal: Signal,
        zone: char,
        #[serde(default)]
        from_s: f64,
        to_s: Option<f64>,
        /// C_min (m); by default the rig's touchdown clearance.
        c_min_m: Option<f64>,
        /// Zone boundaries A/B, B/C, C/D as fractions of C_min (default: the standard's).
        boundaries_c_min: Option<[f64; 3]>,
    },
    /// Touchdown contacts (rising edges of the frames' `in_contact`) in a window ≤ `max_count`.
    TouchdownContacts {
        #[serde(default)]
        from_s: f64,
        to_s: Option<f64>,
        max_count: u64,
    },
    /// After `after_s`, |signal| is inside `band_m` from `after_s + within_s` to `to_s`.
    Settles {
        signal: Signal,
        after_s: f64,
        within_s: f64,
        band_m: f64,
        to_s: Option<f64>,
    },
    /// Largest |coil control current| on an axis (or both) ≤ `limit_a`.
    CoilCurrentPeak {
        #[serde(default)]
        axis: current::Axis,
        #[serde(default)]
        from_s: f64,
        to_s: Option<f64>,
        limit_a: f64,
    },
    /// Time with a coil current at the amplifier's limit ≤ `max_time_s`.
    TimeAtCurrentLimit {
        #[serde(default)]
        from_s: f64,
        to_s: Option<f64>,
        max_time_s: f64,
        /// The limit of the control current (A); by default the rig's
        /// `amplifier.current_limit_a − amb.bias_current_a` (where the amplifier stops it).
        current_limit_a: Option<f64>,
    },
    /// A counter of the summary (late commands, safe-action steps, missed deadlines, …) ≤ `max`.
    /// (`min` defaults to 0; give `max`, `min` or both.)
    Counter {
        counter: Counter,
        #[serde(default)]
        min: u64,
        max: Option<u64>,
    },
    /// A latency percentile of the summary ≤ `limit_ns`.
    Latency {
        metric: LatencyMetric,
        percentile: Percentile,
        limit_ns: u64,
    },
    /// Peak of the sensitivity function from the scenario's `sine_sweep` ≤ a zone or `limit_db`.
    StabilityMargin {
        #[serde(default)]
        axis: current::Axis,
        zone: Option<char>,
        limit_db: Option<f64>,
    },
    /// The run's `sensor_digest` equals `expected` (`rotorhil test --bless` rewrites it).
    SensorDigest { expected: String },
}

fn default_zone_signal() -> Signal {
    Signal::TouchdownRadius
}

/// A validation error: the key inside the check table and the message.
pub type KeyError = (String, String);

fn key(k: &str, m: impl Into<String>) -> KeyError {
    (k.to_owned(), m.into())
}

/// `[from_s, to_s]` inside `[0, duration_s]` and not empty.
fn check_window(from_s: f64, to_s: Option<f64>, duration_s: f64) -> Result<(), KeyError> {
    if !(0.0..duration_s).contains(&from_s) {
        return Err(key(
            "from_s",
            format!("{from_s} is outside the run, 0 to duration_s = {duration_s} s"),
        ));
    }
    if let Some(t) = to_s {
        if !(t > from_s && t <= duration_s) {
            return Err(key(
                "to_s",
                format!(
                    "{t} is not after from_s = {from_s} and within duration_s = {duration_s} s"
                ),
            ));
        }
    }
    Ok(())
}

fn positive(name: &str, v: f64) -> Result<(), KeyError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(key(name, format!("{v} is not a positive finite number")))
    }
}

fn zone_letter(name: &str, z: char) -> Result<(), KeyError> {
    if ('A'..='D').contains(&z) {
        Ok(())
    } else {
        Err(key(name, format!("`{z}`: expected a zone A, B, C or D")))
    }
}

impl CheckSpec {
    /// The `kind` as written in the file.
    pub fn kind(&self) -> &'static str {
        match self {
            CheckSpec::Displacement { .. } => "displacement",
            CheckSpec::Iso14839_2Zone { .. } => "iso14839_2_zone",
            CheckSpec::TouchdownContacts { .. } => "touchdown_contacts",
            CheckSpec::Settles { .. } => "settles",
            CheckSpec::CoilCurrentPeak { .. } => "coil_current_peak",
            CheckSpec::TimeAtCurrentLimit { .. } => "time_at_current_limit",
            CheckSpec::Counter { .. } => "counter",
            CheckSpec::Latency { .. } => "latency",
            CheckSpec::StabilityMargin { .. } => "stability_margin",
            CheckSpec::SensorDigest { .. } => "sensor_digest",
        }
    }

    /// Checks the values against each other and the run's duration.
    pub fn validate(&self, duration_s: f64) -> Result<(), KeyError> {
        match self {
            CheckSpec::Displacement {
                from_s,
                to_s,
                limit_m,
                ..
            } => {
                check_window(*from_s, *to_s, duration_s)?;
                positive("limit_m", *limit_m)
            }
            CheckSpec::Iso14839_2Zone {
                zone,
                from_s,
                to_s,
                c_min_m,
                boundaries_c_min,
                ..
            } => {
                zone_letter("zone", *zone)?;
                check_window(*from_s, *to_s, duration_s)?;
                if let Some(c) = c_min_m {
                    positive("c_min_m", *c)?;
                }
                if let Some(b) = boundaries_c_min {
                    if !(b[0] > 0.0 && b[0] < b[1] && b[1] < b[2] && b[2].is_finite()) {
                        return Err(key(
                            "boundaries_c_min",
                            format!("{b:?}: expected three increasing positive fractions"),
                        ));
                    }
                }
                Ok(())
            }
            CheckSpec::TouchdownContacts { from_s, to_s, .. } => {
                check_window(*from_s, *to_s, duration_s)
            }
            CheckSpec::Settles {
                after_s,
                within_s,
                band_m,
                to_s,
                ..
            } => {
                check_window(*after_s, *to_s, duration_s)
                    .map_err(|(k, m)| (if k == "from_s" { "after_s".into() } else { k }, m))?;
                positive("band_m", *band_m)?;
                let end = to_s.unwrap_or(duration_s);
                if !(*within_s >= 0.0 && after_s + within_s < end) {
                    return Err(key(
                        "within_s",
                        format!(
                            "{within_s}: after_s + within_s must be before the window's end ({end} s)"
                        ),
                    ));
                }
                Ok(())
            }
            CheckSpec::CoilCurrentPeak {
                from_s,
                to_s,
                limit_a,
                ..
            } => {
                check_window(*from_s, *to_s, duration_s)?;
                positive("limit_a", *limit_a)
            }
            CheckSpec::TimeAtCurrentLimit {
                from_s,
                to_s,
                max_time_s,
                current_limit_a,
            } => {
                check_window(*from_s, *to_s, duration_s)?;
                if !(*max_time_s >= 0.0 && max_time_s.is_finite()) {
                    return Err(key("max_time_s", format!("{max_time_s} is not ≥ 0")));
                }
                if let Some(l) = current_limit_a {
                    positive("current_limit_a", *l)?;
                }
                Ok(())
            }
            CheckSpec::Counter { min, max, .. } => match max {
                None if *min == 0 => Err(key("max", "give max, min or both")),
                Some(m) if m < min => Err(key("max", format!("{m} is below min = {min}"))),
                _ => Ok(()),
            },
            CheckSpec::Latency { .. } => Ok(()),
            CheckSpec::StabilityMargin { zone, limit_db, .. } => match (zone, limit_db) {
                (Some(z), None) => zone_letter("zone", *z),
                (None, Some(l)) => positive("limit_db", *l),
                _ => Err(key("zone", "give exactly one of zone and limit_db")),
            },
            CheckSpec::SensorDigest { expected } => {
                if expected.is_empty()
                    || (expected.len() == 64 && expected.bytes().all(|b| b.is_ascii_hexdigit()))
                {
                    Ok(())
                } else {
                    Err(key(
                        "expected",
                        format!("`{expected}`: expected 64 hex digits (or \"\" to --bless)"),
                    ))
                }
            }
        }
    }

    /// Whether any signal of the check needs the recorded plant state.
    pub fn needs_state(&self) -> bool {
        match self {
            CheckSpec::Displacement { signal, .. }
            | CheckSpec::Iso14839_2Zone { signal, .. }
            | CheckSpec::Settles { signal, .. } => signal.needs_state(),
            _ => false,
        }
    }

    /// Whether the check's signal and axis (if it has them) are a channel and an axis of `m`
    /// (and a touchdown bearing among `touchdowns`, the rig's in rig order): a scenario naming
    /// one the rig does not have is refused before its case runs.
    pub fn check_signal(
        &self,
        m: &rotorhil_protocol::v2::Manifest,
        touchdowns: &[String],
    ) -> Result<(), String> {
        match self {
            CheckSpec::Displacement { signal, .. }
            | CheckSpec::Iso14839_2Zone { signal, .. }
            | CheckSpec::Settles { signal, .. } => signal.resolve(m, touchdowns).map(|_| ()),
            CheckSpec::CoilCurrentPeak { axis, .. } => axis.resolve(m).map(|_| ()),
            _ => Ok(()),
        }
    }

    /// The check's evaluator for a run of `ctx` (an error when a signal is not a channel of
    /// the run's manifest).
    pub fn evaluator(&self, ctx: &Context) -> Result<Box<dyn Evaluator>, String> {
        let resolve = |s: &Signal| s.resolve(&ctx.manifest, &ctx.touchdown_bearings);
        let end = |to: &Option<f64>| to.unwrap_or(ctx.duration_s);
        Ok(match self {
            CheckSpec::Displacement {
                signal,
                stat,
                from_s,
                to_s,
                limit_m,
            } => Box::new(displacement::Eval::new(
                resolve(signal)?,
                *stat,
                (*from_s, end(to_s)),
                *limit_m,
                ctx,
            )),
            CheckSpec::Iso14839_2Zone {
                signal,
                zone,
                from_s,
                to_s,
                c_min_m,
                boundaries_c_min,
            } => Box::new(iso_zone::Eval::new(
                resolve(signal)?,
                *zone,
                (*from_s, end(to_s)),
                c_min_m.unwrap_or(ctx.touchdown_clearance_m),
                boundaries_c_min.unwrap_or_else(crate::iso::iso14839_2_boundaries_c_min),
                ctx,
            )),
            CheckSpec::TouchdownContacts {
                from_s,
                to_s,
                max_count,
            } => Box::new(touchdown::Eval::new((*from_s, end(to_s)), *max_count, ctx)),
            CheckSpec::Settles {
                signal,
                after_s,
                within_s,
                band_m,
                to_s,
            } => Box::new(settle::Eval::new(
                resolve(signal)?,
                (*after_s, end(to_s)),
                *within_s,
                *band_m,
                ctx,
            )),
            CheckSpec::CoilCurrentPeak {
                axis,
                from_s,
                to_s,
                limit_a,
            } => Box::new(current::PeakEval::new(
                *axis,
                axis.resolve(&ctx.manifest)?,
                (*from_s, end(to_s)),
                *limit_a,
                ctx,
            )),
            CheckSpec::TimeAtCurrentLimit {
                from_s,
                to_s,
                max_time_s,
                current_limit_a,
            } => Box::new(current::LimitTimeEval::new(
                (*from_s, end(to_s)),
                *max_time_s,
                current_limit_a.unwrap_or(ctx.current_limit_a),
                ctx,
            )),
            CheckSpec::Counter { counter, min, max } => Box::new(counters::CounterEval {
                counter: *counter,
                min: *min,
                max: *max,
            }),
            CheckSpec::Latency {
                metric,
                percentile,
                limit_ns,
            } => Box::new(counters::LatencyEval {
                metric: *metric,
                percentile: *percentile,
                limit_ns: *limit_ns,
            }),
            CheckSpec::StabilityMargin {
                axis,
                zone,
                limit_db,
            } => Box::new(stability::Eval::new(*axis, *zone, *limit_db, ctx)?),
            CheckSpec::SensorDigest { expected } => Box::new(digest::Eval {
                expected: expected.clone(),
            }),
        })
    }
}

/// What a case's run gives the checks besides the frames.
#[derive(Debug, Clone)]
pub struct Context {
    pub duration_s: f64,
    pub step_s: f64,
    pub touchdown_clearance_m: f64,
    pub current_limit_a: f64,
    /// The run's manifest: what the recorded frames' channels are (signals are named by it).
    pub manifest: rotorhil_protocol::v2::Manifest,
    /// The rig's `[[touchdown]]` bearings in rig order (the frames' `touchdown_m` order).
    pub touchdown_bearings: Vec<String>,
    /// The daemon's summary JSON (`serde_json::Value::Null` when none was written).
    pub summary: serde_json::Value,
    /// `rotorhil test --bless`: a digest check records the run's digest instead of failing.
    pub bless: bool,
}

/// Most touchdown bearings a rig's frames carry for the checks: one per AMB at most, and a
/// frame carries at most [`MAX_AXES`] AMB axes.
pub const MAX_TOUCHDOWNS: usize = MAX_AXES;

/// One recorded step as the checks see it, shaped like the protocol-2 frame: per channel and
/// per axis arrays in manifest order, of which the first `sensor_count` / `axis_count` are
/// used (the rest 0, or NaN for the true values).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Frame {
    pub step: u64,
    /// The sensor frame's time (s).
    pub t_s: f64,
    pub sensor_count: usize,
    pub axis_count: usize,
    pub touchdown_count: usize,
    /// Every sensor channel as the controller saw it, in manifest order (m).
    pub sensed_m: [f64; MAX_SENSORS],
    /// The true displacement along every sensor channel, in manifest order, from the plant
    /// state (m); NaN when the state was not read.
    pub true_m: [f64; MAX_SENSORS],
    /// The true x and y at every touchdown bearing, in rig order (m); NaN when not read.
    pub touchdown_m: [[f64; 2]; MAX_TOUCHDOWNS],
    /// Coil control current of every axis, in manifest order (A).
    pub coil_a: [f64; MAX_AXES],
    /// The applied command of every axis (A), without the injection.
    pub command_a: [f64; MAX_AXES],
    /// The sine injected on top of the command, per axis (A).
    pub injected_a: [f64; MAX_AXES],
    pub in_contact: bool,
}

/// A check being evaluated on one case.
pub trait Evaluator: Send {
    fn feed(&mut self, frame: &Frame);
    /// The verdict, or why the check could not be evaluated (the case is then an error).
    fn finish(self: Box<Self>, ctx: &Context) -> Result<CheckResult, String>;
}

/// `t` inside the closed window.
fn in_window(t: f64, (from, to): (f64, f64)) -> bool {
    t >= from && t <= to
}

/// A value in engineering units for details (`12.3 µm`, `1.50 A`).
pub fn show(value: f64, unit: &str) -> String {
    match unit {
        "m" => format!("{:.2} µm", value * 1e6),
        "s" => format!("{value:.4} s"),
        "A" => format!("{value:.3} A"),
        "ns" => format!("{:.1} µs", value / 1e3),
        "dB" => format!("{value:.2} dB"),
        "" => format!("{value}"),
        u => format!("{value:.4} {u}"),
    }
}
