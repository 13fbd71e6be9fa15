//! Opening a recording: the magic at both ends, the footer, the summary section (its CRC
//! checked) and, through its metadata index, the `rotorhil.run` and `rotorhil.summary`
//! records — all by seeking, so a replay knows the run and its events before it streams the
//! first message, without reading the data section.
//!
//! Every length read from the file is checked against the file's size and
//! [`RECORD_LENGTH_LIMIT`] before anything is allocated for it.

use std::io::{Read, Seek, SeekFrom};

use mcap::records::{op, Record};

use crate::messages::{RunInfo, Summary, FORMAT, FORMAT_2};
use crate::RecordError;

/// The longest MCAP record (or chunk, compressed or not) this reader accepts. rotorhil's
/// chunks are 1 MiB (the `mcap` writer's default) and its longest record is the summary
/// metadata (≈ 6 MB with a full event log), so 16 MiB leaves room while keeping one corrupt
/// length field from asking for more than a few times this much memory.
pub const RECORD_LENGTH_LIMIT: usize = 16 << 20;

/// The most plant states a recording may declare ([`RunInfo::state_count`]): a state message
/// is parsed into at most this many values.
pub const MAX_STATE_COUNT: usize = 1 << 20;

/// Footer record (opcode, length, 20-byte body) and end magic.
const FOOTER_AND_MAGIC: u64 = 1 + 8 + 20 + 8;

/// What [`open`] found.
pub(crate) struct Opened {
    pub file_len: u64,
    pub info: RunInfo,
    pub manifest: rotorhil_protocol::v2::Manifest,
    pub summary: Summary,
    /// The summary section's channels and chunk indexes: where a reader that seeks into the
    /// data section finds a time, and what the channels it meets there are.
    pub index: SummaryIndex,
}

/// A chunk as the summary's chunk index gives it: its messages' log time range and where it
/// starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) struct ChunkAt {
    pub start_time: u64,
    pub end_time: u64,
    pub offset: u64,
}

#[derive(Debug, Clone, Default)]
pub(crate) struct SummaryIndex {
    /// Channel id, topic and message encoding.
    pub channels: Vec<(u16, String, String)>,
    /// In file order.
    pub chunks: Vec<ChunkAt>,
}

fn content(path: &str, message: impl Into<String>) -> RecordError {
    RecordError::content(path, message)
}

fn io<'a>(path: &'a str, what: &'static str) -> impl Fn(std::io::Error) -> RecordError + 'a {
    move |source| RecordError::Io {
        path: path.to_owned(),
        what,
        source,
    }
}

fn read_at<R: Read + Seek>(
    src: &mut R,
    path: &str,
    offset: u64,
    buf: &mut [u8],
) -> Result<(), RecordError> {
    src.seek(SeekFrom::Start(offset))
        .and_then(|_| src.read_exact(buf))
        .map_err(io(path, "reading the recording"))
}

/// Checks both magics, reads the footer, verifies the summary section's CRC and reads the run
/// and summary metadata. Leaves `src` at an unspecified position.
pub(crate) fn open<R: Read + Seek>(src: &mut R, path: &str) -> Result<Opened, RecordError> {
    let file_len = src
        .seek(SeekFrom::End(0))
        .map_err(io(path, "reading the recording"))?;
    let mut magic = [0u8; 8];
    if file_len >= 8 {
        read_at(src, path, 0, &mut magic)?;
    }
    if magic != *mcap::MAGIC {
        return Err(content(
            path,
            "not an MCAP file (it does not start with the MCAP magic bytes)",
        ));
    }
    let truncated = || {
        content(
            path,
            format!(
                "truncated: the MCAP file ends after {file_len} bytes without its footer and end magic (the recording did not finish, or the file was cut)"
            ),
        )
    };
    if file_len < 8 + FOOTER_AND_MAGIC {
        return Err(truncated());
    }
    let mut tail = [0u8; FOOTER_AND_MAGIC as usize];
    let footer_at = file_len - FOOTER_AND_MAGIC;
    read_at(src, path, footer_at, &mut tail)?;
    if tail[29..] != *mcap::MAGIC {
        return Err(truncated());
    }
    let u64_at = |i: usize| u64::from_le_bytes(tail[i..i + 8].try_into().expect("8 bytes"));
    if tail[0] != op::FOOTER || u64_at(1) != 20 {
        return Err(content(
            path,
            format!(
                "corrupt MCAP data: no footer record at byte {footer_at}, before the end magic"
            ),
        ));
    }
    let summary_start = u64_at(9);
    let summary_crc = u32::from_le_bytes(tail[25..29].try_into().expect("4 bytes"));
    if summary_start == 0 {
        return Err(content(
            path,
            "no summary section (the footer says there is none): not a recording rotorhil finished",
        ));
    }
    if summary_start < 8 || summary_start > footer_at {
        return Err(content(
            path,
            format!(
                "corrupt MCAP footer: the summary section starts at byte {summary_start}, outside the file's 8..{footer_at}"
            ),
        ));
    }
    if summary_crc != 0 {
        // The CRC covers the summary section and the footer up to the CRC field.
        let calculated = crc_of(src, path, summary_start, footer_at + 1 + 8 + 16)?;
        if calculated != summary_crc {
            return Err(content(
                path,
                format!(
                    "corrupt MCAP summary section (bytes {summary_start}..{footer_at}): its CRC is {calculated:#010x}, the footer says {summary_crc:#010x}"
                ),
            ));
        }
    }
    let (indexes, index) = summary_records(src, path, summary_start, footer_at)?;
    let find = |name: &str| indexes.iter().rev().find(|m| m.name == name);
    let run = find("rotorhil.run")
        .ok_or_else(|| content(path, "not a rotorhil recording: no rotorhil.run metadata"))?;
    let run_json = metadata_json(src, path, run, summary_start)?;
    let info: RunInfo = serde_json::from_str(&run_json)
        .map_err(|e| content(path, format!("the run metadata is not valid: {e}")))?;
    if info.format != FORMAT && info.format != FORMAT_2 {
        return Err(content(
            path,
            format!(
                "format {:?}; this rotorhil reads {FORMAT:?} and {FORMAT_2:?}",
                info.format
            ),
        ));
    }
    if info.state_every_steps == 0 {
        return Err(content(
            path,
            "the run metadata's state_every_steps is 0 (at least 1)",
        ));
    }
    let manifest = info
        .manifest
        .to_manifest()
        .map_err(|e| content(path, format!("the run's manifest is not valid: {e}")))?;
    if info.state_count > MAX_STATE_COUNT {
        return Err(content(
            path,
            format!(
                "the run metadata declares {} plant states, more than the {MAX_STATE_COUNT} a recording may have",
                info.state_count
            ),
        ));
    }
    let done = find("rotorhil.summary")
        .ok_or_else(|| content(path, "no rotorhil.summary: the recording did not finish"))?;
    let summary_json = metadata_json(src, path, done, summary_start)?;
    let mut summary: Summary = serde_json::from_str(&summary_json)
        .map_err(|e| content(path, format!("the summary metadata is not valid: {e}")))?;
    // The log keeps the names events gave (`x`, `amb2_y`); resolved against the run's own
    // manifest here, every reader compares channels and axes by index, as the loop did.
    let names = rotorhil_plant::fault::FaultNames::of(&manifest);
    for e in &mut summary.events {
        if !e.event.resolve_names_quietly(&names) {
            return Err(content(
                path,
                format!(
                    "the event of step {} names a channel or axis the run's manifest does not have ({names:?}): {:?}",
                    e.step, e.event
                ),
            ));
        }
    }
    Ok(Opened {
        file_len,
        info,
        manifest,
        summary,
        index,
    })
}

/// CRC32 of bytes `start..end`, read in blocks.
fn crc_of<R: Read + Seek>(
    src: &mut R,
    path: &str,
    start: u64,
    end: u64,
) -> Result<u32, RecordError> {
    let mut hasher = crc32fast::Hasher::new();
    let mut buf = vec![0u8; 64 << 10];
    let mut at = start;
    src.seek(SeekFrom::Start(start))
        .map_err(io(path, "reading the recording"))?;
    while at < end {
        let n = ((end - at) as usize).min(buf.len());
        src.read_exact(&mut buf[..n])
            .map_err(io(path, "reading the summary section"))?;
        hasher.update(&buf[..n]);
        at += n as u64;
    }
    Ok(hasher.finalize())
}

/// The summary section's metadata index, channel and chunk index records, found by walking
/// the section's records (each length checked against the section; only those bodies are
/// read, each at most 64 KiB).
fn summary_records<R: Read + Seek>(
    src: &mut R,
    path: &str,
    start: u64,
    end: u64,
) -> Result<(Vec<mcap::records::MetadataIndex>, SummaryIndex), RecordError> {
    let mut indexes = Vec::new();
    let mut index = SummaryIndex::default();
    let mut at = start;
    while at < end {
        let bad = |why: String| {
            content(
                path,
                format!("corrupt MCAP summary section: the record at byte {at} {why}"),
            )
        };
        if end - at < 9 {
            return Err(bad("is cut off".to_owned()));
        }
        let mut head = [0u8; 9];
        read_at(src, path, at, &mut head)?;
        let len = u64::from_le_bytes(head[1..].try_into().expect("8 bytes"));
        if len > end - at - 9 {
            return Err(bad(format!(
                "claims {len} bytes, the section has {} left",
                end - at - 9
            )));
        }
        let wanted = [op::METADATA_INDEX, op::CHANNEL, op::CHUNK_INDEX];
        if wanted.contains(&head[0]) {
            if len > 1 << 16 {
                return Err(bad(format!(
                    "is a {len}-byte record (opcode {:#04x})",
                    head[0]
                )));
            }
            let mut body = vec![0u8; len as usize];
            src.read_exact(&mut body)
                .map_err(io(path, "reading the summary section"))?;
            if head[0] == op::CHUNK_INDEX {
                // The four fixed fields first: times and offset are all a seek needs.
                if body.len() < 32 {
                    return Err(bad("is a chunk index cut off".to_owned()));
                }
                let u = |i: usize| u64::from_le_bytes(body[i..i + 8].try_into().expect("8"));
                index.chunks.push(ChunkAt {
                    start_time: u(0),
                    end_time: u(8),
                    offset: u(16),
                });
            } else {
                crate::record_check::lengths_fit(head[0], &body)
                    .map_err(|e| bad(format!("is corrupt: {e}")))?;
                match mcap::parse_record(head[0], &body) {
                    Ok(Record::MetadataIndex(m)) => indexes.push(m),
                    Ok(Record::Channel(c)) => {
                        index.channels.push((c.id, c.topic, c.message_encoding))
                    }
                    _ => return Err(bad("does not parse".to_owned())),
                }
            }
        }
        at += 9 + len;
    }
    index.chunks.sort_by_key(|c| c.offset);
    Ok((indexes, index))
}

/// Reads what `buf` can hold (or less at the end), retrying interrupted reads.
pub(crate) fn read_some<R: Read>(src: &mut R, buf: &mut [u8]) -> std::io::Result<usize> {
    loop {
        match src.read(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
            other => return other,
        }
    }
}

/// The `json` entry of the metadata record an index points at, its offset and length checked.
fn metadata_json<R: Read + Seek>(
    src: &mut R,
    path: &str,
    index: &mcap::records::MetadataIndex,
    data_end: u64,
) -> Result<String, RecordError> {
    let bad = |why: String| {
        content(
            path,
            format!(
                "corrupt MCAP metadata index for {:?} (offset {}, length {}): {why}",
                index.name, index.offset, index.length
            ),
        )
    };
    if index.length < 9 || index.length > RECORD_LENGTH_LIMIT as u64 {
        return Err(bad(format!(
            "a metadata record is 9 to {RECORD_LENGTH_LIMIT} bytes"
        )));
    }
    if index.offset < 8
        || index
            .offset
            .checked_add(index.length)
            .is_none_or(|e| e > data_end)
    {
        return Err(bad(format!(
            "the record does not lie in the data section (bytes 8..{data_end})"
        )));
    }
    let mut record = vec![0u8; index.length as usize];
    read_at(src, path, index.offset, &mut record)?;
    let len = u64::from_le_bytes(record[1..9].try_into().expect("8 bytes"));
    if record[0] != op::METADATA || len != index.length - 9 {
        return Err(bad(
            "there is no metadata record of that length there".to_owned()
        ));
    }
    crate::record_check::lengths_fit(op::METADATA, &record[9..]).map_err(&bad)?;
    match mcap::parse_record(op::METADATA, &record[9..]) {
        Ok(Record::Metadata(m)) if m.name == index.name => {
            Ok(m.metadata.get("json").cloned().unwrap_or_default())
        }
        Ok(_) => Err(bad("the record there has another name".to_owned())),
        Err(e) => Err(bad(format!("the record there does not parse: {e}"))),
    }
}
