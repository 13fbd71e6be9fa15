//! Real processes over a real kernel CAN stack (`vcan`). The host kernel of CI has no CAN, so
//! these run inside the throwaway VM of `tools/vcan-vm` (`.ci/run` does that), which sets
//! `ROTORHIL_VCAN`. They are `#[ignore]`d in the plain test run rather than passing silently
//! where they could not run; inside the VM they are run with `--ignored` and must pass.

use std::path::PathBuf;
use std::process::{Command, Stdio};

fn ctrl_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_rotorhil-ctrl"))
}

fn daemon_bin() -> PathBuf {
    let p = ctrl_bin().with_file_name("rotorhild");
    assert!(
        p.exists(),
        "{} is missing: build the workspace first",
        p.display()
    );
    p
}

fn vcan() -> String {
    std::env::var("ROTORHIL_VCAN")
        .expect("ROTORHIL_VCAN must name a vcan interface (run through tools/vcan-vm/run-in-vm.sh)")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorhil-vcan-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Starts `rotorhil-ctrl` and waits for its "ready" line, so the daemon's first frame is not
/// sent before the controller listens (CAN has no connection to wait on). Returns the child
/// and a thread that collects the rest of its stderr.
fn ready_ctrl(args: &[&str]) -> (std::process::Child, std::thread::JoinHandle<String>) {
    let mut c = Command::new(ctrl_bin());
    c.args(args);
    ready_child(c)
}

/// Starts a controller process and waits for the "ready" line it prints on stderr once its
/// socket is bound, returning it and a thread that collects the rest of its stderr.
fn ready_child(mut command: Command) -> (std::process::Child, std::thread::JoinHandle<String>) {
    use std::io::BufRead;
    let mut child = command
        .stderr(Stdio::piped())
        .spawn()
        .expect("the controller process starts");
    let mut lines = std::io::BufReader::new(child.stderr.take().expect("stderr"));
    let mut line = String::new();
    while !line.contains("ready") {
        line.clear();
        assert!(
            lines.read_line(&mut line).expect("read") > 0,
            "the controller process ended before it was ready"
        );
    }
    let rest = std::thread::spawn(move || {
        let mut all = String::new();
        let _ = std::io::Read::read_to_string(&mut lines, &mut all);
        all
    });
    (child, rest)
}

/// Waits until the daemon's control socket exists: by then its transport is open.
fn wait_for(path: &std::path::Path) {
    let start = std::time::Instant::now();
    while !path.exists() {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(120),
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

fn digest_of(stdout: &[u8]) -> String {
    let text = String::from_utf8_lossy(stdout).to_string();
    text.split("sensor_digest ")
        .nth(1)
        .unwrap_or_else(|| panic!("no digest in {text}"))
        .trim()
        .to_owned()
}

const STEPS: &str = "2000";

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn over_can_fd_a_controller_process_gives_the_internal_digest() {
    let iface = vcan();
    let dir = scratch("fd");
    let transport = format!("can:{iface}");
    let (mut ctrl, ctrl_err) = ready_ctrl(&[
        "--transport",
        &transport,
        "--controller",
        "B",
        "--timeout-s",
        "120",
    ]);
    let daemon = Command::new(daemon_bin())
        .args([
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--transport",
            &format!("socketcan:{iface}"),
            "--steps",
            STEPS,
            "--quiet",
            "--wait-timeout-s",
            "60",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .stdout(Stdio::piped())
        .spawn()
        .expect("rotorhild starts");
    let d = daemon.wait_with_output().expect("daemon exits");
    let c = ctrl.wait().expect("ctrl exits");
    let err = ctrl_err.join().expect("stderr");
    assert!(
        d.status.success() && c.success(),
        "daemon {:?} ctrl {err}",
        d.status
    );
    assert!(
        err.contains(&format!("answered {STEPS} frames (0 gaps")),
        "{err}"
    );
    let internal = Command::new(daemon_bin())
        .args([
            "--mode",
            "lockstep",
            "--steps",
            STEPS,
            "--quiet",
            "--control-socket",
        ])
        .arg(dir.join("b.sock"))
        .output()
        .expect("runs");
    assert_eq!(
        digest_of(&d.stdout),
        digest_of(&internal.stdout),
        "CAN FD carries f64s: the run must be the same, bit for bit"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn garbage_frames_on_the_bus_are_counted_and_the_loop_goes_on() {
    use socketcan::{CanFrame, EmbeddedFrame, Id, Socket, StandardId};
    // While a real-time run has no controller, a raw socket sends 100 command-id frames that
    // are not commands (50 too short, 50 of another version) and 100 frames of an id the
    // daemon filters out: the 100 are counted as bad, the filtered ones never reach it, and
    // every one of the 20 000 steps is stepped.
    let iface = vcan();
    let dir = scratch("garbage");
    let summary = dir.join("s.json");
    let mut daemon = Command::new(daemon_bin())
        .args([
            "--mode",
            "realtime",
            "--controller",
            "external",
            "--transport",
            &format!("socketcan:{iface}"),
            "--duration",
            "1s",
            "--quiet",
            "--fifo-priority",
            "0",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .spawn()
        .expect("rotorhild starts");
    wait_for(&dir.join("a.sock"));
    let s = socketcan::CanSocket::open(&iface).expect("raw CAN socket");
    let id = |raw| Id::Standard(StandardId::new(raw).expect("11-bit id"));
    for i in 0..100u16 {
        let short = CanFrame::new(id(0x200), &[0, 0]).expect("frame");
        let wrong_version =
            CanFrame::new(id(0x200), &[i as u8, 0, 0, 0, 0, 0, 0xff, 0]).expect("frame");
        let other = CanFrame::new(id(0x123), &[1, 2, 3]).expect("frame");
        s.write_frame(if i % 2 == 0 { &short } else { &wrong_version })
            .expect("write");
        s.write_frame(&other).expect("write");
    }
    assert!(daemon.wait().expect("exits").success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["steps"], 20_000);
    assert_eq!(v["transport"]["bad_frames"], 100, "{}", v["transport"]);
    assert_eq!(v["transport"]["commands_received"], 0, "{}", v["transport"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn a_c_firmware_speaking_raw_socketcan_levitates_the_rotor() {
    // tools/client-c/examples/raw_socketcan.c: no rotorhil library, its own PD. Every step is
    // answered in lockstep and the rotor stays off the touchdown bearing.
    let iface = vcan();
    let dir = scratch("rawc");
    let src =
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../client-c/examples/raw_socketcan.c");
    let exe = dir.join("raw_socketcan");
    let cc = Command::new(std::env::var("CC").unwrap_or_else(|_| "cc".into()))
        .args(["-O2", "-Wall", "-Wextra", "-Werror", "-o"])
        .arg(&exe)
        .arg(&src)
        .output()
        .expect("a C compiler");
    assert!(
        cc.status.success(),
        "{}",
        String::from_utf8_lossy(&cc.stderr)
    );
    let summary = dir.join("s.json");
    // The firmware first: a frame sent before it listens would be lost (CAN has no connection).
    // It waits up to 120 s: the daemon's start-up (the speed grid's matrix exponentials) takes
    // about 35 s in the emulated VM.
    let mut firmware = Command::new(&exe);
    firmware.args([iface.as_str(), "120"]);
    let (mut firmware, firmware_err) = ready_child(firmware);
    let d = Command::new(daemon_bin())
        .args([
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--transport",
            &format!("socketcan:{iface}"),
            "--steps",
            STEPS,
            "--quiet",
            "--wait-timeout-s",
            "20",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .status()
        .expect("rotorhild runs");
    let f = firmware.wait().expect("firmware exits");
    let err = firmware_err.join().expect("stderr");
    assert!(d.success() && f.success(), "daemon {d:?}, firmware {err}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["late_commands"], 0);
    assert_eq!(
        v["touchdown_contacts"], 0,
        "the rotor touched down: {}",
        v["sensors"]
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn packed_samples_every_fourth_step_levitate_with_no_late_answer() {
    // `packed=4`: a frame every 4 steps with the codes of all 4 samples since the last; the
    // controller filters all of them and answers the newest, and the daemon expects (and waits
    // in lockstep for) an answer to every 4th step only: none may count late.
    let iface = vcan();
    let dir = scratch("packed");
    let summary = dir.join("s.json");
    let (mut ctrl, ctrl_err) = ready_ctrl(&[
        "--transport",
        &format!("can:{iface},packed"),
        "--timeout-s",
        "120",
    ]);
    let d = Command::new(daemon_bin())
        .args([
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--transport",
            &format!("socketcan:{iface},packed=4"),
            "--steps",
            STEPS,
            "--quiet",
            "--wait-timeout-s",
            "60",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .status()
        .expect("rotorhild runs");
    let c = ctrl.wait().expect("ctrl exits");
    let err = ctrl_err.join().expect("stderr");
    assert!(d.success() && c.success(), "daemon {d:?} ctrl {err}");
    let published = STEPS.parse::<u64>().expect("steps").div_ceil(4);
    assert!(
        err.contains(&format!("answered {published} frames (0 gaps")),
        "{err}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["late_commands"], 0, "{v}");
    assert_eq!(
        v["transport"]["frames_published"],
        published + 1,
        "and the final frame"
    );
    assert_eq!(v["transport"]["commands_received"], published);
    // The same lift-off with the controller in-process every step: a 4-step hold barely
    // changes a 30 Hz loop, so the AMB sensor's rms stays within 10 % of it.
    let internal_summary = dir.join("internal.json");
    let internal = Command::new(daemon_bin())
        .args(["--mode", "lockstep", "--steps", STEPS, "--quiet"])
        .arg("--control-socket")
        .arg(dir.join("b.sock"))
        .arg("--summary-json")
        .arg(&internal_summary)
        .status()
        .expect("runs");
    assert!(internal.success());
    let w: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&internal_summary).expect("summary"))
            .expect("JSON");
    for axis in ["amb_sensor_x", "amb_sensor_y"] {
        let packed = v["sensors"][axis]["rms_m"].as_f64().expect("rms");
        let every_step = w["sensors"][axis]["rms_m"].as_f64().expect("rms");
        assert!(
            (packed / every_step - 1.0).abs() < 0.1,
            "{axis}: rms {packed} m packed, {every_step} m every step"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}
