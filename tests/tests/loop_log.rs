//! The loop log: a controller that answers the first 500 steps, goes silent for 1000 and comes
//! back must show up as "peer lost", "safe action engaged", "peer back" and "safe action
//! released" at the right steps, with the counts, drained from the ring after the run.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::{Command, Plant};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{CommandSource, InternalController, LockstepOptions, Stepper};
use rotorhil_rt::loop_log::{LoopEvent, LoopEventKind, LoopLog};
use rotorhil_tests::internal_controller;

/// Answers only outside `silent` (a controller that pauses and comes back).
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
fn a_pausing_controller_gives_lost_safe_back_released_events() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut source = Intermittent {
        inner: internal_controller(&rig, &plant, "B"),
        silent: 500..1500,
    };
    let options = LockstepOptions {
        steps: 3000,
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
    for _ in 0..options.steps {
        stepper.tick(&mut state, &mut source, &mut |_, _| {});
    }
    let mut events = Vec::new();
    log.drain(|e| events.push(e));
    println!("{events:#?}");
    let at = |step, kind| LoopEvent { step, kind };
    // Step k applies the answer to k − 1: the first missing answer (to 500) is step 501's.
    for expected in [
        at(501, LoopEventKind::PeerLost),
        at(701, LoopEventKind::SafeActionEngaged),
        at(1501, LoopEventKind::PeerBack { late_steps: 1000 }),
        at(1501, LoopEventKind::SafeActionReleased { steps: 800 }),
    ] {
        assert!(events.contains(&expected), "{expected:?} not in {events:?}");
    }
    // 50 ms without fresh answers (held, then zero current) drops the rotor onto the bearing.
    assert!(
        events.iter().any(
            |e| matches!(e.kind, LoopEventKind::TouchdownContact { contacts: 1 })
                && (501..1600).contains(&e.step)
        ),
        "{events:?}"
    );
    assert_eq!(log.dropped(), 0);
    let lost = events
        .iter()
        .filter(|e| e.kind == LoopEventKind::PeerLost)
        .count();
    assert_eq!(lost, 1, "one transition, not one event per late step");
}

#[test]
fn a_controller_that_misses_now_and_then_is_one_logged_episode() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    // Misses one step in every 300 from step 300 to 5999, then answers every step.
    let mut source = Sparse {
        inner: internal_controller(&rig, &plant, "B"),
    };
    let options = LockstepOptions {
        steps: 9000,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let mut state = plant.initial_state(1000.0 * RAD_PER_S_PER_RPM);
    let mut stepper = Stepper::new(&plant, &options);
    let log = LoopLog::new(256);
    stepper.set_loop_log(log.clone());
    for _ in 0..options.steps {
        stepper.tick(&mut state, &mut source, &mut |_, _| {});
    }
    let mut events = Vec::new();
    log.drain(|e| events.push(e));
    let peer: Vec<_> = events
        .iter()
        .filter(|e| {
            matches!(
                e.kind,
                LoopEventKind::PeerLost | LoopEventKind::PeerBack { .. }
            )
        })
        .collect();
    // 19 late steps (300, 600, …, 5700), one lost/back pair: back from the first step after
    // the last miss, once 1000 answers in a row came.
    assert_eq!(
        peer,
        [
            &LoopEvent {
                step: 301,
                kind: LoopEventKind::PeerLost
            },
            &LoopEvent {
                step: 5702,
                kind: LoopEventKind::PeerBack { late_steps: 19 }
            },
        ],
        "{events:?}"
    );
}

/// Answers every step except each 300th from 300 to 5999.
struct Sparse {
    inner: InternalController,
}

impl CommandSource for Sparse {
    fn on_frame(&mut self, r: &rotorhil_protocol::v2::SensorFrame, sink: &mut CommandSink) {
        let c = self.inner.command(r);
        if !((300..6000).contains(&r.step) && r.step.is_multiple_of(300)) {
            sink.submit(r.step, c);
        }
    }
}
