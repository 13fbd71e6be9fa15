//! `sensor_digest`: a BLAKE3 hash over the deterministic content of every sensor frame (step,
//! converter codes and values, coil currents, speed, angle, status), never a wall-clock time,
//! so two runs with the same inputs can be compared by one string.

use rotorhil_plant::plant::SensorReadings;

/// 64-bit words hashed per frame (each field on its own: no two fields folded into one word,
/// so no two different frames can hash the same words).
const WORDS: usize = 14;

/// Accumulates frames into the digest.
#[derive(Debug, Clone, Default)]
pub struct SensorDigest {
    hasher: blake3::Hasher,
    frames: u64,
}

impl SensorDigest {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds one frame: every field's exact bits, little-endian, in a fixed order.
    pub fn update(&mut self, r: &SensorReadings) {
        let mut buf = [0u8; 8 * WORDS + 2];
        let words: [u64; WORDS] = [
            r.step,
            r.time_ns,
            u64::from(r.amb_x.code as u32),
            u64::from(r.amb_y.code as u32),
            u64::from(r.disk_x.code as u32),
            u64::from(r.disk_y.code as u32),
            r.amb_x.value_m.to_bits(),
            r.amb_y.value_m.to_bits(),
            r.disk_x.value_m.to_bits(),
            r.disk_y.value_m.to_bits(),
            r.coil_current_x_a.to_bits(),
            r.coil_current_y_a.to_bits(),
            r.speed_rad_per_s.to_bits(),
            r.rotor_angle_rad.to_bits(),
        ];
        for (i, w) in words.iter().enumerate() {
            buf[8 * i..8 * i + 8].copy_from_slice(&w.to_le_bytes());
        }
        buf[8 * WORDS] = u8::from(r.in_contact);
        buf[8 * WORDS + 1] = u8::from(r.amb_enabled);
        self.hasher.update(&buf);
        self.frames += 1;
    }

    /// Frames hashed so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// The digest as 64 hex digits.
    pub fn hex(&self) -> String {
        self.hasher.finalize().to_hex().to_string()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn digest(r: &SensorReadings) -> String {
        let mut d = SensorDigest::new();
        d.update(r);
        d.hex()
    }

    #[test]
    fn swapping_the_two_coil_currents_changes_the_digest() {
        let r = SensorReadings {
            coil_current_x_a: 0.25,
            coil_current_y_a: -1.5,
            ..SensorReadings::default()
        };
        let swapped = SensorReadings {
            coil_current_x_a: r.coil_current_y_a,
            coil_current_y_a: r.coil_current_x_a,
            ..r
        };
        assert_ne!(digest(&r), digest(&swapped));
    }

    #[test]
    fn currents_that_fold_to_the_same_xor_word_hash_differently() {
        // The old digest hashed x ^ rotl(y, 32): these two pairs gave the same word.
        let (x, y) = (1.0f64, 2.0f64);
        let folded = x.to_bits() ^ y.to_bits().rotate_left(32);
        let other_y = 0.5f64;
        let other_x = f64::from_bits(folded ^ other_y.to_bits().rotate_left(32));
        let a = SensorReadings {
            coil_current_x_a: x,
            coil_current_y_a: y,
            ..SensorReadings::default()
        };
        let b = SensorReadings {
            coil_current_x_a: other_x,
            coil_current_y_a: other_y,
            ..SensorReadings::default()
        };
        assert_ne!(digest(&a), digest(&b));
    }
}
