//! The loop's side of the control API allocates nothing: offering a snapshot when the server
//! has not taken the last one (the eviction that keeps `stats` newest, issue 9 item 15) is a
//! `try_send`, a `try_recv` and a `try_send` on a one-slot channel. A counting global
//! allocator, counting the calling thread only (the server's threads may allocate).

use rotorhil_tests::counting_alloc::{allocations, Counting};

use rotorhil_rt::control::{ControlServer, Limits, Snapshot};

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
    let before = allocations();
    for step in 0..100_000 {
        port.publish(Snapshot {
            frame: rotorhil_protocol::v2::SensorFrame {
                step,
                ..Default::default()
            },
            ..Snapshot::default()
        });
    }
    let after = allocations();
    assert_eq!(after - before, 0, "allocations while publishing");
    drop(server);
    std::fs::remove_dir_all(dir).ok();
}
