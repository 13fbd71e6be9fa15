//! `sensor_digest`: a BLAKE3 hash over the deterministic content of every sensor frame (step,
//! converter codes and values, coil currents, speed, angle, status), never a wall-clock time,
//! so two runs with the same inputs can be compared by one string.

use rotorhil_plant::plant::SensorReadings;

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
        let mut buf = [0u8; 8 * 13 + 2];
        let words: [u64; 13] = [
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
            r.coil_current_x_a.to_bits() ^ r.coil_current_y_a.to_bits().rotate_left(32),
            r.speed_rad_per_s.to_bits(),
            r.rotor_angle_rad.to_bits(),
        ];
        for (i, w) in words.iter().enumerate() {
            buf[8 * i..8 * i + 8].copy_from_slice(&w.to_le_bytes());
        }
        buf[104] = u8::from(r.in_contact);
        buf[105] = u8::from(r.amb_enabled);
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
