//! The step loop allocates nothing: a counting global allocator, read between the first and
//! the last frame of a 100 000-step lockstep run with the internal controller and a recorder
//! (the run's own set-up before the first frame is not part of the loop). The count is of the
//! loop's thread only: the recorder's writer thread serialises to JSON and may allocate.

use rotorhil_tests::counting_alloc::{allocations, Counting};

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::{Command, Plant};
use rotorhil_rt::lockstep::{run_lockstep, ChannelName, Event, LockstepOptions, ScheduledEvent};
use rotorhil_tests::internal_controller;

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
        ScheduledEvent {
            step: 60_000,
            event: Event::InjectSine {
                // Unresolved: the loop looks the name up itself, without allocating.
                axis: ChannelName::of("amb_x"),
                amplitude_a: 0.05,
                frequency_hz: 120.0,
            },
        },
    ];
    let file = std::env::temp_dir().join(format!("rotorhil-noalloc-{}.mcap", std::process::id()));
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
        manifest: rotorhil_rt::manifest_json::ManifestJson::of(
            &rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin().expect("rig")),
        ),
        message_encoding: rotorhil_record::Encoding::Protobuf,
        state_every_steps: 1,
        keyframe_every_steps: 0,
    };
    let (mut port, recorder) = rotorhil_record::start(&file, &info).expect("recording");
    port.set_blocking(true);
    let options = LockstepOptions {
        steps: 100_001,
        input_delay_steps: 1,
        events,
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let (mut first, mut last) = (None, 0);
    let out = run_lockstep(&plant, &mut state, &mut ctl, &options, &mut |r, s| {
        port.push(r, Command::default(), (0, 0.0), s.x.as_slice());
        let n = allocations();
        if r.step == 0 {
            first = Some(n);
        }
        last = n;
    });
    let first = first.expect("a first frame");
    let recorded = recorder
        .finish(
            port,
            &out.applied_events,
            out.unlogged_events,
            &out.sensor_digest,
        )
        .expect("recording finishes");
    std::fs::remove_file(&file).ok();
    assert_eq!((recorded.steps_recorded, recorded.steps_lost), (100_001, 0));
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
