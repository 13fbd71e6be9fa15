//! Writing and reading a recording: values come back bit for bit (a diverged state's infinity
//! as NaN), steps the writer lost are allowed only as far as the summary counts them.

use rotorhil_plant::plant::Command;
use rotorhil_protocol::v2::{Manifest, SensorFrame};
use rotorhil_record::{read, start, RecordError, RunInfo, FORMAT};
use rotorhil_rt::lockstep::CurrentAxis;

fn info() -> RunInfo {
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
    let file = std::env::temp_dir().join(format!("rotorhil-rt-{}-{name}.mcap", std::process::id()));
    let (mut port, recorder) = start(&file, &info()).expect("starts");
    for k in steps {
        let c = Command::xy(1.0 / (k as f64 + 3.0), 0.1);
        port.push(
            &readings(k),
            c,
            (CurrentAxis::X, 0.0),
            &[k as f64 * 0.1, f64::INFINITY],
        );
    }
    port.lost += counted_lost;
    recorder.finish(port, &[], 0, "d").expect("finishes");
    file
}

#[test]
fn values_come_back_bit_for_bit() {
    let file = write("exact", 0..5000, 0);
    let rec = read(&file, true).expect("reads");
    assert_eq!(
        (rec.sensors.len(), rec.commands.len(), rec.states.len()),
        (5000, 5000, 5000)
    );
    for k in [0usize, 1, 2047, 2048, 4999] {
        let want = readings(k as u64);
        assert!(
            rotorhil_rt::wire::same_bits(&rec.sensors[k], &want),
            "step {k}"
        );
        assert_eq!(
            rec.commands[k].current_a[0].to_bits(),
            (1.0 / (k as f64 + 3.0)).to_bits()
        );
        assert_eq!(rec.states[k].x[0].to_bits(), (k as f64 * 0.1).to_bits());
        assert!(
            rec.states[k].x[1].is_nan(),
            "an infinity is written as null, read as NaN"
        );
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
        port.push(&f, Command::default(), (CurrentAxis::X, 0.0), &[0.0, 0.0]);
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
