//! Shared helpers for the rotorhil integration tests: the rig with test-friendly sensors, and
//! the reference controller for it.

use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::InternalController;

/// The built-in rig with ideal sensors (no noise, a 32-bit converter) so a test sees the model,
/// not the converter; `gravity` off when false.
pub fn ideal_sensor_rig(gravity: bool) -> Rig {
    let mut rig = Rig::builtin().expect("built-in rig");
    for s in [&mut rig.spec.sensors.amb, &mut rig.spec.sensors.disk] {
        s.noise_rms_m = 0.0;
        s.adc_bits = 32;
    }
    if !gravity {
        rig.spec.rig.gravity_m_per_s2 = 0.0;
    }
    rig
}

/// Controller `name` (`A`/`B`) discretised for `plant`, limited to the amplifier's range.
pub fn internal_controller(rig: &Rig, plant: &Plant, name: &str) -> InternalController {
    let spec = ControllerSpec::resolve(name).expect("built-in controller");
    let max = rig.spec.amplifier.current_limit_a - rig.spec.amb.bias_current_a;
    InternalController(
        rotorhil_rt::controller_bridge::reference_controller(&spec, plant.step_s, max)
            .expect("valid design"),
    )
}

/// Least-squares fit of `a + b cos(ωt) + c sin(ωt)`; returns the amplitude `√(b² + c²)`.
pub fn sine_amplitude(samples: &[(f64, f64)], omega_rad_per_s: f64) -> f64 {
    // Normal equations of the 3-parameter fit.
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for &(t, v) in samples {
        let row = nalgebra::Vector3::new(
            1.0,
            (omega_rad_per_s * t).cos(),
            (omega_rad_per_s * t).sin(),
        );
        ata += row * row.transpose();
        atb += row * v;
    }
    let p = ata.lu().solve(&atb).expect("well-posed fit");
    p[1].hypot(p[2])
}
