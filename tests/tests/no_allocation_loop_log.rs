//! The step loop stays allocation-free with the loop log active: a counting global allocator,
//! read around 4000 steps of a Stepper whose controller pauses (so peer-lost/back, safe-action
//! and touchdown events are pushed into the ring) and whose plant finally faults.

use rotorhil_tests::counting_alloc::{allocations, Counting};

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::{Command, Plant};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{CommandSource, Event, InternalController, LockstepOptions, Stepper};
use rotorhil_rt::loop_log::LoopLog;
use rotorhil_tests::internal_controller;

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Answers only outside `silent`.
struct Intermittent {
    inner: InternalController,
    silent: std::ops::Range<u64>,
}

impl CommandSource for Intermittent {
    fn on_frame(&mut self, r: &rotorhil_protocol::v2::SensorFrame, sink: &mut CommandSink) {
        let c = self.inner.command(r);
        if !self.silent.contains(&r.step) {
            sink.submit(r.step, c);
        }
    }
}

#[test]
fn the_loop_log_pushes_without_allocating() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut source = Intermittent {
        inner: internal_controller(&rig, &plant, "B"),
        silent: 500..1500,
    };
    let options = LockstepOptions {
        steps: 4000,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: 2.5,
        safe_action: Some((200, Command::default())),
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let mut state = plant.initial_state(1000.0 * RAD_PER_S_PER_RPM);
    let mut stepper = Stepper::new(&plant, &options);
    let log = LoopLog::new(256);
    stepper.set_loop_log(log.clone());
    stepper.tick(&mut state, &mut source, &mut |_, _| {});
    let before = allocations();
    for k in 1..options.steps {
        if k == 3000 {
            stepper.apply_now(
                &mut state,
                Event::SetUnbalance {
                    magnitude_kg_m: 1e308,
                    phase_deg: 0.0,
                },
            );
        }
        stepper.tick(&mut state, &mut source, &mut |_, _| {});
        stepper.deadline(k, k % 700 == 0);
        if stepper.plant_fault_step().is_some() {
            break;
        }
    }
    stepper.end_of_run(options.steps);
    let allocations = allocations() - before;
    assert!(stepper.plant_fault_step().is_some());
    let mut events = 0;
    log.drain(|_| events += 1);
    assert!(events >= 6, "only {events} events were pushed");
    assert_eq!(allocations, 0, "{allocations} allocations in the loop");
}
