//! The signals a check can look at: the sensor channels as the controller saw them, named by
//! the run's manifest (`signal = "disk_x"`, or `"disk_radius"` for the plane of `disk_x` and
//! `disk_y`), and the true displacements from the recorded plant state (no sensor gain,
//! offset, noise or fault).

use rotorhil_protocol::v2::{name_field, name_str, Manifest, NAME_LEN};
use serde::Deserialize;

use super::Frame;

/// A signal as a scenario names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum Signal {
    /// A sensor channel of the run's manifest, by name.
    Sensor([u8; NAME_LEN]),
    /// Radial: sqrt(x² + y²) of the manifest's channels `<name>_x` and `<name>_y`.
    Radius([u8; NAME_LEN]),
    TrueAmbX,
    TrueAmbY,
    TrueDiskX,
    TrueDiskY,
    TrueTouchdownX,
    TrueTouchdownY,
    TrueAmbRadius,
    TrueDiskRadius,
    /// The true radial displacement at the touchdown bearing (what its clearance limits).
    TouchdownRadius,
}

/// The signals computed from the plant state, by name.
const TRUE_SIGNALS: [(&str, Signal); 9] = [
    ("true_amb_x", Signal::TrueAmbX),
    ("true_amb_y", Signal::TrueAmbY),
    ("true_disk_x", Signal::TrueDiskX),
    ("true_disk_y", Signal::TrueDiskY),
    ("true_touchdown_x", Signal::TrueTouchdownX),
    ("true_touchdown_y", Signal::TrueTouchdownY),
    ("true_amb_radius", Signal::TrueAmbRadius),
    ("true_disk_radius", Signal::TrueDiskRadius),
    ("touchdown_radius", Signal::TouchdownRadius),
];

impl TryFrom<String> for Signal {
    type Error = String;

    fn try_from(s: String) -> Result<Self, String> {
        if let Some((_, t)) = TRUE_SIGNALS.iter().find(|(n, _)| *n == s) {
            return Ok(*t);
        }
        let field = |n: &str| {
            name_field(n).map_err(|e| {
                format!("signal {s:?}: not a sensor channel name ({e:?}; names are 1 to {NAME_LEN} bytes)")
            })
        };
        match s.strip_suffix("_radius") {
            Some(plane) => Ok(Signal::Radius(field(plane)?)),
            None => Ok(Signal::Sensor(field(&s)?)),
        }
    }
}

/// A signal with its channels found in the run's manifest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resolved {
    pub signal: Signal,
    /// The sensor channel(s) of a sensed signal (x and y of a radius).
    channels: (usize, usize),
}

impl Signal {
    pub fn name(self) -> String {
        match self {
            Signal::Sensor(n) => name_str(&n).to_owned(),
            Signal::Radius(n) => format!("{}_radius", name_str(&n)),
            t => TRUE_SIGNALS
                .iter()
                .find(|(_, s)| *s == t)
                .map_or("?", |(n, _)| n)
                .to_owned(),
        }
    }

    pub fn needs_state(self) -> bool {
        !matches!(self, Signal::Sensor(_) | Signal::Radius(_))
    }

    /// Whether the signal is a radius (never negative).
    pub fn is_radius(self) -> bool {
        matches!(
            self,
            Signal::Radius(_)
                | Signal::TrueAmbRadius
                | Signal::TrueDiskRadius
                | Signal::TouchdownRadius
        )
    }

    /// Finds the sensor channels of the signal in `m`; an error names the signal and the
    /// channels there are.
    pub fn resolve(self, m: &Manifest) -> Result<Resolved, String> {
        let find = |name: &str| {
            m.sensor_index(name).ok_or_else(|| {
                let names: Vec<&str> = m.sensors().iter().map(|c| name_str(&c.name)).collect();
                format!(
                    "signal {:?}: the rig's manifest has no sensor channel {name:?} (its channels: {})",
                    self.name(),
                    names.join(", ")
                )
            })
        };
        let channels = match self {
            Signal::Sensor(n) => {
                let i = find(name_str(&n))?;
                (i, i)
            }
            Signal::Radius(n) => {
                let p = name_str(&n);
                (find(&format!("{p}_x"))?, find(&format!("{p}_y"))?)
            }
            _ => (0, 0),
        };
        Ok(Resolved {
            signal: self,
            channels,
        })
    }
}

impl Resolved {
    pub fn name(&self) -> String {
        self.signal.name()
    }

    pub fn value(&self, f: &Frame) -> f64 {
        let s = &f.sensed_m;
        let t = &f.true_m;
        let (a, b) = self.channels;
        match self.signal {
            Signal::Sensor(_) => s[a],
            Signal::Radius(_) => s[a].hypot(s[b]),
            Signal::TrueAmbX => t[0],
            Signal::TrueAmbY => t[1],
            Signal::TrueDiskX => t[2],
            Signal::TrueDiskY => t[3],
            Signal::TrueTouchdownX => t[4],
            Signal::TrueTouchdownY => t[5],
            Signal::TrueAmbRadius => t[0].hypot(t[1]),
            Signal::TrueDiskRadius => t[2].hypot(t[3]),
            Signal::TouchdownRadius => t[4].hypot(t[5]),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sensed_signals_are_found_by_manifest_name() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let m = rotorhil_plant::manifest::manifest(&rig);
        let sig = |s: &str| Signal::try_from(s.to_owned()).expect("signal");
        let mut f = Frame::default();
        f.sensed_m[2] = 3e-6;
        f.sensed_m[3] = -4e-6;
        let disk_x = sig("disk_x").resolve(&m).expect("disk_x");
        assert_eq!(disk_x.value(&f), 3e-6);
        assert_eq!(disk_x.name(), "disk_x");
        let r = sig("disk_radius").resolve(&m).expect("radius");
        assert!((r.value(&f) - 5e-6).abs() < 1e-18);
        assert!(sig("disk_radius").is_radius());
        assert!(sig("touchdown_radius").needs_state());
        let e = sig("bearing2_x").resolve(&m).expect_err("unknown");
        assert!(
            e.contains("bearing2_x") && e.contains("amb_x, amb_y, disk_x, disk_y"),
            "{e}"
        );
        assert!(Signal::try_from("x".repeat(30)).is_err());
    }
}
