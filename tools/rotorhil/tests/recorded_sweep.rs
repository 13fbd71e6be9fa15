//! The analyser workflow end to end: `rotorhild --sine-sweep … --record` injects on top of the
//! controller, and `rotorhil sweep --recording` reads the response off the recorded signals.
//! On the built-in rig (sensor noise and a 16-bit converter included) it must follow the
//! daemon loop's own model within 1 dB / 5° over 10–800 Hz.

mod common;

use std::process::Command;

/// Every point of a `sweep --json` within 1 dB / 5° of the discrete-loop model.
fn assert_follows_the_model(points: &[serde_json::Value]) {
    for p in points {
        let db =
            p["measured_db"].as_f64().expect("dB") - p["model_discrete_db"].as_f64().expect("dB");
        let mut deg = p["measured_phase_deg"].as_f64().expect("deg")
            - p["model_discrete_phase_deg"].as_f64().expect("deg");
        deg = (deg + 540.0).rem_euclid(360.0) - 180.0;
        assert!(db.abs() < 1.0 && deg.abs() < 5.0, "{p}: {db} dB, {deg}°");
    }
}

#[test]
fn a_recorded_daemon_sweep_gives_the_model_response() {
    let daemon = common::daemon();
    let dir = common::scratch("recsweep");
    let file = dir.join("sweep.mcap");
    let out = Command::new(&daemon)
        .args(["--mode", "lockstep", "--speed-rpm", "0", "--quiet"])
        // The axis by the manifest's name; the sweep below asks for it as `y`: one axis.
        .args([
            "--sine-sweep",
            "amb_y:0.2:10:800:8",
            "--sweep-dwell-s",
            "0.8",
        ])
        .arg("--record")
        .arg(&file)
        .arg("--control-socket")
        .arg(dir.join("c.sock"))
        .output()
        .expect("rotorhild runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["sweep", "--axis", "y", "--json", "--recording"])
        .arg(&file)
        .output()
        .expect("rotorhil runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let points = v["points"].as_array().expect("points");
    assert_eq!(points.len(), 8);
    assert_follows_the_model(points);
    let f0 = points[0]["frequency_hz"].as_f64().expect("Hz");
    let f7 = points[7]["frequency_hz"].as_f64().expect("Hz");
    assert!(
        (f0 - 10.0).abs() < 1e-9 && (f7 - 800.0).abs() < 1e-6,
        "{f0} … {f7}"
    );
    std::fs::remove_dir_all(dir).ok();
}

/// Issue 12: injections named x or y only, so a recorded sweep could not reach the second
/// AMB of the two-AMB rig. Now `--sine-sweep amb2_x:…` records it and `sweep --axis amb2_x
/// --recording` reads it back, at the AMB's own sensor and at the disk.
#[test]
fn a_recorded_sweep_on_the_second_amb_of_the_two_amb_rig_gives_the_model_response() {
    let daemon = common::daemon();
    let dir = common::scratch("recsweep2");
    let file = dir.join("sweep.mcap");
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rk4-two-amb.toml");
    let out = Command::new(&daemon)
        .args(["--config", rig, "--controller", "internal:B2"])
        .args(["--mode", "lockstep", "--speed-rpm", "0", "--quiet"])
        .args([
            "--sine-sweep",
            "amb2_x:0.2:20:600:4",
            "--sweep-dwell-s",
            "0.8",
        ])
        .arg("--record")
        .arg(&file)
        .arg("--control-socket")
        .arg(dir.join("c.sock"))
        .output()
        .expect("rotorhild runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for output in ["amb2_x", "disk_x"] {
        let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
            .args(["sweep", "--config", rig, "--controller", "B2"])
            .args([
                "--axis",
                "amb2_x",
                "--output",
                output,
                "--json",
                "--recording",
            ])
            .arg(&file)
            .output()
            .expect("rotorhil runs");
        assert!(
            out.status.success(),
            "{output}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
        let points = v["points"].as_array().expect("points");
        assert_eq!(points.len(), 4, "{output}");
        assert_follows_the_model(points);
    }
    // The first axis has no injection in this recording: said so, not a zero response.
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["sweep", "--config", rig, "--controller", "B2"])
        .args(["--axis", "amb1_x", "--json", "--recording"])
        .arg(&file)
        .output()
        .expect("rotorhil runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("no sine injection on axis amb1_x"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
