//! The stepped plant in lockstep with the reference controller, against the frequency domain,
//! the modes, energy conservation, and the touchdown bearing.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{Axis, Location, MechanicalModel, Supports};
use rotorhil_plant::modes::modes;
use rotorhil_plant::plant::{Plant, PlantState};
use rotorhil_rt::lockstep::{run_lockstep, Event, LockstepOptions, ScheduledEvent};
use rotorhil_tests::{
    discrete_unbalance_response, ideal_sensor_rig, internal_controller, sine_amplitude,
};

fn options(steps: u64, events: Vec<ScheduledEvent>) -> LockstepOptions {
    LockstepOptions {
        steps,
        input_delay_steps: 1,
        events,
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(
            &rotorhil_plant::rig::Rig::builtin().expect("rig"),
        ),
    }
}

#[test]
fn unbalance_orbits_match_the_discrete_frequency_response_within_half_a_percent() {
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    for rpm in [1000.0, 1600.0, 2000.0, 2500.0] {
        let mut ctl = internal_controller(&rig, &plant, "B");
        let expected = discrete_unbalance_response(&rig, &plant, &ctl, rpm);
        let mut state = plant.initial_state(rpm * RAD_PER_S_PER_RPM);
        let settle = 60_000u64;
        let window = 20_000u64;
        let mut samples: [Vec<(f64, f64)>; 4] = Default::default();
        let mut observe = |r: &rotorhil_protocol::v2::SensorFrame, _: &PlantState| {
            if r.step >= settle {
                let t = r.sim_time_ns as f64 * 1e-9;
                for (k, v) in [r.sensor_m[0], r.sensor_m[1], r.sensor_m[2], r.sensor_m[3]]
                    .into_iter()
                    .enumerate()
                {
                    samples[k].push((t, v));
                }
            }
        };
        run_lockstep(
            &plant,
            &mut state,
            &mut ctl,
            &options(settle + window, vec![]),
            &mut observe,
        );
        let omega = rpm * RAD_PER_S_PER_RPM;
        for k in 0..4 {
            let got = sine_amplitude(&samples[k], omega);
            let rel = (got - expected[k]).abs() / expected[k];
            assert!(rel < 0.005, "{rpm} rpm channel {k}: simulated {got:.4e} m vs frequency domain {:.4e} m ({rel:.2e})", expected[k]);
        }
    }
}

#[test]
fn two_lockstep_runs_give_the_same_digest_and_a_new_seed_another() {
    let run = |seed: u64| {
        let mut rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        rig.spec.plant.noise_seed = seed;
        let plant = Plant::new(&rig, false).expect("plant");
        let mut ctl = internal_controller(&rig, &plant, "B");
        let mut state = plant.initial_state(2000.0 * RAD_PER_S_PER_RPM);
        run_lockstep(
            &plant,
            &mut state,
            &mut ctl,
            &options(20_000, vec![]),
            &mut |_, _| {},
        )
    };
    let (a, b, other) = (run(1), run(1), run(2));
    assert_eq!(a.sensor_digest, b.sensor_digest);
    assert_eq!(a, b);
    assert_ne!(
        a.sensor_digest, other.sensor_digest,
        "the noise seed must change the frames"
    );
}

#[test]
fn free_decay_rings_at_the_closed_loop_first_mode() {
    // An x displacement at the disk, released at 0 rpm: the AMB sensor rings at the first
    // closed-loop x mode of `rotorhil modes --closed-loop B` (29.51 Hz), within 1 %.
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let mech = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("fe");
    let cl = Lti::closed_loop(&mech, &rig, &ControllerSpec::resolve("B").expect("B")).expect("cl");
    let first = modes(&cl, 0.0)
        .expect("modes")
        .into_iter()
        .find(|m| m.frequency_hz > 1.0 && m.damping_ratio < 0.3)
        .expect("mode")
        .frequency_hz;
    let mut state = plant.initial_state(0.0);
    // A static-like shape: 10 µm along the disk's x translation row, in modal coordinates.
    let t = mech
        .translation_row(Location::DiskProbe, Axis::X)
        .expect("row");
    let q = t.transpose() * (10e-6 / t.norm_squared());
    state.x.rows_mut(0, q.len()).copy_from(&q);
    let mut trace = Vec::new();
    let mut ctl = internal_controller(&rig, &plant, "B");
    run_lockstep(
        &plant,
        &mut state,
        &mut ctl,
        &options(8_000, vec![]),
        &mut |r, _| trace.push((r.sim_time_ns as f64 * 1e-9, r.sensor_m[0])),
    );
    // Upward zero crossings after 50 ms (the fast modes have died out by then).
    let ups: Vec<f64> = trace
        .windows(2)
        .filter(|w| w[0].0 > 0.05 && w[0].1 < 0.0 && w[1].1 >= 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * (-w[0].1) / (w[1].1 - w[0].1))
        .collect();
    assert!(ups.len() >= 5, "only {} crossings", ups.len());
    let ringing = (ups.len() - 1) as f64 / (ups[ups.len() - 1] - ups[0]);
    assert!(
        (ringing - first).abs() / first < 0.01,
        "rings at {ringing:.3} Hz, mode {first:.3} Hz"
    );
}

#[test]
fn energy_is_conserved_without_damping_and_with_the_amb_as_a_spring() {
    // Shaft and bushing damping off, the AMB replaced by a +5e4 N/m spring, no gravity, no
    // unbalance, spinning at 3000 rpm (gyroscopic forces do no work): ½q̇ᵀMq̇ + ½qᵀKq drifts
    // by less than 0.1 % over 1 s.
    let mut rig = ideal_sensor_rig(false);
    rig.spec.shaft_damping.modal_damping_ratio = 0.0;
    rig.spec
        .linear_bearing_mut(0)
        .expect("the bushing")
        .cxx_n_s_per_m = 0.0;
    rig.spec
        .linear_bearing_mut(0)
        .expect("the bushing")
        .cyy_n_s_per_m = 0.0;
    rig.spec.unbalance[0].magnitude_kg_m = 0.0;
    let mut mech = MechanicalModel::finite_element(&rig, Supports::BushingOnly, false).expect("fe");
    for axis in [Axis::X, Axis::Y] {
        mech.add_spring(Location::AmbForce, axis, 5e4, 0.0)
            .expect("spring");
    }
    let plant = Plant::from_mechanical(&rig, &mech).expect("plant");
    let mut state = plant.initial_state(3000.0 * RAD_PER_S_PER_RPM);
    let m = mech.dof_count();
    for i in 0..m {
        state.x[i] = 1e-6 * ((i % 5) as f64 - 2.0);
    }
    let energy = |s: &PlantState| {
        let q = s.x.rows(0, m);
        let v = s.x.rows(m, m);
        0.5 * (v.transpose() * &mech.mass * v)[0] + 0.5 * (q.transpose() * &mech.stiffness * q)[0]
    };
    let e0 = energy(&state);
    let zero = rotorhil_plant::plant::Command::default();
    let mut worst: f64 = 0.0;
    for _ in 0..20_000 {
        plant.step(&mut state, &zero);
        worst = worst.max((energy(&state) - e0).abs() / e0);
    }
    assert!(worst < 1e-3, "energy drift {worst:.3e}");
}

#[test]
fn levitation_from_the_touchdown_bearing_and_drop() {
    // AMB off: the rotor falls onto the touchdown bearing (0.2 mm). At 0.3 s the AMB comes on
    // with controller B and lifts it off: from 1 s on no contact and the AMB sensor above
    // −100 µm; the weight's sag (~70 µm under K_P alone) shrinks under the y integral action
    // (its closed-loop time constant is ~7 s); at 2.5 s the AMB goes off and the rotor drops
    // back, without NaN.
    let rig = ideal_sensor_rig(true);
    let plant = Plant::new(&rig, false).expect("plant");
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(0.0);
    let ev = |step, enabled| ScheduledEvent {
        step,
        event: Event::AmbEnabled { enabled },
    };
    let mut lowest: f64 = 0.0;
    let mut settled_max: f64 = 0.0;
    let (mut sag_at_1s, mut sag_at_2_4s) = (0.0, 0.0);
    let mut contact_while_levitated = false;
    let mut final_y = 0.0;
    let out = run_lockstep(
        &plant,
        &mut state,
        &mut ctl,
        &options(
            60_000,
            vec![ev(0, false), ev(6_000, true), ev(50_000, false)],
        ),
        &mut |r, s| {
            assert!(s.x.iter().all(|v| v.is_finite()), "NaN at step {}", r.step);
            if r.step < 6_000 {
                lowest = lowest.min(r.sensor_m[1]);
            }
            if (20_000..50_000).contains(&r.step) {
                settled_max = settled_max.max(r.sensor_m[1].abs());
                contact_while_levitated |= r.status & rotorhil_protocol::STATUS_IN_CONTACT != 0;
            }
            if r.step == 20_000 {
                sag_at_1s = r.sensor_m[1];
            }
            if r.step == 48_000 {
                sag_at_2_4s = r.sensor_m[1];
            }
            final_y = r.sensor_m[1];
        },
    );
    assert!(
        lowest < -150e-6,
        "did not fall onto the touchdown bearing: lowest {lowest:e} m"
    );
    assert!(
        settled_max < 100e-6 && !contact_while_levitated,
        "not levitated: |y| up to {settled_max:e} m"
    );
    assert!(
        sag_at_2_4s.abs() < sag_at_1s.abs(),
        "the integral does not lift: {sag_at_1s:e} → {sag_at_2_4s:e} m"
    );
    assert!(final_y < -150e-6, "did not drop back: {final_y:e} m");
    assert!(
        out.touchdown_contacts >= 2,
        "contacts {}",
        out.touchdown_contacts
    );
}

#[test]
fn bad_commands_are_rejected_counted_and_the_loop_keeps_stepping() {
    // Every 10th answer NaN, every 10th +3 infinite, every 10th +6 out of range (10 A); every
    // 7th frame also gets an answer to a future step, every 11th one to a stale step, and
    // every 13th frame gets no answer at all (late).
    struct Garbage(rotorhil_rt::lockstep::InternalController, u64);
    impl rotorhil_rt::lockstep::CommandSource for Garbage {
        fn on_frame(
            &mut self,
            r: &rotorhil_protocol::v2::SensorFrame,
            sink: &mut rotorhil_rt::command_check::CommandSink,
        ) {
            let mut c = self.0.command(r);
            self.1 += 1;
            match self.1 % 10 {
                0 => c.current_a[0] = f64::NAN,
                3 => c.current_a[1] = f64::INFINITY,
                6 => c.current_a[0] = 10.0,
                _ => {}
            }
            if self.1.is_multiple_of(7) {
                sink.submit(r.step + 5, c);
            }
            if self.1.is_multiple_of(11) {
                sink.submit(r.step - 5, c);
            }
            if !self.1.is_multiple_of(13) {
                sink.submit(r.step, c);
            }
        }
    }
    let rig = ideal_sensor_rig(true);
    let plant = Plant::new(&rig, false).expect("plant");
    let mut src = Garbage(internal_controller(&rig, &plant, "B"), 0);
    let mut state = plant.initial_state(2000.0 * RAD_PER_S_PER_RPM);
    let out = run_lockstep(
        &plant,
        &mut state,
        &mut src,
        &options(20_000, vec![]),
        &mut |_, _| {},
    );
    assert_eq!(out.steps, 20_000);
    assert_eq!(state.step, 20_000);
    // Counts over i = 1..=20 000 answered frames, minus the unanswered (i % 13 == 0) ones.
    let count = |pred: &dyn Fn(u64) -> bool| (1..=20_000u64).filter(|&i| pred(i)).count() as u64;
    let nan = count(&|i| (i % 10 == 0 || i % 10 == 3) && i % 13 != 0);
    let range = count(&|i| i % 10 == 6 && i % 13 != 0);
    assert_eq!(out.rejected_commands.not_finite, nan);
    assert_eq!(out.rejected_commands.out_of_range, range);
    assert_eq!(out.rejected_commands.future_step, count(&|i| i % 7 == 0));
    assert_eq!(out.rejected_commands.stale_step, count(&|i| i % 11 == 0));
    // Step k applies the answer to k − 1: the unanswered frames i (step i − 1) are missed by
    // step i, except the very last frame's, which no step needs.
    assert_eq!(out.late_commands, count(&|i| i % 13 == 0 && i < 20_000));
    assert!(state.x.iter().all(|v| v.is_finite()));
    assert!(
        out.stats.channels.get("amb_x").expect("amb_x").max_abs_m < 50e-6,
        "held commands keep it levitated: {:?}",
        out.stats.channels.get("amb_x")
    );
}

#[test]
fn the_eq_2_1_force_law_levitates_under_controller_b_too() {
    // With the opposed-pair force law (per-coil currents I_b ± I_c clamped at zero) the AMB's
    // linearisation is eq. 2.5/2.6 (≈ 11.4 N/A, −1.4e4 N/m) rather than the stated values; B
    // still holds the rotor: after 1 s at 2000 rpm the AMB orbit stays within 30 µm and the
    // rotor never touches down.
    let mut rig = ideal_sensor_rig(true);
    rig.spec.amb_mut(0).expect("an AMB").force_model = rotorhil_plant::rig::AmbForceModel::ForceLaw;
    let plant = Plant::new(&rig, false).expect("plant");
    assert!(
        plant.description.contains("force-law"),
        "{}",
        plant.description
    );
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(2000.0 * RAD_PER_S_PER_RPM);
    let mut late_max: f64 = 0.0;
    let out = run_lockstep(
        &plant,
        &mut state,
        &mut ctl,
        &options(40_000, vec![]),
        &mut |r, _| {
            if r.step >= 20_000 {
                late_max = late_max.max(r.sensor_m[0].abs());
            }
        },
    );
    assert!(state.x.iter().all(|v| v.is_finite()));
    assert_eq!(out.touchdown_contacts, 0);
    assert!(late_max < 30e-6, "AMB x orbit up to {late_max:e} m");
}
