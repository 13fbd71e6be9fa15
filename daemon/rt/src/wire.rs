//! A sensor frame of the wire protocol from the loop's readings, for every transport.

use rotorhil_plant::plant::{Command, SensorReadings};
use rotorhil_protocol::{v2, SensorFrame, PROTOCOL_VERSION, STATUS_AMB_ENABLED, STATUS_IN_CONTACT};

/// The frame of `r`, with `extra_status` bits (e.g. `STATUS_FINAL`) and the publish time.
pub fn sensor_frame(
    r: &SensorReadings,
    extra_status: u16,
    publish_monotonic_ns: u64,
) -> SensorFrame {
    let mut status = extra_status;
    if r.amb_enabled {
        status |= STATUS_AMB_ENABLED;
    }
    if r.in_contact {
        status |= STATUS_IN_CONTACT;
    }
    SensorFrame {
        version: PROTOCOL_VERSION,
        status,
        run_id: 0,
        step: r.step,
        sim_time_ns: r.time_ns,
        publish_monotonic_ns,
        amb_x_m: r.amb_x.value_m,
        amb_y_m: r.amb_y.value_m,
        disk_x_m: r.disk_x.value_m,
        disk_y_m: r.disk_y.value_m,
        amb_x_code: r.amb_x.code,
        amb_y_code: r.amb_y.code,
        disk_x_code: r.disk_x.code,
        disk_y_code: r.disk_y.code,
        coil_current_x_a: r.coil_current_x_a,
        coil_current_y_a: r.coil_current_y_a,
        speed_rad_per_s: r.speed_rad_per_s,
        rotor_angle_rad: r.rotor_angle_rad,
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

/// The plant's command of a protocol-2 command frame: its first two axes (`amb_x`, `amb_y` of
/// the manifest), the axes the plant models today. The transports check `axis_count` against
/// the manifest before they call this.
pub fn command_v2(c: &v2::CommandFrame) -> Command {
    Command {
        current_x_a: c.current_a[0],
        current_y_a: c.current_a[1],
    }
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
