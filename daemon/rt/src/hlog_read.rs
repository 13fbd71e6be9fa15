//! Reading HdrHistogram interval logs (`.hlog`) with every length from the file limited
//! before anything is allocated for it: a log is read one bounded line at a time, and each
//! interval's encoded histogram has its V2 header (cookie, payload length, significant
//! digits, value range, so the counts array's length) and its payload checked here before
//! hdrhistogram's deserializer sees it — a crafted 200-byte line must not allocate gigabytes
//! (hdrhistogram sizes its buffers from the header's fields as given), nor a payload make it
//! overflow. Errors name the file and the line.

use std::io::{BufRead, Read};
use std::path::Path;

use base64::Engine as _;
use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
use hdrhistogram::serialization::Deserializer;
use hdrhistogram::Histogram;

/// The longest line accepted. An interval of rotorhil's histograms (1 ns to 10 s, 3 digits:
/// 25 600 counts) is under 0.4 MB of base64 at worst, usually a few hundred bytes.
pub const MAX_LINE_BYTES: usize = 1 << 20;
/// The largest counts array a histogram may declare (8 MiB of `u64`): 4 significant digits
/// over the whole `u64` range fit, 5 digits over it (6.3 M counts) do not.
pub const MAX_COUNTS_LEN: u64 = 1 << 20;
/// The most intervals a log may hold (over a year of the daemon's 1 s intervals).
pub const MAX_INTERVALS: u64 = 50_000_000;

/// The V2 encoding's cookies (hdrhistogram's, with the word size 8 of its `| 0x10`).
const V2_COOKIE: u32 = 0x1c84_9303 | 0x10;
const V2_COMPRESSED_COOKIE: u32 = 0x1c84_9304 | 0x10;
/// Cookie, payload length, normalizing offset, digits, lowest, highest, ratio.
const V2_HEADER_BYTES: usize = 4 + 4 + 4 + 4 + 8 + 8 + 8;
/// A count or a run of zeros takes at most 9 bytes (LEB128, 64-bit, 9-byte variant).
const MAX_PAYLOAD_BYTES: u64 = MAX_COUNTS_LEN * 9;

/// One log's intervals, added into one histogram.
pub struct IntervalLog {
    pub histogram: Histogram<u64>,
    pub intervals: u64,
}

/// What is wrong with a log, and where.
#[derive(Debug, thiserror::Error)]
pub enum HlogError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: line {line}: {message}")]
    Line {
        path: String,
        line: u64,
        message: String,
    },
    #[error("{path}: no histogram intervals in this log")]
    Empty { path: String },
}

/// Reads the log at `path`.
pub fn read_interval_log(path: &Path) -> Result<IntervalLog, HlogError> {
    let name = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| HlogError::Io {
        path: name.clone(),
        source,
    })?;
    read_interval_log_from(&name, std::io::BufReader::new(file))
}

/// Reads a log from `src`, called `name` in errors.
pub fn read_interval_log_from(name: &str, mut src: impl BufRead) -> Result<IntervalLog, HlogError> {
    let mut total: Option<Histogram<u64>> = None;
    let mut intervals = 0u64;
    let mut deserializer = Deserializer::new();
    let mut line = Vec::new();
    for number in 1u64.. {
        line.clear();
        let n = (&mut src)
            .take(MAX_LINE_BYTES as u64 + 1)
            .read_until(b'\n', &mut line)
            .map_err(|source| HlogError::Io {
                path: name.to_owned(),
                source,
            })?;
        if n == 0 {
            break;
        }
        let at = |message: String| HlogError::Line {
            path: name.to_owned(),
            line: number,
            message,
        };
        if line.len() > MAX_LINE_BYTES {
            return Err(at(format!(
                "longer than {MAX_LINE_BYTES} bytes: not an interval log line"
            )));
        }
        if line.last() != Some(&b'\n') {
            line.push(b'\n');
        }
        let entry = match IntervalLogIterator::new(&line).next() {
            None => continue,
            Some(Err(e)) => return Err(at(format!("not an interval log line ({e:?})"))),
            Some(Ok(entry)) => entry,
        };
        let LogEntry::Interval(interval) = entry else {
            continue;
        };
        if intervals == MAX_INTERVALS {
            return Err(at(format!(
                "more than {MAX_INTERVALS} intervals in one log"
            )));
        }
        let h = decode_histogram(interval.encoded_histogram(), &mut deserializer)
            .map_err(|e| at(format!("interval {}: {e}", intervals + 1)))?;
        match &mut total {
            Some(t) => t
                .add(&h)
                .map_err(|e| at(format!("interval {}: adding it: {e:?}", intervals + 1)))?,
            None => total = Some(h),
        }
        intervals += 1;
    }
    let Some(histogram) = total else {
        return Err(HlogError::Empty {
            path: name.to_owned(),
        });
    };
    Ok(IntervalLog {
        histogram,
        intervals,
    })
}

fn be_u32(b: &[u8], at: usize) -> u32 {
    u32::from_be_bytes(b[at..at + 4].try_into().expect("4 bytes"))
}

fn be_u64(b: &[u8], at: usize) -> u64 {
    u64::from_be_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Decodes one interval's base64 histogram (V2, plain or deflated), its lengths checked first.
pub fn decode_histogram(
    base64_text: &str,
    deserializer: &mut Deserializer,
) -> Result<Histogram<u64>, String> {
    let raw = base64::engine::general_purpose::STANDARD
        .decode(base64_text.trim())
        .map_err(|e| format!("the histogram is not base64: {e}"))?;
    if raw.len() < 8 {
        return Err(format!("{} bytes are not an encoded histogram", raw.len()));
    }
    let plain = match be_u32(&raw, 0) {
        V2_COOKIE => raw,
        V2_COMPRESSED_COOKIE => {
            let len = be_u32(&raw, 4) as usize;
            if len > raw.len() - 8 {
                return Err(format!(
                    "the compressed histogram claims {len} bytes, {} follow",
                    raw.len() - 8
                ));
            }
            let mut plain = Vec::new();
            let limit = V2_HEADER_BYTES as u64 + MAX_PAYLOAD_BYTES;
            flate2::read::ZlibDecoder::new(&raw[8..8 + len])
                .take(limit + 1)
                .read_to_end(&mut plain)
                .map_err(|e| format!("the compressed histogram does not inflate: {e}"))?;
            if plain.len() as u64 > limit {
                return Err(format!(
                    "the compressed histogram inflates to more than {limit} bytes"
                ));
            }
            if plain.len() < 4 || be_u32(&plain, 0) != V2_COOKIE {
                return Err("the compressed histogram does not hold a V2 histogram".to_owned());
            }
            plain
        }
        cookie => {
            return Err(format!(
                "unknown histogram encoding (cookie {cookie:#010x})"
            ))
        }
    };
    check_v2(&plain)?;
    deserializer
        .deserialize(&mut plain.as_slice())
        .map_err(|e| format!("the histogram does not decode: {e}"))
}

/// Checks an uncompressed V2 histogram's header and payload: what hdrhistogram would allocate
/// (the payload buffer, the counts array) and every number its decoder would add up.
fn check_v2(b: &[u8]) -> Result<(), String> {
    if b.len() < V2_HEADER_BYTES {
        return Err(format!(
            "the histogram's header is {V2_HEADER_BYTES} bytes, {} are there",
            b.len()
        ));
    }
    let payload_len = be_u32(b, 4) as usize;
    let digits = be_u32(b, 12);
    let (low, high) = (be_u64(b, 16), be_u64(b, 24));
    let available = b.len() - V2_HEADER_BYTES;
    if payload_len > available {
        return Err(format!(
            "the histogram claims a {payload_len}-byte payload, {available} bytes follow"
        ));
    }
    if digits > 5 {
        return Err(format!(
            "{digits} significant digits (a histogram has at most 5)"
        ));
    }
    if !(1..=u64::MAX / 2).contains(&low) || high < 2 * low {
        return Err(format!(
            "the value range {low}..{high} is not valid (lowest ≥ 1, highest ≥ 2 × lowest)"
        ));
    }
    let counts = counts_len(low, high, digits as u8).ok_or_else(|| {
        format!("{digits} significant digits cannot be kept above the lowest value {low}")
    })?;
    if counts > MAX_COUNTS_LEN {
        return Err(format!(
            "the range {low}..{high} at {digits} digits needs {counts} counts, more than the {MAX_COUNTS_LEN} accepted"
        ));
    }
    // The payload: zig-zag LEB128 numbers, a count or (negative) a run of zeros; together they
    // must stay inside the counts array (hdrhistogram's decoder would negate i64::MIN).
    let mut payload = &b[V2_HEADER_BYTES..V2_HEADER_BYTES + payload_len];
    let mut index = 0u64;
    while !payload.is_empty() {
        let (value, used) = varint(payload)
            .ok_or_else(|| "the histogram's payload ends inside a number".to_owned())?;
        payload = &payload[used..];
        let n = ((value >> 1) as i64) ^ -((value & 1) as i64);
        index = index.saturating_add(if n < 0 { n.unsigned_abs() } else { 1 });
        if index > counts {
            return Err(format!(
                "the histogram's payload runs past its {counts} counts"
            ));
        }
    }
    Ok(())
}

/// One LEB128 number as HdrHistogram writes it (at most 9 bytes, the 9th taken whole).
fn varint(b: &[u8]) -> Option<(u64, usize)> {
    let mut value = 0u64;
    for (i, &byte) in b.iter().enumerate().take(9) {
        if i == 8 {
            return Some((value | (u64::from(byte) << 56), 9));
        }
        value |= u64::from(byte & 0x7f) << (7 * i);
        if byte & 0x80 == 0 {
            return Some((value, i + 1));
        }
    }
    None
}

/// The length of the counts array hdrhistogram allocates for these bounds (its
/// `new_with_bounds`), or `None` where it refuses them.
fn counts_len(low: u64, high: u64, digits: u8) -> Option<u64> {
    let largest = 2 * 10u64.pow(u32::from(digits));
    let sub_bucket_count_magnitude = 64 - (largest - 1).leading_zeros();
    let unit_magnitude = 63 - low.leading_zeros();
    if unit_magnitude + sub_bucket_count_magnitude > 63 {
        return None;
    }
    let sub_bucket_count = 1u64 << sub_bucket_count_magnitude;
    let mut smallest_untrackable = sub_bucket_count << unit_magnitude;
    let mut buckets = 1u64;
    while smallest_untrackable <= high {
        if smallest_untrackable > u64::MAX / 2 {
            buckets += 1;
            break;
        }
        smallest_untrackable <<= 1;
        buckets += 1;
    }
    Some((buckets + 1) * (sub_bucket_count / 2))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_counts_length_is_hdrhistograms() {
        for (low, high, digits) in [
            (1, 10_000_000_000, 3),
            (1, 2, 0),
            (1, u64::MAX, 2),
            (1000, 3_600_000_000_000, 4),
            (1, u64::MAX, 4),
            (7, 1 << 40, 1),
        ] {
            let h = Histogram::<u8>::new_with_bounds(low, high, digits).expect("valid");
            assert_eq!(
                counts_len(low, high, digits),
                Some(h.distinct_values() as u64),
                "{low}..{high} at {digits}"
            );
        }
    }
}
