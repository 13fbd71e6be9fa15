//! Who shares a prefix (issue 9, items 11 and 12), with real processes: a second daemon on
//! the same prefix and rig is refused, a second controller is refused, extra command
//! publishers on a service that allows them are counted, and a prefix blocked by another
//! user's files is explained.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use rotorhil_iceoryx2::{
    AnswerTracker, CommandFrame, ControllerClient, Endpoint, FrameKind, SensorFrame, WaitMode,
};

mod common;
use common::{ctrl_bin, daemon_bin, serial};

fn prefix(name: &str) -> String {
    common::prefix("rhshare", name)
}

fn scratch(name: &str) -> PathBuf {
    common::scratch("sharing", name)
}

fn daemon(args: &[&str], prefix: &str, dir: &Path) -> Command {
    let mut c = Command::new(daemon_bin());
    c.args(["--mode", "lockstep", "--controller", "external"])
        .args(args)
        .args(["--quiet", "--iceoryx2-prefix", prefix, "--control-socket"])
        .arg(dir.join("ctl.sock"))
        .arg("--summary-json")
        .arg(dir.join("summary.json"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    c
}

fn ctrl(prefix: &str) -> Child {
    Command::new(ctrl_bin())
        .args(["--controller", "B", "--iceoryx2-prefix", prefix])
        .args(["--timeout-s", "30"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("rotorhil-ctrl starts")
}

fn endpoint(prefix: &str) -> Endpoint {
    Endpoint {
        rig: "rk4".into(),
        prefix: prefix.into(),
    }
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary"))
        .expect("JSON")
}

/// Waits until a daemon's ports are on the services of `c`.
fn wait_for_daemon(c: &ControllerClient) {
    let start = Instant::now();
    while !c.daemon_connected() {
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "no daemon came up"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn a_second_daemon_and_a_second_controller_on_one_prefix_are_refused() {
    let _serial = serial();
    let dir = scratch("two");
    let p = prefix("t");
    let watcher = ControllerClient::open(&endpoint(&p), "watcher", WaitMode::Block);
    // The watcher holds the only command publisher: drop it once the daemon is seen, so the
    // real controller can connect.
    let watcher = watcher.expect("watcher");
    let mut first = daemon(&["--steps", "20000", "--connect-timeout-s", "60"], &p, &dir)
        .spawn()
        .expect("starts");
    wait_for_daemon(&watcher);
    drop(watcher);
    let dir2 = scratch("two-b");
    let second = daemon(&["--steps", "100", "--connect-timeout-s", "5"], &p, &dir2)
        .output()
        .expect("runs");
    let err = String::from_utf8_lossy(&second.stderr).to_string();
    assert!(!second.status.success(), "a second daemon ran: {err}");
    assert!(
        err.contains("another rotorhild already runs") && err.contains(&p),
        "{err}"
    );
    // One controller connects; a second one is refused with a clear message.
    let mut c1 = ctrl(&p);
    let mut c1_err = std::io::BufReader::new(c1.stderr.take().expect("stderr"));
    let mut line = String::new();
    std::io::BufRead::read_line(&mut c1_err, &mut line).expect("ready line");
    assert!(line.contains("ready"), "{line}");
    let c2 = Command::new(ctrl_bin())
        .args(["--iceoryx2-prefix", &p, "--timeout-s", "1"])
        .output()
        .expect("runs");
    let err2 = String::from_utf8_lossy(&c2.stderr).to_string();
    assert!(!c2.status.success(), "{err2}");
    assert!(
        err2.contains("another controller already sends commands"),
        "{err2}"
    );
    assert!(first.wait().expect("exits").success());
    let mut rest = String::new();
    std::io::Read::read_to_string(&mut c1_err, &mut rest).expect("stderr");
    assert!(c1.wait().expect("exits").success(), "{rest}");
    let s = summary(&dir);
    assert_eq!(s["steps"], 20_000);
    assert_eq!(
        s["transport"]["max_command_publishers"], 1,
        "{}",
        s["transport"]
    );
    std::fs::remove_dir_all(dir).ok();
    std::fs::remove_dir_all(dir2).ok();
}

#[test]
fn extra_command_publishers_on_a_service_that_allows_them_are_counted() {
    let _serial = serial();
    let dir = scratch("extra");
    let p = prefix("x");
    // Another client created the command service first, allowing four publishers.
    let config = rotorhil_iceoryx2::config(&endpoint(&p)).expect("config");
    let node = NodeBuilder::new()
        .config(&config)
        .create::<ipc::Service>()
        .expect("node");
    let _service = node
        .service_builder(&ServiceName::new("rotorhil/rk4/v2/commands").expect("name"))
        .publish_subscribe::<CommandFrame>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(16)
        .history_size(0)
        .max_publishers(4)
        .open_or_create()
        .expect("command service");
    // Two controllers answer every frame, the second with other currents; both are connected
    // before the daemon starts.
    let opened = std::sync::Arc::new(std::sync::Barrier::new(3));
    let run = |name: &'static str, x: f64| {
        let p = p.clone();
        let opened = std::sync::Arc::clone(&opened);
        std::thread::spawn(move || {
            let mut c =
                ControllerClient::open(&endpoint(&p), name, WaitMode::Block).expect("client");
            opened.wait();
            let mut order = AnswerTracker::new();
            let mut answered = 0u64;
            loop {
                let Some(f): Option<SensorFrame> =
                    c.next_frame(Duration::from_secs(30)).expect("receive")
                else {
                    return answered;
                };
                match order.classify(&f) {
                    FrameKind::Final => return answered,
                    FrameKind::Repeat => continue,
                    _ => {}
                }
                c.send(f.step, &[x, 0.0]).expect("send");
                answered += 1;
            }
        })
    };
    let (a, b) = (run("first", 0.0), run("second", 0.1));
    opened.wait();
    // The daemon blocks for each answer: a spinning one steps at the pace of the faster
    // controller, and the slower one (both block here) then falls more than its 16-frame
    // buffer behind and answers only the frames it still sees.
    let mut d = daemon(
        &[
            "--steps",
            "3000",
            "--wait-timeout-s",
            "5",
            "--wait",
            "block",
        ],
        &p,
        &dir,
    )
    .spawn()
    .expect("starts");
    assert!(d.wait().expect("exits").success());
    let (a, b) = (a.join().expect("first"), b.join().expect("second"));
    let s = summary(&dir);
    eprintln!("extra: answered {a} and {b}; {}", s["rejected_commands"]);
    assert_eq!(s["steps"], 3000);
    assert_eq!(
        s["transport"]["max_command_publishers"], 2,
        "{}",
        s["transport"]
    );
    let warned = s["warnings"].as_array().expect("warnings").iter().any(|w| {
        w.as_str()
            .is_some_and(|w| w.contains("2 processes published commands at once"))
    });
    assert!(
        warned,
        "a warning names the second publisher: {}",
        s["warnings"]
    );
    // One answer per step was applied (whichever came first: either controller may win a
    // step); every other answer was counted, not applied, except those still on their way
    // when the run ended: at most a subscriber's buffer of 16 frames per controller (a
    // controller starved by a loaded machine answers late, and its last answers arrive after
    // the final frame).
    let r = &s["rejected_commands"];
    let counted = r["duplicate_step"].as_u64().expect("n") + r["stale_step"].as_u64().expect("n");
    let in_flight = 2 * 16 + 2;
    assert!(
        counted + in_flight >= (a + b).saturating_sub(3000),
        "{a} + {b} answers: {r}"
    );
    assert!(
        counted <= (a + b).saturating_sub(3000),
        "no more rejections than extra answers: {a} + {b} answers: {r}"
    );
    // Both took part: on a quiet machine each answers nearly every step; a loaded one can
    // starve the slower thread of a third of them, so the bound is loose.
    assert!(a.min(b) >= 300, "both answered: {a} {b}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_prefix_blocked_by_another_users_files_is_explained() {
    let _serial = serial();
    // Needs root (to make files of another owner) and setpriv (to run as another user).
    let root = std::fs::metadata("/proc/self").map(|m| {
        use std::os::unix::fs::MetadataExt;
        m.uid() == 0
    });
    let setpriv = Command::new("setpriv").arg("--version").output();
    if !matches!(root, Ok(true)) || !setpriv.is_ok_and(|o| o.status.success()) {
        eprintln!("skipped: needs root and setpriv");
        return;
    }
    let p = prefix("b");
    // A file of the prefix that root owns, 0600, in /dev/shm, as another user could leave it.
    let blocker = Path::new("/dev/shm").join(format!("{p}_node.0_10_0.global_mgmt"));
    std::fs::write(&blocker, b"").expect("blocker");
    let dir = std::env::temp_dir().join(format!("rotorhil-sharing-nobody-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::set_permissions(&dir, std::os::unix::fs::PermissionsExt::from_mode(0o777))
        .expect("chmod");
    let out = Command::new("setpriv")
        .args(["--reuid", "65534", "--regid", "65534", "--clear-groups"])
        .arg(daemon_bin())
        .args([
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--steps",
            "10",
        ])
        .args([
            "--quiet",
            "--connect-timeout-s",
            "1",
            "--iceoryx2-prefix",
            &p,
        ])
        .arg("--control-socket")
        .arg(dir.join("ctl.sock"))
        .output()
        .expect("runs");
    std::fs::remove_file(&blocker).ok();
    std::fs::remove_dir_all(&dir).ok();
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(!out.status.success(), "{err}");
    // The shared /tmp/iceoryx2 of root, or the blocker itself: named, with its owner and what
    // to do.
    assert!(
        err.contains("is blocked by files another user owns"),
        "{err}"
    );
    assert!(err.contains("(owner uid 0)"), "{err}");
    assert!(err.contains("another --iceoryx2-prefix"), "{err}");
}
