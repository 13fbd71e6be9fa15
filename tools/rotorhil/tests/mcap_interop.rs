//! A recording read by the MCAP project's own reader (Python `mcap`, the spec's reference
//! implementation beside the TypeScript one Foxglove uses), not by ours: channels, JSON schemas,
//! every message, the metadata. Without the module it skips with a message, except under CI
//! (`CI` set), where it fails; `.ci/run` installs it.

mod common;

use std::process::Command;

fn python_has_mcap() -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", "import mcap.reader, zstandard, mcap_protobuf.decoder"])
        .output()
        .map_err(|e| format!("python3: {e}"))?;
    if out.status.success() {
        Ok(())
    } else {
        Err(String::from_utf8_lossy(&out.stderr).into_owned())
    }
}

/// Records 300 steps in `encoding` (the plant state and a keyframe every 100th) and returns
/// the recording and what the Python reader decoded of it.
fn record_and_decode(encoding: &str) -> (rotorhil_record::Recording, serde_json::Value) {
    let daemon = common::daemon();
    let dir = common::scratch(&format!("mcap-{encoding}"));
    let file = dir.join("r.mcap");
    let out = Command::new(&daemon)
        .args(["--mode", "lockstep", "--steps", "300", "--quiet"])
        .args([
            "--record-encoding",
            encoding,
            "--record-state-every-steps",
            "100",
            "--record-keyframe-every-steps",
            "100",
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
    let rec = rotorhil_record::read(&file, true).expect("rotorhil reads it");
    std::fs::remove_dir_all(dir).ok();
    (rec, v)
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap_or_else(|| panic!("an array: {v}"))
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

/// Every message the reference reader decodes (protobuf from the file's descriptor set, or
/// JSON) equals what rotorhil reads, value for value, at the log time of its step.
#[test]
fn the_reference_mcap_reader_decodes_every_message_of_a_daemon_recording() {
    if let Err(why) = python_has_mcap() {
        if std::env::var_os("CI").is_some() {
            panic!("python3 -m pip install mcap zstandard mcap-protobuf-support is needed under CI: {why}");
        }
        eprintln!("skipped: the python mcap reader is not installed ({why})");
        return;
    }
    for (encoding, schema_encoding, names) in [
        (
            "protobuf",
            "protobuf",
            [
                "rotorhil.SensorFrame",
                "rotorhil.Command",
                "rotorhil.PlantState",
                "rotorhil.Keyframe",
            ],
        ),
        (
            "json",
            "jsonschema",
            [
                "rotorhil.SensorFrame.v2",
                "rotorhil.Command",
                "rotorhil.PlantState",
                "rotorhil.Keyframe",
            ],
        ),
    ] {
        let (rec, v) = record_and_decode(encoding);
        for topic in [
            "/rotorhil/sensors",
            "/rotorhil/command",
            "/rotorhil/state",
            "/rotorhil/keyframe",
        ] {
            assert_eq!(v["topics"][topic], encoding, "{encoding}: {v}");
        }
        for schema in names {
            assert_eq!(v["schemas"][schema], schema_encoding, "{encoding}: {v}");
        }
        assert_eq!(
            v["metadata"],
            serde_json::json!(["rotorhil.run", "rotorhil.summary"])
        );
        let sensors = v["messages"]["/rotorhil/sensors"]
            .as_array()
            .expect("sensors");
        let commands = v["messages"]["/rotorhil/command"]
            .as_array()
            .expect("commands");
        let states = v["messages"]["/rotorhil/state"].as_array().expect("states");
        assert_eq!((sensors.len(), commands.len()), (300, 300), "{encoding}");
        assert_eq!((rec.sensors.len(), rec.commands.len()), (300, 300));
        let state_steps: Vec<u64> = states
            .iter()
            .map(|s| s["step"].as_u64().unwrap_or(0))
            .collect();
        assert_eq!(state_steps, [0, 100, 200], "{encoding}");
        assert_eq!(f64s(&states[1]["x"]).len(), 30);
        for (k, (py, ours)) in sensors.iter().zip(&rec.sensors).enumerate() {
            assert_eq!(py["step"].as_u64(), Some(ours.step), "{encoding} step {k}");
            assert_eq!(
                py["log_time"].as_u64(),
                Some(ours.sim_time_ns),
                "{encoding} step {k}"
            );
            assert_eq!(
                f64s(&py["sensor_m"]),
                ours.sensors_m(),
                "{encoding} step {k}"
            );
            assert_eq!(
                f64s(&py["coil_current_a"]),
                ours.currents_a(),
                "{encoding} step {k}"
            );
            let codes: Vec<i64> = py["sensor_code"]
                .as_array()
                .map(|a| a.iter().filter_map(|c| c.as_i64()).collect())
                .unwrap_or_default();
            let want: Vec<i64> = ours.codes().iter().map(|&c| i64::from(c)).collect();
            assert_eq!(codes, want, "{encoding} step {k}");
        }
        for (k, (py, ours)) in commands.iter().zip(&rec.commands).enumerate() {
            assert_eq!(
                f64s(&py["current_a"]),
                ours.current_a,
                "{encoding} step {k}"
            );
            assert_eq!(py["log_time"].as_u64(), Some(rec.sensors[k].sim_time_ns));
        }
        assert!(
            rec.sensors
                .iter()
                .any(|s| s.sensors_m().iter().any(|&x| x != 0.0)),
            "the rotor moved: the comparison compared something"
        );
        // The keyframes of steps 100 and 200 (the one after the last step is not written),
        // each as rotorhil reads it: the plant state, the noise generator's position, the
        // delay rings, the command slots and the controller's filters.
        let keyframes = v["messages"]["/rotorhil/keyframe"]
            .as_array()
            .expect("keyframes");
        let steps: Vec<u64> = rec.keyframes.iter().map(|k| k.step).collect();
        assert_eq!(steps, [100, 200], "{encoding}");
        assert_eq!(keyframes.len(), 2, "{encoding}");
        for (py, ours) in keyframes.iter().zip(&rec.keyframes) {
            let plant = &py["plant"];
            assert_eq!(py["step"].as_u64(), Some(ours.step), "{encoding}");
            assert_eq!(py["version"].as_u64(), Some(1), "{encoding}");
            assert_eq!(py["log_time"].as_u64(), Some(ours.step * 50_000));
            assert_eq!(f64s(&plant["x"]), ours.plant.x, "{encoding}");
            let rng = &plant["noise_rng"];
            let word_pos = match encoding {
                "json" => rng["word_pos"].as_u64().map(u128::from),
                _ => rng["word_pos_low"].as_u64().map(u128::from),
            };
            assert_eq!(word_pos, Some(ours.plant.noise_rng.word_pos), "{encoding}");
            assert!(ours.plant.noise_rng.word_pos > 0, "the noise was drawn");
            let ring = &plant["faults"]["history"][0];
            let values = match encoding {
                "json" => ring
                    .as_array()
                    .expect("samples")
                    .iter()
                    .map(|s| s["value_m"].as_f64().expect("value"))
                    .collect(),
                _ => f64s(&ring["value_m"]),
            };
            let want: Vec<f64> = ours.plant.faults.history[0]
                .iter()
                .map(|s| s.value_m)
                .collect();
            assert_eq!(values, want, "{encoding}");
            let answers = py["sink"]["answers"].as_array().expect("answers");
            let steps: Vec<u64> = answers.iter().filter_map(|a| a["step"].as_u64()).collect();
            let want: Vec<u64> = ours.sink.answers.iter().map(|a| a.step).collect();
            assert_eq!(steps, want, "{encoding}");
            let axes = match encoding {
                "json" => &py["controller"],
                _ => &py["controller"]["axes"],
            };
            let ctl = ours.controller.as_ref().expect("in-process controller");
            assert_eq!(f64s(&axes[0]["lowpass"]), ctl[0].lowpass, "{encoding}");
            assert_eq!(axes[1]["integral"].as_f64(), Some(ctl[1].integral));
        }
    }
}
