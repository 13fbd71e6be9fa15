//! Length prefixes inside a record checked before mcap parses it: its parser reserves a
//! string's declared length up front (binrw's `reserve_exact`), so a corrupt 4-byte length in
//! a channel or metadata record would reserve up to 4 GiB whatever the record's size.

use mcap::records::op;

/// Takes `n` bytes off the front of `b`.
fn take<'a>(b: &mut &'a [u8], n: usize, what: &str) -> Result<&'a [u8], String> {
    if b.len() < n {
        return Err(format!(
            "{what} needs {n} bytes, the record has {} left",
            b.len()
        ));
    }
    let (head, rest) = b.split_at(n);
    *b = rest;
    Ok(head)
}

fn length(b: &mut &[u8], what: &str) -> Result<usize, String> {
    let bytes = take(b, 4, what)?;
    Ok(u32::from_le_bytes(bytes.try_into().expect("4 bytes")) as usize)
}

fn string(b: &mut &[u8], what: &str) -> Result<(), String> {
    let n = length(b, what)?;
    take(b, n, what).map(|_| ())
}

fn string_map(b: &mut &[u8], what: &str) -> Result<(), String> {
    let n = length(b, what)?;
    let mut map = take(b, n, what)?;
    while !map.is_empty() {
        string(&mut map, "a key")?;
        string(&mut map, "a value")?;
    }
    Ok(())
}

/// Whether every string and map of a channel, metadata or metadata-index record lies inside
/// the record (other records are left to mcap, which checks their lengths itself).
pub(crate) fn lengths_fit(opcode: u8, mut body: &[u8]) -> Result<(), String> {
    let b = &mut body;
    match opcode {
        op::CHANNEL => {
            take(b, 4, "the channel's ids")?;
            string(b, "the topic")?;
            string(b, "the message encoding")?;
            string_map(b, "the channel's metadata")
        }
        op::METADATA => {
            string(b, "the metadata's name")?;
            string_map(b, "the metadata")
        }
        op::METADATA_INDEX => {
            take(b, 16, "the offset and length")?;
            string(b, "the metadata's name")
        }
        _ => Ok(()),
    }
}
