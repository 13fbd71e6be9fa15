//! The ISO 14839 evaluation zones of a machine on active magnetic bearings, as data.
//!
//! - **ISO 14839-2:2004** (evaluation of vibration) grades the rotor's displacement at the
//!   AMB sensors against the minimum clearance `C_min` of the machine, the smallest radial
//!   gap between rotor and stator — on this rig the touchdown (backup) bearing's
//!   `touchdown.radial_clearance_m`, which is smaller than the AMB gap by design. Zone
//!   boundaries: A/B at 0.3 `C_min`, B/C at 0.4 `C_min`, C/D at 0.5 `C_min`.
//! - **ISO 14839-3:2006** (evaluation of stability margin) grades the peak of the
//!   sensitivity function `S = 1/(1 + L)` of each AMB loop: A below 3 (9.5 dB), B below 4
//!   (12 dB), C below 5 (14 dB), D above.
//!
//! Where the numbers come from: the standards themselves are not freely published, and a
//! search of the reference corpora available to this project found their catalogue pages but
//! not the tables; the values above are the ones the project's issue 10 states and the ones
//! quoted throughout the AMB literature (e.g. Schweitzer & Maslen, *Magnetic Bearings*,
//! ch. 14 on ISO 14839). They are defaults only: [`VibrationBoundaries`] and
//! [`StabilityBoundaries`] are serde data, so a scenario file or a machine's own acceptance
//! spec (contracts often tighten zone B) can replace them.
//!
//! **Which displacement.** [`iso14839_2_zone`] takes the peak radius of the orbit, the
//! largest `√(x² + y²)` from the bearing centre over the evaluation window (0-peak, not
//! peak-to-peak): `C_min` is a radial clearance, and the rotor touches when that radius
//! reaches it, so only a radius can be compared with it (a peak-to-peak value is a diameter
//! and would grade a centred orbit twice as harshly as an offset one of the same reach).
//! [`orbit_peak_radius_m`] computes it from sampled `x`, `y`.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

use crate::rig::Rig;

/// An evaluation zone, best (A: newly commissioned machines) to worst (D: damage likely),
/// ordered so that `zone <= Zone::B` reads as "at least as good as B".
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Zone {
    A,
    B,
    C,
    D,
}

impl fmt::Display for Zone {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Zone::A => "A",
            Zone::B => "B",
            Zone::C => "C",
            Zone::D => "D",
        })
    }
}

impl FromStr for Zone {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim() {
            "A" | "a" => Ok(Zone::A),
            "B" | "b" => Ok(Zone::B),
            "C" | "c" => Ok(Zone::C),
            "D" | "d" => Ok(Zone::D),
            other => Err(format!(
                "unknown ISO 14839 zone `{other}`; expected A, B, C or D"
            )),
        }
    }
}

/// ISO 14839-2 zone boundaries as fractions of `C_min` (the displacement below
/// `a_b_fraction · C_min` is zone A, and so on).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VibrationBoundaries {
    pub a_b_fraction: f64,
    pub b_c_fraction: f64,
    pub c_d_fraction: f64,
}

impl Default for VibrationBoundaries {
    /// ISO 14839-2:2004: 0.3, 0.4, 0.5 of `C_min`.
    fn default() -> Self {
        VibrationBoundaries {
            a_b_fraction: 0.3,
            b_c_fraction: 0.4,
            c_d_fraction: 0.5,
        }
    }
}

/// ISO 14839-3 zone boundaries on the peak sensitivity, in dB (`20 log₁₀ |S|`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StabilityBoundaries {
    pub a_b_db: f64,
    pub b_c_db: f64,
    pub c_d_db: f64,
}

impl Default for StabilityBoundaries {
    /// ISO 14839-3:2006: 9.5, 12 and 14 dB (peak magnitudes 3, 4 and 5).
    fn default() -> Self {
        StabilityBoundaries {
            a_b_db: 9.5,
            b_c_db: 12.0,
            c_d_db: 14.0,
        }
    }
}

/// Checks three boundaries are finite and increasing; `what` names them in the message.
fn check_increasing(what: &str, names: [&str; 3], v: [f64; 3]) -> Result<(), String> {
    if v.iter().all(|x| x.is_finite()) && v[0] < v[1] && v[1] < v[2] {
        Ok(())
    } else {
        Err(format!(
            "{what}: expected finite {} < {} < {}, got {} < {} < {}",
            names[0], names[1], names[2], v[0], v[1], v[2]
        ))
    }
}

impl VibrationBoundaries {
    /// For boundaries read from a file: finite, positive and increasing.
    pub fn validate(&self) -> Result<(), String> {
        let v = [self.a_b_fraction, self.b_c_fraction, self.c_d_fraction];
        check_increasing(
            "ISO 14839-2 boundaries",
            ["a_b_fraction", "b_c_fraction", "c_d_fraction"],
            v,
        )?;
        if v[0] <= 0.0 {
            return Err(format!(
                "ISO 14839-2 boundaries: a_b_fraction {} must be positive",
                v[0]
            ));
        }
        Ok(())
    }
}

impl StabilityBoundaries {
    /// For boundaries read from a file: finite and increasing.
    pub fn validate(&self) -> Result<(), String> {
        check_increasing(
            "ISO 14839-3 boundaries",
            ["a_b_db", "b_c_db", "c_d_db"],
            [self.a_b_db, self.b_c_db, self.c_d_db],
        )
    }
}

/// `C_min` of a rig: the smallest touchdown bearing's radial clearance (m), the smallest gap
/// the rotor can close (the rig file checks each is below its AMB's gap); infinite for a rig
/// without one.
pub fn c_min_m(rig: &Rig) -> f64 {
    rig.spec
        .touchdown
        .iter()
        .map(|t| t.radial_clearance_m)
        .fold(f64::INFINITY, f64::min)
}

/// The zone of `value` against three increasing boundaries: below the first is A, and a
/// value on a boundary belongs to the worse zone ("A < 9.5 dB"). A NaN is D: a value
/// that cannot be measured must not pass.
/// The zone of `value` against increasing boundaries A/B, B/C, C/D: a value on a boundary is
/// in the worse zone (the standards' limits are "less than"), NaN is D.
pub fn grade(value: f64, [ab, bc, cd]: [f64; 3]) -> Zone {
    if value < ab {
        Zone::A
    } else if value < bc {
        Zone::B
    } else if value < cd {
        Zone::C
    } else {
        Zone::D
    }
}

/// ISO 14839-2 zone of a displacement (the orbit's peak radius, m; see the module note)
/// for a machine with minimum clearance `c_min_m`. A non-finite displacement or a `c_min_m`
/// that is not positive grades D.
pub fn iso14839_2_zone(displacement_m: f64, c_min_m: f64, b: &VibrationBoundaries) -> Zone {
    if !(c_min_m > 0.0 && c_min_m.is_finite()) {
        return Zone::D;
    }
    grade(
        displacement_m.abs() / c_min_m,
        [b.a_b_fraction, b.b_c_fraction, b.c_d_fraction],
    )
}

/// ISO 14839-3 zone of a peak sensitivity in dB. NaN grades D.
pub fn iso14839_3_zone(peak_db: f64, b: &StabilityBoundaries) -> Zone {
    grade(peak_db, [b.a_b_db, b.b_c_db, b.c_d_db])
}

/// The peak radius `max √(x² + y²)` of an orbit sampled as `x_m[k]`, `y_m[k]` (m), over the
/// shorter of the two; 0 for no samples, NaN if any sample is NaN (so it grades D).
pub fn orbit_peak_radius_m(x_m: &[f64], y_m: &[f64]) -> f64 {
    let mut peak = 0.0f64;
    for (x, y) in x_m.iter().zip(y_m) {
        let r = x.hypot(*y);
        if r.is_nan() {
            return f64::NAN;
        }
        peak = peak.max(r);
    }
    peak
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vibration_zones_change_at_three_tenths_four_tenths_and_half_of_c_min() {
        let b = VibrationBoundaries::default();
        let c = 200e-6;
        assert_eq!(iso14839_2_zone(0.0, c, &b), Zone::A);
        assert_eq!(iso14839_2_zone(59.9e-6, c, &b), Zone::A);
        assert_eq!(iso14839_2_zone(60.1e-6, c, &b), Zone::B);
        assert_eq!(iso14839_2_zone(79.9e-6, c, &b), Zone::B);
        assert_eq!(iso14839_2_zone(80.1e-6, c, &b), Zone::C);
        assert_eq!(iso14839_2_zone(99.9e-6, c, &b), Zone::C);
        assert_eq!(iso14839_2_zone(100.1e-6, c, &b), Zone::D);
        assert_eq!(iso14839_2_zone(1.0, c, &b), Zone::D);
    }

    #[test]
    fn stability_zones_change_at_9_5_12_and_14_db() {
        let b = StabilityBoundaries::default();
        assert_eq!(iso14839_3_zone(0.0, &b), Zone::A);
        assert_eq!(iso14839_3_zone(9.49, &b), Zone::A);
        assert_eq!(iso14839_3_zone(9.5, &b), Zone::B);
        assert_eq!(iso14839_3_zone(11.99, &b), Zone::B);
        assert_eq!(iso14839_3_zone(12.0, &b), Zone::C);
        assert_eq!(iso14839_3_zone(13.99, &b), Zone::C);
        assert_eq!(iso14839_3_zone(14.0, &b), Zone::D);
        // The dB values are the magnitudes 3, 4, 5 rounded (9.54, 12.04, 13.98 dB).
        assert_eq!(iso14839_3_zone(20.0 * 2.98f64.log10(), &b), Zone::A);
        assert_eq!(iso14839_3_zone(20.0 * 4.01f64.log10(), &b), Zone::C);
    }

    #[test]
    fn what_cannot_be_measured_grades_d() {
        let (v, s) = (
            VibrationBoundaries::default(),
            StabilityBoundaries::default(),
        );
        assert_eq!(iso14839_2_zone(f64::NAN, 1e-4, &v), Zone::D);
        assert_eq!(iso14839_2_zone(1e-6, 0.0, &v), Zone::D);
        assert_eq!(iso14839_2_zone(1e-6, f64::NAN, &v), Zone::D);
        assert_eq!(iso14839_3_zone(f64::NAN, &s), Zone::D);
        assert_eq!(iso14839_3_zone(f64::INFINITY, &s), Zone::D);
        assert!(orbit_peak_radius_m(&[0.0, f64::NAN], &[0.0, 0.0]).is_nan());
    }

    #[test]
    fn zones_are_ordered_and_serialise_as_letters() {
        assert!(Zone::A < Zone::B && Zone::B < Zone::C && Zone::C < Zone::D);
        assert_eq!(serde_json::to_string(&Zone::C).unwrap(), "\"C\"");
        assert_eq!(serde_json::from_str::<Zone>("\"B\"").unwrap(), Zone::B);
        assert!(serde_json::from_str::<Zone>("\"E\"").is_err());
        assert_eq!("d".parse::<Zone>(), Ok(Zone::D));
        assert!("E".parse::<Zone>().unwrap_err().contains("`E`"));
    }

    #[test]
    fn boundaries_are_data_with_defaults_and_checked() {
        let b: StabilityBoundaries = toml::from_str("a_b_db = 8.0").unwrap();
        assert_eq!(b.a_b_db, 8.0);
        assert_eq!(b.c_d_db, 14.0);
        assert!(b.validate().is_ok());
        let bad = StabilityBoundaries {
            b_c_db: 20.0,
            ..Default::default()
        };
        assert!(bad.validate().unwrap_err().contains("b_c_db"));
        assert!(VibrationBoundaries::default().validate().is_ok());
        let bad = VibrationBoundaries {
            a_b_fraction: f64::NAN,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        assert!(toml::from_str::<VibrationBoundaries>("a_b = 0.3").is_err());
    }

    #[test]
    fn the_displacement_is_the_orbit_radius_and_c_min_the_touchdown_clearance() {
        let r = orbit_peak_radius_m(&[3e-6, 0.0, -1e-6], &[4e-6, -2e-6, 0.0]);
        assert!((r - 5e-6).abs() < 1e-18);
        let rig = Rig::builtin().unwrap();
        assert_eq!(c_min_m(&rig), rig.spec.touchdown[0].radial_clearance_m);
        assert!(c_min_m(&rig) < rig.spec.amb(0).expect("an AMB").nominal_gap_m);
    }
}
