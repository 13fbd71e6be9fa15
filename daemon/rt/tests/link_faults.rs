//! Link faults in the loop: each applied at its step, visible in the commands the plant gets
//! and in what the controller sees, ended by its duration (logged as a `clear_fault` at that
//! step), counted, and reproducible from the seed.

use rotorhil_plant::fault::{Fault, FaultKind, FaultTarget};
use rotorhil_plant::plant::{Command, Plant};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{CommandSource, Event, LockstepOptions, ScheduledEvent, Stepper};

/// Answers frame `k` with `(k + 1) µA` on x, so the command a step applies names the step it
/// answered; remembers every frame it saw and every wait it was asked for.
#[derive(Default)]
struct Echo {
    seen: Vec<(u64, f64)>,
    awaited: Vec<u64>,
}

fn answer(k: u64) -> Command {
    Command::xy((k + 1) as f64 * 1e-6, 0.0)
}

impl CommandSource for Echo {
    fn on_frame(&mut self, r: &rotorhil_protocol::v2::SensorFrame, sink: &mut CommandSink) {
        self.seen.push((r.step, r.sensor_m[0]));
        sink.submit(r.step, answer(r.step));
    }
    fn await_answer(&mut self, step: u64, _sink: &mut CommandSink) {
        self.awaited.push(step);
    }
}

struct Run {
    /// Per step: the step whose answer the plant got (None: no answer yet).
    answered: Vec<Option<u64>>,
    echo: Echo,
    outcome: rotorhil_rt::lockstep::LockstepOutcome,
}

fn fault(at: u64, fault: Fault, duration_s: Option<f64>) -> ScheduledEvent {
    ScheduledEvent {
        step: at,
        event: Event::Fault { fault, duration_s },
    }
}

fn run(steps: u64, delay: usize, events: Vec<ScheduledEvent>, seed: u64) -> Run {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let options = LockstepOptions {
        steps,
        input_delay_steps: delay,
        events,
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let mut state = plant.initial_state(0.0);
    let mut stepper = Stepper::new(&plant, &options);
    stepper.set_link_seed(seed);
    let mut echo = Echo::default();
    let mut answered = Vec::new();
    for _ in 0..steps {
        stepper.tick(&mut state, &mut echo, &mut |_, _| {});
        let x = stepper.last_command().0.current_a[0];
        answered.push((x != 0.0).then(|| (x * 1e6).round() as u64 - 1));
    }
    Run {
        answered,
        echo,
        outcome: stepper.finish(&state),
    }
}

const STEP_S: f64 = 50e-6;

#[test]
fn dropped_frames_are_not_seen_not_waited_for_and_the_command_is_held() {
    // Every frame from step 100 for 50 steps (2.5 ms) is dropped; d = 1.
    let r = run(
        300,
        1,
        vec![fault(
            100,
            Fault::DropFrames { fraction: 1.0 },
            Some(50.0 * STEP_S),
        )],
        7,
    );
    let seen: Vec<u64> = r.echo.seen.iter().map(|s| s.0).collect();
    assert!(seen.iter().all(|k| !(100..150).contains(k)), "{seen:?}");
    assert_eq!(seen.len(), 250);
    assert!(r.echo.awaited.is_empty(), "no wait for a dropped frame");
    // Step 100 applies the answer to 99 (fresh), steps 101..=150 hold it, 151 the answer to 150.
    assert_eq!(r.answered[100], Some(99));
    assert!(r.answered[101..=150].iter().all(|a| *a == Some(99)));
    assert_eq!(r.answered[151], Some(150));
    assert_eq!(r.outcome.late_commands, 0, "nothing was expected");
    assert_eq!(r.outcome.faults.dropped_frames, 50);
    assert_eq!((r.outcome.faults.applied, r.outcome.faults.cleared), (1, 1));
    let ends: Vec<_> = r
        .outcome
        .applied_events
        .iter()
        .map(|e| {
            (
                e.step,
                serde_json::to_value(e.event).expect("json")["event"].clone(),
            )
        })
        .collect();
    assert_eq!(
        ends,
        [
            (100, serde_json::json!("fault")),
            (150, serde_json::json!("clear_fault"))
        ]
    );
}

#[test]
fn a_fraction_of_frames_is_dropped_reproducibly_from_the_seed() {
    let events = || vec![fault(0, Fault::DropFrames { fraction: 0.3 }, None)];
    let a = run(2000, 1, events(), 11);
    let b = run(2000, 1, events(), 11);
    let c = run(2000, 1, events(), 12);
    let n = a.outcome.faults.dropped_frames;
    assert!((450..750).contains(&n), "{n} of 2000 at 0.3");
    assert_eq!(
        a.answered, b.answered,
        "the same seed drops the same frames"
    );
    assert_eq!(a.outcome.sensor_digest, b.outcome.sensor_digest);
    assert_ne!(a.answered, c.answered, "another seed drops others");
    assert_eq!(n as usize, 2000 - a.echo.seen.len());
    assert_eq!(a.outcome.late_commands, 0);
}

#[test]
fn dropped_commands_are_held_counted_and_not_late() {
    let target = FaultTarget {
        fault: FaultKind::DropCommands,
        channel: None,
        axis: None,
    };
    let r = run(
        300,
        2,
        vec![
            fault(100, Fault::DropCommands { fraction: 1.0 }, None),
            ScheduledEvent {
                step: 120,
                event: Event::ClearFault { target },
            },
        ],
        3,
    );
    assert_eq!(r.echo.seen.len(), 300, "the controller saw every frame");
    // Answers to 100..120 are discarded: steps 102..=121 hold the answer to 99.
    assert_eq!(r.answered[101], Some(99));
    assert!(r.answered[102..=121].iter().all(|a| *a == Some(99)));
    assert_eq!(r.answered[122], Some(120));
    assert_eq!(r.outcome.faults.dropped_commands, 20);
    assert_eq!(r.outcome.late_commands, 0);
    assert_eq!(r.outcome.rejected_commands.total(), 0);
    assert!(r.echo.awaited.is_empty());
}

#[test]
fn an_extra_command_delay_applies_older_answers_until_cleared() {
    let r = run(
        300,
        1,
        vec![fault(
            100,
            Fault::CommandDelay { delay_steps: 5 },
            Some(100.0 * STEP_S),
        )],
        0,
    );
    assert_eq!(r.answered[99], Some(98));
    for k in 100..200 {
        assert_eq!(r.answered[k], Some(k as u64 - 6), "step {k}: d + N = 6");
    }
    assert_eq!(r.answered[200], Some(199), "back to d = 1 at the clear");
    assert_eq!(r.outcome.late_commands, 0);
    assert_eq!(r.outcome.rejected_commands.total(), 0);
}

#[test]
fn a_command_delay_beyond_the_sinks_history_is_refused_and_counted() {
    let r = run(
        100,
        40,
        vec![fault(50, Fault::CommandDelay { delay_steps: 32 }, None)],
        0,
    );
    assert_eq!(r.outcome.faults.refused, 1);
    assert_eq!(r.outcome.faults.applied, 0);
    assert!(
        r.outcome.applied_events.is_empty(),
        "a refused fault is not logged"
    );
    assert_eq!(r.answered[99], Some(59), "d stays 40");
    // d + N = 64 is the most the sink keeps, and works.
    let r = run(
        200,
        40,
        vec![fault(50, Fault::CommandDelay { delay_steps: 24 }, None)],
        0,
    );
    assert_eq!(r.outcome.faults.refused, 0);
    assert_eq!(r.answered[199], Some(199 - 64));
    assert_eq!(r.outcome.late_commands, 0);
}

#[test]
fn duplicated_frames_reach_the_controller_twice_and_the_second_answer_is_a_duplicate() {
    let r = run(
        200,
        1,
        vec![fault(
            50,
            Fault::DuplicateFrames { fraction: 1.0 },
            Some(10.0 * STEP_S),
        )],
        0,
    );
    let seen: Vec<u64> = r.echo.seen.iter().map(|s| s.0).collect();
    assert_eq!(seen.len(), 210);
    assert_eq!(seen.iter().filter(|k| **k == 55).count(), 2);
    assert_eq!(seen.iter().filter(|k| **k == 60).count(), 1);
    assert_eq!(r.outcome.faults.duplicated_frames, 10);
    assert_eq!(r.outcome.rejected_commands.duplicate_step, 10);
    assert_eq!(r.answered[56], Some(55), "the first answer wins");
}

#[test]
fn a_frozen_input_keeps_the_faults_frame_with_the_current_step() {
    // The rig's sensors are noisy, so consecutive true frames differ.
    let r = run(
        200,
        1,
        vec![fault(80, Fault::FreezeInput {}, Some(20.0 * STEP_S))],
        0,
    );
    let at = |k: u64| r.echo.seen.iter().find(|s| s.0 == k).expect("seen").1;
    assert_ne!(at(78), at(79));
    for k in 81..100 {
        assert_eq!(at(k), at(80), "step {k}");
    }
    assert_ne!(at(100), at(80), "thawed at the clear");
    assert_eq!(r.outcome.faults.frozen_steps, 20);
    assert_eq!(r.echo.seen.len(), 200);
}

#[test]
fn a_second_fault_of_a_kind_replaces_the_first_and_its_end() {
    let r = run(
        300,
        1,
        vec![
            fault(
                100,
                Fault::DropFrames { fraction: 1.0 },
                Some(10.0 * STEP_S),
            ),
            fault(
                105,
                Fault::DropFrames { fraction: 1.0 },
                Some(50.0 * STEP_S),
            ),
        ],
        0,
    );
    assert_eq!(
        r.outcome.faults.dropped_frames, 55,
        "100..155, not ended at 110"
    );
    let clears: Vec<u64> = r
        .outcome
        .applied_events
        .iter()
        .filter(|e| matches!(e.event, Event::ClearFault { .. }))
        .map(|e| e.step)
        .collect();
    assert_eq!(clears, [155]);
}

#[test]
fn a_lost_link_reaches_the_safe_action() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let options = LockstepOptions {
        steps: 100,
        input_delay_steps: 1,
        events: vec![fault(10, Fault::DropFrames { fraction: 1.0 }, None)],
        max_current_a: 2.5,
        safe_action: Some((20, Command::default())),
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let mut state = plant.initial_state(0.0);
    let mut stepper = Stepper::new(&plant, &options);
    let mut echo = Echo::default();
    for _ in 0..100 {
        stepper.tick(&mut state, &mut echo, &mut |_, _| {});
    }
    let out = stepper.finish(&state);
    // Steps 11..=30 hold (20 missing), 31..=99 apply the safe action.
    assert_eq!(out.safe_action_steps, 69);
    assert_eq!(out.late_commands, 0);
}
