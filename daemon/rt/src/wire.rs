//! The loop's one frame: the protocol-2 [`v2::SensorFrame`] made from the plant's readings
//! ([`frame_v2`]), the version-1 frame the transports still send ([`sensor_frame_v1`]), and the
//! plant's two-current command from per-axis currents ([`plant_command`]). Each conversion is
//! here once, so the channel order of the RK-4 rig (see `rotorhil_plant::manifest`) is written
//! down in one file.

use rotorhil_plant::plant::{Command, SensorReadings};
use rotorhil_protocol::{v2, SensorFrame, PROTOCOL_VERSION, STATUS_AMB_ENABLED, STATUS_IN_CONTACT};

/// The version-1 frame of a v2 frame (the transports speak version 1 on the wire until they
/// move to version 2): channels 0–3 are `amb_x, amb_y, disk_x, disk_y` and axes 0–1 are x and
/// y, the RK-4 order of [`frame_v2`]; `status`, `run_id` and the publish time are copied, and a
/// transport adds its own bits.
pub fn sensor_frame_v1(f: &v2::SensorFrame) -> SensorFrame {
    SensorFrame {
        version: PROTOCOL_VERSION,
        status: f.status,
        run_id: f.run_id,
        step: f.step,
        sim_time_ns: f.sim_time_ns,
        publish_monotonic_ns: f.publish_monotonic_ns,
        amb_x_m: f.sensor_m[0],
        amb_y_m: f.sensor_m[1],
        disk_x_m: f.sensor_m[2],
        disk_y_m: f.sensor_m[3],
        amb_x_code: f.sensor_code[0],
        amb_y_code: f.sensor_code[1],
        disk_x_code: f.sensor_code[2],
        disk_y_code: f.sensor_code[3],
        coil_current_x_a: f.coil_current_a[0],
        coil_current_y_a: f.coil_current_a[1],
        speed_rad_per_s: f.speed_rad_per_s,
        rotor_angle_rad: f.rotor_angle_rad,
    }
}

/// The plant's command from per-axis control currents in manifest axis order (A): axis 0 is
/// the AMB's x, axis 1 its y (the order [`frame_v2`] reports the currents in); missing axes
/// are 0.
pub fn plant_command(currents_a: &[f64]) -> Command {
    Command {
        current_x_a: currents_a.first().copied().unwrap_or(0.0),
        current_y_a: currents_a.get(1).copied().unwrap_or(0.0),
    }
}

/// The protocol-2 frame of `r` in the channel order of `manifest` (see
/// `rotorhil_plant::manifest`), with `extra_status` bits and the publish time; `run_id` is left
/// 0 for the transport to set.
pub fn frame_v2(
    r: &SensorReadings,
    manifest: &v2::Manifest,
    extra_status: u16,
    publish_monotonic_ns: u64,
) -> v2::SensorFrame {
    let mut status = extra_status;
    if r.amb_enabled {
        status |= STATUS_AMB_ENABLED;
    }
    if r.in_contact {
        status |= STATUS_IN_CONTACT;
    }
    let samples = [r.amb_x, r.amb_y, r.disk_x, r.disk_y];
    let mut f = v2::SensorFrame {
        status,
        step: r.step,
        sim_time_ns: r.time_ns,
        publish_monotonic_ns,
        sensor_count: manifest.sensor_count.min(samples.len() as u8),
        axis_count: manifest.axis_count.min(2),
        manifest_id: manifest.id,
        speed_rad_per_s: r.speed_rad_per_s,
        rotor_angle_rad: r.rotor_angle_rad,
        ..v2::SensorFrame::default()
    };
    for (i, s) in samples.iter().enumerate() {
        f.sensor_m[i] = s.value_m;
        f.sensor_code[i] = s.code;
    }
    f.coil_current_a[0] = r.coil_current_x_a;
    f.coil_current_a[1] = r.coil_current_y_a;
    f
}

/// Whether two frames carry the same deterministic content bit for bit (`==` would call
/// `-0.0` and `0.0` equal and NaN unequal): everything but `run_id` and the publish time, and
/// only the array entries in use.
pub fn same_bits(a: &v2::SensorFrame, b: &v2::SensorFrame) -> bool {
    (a.version, a.status, a.step, a.sim_time_ns) == (b.version, b.status, b.step, b.sim_time_ns)
        && (a.sensor_count, a.axis_count, a.manifest_id)
            == (b.sensor_count, b.axis_count, b.manifest_id)
        && a.speed_rad_per_s.to_bits() == b.speed_rad_per_s.to_bits()
        && a.rotor_angle_rad.to_bits() == b.rotor_angle_rad.to_bits()
        && a.codes() == b.codes()
        && f64_bits_eq(a.sensors_m(), b.sensors_m())
        && f64_bits_eq(a.currents_a(), b.currents_a())
}

fn f64_bits_eq(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The plant's command of a protocol-2 command frame ([`plant_command`] of its currents). The
/// transports check `axis_count` against the manifest before they call this.
pub fn command_v2(c: &v2::CommandFrame) -> Command {
    plant_command(&c.current_a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_plant::plant::Sample;

    #[test]
    fn the_v2_frame_holds_the_readings_in_manifest_order() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let m = rotorhil_plant::manifest::manifest(&rig);
        let s = |code: i32| Sample {
            code,
            value_m: f64::from(code) * 1e-8,
        };
        let r = SensorReadings {
            step: 7,
            time_ns: 350_000,
            amb_x: s(1),
            amb_y: s(2),
            disk_x: s(3),
            disk_y: s(4),
            coil_current_x_a: 0.5,
            coil_current_y_a: -0.25,
            speed_rad_per_s: 100.0,
            rotor_angle_rad: 1.0,
            in_contact: true,
            amb_enabled: true,
        };
        let f = frame_v2(&r, &m, 0, 9);
        assert_eq!(f.codes(), &[1, 2, 3, 4]);
        assert_eq!(f.sensors_m()[3], 4e-8);
        assert_eq!(f.currents_a(), &[0.5, -0.25]);
        assert_eq!(f.manifest_id, m.id);
        assert_eq!(f.status, STATUS_AMB_ENABLED | STATUS_IN_CONTACT);
        assert_eq!(
            (f.step, f.sim_time_ns, f.publish_monotonic_ns),
            (7, 350_000, 9)
        );
        for (i, c) in m.sensors().iter().enumerate() {
            let expected = [r.amb_x, r.amb_y, r.disk_x, r.disk_y][i];
            assert_eq!(
                f.sensor_code[i],
                expected.code,
                "{}",
                rotorhil_protocol::v2::name_str(&c.name)
            );
        }
    }
}
