//! Keyframes in a recording: each one the recorder's port takes reads back (in both encodings)
//! equal to the keyframe taken from the stepper directly; a seek to one returns it and reads
//! on from its step, whichever chunk it is in; a step without one is an error naming it.

use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::fault::{ChannelName, Fault};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_record::{read, start_with_keyframes, Encoding, RecordingReader, RunInfo, FORMAT};
use rotorhil_rt::keyframe::{Keyframe, KeyframeBuf};
use rotorhil_rt::lockstep::{Event, LockstepOptions, ScheduledEvent, Stepper};
use rotorhil_rt::realtime::StepObserver;

const STEPS: u64 = 60_000;
const EVERY: u64 = 5_000;

fn fault(step: u64, fault: Fault, duration_s: Option<f64>) -> ScheduledEvent {
    ScheduledEvent {
        step,
        event: Event::Fault { fault, duration_s },
    }
}

/// Records the run in `encoding`; returns the file and the keyframes taken directly.
fn record(encoding: Encoding) -> (std::path::PathBuf, Vec<Keyframe>) {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let spec = ControllerSpec::resolve("B").expect("B");
    let max = rig.max_control_current_a();
    let mut ctl =
        rotorhil_rt::controller_bridge::internal_controller(&spec, &manifest, plant.step_s, max)
            .expect("controller");
    let options = LockstepOptions {
        steps: STEPS,
        input_delay_steps: 2,
        events: vec![
            fault(
                1_000,
                Fault::SensorOffset {
                    channel: ChannelName::of("amb_x"),
                    offset_m: 2e-6,
                },
                Some(0.2),
            ),
            fault(4_000, Fault::FreezeInput {}, Some(0.1)),
            fault(4_500, Fault::DropFrames { fraction: 0.2 }, None),
        ],
        max_current_a: max,
        safe_action: None,
        answer_stride_steps: 1,
        manifest,
    };
    let file = std::env::temp_dir().join(format!(
        "rotorhil-keyframes-{}-{encoding:?}.mcap",
        std::process::id()
    ));
    let info = RunInfo {
        format: FORMAT.to_owned(),
        rig_source: rig.source.clone(),
        rig_fingerprint: rotorhil_record::rig_fingerprint(&rig),
        plant: plant.description.clone(),
        step_ns: rig.spec.rig.time_step_ns,
        speed_rpm: 0.0,
        input_delay_steps: 2,
        controller: "internal:B".to_owned(),
        mode: "lockstep".to_owned(),
        state_count: plant.state_count(),
        manifest: rotorhil_rt::manifest_json::ManifestJson::of(&manifest),
        message_encoding: encoding,
        state_every_steps: 1000,
        keyframe_every_steps: EVERY,
    };
    let (mut port, recorder) =
        start_with_keyframes(&file, &info, Some(&KeyframeBuf::for_plant(&plant))).expect("starts");
    port.set_blocking(true);
    let mut stepper = Stepper::new(&plant, &options);
    stepper.set_link_seed(3);
    stepper.set_keyframe_every(EVERY);
    let mut state = plant.initial_state(150.0);
    stepper
        .inject_sine_on(&state, 1, 0.02, 300.0)
        .expect("axis 1");
    let mut direct = Vec::new();
    for _ in 0..STEPS {
        let frame = stepper.tick(&mut state, &mut ctl, &mut |_, _| {});
        port.stepped(&frame, &stepper, &state);
        if stepper.keyframe_due() && state.step < STEPS {
            direct.push(stepper.keyframe(&state, &ctl));
        }
    }
    let out = stepper.finish(&state);
    recorder
        .finish(
            port,
            &out.applied_events,
            out.unlogged_events,
            &out.sensor_digest,
        )
        .expect("finishes");
    (file, direct)
}

#[test]
fn keyframes_read_back_exactly_and_a_seek_reads_on_from_the_keyframe() {
    for encoding in [Encoding::Protobuf, Encoding::Json] {
        let (file, direct) = record(encoding);
        assert_eq!(direct.len() as u64, STEPS / EVERY - 1);
        assert!(direct.iter().any(|k| matches!(
            k.sink.link.freeze,
            rotorhil_rt::keyframe::FreezeKeyframe::On { .. }
        )));
        let whole = read(&file, true).expect("reads");
        assert_eq!(whole.keyframes, direct, "{encoding:?}");
        assert_eq!(whole.info.keyframe_every_steps, EVERY);

        for kf in &direct {
            let mut r = RecordingReader::open(&file, false).expect("opens");
            let got = r.seek_keyframe(kf.step).expect("seeks");
            assert_eq!(&got, kf, "{encoding:?}");
            let len = std::fs::metadata(&file).expect("file").len();
            if kf.step == direct.last().expect("keyframes").step {
                // Found through the chunk index: the chunks before it are not read.
                assert!(
                    r.bytes_read() < len / 2,
                    "{encoding:?}: {} of {len} bytes read to the last keyframe",
                    r.bytes_read()
                );
            }
            let first = r.next_step().expect("a step").expect("not the end");
            assert_eq!(first.sensor.step, kf.step);
            assert_eq!(
                first.sensor, whole.sensors[kf.step as usize],
                "{encoding:?} step {}",
                kf.step
            );
            let mut n = 1;
            while r.next_step().expect("reads to the end").is_some() {
                n += 1;
            }
            assert_eq!(
                n,
                STEPS - kf.step,
                "the rest of the file, checked to its end"
            );
        }

        let mut r = RecordingReader::open(&file, false).expect("opens");
        let e = r.seek_keyframe(3000).expect_err("no keyframe at 3000");
        assert!(e.to_string().contains("no keyframe of step 3000"), "{e}");
        let mut r = RecordingReader::open(&file, false).expect("opens");
        let e = r.seek_keyframe(STEPS).expect_err("after the last step");
        assert!(
            e.to_string()
                .contains(&format!("no keyframe of step {STEPS}")),
            "{e}"
        );
        std::fs::remove_file(&file).ok();
    }
}
