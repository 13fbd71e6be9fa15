//! A non-finite plant state is a detected, reported fault that ends the run at its step, never a
//! panic: an unbalance of 1e308 kg·m (the issue's `set-unbalance 1e308`) applied straight to
//! the Stepper, as a control request would be without the API's range check, drives the state
//! to overflow within a few steps (before: a panic in `f64::clamp` with NaN bounds).

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::{run_lockstep, Event, LockstepOptions, ScheduledEvent, Stepper};
use rotorhil_rt::loop_log::{LoopEventKind, LoopLog};
use rotorhil_tests::internal_controller;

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

const HUGE: Event = Event::SetUnbalance {
    magnitude_kg_m: 1e308,
    phase_deg: 0.0,
};

#[test]
fn an_unbalance_of_1e308_applied_now_ends_the_run_with_a_plant_fault() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(3000.0 * RAD_PER_S_PER_RPM);
    let opts = options(20_000, Vec::new());
    let mut stepper = Stepper::new(&plant, &opts);
    let log = LoopLog::new(64);
    stepper.set_loop_log(log.clone());
    let mut k = 0;
    while k < opts.steps && stepper.plant_fault_step().is_none() {
        if k == 100 {
            assert_eq!(stepper.apply_now(&mut state, HUGE), 100);
        }
        stepper.tick(&mut state, &mut ctl, &mut |_, _| {});
        k += 1;
    }
    let fault_step = stepper.plant_fault_step().expect("a plant fault");
    assert!((100..20_000).contains(&fault_step), "{fault_step}");
    assert_eq!(k, fault_step + 1, "the loop stopped at the fault");
    let out = stepper.finish(&state);
    let fault = out.plant_fault.expect("in the outcome");
    assert_eq!(fault.step, fault_step);
    assert!(!fault.detail.is_empty());
    assert_eq!(out.steps, fault_step + 1);
    assert_eq!(out.sensor_digest.len(), 64, "the digest is still computed");
    let mut events = Vec::new();
    log.drain(|e| events.push(e));
    assert!(
        events
            .iter()
            .any(|e| e.kind == LoopEventKind::PlantFault && e.step == fault_step),
        "{events:?}"
    );
}

#[test]
fn run_lockstep_stops_at_a_fault_from_a_scheduled_event() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(3000.0 * RAD_PER_S_PER_RPM);
    let events = vec![ScheduledEvent {
        step: 50,
        event: HUGE,
    }];
    let out = run_lockstep(
        &plant,
        &mut state,
        &mut ctl,
        &options(20_000, events),
        &mut |_, _| {},
    );
    let fault = out.plant_fault.expect("a plant fault");
    assert!(fault.step >= 50 && out.steps == fault.step + 1, "{fault:?}");
}

#[test]
fn a_healthy_run_has_no_plant_fault() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(3000.0 * RAD_PER_S_PER_RPM);
    let out = run_lockstep(
        &plant,
        &mut state,
        &mut ctl,
        &options(4000, Vec::new()),
        &mut |_, _| {},
    );
    assert_eq!((out.steps, out.plant_fault), (4000, None));
}
