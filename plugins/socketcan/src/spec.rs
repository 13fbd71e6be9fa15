//! The one parser of a CAN transport spec, `IFACE[,classic|,packed=N][,divider=N]`, shared by
//! `rotorhild --transport socketcan:…` and `rotorhil-ctrl --transport can:…`, so both ends read
//! the same string the same way (and a user can paste the daemon's spec into the controller).

use std::fmt;

use crate::{bus_load, BitRates, Layout};
use rotorhil_protocol::can::{Counts, MAX_PACKED_SAMPLES};

/// A parsed CAN transport spec.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CanSpec {
    pub iface: String,
    pub layout: Layout,
    /// Steps between two sensor frames: the divider, or the samples per packed frame. `None`
    /// for a bare `packed` (a controller reads the count from each frame; the daemon needs N).
    pub stride_steps: Option<u64>,
}

/// Why a CAN transport spec was refused; each names the part and the whole spec.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum SpecError {
    #[error("CAN transport `{spec}`: no interface name (expected IFACE[,classic|,packed=N][,divider=N])")]
    NoInterface { spec: String },
    #[error("`{part}` in CAN transport `{spec}`: expected a whole number from {min} to {max}")]
    BadNumber {
        spec: String,
        part: String,
        min: u64,
        max: u64,
    },
    #[error("`{part}` in CAN transport `{spec}`: expected classic, packed=N or divider=N")]
    Unknown { spec: String, part: String },
    #[error("CAN transport `{spec}`: `{part}` is given twice")]
    Twice { spec: String, part: String },
    #[error("CAN transport `{spec}`: packed=N already sends a frame every N steps; drop divider=")]
    PackedAndDivider { spec: String },
    #[error("CAN transport `{spec}`: packing is CAN FD only; drop classic or packed=")]
    PackedClassic { spec: String },
    #[error("CAN transport `{spec}`: the daemon needs the samples per frame, packed=N (1 to 7)")]
    PackedWithoutCount { spec: String },
}

/// The bus load a spec would put on a real bus, and the warning above 70 %.
#[derive(Debug, Clone, PartialEq)]
pub struct BusLoadReport {
    /// Fraction of the bus (1.0 = full).
    pub load: f64,
    /// Set above [`BUS_LOAD_WARNING`]; for the run summary's `warnings`.
    pub warning: Option<String>,
}

/// The load above which a real bus is considered too busy to be reliable.
pub const BUS_LOAD_WARNING: f64 = 0.7;

impl CanSpec {
    /// Parses `IFACE[,classic|,packed=N|,packed][,divider=N]` (the part after `socketcan:` or
    /// `can:`). Bare `packed` is for a controller; [`Self::stride`] refuses it for the daemon.
    pub fn parse(spec: &str) -> Result<Self, SpecError> {
        let whole = |part: &str, n: &str, min: u64, max: u64| {
            n.parse::<u64>()
                .ok()
                .filter(|v| (min..=max).contains(v))
                .ok_or_else(|| SpecError::BadNumber {
                    spec: spec.to_owned(),
                    part: part.to_owned(),
                    min,
                    max,
                })
        };
        let mut parts = spec.split(',');
        let iface =
            parts
                .next()
                .filter(|s| !s.is_empty())
                .ok_or_else(|| SpecError::NoInterface {
                    spec: spec.to_owned(),
                })?;
        let (mut classic, mut packed, mut divider) = (false, None, None);
        let mut seen: Vec<&str> = Vec::new();
        for part in parts {
            let key = part.split('=').next().unwrap_or(part);
            if seen.contains(&key) {
                return Err(SpecError::Twice {
                    spec: spec.to_owned(),
                    part: key.to_owned(),
                });
            }
            seen.push(key);
            if part == "classic" {
                classic = true;
            } else if part == "packed" {
                packed = Some(None);
            } else if let Some(n) = part.strip_prefix("packed=") {
                packed = Some(Some(whole(part, n, 1, MAX_PACKED_SAMPLES as u64)?));
            } else if let Some(n) = part.strip_prefix("divider=") {
                divider = Some(whole(part, n, 1, u64::MAX)?);
            } else {
                return Err(SpecError::Unknown {
                    spec: spec.to_owned(),
                    part: part.to_owned(),
                });
            }
        }
        let (layout, stride_steps) = match (packed, divider) {
            (Some(_), Some(_)) => {
                return Err(SpecError::PackedAndDivider {
                    spec: spec.to_owned(),
                })
            }
            (Some(_), None) if classic => {
                return Err(SpecError::PackedClassic {
                    spec: spec.to_owned(),
                })
            }
            (Some(n), None) => (Layout::Packed, n),
            (None, d) if classic => (Layout::Classic, Some(d.unwrap_or(1))),
            (None, d) => (Layout::Fd, Some(d.unwrap_or(1))),
        };
        Ok(CanSpec {
            iface: iface.to_owned(),
            layout,
            stride_steps,
        })
    }

    /// Steps between two sensor frames, as the daemon needs it (a bare `packed` is refused).
    pub fn stride(&self) -> Result<u64, SpecError> {
        self.stride_steps
            .ok_or_else(|| SpecError::PackedWithoutCount {
                spec: self.to_string(),
            })
    }

    /// The load this spec would put on a bus at `rates` with steps of `step_s` for a rig of
    /// `counts`, and the warning to report above 70 %. FD frames go out with the bit-rate
    /// switch, so their data phase is at the data bit rate, as the estimate assumes.
    pub fn bus_load(&self, counts: Counts, step_s: f64, rates: BitRates) -> BusLoadReport {
        let stride = self.stride_steps.unwrap_or(1);
        let load = bus_load(self.layout, counts, stride, step_s, rates);
        let warning = (load > BUS_LOAD_WARNING).then(|| {
            format!(
                "CAN {}: a real bus at {} / {} bit/s would be {:.0} % loaded (above {:.0} %); raise the divider or packing",
                self,
                rates.nominal_bit_per_s,
                rates.data_bit_per_s,
                load * 100.0,
                BUS_LOAD_WARNING * 100.0
            )
        });
        BusLoadReport { load, warning }
    }
}

impl fmt::Display for CanSpec {
    /// The spec in the form [`CanSpec::parse`] reads (without the scheme).
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.iface)?;
        match (self.layout, self.stride_steps) {
            (Layout::Packed, Some(n)) => write!(f, ",packed={n}"),
            (Layout::Packed, None) => write!(f, ",packed"),
            (layout, stride) => {
                if layout == Layout::Classic {
                    write!(f, ",classic")?;
                }
                match stride {
                    Some(n) if n != 1 => write!(f, ",divider={n}"),
                    _ => Ok(()),
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn spec(iface: &str, layout: Layout, stride: Option<u64>) -> CanSpec {
        CanSpec {
            iface: iface.into(),
            layout,
            stride_steps: stride,
        }
    }

    #[test]
    fn every_form_the_daemon_and_the_controller_take_parses() {
        for (text, want) in [
            ("vcan0", spec("vcan0", Layout::Fd, Some(1))),
            ("can1,classic", spec("can1", Layout::Classic, Some(1))),
            (
                "can1,classic,divider=16",
                spec("can1", Layout::Classic, Some(16)),
            ),
            ("vcan0,divider=4", spec("vcan0", Layout::Fd, Some(4))),
            ("vcan0,packed=4", spec("vcan0", Layout::Packed, Some(4))),
            ("vcan0,packed", spec("vcan0", Layout::Packed, None)),
        ] {
            assert_eq!(CanSpec::parse(text), Ok(want), "{text}");
        }
        assert_eq!(
            CanSpec::parse("vcan0,packed").and_then(|s| s.stride()),
            Err(SpecError::PackedWithoutCount {
                spec: "vcan0,packed".into()
            })
        );
    }

    #[test]
    fn bad_specs_are_refused_naming_the_bad_part() {
        for (text, named) in [
            ("", "no interface"),
            (",classic", "no interface"),
            ("vcan0,packed=9", "`packed=9`"),
            ("vcan0,packed=0", "`packed=0`"),
            ("vcan0,packed=4,divider=2", "drop divider"),
            ("vcan0,classic,packed=2", "CAN FD only"),
            ("vcan0,divider=x", "`divider=x`"),
            ("vcan0,divider=0", "`divider=0`"),
            ("vcan0,turbo", "`turbo`"),
            ("vcan0,classic,classic", "twice"),
            ("vcan0,divider=2,divider=3", "twice"),
        ] {
            let e = CanSpec::parse(text).expect_err(text).to_string();
            assert!(e.contains(named), "{text}: {e}");
        }
    }

    #[test]
    fn the_bus_load_warning_is_returned_above_70_percent() {
        let rates = BitRates {
            nominal_bit_per_s: 1e6,
            data_bit_per_s: 1e6,
        };
        let rk4 = Counts {
            sensors: 4,
            axes: 2,
        };
        let full = CanSpec::parse("can0,classic")
            .expect("parses")
            .bus_load(rk4, 50e-6, rates);
        assert!(full.load > 10.0);
        let w = full.warning.expect("a warning");
        assert!(w.contains("can0,classic") && w.contains("1080 %"), "{w}");
        let divided = CanSpec::parse("can0,classic,divider=20")
            .expect("parses")
            .bus_load(rk4, 50e-6, rates);
        assert!(divided.load < BUS_LOAD_WARNING && divided.warning.is_none());
    }

    proptest! {
        /// Any string: a clean error or a spec that prints back to itself.
        #[test]
        fn parsing_never_panics_and_round_trips(text in "[a-z0-9,=]{0,24}") {
            if let Ok(s) = CanSpec::parse(&text) {
                prop_assert_eq!(CanSpec::parse(&s.to_string()), Ok(s));
            }
        }

        #[test]
        fn generated_specs_round_trip(
            iface in "[a-z][a-z0-9]{0,6}",
            layout in 0u8..3,
            n in 1u64..=7,
        ) {
            let s = match layout {
                0 => spec(&iface, Layout::Fd, Some(n)),
                1 => spec(&iface, Layout::Classic, Some(n)),
                _ => spec(&iface, Layout::Packed, Some(n)),
            };
            prop_assert_eq!(CanSpec::parse(&s.to_string()), Ok(s));
        }
    }
}
