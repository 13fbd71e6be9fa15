//! Protocol version 2: one frame for any rig, and the manifest that names its channels.
//!
//! Version 1 hard-coded the thesis rig (AMB and disk probes, x and y; two coil currents).
//! Version 2 carries fixed-size arrays, [`MAX_SENSORS`] sensor channels and [`MAX_AXES`] current
//! axes, with the counts in use in the header, and a [`Manifest`] the daemon publishes once per
//! run that says what each channel is: name, station, direction, converter scaling, and which
//! AMB axis it is the position sensor of. A controller reads the manifest and then indexes the
//! frame's arrays; it never assumes a channel layout.
//!
//! # Why 16 and 8
//! An industrial five-axis AMB machine has two radial bearings (four current axes) and one
//! thrust bearing (one axis): 5 of 8, leaving room for a third radial bearing (7). Its position
//! sensors are one x–y pair beside each radial bearing (4), an axial probe (1), often a
//! redundant set (another 5), and measurement probes at a disk or coupling (2): 12 of 16. The
//! frame stays fixed-size (zero-copy over shared memory, a fixed C struct, a fixed number of
//! CAN FD frames) at 312 bytes; a frame with room for 64 channels would cost 5× the bytes per
//! step for channels no rig we know of has.
//!
//! # Layout rules
//! Every field is naturally aligned; the structs have no implicit padding (the `reserved`
//! fields are explicit and zero), so the C header's structs have the same offsets (checked).
//! Unused array entries are zero.
//!
//! # The manifest id
//! [`Manifest::id`] is a CRC-32 of the manifest's bytes with the id field zero. Every
//! [`SensorFrame`] carries it in `manifest_id`, so a controller can check that the frames it
//! reads belong to the manifest it read (a daemon restarted with another rig changes it).

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_derive_macros::ZeroCopySend;
#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

/// Version of the frames and the manifest of this module.
pub const PROTOCOL_VERSION: u16 = 2;
/// Sensor channels a frame can carry.
pub const MAX_SENSORS: usize = 16;
/// Current axes a frame can carry.
pub const MAX_AXES: usize = 8;
/// Bytes of a channel or rig name (UTF-8, NUL-padded; a name of exactly this length has no NUL).
pub const NAME_LEN: usize = 24;
/// [`SensorChannel::axis`] / [`AxisChannel::sensor`]: no such link.
pub const NO_INDEX: u8 = 0xFF;
/// [`SensorChannel::kind`] / [`AxisChannel::kind`]: a radial direction in the x–y plane at
/// `angle_rad` from x towards y.
pub const KIND_RADIAL: u8 = 0;
/// [`SensorChannel::kind`] / [`AxisChannel::kind`]: along the rotor axis (z). Reserved: the
/// plant does not model axial dynamics yet.
pub const KIND_AXIAL: u8 = 1;

/// What the daemon publishes at every step (312 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("rotorhil::SensorFrame::v2")
)]
pub struct SensorFrame {
    /// [`PROTOCOL_VERSION`].
    pub version: u16,
    /// `STATUS_*` bits (the same bits as version 1).
    pub status: u16,
    /// The daemon's run: random, nonzero, new at every daemon start (0 from a transport that
    /// has none). Not part of the plant: never in the digest.
    pub run_id: u32,
    /// The step `k` this frame samples.
    pub step: u64,
    /// `k · step_ns`: simulated time (ns).
    pub sim_time_ns: u64,
    /// The daemon's `CLOCK_MONOTONIC` when it published the frame (ns); for latency only, never
    /// in the digest.
    pub publish_monotonic_ns: u64,
    /// Entries of `sensor_m` / `sensor_code` in use (the manifest's `sensor_count`).
    pub sensor_count: u8,
    /// Entries of `coil_current_a` in use (the manifest's `axis_count`).
    pub axis_count: u8,
    /// Zero.
    pub reserved: u16,
    /// [`Manifest::id`] of the run's manifest.
    pub manifest_id: u32,
    /// Spin speed (rad/s).
    pub speed_rad_per_s: f64,
    /// Rotor angle in [0, 2π) (rad).
    pub rotor_angle_rad: f64,
    /// Each sensor channel's displacement as converted by its ADC (m), in manifest order.
    pub sensor_m: [f64; MAX_SENSORS],
    /// Each sensor channel's raw converter code (signed), in manifest order.
    pub sensor_code: [i32; MAX_SENSORS],
    /// The control current each amplifier delivers (A), in manifest axis order.
    pub coil_current_a: [f64; MAX_AXES],
}

impl Default for SensorFrame {
    fn default() -> Self {
        SensorFrame {
            version: PROTOCOL_VERSION,
            status: 0,
            run_id: 0,
            step: 0,
            sim_time_ns: 0,
            publish_monotonic_ns: 0,
            sensor_count: 0,
            axis_count: 0,
            reserved: 0,
            manifest_id: 0,
            speed_rad_per_s: 0.0,
            rotor_angle_rad: 0.0,
            sensor_m: [0.0; MAX_SENSORS],
            sensor_code: [0; MAX_SENSORS],
            coil_current_a: [0.0; MAX_AXES],
        }
    }
}

impl SensorFrame {
    /// The displacements in use (m).
    pub fn sensors_m(&self) -> &[f64] {
        &self.sensor_m[..usize::from(self.sensor_count).min(MAX_SENSORS)]
    }

    /// The converter codes in use.
    pub fn codes(&self) -> &[i32] {
        &self.sensor_code[..usize::from(self.sensor_count).min(MAX_SENSORS)]
    }

    /// The coil currents in use (A).
    pub fn currents_a(&self) -> &[f64] {
        &self.coil_current_a[..usize::from(self.axis_count).min(MAX_AXES)]
    }
}

/// What a controller sends back (88 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("rotorhil::CommandFrame::v2")
)]
pub struct CommandFrame {
    /// [`PROTOCOL_VERSION`].
    pub version: u16,
    /// Entries of `current_a` the controller set: must equal the manifest's `axis_count`.
    pub axis_count: u8,
    /// Zero.
    pub reserved: [u8; 5],
    /// The sensor step this command answers.
    pub answers_step: u64,
    /// The controller's `CLOCK_MONOTONIC` when it sent the command (ns); for latency only.
    pub send_monotonic_ns: u64,
    /// Control-current command of each axis (A), in manifest axis order; unused entries zero.
    pub current_a: [f64; MAX_AXES],
}

impl Default for CommandFrame {
    fn default() -> Self {
        CommandFrame {
            version: PROTOCOL_VERSION,
            axis_count: 0,
            reserved: [0; 5],
            answers_step: 0,
            send_monotonic_ns: 0,
            current_a: [0.0; MAX_AXES],
        }
    }
}

impl CommandFrame {
    /// A command of this protocol version for the axes in `currents_a` (at most [`MAX_AXES`];
    /// more are cut off, and `axis_count` then says [`MAX_AXES`]).
    pub fn new(answers_step: u64, currents_a: &[f64], send_monotonic_ns: u64) -> Self {
        let n = currents_a.len().min(MAX_AXES);
        let mut current_a = [0.0; MAX_AXES];
        current_a[..n].copy_from_slice(&currents_a[..n]);
        CommandFrame {
            version: PROTOCOL_VERSION,
            axis_count: n as u8,
            reserved: [0; 5],
            answers_step,
            send_monotonic_ns,
            current_a,
        }
    }

    /// The currents in use (A).
    pub fn currents_a(&self) -> &[f64] {
        &self.current_a[..usize::from(self.axis_count).min(MAX_AXES)]
    }
}

/// One sensor channel of the manifest (64 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("rotorhil::SensorChannel::v2")
)]
pub struct SensorChannel {
    /// E.g. `amb_x`: UTF-8, NUL-padded ([`name_str`]).
    pub name: [u8; NAME_LEN],
    /// The rotor station it measures at (1-based, as in the rotor file).
    pub station: u16,
    /// [`KIND_RADIAL`] or [`KIND_AXIAL`].
    pub kind: u8,
    /// Converter resolution (bits); 0 = no converter (the value is not quantised).
    pub adc_bits: u8,
    /// The AMB axis (index into [`Manifest::axes`]) this channel is the position sensor of, or
    /// [`NO_INDEX`].
    pub axis: u8,
    /// Zero.
    pub reserved: [u8; 11],
    /// Direction of a radial channel: angle from x towards y (rad); x = 0, y = π/2.
    pub angle_rad: f64,
    /// Metres per converter code: `sensor_m = sensor_code × metres_per_code` (0 without a
    /// converter).
    pub metres_per_code: f64,
    /// Full scale of the converter, ± (m).
    pub range_m: f64,
}

/// One current axis of the manifest (48 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("rotorhil::AxisChannel::v2")
)]
pub struct AxisChannel {
    /// E.g. `amb_x`: UTF-8, NUL-padded ([`name_str`]).
    pub name: [u8; NAME_LEN],
    /// The rotor station its force acts at (1-based).
    pub station: u16,
    /// [`KIND_RADIAL`] or [`KIND_AXIAL`].
    pub kind: u8,
    /// Index of its bearing among the rig's AMBs (0-based, in rig-file order).
    pub bearing: u8,
    /// Index of its position sensor in [`Manifest::sensors`], or [`NO_INDEX`].
    pub sensor: u8,
    /// Zero.
    pub reserved: [u8; 3],
    /// Direction of a radial axis: angle from x towards y (rad).
    pub angle_rad: f64,
    /// The largest control current magnitude the daemon accepts (A): its amplifier's limit.
    pub current_limit_a: f64,
}

/// What the channels of a run's frames are (1 448 bytes). The daemon publishes it once per run
/// before the first frame; `rotorhil describe` prints it; recordings carry it.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("rotorhil::Manifest::v2")
)]
pub struct Manifest {
    /// [`PROTOCOL_VERSION`].
    pub version: u16,
    /// Entries of `sensors` in use.
    pub sensor_count: u8,
    /// Entries of `axes` in use.
    pub axis_count: u8,
    /// CRC-32 of the manifest with this field zero ([`Manifest::with_id`]).
    pub id: u32,
    /// The plant's fixed step (ns).
    pub step_ns: u64,
    /// The rig's name (UTF-8, NUL-padded).
    pub rig_name: [u8; NAME_LEN],
    pub sensors: [SensorChannel; MAX_SENSORS],
    pub axes: [AxisChannel; MAX_AXES],
}

impl Default for SensorChannel {
    fn default() -> Self {
        SensorChannel {
            name: [0; NAME_LEN],
            station: 0,
            kind: KIND_RADIAL,
            adc_bits: 0,
            axis: NO_INDEX,
            reserved: [0; 11],
            angle_rad: 0.0,
            metres_per_code: 0.0,
            range_m: 0.0,
        }
    }
}

impl Default for AxisChannel {
    fn default() -> Self {
        AxisChannel {
            name: [0; NAME_LEN],
            station: 0,
            kind: KIND_RADIAL,
            bearing: 0,
            sensor: NO_INDEX,
            reserved: [0; 3],
            angle_rad: 0.0,
            current_limit_a: 0.0,
        }
    }
}

impl Default for Manifest {
    fn default() -> Self {
        Manifest {
            version: PROTOCOL_VERSION,
            sensor_count: 0,
            axis_count: 0,
            id: 0,
            step_ns: 0,
            rig_name: [0; NAME_LEN],
            sensors: [SensorChannel::default(); MAX_SENSORS],
            axes: [AxisChannel::default(); MAX_AXES],
        }
    }
}

/// Why a name does not fit a manifest.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum NameError {
    /// Longer than [`NAME_LEN`] bytes.
    TooLong { len: usize },
    /// Empty, or with a NUL byte.
    Invalid,
}

/// `name` as a NUL-padded field.
pub fn name_field(name: &str) -> Result<[u8; NAME_LEN], NameError> {
    let b = name.as_bytes();
    if b.len() > NAME_LEN {
        return Err(NameError::TooLong { len: b.len() });
    }
    if b.is_empty() || b.contains(&0) {
        return Err(NameError::Invalid);
    }
    let mut out = [0; NAME_LEN];
    out[..b.len()].copy_from_slice(b);
    Ok(out)
}

/// The name in a NUL-padded field ("" if it is not UTF-8).
pub fn name_str(field: &[u8; NAME_LEN]) -> &str {
    let end = field.iter().position(|&c| c == 0).unwrap_or(NAME_LEN);
    core::str::from_utf8(&field[..end]).unwrap_or("")
}

impl Manifest {
    /// The sensor channels in use.
    pub fn sensors(&self) -> &[SensorChannel] {
        &self.sensors[..usize::from(self.sensor_count).min(MAX_SENSORS)]
    }

    /// The current axes in use.
    pub fn axes(&self) -> &[AxisChannel] {
        &self.axes[..usize::from(self.axis_count).min(MAX_AXES)]
    }

    /// The index of the sensor channel called `name`.
    pub fn sensor_index(&self, name: &str) -> Option<usize> {
        self.sensors()
            .iter()
            .position(|c| name_str(&c.name) == name)
    }

    /// The index of the current axis called `name`.
    pub fn axis_index(&self, name: &str) -> Option<usize> {
        self.axes().iter().position(|c| name_str(&c.name) == name)
    }

    /// The rig's name.
    pub fn rig_name(&self) -> &str {
        name_str(&self.rig_name)
    }

    /// The CRC-32 of this manifest's bytes with `id` zero.
    pub fn compute_id(&self) -> u32 {
        let mut m = *self;
        m.id = 0;
        let mut h = crc32fast::Hasher::new();
        m.hash_bytes(&mut h);
        h.finalize()
    }

    /// This manifest with its `id` set.
    pub fn with_id(mut self) -> Self {
        self.id = self.compute_id();
        self
    }

    /// Feeds every field, in layout order and little-endian, to `h` (no padding exists, so
    /// this is the struct's bytes on a little-endian machine; written out field by field so
    /// no `unsafe` byte view is needed).
    fn hash_bytes(&self, h: &mut crc32fast::Hasher) {
        h.update(&self.version.to_le_bytes());
        h.update(&[self.sensor_count, self.axis_count]);
        h.update(&self.id.to_le_bytes());
        h.update(&self.step_ns.to_le_bytes());
        h.update(&self.rig_name);
        for s in &self.sensors {
            h.update(&s.name);
            h.update(&s.station.to_le_bytes());
            h.update(&[s.kind, s.adc_bits, s.axis]);
            h.update(&s.reserved);
            h.update(&s.angle_rad.to_le_bytes());
            h.update(&s.metres_per_code.to_le_bytes());
            h.update(&s.range_m.to_le_bytes());
        }
        for a in &self.axes {
            h.update(&a.name);
            h.update(&a.station.to_le_bytes());
            h.update(&[a.kind, a.bearing, a.sensor]);
            h.update(&a.reserved);
            h.update(&a.angle_rad.to_le_bytes());
            h.update(&a.current_limit_a.to_le_bytes());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{align_of, offset_of, size_of};

    #[test]
    fn the_structs_have_the_documented_sizes_and_no_padding() {
        assert_eq!(size_of::<SensorFrame>(), 312);
        assert_eq!(size_of::<CommandFrame>(), 88);
        assert_eq!(size_of::<SensorChannel>(), 64);
        assert_eq!(size_of::<AxisChannel>(), 48);
        assert_eq!(size_of::<Manifest>(), 40 + 64 * MAX_SENSORS + 48 * MAX_AXES);
        assert_eq!(size_of::<Manifest>(), 1448);
        // No implicit padding: the fields' sizes add up to the struct's.
        assert_eq!(
            offset_of!(SensorFrame, coil_current_a) + 8 * MAX_AXES,
            size_of::<SensorFrame>()
        );
        assert_eq!(offset_of!(SensorFrame, sensor_m), 56);
        assert_eq!(offset_of!(SensorFrame, sensor_code), 56 + 8 * MAX_SENSORS);
        assert_eq!(offset_of!(CommandFrame, current_a), 24);
        assert_eq!(offset_of!(SensorChannel, angle_rad), 40);
        assert_eq!(offset_of!(AxisChannel, angle_rad), 32);
        assert_eq!(offset_of!(Manifest, sensors), 40);
        assert_eq!(align_of::<Manifest>(), 8);
    }

    #[test]
    fn names_round_trip_and_bad_names_are_refused() {
        let f = name_field("amb_x").expect("name");
        assert_eq!(name_str(&f), "amb_x");
        let full = "abcdefghijklmnopqrstuvwx";
        assert_eq!(name_str(&name_field(full).expect("24 bytes")), full);
        assert_eq!(
            name_field("abcdefghijklmnopqrstuvwxy"),
            Err(NameError::TooLong { len: 25 })
        );
        assert_eq!(name_field(""), Err(NameError::Invalid));
        assert_eq!(name_field("a\0b"), Err(NameError::Invalid));
    }

    #[test]
    fn the_id_covers_every_channel_field() {
        let mut m = Manifest {
            sensor_count: 1,
            axis_count: 1,
            step_ns: 50_000,
            ..Manifest::default()
        };
        m.sensors[0].name = name_field("amb_x").expect("name");
        m.axes[0].name = name_field("amb_x").expect("name");
        let m = m.with_id();
        assert_eq!(m.id, m.compute_id());
        assert_ne!(m.id, 0);
        let mut other = m;
        other.sensors[0].range_m = 1e-3;
        assert_ne!(other.compute_id(), m.id);
        let mut other = m;
        other.axes[0].current_limit_a = 3.0;
        assert_ne!(other.compute_id(), m.id);
        assert_eq!(m.sensor_index("amb_x"), Some(0));
        assert_eq!(m.axis_index("amb_y"), None);
    }

    #[test]
    fn commands_carry_their_axis_count() {
        let c = CommandFrame::new(7, &[0.1, -0.2, 0.3], 5);
        assert_eq!(c.axis_count, 3);
        assert_eq!(c.currents_a(), &[0.1, -0.2, 0.3]);
        assert_eq!(c.current_a[3], 0.0);
        let many = [1.0; MAX_AXES + 2];
        assert_eq!(
            usize::from(CommandFrame::new(0, &many, 0).axis_count),
            MAX_AXES
        );
    }
}
