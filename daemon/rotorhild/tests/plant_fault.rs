//! A plant fault from outside: a rig whose values are each in range but whose touchdown contact
//! is too stiff for its sub-steps (1e10 N/m held over one 50 µs step is an explicit scheme that
//! gains energy at every bounce), with a controller that holds nothing (all gains 0), so the
//! rotor falls onto the backup bearing and the state diverges to NaN within a few hundred
//! steps. The daemon must stop at that step, write the summary and the recording, and exit 3.

use std::path::{Path, PathBuf};
use std::process::Command;

const RIG: &str = include_str!("../../../config/rk4-amb.toml");
const CONTROLLER_B: &str = include_str!("../../../config/controller-b.toml");

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rotorhild-fault-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn replaced(text: &str, from: &str, to: &str) -> String {
    assert!(text.contains(from), "`{from}` not in the file");
    text.replace(from, to)
}

/// The unstable rig and the do-nothing controller in `dir`.
fn write_unstable_setup(dir: &Path) -> (PathBuf, PathBuf) {
    let rotor = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/rk4-rotor.txt");
    let mut rig = replaced(
        RIG,
        "rotor_file = \"rk4-rotor.txt\"",
        &format!("rotor_file = {:?}", rotor.display().to_string()),
    );
    rig = replaced(
        &rig,
        "contact_stiffness_n_per_m = 2.0e7",
        "contact_stiffness_n_per_m = 1.0e10",
    );
    rig = replaced(&rig, "touchdown_substeps = 10", "touchdown_substeps = 1");
    let mut ctl = replaced(CONTROLLER_B, "kp_a_per_um = 88.0", "kp_a_per_um = 0.0");
    ctl = replaced(&ctl, "kd_a_s_per_um = 0.2", "kd_a_s_per_um = 0.0");
    ctl = replaced(&ctl, "ki_a_per_um_s = 10.0", "ki_a_per_um_s = 0.0");
    let (rig_path, ctl_path) = (dir.join("rig.toml"), dir.join("ctl.toml"));
    std::fs::write(&rig_path, rig).expect("rig");
    std::fs::write(&ctl_path, ctl).expect("controller");
    (rig_path, ctl_path)
}

#[test]
fn a_diverging_plant_stops_the_run_with_exit_3_and_the_summary_written() {
    let dir = scratch("lockstep");
    let (rig, ctl) = write_unstable_setup(&dir);
    let summary = dir.join("summary.json");
    let recording = dir.join("run.mcap");
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args(["--mode", "lockstep", "--steps", "200000", "--quiet"])
        .arg("--config")
        .arg(&rig)
        .arg("--controller")
        .arg(format!("internal:{}", ctl.display()))
        .arg("--control-socket")
        .arg(dir.join("c.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .arg("--record")
        .arg(&recording)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("plant state non-finite"),
        "the loop log: {stderr}"
    );
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary written"))
            .expect("JSON");
    let fault = &s["plant_fault"];
    let step = fault["step"].as_u64().expect("plant_fault.step");
    assert!(step < 200_000, "{s}");
    assert_eq!(s["steps"].as_u64(), Some(step + 1), "stopped at the fault");
    assert!(
        fault["detail"]
            .as_str()
            .expect("detail")
            .contains("non-finite")
            || fault["detail"].as_str().expect("detail").contains("NaN")
            || fault["detail"].as_str().expect("detail").contains("inf"),
        "{fault}"
    );
    assert_eq!(s["sensor_digest"].as_str().map(str::len), Some(64), "{s}");
    assert!(
        s["warnings"]
            .as_array()
            .expect("warnings")
            .iter()
            .any(|w| w.as_str().is_some_and(|w| w.contains("plant faulted"))),
        "{s}"
    );
    assert_eq!(
        s["recording"]["steps_recorded"].as_u64(),
        Some(step + 1),
        "the recording is finished up to the fault: {s}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_same_rig_in_real_time_stops_at_the_fault_too() {
    let dir = scratch("realtime");
    let (rig, ctl) = write_unstable_setup(&dir);
    let summary = dir.join("summary.json");
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args(["--mode", "realtime", "--duration", "2s", "--quiet"])
        .args(["--fifo-priority", "0", "--no-mlock"])
        .arg("--config")
        .arg(&rig)
        .arg("--controller")
        .arg(format!("internal:{}", ctl.display()))
        .arg("--control-socket")
        .arg(dir.join("c.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .output()
        .expect("runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(3), "stderr: {stderr}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary written"))
            .expect("JSON");
    let step = s["plant_fault"]["step"].as_u64().expect("plant_fault.step");
    assert_eq!(s["steps"].as_u64(), Some(step + 1), "{s}");
    assert!(step < 40_000, "{s}");
    std::fs::remove_dir_all(&dir).ok();
}
