//! What went wrong in a run is in `warnings` and on the terminal summary: touchdown contacts,
//! late commands, safe-action (zero-current) steps, wait timeouts, with the transport's
//! counters printed.

mod support;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::Duration;

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use support::*;

fn warnings(s: &serde_json::Value) -> Vec<String> {
    s["warnings"]
        .as_array()
        .expect("warnings")
        .iter()
        .map(|w| w.as_str().expect("text").to_owned())
        .collect()
}

#[test]
fn touchdowns_of_a_weak_controller_are_a_warning_and_printed() {
    let dir = scratch("warn-touchdown");
    // Controller A with a twentieth of its stiffness and no integral: the rotor sags onto its
    // retainer bearings under gravity.
    let a = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../config/controller-a.toml"
    ))
    .expect("controller A");
    let weak = a
        .replace("kp_a_per_um = 70.0", "kp_a_per_um = 2.0")
        .replace("ki_a_per_um_s = 10.0", "ki_a_per_um_s = 0.0")
        .replace("name = \"A\"", "name = \"weak\"");
    let file = dir.join("weak.toml");
    std::fs::write(&file, weak).expect("controller file");
    let sum = dir.join("s.json");
    let controller = format!("internal:{}", file.display());
    let out = run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "20000",
            "--controller",
            &controller,
            "--summary-json",
            sum.to_str().expect("utf8"),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    let s = summary(&sum);
    let contacts = s["touchdown_contacts"].as_u64().expect("contacts");
    assert!(contacts > 0, "the weak controller held the rotor: {s}");
    let w = warnings(&s);
    assert!(
        w.iter()
            .any(|w| w.contains(&format!("{contacts} touchdown contacts"))),
        "{w:?}"
    );
    let text = stdout(&out);
    assert!(
        text.contains("late commands 0; safe-action steps 0; wait timeouts 0"),
        "{text}"
    );
    assert!(
        text.contains("warning: ") && text.contains("touchdown contacts"),
        "{text}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_healthy_run_has_no_warnings() {
    let dir = scratch("warn-none");
    let sum = dir.join("s.json");
    let out = run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "4000",
            "--summary-json",
            sum.to_str().expect("utf8"),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(warnings(&summary(&sum)), Vec::<String>::new());
    std::fs::remove_dir_all(dir).ok();
}

/// `rotorhil-ctrl`, built beside rotorhild by `cargo test --workspace`.
fn controller_binary() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_BIN_EXE_rotorhild")).with_file_name("rotorhil-ctrl");
    if p.exists() {
        return Some(p);
    }
    assert!(
        std::env::var_os("CI").is_none(),
        "{} is missing (cargo test --workspace builds it)",
        p.display()
    );
    eprintln!(
        "skipped: {} is not built (run cargo build -p rotorhil-ctrl)",
        p.display()
    );
    None
}

#[test]
fn a_stalled_controller_gives_late_and_timeout_warnings_and_transport_lines() {
    let Some(ctrl) = controller_binary() else {
        return;
    };
    let dir = scratch("warn-stall");
    let prefix = format!("rhwarn{}", std::process::id());
    let sum = dir.join("s.json");
    let sock = dir.join("control.sock");
    let mut daemon = spawn_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--controller",
            "external",
            "--iceoryx2-prefix",
            &prefix,
            "--wait-timeout-s",
            "0.1",
            "--summary-json",
            sum.to_str().expect("utf8"),
        ],
    );
    let mut controller = Command::new(ctrl)
        .args(["--iceoryx2-prefix", &prefix, "--timeout-s", "30"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("rotorhil-ctrl starts");
    wait_for_file(&sock, Duration::from_secs(60), &mut daemon);
    std::thread::sleep(Duration::from_millis(500));
    let cpid = Pid::from_raw(controller.id() as i32);
    kill(cpid, Signal::SIGSTOP).expect("stop the controller");
    std::thread::sleep(Duration::from_millis(600));
    kill(cpid, Signal::SIGCONT).expect("continue the controller");
    std::thread::sleep(Duration::from_millis(500));
    kill(Pid::from_raw(daemon.id() as i32), Signal::SIGTERM).expect("stop the daemon");
    let status = wait_bounded(&mut daemon, Duration::from_secs(60), "the stalled run");
    let out = daemon.wait_with_output().expect("output");
    let _ = controller.kill();
    let _ = controller.wait();
    assert_eq!(status.code(), Some(0), "{}", stderr(&out));
    let s = summary(&sum);
    let timeouts = s["transport"]["wait_timeouts"].as_u64().expect("timeouts");
    let late = s["late_commands"].as_u64().expect("late");
    let safe = s["safe_action_steps"].as_u64().expect("safe");
    assert!(timeouts > 0 && late > 0, "the stall did not show: {s}");
    let w = warnings(&s);
    assert!(
        w.iter()
            .any(|w| w.contains("waits for the controller timed out")),
        "{w:?}"
    );
    assert!(w.iter().any(|w| w.contains("late")), "{w:?}");
    assert_eq!(
        safe > 0,
        w.iter().any(|w| w.contains("safe action")),
        "{w:?}"
    );
    let text = stdout(&out);
    assert!(
        text.contains(&format!(
            "late commands {late}; safe-action steps {safe}; wait timeouts {timeouts}"
        )),
        "{text}"
    );
    assert!(text.contains("  transport: "), "{text}");
    std::fs::remove_dir_all(dir).ok();
}
