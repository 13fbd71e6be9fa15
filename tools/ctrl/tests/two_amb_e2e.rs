//! The second built-in rig, `config/rk4-two-amb.toml` (two radial AMBs, four current axes, six
//! sensors), closed over real iceoryx2 shared memory by `rotorhil-ctrl` with the decentralised
//! controller B2: the controller process builds one axis controller per manifest axis, each from
//! its own section, so its run must be the daemon's own `internal:B2` run bit for bit.

mod common;
use common::{ctrl_bin, daemon_bin, prefix, scratch, serial};

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

const STEPS: &str = "20000";

fn two_amb_rig() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/rk4-two-amb.toml")
}

fn summary(dir: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).expect("summary"))
        .expect("JSON")
}

/// A lockstep run of the two-AMB rig with `controller`, its summary.
fn daemon_run(controller: &str, prefix: &str, dir: &Path) -> std::process::Child {
    Command::new(daemon_bin())
        .arg("--config")
        .arg(two_amb_rig())
        .args(["--mode", "lockstep", "--controller", controller])
        .args(["--steps", STEPS, "--quiet", "--iceoryx2-prefix", prefix])
        .arg("--control-socket")
        .arg(dir.join("ctl.sock"))
        .arg("--summary-json")
        .arg(dir.join("summary.json"))
        .stdout(Stdio::null())
        .spawn()
        .expect("rotorhild starts")
}

#[test]
fn rotorhil_ctrl_closes_the_two_amb_rig_over_shared_memory_with_the_internal_digest() {
    let _serial = serial();
    let tag = "rh2amb";

    let internal_dir = scratch(tag, "internal");
    let mut internal = daemon_run("internal:B2", &prefix(tag, "i"), &internal_dir);
    assert!(internal.wait().expect("daemon exits").success());
    let internal = summary(&internal_dir);

    let dir = scratch(tag, "external");
    let p = prefix(tag, "e");
    let mut daemon = daemon_run("external", &p, &dir);
    let ctrl = Command::new(ctrl_bin())
        .arg("--config")
        .arg(two_amb_rig())
        .args(["--controller", "B2", "--iceoryx2-prefix", &p])
        .args(["--timeout-s", "20"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("rotorhil-ctrl starts");
    assert!(daemon.wait().expect("daemon exits").success());
    let out = ctrl.wait_with_output().expect("ctrl exits");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(err.contains("answered 20000 frames (0 gaps"), "{err}");
    let external = summary(&dir);

    assert_eq!(
        external["sensor_digest"], internal["sensor_digest"],
        "external {external}\ninternal {internal}"
    );
    for s in [&internal, &external] {
        assert_eq!(s["late_commands"], 0, "{s}");
        assert_eq!(s["safe_action_steps"], 0, "{s}");
        assert_eq!(s["touchdown_contacts"], 0, "{s}");
    }
    // A different rig's digest: the frame carries six sensors and four currents, not the
    // thesis rig's four and two.
    let rk4 = Command::new(daemon_bin())
        .args(["--mode", "lockstep", "--steps", STEPS, "--quiet"])
        .arg("--control-socket")
        .arg(internal_dir.join("rk4.sock"))
        .arg("--summary-json")
        .arg(internal_dir.join("rk4.json"))
        .stdout(Stdio::null())
        .status()
        .expect("runs");
    assert!(rk4.success());
    let rk4: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(internal_dir.join("rk4.json")).unwrap())
            .unwrap();
    assert_ne!(rk4["sensor_digest"], internal["sensor_digest"]);
    std::fs::remove_dir_all(internal_dir).ok();
    std::fs::remove_dir_all(dir).ok();
}
