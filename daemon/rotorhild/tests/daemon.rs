//! `rotorhild` as a user runs it: summaries, digests across runs and pacing modes, histograms.

use std::path::PathBuf;
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rotorhild-test-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn run(args: &[&str], summary: &std::path::Path) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args(args)
        .args(["--quiet", "--summary-json", summary.to_str().expect("utf8")])
        // Its own socket: parallel tests must not share the per-instance default.
        .arg("--control-socket")
        .arg(summary.with_extension("sock"))
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(summary).expect("summary written")).expect("JSON")
}

#[test]
fn lockstep_runs_repeat_and_realtime_equals_lockstep_with_delay_one() {
    let dir = scratch("digest");
    let a = run(
        &["--mode", "lockstep", "--steps", "4000"],
        &dir.join("a.json"),
    );
    let b = run(
        &["--mode", "lockstep", "--steps", "4000"],
        &dir.join("b.json"),
    );
    // Real time with the in-process controller: no command can be late, so the frames equal
    // the lockstep run's with d = 1 (the default), whatever the wake-ups did, with either
    // pacing (spinning to the deadlines or sleeping to them) and with `auto`'s choice.
    let rt = run(
        &[
            "--mode",
            "realtime",
            "--duration",
            "200ms",
            "--histograms",
            dir.join("h").to_str().expect("utf8"),
        ],
        &dir.join("rt.json"),
    );
    assert_eq!(a["sensor_digest"], b["sensor_digest"]);
    assert_eq!(rt["steps"], 4000);
    assert_eq!(rt["sensor_digest"], a["sensor_digest"]);
    assert!(
        matches!(rt["pacing"].as_str(), Some("spin" | "sleep")),
        "{}",
        rt["pacing"]
    );
    assert!(
        a["pacing"].is_null(),
        "lockstep has no pacing: {}",
        a["pacing"]
    );
    for pacing in ["spin", "sleep"] {
        let paced = run(
            &[
                "--mode",
                "realtime",
                "--duration",
                "200ms",
                "--pacing",
                pacing,
            ],
            &dir.join(format!("rt-{pacing}.json")),
        );
        assert_eq!(paced["pacing"], pacing);
        assert_eq!(paced["steps"], 4000);
        assert_eq!(
            paced["sensor_digest"], a["sensor_digest"],
            "--pacing {pacing}"
        );
    }
    let other = run(
        &[
            "--mode",
            "lockstep",
            "--steps",
            "4000",
            "--speed-rpm",
            "2500",
        ],
        &dir.join("c.json"),
    );
    assert_ne!(other["sensor_digest"], a["sensor_digest"]);
    for key in [
        "steps",
        "sim_time_s",
        "wall_time_s",
        "realtime_factor",
        "missed_deadlines",
        "late_commands",
        "touchdown_contacts",
        "peak_coil_current_a",
        "sensor_digest",
    ] {
        assert!(!a[key].is_null(), "summary lacks {key}");
    }
    // Every sensor channel by its manifest name.
    for name in ["amb_x", "amb_y", "disk_x", "disk_y"] {
        let rms = &a["sensors"]["channels"][name]["rms_m"];
        assert!(rms.as_f64().expect("rms") > 0.0, "{name}: {}", a["sensors"]);
    }
    assert!(
        rt["latency"]["wake_lateness_ns"]["count"]
            .as_u64()
            .expect("count")
            == 4000
    );
    for m in [
        "step_compute_ns",
        "wake_lateness_ns",
        "command_latency_ns",
        "command_age_steps",
        "transport_send_ns",
        "controller_response_ns",
    ] {
        assert!(dir.join("h").join(format!("{m}.hlog")).exists(), "{m}.hlog");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_arguments_are_refused_with_the_value() {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args(["--controller", "internal:Z", "--steps", "1", "--quiet"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("Z"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args(["--speed-rpm", "20000", "--steps", "1", "--quiet"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("20000"));
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args(["--duration", "ten", "--quiet"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("ten"));
    for (sweep, named) in [
        (
            "z:0.1:10:800:30",
            "axis = \"z\": no such AMB axis on rig rk4 (its axes: amb_x, amb_y; or x, y)",
        ),
        ("x:9:10:800:30", "amplitude_a = 9: expected 0 to 2.5 A"),
        ("x:0.1:10:12000:30", "Nyquist"),
        ("x:0.1:10:800", "AXIS:AMPLITUDE_A"),
        ("x:0.1:10:800:0", "POINTS `0`"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
            .args(["--mode", "lockstep", "--quiet", "--sine-sweep", sweep])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(named),
            "{sweep}: {err}"
        );
    }
    // CAN transport options are checked before any socket is opened (this host has no CAN).
    for (transport, named) in [
        ("socketcan:vcan0,packed=9", "packed=9"),
        ("socketcan:vcan0,packed=0", "packed=0"),
        ("socketcan:vcan0,packed=4,divider=2", "drop divider"),
        ("socketcan:vcan0,classic,packed=2", "CAN FD only"),
        ("socketcan:vcan0,divider=x", "divider=x"),
        ("socketcan:vcan0,turbo", "turbo"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
            .args(["--controller", "external", "--transport", transport])
            .args(["--steps", "1", "--quiet"])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(named),
            "{transport}: {err}"
        );
    }
}

#[test]
fn control_api_changes_take_effect_at_logged_steps_and_bad_lines_are_counted() {
    use std::io::{BufRead, BufReader, Write};
    use std::os::unix::fs::PermissionsExt;
    use std::os::unix::net::UnixStream;
    let dir = scratch("control");
    let socket = dir.join("ctl.sock");
    let summary = dir.join("s.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args([
            "--mode",
            "realtime",
            "--duration",
            "1500ms",
            "--quiet",
            "--control-socket",
        ])
        .arg(&socket)
        .arg("--summary-json")
        .arg(&summary)
        .spawn()
        .expect("starts");
    let stream = (0..200)
        .find_map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(10));
            UnixStream::connect(&socket).ok()
        })
        .expect("the daemon's socket comes up");
    let mode = std::fs::metadata(&socket)
        .expect("socket")
        .permissions()
        .mode()
        & 0o777;
    assert_eq!(mode, 0o600, "socket mode {mode:o}");
    let mut reader = BufReader::new(stream.try_clone().expect("clone"));
    let mut writer = stream;
    let mut ask = |line: &str| {
        writeln!(writer, "{line}").expect("send");
        let mut reply = String::new();
        reader.read_line(&mut reply).expect("reply");
        serde_json::from_str::<serde_json::Value>(&reply).expect("JSON reply")
    };
    let speed = ask(r#"{"cmd":"set_speed","speed_rpm":2500,"accel_rpm_per_s":0}"#);
    let off = ask(r#"{"cmd":"amb","enabled":false}"#);
    let bad = ask(r#"{"cmd":"set_speed","speed_rpm":-3}"#);
    let garbage = ask("hello");
    let stats = ask(r#"{"cmd":"stats"}"#);
    assert_eq!(speed["ok"], true, "{speed}");
    assert_eq!(off["ok"], true, "{off}");
    assert_eq!(bad["ok"], false);
    assert!(bad["error"]
        .as_str()
        .expect("error")
        .contains("speed_rpm = -3"));
    assert_eq!(garbage["ok"], false);
    assert_eq!(stats["ok"], true);
    assert!(child.wait().expect("exits").success());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    let events = s["events"].as_array().expect("events");
    assert_eq!(events.len(), 2, "{events:?}");
    assert_eq!(events[0]["step"], speed["applied_at_step"]);
    assert_eq!(events[0]["event"], "set_speed");
    assert_eq!(events[1]["step"], off["applied_at_step"]);
    assert_eq!(s["rejected_control_lines"], 2);
    assert!(!socket.exists(), "the socket is removed at exit");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_recorded_realtime_run_with_live_changes_replays_bit_for_bit() {
    use std::io::{BufRead, BufReader, Write};
    use std::os::unix::net::UnixStream;
    // Real time, so the control-API changes land at whatever step the clock gives: the replay
    // must take them from the recording, at those steps, with the recorded commands.
    let dir = scratch("record");
    let socket = dir.join("ctl.sock");
    let file = dir.join("run.mcap");
    let summary = dir.join("s.json");
    let mut child = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args([
            "--mode",
            "realtime",
            "--duration",
            "1500ms",
            "--quiet",
            "--fifo-priority",
            "0",
            "--record-keyframe-every-steps",
            "5000",
        ])
        .arg("--control-socket")
        .arg(&socket)
        .arg("--record")
        .arg(&file)
        .arg("--summary-json")
        .arg(&summary)
        .spawn()
        .expect("starts");
    let stream = (0..300)
        .find_map(|_| {
            std::thread::sleep(std::time::Duration::from_millis(10));
            UnixStream::connect(&socket).ok()
        })
        .expect("the daemon's socket comes up");
    let mut reader = BufReader::new(stream.try_clone().expect("clone"));
    let mut writer = stream;
    for line in [
        r#"{"cmd":"inject","axis":"x","amplitude_a":0.05,"frequency_hz":120}"#,
        r#"{"cmd":"set_speed","speed_rpm":2500,"accel_rpm_per_s":3000}"#,
    ] {
        writeln!(writer, "{line}").expect("send");
        let mut reply = String::new();
        reader.read_line(&mut reply).expect("reply");
        assert!(reply.contains("\"ok\":true"), "{line}: {reply}");
    }
    assert!(child.wait().expect("exits").success());
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(s["recording"]["steps_lost"], 0, "{}", s["recording"]);
    assert_eq!(s["recording"]["steps_recorded"], s["steps"]);
    assert_eq!(s["events"].as_array().expect("events").len(), 2);
    let replay_summary = dir.join("replay.json");
    let replay = run(&["--replay", file.to_str().expect("utf8")], &replay_summary);
    assert_eq!(replay["identical"], true, "{replay}");
    assert_eq!(replay["sensor_digest"], s["sensor_digest"]);
    assert_eq!(replay["steps"], s["steps"]);
    // From the keyframe of step 25000 (taken on the real-time loop, after the changes).
    let replay = run(
        &[
            "--replay",
            file.to_str().expect("utf8"),
            "--from-step",
            "27000",
        ],
        &replay_summary,
    );
    assert_eq!(replay["identical"], true, "{replay}");
    assert_eq!(replay["started_at_step"], 25000, "{replay}");

    // The same file cut short, with bytes overwritten, or not MCAP at all: a clear error each.
    let bytes = std::fs::read(&file).expect("recording");
    let cut = dir.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).expect("write");
    let mut damaged = bytes.clone();
    let middle = damaged.len() / 2;
    damaged[middle..middle + 64].fill(0);
    let corrupt = dir.join("corrupt.mcap");
    std::fs::write(&corrupt, &damaged).expect("write");
    let text = dir.join("text.mcap");
    std::fs::write(&text, "not a recording\n").expect("write");
    for (path, says) in [
        (&cut, "truncated"),
        (&corrupt, "corrupt"),
        (&text, "not an MCAP file"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
            .arg("--replay")
            .arg(path)
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{}: {err}", path.display());
        assert!(
            err.contains(says) && err.contains(&path.display().to_string()),
            "{err}"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_replay_on_another_rig_is_refused_before_it_starts() {
    let dir = scratch("rig");
    let file = dir.join("run.mcap");
    run(
        &[
            "--mode",
            "lockstep",
            "--steps",
            "200",
            "--record",
            file.to_str().expect("utf8"),
        ],
        &dir.join("s.json"),
    );
    let rig = dir.join("rig.toml");
    // The built-in rig with another unbalance, its rotor file beside it.
    let other = include_str!("../../../config/rk4-amb.toml")
        .replace("magnitude_kg_m = 2.3e-5", "magnitude_kg_m = 2.4e-5");
    std::fs::write(&rig, other).expect("rig");
    std::fs::write(
        dir.join("rk4-rotor.txt"),
        include_str!("../../../config/rk4-rotor.txt"),
    )
    .expect("rotor");
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .arg("--replay")
        .arg(&file)
        .arg("--config")
        .arg(&rig)
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("fingerprint"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
