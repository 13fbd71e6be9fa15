//! `sensor_digest`: a BLAKE3 hash over the deterministic content of every protocol-2 sensor
//! frame — step, time, status, the counts in use, the manifest id, speed, angle, and the sensor
//! values, converter codes and coil currents in use — never the run id or the publish time,
//! so two runs with the same inputs can be compared by one string.
//!
//! Only the array entries in use are hashed (the counts are hashed first, so frames with
//! different counts cannot hash the same bytes): the RK-4 frame hashes 104 bytes, not the
//! frame's 312. Each field keeps its own bytes (no two folded together).
//!
//! The frames' bytes are gathered in a buffer and hashed [`BUFFER_BYTES`] at a time: BLAKE3's
//! output depends only on the byte stream, not on how it is split into updates, so the digest
//! is the one of hashing each frame on its own, and large updates let BLAKE3 hash several
//! 1 KiB chunks at once with SIMD (a ~100-byte update per step costs several times more).

use rotorhil_protocol::v2::{SensorFrame, MAX_AXES, MAX_SENSORS};

/// Bytes of a frame's fixed part: step, time (8 each), status (2), the two counts (1 each),
/// the manifest id (4), speed and angle (8 each).
const HEADER_BYTES: usize = 8 + 8 + 2 + 1 + 1 + 4 + 8 + 8;

/// The most bytes one frame adds: the header, every sensor's value (8) and code (4), and every
/// axis's current (8).
const MAX_FRAME_BYTES: usize = HEADER_BYTES + 12 * MAX_SENSORS + 8 * MAX_AXES;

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

    /// Adds one frame: every deterministic field's exact bits, little-endian, in a fixed
    /// order; of the arrays, the entries in use.
    #[inline]
    pub fn update(&mut self, f: &SensorFrame) {
        let mut buf = [0u8; MAX_FRAME_BYTES];
        buf[0..8].copy_from_slice(&f.step.to_le_bytes());
        buf[8..16].copy_from_slice(&f.sim_time_ns.to_le_bytes());
        buf[16..18].copy_from_slice(&f.status.to_le_bytes());
        buf[18] = f.sensor_count;
        buf[19] = f.axis_count;
        buf[20..24].copy_from_slice(&f.manifest_id.to_le_bytes());
        buf[24..32].copy_from_slice(&f.speed_rad_per_s.to_bits().to_le_bytes());
        buf[32..40].copy_from_slice(&f.rotor_angle_rad.to_bits().to_le_bytes());
        let (values, codes, currents) = (f.sensors_m(), f.codes(), f.currents_a());
        let mut n = HEADER_BYTES;
        for (dst, v) in buf[n..].chunks_exact_mut(8).zip(values) {
            dst.copy_from_slice(&v.to_bits().to_le_bytes());
        }
        n += 8 * values.len();
        for (dst, c) in buf[n..].chunks_exact_mut(4).zip(codes) {
            dst.copy_from_slice(&c.to_le_bytes());
        }
        n += 4 * codes.len();
        for (dst, i) in buf[n..].chunks_exact_mut(8).zip(currents) {
            dst.copy_from_slice(&i.to_bits().to_le_bytes());
        }
        n += 8 * currents.len();
        self.push(&buf[..n]);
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
    use rotorhil_protocol::{STATUS_AMB_ENABLED, STATUS_IN_CONTACT};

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
        for frames in [0, 1, 156, 157, 158, 1000, 3 * 157 + 7] {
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
    fn the_run_id_publish_time_and_unused_entries_are_not_hashed_but_the_counts_are() {
        let base = frame(7);
        let mut other = base;
        other.run_id = 0xdead_beef;
        other.publish_monotonic_ns = 123_456;
        other.sensor_m[9] = 1.0;
        other.sensor_code[15] = -3;
        other.coil_current_a[7] = 2.0;
        assert_eq!(digest(&base), digest(&other));
        let mut fewer = base;
        fewer.sensor_count = 3;
        assert_ne!(digest(&base), digest(&fewer));
        let mut manifest = base;
        manifest.manifest_id = 1;
        assert_ne!(digest(&base), digest(&manifest));
        let mut status = base;
        status.status ^= STATUS_AMB_ENABLED;
        assert_ne!(digest(&base), digest(&status));
        // The RK-4 frame: 40 header bytes, 4 × 12 sensor bytes and 2 × 8 current bytes.
        let mut d = SensorDigest::new();
        d.update(&base);
        assert_eq!(d.pending, 104);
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
