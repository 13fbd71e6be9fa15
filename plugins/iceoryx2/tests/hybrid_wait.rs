//! The hybrid wait over real iceoryx2 shared memory (two threads of this process): a
//! controller that stalls far longer than the spin budget still gets its answer applied, the
//! daemon's wait blocks on the event once its budget is spent (it does not burn a core for the
//! stall), and an answer within the budget never blocks.

use std::time::{Duration, Instant};

use rotorhil_iceoryx2::{ControllerClient, DaemonTransport, Endpoint, WaitMode};
use rotorhil_protocol::{v2, STATUS_AMB_ENABLED};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::CommandSource;

/// CPU time of the calling thread (ns), from the scheduler's own count.
fn thread_cpu_ns() -> u64 {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").expect("schedstat");
    s.split_whitespace()
        .next()
        .and_then(|v| v.parse().ok())
        .expect("sum_exec_runtime")
}

/// A frame of the built-in rig's manifest (a client checks its id and counts).
fn readings(step: u64) -> v2::SensorFrame {
    let m = manifest();
    v2::SensorFrame {
        step,
        sim_time_ns: step * 50_000,
        status: STATUS_AMB_ENABLED,
        sensor_count: m.sensor_count,
        axis_count: m.axis_count,
        manifest_id: m.id,
        ..v2::SensorFrame::default()
    }
}

/// Publishes `step` and waits for its answer as the lockstep loop does.
fn step(daemon: &mut DaemonTransport, sink: &mut CommandSink, step: u64) {
    sink.published(step);
    daemon.on_frame(&readings(step), sink);
    if !sink.has_answer(step) {
        daemon.await_answer(step, sink);
    }
}

#[test]
fn a_controller_stalling_past_the_spin_budget_is_waited_for_blocking_and_answers() {
    const STALL: Duration = Duration::from_secs(2);
    let endpoint = Endpoint {
        rig: "rk4".into(),
        prefix: format!("rhhybrid{}", std::process::id()),
    };
    let mut daemon = DaemonTransport::open(
        &endpoint,
        &manifest(),
        WaitMode::Hybrid { spin_ns: 50_000 },
        Duration::from_secs(30),
    )
    .expect("daemon end");
    daemon.set_lockstep(true);
    let ep = endpoint.clone();
    let controller = std::thread::spawn(move || {
        let mut c = ControllerClient::open(&ep, "stalling", WaitMode::Block).expect("client");
        for k in 0..3u64 {
            let f = loop {
                let f = c
                    .next_frame(Duration::from_secs(30))
                    .expect("receive")
                    .expect("a frame");
                // Re-offered frames of a step answered already.
                if f.step == k {
                    break f;
                }
            };
            if k == 1 {
                std::thread::sleep(STALL);
            }
            c.send(f.step, &[0.1, -0.1]).expect("send");
        }
    });
    assert!(daemon.wait_for_controller(Duration::from_secs(20)));
    let mut sink = CommandSink::new(0, 2.5);
    step(&mut daemon, &mut sink, 0);
    assert!(sink.has_answer(0));
    let blocked_before = daemon.counters.waits_blocked;

    let (cpu0, t0) = (thread_cpu_ns(), Instant::now());
    step(&mut daemon, &mut sink, 1);
    let (cpu_ns, wall) = (thread_cpu_ns() - cpu0, t0.elapsed());
    assert!(sink.has_answer(1), "the late answer was taken");
    assert!(wall >= STALL, "the controller really stalled: {wall:?}");
    assert_eq!(
        daemon.counters.waits_blocked,
        blocked_before + 1,
        "one wait, which went from spinning to blocking once"
    );
    assert_eq!(daemon.counters.wait_timeouts, 0);
    // Generous: a spinning wait would use ~100 % of the stall; the blocking one wakes once a ms.
    let share = cpu_ns as f64 / wall.as_nanos() as f64;
    assert!(
        share < 0.5,
        "the daemon's wait used {:.0} % of a core over a {wall:?} stall",
        share * 100.0
    );

    step(&mut daemon, &mut sink, 2);
    assert!(sink.has_answer(2));
    controller.join().expect("controller thread");
}

#[test]
fn a_spinning_wait_never_blocks_and_a_blocking_one_always_does() {
    for (mode, tag) in [(WaitMode::Spin, "s"), (WaitMode::Block, "b")] {
        let endpoint = Endpoint {
            rig: "rk4".into(),
            prefix: format!("rhwait{}{tag}", std::process::id()),
        };
        let mut daemon =
            DaemonTransport::open(&endpoint, &manifest(), mode, Duration::from_secs(30))
                .expect("daemon end");
        daemon.set_lockstep(true);
        let ep = endpoint.clone();
        let controller = std::thread::spawn(move || {
            let mut c = ControllerClient::open(&ep, "late", mode).expect("client");
            for k in 0..20u64 {
                let f = loop {
                    let f = c
                        .next_frame(Duration::from_secs(30))
                        .expect("receive")
                        .expect("a frame");
                    if f.step == k {
                        break f;
                    }
                };
                // Late enough that every wait outlasts any spin budget it could have had.
                std::thread::sleep(Duration::from_millis(2));
                c.send(f.step, &[0.0, 0.0]).expect("send");
            }
        });
        assert!(daemon.wait_for_controller(Duration::from_secs(20)));
        let mut sink = CommandSink::new(0, 2.5);
        for k in 0..20 {
            step(&mut daemon, &mut sink, k);
            assert!(sink.has_answer(k), "{mode}: step {k}");
        }
        let want = if mode == WaitMode::Spin { 0 } else { 20 };
        assert_eq!(daemon.counters.waits_blocked, want, "{mode}");
        controller.join().expect("controller thread");
    }
}

/// The built-in rig's manifest, as the daemon publishes it.
fn manifest() -> rotorhil_iceoryx2::Manifest {
    rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin().expect("rig"))
}
