//! The loop's one frame is the protocol-2 [`v2::SensorFrame`] the plant fills itself
//! (`Plant::sense_into`, in the rig's manifest order); every transport speaks protocol 2.
//! Here: the plant's command from per-axis currents ([`plant_command`], [`command_v2`]), and
//! the bit-exact frame comparison of replay ([`same_bits`]).

use rotorhil_plant::plant::Command;
use rotorhil_protocol::v2;
#[cfg(test)]
use rotorhil_protocol::STATUS_AMB_ENABLED;

/// The plant's command from per-axis control currents in manifest axis order (A): the order
/// the plant's frame reports the coil currents in; missing axes are 0.
pub fn plant_command(currents_a: &[f64]) -> Command {
    Command::from_currents(currents_a)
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
    Command::from_currents(&c.current_a)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_plant::plant::Plant;
    use rotorhil_plant::rig::Rig;

    #[test]
    fn the_plant_frame_is_in_manifest_order_with_the_manifest_id_and_counts() {
        for rig in [Rig::builtin(), Rig::builtin_two_amb()] {
            let mut rig = rig.expect("rig");
            for s in rig.spec.sensor.iter_mut() {
                (s.noise_rms_m, s.offset_m, s.gain) = (0.0, 0.0, 1.0);
            }
            let m = rotorhil_plant::manifest::manifest(&rig);
            let plant = Plant::new(&rig, false).expect("plant");
            let mut state = plant.initial_state(0.0);
            state.x[0] = 1e-5;
            let f = plant.sense(&mut state);
            assert_eq!(f.manifest_id, m.id);
            assert_eq!(
                (f.sensor_count, f.axis_count),
                (m.sensor_count, m.axis_count)
            );
            assert_eq!(f.status, STATUS_AMB_ENABLED);
            let truth = plant.displacements(&state);
            for (i, c) in m.sensors().iter().enumerate() {
                // Noise-free sensors of unit gain and no offset: the reading is the true
                // displacement to within one ADC step.
                let lsb = c.metres_per_code;
                assert!(
                    (f.sensor_m[i] - truth[i]).abs() <= lsb + 1e-12,
                    "{}: {} vs {}",
                    rotorhil_protocol::v2::name_str(&c.name),
                    f.sensor_m[i],
                    truth[i]
                );
            }
        }
    }

    #[test]
    fn a_command_frame_gives_the_plant_command_of_its_axes() {
        let mut c = v2::CommandFrame::default();
        c.current_a[..4].copy_from_slice(&[0.5, -0.25, 1.0, -1.0]);
        let p = command_v2(&c);
        assert_eq!(&p.current_a[..4], &[0.5, -0.25, 1.0, -1.0]);
        assert_eq!(plant_command(&[0.1]).current_a[1], 0.0);
    }
}
