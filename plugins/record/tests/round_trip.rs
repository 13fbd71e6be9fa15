//! Writing and reading a recording: values come back bit for bit (a diverged state's infinity
//! as NaN), steps the writer lost are allowed only as far as the summary counts them.

use rotorhil_plant::plant::{Command, Sample, SensorReadings};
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
    }
}

fn readings(k: u64) -> SensorReadings {
    SensorReadings {
        step: k,
        time_ns: k * 50_000,
        amb_x: Sample {
            code: -(k as i32),
            value_m: (k as f64).sqrt() * 1e-7,
        },
        coil_current_y_a: -0.0,
        speed_rad_per_s: 209.43951023931956,
        ..SensorReadings::default()
    }
}

fn write(name: &str, steps: impl Iterator<Item = u64>, counted_lost: u64) -> std::path::PathBuf {
    let file = std::env::temp_dir().join(format!("rotorhil-rt-{}-{name}.mcap", std::process::id()));
    let (mut port, recorder) = start(&file, &info()).expect("starts");
    for k in steps {
        let c = Command {
            current_x_a: 1.0 / (k as f64 + 3.0),
            current_y_a: 0.1,
        };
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
        let want = rotorhil_record::SensorMsg::from(&readings(k as u64));
        assert!(rec.sensors[k].same_bits(&want), "step {k}");
        assert_eq!(
            rec.commands[k].current_x_a.to_bits(),
            (1.0 / (k as f64 + 3.0)).to_bits()
        );
        assert_eq!(rec.states[k].x[0].to_bits(), (k as f64 * 0.1).to_bits());
        assert!(
            rec.states[k].x[1].is_nan(),
            "an infinity is written as null, read as NaN"
        );
    }
    assert!(
        rec.sensors[3].coil_current_y_a.is_sign_negative(),
        "-0.0 stays -0.0"
    );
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
