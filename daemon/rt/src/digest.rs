//! `sensor_digest`: a BLAKE3 hash over the deterministic content of every sensor frame (step,
//! converter codes and values, coil currents, speed, angle, status), never a wall-clock time,
//! so two runs with the same inputs can be compared by one string.
//!
//! The frames' bytes are gathered in a buffer and hashed [`BUFFER_BYTES`] at a time: BLAKE3's
//! output depends only on the byte stream, not on how it is split into updates, so the digest
//! is the one of hashing each frame on its own, and large updates let BLAKE3 hash several
//! 1 KiB chunks at once with SIMD (a 114-byte update per step costs several times more).

use rotorhil_protocol::v2::SensorFrame;
use rotorhil_protocol::{STATUS_AMB_ENABLED, STATUS_IN_CONTACT};

/// 64-bit words hashed per frame (each field on its own: no two fields folded into one word,
/// so no two different frames can hash the same words).
const WORDS: usize = 14;

/// Bytes per frame: the words and the two flags.
const FRAME_BYTES: usize = 8 * WORDS + 2;

/// Bytes handed to BLAKE3 per update: 16 chunks of 1 KiB, a whole number of chunks so every
/// update after the first starts on a chunk boundary (the SIMD path). Frames straddle updates.
pub const BUFFER_BYTES: usize = 16 * 1024;

/// Accumulates frames into the digest.
#[derive(Debug, Clone)]
pub struct SensorDigest {
    hasher: blake3::Hasher,
    /// Bytes not yet hashed (`pending` of them are valid); allocated once, in `new`.
    buffer: Box<[u8]>,
    pending: usize,
    frames: u64,
}

impl Default for SensorDigest {
    fn default() -> Self {
        Self::new()
    }
}

impl SensorDigest {
    /// An empty digest (allocates its buffer: create it before the loop starts).
    pub fn new() -> Self {
        SensorDigest {
            hasher: blake3::Hasher::new(),
            buffer: vec![0u8; BUFFER_BYTES].into_boxed_slice(),
            pending: 0,
            frames: 0,
        }
    }

    /// Adds one frame: every field's exact bits, little-endian, in a fixed order.
    pub fn update(&mut self, f: &SensorFrame) {
        let mut buf = [0u8; FRAME_BYTES];
        let (m, c, i) = (&f.sensor_m, &f.sensor_code, &f.coil_current_a);
        let words: [u64; WORDS] = [
            f.step,
            f.sim_time_ns,
            u64::from(c[0] as u32),
            u64::from(c[1] as u32),
            u64::from(c[2] as u32),
            u64::from(c[3] as u32),
            m[0].to_bits(),
            m[1].to_bits(),
            m[2].to_bits(),
            m[3].to_bits(),
            i[0].to_bits(),
            i[1].to_bits(),
            f.speed_rad_per_s.to_bits(),
            f.rotor_angle_rad.to_bits(),
        ];
        for (i, w) in words.iter().enumerate() {
            buf[8 * i..8 * i + 8].copy_from_slice(&w.to_le_bytes());
        }
        buf[8 * WORDS] = u8::from(f.status & STATUS_IN_CONTACT != 0);
        buf[8 * WORDS + 1] = u8::from(f.status & STATUS_AMB_ENABLED != 0);
        self.push(&buf);
        self.frames += 1;
    }

    /// Appends bytes to the stream, hashing the buffer whenever it is full.
    fn push(&mut self, mut bytes: &[u8]) {
        while !bytes.is_empty() {
            let room = BUFFER_BYTES - self.pending;
            let take = room.min(bytes.len());
            self.buffer[self.pending..self.pending + take].copy_from_slice(&bytes[..take]);
            self.pending += take;
            bytes = &bytes[take..];
            if self.pending == BUFFER_BYTES {
                self.hasher.update(&self.buffer);
                self.pending = 0;
            }
        }
    }

    /// Frames hashed so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The digest as 64 hex digits (of every frame so far, including those still buffered).
    pub fn hex(&self) -> String {
        let mut hasher = self.hasher.clone();
        hasher.update(&self.buffer[..self.pending]);
        hasher.finalize().to_hex().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn digest(f: &SensorFrame) -> String {
        let mut d = SensorDigest::new();
        d.update(f);
        d.hex()
    }

    fn frame(k: u64) -> SensorFrame {
        let f = k as f64;
        let mut fr = SensorFrame {
            step: k,
            sim_time_ns: k * 50_000,
            sensor_count: 4,
            axis_count: 2,
            rotor_angle_rad: f * 1e-3,
            status: if k.is_multiple_of(3) {
                STATUS_IN_CONTACT
            } else {
                0
            },
            ..SensorFrame::default()
        };
        fr.coil_current_a[0] = (f * 0.01).sin();
        fr.coil_current_a[1] = -f;
        fr
    }

    fn with_currents(x: f64, y: f64) -> SensorFrame {
        let mut f = frame(0);
        f.coil_current_a[0] = x;
        f.coil_current_a[1] = y;
        f
    }

    #[test]
    fn the_buffered_digest_is_the_hash_of_each_frame_fed_on_its_own() {
        // Frame counts around the buffer's size (frames straddle it), and a read in between.
        for frames in [0, 1, 143, 144, 145, 1000, 3 * 144 + 7] {
            let mut one_by_one = blake3::Hasher::new();
            let mut d = SensorDigest::new();
            for k in 0..frames {
                let r = frame(k);
                let mut single = SensorDigest::new();
                single.update(&r);
                one_by_one.update(&single.buffer[..single.pending]);
                d.update(&r);
                if k == frames / 2 {
                    let _ = d.hex();
                }
            }
            assert_eq!(
                d.hex(),
                one_by_one.finalize().to_hex().to_string(),
                "{frames}"
            );
            assert_eq!(d.frames(), frames);
        }
    }

    #[test]
    fn swapping_the_two_coil_currents_changes_the_digest() {
        assert_ne!(
            digest(&with_currents(0.25, -1.5)),
            digest(&with_currents(-1.5, 0.25))
        );
    }

    #[test]
    fn currents_that_fold_to_the_same_xor_word_hash_differently() {
        // The old digest hashed x ^ rotl(y, 32): these two pairs gave the same word.
        let (x, y) = (1.0f64, 2.0f64);
        let folded = x.to_bits() ^ y.to_bits().rotate_left(32);
        let other_y = 0.5f64;
        let other_x = f64::from_bits(folded ^ other_y.to_bits().rotate_left(32));
        assert_ne!(
            digest(&with_currents(x, y)),
            digest(&with_currents(other_x, other_y))
        );
    }
}
