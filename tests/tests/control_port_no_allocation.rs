//! The loop's side of the control API allocates nothing: offering a snapshot when the server
//! has not taken the last one (the eviction that keeps `stats` newest, issue 9 item 15) is a
//! `try_send`, a `try_recv` and a `try_send` on a one-slot channel. A counting global
//! allocator, counting the calling thread only (the server's threads may allocate).
#![allow(unsafe_code)] // A global allocator is unsafe by nature; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use rotorhil_rt::control::{ControlServer, Limits, Snapshot};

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

#[test]
fn publishing_snapshots_that_nobody_takes_does_not_allocate() {
    let dir = std::env::temp_dir().join(format!("rotorhil-port-alloc-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let limits = Limits {
        max_speed_rpm: 15000.0,
        max_accel_rpm_per_s: 150_000.0,
        max_unbalance_kg_m: 1.18e-4,
        max_injection_hz: 10_000.0,
    };
    let (server, port) = ControlServer::start(
        &dir.join("ctl.sock"),
        limits,
        &rotorhil_protocol::v2::Manifest::default(),
    )
    .expect("starts");
    let before = ALLOCATIONS.with(Cell::get);
    for step in 0..100_000 {
        port.publish(Snapshot {
            frame: rotorhil_protocol::v2::SensorFrame {
                step,
                ..Default::default()
            },
            ..Snapshot::default()
        });
    }
    let after = ALLOCATIONS.with(Cell::get);
    assert_eq!(after - before, 0, "allocations while publishing");
    drop(server);
    std::fs::remove_dir_all(dir).ok();
}
