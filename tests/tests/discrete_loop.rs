//! The discrete closed loop (`rotorhil_plant::discrete_loop`, `rotorhil modes --discrete`):
//! its first mode is the one a lockstep run of the daemon's loop rings at, measured off the
//! run's free response; it tends to the continuous loop as the step shrinks; and its
//! frequency response is the one of the transfer-function model the sweep tests check
//! (`rotorhil_rt::sine_sweep::DiscreteLoopModel`).

use nalgebra::{Complex, DMatrix};
use rotorhil_controller::Controller;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::discrete_loop::{DiscreteLoop, DiscreteMode};
use rotorhil_plant::lti::{Lti, Signal};
use rotorhil_plant::mechanical::{Axis, MechanicalModel, Supports};
use rotorhil_plant::modes::{modes, Mode};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::{ChannelName, Event, LockstepOptions, Stepper};
use rotorhil_rt::sine_sweep::DiscreteLoopModel;
use rotorhil_tests::{ideal_sensor_rig, internal_controller};

fn controller(rig: &Rig, name: &str) -> Controller {
    let spec = ControllerSpec::resolve(name).expect("built-in controller");
    let max = rig.max_control_current_a();
    let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
    rotorhil_rt::controller_bridge::reference_controller(&spec, step_s, max).expect("valid")
}

fn discrete_loop(rig: &Rig, name: &str, rpm: f64, delay: usize) -> DiscreteLoop {
    let mech = MechanicalModel::finite_element(rig, Supports::Supported, false).expect("fe");
    let lti = Lti::for_step(&mech, rig, true).expect("step model");
    DiscreteLoop::new(&lti, &controller(rig, name), rpm * RAD_PER_S_PER_RPM, delay).expect("loop")
}

fn continuous_modes(rig: &Rig, name: &str, rpm: f64) -> Vec<Mode> {
    let mech = MechanicalModel::finite_element(rig, Supports::Supported, false).expect("fe");
    let spec = ControllerSpec::resolve(name).expect("built-in controller");
    let lti = Lti::closed_loop(&mech, rig, &spec).expect("closed loop");
    modes(&lti, rpm * RAD_PER_S_PER_RPM).expect("modes")
}

/// The lightly damped modes (`0 < ζ < 0.5`, as the Campbell diagram keeps them: what a free
/// response rings with), lowest first.
fn oscillating(ms: impl IntoIterator<Item = Mode>) -> Vec<Mode> {
    ms.into_iter()
        .filter(|m| m.frequency_hz > 0.0 && m.damping_ratio > 0.0 && m.damping_ratio < 0.5)
        .collect()
}

fn discrete_oscillating(ms: &[DiscreteMode]) -> Vec<Mode> {
    oscillating(ms.iter().filter(|m| !m.at_nyquist).map(|m| m.mode))
}

fn s_of(m: &Mode) -> Complex<f64> {
    Complex::new(m.growth_rate_per_s, std::f64::consts::TAU * m.frequency_hz)
}

/// The continuous mode nearest `m` in the s-plane.
fn nearest(m: &Mode, among: &[Mode]) -> Mode {
    *among
        .iter()
        .min_by(|p, q| {
            (s_of(p) - s_of(m))
                .norm()
                .total_cmp(&(s_of(q) - s_of(m)).norm())
        })
        .expect("modes")
}

/// Matrix-pencil estimate (Hua & Sarkar 1990) of the poles in a sampled free response `y`,
/// from the signal alone: `order` poles `z` (per sample interval), each with its amplitude
/// `|c|` in the least-squares fit `y_k = Σ c z^k`, largest first. The amplitudes tell the
/// modes that ring from the poles the pencil spends on the converter's rounding.
fn pencil_poles(y: &[f64], order: usize) -> Vec<(Complex<f64>, f64)> {
    let n = y.len();
    let l = n / 3;
    let hankel = DMatrix::from_fn(n - l, l + 1, |i, j| y[i + j]);
    let svd = hankel.svd(false, true);
    let v_t = svd.v_t.expect("V");
    let sigma = &svd.singular_values;
    // The right singular vectors of the `order` largest singular values, one per column.
    let mut by_size: Vec<usize> = (0..sigma.len()).collect();
    by_size.sort_by(|&i, &j| sigma[j].total_cmp(&sigma[i]));
    let v = DMatrix::from_fn(l + 1, order, |i, k| v_t[(by_size[k], i)]);
    // Shift invariance: V without its last row, times the pencil, is V without its first.
    let v1 = v.rows(0, l).into_owned();
    let v2 = v.rows(1, l).into_owned();
    let poles = (v1.pseudo_inverse(1e-14).expect("pinv") * v2).complex_eigenvalues();
    let vandermonde = DMatrix::from_fn(n, order, |k, i| poles[i].powi(k as i32));
    let yc = nalgebra::DVector::from_iterator(n, y.iter().map(|&v| Complex::new(v, 0.0)));
    let c = vandermonde
        .svd(true, true)
        .solve(&yc, 1e-14)
        .expect("least squares");
    let mut out: Vec<(Complex<f64>, f64)> = poles
        .iter()
        .zip(c.iter())
        .map(|(&z, c)| (z, c.norm()))
        .collect();
    out.sort_by(|p, q| q.1.total_cmp(&p.1));
    out
}

/// The tap's current amplitude (A): large enough that the response (~70 µm at the sensor)
/// is 10⁷ times the 32-bit converter's step, small enough that the rotor stays clear of
/// the 0.2 mm touchdown bearing.
const TAP_A: f64 = 0.5;

/// A tap on one axis of the daemon's lockstep loop (ideal sensors, no gravity, no
/// unbalance, input delay 1) at `rpm` with controller `name`: one period of a 30 Hz
/// current of [`TAP_A`] injected on `axis`, then the free response. Returns the injected current
/// and the sensor on the tapped axis, every step.
fn tap(rpm: f64, name: &str, axis: usize, steps: usize) -> (Vec<f64>, Vec<f64>) {
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let mut source = internal_controller(&rig, &plant, name);
    let options = LockstepOptions {
        steps: u64::MAX,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let mut stepper = Stepper::new(&plant, &options);
    let mut state = plant.initial_state(rpm * RAD_PER_S_PER_RPM);
    stepper.apply_now(
        &mut state,
        Event::SetUnbalance {
            magnitude_kg_m: 0.0,
            phase_deg: 0.0,
        },
    );
    let tap_steps = (1.0 / (30.0 * plant.step_s)).round() as usize;
    let (mut w, mut y) = (Vec::with_capacity(steps), Vec::with_capacity(steps));
    for k in 0..steps {
        if k == 0 || k == tap_steps {
            stepper.apply_now(
                &mut state,
                Event::InjectSine {
                    // By the manifest's name, resolved by the loop itself.
                    axis: ChannelName::of(["amb_x", "amb_y"][axis]),
                    amplitude_a: if k == 0 { TAP_A } else { 0.0 },
                    frequency_hz: 30.0,
                },
            );
        }
        let r = stepper.tick(&mut state, &mut source, &mut |_, _| {});
        assert!(
            r.status & rotorhil_protocol::STATUS_IN_CONTACT == 0,
            "the tap must not touch down"
        );
        w.push(stepper.last_command().1 .1);
        y.push(r.sensor_m[axis]);
    }
    assert!(y.iter().all(|v| v.abs() < 1e-4), "the tap must stay small");
    (w, y)
}

/// The free response of a tap on `axis`, 10 ms after the tap (the fast modes gone), 0.3 s
/// at every 10th step (2 kHz), with its sample interval.
fn free_response(rpm: f64, name: &str, axis: usize) -> (Vec<f64>, f64) {
    let step_s: f64 = 50e-6;
    let tap_steps = (1.0 / (30.0 * step_s)).round() as usize;
    let (_, y) = tap(rpm, name, axis, tap_steps + 6200);
    let decimation = 10;
    let free = y[tap_steps + 200..]
        .iter()
        .step_by(decimation)
        .copied()
        .collect();
    (free, decimation as f64 * step_s)
}

/// The `count` ringing modes (as `s`, 1/s, upper half plane, largest amplitude first) a
/// matrix pencil of `order` finds in a free response sampled every `dt`.
fn ringing(free: &[f64], dt: f64, order: usize, count: usize) -> Vec<Complex<f64>> {
    pencil_poles(free, order)
        .into_iter()
        .map(|(z, _)| z.ln() / dt)
        .filter(|s| s.im > 0.0)
        .take(count)
        .collect()
}

/// The measured pole of a model mode `model` in the taps' free responses: per pencil order
/// from 10 to 30, the ringing pole nearest `model` among the `count` largest of each tap; the
/// median over the orders of its frequency (Hz) and damping ratio (a single order can split
/// a mode or spend poles on the converter's rounding; the median is robust to that).
fn measured(frees: &[(Vec<f64>, f64)], count: usize, model: Complex<f64>) -> (f64, f64) {
    let (mut f, mut z) = (Vec::new(), Vec::new());
    for order in (10..=30).step_by(2) {
        let poles: Vec<Complex<f64>> = frees
            .iter()
            .flat_map(|(y, dt)| ringing(y, *dt, order, count))
            .collect();
        let s = *poles
            .iter()
            .min_by(|p, q| (*p - model).norm().total_cmp(&(*q - model).norm()))
            .expect("poles");
        f.push(s.im / std::f64::consts::TAU);
        z.push(zeta(s));
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    (median(&mut f), median(&mut z))
}

fn zeta(s: Complex<f64>) -> f64 {
    -s.re / s.norm()
}

#[test]
fn the_first_discrete_modes_are_the_ones_a_lockstep_run_rings_at() {
    let rig = ideal_sensor_rig(false);
    for (name, rpm) in [("B", 0.0), ("B", 2000.0), ("A", 0.0), ("A", 2000.0)] {
        let dl = discrete_loop(&rig, name, rpm, 1);
        let disc = discrete_oscillating(&dl.modes(1e-3).expect("modes").modes);
        let cont = oscillating(continuous_modes(&rig, name, rpm));
        // Taps on both axes: at rest each axis rings at its own first mode (the axes are
        // uncoupled), at speed each tap rings at both whirls of the pair.
        let count = if rpm == 0.0 { 1 } else { 2 };
        let frees = [free_response(rpm, name, 0), free_response(rpm, name, 1)];
        // The first pair of modes (x and y at rest, backward and forward at speed).
        for first in &disc[..2] {
            let c = nearest(first, &cont);
            let (f_meas, z_meas) = measured(&frees, count, s_of(first));
            eprintln!(
                "{name} at {rpm} rpm: discrete model {:.4} Hz ζ {:.5}; measured {f_meas:.4} Hz ζ {z_meas:.5}; continuous {:.4} Hz ζ {:.5}",
                first.frequency_hz, first.damping_ratio, c.frequency_hz, c.damping_ratio
            );
            // Tolerances: 0.02 % in frequency and 0.3 % (relative) in damping, several times
            // tighter than the continuous model's damping error, which must not pass.
            assert!(
                (f_meas - first.frequency_hz).abs() < 2e-4 * first.frequency_hz,
                "{name} {rpm} rpm: measured {f_meas} Hz, model {} Hz",
                first.frequency_hz
            );
            let rel = |z: f64| (z_meas - z).abs() / z;
            assert!(
                rel(first.damping_ratio) < 3e-3,
                "{name} {rpm} rpm: measured ζ {z_meas}, discrete model {}",
                first.damping_ratio
            );
            assert!(
                rel(c.damping_ratio) > 3.0 * rel(first.damping_ratio).max(3e-3),
                "{name} {rpm} rpm: the measurement cannot tell the continuous ζ {} from the discrete {}",
                c.damping_ratio,
                first.damping_ratio
            );
        }
    }
}

/// The whole loop, not only its first modes: the tap's sensor signal in the lockstep run is
/// the discrete loop's `X' = Φ X + Γ w`, `y = C X` driven by the same injected current.
#[test]
fn a_lockstep_tap_is_the_discrete_loop_stepped_by_its_matrices() {
    let rig = ideal_sensor_rig(false);
    for (name, rpm, axis, a) in [
        ("B", 0.0, 0, Axis::X),
        ("B", 2000.0, 1, Axis::Y),
        ("A", 2000.0, 0, Axis::X),
    ] {
        let (w, y) = tap(rpm, name, axis, 4000);
        let dl = discrete_loop(&rig, name, rpm, 1);
        let input = dl.input_index(Signal::Current(a as u8)).expect("input");
        let output = dl.output_index(Signal::Sensor(a as u8)).expect("output");
        let mut x = nalgebra::DVector::zeros(dl.phi.nrows());
        let peak = y.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut worst = 0.0f64;
        for (wk, yk) in w.iter().zip(&y) {
            let model = (dl.c.row(output) * &x)[0];
            worst = worst.max((model - yk).abs() / peak);
            x = &dl.phi * &x + dl.gamma.column(input) * *wk;
        }
        eprintln!("{name} {rpm} rpm {axis:?}: worst |y_model − y_run| = {worst:.2e} of the peak {peak:.3e} m");
        // The run's sensor has a 32-bit converter (~1e-7 of this peak per sample).
        assert!(worst < 1e-5, "{name} {rpm} rpm: {worst}");
    }
}

#[test]
fn the_discrete_loop_tends_to_the_continuous_one_as_the_step_shrinks() {
    let mut fine = Rig::builtin().expect("rig");
    fine.spec.rig.time_step_ns = 5_000;
    let coarse = Rig::builtin().expect("rig");
    for (name, rpm) in [("A", 0.0), ("B", 0.0), ("B", 2000.0)] {
        let cont = oscillating(continuous_modes(&coarse, name, rpm));
        let worst = |rig: &Rig, delay: usize| -> (f64, f64) {
            let dl = discrete_loop(rig, name, rpm, delay);
            let disc = discrete_oscillating(&dl.modes(1e-3).expect("modes").modes);
            // The three lowest modes.
            let mut w = (0.0f64, 0.0f64);
            for d in disc.iter().take(3) {
                let c = nearest(d, &cont);
                w.0 =
                    w.0.max((d.frequency_hz - c.frequency_hz).abs() / c.frequency_hz);
                w.1 =
                    w.1.max((d.damping_ratio - c.damping_ratio).abs() / c.damping_ratio);
            }
            w
        };
        let (f50, z50) = worst(&coarse, 1);
        let (f5, z5) = worst(&fine, 0);
        eprintln!(
            "{name} at {rpm} rpm, relative to continuous: 50 µs + 1 step {f50:.2e} Hz, {z50:.2e} ζ; 5 µs + 0 steps {f5:.2e} Hz, {z5:.2e} ζ"
        );
        assert!(f5 < 2e-3 && z5 < 5e-3, "{name} {rpm}: {f5} {z5}");
        assert!(
            z5 < z50 / 5.0,
            "{name} {rpm}: ζ error {z5} at 5 µs, {z50} at 50 µs"
        );
    }
}

#[test]
fn the_discrete_loop_matches_the_transfer_function_model_of_the_sweep() {
    let rig = ideal_sensor_rig(false);
    for rpm in [0.0, 2000.0] {
        let dl = discrete_loop(&rig, "B", rpm, 1);
        let tf = DiscreteLoopModel::new(&rig, &controller(&rig, "B"), rpm).expect("model");
        let mut worst = 0.0f64;
        for f in [3.0, 29.0, 100.0, 514.0, 1200.0, 3000.0, 9000.0] {
            for (axis, cur) in [(Axis::X, 0), (Axis::Y, 1)] {
                let (closed, _) = tf.response(cur, cur, f).expect("tf");
                let s_tf = tf.sensitivity(cur, f).expect("tf");
                let y = dl
                    .frequency_response(
                        Signal::Current(axis as u8),
                        Signal::Sensor(axis as u8),
                        &[f],
                    )
                    .expect("phi")[0];
                let s = dl.sensitivity(axis as usize, f).expect("phi");
                worst = worst
                    .max((y - closed).norm() / closed.norm())
                    .max((s - s_tf).norm() / s_tf.norm());
            }
        }
        eprintln!("{rpm} rpm: worst relative difference {worst:e}");
        assert!(worst < 1e-8, "{rpm} rpm: {worst}");
    }
}

#[test]
fn the_default_loop_has_less_first_mode_damping_than_the_continuous_model() {
    let rig = Rig::builtin().expect("rig");
    for name in ["A", "B"] {
        for rpm in [0.0, 2000.0] {
            let dl = discrete_loop(&rig, name, rpm, 1);
            let first = discrete_oscillating(&dl.modes(1e-3).expect("modes").modes)[0];
            let cont = nearest(&first, &oscillating(continuous_modes(&rig, name, rpm)));
            let change = (first.damping_ratio - cont.damping_ratio) / cont.damping_ratio;
            eprintln!(
                "{name} at {rpm} rpm: continuous {:.4} Hz ζ {:.5}, discrete {:.4} Hz ζ {:.5} ({:+.2} %)",
                cont.frequency_hz,
                cont.damping_ratio,
                first.frequency_hz,
                first.damping_ratio,
                100.0 * change
            );
            assert!(change < -0.01, "{name} {rpm}: {change}");
        }
    }
}
