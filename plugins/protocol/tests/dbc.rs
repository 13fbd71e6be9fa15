//! The generated DBC against the codec, signal by signal, for rigs of 4 sensors / 2 axes (the
//! built-in rig's counts), 6 / 4 (the two-AMB rig's) and 16 / 8 (a full frame): every signal
//! the DBC describes decodes, by the DBC's own start bit, size, sign, type and factor, to the
//! value the codec encoded (named by the manifest's channel names), and the DBC holds exactly
//! the messages the codec sends, with their lengths.

use std::collections::{BTreeMap, BTreeSet};

use can_dbc::{ByteOrder, Dbc, MessageId, SignalExtendedValueType, ValueType};
use rotorhil_protocol::can::*;
use rotorhil_protocol::v2::{self, name_field, name_str, Manifest};
use rotorhil_protocol::STATUS_FINAL;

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

/// Decodes every signal of the payload's message as the DBC says.
fn decode_by_dbc(dbc: &Dbc, p: &CanPayload) -> BTreeMap<String, f64> {
    let message = dbc
        .messages
        .iter()
        .find(|m| m.id == MessageId::Standard(p.id))
        .unwrap_or_else(|| panic!("0x{:x} not in the DBC", p.id));
    assert_eq!(message.size as usize, p.len, "{}: DBC length", message.name);
    message
        .signals
        .iter()
        .map(|s| {
            assert_eq!(s.byte_order, ByteOrder::LittleEndian, "{}", s.name);
            let raw = raw_bits(p.bytes(), s.start_bit, s.size);
            let value = match dbc.extended_value_type_for_signal(message.id, &s.name) {
                Some(SignalExtendedValueType::IEEEdouble64bit) => f64::from_bits(raw),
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

/// A rig of `n` sensors (16 bits over ±1 mm) and `m` axes with distinct names.
fn manifest(n: usize, m: usize) -> Manifest {
    let mut man = Manifest {
        sensor_count: n as u8,
        axis_count: m as u8,
        step_ns: 50_000,
        rig_name: name_field("test").expect("name"),
        ..Manifest::default()
    };
    for (i, s) in man.sensors[..n].iter_mut().enumerate() {
        s.name = name_field(&format!("probe{i}_{}", ["x", "y"][i % 2])).expect("name");
        s.metres_per_code = 2e-3 / 65536.0;
        s.range_m = 1e-3;
        s.adc_bits = 16;
    }
    for (i, a) in man.axes[..m].iter_mut().enumerate() {
        a.name = name_field(&format!("amb{}_{}", i / 2, ["x", "y"][i % 2])).expect("name");
        a.current_limit_a = 2.5;
    }
    man.with_id()
}

fn frame(m: &Manifest, step: u64) -> v2::SensorFrame {
    let mut f = v2::SensorFrame {
        status: 3,
        step,
        sensor_count: m.sensor_count,
        axis_count: m.axis_count,
        manifest_id: m.id,
        speed_rad_per_s: 2000.0 * std::f64::consts::TAU / 60.0,
        ..v2::SensorFrame::default()
    };
    for i in 0..usize::from(m.sensor_count) {
        let code = 41 + 977 * i as i32 - if i % 2 == 1 { 20_000 } else { 0 };
        f.sensor_code[i] = code;
        f.sensor_m[i] = f64::from(code) * m.sensors[i].metres_per_code;
    }
    for a in 0..usize::from(m.axis_count) {
        f.coil_current_a[a] = 0.1234 * (a as f64 + 1.0) - 0.5;
    }
    f
}

/// The union of the decoded signals of `payloads`, with the header signals (equal in every
/// frame of a step) checked and left out.
fn union(dbc: &Dbc, payloads: &[CanPayload], header: &[(&str, f64)]) -> BTreeMap<String, f64> {
    let mut all = BTreeMap::new();
    for p in payloads {
        let mut got = decode_by_dbc(dbc, p);
        for &(name, value) in header {
            assert_eq!(got.remove(name), Some(value), "0x{:x} {name}", p.id);
        }
        for (k, v) in got {
            assert!(all.insert(k.clone(), v).is_none(), "{k} in two frames");
        }
    }
    all
}

fn assert_close(got: &BTreeMap<String, f64>, want: &BTreeMap<String, f64>, tol: f64, what: &str) {
    assert_eq!(
        got.keys().collect::<Vec<_>>(),
        want.keys().collect::<Vec<_>>(),
        "{what}: signal set"
    );
    for (k, w) in want {
        let g = got[k];
        assert!(
            (g - w).abs() <= tol,
            "{what} {k}: DBC decodes {g}, codec encoded {w}"
        );
    }
}

fn check_rig(n: usize, m: usize) {
    let man = manifest(n, m);
    let dbc = Dbc::try_from(rotorhil_protocol::dbc::dbc(&man).as_str()).expect("the DBC parses");
    let f = frame(&man, 70_001);
    let sensors = |i: usize| name_str(&man.sensors[i].name).to_owned();
    let axes = |i: usize| name_str(&man.axes[i].name).to_owned();
    let mut sent = BTreeSet::new();
    let v = f64::from(PROTOCOL_VERSION);
    let step16 = (f.step % 65_536) as f64;

    // CAN FD: every value, exactly.
    let fd = encode_sensors(Layout::Fd, &f, &[]);
    let parts = fd.count as f64;
    let got = union(
        &dbc,
        fd.as_slice(),
        &[
            ("step", f.step as f64),
            ("status", 3.0),
            ("version", v),
            ("parts", parts),
        ],
    );
    let mut want: BTreeMap<String, f64> = (0..n).map(|i| (sensors(i), f.sensor_m[i])).collect();
    want.extend((0..m).map(|a| (format!("coil_current_{}", axes(a)), f.coil_current_a[a])));
    want.insert("speed".into(), f.speed_rad_per_s);
    assert_close(&got, &want, 0.0, "SENSOR_FD");
    sent.extend(fd.as_slice().iter().map(|p| p.id));

    // Classic: codes × converter step, currents in 0.1 mA, speed in rpm.
    let classic = encode_sensors(Layout::Classic, &f, &[]);
    let (currents, codes): (Vec<CanPayload>, Vec<CanPayload>) = classic
        .as_slice()
        .iter()
        .partition(|p| p.id >= ID_CURRENT_CLASSIC);
    let got = union(
        &dbc,
        &codes,
        &[("step", step16), ("status", 3.0), ("version", v)],
    );
    let want: BTreeMap<String, f64> = (0..n).map(|i| (sensors(i), f.sensor_m[i])).collect();
    assert_close(&got, &want, 1e-15, "SENSOR_");
    let got = union(&dbc, &currents, &[("step", step16), ("speed", 2000.0)]);
    let want: BTreeMap<String, f64> = (0..m)
        .map(|a| (format!("coil_current_{}", axes(a)), f.coil_current_a[a]))
        .collect();
    assert_close(&got, &want, 0.5e-4 + 1e-12, "CURRENT_");
    sent.extend(classic.as_slice().iter().map(|p| p.id));

    // Packed: every sample's codes.
    let samples: Vec<PackedSample> = (0..7)
        .map(|k| {
            let mut s = PackedSample::default();
            for ch in 0..n {
                s.codes[ch] = (k * 100 + ch as i16) * if ch % 2 == 0 { 1 } else { -1 };
            }
            s
        })
        .collect();
    let fit = Counts::of(&man).max_packed_samples();
    let packed = encode_sensors(Layout::Packed, &f, &samples);
    let got = union(
        &dbc,
        packed.as_slice(),
        &[
            ("step", f.step as f64),
            ("status", 3.0),
            ("version", v),
            ("count", fit as f64),
        ],
    );
    let mut want = BTreeMap::new();
    for (k, s) in samples[..fit].iter().enumerate() {
        for ch in 0..n {
            want.insert(
                format!("s{k}_{}", sensors(ch)),
                f64::from(s.codes[ch]) * man.sensors[ch].metres_per_code,
            );
        }
    }
    assert_close(&got, &want, 1e-15, "SENSOR_PACKED_FD");
    sent.extend(packed.as_slice().iter().map(|p| p.id));
    let fin = encode_sensors(
        Layout::Packed,
        &v2::SensorFrame {
            status: STATUS_FINAL,
            ..f
        },
        &[],
    );
    let got = decode_by_dbc(&dbc, &fin.payloads[0]);
    assert_eq!(got["count"], 0.0);
    assert!(got
        .iter()
        .filter(|(k, _)| k.starts_with('s') && k.as_bytes()[1].is_ascii_digit())
        .all(|(_, v)| *v == 0.0));

    // Commands, both layouts.
    let currents_a: Vec<f64> = (0..m).map(|a| 0.5678 - 0.25 * a as f64).collect();
    let c = v2::CommandFrame::new(70_001, &currents_a, 0);
    let want: BTreeMap<String, f64> = (0..m)
        .map(|a| (format!("current_{}", axes(a)), currents_a[a]))
        .collect();
    let fd = encode_command(Layout::Fd, &c);
    let got = union(
        &dbc,
        fd.as_slice(),
        &[
            ("answers_step", 70_001.0),
            ("version", v),
            ("axis_count", m as f64),
        ],
    );
    assert_close(&got, &want, 0.0, "COMMAND_FD");
    let classic = encode_command(Layout::Classic, &c);
    let got = union(
        &dbc,
        classic.as_slice(),
        &[
            ("answers_step", step16),
            ("version", v),
            ("axis_count", m as f64),
        ],
    );
    assert_close(&got, &want, 0.5e-4 + 1e-12, "COMMAND_");
    sent.extend(fd.as_slice().iter().chain(classic.as_slice()).map(|p| p.id));

    // The handshake.
    let hello = encode_hello(&Hello {
        layout: HELLO_LAYOUT_PACKED,
        stride_steps: 4,
        run_id: 0x8765_4321,
    });
    let got = decode_by_dbc(&dbc, &hello);
    assert_eq!(
        (
            got["version"],
            got["layout"],
            got["stride_steps"],
            got["run_id"]
        ),
        (v, 2.0, 4.0, f64::from(0x8765_4321u32))
    );
    let hm = encode_hello_manifest(&HelloManifest::of(&man));
    let got = decode_by_dbc(&dbc, &hm);
    assert_eq!(
        (
            got["version"],
            got["sensor_count"],
            got["axis_count"],
            got["manifest_id"]
        ),
        (v, n as f64, m as f64, f64::from(man.id))
    );
    let reply = encode_hello_reply(0x8765_4321);
    assert_eq!(
        decode_by_dbc(&dbc, &reply)["run_id"],
        f64::from(0x8765_4321u32)
    );
    sent.extend([hello.id, hm.id, reply.id]);

    // Nothing in the DBC that the codec does not send, nothing sent that it lacks.
    let ids: BTreeSet<u16> = dbc.messages.iter().map(|m| m.id.raw() as u16).collect();
    assert_eq!(ids, sent, "{n} sensors, {m} axes");
}

#[test]
fn the_dbc_decodes_what_the_codec_encodes_for_4_6_and_16_channels() {
    check_rig(4, 2);
    check_rig(6, 4);
    check_rig(v2::MAX_SENSORS, v2::MAX_AXES);
    check_rig(5, 3);
}

/// cantools and other tools read a frame as CAN FD only by the `VFrameFormat` attribute; the
/// version value table and the status bits are in the file, with the version the codec sends.
#[test]
fn the_dbc_marks_the_fd_frames_and_names_the_version_and_status_bits() {
    let man = manifest(4, 2);
    let text = rotorhil_protocol::dbc::dbc(&man);
    for id in [ID_SENSOR_FD, ID_SENSOR_PACKED_FD, ID_COMMAND_FD] {
        let line = format!("BA_ \"VFrameFormat\" BO_ {id} 14;");
        assert!(text.contains(&line), "missing {line}");
        let brs = format!("BA_ \"CANFD_BRS\" BO_ {id} 1;");
        assert!(text.contains(&brs), "missing {brs}");
    }
    for id in [
        ID_SENSOR_CLASSIC,
        ID_CURRENT_CLASSIC,
        ID_COMMAND,
        ID_HELLO,
        ID_HELLO_MANIFEST,
        ID_HELLO_REPLY,
    ] {
        let line = format!("BA_ \"VFrameFormat\" BO_ {id} 0;");
        assert!(text.contains(&line), "missing {line}");
        let v = format!("VAL_ {id} version {PROTOCOL_VERSION} \"protocol {PROTOCOL_VERSION}\" ;");
        assert!(id == ID_CURRENT_CLASSIC || text.contains(&v), "missing {v}");
    }
    for id in [ID_SENSOR_FD, ID_SENSOR_PACKED_FD, ID_SENSOR_CLASSIC] {
        assert!(text.contains(&format!("VAL_ {id} status 0 \"AMB off\" 1 \"AMB on\"")));
        assert!(text.contains(&format!("CM_ SG_ {id} status \"Bits: 0 AMB enabled")));
    }
    assert!(text.starts_with(&format!("VERSION \"rotorhil protocol {PROTOCOL_VERSION}\"")));
    assert!(
        text.contains(&format!("(id {:#010x}", man.id)),
        "names the manifest id"
    );
}
