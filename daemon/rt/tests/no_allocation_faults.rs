//! The step loop allocates nothing with faults active: every link fault (fractions drawn every
//! frame), plant faults, and durations whose ends the loop schedules and logs itself, all inside
//! the counted window of a lockstep run with the internal controller.
#![allow(unsafe_code)] // A global allocator is unsafe by nature; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::fault::{ChannelName, Fault, FaultTarget};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::controller_bridge::reference_controller;
use rotorhil_rt::lockstep::{
    run_lockstep, Event, InternalController, LockstepOptions, ScheduledEvent,
};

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

fn at(step: u64, fault: Fault, duration_s: Option<f64>) -> ScheduledEvent {
    ScheduledEvent {
        step,
        event: Event::Fault { fault, duration_s },
    }
}

#[test]
fn the_step_loop_does_not_allocate_with_faults_active() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let spec = ControllerSpec::resolve("B").expect("B");
    let mut ctl = InternalController::new(
        reference_controller(&spec, plant.step_s, 2.5).expect("B"),
        &rotorhil_plant::manifest::manifest(&rig),
    )
    .expect("the RK-4 manifest has both axes");
    let mut state = plant.initial_state(0.0);
    let mut events = vec![
        at(1000, Fault::DropFrames { fraction: 0.2 }, Some(0.5)),
        at(2000, Fault::DropCommands { fraction: 0.2 }, Some(0.5)),
        at(3000, Fault::DuplicateFrames { fraction: 0.2 }, Some(0.5)),
        at(4000, Fault::CommandDelay { delay_steps: 4 }, Some(0.5)),
        at(5000, Fault::FreezeInput {}, Some(0.01)),
        at(
            6000,
            Fault::SensorNoise {
                channel: ChannelName::of("amb_x"),
                noise_rms_m: 1e-6,
            },
            Some(0.2),
        ),
        at(7000, Fault::CurrentLimit { limit_a: 2.0 }, None),
        at(
            8000,
            Fault::ForceImpulse {
                station: 10,
                impulse_x_n_s: 1e-3,
                impulse_y_n_s: 0.0,
            },
            None,
        ),
    ];
    // Faults replacing themselves again and again: their ends are rescheduled each time.
    for k in 0..200u64 {
        events.push(at(
            9000 + 100 * k,
            Fault::SensorOffset {
                channel: ChannelName::of("disk_x"),
                offset_m: 1e-7 * k as f64,
            },
            Some(0.004),
        ));
    }
    events.push(ScheduledEvent {
        step: 35_000,
        event: Event::ClearFault {
            target: FaultTarget::ALL,
        },
    });
    let options = LockstepOptions {
        steps: 40_001,
        input_delay_steps: 1,
        events,
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let (mut first, mut last) = (None, 0);
    let out = run_lockstep(&plant, &mut state, &mut ctl, &options, &mut |r, _| {
        let n = ALLOCATIONS.with(Cell::get);
        if r.step == 0 {
            first = Some(n);
        }
        last = n;
    });
    let first = first.expect("a first frame");
    assert!(out.plant_fault.is_none(), "{:?}", out.plant_fault);
    let f = out.faults;
    assert!(f.dropped_frames > 0 && f.dropped_commands > 0 && f.duplicated_frames > 0);
    assert_eq!(f.frozen_steps, 200);
    assert_eq!(f.applied, 208);
    assert!(f.cleared >= 200, "{f:?}");
    assert_eq!(
        last - first,
        0,
        "{} allocations in 40 000 steps",
        last - first
    );
}
