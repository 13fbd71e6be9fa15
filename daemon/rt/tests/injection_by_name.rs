//! Issue 12: a sine injection names its axis as the rig's manifest does. An event that reaches
//! the loop unresolved (a recording's event log keeps names only) is looked up by the loop
//! itself; one naming an axis the rig does not have is refused and counted, not applied to
//! axis 0 (the old `CurrentAxis` could only say x or y, and an unknown name fell back to x).

use rotorhil_plant::plant::{Command, Plant};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{ChannelName, CommandSource, Event, LockstepOptions, Stepper};

/// Answers every frame with no current, so the applied command is the injection alone.
struct Quiet;

impl CommandSource for Quiet {
    fn on_frame(&mut self, r: &rotorhil_protocol::v2::SensorFrame, sink: &mut CommandSink) {
        sink.submit(r.step, Command::default());
    }
    fn await_answer(&mut self, _step: u64, _sink: &mut CommandSink) {}
}

/// Runs 200 steps of `rig` with `axis` injected (1 A, 500 Hz) from step 0; the axis each
/// step's injection landed on, the refused-event count and the logged events.
fn inject(rig: &Rig, axis: &str) -> (Vec<usize>, u64, usize) {
    let plant = Plant::new(rig, false).expect("plant");
    let options = LockstepOptions {
        steps: 200,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(rig),
    };
    let mut state = plant.initial_state(0.0);
    let mut stepper = Stepper::new(&plant, &options);
    stepper.apply_now(
        &mut state,
        Event::InjectSine {
            axis: ChannelName::of(axis),
            amplitude_a: 1.0,
            frequency_hz: 500.0,
        },
    );
    let mut on = Vec::new();
    for _ in 0..200 {
        stepper.tick(&mut state, &mut Quiet, &mut |_, _| {});
        let (command, (a, w)) = stepper.last_command();
        if w != 0.0 {
            on.push(a);
            // Nothing else on the command: the injection is on its own axis only.
            assert!(command.current_a.iter().all(|&c| c == 0.0));
        }
    }
    let refused = stepper.fault_counters().refused;
    let logged = stepper.finish(&state).applied_events.len();
    (on, refused, logged)
}

#[test]
fn an_unresolved_axis_name_is_looked_up_by_the_loop_and_an_unknown_one_is_refused() {
    let two = Rig::builtin_two_amb().expect("two-AMB rig");
    let (on, refused, logged) = inject(&two, "amb2_y");
    assert!(on.len() > 150, "{} steps injected", on.len());
    assert!(on.iter().all(|&a| a == 3), "amb2_y is axis 3: {on:?}");
    assert_eq!((refused, logged), (0, 1));

    // `x` is ambiguous with two AMBs, `disk_x` is a sensor: neither is applied anywhere.
    for bad in ["x", "disk_x", "amb9_x"] {
        let (on, refused, logged) = inject(&two, bad);
        assert!(on.is_empty(), "{bad}: injected on {on:?}");
        assert_eq!((refused, logged), (1, 0), "{bad}");
    }

    let rk4 = Rig::builtin().expect("built-in rig");
    for (name, axis) in [("x", 0), ("y", 1), ("amb_y", 1)] {
        let (on, refused, _) = inject(&rk4, name);
        assert!(!on.is_empty() && on.iter().all(|&a| a == axis), "{name}");
        assert_eq!(refused, 0);
    }
}
