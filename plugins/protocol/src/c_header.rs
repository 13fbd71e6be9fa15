//! The generator of `include/rotorhil_protocol.h`, the C view of [`crate::v2`], and the test
//! that fails when the checked-in header is not what it generates
//! (`ROTORHIL_BLESS=1 cargo test -p rotorhil-protocol c_header` rewrites it).
//!
//! Why a generator here and not cbindgen: the frames are five plain structs, and what C must
//! get right is their *layout*. Each field below is named by `offset_of!` on the Rust struct
//! (a field that does not exist does not compile), the generator checks that the fields tile
//! the struct with no gap and no overlap up to `size_of`, and the header carries a
//! `_Static_assert` of every offset and size, so the C compiler checks the same layout again
//! on the target. cbindgen reads the source text, not the compiled layout, and would add a
//! build dependency for five structs.

extern crate std;

use core::mem::{offset_of, size_of};
use std::format;
use std::string::String;
use std::vec::Vec;

use crate::v2::{self, AxisChannel, CommandFrame, Manifest, SensorChannel, SensorFrame};

/// One field of a C struct.
struct Field {
    name: &'static str,
    c_type: &'static str,
    /// Array length (1: a scalar).
    len: usize,
    /// Array length as the header spells it (a macro name), for arrays.
    len_name: &'static str,
    offset: usize,
    size: usize,
    doc: &'static str,
}

/// `size_of` the field `f` picks out of a `T`.
fn size_of_field<T, F>(_: fn(&T) -> &F) -> usize {
    size_of::<F>()
}

macro_rules! field {
    ($t:ty, $name:ident, $c_type:literal, $doc:literal) => {
        Field {
            name: stringify!($name),
            c_type: $c_type,
            len: 1,
            len_name: "",
            offset: offset_of!($t, $name),
            size: size_of_field(|s: &$t| &s.$name),
            doc: $doc,
        }
    };
    ($t:ty, $name:ident, $c_type:literal [$len:expr, $len_name:literal], $doc:literal) => {
        Field {
            name: stringify!($name),
            c_type: $c_type,
            len: $len,
            len_name: $len_name,
            offset: offset_of!($t, $name),
            size: size_of_field(|s: &$t| &s.$name),
            doc: $doc,
        }
    };
}

struct Struct {
    c_name: &'static str,
    size: usize,
    doc: &'static str,
    fields: Vec<Field>,
}

fn structs() -> Vec<Struct> {
    std::vec![
        Struct {
            c_name: "rotorhil_sensor_frame",
            size: size_of::<SensorFrame>(),
            doc: "Published by the daemon at every step k (sampled at sim_time_ns = k * step_ns).",
            fields: std::vec![
                field!(SensorFrame, version, "uint16_t", "ROTORHIL_PROTOCOL_VERSION"),
                field!(SensorFrame, status, "uint16_t", "ROTORHIL_STATUS_* bits"),
                field!(SensorFrame, run_id, "uint32_t", "random, nonzero, new at every daemon start (0: none); steps restart at 0 with a new run: reset on a change"),
                field!(SensorFrame, step, "uint64_t", "k"),
                field!(SensorFrame, sim_time_ns, "uint64_t", "k * step_ns"),
                field!(SensorFrame, publish_monotonic_ns, "uint64_t", "daemon CLOCK_MONOTONIC at publish"),
                field!(SensorFrame, sensor_count, "uint8_t", "entries of sensor_m / sensor_code in use (the manifest's)"),
                field!(SensorFrame, axis_count, "uint8_t", "entries of coil_current_a in use (the manifest's)"),
                field!(SensorFrame, reserved, "uint16_t", "zero"),
                field!(SensorFrame, manifest_id, "uint32_t", "id of the run's manifest: check it against the manifest read"),
                field!(SensorFrame, speed_rad_per_s, "double", "spin speed"),
                field!(SensorFrame, rotor_angle_rad, "double", "in [0, 2 pi)"),
                field!(SensorFrame, sensor_m, "double"[v2::MAX_SENSORS, "ROTORHIL_MAX_SENSORS"], "each sensor channel's displacement (m), manifest order"),
                field!(SensorFrame, sensor_code, "int32_t"[v2::MAX_SENSORS, "ROTORHIL_MAX_SENSORS"], "each sensor channel's raw converter code"),
                field!(SensorFrame, coil_current_a, "double"[v2::MAX_AXES, "ROTORHIL_MAX_AXES"], "control current each amplifier delivers (A), manifest axis order"),
            ],
        },
        Struct {
            c_name: "rotorhil_command_frame",
            size: size_of::<CommandFrame>(),
            doc: "Sent by a controller: the command answering sensor step answers_step.",
            fields: std::vec![
                field!(CommandFrame, version, "uint16_t", "ROTORHIL_PROTOCOL_VERSION"),
                field!(CommandFrame, axis_count, "uint8_t", "entries of current_a set: must equal the manifest's axis_count"),
                field!(CommandFrame, reserved, "uint8_t"[5, "5"], "zero"),
                field!(CommandFrame, answers_step, "uint64_t", "the sensor step this command answers"),
                field!(CommandFrame, send_monotonic_ns, "uint64_t", "controller CLOCK_MONOTONIC at send"),
                field!(CommandFrame, current_a, "double"[v2::MAX_AXES, "ROTORHIL_MAX_AXES"], "control current of each axis (A), manifest axis order; unused zero"),
            ],
        },
        Struct {
            c_name: "rotorhil_sensor_channel",
            size: size_of::<SensorChannel>(),
            doc: "One sensor channel of the manifest.",
            fields: std::vec![
                field!(SensorChannel, name, "char"[v2::NAME_LEN, "ROTORHIL_NAME_LEN"], "UTF-8, NUL-padded (no NUL at full length)"),
                field!(SensorChannel, station, "uint16_t", "rotor station measured at (1-based)"),
                field!(SensorChannel, kind, "uint8_t", "ROTORHIL_KIND_*"),
                field!(SensorChannel, adc_bits, "uint8_t", "converter resolution; 0: none"),
                field!(SensorChannel, axis, "uint8_t", "the axis (index into axes) it is the position sensor of, or ROTORHIL_NO_INDEX"),
                field!(SensorChannel, reserved, "uint8_t"[11, "11"], "zero"),
                field!(SensorChannel, angle_rad, "double", "direction, from x towards y"),
                field!(SensorChannel, metres_per_code, "double", "sensor_m = sensor_code * metres_per_code (0: no converter)"),
                field!(SensorChannel, range_m, "double", "converter full scale, +-"),
            ],
        },
        Struct {
            c_name: "rotorhil_axis_channel",
            size: size_of::<AxisChannel>(),
            doc: "One current axis of the manifest.",
            fields: std::vec![
                field!(AxisChannel, name, "char"[v2::NAME_LEN, "ROTORHIL_NAME_LEN"], "UTF-8, NUL-padded (no NUL at full length)"),
                field!(AxisChannel, station, "uint16_t", "rotor station its force acts at (1-based)"),
                field!(AxisChannel, kind, "uint8_t", "ROTORHIL_KIND_*"),
                field!(AxisChannel, bearing, "uint8_t", "its bearing among the rig's AMBs (0-based)"),
                field!(AxisChannel, sensor, "uint8_t", "its position sensor (index into sensors), or ROTORHIL_NO_INDEX"),
                field!(AxisChannel, reserved, "uint8_t"[3, "3"], "zero"),
                field!(AxisChannel, angle_rad, "double", "direction, from x towards y"),
                field!(AxisChannel, current_limit_a, "double", "largest control current magnitude the daemon accepts (A)"),
            ],
        },
        Struct {
            c_name: "rotorhil_manifest",
            size: size_of::<Manifest>(),
            doc: "What the channels of a run's frames are; published once per run before the first frame.",
            fields: std::vec![
                field!(Manifest, version, "uint16_t", "ROTORHIL_PROTOCOL_VERSION"),
                field!(Manifest, sensor_count, "uint8_t", "entries of sensors in use"),
                field!(Manifest, axis_count, "uint8_t", "entries of axes in use"),
                field!(Manifest, id, "uint32_t", "CRC-32 of the manifest with this field zero"),
                field!(Manifest, step_ns, "uint64_t", "the plant's fixed step"),
                field!(Manifest, rig_name, "char"[v2::NAME_LEN, "ROTORHIL_NAME_LEN"], "UTF-8, NUL-padded"),
                field!(Manifest, sensors, "rotorhil_sensor_channel"[v2::MAX_SENSORS, "ROTORHIL_MAX_SENSORS"], ""),
                field!(Manifest, axes, "rotorhil_axis_channel"[v2::MAX_AXES, "ROTORHIL_MAX_AXES"], ""),
            ],
        },
    ]
}

/// Fails unless the fields tile the struct: in order, no gap, no overlap, up to its size.
fn check_tiling(s: &Struct) -> Result<(), String> {
    let mut at = 0;
    for f in &s.fields {
        if f.offset != at {
            return Err(format!(
                "{}.{}: at offset {}, expected {at} (a gap, an overlap, or a field missing from the generator)",
                s.c_name, f.name, f.offset
            ));
        }
        at += f.size;
    }
    if at != s.size {
        return Err(format!(
            "{}: the fields end at {at}, the struct is {} bytes",
            s.c_name, s.size
        ));
    }
    Ok(())
}

/// The header text.
pub fn generate() -> Result<String, String> {
    let mut h = String::new();
    h.push_str(
        "/* rotorhil wire protocol, version 2: the frames and the manifest of\n \
* plugins/protocol/src/v2.rs, byte for byte. GENERATED by plugins/protocol/src/c_header.rs:\n \
* do not edit; `ROTORHIL_BLESS=1 cargo test -p rotorhil-protocol c_header` rewrites it, and\n \
* that test fails while this file differs. Every offset and size is also a _Static_assert.\n \
* Units are SI (m, A, rad/s, rad, ns); currents are AMB control currents I_c. */\n\
#ifndef ROTORHIL_PROTOCOL_H\n#define ROTORHIL_PROTOCOL_H\n\n#include <stddef.h>\n#include <stdint.h>\n\n",
    );
    let defines: [(&str, u64, &str); 11] = [
        (
            "ROTORHIL_PROTOCOL_VERSION",
            u64::from(v2::PROTOCOL_VERSION),
            "",
        ),
        (
            "ROTORHIL_MAX_SENSORS",
            v2::MAX_SENSORS as u64,
            "sensor channels a frame can carry",
        ),
        (
            "ROTORHIL_MAX_AXES",
            v2::MAX_AXES as u64,
            "current axes a frame can carry",
        ),
        (
            "ROTORHIL_NAME_LEN",
            v2::NAME_LEN as u64,
            "bytes of a channel or rig name",
        ),
        (
            "ROTORHIL_NO_INDEX",
            u64::from(v2::NO_INDEX),
            "no sensor / axis link",
        ),
        (
            "ROTORHIL_KIND_RADIAL",
            u64::from(v2::KIND_RADIAL),
            "radial, at angle_rad from x towards y",
        ),
        (
            "ROTORHIL_KIND_AXIAL",
            u64::from(v2::KIND_AXIAL),
            "along the rotor axis (reserved)",
        ),
        (
            "ROTORHIL_STATUS_AMB_ENABLED",
            u64::from(crate::STATUS_AMB_ENABLED),
            "",
        ),
        (
            "ROTORHIL_STATUS_IN_CONTACT",
            u64::from(crate::STATUS_IN_CONTACT),
            "",
        ),
        (
            "ROTORHIL_STATUS_FINAL",
            u64::from(crate::STATUS_FINAL),
            "the run's last frame: not a sample, do not answer it",
        ),
        (
            "ROTORHIL_STATUS_LOCKSTEP",
            u64::from(crate::STATUS_LOCKSTEP),
            "the daemon waits: answer every frame in order; else (real time) skip to the newest",
        ),
    ];
    for (name, value, doc) in defines {
        if doc.is_empty() {
            h.push_str(&format!("#define {name} {value}\n"));
        } else {
            h.push_str(&format!("#define {name} {value} /* {doc} */\n"));
        }
    }
    for s in structs() {
        check_tiling(&s)?;
        h.push_str(&format!(
            "\n/* {} ({} bytes) */\ntypedef struct {} {{\n",
            s.doc, s.size, s.c_name
        ));
        for f in &s.fields {
            let decl = if f.len == 1 {
                format!("    {} {};", f.c_type, f.name)
            } else {
                format!("    {} {}[{}];", f.c_type, f.name, f.len_name)
            };
            if f.doc.is_empty() {
                h.push_str(&format!("{decl}\n"));
            } else {
                h.push_str(&format!("{decl:<44} /* {} */\n", f.doc));
            }
        }
        h.push_str(&format!("}} {};\n", s.c_name));
        h.push_str(&format!(
            "_Static_assert(sizeof({0}) == {1}, \"{0} size\");\n",
            s.c_name, s.size
        ));
        for f in &s.fields {
            h.push_str(&format!(
                "_Static_assert(offsetof({0}, {1}) == {2}, \"{0}.{1}\");\n",
                s.c_name, f.name, f.offset
            ));
        }
    }
    h.push_str("\n#endif\n");
    Ok(h)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checked_in_c_header_is_the_generated_one() {
        let generated = generate().expect("the fields tile every struct");
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/include/rotorhil_protocol.h");
        if std::env::var_os("ROTORHIL_BLESS").is_some() {
            std::fs::write(path, &generated).expect("write the header");
        }
        let checked_in = std::fs::read_to_string(path).expect("read the header");
        assert!(
            checked_in == generated,
            "{path} is not what plugins/protocol/src/c_header.rs generates: run ROTORHIL_BLESS=1 cargo test -p rotorhil-protocol c_header"
        );
    }

    #[test]
    fn a_field_left_out_is_caught() {
        let mut s = structs().remove(1);
        s.fields.remove(3);
        let e = check_tiling(&s).expect_err("a gap");
        assert!(e.contains("send_monotonic_ns"), "{e}");
    }
}
