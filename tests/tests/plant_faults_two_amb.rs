//! Sensor and coil faults on the two-AMB rig (`config/rk4-two-amb.toml`, controller B2), named
//! by its manifest (`amb2_y`, `amb2_x`): each acts on the channel or axis it names and on no
//! other, through the same path every fault takes (an event checked and resolved against the
//! rig, then applied by the loop).

use rotorhil_plant::fault::{ChannelName, Coil, Fault, FaultLimits};
use rotorhil_plant::plant::{Plant, PlantState};
use rotorhil_plant::rig::Rig;
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_rt::control::EventLimits;
use rotorhil_rt::lockstep::{run_lockstep, Event, LockstepOptions, ScheduledEvent};
use rotorhil_tests::{internal_controller, with_ideal_sensors};

const K0: u64 = 2_000;
const STEPS: u64 = 4_000;

/// The frames of a B2 run with `fault` (resolved as the daemon resolves it) applied at `K0`.
fn run(rig: &Rig, plant: &Plant, fault: Option<Fault>) -> Vec<SensorFrame> {
    let limits = EventLimits::from_rig(rig, 1);
    let events = fault
        .map(|fault| {
            let mut event = Event::Fault {
                fault,
                duration_s: None,
            };
            event.resolve(&limits).expect("a fault of this rig");
            ScheduledEvent { step: K0, event }
        })
        .into_iter()
        .collect();
    let options = LockstepOptions {
        steps: STEPS,
        input_delay_steps: 1,
        events,
        max_current_a: rig.max_control_current_a(),
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(rig),
    };
    let mut ctl = internal_controller(rig, plant, "B2");
    let mut state = plant.initial_state(0.0);
    let mut frames = Vec::new();
    let out = run_lockstep(
        plant,
        &mut state,
        &mut ctl,
        &options,
        &mut |f: &SensorFrame, _: &PlantState| frames.push(*f),
    );
    assert_eq!(out.steps, STEPS, "{out:?}");
    frames
}

fn two_amb() -> (Rig, Plant) {
    let rig = with_ideal_sensors(Rig::builtin_two_amb().expect("rig"), false);
    let plant = Plant::new(&rig, false).expect("plant");
    (rig, plant)
}

#[test]
fn a_sensor_fault_by_name_reads_on_its_channel_only() {
    let (rig, plant) = two_amb();
    let base = run(&rig, &plant, None);
    // An offset on amb2_y: the step's frame already shows it (sensor faults act in the
    // sense of their step), on that channel alone.
    let stuck = run(
        &rig,
        &plant,
        Some(Fault::SensorOffset {
            channel: ChannelName::of("amb2_y"),
            offset_m: 2e-5,
        }),
    );
    let k = K0 as usize;
    assert_eq!(stuck[..k], base[..k]);
    let f = &stuck[k];
    for ch in 0..6 {
        let d = f.sensor_m[ch] - base[k].sensor_m[ch];
        if ch == 3 {
            assert!((d - 2e-5).abs() < 1e-12, "amb2_y reads +20 µm: {d:e}");
        } else {
            assert_eq!(d, 0.0, "channel {ch} untouched in the fault's step");
        }
    }
    // The loop then reacts on amb2's y axis (its sensor says the rotor moved up): the
    // rotor moves there most, and amb1's x axis, far and orthogonal, hardly at all.
    let moved = |ch: usize| {
        stuck[k + 200..]
            .iter()
            .zip(&base[k + 200..])
            .map(|(a, b)| (a.sensor_m[ch] - b.sensor_m[ch]).abs())
            .fold(0.0, f64::max)
    };
    assert!(moved(3) > 1e-6, "amb2_y: {:e}", moved(3));
    assert!(moved(0) < 1e-3 * moved(3), "amb1_x: {:e}", moved(0));
}

#[test]
fn a_coil_open_by_axis_name_acts_on_that_axis_only() {
    let (rig, plant) = two_amb();
    let limits = FaultLimits::from_rig(&rig, 1e-4);
    let mut state = plant.initial_state(0.0);
    let n = plant.state_count();
    // A control current on every axis (the last four states), so every magnet pulls.
    for k in 0..4 {
        state.x[n - 4 + k] = 0.1 * (k + 1) as f64;
    }
    let healthy = plant.amb_force_n(&state);
    let mut open = Fault::CoilOpen {
        axis: ChannelName::of("amb2_x"),
        coil: Coil::Positive,
    };
    open.resolve(&limits).expect("amb2_x is an axis of the rig");
    plant.apply_fault(&mut state, &open);
    let f = plant.amb_force_n(&state);
    for k in 0..4 {
        if k == 2 {
            assert!(
                (f[k] - healthy[k]).abs() > 1.0,
                "amb2_x loses its + coil: {f:?} vs {healthy:?}"
            );
        } else {
            assert_eq!(f[k], healthy[k], "axis {k} untouched");
        }
    }
    plant.clear_faults(&mut state, &open.target());
    assert_eq!(plant.amb_force_n(&state), healthy);

    // In a closed loop, the open coil pulls the rotor in x: amb2_x answers it, amb1_x too
    // (one rotor), and the y axes, the other plane (at rest, no gyroscopic coupling), not
    // at all.
    let base = run(&rig, &plant, None);
    let r = run(&rig, &plant, Some(open));
    let change = |axis: usize| {
        r.iter()
            .zip(&base)
            .map(|(a, b)| (a.coil_current_a[axis] - b.coil_current_a[axis]).abs())
            .fold(0.0, f64::max)
    };
    assert!(change(2) > 1e-2, "amb2_x: {:e} A", change(2));
    assert!(change(0) < change(2), "amb1_x: {:e} A", change(0));
    for y in [1, 3] {
        assert!(change(y) < 1e-9 * change(2), "axis {y}: {:e} A", change(y));
    }
}

#[test]
fn names_the_rig_does_not_have_are_refused_listing_its_own() {
    let (rig, _) = two_amb();
    let limits = EventLimits::from_rig(&rig, 1);
    for (fault, named) in [
        (
            Fault::SensorStuck {
                channel: ChannelName::of("amb_x"),
            },
            "channel = \"amb_x\": no such sensor channel on rig rk4-two-amb (its channels: \
             amb1_x, amb1_y, amb2_x, amb2_y, disk_x, disk_y)",
        ),
        (
            Fault::CoilOpen {
                axis: ChannelName::of("y"),
                coil: Coil::Negative,
            },
            "axis = \"y\": x and y name the axes of a rig with one AMB at 0° and 90° only on \
             rig rk4-two-amb (its axes: amb1_x, amb1_y, amb2_x, amb2_y)",
        ),
    ] {
        let mut e = Event::Fault {
            fault,
            duration_s: None,
        };
        let err = e.resolve(&limits).unwrap_err();
        assert!(err.contains(named), "{err}");
    }
}
