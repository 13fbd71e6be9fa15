//! The step loop stays allocation-free with the loop log active: a counting global allocator,
//! read around 4000 steps of a Stepper whose controller pauses (so peer-lost/back, safe-action
//! and touchdown events are pushed into the ring) and whose plant finally faults.
#![allow(unsafe_code)] // A global allocator is unsafe by nature; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::{Command, Plant};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{CommandSource, Event, InternalController, LockstepOptions, Stepper};
use rotorhil_rt::loop_log::LoopLog;
use rotorhil_tests::internal_controller;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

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
    let before = ALLOCATIONS.with(Cell::get);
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
    let allocations = ALLOCATIONS.with(Cell::get) - before;
    assert!(stepper.plant_fault_step().is_some());
    let mut events = 0;
    log.drain(|_| events += 1);
    assert!(events >= 6, "only {events} events were pushed");
    assert_eq!(allocations, 0, "{allocations} allocations in the loop");
}
