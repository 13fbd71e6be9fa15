//! A sensor frame of the wire protocol from the loop's readings, for every transport.

use rotorhil_plant::plant::SensorReadings;
use rotorhil_protocol::{SensorFrame, PROTOCOL_VERSION, STATUS_AMB_ENABLED, STATUS_IN_CONTACT};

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
