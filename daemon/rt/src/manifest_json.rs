//! The manifest as JSON: what `rotorhil describe --json` prints and what a recording carries
//! in its `rotorhil.run` metadata. Exact both ways (every number round-trips, the sensor↔axis
//! links are indices), so [`ManifestJson::to_manifest`] gives back the manifest whose id the
//! frames carry, and checks that it does.

use rotorhil_protocol::v2::{
    name_field, name_str, AxisChannel, Manifest, SensorChannel, KIND_AXIAL, KIND_RADIAL, MAX_AXES,
    MAX_SENSORS, NO_INDEX, PROTOCOL_VERSION,
};
use serde::{Deserialize, Serialize};

/// A manifest, readable.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ManifestJson {
    pub version: u16,
    /// The CRC-32 every frame of the run carries in `manifest_id`.
    pub id: u32,
    pub rig_name: String,
    pub step_ns: u64,
    pub sensors: Vec<SensorJson>,
    pub axes: Vec<AxisJson>,
}

/// One sensor channel.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SensorJson {
    pub name: String,
    /// 1-based rotor station.
    pub station: u16,
    /// `radial` or `axial`.
    pub kind: String,
    /// Direction from x towards y (rad).
    pub angle_rad: f64,
    /// Converter resolution (0: none).
    pub adc_bits: u8,
    pub metres_per_code: f64,
    pub range_m: f64,
    /// Index of the current axis this is the position sensor of (none: a measurement probe).
    pub axis: Option<u8>,
}

/// One current axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisJson {
    pub name: String,
    pub station: u16,
    pub kind: String,
    /// Index of its bearing among the rig's AMBs.
    pub bearing: u8,
    pub angle_rad: f64,
    /// Index of its position sensor channel.
    pub sensor: Option<u8>,
    pub current_limit_a: f64,
}

fn kind_name(kind: u8) -> String {
    match kind {
        KIND_RADIAL => "radial".to_owned(),
        KIND_AXIAL => "axial".to_owned(),
        k => format!("kind {k}"),
    }
}

fn kind_of(name: &str, what: &str) -> Result<u8, String> {
    match name {
        "radial" => Ok(KIND_RADIAL),
        "axial" => Ok(KIND_AXIAL),
        other => Err(format!(
            "{what}: kind {other:?} is neither \"radial\" nor \"axial\""
        )),
    }
}

fn link(i: u8) -> Option<u8> {
    (i != NO_INDEX).then_some(i)
}

impl ManifestJson {
    pub fn of(m: &Manifest) -> Self {
        ManifestJson {
            version: m.version,
            id: m.id,
            rig_name: m.rig_name().to_owned(),
            step_ns: m.step_ns,
            sensors: m
                .sensors()
                .iter()
                .map(|c| SensorJson {
                    name: name_str(&c.name).to_owned(),
                    station: c.station,
                    kind: kind_name(c.kind),
                    angle_rad: c.angle_rad,
                    adc_bits: c.adc_bits,
                    metres_per_code: c.metres_per_code,
                    range_m: c.range_m,
                    axis: link(c.axis),
                })
                .collect(),
            axes: m
                .axes()
                .iter()
                .map(|a| AxisJson {
                    name: name_str(&a.name).to_owned(),
                    station: a.station,
                    kind: kind_name(a.kind),
                    bearing: a.bearing,
                    angle_rad: a.angle_rad,
                    sensor: link(a.sensor),
                    current_limit_a: a.current_limit_a,
                })
                .collect(),
        }
    }

    /// The manifest back; an error names the bad entry, and a manifest whose contents do not
    /// give its stated id is refused.
    pub fn to_manifest(&self) -> Result<Manifest, String> {
        if self.version != PROTOCOL_VERSION {
            return Err(format!(
                "manifest version {} (this rotorhil reads {PROTOCOL_VERSION})",
                self.version
            ));
        }
        if self.sensors.len() > MAX_SENSORS || self.axes.len() > MAX_AXES {
            return Err(format!(
                "{} sensor channels and {} axes: a manifest holds at most {MAX_SENSORS} and {MAX_AXES}",
                self.sensors.len(),
                self.axes.len()
            ));
        }
        let name = |n: &str, what: &str| {
            name_field(n).map_err(|e| format!("{what}: name {n:?} does not fit: {e:?}"))
        };
        let index = |i: Option<u8>, len: usize, what: &str| match i {
            None => Ok(NO_INDEX),
            Some(i) if usize::from(i) < len => Ok(i),
            Some(i) => Err(format!("{what}: link {i} is beyond the {len} entries")),
        };
        let mut m = Manifest {
            version: self.version,
            sensor_count: self.sensors.len() as u8,
            axis_count: self.axes.len() as u8,
            step_ns: self.step_ns,
            rig_name: name(&self.rig_name, "the rig name")?,
            ..Manifest::default()
        };
        for (i, s) in self.sensors.iter().enumerate() {
            let what = format!("sensor channel {i} ({})", s.name);
            m.sensors[i] = SensorChannel {
                name: name(&s.name, &what)?,
                station: s.station,
                kind: kind_of(&s.kind, &what)?,
                adc_bits: s.adc_bits,
                axis: index(s.axis, self.axes.len(), &what)?,
                angle_rad: s.angle_rad,
                metres_per_code: s.metres_per_code,
                range_m: s.range_m,
                ..SensorChannel::default()
            };
        }
        for (i, a) in self.axes.iter().enumerate() {
            let what = format!("axis {i} ({})", a.name);
            m.axes[i] = AxisChannel {
                name: name(&a.name, &what)?,
                station: a.station,
                kind: kind_of(&a.kind, &what)?,
                bearing: a.bearing,
                sensor: index(a.sensor, self.sensors.len(), &what)?,
                angle_rad: a.angle_rad,
                current_limit_a: a.current_limit_a,
                ..AxisChannel::default()
            };
        }
        let m = m.with_id();
        if m.id != self.id {
            return Err(format!(
                "the manifest's contents give id {:#010x}, but it says {:#010x}",
                m.id, self.id
            ));
        }
        Ok(m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_manifest_round_trips_through_json_with_its_id() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let m = rotorhil_plant::manifest::manifest(&rig);
        let text = serde_json::to_string(&ManifestJson::of(&m)).expect("json");
        let back: ManifestJson = serde_json::from_str(&text).expect("parse");
        assert_eq!(back.to_manifest().expect("manifest"), m);
        let mut edited = back.clone();
        edited.sensors[2].range_m *= 2.0;
        assert!(edited.to_manifest().expect_err("id").contains("id"));
        let mut bad = back;
        bad.axes[0].sensor = Some(9);
        assert!(bad
            .to_manifest()
            .expect_err("link")
            .contains("axis 0 (amb_x)"));
    }
}
