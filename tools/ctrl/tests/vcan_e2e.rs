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
        // The first word: warning lines may follow the digest.
        .split_whitespace()
        .next()
        .expect("a digest")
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
        "300",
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
            // Under emulation on a loaded machine the daemon's start-up can take minutes.
            "--connect-timeout-s",
            "300",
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

/// Waits for the daemon's HELLO on `s` (a raw socket) and returns its run id.
fn await_hello(s: &socketcan::CanFdSocket) -> u32 {
    use socketcan::{EmbeddedFrame, Socket};
    let start = std::time::Instant::now();
    loop {
        assert!(
            start.elapsed() < std::time::Duration::from_secs(300),
            "no HELLO from the daemon"
        );
        if let Ok(f) = s.read_frame() {
            if let Ok(h) = rotorhil_protocol_can::decode_hello(f.data()) {
                return h.run_id;
            }
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
}

/// A raw socket that sees only the daemon's HELLO (blocking reads with a timeout).
fn hello_socket(iface: &str) -> socketcan::CanFdSocket {
    use socketcan::{Socket, SocketOptions};
    let s = socketcan::CanFdSocket::open(iface).expect("raw CAN socket");
    s.set_filters(&[socketcan::CanFilter::new(0x1ff, 0x7ff)])
        .expect("filter");
    s.set_nonblocking(true).expect("non-blocking");
    s
}

use rotorhil_socketcan::codec as rotorhil_protocol_can;

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn garbage_frames_on_the_bus_are_counted_and_the_loop_goes_on() {
    use socketcan::{CanFdFrame, CanFrame, EmbeddedFrame, Id, Socket, StandardId};
    // A real-time CAN FD run whose "controller" only answers the HELLO, then a raw socket
    // sends, on the command ids, 50 classic 0x200 frames that are too short and 50 that are
    // well-formed classic commands (the other layout: refused in an FD run), 20 FD commands
    // longer than 24 bytes, and 30 FD commands of another protocol version; and 100 frames
    // of an id the daemon filters out. bad_frames counts the 120, wrong_version the 30, the
    // filtered ones never reach it, none is a command, and every one of the 20 000 steps is
    // stepped.
    let iface = vcan();
    let dir = scratch("garbage");
    let summary = dir.join("s.json");
    let hello = hello_socket(&iface);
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
            "--connect-timeout-s",
            "300",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .spawn()
        .expect("rotorhild starts");
    let run_id = await_hello(&hello);
    let reply = rotorhil_protocol_can::encode_hello_reply(run_id);
    let id = |raw| Id::Standard(StandardId::new(raw).expect("11-bit id"));
    hello
        .write_frame(&CanFrame::new(id(reply.id), reply.bytes()).expect("frame"))
        .expect("write");
    wait_for(&dir.join("a.sock"));
    let s = socketcan::CanFdSocket::open(&iface).expect("raw CAN socket");
    let fd_command = |version: u8, len: usize| {
        let mut d = [0u8; 64];
        d[4] = version;
        CanFdFrame::new(id(0x210), &d[..len]).expect("FD frame")
    };
    for i in 0..100u16 {
        let short = CanFrame::new(id(0x200), &[0, 0]).expect("frame");
        let classic = CanFrame::new(id(0x200), &[i as u8, 0, 0, 0, 0, 0, 1, 0]).expect("frame");
        s.write_frame(if i % 2 == 0 { &short } else { &classic })
            .expect("write");
        s.write_frame(&CanFrame::new(id(0x123), &[1, 2, 3]).expect("frame"))
            .expect("write");
        if i < 20 {
            s.write_frame(&fd_command(1, 32)).expect("write");
        } else if i < 50 {
            s.write_frame(&fd_command(0xff, 24)).expect("write");
        }
    }
    assert!(daemon.wait().expect("exits").success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["steps"], 20_000);
    assert_eq!(v["transport"]["bad_frames"], 120, "{}", v["transport"]);
    assert_eq!(v["transport"]["wrong_version"], 30, "{}", v["transport"]);
    assert_eq!(v["transport"]["commands_received"], 0, "{}", v["transport"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn daemon_first_then_the_controller_a_second_later_leaves_no_step_unanswered() {
    // The README's order: the daemon first. It repeats its HELLO until rotorhil-ctrl, started
    // 1 s after the first HELLO, answers it; only then does step 0 go out, so every step is
    // answered.
    let iface = vcan();
    let dir = scratch("order");
    let summary = dir.join("s.json");
    let hello = hello_socket(&iface);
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
            "--connect-timeout-s",
            "300",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .stdout(Stdio::piped())
        .spawn()
        .expect("rotorhild starts");
    await_hello(&hello);
    std::thread::sleep(std::time::Duration::from_secs(1));
    let (mut ctrl, ctrl_err) =
        ready_ctrl(&["--transport", &format!("can:{iface}"), "--timeout-s", "120"]);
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
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["late_commands"], 0, "{v}");
    assert_eq!(v["transport"]["wait_timeouts"], 0, "{}", v["transport"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn a_stall_longer_than_the_wait_timeout_costs_one_late_step_not_the_run() {
    // A controller (reference controller B, in this process) that stalls 3 s on step 500 of a
    // lockstep run with --wait-timeout-s 1: the wait times out once (one late step), then the
    // daemon holds the next step instead of racing through unanswered ones, and takes the
    // controller back on its first fresh answer. Before: ~200 late steps in 0.1 s, and
    // wait_timeouts read 0.
    let iface = vcan();
    let dir = scratch("stall");
    let summary = dir.join("s.json");
    let rig = rotorhil_plant::rig::Rig::builtin_or_load(None).expect("rig");
    let spec = rotorhil_plant::controller_spec::ControllerSpec::resolve("B").expect("B");
    let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
    let max_current = rig.max_control_current_a();
    let mut ctrl = rotorhil_socketcan::ControllerCan::open(&iface, rotorhil_socketcan::Layout::Fd)
        .expect("controller socket");
    let controller = std::thread::spawn(move || {
        let mut c =
            rotorhil_rt::controller_bridge::reference_controller(&spec, step_s, max_current)
                .expect("controller");
        let (mut last, mut stalled, mut answered) = (None::<u64>, false, 0u64);
        loop {
            let f = ctrl
                .next_frame(std::time::Duration::from_secs(300), 0.0)
                .expect("a frame");
            if f.status & rotorhil_iceoryx2::STATUS_FINAL != 0 {
                return answered;
            }
            if last.is_some_and(|l| f.step <= l) {
                continue;
            }
            last = Some(f.step);
            if f.step == 500 && !stalled {
                stalled = true;
                std::thread::sleep(std::time::Duration::from_secs(3));
            }
            let (x, y) = c.step(f.amb_x_m, f.amb_y_m);
            assert!(ctrl.send(f.step, x, y));
            answered += 1;
        }
    });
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
            "1",
            "--connect-timeout-s",
            "300",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .status()
        .expect("rotorhild runs");
    assert!(d.success());
    let answered = controller.join().expect("controller thread");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["transport"]["wait_timeouts"], 1, "{}", v["transport"]);
    assert_eq!(v["late_commands"], 1, "{v}");
    assert_eq!(answered, STEPS.parse::<u64>().expect("steps"));
    assert_eq!(v["touchdown_contacts"], 0, "{}", v["sensors"]);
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
    // It waits up to 300 s: the daemon's start-up (the speed grid's matrix exponentials) takes
    // about 35 s in the emulated VM.
    let mut firmware = Command::new(&exe);
    firmware.args([iface.as_str(), "300"]);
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
            "--connect-timeout-s",
            "300",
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
        "300",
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
            // Under emulation on a loaded machine the daemon's start-up can take minutes.
            "--connect-timeout-s",
            "300",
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
    for axis in ["amb_x", "amb_y"] {
        let packed = v["sensors"]["channels"][axis]["rms_m"]
            .as_f64()
            .expect("rms");
        let every_step = w["sensors"]["channels"][axis]["rms_m"]
            .as_f64()
            .expect("rms");
        assert!(
            (packed / every_step - 1.0).abs() < 0.1,
            "{axis}: rms {packed} m packed, {every_step} m every step"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}
