//! A run resumed from a keyframe gives, from the keyframe's step on, every frame, command and
//! state bit of the run it was taken from — with plant faults (noise, delay ring, drift, stuck,
//! held force, bandwidth) and link faults (dropped, duplicated and frozen frames, dropped and
//! delayed commands) active, durations pending across the keyframe, the sensor noise on, a
//! speed ramp under way, a sine injection running, the rotor on its touchdown bearing, an
//! input delay of 2 and the in-process controller's filters mid-flight. The keyframe goes
//! through its JSON form on the way.

use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::fault::{ChannelName, Fault};
use rotorhil_plant::plant::{Command, Plant, PlantState};
use rotorhil_plant::rig::Rig;
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_rt::controller_bridge::internal_controller;
use rotorhil_rt::keyframe::{FreezeKeyframe, Keyframe, KeyframeBuf};
use rotorhil_rt::lockstep::{Event, InternalController, LockstepOptions, ScheduledEvent, Stepper};
use rotorhil_rt::wire::same_bits;

const STEPS: u64 = 8_000;
/// The keyframe's step.
const K: u64 = 4_000;
const SEED: u64 = 7;

fn at(step: u64, event: Event) -> ScheduledEvent {
    ScheduledEvent { step, event }
}

fn fault(step: u64, fault: Fault, duration_s: Option<f64>) -> ScheduledEvent {
    at(step, Event::Fault { fault, duration_s })
}

fn events() -> Vec<ScheduledEvent> {
    let ch = ChannelName::of;
    vec![
        at(
            100,
            Event::SetSpeed {
                speed_rpm: 3000.0,
                accel_rpm_per_s: 5000.0,
            },
        ),
        fault(
            500,
            Fault::SensorNoise {
                channel: ch("amb_x"),
                noise_rms_m: 2e-6,
            },
            None,
        ),
        fault(
            1000,
            Fault::SensorDelay {
                channel: ch("amb_y"),
                delay_steps: 5,
            },
            None,
        ),
        fault(
            1500,
            Fault::SensorDrift {
                channel: ch("disk_x"),
                drift_m_per_s: 1e-4,
            },
            None,
        ),
        fault(
            2000,
            Fault::ForceStep {
                station: 10,
                force_x_n: 4.0,
                force_y_n: -2.0,
            },
            Some(0.15),
        ),
        fault(2500, Fault::DropFrames { fraction: 0.1 }, Some(0.2)),
        fault(
            3000,
            Fault::AmplifierBandwidth {
                bandwidth_hz: 800.0,
            },
            None,
        ),
        fault(3500, Fault::CommandDelay { delay_steps: 3 }, Some(0.1)),
        fault(3700, Fault::DropCommands { fraction: 0.1 }, Some(0.1)),
        fault(3800, Fault::DuplicateFrames { fraction: 0.1 }, None),
        at(3850, Event::AmbEnabled { enabled: false }),
        fault(
            3900,
            Fault::SensorStuck {
                channel: ch("disk_y"),
            },
            Some(0.02),
        ),
        fault(3990, Fault::FreezeInput {}, Some(0.002)),
        // At the keyframe's own step: applied by the resumed run, not before the keyframe.
        at(
            K,
            Event::SetUnbalance {
                magnitude_kg_m: 3e-5,
                phase_deg: 30.0,
            },
        ),
        at(4600, Event::AmbEnabled { enabled: true }),
    ]
}

struct Setup {
    plant: Plant,
    options: LockstepOptions,
    spec: ControllerSpec,
}

fn setup() -> Setup {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let options = LockstepOptions {
        steps: STEPS,
        input_delay_steps: 2,
        events: events(),
        max_current_a: rig.max_control_current_a(),
        safe_action: None,
        answer_stride_steps: 1,
        manifest,
    };
    Setup {
        plant,
        options,
        spec: ControllerSpec::resolve("B").expect("controller B"),
    }
}

fn controller(s: &Setup) -> InternalController {
    internal_controller(
        &s.spec,
        &s.options.manifest,
        s.plant.step_s,
        s.options.max_current_a,
    )
    .expect("controller")
}

/// What a step gave: its frame, the command it applied (bits) and the state after it (bits).
struct StepBits {
    frame_ok: SensorFrame,
    command: Vec<u64>,
    injected: (usize, u64),
    x: Vec<u64>,
}

fn bits(frame: &SensorFrame, stepper: &Stepper<'_>, state: &PlantState) -> StepBits {
    let (c, inj): (Command, _) = (stepper.last_command().0, stepper.last_injection());
    StepBits {
        frame_ok: *frame,
        command: c.current_a.iter().map(|v| v.to_bits()).collect(),
        injected: (inj.0, inj.1.to_bits()),
        x: state.x.iter().map(|v| v.to_bits()).collect(),
    }
}

/// The run from step 0, its keyframe at `K` (taken both ways) and every step's bits from `K`
/// on.
fn from_zero(
    s: &Setup,
) -> (
    Keyframe,
    Vec<StepBits>,
    rotorhil_rt::lockstep::LockstepOutcome,
) {
    let mut ctl = controller(s);
    let mut state = s
        .plant
        .initial_state(1000.0 * rotorhil_plant::campbell::RAD_PER_S_PER_RPM);
    let mut stepper = Stepper::new(&s.plant, &s.options);
    stepper.set_link_seed(SEED);
    stepper.set_keyframe_every(1000);
    stepper
        .inject_sine_on(&state, 0, 0.05, 120.0)
        .expect("axis 0");
    let mut buf = KeyframeBuf::for_plant(&s.plant);
    let mut keyframe = None;
    let mut after = Vec::new();
    for _ in 0..STEPS {
        let frame = stepper.tick(&mut state, &mut ctl, &mut |_, _| {});
        if frame.step >= K {
            after.push(bits(&frame, &stepper, &state));
        }
        assert_eq!(
            stepper.keyframe_due(),
            state.step.is_multiple_of(1000),
            "step {}",
            state.step
        );
        if state.step == K {
            // The loop's way (copy into preallocated storage, convert later) and the direct
            // way give the same keyframe.
            stepper.keyframe_into(&state, &mut buf);
            let direct = stepper.keyframe(&state, &ctl);
            assert_eq!(buf.to_keyframe(), direct);
            keyframe = Some(direct);
        }
    }
    (
        keyframe.expect("a keyframe at K"),
        after,
        stepper.finish(&state),
    )
}

/// The run resumed from `kf` (with `ctl`'s state as it is), every step's bits.
fn resumed(
    s: &Setup,
    kf: &Keyframe,
    mut ctl: InternalController,
) -> (Vec<StepBits>, rotorhil_rt::lockstep::LockstepOutcome) {
    let (mut stepper, mut state) = Stepper::resume(&s.plant, &s.options, kf).expect("resumes");
    assert_eq!(state.step, K);
    let mut out = Vec::new();
    while state.step < STEPS {
        let frame = stepper.tick(&mut state, &mut ctl, &mut |_, _| {});
        out.push(bits(&frame, &stepper, &state));
    }
    (out, stepper.finish(&state))
}

fn first_difference(a: &[StepBits], b: &[StepBits]) -> Option<u64> {
    a.iter()
        .zip(b)
        .find(|(x, y)| {
            !same_bits(&x.frame_ok, &y.frame_ok)
                || x.command != y.command
                || x.injected != y.injected
                || x.x != y.x
        })
        .map(|(x, _)| x.frame_ok.step)
}

#[test]
fn a_run_resumed_from_a_keyframe_gives_every_later_bit_of_the_run_from_zero() {
    let s = setup();
    let (kf, want, whole) = from_zero(&s);

    // Everything the test is about is active at the keyframe.
    assert_eq!(kf.step, K);
    assert!(kf.plant.ramp.is_some(), "a ramp under way");
    assert!(kf.injection.is_some(), "an injection running");
    assert!(kf.plant.touchdown_contacts >= 1, "on the touchdown bearing");
    assert!(!kf.plant.amb_enabled);
    assert!(
        kf.plant.faults.active.len() >= 5,
        "{:?}",
        kf.plant.faults.active
    );
    assert!(kf.sink.link.drop_frames.is_some() && kf.sink.link.drop_commands.is_some());
    assert_eq!(kf.sink.link.extra_delay_steps, 3);
    assert!(matches!(kf.sink.link.freeze, FreezeKeyframe::On { .. }));
    assert!(kf.pending_clears.len() >= 4, "{:?}", kf.pending_clears);
    assert_eq!(kf.sink.delay, 2);
    assert!(kf.sink.answers.len() >= 5, "the delayed answers in flight");
    assert_eq!(kf.controller.as_ref().map(Vec::len), Some(2));
    assert!(whole.faults.dropped_frames > 0 && whole.faults.frozen_steps > 0);

    // Through JSON and back, exactly.
    let text = serde_json::to_string(&kf).expect("serialises");
    let back: Keyframe = serde_json::from_str(&text).expect("reads back");
    assert_eq!(back, kf);

    let mut ctl = controller(&s);
    ctl.restore(back.controller.as_deref().expect("in-process"))
        .expect("two axes");
    let (got, rest) = resumed(&s, &back, ctl);
    assert_eq!(got.len(), want.len());
    assert_eq!(first_difference(&want, &got), None);
    assert_eq!(rest.late_commands, whole.late_commands);
    assert_eq!(rest.rejected_commands, whole.rejected_commands);
    assert_eq!(rest.faults, whole.faults);
    assert_eq!(rest.touchdown_contacts, whole.touchdown_contacts);

    // The comparison can fail: resumed with the controller's filters at rest, the run differs
    // within the controller's delay.
    let (fresh, _) = resumed(&s, &back, controller(&s));
    let d = first_difference(&want, &fresh).expect("a fresh controller changes the run");
    assert!(d <= K + 50, "first difference at {d}");

    // And every part of the keyframe matters: without it (or with it off by a little), the
    // resumed run differs.
    type Change = fn(&mut Keyframe);
    let changes: [(&str, Change); 9] = [
        ("sensor noise position", |k| k.plant.noise_rng.word_pos += 2),
        ("fault noise position", |k| {
            k.plant.faults.noise_rng.word_pos += 2
        }),
        ("link fault position", |k| k.sink.link.rng.word_pos += 2),
        ("frozen frame", |k| k.sink.link.freeze = FreezeKeyframe::Off),
        ("answers in flight", |k| k.sink.answers.clear()),
        ("pending ends", |k| k.pending_clears.clear()),
        ("delay ring", |k| {
            for s in &mut k.plant.faults.history[1] {
                s.value_m += 1e-6;
            }
        }),
        ("injection", |k| k.injection = None),
        // (The bandwidth fault's lag is at rest while the AMB is off, as at the keyframe.)
        ("drift origin", |k| {
            for a in &mut k.plant.faults.active {
                if matches!(a.fault, Fault::SensorDrift { .. }) {
                    a.since_step -= 1;
                }
            }
        }),
    ];
    for (what, change) in changes {
        let mut k = back.clone();
        change(&mut k);
        let mut ctl = controller(&s);
        ctl.restore(k.controller.as_deref().expect("in-process"))
            .expect("two axes");
        let (got, _) = resumed(&s, &k, ctl);
        assert!(
            first_difference(&want, &got).is_some(),
            "{what}: the resumed run should differ"
        );
    }
}

#[test]
fn a_keyframe_that_does_not_fit_the_run_is_refused_naming_what() {
    let s = setup();
    let (kf, _, _) = from_zero(&s);
    let mut other = s.options.clone();
    other.input_delay_steps = 1;
    let e = Stepper::resume(&s.plant, &other, &kf)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("input delay 2"), "{e}");
    let mut short = kf.clone();
    short.plant.x.pop();
    let e = Stepper::resume(&s.plant, &s.options, &short)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("linear states"), "{e}");
    let mut seed = kf.clone();
    seed.plant.noise_rng.seed[0] ^= 1;
    let e = Stepper::resume(&s.plant, &s.options, &seed)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("noise_seed"), "{e}");
    let mut version = kf;
    version.version = 99;
    let e = Stepper::resume(&s.plant, &s.options, &version)
        .err()
        .expect("refused");
    assert!(e.to_string().contains("version 99"), "{e}");
}
