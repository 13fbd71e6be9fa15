//! A controller's answer on CAN: the [`v2::CommandFrame`] of `N` axis currents in one frame
//! or a few, assembled again by the daemon ([`CommandAssembler`]).
//!
//! **CAN FD**, part `p` on `0x210 + p`: the step answered (low 32 bits, bytes 0–3), version
//! (4), the command's axis count (5), bytes 6–7 zero, then the `f64` currents of axes
//! `7p … 7p + k − 1` (A); the length is the shortest CAN FD length that holds them
//! ([`command_fd_len`]: 24 bytes for two axes, 48 for four) and a receiver refuses any other.
//!
//! **Classic**, group `g` on `0x200 + g`, 8 bytes: the step (low 16 bits, 0–1), the currents
//! of axes `2g` and `2g + 1` in 0.1 mA (2–3, 4–5, `i16`, saturated), version (6), axis count (7).
//!
//! A command whose axis count is not the run's is refused ([`DecodeError::WrongAxisCount`]),
//! as over iceoryx2. A step's parts that do not all come before a part of another step are
//! dropped and counted ([`CommandAssembler::torn_commands`]).

use super::{
    check_version, f64_at, i16_at, scaled_i16, u16_at, u32_at, widen_step, CanPayload, Counts,
    DecodeError, Layout, CURRENT_A_PER_BIT, FD_VALUES_PER_FRAME, ID_COMMAND, ID_COMMAND_FD,
    MAX_COMMAND_FD_PARTS, MAX_CURRENT_GROUPS, PROTOCOL_VERSION,
};
use crate::v2::{self, MAX_AXES};

/// The most frames one command takes (classic: 8 axes, two per frame).
pub const MAX_COMMAND_FRAMES: usize = MAX_CURRENT_GROUPS;

/// The length of a CAN FD command frame carrying `axes` currents: the header and `8·axes`
/// bytes, rounded up to a CAN FD length (12, 16, 20, 24, 32, 48 or 64).
pub fn command_fd_len(axes: usize) -> usize {
    let n = 8 + 8 * axes.min(FD_VALUES_PER_FRAME);
    [8, 12, 16, 20, 24, 32, 48, 64]
        .into_iter()
        .find(|&l| l >= n)
        .unwrap_or(64)
}

/// The frames of one command, in sending order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandPayloads {
    pub count: usize,
    pub payloads: [CanPayload; MAX_COMMAND_FRAMES],
}

impl CommandPayloads {
    /// The frames, in sending order.
    pub fn as_slice(&self) -> &[CanPayload] {
        &self.payloads[..self.count]
    }
}

/// The frames of `c` in `layout` (its `axis_count` axes).
pub fn encode_command(layout: Layout, c: &v2::CommandFrame) -> CommandPayloads {
    let axes = usize::from(c.axis_count).min(MAX_AXES);
    let counts = Counts { sensors: 0, axes };
    let mut out = CommandPayloads {
        count: 0,
        payloads: [CanPayload::new(0, 0); MAX_COMMAND_FRAMES],
    };
    if layout.is_fd() {
        for part in 0..counts.command_fd_parts() {
            let first = part * FD_VALUES_PER_FRAME;
            let k = axes.saturating_sub(first).min(FD_VALUES_PER_FRAME);
            let mut p = CanPayload::new(ID_COMMAND_FD + part as u16, command_fd_len(k));
            p.put(0, &(c.answers_step as u32).to_le_bytes());
            p.data[4] = PROTOCOL_VERSION;
            p.data[5] = axes as u8;
            for j in 0..k {
                p.put(8 + 8 * j, &c.current_a[first + j].to_le_bytes());
            }
            out.payloads[part] = p;
            out.count += 1;
        }
    } else {
        for g in 0..counts.current_groups() {
            let mut p = CanPayload::new(ID_COMMAND + g as u16, 8);
            p.put(0, &(c.answers_step as u16).to_le_bytes());
            for (k, at) in [(0, 2), (1, 4)] {
                let axis = 2 * g + k;
                let a = if axis < axes { c.current_a[axis] } else { 0.0 };
                p.put(at, &scaled_i16(a, CURRENT_A_PER_BIT).to_le_bytes());
            }
            p.data[6] = PROTOCOL_VERSION;
            p.data[7] = axes as u8;
            out.payloads[g] = p;
            out.count += 1;
        }
    }
    out
}

/// One decoded command frame: some of a command's axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandPart {
    /// The step answered, widened.
    pub answers_step: u64,
    /// Which frame of the command (FD part or classic group).
    pub index: usize,
    /// The first axis it carries, and how many.
    pub first_axis: usize,
    pub count: usize,
    pub current_a: [f64; FD_VALUES_PER_FRAME],
}

/// Decodes a command frame of `id` for a run of `axes` axes; `reference_step` widens its step.
/// Nothing is read past a frame that does not fit its layout: a wrong length, version or axis
/// count is refused before any current is read.
pub fn decode_command_part(
    id: u16,
    d: &[u8],
    axes: usize,
    reference_step: u64,
) -> Result<CommandPart, DecodeError> {
    let counts = Counts { sensors: 0, axes };
    let fd_part = id
        .checked_sub(ID_COMMAND_FD)
        .map(usize::from)
        .filter(|&p| p < MAX_COMMAND_FD_PARTS);
    let classic_group = id
        .checked_sub(ID_COMMAND)
        .map(usize::from)
        .filter(|&g| g < MAX_CURRENT_GROUPS);
    let mut part = CommandPart {
        answers_step: 0,
        index: 0,
        first_axis: 0,
        count: 0,
        current_a: [0.0; FD_VALUES_PER_FRAME],
    };
    if let Some(p) = fd_part {
        super::need(id, d, 8)?;
        check_version(id, d[4])?;
        if usize::from(d[5]) != axes {
            return Err(DecodeError::WrongAxisCount {
                id,
                axis_count: d[5],
            });
        }
        if p >= counts.command_fd_parts() {
            return Err(DecodeError::UnknownId(id));
        }
        let first = p * FD_VALUES_PER_FRAME;
        let k = axes.saturating_sub(first).min(FD_VALUES_PER_FRAME);
        let expected = command_fd_len(k);
        super::need(id, d, expected)?;
        if d.len() > expected {
            return Err(DecodeError::TooLong {
                id,
                len: d.len(),
                expected,
            });
        }
        part.answers_step = widen_step(u64::from(u32_at(d, 0)), 32, reference_step);
        (part.index, part.first_axis, part.count) = (p, first, k);
        for j in 0..k {
            part.current_a[j] = f64_at(d, 8 + 8 * j);
        }
        return Ok(part);
    }
    let Some(g) = classic_group else {
        return Err(DecodeError::UnknownId(id));
    };
    super::need(id, d, 8)?;
    if d.len() > 8 {
        return Err(DecodeError::TooLong {
            id,
            len: d.len(),
            expected: 8,
        });
    }
    check_version(id, d[6])?;
    if usize::from(d[7]) != axes {
        return Err(DecodeError::WrongAxisCount {
            id,
            axis_count: d[7],
        });
    }
    if g >= counts.current_groups() {
        return Err(DecodeError::UnknownId(id));
    }
    part.answers_step = widen_step(u64::from(u16_at(d, 0)), 16, reference_step);
    let first = 2 * g;
    let k = axes.saturating_sub(first).min(2);
    (part.index, part.first_axis, part.count) = (g, first, k);
    for (j, at) in [2, 4].into_iter().enumerate().take(k) {
        part.current_a[j] = f64::from(i16_at(d, at)) * CURRENT_A_PER_BIT;
    }
    Ok(part)
}

/// Assembles a command's frames into the [`v2::CommandFrame`]: the daemon's end.
#[derive(Debug, Clone)]
pub struct CommandAssembler {
    frames: u32,
    have: u32,
    frame: v2::CommandFrame,
    /// Commands of which only some frames came before a frame of another step (dropped).
    pub torn_commands: u64,
}

impl CommandAssembler {
    /// An assembler for `layout` commands of `axes` axes.
    pub fn new(layout: Layout, axes: usize) -> Self {
        let counts = Counts { sensors: 0, axes };
        let n = if layout.is_fd() {
            counts.command_fd_parts()
        } else {
            counts.current_groups()
        };
        CommandAssembler {
            frames: (1u32 << n) - 1,
            have: 0,
            frame: v2::CommandFrame::default(),
            torn_commands: 0,
        }
    }

    /// Adds one frame; the whole command once its last frame came.
    pub fn add(&mut self, p: &CommandPart) -> Option<v2::CommandFrame> {
        if self.have != 0 && self.frame.answers_step != p.answers_step {
            self.torn_commands += 1;
            self.have = 0;
        }
        if self.have == 0 {
            self.frame = v2::CommandFrame {
                answers_step: p.answers_step,
                ..v2::CommandFrame::default()
            };
        }
        let end = (p.first_axis + p.count).min(MAX_AXES);
        self.frame.current_a[p.first_axis..end].copy_from_slice(&p.current_a[..end - p.first_axis]);
        self.frame.axis_count = self.frame.axis_count.max(end as u8);
        self.have |= 1 << p.index;
        if self.have == self.frames {
            self.have = 0;
            return Some(self.frame);
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip(layout: Layout, c: &v2::CommandFrame) -> v2::CommandFrame {
        let axes = usize::from(c.axis_count);
        let p = encode_command(layout, c);
        let mut a = CommandAssembler::new(layout, axes);
        let mut got = None;
        for (i, x) in p.as_slice().iter().enumerate() {
            let part =
                decode_command_part(x.id, x.bytes(), axes, c.answers_step + 1).expect("decodes");
            got = a.add(&part);
            assert_eq!(got.is_some(), i + 1 == p.count);
        }
        got.expect("whole")
    }

    #[test]
    fn fd_commands_round_trip_bit_for_bit_for_2_4_and_8_axes() {
        for (axes, frames, len) in [(2, 1, 24), (4, 1, 48), (MAX_AXES, 2, 64)] {
            let currents: [f64; MAX_AXES] = core::array::from_fn(|i| 0.123456789 * i as f64 - 1.1);
            let c = v2::CommandFrame::new(123_456, &currents[..axes], 0);
            let p = encode_command(Layout::Fd, &c);
            assert_eq!((p.count, p.payloads[0].len), (frames, len));
            let back = round_trip(Layout::Fd, &c);
            assert_eq!(back, c, "{axes} axes");
        }
        assert_eq!(command_fd_len(1), 16);
        assert_eq!(command_fd_len(3), 32);
    }

    #[test]
    fn classic_commands_are_quantised_to_a_tenth_of_a_milliampere() {
        let c = v2::CommandFrame::new(70_001, &[0.12346, -9.0, 0.5, 0.0, 1.0], 0);
        let back = round_trip(Layout::Classic, &c);
        assert_eq!((back.answers_step, back.axis_count), (70_001, 5));
        assert!((back.current_a[0] - 0.1235).abs() < 1e-12);
        assert!((back.current_a[1] + 3.2768).abs() < 1e-12, "saturates");
        assert!((back.current_a[4] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn wrong_lengths_versions_and_axis_counts_are_refused() {
        let c = v2::CommandFrame::new(5, &[0.1, 0.2], 0);
        let fd = encode_command(Layout::Fd, &c).payloads[0];
        let mut long = [0u8; 32];
        long[..24].copy_from_slice(fd.bytes());
        assert_eq!(
            decode_command_part(fd.id, &long, 2, 5),
            Err(DecodeError::TooLong {
                id: ID_COMMAND_FD,
                len: 32,
                expected: 24
            })
        );
        assert!(matches!(
            decode_command_part(fd.id, &fd.bytes()[..16], 2, 5),
            Err(DecodeError::TooShort { .. })
        ));
        assert_eq!(
            decode_command_part(fd.id, fd.bytes(), 4, 5),
            Err(DecodeError::WrongAxisCount {
                id: ID_COMMAND_FD,
                axis_count: 2
            })
        );
        // A version-1 command (version byte 1, the same place): refused by its version.
        let mut v1 = fd;
        v1.data[4] = 1;
        v1.data[5] = 0;
        assert_eq!(
            decode_command_part(v1.id, v1.bytes(), 2, 5),
            Err(DecodeError::WrongVersion {
                id: ID_COMMAND_FD,
                version: 1
            })
        );
        let mut classic = encode_command(Layout::Classic, &c).payloads[0];
        classic.data[6] = 1;
        assert!(matches!(
            decode_command_part(classic.id, classic.bytes(), 2, 5),
            Err(DecodeError::WrongVersion { version: 1, .. })
        ));
        assert!(matches!(
            decode_command_part(ID_COMMAND, &[0; 12], 2, 5),
            Err(DecodeError::TooLong { expected: 8, .. })
        ));
        assert_eq!(
            decode_command_part(0x7ff, &[0; 8], 2, 0),
            Err(DecodeError::UnknownId(0x7ff))
        );
    }

    #[test]
    fn a_torn_command_is_dropped_and_counted() {
        let currents = [0.5; MAX_AXES];
        let a = encode_command(Layout::Fd, &v2::CommandFrame::new(10, &currents, 0));
        let b = encode_command(Layout::Fd, &v2::CommandFrame::new(11, &currents, 0));
        let mut asm = CommandAssembler::new(Layout::Fd, MAX_AXES);
        let part =
            |x: &CanPayload| decode_command_part(x.id, x.bytes(), MAX_AXES, 10).expect("part");
        assert_eq!(asm.add(&part(&a.payloads[0])), None);
        assert_eq!(asm.add(&part(&b.payloads[1])), None);
        assert_eq!(asm.torn_commands, 1);
        assert_eq!(
            asm.add(&part(&b.payloads[0])).map(|c| c.answers_step),
            Some(11)
        );
    }
}
