//! The two-AMB rig (`config/rk4-two-amb.toml`, controller B2) in the time domain: the stepped
//! plant in lockstep with the reference controller on all four axes, against the discrete
//! frequency response, for determinism, and levitating under gravity.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::{Plant, PlantState};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::{run_lockstep, LockstepOptions};
use rotorhil_tests::{
    discrete_unbalance_response, internal_controller, sine_amplitude, with_ideal_sensors,
};

fn options(rig: &Rig, steps: u64) -> LockstepOptions {
    LockstepOptions {
        steps,
        input_delay_steps: 1,
        events: vec![],
        max_current_a: rig.max_control_current_a(),
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(rig),
    }
}

fn two_amb() -> Rig {
    Rig::builtin_two_amb().expect("the two-AMB rig")
}

#[test]
fn the_plant_steps_four_axes_and_six_sensors() {
    let rig = two_amb();
    let plant = Plant::new(&rig, false).expect("the time-domain plant of the two-AMB rig");
    let l = plant.layout();
    assert_eq!((l.sensors, l.axes, l.touchdowns), (6, 4, 2));
    let mut state = plant.initial_state(0.0);
    let f = plant.sense(&mut state);
    assert_eq!((f.sensor_count, f.axis_count), (6, 4));
    assert_eq!(f.manifest_id, rotorhil_plant::manifest::manifest(&rig).id);
}

#[test]
fn unbalance_orbits_match_the_discrete_frequency_response_within_half_a_percent() {
    // Every one of the six channels, at speeds below, near and above the first critical speed
    // (1 800 rpm): the time-domain plant with B2 on four axes against the frequency response
    // of the same discrete loop (ZOH plant, the controller's G(z), one step of delay).
    let rig = with_ideal_sensors(two_amb(), false);
    let plant = Plant::new(&rig, false).expect("plant");
    for rpm in [1000.0, 1600.0, 4000.0] {
        let mut ctl = internal_controller(&rig, &plant, "B2");
        let expected = discrete_unbalance_response(&rig, &plant, &ctl, rpm);
        let mut state = plant.initial_state(rpm * RAD_PER_S_PER_RPM);
        let (settle, window) = (60_000u64, 20_000u64);
        let mut samples: Vec<Vec<(f64, f64)>> = vec![Vec::new(); expected.len()];
        let mut observe = |r: &rotorhil_protocol::v2::SensorFrame, _: &PlantState| {
            if r.step >= settle {
                let t = r.sim_time_ns as f64 * 1e-9;
                for (k, s) in samples.iter_mut().enumerate() {
                    s.push((t, r.sensor_m[k]));
                }
            }
        };
        let out = run_lockstep(
            &plant,
            &mut state,
            &mut ctl,
            &options(&rig, settle + window),
            &mut observe,
        );
        assert_eq!(out.touchdown_contacts, 0, "{rpm} rpm: {out:?}");
        let omega = rpm * RAD_PER_S_PER_RPM;
        for (k, s) in samples.iter().enumerate() {
            let got = sine_amplitude(s, omega);
            let rel = (got - expected[k]).abs() / expected[k];
            assert!(
                rel < 0.005,
                "{rpm} rpm channel {k}: simulated {got:.4e} m vs frequency domain {:.4e} m ({rel:.2e})",
                expected[k]
            );
        }
    }
}

#[test]
fn two_lockstep_runs_give_the_same_digest_and_a_new_seed_another() {
    let run = |seed: u64| {
        let mut rig = two_amb();
        rig.spec.plant.noise_seed = seed;
        let plant = Plant::new(&rig, false).expect("plant");
        let mut ctl = internal_controller(&rig, &plant, "B2");
        let mut state = plant.initial_state(2000.0 * RAD_PER_S_PER_RPM);
        run_lockstep(
            &plant,
            &mut state,
            &mut ctl,
            &options(&rig, 20_000),
            &mut |_, _| {},
        )
    };
    let (a, b, other) = (run(1), run(1), run(2));
    assert_eq!(a, b);
    assert_ne!(
        a.sensor_digest, other.sensor_digest,
        "the noise seed must change the frames"
    );
}

#[test]
fn it_levitates_under_gravity_with_both_ambs_carrying_the_weight() {
    // From the centred rotor with gravity on (+y up, gravity along −y): the rotor sags onto
    // B2's PD stiffness, never touching, and the y integrators (ki/kp ≈ 0.11 1/s against
    // the net stiffness) lift it back: the sag at 10 s is under half the sag at 2 s on every
    // vertical channel, the horizontal ones stay put, and both vertical axes carry a lifting
    // current. The disk, between them, hangs on the shaft's bending.
    let rig = two_amb();
    let plant = Plant::new(&rig, false).expect("plant");
    let mut ctl = internal_controller(&rig, &plant, "B2");
    let mut state = plant.initial_state(0.0);
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let (early, steps) = (40_000u64, 200_000u64);
    let mut at_early = None;
    let mut last = None;
    let out = run_lockstep(
        &plant,
        &mut state,
        &mut ctl,
        &options(&rig, steps),
        &mut |f: &rotorhil_protocol::v2::SensorFrame, _: &PlantState| {
            if f.step == early {
                at_early = Some(*f);
            }
            last = Some(*f);
        },
    );
    assert_eq!(out.touchdown_contacts, 0, "{out:?}");
    let (a, b) = (at_early.expect("2 s"), last.expect("10 s"));
    for (k, c) in manifest.sensors().iter().enumerate() {
        let name = rotorhil_protocol::v2::name_str(&c.name);
        println!(
            "{name}: {:+.2} µm at 2 s, {:+.2} µm at 10 s",
            a.sensor_m[k] * 1e6,
            b.sensor_m[k] * 1e6
        );
        let at_an_amb = c.axis != rotorhil_protocol::v2::NO_INDEX;
        if name.ends_with("_y") && !at_an_amb {
            // The disk between the AMBs hangs on the shaft's bending, which no AMB integrator
            // takes out (about 250 µm: g/(2π·30 Hz)² = 276 µm for the first bending mode).
            assert!(
                b.sensor_m[k] < -1e-4 && b.sensor_m[k] > a.sensor_m[k],
                "{name}: {:.3e} m at 2 s, {:.3e} m at 10 s",
                a.sensor_m[k],
                b.sensor_m[k]
            );
        } else if name.ends_with("_y") {
            assert!(
                a.sensor_m[k] < -1e-6 && b.sensor_m[k].abs() < 0.5 * a.sensor_m[k].abs(),
                "{name}: {:.3e} m at 2 s, {:.3e} m at 10 s",
                a.sensor_m[k],
                b.sensor_m[k]
            );
        } else {
            assert!(
                b.sensor_m[k].abs() < 1e-6,
                "{name}: {:.3e} m",
                b.sensor_m[k]
            );
        }
    }
    for (k, axis) in manifest.axes().iter().enumerate() {
        let name = rotorhil_protocol::v2::name_str(&axis.name);
        if name.ends_with("_y") {
            assert!(
                b.coil_current_a[k] > 0.01,
                "{name}: {} A does not lift",
                b.coil_current_a[k]
            );
        }
    }
}
