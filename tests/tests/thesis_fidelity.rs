//! The rig model against the thesis's own numbers (RIG.md, Table III/IV, chapter 5), each with
//! its tolerance. Where our honest model lands differs from the thesis's FE code, the tolerance
//! is the one the issue states and the comment says where we land.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::modal::PlaneModes;
use rotorhil_plant::modes::{modes, Mode};
use rotorhil_plant::rig::Rig;
use rotorhil_plant::rotor::FreeFreeRotor;

fn rig() -> Rig {
    Rig::builtin().expect("the built-in rig loads")
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

/// The oscillating modes (frequency > 1 Hz) with at most `max_zeta` damping.
fn oscillating(ms: &[Mode], max_zeta: f64) -> Vec<Mode> {
    ms.iter()
        .copied()
        .filter(|m| m.frequency_hz > 1.0 && m.damping_ratio.abs() <= max_zeta)
        .collect()
}

#[test]
fn total_rotor_mass_is_1_420_kg() {
    // Table I: 0.346 + 0.830 + 0.246 = 1.422 kg; RIG.md: 1.420 kg. Tolerance 0.2 %.
    let r = rig();
    let rotor = FreeFreeRotor::assemble(&r.rotor, r.spec.rig.poisson_ratio);
    let m = rotor.total_mass_kg();
    assert!(rel(m, 1.420) < 0.002, "total mass {m} kg");
}

#[test]
fn free_free_bending_modes_match_the_thesis_within_4_percent() {
    // Thesis (its own FE code): 83.25, 312.9, 555.9 Hz. Ours: 81.03 (−2.7 %), 314.06 (+0.4 %),
    // 539.9 (−2.9 %) with Timoshenko elements and the file's data as given.
    let r = rig();
    let rotor = FreeFreeRotor::assemble(&r.rotor, r.spec.rig.poisson_ratio);
    let pm = PlaneModes::solve(&rotor.plane_mass, &rotor.plane_stiffness).expect("modes");
    assert_eq!(
        pm.rigid_count, 2,
        "two rigid-body modes per plane, four in all"
    );
    let f: Vec<f64> = pm
        .frequencies_rad_per_s
        .iter()
        .map(|w| w / std::f64::consts::TAU)
        .collect();
    for (k, thesis) in [83.25, 312.9, 555.9].into_iter().enumerate() {
        let ours = f[pm.rigid_count + k];
        assert!(
            rel(ours, thesis) < 0.04,
            "bending mode {}: {ours:.2} Hz vs thesis {thesis} Hz",
            k + 1
        );
    }
}

#[test]
fn reduced_and_full_order_free_free_models_agree() {
    // The reduced model keeps the free-free modes exactly: its bending frequencies equal the
    // full-order state-space eigenvalues within 1e-4 relative, and both show 4 rigid modes.
    let r = rig();
    for full in [false, true] {
        let m = MechanicalModel::finite_element(&r, Supports::FreeFree, full).expect("model");
        let ms = modes(&Lti::mechanical(&m).expect("lti"), 0.0).expect("modes");
        let rigid = ms.iter().filter(|m| m.rigid).count();
        assert_eq!(rigid, 4, "full_order={full}: {rigid} rigid modes");
        let first = oscillating(&ms, 0.1)[0].natural_frequency_hz;
        assert!(
            rel(first, 81.029) < 1e-4,
            "full_order={full}: first bending {first}"
        );
    }
}

#[test]
fn supported_open_loop_has_the_divergent_root_of_the_negative_amb_stiffness() {
    // The AMB's K_x = −2.1e4 N/m makes the open loop unstable: a real root λ > 0 per plane.
    // It is the three-mass "0 Hz" of the thesis.
    let r = rig();
    for model in [
        MechanicalModel::finite_element(&r, Supports::Supported, false).expect("fe"),
        MechanicalModel::three_mass(&r, Supports::Supported).expect("3m"),
    ] {
        let ms = modes(&Lti::mechanical(&model).expect("lti"), 0.0).expect("modes");
        let divergent: Vec<&Mode> = ms
            .iter()
            .filter(|m| m.frequency_hz == 0.0 && m.growth_rate_per_s > 1.0)
            .collect();
        assert_eq!(divergent.len(), 2, "{}: {divergent:?}", model.description);
        // And the first oscillating mode is the thesis's ~37–39 Hz one (FE 35.8, three-mass 38.8).
        let first = oscillating(&ms, 0.1)[0].frequency_hz;
        assert!(
            (35.0..40.0).contains(&first),
            "{}: first mode {first} Hz",
            model.description
        );
    }
}

#[test]
fn three_mass_open_loop_gives_38_8_and_236_6_hz() {
    // The thesis's 39.0 and 236.5 Hz read as Re √λ / 2π of M⁻¹K: 38.80 and 236.56 Hz. Our
    // damped modes' natural frequencies |λ|/2π must match within 0.5 %.
    let r = rig();
    let m = MechanicalModel::three_mass(&r, Supports::Supported).expect("3m");
    let ms = modes(&Lti::mechanical(&m).expect("lti"), 0.0).expect("modes");
    let osc = oscillating(&ms, 1.0);
    let first = osc[0].natural_frequency_hz;
    let second = osc
        .iter()
        .map(|m| m.natural_frequency_hz)
        .fold(0.0, f64::max);
    assert!(rel(first, 38.8) < 0.005, "first {first}");
    assert!(rel(second, 236.6) < 0.005, "second {second}");
}

#[test]
fn closed_loop_first_mode_matches_the_measured_29_6_and_30_3_hz() {
    // Measured closed-loop first mode: 29.6 Hz with A, 30.3 Hz with B (section 5.2/5.3).
    // Ours (FE): A 29.21/29.35 Hz, B 29.51/29.64 Hz (x/y). Tolerance 5 %. Both loops stable.
    let r = rig();
    let fe = MechanicalModel::finite_element(&r, Supports::Supported, false).expect("fe");
    let tm = MechanicalModel::three_mass(&r, Supports::Supported).expect("3m");
    for (name, measured) in [("A", 29.6), ("B", 30.3)] {
        let c = ControllerSpec::resolve(name).expect("controller");
        for model in [&fe, &tm] {
            let ms =
                modes(&Lti::closed_loop(model, &r, &c).expect("closed loop"), 0.0).expect("modes");
            let unstable: Vec<&Mode> = ms.iter().filter(|m| m.growth_rate_per_s > 0.0).collect();
            assert!(
                unstable.is_empty(),
                "{name} on {}: unstable {unstable:?}",
                model.description
            );
            let first = oscillating(&ms, 0.3)[0].frequency_hz;
            assert!(
                rel(first, measured) < 0.05,
                "{name} on {}: {first} Hz vs {measured}",
                model.description
            );
        }
    }
}

#[test]
fn amplifier_bandwidth_decision_barely_moves_the_first_mode() {
    // config/rk4-amb.toml: the amplifier bandwidth is our decision (1 kHz); between 500 Hz and
    // 2 kHz the closed-loop first mode with B moves by less than 0.2 %.
    let mut r = rig();
    let c = ControllerSpec::resolve("B").expect("B");
    let mut firsts = Vec::new();
    for bw in [500.0, 1000.0, 2000.0] {
        r.spec.amb_mut(0).expect("an AMB").amplifier.bandwidth_hz = bw;
        let fe = MechanicalModel::finite_element(&r, Supports::Supported, false).expect("fe");
        let ms = modes(&Lti::closed_loop(&fe, &r, &c).expect("cl"), 0.0).expect("modes");
        firsts.push(oscillating(&ms, 0.3)[0].frequency_hz);
    }
    let spread = (firsts[2] - firsts[0]).abs() / firsts[1];
    assert!(spread < 0.002, "first mode {firsts:?}");
}

#[test]
fn forward_whirl_rises_and_backward_falls_with_speed() {
    // The disk mode (free-free first bending, ~81 Hz): gyroscopics split it, forward up.
    let r = rig();
    let m = MechanicalModel::finite_element(&r, Supports::FreeFree, false).expect("fe");
    let lti = Lti::mechanical(&m).expect("lti");
    let pair = |rpm: f64| {
        let ms = modes(&lti, rpm * RAD_PER_S_PER_RPM).expect("modes");
        let near: Vec<Mode> = ms
            .into_iter()
            .filter(|m| (60.0..110.0).contains(&m.frequency_hz))
            .collect();
        let fw = near
            .iter()
            .find(|m| m.whirl == rotorhil_plant::modes::Whirl::Forward)
            .expect("forward")
            .frequency_hz;
        let bw = near
            .iter()
            .find(|m| m.whirl == rotorhil_plant::modes::Whirl::Backward)
            .expect("backward")
            .frequency_hz;
        (fw, bw)
    };
    let (f5, b5) = pair(5000.0);
    let (f15, b15) = pair(15000.0);
    assert!(
        f15 > f5 && f5 > b5 && b5 > b15,
        "forward {f5} → {f15}, backward {b5} → {b15}"
    );
}

#[test]
fn campbell_of_the_closed_loop_finds_the_first_critical_speed() {
    // Measured critical speeds: 1813 rpm (A), 1833 rpm (B). Our FE closed loop with B crosses
    // at ~1780 rpm; checked within 5 %.
    let r = rig();
    let fe = MechanicalModel::finite_element(&r, Supports::Supported, false).expect("fe");
    let lti = Lti::closed_loop(&fe, &r, &ControllerSpec::resolve("B").expect("B")).expect("cl");
    let options = rotorhil_plant::campbell::CampbellOptions {
        max_speed_rpm: 5000.0,
        points: 100,
        max_frequency_hz: 1000.0,
        max_damping_ratio: 0.5,
    };
    let d = rotorhil_plant::campbell::campbell(&lti, &options).expect("campbell");
    let first = d
        .critical_speeds
        .iter()
        .find(|c| c.whirl == rotorhil_plant::modes::Whirl::Forward)
        .expect("a forward critical speed");
    assert!(rel(first.speed_rpm, 1833.0) < 0.05, "{first:?}");
}
