//! The protocol-2 manifest of a rig: what each channel of its frames is.
//!
//! Channel order is the frame's order, the rig's: sensors in `[[sensor]]` order, current axes
//! in `[[bearing]]` then `axis_angles_deg` order, each axis linked to its position sensor
//! ([`crate::rig::RigSpec::sensor_channels`], [`crate::rig::RigSpec::amb_axes`]). The rig
//! file refuses more channels than a frame carries, so every channel has its slot.

use rotorhil_protocol::v2::{
    name_field, AxisChannel, Manifest, SensorChannel, KIND_RADIAL, NAME_LEN, NO_INDEX,
};

use crate::rig::Rig;

/// The manifest of `rig`'s frames, with its id set.
pub fn manifest(rig: &Rig) -> Manifest {
    let spec = &rig.spec;
    let sensors = spec.sensor_channels();
    let axes = spec.amb_axes();
    let mut m = Manifest {
        sensor_count: sensors.len().min(m_sensors()) as u8,
        axis_count: axes.len().min(m_axes()) as u8,
        step_ns: spec.rig.time_step_ns,
        rig_name: name_or_truncated(&spec.rig.name),
        ..Manifest::default()
    };
    let index = |i: Option<usize>| i.and_then(|i| u8::try_from(i).ok()).unwrap_or(NO_INDEX);
    for (slot, s) in m.sensors.iter_mut().zip(&sensors) {
        *slot = SensorChannel {
            name: name_or_truncated(&s.name),
            station: s.station as u16,
            kind: KIND_RADIAL,
            adc_bits: s.adc_bits as u8,
            axis: index(s.axis),
            angle_rad: s.angle_rad,
            metres_per_code: s.metres_per_code,
            range_m: s.range_m,
            ..SensorChannel::default()
        };
    }
    for (slot, a) in m.axes.iter_mut().zip(&axes) {
        *slot = AxisChannel {
            name: name_or_truncated(&a.name),
            station: a.station as u16,
            kind: KIND_RADIAL,
            bearing: index(Some(a.amb)),
            sensor: index(Some(a.sensor)),
            angle_rad: a.angle_rad,
            // What the daemon's command check accepts: the amplifier's range less the bias.
            current_limit_a: a.max_control_current_a,
            ..AxisChannel::default()
        };
    }
    m.with_id()
}

fn m_sensors() -> usize {
    rotorhil_protocol::v2::MAX_SENSORS
}

fn m_axes() -> usize {
    rotorhil_protocol::v2::MAX_AXES
}

/// A name field; a rig name longer than the field keeps its first [`NAME_LEN`] bytes (cut at
/// a character boundary), since the rig file's own name is free text.
fn name_or_truncated(name: &str) -> [u8; NAME_LEN] {
    let mut end = name.len().min(NAME_LEN);
    while !name.is_char_boundary(end) {
        end -= 1;
    }
    name_field(&name[..end].replace('\0', "_")).unwrap_or([b'?'; NAME_LEN])
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_protocol::v2::name_str;

    #[test]
    fn the_builtin_rig_has_four_sensors_and_two_axes_linked_to_the_amb_sensor() {
        let rig = Rig::builtin().expect("rig");
        let m = manifest(&rig);
        let names: Vec<&str> = m.sensors().iter().map(|c| name_str(&c.name)).collect();
        assert_eq!(names, ["amb_x", "amb_y", "disk_x", "disk_y"]);
        assert_eq!(m.sensors()[0].station, 26);
        assert_eq!(m.sensors()[2].station, 14);
        assert_eq!(m.axes().len(), 2);
        assert_eq!(m.axes()[1].station, 28);
        for (i, a) in m.axes().iter().enumerate() {
            assert_eq!(usize::from(m.sensors()[usize::from(a.sensor)].axis), i);
            assert_eq!(
                name_str(&a.name),
                name_str(&m.sensors()[usize::from(a.sensor)].name)
            );
        }
        // 16 bits over ±1 mm.
        assert_eq!(m.sensors()[0].metres_per_code, 2e-3 / 65536.0);
        assert_eq!(m.rig_name(), "rk4");
        // The control current the daemon accepts: 3 A amplifier range less the 0.5 A bias.
        assert_eq!(m.axes()[0].current_limit_a, 2.5);
        assert_eq!(m.id, m.compute_id());
    }

    #[test]
    fn the_two_amb_rig_has_six_sensors_and_four_axes() {
        let rig = Rig::builtin_two_amb().expect("rig");
        let m = manifest(&rig);
        let names: Vec<&str> = m.sensors().iter().map(|c| name_str(&c.name)).collect();
        assert_eq!(
            names,
            ["amb1_x", "amb1_y", "amb2_x", "amb2_y", "disk_x", "disk_y"]
        );
        let axes: Vec<(&str, u16, u8, u8)> = m
            .axes()
            .iter()
            .map(|a| (name_str(&a.name), a.station, a.bearing, a.sensor))
            .collect();
        assert_eq!(
            axes,
            [
                ("amb1_x", 2, 0, 0),
                ("amb1_y", 2, 0, 1),
                ("amb2_x", 28, 1, 2),
                ("amb2_y", 28, 1, 3)
            ]
        );
        assert_eq!(m.sensors()[4].axis, NO_INDEX);
        assert_eq!(m.sensors()[3].axis, 3);
        assert_eq!(m.rig_name(), "rk4-two-amb");
    }

    #[test]
    fn a_long_or_odd_rig_name_still_gives_a_manifest() {
        assert_eq!(
            name_str(&name_or_truncated("ä".repeat(20).as_str())).len(),
            24
        );
        assert_eq!(name_str(&name_or_truncated("a\0b")), "a_b");
        assert_eq!(name_str(&name_or_truncated("")), "?".repeat(24));
    }
}
