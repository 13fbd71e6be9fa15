//! The stepped-sine sweep (`rotorhil sweep`, `rotorhil_rt::sine_sweep`) on the daemon's loop
//! recovers the model's own discrete frequency response within 1 dB and 5° over 10–800 Hz,
//! closed loop and open loop, at rest and rotating.

use rotorhil_plant::plant::Plant;
use rotorhil_rt::sine_sweep::{run_sweep, DiscreteLoopModel, SweepSettings};
use rotorhil_tests::{ideal_sensor_rig, internal_controller};

fn check(speed_rpm: f64, axis: usize) {
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let ctl = internal_controller(&rig, &plant, "B");
    let frequencies: Vec<f64> = (0..12)
        .map(|i| 10.0 * (80f64).powf(i as f64 / 11.0))
        .collect();
    let pair = rotorhil_controller::Controller {
        x: *ctl.axis(0),
        y: *ctl.axis(1),
    };
    let points = run_sweep(
        &plant,
        ctl,
        &SweepSettings {
            axis,
            amplitude_a: 0.05,
            frequencies_hz: frequencies,
            speed_rpm,
            settle_s: 0.6,
            measure_s: 0.1,
            max_current_a: 2.5,
            keep_unbalance: false,
        },
    )
    .expect("a sweep on an axis of the rig");
    let model = DiscreteLoopModel::new(&rig, &pair, speed_rpm).expect("model");
    let mut worst = (0.0f64, 0.0f64);
    for p in &points {
        let k = axis;
        let (closed, open) = model.response(k, k, p.frequency_hz).expect("model");
        for (name, got, want) in [
            ("closed", p.closed_loop(k), closed),
            ("open", p.open_loop(k), open),
        ] {
            let db = 20.0 * (got.norm() / want.norm()).log10();
            let deg = (got / want).arg().to_degrees();
            worst = (worst.0.max(db.abs()), worst.1.max(deg.abs()));
            assert!(
                db.abs() < 1.0 && deg.abs() < 5.0,
                "{name} loop at {:.2} Hz, {speed_rpm} rpm: {db:.3} dB, {deg:.3}° off the model",
                p.frequency_hz
            );
        }
    }
    eprintln!(
        "{speed_rpm} rpm axis {axis}: worst {:.4} dB, {:.4}°",
        worst.0, worst.1
    );
    assert!((points[0].frequency_hz - 10.0).abs() < 0.1);
    assert!((points[11].frequency_hz - 800.0).abs() < 8.0);
}

#[test]
fn a_sweep_at_rest_recovers_the_model_response() {
    check(0.0, 0);
}

#[test]
fn a_sweep_while_rotating_recovers_the_model_response() {
    check(2000.0, 1);
}
