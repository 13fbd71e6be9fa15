//! The reduced FE model against the full order, with and without the residual-flexibility
//! (static) correction, on the figures issue 11 names; and the full order's slow roots.
//!
//! Each accuracy claim has its tolerance against the full order; the plain reduction's misses
//! are asserted too, so the test shows what the correction is for.
//! `cargo test -p rotorhil-plant --test reduction_accuracy -- --nocapture` prints the table.

use nalgebra::Complex;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::lti::{Lti, Signal};
use rotorhil_plant::mechanical::{Axis, MechanicalModel, Supports};
use rotorhil_plant::modes::{modes, Mode, Whirl};
use rotorhil_plant::rig::Rig;

/// The three models compared: full order, reduced (1500 Hz, free-free modes only), and
/// reduced with the static correction.
fn models(supports: Supports) -> [(&'static str, Rig, MechanicalModel); 3] {
    let build = |full: bool, correction: bool| {
        let mut rig = Rig::builtin().expect("the built-in rig loads");
        rig.spec.reduction.static_correction = correction;
        let m = MechanicalModel::finite_element(&rig, supports, full).expect("model");
        (rig, m)
    };
    let (r0, m0) = build(true, false);
    let (r1, m1) = build(false, false);
    let (r2, m2) = build(false, true);
    [("full", r0, m0), ("reduced", r1, m1), ("corrected", r2, m2)]
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b) / b
}

/// The heavily damped root at the bushing end (ζ > 0.9, 50–150 Hz), open loop at standstill.
fn bushing_root(ms: &[Mode]) -> Mode {
    *ms.iter()
        .find(|m| m.damping_ratio > 0.9 && (50.0..150.0).contains(&m.frequency_hz))
        .expect("a heavily damped root between 50 and 150 Hz")
}

#[test]
fn the_bushing_end_root_needs_the_static_correction() {
    // Full 79.67 Hz ζ 0.980; free-free modes alone 100.27 Hz ζ 0.966 (+25.9 %); corrected
    // within 0.1 % in frequency and 0.002 in ζ.
    let found: Vec<(&str, Mode)> = models(Supports::Supported)
        .iter()
        .map(|(name, _, m)| {
            let ms = modes(&Lti::mechanical(m).expect("lti"), 0.0).expect("modes");
            (*name, bushing_root(&ms))
        })
        .collect();
    let full = found[0].1;
    for (name, m) in &found {
        println!(
            "bushing-end root, {name}: {:.3} Hz, ζ {:.4} ({:+.2} % in frequency)",
            m.frequency_hz,
            m.damping_ratio,
            100.0 * rel(m.frequency_hz, full.frequency_hz)
        );
    }
    let (plain, corrected) = (found[1].1, found[2].1);
    assert!(
        rel(plain.frequency_hz, full.frequency_hz) > 0.2,
        "{plain:?}"
    );
    assert!(
        rel(corrected.frequency_hz, full.frequency_hz).abs() < 1e-3,
        "{corrected:?}"
    );
    assert!(
        (corrected.damping_ratio - full.damping_ratio).abs() < 2e-3,
        "{corrected:?}"
    );
}

#[test]
fn the_890_hz_forward_mode_at_15000_rpm_keeps_its_damping_with_the_correction() {
    // Closed loop with B at 15 000 rpm, the forward mode near 890 Hz (the fifth forward root
    // above 1 Hz): full 890.31 Hz ζ 0.0297; reduced +0.61 % and −17.5 % in ζ; corrected within
    // 0.3 % in frequency and 2 % in ζ.
    let b = ControllerSpec::resolve("B").expect("B");
    let found: Vec<(&str, Mode)> = models(Supports::Supported)
        .iter()
        .map(|(name, rig, m)| {
            let lti = Lti::closed_loop(m, rig, &b).expect("closed loop");
            let ms = modes(&lti, 15_000.0 * RAD_PER_S_PER_RPM).expect("modes");
            let mode = *ms
                .iter()
                .find(|m| m.whirl == Whirl::Forward && (850.0..950.0).contains(&m.frequency_hz))
                .expect("a forward mode between 850 and 950 Hz");
            (*name, mode)
        })
        .collect();
    let full = found[0].1;
    for (name, m) in &found {
        println!(
            "forward ~890 Hz mode at 15 000 rpm, {name}: {:.3} Hz ({:+.2} %), ζ {:.5} ({:+.1} %)",
            m.frequency_hz,
            100.0 * rel(m.frequency_hz, full.frequency_hz),
            m.damping_ratio,
            100.0 * rel(m.damping_ratio, full.damping_ratio)
        );
    }
    let (plain, corrected) = (found[1].1, found[2].1);
    assert!(
        rel(plain.damping_ratio, full.damping_ratio) < -0.1,
        "{plain:?}"
    );
    assert!(
        rel(corrected.frequency_hz, full.frequency_hz).abs() < 3e-3,
        "{corrected:?}"
    );
    assert!(
        rel(corrected.damping_ratio, full.damping_ratio).abs() < 0.02,
        "{corrected:?}"
    );
}

/// Synchronous unbalance response at the disk probe (x), closed loop with B, per kg·m of
/// unbalance: `|H_xx − i H_xy| Ω²` (the unbalance force is `m e Ω² (cos Ωt, sin Ωt)`).
fn unbalance_response_m_per_kg_m(lti: &Lti, rpm: f64) -> f64 {
    let w = rpm * RAD_PER_S_PER_RPM;
    let f = [w / std::f64::consts::TAU];
    let h = |input| {
        lti.frequency_response(input, Signal::Sensor(2), w, &f)
            .expect("response")[0]
    };
    let (hxx, hxy) = (h(Signal::DiskForce(Axis::X)), h(Signal::DiskForce(Axis::Y)));
    (hxx - Complex::new(0.0, 1.0) * hxy).norm() * w * w
}

#[test]
fn the_unbalance_response_near_the_critical_speed_matches_the_full_order_with_the_correction() {
    // 1500–2100 rpm every 10 rpm around the first critical speed (~1780 rpm): the reduced
    // model is up to ~0.6 % off, the corrected one within 1e-4.
    let b = ControllerSpec::resolve("B").expect("B");
    let speeds: Vec<f64> = (0..=60).map(|k| 1500.0 + 10.0 * k as f64).collect();
    let curves: Vec<(&str, Vec<f64>)> = models(Supports::Supported)
        .iter()
        .map(|(name, rig, m)| {
            let lti = Lti::closed_loop(m, rig, &b).expect("closed loop");
            let c = speeds
                .iter()
                .map(|&s| unbalance_response_m_per_kg_m(&lti, s))
                .collect();
            (*name, c)
        })
        .collect();
    let full = &curves[0].1;
    let peak = full.iter().cloned().fold(0.0, f64::max);
    let worst = |c: &[f64]| {
        c.iter()
            .zip(full)
            .map(|(a, b)| rel(*a, *b).abs())
            .fold(0.0, f64::max)
    };
    for (name, c) in &curves {
        let at_peak = c[full.iter().position(|&v| v == peak).expect("peak")];
        println!(
            "unbalance response 1500–2100 rpm, {name}: peak {at_peak:.5} m per kg·m, worst {:.2e} %",
            100.0 * worst(c)
        );
    }
    assert!(
        worst(&curves[1].1) > 2e-3,
        "the plain reduction is expected to miss"
    );
    assert!(
        worst(&curves[2].1) < 1e-4,
        "corrected: {}",
        worst(&curves[2].1)
    );
}

#[test]
fn full_order_keeps_the_slow_tilt_nutation_at_2000_rpm() {
    // The free-free rotor at 2000 rpm: translations are double roots at 0 (two zero modes), the
    // tilt has one zero root and the nutation at Ω I_p / I_t ≈ 1.037 Hz, a genuine slow root.
    // The old absolute threshold (100 √(ε max|A|) ≈ 15 rad/s in full order) snapped it to 0.
    // Full order and reduced must agree within 1e-4, and it must not come out unstable.
    let mut found = Vec::new();
    for (name, _, m) in &models(Supports::FreeFree)[..2] {
        let ms = modes(
            &Lti::mechanical(m).expect("lti"),
            2000.0 * RAD_PER_S_PER_RPM,
        )
        .expect("modes");
        let zero = ms.iter().filter(|m| m.natural_frequency_hz == 0.0).count();
        let slow: Vec<&Mode> = ms
            .iter()
            .filter(|m| m.frequency_hz > 0.0 && m.frequency_hz < 5.0)
            .collect();
        println!("free-free at 2000 rpm, {name}: {zero} zero modes, slow roots {slow:?}");
        assert_eq!(zero, 3, "{name}: {ms:?}");
        assert_eq!(slow.len(), 1, "{name}: {slow:?}");
        assert!(slow[0].rigid && slow[0].whirl == Whirl::Forward, "{slow:?}");
        assert!(slow[0].growth_rate_per_s <= 0.0, "{slow:?}");
        found.push(slow[0].frequency_hz);
    }
    assert!((found[0] - 1.037).abs() < 0.005, "{found:?}");
    assert!(rel(found[0], found[1]).abs() < 1e-4, "{found:?}");
}

#[test]
fn full_order_keeps_the_slow_real_root_of_the_closed_loop() {
    // Closed loop with B: a real root at −0.144 rad/s (0.023 Hz), which the reduced model has
    // always shown and the old full-order threshold snapped to 0. Agree within 1 %.
    let b = ControllerSpec::resolve("B").expect("B");
    let mut found = Vec::new();
    for (name, rig, m) in &models(Supports::Supported)[..2] {
        let lti = Lti::closed_loop(m, rig, &b).expect("closed loop");
        let ms = modes(&lti, 15_000.0 * RAD_PER_S_PER_RPM).expect("modes");
        let slow: Vec<&Mode> = ms
            .iter()
            .filter(|m| m.natural_frequency_hz > 0.0 && m.natural_frequency_hz < 1.0)
            .collect();
        assert_eq!(slow.len(), 1, "{name}: {slow:?}");
        assert_eq!(
            ms.iter().filter(|m| m.natural_frequency_hz == 0.0).count(),
            0
        );
        found.push(slow[0].growth_rate_per_s);
    }
    assert!(
        found[0] < 0.0 && rel(found[0], found[1]).abs() < 0.01,
        "{found:?}"
    );
}

#[test]
fn the_correction_is_off_by_default_and_leaves_the_reduced_model_unchanged() {
    // The daemon runs the reduced model and its digests are pinned: the rig file's
    // `reduction.static_correction` is absent from config/rk4-amb.toml, so off.
    let rig = Rig::builtin().expect("rig");
    assert!(!rig.spec.reduction.static_correction);
    let m = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("model");
    assert_eq!(m.dof_count(), 14);
    let mut on = rig.clone();
    on.spec.reduction.static_correction = true;
    let c = MechanicalModel::finite_element(&on, Supports::Supported, false).expect("model");
    // Four attachment stations (bushing 2, disk 14, AMB sensor 26, AMB force 28) per plane.
    assert_eq!(c.dof_count(), 22);
}
