//! `config/rotorhil.dbc` as cantools (the usual Python DBC reader) sees it: the three CAN FD
//! messages are FD frames of the right lengths (by the `VFrameFormat` attribute), the classic
//! ones are not, and a sensor frame and a command the codec encoded decode to their values.
//! Skipped with a message when cantools is missing, unless `CI` is set (`.ci/run` installs it).

use std::process::Command;

use rotorhil_protocol::can::*;
use rotorhil_protocol::{CommandFrame, SensorFrame, PROTOCOL_VERSION};

const SCRIPT: &str = r#"
import sys, cantools
db = cantools.database.load_file(sys.argv[1])
for m in db.messages:
    print("message", m.frame_id, m.name, m.length, int(bool(m.is_fd)))
for name, data in (("SENSOR_FD", sys.argv[2]), ("COMMAND_FD", sys.argv[3])):
    values = db.decode_message(name, bytes.fromhex(data), decode_choices=False)
    for k, v in sorted(values.items()):
        print("value", name, k, repr(float(v)))
"#;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn cantools_reads_the_fd_frames_as_fd_with_their_lengths_and_decodes_them() {
    let have = Command::new("python3")
        .args(["-c", "import cantools"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        assert!(
            std::env::var_os("CI").is_none(),
            "CI is set but python3 has no cantools (pip install cantools)"
        );
        eprintln!("skipped: python3 has no cantools (pip install cantools)");
        return;
    }
    let dbc = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rotorhil.dbc");
    let f = SensorFrame {
        version: PROTOCOL_VERSION,
        status: 3,
        step: 70_001,
        amb_x_m: 1.25e-6,
        amb_y_m: -3.5e-6,
        speed_rad_per_s: 209.43951023931956,
        ..SensorFrame::default()
    };
    let c = CommandFrame::new(70_001, 0.5678, -0.25, 0);
    let out = Command::new("python3")
        .args(["-c", SCRIPT, dbc])
        .arg(hex(encode_sensor_fd(&f).bytes()))
        .arg(hex(encode_command_fd(&c).bytes()))
        .output()
        .expect("python3 runs");
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let message = |id: u16| -> (usize, bool) {
        let line = text
            .lines()
            .find(|l| l.split_whitespace().nth(1) == Some(&id.to_string()))
            .unwrap_or_else(|| panic!("cantools has no message {id:#x}: {text}"));
        let w: Vec<&str> = line.split_whitespace().collect();
        (w[3].parse().expect("length"), w[4] == "1")
    };
    for (id, len, fd) in [
        (ID_SENSOR_FD, 64, true),
        (ID_SENSOR_PACKED_FD, 64, true),
        (ID_COMMAND_FD, COMMAND_FD_LEN, true),
        (ID_SENSOR_AMB, 8, false),
        (ID_SENSOR_DISK, 8, false),
        (ID_SENSOR_COIL, 8, false),
        (ID_COMMAND, 8, false),
        (ID_HELLO, 8, false),
        (ID_HELLO_REPLY, 8, false),
    ] {
        assert_eq!(message(id), (len, fd), "{id:#x} (length, CAN FD)");
    }
    let value = |name: &str, signal: &str| -> f64 {
        text.lines()
            .find_map(|l| {
                let w: Vec<&str> = l.split_whitespace().collect();
                (w.len() == 4 && w[0] == "value" && w[1] == name && w[2] == signal)
                    .then(|| w[3].parse().expect("float"))
            })
            .unwrap_or_else(|| panic!("no {name}.{signal}: {text}"))
    };
    assert_eq!(value("SENSOR_FD", "step"), 70_001.0);
    assert_eq!(value("SENSOR_FD", "status"), 3.0);
    assert_eq!(value("SENSOR_FD", "version"), f64::from(PROTOCOL_VERSION));
    assert_eq!(value("SENSOR_FD", "amb_x").to_bits(), f.amb_x_m.to_bits());
    assert_eq!(
        value("SENSOR_FD", "speed").to_bits(),
        f.speed_rad_per_s.to_bits()
    );
    assert_eq!(value("COMMAND_FD", "answers_step"), 70_001.0);
    assert_eq!(
        value("COMMAND_FD", "current_x").to_bits(),
        0.5678f64.to_bits()
    );
}
