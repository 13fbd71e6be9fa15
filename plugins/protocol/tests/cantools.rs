//! The generated DBC as cantools (the usual Python DBC reader) sees it, for a 4-sensor /
//! 2-axis rig and a full 16 / 8 one: the CAN FD messages are FD frames of the right lengths (by
//! the `VFrameFormat` attribute), the classic ones are not, and every frame the codec encodes
//! for a step and a command decodes to its values. Skipped with a message when cantools is
//! missing, unless `CI` is set (`.ci/run` installs it). `config/rotorhil.dbc` is this
//! generator's output for the built-in rig (checked by `rotorhil`'s `dbc_cmd` test).

use std::process::Command;

use rotorhil_protocol::can::*;
use rotorhil_protocol::v2::{self, name_field, name_str, Manifest};

const SCRIPT: &str = r#"
import sys, cantools
db = cantools.database.load_file(sys.argv[1])
for m in db.messages:
    print("message", m.frame_id, m.name, m.length, int(bool(m.is_fd)))
for arg in sys.argv[2:]:
    frame_id, data = arg.split(":")
    values = db.decode_message(int(frame_id), bytes.fromhex(data), decode_choices=False)
    for k, v in sorted(values.items()):
        print("value", frame_id, k, repr(float(v)))
"#;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn have_cantools() -> bool {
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
    }
    have
}

fn manifest(n: usize, m: usize) -> Manifest {
    let mut man = Manifest {
        sensor_count: n as u8,
        axis_count: m as u8,
        step_ns: 50_000,
        ..Manifest::default()
    };
    for (i, s) in man.sensors[..n].iter_mut().enumerate() {
        s.name = name_field(&format!("ch{i}")).expect("name");
        s.metres_per_code = 2e-3 / 65536.0;
        s.range_m = 1e-3;
    }
    for (i, a) in man.axes[..m].iter_mut().enumerate() {
        a.name = name_field(&format!("ax{i}")).expect("name");
        a.current_limit_a = 2.5;
    }
    man.with_id()
}

fn check(n: usize, m: usize) {
    let man = manifest(n, m);
    let dir = std::env::temp_dir().join(format!("rotorhil-cantools-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("rig.dbc");
    std::fs::write(&path, rotorhil_protocol::dbc::dbc(&man)).expect("write");
    let mut f = v2::SensorFrame {
        status: 3,
        step: 70_001,
        sensor_count: n as u8,
        axis_count: m as u8,
        speed_rad_per_s: 209.43951023931956,
        ..v2::SensorFrame::default()
    };
    for i in 0..n {
        f.sensor_code[i] = 100 * i as i32 - 700;
        f.sensor_m[i] = f64::from(f.sensor_code[i]) * man.sensors[i].metres_per_code;
    }
    for a in 0..m {
        f.coil_current_a[a] = 0.5678 - 0.1 * a as f64;
    }
    let currents: Vec<f64> = (0..m).map(|a| 0.25 * a as f64 - 1.0).collect();
    let c = v2::CommandFrame::new(70_001, &currents, 0);
    let fd = encode_sensors(Layout::Fd, &f, &[]);
    let classic = encode_sensors(Layout::Classic, &f, &[]);
    let fd_command = encode_command(Layout::Fd, &c);
    let classic_command = encode_command(Layout::Classic, &c);
    let frames: Vec<&CanPayload> = fd
        .as_slice()
        .iter()
        .chain(classic.as_slice())
        .chain(fd_command.as_slice())
        .chain(classic_command.as_slice())
        .collect();
    let out = Command::new("python3")
        .args(["-c", SCRIPT])
        .arg(&path)
        .args(
            frames
                .iter()
                .map(|p| format!("{}:{}", p.id, hex(p.bytes()))),
        )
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
            .find(|l| {
                l.starts_with("message") && l.split_whitespace().nth(1) == Some(&id.to_string())
            })
            .unwrap_or_else(|| panic!("cantools has no message {id:#x}: {text}"));
        let w: Vec<&str> = line.split_whitespace().collect();
        (w[3].parse().expect("length"), w[4] == "1")
    };
    for p in &frames {
        assert_eq!(
            message(p.id),
            (
                p.len,
                p.id >= ID_SENSOR_FD && p.id < ID_HELLO_MANIFEST
                    || p.id >= ID_COMMAND_FD && p.id < ID_HELLO_REPLY
            ),
            "{:#x} (length, CAN FD)",
            p.id
        );
    }
    for (id, len, fd) in [
        (ID_SENSOR_PACKED_FD, 64, true),
        (ID_HELLO, 8, false),
        (ID_HELLO_MANIFEST, 8, false),
        (ID_HELLO_REPLY, 8, false),
    ] {
        assert_eq!(message(id), (len, fd), "{id:#x} (length, CAN FD)");
    }
    let value = |id: u16, signal: &str| -> f64 {
        text.lines()
            .find_map(|l| {
                let w: Vec<&str> = l.split_whitespace().collect();
                (w.len() == 4 && w[0] == "value" && w[1] == id.to_string() && w[2] == signal)
                    .then(|| w[3].parse().expect("float"))
            })
            .unwrap_or_else(|| panic!("no {id:#x}.{signal}: {text}"))
    };
    let in_fd_part = |v: usize| ID_SENSOR_FD + (v / FD_VALUES_PER_FRAME) as u16;
    for i in 0..n {
        let name = name_str(&man.sensors[i].name);
        assert_eq!(
            value(in_fd_part(i), name).to_bits(),
            f.sensor_m[i].to_bits(),
            "{name}"
        );
        let classic = value(ID_SENSOR_CLASSIC + (i / 2) as u16, name);
        assert!((classic - f.sensor_m[i]).abs() < 1e-15, "{name}: {classic}");
    }
    #[allow(clippy::needless_range_loop)] // `a` indexes the manifest, the frame and the command
    for a in 0..m {
        let name = name_str(&man.axes[a].name);
        let coil = format!("coil_current_{name}");
        assert_eq!(
            value(in_fd_part(n + a), &coil).to_bits(),
            f.coil_current_a[a].to_bits()
        );
        let cmd = format!("current_{name}");
        let part = ID_COMMAND_FD + (a / FD_VALUES_PER_FRAME) as u16;
        assert_eq!(value(part, &cmd).to_bits(), currents[a].to_bits(), "{cmd}");
        let classic = value(ID_COMMAND + (a / 2) as u16, &cmd);
        assert!((classic - currents[a]).abs() < 0.6e-4, "{cmd}: {classic}");
    }
    assert_eq!(
        value(in_fd_part(n + m), "speed").to_bits(),
        f.speed_rad_per_s.to_bits()
    );
    assert_eq!(value(ID_SENSOR_FD, "step"), 70_001.0);
    assert_eq!(value(ID_SENSOR_FD, "version"), f64::from(PROTOCOL_VERSION));
    assert_eq!(value(ID_COMMAND_FD, "axis_count"), m as f64);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn cantools_reads_the_generated_dbc_and_decodes_every_frame_of_a_step() {
    if !have_cantools() {
        return;
    }
    check(4, 2);
    check(v2::MAX_SENSORS, v2::MAX_AXES);
}
