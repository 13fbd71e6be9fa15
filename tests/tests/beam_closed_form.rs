//! Finite-element beam checks against closed-form solutions.
//!
//! Uniform steel shafts built programmatically as rotor files, assembled with the library's
//! Timoshenko elements and solved one plane at a time, are compared with Euler–Bernoulli
//! free-free and pinned-pinned frequencies and with the exact Timoshenko simply-supported
//! solution; the rig rotor's assembled matrices are checked for structure, mass and rigid-body
//! modes; and the speed dependence of the disk mode's whirl pair is checked for its sign.
//!
//! Every tolerance is stated in a comment and in the assert message.

use rotorhil_plant::beam::BeamElement;
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::modal::PlaneModes;
use rotorhil_plant::modes::{modes, Mode, Whirl};
use rotorhil_plant::rig::Rig;
use rotorhil_plant::rotor::FreeFreeRotor;
use rotorhil_plant::rotor_file::{RotorSpec, Station};

const E_PA: f64 = 2.0e11;
const RHO_KG_PER_M3: f64 = 7800.0;
const NU: f64 = 0.3;
const ELEMENTS: usize = 40;

/// A uniform solid steel shaft of `elements` equal elements: `elements + 1` stations, the last
/// with length 0, no added masses or inertias.
fn uniform_shaft(length_m: f64, diameter_m: f64, elements: usize) -> RotorSpec {
    let stations = (0..=elements)
        .map(|i| Station {
            number: i + 1,
            line: i + 6,
            added_mass_kg: 0.0,
            element_length_m: if i < elements {
                length_m / elements as f64
            } else {
                0.0
            },
            outer_diameter_m: diameter_m,
            inner_diameter_m: 0.0,
            added_polar_inertia_kg_m2: 0.0,
            added_transverse_inertia_kg_m2: 0.0,
            youngs_modulus_pa: E_PA,
            density_kg_per_m3: RHO_KG_PER_M3,
            is_force_input: false,
            is_sensor_output: false,
            label: None,
        })
        .collect();
    RotorSpec {
        source: format!("<uniform shaft L={length_m} m D={diameter_m} m>"),
        title: ["uniform steel shaft".to_owned(), "test".to_owned()],
        header_mode_count_raw: 0.0,
        header_raw: [0.0; 4],
        stations,
        trailer_raw: [0.0; 4],
        trailer_last_raw: 0.0,
    }
}

/// The section and material of the shaft as one beam element (for A, I, κ, G).
fn section(length_m: f64, diameter_m: f64) -> BeamElement {
    BeamElement {
        length_m,
        outer_diameter_m: diameter_m,
        inner_diameter_m: 0.0,
        youngs_modulus_pa: E_PA,
        density_kg_per_m3: RHO_KG_PER_M3,
        poisson_ratio: NU,
    }
}

/// `√(EI / (ρ A L⁴))`, the Euler–Bernoulli frequency scale (rad/s).
fn euler_bernoulli_scale(length_m: f64, diameter_m: f64) -> f64 {
    let s = section(length_m, diameter_m);
    (E_PA * s.second_moment_m4() / (RHO_KG_PER_M3 * s.area_m2() * length_m.powi(4))).sqrt()
}

/// Free-free modes of one plane of a uniform shaft.
fn free_free_modes(length_m: f64, diameter_m: f64) -> PlaneModes {
    let rotor = FreeFreeRotor::assemble(&uniform_shaft(length_m, diameter_m, ELEMENTS), NU);
    PlaneModes::solve(&rotor.plane_mass, &rotor.plane_stiffness).expect("free-free modes")
}

/// Pinned-pinned modes of one plane: the end nodes' displacement DOFs (rows/cols 0 and 2N of
/// the `(w₁, β₁, …, w_{N+1}, β_{N+1})` plane matrices) are removed.
fn pinned_pinned_modes(length_m: f64, diameter_m: f64) -> PlaneModes {
    let rotor = FreeFreeRotor::assemble(&uniform_shaft(length_m, diameter_m, ELEMENTS), NU);
    let ends = [0, 2 * ELEMENTS];
    assert_eq!(rotor.plane_mass.nrows(), 2 * (ELEMENTS + 1));
    let m = rotor
        .plane_mass
        .clone()
        .remove_rows_at(&ends)
        .remove_columns_at(&ends);
    let k = rotor
        .plane_stiffness
        .clone()
        .remove_rows_at(&ends)
        .remove_columns_at(&ends);
    let modes = PlaneModes::solve(&m, &k).expect("pinned-pinned modes");
    assert_eq!(
        modes.rigid_count, 0,
        "a pinned-pinned beam has no rigid-body mode"
    );
    modes
}

/// Exact simply-supported Timoshenko frequency of mode `n` (rad/s): the smaller root in ω² of
/// `(ρ²I/(κG)) ω⁴ − (ρA + ρI k² (1 + E/(κG))) ω² + E I k⁴ = 0` with `k = nπ/L`.
fn timoshenko_simply_supported(length_m: f64, diameter_m: f64, n: usize) -> f64 {
    let s = section(length_m, diameter_m);
    let (a, i) = (s.area_m2(), s.second_moment_m4());
    let kappa_g = s.shear_coefficient() * s.shear_modulus_pa();
    let k = n as f64 * std::f64::consts::PI / length_m;
    let qa = RHO_KG_PER_M3 * RHO_KG_PER_M3 * i / kappa_g;
    let qb = -(RHO_KG_PER_M3 * a + RHO_KG_PER_M3 * i * k * k * (1.0 + E_PA / kappa_g));
    let qc = E_PA * i * k.powi(4);
    // The smaller root, written to avoid cancellation: 2c / (−b + √(b² − 4ac)).
    let w2 = 2.0 * qc / (-qb + (qb * qb - 4.0 * qa * qc).sqrt());
    w2.sqrt()
}

/// The i-th bending (non-rigid) frequency of a set of plane modes, 0-based.
fn bending(modes: &PlaneModes, i: usize) -> f64 {
    modes.frequencies_rad_per_s[modes.rigid_count + i]
}

#[test]
fn free_free_slender_beam_matches_euler_bernoulli() {
    // L/D = 200.
    let (length, diameter) = (1.0, 0.005);
    let modes = free_free_modes(length, diameter);
    assert_eq!(
        modes.rigid_count, 2,
        "a free-free plane has exactly 2 rigid-body modes (translation and tilt)"
    );
    let scale = euler_bernoulli_scale(length, diameter);
    for (i, beta_l) in [4.730041_f64, 7.853205, 10.995608].into_iter().enumerate() {
        let exact = beta_l * beta_l * scale;
        let fe = bending(&modes, i);
        let rel = (fe - exact) / exact;
        println!(
            "free-free mode {}: FE {:.4} Hz, Euler–Bernoulli {:.4} Hz, rel {rel:+.3e}",
            i + 1,
            fe / std::f64::consts::TAU,
            exact / std::f64::consts::TAU
        );
        // Tolerance 0.1 %: 40 elements put the discretisation error far below it, and shear and
        // rotary inertia at L/D = 200 lower the third mode by only ~0.04 %.
        assert!(
            rel.abs() < 1e-3,
            "free-free bending mode {}: FE {fe} rad/s vs Euler–Bernoulli {exact} rad/s, \
             relative error {rel:+.3e} exceeds the 0.1 % tolerance",
            i + 1
        );
    }
}

#[test]
fn pinned_pinned_slender_beam_matches_euler_bernoulli() {
    // L/D = 200.
    let (length, diameter) = (1.0, 0.005);
    let modes = pinned_pinned_modes(length, diameter);
    let scale = euler_bernoulli_scale(length, diameter);
    for i in 0..3 {
        let npi = (i + 1) as f64 * std::f64::consts::PI;
        let exact = npi * npi * scale;
        let fe = modes.frequencies_rad_per_s[i];
        let rel = (fe - exact) / exact;
        println!(
            "pinned-pinned mode {}: FE {:.4} Hz, Euler–Bernoulli {:.4} Hz, rel {rel:+.3e}",
            i + 1,
            fe / std::f64::consts::TAU,
            exact / std::f64::consts::TAU
        );
        // Tolerance 0.1 % (see the free-free test).
        assert!(
            rel.abs() < 1e-3,
            "pinned-pinned mode {}: FE {fe} rad/s vs Euler–Bernoulli {exact} rad/s, \
             relative error {rel:+.3e} exceeds the 0.1 % tolerance",
            i + 1
        );
    }
}

#[test]
fn stubby_pinned_pinned_beams_follow_timoshenko() {
    let diameter = 0.02;
    let slenderness = [50.0, 20.0, 10.0, 5.0];
    // ratios[mode][beam]: FE / Euler–Bernoulli.
    let mut ratios = [[0.0; 4]; 2];
    for (b, &l_over_d) in slenderness.iter().enumerate() {
        let length = l_over_d * diameter;
        let modes = pinned_pinned_modes(length, diameter);
        let scale = euler_bernoulli_scale(length, diameter);
        for (n, row) in ratios.iter_mut().enumerate() {
            let npi = (n + 1) as f64 * std::f64::consts::PI;
            let fe = modes.frequencies_rad_per_s[n];
            let eb = npi * npi * scale;
            let timo = timoshenko_simply_supported(length, diameter, n + 1);
            row[b] = fe / eb;
            let rel = (fe - timo) / timo;
            println!(
                "L/D = {l_over_d:>4}: mode {}: FE {:.3} Hz, EB {:.3} Hz, Timoshenko {:.3} Hz, \
                 FE/EB {:.5}, FE/Timoshenko − 1 = {rel:+.3e}",
                n + 1,
                fe / std::f64::consts::TAU,
                eb / std::f64::consts::TAU,
                timo / std::f64::consts::TAU,
                row[b]
            );
            if l_over_d <= 10.0 {
                // Tolerance 0.5 % against the exact Timoshenko solution (shear deformation with
                // Cowper's κ and rotary inertia, the same physics as the element).
                assert!(
                    rel.abs() < 5e-3,
                    "L/D = {l_over_d}, mode {}: FE {fe} rad/s vs exact Timoshenko {timo} rad/s, \
                     relative error {rel:+.3e} exceeds the 0.5 % tolerance",
                    n + 1
                );
            }
        }
    }
    for (n, row) in ratios.iter().enumerate() {
        for b in 0..row.len() {
            // Shear and rotary inertia only ever lower the frequency: FE/EB < 1 strictly.
            assert!(
                row[b] < 1.0,
                "mode {}: FE/Euler–Bernoulli = {} at L/D = {} is not < 1",
                n + 1,
                row[b],
                slenderness[b]
            );
            if b > 0 {
                // Strictly decreasing as the beam gets stubbier (no tolerance: a strict order).
                assert!(
                    row[b] < row[b - 1],
                    "mode {}: FE/Euler–Bernoulli does not decrease from L/D = {} ({}) to \
                     L/D = {} ({})",
                    n + 1,
                    slenderness[b - 1],
                    row[b - 1],
                    slenderness[b],
                    row[b]
                );
            }
        }
    }
}

#[test]
fn assembled_rig_rotor_is_well_formed() {
    let rig = Rig::builtin().expect("built-in rig");
    let rotor = FreeFreeRotor::assemble(&rig.rotor, rig.spec.rig.poisson_ratio);
    assert_eq!(rotor.station_count(), 30);
    assert_eq!(rotor.dof_count(), 120);

    let m = rotor.mass();
    let k = rotor.stiffness();
    let g = rotor.gyroscopic();
    // Symmetry of M and K, skew-symmetry of G: relative tolerance 1e-12 of the largest entry.
    for (name, mat) in [("mass", &m), ("stiffness", &k)] {
        let asym = (mat - mat.transpose()).amax();
        let rel = asym / mat.amax();
        println!("{name}: max |A − Aᵀ| / max |A| = {rel:.3e}");
        assert!(
            rel <= 1e-12,
            "{name} matrix asymmetry {rel:.3e} exceeds the relative tolerance 1e-12"
        );
    }
    let skew = (&g + g.transpose()).amax() / g.amax();
    println!("gyroscopic: max |G + Gᵀ| / max |G| = {skew:.3e}");
    assert!(
        skew <= 1e-12,
        "gyroscopic matrix is not skew-symmetric: {skew:.3e} exceeds the relative tolerance 1e-12"
    );
    assert!(g.amax() > 0.0, "the gyroscopic matrix is all zeros");
    assert!(
        m.clone().cholesky().is_some(),
        "the global mass matrix is not positive definite (Cholesky failed)"
    );

    // RIG.md / Table I: 0.346 kg shaft + 0.830 kg disk + 0.246 kg AMB rotor = 1.422 kg, quoted
    // as 1.420 kg; tolerance ±0.2 % of 1.420 kg.
    let total = rotor.total_mass_kg();
    let rel = (total - 1.420) / 1.420;
    println!("total mass {total:.5} kg, {rel:+.3e} from 1.420 kg");
    assert!(
        rel.abs() <= 2e-3,
        "total mass {total} kg is {rel:+.3e} from 1.420 kg, outside the ±0.2 % tolerance"
    );

    let plane = PlaneModes::solve(&rotor.plane_mass, &rotor.plane_stiffness).expect("modes");
    println!(
        "rig free-free plane: rigid {}, first bending {:.2} Hz",
        plane.rigid_count,
        bending(&plane, 0) / std::f64::consts::TAU
    );
    assert_eq!(
        plane.rigid_count, 2,
        "one free-free plane must have exactly 2 rigid-body modes"
    );
    // Both planes: exactly four rigid-body modes of the whole free-free rotor.
    assert_eq!(
        2 * plane.rigid_count,
        4,
        "the free-free rotor (both planes) must have exactly 4 rigid-body modes"
    );
}

fn print_modes(rpm: f64, list: &[Mode]) {
    println!("--- {rpm} rpm: {} modes", list.len());
    for (i, m) in list.iter().enumerate() {
        println!(
            "{i:>3}: {:>10.3} Hz  ζ {:>9.5}  {:?}{}",
            m.frequency_hz,
            m.damping_ratio,
            m.whirl,
            if m.rigid { "  rigid" } else { "" }
        );
    }
}

fn rpm_to_rad_per_s(rpm: f64) -> f64 {
    rpm * std::f64::consts::TAU / 60.0
}

/// The disk-dominated bending pair: the lowest backward and the lowest forward mode above
/// 200 Hz that oscillate with a damping ratio in (0, 0.5). (Printed lists of the supported rig:
/// the only lightly damped pairs are at ~36 Hz, ~267 Hz, ~495 Hz, ~723 Hz and ~1215 Hz; the
/// 100 Hz and 196 Hz modes are overdamped, ζ > 0.8, so "above 200 Hz, ζ < 0.5" starts at the
/// disk pair, the second lightly damped pair overall.) Returns `(backward, forward)` in Hz.
fn disk_pair(list: &[Mode], rpm: f64) -> (f64, f64) {
    let candidates: Vec<&Mode> = list
        .iter()
        .filter(|m| {
            !m.rigid && m.frequency_hz > 200.0 && m.damping_ratio > 0.0 && m.damping_ratio < 0.5
        })
        .collect();
    let first = |w: Whirl| {
        candidates
            .iter()
            .find(|m| m.whirl == w)
            .unwrap_or_else(|| panic!("{rpm} rpm: no {w:?} mode above 200 Hz with ζ < 0.5"))
            .frequency_hz
    };
    let (backward, forward) = (first(Whirl::Backward), first(Whirl::Forward));
    // The pair must be the two lowest candidates, i.e. one mode split in two, not two modes.
    assert!(
        candidates.len() >= 2
            && [candidates[0].frequency_hz, candidates[1].frequency_hz]
                .iter()
                .all(|f| *f == backward || *f == forward),
        "{rpm} rpm: the lowest backward ({backward} Hz) and forward ({forward} Hz) modes above \
         200 Hz are not the two lowest lightly damped modes there"
    );
    println!("{rpm} rpm: disk pair backward {backward:.3} Hz, forward {forward:.3} Hz");
    (backward, forward)
}

#[test]
fn disk_mode_whirl_pair_splits_with_speed() {
    let rig = Rig::builtin().expect("built-in rig");
    let model =
        MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("FE model");
    let lti = Lti::mechanical(&model).expect("state space");

    let standstill = modes(&lti, 0.0).expect("modes at 0 rpm");
    print_modes(0.0, &standstill);
    for m in &standstill {
        assert_eq!(
            m.whirl,
            Whirl::None,
            "at standstill no mode has a whirl direction: {m:?}"
        );
    }
    // At standstill the disk pair (x and y, split only by the anisotropic bushing) is at
    // 260–270 Hz: the two lowest lightly damped modes above 200 Hz, both in that band.
    let still: Vec<f64> = standstill
        .iter()
        .filter(|m| m.frequency_hz > 200.0 && m.damping_ratio > 0.0 && m.damping_ratio < 0.5)
        .map(|m| m.frequency_hz)
        .take(2)
        .collect();
    assert!(
        still.len() == 2 && still.iter().all(|f| (260.0..=270.0).contains(f)),
        "at 0 rpm the disk pair should be at 260–270 Hz, found {still:?}"
    );

    let mut pairs = Vec::new();
    for rpm in [3000.0, 6000.0] {
        let list = modes(&lti, rpm_to_rad_per_s(rpm)).expect("modes");
        print_modes(rpm, &list);
        pairs.push(disk_pair(&list, rpm));
    }
    let [(b3, f3), (b6, f6)] = [pairs[0], pairs[1]];
    // Gyroscopic stiffening of the forward whirl and softening of the backward one: a strict
    // order, no tolerance.
    assert!(
        f6 > f3 && f3 > b3 && b3 > b6,
        "disk pair: expected forward@6000 > forward@3000 > backward@3000 > backward@6000, \
         found forward {f6:.3} / {f3:.3} Hz and backward {b3:.3} / {b6:.3} Hz (6000 / 3000 rpm \
         for forward, 3000 / 6000 rpm for backward)"
    );
}
