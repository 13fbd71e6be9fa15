//! rotorhil over SocketCAN: the protocol-2 frames of `rotorhil_protocol::can` (and the DBC
//! `rotorhil dbc` generates) on a CAN interface, CAN FD (full precision, one or a few 64-byte
//! frames per step) or classic CAN (8-byte frames, codes and scaled integers), laid out for the
//! run's manifest.
//!
//! Two ends: the controller's [`ControllerCan`] (the [`client`] module, with [`CanSpec`] and the
//! codec: all a controller needs, built without rotorhil's plant and rt crates when the default
//! `daemon` feature is off) and the daemon's `DaemonCan` (the `daemon` module, feature
//! `daemon`: it feeds the loop's command sink).
//!
//! Sockets are non-blocking with id filters, error frames are received and counted, and a
//! publish-rate divider or sample packing lets a real bus keep up: 20 kHz does not fit classic
//! CAN at 1 Mbit/s (~7–9 k frames/s). A divider `n` sends every `n`-th sample; packing `n`
//! sends, every `n` steps, the codes of all `n` samples since the last frame, so a controller
//! still filters at the full rate and answers at `1/n` of it. vcan has no bitrate, so
//! [`bus_load`] computes what the configured one would see, and the daemon reports it (with a
//! warning above 70 %). CAN FD frames go out with the bit-rate switch (BRS), as the estimate
//! assumes.
//!
//! CAN has no connection and no sender identity. The daemon's start handshake is HELLO_MANIFEST
//! and HELLO, answered by HELLO_REPLY (see `rotorhil_protocol::can`): a controller answers only a daemon of
//! its protocol version and its manifest. A lockstep wait follows `recovery`'s rule, and the
//! first valid answer to a step is the one that counts: any later one for the same step (a
//! second node, or a repeat) is counted in `duplicate_answers` and dropped. See
//! `docs/protocol-can.md`.

use std::time::Duration;

use rotorhil_protocol::can::{self, CanPayload, Counts};
use socketcan::id::FdFlags;
use socketcan::{
    CanAnyFrame, CanFdFrame, CanFdSocket, CanFilter, CanFrame, EmbeddedFrame, Id, Socket,
    SocketOptions, StandardId,
};

#[cfg(feature = "daemon")]
pub mod answers;
pub mod client;
#[cfg(feature = "daemon")]
pub mod daemon;
#[cfg(feature = "daemon")]
pub mod incoming;
#[cfg(feature = "daemon")]
pub mod loopback;
#[cfg(feature = "daemon")]
pub mod recovery;
pub mod spec;

#[cfg(feature = "daemon")]
pub use answers::{Answer, AnswerLog};
pub use client::{ClientError, ControllerCan};
#[cfg(feature = "daemon")]
pub use daemon::{DaemonCan, REOFFER_AFTER};
#[cfg(feature = "daemon")]
pub use incoming::{classify, Incoming};
#[cfg(feature = "daemon")]
pub use loopback::{CodecLoopback, LoopbackError};
#[cfg(feature = "daemon")]
pub use recovery::{Peer, PeerWait, StopWait};
/// The CAN codec, for controllers and tests that speak the frames directly.
pub use rotorhil_protocol::can as codec;
/// Which frames go on the bus (the codec's).
pub use rotorhil_protocol::can::Layout;
pub use spec::{BusLoadReport, CanSpec, SpecError};

/// Errors of opening or using a CAN interface.
#[derive(Debug, thiserror::Error)]
pub enum CanError {
    #[error("packing {samples} samples per frame: a CAN FD frame holds 1 to {max} samples of {sensors} sensor channels")]
    Packing {
        samples: u64,
        max: usize,
        sensors: usize,
    },
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error("CAN interface {iface}: {what}: {source}")]
    Io {
        iface: String,
        what: &'static str,
        source: std::io::Error,
    },
}

/// Bit rates for the bus-load estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BitRates {
    pub nominal_bit_per_s: f64,
    pub data_bit_per_s: f64,
}

/// The fraction of the bus the daemon's traffic would take at these bit rates: the sensor
/// frames of a rig of `counts` every `divider` steps of `step_s`, plus one command per
/// published step.
pub fn bus_load(layout: Layout, counts: Counts, divider: u64, step_s: f64, rates: BitRates) -> f64 {
    let per_step = can::step_bus_time_s(
        layout,
        counts,
        rates.nominal_bit_per_s,
        rates.data_bit_per_s,
    );
    per_step / (step_s * divider.max(1) as f64)
}

/// Counters of a CAN transport.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CanCounters {
    /// Frames published: sensor frames (and commands, on the controller's end).
    pub frames_sent: u64,
    /// Writes the kernel refused (queue full: the bus cannot keep up).
    pub send_failures: u64,
    pub frames_received: u64,
    pub error_frames: u64,
    /// Received frames that are not valid rotorhil frames of this run's layout (too short, an
    /// unknown or extended id, the other layout's command, a command of another length).
    pub bad_frames: u64,
    /// Of `bad_frames`: commands of the other layout or of another length.
    pub wrong_layout: u64,
    /// Frames of another protocol version (not in `bad_frames`).
    pub wrong_version: u64,
    /// Commands whose axis count is not the manifest's (not in `bad_frames`).
    pub wrong_axis_count: u64,
    /// Commands (or sensor steps, on the controller's end) of which only some frames came
    /// before a frame of another step: dropped.
    pub torn: u64,
    /// Well-formed commands of this run's layout and version, duplicates included.
    pub commands_received: u64,
    /// Later answers to a step that already had a valid one: dropped (the first counts).
    pub duplicate_answers: u64,
    /// Lockstep waits that ran out (see `recovery`).
    pub wait_timeouts: u64,
    /// Lost or gone controllers taken back by a fresh answer (see `recovery`).
    pub taken_back: u64,
    /// Times the frames of an awaited step were sent again while waiting for its answer (not
    /// in `frames_sent`).
    pub reoffers: u64,
    /// HELLO frames sent before the first step (not in `frames_sent`).
    pub hellos_sent: u64,
    /// Waits that went on past the spin budget and blocked on the socket (the daemon's
    /// lockstep waits for a live controller; the controller's waits for a frame).
    pub waits_blocked: u64,
}

/// Opens `iface` receiving the frames `filters` pass (`(id, mask)` pairs) and error frames.
fn open(iface: &str, filters: &[(u16, u16)]) -> Result<CanFdSocket, CanError> {
    let io = |what| {
        move |source| CanError::Io {
            iface: iface.to_owned(),
            what,
            source,
        }
    };
    let s = CanFdSocket::open(iface).map_err(io("open"))?;
    let filters: Vec<CanFilter> = filters
        .iter()
        .map(|&(id, mask)| CanFilter::new(u32::from(id), u32::from(mask)))
        .collect();
    s.set_filters(&filters).map_err(io("set filters"))?;
    s.set_error_filter_accept_all()
        .map_err(io("accept error frames"))?;
    s.set_nonblocking(true).map_err(io("non-blocking"))?;
    Ok(s)
}

/// Sends one payload: CAN FD with the bit-rate switch, or classic.
fn write(s: &CanFdSocket, p: &CanPayload, fd: bool) -> bool {
    let Some(id) = StandardId::new(p.id) else {
        return false;
    };
    if fd {
        match CanFdFrame::with_flags(Id::Standard(id), p.bytes(), FdFlags::BRS) {
            Some(f) => s.write_frame(&f).is_ok(),
            None => false,
        }
    } else {
        match CanFrame::new(Id::Standard(id), p.bytes()) {
            Some(f) => s.write_frame(&f).is_ok(),
            None => false,
        }
    }
}

fn standard_id(f: &CanAnyFrame) -> Option<u16> {
    match f.id() {
        Id::Standard(id) => Some(id.as_raw()),
        Id::Extended(_) => None,
    }
}

/// The `HELLO_LAYOUT_*` byte of a layout.
pub fn hello_layout(layout: Layout) -> u8 {
    layout.hello_byte()
}

/// The next frame, blocking up to `timeout` (at least 1 ms, poll's unit) for it: socketcan's
/// `poll(2)` then a read of the non-blocking socket. None on a timeout or an error (a signal):
/// the caller decides again.
pub fn read_blocking(socket: &CanFdSocket, timeout: Duration) -> Option<CanAnyFrame> {
    socket
        .read_frame_timeout(timeout.max(Duration::from_millis(1)))
        .ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn twenty_kilohertz_does_not_fit_classic_can_but_a_divider_does() {
        let classic = BitRates {
            nominal_bit_per_s: 1e6,
            data_bit_per_s: 1e6,
        };
        let rk4 = Counts {
            sensors: 4,
            axes: 2,
        };
        // 2 sensor, 1 current and 1 command frame of 135 bits every 50 µs: 10.8 times the bus.
        let full = bus_load(Layout::Classic, rk4, 1, 50e-6, classic);
        assert!((full - 10.8).abs() < 1e-9, "{full}");
        assert!(bus_load(Layout::Classic, rk4, 20, 50e-6, classic) < 0.7);
        let fd = BitRates {
            nominal_bit_per_s: 1e6,
            data_bit_per_s: 5e6,
        };
        assert!(
            bus_load(Layout::Fd, rk4, 1, 50e-6, fd) > 1.0,
            "FD at 20 kHz still overloads a 1/5 Mbit/s bus"
        );
        let two_amb = Counts {
            sensors: 6,
            axes: 4,
        };
        assert!(
            bus_load(Layout::Fd, two_amb, 1, 50e-6, fd) > bus_load(Layout::Fd, rk4, 1, 50e-6, fd),
            "two FD parts per step take longer than one"
        );
    }
}
