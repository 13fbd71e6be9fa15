//! `config/rotorhil.dbc` against the codec, signal by signal: every signal the DBC describes
//! decodes, by the DBC's own start bit, size, sign, type and factor, to the value the codec
//! encoded, and every message the codec sends is in the DBC with its length.

use std::collections::BTreeMap;

use can_dbc::{ByteOrder, Dbc, MessageId, SignalExtendedValueType, ValueType};
use rotorhil_protocol::can::*;
use rotorhil_protocol::{
    CommandFrame, SensorFrame, PROTOCOL_VERSION, STATUS_AMB_ENABLED, STATUS_FINAL,
    STATUS_IN_CONTACT,
};

/// The converter step the DBC's classic factors assume (the built-in rig: ±1 mm, 16 bits).
const LSB_M: f64 = 2e-3 / 65536.0;

fn raw_bits(data: &[u8], start: u64, size: u64) -> u64 {
    let mut v = 0u64;
    for i in 0..size {
        let bit = start + i;
        let byte = data[(bit / 8) as usize];
        if byte >> (bit % 8) & 1 == 1 {
            v |= 1 << i;
        }
    }
    v
}

/// Decodes every signal of `id` from `data` as the DBC says.
fn decode_by_dbc(dbc: &Dbc, id: u16, data: &[u8]) -> BTreeMap<String, f64> {
    let message = dbc
        .messages
        .iter()
        .find(|m| m.id == MessageId::Standard(id))
        .unwrap_or_else(|| panic!("0x{id:x} not in the DBC"));
    assert_eq!(
        message.size as usize,
        data.len(),
        "{}: DBC length",
        message.name
    );
    message
        .signals
        .iter()
        .map(|s| {
            assert_eq!(s.byte_order, ByteOrder::LittleEndian, "{}", s.name);
            let raw = raw_bits(data, s.start_bit, s.size);
            let value = match dbc.extended_value_type_for_signal(message.id, &s.name) {
                Some(SignalExtendedValueType::IEEEdouble64bit) => f64::from_bits(raw),
                Some(SignalExtendedValueType::IEEEfloat32Bit) => {
                    f64::from(f32::from_bits(raw as u32))
                }
                _ => match s.value_type {
                    ValueType::Unsigned => raw as f64,
                    ValueType::Signed => {
                        let shift = 64 - s.size;
                        (((raw << shift) as i64) >> shift) as f64
                    }
                },
            };
            (s.name.clone(), value * s.factor + s.offset)
        })
        .collect()
}

fn check(dbc: &Dbc, payload: &CanPayload, expected: &[(&str, f64, f64)]) {
    let got = decode_by_dbc(dbc, payload.id, payload.bytes());
    let names: Vec<&str> = expected.iter().map(|e| e.0).collect();
    assert_eq!(
        got.keys().map(String::as_str).collect::<Vec<_>>(),
        {
            let mut n = names.clone();
            n.sort();
            n
        },
        "0x{:x}: signal set",
        payload.id
    );
    for &(name, value, tolerance) in expected {
        let g = got[name];
        assert!(
            (g - value).abs() <= tolerance,
            "0x{:x} {name}: DBC decodes {g}, codec encoded {value}",
            payload.id
        );
    }
}

#[test]
fn the_dbc_decodes_what_the_codec_encodes() {
    let text = include_str!("../../../config/rotorhil.dbc");
    let dbc = Dbc::try_from(text).expect("the DBC parses");
    let f = SensorFrame {
        version: PROTOCOL_VERSION,
        status: 3,
        step: 70_001,
        amb_x_m: 41.0 * LSB_M,
        amb_y_m: -115.0 * LSB_M,
        disk_x_m: 655.0 * LSB_M,
        disk_y_m: -13_107.0 * LSB_M,
        amb_x_code: 41,
        amb_y_code: -115,
        disk_x_code: 655,
        disk_y_code: -13_107,
        coil_current_x_a: 0.1234,
        coil_current_y_a: -1.0,
        speed_rad_per_s: 2000.0 * std::f64::consts::TAU / 60.0,
        ..SensorFrame::default()
    };
    let step16 = (f.step % 65_536) as f64;
    check(
        &dbc,
        &encode_sensor_fd(&f),
        &[
            ("step", f.step as f64, 0.0),
            ("status", 3.0, 0.0),
            ("version", f64::from(PROTOCOL_VERSION), 0.0),
            ("amb_x", f.amb_x_m, 0.0),
            ("amb_y", f.amb_y_m, 0.0),
            ("disk_x", f.disk_x_m, 0.0),
            ("disk_y", f.disk_y_m, 0.0),
            ("coil_current_x", f.coil_current_x_a, 0.0),
            ("coil_current_y", f.coil_current_y_a, 0.0),
            ("speed", f.speed_rad_per_s, 0.0),
        ],
    );
    let [amb, disk, coil] = encode_sensor_classic(&f);
    let q = 1e-15;
    check(
        &dbc,
        &amb,
        &[
            ("step", step16, 0.0),
            ("amb_x", f.amb_x_m, q),
            ("amb_y", f.amb_y_m, q),
            ("status", 3.0, 0.0),
            ("version", f64::from(PROTOCOL_VERSION), 0.0),
        ],
    );
    check(
        &dbc,
        &disk,
        &[
            ("step", step16, 0.0),
            ("disk_x", f.disk_x_m, q),
            ("disk_y", f.disk_y_m, q),
        ],
    );
    check(
        &dbc,
        &coil,
        &[
            ("step", step16, 0.0),
            ("coil_current_x", 0.1234, 1e-9),
            ("coil_current_y", -1.0, 1e-9),
            ("speed", 2000.0, 1e-9),
        ],
    );
    let samples: Vec<PackedSample> = (0..MAX_PACKED_SAMPLES as i16)
        .map(|i| PackedSample {
            amb_x_code: 41 + i,
            amb_y_code: -115 - i,
            disk_x_code: 655 * i,
            disk_y_code: -13_107 + i,
        })
        .collect();
    let mut expected: Vec<(String, f64, f64)> = vec![
        ("step".into(), f.step as f64, 0.0),
        ("status".into(), 3.0, 0.0),
        ("version".into(), f64::from(PROTOCOL_VERSION), 0.0),
        ("count".into(), MAX_PACKED_SAMPLES as f64, 0.0),
    ];
    for (i, s) in samples.iter().enumerate() {
        for (name, code) in [
            ("amb_x", s.amb_x_code),
            ("amb_y", s.amb_y_code),
            ("disk_x", s.disk_x_code),
            ("disk_y", s.disk_y_code),
        ] {
            expected.push((format!("s{i}_{name}"), f64::from(code) * LSB_M, q));
        }
    }
    let expected: Vec<(&str, f64, f64)> = expected
        .iter()
        .map(|(n, v, t)| (n.as_str(), *v, *t))
        .collect();
    check(&dbc, &encode_sensor_packed(f.step, 3, &samples), &expected);
    let c = CommandFrame::new(70_001, 0.5678, -0.25, 0);
    check(
        &dbc,
        &encode_command_fd(&c),
        &[
            ("answers_step", 70_001.0, 0.0),
            ("version", f64::from(PROTOCOL_VERSION), 0.0),
            ("current_x", 0.5678, 0.0),
            ("current_y", -0.25, 0.0),
        ],
    );
    check(
        &dbc,
        &encode_command_classic(&c),
        &[
            ("answers_step", step16, 0.0),
            ("current_x", 0.5678, 1e-9),
            ("current_y", -0.25, 1e-9),
            ("version", f64::from(PROTOCOL_VERSION), 0.0),
        ],
    );
    let hello = Hello {
        layout: HELLO_LAYOUT_PACKED,
        stride_steps: 4,
        run_id: 0x8765_4321,
    };
    check(
        &dbc,
        &encode_hello(&hello),
        &[
            ("version", f64::from(PROTOCOL_VERSION), 0.0),
            ("layout", 2.0, 0.0),
            ("stride_steps", 4.0, 0.0),
            ("run_id", f64::from(0x8765_4321u32), 0.0),
        ],
    );
    check(
        &dbc,
        &encode_hello_reply(0x8765_4321),
        &[
            ("version", f64::from(PROTOCOL_VERSION), 0.0),
            ("run_id", f64::from(0x8765_4321u32), 0.0),
        ],
    );
    // The FINAL packed frame: count 0, every sample slot zero.
    let final_frame = encode_sensor_packed(f.step, STATUS_FINAL, &[]);
    let got = decode_by_dbc(&dbc, final_frame.id, final_frame.bytes());
    assert_eq!(got["count"], 0.0);
    assert!(got
        .iter()
        .filter(|(k, _)| k.starts_with('s') && k.as_bytes()[1].is_ascii_digit())
        .all(|(_, v)| *v == 0.0));
    // Nothing in the DBC that the codec does not send.
    let ids: Vec<u16> = dbc.messages.iter().map(|m| m.id.raw() as u16).collect();
    assert_eq!(
        ids,
        vec![
            ID_SENSOR_FD,
            ID_SENSOR_PACKED_FD,
            ID_COMMAND_FD,
            ID_SENSOR_AMB,
            ID_SENSOR_DISK,
            ID_SENSOR_COIL,
            ID_HELLO,
            ID_HELLO_REPLY,
            ID_COMMAND
        ]
    );
}

/// cantools and other tools read a frame as CAN FD only by the `VFrameFormat` attribute; the
/// version value table and the status bits are in the file, with the version the codec sends.
#[test]
fn the_dbc_marks_the_fd_frames_and_names_the_version_and_status_bits() {
    let text = include_str!("../../../config/rotorhil.dbc");
    for id in [ID_SENSOR_FD, ID_SENSOR_PACKED_FD, ID_COMMAND_FD] {
        let line = format!("BA_ \"VFrameFormat\" BO_ {id} 14;");
        assert!(text.contains(&line), "missing {line}");
        let brs = format!("BA_ \"CANFD_BRS\" BO_ {id} 1;");
        assert!(text.contains(&brs), "missing {brs}");
    }
    for id in [
        ID_SENSOR_AMB,
        ID_SENSOR_DISK,
        ID_SENSOR_COIL,
        ID_COMMAND,
        ID_HELLO,
        ID_HELLO_REPLY,
    ] {
        let line = format!("BA_ \"VFrameFormat\" BO_ {id} 0;");
        assert!(text.contains(&line), "missing {line}");
    }
    for id in [
        ID_SENSOR_FD,
        ID_SENSOR_PACKED_FD,
        ID_SENSOR_AMB,
        ID_COMMAND_FD,
        ID_COMMAND,
        ID_HELLO,
        ID_HELLO_REPLY,
    ] {
        let v = format!("VAL_ {id} version {PROTOCOL_VERSION} \"protocol {PROTOCOL_VERSION}\" ;");
        assert!(text.contains(&v), "missing {v}");
    }
    for id in [ID_SENSOR_FD, ID_SENSOR_PACKED_FD, ID_SENSOR_AMB] {
        let v = format!("VAL_ {id} status 0 \"AMB off\" 1 \"AMB on\"");
        assert!(text.contains(&v), "missing {v}");
        assert!(
            text.contains(&format!("CM_ SG_ {id} status \"Bits: 0 AMB enabled")),
            "status bits of {id}"
        );
    }
    assert_eq!(
        (STATUS_AMB_ENABLED, STATUS_IN_CONTACT, STATUS_FINAL),
        (1, 2, 4),
        "the bits the DBC names"
    );
    assert!(text.starts_with(&format!("VERSION \"rotorhil protocol {PROTOCOL_VERSION}\"")));
}
