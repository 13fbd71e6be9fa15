//! Keyframes cost the loop no allocation: a 50 000-step lockstep run recorded through the
//! recorder's port as the daemon drives it (`StepObserver::stepped` after each tick), with a
//! keyframe at every 100th step (the shortest interval, 500 keyframes), plant and link faults
//! active (a frozen frame, a delay ring, the fault noise), an injection and a speed ramp. A
//! counting global allocator reads the loop thread's allocations between the first and the
//! last step; the writer thread encodes the keyframes (and allocates) on its own.

use rotorhil_tests::counting_alloc::{allocations, Counting};

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::fault::{ChannelName, Fault};
use rotorhil_plant::plant::Plant;
use rotorhil_rt::keyframe::KeyframeBuf;
use rotorhil_rt::lockstep::{Event, LockstepOptions, ScheduledEvent, Stepper};
use rotorhil_rt::realtime::StepObserver;
use rotorhil_tests::internal_controller;

#[global_allocator]
static GLOBAL: Counting = Counting;

const STEPS: u64 = 50_000;
const EVERY: u64 = 100;

fn fault(step: u64, fault: Fault, duration_s: Option<f64>) -> ScheduledEvent {
    ScheduledEvent {
        step,
        event: Event::Fault { fault, duration_s },
    }
}

#[test]
fn taking_and_recording_keyframes_does_not_allocate_on_the_loop() {
    let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(1000.0 * RAD_PER_S_PER_RPM);
    let events = vec![
        ScheduledEvent {
            step: 1_000,
            event: Event::SetSpeed {
                speed_rpm: 2500.0,
                accel_rpm_per_s: 1000.0,
            },
        },
        fault(
            2_000,
            Fault::SensorDelay {
                channel: ChannelName::of("amb_y"),
                delay_steps: 4,
            },
            None,
        ),
        fault(
            3_000,
            Fault::SensorNoise {
                channel: ChannelName::of("amb_x"),
                noise_rms_m: 1e-6,
            },
            Some(1.0),
        ),
        fault(5_000, Fault::DropFrames { fraction: 0.05 }, None),
        fault(10_000, Fault::FreezeInput {}, Some(0.5)),
    ];
    let file = std::env::temp_dir().join(format!(
        "rotorhil-noalloc-keyframes-{}.mcap",
        std::process::id()
    ));
    let info = rotorhil_record::RunInfo {
        format: rotorhil_record::FORMAT.to_owned(),
        rig_source: rig.source.clone(),
        rig_fingerprint: rotorhil_record::rig_fingerprint(&rig),
        plant: plant.description.clone(),
        step_ns: rig.spec.rig.time_step_ns,
        speed_rpm: 1000.0,
        input_delay_steps: 1,
        controller: "internal:B".to_owned(),
        mode: "lockstep".to_owned(),
        state_count: plant.state_count(),
        manifest: rotorhil_rt::manifest_json::ManifestJson::of(&manifest),
        message_encoding: rotorhil_record::Encoding::Protobuf,
        state_every_steps: 2000,
        keyframe_every_steps: EVERY,
    };
    let template = KeyframeBuf::for_plant(&plant);
    let (mut port, recorder) =
        rotorhil_record::start_with_keyframes(&file, &info, Some(&template)).expect("recording");
    port.set_blocking(true);
    let options = LockstepOptions {
        steps: STEPS,
        input_delay_steps: 1,
        events,
        max_current_a: rig.max_control_current_a(),
        safe_action: None,
        answer_stride_steps: 1,
        manifest,
    };
    let mut stepper = Stepper::new(&plant, &options);
    stepper.set_link_seed(rig.spec.plant.noise_seed);
    stepper.set_keyframe_every(EVERY);
    stepper
        .inject_sine_on(&state, 1, 0.03, 80.0)
        .expect("axis 1");
    let mut first = None;
    let mut due = 0;
    for _ in 0..STEPS {
        let frame = stepper.tick(&mut state, &mut ctl, &mut |_, _| {});
        port.stepped(&frame, &stepper, &state);
        due += u64::from(stepper.keyframe_due());
        if frame.step == 0 {
            first = Some(allocations());
        }
    }
    let last = allocations();
    let first = first.expect("a first step");
    let lost = port.keyframes_lost;
    let out = stepper.finish(&state);
    let recorded = recorder
        .finish(
            port,
            &out.applied_events,
            out.unlogged_events,
            &out.sensor_digest,
        )
        .expect("recording finishes");
    assert_eq!(
        last - first,
        0,
        "{} allocations on the loop over {STEPS} steps",
        last - first
    );
    assert_eq!((recorded.steps_recorded, recorded.steps_lost), (STEPS, 0));
    assert_eq!((due, lost), (STEPS / EVERY, 0));
    // Every keyframe but the one after the last step is in the file, in order.
    let rec = rotorhil_record::read(&file, true).expect("reads back");
    std::fs::remove_file(&file).ok();
    let steps: Vec<u64> = rec.keyframes.iter().map(|k| k.step).collect();
    let want: Vec<u64> = (1..STEPS / EVERY).map(|i| i * EVERY).collect();
    assert_eq!(steps, want);
    assert!(rec.keyframes.iter().all(|k| k.controller.is_some()));
}
