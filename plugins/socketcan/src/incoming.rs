//! What a frame the daemon receives is, decided once: a command of the run's layout, a
//! HELLO_REPLY, or one of the counted refusals.
//!
//! **Decisions.** A run speaks one layout: a CAN FD run takes only 24-byte CAN FD commands on
//! `0x210`, a classic run only 8-byte classic frames on `0x200`. A command of the other layout
//! (a classic `0x200` in an FD run, an FD frame on `0x200`, an FD command longer than 24 bytes)
//! is refused and counted in `bad_frames` (and in `wrong_layout`), never half-read. A frame of
//! another protocol version is counted in `wrong_version`, not `bad_frames`.

use rotorhil_protocol::can::{self, DecodeError};
use rotorhil_protocol::CommandFrame;

use crate::Layout;

/// A received frame, classified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Incoming {
    Command(CommandFrame),
    HelloReply {
        run_id: u32,
    },
    /// A command of the other layout, or longer than its layout.
    WrongLayout,
    WrongVersion,
    /// Any other frame on a command id: too short, an unknown id, an extended id.
    Bad,
}

/// Classifies a frame of `id` with `data`, received as a CAN FD frame (`fd`) or a classic one,
/// in a run of `layout`; `reference_step` widens a command's step.
pub fn classify(
    layout: Layout,
    fd: bool,
    id: Option<u16>,
    data: &[u8],
    reference_step: u64,
) -> Incoming {
    let Some(id) = id else {
        return Incoming::Bad;
    };
    let decode_error = |e: DecodeError| match e {
        DecodeError::WrongVersion { .. } => Incoming::WrongVersion,
        DecodeError::TooLong { .. } => Incoming::WrongLayout,
        _ => Incoming::Bad,
    };
    match id {
        can::ID_HELLO_REPLY => match can::decode_hello_reply(data) {
            Ok(run_id) => Incoming::HelloReply { run_id },
            Err(e) => decode_error(e),
        },
        can::ID_COMMAND_FD | can::ID_COMMAND => {
            let fd_run = layout != Layout::Classic;
            if (id == can::ID_COMMAND_FD) != fd_run || fd != fd_run {
                return Incoming::WrongLayout;
            }
            match can::decode_command(id, data, reference_step) {
                Ok(c) => Incoming::Command(c),
                Err(e) => decode_error(e),
            }
        }
        _ => Incoming::Bad,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_protocol::can::{encode_command_classic, encode_command_fd, encode_hello_reply};

    #[test]
    fn a_run_takes_only_commands_of_its_own_layout() {
        let c = CommandFrame::new(10, 0.1, -0.2, 0);
        let fd = encode_command_fd(&c);
        let classic = encode_command_classic(&c);
        let id = |p: &can::CanPayload| Some(p.id);
        for layout in [Layout::Fd, Layout::Packed] {
            assert!(matches!(
                classify(layout, true, id(&fd), fd.bytes(), 10),
                Incoming::Command(got) if got.answers_step == 10
            ));
            assert_eq!(
                classify(layout, false, id(&classic), classic.bytes(), 10),
                Incoming::WrongLayout,
                "a classic 0x200 command in an FD run"
            );
            let mut long = [0u8; 32];
            long[..24].copy_from_slice(fd.bytes());
            assert_eq!(
                classify(layout, true, id(&fd), &long, 10),
                Incoming::WrongLayout,
                "an FD command longer than 24 bytes"
            );
        }
        assert!(matches!(
            classify(Layout::Classic, false, id(&classic), classic.bytes(), 10),
            Incoming::Command(_)
        ));
        assert_eq!(
            classify(Layout::Classic, true, id(&fd), fd.bytes(), 10),
            Incoming::WrongLayout
        );
        assert_eq!(
            classify(Layout::Classic, true, id(&classic), classic.bytes(), 10),
            Incoming::WrongLayout,
            "an FD frame on the classic id"
        );
    }

    #[test]
    fn wrong_versions_are_not_bad_frames_and_garbage_is() {
        let mut fd = encode_command_fd(&CommandFrame::new(3, 0.0, 0.0, 0));
        fd.data[4] = 7;
        assert_eq!(
            classify(Layout::Fd, true, Some(fd.id), fd.bytes(), 3),
            Incoming::WrongVersion
        );
        let mut reply = encode_hello_reply(5);
        assert_eq!(
            classify(Layout::Classic, false, Some(reply.id), reply.bytes(), 0),
            Incoming::HelloReply { run_id: 5 }
        );
        reply.data[0] = 0;
        assert_eq!(
            classify(Layout::Fd, false, Some(reply.id), reply.bytes(), 0),
            Incoming::WrongVersion
        );
        assert_eq!(
            classify(Layout::Fd, true, Some(can::ID_COMMAND_FD), &[0; 8], 0),
            Incoming::Bad,
            "too short"
        );
        assert_eq!(classify(Layout::Fd, true, None, &[0; 24], 0), Incoming::Bad);
        assert_eq!(
            classify(Layout::Fd, true, Some(0x123), &[0; 24], 0),
            Incoming::Bad
        );
    }
}
