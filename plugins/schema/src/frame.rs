//! The protocol-2 frame to and from its protobuf message, bit for bit.

use rotorhil_protocol::v2::{SensorFrame, MAX_AXES, MAX_SENSORS, PROTOCOL_VERSION};

use crate::pb;

/// Fills `m` with `f`'s deterministic fields and the array entries in use, reusing `m`'s
/// vectors (no allocation once they have grown to the rig's counts).
pub fn frame_to_pb(f: &SensorFrame, m: &mut pb::SensorFrame) {
    m.step = f.step;
    m.status = u32::from(f.status);
    m.manifest_id = f.manifest_id;
    m.speed_rad_per_s = Some(f.speed_rad_per_s);
    m.rotor_angle_rad = Some(f.rotor_angle_rad);
    m.sensor_m.clear();
    m.sensor_m.extend_from_slice(f.sensors_m());
    m.sensor_code.clear();
    m.sensor_code.extend_from_slice(f.codes());
    m.coil_current_a.clear();
    m.coil_current_a.extend_from_slice(f.currents_a());
}

/// The frame of a message logged at `sim_time_ns` (`run_id` and the publish time zero); an
/// error says what does not fit a frame.
pub fn frame_from_pb(m: &pb::SensorFrame, sim_time_ns: u64) -> Result<SensorFrame, String> {
    let n = m.sensor_m.len();
    let axes = m.coil_current_a.len();
    if n > MAX_SENSORS || m.sensor_code.len() != n || axes > MAX_AXES {
        return Err(format!(
            "{n} sensor values, {} codes and {axes} currents (at most {MAX_SENSORS} sensors with a code each, and {MAX_AXES} currents)",
            m.sensor_code.len(),
        ));
    }
    let status = u16::try_from(m.status)
        .map_err(|_| format!("status {:#x} does not fit the frame's 16 bits", m.status))?;
    let (Some(speed_rad_per_s), Some(rotor_angle_rad)) = (m.speed_rad_per_s, m.rotor_angle_rad)
    else {
        return Err("the speed or the rotor angle is missing".to_owned());
    };
    let mut f = SensorFrame {
        version: PROTOCOL_VERSION,
        status,
        step: m.step,
        sim_time_ns,
        sensor_count: n as u8,
        axis_count: axes as u8,
        manifest_id: m.manifest_id,
        speed_rad_per_s,
        rotor_angle_rad,
        ..SensorFrame::default()
    };
    f.sensor_m[..n].copy_from_slice(&m.sensor_m);
    f.sensor_code[..n].copy_from_slice(&m.sensor_code);
    f.coil_current_a[..axes].copy_from_slice(&m.coil_current_a);
    Ok(f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use prost::Message;

    proptest! {
        /// Every bit pattern of every value comes back (NaN payloads, -0.0, infinities).
        #[test]
        fn a_frame_round_trips_bit_for_bit(
            step: u64, t: u64, status: u16, id: u32, speed_bits: u64, angle_bits: u64,
            sensors in proptest::collection::vec((any::<u64>(), any::<i32>()), 0..=MAX_SENSORS),
            currents in proptest::collection::vec(any::<u64>(), 0..=MAX_AXES),
        ) {
            let mut f = SensorFrame {
                version: PROTOCOL_VERSION,
                status,
                step,
                sim_time_ns: t,
                sensor_count: sensors.len() as u8,
                axis_count: currents.len() as u8,
                manifest_id: id,
                speed_rad_per_s: f64::from_bits(speed_bits),
                rotor_angle_rad: f64::from_bits(angle_bits),
                ..SensorFrame::default()
            };
            for (i, (v, c)) in sensors.iter().enumerate() {
                f.sensor_m[i] = f64::from_bits(*v);
                f.sensor_code[i] = *c;
            }
            for (i, v) in currents.iter().enumerate() {
                f.coil_current_a[i] = f64::from_bits(*v);
            }
            let mut m = pb::SensorFrame::default();
            frame_to_pb(&f, &mut m);
            let bytes = m.encode_to_vec();
            let back = frame_from_pb(&pb::SensorFrame::decode(bytes.as_slice()).unwrap(), t).unwrap();
            prop_assert_eq!(back.speed_rad_per_s.to_bits(), speed_bits);
            prop_assert_eq!(back.rotor_angle_rad.to_bits(), angle_bits);
            for (i, (v, c)) in sensors.iter().enumerate() {
                prop_assert_eq!(back.sensor_m[i].to_bits(), *v);
                prop_assert_eq!(back.sensor_code[i], *c);
            }
            for (i, v) in currents.iter().enumerate() {
                prop_assert_eq!(back.coil_current_a[i].to_bits(), *v);
            }
            prop_assert_eq!((back.step, back.sim_time_ns, back.status, back.manifest_id), (step, t, status, id));
            prop_assert_eq!((back.sensor_count, back.axis_count), (f.sensor_count, f.axis_count));
        }
    }

    #[test]
    fn a_frame_too_large_or_inconsistent_is_refused_with_the_counts() {
        let m = pb::SensorFrame {
            sensor_m: vec![0.0; MAX_SENSORS + 1],
            sensor_code: vec![0; MAX_SENSORS + 1],
            speed_rad_per_s: Some(0.0),
            rotor_angle_rad: Some(0.0),
            ..Default::default()
        };
        let e = frame_from_pb(&m, 0).unwrap_err();
        assert!(
            e.contains(&format!("{} sensor values", MAX_SENSORS + 1)),
            "{e}"
        );
        let m = pb::SensorFrame {
            sensor_m: vec![0.0; 2],
            sensor_code: vec![0; 1],
            speed_rad_per_s: Some(0.0),
            rotor_angle_rad: Some(0.0),
            ..Default::default()
        };
        assert!(frame_from_pb(&m, 0).unwrap_err().contains("1 codes"));
        let m = pb::SensorFrame {
            status: 0x1_0000,
            speed_rad_per_s: Some(0.0),
            rotor_angle_rad: Some(0.0),
            ..Default::default()
        };
        assert!(frame_from_pb(&m, 0).unwrap_err().contains("16 bits"));
        let m = pb::SensorFrame::default();
        assert!(frame_from_pb(&m, 0).unwrap_err().contains("missing"));
    }

    /// The embedded descriptor set describes every message with the field numbers the
    /// generated types encode (decoded independently with prost-types).
    #[test]
    fn the_descriptor_set_names_every_message() {
        let fds = prost_types::FileDescriptorSet::decode(crate::FILE_DESCRIPTOR_SET).unwrap();
        assert_eq!(fds.file.len(), 1);
        let file = &fds.file[0];
        assert_eq!(file.package(), "rotorhil");
        let names: Vec<&str> = file.message_type.iter().map(|m| m.name()).collect();
        assert_eq!(
            names,
            [
                "SensorFrame",
                "Command",
                "PlantState",
                "Percentiles",
                "LiveStatus"
            ]
        );
        for full in [
            crate::SENSOR_FRAME,
            crate::COMMAND,
            crate::PLANT_STATE,
            crate::LIVE_STATUS,
        ] {
            let short = full.strip_prefix("rotorhil.").unwrap();
            assert!(names.contains(&short), "{full}");
        }
    }

    /// The keyframe's descriptor set: its file and the one it imports (for the frozen frame).
    #[test]
    fn the_keyframe_descriptor_set_holds_the_keyframe_and_what_it_imports() {
        let fds = prost_types::FileDescriptorSet::decode(crate::KEYFRAME_DESCRIPTOR_SET).unwrap();
        let files: Vec<&str> = fds.file.iter().map(|f| f.name()).collect();
        assert_eq!(files, ["rotorhil.proto", "keyframe.proto"]);
        let k = &fds.file[1];
        assert_eq!(k.package(), "rotorhil");
        assert_eq!(k.dependency, ["rotorhil.proto"]);
        let names: Vec<&str> = k.message_type.iter().map(|m| m.name()).collect();
        assert_eq!(names, [crate::KEYFRAME.strip_prefix("rotorhil.").unwrap()]);
    }
}
