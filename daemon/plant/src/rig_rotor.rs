//! The rotor described in the rig file itself, as an alternative to the thesis rotor file
//! (`rig.rotor_file`): a `[rotor]` table with one `[[rotor.station]]` row per station, SI units.
//! Each row is a station (a lumped disk: mass and inertias, zero for a plain shaft node) and the
//! shaft element from it to the next station; the last row's element length is 0.

use serde::Deserialize;

use crate::bounds::Bounds;
use crate::rotor_file::{RotorSpec, Station, MAX_STATIONS};

/// `[rotor]`: the rotor's stations, in order along the shaft.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorTable {
    pub station: Vec<RotorStation>,
}

/// One `[[rotor.station]]` row (SI units).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RotorStation {
    /// A free-text label ("disk", "AMB sensor").
    #[serde(default)]
    pub label: Option<String>,
    /// Length of the shaft element to the next station; 0 on the last station.
    pub element_length_m: f64,
    pub outer_diameter_m: f64,
    #[serde(default)]
    pub inner_diameter_m: f64,
    pub youngs_modulus_pa: f64,
    pub density_kg_per_m3: f64,
    #[serde(default)]
    pub added_mass_kg: f64,
    #[serde(default)]
    pub added_polar_inertia_kg_m2: f64,
    #[serde(default)]
    pub added_transverse_inertia_kg_m2: f64,
}

impl RotorTable {
    /// Counts and the shape rules; the numbers' ranges are in [`RotorTable::number_bounds`].
    /// Errors are `(key, value, expected)`.
    pub(crate) fn validate(&self) -> Result<(), (String, String, String)> {
        let n = self.station.len();
        if !(2..=MAX_STATIONS).contains(&n) {
            return Err((
                "rotor.station".into(),
                format!("{n} stations"),
                format!("expected 2 to {MAX_STATIONS} stations (the FE matrices are dense: 4 DOF per station)"),
            ));
        }
        for (i, s) in self.station.iter().enumerate() {
            let key = |k: &str| format!("rotor.station.{}.{k}", i + 1);
            let last = i + 1 == n;
            if last != (s.element_length_m == 0.0) {
                return Err((
                    key("element_length_m"),
                    crate::bounds::value_text(s.element_length_m),
                    "expected 0 on the last station and more than 0 on every other".into(),
                ));
            }
            if s.inner_diameter_m.partial_cmp(&s.outer_diameter_m) != Some(std::cmp::Ordering::Less)
            {
                return Err((
                    key("inner_diameter_m"),
                    crate::bounds::value_text(s.inner_diameter_m),
                    format!(
                        "expected less than outer_diameter_m = {}",
                        s.outer_diameter_m
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Every number of the table with its range, keyed `rotor.station.<n>.<key>`.
    pub(crate) fn number_bounds(&self) -> Vec<(String, f64, Bounds)> {
        let length = Bounds::closed(0.0, 25.0, "m: one shaft element, up to 25 m");
        let diameter = Bounds::above(0.0, 2.5, "m: a shaft up to 2.5 m across");
        let bore = Bounds::closed(0.0, 2.5, "m: a bore, below the outer diameter");
        let modulus = Bounds::closed(
            1e8,
            1e13,
            "Pa: polymers (1e9) to the stiffest ceramics (1e12)",
        );
        let density = Bounds::closed(100.0, 1e5, "kg/m³: foams to the densest metals (2.3e4)");
        let mass = Bounds::closed(
            0.0,
            4.5e3,
            "kg: a lumped mass up to 4.5 t, a large impeller",
        );
        let inertia = Bounds::closed(0.0, 1e4, "kg·m²: up to a large impeller");
        let mut v = Vec::new();
        for (i, s) in self.station.iter().enumerate() {
            let key = |k: &str| format!("rotor.station.{}.{k}", i + 1);
            v.extend([
                (key("element_length_m"), s.element_length_m, length),
                (key("outer_diameter_m"), s.outer_diameter_m, diameter),
                (key("inner_diameter_m"), s.inner_diameter_m, bore),
                (key("youngs_modulus_pa"), s.youngs_modulus_pa, modulus),
                (key("density_kg_per_m3"), s.density_kg_per_m3, density),
                (key("added_mass_kg"), s.added_mass_kg, mass),
                (
                    key("added_polar_inertia_kg_m2"),
                    s.added_polar_inertia_kg_m2,
                    inertia,
                ),
                (
                    key("added_transverse_inertia_kg_m2"),
                    s.added_transverse_inertia_kg_m2,
                    inertia,
                ),
            ]);
        }
        v
    }

    /// The rotor, as the rotor-file parser would give it (the file-only header and trailer
    /// values are zero).
    pub fn to_rotor(&self, source: &str) -> RotorSpec {
        RotorSpec {
            source: format!("{source} [rotor]"),
            title: [String::new(), String::new()],
            header_mode_count_raw: 0.0,
            header_raw: [0.0; 4],
            stations: self
                .station
                .iter()
                .enumerate()
                .map(|(i, s)| Station {
                    number: i + 1,
                    line: 0,
                    added_mass_kg: s.added_mass_kg,
                    element_length_m: s.element_length_m,
                    outer_diameter_m: s.outer_diameter_m,
                    inner_diameter_m: s.inner_diameter_m,
                    added_polar_inertia_kg_m2: s.added_polar_inertia_kg_m2,
                    added_transverse_inertia_kg_m2: s.added_transverse_inertia_kg_m2,
                    youngs_modulus_pa: s.youngs_modulus_pa,
                    density_kg_per_m3: s.density_kg_per_m3,
                    is_force_input: false,
                    is_sensor_output: false,
                    label: s.label.clone(),
                })
                .collect(),
            trailer_raw: [0.0; 4],
            trailer_last_raw: 0.0,
        }
    }
}
