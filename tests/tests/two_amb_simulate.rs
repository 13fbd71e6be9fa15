//! `rotorhil simulate` and `rotorhil sweep` on the two-AMB rig (`config/rk4-two-amb.toml`,
//! controller B2 on four axes): every signal by its manifest name, the unbalance harmonics
//! and the sine sweep against the discrete loop the daemon steps, the cost of each axis from
//! its own sensor, the orbit planes, and names the rig does not have refused with the list
//! of those it has.

use nalgebra::Complex;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::sine_sweep::{run_sweep, DiscreteLoopModel, SweepSettings};
use rotorhil_rt::unbalance_run::{envelope_peak, run_at_speed, run_up, RunChannels, RunSettings};
use rotorhil_tests::{discrete_unbalance_response, internal_controller, with_ideal_sensors};

fn two_amb() -> Rig {
    with_ideal_sensors(Rig::builtin_two_amb().expect("the two-AMB rig"), false)
}

fn channels(rig: &Rig) -> RunChannels {
    RunChannels::of(&rotorhil_plant::manifest::manifest(rig))
}

#[test]
fn the_channels_pair_into_three_orbit_planes_and_unknown_names_list_the_real_ones() {
    let c = channels(&two_amb());
    let names = |v: Vec<usize>| -> Vec<&str> { v.iter().map(|&k| &*c.sensors[k].name).collect() };
    let planes = c.orbit_planes();
    assert_eq!(
        planes
            .iter()
            .map(|p| (p.station, names(vec![p.first, p.second])))
            .collect::<Vec<_>>(),
        [
            (3, vec!["amb1_x", "amb1_y"]),
            (26, vec!["amb2_x", "amb2_y"]),
            (14, vec!["disk_x", "disk_y"]),
        ]
    );
    // Each axis is costed against the sensor the manifest links it to.
    let pairs: Vec<(&str, &str)> = c
        .axes
        .iter()
        .map(|a| (a.name.as_str(), a.sensor.as_str()))
        .collect();
    assert_eq!(
        pairs,
        [
            ("amb1_x", "amb1_x"),
            ("amb1_y", "amb1_y"),
            ("amb2_x", "amb2_x"),
            ("amb2_y", "amb2_y")
        ]
    );
    let e = c.sensor_index("amb_x").unwrap_err().to_string();
    assert!(
        e.contains("`amb_x`") && e.contains("amb1_x, amb1_y, amb2_x, amb2_y, disk_x, disk_y"),
        "{e}"
    );
    let e = c.axis_index("disk_x").unwrap_err().to_string();
    assert!(
        e.contains("current axis") && e.contains("amb1_x, amb1_y, amb2_x, amb2_y"),
        "{e}"
    );
    // The thesis rig's planes keep their order: the AMB sensor, then the disk.
    let t = channels(&with_ideal_sensors(Rig::builtin().expect("rig"), false));
    let p = t.orbit_planes();
    assert_eq!(
        p.iter().map(|p| (p.first, p.second)).collect::<Vec<_>>(),
        [(0, 1), (2, 3)]
    );
}

#[test]
fn unbalance_harmonics_match_the_discrete_frequency_response_and_each_axis_costs_its_sensor() {
    let rig = two_amb();
    let plant = Plant::new(&rig, false).expect("plant");
    let settings = RunSettings {
        settle_s: 3.0,
        record_s: 0.3,
        w1: 1.0,
        w2: 19_000.0,
        max_current_a: rig.max_control_current_a(),
    };
    let c = channels(&rig);
    for rpm in [1000.0, 1600.0] {
        let ctl = internal_controller(&rig, &plant, "B2");
        let expected = discrete_unbalance_response(&rig, &plant, &ctl, rpm);
        let run = run_at_speed(&plant, ctl, rpm, &settings);
        assert_eq!(run.harmonics.len(), 6);
        assert_eq!(run.axes.len(), 4);
        for (k, (h, want)) in run.harmonics.iter().zip(&expected).enumerate() {
            assert_eq!(h.name, c.sensors[k].name);
            let rel = h.value.amplitude_m / want - 1.0;
            eprintln!(
                "{rpm} rpm {}: {:.4} µm simulated, {:.4} µm discrete, {rel:+.2e}",
                h.name,
                h.value.amplitude_m * 1e6,
                want * 1e6
            );
            assert!(rel.abs() < 0.005, "{rpm} rpm {}: {rel:e}", h.name);
        }
        // 0.3 s is 5 periods at 1000 rpm and 8 at 1600: the mean of x² and I² is half
        // the squared amplitudes, so J ≈ (W1 x̂²/2 + W2 Î²/2)·0.3 s, x̂ of the axis's own
        // sensor (the amb2 and amb1 amplitudes differ by more than the tolerance).
        for a in &run.axes {
            let x_um = run.harmonic(&a.value.sensor).expect("sensor").amplitude_m * 1e6;
            let i_a = a.value.current_amplitude_a;
            let from_harmonics = (x_um * x_um / 2.0 + 19_000.0 * i_a * i_a / 2.0) * 0.3;
            let rel = a.value.cost / from_harmonics - 1.0;
            eprintln!(
                "{rpm} rpm {} (from {}): J {:.5}, from the harmonics {from_harmonics:.5}",
                a.name, a.value.sensor, a.value.cost
            );
            assert!(rel.abs() < 0.02, "{rpm} rpm {}: {rel:e}", a.name);
        }
        let x1 = run.harmonic("amb1_x").expect("amb1_x").amplitude_m;
        let x2 = run.harmonic("amb2_x").expect("amb2_x").amplitude_m;
        assert!((x1 / x2 - 1.0).abs() > 0.05, "{x1} {x2}");
    }
}

#[test]
fn the_run_up_of_amb1_x_peaks_near_the_closed_loop_critical_speed() {
    // `rotorhil campbell --config config/rk4-two-amb.toml --closed-loop B2`: 1 798 rpm
    // backward, 1 800 rpm forward; the unbalance force grows as Ω², which moves the peak up.
    let rig = two_amb();
    let plant = Plant::new(&rig, false).expect("plant");
    let env = run_up(
        &plant,
        internal_controller(&rig, &plant, "B2"),
        2500.0,
        500.0,
        0.05,
        rig.max_control_current_a(),
    );
    let peak = envelope_peak(&env, 0).expect("points");
    eprintln!("amb1_x peaks at {:.0} rpm", peak.speed_rpm);
    assert!(
        (1700.0..2000.0).contains(&peak.speed_rpm),
        "{} rpm",
        peak.speed_rpm
    );
    let names: Vec<&str> = peak
        .half_peak_to_peak_m
        .iter()
        .map(|v| v.name.as_str())
        .collect();
    assert_eq!(
        names,
        ["amb1_x", "amb1_y", "amb2_x", "amb2_y", "disk_x", "disk_y"]
    );
    assert!(peak.of("disk_x").expect("disk_x") > peak.of("amb1_x").expect("amb1_x"));
}

/// Relative error of `got` against `want` as (dB, degrees).
fn error(got: Complex<f64>, want: Complex<f64>) -> (f64, f64) {
    let r = got / want;
    (20.0 * r.norm().log10(), r.arg().to_degrees())
}

#[test]
fn a_sweep_on_every_axis_recovers_the_discrete_loop_at_every_sensor() {
    // At 1000 rpm, so the gyroscopic coupling gives the other plane's sensors a response too;
    // an output under 1 % of the injected axis's own response is not compared (its ratio
    // is of a near-zero). Within 0.1 dB and 0.5° (measured: 0.024 dB, 0.09° over 80
    // responses after 1 s of settling; 0.5 s leaves 0.5 dB beside the 30 Hz mode, ζ 0.04).
    let rig = two_amb();
    let plant = Plant::new(&rig, false).expect("plant");
    let rpm = 1000.0;
    let model =
        DiscreteLoopModel::of_controller(&rig, &internal_controller(&rig, &plant, "B2"), rpm)
            .expect("model");
    let c = channels(&rig);
    let frequencies = vec![12.0, 30.0, 90.0, 280.0, 700.0];
    let mut worst = (0.0f64, 0.0f64, 0.0f64);
    let mut compared = 0;
    for axis in 0..4 {
        let points = run_sweep(
            &plant,
            internal_controller(&rig, &plant, "B2"),
            &SweepSettings {
                axis,
                amplitude_a: 0.05,
                frequencies_hz: frequencies.clone(),
                speed_rpm: rpm,
                settle_s: 1.0,
                measure_s: 0.1,
                max_current_a: rig.max_control_current_a(),
                keep_unbalance: false,
            },
        )
        .expect("an axis of the rig");
        assert_eq!(points.len(), frequencies.len());
        let own = c.axes[axis].sensor_index;
        for p in &points {
            let (own_model, _) = model.response(axis, own, p.frequency_hz).expect("model");
            for sensor in 0..c.sensors.len() {
                let (closed, open) = model.response(axis, sensor, p.frequency_hz).expect("model");
                if closed.norm() < 0.01 * own_model.norm() {
                    continue;
                }
                compared += 1;
                for (what, got, want) in [
                    ("closed", p.closed_loop(sensor), closed),
                    ("open", p.open_loop(sensor), open),
                ] {
                    let (db, deg) = error(got, want);
                    worst = (worst.0.max(db.abs()), worst.1.max(deg.abs()), worst.2);
                    assert!(
                        db.abs() < 0.1 && deg.abs() < 0.5,
                        "{what} loop {} -> {} at {:.2} Hz: {db:.3} dB, {deg:.3}°",
                        c.axes[axis].name,
                        c.sensors[sensor].name,
                        p.frequency_hz
                    );
                }
            }
            let s = model.sensitivity(axis, p.frequency_hz).expect("model");
            let (db, deg) = error(p.sensitivity(), s);
            worst.2 = worst.2.max(db.abs());
            assert!(
                db.abs() < 0.1 && deg.abs() < 0.5,
                "sensitivity {} at {:.2} Hz: {db:.3} dB, {deg:.3}°",
                c.axes[axis].name,
                p.frequency_hz
            );
        }
    }
    eprintln!(
        "{compared} axis-sensor-frequency responses: worst {:.4} dB, {:.4}°; sensitivity worst {:.4} dB",
        worst.0, worst.1, worst.2
    );
    // Every axis at least reaches its own sensor and the other AMB's and the disk's in its
    // plane.
    assert!(compared >= 4 * frequencies.len() * 3, "{compared}");
    // An axis beyond the rig's is an error, not a panic.
    let e = run_sweep(
        &plant,
        internal_controller(&rig, &plant, "B2"),
        &SweepSettings {
            axis: 4,
            amplitude_a: 0.05,
            frequencies_hz: vec![50.0],
            speed_rpm: 0.0,
            settle_s: 0.01,
            measure_s: 0.01,
            max_current_a: 2.5,
            keep_unbalance: false,
        },
    )
    .unwrap_err();
    assert!(e.contains("beyond the manifest's 4 axes"), "{e}");
}
