//! The keys of a rig file as the campaigns and the errors address them, and the checks on its
//! lists (names, counts, references) before any number is looked at.
//!
//! A key is a dotted path; in a list (`[[bearing]]`, `[[sensor]]`, `[[unbalance]]`) the entry is
//! selected by its `name`, in `[[touchdown]]` by its `bearing`, in `[[rotor.station]]` by its
//! 1-based number, and an element of an array by `[i]`:
//! `bearing.amb.amplifier.bandwidth_hz`, `sensor.disk_x.gain`, `touchdown.amb.station`,
//! `rotor.station.14.added_mass_kg`, `bearing.amb.axis_angles_deg[1]`.

use toml_edit::{Item, Table};

use crate::rig::{Bearing, RigError, RigSpec, LIST_LIMITS, MAX_UNBALANCES};

/// Longest name of a bearing, sensor or unbalance: the frame manifest's name field
/// ([`rotorhil_protocol::v2::NAME_LEN`]).
pub const MAX_NAME_LEN: usize = rotorhil_protocol::v2::NAME_LEN;

/// How the entry of a list is selected in a key.
fn selector_of(list: &str) -> Option<&'static str> {
    match list {
        "bearing" | "sensor" | "unbalance" => Some("name"),
        "touchdown" => Some("bearing"),
        "rotor.station" => Some(""),
        _ => None,
    }
}

/// One step of a key path.
enum Step<'k> {
    /// A key of a table.
    Key(&'k str),
    /// The entry of the array of tables `list` whose `field` is `value` (or, with an empty
    /// field, the 1-based `value`-th entry).
    Entry { field: &'static str, value: &'k str },
    /// Element `i` of an array value.
    Index(usize),
}

/// Splits a key into its steps (see the module docs).
fn steps(key: &str) -> Vec<Step<'_>> {
    let mut out = Vec::new();
    let mut path = String::new();
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        let (part, index) = match part.split_once('[') {
            Some((p, rest)) => (p, rest.trim_end_matches(']').parse::<usize>().ok()),
            None => (part, None),
        };
        out.push(Step::Key(part));
        if !path.is_empty() {
            path.push('.');
        }
        path.push_str(part);
        if let Some(i) = index {
            // `bearing[0].name`: the entry by position, not by name.
            out.push(Step::Index(i));
        } else if let Some(field) = selector_of(&path) {
            if let Some(value) = parts.next() {
                out.push(Step::Entry { field, value });
            }
        }
    }
    out
}

fn matches(table: &Table, field: &str, value: &str, position: usize) -> bool {
    if field.is_empty() {
        value.parse::<usize>().ok() == Some(position + 1)
    } else {
        table.get(field).and_then(Item::as_str) == Some(value)
    }
}

/// The item a key names in a document, to read.
pub fn find<'d>(root: &'d Item, key: &str) -> Option<&'d Item> {
    let mut item = root;
    for step in steps(key) {
        item = match step {
            Step::Key(k) => item.get(k)?,
            Step::Index(i) => item.get(i)?,
            Step::Entry { field, value } => {
                let list = item.as_array_of_tables()?;
                let i = list
                    .iter()
                    .enumerate()
                    .position(|(i, t)| matches(t, field, value, i))?;
                item.get(i)?
            }
        };
    }
    Some(item)
}

/// The item a key names in a document, to change (the test bench's campaigns).
pub fn find_mut<'d>(root: &'d mut Item, key: &str) -> Option<&'d mut Item> {
    let mut item = root;
    for step in steps(key) {
        item = match step {
            Step::Key(k) => item.get_mut(k)?,
            Step::Index(i) => item.get_mut(i)?,
            Step::Entry { field, value } => {
                let i = item
                    .as_array_of_tables()?
                    .iter()
                    .enumerate()
                    .position(|(i, t)| matches(t, field, value, i))?;
                item.get_mut(i)?
            }
        };
    }
    Some(item)
}

/// 1-based line of `key` in a rig file's text, when it is there.
pub fn line_of_key(text: &str, key: &str) -> Option<usize> {
    let doc = toml_edit::ImDocument::parse(text).ok()?;
    let span = match find(doc.as_item(), key)? {
        Item::Value(v) => v.span(),
        Item::Table(t) => t.span(),
        other => other.span(),
    }?;
    Some(text.get(..span.start)?.matches('\n').count() + 1)
}

/// The sections of the first rig-file form (before issue 12), and what replaces each.
const OLD_SECTIONS: [(&str, &str); 4] = [
    ("bushing", "a `[[bearing]]` with `kind = \"linear\"`, `name = \"bushing\"`, `station`, and kxx_n_per_m/kyy_n_per_m/cxx_n_s_per_m/cyy_n_s_per_m for stiffness_x/y and damping_x/y"),
    ("amb", "a `[[bearing]]` with `kind = \"amb\"`, `name = \"amb\"`, the same keys, `axis_angles_deg = [0.0, 90.0]`, `sensors = [\"amb_x\", \"amb_y\"]` and the `[amplifier]` keys in `[bearing.amplifier]`"),
    ("amplifier", "a `[bearing.amplifier]` table after its `[[bearing]]` (kind = \"amb\")"),
    ("sensors", "one `[[sensor]]` per channel: `[sensors.amb]` becomes `amb_x` (angle_deg = 0.0) and `amb_y` (angle_deg = 90.0), `[sensors.disk]` becomes `disk_x` and `disk_y`"),
];

/// Refuses a rig file of the first form (singleton `[bushing]`, `[amb]`, `[amplifier]`,
/// `[sensors.*]`, `[touchdown]`, `[unbalance]`), naming the first such section and how to
/// write it now. Decision: refuse rather than convert (see `docs/rig-file.md`): a conversion
/// would invent names and axis angles the file never stated, and two accepted forms would mean
/// two parsers for one spec.
pub(crate) fn refuse_old_form(text: &str, source_name: &str) -> Result<(), RigError> {
    let Ok(doc) = toml_edit::ImDocument::parse(text) else {
        return Ok(()); // the TOML error comes from the schema's parse, with its line.
    };
    let mut found: Vec<(usize, &str, String)> = Vec::new();
    for (name, item) in doc.as_table().iter() {
        let how = match (name, item) {
            ("touchdown", Item::Table(_)) => "a `[[touchdown]]` (note the double brackets) with `bearing = \"amb\"`, the bearing it backs up".to_owned(),
            ("unbalance", Item::Table(_)) => "a `[[unbalance]]` (note the double brackets) with `name = \"disk\"`".to_owned(),
            _ => match OLD_SECTIONS.iter().find(|(s, _)| *s == name) {
                Some((_, how)) => (*how).to_owned(),
                None => continue,
            },
        };
        let start = match item {
            Item::Table(t) => t.span().map_or(usize::MAX, |s| s.start),
            other => other.span().map_or(usize::MAX, |s| s.start),
        };
        found.push((start, name, how));
    }
    let Some((start, section, how)) = found.into_iter().min_by_key(|f| f.0) else {
        return Ok(());
    };
    let line = text
        .get(..start)
        .map(|t| t.matches('\n').count() + 1)
        .map_or_else(String::new, |l| format!(", line {l}"));
    Err(RigError::Toml {
        source_name: source_name.to_owned(),
        message: format!(
            "section `[{section}]`{line} is the first rig-file form, which is no longer read: \
             write it as {how} (docs/rig-file.md shows the whole conversion; \
             config/rk4-amb.toml is the RK-4 rig in the current form)"
        ),
    })
}

/// A name: 1 to [`MAX_NAME_LEN`] bytes of ASCII letters, digits, `_` and `-` (it goes into keys
/// and into the frame manifest).
fn check_name(key: String, name: &str) -> Result<(), (String, String, String)> {
    let ok = !name.is_empty()
        && name.len() <= MAX_NAME_LEN
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err((
            key,
            format!("{name:?}"),
            format!("expected 1 to {MAX_NAME_LEN} ASCII letters, digits, `_` or `-` (the name goes into keys and into the frame manifest)"),
        ))
    }
}

/// The counts, names and references of the lists: at most [`crate::rig::MAX_BEARINGS`]
/// bearings, [`rotorhil_protocol::v2::MAX_SENSORS`] sensors and
/// [`rotorhil_protocol::v2::MAX_AXES`] AMB axes (what one frame carries), unique names, every
/// AMB axis with an angle and an existing sensor, every touchdown backing an existing bearing.
/// Errors are `(key, value, expected)`.
pub(crate) fn check_lists(spec: &RigSpec) -> Result<(), (String, String, String)> {
    let (max_bearings, max_sensors, max_axes) = LIST_LIMITS;
    let count = |key: &str, n: usize, max: usize, why: &str| {
        if n > max {
            Err((
                key.to_owned(),
                format!("{n} entries"),
                format!("expected at most {max}: {why}"),
            ))
        } else {
            Ok(())
        }
    };
    count(
        "bearing",
        spec.bearing.len(),
        max_bearings,
        "more supports than a rotor-bearing model means",
    )?;
    count("sensor", spec.sensor.len(), max_sensors, "a protocol-2 frame carries at most 16 sensor channels (rotorhil_protocol::v2::MAX_SENSORS)")?;
    count(
        "touchdown",
        spec.touchdown.len(),
        max_bearings,
        "one per bearing",
    )?;
    count(
        "unbalance",
        spec.unbalance.len(),
        MAX_UNBALANCES,
        "one per station of a 64-station rotor",
    )?;
    let axes: usize = spec.ambs().map(|a| a.axis_angles_deg.len()).sum();
    count("bearing", axes, max_axes, "AMB current axes in all: a protocol-2 frame carries at most 8 (rotorhil_protocol::v2::MAX_AXES)")
        .map_err(|(k, _, e)| (k, format!("{axes} AMB axes"), e))?;
    if spec.ambs().next().is_none() {
        return Err((
            "bearing".into(),
            "no `kind = \"amb\"` entry".into(),
            "expected at least one AMB: rotorhil simulates rotors on active magnetic bearings"
                .into(),
        ));
    }
    let mut names: Vec<(&str, &str)> = Vec::new();
    for (i, b) in spec.bearing.iter().enumerate() {
        check_name(format!("bearing[{i}].name"), b.name())?;
        names.push(("bearing", b.name()));
    }
    for (i, s) in spec.sensor.iter().enumerate() {
        check_name(format!("sensor[{i}].name"), &s.name)?;
        names.push(("sensor", &s.name));
    }
    for (i, u) in spec.unbalance.iter().enumerate() {
        check_name(format!("unbalance[{i}].name"), &u.name)?;
        names.push(("unbalance", &u.name));
    }
    for (i, t) in spec.touchdown.iter().enumerate() {
        names.push(("touchdown", &t.bearing));
        if !spec.bearing.iter().any(|b| b.name() == t.bearing) {
            return Err((
                format!("touchdown[{i}].bearing"),
                format!("{:?}", t.bearing),
                format!(
                    "expected the name of a [[bearing]]: {}",
                    list_names(spec.bearing.iter().map(|b| b.name()))
                ),
            ));
        }
    }
    let mut sorted = names.clone();
    sorted.sort_unstable();
    if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
        let (list, name) = w[0];
        let field = if list == "touchdown" {
            "bearing"
        } else {
            "name"
        };
        return Err((
            format!("{list}.{name}.{field}"),
            format!("{name:?}"),
            format!("expected each [[{list}]] {field} once: `{name}` appears twice"),
        ));
    }
    for a in spec.ambs() {
        let key = |k: &str| format!("bearing.{}.{k}", a.name);
        if a.axis_angles_deg.is_empty() || a.axis_angles_deg.len() != a.sensors.len() {
            return Err((
                key("sensors"),
                format!(
                    "{} sensors for {} axes",
                    a.sensors.len(),
                    a.axis_angles_deg.len()
                ),
                "expected one position sensor per axis of axis_angles_deg, and at least one axis"
                    .into(),
            ));
        }
        for (i, s) in a.sensors.iter().enumerate() {
            if spec.sensor_named(s).is_none() {
                return Err((
                    format!("bearing.{}.sensors[{i}]", a.name),
                    format!("{s:?}"),
                    format!(
                        "expected the name of a [[sensor]]: {}",
                        list_names(spec.sensor.iter().map(|s| s.name.as_str()))
                    ),
                ));
            }
        }
        let mut own = a.sensors.clone();
        own.sort_unstable();
        own.dedup();
        if own.len() != a.sensors.len() {
            return Err((
                key("sensors"),
                format!("{:?}", a.sensors),
                "expected a different sensor for each axis".into(),
            ));
        }
    }
    Ok(())
}

fn list_names<'a>(names: impl Iterator<Item = &'a str>) -> String {
    let v: Vec<&str> = names.take(20).collect();
    if v.is_empty() {
        "there is none".into()
    } else {
        v.join(", ")
    }
}

/// Whether a bearing is an AMB (for callers matching on [`Bearing`] by name).
pub fn is_amb(b: &Bearing) -> bool {
    matches!(b, Bearing::Amb(_))
}
