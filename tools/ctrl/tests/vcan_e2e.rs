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

/// A rig file of the repository.
fn config(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../config")
        .join(name)
}

/// The digest of `STEPS` lockstep steps of `rig` with the daemon's internal controller
/// `controller` (B or a controller file), behind the CAN codec of `layout` ("" for none,
/// `can-loopback,classic` for classic CAN's frames), computed once per rig, controller and
/// layout.
fn internal_digest(rig: &std::path::Path, controller: &str, layout: &str) -> String {
    use std::collections::HashMap;
    use std::sync::{Mutex, OnceLock};
    type Digests = Mutex<HashMap<(PathBuf, String, String), String>>;
    static DONE: OnceLock<Digests> = OnceLock::new();
    let key = (rig.to_owned(), controller.to_owned(), layout.to_owned());
    if let Some(d) = DONE
        .get_or_init(Default::default)
        .lock()
        .expect("lock")
        .get(&key)
    {
        return d.clone();
    }
    let dir = scratch("internal");
    let mut c = Command::new(daemon_bin());
    c.args([
        "--mode", "lockstep", "--steps", STEPS, "--quiet", "--config",
    ])
    .arg(rig)
    .args(["--controller", &format!("internal:{controller}")]);
    if !layout.is_empty() {
        c.args(["--transport", layout]);
    }
    let internal = c
        .arg("--control-socket")
        .arg(dir.join("b.sock"))
        .output()
        .expect("runs");
    assert!(
        internal.status.success(),
        "{}",
        String::from_utf8_lossy(&internal.stderr)
    );
    let d = digest_of(&internal.stdout);
    std::fs::remove_dir_all(dir).ok();
    DONE.get_or_init(Default::default)
        .lock()
        .expect("lock")
        .insert(key, d.clone());
    d
}

/// Over CAN (`layout` "" for CAN FD, ",classic"), rotorhil-ctrl with `controller` on `rig`
/// (the rig file gives it the manifest the daemon's HELLO_MANIFEST must announce) gives the
/// digest of the daemon's own controller on that rig behind the same codec, bit for bit: CAN
/// FD carries f64s, in as many frames per step as the rig needs, so that is the internal run
/// itself; classic CAN carries codes and 0.1 mA currents, as `--transport can-loopback,classic`.
fn over_can_a_controller_process_gives_the_internal_digest_of(
    rig: &std::path::Path,
    controller: &str,
    layout: &str,
) {
    let iface = vcan();
    let dir = scratch("digest");
    let rig_arg = rig.to_str().expect("a UTF-8 path");
    let (mut ctrl, ctrl_err) = ready_ctrl(&[
        "--transport",
        &format!("can:{iface}{layout}"),
        "--config",
        rig_arg,
        "--controller",
        controller,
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
            &format!("socketcan:{iface}{layout}"),
            "--steps",
            STEPS,
            "--quiet",
            "--wait-timeout-s",
            "60",
            // Under emulation on a loaded machine the daemon's start-up can take minutes.
            "--connect-timeout-s",
            "300",
            "--config",
            rig_arg,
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
    let reference = if layout.is_empty() {
        internal_digest(rig, controller, "")
    } else {
        internal_digest(rig, controller, &format!("can-loopback{layout}"))
    };
    assert_eq!(
        digest_of(&d.stdout),
        reference,
        "{}{layout}: the run must be the in-process one behind the same codec, bit for bit",
        rig.display()
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn over_can_fd_a_controller_process_gives_the_internal_digest() {
    over_can_a_controller_process_gives_the_internal_digest_of(&config("rk4-amb.toml"), "B", "");
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn over_can_fd_a_controller_process_gives_the_internal_digest_on_the_two_amb_rig() {
    // 6 sensors and 4 axes: two FD parts per step, a 48-byte command; controller B2 per axis.
    over_can_a_controller_process_gives_the_internal_digest_of(
        &config("rk4-two-amb.toml"),
        "B2",
        "",
    );
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn over_classic_can_a_controller_process_gives_the_codec_loopback_digest() {
    over_can_a_controller_process_gives_the_internal_digest_of(
        &config("rk4-amb.toml"),
        "B",
        ",classic",
    );
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn over_classic_can_a_controller_process_gives_the_codec_loopback_digest_on_the_two_amb_rig() {
    // 3 sensor frames, 2 current frames and 2 command frames a step.
    over_can_a_controller_process_gives_the_internal_digest_of(
        &config("rk4-two-amb.toml"),
        "B2",
        ",classic",
    );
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
    // longer than 24 bytes, 30 FD commands of another protocol version and 10 of 3 axes (the
    // rig has 2); and 100 frames of an id the daemon filters out. bad_frames counts the 120,
    // wrong_version the 30, wrong_axis_count the 10, the filtered ones never reach it, none is
    // a command, and every one of the 20 000 steps is stepped.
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
    // An FD command header: version (byte 4) and axis count (byte 5; the rig has 2).
    let fd_command = |version: u8, axes: u8, len: usize| {
        let mut d = [0u8; 64];
        d[4] = version;
        d[5] = axes;
        CanFdFrame::new(id(0x210), &d[..len]).expect("FD frame")
    };
    let v2 = rotorhil_protocol_can::PROTOCOL_VERSION;
    for i in 0..100u16 {
        let short = CanFrame::new(id(0x200), &[0, 0]).expect("frame");
        let classic = CanFrame::new(id(0x200), &[i as u8, 0, 0, 0, 0, 0, 1, 0]).expect("frame");
        s.write_frame(if i % 2 == 0 { &short } else { &classic })
            .expect("write");
        s.write_frame(&CanFrame::new(id(0x123), &[1, 2, 3]).expect("frame"))
            .expect("write");
        if i < 20 {
            s.write_frame(&fd_command(v2, 2, 32)).expect("write");
        } else if i < 50 {
            s.write_frame(&fd_command(0xff, 2, 24)).expect("write");
        } else if i < 60 {
            s.write_frame(&fd_command(v2, 3, 24)).expect("write");
        }
    }
    assert!(daemon.wait().expect("exits").success());
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["steps"], 20_000);
    assert_eq!(v["transport"]["bad_frames"], 120, "{}", v["transport"]);
    assert_eq!(v["transport"]["wrong_version"], 30, "{}", v["transport"]);
    assert_eq!(v["transport"]["wrong_axis_count"], 10, "{}", v["transport"]);
    assert_eq!(v["rejected_commands"]["protocol_version"], 30, "{v}");
    assert_eq!(v["rejected_commands"]["axis_count"], 10, "{v}");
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
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let mut ctrl =
        rotorhil_socketcan::ControllerCan::open(&iface, rotorhil_socketcan::Layout::Fd, &manifest)
            .expect("controller socket");
    let controller = std::thread::spawn(move || {
        let mut c =
            rotorhil_rt::controller_bridge::reference_controller(&spec, step_s, max_current)
                .expect("controller");
        let (mut last, mut stalled, mut answered) = (None::<u64>, false, 0u64);
        loop {
            let f = ctrl
                .next_frame(std::time::Duration::from_secs(300))
                .expect("no refusal")
                .expect("a frame");
            if f.status & rotorhil_client::STATUS_FINAL != 0 {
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
            // The built-in rig's manifest: sensors 0 and 1 are the AMB's x and y.
            let (x, y) = c.step(f.sensor_m[0], f.sensor_m[1]);
            ctrl.send(f.step, &[x, y]).expect("sent");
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

/// tools/client-c/examples/raw_socketcan.c on `rig`: no rotorhil library, its own PD, the
/// frames laid out from the HELLO_MANIFEST's counts. Every step is answered in lockstep and
/// the rotor stays off the touchdown bearings.
fn a_c_firmware_speaking_raw_socketcan_levitates_the_rotor_of(rig: &std::path::Path) {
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
            "--config",
        ])
        .arg(rig)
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
    assert_eq!(v["late_commands"], 0, "{}: {v}", rig.display());
    assert_eq!(
        v["touchdown_contacts"], 0,
        "the rotor touched down: {}",
        v["sensors"]
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn a_c_firmware_speaking_raw_socketcan_levitates_the_rotor() {
    a_c_firmware_speaking_raw_socketcan_levitates_the_rotor_of(&config("rk4-amb.toml"));
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn a_c_firmware_speaking_raw_socketcan_levitates_the_two_amb_rotor() {
    // Two FD sensor frames a step (6 sensors, 4 axes), one 48-byte command.
    a_c_firmware_speaking_raw_socketcan_levitates_the_rotor_of(&config("rk4-two-amb.toml"));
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

/// A raw socket on `iface` (non-blocking, every id).
fn raw_socket(iface: &str) -> socketcan::CanFdSocket {
    use socketcan::Socket;
    let s = socketcan::CanFdSocket::open(iface).expect("raw CAN socket");
    s.set_nonblocking(true).expect("non-blocking");
    s
}

fn classic(id: u16, data: &[u8]) -> socketcan::CanFrame {
    use socketcan::EmbeddedFrame;
    let id = socketcan::Id::Standard(socketcan::StandardId::new(id).expect("11-bit id"));
    socketcan::CanFrame::new(id, data).expect("a classic frame")
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn a_version_1_daemon_is_refused_by_the_controller_with_the_protocol_version() {
    // A version-1 daemon on the bus (a raw socket sending version 1's HELLO every 100 ms):
    // rotorhil-ctrl stops at once, naming the version, instead of timing out.
    use socketcan::Socket;
    let iface = vcan();
    let (mut ctrl, ctrl_err) =
        ready_ctrl(&["--transport", &format!("can:{iface}"), "--timeout-s", "120"]);
    let s = raw_socket(&iface);
    let start = std::time::Instant::now();
    let status = loop {
        // Version 1's HELLO: version 1, layout FD, stride 1, run id 7.
        s.write_frame(&classic(0x1ff, &[1, 0, 1, 0, 7, 0, 0, 0]))
            .expect("write");
        if let Some(status) = ctrl.try_wait().expect("try_wait") {
            break status;
        }
        assert!(
            start.elapsed() < std::time::Duration::from_secs(60),
            "rotorhil-ctrl did not refuse the version-1 HELLO"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    let err = ctrl_err.join().expect("stderr");
    assert!(!status.success(), "{err}");
    assert!(
        err.contains("CAN protocol version 1") && err.contains("speaks 2"),
        "{err}"
    );
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn a_version_1_controller_is_refused_counted_and_the_run_is_untouched() {
    // Beside rotorhil-ctrl, a version-1 controller on the bus (a raw socket) answers the HELLO
    // with version 1's HELLO_REPLY and sends five version-1 CAN FD commands (version byte 1):
    // the daemon counts all six in wrong_version and rejected_commands.protocol_version, never
    // takes them as answers, and the run's digest is the internal controller's.
    use socketcan::{CanFdFrame, EmbeddedFrame, Id, Socket, StandardId};
    let iface = vcan();
    let dir = scratch("v1");
    let summary = dir.join("s.json");
    let hello = hello_socket(&iface);
    let (mut ctrl, ctrl_err) = ready_ctrl(&[
        "--transport",
        &format!("can:{iface}"),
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
    let run_id = await_hello(&hello);
    let mut reply = [0u8; 8];
    reply[0] = 1;
    reply[4..].copy_from_slice(&run_id.to_le_bytes());
    hello.write_frame(&classic(0x2ff, &reply)).expect("write");
    let id = Id::Standard(StandardId::new(0x210).expect("11-bit id"));
    for step in 0..5u32 {
        // Version 1's FD command: step, version 1, then x and y currents.
        let mut d = [0u8; 24];
        d[..4].copy_from_slice(&step.to_le_bytes());
        d[4] = 1;
        hello
            .write_frame(&CanFdFrame::new(id, &d).expect("FD frame"))
            .expect("write");
    }
    let d = daemon.wait_with_output().expect("daemon exits");
    let c = ctrl.wait().expect("ctrl exits");
    let err = ctrl_err.join().expect("stderr");
    assert!(
        d.status.success() && c.success(),
        "daemon {:?} ctrl {err}",
        d.status
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(v["transport"]["wrong_version"], 6, "{}", v["transport"]);
    assert_eq!(v["rejected_commands"]["protocol_version"], 6, "{v}");
    assert_eq!(v["late_commands"], 0, "{v}");
    assert_eq!(
        digest_of(&d.stdout),
        internal_digest(&config("rk4-amb.toml"), "B", ""),
        "the version-1 frames changed nothing"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
#[ignore = "needs vcan: run through tools/vcan-vm/run-in-vm.sh (CI does)"]
fn a_controller_of_another_rig_file_refuses_the_daemons_manifest() {
    // The daemon runs the built-in rig; rotorhil-ctrl is given the two-AMB rig file. Its
    // manifest id differs from the one HELLO_MANIFEST announces: it stops with both ids and
    // the hint, without answering the HELLO.
    let iface = vcan();
    let dir = scratch("manifest");
    let rig = config("rk4-two-amb.toml");
    let (mut ctrl, ctrl_err) = ready_ctrl(&[
        "--transport",
        &format!("can:{iface}"),
        "--config",
        rig.to_str().expect("a UTF-8 path"),
        "--controller",
        config("controller-b2.toml").to_str().expect("a UTF-8 path"),
        "--timeout-s",
        "300",
    ]);
    let mut daemon = Command::new(daemon_bin())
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
            "--connect-timeout-s",
            "300",
        ])
        .arg("--control-socket")
        .arg(dir.join("a.sock"))
        .stdout(Stdio::null())
        .spawn()
        .expect("rotorhild starts");
    let c = ctrl.wait().expect("ctrl exits");
    daemon.kill().expect("stop the daemon");
    daemon.wait().expect("reaped");
    let err = ctrl_err.join().expect("stderr");
    assert!(!c.success(), "{err}");
    let ours = rotorhil_plant::manifest::manifest(
        &rotorhil_plant::rig::Rig::builtin_or_load(Some(&rig)).expect("rig"),
    );
    let daemons =
        rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin().expect("rig"));
    assert!(
        err.contains(&format!("the daemon runs manifest {:#010x}", daemons.id))
            && err.contains(&format!("gives {:#010x}", ours.id))
            && err.contains("same rig file"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
