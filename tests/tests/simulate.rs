//! `rotorhil simulate`'s runs (`rotorhil_rt::unbalance_run`): reproducible to the bit, and the
//! 2000 rpm orbit equal to the discrete closed loop's frequency response within 0.5 %.

use rotorhil_plant::plant::Plant;
use rotorhil_rt::unbalance_run::{run_at_speed, run_up, RunSettings};
use rotorhil_tests::{discrete_unbalance_response, ideal_sensor_rig, internal_controller};

fn settings() -> RunSettings {
    RunSettings {
        settle_s: 2.0,
        record_s: 0.1,
        w1: 1.0,
        w2: 19_000.0,
        max_current_a: 2.5,
    }
}

#[test]
fn runs_repeat_bit_for_bit_and_match_the_frequency_domain_at_2000_rpm() {
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let ctl = || internal_controller(&rig, &plant, "B");
    let a = run_at_speed(&plant, ctl(), 2000.0, &settings());
    let b = run_at_speed(&plant, ctl(), 2000.0, &settings());
    let cost = |r: &rotorhil_rt::unbalance_run::SpeedRun, axis: &str| {
        r.axis(axis).expect("an axis of the rig").cost
    };
    assert_eq!(cost(&a, "amb_x").to_bits(), cost(&b, "amb_x").to_bits());
    assert_eq!(cost(&a, "amb_y").to_bits(), cost(&b, "amb_y").to_bits());
    assert_eq!(a, b, "the same run twice");
    let expected = discrete_unbalance_response(
        &rig,
        &plant,
        &internal_controller(&rig, &plant, "B"),
        2000.0,
    );
    let names = ["amb_x", "amb_y", "disk_x", "disk_y"];
    let got = names.map(|n| a.harmonic(n).expect("a channel of the rig").amplitude_m);
    for (name, (g, e)) in names.iter().zip(got.iter().zip(expected)) {
        assert!(
            (g / e - 1.0).abs() < 0.005,
            "{name}: {g} m simulated, {e} m from the frequency response"
        );
    }
    // The cost is of the order the amplitudes give: x² ≈ A²/2 on average (µm²·s).
    let x_um = a.harmonic("amb_x").expect("amb_x").amplitude_m * 1e6;
    assert!(
        cost(&a, "amb_x") > 0.5 * x_um * x_um * 0.1,
        "{} vs {x_um} µm",
        cost(&a, "amb_x")
    );
}

#[test]
fn the_run_up_peaks_near_the_closed_loop_critical_speed() {
    // `rotorhil campbell --closed-loop B` puts the first forward critical speed at 1779 rpm;
    // the unbalance force grows as Ω², which moves the peak of the response up a little.
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let env = run_up(
        &plant,
        internal_controller(&rig, &plant, "B"),
        3000.0,
        200.0,
        0.1,
        2.5,
    );
    let peak = rotorhil_rt::unbalance_run::envelope_peak(&env, 0).expect("points");
    assert!(
        (1700.0..1950.0).contains(&peak.speed_rpm),
        "peak at {} rpm",
        peak.speed_rpm
    );
    assert!(env.last().expect("points").speed_rpm > 2900.0);
}
