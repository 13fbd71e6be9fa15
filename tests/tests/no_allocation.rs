//! The step loop allocates nothing: a counting global allocator, read between the first and
//! the last frame of a 100 000-step lockstep run with the internal controller (the run's own
//! set-up before the first frame is not part of the loop).
#![allow(unsafe_code)] // A global allocator is unsafe by nature; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicU64, Ordering};

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::Plant;
use rotorhil_rt::lockstep::{run_lockstep, Event, LockstepOptions, ScheduledEvent};
use rotorhil_tests::internal_controller;

struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn the_step_loop_does_not_allocate_over_100_000_steps() {
    // The default rig (noise, ADC, gravity, unbalance), a speed ramp and an AMB drop and
    // re-lift inside the window, so the touchdown sub-steps and the ramp path run too.
    let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(1000.0 * RAD_PER_S_PER_RPM);
    let events = vec![
        ScheduledEvent {
            step: 10_000,
            event: Event::SetSpeed {
                speed_rpm: 2500.0,
                accel_rpm_per_s: 1000.0,
            },
        },
        ScheduledEvent {
            step: 40_000,
            event: Event::AmbEnabled { enabled: false },
        },
        ScheduledEvent {
            step: 50_000,
            event: Event::AmbEnabled { enabled: true },
        },
    ];
    let options = LockstepOptions {
        steps: 100_001,
        input_delay_steps: 1,
        events,
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
    };
    let (mut first, mut last) = (None, 0);
    let out = run_lockstep(&plant, &mut state, &mut ctl, &options, &mut |r, _| {
        let n = ALLOCATIONS.load(Ordering::Relaxed);
        if r.step == 0 {
            first = Some(n);
        }
        last = n;
    });
    let first = first.expect("a first frame");
    assert!(
        out.touchdown_contacts >= 1,
        "the drop should have reached the touchdown bearing"
    );
    assert_eq!(
        last - first,
        0,
        "{} allocations in 100 000 steps",
        last - first
    );
}
