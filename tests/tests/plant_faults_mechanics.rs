//! Forces at stations: an impulse is an exact velocity change `Δq̇ = M⁻¹ Tᵀ J`; a held force
//! (trapezoidal kicks) deflects the levitated rotor by the closed loop's static response.

use nalgebra::DVector;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::fault::{Fault, FaultTarget};
use rotorhil_plant::lti::{Lti, Signal};
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::{LockstepOptions, Stepper};
use rotorhil_tests::{ideal_sensor_rig, internal_controller};

#[test]
fn an_impulse_on_the_three_mass_model_changes_the_nearest_mass_velocity_by_j_over_m() {
    let rig = Rig::builtin().expect("rig");
    let mech = MechanicalModel::three_mass(&rig, Supports::Supported).expect("three-mass");
    let plant = Plant::from_mechanical(&rig, &mech).expect("plant");
    let t = rig.spec.three_mass.as_ref().expect("Table III");
    // Coordinates [x_l, x_m, x_r, y_l, y_m, y_r]; velocities are states 6..12. The disk
    // (14) acts on the middle mass, the AMB station (28) on the right one, the bushing (2) on
    // the left one.
    for (station, mass_index, mass_kg) in [
        (14, 1, t.middle_mass_kg),
        (28, 2, t.right_mass_kg),
        (2, 0, t.left_mass_kg),
    ] {
        let mut state = plant.initial_state(0.0);
        let before = state.x.clone();
        plant.apply_fault(
            &mut state,
            &Fault::ForceImpulse {
                station,
                impulse_x_n_s: 1e-3,
                impulse_y_n_s: -2e-3,
            },
        );
        let d = &state.x - &before;
        for i in 0..state.x.len() {
            let want = if i == 6 + mass_index {
                1e-3 / mass_kg
            } else if i == 9 + mass_index {
                -2e-3 / mass_kg
            } else {
                0.0
            };
            assert!(
                (d[i] - want).abs() <= 1e-15 * want.abs(),
                "station {station}, state {i}: {} vs {want}",
                d[i]
            );
        }
        assert_eq!(state.faults().active().count(), 0, "an impulse is instant");
    }
}

#[test]
fn an_impulse_on_the_fe_model_is_m_inverse_t_transpose_j_at_its_station() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mech = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("fe");
    let m = mech.dof_count();
    let m_inv = mech.mass.clone().try_inverse().expect("mass");
    let p = mech.points.len();
    for station in [1, 14, 20, 30] {
        let mut state = plant.initial_state(0.0);
        plant.apply_fault(
            &mut state,
            &Fault::ForceImpulse {
                station,
                impulse_x_n_s: 1e-3,
                impulse_y_n_s: 5e-4,
            },
        );
        let tx = mech.translation.row(station - 1).transpose();
        let ty = mech.translation.row(p + station - 1).transpose();
        let want: DVector<f64> = &m_inv * (&tx * 1e-3 + &ty * 5e-4);
        let got = state.x.rows(m, m);
        assert!(
            (got - &want).norm() <= 1e-12 * want.norm(),
            "station {station}"
        );
        assert_eq!(state.x.rows(0, m).norm(), 0.0, "positions unchanged");
        // The station's own velocity: T M⁻¹ Tᵀ J.
        let v = tx.dot(&got);
        let want_v = 1e-3 * tx.dot(&(&m_inv * &tx));
        assert!(
            (v - want_v).abs() <= 1e-12 * want_v.abs(),
            "{v} vs {want_v}"
        );
    }
    // A station outside the rotor (refused by validation) does nothing here.
    let mut state = plant.initial_state(0.0);
    plant.apply_fault(
        &mut state,
        &Fault::ForceImpulse {
            station: 99,
            impulse_x_n_s: 1.0,
            impulse_y_n_s: 1.0,
        },
    );
    assert_eq!(state.x.norm(), 0.0);
}

/// The closed loop's static response (A, B's sensor, disk) to a unit x force at `station`:
/// `y = −C A⁻¹ b` with `b` the station's kick vector in the velocity rows.
fn static_response(rig: &Rig, station: usize) -> (f64, f64) {
    let mech = MechanicalModel::finite_element(rig, Supports::Supported, false).expect("fe");
    let cl = Lti::closed_loop(&mech, rig, &ControllerSpec::resolve("B").expect("B")).expect("cl");
    let m = mech.dof_count();
    let m_inv = mech.mass.clone().try_inverse().expect("mass");
    let mut b = DVector::zeros(cl.state_count());
    b.rows_mut(m, m)
        .copy_from(&(&m_inv * mech.translation.row(station - 1).transpose()));
    let x = cl.a(0.0).lu().solve(&b).expect("regular");
    let out = |s| -(cl.c.row(cl.output_index(s).expect("output")) * &x)[0];
    (out(Signal::Sensor(0)), out(Signal::Sensor(2)))
}

#[test]
fn a_held_force_deflects_the_levitated_rotor_by_the_static_closed_loop_response() {
    // Controller B levitates the rotor at rest (no gravity, ideal sensors); a 5 N force held at
    // the disk (station 14) and at station 20. After 1.5 s the disk reads the static response
    // of the continuous closed loop within 1e-4 (measured 4e-6 at the disk; the trapezoidal kicks err by O((ωT)²), the
    // discrete controller's static gain is its continuous one); cleared, the rotor returns.
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    for station in [14, 20] {
        let (_amb, disk) = static_response(&rig, station);
        let mut ctl = internal_controller(&rig, &plant, "B");
        let mut state = plant.initial_state(0.0);
        let opts = LockstepOptions {
            steps: 0,
            input_delay_steps: 1,
            events: vec![],
            max_current_a: 2.5,
            safe_action: None,
            answer_stride_steps: 1,
            manifest: rotorhil_plant::manifest::manifest(&rig),
        };
        let mut stepper = Stepper::new(&plant, &opts);
        let f = Fault::ForceStep {
            station,
            force_x_n: 5.0,
            force_y_n: 0.0,
        };
        let mut disk_x = Vec::new();
        for k in 0..60_000u64 {
            if k == 100 {
                plant.apply_fault(&mut state, &f);
            }
            if k == 30_100 {
                plant.clear_faults(&mut state, &FaultTarget::ALL);
            }
            let r = stepper.tick(&mut state, &mut ctl, &mut |_, _| {});
            disk_x.push(r.sensor_m[2]);
        }
        let mean = |a: usize, b: usize| disk_x[a..b].iter().sum::<f64>() / (b - a) as f64;
        let held = mean(28_000, 30_000);
        let want = 5.0 * disk;
        assert!(
            (held / want - 1.0).abs() < 1e-4,
            "station {station}: {held:e} m vs static {want:e} m"
        );
        assert_eq!(disk_x[100], 0.0, "not before");
        assert!(disk_x[101] != 0.0, "from the next frame");
        let back = mean(58_000, 60_000);
        assert!(back.abs() < 1e-3 * want.abs(), "cleared: {back:e}");
    }
}

#[test]
fn a_held_force_is_half_kicks_at_its_ends_and_full_kicks_between() {
    // F held over steps k0..k0+3 is the impulses F·T/2, F·T, F·T, F·T/2 at the boundaries
    // k0..=k0+3, bit for bit; a second held force replaces the first as a clear and an apply
    // at that boundary would.
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let (fx, fy) = (3.0, -2.0);
    let held = |k: u64| match k {
        10 => Some(Fault::ForceStep {
            station: 20,
            force_x_n: fx,
            force_y_n: fy,
        }),
        _ => None,
    };
    let impulse = |w: f64| Fault::ForceImpulse {
        station: 20,
        impulse_x_n_s: w * plant.step_s * fx,
        impulse_y_n_s: w * plant.step_s * fy,
    };
    let stepped = |apply: &dyn Fn(u64, &mut rotorhil_plant::plant::PlantState)| {
        let mut state = plant.initial_state(100.0);
        for k in 0..20u64 {
            apply(k, &mut state);
            let _ = plant.sense(&mut state);
            plant.step(&mut state, &Default::default());
        }
        state.x
    };
    let a = stepped(&|k, s| {
        if let Some(f) = held(k) {
            plant.apply_fault(s, &f);
        }
        if k == 13 {
            plant.clear_faults(s, &FaultTarget::ALL);
        }
    });
    let b = stepped(&|k, s| match k {
        10 | 13 => plant.apply_fault(s, &impulse(0.5)),
        11 | 12 => plant.apply_fault(s, &impulse(1.0)),
        _ => {}
    });
    assert_eq!(a, b);
    let other = Fault::ForceStep {
        station: 5,
        force_x_n: 1.0,
        force_y_n: 0.0,
    };
    let replaced = stepped(&|k, s| {
        if let Some(f) = held(k) {
            plant.apply_fault(s, &f);
        }
        if k == 13 {
            plant.apply_fault(s, &other);
        }
    });
    let cleared_then_applied = stepped(&|k, s| {
        if let Some(f) = held(k) {
            plant.apply_fault(s, &f);
        }
        if k == 13 {
            plant.clear_faults(s, &other.target());
            plant.apply_fault(s, &other);
        }
    });
    assert_eq!(replaced, cleared_then_applied);
    assert_ne!(replaced, a);
}
