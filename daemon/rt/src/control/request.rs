//! One request line: its JSON shape and the range every number in it must lie in.
//!
//! Each limit comes from the rig, so a request can ask for anything the rig could do and a bit
//! more (an unbalance the bearing cannot carry, to watch the touchdown), but never for a state
//! the plant was not built for (an unbalance of 1 kg·m at 15 000 rpm is 2.5 MN on a 1 kg disk).

use rotorhil_plant::fault::{ChannelName, Fault, FaultKind, FaultLimits, FaultTarget};
use rotorhil_plant::rig::Rig;
use serde::Deserialize;

use crate::lockstep::{Event, MAX_INPUT_DELAY_STEPS};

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
    /// A sine current on top of one axis's command (amplitude 0 stops it); the axis as the
    /// rig's manifest names it (see [`Event::InjectSine`]).
    Inject {
        axis: ChannelName,
        amplitude_a: f64,
        frequency_hz: f64,
    },
    /// A fault, its keys flat beside `cmd` (see [`Fault`]), with an optional duration (s).
    /// Read by [`parse_request`] itself (serde cannot refuse unknown keys of a flattened
    /// variant; [`Fault`] refuses them when it is read on its own).
    #[serde(skip)]
    Fault {
        fault: Fault,
        duration_s: Option<f64>,
    },
    /// Clears the active faults of a kind (`all`: every one), on a channel or axis.
    ClearFault {
        fault: FaultKind,
        #[serde(default)]
        channel: Option<ChannelName>,
        #[serde(default)]
        axis: Option<ChannelName>,
    },
    /// A struct variant, not a unit one, so serde refuses extra fields here too.
    Stats {},
}

/// The largest injected current the API takes (A): the amplifier's whole control range.
pub const MAX_INJECTION_A: f64 = 2.5;

/// The unbalance force `m·e·ω²` at the rig's top speed may be at most this many times the AMB's
/// rated force `K_i · (I_limit − I_bias)`. Ten times lets a user overload the bearing and watch
/// the rotor ride on the touchdown bearing, while the disk force stays within what a 1 kg disk
/// on a 10 mm shaft could physically see (rk4: 1.18e-4 kg·m, 5× the thesis' unbalance, 290 N at 15 000 rpm; a lockstep run with it at 5 000,
/// 9 000 and 15 000 rpm stays bounded, the disk at the 1 mm probe range).
pub const UNBALANCE_FORCE_MULTIPLE: f64 = 10.0;

/// Phases are angles: one turn either way covers every one of them.
pub const MAX_PHASE_DEG: f64 = 360.0;

/// A ramp faster than the rig's whole speed range in this time is no ramp (use 0 to jump).
pub const MIN_FULL_RAMP_S: f64 = 0.1;

/// Error messages quote at most this much of what serde found wrong (a line may be 64 KiB).
const MAX_ERROR_CHARS: usize = 300;

/// What the rig allows a request to ask for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub max_speed_rpm: f64,
    /// See [`MIN_FULL_RAMP_S`].
    pub max_accel_rpm_per_s: f64,
    /// See [`UNBALANCE_FORCE_MULTIPLE`].
    pub max_unbalance_kg_m: f64,
    /// The loop's Nyquist frequency: a faster sine would alias.
    pub max_injection_hz: f64,
}

impl Limits {
    /// The limits of a rig (see the constants for why each is what it is).
    pub fn from_rig(rig: &Rig) -> Limits {
        let s = &rig.spec;
        let max_speed_rpm = s.plant.max_speed_rpm;
        let omega_max = max_speed_rpm * std::f64::consts::TAU / 60.0;
        let rated_force_n = s.rated_force_n();
        let by_force = UNBALANCE_FORCE_MULTIPLE * rated_force_n / (omega_max * omega_max);
        // The rig's own unbalance is always allowed back, whatever its AMB can carry.
        let mut max_unbalance_kg_m = by_force.max(s.largest_unbalance_kg_m());
        if !max_unbalance_kg_m.is_finite() {
            // No speed range (ω = 0): no force to bound; fall back to a fixed multiple.
            max_unbalance_kg_m = 100.0 * s.largest_unbalance_kg_m();
        }
        Limits {
            max_speed_rpm,
            max_accel_rpm_per_s: max_speed_rpm / MIN_FULL_RAMP_S,
            max_unbalance_kg_m: three_digits_down(max_unbalance_kg_m),
            max_injection_hz: 0.5e9 / s.rig.time_step_ns as f64,
        }
    }
}

/// `v` rounded down to three significant digits, so the limit an error quotes is a number a
/// user can type and have accepted.
fn three_digits_down(v: f64) -> f64 {
    if !(v.is_finite() && v > 0.0) {
        return v;
    }
    let exp = v.log10().floor() as i32 - 2;
    let digits = (v / 10f64.powi(exp)).floor();
    // Through text, so the result is the f64 nearest to the decimal (e.g. exactly "1.18e-4").
    let r: f64 = format!("{digits}e{exp}").parse().unwrap_or(v);
    if r > v {
        format!("{}e{exp}", digits - 1.0).parse().unwrap_or(v)
    } else {
        r
    }
}

/// A number as a person reads it: `1e308`, not 309 digits (f64's `Display` never uses powers).
pub fn num(v: f64) -> String {
    if v == 0.0 || (1e-3..1e9).contains(&v.abs()) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `value` must be finite and in `[lo, hi]`; the error names the key, the value and the range.
fn check(key: &str, value: f64, lo: f64, hi: f64, unit: &str) -> Result<(), String> {
    if value.is_finite() && value >= lo && value <= hi {
        return Ok(());
    }
    Err(format!(
        "{key} = {}: expected {} to {}{unit}",
        num(value),
        num(lo),
        num(hi)
    ))
}

/// What every event must lie in, wherever it comes from (the control API, a timeline file,
/// `--fault-at`): the request limits, the faults' (none: fault events are refused, for a
/// server started without a rig), and the loop's input delay (an extra command delay must
/// keep `d + N` within [`MAX_INPUT_DELAY_STEPS`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EventLimits {
    pub request: Limits,
    pub faults: Option<FaultLimits>,
    pub input_delay_steps: u64,
}

impl EventLimits {
    /// The limits of `rig` for a loop with input delay `input_delay_steps`.
    pub fn from_rig(rig: &Rig, input_delay_steps: u64) -> EventLimits {
        let request = Limits::from_rig(rig);
        EventLimits {
            request,
            faults: Some(FaultLimits::from_rig(rig, request.max_unbalance_kg_m)),
            input_delay_steps,
        }
    }
}

impl From<Limits> for EventLimits {
    /// Request limits only: fault events are refused (there is no rig to check them against).
    fn from(request: Limits) -> Self {
        EventLimits {
            request,
            faults: None,
            input_delay_steps: 0,
        }
    }
}

/// The longest fault duration an event may ask for (s): a year, like the longest run.
pub const MAX_FAULT_DURATION_S: f64 = 366.0 * 86_400.0;

impl Request {
    /// The event a request asks the loop to apply (none for `stats`).
    pub fn event(&self) -> Option<Event> {
        Some(match *self {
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
            Request::Fault { fault, duration_s } => Event::Fault { fault, duration_s },
            Request::ClearFault {
                fault,
                channel,
                axis,
            } => Event::ClearFault {
                target: FaultTarget {
                    fault,
                    channel,
                    axis,
                },
            },
            Request::Stats {} => return None,
        })
    }
}

/// Parses and checks a request line; the error says what was wrong with which value.
pub fn parse_request(line: &str, limits: &EventLimits) -> Result<Request, String> {
    let mut req = match fault_request(line) {
        Some(r) => r,
        None => serde_json::from_str(line).map_err(|e| e.to_string()),
    }
    .map_err(|mut e| {
        if let Some((cut, _)) = e.char_indices().nth(MAX_ERROR_CHARS) {
            e.truncate(cut);
            e.push('…');
        }
        format!("bad request: {e}")
    })?;
    req.resolve(limits)?;
    Ok(req)
}

impl Request {
    /// Checks the request's event ([`Event::resolve`]) and keeps the channel or axis its
    /// fault or clear names resolved to the rig's index.
    pub fn resolve(&mut self, limits: &EventLimits) -> Result<(), String> {
        let Some(mut event) = self.event() else {
            return Ok(());
        };
        event.resolve(limits)?;
        match (self, event) {
            (Request::Fault { fault, .. }, Event::Fault { fault: f, .. }) => *fault = f,
            (Request::ClearFault { channel, axis, .. }, Event::ClearFault { target }) => {
                *channel = target.channel;
                *axis = target.axis;
            }
            (Request::Inject { axis, .. }, Event::InjectSine { axis: a, .. }) => *axis = a,
            _ => {}
        }
        Ok(())
    }
}

/// A `{"cmd":"fault", ...}` line as its request (none for any other line): the fault's keys
/// are read as a [`Fault`] on their own, which refuses unknown ones.
fn fault_request(line: &str) -> Option<Result<Request, String>> {
    if !line.contains("\"fault\"") {
        return None;
    }
    let serde_json::Value::Object(mut map) = serde_json::from_str(line).ok()? else {
        return None;
    };
    if map.get("cmd").and_then(|c| c.as_str()) != Some("fault") {
        return None;
    }
    map.remove("cmd");
    let duration_s = match map.remove("duration_s") {
        None | Some(serde_json::Value::Null) => None,
        Some(d) => match d.as_f64() {
            Some(d) => Some(d),
            None => return Some(Err(format!("duration_s: expected seconds, found {d}"))),
        },
    };
    Some(
        serde_json::from_value::<Fault>(serde_json::Value::Object(map))
            .map(|fault| Request::Fault { fault, duration_s })
            .map_err(|e| e.to_string()),
    )
}

impl Event {
    /// [`Event::validate`], and a fault's, clear's or injection's channel or axis resolved to
    /// the rig's index ([`Fault::resolve`]): what the control API, timeline files,
    /// `--fault-at` and `--sine-sweep` call before an event reaches the loop.
    pub fn resolve(&mut self, limits: &EventLimits) -> Result<(), String> {
        self.validate(limits)?;
        if let (Some(faults), Event::Fault { fault, .. }) = (&limits.faults, &mut *self) {
            fault.resolve_names(&faults.names)?;
        }
        if let (Some(faults), Event::InjectSine { axis, .. }) = (&limits.faults, &mut *self) {
            *axis = axis
                .resolve_axis(&faults.names)
                .map_err(|e| format!("inject: {e}"))?;
        }
        if let Event::ClearFault { target } = self {
            match &limits.faults {
                Some(faults) => target.resolve(&faults.names)?,
                None if target.channel.is_some() || target.axis.is_some() => {
                    return Err(
                        "clear_fault: refused, this loop has no rig to resolve channels against"
                            .into(),
                    )
                }
                None => {}
            }
        }
        Ok(())
    }

    /// Checks every value of the event against the rig's ranges: one check for the control
    /// API, timeline files and `--fault-at`. The error names the key, the value and the range,
    /// or an unknown channel or axis and the rig's names.
    pub fn validate(&self, limits: &EventLimits) -> Result<(), String> {
        let l = &limits.request;
        match *self {
            Event::SetSpeed {
                speed_rpm,
                accel_rpm_per_s,
            } => {
                check("speed_rpm", speed_rpm, 0.0, l.max_speed_rpm, " rpm")?;
                check(
                    "accel_rpm_per_s",
                    accel_rpm_per_s,
                    0.0,
                    l.max_accel_rpm_per_s,
                    " rpm/s (0 jumps)",
                )
            }
            Event::SetUnbalance {
                magnitude_kg_m,
                phase_deg,
            } => check_unbalance(magnitude_kg_m, phase_deg, l),
            Event::InjectSine {
                axis,
                amplitude_a,
                frequency_hz,
            } => {
                match &limits.faults {
                    Some(f) => {
                        axis.resolve_axis(&f.names)
                            .map_err(|e| format!("inject: {e}"))?;
                    }
                    // Without a rig only the thesis rig's two axes can be told apart.
                    None if matches!(axis.as_str(), "x" | "y") => {}
                    None => {
                        return Err(format!(
                            "inject: axis = \"{axis}\": refused, this loop has no rig to resolve axes against (x or y only)"
                        ))
                    }
                }
                check("amplitude_a", amplitude_a, 0.0, MAX_INJECTION_A, " A")?;
                if !(frequency_hz.is_finite()
                    && frequency_hz >= 0.0
                    && frequency_hz < l.max_injection_hz)
                {
                    return Err(format!(
                        "frequency_hz = {}: expected 0 to below {} Hz (the loop's Nyquist frequency)",
                        num(frequency_hz),
                        num(l.max_injection_hz)
                    ));
                }
                Ok(())
            }
            Event::AmbEnabled { .. } => Ok(()),
            Event::Fault { fault, duration_s } => {
                let Some(faults) = &limits.faults else {
                    return Err(
                        "fault: refused, this loop has no rig to check faults against".into(),
                    );
                };
                fault.validate(faults)?;
                if let Fault::CommandDelay { delay_steps } = fault {
                    let max = MAX_INPUT_DELAY_STEPS as u64
                        - limits.input_delay_steps.min(MAX_INPUT_DELAY_STEPS as u64);
                    if u64::from(delay_steps) > max {
                        return Err(format!(
                            "delay_steps = {delay_steps}: expected 0 to {max} steps (the input delay of {} steps plus this must stay within {MAX_INPUT_DELAY_STEPS})",
                            limits.input_delay_steps
                        ));
                    }
                }
                match duration_s {
                    Some(_) if fault.kind() == FaultKind::ForceImpulse => {
                        Err("duration_s: a force_impulse acts once and takes no duration".into())
                    }
                    Some(d) if !(d.is_finite() && d > 0.0 && d <= MAX_FAULT_DURATION_S) => {
                        Err(format!(
                            "duration_s = {}: expected above 0 up to {} s (none: until cleared)",
                            num(d),
                            num(MAX_FAULT_DURATION_S)
                        ))
                    }
                    _ => Ok(()),
                }
            }
            Event::ClearFault { target } => match &limits.faults {
                Some(f) => {
                    let mut t = target;
                    t.resolve(&f.names)
                }
                None => target.validate(),
            },
        }
    }
}

/// An unbalance's magnitude and phase (see [`UNBALANCE_FORCE_MULTIPLE`]).
fn check_unbalance(magnitude_kg_m: f64, phase_deg: f64, limits: &Limits) -> Result<(), String> {
    check(
        "magnitude_kg_m",
        magnitude_kg_m,
        0.0,
        limits.max_unbalance_kg_m,
        &format!(
            " kg·m ({UNBALANCE_FORCE_MULTIPLE}× the AMB's rated force at {} rpm)",
            limits.max_speed_rpm
        ),
    )?;
    check(
        "phase_deg",
        phase_deg,
        -MAX_PHASE_DEG,
        MAX_PHASE_DEG,
        " deg",
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    const LIMITS: EventLimits = EventLimits {
        request: REQUEST_LIMITS,
        faults: None,
        input_delay_steps: 1,
    };

    const REQUEST_LIMITS: Limits = Limits {
        max_speed_rpm: 15000.0,
        max_accel_rpm_per_s: 150_000.0,
        max_unbalance_kg_m: 1.2e-4,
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
                axis: ChannelName::of("y"),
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
                "axis = \"z\": refused, this loop has no rig",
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

    #[test]
    fn an_unbalance_or_ramp_the_rig_cannot_have_is_refused_with_its_range() {
        // Issue 9 item 1: 1e308 (NaN in the plant) and 1.0 (state 1e13 m) were accepted.
        for (line, named) in [
            (
                r#"{"cmd":"set_unbalance","magnitude_kg_m":1e308}"#,
                "magnitude_kg_m = 1e308: expected 0 to 1.2e-4 kg·m",
            ),
            (
                r#"{"cmd":"set_unbalance","magnitude_kg_m":1.0}"#,
                "magnitude_kg_m = 1: expected 0 to 1.2e-4",
            ),
            (
                r#"{"cmd":"set_unbalance","magnitude_kg_m":2.3e-5,"phase_deg":1e300}"#,
                "phase_deg = 1e300: expected -360 to 360 deg",
            ),
            (
                r#"{"cmd":"set_speed","speed_rpm":3000,"accel_rpm_per_s":1e308}"#,
                "accel_rpm_per_s = 1e308: expected 0 to 150000 rpm/s",
            ),
            (
                r#"{"cmd":"set_speed","speed_rpm":-1e-300}"#,
                "speed_rpm = -1e-300: expected 0 to 15000 rpm",
            ),
        ] {
            let e = parse_request(line, &LIMITS).unwrap_err();
            assert!(e.contains(named), "{line}: {e}");
        }
        assert!(parse_request(
            r#"{"cmd":"set_unbalance","magnitude_kg_m":1.2e-4,"phase_deg":-360}"#,
            &LIMITS
        )
        .is_ok());
        // A number JSON cannot hold in an f64 is a parse error, not infinity.
        assert!(
            parse_request(r#"{"cmd":"set_speed","speed_rpm":1e400}"#, &LIMITS)
                .unwrap_err()
                .contains("bad request")
        );
    }

    #[test]
    fn the_builtin_rig_allows_five_times_its_unbalance_and_its_speed_range_in_a_tenth_of_a_second()
    {
        let rig = Rig::builtin().expect("built-in rig");
        let l = Limits::from_rig(&rig);
        // 10 · 11.74 N/A · 2.5 A / (1570.8 rad/s)² = 1.1895e-4 kg·m, rounded down.
        assert_eq!(l.max_unbalance_kg_m, 1.18e-4, "{l:?}");
        assert_eq!(num(l.max_unbalance_kg_m), "1.18e-4");
        assert!(l.max_unbalance_kg_m > 5.0 * rig.spec.unbalance[0].magnitude_kg_m);
        assert_eq!(l.max_speed_rpm, 15000.0);
        assert_eq!(l.max_accel_rpm_per_s, 150_000.0);
        assert_eq!(l.max_injection_hz, 10_000.0);
    }

    #[test]
    fn fault_requests_read_their_keys_flat_and_are_checked_against_the_rig() {
        let rig = Rig::builtin().expect("built-in rig");
        let l = EventLimits::from_rig(&rig, 1);
        assert_eq!(
            parse_request(
                r#"{"cmd":"fault","fault":"sensor_gain","channel":"disk_y","factor":0.5,"duration_s":0.5}"#,
                &l
            ),
            Ok(Request::Fault {
                fault: Fault::SensorGain {
                    channel: ChannelName::of("disk_y"),
                    factor: 0.5
                },
                duration_s: Some(0.5)
            })
        );
        assert_eq!(
            parse_request(
                r#"{"cmd":"clear_fault","fault":"coil_open","axis":"y"}"#,
                &l
            ),
            Ok(Request::ClearFault {
                fault: FaultKind::CoilOpen,
                channel: None,
                axis: Some(ChannelName::of("y"))
            })
        );
        // Resolved to the rig's index on the way in, printed as typed.
        let Ok(Request::ClearFault { axis: Some(y), .. }) = parse_request(
            r#"{"cmd":"clear_fault","fault":"coil_open","axis":"y"}"#,
            &l,
        ) else {
            panic!("a clear");
        };
        assert_eq!((y.index(), y.as_str()), (Some(1), "y"));
        let two = Rig::builtin_two_amb().expect("two-AMB rig");
        let l2 = EventLimits::from_rig(&two, 1);
        let Ok(Request::Fault { fault, .. }) = parse_request(
            r#"{"cmd":"fault","fault":"sensor_stuck","channel":"amb2_y"}"#,
            &l2,
        ) else {
            panic!("a fault on the two-AMB rig");
        };
        assert_eq!(fault.channel().and_then(|c| c.index()), Some(3));
        for (line, named) in [
            (
                r#"{"cmd":"fault","fault":"sensor_stuck","channel":"amb_x"}"#,
                "\"amb_x\": no such sensor channel on rig rk4-two-amb (its channels: amb1_x, amb1_y, amb2_x, amb2_y, disk_x, disk_y)",
            ),
            (
                r#"{"cmd":"fault","fault":"coil_open","axis":"x","coil":"positive"}"#,
                "(its axes: amb1_x, amb1_y, amb2_x, amb2_y)",
            ),
            (
                r#"{"cmd":"clear_fault","fault":"coil_open","axis":"disk_x"}"#,
                "axis = \"disk_x\": no such AMB axis",
            ),
        ] {
            let e = parse_request(line, &l2).unwrap_err();
            assert!(e.contains(named), "{line}: {e}");
        }
        let e = parse_request(r#"{"cmd":"fault","fault":"power_loss"}"#, &LIMITS).unwrap_err();
        assert!(e.contains("no rig"), "{e}");
        let e = parse_request(
            r#"{"cmd":"fault","fault":"command_delay","delay_steps":20}"#,
            &EventLimits::from_rig(&rig, 50),
        )
        .unwrap_err();
        assert!(e.contains("expected 0 to 14 steps"), "{e}");
        let e = parse_request(
            r#"{"cmd":"fault","fault":"power_loss","duration_s":"1"}"#,
            &l,
        )
        .unwrap_err();
        assert!(e.contains("duration_s"), "{e}");
    }

    #[test]
    fn an_injection_names_its_axis_as_the_manifest_does_and_is_resolved_on_the_way_in() {
        // Issue 12: injections took x or y only, so a second AMB's axes could not be swept
        // from the control API, a timeline or `--sine-sweep`.
        let two = Rig::builtin_two_amb().expect("two-AMB rig");
        let l2 = EventLimits::from_rig(&two, 1);
        let Ok(Request::Inject { axis, .. }) = parse_request(
            r#"{"cmd":"inject","axis":"amb2_y","amplitude_a":0.1,"frequency_hz":120}"#,
            &l2,
        ) else {
            panic!("an injection on the second AMB");
        };
        assert_eq!((axis.as_str(), axis.index()), ("amb2_y", Some(3)));
        for (line, named) in [
            (
                r#"{"cmd":"inject","axis":"x","amplitude_a":0.1,"frequency_hz":120}"#,
                "inject: axis = \"x\": x and y name the axes of a rig with one AMB at 0° and 90° only on rig rk4-two-amb (its axes: amb1_x, amb1_y, amb2_x, amb2_y)",
            ),
            (
                r#"{"cmd":"inject","axis":"disk_x","amplitude_a":0.1,"frequency_hz":120}"#,
                "inject: axis = \"disk_x\": no such AMB axis",
            ),
        ] {
            let e = parse_request(line, &l2).unwrap_err();
            assert!(e.contains(named), "{line}: {e}");
        }
        let rig = Rig::builtin().expect("built-in rig");
        let l = EventLimits::from_rig(&rig, 1);
        for (name, index) in [("x", 0), ("y", 1), ("amb_x", 0), ("amb_y", 1)] {
            let line = format!(
                r#"{{"cmd":"inject","axis":"{name}","amplitude_a":0.1,"frequency_hz":120}}"#
            );
            let Ok(Request::Inject { axis, .. }) = parse_request(&line, &l) else {
                panic!("{line}");
            };
            assert_eq!((axis.as_str(), axis.index()), (name, Some(index)));
        }
    }

    #[test]
    fn limits_round_down_to_three_digits() {
        assert_eq!(three_digits_down(1.1895106959610453e-4), 1.18e-4);
        assert_eq!(three_digits_down(2.3e-5), 2.3e-5);
        assert_eq!(three_digits_down(123_456.0), 123_000.0);
        assert_eq!(three_digits_down(0.0), 0.0);
        for v in [1e-300, 7.77e-9, 0.1, 0.3, 1.0, 999.9999, 1e300] {
            assert!(
                three_digits_down(v) <= v && three_digits_down(v) > 0.98 * v,
                "{v}"
            );
        }
    }

    #[test]
    fn errors_quote_a_bounded_part_of_a_huge_line() {
        let line = format!(r#"{{"cmd":"{}"}}"#, "é".repeat(60_000));
        let e = parse_request(&line, &LIMITS).unwrap_err();
        assert!(e.chars().count() < 400, "{} chars", e.chars().count());
    }

    /// A number as a JSON line could spell it: ordinary, extreme, negative zero, overflowing.
    fn number() -> impl Strategy<Value = String> {
        prop_oneof![
            any::<f64>()
                .prop_filter("JSON has no NaN or infinity", |v| v.is_finite())
                .prop_map(|v| format!("{v:e}")),
            (-1e6..1e6f64).prop_map(|v| v.to_string()),
            (0.0..2e-4f64).prop_map(|v| v.to_string()),
            (0.0..3.0f64).prop_map(|v| v.to_string()),
            (0.0..20_000.0f64).prop_map(|v| v.to_string()),
            any::<i64>().prop_map(|v| v.to_string()),
            Just("1e308".to_owned()),
            Just("-1e308".to_owned()),
            Just("1e400".to_owned()),
            Just("-0".to_owned()),
            Just("-0.0".to_owned()),
            Just("5e-324".to_owned()),
            Just("NaN".to_owned()),
            Just("\"12\"".to_owned()),
            Just("null".to_owned()),
            "[0-9eE.+-]{1,30}",
        ]
    }

    /// A line that is, nearly is, or is not at all a request.
    fn line() -> impl Strategy<Value = String> {
        let cmd = prop_oneof![
            Just("set_speed"),
            Just("set_unbalance"),
            Just("amb"),
            Just("inject"),
            Just("stats"),
            Just("warp"),
        ];
        let key = prop_oneof![
            Just("speed_rpm"),
            Just("accel_rpm_per_s"),
            Just("magnitude_kg_m"),
            Just("phase_deg"),
            Just("amplitude_a"),
            Just("frequency_hz"),
            Just("enabled"),
            Just("axis"),
            Just("cmd"),
        ];
        let value = prop_oneof![
            4 => number(),
            1 => Just("true".to_owned()),
            1 => Just("\"x\"".to_owned()),
            1 => Just("\"y\"".to_owned()),
            1 => ".{0,40}".prop_map(|s| serde_json::to_string(&s).expect("a JSON string")),
            1 => (1usize..5000).prop_map(|n| format!("\"{}\"", "a".repeat(n))),
            1 => Just("{}".to_owned()),
        ];
        let structured = (cmd, prop::collection::vec((key, value), 0..5)).prop_map(|(c, kv)| {
            let mut s = format!(r#"{{"cmd":"{c}""#);
            for (k, v) in kv {
                s.push_str(&format!(r#","{k}":{v}"#));
            }
            s.push('}');
            s
        });
        let well_formed = prop_oneof![
            (number(), number()).prop_map(|(a, b)| format!(
                r#"{{"cmd":"set_speed","speed_rpm":{a},"accel_rpm_per_s":{b}}}"#
            )),
            (number(), number()).prop_map(|(a, b)| format!(
                r#"{{"cmd":"set_unbalance","magnitude_kg_m":{a},"phase_deg":{b}}}"#
            )),
            (number(), number()).prop_map(|(a, b)| format!(
                r#"{{"cmd":"inject","axis":"x","amplitude_a":{a},"frequency_hz":{b}}}"#
            )),
        ];
        prop_oneof![
            4 => well_formed,
            8 => structured,
            1 => ".{0,200}",
            1 => prop::collection::vec(any::<u8>(), 0..200)
                .prop_map(|b| String::from_utf8_lossy(&b).into_owned()),
            1 => (1usize..200).prop_map(|n| "[".repeat(n)),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(4000))]

        /// Issue 9 item 1: no line panics the parser, and whatever it accepts is in range.
        #[test]
        fn every_accepted_request_is_within_range(line in line()) {
            let Ok(req) = parse_request(&line, &LIMITS) else { return Ok(()); };
            let within = |v: f64, lo: f64, hi: f64| v.is_finite() && lo <= v && v <= hi;
            match req {
                Request::SetSpeed { speed_rpm, accel_rpm_per_s } => {
                    prop_assert!(within(speed_rpm, 0.0, 15000.0), "{line}");
                    prop_assert!(within(accel_rpm_per_s, 0.0, 150_000.0), "{line}");
                }
                Request::SetUnbalance { magnitude_kg_m, phase_deg } => {
                    prop_assert!(within(magnitude_kg_m, 0.0, 1.2e-4), "{line}");
                    prop_assert!(within(phase_deg, -360.0, 360.0), "{line}");
                }
                Request::Inject { amplitude_a, frequency_hz, .. } => {
                    prop_assert!(within(amplitude_a, 0.0, MAX_INJECTION_A), "{line}");
                    prop_assert!(within(frequency_hz, 0.0, 10_000.0) && frequency_hz < 10_000.0, "{line}");
                }
                Request::Amb { .. } | Request::Stats {} => {}
                Request::Fault { .. } | Request::ClearFault { .. } => prop_assert!(false, "no fault limits: {line}"),
            }
        }
    }
}
