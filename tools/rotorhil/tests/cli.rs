//! The `rotorhil` command as a user runs it: exit codes, JSON shape, files written.

use std::path::PathBuf;
use std::process::{Command, Output};

fn rotorhil(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(args)
        .output()
        .expect("runs")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rotorhil-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

#[test]
fn modes_json_has_the_documented_fields_sorted_by_frequency() {
    let out = rotorhil(&["modes", "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let modes = v["modes"].as_array().expect("modes array");
    assert!(!modes.is_empty());
    let mut last = -1.0;
    for m in modes {
        for key in [
            "frequency_hz",
            "natural_frequency_hz",
            "damping_ratio",
            "growth_rate_per_s",
        ] {
            assert!(m[key].is_f64(), "{key} in {m}");
        }
        assert!(["forward", "backward", "none"].contains(&m["whirl"].as_str().expect("whirl")));
        assert!(m["rigid"].is_boolean());
        let f = m["frequency_hz"].as_f64().expect("f");
        assert!(f >= last, "not sorted: {f} after {last}");
        last = f;
    }
    // The open loop lists its unstable real root rather than dropping it.
    assert!(modes
        .iter()
        .any(|m| m["growth_rate_per_s"].as_f64() > Some(0.0)));
}

#[test]
fn modes_of_both_models_in_every_loop() {
    for model in ["fe", "three-mass"] {
        for lp in [
            &["--free-free"][..],
            &["--supported"],
            &["--closed-loop", "A"],
            &["--closed-loop", "B"],
        ] {
            let mut args = vec!["modes", "--model", model, "--speed-rpm", "2000"];
            args.extend_from_slice(lp);
            let out = rotorhil(&args);
            assert!(
                out.status.success(),
                "{args:?}: {}",
                String::from_utf8_lossy(&out.stderr)
            );
            assert!(String::from_utf8_lossy(&out.stdout).contains("frequency_hz"));
        }
    }
}

#[test]
fn campbell_writes_json_and_svg() {
    let dir = scratch("campbell");
    let svg = dir.join("campbell.svg");
    let out = rotorhil(&[
        "campbell",
        "--points",
        "40",
        "--json",
        "--svg",
        svg.to_str().expect("utf8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["speeds_rpm"].as_array().expect("speeds").len(), 40);
    assert!(!v["forward_hz"].as_array().expect("forward").is_empty());
    assert!(!v["critical_speeds"]
        .as_array()
        .expect("criticals")
        .is_empty());
    let text = std::fs::read_to_string(&svg).expect("svg written");
    assert!(text.contains("Rotor speed (rpm)") && text.contains("Whirl frequency (Hz)"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bode_writes_csv_and_svg_with_the_resonance() {
    let dir = scratch("bode");
    let (csv, svg) = (dir.join("b.csv"), dir.join("b.svg"));
    let out = rotorhil(&[
        "bode",
        "--input",
        "amb-current-x",
        "--output",
        "amb-sensor-x",
        "--closed-loop",
        "B",
        "--csv",
        csv.to_str().expect("utf8"),
        "--svg",
        svg.to_str().expect("utf8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = std::fs::read_to_string(&csv).expect("csv");
    let mut lines = text.lines();
    assert_eq!(
        lines.next(),
        Some("frequency_hz,magnitude_m_per_A,magnitude_db,phase_deg")
    );
    // The peak of the closed-loop response sits near the closed-loop first mode (~29.5 Hz).
    let (mut best_f, mut best_m) = (0.0, 0.0);
    for line in lines {
        let cols: Vec<f64> = line
            .split(',')
            .map(|c| c.parse().expect("number"))
            .collect();
        if cols[1] > best_m {
            (best_f, best_m) = (cols[0], cols[1]);
        }
    }
    assert!((27.0..32.0).contains(&best_f), "peak at {best_f} Hz");
    assert!(std::fs::read_to_string(&svg)
        .expect("svg")
        .contains("Phase (deg)"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn bad_arguments_fail_with_a_clear_message() {
    let out = rotorhil(&["bode", "--output", "amb-sensor-z"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown signal `amb-sensor-z`"));
    let out = rotorhil(&["modes", "--closed-loop", "/nonexistent/ctl.toml"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/ctl.toml"));
    let out = rotorhil(&["modes", "--config", "/nonexistent/rig.toml"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/rig.toml"));
    let out = rotorhil(&["campbell", "--max-rpm=-5"]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--max-rpm -5"));
}

#[test]
fn simulate_repeats_its_json_and_writes_its_plots() {
    let dir = scratch("simulate");
    let args = [
        "simulate",
        "--speeds",
        "1000,2000",
        "--settle-s",
        "0.5",
        "--run-up-to-rpm",
        "2500",
        "--accel-rpm-per-s",
        "1000",
        "--json",
    ];
    let a = rotorhil(&args);
    assert!(a.status.success(), "{}", String::from_utf8_lossy(&a.stderr));
    let mut with_svg = args.to_vec();
    let svg_dir = dir.to_str().expect("utf-8 path");
    with_svg.extend(["--svg", svg_dir]);
    let b = rotorhil(&with_svg);
    assert_eq!(a.stdout, b.stdout, "the same run twice, bit for bit");
    let v: serde_json::Value = serde_json::from_slice(&a.stdout).expect("JSON");
    assert_eq!(v["runs"].as_array().expect("runs").len(), 2);
    assert!(v["runs"][1]["axes"]["amb_x"]["cost"].as_f64().expect("J") > 0.0);
    assert_eq!(v["runs"][1]["axes"]["amb_y"]["sensor"], "amb_y");
    assert!(
        v["runs"][0]["harmonics"]["disk_y"]["amplitude_m"]
            .as_f64()
            .expect("m")
            > 0.0
    );
    assert!(
        v["run_up"][0]["half_peak_to_peak_m"]["amb_x"]
            .as_f64()
            .expect("m")
            >= 0.0
    );
    assert_eq!(v["run_up_peak_sensor"], "amb_x");
    for f in [
        "orbit-2000rpm-amb_x-amb_y.svg",
        "orbit-1000rpm-disk_x-disk_y.svg",
        "time-1000rpm.svg",
        "run-up.svg",
    ] {
        let text = std::fs::read_to_string(dir.join(f)).expect(f);
        assert!(text.starts_with("<svg"), "{f}");
    }
    let bad = rotorhil(&["simulate", "--speeds", "1000,99999"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("99999"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sweep_json_follows_the_model_and_bad_ranges_are_refused() {
    let out = rotorhil(&[
        "sweep",
        "--points",
        "4",
        "--from-hz",
        "20",
        "--to-hz",
        "400",
        "--settle-s",
        "0.5",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let points = v["points"].as_array().expect("points");
    assert_eq!(points.len(), 4);
    for p in points {
        let err_db =
            p["measured_db"].as_f64().expect("dB") - p["model_discrete_db"].as_f64().expect("dB");
        assert!(err_db.abs() < 1.0, "{p}");
    }
    let bad = rotorhil(&["sweep", "--to-hz", "12000"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("12000"));
}

#[test]
fn export_writes_a_csv_row_per_recorded_step_with_exact_values() {
    use rotorhil_plant::plant::Command;
    let manifest =
        rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin().expect("rig"));
    let dir = scratch("export");
    let file = dir.join("r.mcap");
    let info = rotorhil_record::RunInfo {
        format: rotorhil_record::FORMAT.to_owned(),
        rig_source: "test".to_owned(),
        rig_fingerprint: "0".repeat(64),
        plant: "test".to_owned(),
        step_ns: 50_000,
        speed_rpm: 0.0,
        input_delay_steps: 1,
        controller: "none".to_owned(),
        mode: "lockstep".to_owned(),
        state_count: 2,
        manifest: rotorhil_rt::manifest_json::ManifestJson::of(&manifest),
        message_encoding: rotorhil_record::Encoding::Json,
        state_every_steps: 1,
        keyframe_every_steps: 0,
    };
    let (mut port, recorder) = rotorhil_record::start(&file, &info).expect("starts");
    for k in 0..5u64 {
        let mut r = rotorhil_protocol::v2::SensorFrame {
            step: k,
            sim_time_ns: k * 50_000,
            sensor_count: 4,
            axis_count: 2,
            manifest_id: manifest.id,
            ..Default::default()
        };
        r.sensor_code[0] = k as i32;
        r.sensor_m[0] = 0.1 + k as f64 * 1e-7;
        let c = Command::xy(1.0 / 3.0, -0.0);
        port.push(&r, c, (1, 0.25), &[k as f64, -1.5]);
    }
    let outcome = recorder.finish(port, &[], 0, "digest").expect("finishes");
    assert_eq!((outcome.steps_recorded, outcome.steps_lost), (5, 0));
    let out = rotorhil(&["export", file.to_str().expect("utf8"), "--csv", "--state"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("utf-8");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 6, "a header and 5 rows");
    assert!(
        lines[0].ends_with("injected_axis,injected_a,x0,x1"),
        "{}",
        lines[0]
    );
    let row: Vec<&str> = lines[4].split(',').collect();
    assert_eq!(row[0], "3");
    assert_eq!(
        row[2].parse::<f64>().expect("amb_x").to_bits(),
        (0.1 + 3.0 * 1e-7f64).to_bits()
    );
    assert_eq!(
        row[16].parse::<f64>().expect("command").to_bits(),
        (1.0f64 / 3.0).to_bits()
    );
    // The injected axis by the manifest's name (it was `y` when injections knew x and y only).
    assert_eq!(&row[18..], &["amb_y", "0.25", "3", "-1.5"]);
    std::fs::remove_dir_all(dir).ok();
}

/// The second built-in rig (two AMBs, no bushing): the analyses run on it with its own channel
/// names and supports, `simulate` and `sweep` among them; names it does not have are refused
/// with the list of those it has.
#[test]
fn the_two_amb_rig_is_analysed_by_its_own_names() {
    let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rk4-two-amb.toml");
    let out = rotorhil(&["modes", "--config", rig]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "{text}");
    assert!(
        text.contains("supported, open loop (amb1 K_x + amb2 K_x)"),
        "{text}"
    );

    // bode's default signals are the rig's first current axis and first sensor.
    let out = rotorhil(&["bode", "--config", rig, "--points", "20"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("current-amb1_x -> amb1_x at 0 rpm"), "{text}");

    let out = rotorhil(&[
        "simulate",
        "--config",
        rig,
        "--controller",
        "B2",
        "--speeds",
        "1000",
        "--settle-s",
        "0.5",
        "--run-up-to-rpm",
        "0",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for want in [
        "rig rk4-two-amb, controller B2",
        "amb1_x µm",
        "disk_y µm",
        "J amb2_y",
        "amb2_y from amb2_y",
    ] {
        assert!(text.contains(want), "{want}: {text}");
    }
    assert!(!text.contains("Table VIII"), "{text}");
    let dir = scratch("two-amb-simulate");
    let out = rotorhil(&[
        "simulate",
        "--config",
        rig,
        "--controller",
        "B2",
        "--speeds",
        "1000",
        "--settle-s",
        "0.5",
        "--run-up-to-rpm",
        "1500",
        "--accel-rpm-per-s",
        "3000",
        "--peak-sensor",
        "disk_x",
        "--json",
        "--svg",
        dir.to_str().expect("utf-8 path"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let harmonics = v["runs"][0]["harmonics"].as_object().expect("harmonics");
    assert_eq!(
        harmonics.keys().map(String::as_str).collect::<Vec<_>>(),
        ["amb1_x", "amb1_y", "amb2_x", "amb2_y", "disk_x", "disk_y"],
        "manifest order"
    );
    assert!(v["runs"][0]["axes"]["amb2_x"]["cost"].as_f64().expect("J") > 0.0);
    assert_eq!(v["run_up_peak_sensor"], "disk_x");
    for f in [
        "orbit-1000rpm-amb1_x-amb1_y.svg",
        "orbit-1000rpm-amb2_x-amb2_y.svg",
        "orbit-1000rpm-disk_x-disk_y.svg",
        "time-1000rpm.svg",
        "run-up.svg",
    ] {
        let text = std::fs::read_to_string(dir.join(f)).expect(f);
        assert!(text.starts_with("<svg"), "{f}");
    }
    std::fs::remove_dir_all(&dir).ok();
    let out = rotorhil(&[
        "simulate",
        "--config",
        rig,
        "--controller",
        "B2",
        "--peak-sensor",
        "amb_x",
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success()
            && err.contains("--peak-sensor: no sensor channel `amb_x`")
            && err.contains("amb1_x, amb1_y, amb2_x, amb2_y, disk_x, disk_y"),
        "{err}"
    );

    let out = rotorhil(&[
        "sweep",
        "--config",
        rig,
        "--controller",
        "B2",
        "--axis",
        "amb2_y",
        "--points",
        "3",
        "--from-hz",
        "20",
        "--to-hz",
        "400",
        "--settle-s",
        "0.5",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(
        (&v["axis"], &v["output"]),
        (&"amb2_y".into(), &"amb2_y".into())
    );
    let points = v["points"].as_array().expect("points");
    assert_eq!(points.len(), 3);
    for p in points {
        let err_db =
            p["measured_db"].as_f64().expect("dB") - p["model_discrete_db"].as_f64().expect("dB");
        assert!(err_db.abs() < 0.5, "{p}");
    }
    let out = rotorhil(&[
        "sweep",
        "--config",
        rig,
        "--controller",
        "B2",
        "--axis",
        "amb1_x",
        "--output",
        "disk_x",
        "--points",
        "2",
        "--settle-s",
        "0.2",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("closed loop, disk_x / injected current (axis amb1_x)"),
        "{text}"
    );
    for (args, want) in [
        (
            &["--axis", "amb_x"][..],
            "--axis: no current axis `amb_x` on this rig; it has: amb1_x, amb1_y, amb2_x, amb2_y",
        ),
        (
            &["--output", "amb_y"][..],
            "--output: no sensor channel `amb_y` on this rig",
        ),
        (
            &["--loop", "sensitivity", "--output", "disk_x"][..],
            "--output: the sensitivity is of the axis",
        ),
    ] {
        let out = rotorhil(&[&["sweep", "--config", rig, "--controller", "B2"][..], args].concat());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(want), "{err}");
    }
    // The sensitivity of a later axis, in the continuous model and the discrete loop.
    let out = rotorhil(&[
        "bode",
        "--config",
        rig,
        "--closed-loop",
        "B2",
        "--sensitivity",
        "--input",
        "current-amb2_y",
    ]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        text.contains("on current-amb2_y") && text.contains("model, discrete loop"),
        "{text}"
    );
}
