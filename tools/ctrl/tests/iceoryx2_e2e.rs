//! Real processes over real iceoryx2 shared memory: `rotorhild` and `rotorhil-ctrl` (or a raw
//! client in this process), each run under its own iceoryx2 prefix so parallel tests never meet.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rotorhil_iceoryx2::{
    AnswerTracker, CommandFrame, ControllerClient, Endpoint, FrameKind, WaitMode,
};

/// The tests start real-time daemons and busy controllers: one at a time, so that none of
/// them measures the others' load (a 2-core machine).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn ctrl_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_rotorhil-ctrl"))
}

/// `rotorhild` is built beside `rotorhil-ctrl` by `cargo test --workspace` (it is another
/// package's binary, so cargo gives no variable for it).
fn daemon_bin() -> PathBuf {
    let p = ctrl_bin().with_file_name("rotorhild");
    assert!(
        p.exists(),
        "{} is missing: run the workspace's tests (cargo test --workspace)",
        p.display()
    );
    p
}

fn prefix(name: &str) -> String {
    format!("rhtest{}{name}", std::process::id())
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorhil-e2e-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn daemon(args: &[&str], prefix: &str, dir: &Path) -> Child {
    Command::new(daemon_bin())
        .args(args)
        .args(["--quiet", "--iceoryx2-prefix", prefix, "--control-socket"])
        .arg(dir.join("ctl.sock"))
        .arg("--summary-json")
        .arg(dir.join("summary.json"))
        .stdout(Stdio::null())
        .spawn()
        .expect("rotorhild starts")
}

fn ctrl(prefix: &str) -> Child {
    ctrl_waiting(prefix, "hybrid")
}

/// `rotorhil-ctrl` waiting for frames by `wait` (`--wait`).
fn ctrl_waiting(prefix: &str, wait: &str) -> Child {
    Command::new(ctrl_bin())
        .args([
            "--controller",
            "B",
            "--iceoryx2-prefix",
            prefix,
            "--timeout-s",
            "20",
            "--wait",
            wait,
        ])
        .stderr(Stdio::piped())
        .spawn()
        .expect("rotorhil-ctrl starts")
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary"))
        .expect("JSON")
}

fn internal_digest(steps: &str) -> String {
    let out = Command::new(daemon_bin())
        .args([
            "--mode",
            "lockstep",
            "--steps",
            steps,
            "--quiet",
            "--control-socket",
        ])
        .arg(scratch("internal").join("ctl.sock"))
        .output()
        .expect("runs");
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    text.split("sensor_digest ")
        .nth(1)
        .expect("digest printed")
        // The first word: warning lines may follow the digest.
        .split_whitespace()
        .next()
        .expect("a digest")
        .to_owned()
}

#[test]
fn a_controller_process_over_shared_memory_gives_the_internal_digest() {
    let _serial = serial();
    let internal = internal_digest("20000");
    // Every wait mode on both ends (the deprecated --busy-poll is --wait spin): how the ends
    // wait changes the speed, never a bit of the run.
    let cases: [(&[&str], &str); 5] = [
        (&["--wait", "block"], "block"),
        (&["--wait", "spin"], "spin"),
        (&["--wait", "hybrid"], "hybrid"),
        (&["--wait", "hybrid:3us"], "hybrid:3us"),
        (&["--busy-poll"], "spin"),
    ];
    for (i, (daemon_wait, ctrl_wait)) in cases.into_iter().enumerate() {
        let case = format!("{} / {ctrl_wait}", daemon_wait.join(" "));
        let dir = scratch(&format!("digest-{i}"));
        let p = prefix(&format!("d{i}"));
        let mut args = vec![
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--steps",
            "20000",
        ];
        args.extend_from_slice(daemon_wait);
        let mut d = daemon(&args, &p, &dir);
        let c = ctrl_waiting(&p, ctrl_wait);
        assert!(d.wait().expect("daemon exits").success(), "{case}");
        let out = c.wait_with_output().expect("ctrl exits");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{case}: {err}");
        assert!(
            err.contains("answered 20000 frames (0 gaps"),
            "{case}: {err}"
        );
        let s = summary(&dir);
        assert_eq!(
            s["sensor_digest"].as_str().expect("digest"),
            internal,
            "{case}"
        );
        assert_eq!(s["late_commands"], 0, "{case}");
        // The answer to the last frame may arrive after the daemon has stopped listening.
        let received = s["transport"]["commands_received"].as_u64().expect("count");
        assert!(
            (19_999..=20_000).contains(&received),
            "{case}: received {received}"
        );
        // The controller stamps its sends: its response time is sampled with the arrival (the
        // newest answer a step drained), and it can only be shorter than the arrival the daemon
        // notices (after its own next step).
        let (response, arrival) = (
            &s["latency"]["controller_response_ns"],
            &s["latency"]["command_latency_ns"],
        );
        assert_eq!(
            response["count"], arrival["count"],
            "{case}: {response} {arrival}"
        );
        assert!(
            response["count"].as_u64().expect("count") >= 5_000,
            "{case}: {response}"
        );
        assert!(
            response["p50"].as_u64().expect("p50") <= arrival["p50"].as_u64().expect("p50"),
            "{case}: {response} {arrival}"
        );
        std::fs::remove_dir_all(dir).ok();
    }
}

#[test]
fn a_bad_wait_mode_is_refused_by_the_daemon_and_the_controller_naming_it() {
    for bad in ["busy", "hybrid:0us", "hybrid:5ms"] {
        let out = Command::new(daemon_bin())
            .args([
                "--mode",
                "lockstep",
                "--controller",
                "external",
                "--wait",
                bad,
            ])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bad}");
        assert!(err.contains(&format!("wait mode \"{bad}\": ")), "{err}");
        let out = Command::new(ctrl_bin())
            .args(["--wait", bad])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{bad}");
        assert!(err.contains(&format!("wait mode \"{bad}\": ")), "{err}");
    }
}

#[test]
fn garbage_on_the_wire_is_rejected_and_counted() {
    let _serial = serial();
    let dir = scratch("garbage");
    let p = prefix("g");
    let mut d = daemon(
        &[
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--steps",
            "600",
            "--wait-timeout-s",
            "5",
        ],
        &p,
        &dir,
    );
    let mut client = ControllerClient::open(
        &Endpoint {
            rig: "rk4".into(),
            prefix: p.clone(),
        },
        "garbage",
        WaitMode::Block,
    )
    .expect("client");
    let mut answered = 0u64;
    let mut order = AnswerTracker::new();
    loop {
        let f = client
            .next_frame(Duration::from_secs(10))
            .expect("receive")
            .expect("a frame");
        match order.classify(&f) {
            FrameKind::Final => break,
            FrameKind::Repeat => continue, // re-offered during a long wait
            _ => {}
        }
        // Per frame: one of each kind of garbage, then the answer.
        let mut wrong = CommandFrame::new(f.step, &[0.0, 0.0], 0);
        wrong.version = 99;
        client.send_frame(wrong).expect("send");
        // One current for a rig of two axes.
        client
            .send_frame(CommandFrame::new(f.step, &[0.0], 0))
            .expect("send");
        client.send(f.step + 3, &[0.0, 0.0]).expect("send"); // future
        if f.step >= 5 {
            client.send(f.step - 5, &[0.0, 0.0]).expect("send"); // stale
        }
        // NaN first on odd steps: rejected, and it does not answer the step, so the valid
        // answer after it is taken (not stale); then a second valid answer, a duplicate.
        if f.step % 2 == 1 {
            client.send(f.step, &[f64::NAN, 0.0]).expect("send");
        }
        client.send(f.step, &[0.0, 0.0]).expect("send");
        client.send(f.step, &[0.1, 0.0]).expect("send");
        answered += 1;
        // Do not overrun the daemon's small command buffer.
        std::thread::sleep(Duration::from_micros(200));
    }
    assert!(d.wait().expect("exits").success());
    let s = summary(&dir);
    assert_eq!(answered, 600);
    assert_eq!(s["steps"], 600);
    // Every kind is counted once per frame; the last frame's burst may come after the daemon
    // stopped listening, so one short is allowed.
    let n = |v: &serde_json::Value| v.as_u64().expect("count");
    let near = |got: u64, want: u64| got + 1 >= want && got <= want;
    assert!(
        near(n(&s["transport"]["wrong_version"]), 600),
        "{}",
        s["transport"]
    );
    assert!(
        near(n(&s["transport"]["wrong_axis_count"]), 600),
        "{}",
        s["transport"]
    );
    assert_eq!(
        s["rejected_commands"]["axis_count"], s["transport"]["wrong_axis_count"],
        "{}",
        s["rejected_commands"]
    );
    assert_eq!(
        s["rejected_commands"]["protocol_version"], s["transport"]["wrong_version"],
        "{}",
        s["rejected_commands"]
    );
    assert!(
        near(n(&s["rejected_commands"]["future_step"]), 600),
        "{}",
        s["rejected_commands"]
    );
    // The duplicate is sent right after the valid answer, which lets the daemon step on: it
    // arrives as a duplicate, or (the daemon two steps on already) as stale.
    let r = &s["rejected_commands"];
    // (The last frame's burst may be lost whole: up to three short.)
    let both = n(&r["stale_step"]) + n(&r["duplicate_step"]);
    assert!((595 + 600 - 3..=595 + 600).contains(&both), "{r}");
    assert!(n(&r["duplicate_step"]) >= 100, "{r}");
    assert!(
        near(n(&s["rejected_commands"]["not_finite"]), 300),
        "{}",
        s["rejected_commands"]
    );
    assert_eq!(s["late_commands"], 0, "the valid answer always came");
    assert_eq!(s["transport"]["wait_timeouts"], 0, "{}", s["transport"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_killed_controller_is_counted_and_a_restarted_one_taken_back() {
    let _serial = serial();
    // Real time for 4 s: the controller is killed at ~1 s and a new one started at ~2 s. The
    // daemon keeps stepping (all 80 000 steps), counts the missing commands as late, holds the
    // last good command meanwhile, and the new controller answers again.
    let dir = scratch("restart");
    let p = prefix("r");
    let mut d = daemon(
        &[
            "--mode",
            "realtime",
            "--controller",
            "external",
            "--duration",
            "4s",
            "--fifo-priority",
            "0",
        ],
        &p,
        &dir,
    );
    let mut first = ctrl(&p);
    std::thread::sleep(Duration::from_millis(1000));
    first.kill().expect("kill");
    let _ = first.wait();
    std::thread::sleep(Duration::from_millis(1000));
    let second = ctrl(&p);
    assert!(d.wait().expect("exits").success());
    let out = second.wait_with_output().expect("second exits");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    let answered: u64 = err
        .split("answered ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no count in {err:?}"));
    let s = summary(&dir);
    eprintln!("restart run: {s}");
    assert_eq!(s["steps"], 80_000);
    let late = s["late_commands"].as_u64().expect("late");
    assert!(
        late >= 15_000,
        "the ~1 s without a controller is ~20 000 late steps, got {late}"
    );
    assert!(
        answered >= 20_000,
        "the restarted controller answered only {answered} frames"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_daemon_killed_with_sigkill_leaves_nothing_in_the_way_of_the_next() {
    let _serial = serial();
    let dir = scratch("sigkill");
    let p = prefix("k");
    let mut first = daemon(
        &[
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--steps",
            "100000000",
        ],
        &p,
        &dir,
    );
    let c = ctrl(&p);
    // Let it run, then kill both hard.
    let start = Instant::now();
    while start.elapsed() < Duration::from_millis(500) {
        std::thread::sleep(Duration::from_millis(50));
    }
    first.kill().expect("kill daemon");
    let _ = first.wait();
    // Its controller would wait for frames until its own timeout: end it too.
    let mut c = c;
    let _ = c.kill();
    let _ = c.wait();
    let mut second = daemon(
        &[
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--steps",
            "2000",
        ],
        &p,
        &dir,
    );
    let c2 = ctrl(&p);
    assert!(
        second.wait().expect("exits").success(),
        "the restarted daemon failed"
    );
    assert!(c2.wait_with_output().expect("ctrl").status.success());
    assert_eq!(summary(&dir)["steps"], 2000);
    std::fs::remove_dir_all(dir).ok();
}

/// `rotorhil-v1-probe`: a client of protocol version 1.
fn v1_probe(prefix: &str, send: bool) -> std::process::Output {
    let mut c = Command::new(ctrl_bin().with_file_name("rotorhil-v1-probe"));
    c.args(["--iceoryx2-prefix", prefix]);
    if send {
        c.arg("--send");
    }
    c.output().expect("rotorhil-v1-probe runs")
}

#[test]
fn a_version_1_client_is_refused_clearly_and_counted_and_the_run_is_untouched() {
    let _serial = serial();
    let internal = internal_digest("2000");
    let dir = scratch("v1");
    let p = prefix("v1");
    let mut d = daemon(
        &[
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--steps",
            "2000",
        ],
        &p,
        &dir,
    );
    // While the daemon waits for its (version-2) controller: one version-1 client that answers
    // the first frame it gets, one that only listens. Both get the refusal (the first twice: to
    // its arrival and to its command).
    for send in [true, false] {
        let out = v1_probe(&p, send);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "send {send}: {err}");
        assert!(
            err.contains("protocol version 2, this client speaks 1"),
            "send {send}: {err}"
        );
    }
    let c = ctrl(&p);
    assert!(d.wait().expect("daemon exits").success());
    let out = c.wait_with_output().expect("ctrl exits");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = summary(&dir);
    assert_eq!(s["sensor_digest"].as_str(), Some(internal.as_str()));
    assert_eq!(s["transport"]["v1_commands"], 1, "{}", s["transport"]);
    assert!(
        s["transport"]["v1_refusals"].as_u64().expect("count") >= 3,
        "{}",
        s["transport"]
    );
    assert_eq!(s["rejected_commands"]["protocol_version"], 1);
    std::fs::remove_dir_all(dir).ok();
}
