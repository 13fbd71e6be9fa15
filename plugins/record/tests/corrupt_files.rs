//! Corrupt and crafted recordings: bit flips, truncations and length fields overwritten in a
//! real recording give `Ok` or a clear error, never a panic, and never an allocation beyond a
//! bound (measured by a counting global allocator: the peak of live heap bytes while reading).
//! A long recording streams in the memory of a chunk, not of the file. Every test holds
//! `MEASURING` throughout, so no other test's allocations count in its peak.
#![allow(unsafe_code)] // A global allocator is unsafe by nature; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Mutex, OnceLock};

use proptest::prelude::*;
use rotorhil_plant::plant::Command;
use rotorhil_record::{read, start, RecordingReader, RunInfo, FORMAT};
use rotorhil_rt::lockstep::{Event, ScheduledEvent};

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

fn grew(n: usize) {
    let now = LIVE.fetch_add(n, Ordering::Relaxed) + n;
    PEAK.fetch_max(now, Ordering::Relaxed);
}

// SAFETY: every call is forwarded unchanged to the system allocator.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        grew(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > layout.size() {
            grew(new_size - layout.size());
        } else {
            LIVE.fetch_sub(layout.size() - new_size, Ordering::Relaxed);
        }
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The tests of this binary measure one at a time.
static MEASURING: Mutex<()> = Mutex::new(());

/// What `f` allocated at its peak, beyond what was live before it.
fn peak_of<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed).saturating_sub(before))
}

const BOUND_BYTES: usize = 64 << 20;

fn info(state_count: usize, message_encoding: rotorhil_record::Encoding) -> RunInfo {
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
        state_count,
        manifest: rotorhil_rt::manifest_json::ManifestJson::of(&manifest()),
        message_encoding,
        state_every_steps: 1,
        keyframe_every_steps: 0,
    }
}

fn manifest() -> rotorhil_protocol::v2::Manifest {
    static M: std::sync::OnceLock<rotorhil_protocol::v2::Manifest> = std::sync::OnceLock::new();
    *M.get_or_init(|| {
        rotorhil_plant::manifest::manifest(&rotorhil_plant::rig::Rig::builtin().expect("rig"))
    })
}

/// A recording of `steps` steps with `states` plant states (written by the real writer).
fn recording(name: &str, steps: u64, states: usize) -> std::path::PathBuf {
    recording_as(name, steps, states, rotorhil_record::Encoding::Protobuf)
}

fn recording_as(
    name: &str,
    steps: u64,
    states: usize,
    encoding: rotorhil_record::Encoding,
) -> std::path::PathBuf {
    let file = std::env::temp_dir().join(format!("rotorhil-cf-{}-{name}.mcap", std::process::id()));
    let (mut port, recorder) = start(&file, &info(states, encoding)).expect("starts");
    port.set_blocking(true);
    let x: Vec<f64> = (0..states).map(|i| i as f64 * 0.37).collect();
    for k in 0..steps {
        let mut r = rotorhil_protocol::v2::SensorFrame {
            step: k,
            sim_time_ns: k * 50_000,
            sensor_count: 4,
            axis_count: 2,
            manifest_id: manifest().id,
            speed_rad_per_s: 100.0,
            ..Default::default()
        };
        r.sensor_code[0] = k as i32;
        r.sensor_m[0] = (k as f64).sin() * 1e-5;
        let c = Command::xy(1.0 / (k as f64 + 3.0), -0.1);
        port.push(&r, c, (0, 0.0), &x);
    }
    let events = [ScheduledEvent {
        step: 10,
        event: Event::SetSpeed {
            speed_rpm: 2000.0,
            accel_rpm_per_s: 100.0,
        },
    }];
    recorder.finish(port, &events, 0, "d").expect("finishes");
    file
}

fn u64_at(b: &[u8], i: usize) -> u64 {
    u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"))
}

fn u32_at(b: &[u8], i: usize) -> u32 {
    u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"))
}

/// A field of the file: offset and width (4 or 8 bytes).
type Field = (usize, usize);

/// The top-level records' length fields (and the lengths and offsets inside chunk headers,
/// metadata, metadata indexes and the footer), and the CRC fields, of an MCAP file.
fn fields(b: &[u8]) -> (Vec<Field>, Vec<Field>) {
    let (mut lengths, mut crcs) = (Vec::new(), Vec::new());
    let mut pos = 8;
    while pos + 9 <= b.len() - 8 {
        let (op, len) = (b[pos], u64_at(b, pos + 1) as usize);
        let body = pos + 9;
        lengths.push((pos + 1, 8));
        match op {
            0x06 => {
                // Chunk: start, end, uncompressed size, CRC, compression, compressed size.
                lengths.push((body + 16, 8));
                crcs.push((body + 24, 4));
                lengths.push((body + 28, 4));
                lengths.push((body + 32 + u32_at(b, body + 28) as usize, 8));
            }
            0x0C => {
                // Metadata: name, then the map's byte length and its first key's length.
                let name = u32_at(b, body) as usize;
                lengths.push((body, 4));
                lengths.push((body + 4 + name, 4));
                lengths.push((body + 8 + name, 4));
            }
            0x0D => {
                // Metadata index: offset, length, name.
                lengths.extend([(body, 8), (body + 8, 8), (body + 16, 4)]);
            }
            0x0F => crcs.push((body, 4)),
            0x02 => {
                lengths.extend([(body, 8), (body + 8, 8)]);
                crcs.push((body + 16, 4));
            }
            _ => {}
        }
        pos = body + len;
    }
    (lengths, crcs)
}

struct Fixture {
    /// As written.
    real: Vec<u8>,
    /// Every CRC zeroed ("none"), as a crafted file would: mutations reach the parsers.
    crafted: Vec<u8>,
    lengths: Vec<Field>,
}

fn fixture() -> &'static Fixture {
    static F: OnceLock<Fixture> = OnceLock::new();
    F.get_or_init(|| {
        let file = recording("small", 300, 3);
        let real = std::fs::read(&file).expect("read");
        std::fs::remove_file(file).ok();
        let (lengths, crcs) = fields(&real);
        let mut crafted = real.clone();
        for (at, width) in crcs {
            crafted[at..at + width].fill(0);
        }
        Fixture {
            real,
            crafted,
            lengths,
        }
    })
}

/// Reads every step of `bytes`; `Ok(steps)` or the error's text.
fn read_all(bytes: Vec<u8>) -> Result<u64, String> {
    let mut r = RecordingReader::from_source("mutated.mcap", Cursor::new(bytes), true)
        .map_err(|e| e.to_string())?;
    let mut steps = 0;
    while r.next_step().map_err(|e| e.to_string())?.is_some() {
        steps += 1;
    }
    Ok(steps)
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip(prop::sample::Index, u8),
    Byte(prop::sample::Index, u8),
    Truncate(prop::sample::Index),
    Length(prop::sample::Index, u64),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let value = prop_oneof![
        Just(0u64),
        Just(1),
        Just(u64::MAX),
        Just(u64::MAX - 8),
        Just(u32::MAX as u64),
        Just(1 << 31),
        Just(1 << 40),
        Just((16 << 20) - 9),
        0u64..4096,
        any::<u64>(),
    ];
    prop_oneof![
        (any::<prop::sample::Index>(), 0u8..8).prop_map(|(i, b)| Mutation::Flip(i, b)),
        (any::<prop::sample::Index>(), any::<u8>()).prop_map(|(i, v)| Mutation::Byte(i, v)),
        any::<prop::sample::Index>().prop_map(Mutation::Truncate),
        (any::<prop::sample::Index>(), value).prop_map(|(i, v)| Mutation::Length(i, v)),
    ]
}

fn apply(bytes: &mut Vec<u8>, lengths: &[Field], m: &Mutation) {
    let n = bytes.len();
    if n == 0 {
        return;
    }
    match m {
        Mutation::Flip(i, bit) => bytes[i.index(n)] ^= 1 << bit,
        Mutation::Byte(i, v) => bytes[i.index(n)] = *v,
        Mutation::Truncate(i) => bytes.truncate(i.index(n)),
        Mutation::Length(i, v) => {
            let (at, width) = lengths[i.index(lengths.len())];
            if at + width <= bytes.len() {
                bytes[at..at + width].copy_from_slice(&v.to_le_bytes()[..width]);
            }
        }
    }
}

#[test]
fn the_fixtures_read_whole() {
    let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let f = fixture();
    assert_eq!(read_all(f.real.clone()), Ok(300));
    assert_eq!(read_all(f.crafted.clone()), Ok(300), "zero CRCs mean none");
    assert!(f.lengths.len() > 10, "{:?}", f.lengths);
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    #[test]
    fn mutated_recordings_read_or_fail_cleanly_within_the_bound(
        crafted in any::<bool>(),
        mutations in prop::collection::vec(mutation(), 1..4),
    ) {
        let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
        let f = fixture();
        let mut bytes = if crafted { f.crafted.clone() } else { f.real.clone() };
        for m in &mutations {
            apply(&mut bytes, &f.lengths, m);
        }
        let (result, peak) = peak_of(|| read_all(bytes));
        prop_assert!(peak < BOUND_BYTES, "{peak} bytes at the peak: {result:?}");
        if let Err(e) = &result {
            prop_assert!(e.starts_with("mutated.mcap: "), "the error names the file: {e}");
        }
        if !crafted {
            // With the CRCs in place a change is found, or it did not change what is read.
            if let Ok(steps) = result {
                prop_assert_eq!(steps, 300);
            }
        }
    }
}

#[test]
fn a_huge_chunk_length_is_an_error_not_an_allocation() {
    let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let f = fixture();
    let dir = std::env::temp_dir();
    // The first chunk's record length, then its uncompressed size, claim exabytes.
    let chunk = (8..f.real.len())
        .find(|&i| f.real[i] == 0x06 && u64_at(&f.real, i + 1) < f.real.len() as u64)
        .expect("a chunk");
    for (at, says) in [(chunk + 1, "corrupt"), (chunk + 9 + 16, "corrupt")] {
        let mut bytes = f.real.clone();
        bytes[at..at + 8].copy_from_slice(&(u64::MAX / 8).to_le_bytes());
        let file = dir.join(format!("rotorhil-cf-{}-huge-{at}.mcap", std::process::id()));
        std::fs::write(&file, &bytes).expect("write");
        let (result, peak) = peak_of(|| read(&file, true));
        let e = result.expect_err("refused").to_string();
        assert!(peak < BOUND_BYTES, "{peak} bytes");
        assert!(
            e.contains(&file.display().to_string()) && e.contains(says) && e.contains("byte"),
            "{e}"
        );
        std::fs::remove_file(file).ok();
    }
}

#[test]
fn a_long_recording_streams_in_the_memory_of_a_chunk() {
    use rotorhil_record::Encoding;
    let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    // JSON chunks hold 1 MiB of messages, protobuf ones 3 MiB (plugins/record/src/writer.rs):
    // the decompressed chunk, its compressed bytes and the file buffer are the bound, and the
    // file is made several times larger than it.
    for (encoding, steps, bound, times) in [
        (Encoding::Json, 200_000u64, 6usize << 20, 4usize),
        (Encoding::Protobuf, 1_000_000, 14 << 20, 2),
    ] {
        let file = recording_as(&format!("long-{encoding:?}"), steps, 30, encoding);
        let len = std::fs::metadata(&file).expect("file").len() as usize;
        let (read, peak) = peak_of(|| {
            let mut r = RecordingReader::open(&file, true).expect("opens");
            let mut read = 0u64;
            while let Some(s) = r.next_step().expect("reads") {
                assert_eq!(s.sensor.step, read);
                assert_eq!(s.state.expect("state").x.len(), 30);
                read += 1;
            }
            read
        });
        assert_eq!(read, steps);
        assert!(
            peak < bound && len > times * peak,
            "{encoding:?}: {peak} bytes at the peak for a {len}-byte recording"
        );
        std::fs::remove_file(file).ok();
    }
}
