//! `rotorhil ctl fault` / `ctl clear-fault` against a running daemon: a fault lands and is
//! logged in the run's events (its duration's end too), a request the daemon refuses exits 1
//! with the daemon's message and is counted in the summary, one `ctl` cannot even parse never
//! reaches the daemon, and the run goes on to its end.

mod common;

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn ctl(socket: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .arg("ctl")
        .arg("--socket")
        .arg(socket)
        .args(args)
        .output()
        .expect("rotorhil runs")
}

#[test]
fn faults_from_ctl_land_are_logged_and_refusals_are_counted() {
    let dir = common::scratch("ctlfault");
    let socket = dir.join("c.sock");
    let summary = dir.join("s.json");
    let mut daemon = Command::new(common::daemon())
        .args(["--mode", "realtime", "--duration", "4s", "--quiet"])
        .args(["--fifo-priority", "0", "--no-mlock"])
        .arg("--control-socket")
        .arg(&socket)
        .arg("--summary-json")
        .arg(&summary)
        .stdout(Stdio::null())
        .spawn()
        .expect("rotorhild starts");
    let deadline = Instant::now() + Duration::from_secs(20);
    while !socket.exists() {
        assert!(Instant::now() < deadline, "no control socket");
        std::thread::sleep(Duration::from_millis(20));
    }
    let ok = ctl(
        &socket,
        &[
            "fault",
            "sensor_offset",
            "channel=amb_x",
            "offset_m=1e-5",
            "--duration-s",
            "0.2",
        ],
    );
    let text = String::from_utf8_lossy(&ok.stdout);
    assert!(
        ok.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let reply: serde_json::Value = serde_json::from_str(&text).expect("reply");
    let at = reply["applied_at_step"].as_u64().expect("step");
    let ok = ctl(&socket, &["fault", "drop_frames", "fraction=0.5"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );

    // Refused by the daemon: its message, exit 1.
    let no = ctl(
        &socket,
        &["fault", "amplifier_bandwidth", "bandwidth_hz=10000"],
    );
    let err = String::from_utf8_lossy(&no.stderr);
    assert_eq!(no.status.code(), Some(1), "{err}");
    assert!(err.contains("refused") && err.contains("Nyquist"), "{err}");
    // A channel is the rig's to know: the daemon refuses one it does not have, listing its own.
    let no = ctl(&socket, &["fault", "sensor_stuck", "channel=amb_z"]);
    let err = String::from_utf8_lossy(&no.stderr);
    assert_eq!(no.status.code(), Some(1), "{err}");
    assert!(
        err.contains("amb_z") && err.contains("amb_x, amb_y, disk_x, disk_y"),
        "{err}"
    );
    // Refused by ctl itself (the one parser of --fault-at): never sent.
    for (args, named) in [
        (&["fault", "sensor_stuck", "channel="][..], "channel"),
        (
            &["fault", "power_loss", "--duration-s", "-1"][..],
            "--duration-s -1",
        ),
        (&["clear-fault", "sensor_stuck"][..], "needs channel="),
        (&["fault", "warp"][..], "warp"),
    ] {
        let no = ctl(&socket, args);
        let err = String::from_utf8_lossy(&no.stderr);
        assert_eq!(no.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains(named), "{args:?}: {err}");
    }
    std::thread::sleep(Duration::from_millis(400));
    let ok = ctl(&socket, &["clear-fault", "all"]);
    assert!(
        ok.status.success(),
        "{}",
        String::from_utf8_lossy(&ok.stderr)
    );
    let status = daemon.wait().expect("daemon ends");
    assert!(status.success(), "{status}");
    let s: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary).expect("summary")).expect("json");
    let events = s["events"].as_array().expect("events");
    let find = |event: &str, fault: &str| {
        events
            .iter()
            .filter(|e| e["event"] == event && e["fault"] == fault)
            .map(|e| e["step"].as_u64().expect("step"))
            .collect::<Vec<_>>()
    };
    assert_eq!(find("fault", "sensor_offset"), [at]);
    assert_eq!(
        find("clear_fault", "sensor_offset"),
        [at + 4000],
        "0.2 s later"
    );
    assert_eq!(find("fault", "drop_frames").len(), 1);
    assert_eq!(find("clear_fault", "all").len(), 1);
    assert_eq!(s["faults"]["applied"], 2, "{}", s["faults"]);
    assert_eq!(s["faults"]["cleared"], 2, "{}", s["faults"]);
    // The bandwidth at Nyquist and the channel the rig does not have.
    assert_eq!(s["faults"]["refused"], 2, "{}", s["faults"]);
    assert!(s["faults"]["dropped_frames"].as_u64().expect("dropped") > 0);
    assert_eq!(s["rejected_control_lines"], 2);
    std::fs::remove_dir_all(&dir).ok();
}
