//! Shared helpers for the rotorhil integration tests: the rig with test-friendly sensors, and
//! the reference controller for it.

pub mod counting_alloc;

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
    with_ideal_sensors(Rig::builtin().expect("built-in rig"), gravity)
}

/// `rig` with ideal sensors (see [`ideal_sensor_rig`]); `gravity` off when false.
pub fn with_ideal_sensors(mut rig: Rig, gravity: bool) -> Rig {
    for s in rig.spec.sensor.iter_mut() {
        s.noise_rms_m = 0.0;
        s.adc_bits = 32;
    }
    if !gravity {
        rig.spec.rig.gravity_m_per_s2 = 0.0;
    }
    rig
}

/// Controller `name` (`A`/`B` on RK-4, `B2` on the two-AMB rig) discretised for `plant`,
/// limited to the amplifier's range.
pub fn internal_controller(rig: &Rig, plant: &Plant, name: &str) -> InternalController {
    let spec = ControllerSpec::resolve(name).expect("built-in controller");
    let max = rig.max_control_current_a();
    let manifest = rotorhil_plant::manifest::manifest(rig);
    rotorhil_rt::controller_bridge::internal_controller(&spec, &manifest, plant.step_s, max)
        .expect("a valid design for every axis of the manifest")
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
/// controller's own discrete G(z) per axis from the axis's own sensor, one step of input
/// delay): the amplitude at every sensor, rig order.
pub fn discrete_unbalance_response(
    rig: &rotorhil_plant::rig::Rig,
    plant: &Plant,
    controller: &InternalController,
    rpm: f64,
) -> Vec<f64> {
    let mech = MechanicalModel::finite_element(rig, Supports::Supported, false).expect("fe");
    let lti = Lti::for_step(&mech, rig, true).expect("step lti");
    let omega = rpm * RAD_PER_S_PER_RPM;
    let d = DiscretePlant::zoh(&lti, omega, plant.step_s);
    let f_hz = omega / std::f64::consts::TAU;
    let n = d.phi.nrows();
    let z = Complex::from_polar(1.0, omega * plant.step_s);
    let idx = |s| d.input_index(s).expect("input");
    let out = |s| d.output_index(s).expect("output");
    let mut m = DMatrix::<Complex<f64>>::identity(n, n) * z - d.phi.map(c);
    for (k, axis) in rig.spec.amb_axes().iter().enumerate() {
        // u = −G(z) z⁻¹ y_sensor per axis.
        let kk = controller.axis(k).frequency_response(f_hz);
        let g = Complex::new(-kk.re, -kk.im) / z;
        let gamma_u = d.gamma.column(idx(Signal::Current(k as u8))).map(c);
        let c_s = d.c.row(out(Signal::Sensor(axis.sensor as u8))).map(c);
        m -= gamma_u * c_s * g;
    }
    let me = rig.spec.unbalance[0].magnitude_kg_m * omega * omega;
    let f = d.gamma.column(idx(Signal::DiskForce(Axis::X))).map(c) * c(me)
        + d.gamma.column(idx(Signal::DiskForce(Axis::Y))).map(c) * Complex::new(0.0, -me);
    let x: DVector<Complex<f64>> = m.lu().solve(&f).expect("regular");
    let amp = |s| (d.c.row(out(s)).map(c) * &x)[0].norm();
    (0..rig.spec.sensor_channels().len())
        .map(|k| amp(Signal::Sensor(k as u8)))
        .collect()
}

/// The RK-4 rig's channels of a frame by name, for tests written against them (the frame
/// itself is the plant's only output type).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rk4Readings {
    pub step: u64,
    pub time_ns: u64,
    pub amb_x: rotorhil_plant::plant::Sample,
    pub amb_y: rotorhil_plant::plant::Sample,
    pub disk_x: rotorhil_plant::plant::Sample,
    pub disk_y: rotorhil_plant::plant::Sample,
    pub coil_current_x_a: f64,
    pub coil_current_y_a: f64,
    pub speed_rad_per_s: f64,
    pub rotor_angle_rad: f64,
    pub in_contact: bool,
    pub amb_enabled: bool,
}

/// The RK-4 readings a frame carries (`amb_x, amb_y, disk_x, disk_y`; axes x, y).
pub fn readings_of(f: &rotorhil_protocol::v2::SensorFrame) -> Rk4Readings {
    use rotorhil_plant::plant::Sample;
    let s = |i: usize| Sample {
        code: f.sensor_code[i],
        value_m: f.sensor_m[i],
    };
    Rk4Readings {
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
