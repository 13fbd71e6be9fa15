//! Request lines read with a hard bound on what is buffered.
//!
//! The daemon locks its memory (`mlockall`), so every byte a client makes it buffer is locked
//! RAM: a line may be at most [`MAX_LINE_BYTES`], and the reader never holds more than that
//! plus one byte of a line, however much the client sends.

use std::io::{ErrorKind, Read};

/// The longest request line (without its newline). A request is well under 200 bytes.
pub const MAX_LINE_BYTES: usize = 64 * 1024;

/// What the next read gave.
#[derive(Debug, PartialEq, Eq)]
pub enum Next {
    /// One line, without its `\n` (or `\r\n`).
    Line(Vec<u8>),
    /// More than [`MAX_LINE_BYTES`] without a newline: the connection must be closed.
    TooLong,
    /// The client closed its side.
    Eof,
    /// The read timed out (the caller checks for stop and idleness, then reads on).
    Timeout,
}

/// Splits a byte stream into lines of at most `limit` bytes.
pub struct LineReader<R> {
    inner: R,
    buf: Vec<u8>,
    limit: usize,
    eof: bool,
}

impl<R: Read> LineReader<R> {
    pub fn new(inner: R, limit: usize) -> Self {
        LineReader {
            inner,
            buf: Vec::new(),
            limit,
            eof: false,
        }
    }

    /// Bytes held for the line being read (never more than `limit + 1`).
    pub fn buffered(&self) -> usize {
        self.buf.len()
    }

    /// Capacity of the line buffer (never more than `limit + 1`).
    pub fn capacity(&self) -> usize {
        self.buf.capacity()
    }

    /// Reads until a whole line, too long a line, end of stream, a timeout, or an error.
    pub fn next_line(&mut self) -> std::io::Result<Next> {
        loop {
            if let Some(pos) = self.buf.iter().position(|&b| b == b'\n') {
                if pos > self.limit {
                    return Ok(Next::TooLong);
                }
                let mut line: Vec<u8> = self.buf.drain(..=pos).collect();
                line.pop();
                if line.last() == Some(&b'\r') {
                    line.pop();
                }
                return Ok(Next::Line(line));
            }
            if self.buf.len() > self.limit {
                return Ok(Next::TooLong);
            }
            if self.eof {
                // A last line without its newline still counts as a line.
                if self.buf.is_empty() {
                    return Ok(Next::Eof);
                }
                return Ok(Next::Line(std::mem::take(&mut self.buf)));
            }
            // Never read past one byte more than a line may hold.
            let mut chunk = [0u8; 4096];
            let room = (self.limit + 1 - self.buf.len()).min(chunk.len());
            match self.inner.read(&mut chunk[..room]) {
                Ok(0) => self.eof = true,
                Ok(n) => {
                    let want = self.buf.len() + n;
                    if self.buf.capacity() < want {
                        let cap = want.next_power_of_two().min(self.limit + 1);
                        self.buf.reserve_exact(cap - self.buf.len());
                    }
                    self.buf.extend_from_slice(&chunk[..n]);
                }
                Err(e) if matches!(e.kind(), ErrorKind::WouldBlock | ErrorKind::TimedOut) => {
                    return Ok(Next::Timeout)
                }
                Err(e) if e.kind() == ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An endless stream of one byte, counting what was taken from it.
    struct Endless {
        byte: u8,
        taken: usize,
    }

    impl Read for Endless {
        fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
            buf.fill(self.byte);
            self.taken += buf.len();
            Ok(buf.len())
        }
    }

    #[test]
    fn lines_are_split_and_a_last_line_without_newline_counts() {
        let mut r = LineReader::new(&b"{\"a\":1}\r\n\nxyz"[..], 16);
        assert_eq!(r.next_line().unwrap(), Next::Line(b"{\"a\":1}".to_vec()));
        assert_eq!(r.next_line().unwrap(), Next::Line(Vec::new()));
        assert_eq!(r.next_line().unwrap(), Next::Line(b"xyz".to_vec()));
        assert_eq!(r.next_line().unwrap(), Next::Eof);
    }

    #[test]
    fn a_line_at_the_limit_passes_and_one_byte_more_is_too_long() {
        let ok = [vec![b'a'; 16], b"\n".to_vec()].concat();
        assert_eq!(
            LineReader::new(&ok[..], 16).next_line().unwrap(),
            Next::Line(vec![b'a'; 16])
        );
        let long = [vec![b'a'; 17], b"\n".to_vec()].concat();
        assert_eq!(
            LineReader::new(&long[..], 16).next_line().unwrap(),
            Next::TooLong
        );
    }

    #[test]
    fn an_endless_line_is_refused_after_the_limit_without_buffering_more() {
        // Issue 9 item 3: a 1 GB line grew the daemon to 1 GB of locked memory.
        let mut r = LineReader::new(
            Endless {
                byte: b'x',
                taken: 0,
            },
            MAX_LINE_BYTES,
        );
        assert_eq!(r.next_line().unwrap(), Next::TooLong);
        assert_eq!(r.buffered(), MAX_LINE_BYTES + 1);
        assert!(r.capacity() <= MAX_LINE_BYTES + 1, "{}", r.capacity());
        assert_eq!(r.inner.taken, MAX_LINE_BYTES + 1);
        assert_eq!(r.next_line().unwrap(), Next::TooLong);
        assert_eq!(r.inner.taken, MAX_LINE_BYTES + 1, "nothing more is read");
    }

    #[test]
    fn many_lines_in_one_read_never_grow_the_buffer_past_the_limit() {
        let many = b"{}\n".repeat(100_000);
        let mut r = LineReader::new(&many[..], 64);
        let mut n = 0;
        while let Next::Line(l) = r.next_line().unwrap() {
            assert_eq!(l, b"{}");
            assert!(r.capacity() <= 65);
            n += 1;
        }
        assert_eq!(n, 100_000);
    }
}
