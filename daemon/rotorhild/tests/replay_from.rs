//! `rotorhild --replay FILE --from-step K`: resumes from the recording's latest keyframe at or
//! before K and checks every frame from there on. A run with faults (plant and link, some
//! across keyframes), a speed ramp and an injection replays from a keyframe in both encodings;
//! a recording altered after the keyframe (one sensor value, or a keyframe's state) is caught
//! at the altered step; an alteration before the keyframe is not looked at (the replay from
//! step 0 finds it); K past the end and a recording without keyframes are clear errors.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use rotorhil_schema::{pb, Message};

const STEPS: u64 = 6000;
const EVERY: u64 = 1000;

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "rotorhild-replay-from-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

fn rotorhild(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rotorhild"))
        .args(["--quiet", "--control-socket"])
        .arg(dir.join("c.sock"))
        .args(args)
        .output()
        .expect("rotorhild runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

const TIMELINE: &str = r#"
[[timeline]]
at_s = 0.01
event = "set_speed"
speed_rpm = 3000
accel_rpm_per_s = 5000

[[timeline]]
at_s = 0.02
event = "inject_sine"
axis = "x"
amplitude_a = 0.05
frequency_hz = 120
"#;

const FAULTS: [&str; 7] = [
    "0.03s:sensor_noise:channel=disk_y,noise_rms_m=1e-6",
    "0.04s:sensor_delay:channel=amb_y,delay_steps=5",
    "0.09s:force_step:station=10,force_x_n=5,force_y_n=-3,duration_s=0.03",
    "0.095s:drop_frames:fraction=0.3,duration_s=0.03",
    "0.12s:command_delay:delay_steps=3,duration_s=0.02",
    "0.145s:freeze_input:duration_s=0.01",
    "0.17s:sensor_stuck:channel=amb_x,duration_s=0.02",
];

/// Records the run in `encoding` with a keyframe every `every` steps.
fn record(dir: &Path, encoding: &str, every: u64) -> PathBuf {
    let file = dir.join(format!("{encoding}-{every}.mcap"));
    let timeline = dir.join("timeline.toml");
    std::fs::write(&timeline, TIMELINE).expect("timeline");
    let mut args: Vec<String> = [
        "--mode",
        "lockstep",
        "--steps",
        &STEPS.to_string(),
        "--record-encoding",
        encoding,
        "--record-keyframe-every-steps",
        &every.to_string(),
        "--timeline",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    args.push(timeline.display().to_string());
    args.push("--record".into());
    args.push(file.display().to_string());
    for f in FAULTS {
        args.push("--fault-at".into());
        args.push(f.into());
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = rotorhild(dir, &refs);
    assert!(out.status.success(), "{}", text(&out));
    file
}

/// `--replay file [--from-step k]`: the exit status, the summary and the output.
fn replay(dir: &Path, file: &Path, from: Option<u64>) -> (bool, serde_json::Value, String) {
    let summary = dir.join("replay.json");
    std::fs::remove_file(&summary).ok();
    let mut args = vec![
        "--replay".to_owned(),
        file.display().to_string(),
        "--summary-json".to_owned(),
        summary.display().to_string(),
    ];
    if let Some(k) = from {
        args.push("--from-step".into());
        args.push(k.to_string());
    }
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let out = rotorhild(dir, &refs);
    let s = std::fs::read(&summary)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .unwrap_or(serde_json::Value::Null);
    (out.status.success(), s, text(&out))
}

/// A copy of `file` with `change` applied to the data of each message (by topic and log
/// time); the rest (channels, schemas, metadata) as it was. The copy is written by the `mcap`
/// crate's writer with its own chunking, so the seek goes through another file's indexes too;
/// without `chunk_indexes` the reader has none and skips to the keyframe from the start.
/// A message's new data from its topic, log time and data (None: unchanged).
type Change<'a> = &'a dyn Fn(&str, u64, &[u8]) -> Option<Vec<u8>>;

fn altered(file: &Path, name: &str, change: Change<'_>, chunk_indexes: bool) -> PathBuf {
    let bytes = std::fs::read(file).expect("recording");
    let out = file.with_file_name(name);
    let mut w = mcap::WriteOptions::new()
        .compression(Some(mcap::Compression::Zstd))
        .emit_chunk_indexes(chunk_indexes)
        .create(std::io::BufWriter::new(
            std::fs::File::create(&out).expect("create"),
        ))
        .expect("writer");
    let metadata: Vec<mcap::records::Metadata> = mcap::read::LinearReader::new(&bytes)
        .expect("MCAP")
        .filter_map(|r| match r.expect("record") {
            mcap::records::Record::Metadata(m) => Some(m),
            _ => None,
        })
        .collect();
    let (run, rest): (Vec<_>, Vec<_>) =
        metadata.into_iter().partition(|m| m.name == "rotorhil.run");
    for m in &run {
        w.write_metadata(m).expect("metadata");
    }
    let mut changed = 0;
    for m in mcap::MessageStream::new(&bytes).expect("messages") {
        let mut m = m.expect("message");
        if let Some(data) = change(&m.channel.topic, m.log_time, &m.data) {
            m.data = data.into();
            changed += 1;
        }
        w.write(&m).expect("write");
    }
    assert_eq!(changed, 1, "exactly one message altered");
    for m in &rest {
        w.write_metadata(m).expect("metadata");
    }
    w.finish().expect("finish");
    out
}

const STEP_NS: u64 = 50_000;

/// Alters the first sensor value of step `step`'s frame.
fn sensor_change(step: u64, json: bool) -> impl Fn(&str, u64, &[u8]) -> Option<Vec<u8>> {
    move |topic, t, data| {
        if topic != "/rotorhil/sensors" || t != step * STEP_NS {
            return None;
        }
        Some(if json {
            let mut v: serde_json::Value = serde_json::from_slice(data).expect("json");
            let x = v["sensor_m"][0].as_f64().expect("a value");
            v["sensor_m"][0] = (x + 1e-9).into();
            serde_json::to_vec(&v).expect("json")
        } else {
            let mut f = pb::SensorFrame::decode(data).expect("protobuf");
            f.sensor_m[0] += 1e-9;
            f.encode_to_vec()
        })
    }
}

/// Alters the last linear state (the last amplifier's current, which the frame shows) of the
/// keyframe of step `step`.
fn keyframe_change(step: u64, json: bool) -> impl Fn(&str, u64, &[u8]) -> Option<Vec<u8>> {
    move |topic, t, data| {
        if topic != "/rotorhil/keyframe" || t != step * STEP_NS {
            return None;
        }
        Some(if json {
            let mut v: serde_json::Value = serde_json::from_slice(data).expect("json");
            let x = v["plant"]["x"].as_array_mut().expect("x");
            let last = x.len() - 1;
            x[last] = (x[last].as_f64().expect("a value") + 1e-3).into();
            serde_json::to_vec(&v).expect("json")
        } else {
            let mut k = pb::Keyframe::decode(data).expect("protobuf");
            let x = &mut k.plant.as_mut().expect("plant").x;
            *x.last_mut().expect("a state") += 1e-3;
            k.encode_to_vec()
        })
    }
}

#[test]
fn a_replay_from_a_step_resumes_at_the_keyframe_before_it_and_finds_alterations_after_it() {
    let dir = scratch("both");
    for (encoding, json) in [("protobuf", false), ("json", true)] {
        let file = record(&dir, encoding, EVERY);
        // From a keyframe: the steps from 3000 on, identical.
        let (ok, s, out) = replay(&dir, &file, Some(3500));
        assert!(ok, "{encoding}: {out}");
        assert_eq!(s["started_at_step"], 3000, "{encoding}: {s}");
        assert_eq!(s["steps"], STEPS - 3000, "{encoding}: {s}");
        assert_eq!(s["identical"], true, "{encoding}: {s}");
        assert!(
            out.contains("from the keyframe of step 3000"),
            "{encoding}: {out}"
        );
        // On a keyframe's step, and before the first: from it, and from step 0.
        let (ok, s, out) = replay(&dir, &file, Some(5000));
        assert!(ok && s["started_at_step"] == 5000, "{encoding}: {out}");
        let (ok, s, out) = replay(&dir, &file, Some(999));
        assert!(ok, "{encoding}: {out}");
        assert_eq!(s["started_at_step"], 0, "{encoding}: {s}");
        assert_eq!(s["sensor_digest"], s["recorded_sensor_digest"], "{s}");

        // One sensor value of step 4321 altered: found from the keyframe of 4000.
        let name = format!("{encoding}-sensor.mcap");
        let bad = altered(&file, &name, &sensor_change(4321, json), true);
        let (ok, s, out) = replay(&dir, &bad, Some(4500));
        assert!(!ok, "{encoding}: {out}");
        assert_eq!(s["started_at_step"], 4000, "{encoding}: {s}");
        assert_eq!(s["first_mismatch_step"], 4321, "{encoding}: {s}");
        assert_eq!(s["mismatched_steps"], 1, "only the altered frame: {s}");
        assert!(out.contains("the first at step 4321"), "{encoding}: {out}");

        // Altered at step 2500, before the keyframe the replay starts at: not looked at; the
        // replay from step 0 finds it.
        let name = format!("{encoding}-early.mcap");
        let early = altered(&file, &name, &sensor_change(2500, json), true);
        let (ok, s, out) = replay(&dir, &early, Some(4000));
        assert!(ok && s["started_at_step"] == 4000, "{encoding}: {out}");
        let (ok, s, _) = replay(&dir, &early, None);
        assert!(!ok);
        assert_eq!(s["first_mismatch_step"], 2500, "{encoding}: {s}");

        // The keyframe of 4000 altered: the frames from 4000 on differ (in a copy without chunk
        // indexes: found by reading from the start).
        let name = format!("{encoding}-keyframe.mcap");
        let kf = altered(&file, &name, &keyframe_change(4000, json), false);
        let (ok, s, out) = replay(&dir, &kf, Some(4999));
        assert!(!ok, "{encoding}: {out}");
        assert_eq!(s["started_at_step"], 4000, "{encoding}: {s}");
        assert_eq!(s["first_mismatch_step"], 4000, "{encoding}: {s}");
        // From the keyframe before it, the altered one is not used.
        let (ok, _, out) = replay(&dir, &kf, Some(3999));
        assert!(ok, "{encoding}: {out}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_step_past_the_end_or_a_recording_without_keyframes_is_a_clear_error() {
    let dir = scratch("errors");
    let file = record(&dir, "protobuf", EVERY);
    let name = file.display().to_string();
    for k in [STEPS, STEPS + 1, u64::MAX] {
        let (ok, _, out) = replay(&dir, &file, Some(k));
        assert!(!ok, "{out}");
        assert!(
            out.contains(&format!("--from-step {k}"))
                && out.contains(&name)
                && out.contains("beyond the recording")
                && out.contains(&format!("steps 0 to {}", STEPS - 1)),
            "{out}"
        );
    }
    let none = record(&dir, "protobuf", 0);
    let (ok, _, out) = replay(&dir, &none, Some(2500));
    assert!(!ok, "{out}");
    assert!(
        out.contains("--from-step 2500")
            && out.contains(&none.display().to_string())
            && out.contains("has no keyframes"),
        "{out}"
    );
    // Without keyframes from step 0 is still a replay.
    let (ok, s, out) = replay(&dir, &none, Some(0));
    assert!(ok && s["identical"] == true, "{out}");
    // The flags' own checks: an interval below 100, --from-step without --replay.
    let out = rotorhild(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "10",
            "--record-keyframe-every-steps",
            "50",
        ],
    );
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    assert!(
        text(&out).contains("--record-keyframe-every-steps"),
        "{}",
        text(&out)
    );
    let out = rotorhild(&dir, &["--from-step", "10"]);
    assert_eq!(out.status.code(), Some(2), "{}", text(&out));
    std::fs::remove_dir_all(&dir).ok();
}
