//! The CAN mapping of the frames, written once here and in `config/rotorhil.dbc` (a test checks
//! the two against each other signal by signal, so `candump` + cantools/SavvyCAN users decode
//! the same values).
//!
//! Two layouts, 11-bit identifiers, all signals little-endian:
//! - **CAN FD** (`0x110` sensors in 64 bytes, `0x210` command in 24 bytes): full-precision
//!   `f64` values, so a controller over CAN FD gives the same run, bit for bit, as one over
//!   shared memory.
//! - **Classic CAN** (`0x100`–`0x102` sensors, `0x200` command, 8 bytes each): raw ADC codes
//!   and scaled 16-bit integers (currents in 0.1 mA, speed in 0.25 rpm), which fit a 1 Mbit/s
//!   bus at a divided rate; currents are quantised, so such a run differs in the last bits.
//!
//! - **CAN FD, packed** (`0x111`, 64 bytes): for a real bus that cannot carry a frame per
//!   step, the raw ADC codes of the last `n ≤ 7` steps (AMB and disk, x and y) in one frame
//!   sent every `n` steps; the controller filters all `n` samples and answers the newest.
//!
//! Steps travel truncated (32 bits on FD, 16 on classic) and are widened again next to the
//! receiver's own step by [`widen_step`].
//!
//! - **Start handshake** (`0x1FF` HELLO from the daemon, `0x2FF` HELLO_REPLY from the
//!   controller, 8 bytes each, classic frames on every layout): CAN has no connection, so before
//!   step 0 the daemon sends a HELLO every [`HELLO_PERIOD_MS`] ms naming the protocol version,
//!   the layout, the steps between two sensor frames and a run id, until a controller echoes
//!   the run id, or `--connect-timeout-s` passes. Either start order works, and a controller
//!   that sees a new run id knows the daemon restarted (steps begin again at 0).
//!
//! `docs/protocol-can.md` has the whole wire protocol from the DBC's point of view.

use crate::{CommandFrame, SensorFrame, PROTOCOL_VERSION, STATUS_FINAL};

/// Sensor frame, CAN FD, 64 bytes.
pub const ID_SENSOR_FD: u16 = 0x110;
/// Command frame, CAN FD, 24 bytes.
pub const ID_COMMAND_FD: u16 = 0x210;
/// The last few steps' sensor codes in one frame, CAN FD.
pub const ID_SENSOR_PACKED_FD: u16 = 0x111;
/// The most samples a packed frame holds: 8 header bytes plus 8 per sample in 64.
pub const MAX_PACKED_SAMPLES: usize = 7;
/// AMB sensor codes, classic CAN.
pub const ID_SENSOR_AMB: u16 = 0x100;
/// Disk probe codes, classic CAN.
pub const ID_SENSOR_DISK: u16 = 0x101;
/// Coil currents and speed, classic CAN.
pub const ID_SENSOR_COIL: u16 = 0x102;
/// Command, classic CAN.
pub const ID_COMMAND: u16 = 0x200;
/// The daemon's start announcement (8 bytes, classic), see [`Hello`].
pub const ID_HELLO: u16 = 0x1FF;
/// A controller's answer to a HELLO (8 bytes, classic), echoing its run id.
pub const ID_HELLO_REPLY: u16 = 0x2FF;
/// How often the daemon repeats its HELLO while it waits for a controller (ms).
pub const HELLO_PERIOD_MS: u64 = 100;
/// Length of a CAN FD command: longer FD frames on the command id are refused.
pub const COMMAND_FD_LEN: usize = 24;
/// [`Hello::layout`]: one full-precision CAN FD sensor frame per published step.
pub const HELLO_LAYOUT_FD: u8 = 0;
/// [`Hello::layout`]: three classic sensor frames per published step.
pub const HELLO_LAYOUT_CLASSIC: u8 = 1;
/// [`Hello::layout`]: packed CAN FD sensor codes.
pub const HELLO_LAYOUT_PACKED: u8 = 2;

/// Classic-CAN current resolution (A per bit): ±3.2767 A in an `i16`.
pub const CURRENT_A_PER_BIT: f64 = 1e-4;
/// Classic-CAN speed resolution (rpm per bit): 0–16 383.75 rpm in a `u16`.
pub const SPEED_RPM_PER_BIT: f64 = 0.25;

/// A CAN payload: identifier, length and data (the first `len` bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanPayload {
    pub id: u16,
    pub len: usize,
    pub data: [u8; 64],
}

impl CanPayload {
    fn new(id: u16, len: usize) -> Self {
        CanPayload {
            id,
            len,
            data: [0; 64],
        }
    }

    /// The payload's bytes.
    pub fn bytes(&self) -> &[u8] {
        &self.data[..self.len]
    }

    fn put(&mut self, at: usize, bytes: &[u8]) {
        self.data[at..at + bytes.len()].copy_from_slice(bytes);
    }
}

/// Why a CAN payload was not a valid frame.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DecodeError {
    /// Not one of the identifiers this decoder reads.
    UnknownId(u16),
    /// The payload is shorter than the layout.
    TooShort {
        id: u16,
        len: usize,
        expected: usize,
    },
    /// Another protocol version.
    WrongVersion { id: u16, version: u8 },
    /// A packed frame claiming no samples (outside the FINAL frame) or more than fit.
    BadCount { id: u16, count: usize },
    /// A command longer than its layout (an FD command of more than 24 bytes).
    TooLong {
        id: u16,
        len: usize,
        expected: usize,
    },
}

fn u16_at(d: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([d[at], d[at + 1]])
}

fn i16_at(d: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([d[at], d[at + 1]])
}

fn u32_at(d: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}

fn f64_at(d: &[u8], at: usize) -> f64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[at..at + 8]);
    f64::from_le_bytes(b)
}

fn need(id: u16, d: &[u8], expected: usize) -> Result<(), DecodeError> {
    if d.len() < expected {
        return Err(DecodeError::TooShort {
            id,
            len: d.len(),
            expected,
        });
    }
    Ok(())
}

/// The full step nearest to `reference` whose low `bits` bits are `truncated`.
pub fn widen_step(truncated: u64, bits: u32, reference: u64) -> u64 {
    let modulus = 1u64 << bits;
    let half = modulus / 2;
    let base = reference & !(modulus - 1);
    let candidate = base | (truncated & (modulus - 1));
    if candidate > reference.saturating_add(half) && candidate >= modulus {
        candidate - modulus
    } else if candidate + half < reference {
        candidate + modulus
    } else {
        candidate
    }
}

/// Saturating `f64 → i16` of `value / per_bit`, rounded.
fn scaled_i16(value: f64, per_bit: f64) -> i16 {
    let v = libm::round(value / per_bit);
    if v.is_nan() {
        0
    } else {
        v.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// The sensor frame as one CAN FD payload (64 bytes).
pub fn encode_sensor_fd(f: &SensorFrame) -> CanPayload {
    let mut p = CanPayload::new(ID_SENSOR_FD, 64);
    p.put(0, &(f.step as u32).to_le_bytes());
    p.put(4, &f.status.to_le_bytes());
    p.data[6] = f.version as u8;
    for (i, v) in [
        f.amb_x_m,
        f.amb_y_m,
        f.disk_x_m,
        f.disk_y_m,
        f.coil_current_x_a,
        f.coil_current_y_a,
        f.speed_rad_per_s,
    ]
    .iter()
    .enumerate()
    {
        p.put(8 + 8 * i, &v.to_le_bytes());
    }
    p
}

/// Decodes a CAN FD sensor payload; `reference_step` widens the step.
pub fn decode_sensor_fd(d: &[u8], reference_step: u64) -> Result<SensorFrame, DecodeError> {
    need(ID_SENSOR_FD, d, 64)?;
    if u16::from(d[6]) != PROTOCOL_VERSION {
        return Err(DecodeError::WrongVersion {
            id: ID_SENSOR_FD,
            version: d[6],
        });
    }
    Ok(SensorFrame {
        version: PROTOCOL_VERSION,
        status: u16_at(d, 4),
        step: widen_step(u64::from(u32_at(d, 0)), 32, reference_step),
        amb_x_m: f64_at(d, 8),
        amb_y_m: f64_at(d, 16),
        disk_x_m: f64_at(d, 24),
        disk_y_m: f64_at(d, 32),
        coil_current_x_a: f64_at(d, 40),
        coil_current_y_a: f64_at(d, 48),
        speed_rad_per_s: f64_at(d, 56),
        ..SensorFrame::default()
    })
}

/// One step's raw converter codes in a packed frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PackedSample {
    pub amb_x_code: i16,
    pub amb_y_code: i16,
    pub disk_x_code: i16,
    pub disk_y_code: i16,
}

impl PackedSample {
    /// The codes of a sensor frame, saturated to 16 bits.
    pub fn of(f: &SensorFrame) -> Self {
        let c = |v: i32| v.clamp(i16::MIN.into(), i16::MAX.into()) as i16;
        PackedSample {
            amb_x_code: c(f.amb_x_code),
            amb_y_code: c(f.amb_y_code),
            disk_x_code: c(f.disk_x_code),
            disk_y_code: c(f.disk_y_code),
        }
    }
}

/// A packed sensor frame: the samples of steps `step − count + 1 ..= step`, oldest first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PackedSensors {
    /// The newest sample's step.
    pub step: u64,
    pub status: u16,
    pub count: usize,
    pub samples: [PackedSample; MAX_PACKED_SAMPLES],
}

impl PackedSensors {
    /// The samples that are present, oldest first.
    pub fn samples(&self) -> &[PackedSample] {
        &self.samples[..self.count]
    }
}

/// Packs `samples` (oldest first, at most [`MAX_PACKED_SAMPLES`]; extra ones are ignored) whose
/// newest is of `step` into one CAN FD payload. Unused sample slots are zero; no samples (count
/// 0) is for the FINAL frame only.
pub fn encode_sensor_packed(step: u64, status: u16, samples: &[PackedSample]) -> CanPayload {
    let n = samples.len().min(MAX_PACKED_SAMPLES);
    let mut p = CanPayload::new(ID_SENSOR_PACKED_FD, 64);
    p.put(0, &(step as u32).to_le_bytes());
    p.put(4, &status.to_le_bytes());
    p.data[6] = PROTOCOL_VERSION as u8;
    p.data[7] = n as u8;
    for (i, s) in samples[..n].iter().enumerate() {
        let at = 8 + 8 * i;
        p.put(at, &s.amb_x_code.to_le_bytes());
        p.put(at + 2, &s.amb_y_code.to_le_bytes());
        p.put(at + 4, &s.disk_x_code.to_le_bytes());
        p.put(at + 6, &s.disk_y_code.to_le_bytes());
    }
    p
}

/// Decodes a packed payload; `reference_step` widens the step. A count above
/// [`MAX_PACKED_SAMPLES`] is refused, and so is 0 except in the FINAL frame (which carries no
/// samples: every sample the daemon sensed went out in an earlier frame or was never published).
pub fn decode_sensor_packed(d: &[u8], reference_step: u64) -> Result<PackedSensors, DecodeError> {
    need(ID_SENSOR_PACKED_FD, d, 8)?;
    if u16::from(d[6]) != PROTOCOL_VERSION {
        return Err(DecodeError::WrongVersion {
            id: ID_SENSOR_PACKED_FD,
            version: d[6],
        });
    }
    let count = usize::from(d[7]);
    let status = u16_at(d, 4);
    if (count == 0 && status & STATUS_FINAL == 0) || count > MAX_PACKED_SAMPLES {
        return Err(DecodeError::BadCount {
            id: ID_SENSOR_PACKED_FD,
            count,
        });
    }
    need(ID_SENSOR_PACKED_FD, d, 8 + 8 * count)?;
    let mut samples = [PackedSample::default(); MAX_PACKED_SAMPLES];
    for (i, s) in samples[..count].iter_mut().enumerate() {
        let at = 8 + 8 * i;
        *s = PackedSample {
            amb_x_code: i16_at(d, at),
            amb_y_code: i16_at(d, at + 2),
            disk_x_code: i16_at(d, at + 4),
            disk_y_code: i16_at(d, at + 6),
        };
    }
    Ok(PackedSensors {
        step: widen_step(u64::from(u32_at(d, 0)), 32, reference_step),
        status,
        count,
        samples,
    })
}

/// The sensor frame as three classic CAN payloads (8 bytes each).
pub fn encode_sensor_classic(f: &SensorFrame) -> [CanPayload; 3] {
    let step = (f.step as u16).to_le_bytes();
    let mut amb = CanPayload::new(ID_SENSOR_AMB, 8);
    amb.put(0, &step);
    amb.put(
        2,
        &(f.amb_x_code.clamp(i16::MIN.into(), i16::MAX.into()) as i16).to_le_bytes(),
    );
    amb.put(
        4,
        &(f.amb_y_code.clamp(i16::MIN.into(), i16::MAX.into()) as i16).to_le_bytes(),
    );
    amb.data[6] = f.status as u8;
    amb.data[7] = f.version as u8;
    let mut disk = CanPayload::new(ID_SENSOR_DISK, 8);
    disk.put(0, &step);
    disk.put(
        2,
        &(f.disk_x_code.clamp(i16::MIN.into(), i16::MAX.into()) as i16).to_le_bytes(),
    );
    disk.put(
        4,
        &(f.disk_y_code.clamp(i16::MIN.into(), i16::MAX.into()) as i16).to_le_bytes(),
    );
    let mut coil = CanPayload::new(ID_SENSOR_COIL, 8);
    coil.put(0, &step);
    coil.put(
        2,
        &scaled_i16(f.coil_current_x_a, CURRENT_A_PER_BIT).to_le_bytes(),
    );
    coil.put(
        4,
        &scaled_i16(f.coil_current_y_a, CURRENT_A_PER_BIT).to_le_bytes(),
    );
    let rpm = f.speed_rad_per_s * 60.0 / core::f64::consts::TAU;
    let speed = libm::round(rpm / SPEED_RPM_PER_BIT).clamp(0.0, f64::from(u16::MAX)) as u16;
    coil.put(6, &speed.to_le_bytes());
    [amb, disk, coil]
}

/// The command as a CAN FD payload (24 bytes, full precision).
pub fn encode_command_fd(c: &CommandFrame) -> CanPayload {
    let mut p = CanPayload::new(ID_COMMAND_FD, 24);
    p.put(0, &(c.answers_step as u32).to_le_bytes());
    p.data[4] = c.version as u8;
    p.put(8, &c.current_x_a.to_le_bytes());
    p.put(16, &c.current_y_a.to_le_bytes());
    p
}

/// The command as a classic CAN payload (8 bytes, currents in 0.1 mA).
pub fn encode_command_classic(c: &CommandFrame) -> CanPayload {
    let mut p = CanPayload::new(ID_COMMAND, 8);
    p.put(0, &(c.answers_step as u16).to_le_bytes());
    p.put(
        2,
        &scaled_i16(c.current_x_a, CURRENT_A_PER_BIT).to_le_bytes(),
    );
    p.put(
        4,
        &scaled_i16(c.current_y_a, CURRENT_A_PER_BIT).to_le_bytes(),
    );
    p.data[6] = c.version as u8;
    p
}

/// Decodes a command payload of either layout; `reference_step` widens its step. An FD command
/// must be exactly 24 bytes (a longer one is refused, [`DecodeError::TooLong`]): nothing is
/// read past the layout, so a frame that does not fit it is not half-trusted.
pub fn decode_command(id: u16, d: &[u8], reference_step: u64) -> Result<CommandFrame, DecodeError> {
    match id {
        ID_COMMAND_FD => {
            need(id, d, COMMAND_FD_LEN)?;
            if d.len() > COMMAND_FD_LEN {
                return Err(DecodeError::TooLong {
                    id,
                    len: d.len(),
                    expected: COMMAND_FD_LEN,
                });
            }
            if u16::from(d[4]) != PROTOCOL_VERSION {
                return Err(DecodeError::WrongVersion { id, version: d[4] });
            }
            Ok(CommandFrame::new(
                widen_step(u64::from(u32_at(d, 0)), 32, reference_step),
                f64_at(d, 8),
                f64_at(d, 16),
                0,
            ))
        }
        ID_COMMAND => {
            need(id, d, 8)?;
            if d.len() > 8 {
                return Err(DecodeError::TooLong {
                    id,
                    len: d.len(),
                    expected: 8,
                });
            }
            if u16::from(d[6]) != PROTOCOL_VERSION {
                return Err(DecodeError::WrongVersion { id, version: d[6] });
            }
            Ok(CommandFrame::new(
                widen_step(u64::from(u16_at(d, 0)), 16, reference_step),
                f64::from(i16_at(d, 2)) * CURRENT_A_PER_BIT,
                f64::from(i16_at(d, 4)) * CURRENT_A_PER_BIT,
                0,
            ))
        }
        other => Err(DecodeError::UnknownId(other)),
    }
}

/// The daemon's start announcement, `0x1FF`, 8 bytes: `version` (byte 0), `layout` (byte 1,
/// `HELLO_LAYOUT_*`), `stride_steps` (byte 2: steps between two sensor frames, the divider or
/// packing), byte 3 zero, `run_id` (bytes 4–7, little-endian; new for every daemon run).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    pub layout: u8,
    pub stride_steps: u8,
    pub run_id: u32,
}

/// The HELLO payload (protocol version [`PROTOCOL_VERSION`]).
pub fn encode_hello(h: &Hello) -> CanPayload {
    let mut p = CanPayload::new(ID_HELLO, 8);
    p.data[0] = PROTOCOL_VERSION as u8;
    p.data[1] = h.layout;
    p.data[2] = h.stride_steps;
    p.put(4, &h.run_id.to_le_bytes());
    p
}

/// Decodes a HELLO; another protocol version is refused.
pub fn decode_hello(d: &[u8]) -> Result<Hello, DecodeError> {
    need(ID_HELLO, d, 8)?;
    if u16::from(d[0]) != PROTOCOL_VERSION {
        return Err(DecodeError::WrongVersion {
            id: ID_HELLO,
            version: d[0],
        });
    }
    Ok(Hello {
        layout: d[1],
        stride_steps: d[2],
        run_id: u32_at(d, 4),
    })
}

/// A controller's HELLO_REPLY, `0x2FF`, 8 bytes: `version` (byte 0), bytes 1–3 zero, the
/// HELLO's `run_id` (bytes 4–7).
pub fn encode_hello_reply(run_id: u32) -> CanPayload {
    let mut p = CanPayload::new(ID_HELLO_REPLY, 8);
    p.data[0] = PROTOCOL_VERSION as u8;
    p.put(4, &run_id.to_le_bytes());
    p
}

/// Decodes a HELLO_REPLY to its run id; another protocol version is refused.
pub fn decode_hello_reply(d: &[u8]) -> Result<u32, DecodeError> {
    need(ID_HELLO_REPLY, d, 8)?;
    if u16::from(d[0]) != PROTOCOL_VERSION {
        return Err(DecodeError::WrongVersion {
            id: ID_HELLO_REPLY,
            version: d[0],
        });
    }
    Ok(u32_at(d, 4))
}

/// Bits on the wire of one frame, worst case with stuff bits: classic CAN
/// `47 + 8n + ⌊(34 + 8n − 1)/4⌋` (ISO 11898 with 11-bit ids, interframe space included); CAN FD as arbitration bits at the
/// nominal rate plus data-phase bits (with the 17/21-bit CRC and fixed stuff bits) at the data
/// rate.
pub fn frame_time_s(len: usize, fd: bool, nominal_bit_rate: f64, data_bit_rate: f64) -> f64 {
    let n = len as f64;
    if !fd {
        let bits = 47.0 + 8.0 * n + libm::floor((34.0 + 8.0 * n - 1.0) / 4.0);
        return bits / nominal_bit_rate;
    }
    let crc = if len <= 16 { 17.0 } else { 21.0 };
    let data_bits = 8.0 * n + crc + libm::ceil(crc / 4.0) + 4.0 + 1.0 + 1.0;
    let arbitration_bits = 1.0 + 11.0 + 1.0 + 1.0 + 1.0 + 1.0 + 1.0 + 2.0 + 7.0 + 3.0;
    let stuffed = arbitration_bits * 1.2;
    stuffed / nominal_bit_rate + data_bits * 1.2 / data_bit_rate
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame() -> SensorFrame {
        SensorFrame {
            version: PROTOCOL_VERSION,
            status: 3,
            step: 70_000,
            amb_x_m: 1.25e-6,
            amb_y_m: -3.5e-6,
            disk_x_m: 2e-5,
            disk_y_m: -4e-4,
            amb_x_code: 41,
            amb_y_code: -115,
            disk_x_code: 655,
            disk_y_code: -13_107,
            coil_current_x_a: 0.1234,
            coil_current_y_a: -1.0,
            speed_rad_per_s: 209.43951023931956,
            ..SensorFrame::default()
        }
    }

    #[test]
    fn fd_round_trips_bit_for_bit() {
        let f = frame();
        let d = decode_sensor_fd(encode_sensor_fd(&f).bytes(), 69_990).expect("decodes");
        assert_eq!(
            (d.step, d.status, d.amb_x_m.to_bits(), d.amb_y_m.to_bits()),
            (f.step, f.status, f.amb_x_m.to_bits(), f.amb_y_m.to_bits())
        );
        let c = CommandFrame::new(123_456, 0.123456789, -2.2, 0);
        let back =
            decode_command(ID_COMMAND_FD, encode_command_fd(&c).bytes(), 123_457).expect("decodes");
        assert_eq!(
            (
                back.answers_step,
                back.current_x_a.to_bits(),
                back.current_y_a.to_bits()
            ),
            (
                c.answers_step,
                c.current_x_a.to_bits(),
                c.current_y_a.to_bits()
            )
        );
    }

    #[test]
    fn classic_command_is_quantised_to_a_tenth_of_a_milliampere() {
        let c = CommandFrame::new(70_001, 0.12346, -9.0, 0);
        let back = decode_command(ID_COMMAND, encode_command_classic(&c).bytes(), 70_002)
            .expect("decodes");
        assert_eq!(back.answers_step, 70_001);
        assert!((back.current_x_a - 0.1235).abs() < 1e-12);
        assert!(
            (back.current_y_a + 3.2768).abs() < 1e-12,
            "saturates at the i16 range"
        );
    }

    #[test]
    fn packed_samples_round_trip_and_bad_counts_are_refused() {
        let mut samples = [PackedSample::default(); 5];
        for (i, s) in (0i16..).zip(samples.iter_mut()) {
            *s = PackedSample {
                amb_x_code: 100 * i - 32_767,
                amb_y_code: -7 * i,
                disk_x_code: 32_767 - i,
                disk_y_code: i,
            };
        }
        let p = encode_sensor_packed(70_004, 2, &samples);
        assert_eq!(p.len, 64);
        let d = decode_sensor_packed(p.bytes(), 70_000).expect("decodes");
        assert_eq!((d.step, d.status, d.samples()), (70_004, 2, &samples[..]));
        let mut bad = p;
        bad.data[7] = 8;
        assert_eq!(
            decode_sensor_packed(bad.bytes(), 0),
            Err(DecodeError::BadCount {
                id: ID_SENSOR_PACKED_FD,
                count: 8
            })
        );
        assert!(matches!(
            decode_sensor_packed(&p.bytes()[..40], 0),
            Err(DecodeError::TooShort { expected: 48, .. })
        ));
        let f = SensorFrame {
            amb_x_code: 40_000,
            ..SensorFrame::default()
        };
        assert_eq!(PackedSample::of(&f).amb_x_code, i16::MAX, "saturates");
    }

    #[test]
    fn bad_payloads_are_refused() {
        assert_eq!(
            decode_command(0x7ff, &[0; 8], 0),
            Err(DecodeError::UnknownId(0x7ff))
        );
        assert!(matches!(
            decode_command(ID_COMMAND_FD, &[0; 8], 0),
            Err(DecodeError::TooShort { .. })
        ));
        let mut c = encode_command_classic(&CommandFrame::new(1, 0.0, 0.0, 0));
        c.data[6] = 9;
        assert!(matches!(
            decode_command(ID_COMMAND, c.bytes(), 1),
            Err(DecodeError::WrongVersion { version: 9, .. })
        ));
    }

    #[test]
    fn fd_commands_longer_than_24_bytes_are_refused() {
        let c = encode_command_fd(&CommandFrame::new(5, 0.1, 0.2, 0));
        let mut long = [0u8; 32];
        long[..24].copy_from_slice(c.bytes());
        assert_eq!(
            decode_command(ID_COMMAND_FD, &long, 5),
            Err(DecodeError::TooLong {
                id: ID_COMMAND_FD,
                len: 32,
                expected: 24
            })
        );
        assert!(matches!(
            decode_command(ID_COMMAND, &[0; 12], 5),
            Err(DecodeError::TooLong { expected: 8, .. })
        ));
        assert!(decode_command(ID_COMMAND_FD, c.bytes(), 5).is_ok());
    }

    #[test]
    fn the_packed_final_frame_carries_no_samples() {
        let p = encode_sensor_packed(70_003, STATUS_FINAL, &[]);
        assert_eq!(p.data[7], 0, "count");
        assert!(p.data[8..].iter().all(|&b| b == 0), "no sample bytes");
        let d = decode_sensor_packed(p.bytes(), 70_000).expect("the FINAL frame decodes");
        assert_eq!((d.step, d.count, d.samples()), (70_003, 0, &[][..]));
        // Outside the FINAL frame a count of 0 is still refused.
        let empty = encode_sensor_packed(70_003, 1, &[]);
        assert!(matches!(
            decode_sensor_packed(empty.bytes(), 70_000),
            Err(DecodeError::BadCount { count: 0, .. })
        ));
    }

    #[test]
    fn hello_and_its_reply_round_trip_and_check_the_version() {
        let h = Hello {
            layout: HELLO_LAYOUT_PACKED,
            stride_steps: 4,
            run_id: 0xdead_beef,
        };
        let p = encode_hello(&h);
        assert_eq!((p.id, p.len), (ID_HELLO, 8));
        assert_eq!(decode_hello(p.bytes()), Ok(h));
        let r = encode_hello_reply(h.run_id);
        assert_eq!((r.id, r.len), (ID_HELLO_REPLY, 8));
        assert_eq!(decode_hello_reply(r.bytes()), Ok(0xdead_beef));
        let mut bad = r;
        bad.data[0] = 9;
        assert_eq!(
            decode_hello_reply(bad.bytes()),
            Err(DecodeError::WrongVersion {
                id: ID_HELLO_REPLY,
                version: 9
            })
        );
        assert!(matches!(
            decode_hello(&p.bytes()[..4]),
            Err(DecodeError::TooShort { .. })
        ));
    }

    #[test]
    fn steps_widen_to_the_nearest_full_step() {
        assert_eq!(widen_step(65_535, 16, 65_540), 65_535);
        assert_eq!(widen_step(3, 16, 65_534), 65_539);
        assert_eq!(widen_step(10, 16, 12), 10);
        assert_eq!(widen_step(5, 32, 0), 5);
    }

    #[test]
    fn a_classic_8_byte_frame_takes_about_135_bits() {
        let t = frame_time_s(8, false, 1e6, 1e6);
        assert!((t - 135e-6).abs() < 1e-9, "{t}");
    }
}
