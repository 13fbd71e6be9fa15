//! Lockstep recovery over real iceoryx2 shared memory (issue 9, items 13 and 14), by the rule
//! the CAN transport follows too (`rotorhil_rt::peer_wait`): a controller that missed a wait
//! holds the next step and is taken back on its first fresh answer; a dead one lets the run
//! step on after the reconnect budget; a restarted controller gets the awaited frame again; a
//! controller that outlives its daemon answers the next run; a stop signal ends a wait.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use rotorhil_iceoryx2::{AnswerTracker, ControllerClient, Endpoint, FrameKind, WaitMode};
use rotorhil_plant::controller_spec::ControllerSpec;

mod common;
use common::{ctrl_bin, daemon_bin, serial};

fn prefix(name: &str) -> String {
    common::prefix("rhrec", name)
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("recovery", name)
}

fn daemon(args: &[&str], prefix: &str, dir: &Path) -> Child {
    Command::new(daemon_bin())
        .args(["--mode", "lockstep", "--controller", "external"])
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
    Command::new(ctrl_bin())
        .args(["--controller", "B", "--iceoryx2-prefix", prefix])
        .args(["--timeout-s", "30"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("rotorhil-ctrl starts")
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary"))
        .expect("JSON")
}

fn n(v: &serde_json::Value) -> u64 {
    v.as_u64().unwrap_or_else(|| panic!("not a count: {v}"))
}

fn client(prefix: &str) -> ControllerClient {
    ControllerClient::open(
        &Endpoint {
            rig: "rk4".into(),
            prefix: prefix.into(),
        },
        "recovery-test",
        WaitMode::Block,
    )
    .expect("client")
}

/// Controller B on the axes of the daemon's manifest, as `rotorhil-ctrl` runs it.
fn controller_b(c: &mut ControllerClient) -> rotorhil_client::AxesController {
    let spec = ControllerSpec::resolve("B").expect("B");
    let design = |a| rotorhil_rt::controller_bridge::axis_design(a, spec.total_gain);
    let m = *c.manifest(Duration::from_secs(30)).expect("the manifest");
    rotorhil_client::AxesController::new(&design(&spec.x), &design(&spec.y), &m).expect("B")
}

/// Answers frames with controller B until the final frame; `quirk` sees each fresh step first
/// and may answer it itself (returning true). Returns the steps answered.
fn answer_all(
    c: &mut ControllerClient,
    mut quirk: impl FnMut(&mut ControllerClient, u64) -> bool,
) -> Vec<u64> {
    let mut controller = controller_b(c);
    let mut order = AnswerTracker::new();
    let mut answered = Vec::new();
    loop {
        let f = c
            .next_frame(Duration::from_secs(30))
            .expect("receive")
            .expect("a frame within 30 s");
        match order.classify(&f) {
            FrameKind::Final => return answered,
            FrameKind::Repeat => continue,
            FrameKind::NewRun { .. } | FrameKind::Answer => {}
        }
        let currents = controller.step(f.sensors_m()).to_vec();
        if !quirk(c, f.step) {
            c.send(f.step, &currents).expect("send");
        }
        answered.push(f.step);
    }
}

/// Waits until the daemon of `prefix` has published `step` (watching with a bare sensor
/// subscriber: a `ControllerClient` would take the one command-publisher slot).
fn wait_for_step(prefix: &str, step: u64) {
    use iceoryx2::prelude::*;
    let config = rotorhil_iceoryx2::config(&Endpoint {
        rig: "rk4".into(),
        prefix: prefix.into(),
    })
    .expect("config");
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .expect("node");
    let service = node
        .service_builder(&ServiceName::new("rotorhil/rk4/v2/sensors").expect("name"))
        .publish_subscribe::<rotorhil_iceoryx2::SensorFrame>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(16)
        .history_size(0)
        .max_publishers(1)
        .open_or_create()
        .expect("sensor service");
    let subscriber = service.subscriber_builder().create().expect("subscriber");
    let start = Instant::now();
    loop {
        while let Some(sample) = subscriber.receive().expect("receive") {
            if sample.step >= step {
                return;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "the run never reached step {step}"
        );
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[test]
fn one_future_step_answer_does_not_cause_a_run_of_late_steps() {
    let _serial = serial();
    let dir = scratch("future");
    let p = prefix("f");
    let mut c = client(&p);
    let mut d = daemon(&["--steps", "20000", "--wait-timeout-s", "1"], &p, &dir);
    // At step 5000 the controller answers the next step instead (a bug, once).
    answer_all(&mut c, |c, step| {
        if step == 5000 {
            c.send(step + 1, &[0.0, 0.0]).expect("send");
            return true;
        }
        false
    });
    assert!(d.wait().expect("exits").success());
    let s = summary(&dir);
    assert_eq!(s["steps"], 20_000);
    // Future, or (arriving once the daemon published 5001) taken for 5001 and the real
    // answer a duplicate.
    let r = &s["rejected_commands"];
    assert_eq!(n(&r["future_step"]) + n(&r["duplicate_step"]), 1, "{r}");
    // The answer to 5000 never comes; the answer to 5001 shows the controller moved on, so
    // the wait ends there: one late step, no wait timeout.
    assert!(n(&s["late_commands"]) <= 2, "{}", s["late_commands"]);
    assert!(
        n(&s["transport"]["wait_timeouts"]) <= 1,
        "{}",
        s["transport"]
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_pause_longer_than_the_wait_timeout_costs_one_late_step_not_the_run() {
    // The same rule as CAN's (vcan test
    // `a_stall_longer_than_the_wait_timeout_costs_one_late_step_not_the_run`): the wait times
    // out once (one late step), then the daemon holds the next step instead of racing on, and
    // takes the controller back on its first fresh answer. Before: ~45 000 late steps.
    let _serial = serial();
    let dir = scratch("pause");
    let p = prefix("p");
    let mut c = client(&p);
    let mut d = daemon(&["--steps", "20000", "--wait-timeout-s", "1"], &p, &dir);
    let mut paused = false;
    let answered = answer_all(&mut c, |_, step| {
        if step == 3000 && !paused {
            paused = true;
            std::thread::sleep(Duration::from_secs(3));
        }
        false
    });
    assert!(d.wait().expect("exits").success());
    let s = summary(&dir);
    eprintln!(
        "pause: late {}, {} steps, transport {}, command age {}",
        s["late_commands"], s["steps"], s["transport"], s["latency"]["command_age_steps"]
    );
    assert_eq!(s["steps"], 20_000);
    assert_eq!(n(&s["late_commands"]), 1, "{s}");
    assert_eq!(n(&s["transport"]["wait_timeouts"]), 1, "{}", s["transport"]);
    assert_eq!(n(&s["transport"]["peer_returns"]), 1, "{}", s["transport"]);
    // The command age is the applied command's (item 16): one step more over the late step.
    let age = &s["latency"]["command_age_steps"];
    assert!(n(&age["max"]) <= 3, "{age}");
    assert_eq!(n(&age["p50"]), 1, "{age}");
    // Every step was answered, in order: the daemon held the step after the timeout.
    assert!(answered.len() >= 19_999, "{}", answered.len());
    assert!(
        answered.windows(2).all(|w| w[1] == w[0] + 1),
        "a gap in the answered steps"
    );
    std::fs::remove_dir_all(dir).ok();
}

/// Waits for `child` to exit, at most `limit` (then kills it and fails: a wait that hangs).
fn exits_within(child: &mut Child, limit: Duration, what: &str) -> std::process::ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            return status;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: still running after {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .expect("kill runs");
    assert!(ok.success(), "kill {sig} {pid}");
}

#[test]
fn a_killed_controller_lets_the_run_step_on_after_the_reconnect_budget_and_finish() {
    let _serial = serial();
    let dir = scratch("killed");
    let p = prefix("k");
    // The controller first, so it is there within the daemon's short connect timeout.
    let mut c = ctrl(&p);
    let mut d = daemon(
        &[
            "--steps",
            "30000",
            "--wait-timeout-s",
            "1",
            "--connect-timeout-s",
            "2",
        ],
        &p,
        &dir,
    );
    wait_for_step(&p, 5000);
    c.kill().expect("kill the controller");
    let _ = c.wait();
    let killed = Instant::now();
    let status = exits_within(&mut d, Duration::from_secs(120), "rotorhild");
    let held_s = killed.elapsed().as_secs_f64();
    assert!(status.success(), "{status}");
    let s = summary(&dir);
    eprintln!(
        "killed: exit {held_s:.1} s after the kill; late {}, transport {}",
        s["late_commands"], s["transport"]
    );
    assert_eq!(s["steps"], 30_000);
    // One wait timeout (1 s), then the hold for the reconnect budget (2 s from the loss),
    // then the run stepped on unanswered to its end.
    assert_eq!(n(&s["transport"]["wait_timeouts"]), 1, "{}", s["transport"]);
    assert_eq!(n(&s["transport"]["peer_returns"]), 0, "{}", s["transport"]);
    assert!(held_s >= 2.5, "the daemon held {held_s} s, not the 1 + 2 s");
    assert!(n(&s["late_commands"]) > 20_000, "{}", s["late_commands"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sigterm_ends_a_lockstep_wait_for_a_stopped_controller() {
    let _serial = serial();
    let dir = scratch("sigterm");
    let p = prefix("t");
    // Waits of a minute: only the stop flag can end them in time.
    let mut d = daemon(
        &[
            "--steps",
            "100000000",
            "--wait-timeout-s",
            "60",
            "--connect-timeout-s",
            "60",
        ],
        &p,
        &dir,
    );
    let mut c = ctrl(&p);
    wait_for_step(&p, 5000);
    signal(c.id(), "-STOP");
    // The daemon is now in a wait that would last 60 s (and then hold 60 s more).
    std::thread::sleep(Duration::from_millis(300));
    signal(d.id(), "-TERM");
    let status = exits_within(&mut d, Duration::from_secs(10), "rotorhild after SIGTERM");
    signal(c.id(), "-CONT");
    let _ = c.kill();
    let _ = c.wait();
    assert!(status.success(), "{status}");
    let s = summary(&dir);
    assert_eq!(s["stopped_by_signal"], "SIGTERM", "{s}");
    assert!(n(&s["steps"]) >= 5000, "{}", s["steps"]);
    assert_eq!(n(&s["transport"]["wait_timeouts"]), 0, "{}", s["transport"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_restarted_controller_is_taken_back_without_waiting_for_the_timeout() {
    let _serial = serial();
    let dir = scratch("restart");
    let p = prefix("r");
    // Long enough never to end by itself: stopped with SIGINT once the second controller ran.
    let mut d = daemon(&["--steps", "100000000", "--wait-timeout-s", "2"], &p, &dir);
    let mut first = ctrl(&p);
    wait_for_step(&p, 5000);
    first.kill().expect("kill");
    let _ = first.wait();
    let killed = Instant::now();
    std::thread::sleep(Duration::from_millis(300));
    let second = ctrl(&p);
    std::thread::sleep(Duration::from_millis(1000));
    let ok = Command::new("kill")
        .args(["-INT", &d.id().to_string()])
        .status();
    assert!(ok.expect("kill runs").success());
    assert!(d.wait().expect("exits").success());
    let out = second.wait_with_output().expect("second exits");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{err}");
    let s = summary(&dir);
    eprintln!(
        "restart: {} s after the kill; {}",
        killed.elapsed().as_secs_f64(),
        s["transport"]
    );
    assert!(
        n(&s["transport"]["frames_reoffered"]) > 0,
        "{}",
        s["transport"]
    );
    let answered: u64 = err
        .split("answered ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no count in {err:?}"));
    assert!(answered > 1000, "the second controller answered {answered}");
    // The new controller got the awaited frame again and answered it within the wait.
    assert_eq!(n(&s["transport"]["wait_timeouts"]), 0, "{}", s["transport"]);
    assert!(n(&s["late_commands"]) <= 2, "{}", s["late_commands"]);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_controller_that_outlives_its_daemon_answers_the_next_run() {
    let _serial = serial();
    let dir = scratch("rerun");
    let p = prefix("n");
    let mut first = daemon(&["--steps", "100000000"], &p, &dir);
    let c = ctrl(&p);
    wait_for_step(&p, 5000);
    first.kill().expect("kill the daemon");
    let _ = first.wait();
    // The controller has answered many steps; the next daemon starts at step 0 again.
    let mut second = daemon(&["--steps", "5000"], &p, &dir);
    assert!(second.wait().expect("exits").success());
    let out = c.wait_with_output().expect("ctrl exits");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains("a new run"),
        "no log line of the new run: {err}"
    );
    let s = summary(&dir);
    assert_eq!(s["steps"], 5000);
    assert!(n(&s["late_commands"]) <= 2, "{s}");
    assert_eq!(n(&s["transport"]["wait_timeouts"]), 0, "{}", s["transport"]);
    std::fs::remove_dir_all(dir).ok();
}
