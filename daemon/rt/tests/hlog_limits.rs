//! Crafted and corrupt `.hlog` lines: every length is limited before anything is allocated
//! for it. A counting global allocator measures the peak of live heap bytes while a log is
//! read; mutated histogram headers, payloads and lines give `Ok` or an error naming the file
//! and the line, never a panic, never more than the bound.
#![allow(unsafe_code)] // A global allocator is unsafe by nature; it only counts and forwards.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::{Cursor, Read, Write};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use base64::Engine as _;
use hdrhistogram::serialization::{Serializer, V2DeflateSerializer, V2Serializer};
use hdrhistogram::Histogram;
use proptest::prelude::*;
use rotorhil_rt::hlog_read::{read_interval_log_from, HlogError, MAX_LINE_BYTES};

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

const BOUND_BYTES: usize = 64 << 20;

/// Reads `log`; the result, as text, and the peak bytes allocated meanwhile.
fn read_measured(log: &[u8]) -> (Result<u64, String>, usize) {
    let before = LIVE.load(Ordering::Relaxed);
    PEAK.store(before, Ordering::Relaxed);
    let result = read_interval_log_from("crafted.hlog", Cursor::new(log))
        .map(|l| l.histogram.len())
        .map_err(|e| e.to_string());
    (result, PEAK.load(Ordering::Relaxed).saturating_sub(before))
}

/// The daemon's histogram: 1 ns to 10 s, 3 digits, some latencies.
fn histogram() -> Histogram<u64> {
    let mut h = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).expect("bounds");
    for v in [
        800u64,
        1200,
        2000,
        2100,
        9000,
        45_000,
        1_000_000,
        7_000_000_000,
    ] {
        h.record_n(v, v % 7 + 1).expect("in range");
    }
    h
}

fn encoded(compressed: bool) -> Vec<u8> {
    let mut out = Vec::new();
    if compressed {
        V2DeflateSerializer::new()
            .serialize(&histogram(), &mut out)
            .expect("serialises");
    } else {
        V2Serializer::new()
            .serialize(&histogram(), &mut out)
            .expect("serialises");
    }
    out
}

fn line(raw: &[u8]) -> String {
    format!(
        "Tag=step_compute_ns,0.000,1.000,7000000.000,{}\n",
        base64::engine::general_purpose::STANDARD.encode(raw)
    )
}

fn log(lines: &[String]) -> Vec<u8> {
    let mut out = String::from(
        "#[StartTime: 1700000000.000 (seconds since epoch)]\n\"StartTimestamp\",\"Interval_Length\",\"Interval_Max\",\"Interval_Compressed_Histogram\"\n",
    );
    for l in lines {
        out.push_str(l);
    }
    out.into_bytes()
}

/// An uncompressed V2 header (40 bytes) with these fields and `payload` after it.
fn v2(payload_len: u32, digits: u32, low: u64, high: u64, payload: &[u8]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend(0x1c84_9313u32.to_be_bytes());
    b.extend(payload_len.to_be_bytes());
    b.extend(0u32.to_be_bytes());
    b.extend(digits.to_be_bytes());
    b.extend(low.to_be_bytes());
    b.extend(high.to_be_bytes());
    b.extend(1.0f64.to_be_bytes());
    b.extend(payload);
    b
}

fn deflated(plain: &[u8]) -> Vec<u8> {
    let mut z = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::default());
    z.write_all(plain).expect("deflates");
    let body = z.finish().expect("deflates");
    let mut b = Vec::new();
    b.extend(0x1c84_9314u32.to_be_bytes());
    b.extend((body.len() as u32).to_be_bytes());
    b.extend(body);
    b
}

#[test]
fn real_logs_read_back() {
    let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let want = histogram().len();
    for compressed in [true, false] {
        let l = line(&encoded(compressed));
        let (result, _) = read_measured(&log(&[l.clone(), l]));
        assert_eq!(result, Ok(2 * want), "compressed {compressed}");
    }
}

#[test]
fn a_crafted_200_byte_line_is_refused_before_allocating() {
    let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let cases = [
        // A 4 GiB payload (hdrhistogram would zero-fill that much before reading it).
        (
            line(&v2(u32::MAX, 3, 1, 10_000_000_000, &[0; 16])),
            "payload",
        ),
        // The same inside a deflated histogram.
        (
            line(&deflated(&v2(u32::MAX, 3, 1, 10_000_000_000, &[0; 16]))),
            "payload",
        ),
        // 5 digits over the whole range: 6.3 M counts, 50 MB.
        (line(&v2(0, 5, 1, u64::MAX, &[])), "counts"),
        (line(&v2(0, 9, 1, 1000, &[])), "significant digits"),
        (line(&v2(0, 3, 0, 1000, &[])), "value range"),
        // A run of i64::MIN zeros (hdrhistogram's decoder would negate it).
        (
            line(&v2(
                9,
                3,
                1,
                1000,
                &[0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
            )),
            "payload",
        ),
        // A deflate bomb: far more than any histogram inflates to.
        (line(&deflated(&vec![0u8; 20 << 20])), "inflates"),
    ];
    for (l, says) in cases {
        let (result, peak) = read_measured(&log(std::slice::from_ref(&l)));
        let e = result.expect_err("refused");
        assert!(peak < BOUND_BYTES, "{peak} bytes: {e}");
        assert!(
            e.starts_with("crafted.hlog: line 3: interval 1: ") && e.contains(says),
            "{e} (want {says:?}), line of {} bytes",
            l.len()
        );
    }
}

#[test]
fn an_endless_line_is_refused_at_the_line_limit() {
    let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let mut l = log(&[]);
    l.extend(std::iter::repeat_n(b'7', 40 << 20));
    let (result, peak) = read_measured(&l);
    let e = result.expect_err("refused");
    assert!(
        e.contains("line 3") && e.contains(&MAX_LINE_BYTES.to_string()),
        "{e}"
    );
    assert!(peak < 4 * MAX_LINE_BYTES, "{peak} bytes");
    let empty = read_interval_log_from("e.hlog", Cursor::new(log(&[])));
    assert!(matches!(empty, Err(HlogError::Empty { .. })));
}

#[derive(Debug, Clone)]
enum Mutation {
    Flip(prop::sample::Index, u8),
    Truncate(prop::sample::Index),
    /// A header field (payload length, digits, lowest, highest) set to a value.
    Field(usize, u64),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let value = prop_oneof![
        Just(0u64),
        Just(1),
        Just(u32::MAX as u64),
        Just(u64::MAX),
        Just(1 << 31),
        0u64..64,
        any::<u64>(),
    ];
    prop_oneof![
        (any::<prop::sample::Index>(), 0u8..8).prop_map(|(i, b)| Mutation::Flip(i, b)),
        any::<prop::sample::Index>().prop_map(Mutation::Truncate),
        (0usize..4, value).prop_map(|(f, v)| Mutation::Field(f, v)),
    ]
}

fn apply(b: &mut Vec<u8>, m: &Mutation) {
    let n = b.len();
    match m {
        Mutation::Flip(i, bit) if n > 0 => b[i.index(n)] ^= 1 << bit,
        Mutation::Truncate(i) if n > 0 => b.truncate(i.index(n)),
        Mutation::Field(f, v) => {
            let (at, width) = [(4, 4), (12, 4), (16, 8), (24, 8)][*f];
            if at + width <= n {
                b[at..at + width].copy_from_slice(&v.to_be_bytes()[8 - width..]);
            }
        }
        _ => {}
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    /// Mutations of the histogram (its uncompressed form, deflated again or not) and of the
    /// line's text.
    #[test]
    fn mutated_lines_read_or_fail_cleanly_within_the_bound(
        compress in any::<bool>(),
        histogram_mutations in prop::collection::vec(mutation(), 0..4),
        text_mutations in prop::collection::vec(mutation(), 0..2),
    ) {
        let _m = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
        let mut plain = encoded(false);
        for m in &histogram_mutations {
            apply(&mut plain, m);
        }
        let raw = if compress { deflated(&plain) } else { plain };
        let mut l = line(&raw).into_bytes();
        for m in text_mutations.iter().filter(|m| !matches!(m, Mutation::Field(..))) {
            apply(&mut l, m);
        }
        let mut text = log(&[]);
        text.extend(&l);
        let (result, peak) = read_measured(&text);
        prop_assert!(peak < BOUND_BYTES, "{peak} bytes: {result:?}");
        if let Err(e) = &result {
            prop_assert!(e.starts_with("crafted.hlog: "), "{e}");
        }
    }
}

#[test]
fn the_inflated_form_of_a_real_histogram_is_what_the_reader_checks() {
    // The deflated V2 form is the plain one, zlib-compressed, behind its own cookie.
    let raw = encoded(true);
    let mut plain = Vec::new();
    flate2::read::ZlibDecoder::new(&raw[8..])
        .read_to_end(&mut plain)
        .expect("inflates");
    assert_eq!(plain[..4], 0x1c84_9313u32.to_be_bytes());
}
