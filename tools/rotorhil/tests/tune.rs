//! `rotorhil tune` against its own cost surface: the reported cell is the minimum (J recomputed
//! at its neighbours by the library), it lies inside the search range, and its loop is stable.

use std::process::Command;

use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::rig::Rig;
use rotorhil_plant::tune::{CostSettings, PdTuning};

fn tune(model: &str, extra: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["tune", "--model", model, "--json"])
        .args(extra)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

fn tuning(model: &str) -> PdTuning {
    let rig = Rig::builtin().expect("rig");
    let mech = match model {
        "fe" => MechanicalModel::finite_element(&rig, Supports::Supported, false),
        _ => MechanicalModel::three_mass(&rig, Supports::Supported),
    }
    .expect("model");
    PdTuning::new(&mech, &rig).expect("tuning")
}

/// Thesis units (A/µm before K_t = 1e-4) to SI.
const SI: f64 = 1e-4 * 1e6;

#[test]
fn three_mass_tune_lands_on_the_minimum_of_its_own_cost_surface() {
    let v = tune("three-mass", &[]);
    let (kp, kd, cost) = (
        v["kp"].as_f64().expect("kp"),
        v["kd"].as_f64().expect("kd"),
        v["cost"].as_f64().expect("cost"),
    );
    assert_eq!(v["model"], "three-mass");
    let t = tuning("three-mass");
    let s = CostSettings::default();
    let here = t.cost(kp * SI, kd * SI, &s).cost.expect("stable");
    assert!(
        (here / cost - 1.0).abs() < 1e-12,
        "{here} recomputed, {cost} reported"
    );
    for dkp in [-1.0, 0.0, 1.0] {
        for dkd in [-0.01, 0.0, 0.01] {
            if dkp == 0.0 && dkd == 0.0 {
                continue;
            }
            let j = t
                .cost((kp + dkp) * SI, (kd + dkd) * SI, &s)
                .cost
                .expect("stable neighbour");
            assert!(
                j >= cost,
                "neighbour ({}, {}) has J {j} < {cost}",
                kp + dkp,
                kd + dkd
            );
        }
    }
}

#[test]
fn both_models_tune_inside_the_range_to_a_stable_loop() {
    for model in ["three-mass", "fe"] {
        let v = tune(model, &[]);
        let (kp, kd) = (v["kp"].as_f64().expect("kp"), v["kd"].as_f64().expect("kd"));
        assert!(
            kp > 50.0 && kp < 100.0 && kd > 0.1 && kd < 0.4,
            "{model}: ({kp}, {kd}) is on the edge of the search range"
        );
        let growth = tuning(model).cost(kp * SI, kd * SI, &CostSettings::default());
        assert!(
            growth.max_growth_rate_per_s < 0.0,
            "{model}: unstable at the optimum"
        );
        let cells = v["grid"].as_array().expect("grid").len();
        assert_eq!(cells, 51 * 31, "{model}: the default grid");
    }
}

#[test]
fn an_unstable_cell_has_no_cost_and_bad_ranges_are_refused() {
    // K_P = 1 A/µm × K_t = 100 A/m is far below what the AMB's negative stiffness needs
    // (2.1e4 N/m / 11.74 N/A ≈ 1800 A/m): J is null there; K_P = 41 holds the rotor.
    let v = tune("three-mass", &["--kp", "1:41:40", "--kd", "0.1:0.1:0.1"]);
    assert!(v["grid"][0]["cost"].is_null(), "{}", v["grid"][0]);
    assert!(v["grid"][1]["cost"].is_f64(), "{}", v["grid"][1]);
    assert_eq!(
        (v["unstable_cells"].as_u64(), v["kp"].as_f64()),
        (Some(1), Some(41.0))
    );
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["tune", "--kp", "100:50:1"])
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("100:50:1"));
}
