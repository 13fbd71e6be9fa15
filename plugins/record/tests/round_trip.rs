//! Writing and reading a recording: values come back bit for bit (a diverged state's infinity
//! as NaN), steps the writer lost are allowed only as far as the summary counts them.

use rotorhil_plant::plant::Command;
use rotorhil_protocol::v2::{Manifest, SensorFrame};
use rotorhil_record::{read, start, Encoding, RecordError, RunInfo, FORMAT};

fn info() -> RunInfo {
    info_of(Encoding::Protobuf, 1)
}

fn info_of(message_encoding: Encoding, state_every_steps: u64) -> RunInfo {
    RunInfo {
        format: FORMAT.to_owned(),
        rig_source: "test".to_owned(),
        rig_fingerprint: "0".repeat(64),
        plant: "test".to_owned(),
        step_ns: 50_000,
        speed_rpm: 0.0,
        input_delay_steps: 1,
        controller: "none".to_owned(),
        mode: "lockstep".to_owned(),
        state_count: 2,
        manifest: rotorhil_rt::manifest_json::ManifestJson::of(&manifest()),
        message_encoding,
        state_every_steps,
        keyframe_every_steps: 0,
    }
}

fn manifest() -> Manifest {
    static M: std::sync::OnceLock<Manifest> = std::sync::OnceLock::new();
    *M.get_or_init(|| {
        rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin().expect("rig"))
    })
}

fn readings(k: u64) -> SensorFrame {
    let mut f = SensorFrame {
        step: k,
        sim_time_ns: k * 50_000,
        sensor_count: 4,
        axis_count: 2,
        manifest_id: manifest().id,
        speed_rad_per_s: 209.43951023931956,
        status: rotorhil_protocol::STATUS_AMB_ENABLED,
        ..SensorFrame::default()
    };
    f.sensor_code[0] = -(k as i32);
    f.sensor_m[0] = (k as f64).sqrt() * 1e-7;
    f.sensor_m[3] = -1e-300 * k as f64;
    f.coil_current_a[1] = -0.0;
    f
}

fn write(name: &str, steps: impl Iterator<Item = u64>, counted_lost: u64) -> std::path::PathBuf {
    write_as(name, steps, counted_lost, &info())
}

fn write_as(
    name: &str,
    steps: impl Iterator<Item = u64>,
    counted_lost: u64,
    info: &RunInfo,
) -> std::path::PathBuf {
    let file = std::env::temp_dir().join(format!("rotorhil-rt-{}-{name}.mcap", std::process::id()));
    let (mut port, recorder) = start(&file, info).expect("starts");
    for k in steps {
        let c = Command::xy(1.0 / (k as f64 + 3.0), 0.1);
        port.push(&readings(k), c, (0, 0.0), &[k as f64 * 0.1, f64::INFINITY]);
    }
    port.lost += counted_lost;
    recorder.finish(port, &[], 0, "d").expect("finishes");
    file
}

/// Every value comes back with its bits, in both encodings (JSON has no infinity: it writes
/// `null`, read back as NaN; protobuf keeps it).
#[test]
fn values_come_back_bit_for_bit() {
    for encoding in [Encoding::Protobuf, Encoding::Json] {
        let file = write_as(
            &format!("exact-{encoding:?}"),
            0..5000,
            0,
            &info_of(encoding, 1),
        );
        let rec = read(&file, true).expect("reads");
        assert_eq!(rec.info.message_encoding, encoding);
        assert_eq!(
            (rec.sensors.len(), rec.commands.len(), rec.states.len()),
            (5000, 5000, 5000)
        );
        for k in [0usize, 1, 2047, 2048, 4999] {
            let want = readings(k as u64);
            assert!(
                rotorhil_rt::wire::same_bits(&rec.sensors[k], &want),
                "step {k} ({encoding:?})"
            );
            assert_eq!(
                rec.commands[k].current_a[0].to_bits(),
                (1.0 / (k as f64 + 3.0)).to_bits()
            );
            assert_eq!(rec.states[k].x[0].to_bits(), (k as f64 * 0.1).to_bits());
            match encoding {
                Encoding::Json => assert!(
                    rec.states[k].x[1].is_nan(),
                    "an infinity is written as null, read as NaN"
                ),
                Encoding::Protobuf => assert_eq!(rec.states[k].x[1], f64::INFINITY),
            }
        }
        assert!(
            rec.sensors[3].coil_current_a[1].is_sign_negative(),
            "-0.0 stays -0.0"
        );
        assert_eq!(
            rec.manifest,
            manifest(),
            "the recording carries the run's manifest"
        );
        assert_eq!(rec.sensors[3].currents_a().len(), 2);
        std::fs::remove_file(file).ok();
    }
}

/// With a state interval, the state comes with every N-th step only, and every frame and
/// command is still there.
#[test]
fn the_state_is_written_at_every_nth_step() {
    for encoding in [Encoding::Protobuf, Encoding::Json] {
        let file = write_as(
            &format!("every-{encoding:?}"),
            0..5000,
            0,
            &info_of(encoding, 1000),
        );
        let rec = read(&file, true).expect("reads");
        assert_eq!((rec.sensors.len(), rec.commands.len()), (5000, 5000));
        let steps: Vec<u64> = rec.states.iter().map(|s| s.step).collect();
        assert_eq!(steps, [0, 1000, 2000, 3000, 4000], "{encoding:?}");
        assert_eq!(rec.states[2].x[0].to_bits(), (2000.0f64 * 0.1).to_bits());
        let without = read(&file, false).expect("reads without the state");
        assert_eq!(without.sensors, rec.sensors);
        std::fs::remove_file(file).ok();
    }
}

/// A file of format 2 (JSON, no encoding or interval in its metadata) still reads.
#[test]
fn format_2_metadata_reads_as_json_with_every_state() {
    let mut v = serde_json::to_value(info_of(Encoding::Json, 1)).expect("serialises");
    let o = v.as_object_mut().expect("an object");
    o.remove("message_encoding");
    o.remove("state_every_steps");
    o.insert("format".into(), rotorhil_record::FORMAT_2.into());
    let old: RunInfo = serde_json::from_value(v).expect("format 2 parses");
    assert_eq!(
        (old.message_encoding, old.state_every_steps),
        (Encoding::Json, 1)
    );
    let file = write_as("format2", 0..10, 0, &old);
    let rec = read(&file, true).expect("reads");
    assert_eq!((rec.sensors.len(), rec.states.len()), (10, 10));
    std::fs::remove_file(file).ok();
}

#[test]
fn gaps_are_read_only_where_the_summary_counts_them_lost() {
    let steps = || (0..100).chain(150..200);
    let counted = write("counted", steps(), 50);
    let rec = read(&counted, false).expect("reads: the losses are counted");
    assert_eq!((rec.sensors.len(), rec.summary.steps_lost), (150, 50));
    assert_eq!(rec.sensors[100].step, 150);
    let hidden = write("hidden", steps(), 0);
    match read(&hidden, false) {
        Err(RecordError::Content { message, .. }) => {
            assert!(message.contains("50 steps are missing"), "{message}")
        }
        other => panic!("expected a content error, got {other:?}"),
    }
    std::fs::remove_file(counted).ok();
    std::fs::remove_file(hidden).ok();
}

#[test]
fn a_frame_of_another_manifest_is_refused() {
    let file = std::env::temp_dir().join(format!("rotorhil-rt-{}-other.mcap", std::process::id()));
    let (mut port, recorder) = start(&file, &info()).expect("starts");
    for k in 0..3 {
        let mut f = readings(k);
        if k == 2 {
            f.manifest_id ^= 1;
        }
        port.push(&f, Command::default(), (0, 0.0), &[0.0, 0.0]);
    }
    recorder.finish(port, &[], 0, "d").expect("finishes");
    match read(&file, false) {
        Err(RecordError::Content { message, .. }) => {
            assert!(message.contains("step 2 is of manifest"), "{message}")
        }
        other => panic!("expected a content error, got {other:?}"),
    }
    std::fs::remove_file(file).ok();
}
