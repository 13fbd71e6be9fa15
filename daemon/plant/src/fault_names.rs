//! The names faults give their sensor channel or AMB axis, and the rig's table they are looked
//! up in.
//!
//! A fault names its target as the rig's manifest does (`amb_x`, `amb2_y`, …), so one fault
//! shape serves every rig. The name is kept as typed (a recording, a reply or a printed fault
//! shows it unchanged) and, once [`ChannelName::resolve`]d against the rig's [`FaultNames`],
//! carries the index the plant uses: applying a fault compares a few fixed-size names, and the
//! step only ever indexes. Everything here is `Copy` and fixed-size, so faults stay
//! allocation-free on the loop's thread.
//!
//! The coil faults of the thesis rig name their axis `x` or `y`, as they did before axes had
//! names: those two stay accepted on a rig with one AMB whose axes lie at 0° and 90° (the
//! manifest names, `amb_x`, work there too); on a rig with more AMBs `x` would be ambiguous
//! and is refused with the axes' names.

use std::fmt;

use rotorhil_protocol::v2::{name_str, Manifest, MAX_AXES, MAX_SENSORS, NAME_LEN};
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// What [`ChannelName::index`] holds before the name is resolved.
const UNRESOLVED: u8 = u8::MAX;

/// A sensor channel's or AMB axis's name as a fault gives it, and once resolved its index in
/// the rig's manifest (see the module docs). Two names are equal when spelled alike; whether
/// two spellings name the same channel of a rig is [`ChannelName::same_target`].
#[derive(Clone, Copy)]
pub struct ChannelName {
    bytes: [u8; NAME_LEN],
    len: u8,
    index: u8,
}

impl ChannelName {
    /// A name as typed (not yet resolved): 1 to [`NAME_LEN`] bytes, like a manifest name.
    pub fn new(name: &str) -> Result<Self, String> {
        if name.is_empty() || name.len() > NAME_LEN || name.contains('\0') {
            return Err(format!(
                "`{}`: not a channel name (1 to {NAME_LEN} bytes, as in the rig's manifest)",
                name.chars().take(2 * NAME_LEN).collect::<String>()
            ));
        }
        let mut bytes = [0; NAME_LEN];
        bytes[..name.len()].copy_from_slice(name.as_bytes());
        Ok(ChannelName {
            bytes,
            len: name.len() as u8,
            index: UNRESOLVED,
        })
    }

    /// A name known to be valid (tests and built-in defaults); panics on an invalid one.
    pub fn of(name: &str) -> Self {
        Self::new(name).expect("a valid channel name")
    }

    /// The name as typed.
    pub fn as_str(&self) -> &str {
        // Built from a `&str` cut at its own length: always UTF-8.
        std::str::from_utf8(&self.bytes[..usize::from(self.len)]).unwrap_or("?")
    }

    /// The channel's (or axis's) index in the rig's manifest, once resolved.
    pub fn index(&self) -> Option<usize> {
        (self.index != UNRESOLVED).then_some(usize::from(self.index))
    }

    /// Whether both name the same channel: by index when both are resolved (so `x` and `amb_x`
    /// are one axis of the thesis rig), else by spelling.
    pub fn same_target(&self, other: &ChannelName) -> bool {
        match (self.index(), other.index()) {
            (Some(a), Some(b)) => a == b,
            _ => self == other,
        }
    }

    /// This name resolved as a sensor channel of `names`, if it is one (no allocation).
    pub fn find_sensor(self, names: &FaultNames) -> Option<Self> {
        names
            .sensor_index(self.as_str())
            .map(|i| self.with_index(i))
    }

    /// This name resolved as an AMB axis of `names`, if it is one (no allocation).
    pub fn find_axis(self, names: &FaultNames) -> Option<Self> {
        names.axis_index(self.as_str()).map(|i| self.with_index(i))
    }

    /// This name resolved as a sensor channel of `names`; the error names the value and lists
    /// the rig's channels. Allocates only for the error.
    pub fn resolve_sensor(self, names: &FaultNames) -> Result<Self, String> {
        match self.find_sensor(names) {
            Some(r) => Ok(r),
            None => Err(format!(
                "channel = \"{}\": no such sensor channel on rig {} (its channels: {})",
                self.as_str(),
                names.rig_name(),
                names.sensor_list()
            )),
        }
    }

    /// This name resolved as an AMB axis of `names`; the error names the value and lists the
    /// rig's axes.
    pub fn resolve_axis(self, names: &FaultNames) -> Result<Self, String> {
        match self.find_axis(names) {
            Some(r) => Ok(r),
            None => {
                let why = if matches!(self.as_str(), "x" | "y") {
                    "x and y name the axes of a rig with one AMB at 0° and 90° only"
                } else {
                    "no such AMB axis"
                };
                Err(format!(
                    "axis = \"{}\": {why} on rig {} (its axes: {})",
                    self.as_str(),
                    names.rig_name(),
                    names.axis_list()
                ))
            }
        }
    }

    fn with_index(mut self, i: usize) -> Self {
        self.index = i as u8;
        self
    }
}

impl PartialEq for ChannelName {
    fn eq(&self, other: &Self) -> bool {
        self.as_str() == other.as_str()
    }
}

impl Eq for ChannelName {}

impl fmt::Debug for ChannelName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.index() {
            Some(i) => write!(f, "{:?}#{i}", self.as_str()),
            None => write!(f, "{:?}", self.as_str()),
        }
    }
}

impl fmt::Display for ChannelName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl Serialize for ChannelName {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.as_str())
    }
}

impl<'de> Deserialize<'de> for ChannelName {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        ChannelName::new(&s).map_err(serde::de::Error::custom)
    }
}

/// The names a rig's faults are resolved against: its manifest's sensor channels and AMB axes
/// in frame order, and whether `x`/`y` name its axes (see the module docs).
#[derive(Clone, Copy, PartialEq)]
pub struct FaultNames {
    rig: [u8; NAME_LEN],
    sensors: [[u8; NAME_LEN]; MAX_SENSORS],
    sensor_count: usize,
    axes: [[u8; NAME_LEN]; MAX_AXES],
    axis_count: usize,
    xy_aliases: bool,
}

impl fmt::Debug for FaultNames {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "FaultNames({}: channels {}; axes {})",
            self.rig_name(),
            self.sensor_list(),
            self.axis_list()
        )
    }
}

impl FaultNames {
    /// The names of `m` (a rig's manifest, [`crate::manifest::manifest`]).
    pub fn of(m: &Manifest) -> Self {
        let mut n = FaultNames {
            rig: m.rig_name,
            sensors: [[0; NAME_LEN]; MAX_SENSORS],
            sensor_count: m.sensors().len(),
            axes: [[0; NAME_LEN]; MAX_AXES],
            axis_count: m.axes().len(),
            xy_aliases: false,
        };
        for (slot, s) in n.sensors.iter_mut().zip(m.sensors()) {
            *slot = s.name;
        }
        for (slot, a) in n.axes.iter_mut().zip(m.axes()) {
            *slot = a.name;
        }
        let axes = m.axes();
        n.xy_aliases = axes.len() == 2
            && axes[0].bearing == axes[1].bearing
            && axes[0].angle_rad == 0.0
            && axes[1].angle_rad == std::f64::consts::FRAC_PI_2;
        n
    }

    pub fn rig_name(&self) -> &str {
        name_str(&self.rig)
    }

    pub fn sensor_count(&self) -> usize {
        self.sensor_count
    }

    pub fn axis_count(&self) -> usize {
        self.axis_count
    }

    /// The frame index of sensor channel `name` (no allocation).
    pub fn sensor_index(&self, name: &str) -> Option<usize> {
        self.sensors[..self.sensor_count]
            .iter()
            .position(|n| name_str(n) == name)
    }

    /// The index of AMB axis `name`, or of `x`/`y` where those name the axes (no allocation).
    pub fn axis_index(&self, name: &str) -> Option<usize> {
        match name {
            "x" if self.xy_aliases => Some(0),
            "y" if self.xy_aliases => Some(1),
            _ => self.axes[..self.axis_count]
                .iter()
                .position(|n| name_str(n) == name),
        }
    }

    /// AMB axis `i` by its manifest name, resolved (none beyond the rig's axes).
    pub fn axis_name(&self, i: usize) -> Option<ChannelName> {
        let n = self.axes[..self.axis_count].get(i)?;
        ChannelName::new(name_str(n)).ok().map(|c| c.with_index(i))
    }

    /// `amb_x, amb_y, …` for messages.
    pub fn sensor_list(&self) -> String {
        list(&self.sensors[..self.sensor_count])
    }

    /// `amb_x, amb_y` for messages, with `x, y` where those are accepted.
    pub fn axis_list(&self) -> String {
        let l = list(&self.axes[..self.axis_count]);
        if self.xy_aliases {
            format!("{l}; or x, y")
        } else {
            l
        }
    }
}

fn list(names: &[[u8; NAME_LEN]]) -> String {
    names.iter().map(name_str).collect::<Vec<_>>().join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rig::Rig;

    fn names(rig: &Rig) -> FaultNames {
        FaultNames::of(&crate::manifest::manifest(rig))
    }

    #[test]
    fn names_resolve_to_manifest_indices_and_unknown_ones_list_the_rig_s() {
        let two = names(&Rig::builtin_two_amb().expect("rig"));
        let c = ChannelName::of("amb2_x")
            .resolve_sensor(&two)
            .expect("sensor");
        assert_eq!(c.index(), Some(2));
        let a = ChannelName::of("amb2_y").resolve_axis(&two).expect("axis");
        assert_eq!(a.index(), Some(3));
        let e = ChannelName::of("amb_x").resolve_sensor(&two).unwrap_err();
        assert!(
            e.contains("\"amb_x\"") && e.contains("amb1_x, amb1_y, amb2_x, amb2_y, disk_x, disk_y"),
            "{e}"
        );
        let e = ChannelName::of("x").resolve_axis(&two).unwrap_err();
        assert!(
            e.contains("one AMB") && e.contains("amb1_x, amb1_y, amb2_x, amb2_y"),
            "{e}"
        );
        let e = ChannelName::of("disk_x").resolve_axis(&two).unwrap_err();
        assert!(e.contains("no such AMB axis"), "{e}");

        let rk4 = names(&Rig::builtin().expect("rig"));
        let x = ChannelName::of("x").resolve_axis(&rk4).expect("alias");
        let amb_x = ChannelName::of("amb_x").resolve_axis(&rk4).expect("name");
        assert_eq!((x.index(), amb_x.index()), (Some(0), Some(0)));
        assert!(x.same_target(&amb_x) && x != amb_x);
        assert!(!ChannelName::of("x").same_target(&amb_x));
        assert_eq!(
            ChannelName::of("disk_y")
                .resolve_sensor(&rk4)
                .unwrap()
                .index(),
            Some(3)
        );
    }

    #[test]
    fn a_name_is_kept_as_typed_and_refused_when_no_manifest_could_hold_it() {
        let n: ChannelName = serde_json::from_str("\"amb_y\"").expect("json");
        assert_eq!(serde_json::to_string(&n).expect("out"), "\"amb_y\"");
        assert_eq!(n.index(), None);
        for bad in ["\"\"", &format!("\"{}\"", "a".repeat(25)), "3"] {
            assert!(serde_json::from_str::<ChannelName>(bad).is_err(), "{bad}");
        }
        assert!(ChannelName::new(&"é".repeat(40))
            .unwrap_err()
            .contains("1 to 24 bytes"));
    }
}
