//! A timeline: events at simulated times, read from the `timeline` array of any TOML file (a
//! scenario file itself; its other keys are not this module's and are ignored):
//!
//! ```toml
//! [[timeline]]
//! at_s = 0.5
//! event = "set_speed"
//! speed_rpm = 3000
//!
//! [[timeline]]
//! at_s = 1.0
//! event = "fault"
//! fault = "sensor_dropout"
//! channel = "amb_x"
//! duration_s = 0.2
//! ```
//!
//! Every entry is checked like a control-API request ([`Event::validate`]), and every error
//! names the file, the entry (`timeline[i]`, counted from 0) and the key, so a typo in a long
//! scenario is found at once rather than as a run that quietly did something else.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::control::request::{num, EventLimits};
use crate::lockstep::{Event, ScheduledEvent};

/// The latest time an entry may be at (s): a year, like the longest run.
pub const MAX_AT_S: f64 = 366.0 * 86_400.0;

/// An event and the simulated time it applies at.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TimedEvent {
    pub at_s: f64,
    #[serde(flatten)]
    pub event: Event,
}

/// The `timeline` array of a file.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Timeline {
    pub timeline: Vec<TimedEvent>,
}

impl TimedEvent {
    /// The step this entry applies at: `at_s / step_s` rounded to the nearest step.
    pub fn scheduled(&self, step_ns: u64) -> ScheduledEvent {
        ScheduledEvent {
            step: (self.at_s * 1e9 / step_ns as f64).round() as u64,
            event: self.event,
        }
    }
}

impl Timeline {
    /// Reads the timeline of the TOML file at `path` (bounded like every config file); a file
    /// without a `timeline` array has an empty one.
    pub fn load(path: &Path) -> Result<Timeline, String> {
        let origin = path.display().to_string();
        let text = rotorhil_plant::bounded_read::read_text(
            path,
            rotorhil_plant::bounded_read::MAX_TOML_FILE_BYTES,
        )
        .map_err(|e| format!("{origin}: {e}"))?;
        Timeline::parse(&text, &origin)
    }

    /// Parses the `timeline` array of TOML `text`; `origin` names the text in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Timeline, String> {
        let table: toml::Table = toml::from_str(text).map_err(|e| format!("{origin}: {e}"))?;
        let Some(entries) = table.get("timeline") else {
            return Ok(Timeline::default());
        };
        let toml::Value::Array(entries) = entries else {
            return Err(format!(
                "{origin}: timeline: expected an array of tables ([[timeline]]), found a {}",
                entries.type_str()
            ));
        };
        let timeline = entries
            .iter()
            .enumerate()
            .map(|(i, e)| entry(e).map_err(|m| format!("{origin}: timeline[{i}]{m}")))
            .collect::<Result<_, _>>()?;
        Ok(Timeline { timeline })
    }

    /// Checks every entry against `limits` (see [`Event::validate`]).
    pub fn validate(&self, limits: &EventLimits, origin: &str) -> Result<(), String> {
        self.clone().resolve(limits, origin)
    }

    /// Checks every entry against `limits` and resolves the channels and axes its faults and
    /// clears name to the rig's indices (see [`Event::resolve`]).
    pub fn resolve(&mut self, limits: &EventLimits, origin: &str) -> Result<(), String> {
        for (i, e) in self.timeline.iter_mut().enumerate() {
            e.event
                .resolve(limits)
                .map_err(|m| format!("{origin}: timeline[{i}] ({}): {m}", name(&e.event)))?;
        }
        Ok(())
    }

    /// The entries as scheduled events, in file order (the loop applies events of one step in
    /// that order).
    pub fn scheduled(&self, step_ns: u64) -> Vec<ScheduledEvent> {
        self.timeline.iter().map(|e| e.scheduled(step_ns)).collect()
    }

    /// `rotorhild --timeline FILE`: read, checked and scheduled.
    pub fn load_scheduled(
        path: &Path,
        limits: &EventLimits,
        step_ns: u64,
    ) -> Result<Vec<ScheduledEvent>, String> {
        let mut t = Timeline::load(path)?;
        t.resolve(limits, &path.display().to_string())?;
        Ok(t.scheduled(step_ns))
    }
}

/// The `event` name of an event, for messages.
fn name(e: &Event) -> String {
    serde_json::to_value(e)
        .ok()
        .and_then(|v| v.get("event").and_then(|n| n.as_str()).map(str::to_owned))
        .unwrap_or_default()
}

/// One entry; the error starts with what follows `timeline[i]` in the message.
fn entry(value: &toml::Value) -> Result<TimedEvent, String> {
    let toml::Value::Table(table) = value else {
        return Err(format!(": expected a table, found a {}", value.type_str()));
    };
    let label = match table.get("event") {
        Some(toml::Value::String(s)) => format!(" (event = \"{s}\")"),
        _ => String::new(),
    };
    let at_s = match table.get("at_s") {
        Some(toml::Value::Float(v)) => *v,
        Some(toml::Value::Integer(v)) => *v as f64,
        Some(other) => {
            return Err(format!(
                "{label}: at_s: expected a number of seconds, found a {}",
                other.type_str()
            ))
        }
        None => return Err(format!("{label}: missing key at_s (the time, s)")),
    };
    if !(at_s.is_finite() && (0.0..=MAX_AT_S).contains(&at_s)) {
        return Err(format!(
            "{label}: at_s = {}: expected 0 to {} s",
            num(at_s),
            num(MAX_AT_S)
        ));
    }
    let mut rest = table.clone();
    rest.remove("at_s");
    if !rest.contains_key("event") {
        return Err(format!(
            "{label}: missing key event (set_speed, amb_enabled, set_unbalance, inject_sine, fault or clear_fault)"
        ));
    }
    let event = parse_event(&rest).map_err(|m| format!("{label}: {m}"))?;
    Ok(TimedEvent { at_s, event })
}

/// An event from its keys; an error names the key it is about: a key the event does not
/// take, or the one whose value serde could not read.
fn parse_event(table: &toml::Table) -> Result<Event, String> {
    let event = toml::Value::Table(table.clone())
        .try_into::<Event>()
        .map_err(|e| with_key(table, &e.to_string()))?;
    // Flattened keys serde does not know are ignored, not refused: find them by writing the
    // event back (a typo'd optional key would otherwise just be a default).
    let written = serde_json::to_value(event).map_err(|e| e.to_string())?;
    if let Some(unknown) = table.keys().find(|k| written.get(k.as_str()).is_none()) {
        return Err(format!(
            "{unknown}: unknown key for this event (it takes {})",
            written
                .as_object()
                .map(|o| o.keys().cloned().collect::<Vec<_>>().join(", "))
                .unwrap_or_default()
        ));
    }
    Ok(event)
}

/// `message` from serde, prefixed with the key it is about when it does not name one itself
/// (a value of the wrong type): the key whose removal changes the error is the culprit.
fn with_key(table: &toml::Table, message: &str) -> String {
    let message = message.trim();
    if table.keys().any(|k| message.contains(&format!("`{k}`"))) {
        return message.to_owned();
    }
    for key in table.keys().filter(|k| *k != "event") {
        let mut without = table.clone();
        without.remove(key);
        match toml::Value::Table(without).try_into::<Event>() {
            Ok(_) => return format!("{key}: {message}"),
            Err(e) if e.to_string().contains(&format!("`{key}`")) => {
                return format!("{key}: {message}")
            }
            Err(_) => {}
        }
    }
    message.to_owned()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_plant::fault::{ChannelName, Fault, FaultKind, FaultTarget};

    fn parse(text: &str) -> Result<Timeline, String> {
        Timeline::parse(text, "s.toml")
    }

    #[test]
    fn entries_read_with_their_times_and_other_keys_are_ignored() {
        let t = parse(
            r#"
name = "a scenario"
[rig]
anything = 1

[[timeline]]
at_s = 0.5
event = "set_speed"
speed_rpm = 3000

[[timeline]]
at_s = 1
event = "fault"
fault = "sensor_dropout"
channel = "amb_x"
duration_s = 0.2

[[timeline]]
at_s = 1.5
event = "clear_fault"
fault = "all"
"#,
        )
        .expect("parses");
        assert_eq!(
            t.timeline,
            vec![
                TimedEvent {
                    at_s: 0.5,
                    event: Event::SetSpeed {
                        speed_rpm: 3000.0,
                        accel_rpm_per_s: 0.0
                    }
                },
                TimedEvent {
                    at_s: 1.0,
                    event: Event::Fault {
                        fault: Fault::SensorDropout {
                            channel: ChannelName::of("amb_x"),
                            reads: Default::default()
                        },
                        duration_s: Some(0.2)
                    }
                },
                TimedEvent {
                    at_s: 1.5,
                    event: Event::ClearFault {
                        target: FaultTarget::ALL
                    }
                },
            ]
        );
        let steps: Vec<u64> = t.scheduled(50_000).iter().map(|e| e.step).collect();
        assert_eq!(steps, [10_000, 20_000, 30_000]);
        assert_eq!(parse("x = 1").expect("no timeline"), Timeline::default());
    }

    #[test]
    fn times_round_to_the_nearest_step() {
        let e = |at_s| {
            TimedEvent {
                at_s,
                event: Event::AmbEnabled { enabled: true },
            }
            .scheduled(50_000)
            .step
        };
        assert_eq!(e(0.0), 0);
        assert_eq!(e(74e-6), 1);
        assert_eq!(e(76e-6), 2);
        assert_eq!(e(0.123_456), 2469);
    }

    #[test]
    fn every_error_names_the_file_the_entry_and_the_key() {
        for (text, named) in [
            (
                "[[timeline]]\nat_s = 1\nevent = \"set_speed\"\nspeed_rpm = \"fast\"",
                "s.toml: timeline[0] (event = \"set_speed\"): speed_rpm: invalid type",
            ),
            (
                "[[timeline]]\nat_s = 1\nevent = \"set_speed\"\nspeed_rpm = 1\nspeed_rmp = 2",
                "timeline[0] (event = \"set_speed\"): speed_rmp: unknown key",
            ),
            (
                "[[timeline]]\nevent = \"amb_enabled\"\nenabled = true",
                "timeline[0] (event = \"amb_enabled\"): missing key at_s",
            ),
            (
                "[[timeline]]\nat_s = -1\nevent = \"amb_enabled\"\nenabled = true",
                "at_s = -1: expected 0",
            ),
            (
                "[[timeline]]\nat_s = nan\nevent = \"amb_enabled\"\nenabled = true",
                "at_s = NaN",
            ),
            (
                "[[timeline]]\nat_s = 0\nevent = \"amb_enabled\"\nenabled = true\n[[timeline]]\nat_s = 0\nevent = \"warp\"",
                "s.toml: timeline[1] (event = \"warp\"): unknown variant `warp`",
            ),
            (
                "[[timeline]]\nat_s = 0\nevent = \"set_unbalance\"",
                "missing field `magnitude_kg_m`",
            ),
            ("timeline = 3", "s.toml: timeline: expected an array"),
            ("timeline = [1]", "s.toml: timeline[0]: expected a table"),
            ("[[timeline]\n", "s.toml: "),
        ] {
            let e = parse(text).expect_err(text);
            assert!(e.contains(named), "{text}\n → {e}");
        }
    }

    #[test]
    fn entries_are_checked_like_control_requests() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let limits = EventLimits::from_rig(&rig, 1);
        for (text, named) in [
            (
                "event = \"set_speed\"\nspeed_rpm = 20000",
                "timeline[0] (set_speed): speed_rpm = 20000",
            ),
            (
                "event = \"fault\"\nfault = \"amplifier_bandwidth\"\nbandwidth_hz = 10000",
                "timeline[0] (fault): bandwidth_hz = 1e4",
            ),
            (
                "event = \"fault\"\nfault = \"force_step\"\nstation = 0\nforce_x_n = 1\nforce_y_n = 0",
                "station = 0",
            ),
            (
                "event = \"fault\"\nfault = \"sensor_stuck\"\nchannel = \"amb_x\"\nduration_s = 0",
                "duration_s = 0",
            ),
            (
                "event = \"fault\"\nfault = \"command_delay\"\ndelay_steps = 64",
                "delay_steps = 6.4e1",
            ),
            (
                "event = \"clear_fault\"\nfault = \"sensor_stuck\"",
                "needs channel=",
            ),
            (
                "event = \"fault\"\nfault = \"sensor_stuck\"\nchannel = \"amb_z\"",
                "timeline[0] (fault): sensor_stuck: channel = \"amb_z\": no such sensor channel on rig rk4 (its channels: amb_x, amb_y, disk_x, disk_y)",
            ),
            (
                "event = \"clear_fault\"\nfault = \"coil_open\"\naxis = \"z\"",
                "timeline[0] (clear_fault): clear-fault coil_open: axis = \"z\"",
            ),
        ] {
            let t = parse(&format!("[[timeline]]\nat_s = 0\n{text}")).expect(text);
            let e = t.validate(&limits, "s.toml").expect_err(text);
            assert!(e.contains(named), "{text}\n → {e}");
        }
        let ok = parse(
            "[[timeline]]\nat_s = 0\nevent = \"fault\"\nfault = \"command_delay\"\ndelay_steps = 32",
        )
        .expect("parses");
        assert!(ok.validate(&limits, "s.toml").is_ok());
        // Resolving keeps the name as written and records the rig's index.
        let mut t = parse(
            "[[timeline]]\nat_s = 0\nevent = \"fault\"\nfault = \"sensor_gain\"\nchannel = \"disk_y\"\nfactor = 2",
        )
        .expect("parses");
        t.resolve(&limits, "s.toml").expect("resolves");
        let Event::Fault { fault, .. } = t.timeline[0].event else {
            panic!("a fault");
        };
        let c = fault.channel().expect("a channel");
        assert_eq!((c.as_str(), c.index()), ("disk_y", Some(3)));
        assert_eq!(
            FaultKind::CommandDelay,
            match ok.timeline[0].event {
                Event::Fault { fault, .. } => fault.kind(),
                _ => FaultKind::All,
            }
        );
    }

    #[test]
    fn events_keep_their_json_shape() {
        let e: Event = serde_json::from_str(
            r#"{"event":"fault","fault":"sensor_dropout","channel":"amb_x","duration_s":0.2}"#,
        )
        .expect("fault event");
        assert_eq!(
            serde_json::to_value(e).expect("json"),
            serde_json::json!({"event":"fault","fault":"sensor_dropout","channel":"amb_x","reads":"zero","duration_s":0.2})
        );
        let c: Event = serde_json::from_str(
            r#"{"event":"clear_fault","fault":"sensor_dropout","channel":"amb_x"}"#,
        )
        .expect("clear event");
        assert_eq!(
            serde_json::to_string(&c).expect("json"),
            r#"{"event":"clear_fault","fault":"sensor_dropout","channel":"amb_x"}"#
        );
        let s: ScheduledEvent =
            serde_json::from_str(r#"{"step":7,"event":"clear_fault","fault":"all"}"#)
                .expect("scheduled");
        assert_eq!(
            s,
            ScheduledEvent {
                step: 7,
                event: Event::ClearFault {
                    target: FaultTarget::ALL
                }
            }
        );
    }
}
