//! The protocol-2 manifest of a rig: what each channel of its frames is.
//!
//! Channel order is the frame's order: sensors `amb_x, amb_y, disk_x, disk_y`, current axes
//! `amb_x, amb_y` (the AMB's two radial axes, each with the AMB sensor channel of its
//! direction as its position sensor).

use rotorhil_protocol::v2::{
    name_field, AxisChannel, Manifest, SensorChannel, KIND_RADIAL, NAME_LEN, NO_INDEX,
};

use crate::rig::{Rig, Sensor};

/// The manifest of `rig`'s frames, with its id set.
pub fn manifest(rig: &Rig) -> Manifest {
    let spec = &rig.spec;
    let half_pi = std::f64::consts::FRAC_PI_2;
    let mut m = Manifest {
        sensor_count: 4,
        axis_count: 2,
        step_ns: spec.rig.time_step_ns,
        rig_name: name_or_truncated(&spec.rig.name),
        ..Manifest::default()
    };
    let sensors: [(&str, &Sensor, f64, u8); 4] = [
        ("amb_x", &spec.sensors.amb, 0.0, 0),
        ("amb_y", &spec.sensors.amb, half_pi, 1),
        ("disk_x", &spec.sensors.disk, 0.0, NO_INDEX),
        ("disk_y", &spec.sensors.disk, half_pi, NO_INDEX),
    ];
    for (slot, (name, s, angle_rad, axis)) in m.sensors.iter_mut().zip(sensors) {
        *slot = SensorChannel {
            name: name_or_truncated(name),
            station: s.station as u16,
            kind: KIND_RADIAL,
            adc_bits: s.adc_bits as u8,
            axis,
            angle_rad,
            metres_per_code: 2.0 * s.adc_range_m / (1u64 << s.adc_bits.min(63)) as f64,
            range_m: s.adc_range_m,
            ..SensorChannel::default()
        };
    }
    for (i, (name, angle_rad)) in [("amb_x", 0.0), ("amb_y", half_pi)].into_iter().enumerate() {
        m.axes[i] = AxisChannel {
            name: name_or_truncated(name),
            station: spec.amb.force_station as u16,
            kind: KIND_RADIAL,
            bearing: 0,
            sensor: i as u8,
            angle_rad,
            // What the daemon's command check accepts: the amplifier's range less the bias.
            current_limit_a: spec.amplifier.current_limit_a - spec.amb.bias_current_a,
            ..AxisChannel::default()
        };
    }
    m.with_id()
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
    fn a_long_or_odd_rig_name_still_gives_a_manifest() {
        assert_eq!(
            name_str(&name_or_truncated("ä".repeat(20).as_str())).len(),
            24
        );
        assert_eq!(name_str(&name_or_truncated("a\0b")), "a_b");
        assert_eq!(name_str(&name_or_truncated("")), "?".repeat(24));
    }
}
