//! The time stepping is exactly as stable as the model: the ZOH step's eigenvalues are
//! `e^{λT}` of the continuous eigenvalues at every speed up to 15 000 rpm, so no retained mode
//! (up to the 1216 Hz bending pair) is destabilised or artificially damped by the step.

use nalgebra::Schur;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::discrete::DiscretePlant;
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::rig::Rig;

fn spectral_radius(m: &nalgebra::DMatrix<f64>) -> f64 {
    let s = Schur::try_new(m.clone(), f64::EPSILON, 10_000).expect("converges");
    s.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

#[test]
fn zoh_step_is_stable_wherever_the_model_is_and_by_exactly_as_much() {
    let rig = Rig::builtin().expect("rig");
    let dt = rig.spec.rig.time_step_ns as f64 * 1e-9;
    // Bushing only: every mode is damped except the rotor's free pivot about the bushing.
    let bushing = MechanicalModel::finite_element(&rig, Supports::BushingOnly, false).expect("fe");
    // Linear AMB: the open loop with its divergent root, which must stay divergent.
    let supported = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("fe");
    for rpm in (0..=15_000).step_by(1_500) {
        let omega = rpm as f64 * RAD_PER_S_PER_RPM;
        for (mech, linear) in [(&bushing, false), (&supported, true)] {
            let lti = Lti::for_step(mech, &rig, linear).expect("lti");
            let a = lti.a(omega);
            let s = Schur::try_new(a, f64::EPSILON, 10_000).expect("converges");
            let max_re = s
                .complex_eigenvalues()
                .iter()
                .map(|l| l.re)
                .fold(f64::NEG_INFINITY, f64::max);
            let rho = spectral_radius(&DiscretePlant::zoh(&lti, omega, dt).phi);
            let expected = (max_re * dt).exp();
            assert!(
                (rho - expected).abs() < 1e-9,
                "{rpm} rpm, {}: ρ(Φ) = {rho}, e^(max Re λ T) = {expected}",
                mech.description
            );
            if !linear {
                // The free pivot is a double root at z = 1 (a Jordan block), which rounding
                // splits by ~√ε; anything growing would show far above that.
                assert!(
                    rho <= 1.0 + 1e-7,
                    "{rpm} rpm: ρ(Φ) = {rho} > 1 with only damped and rigid modes"
                );
            }
        }
    }
}
