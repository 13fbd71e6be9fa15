//! The daemon's control socket under hostile and careless use (issue 9 items 1, 3, 8, 10, 15):
//! clients that never read or stall mid-line cannot hold up the exit, `stats` is fresh, the
//! default socket is per instance in the runtime directory, and a file at the socket path is
//! never replaced.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::fs::{MetadataExt, PermissionsExt};
use std::os::unix::net::UnixStream;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use rotorhil_rt::control::socket_path::{current_uid, default_socket_path_for};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rotorhild-ctl-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn daemon() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rotorhild"));
    c.args(["--quiet", "--fifo-priority", "0", "--no-mlock"]);
    c
}

/// Connects once the daemon's socket is up (its plant takes a while to build).
fn connect(path: &Path, child: &mut Child) -> UnixStream {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        if let Ok(s) = UnixStream::connect(path) {
            s.set_read_timeout(Some(Duration::from_secs(30)))
                .expect("timeout");
            return s;
        }
        if let Some(status) = child.try_wait().expect("child") {
            panic!("the daemon exited before its socket came up: {status}");
        }
        assert!(Instant::now() < deadline, "no socket at {}", path.display());
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn ask(stream: &UnixStream, line: &str) -> serde_json::Value {
    let mut w = stream;
    writeln!(w, "{line}").expect("send");
    let mut reply = String::new();
    BufReader::new(stream).read_line(&mut reply).expect("reply");
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("{e}: `{reply}`"))
}

/// Waits for the child at most `limit`; kills it (and fails) if it is still running then.
fn exits_within(child: &mut Child, limit: Duration) -> ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(status) = child.try_wait().expect("child") {
            return status;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "the daemon was still running {} s after its run should have ended",
                limit.as_secs()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

fn interrupt(child: &Child) {
    let ok = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(ok.success());
}

#[test]
fn clients_that_never_read_or_stall_mid_line_do_not_hold_up_the_exit() {
    // Issue 9 item 3: a 4 s run with a client that never read was still alive at 17 s.
    let dir = scratch("stall");
    let socket = dir.join("ctl.sock");
    let summary = dir.join("s.json");
    let mut child = daemon()
        .args(["--mode", "realtime", "--duration", "3s"])
        .arg("--control-socket")
        .arg(&socket)
        .arg("--summary-json")
        .arg(&summary)
        .spawn()
        .expect("starts");
    let deaf = connect(&socket, &mut child);
    let half = connect(&socket, &mut child);
    let asker = connect(&socket, &mut child);
    // Item 1: the value that crashed the plant is refused with its range.
    let huge = ask(&asker, r#"{"cmd":"set_unbalance","magnitude_kg_m":1e308}"#);
    assert!(
        huge["error"]
            .as_str()
            .is_some_and(|e| e.contains("magnitude_kg_m = 1e308: expected 0 to")),
        "{huge}"
    );
    let bad_utf8 = {
        (&asker).write_all(b"\xff\xff\n").expect("send");
        let mut reply = String::new();
        BufReader::new(&asker).read_line(&mut reply).expect("reply");
        reply
    };
    assert!(bad_utf8.contains("not valid UTF-8"), "{bad_utf8}");
    (&half).write_all(br#"{"cmd":"sta"#).expect("half a line");
    deaf.set_nonblocking(true).expect("nonblocking");
    let requests = "{\"cmd\":\"stats\"}\n".repeat(1000);
    let (mut refused, mut sent) = (0, 0);
    while refused < 50 {
        match (&deaf).write(requests.as_bytes()) {
            Ok(n) => {
                sent += n;
                refused = 0;
            }
            Err(_) => {
                refused += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
    assert!(sent > 0, "the deaf client sent its requests");
    let status = exits_within(&mut child, Duration::from_secs(60));
    assert!(status.success(), "{status}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    assert_eq!(
        s["rejected_control_lines"], 2,
        "{}",
        s["rejected_control_lines"]
    );
    assert!(!socket.exists(), "the socket is removed at exit");
    drop((deaf, half, asker));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn stats_after_a_quiet_lockstep_segment_is_the_newest_snapshot() {
    // Issue 9 item 15: `stats` answered the oldest unread snapshot (sim_time_s 0.25 at 10 s).
    let dir = scratch("fresh");
    let socket = dir.join("ctl.sock");
    let mut child = daemon()
        .args(["--mode", "lockstep", "--steps", "100000000"])
        .arg("--control-socket")
        .arg(&socket)
        .stdout(Stdio::null())
        .spawn()
        .expect("starts");
    let c = connect(&socket, &mut child);
    // A change that changes nothing (the AMB is on) tells the step the loop is at.
    let step_now = || {
        ask(&c, r#"{"cmd":"amb","enabled":true}"#)["applied_at_step"]
            .as_u64()
            .expect("applied_at_step")
    };
    // A quiet segment of at least 10 s simulated (200 000 steps) with no request at all; on a
    // slow machine the segment is waited for in several rounds.
    let deadline = Instant::now() + Duration::from_secs(300);
    std::thread::sleep(Duration::from_secs(3));
    let mut now = step_now();
    while now < 200_000 {
        assert!(
            Instant::now() < deadline,
            "the loop reached only step {now}"
        );
        std::thread::sleep(Duration::from_secs(2));
        now = step_now();
    }
    let stats = ask(&c, r#"{"cmd":"stats"}"#);
    let step = stats["stats"]["step"].as_u64().expect("step");
    // Snapshots are published every 5000 steps: the one answered is at most one interval old.
    assert!(
        step + 10_000 >= now,
        "stats answered step {step} while the loop was at {now}"
    );
    let sim_time_s = stats["stats"]["sim_time_s"].as_f64().expect("sim_time_s");
    assert!((sim_time_s - step as f64 * 50e-6).abs() < 1e-3, "{stats}");
    interrupt(&child);
    assert!(exits_within(&mut child, Duration::from_secs(60)).success());
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_default_socket_is_per_instance_in_a_private_runtime_directory() {
    // Issue 9 item 10: a fixed /tmp/rotorhil-rk4.sock let any user squat it and runs collide.
    let dir = scratch("default");
    let xdg = dir.join("xdg");
    std::fs::create_dir(&xdg).expect("xdg");
    std::fs::set_permissions(&xdg, std::fs::Permissions::from_mode(0o700)).expect("mode");
    let prefix = format!("ctltest{}", std::process::id());
    let expected = default_socket_path_for(current_uid(), Some(xdg.clone().into()), "rk4", &prefix)
        .expect("a default path");
    assert!(expected.ends_with(format!("rotorhil/rk4-{prefix}.sock")));
    let start = || {
        daemon()
            .args(["--mode", "lockstep", "--steps", "100000000"])
            .args(["--iceoryx2-prefix", &prefix])
            .env("XDG_RUNTIME_DIR", &xdg)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("starts")
    };
    let mut first = start();
    let c = connect(&expected, &mut first);
    assert_eq!(ask(&c, r#"{"cmd":"stats"}"#)["ok"], true);
    let m = std::fs::symlink_metadata(&expected).expect("socket");
    assert_eq!(m.permissions().mode() & 0o777, 0o600);
    let d = std::fs::symlink_metadata(expected.parent().expect("dir")).expect("dir");
    assert_eq!(d.uid(), current_uid());
    assert_eq!(
        d.permissions().mode() & 0o022,
        0,
        "{:o}",
        d.permissions().mode()
    );
    // A second instance with the same rig and prefix is refused, and leaves the socket alone.
    let second = start().wait_with_output().expect("runs");
    let err = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success());
    assert!(
        err.contains(&format!(
            "another daemon is serving on {}",
            expected.display()
        )),
        "{err}"
    );
    assert_eq!(
        ask(&c, r#"{"cmd":"stats"}"#)["ok"],
        true,
        "the first one still serves"
    );
    interrupt(&first);
    assert!(exits_within(&mut first, Duration::from_secs(60)).success());
    assert!(!expected.exists(), "the socket is removed at exit");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_file_at_the_socket_path_is_refused_and_left_as_it_was() {
    // Issue 9 item 8: the stale-socket check deleted whatever file was at the path.
    let dir = scratch("file");
    let file = dir.join("notes.txt");
    std::fs::write(&file, "not a socket").expect("file");
    let link = dir.join("link.sock");
    std::os::unix::fs::symlink(&file, &link).expect("symlink");
    for (path, says) in [(&file, "is a regular file"), (&link, "is a symbolic link")] {
        let out = daemon()
            .args(["--mode", "lockstep", "--steps", "10"])
            .arg("--control-socket")
            .arg(path)
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{err}");
        assert!(err.contains(says) && err.contains("refusing"), "{err}");
    }
    assert_eq!(
        std::fs::read_to_string(&file).expect("kept"),
        "not a socket"
    );
    assert!(std::fs::symlink_metadata(&link)
        .expect("kept")
        .file_type()
        .is_symlink());
    std::fs::remove_dir_all(dir).ok();
}
