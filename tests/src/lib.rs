//! Shared helpers for the rotorhil integration tests: the rig with test-friendly sensors, and
//! the reference controller for it.

use nalgebra::{Complex, DMatrix, DVector};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::discrete::DiscretePlant;
use rotorhil_plant::lti::{Lti, Signal};
use rotorhil_plant::mechanical::{Axis, MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::InternalController;

/// The built-in rig with ideal sensors (no noise, a 32-bit converter) so a test sees the model,
/// not the converter; `gravity` off when false.
pub fn ideal_sensor_rig(gravity: bool) -> Rig {
    let mut rig = Rig::builtin().expect("built-in rig");
    for s in rig.spec.sensor.iter_mut() {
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
    let max = rig.max_control_current_a();
    InternalController::new(
        rotorhil_rt::controller_bridge::reference_controller(&spec, plant.step_s, max)
            .expect("valid design"),
        &rotorhil_plant::manifest::manifest(rig),
    )
    .expect("the RK-4 manifest has the controller's two axes")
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

fn c(v: f64) -> Complex<f64> {
    Complex::new(v, 0.0)
}

/// Steady-state unbalance response of the discrete closed loop (plant ZOH at the speed, the
/// controller's own discrete G(z), one step of input delay), at the AMB sensor and the disk.
pub fn discrete_unbalance_response(
    rig: &rotorhil_plant::rig::Rig,
    plant: &Plant,
    controller: &InternalController,
    rpm: f64,
) -> [f64; 4] {
    let mech = MechanicalModel::finite_element(rig, Supports::Supported, false).expect("fe");
    let lti = Lti::for_step(&mech, rig, true).expect("step lti");
    let omega = rpm * RAD_PER_S_PER_RPM;
    let d = DiscretePlant::zoh(&lti, omega, plant.step_s);
    let f_hz = omega / std::f64::consts::TAU;
    let n = d.phi.nrows();
    let z = Complex::from_polar(1.0, omega * plant.step_s);
    let kx = controller.axis(0).frequency_response(f_hz);
    let ky = controller.axis(1).frequency_response(f_hz);
    // u = −G(z) z⁻¹ y_sensor per axis.
    let g = [
        Complex::new(-kx.re, -kx.im) / z,
        Complex::new(-ky.re, -ky.im) / z,
    ];
    let idx = |s| d.input_index(s).expect("input");
    let out = |s| d.output_index(s).expect("output");
    let mut m = DMatrix::<Complex<f64>>::identity(n, n) * z - d.phi.map(c);
    for (k, axis) in [Axis::X, Axis::Y].into_iter().enumerate() {
        let gamma_u = d.gamma.column(idx(Signal::Current(axis as u8))).map(c);
        let c_s = d.c.row(out(Signal::Sensor(axis as u8))).map(c);
        m -= gamma_u * c_s * g[k];
    }
    let me = rig.spec.unbalance[0].magnitude_kg_m * omega * omega;
    let f = d.gamma.column(idx(Signal::DiskForce(Axis::X))).map(c) * c(me)
        + d.gamma.column(idx(Signal::DiskForce(Axis::Y))).map(c) * Complex::new(0.0, -me);
    let x: DVector<Complex<f64>> = m.lu().solve(&f).expect("regular");
    let amp = |s| (d.c.row(out(s)).map(c) * &x)[0].norm();
    [
        amp(Signal::Sensor(0)),
        amp(Signal::Sensor(1)),
        amp(Signal::Sensor(2)),
        amp(Signal::Sensor(3)),
    ]
}

/// The RK-4 readings a frame carries (`amb_x, amb_y, disk_x, disk_y`; axes x, y): the inverse
/// of `rotorhil_rt::wire::frame_v2`, for tests written against the plant's named channels.
pub fn readings_of(
    f: &rotorhil_protocol::v2::SensorFrame,
) -> rotorhil_plant::plant::SensorReadings {
    use rotorhil_plant::plant::Sample;
    let s = |i: usize| Sample {
        code: f.sensor_code[i],
        value_m: f.sensor_m[i],
    };
    rotorhil_plant::plant::SensorReadings {
        step: f.step,
        time_ns: f.sim_time_ns,
        amb_x: s(0),
        amb_y: s(1),
        disk_x: s(2),
        disk_y: s(3),
        coil_current_x_a: f.coil_current_a[0],
        coil_current_y_a: f.coil_current_a[1],
        speed_rad_per_s: f.speed_rad_per_s,
        rotor_angle_rad: f.rotor_angle_rad,
        in_contact: f.status & rotorhil_protocol::STATUS_IN_CONTACT != 0,
        amb_enabled: f.status & rotorhil_protocol::STATUS_AMB_ENABLED != 0,
    }
}
