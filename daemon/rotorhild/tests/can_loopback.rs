//! `--transport can-loopback[,classic]`: the internal controller behind the CAN codec, the
//! reference the vcan tests compare external CAN runs with. Over CAN FD it must be the
//! internal run itself, on both built-in rigs; over classic CAN it must differ (0.1 mA
//! currents) and still be reproducible.

use std::path::PathBuf;
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    let dir =
        std::env::temp_dir().join(format!("rotorhild-loopback-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn config(name: &str) -> String {
    format!("{}/../../config/{name}", env!("CARGO_MANIFEST_DIR"))
}

/// The summary of a 2000-step lockstep run of `rig` with the internal `controller` and
/// `extra` arguments.
fn run(rig: &str, controller: &str, extra: &[&str], name: &str) -> serde_json::Value {
    let dir = scratch(name);
    let summary = dir.join("s.json");
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args([
            "--mode", "lockstep", "--steps", "2000", "--quiet", "--config",
        ])
        .arg(config(rig))
        .args(["--controller", &format!("internal:{controller}")])
        .args(extra)
        .arg("--summary-json")
        .arg(&summary)
        .arg("--control-socket")
        .arg(dir.join("c.sock"))
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{extra:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v =
        serde_json::from_str(&std::fs::read_to_string(&summary).expect("summary")).expect("JSON");
    std::fs::remove_dir_all(dir).ok();
    v
}

#[test]
fn over_the_fd_codec_the_run_is_the_internal_one_and_classic_differs_reproducibly() {
    for (rig, controller) in [("rk4-amb.toml", "B"), ("rk4-two-amb.toml", "B2")] {
        let internal = run(rig, controller, &[], "internal");
        let fd = run(rig, controller, &["--transport", "can-loopback"], "fd");
        assert_eq!(
            fd["sensor_digest"], internal["sensor_digest"],
            "{rig}: CAN FD carries f64s"
        );
        let classic = |name| {
            run(
                rig,
                controller,
                &["--transport", "can-loopback,classic"],
                name,
            )
        };
        let (a, b) = (classic("classic-a"), classic("classic-b"));
        assert_ne!(
            a["sensor_digest"], internal["sensor_digest"],
            "{rig}: classic currents are quantised"
        );
        assert_eq!(
            a["sensor_digest"], b["sensor_digest"],
            "{rig}: reproducible"
        );
        assert_eq!(a["late_commands"], 0, "{rig}: every step answered");
        assert_eq!(a["touchdown_contacts"], 0, "{rig}: still levitates");
    }
}

#[test]
fn a_loopback_that_does_not_answer_every_step_or_names_an_interface_is_refused() {
    for (transport, named) in [
        ("can-loopback,packed=2", "can-loopback,packed=2"),
        ("can-loopback,divider=4", "drop packed= and divider="),
        ("can-loopback,turbo", "turbo"),
        ("can-loopbackx", "expected can-loopback[,classic]"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_rotorhild"))
            .args(["--mode", "lockstep", "--steps", "1", "--quiet"])
            .args(["--transport", transport])
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && err.contains(named),
            "{transport}: {err}"
        );
    }
}
