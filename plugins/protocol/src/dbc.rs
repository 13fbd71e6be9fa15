//! The DBC of a rig's CAN frames, generated from its manifest (`rotorhil dbc`), so
//! `candump` + cantools / SavvyCAN / `can-dbc` users decode what [`crate::can`] sends: every
//! message the codec can send for the manifest's counts, in every layout, with the manifest's
//! channel names as signal names and its converter steps as the classic and packed factors.
//! Not written by hand: `config/rotorhil.dbc` is this generator's output for the built-in rig,
//! and a test fails while it differs (`ROTORHIL_BLESS=1` rewrites it).

use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;
use core::fmt::Write as _;

use crate::can::{
    command_fd_len, Counts, CURRENT_A_PER_BIT, FD_VALUES_PER_FRAME, HELLO_PERIOD_MS, ID_COMMAND,
    ID_COMMAND_FD, ID_CURRENT_CLASSIC, ID_HELLO, ID_HELLO_MANIFEST, ID_HELLO_REPLY,
    ID_SENSOR_CLASSIC, ID_SENSOR_FD, ID_SENSOR_PACKED_FD, PROTOCOL_VERSION, SPEED_RPM_PER_BIT,
};
use crate::v2::{name_str, Manifest};

/// One signal: name, start bit, size, signed, factor, min, max, unit, IEEE double.
struct Signal {
    name: String,
    start: usize,
    size: usize,
    signed: bool,
    factor: f64,
    min: f64,
    max: f64,
    unit: &'static str,
    double: bool,
}

fn int(name: &str, start: usize, size: usize) -> Signal {
    Signal {
        name: name.into(),
        start,
        size,
        signed: false,
        factor: 1.0,
        min: 0.0,
        max: ((1u128 << size) - 1) as f64,
        unit: "",
        double: false,
    }
}

fn double(name: String, start: usize, limit: f64, unit: &'static str) -> Signal {
    Signal {
        name,
        start,
        size: 64,
        signed: true,
        factor: 1.0,
        min: -limit,
        max: limit,
        unit,
        double: true,
    }
}

fn scaled(name: String, start: usize, factor: f64, unit: &'static str) -> Signal {
    Signal {
        name,
        start,
        size: 16,
        signed: true,
        factor,
        min: -32768.0 * factor,
        max: 32767.0 * factor,
        unit,
        double: false,
    }
}

struct Message {
    id: u16,
    name: String,
    len: usize,
    from_daemon: bool,
    fd: bool,
    comment: String,
    signals: Vec<Signal>,
    /// Has `status` / `version` signals (for the value tables).
    status: bool,
    version: bool,
}

/// The channel names of `m`, made DBC identifiers (letters, digits, `_`).
fn ident(s: &str) -> String {
    let mut out: String = s
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    if out.chars().next().is_none_or(|c| c.is_ascii_digit()) {
        out.insert(0, '_');
    }
    out
}

/// The converter step of sensor `i` as a DBC factor (1 without a converter: the code itself).
fn code_factor(m: &Manifest, i: usize) -> (f64, &'static str) {
    let lsb = m.sensors()[i].metres_per_code;
    if lsb > 0.0 {
        (lsb, "m")
    } else {
        (1.0, "")
    }
}

fn messages(m: &Manifest) -> Vec<Message> {
    let c = Counts::of(m);
    let sensor = |i: usize| ident(name_str(&m.sensors()[i].name));
    let axis = |i: usize| ident(name_str(&m.axes()[i].name));
    let range = |i: usize| m.sensors()[i].range_m;
    let limit = |i: usize| m.axes()[i].current_limit_a;
    let speed_limit = 2.0e4 * core::f64::consts::TAU / 60.0;
    let mut out = Vec::new();
    let parts = c.fd_parts();
    for p in 0..parts {
        let mut s = vec_of([
            int("step", 0, 32),
            int("status", 32, 16),
            int("version", 48, 8),
            int("parts", 56, 8),
        ]);
        for slot in 0..FD_VALUES_PER_FRAME {
            let v = p * FD_VALUES_PER_FRAME + slot;
            let start = 64 + 64 * slot;
            if v < c.sensors {
                s.push(double(sensor(v), start, range(v), "m"));
            } else if v < c.sensors + c.axes {
                let a = v - c.sensors;
                s.push(double(
                    format!("coil_current_{}", axis(a)),
                    start,
                    limit(a),
                    "A",
                ));
            } else if v == c.sensors + c.axes {
                s.push(double("speed".into(), start, speed_limit, "rad/s"));
            }
        }
        out.push(Message {
            id: ID_SENSOR_FD + p as u16,
            name: format!("SENSOR_FD_{p}"),
            len: 64,
            from_daemon: true,
            fd: true,
            comment: format!(
                "Sensor values, CAN FD (BRS), part {p} of {parts} of a published step: IEEE doubles in full precision (displacements in m, coil currents in A, the speed in rad/s). Every part carries step (modulo 2^32); a step is whole when all {parts} parts of the same step came (a part of another step means a torn step: drop it). Answer the whole step with COMMAND_FD (answers_step = step). The FINAL frame (status bit 2) has all values zero and is not answered."
            ),
            signals: s,
            status: true,
            version: true,
        });
    }
    let samples = c.max_packed_samples();
    let mut s = vec_of([
        int("step", 0, 32),
        int("status", 32, 16),
        int("version", 48, 8),
        int("count", 56, 8),
    ]);
    for k in 0..samples {
        for i in 0..c.sensors {
            let (f, unit) = code_factor(m, i);
            s.push(scaled(
                format!("s{k}_{}", sensor(i)),
                64 + 16 * (k * c.sensors + i),
                f,
                unit,
            ));
        }
    }
    out.push(Message {
        id: ID_SENSOR_PACKED_FD,
        name: "SENSOR_PACKED_FD".into(),
        len: 64,
        from_daemon: true,
        fd: true,
        comment: format!(
            "Packed sensor codes, CAN FD (BRS): count samples (at most {samples} for this rig) of steps step-count+1..step, oldest first (s0), raw 16-bit converter codes scaled by each channel's converter step, sent every N steps (packed=N) instead of SENSOR_FD. Slots past count are zero. Answer with COMMAND_FD, answers_step = step (the newest sample). The FINAL frame (status bit 2) has count 0 and no samples."
        ),
        signals: s,
        status: true,
        version: true,
    });
    for g in 0..c.sensor_groups() {
        let mut s = vec_of([int("step", 0, 16)]);
        for (k, start) in [(0, 16), (1, 32)] {
            let i = 2 * g + k;
            if i < c.sensors {
                let (f, unit) = code_factor(m, i);
                s.push(scaled(sensor(i), start, f, unit));
            }
        }
        s.push(int("status", 48, 8));
        s.push(int("version", 56, 8));
        out.push(Message {
            id: ID_SENSOR_CLASSIC + g as u16,
            name: format!("SENSOR_{g}"),
            len: 8,
            from_daemon: true,
            fd: false,
            comment: format!(
                "Sensor codes, classic CAN, group {g} of {}: raw 16-bit converter codes of two channels scaled by their converter steps, step modulo 2^16. A step is whole when every SENSOR_ and CURRENT_ frame of it came (the CURRENT_ frames go first); answer it with COMMAND_ frames.",
                c.sensor_groups()
            ),
            signals: s,
            status: true,
            version: true,
        });
    }
    for g in 0..c.current_groups() {
        let mut s = vec_of([int("step", 0, 16)]);
        for (k, start) in [(0, 16), (1, 32)] {
            let a = 2 * g + k;
            if a < c.axes {
                s.push(scaled(
                    format!("coil_current_{}", axis(a)),
                    start,
                    CURRENT_A_PER_BIT,
                    "A",
                ));
            }
        }
        let mut speed = int("speed", 48, 16);
        speed.factor = SPEED_RPM_PER_BIT;
        speed.max = 65535.0 * SPEED_RPM_PER_BIT;
        speed.unit = "rpm";
        s.push(speed);
        out.push(Message {
            id: ID_CURRENT_CLASSIC + g as u16,
            name: format!("CURRENT_{g}"),
            len: 8,
            from_daemon: true,
            fd: false,
            comment: format!(
                "Coil currents (0.1 mA) of two axes and the speed (0.25 rpm), classic CAN, group {g} of {}, step modulo 2^16.",
                c.current_groups()
            ),
            signals: s,
            status: false,
            version: false,
        });
    }
    let command_parts = c.command_fd_parts();
    for p in 0..command_parts {
        let first = p * FD_VALUES_PER_FRAME;
        let k = c.axes.saturating_sub(first).min(FD_VALUES_PER_FRAME);
        let mut s = vec_of([
            int("answers_step", 0, 32),
            int("version", 32, 8),
            int("axis_count", 40, 8),
        ]);
        for j in 0..k {
            let a = first + j;
            s.push(double(
                format!("current_{}", axis(a)),
                64 + 64 * j,
                limit(a),
                "A",
            ));
        }
        let len = command_fd_len(k);
        out.push(Message {
            id: ID_COMMAND_FD + p as u16,
            name: format!("COMMAND_FD_{p}"),
            len,
            from_daemon: false,
            fd: true,
            comment: format!(
                "Command, CAN FD (BRS), part {p} of {command_parts}, exactly {len} bytes: control currents in full precision, answering the sensor step modulo 2^32; axis_count must be the manifest's ({}). An FD run refuses classic COMMAND_ frames, other lengths and other axis counts. The first valid answer to a step counts; later ones are counted as duplicates and dropped (CAN has no sender identity: one controller per bus).",
                c.axes
            ),
            signals: s,
            status: false,
            version: true,
        });
    }
    for g in 0..c.current_groups() {
        let mut s = vec_of([int("answers_step", 0, 16)]);
        for (k, start) in [(0, 16), (1, 32)] {
            let a = 2 * g + k;
            if a < c.axes {
                s.push(scaled(
                    format!("current_{}", axis(a)),
                    start,
                    CURRENT_A_PER_BIT,
                    "A",
                ));
            }
        }
        s.push(int("version", 48, 8));
        s.push(int("axis_count", 56, 8));
        out.push(Message {
            id: ID_COMMAND + g as u16,
            name: format!("COMMAND_{g}"),
            len: 8,
            from_daemon: false,
            fd: false,
            comment: format!(
                "Command, classic CAN, group {g} of {}: control currents of two axes in 0.1 mA, answering the step modulo 2^16; axis_count must be the manifest's ({}). A classic run takes only these, as classic 8-byte frames.",
                c.current_groups(),
                c.axes
            ),
            signals: s,
            status: false,
            version: true,
        });
    }
    out.push(Message {
        id: ID_HELLO_MANIFEST,
        name: "HELLO_MANIFEST".into(),
        len: 8,
        from_daemon: true,
        fd: false,
        comment: "The manifest the daemon runs, sent just before every HELLO: its id (CRC-32, as rotorhil describe prints it) and counts. A controller answers the HELLO only if the id is its own manifest's.".into(),
        signals: vec_of([
            int("version", 0, 8),
            int("sensor_count", 8, 8),
            int("axis_count", 16, 8),
            int("manifest_id", 32, 32),
        ]),
        status: false,
        version: true,
    });
    out.push(Message {
        id: ID_HELLO,
        name: "HELLO".into(),
        len: 8,
        from_daemon: true,
        fd: false,
        comment: format!("Start handshake, classic frame on every layout: before step 0 the daemon sends HELLO_MANIFEST and HELLO every {HELLO_PERIOD_MS} ms until a controller answers with HELLO_REPLY carrying the same run_id, or --connect-timeout-s passes (the run is then refused). A new run_id means a new daemon run: steps begin again at 0, reset the controller."),
        signals: vec_of([
            int("version", 0, 8),
            int("layout", 8, 8),
            int("stride_steps", 16, 8),
            int("run_id", 32, 32),
        ]),
        status: false,
        version: true,
    });
    out.push(Message {
        id: ID_HELLO_REPLY,
        name: "HELLO_REPLY".into(),
        len: 8,
        from_daemon: false,
        fd: false,
        comment: "A controller's answer to HELLO: the same run_id and its protocol version. Needed once per run, before any sensor frame.".into(),
        signals: vec_of([int("version", 0, 8), int("run_id", 32, 32)]),
        status: false,
        version: true,
    });
    out
}

fn vec_of<const N: usize>(s: [Signal; N]) -> Vec<Signal> {
    s.into_iter().collect()
}

const STATUS_VALUES: &str = "0 \"AMB off\" 1 \"AMB on\" 2 \"AMB off, in contact\" 3 \"AMB on, in contact\" 4 \"FINAL\" 5 \"FINAL, AMB on\" 6 \"FINAL, in contact\" 7 \"FINAL, AMB on, in contact\"";

/// The DBC text of `m`'s CAN frames (deterministic: the same manifest gives the same bytes).
pub fn dbc(m: &Manifest) -> String {
    let msgs = messages(m);
    let mut t = String::new();
    let _ = write!(t, "VERSION \"rotorhil protocol {PROTOCOL_VERSION}\"\n\n\n");
    t.push_str("NS_ :\n\tCM_\n\tBA_DEF_\n\tBA_\n\tVAL_\n\tBA_DEF_DEF_\n\tSIG_VALTYPE_\n\nBS_:\n\nBU_: ROTORHILD CONTROLLER\n\n\n");
    for msg in &msgs {
        let (from, to) = if msg.from_daemon {
            ("ROTORHILD", "CONTROLLER")
        } else {
            ("CONTROLLER", "ROTORHILD")
        };
        let _ = writeln!(t, "BO_ {} {}: {} {from}", msg.id, msg.name, msg.len);
        for s in &msg.signals {
            let _ = writeln!(
                t,
                " SG_ {} : {}|{}@1{} ({},0) [{}|{}] \"{}\" {to}",
                s.name,
                s.start,
                s.size,
                if s.signed { '-' } else { '+' },
                s.factor,
                s.min,
                s.max,
                s.unit
            );
        }
        t.push('\n');
    }
    t.push('\n');
    let _ = writeln!(
        t,
        "CM_ \"Generated by rotorhil dbc from the manifest of rig {} (id {:#010x}: {} sensors, {} axes, step {} ns). Do not edit: regenerate.\";",
        m.rig_name(),
        m.id,
        m.sensor_count,
        m.axis_count,
        m.step_ns
    );
    for msg in &msgs {
        let _ = writeln!(t, "CM_ BO_ {} \"{}\";", msg.id, msg.comment);
    }
    for msg in msgs.iter().filter(|m| m.status) {
        let _ = writeln!(t, "CM_ SG_ {} status \"Bits: 0 AMB enabled (bias and control current on), 1 rotor in contact with a touchdown bearing, 2 FINAL (the run is over; not answered), 3 lockstep. Other bits are zero.\";", msg.id);
    }
    for msg in msgs.iter().filter(|m| m.version) {
        let _ = writeln!(t, "CM_ SG_ {} version \"Protocol version: a receiver refuses any other (counted in wrong_version; the daemon's summary in rejected_commands.protocol_version).\";", msg.id);
    }
    t.push_str("BA_DEF_ BO_ \"VFrameFormat\" ENUM \"StandardCAN\",\"ExtendedCAN\",\"reserved\",\"J1939PG\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"reserved\",\"StandardCAN_FD\",\"ExtendedCAN_FD\";\n");
    t.push_str("BA_DEF_ BO_ \"CANFD_BRS\" ENUM \"0\",\"1\";\n");
    t.push_str("BA_DEF_DEF_ \"VFrameFormat\" \"StandardCAN\";\n");
    t.push_str("BA_DEF_DEF_ \"CANFD_BRS\" \"1\";\n");
    for msg in &msgs {
        let _ = writeln!(
            t,
            "BA_ \"VFrameFormat\" BO_ {} {};",
            msg.id,
            if msg.fd { 14 } else { 0 }
        );
    }
    for msg in msgs.iter().filter(|m| m.fd) {
        let _ = writeln!(t, "BA_ \"CANFD_BRS\" BO_ {} 1;", msg.id);
    }
    for msg in msgs.iter().filter(|m| m.status) {
        let _ = writeln!(t, "VAL_ {} status {STATUS_VALUES} ;", msg.id);
    }
    for msg in msgs.iter().filter(|m| m.version) {
        let _ = writeln!(
            t,
            "VAL_ {} version {PROTOCOL_VERSION} \"protocol {PROTOCOL_VERSION}\" ;",
            msg.id
        );
    }
    let _ = writeln!(
        t,
        "VAL_ {ID_HELLO} layout 0 \"CAN FD\" 1 \"classic\" 2 \"packed CAN FD\" ;"
    );
    for msg in &msgs {
        for s in msg.signals.iter().filter(|s| s.double) {
            let _ = writeln!(t, "SIG_VALTYPE_ {} {} : 2;", msg.id, s.name);
        }
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::v2::{name_field, MAX_AXES, MAX_SENSORS};

    #[test]
    fn names_become_identifiers_and_the_text_is_deterministic() {
        assert_eq!(ident("amb-1 x"), "amb_1_x");
        assert_eq!(ident("1x"), "_1x");
        let mut m = Manifest {
            sensor_count: MAX_SENSORS as u8,
            axis_count: MAX_AXES as u8,
            ..Manifest::default()
        };
        for (i, s) in m.sensors.iter_mut().enumerate() {
            s.name = name_field(&format!("s{i}")).expect("name");
        }
        for (i, a) in m.axes.iter_mut().enumerate() {
            a.name = name_field(&format!("a{i}")).expect("name");
        }
        let m = m.with_id();
        let text = dbc(&m);
        assert_eq!(text, dbc(&m));
        for name in [
            "SENSOR_FD_3",
            "SENSOR_7",
            "CURRENT_3",
            "COMMAND_FD_1",
            "COMMAND_3",
        ] {
            assert!(text.contains(&format!(" {name}: ")), "{name}");
        }
        assert!(!text.contains("SENSOR_FD_4"));
    }
}
