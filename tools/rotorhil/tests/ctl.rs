//! `rotorhil ctl` against fake daemons (issue 9 items 3 and 10): it finds the daemon's
//! per-instance default socket from the same rig and prefix, and it never hangs.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixListener;
use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use rotorhil_rt::control::socket_path::{
    bind_socket, current_uid, default_socket_path_for, prepare_socket_dir,
};

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rotorhil-ctl-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn ctl() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rotorhil"));
    c.arg("ctl");
    c
}

#[test]
fn timeout_s_must_be_a_positive_finite_number_of_at_most_a_day() {
    // Issue 9 item 4's kind: a float that Duration cannot hold must not panic.
    for bad in ["inf", "NaN", "0", "-1", "1e300", "86401"] {
        let out = ctl()
            .args(["--socket", "/nonexistent.sock", "--timeout-s", bad, "stats"])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{bad}: {err}");
        assert!(
            err.contains(&format!("--timeout-s {}", bad.parse::<f64>().expect("f64")))
                && err.contains("above 0 and at most 86400"),
            "{bad}: {err}"
        );
    }
}

#[test]
fn a_daemon_that_never_answers_is_given_up_on_after_the_timeout() {
    // Issue 9 item 3: `rotorhil ctl` had no timeout and hung.
    let dir = scratch("mute");
    let path = dir.join("mute.sock");
    let listener = UnixListener::bind(&path).expect("binds");
    let holder = std::thread::spawn(move || {
        let (s, _) = listener.accept().expect("accepts");
        std::thread::sleep(Duration::from_secs(5));
        drop(s);
    });
    let started = Instant::now();
    let mut child = ctl()
        .arg("--socket")
        .arg(&path)
        .args(["--timeout-s", "0.5", "stats"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("runs");
    let status = loop {
        if let Some(s) = child.try_wait().expect("child") {
            break s;
        }
        if started.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            panic!("rotorhil ctl still waiting after 30 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let out = child.wait_with_output().expect("output");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!status.success());
    assert!(err.contains("did not answer within 0.5 s"), "{err}");
    holder.join().expect("holder");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_missing_daemon_is_a_clear_error_naming_the_socket() {
    let out = ctl()
        .args(["--socket", "/nonexistent/rotorhil.sock", "stats"])
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("cannot connect to rotorhild at /nonexistent/rotorhil.sock"),
        "{err}"
    );
}

#[test]
fn ctl_finds_the_daemons_default_socket_from_the_rig_and_prefix() {
    // Issue 9 item 10: one function gives the daemon's and the client's default path.
    let dir = scratch("default");
    let xdg = dir.join("xdg");
    std::fs::create_dir(&xdg).expect("xdg");
    let prefix = format!("ctlcli{}", std::process::id());
    let path = default_socket_path_for(current_uid(), Some(xdg.clone().into()), "rk4", &prefix)
        .expect("default path");
    prepare_socket_dir(path.parent().expect("dir")).expect("socket dir");
    let socket = bind_socket(&path).expect("binds");
    let server = std::thread::spawn(move || {
        let (s, _) = socket.listener.accept().expect("accepts");
        let mut line = String::new();
        BufReader::new(&s).read_line(&mut line).expect("request");
        (&s).write_all(b"{\"ok\":true,\"stats\":{\"step\":42}}\n")
            .expect("reply");
        drop(socket);
        line
    });
    let out = ctl()
        .args(["--iceoryx2-prefix", &prefix, "stats"])
        .env("XDG_RUNTIME_DIR", &xdg)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("\"step\": 42"));
    assert_eq!(server.join().expect("server").trim(), r#"{"cmd":"stats"}"#);
    std::fs::remove_dir_all(dir).ok();
}
