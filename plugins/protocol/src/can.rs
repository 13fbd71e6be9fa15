//! The CAN mapping of protocol version 2, for any rig: the frames of a step are laid out from
//! the manifest's counts ([`Counts`]: up to [`v2::MAX_SENSORS`] sensors and [`v2::MAX_AXES`]
//! axes). `config/rotorhil.dbc` is generated from a rig's manifest by [`crate::dbc`]
//! (`rotorhil dbc`), and a test decodes this codec's frames with it, signal by signal.
//!
//! Three layouts, 11-bit identifiers, all signals little-endian:
//! - **CAN FD** ([`ID_SENSOR_FD`]`+p`, [`ID_COMMAND_FD`]`+p`): full-precision `f64` values in
//!   [`Counts::fd_parts`] 64-byte frames per step, each with the step in its header (so a
//!   receiver sees a torn step), and the command in [`Counts::command_fd_parts`] frames. A
//!   controller over CAN FD gives the same run, bit for bit, as one over shared memory.
//! - **Classic CAN** ([`ID_SENSOR_CLASSIC`]`+g`, [`ID_CURRENT_CLASSIC`]`+g`, [`ID_COMMAND`]`+g`,
//!   8 bytes each): raw converter codes, two channels per frame, and scaled 16-bit currents (0.1
//!   mA) and speed (0.25 rpm), two axes per frame; currents are quantised, so such a run
//!   differs in the last bits.
//! - **CAN FD, packed** ([`ID_SENSOR_PACKED_FD`], 64 bytes): for a real bus that cannot carry a
//!   frame per step, the raw codes of the last `n` steps (all channels) in one frame sent
//!   every `n` steps ([`Counts::max_packed_samples`] of them fit); the controller filters all
//!   `n` samples and answers the newest.
//!
//! Steps travel truncated (32 bits on FD, 16 on classic) and are widened again next to the
//! receiver's own step by [`widen_step`].
//!
//! **Start handshake** ([`ID_HELLO_MANIFEST`] then [`ID_HELLO`] from the daemon, [`ID_HELLO_REPLY`]
//! from the controller, 8-byte classic frames on every layout): CAN has no connection, so before
//! step 0 the daemon sends the pair every [`HELLO_PERIOD_MS`] ms: the manifest's id and counts,
//! then the protocol version, layout, stride and run id, until a controller of that manifest
//! echoes the run id, or `--connect-timeout-s` passes. A controller checks the manifest id
//! against its own (it has no manifest service: it builds the manifest from the rig file) and
//! refuses another. Every frame that has a `version` byte is refused by a receiver of another
//! version, and counted.
//!
//! `docs/protocol-can.md` has the whole wire protocol from the DBC's point of view.

mod commands;
mod sensors;

pub use commands::{
    command_fd_len, decode_command_part, encode_command, CommandAssembler, CommandPart,
    CommandPayloads, MAX_COMMAND_FRAMES,
};
pub use sensors::{encode_sensors, PackedSample, SensorDecoder, SensorPayloads, MAX_SENSOR_FRAMES};

use crate::v2;

/// The protocol version of every CAN frame here: [`v2::PROTOCOL_VERSION`].
pub const PROTOCOL_VERSION: u8 = v2::PROTOCOL_VERSION as u8;

/// Classic sensor codes, two channels per frame: `0x100 + g`, `g` < [`MAX_SENSOR_GROUPS`].
pub const ID_SENSOR_CLASSIC: u16 = 0x100;
/// Classic coil currents (two axes per frame) and speed: `0x108 + g`, `g` < [`MAX_CURRENT_GROUPS`].
pub const ID_CURRENT_CLASSIC: u16 = 0x108;
/// CAN FD sensor values, 64 bytes: `0x110 + p`, `p` < [`MAX_FD_PARTS`].
pub const ID_SENSOR_FD: u16 = 0x110;
/// The last few steps' sensor codes in one CAN FD frame.
pub const ID_SENSOR_PACKED_FD: u16 = 0x118;
/// The manifest the daemon runs (8 bytes, classic), sent just before every [`ID_HELLO`].
pub const ID_HELLO_MANIFEST: u16 = 0x1FE;
/// The daemon's start announcement (8 bytes, classic), see [`Hello`].
pub const ID_HELLO: u16 = 0x1FF;
/// Classic command, two axes per frame: `0x200 + g`, `g` < [`MAX_CURRENT_GROUPS`].
pub const ID_COMMAND: u16 = 0x200;
/// CAN FD command, up to 7 axes per frame: `0x210 + p`, `p` < [`MAX_COMMAND_FD_PARTS`].
pub const ID_COMMAND_FD: u16 = 0x210;
/// A controller's answer to a HELLO (8 bytes, classic), echoing its run id.
pub const ID_HELLO_REPLY: u16 = 0x2FF;

/// Classic sensor frames at most: 16 channels, two per frame.
pub const MAX_SENSOR_GROUPS: usize = v2::MAX_SENSORS.div_ceil(2);
/// Classic current (and command) frames at most: 8 axes, two per frame.
pub const MAX_CURRENT_GROUPS: usize = v2::MAX_AXES.div_ceil(2);
/// `f64` values in one CAN FD frame after its 8-byte header.
pub const FD_VALUES_PER_FRAME: usize = 7;
/// CAN FD sensor frames per step at most: 16 + 8 + 1 values, 7 per frame.
pub const MAX_FD_PARTS: usize = (v2::MAX_SENSORS + v2::MAX_AXES + 1).div_ceil(FD_VALUES_PER_FRAME);
/// CAN FD command frames at most: 8 axes, 7 per frame.
pub const MAX_COMMAND_FD_PARTS: usize = v2::MAX_AXES.div_ceil(FD_VALUES_PER_FRAME);
/// The most samples a packed frame holds (a bound on every rig; see [`Counts::max_packed_samples`]).
pub const MAX_PACKED_SAMPLES: usize = 7;

/// How often the daemon repeats its HELLO while it waits for a controller (ms).
pub const HELLO_PERIOD_MS: u64 = 100;
/// [`Hello::layout`]: full-precision CAN FD sensor frames every published step.
pub const HELLO_LAYOUT_FD: u8 = 0;
/// [`Hello::layout`]: classic sensor and current frames every published step.
pub const HELLO_LAYOUT_CLASSIC: u8 = 1;
/// [`Hello::layout`]: packed CAN FD sensor codes.
pub const HELLO_LAYOUT_PACKED: u8 = 2;

/// Classic-CAN current resolution (A per bit): ±3.2767 A in an `i16`.
pub const CURRENT_A_PER_BIT: f64 = 1e-4;
/// Classic-CAN speed resolution (rpm per bit): 0–16 383.75 rpm in a `u16`.
pub const SPEED_RPM_PER_BIT: f64 = 0.25;

/// Which frames go on the bus (one per run, announced in the HELLO).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// CAN FD: [`Counts::fd_parts`] 64-byte sensor frames, full precision.
    Fd,
    /// Classic CAN: codes two channels per frame, scaled currents two axes per frame.
    Classic,
    /// CAN FD: the codes of the last `n` steps in one 64-byte frame every `n` steps.
    Packed,
}

impl Layout {
    /// The `HELLO_LAYOUT_*` byte.
    pub fn hello_byte(self) -> u8 {
        match self {
            Layout::Fd => HELLO_LAYOUT_FD,
            Layout::Classic => HELLO_LAYOUT_CLASSIC,
            Layout::Packed => HELLO_LAYOUT_PACKED,
        }
    }

    /// Whether its frames (and commands) are CAN FD frames.
    pub fn is_fd(self) -> bool {
        self != Layout::Classic
    }
}

/// The channel counts a run's frames are laid out for: the manifest's `sensor_count` and
/// `axis_count`, at most [`v2::MAX_SENSORS`] and [`v2::MAX_AXES`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Counts {
    pub sensors: usize,
    pub axes: usize,
}

impl Counts {
    /// The counts of `m` (clamped to a frame's).
    pub fn of(m: &v2::Manifest) -> Self {
        Counts {
            sensors: usize::from(m.sensor_count).min(v2::MAX_SENSORS),
            axes: usize::from(m.axis_count).min(v2::MAX_AXES),
        }
    }

    /// `f64` values of a CAN FD step: every sensor, every coil current, the speed.
    pub fn fd_values(&self) -> usize {
        self.sensors + self.axes + 1
    }

    /// CAN FD sensor frames per step (1 for 4 sensors and 2 axes, 4 for 16 and 8).
    pub fn fd_parts(&self) -> usize {
        self.fd_values().div_ceil(FD_VALUES_PER_FRAME)
    }

    /// Classic sensor frames per step (at least one: it carries the status and version).
    pub fn sensor_groups(&self) -> usize {
        self.sensors.div_ceil(2).max(1)
    }

    /// Classic current frames per step (at least one: it carries the speed).
    pub fn current_groups(&self) -> usize {
        self.axes.div_ceil(2).max(1)
    }

    /// CAN FD command frames per answer.
    pub fn command_fd_parts(&self) -> usize {
        self.axes.div_ceil(FD_VALUES_PER_FRAME).max(1)
    }

    /// Samples a packed frame holds: 2 bytes per channel in 56, at most [`MAX_PACKED_SAMPLES`].
    pub fn max_packed_samples(&self) -> usize {
        (56 / (2 * self.sensors.max(1))).min(MAX_PACKED_SAMPLES)
    }
}

/// A CAN payload: identifier, length and data (the first `len` bytes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanPayload {
    pub id: u16,
    pub len: usize,
    pub data: [u8; 64],
}

impl CanPayload {
    /// An all-zero payload of `len` bytes (at most 64).
    pub const fn new(id: u16, len: usize) -> Self {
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
    /// Not one of the identifiers this decoder reads (or a part beyond the run's counts).
    UnknownId(u16),
    /// The payload is shorter than the layout.
    TooShort {
        id: u16,
        len: usize,
        expected: usize,
    },
    /// Another protocol version.
    WrongVersion { id: u16, version: u8 },
    /// A count field that does not fit: a packed frame of no samples (outside the FINAL
    /// frame) or more than fit, an FD part count other than the run's.
    BadCount { id: u16, count: usize },
    /// A command whose axis count is not the run's (the manifest's).
    WrongAxisCount { id: u16, axis_count: u8 },
    /// A command longer than its layout.
    TooLong {
        id: u16,
        len: usize,
        expected: usize,
    },
}

pub(crate) fn u16_at(d: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([d[at], d[at + 1]])
}

pub(crate) fn i16_at(d: &[u8], at: usize) -> i16 {
    i16::from_le_bytes([d[at], d[at + 1]])
}

pub(crate) fn u32_at(d: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}

pub(crate) fn f64_at(d: &[u8], at: usize) -> f64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[at..at + 8]);
    f64::from_le_bytes(b)
}

pub(crate) fn need(id: u16, d: &[u8], expected: usize) -> Result<(), DecodeError> {
    if d.len() < expected {
        return Err(DecodeError::TooShort {
            id,
            len: d.len(),
            expected,
        });
    }
    Ok(())
}

pub(crate) fn check_version(id: u16, version: u8) -> Result<(), DecodeError> {
    if version != PROTOCOL_VERSION {
        return Err(DecodeError::WrongVersion { id, version });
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

/// Saturating `f64 → i16` of `value / per_bit`, rounded (NaN is 0).
pub(crate) fn scaled_i16(value: f64, per_bit: f64) -> i16 {
    let v = libm::round(value / per_bit);
    if v.is_nan() {
        0
    } else {
        v.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// A converter code saturated to 16 bits (the classic and packed frames carry 16).
pub(crate) fn code_i16(code: i32) -> i16 {
    code.clamp(i16::MIN.into(), i16::MAX.into()) as i16
}

/// The daemon's start announcement, `0x1FF`, 8 bytes: `version` (byte 0), `layout` (byte 1,
/// `HELLO_LAYOUT_*`), `stride_steps` (byte 2: steps between two sensor frames, the divider or
/// packing), byte 3 zero, `run_id` (bytes 4–7; new for every daemon run). The same bytes as
/// version 1's HELLO, so a version-1 controller reads the version and refuses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Hello {
    pub layout: u8,
    pub stride_steps: u8,
    pub run_id: u32,
}

/// The HELLO payload.
pub fn encode_hello(h: &Hello) -> CanPayload {
    let mut p = CanPayload::new(ID_HELLO, 8);
    p.data[0] = PROTOCOL_VERSION;
    p.data[1] = h.layout;
    p.data[2] = h.stride_steps;
    p.put(4, &h.run_id.to_le_bytes());
    p
}

/// Decodes a HELLO; another protocol version is refused.
pub fn decode_hello(d: &[u8]) -> Result<Hello, DecodeError> {
    need(ID_HELLO, d, 8)?;
    check_version(ID_HELLO, d[0])?;
    Ok(Hello {
        layout: d[1],
        stride_steps: d[2],
        run_id: u32_at(d, 4),
    })
}

/// The manifest a daemon runs, as its `0x1FE` frame announces it just before each HELLO:
/// `version` (byte 0), `sensor_count` (1), `axis_count` (2), byte 3 zero, `manifest_id` (4–7,
/// [`v2::Manifest::id`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HelloManifest {
    pub sensor_count: u8,
    pub axis_count: u8,
    pub manifest_id: u32,
}

impl HelloManifest {
    /// What a daemon running `m` announces.
    pub fn of(m: &v2::Manifest) -> Self {
        HelloManifest {
            sensor_count: m.sensor_count,
            axis_count: m.axis_count,
            manifest_id: m.id,
        }
    }
}

/// The HELLO_MANIFEST payload.
pub fn encode_hello_manifest(h: &HelloManifest) -> CanPayload {
    let mut p = CanPayload::new(ID_HELLO_MANIFEST, 8);
    p.data[0] = PROTOCOL_VERSION;
    p.data[1] = h.sensor_count;
    p.data[2] = h.axis_count;
    p.put(4, &h.manifest_id.to_le_bytes());
    p
}

/// Decodes a HELLO_MANIFEST; another protocol version is refused.
pub fn decode_hello_manifest(d: &[u8]) -> Result<HelloManifest, DecodeError> {
    need(ID_HELLO_MANIFEST, d, 8)?;
    check_version(ID_HELLO_MANIFEST, d[0])?;
    Ok(HelloManifest {
        sensor_count: d[1],
        axis_count: d[2],
        manifest_id: u32_at(d, 4),
    })
}

/// A controller's HELLO_REPLY, `0x2FF`, 8 bytes: `version` (byte 0), bytes 1–3 zero, the
/// HELLO's `run_id` (bytes 4–7).
pub fn encode_hello_reply(run_id: u32) -> CanPayload {
    let mut p = CanPayload::new(ID_HELLO_REPLY, 8);
    p.data[0] = PROTOCOL_VERSION;
    p.put(4, &run_id.to_le_bytes());
    p
}

/// Decodes a HELLO_REPLY to its run id; another protocol version is refused.
pub fn decode_hello_reply(d: &[u8]) -> Result<u32, DecodeError> {
    need(ID_HELLO_REPLY, d, 8)?;
    check_version(ID_HELLO_REPLY, d[0])?;
    Ok(u32_at(d, 4))
}

/// Bits on the wire of one frame, worst case with stuff bits: classic CAN
/// `47 + 8n + ⌊(34 + 8n − 1)/4⌋` (ISO 11898 with 11-bit ids, interframe space included); CAN FD
/// as arbitration bits at the nominal rate plus data-phase bits (with the 17/21-bit CRC and
/// fixed stuff bits) at the data rate.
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

/// The bus time of one published step of `layout` with `counts`: its sensor frames and one
/// answer (s).
pub fn step_bus_time_s(layout: Layout, counts: Counts, nominal: f64, data: f64) -> f64 {
    match layout {
        Layout::Fd | Layout::Packed => {
            let sensor_frames = if layout == Layout::Fd {
                counts.fd_parts()
            } else {
                1
            };
            let mut t = sensor_frames as f64 * frame_time_s(64, true, nominal, data);
            let mut left = counts.axes;
            for _ in 0..counts.command_fd_parts() {
                let k = left.min(FD_VALUES_PER_FRAME);
                left -= k;
                t += frame_time_s(command_fd_len(k), true, nominal, data);
            }
            t
        }
        Layout::Classic => {
            let frames = counts.sensor_groups() + 2 * counts.current_groups();
            frames as f64 * frame_time_s(8, false, nominal, data)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hello_and_its_reply_round_trip_and_check_the_version() {
        let h = Hello {
            layout: HELLO_LAYOUT_PACKED,
            stride_steps: 4,
            run_id: 0xdead_beef,
        };
        let p = encode_hello(&h);
        assert_eq!((p.id, p.len, p.data[0]), (ID_HELLO, 8, 2));
        assert_eq!(decode_hello(p.bytes()), Ok(h));
        let r = encode_hello_reply(h.run_id);
        assert_eq!((r.id, r.len), (ID_HELLO_REPLY, 8));
        assert_eq!(decode_hello_reply(r.bytes()), Ok(0xdead_beef));
        let m = HelloManifest {
            sensor_count: 6,
            axis_count: 4,
            manifest_id: 0x1234_5678,
        };
        let mp = encode_hello_manifest(&m);
        assert_eq!((mp.id, mp.len), (ID_HELLO_MANIFEST, 8));
        assert_eq!(decode_hello_manifest(mp.bytes()), Ok(m));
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

    /// A version-1 daemon's HELLO (the same bytes with version 1) is refused by its version,
    /// and a version-1 controller's reply too.
    #[test]
    fn version_1_hellos_and_replies_are_refused_by_their_version() {
        let mut v1 = encode_hello(&Hello {
            layout: HELLO_LAYOUT_FD,
            stride_steps: 1,
            run_id: 7,
        });
        v1.data[0] = 1;
        assert_eq!(
            decode_hello(v1.bytes()),
            Err(DecodeError::WrongVersion {
                id: ID_HELLO,
                version: 1
            })
        );
        let mut reply = encode_hello_reply(7);
        reply.data[0] = 1;
        assert_eq!(
            decode_hello_reply(reply.bytes()),
            Err(DecodeError::WrongVersion {
                id: ID_HELLO_REPLY,
                version: 1
            })
        );
    }

    #[test]
    fn the_counts_give_the_frames_of_a_step() {
        let rk4 = Counts {
            sensors: 4,
            axes: 2,
        };
        assert_eq!(
            (
                rk4.fd_parts(),
                rk4.sensor_groups(),
                rk4.current_groups(),
                rk4.command_fd_parts(),
                rk4.max_packed_samples()
            ),
            (1, 2, 1, 1, 7)
        );
        let full = Counts {
            sensors: v2::MAX_SENSORS,
            axes: v2::MAX_AXES,
        };
        assert_eq!(
            (
                full.fd_parts(),
                full.sensor_groups(),
                full.current_groups(),
                full.command_fd_parts(),
                full.max_packed_samples()
            ),
            (MAX_FD_PARTS, MAX_SENSOR_GROUPS, MAX_CURRENT_GROUPS, 2, 1)
        );
        assert_eq!(
            (MAX_FD_PARTS, MAX_SENSOR_GROUPS, MAX_CURRENT_GROUPS),
            (4, 8, 4)
        );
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
