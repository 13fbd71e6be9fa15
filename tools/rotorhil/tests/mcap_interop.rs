//! A recording read by the MCAP project's own reader (Python `mcap`, the spec's reference
//! implementation beside the TypeScript one Foxglove uses), not by ours: channels, JSON schemas,
//! every message, the metadata. Without the module it skips with a message, except under CI
//! (`CI` set), where it fails; `.ci/run` installs it.

mod common;

use std::process::Command;

fn python_has_mcap() -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", "import mcap.reader, zstandard"])
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

#[test]
fn the_reference_mcap_reader_reads_a_daemon_recording() {
    if let Err(why) = python_has_mcap() {
        if std::env::var_os("CI").is_some() {
            panic!("python3 -m pip install mcap zstandard is needed under CI: {why}");
        }
        eprintln!("skipped: the python mcap reader is not installed ({why})");
        return;
    }
    let daemon = common::daemon();
    let dir = common::scratch("mcap");
    let file = dir.join("r.mcap");
    let out = Command::new(&daemon)
        .args(["--mode", "lockstep", "--steps", "300", "--quiet"])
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
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/py/read_mcap.py");
    let out = Command::new("python3")
        .arg(script)
        .arg(&file)
        .output()
        .expect("python3 runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    for topic in ["/rotorhil/sensors", "/rotorhil/command", "/rotorhil/state"] {
        assert_eq!(v["topics"][topic], "json", "{v}");
        assert_eq!(v["counts"][topic], 300, "{v}");
        assert_eq!(v["first"][topic]["step"], 0, "{v}");
    }
    for schema in [
        "rotorhil.SensorFrame.v2",
        "rotorhil.Command",
        "rotorhil.PlantState",
    ] {
        assert_eq!(v["schemas"][schema], "jsonschema", "{v}");
    }
    assert_eq!(
        v["metadata"],
        serde_json::json!(["rotorhil.run", "rotorhil.summary"])
    );
    assert_eq!(
        v["first"]["/rotorhil/state"]["x"]
            .as_array()
            .expect("x")
            .len(),
        30
    );
    std::fs::remove_dir_all(dir).ok();
}
