//! What a frame the daemon receives is, decided once: a command frame of the run's layout, a
//! HELLO_REPLY, or one of the counted refusals.
//!
//! **Decisions.** A run speaks one layout: a CAN FD run takes only CAN FD command frames on
//! `0x210 + p` of exactly their layout's length, a classic run only 8-byte classic frames on
//! `0x200 + g`. A command of the other layout (a classic frame in an FD run, an FD frame on a
//! classic id, an FD command of another length) is refused and counted in `bad_frames` (and in
//! `wrong_layout`), never half-read. A frame of another protocol version is counted in
//! `wrong_version` (a version-1 controller's reply or command), a command of another axis count
//! in `wrong_axis_count`; neither is in `bad_frames`.

use rotorhil_protocol::can::{self, CommandPart, DecodeError, Layout};

/// A received frame, classified.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Incoming {
    /// One frame of a command (a command is whole with all of its frames).
    CommandPart(CommandPart),
    HelloReply {
        run_id: u32,
    },
    /// A command of the other layout, or of another length than its layout's.
    WrongLayout,
    /// Another protocol version, e.g. a version-1 controller's.
    WrongVersion {
        version: u8,
    },
    /// A command whose axis count is not the manifest's.
    WrongAxisCount,
    /// Any other frame on a command id: too short, an unknown id, an extended id.
    Bad,
}

fn is_fd_command_id(id: u16) -> bool {
    (can::ID_COMMAND_FD..can::ID_COMMAND_FD + can::MAX_COMMAND_FD_PARTS as u16).contains(&id)
}

fn is_classic_command_id(id: u16) -> bool {
    (can::ID_COMMAND..can::ID_COMMAND + can::MAX_CURRENT_GROUPS as u16).contains(&id)
}

/// Classifies a frame of `id` with `data`, received as a CAN FD frame (`fd`) or a classic one,
/// in a run of `layout` with `axes` current axes; `reference_step` widens a command's step.
pub fn classify(
    layout: Layout,
    fd: bool,
    id: Option<u16>,
    data: &[u8],
    axes: usize,
    reference_step: u64,
) -> Incoming {
    let Some(id) = id else {
        return Incoming::Bad;
    };
    let decode_error = |e: DecodeError| match e {
        DecodeError::WrongVersion { version, .. } => Incoming::WrongVersion { version },
        DecodeError::WrongAxisCount { .. } => Incoming::WrongAxisCount,
        DecodeError::TooLong { .. } => Incoming::WrongLayout,
        _ => Incoming::Bad,
    };
    if id == can::ID_HELLO_REPLY {
        return match can::decode_hello_reply(data) {
            Ok(run_id) => Incoming::HelloReply { run_id },
            Err(e) => decode_error(e),
        };
    }
    if !is_fd_command_id(id) && !is_classic_command_id(id) {
        return Incoming::Bad;
    }
    let fd_run = layout.is_fd();
    if is_fd_command_id(id) != fd_run || fd != fd_run {
        return Incoming::WrongLayout;
    }
    match can::decode_command_part(id, data, axes, reference_step) {
        Ok(p) => Incoming::CommandPart(p),
        Err(e) => decode_error(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_protocol::can::{encode_command, encode_hello_reply};
    use rotorhil_protocol::v2::CommandFrame;

    #[test]
    fn a_run_takes_only_commands_of_its_own_layout() {
        let c = CommandFrame::new(10, &[0.1, -0.2], 0);
        let fd = encode_command(Layout::Fd, &c).payloads[0];
        let classic = encode_command(Layout::Classic, &c).payloads[0];
        let id = |p: &can::CanPayload| Some(p.id);
        for layout in [Layout::Fd, Layout::Packed] {
            assert!(matches!(
                classify(layout, true, id(&fd), fd.bytes(), 2, 10),
                Incoming::CommandPart(got) if got.answers_step == 10
            ));
            assert_eq!(
                classify(layout, false, id(&classic), classic.bytes(), 2, 10),
                Incoming::WrongLayout,
                "a classic command in an FD run"
            );
            let mut long = [0u8; 32];
            long[..24].copy_from_slice(fd.bytes());
            assert_eq!(
                classify(layout, true, id(&fd), &long, 2, 10),
                Incoming::WrongLayout,
                "an FD command longer than its layout"
            );
        }
        assert!(matches!(
            classify(Layout::Classic, false, id(&classic), classic.bytes(), 2, 10),
            Incoming::CommandPart(_)
        ));
        assert_eq!(
            classify(Layout::Classic, true, id(&fd), fd.bytes(), 2, 10),
            Incoming::WrongLayout
        );
        assert_eq!(
            classify(Layout::Classic, true, id(&classic), classic.bytes(), 2, 10),
            Incoming::WrongLayout,
            "an FD frame on the classic id"
        );
    }

    #[test]
    fn wrong_versions_and_axis_counts_are_not_bad_frames_and_garbage_is() {
        let mut fd = encode_command(Layout::Fd, &CommandFrame::new(3, &[0.0, 0.0], 0)).payloads[0];
        assert_eq!(
            classify(Layout::Fd, true, Some(fd.id), fd.bytes(), 4, 3),
            Incoming::WrongAxisCount
        );
        fd.data[4] = 1;
        assert_eq!(
            classify(Layout::Fd, true, Some(fd.id), fd.bytes(), 2, 3),
            Incoming::WrongVersion { version: 1 },
            "a version-1 controller's command"
        );
        let mut reply = encode_hello_reply(5);
        assert_eq!(
            classify(Layout::Classic, false, Some(reply.id), reply.bytes(), 2, 0),
            Incoming::HelloReply { run_id: 5 }
        );
        reply.data[0] = 1;
        assert_eq!(
            classify(Layout::Fd, false, Some(reply.id), reply.bytes(), 2, 0),
            Incoming::WrongVersion { version: 1 }
        );
        assert_eq!(
            classify(Layout::Fd, true, Some(can::ID_COMMAND_FD), &[0; 2], 2, 0),
            Incoming::Bad,
            "too short for a header"
        );
        assert_eq!(
            classify(Layout::Fd, true, None, &[0; 24], 2, 0),
            Incoming::Bad
        );
        assert_eq!(
            classify(Layout::Fd, true, Some(0x123), &[0; 24], 2, 0),
            Incoming::Bad
        );
    }
}
