//! The ISO 14839-3 sensitivity function in `rotorhil sweep --loop sensitivity` and `rotorhil
//! bode --sensitivity`, and measured off a daemon recording (`rotorhild --sine-sweep
//! --record`) through `rotorhil_rt::sensitivity::measure`: measured beside the model.

mod common;

use std::process::{Command, Output};

use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::FaultNames;
use rotorhil_rt::sensitivity::{measure, AxisStep};
use rotorhil_rt::sine_sweep::{DiscreteLoopModel, SinePlan};

fn rotorhil(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(args)
        .output()
        .expect("runs")
}

#[test]
fn sweep_reports_the_sensitivity_measured_beside_the_model_with_zones() {
    let out = rotorhil(&[
        "sweep",
        "--loop",
        "sensitivity",
        "--points",
        "5",
        "--from-hz",
        "20",
        "--to-hz",
        "600",
        "--json",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["unit"], "dB re 1 A/A");
    for p in v["points"].as_array().expect("points") {
        let err = p["measured_db"].as_f64().unwrap() - p["model_discrete_db"].as_f64().unwrap();
        assert!(err.abs() < 0.5, "{p}");
    }
    let peaks = &v["sensitivity_peak"];
    for k in ["measured", "model_discrete", "model_continuous"] {
        let db = peaks[k]["magnitude_db"].as_f64().expect(k);
        assert!(db > 0.0 && db < 20.0, "{k}: {db}");
        assert!(["A", "B", "C", "D"].contains(&peaks[k]["zone"].as_str().expect(k)));
    }
    // The model's peak is over a dense grid: never below the measured one by more than noise.
    assert!(
        peaks["model_discrete"]["magnitude_db"].as_f64().unwrap()
            > peaks["measured"]["magnitude_db"].as_f64().unwrap() - 0.2
    );
    let text = rotorhil(&["sweep", "--loop", "sensitivity", "--points", "3"]);
    let text = String::from_utf8_lossy(&text.stdout);
    assert!(text.contains("ISO 14839-3 peak sensitivity"), "{text}");
    assert!(text.contains("zone "), "{text}");
}

#[test]
fn bode_sensitivity_needs_a_closed_loop_and_prints_both_models() {
    let bad = rotorhil(&["bode", "--sensitivity"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--closed-loop"));
    let bad = rotorhil(&[
        "bode",
        "--closed-loop",
        "B",
        "--sensitivity",
        "--input",
        "disk-force-x",
    ]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("disk-force-x"));
    let out = rotorhil(&["bode", "--closed-loop", "B", "--sensitivity"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("model, continuous"), "{text}");
    assert!(text.contains("model, discrete loop"), "{text}");
}

#[test]
fn a_recorded_daemon_sweep_gives_the_model_sensitivity() {
    let daemon = common::daemon();
    let dir = common::scratch("recsens");
    let file = dir.join("sweep.mcap");
    let out = Command::new(&daemon)
        .args(["--mode", "lockstep", "--speed-rpm", "0", "--quiet"])
        .args(["--sine-sweep", "x:0.1:20:600:6", "--sweep-dwell-s", "1.2"])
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
    let rec = rotorhil_record::read(&file, false).expect("recording");
    // The sweep named its axis `x`; the log, resolved against the run's manifest, has it as
    // axis 0, the manifest's `amb_x`.
    let amb_x = FaultNames::of(&rec.manifest).axis_name(0).expect("amb_x");
    assert_eq!(amb_x.as_str(), "amb_x");
    let plan = SinePlan::from_events(&rec.summary.events, amb_x).expect("plan");
    assert_eq!(plan.frequencies_hz.len(), 6);
    let data: Vec<AxisStep> = rec
        .commands
        .iter()
        .map(|c| AxisStep {
            step: c.step,
            command_a: c.current_a[0],
            injected_a: if c.injected_axis == 0 {
                c.injected_a
            } else {
                0.0
            },
        })
        .collect();
    let step_s = rec.info.step_ns as f64 * 1e-9;
    let measured = measure(&data, &plan, step_s).expect("measured");
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let spec = rotorhil_plant::controller_spec::ControllerSpec::resolve("B").expect("B");
    let max = rig.max_control_current_a();
    let ctl =
        rotorhil_rt::controller_bridge::reference_controller(&spec, plant.step_s, max).expect("B");
    let model = DiscreteLoopModel::new(&rig, &ctl, 0.0).expect("model");
    for p in &measured {
        let s = model.sensitivity(0, p.frequency_hz).expect("model");
        let db = p.magnitude_db - 20.0 * s.norm().log10();
        let deg = (p.phase_deg - s.arg().to_degrees() + 540.0).rem_euclid(360.0) - 180.0;
        assert!(db.abs() < 0.5 && deg.abs() < 3.0, "{p:?}: {db} dB, {deg}°");
    }
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["bode", "--closed-loop", "B", "--sensitivity", "--recording"])
        .arg(&file)
        .output()
        .expect("rotorhil runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("measured"));
    std::fs::remove_dir_all(dir).ok();
}
