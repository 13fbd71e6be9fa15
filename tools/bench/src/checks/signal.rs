//! The signals a check can look at: the sensor channels as the controller saw them, named by
//! the run's manifest (`signal = "disk_x"`, or `"disk_radius"` for the plane of `disk_x` and
//! `disk_y`), and the true displacements from the recorded plant state (no sensor gain,
//! offset, noise or fault): `true_<channel>` along a sensor channel, `true_<plane>_radius`,
//! and at the touchdown bearings `touchdown_radius` (the largest of the rig's bearings),
//! `touchdown_<bearing>_radius` and `true_touchdown_<bearing>_x|y`; `true_touchdown_x|y` is
//! the rig's only touchdown bearing (refused on a rig with several: name the bearing). On the
//! RK-4 rig these are the names the bench has always had (`true_amb_x`, `true_disk_radius`,
//! `touchdown_radius`).

use rotorhil_protocol::v2::{name_field, name_str, Manifest, NAME_LEN};
use serde::Deserialize;

use super::Frame;

type Name = [u8; NAME_LEN];

/// A signal as a scenario names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(try_from = "String")]
pub enum Signal {
    /// A sensor channel of the run's manifest, by name.
    Sensor(Name),
    /// Radial: sqrt(x² + y²) of the manifest's channels `<name>_x` and `<name>_y`.
    Radius(Name),
    /// The true displacement along a sensor channel (`true_<channel>`).
    True(Name),
    /// The true radius of a plane (`true_<plane>_radius`).
    TrueRadius(Name),
    /// `true_touchdown_x` (0) or `_y` (1) of the rig's only touchdown bearing.
    TrueTouchdown(u8),
    /// `true_touchdown_<bearing>_x|y`.
    TrueTouchdownOf(Name, u8),
    /// The true radial displacement at the touchdown bearings (what their clearance limits):
    /// the largest of them.
    TouchdownRadius,
    /// `touchdown_<bearing>_radius`.
    TouchdownRadiusOf(Name),
}

impl TryFrom<String> for Signal {
    type Error = String;

    fn try_from(s: String) -> Result<Self, String> {
        let field = |n: &str| {
            name_field(n).map_err(|e| {
                format!("signal {s:?}: not a channel or bearing name ({e:?}; names are 1 to {NAME_LEN} bytes)")
            })
        };
        match s.as_str() {
            "touchdown_radius" => return Ok(Signal::TouchdownRadius),
            "true_touchdown_x" => return Ok(Signal::TrueTouchdown(0)),
            "true_touchdown_y" => return Ok(Signal::TrueTouchdown(1)),
            _ => {}
        }
        if let Some(b) = s
            .strip_prefix("touchdown_")
            .and_then(|r| r.strip_suffix("_radius"))
        {
            return Ok(Signal::TouchdownRadiusOf(field(b)?));
        }
        if let Some((b, k)) = s.strip_prefix("true_touchdown_").and_then(split_xy) {
            return Ok(Signal::TrueTouchdownOf(field(b)?, k));
        }
        if let Some(rest) = s.strip_prefix("true_") {
            return match rest.strip_suffix("_radius") {
                Some(plane) => Ok(Signal::TrueRadius(field(plane)?)),
                None => Ok(Signal::True(field(rest)?)),
            };
        }
        match s.strip_suffix("_radius") {
            Some(plane) => Ok(Signal::Radius(field(plane)?)),
            None => Ok(Signal::Sensor(field(&s)?)),
        }
    }
}

/// `NAME_x` as (`NAME`, 0), `NAME_y` as (`NAME`, 1).
fn split_xy(n: &str) -> Option<(&str, u8)> {
    n.strip_suffix("_x")
        .map(|b| (b, 0))
        .or_else(|| n.strip_suffix("_y").map(|b| (b, 1)))
}

/// Which touchdown bearing(s) a resolved signal reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Touchdown {
    None,
    One(usize),
    /// The largest radius of the first this many.
    All(usize),
}

/// A signal with its channels found in the run's manifest (and its touchdown bearing among
/// the rig's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Resolved {
    pub signal: Signal,
    /// The sensor channel(s) of a channel signal (x and y of a radius).
    channels: (usize, usize),
    touchdown: Touchdown,
}

impl Signal {
    pub fn name(self) -> String {
        let xy = |k: u8| if k == 0 { "x" } else { "y" };
        match self {
            Signal::Sensor(n) => name_str(&n).to_owned(),
            Signal::Radius(n) => format!("{}_radius", name_str(&n)),
            Signal::True(n) => format!("true_{}", name_str(&n)),
            Signal::TrueRadius(n) => format!("true_{}_radius", name_str(&n)),
            Signal::TrueTouchdown(k) => format!("true_touchdown_{}", xy(k)),
            Signal::TrueTouchdownOf(b, k) => format!("true_touchdown_{}_{}", name_str(&b), xy(k)),
            Signal::TouchdownRadius => "touchdown_radius".to_owned(),
            Signal::TouchdownRadiusOf(b) => format!("touchdown_{}_radius", name_str(&b)),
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
                | Signal::TrueRadius(_)
                | Signal::TouchdownRadius
                | Signal::TouchdownRadiusOf(_)
        )
    }

    /// Finds the signal's sensor channels in `m` and its touchdown bearing among
    /// `touchdowns` (the rig's `[[touchdown]]` bearings, in rig order); an error names the
    /// signal and the channels (bearings) there are.
    pub fn resolve(self, m: &Manifest, touchdowns: &[String]) -> Result<Resolved, String> {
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
        let bearing = |b: &Name| {
            let b = name_str(b);
            touchdowns.iter().position(|t| t == b).ok_or_else(|| {
                format!(
                    "signal {:?}: the rig has no touchdown bearing {b:?} (its touchdown bearings: {})",
                    self.name(),
                    touchdowns.join(", ")
                )
            })
        };
        if touchdowns.len() > super::MAX_TOUCHDOWNS {
            return Err(format!(
                "the rig has {} touchdown bearings: the bench reads at most {}",
                touchdowns.len(),
                super::MAX_TOUCHDOWNS
            ));
        }
        let plane = |p: &Name| -> Result<(usize, usize), String> {
            let p = name_str(p);
            Ok((find(&format!("{p}_x"))?, find(&format!("{p}_y"))?))
        };
        let (mut channels, mut touchdown) = ((0, 0), Touchdown::None);
        match self {
            Signal::Sensor(n) | Signal::True(n) => {
                let i = find(name_str(&n))?;
                channels = (i, i);
            }
            Signal::Radius(p) | Signal::TrueRadius(p) => channels = plane(&p)?,
            Signal::TrueTouchdown(_) => {
                if touchdowns.len() != 1 {
                    return Err(format!(
                        "signal {:?}: the rig has {} touchdown bearings ({}): name one, e.g. true_touchdown_{}_x",
                        self.name(),
                        touchdowns.len(),
                        touchdowns.join(", "),
                        touchdowns.first().map_or("BEARING", String::as_str)
                    ));
                }
                touchdown = Touchdown::One(0);
            }
            Signal::TrueTouchdownOf(b, _) | Signal::TouchdownRadiusOf(b) => {
                touchdown = Touchdown::One(bearing(&b)?);
            }
            Signal::TouchdownRadius => {
                if touchdowns.is_empty() {
                    return Err(format!(
                        "signal {:?}: the rig has no touchdown bearing",
                        self.name()
                    ));
                }
                touchdown = Touchdown::All(touchdowns.len());
            }
        }
        Ok(Resolved {
            signal: self,
            channels,
            touchdown,
        })
    }
}

impl Resolved {
    pub fn name(&self) -> String {
        self.signal.name()
    }

    pub fn value(&self, f: &Frame) -> f64 {
        let (s, t, td) = (&f.sensed_m, &f.true_m, &f.touchdown_m);
        let (a, b) = self.channels;
        let radius = |i: usize| td[i][0].hypot(td[i][1]);
        match (self.signal, self.touchdown) {
            (Signal::Sensor(_), _) => s[a],
            (Signal::Radius(_), _) => s[a].hypot(s[b]),
            (Signal::True(_), _) => t[a],
            (Signal::TrueRadius(_), _) => t[a].hypot(t[b]),
            (Signal::TrueTouchdown(k) | Signal::TrueTouchdownOf(_, k), Touchdown::One(i)) => {
                td[i][usize::from(k)]
            }
            (Signal::TouchdownRadiusOf(_), Touchdown::One(i)) => radius(i),
            (Signal::TouchdownRadius, Touchdown::All(n)) => {
                // The largest; a NaN (state not read) stays NaN rather than being skipped.
                (0..n).map(radius).fold(0.0, |m: f64, r| {
                    if r.is_nan() || m.is_nan() {
                        f64::NAN
                    } else {
                        m.max(r)
                    }
                })
            }
            _ => f64::NAN,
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
        let td = vec!["amb".to_owned()];
        let sig = |s: &str| Signal::try_from(s.to_owned()).expect("signal");
        let mut f = Frame::default();
        f.sensed_m[2] = 3e-6;
        f.sensed_m[3] = -4e-6;
        let disk_x = sig("disk_x").resolve(&m, &td).expect("disk_x");
        assert_eq!(disk_x.value(&f), 3e-6);
        assert_eq!(disk_x.name(), "disk_x");
        let r = sig("disk_radius").resolve(&m, &td).expect("radius");
        assert!((r.value(&f) - 5e-6).abs() < 1e-18);
        assert!(sig("disk_radius").is_radius());
        assert!(sig("touchdown_radius").needs_state());
        let e = sig("bearing2_x").resolve(&m, &td).expect_err("unknown");
        assert!(
            e.contains("bearing2_x") && e.contains("amb_x, amb_y, disk_x, disk_y"),
            "{e}"
        );
        assert!(Signal::try_from("x".repeat(30)).is_err());
        // The RK-4 names of the true signals, as before the bench read any rig.
        f.true_m[0] = 1e-6;
        f.touchdown_m[0] = [3e-6, -4e-6];
        for (name, want) in [
            ("true_amb_x", 1e-6),
            ("true_touchdown_y", -4e-6),
            ("touchdown_radius", 5e-6),
            ("touchdown_amb_radius", 5e-6),
        ] {
            let r = sig(name).resolve(&m, &td).expect(name);
            assert!((r.value(&f) - want).abs() < 1e-18, "{name}");
            assert_eq!(r.name(), name);
        }
    }

    #[test]
    fn true_signals_name_any_rig_s_channels_and_touchdown_bearings() {
        let rig = rotorhil_plant::rig::Rig::builtin_two_amb().expect("rig");
        let m = rotorhil_plant::manifest::manifest(&rig);
        let td: Vec<String> = rig
            .spec
            .touchdown
            .iter()
            .map(|t| t.bearing.clone())
            .collect();
        let sig = |s: &str| Signal::try_from(s.to_owned()).expect("signal");
        let mut f = Frame::default();
        f.true_m[2] = 7e-6;
        f.true_m[3] = 24e-6;
        f.touchdown_m[0] = [1e-6, 0.0];
        f.touchdown_m[1] = [0.0, -30e-6];
        let v = |s: &str, f: &Frame| sig(s).resolve(&m, &td).expect(s).value(f);
        assert_eq!(v("true_amb2_x", &f), 7e-6);
        assert!((v("true_amb2_radius", &f) - 25e-6).abs() < 1e-18);
        assert_eq!(
            v("touchdown_radius", &f),
            30e-6,
            "the larger of the two bearings"
        );
        assert_eq!(v("touchdown_amb1_radius", &f), 1e-6);
        assert_eq!(v("true_touchdown_amb2_y", &f), -30e-6);
        let e = sig("true_touchdown_x").resolve(&m, &td).unwrap_err();
        assert!(e.contains("2 touchdown bearings (amb1, amb2)"), "{e}");
        let e = sig("touchdown_amb3_radius").resolve(&m, &td).unwrap_err();
        assert!(e.contains("\"amb3\"") && e.contains("amb1, amb2"), "{e}");
        let e = sig("true_amb_x").resolve(&m, &td).unwrap_err();
        assert!(e.contains("amb1_x, amb1_y, amb2_x"), "{e}");
        f.touchdown_m[1] = [f64::NAN, 0.0];
        assert!(v("touchdown_radius", &f).is_nan());
    }
}
