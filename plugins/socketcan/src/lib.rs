//! rotorhil over SocketCAN: the frames of `rotorhil_protocol::can` (and `config/rotorhil.dbc`)
//! on a CAN interface, CAN FD (full precision, one 64-byte frame per step) or classic CAN
//! (three 8-byte frames per published step, scaled integers).
//!
//! Sockets are non-blocking with id filters, error frames are received and counted, and a
//! publish-rate divider or sample packing lets a real bus keep up: 20 kHz does not fit classic
//! CAN at 1 Mbit/s (~7–9 k frames/s). A divider `n` sends every `n`-th sample; packing `n`
//! sends, every `n` steps, the codes of all `n` samples since the last frame, so a controller
//! still filters at the full rate and answers at `1/n` of it. vcan has no bitrate, so [`bus_load`] computes what the configured one
//! would see, and the daemon reports it (with a warning above 70 %).

use std::time::{Duration, Instant};

use rotorhil_plant::plant::{Command, SensorReadings};
use rotorhil_protocol::can::{self, CanPayload, PackedSample, MAX_PACKED_SAMPLES};
use rotorhil_protocol::{CommandFrame, SensorFrame, PROTOCOL_VERSION, STATUS_FINAL};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::CommandSource;
use socketcan::{
    CanAnyFrame, CanFdFrame, CanFdSocket, CanFilter, CanFrame, EmbeddedFrame, Id, Socket,
    SocketOptions, StandardId,
};

/// Which frames go on the bus.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// CAN FD: one 64-byte sensor frame, one 24-byte command, full precision.
    Fd,
    /// Classic CAN: three 8-byte sensor frames, one 8-byte command, scaled integers.
    Classic,
    /// CAN FD: the converter codes of the last `n` steps in one 64-byte frame every `n` steps
    /// (`n` = the divider), the 24-byte command.
    Packed,
}

/// Errors of opening or using a CAN interface.
#[derive(Debug, thiserror::Error)]
pub enum CanError {
    #[error("packing {samples} samples per frame: a CAN FD frame holds 1 to 7")]
    Packing { samples: u64 },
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

/// The fraction of the bus the daemon's traffic would take at these bit rates: sensor frames
/// every `divider` steps of `step_s` plus one command per published step.
pub fn bus_load(layout: Layout, divider: u64, step_s: f64, rates: BitRates) -> f64 {
    let fd = layout == Layout::Fd;
    let per_step = match layout {
        Layout::Fd | Layout::Packed => {
            can::frame_time_s(64, true, rates.nominal_bit_per_s, rates.data_bit_per_s)
                + can::frame_time_s(24, true, rates.nominal_bit_per_s, rates.data_bit_per_s)
        }
        Layout::Classic => {
            4.0 * can::frame_time_s(8, fd, rates.nominal_bit_per_s, rates.data_bit_per_s)
        }
    };
    per_step / (step_s * divider.max(1) as f64)
}

/// Counters of a CAN transport.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct CanCounters {
    pub frames_sent: u64,
    /// Writes the kernel refused (queue full: the bus cannot keep up).
    pub send_failures: u64,
    pub frames_received: u64,
    pub error_frames: u64,
    /// Received frames that are not rotorhil commands, are too short, or another version.
    pub bad_frames: u64,
}

fn open(iface: &str, ids: &[u16]) -> Result<CanFdSocket, CanError> {
    let io = |what| {
        move |source| CanError::Io {
            iface: iface.to_owned(),
            what,
            source,
        }
    };
    let s = CanFdSocket::open(iface).map_err(io("open"))?;
    let filters: Vec<CanFilter> = ids
        .iter()
        .map(|&id| CanFilter::new(u32::from(id), 0x7ff))
        .collect();
    s.set_filters(&filters).map_err(io("set filters"))?;
    s.set_error_filter_accept_all()
        .map_err(io("accept error frames"))?;
    s.set_nonblocking(true).map_err(io("non-blocking"))?;
    Ok(s)
}

fn write(s: &CanFdSocket, p: &CanPayload, fd: bool) -> bool {
    let Some(id) = StandardId::new(p.id) else {
        return false;
    };
    if fd {
        match CanFdFrame::new(Id::Standard(id), p.bytes()) {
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

/// The daemon's end on a CAN interface.
pub struct DaemonCan {
    socket: CanFdSocket,
    layout: Layout,
    divider: u64,
    wait_timeout: Duration,
    peer_lost: bool,
    /// Packed layout: the samples since the last packed frame.
    pending: [PackedSample; MAX_PACKED_SAMPLES],
    pending_count: usize,
    pub counters: CanCounters,
}

impl DaemonCan {
    /// Opens `iface`, receiving only command ids (and error frames). The packed layout takes a
    /// divider of 1 to [`MAX_PACKED_SAMPLES`] (the samples per frame).
    pub fn open(
        iface: &str,
        layout: Layout,
        divider: u64,
        wait_timeout: Duration,
    ) -> Result<Self, CanError> {
        if layout == Layout::Packed && !(1..=MAX_PACKED_SAMPLES as u64).contains(&divider) {
            return Err(CanError::Packing { samples: divider });
        }
        Ok(DaemonCan {
            socket: open(iface, &[can::ID_COMMAND_FD, can::ID_COMMAND])?,
            layout,
            divider: divider.max(1),
            wait_timeout,
            peer_lost: false,
            pending: [PackedSample::default(); MAX_PACKED_SAMPLES],
            pending_count: 0,
            counters: CanCounters::default(),
        })
    }

    /// Steps between two sensor frames, and so between two expected answers.
    pub fn answer_stride_steps(&self) -> u64 {
        self.divider
    }

    /// Sends the frame(s) of a step; `extra_status` may carry [`STATUS_FINAL`].
    pub fn publish(&mut self, r: &SensorReadings, extra_status: u16) {
        let f = rotorhil_rt::wire::sensor_frame(r, extra_status, 0);
        let mut send = |p: &CanPayload, fd| {
            if write(&self.socket, p, fd) {
                self.counters.frames_sent += 1;
            } else {
                self.counters.send_failures += 1;
            }
        };
        match self.layout {
            Layout::Fd => send(&can::encode_sensor_fd(&f), true),
            Layout::Packed => {
                if self.pending_count == 0 {
                    self.pending[0] = PackedSample::of(&f);
                    self.pending_count = 1;
                }
                let p = can::encode_sensor_packed(
                    f.step,
                    f.status,
                    &self.pending[..self.pending_count],
                );
                self.pending_count = 0;
                send(&p, true);
            }
            Layout::Classic => {
                for p in can::encode_sensor_classic(&f) {
                    send(&p, false);
                }
            }
        }
    }

    /// Tells a controller the run is over.
    pub fn publish_final(&mut self, step: u64) {
        self.publish(
            &SensorReadings {
                step,
                ..SensorReadings::default()
            },
            STATUS_FINAL,
        );
    }

    fn drain(&mut self, sink: &mut CommandSink, reference_step: u64) -> bool {
        let mut got = false;
        while let Ok(frame) = self.socket.read_frame() {
            self.counters.frames_received += 1;
            if matches!(frame, CanAnyFrame::Error(_)) {
                self.counters.error_frames += 1;
                continue;
            }
            let Some(id) = standard_id(&frame) else {
                self.counters.bad_frames += 1;
                continue;
            };
            match can::decode_command(id, frame.data(), reference_step) {
                Ok(c) => {
                    got = true;
                    sink.submit(
                        c.answers_step,
                        Command {
                            current_x_a: c.current_x_a,
                            current_y_a: c.current_y_a,
                        },
                    );
                }
                Err(_) => self.counters.bad_frames += 1,
            }
        }
        got
    }
}

impl CommandSource for DaemonCan {
    fn on_frame(&mut self, r: &SensorReadings, sink: &mut CommandSink) {
        if self.layout == Layout::Packed {
            let f = rotorhil_rt::wire::sensor_frame(r, 0, 0);
            // Full only if a frame was skipped; then the oldest sample gives way.
            if self.pending_count == MAX_PACKED_SAMPLES {
                self.pending.copy_within(1.., 0);
                self.pending_count -= 1;
            }
            self.pending[self.pending_count] = PackedSample::of(&f);
            self.pending_count += 1;
        }
        if r.step.is_multiple_of(self.divider) {
            self.publish(r, 0);
        }
        self.drain(sink, r.step);
    }

    fn await_answer(&mut self, step: u64, sink: &mut CommandSink) {
        let start = Instant::now();
        loop {
            if self.drain(sink, step + 1) {
                self.peer_lost = false;
            }
            if sink.has_answer(step) || self.peer_lost {
                return;
            }
            if start.elapsed() > self.wait_timeout {
                self.peer_lost = true;
                return;
            }
            // Spin politely: a blocking read would need the socket switched per call.
            std::thread::yield_now();
        }
    }
}

/// A controller's end on a CAN interface.
pub struct ControllerCan {
    socket: CanFdSocket,
    layout: Layout,
    last_step: u64,
    /// The samples of the last packed frame, oldest first.
    packed: can::PackedSensors,
    pub counters: CanCounters,
}

impl ControllerCan {
    pub fn open(iface: &str, layout: Layout) -> Result<Self, CanError> {
        Ok(ControllerCan {
            socket: open(
                iface,
                &[
                    can::ID_SENSOR_FD,
                    can::ID_SENSOR_PACKED_FD,
                    can::ID_SENSOR_AMB,
                    can::ID_SENSOR_DISK,
                    can::ID_SENSOR_COIL,
                ],
            )?,
            layout,
            last_step: 0,
            packed: can::PackedSensors {
                step: 0,
                status: 0,
                count: 0,
                samples: [PackedSample::default(); MAX_PACKED_SAMPLES],
            },
            counters: CanCounters::default(),
        })
    }

    /// After [`Self::next_frame`] returned a packed frame: its samples, oldest first (the
    /// returned frame holds the newest).
    pub fn packed_samples(&self) -> &[PackedSample] {
        self.packed.samples()
    }

    /// The next sensor frame, waiting up to `timeout`. On classic CAN only the AMB frame is
    /// read (it carries what a controller needs, with the status and version; values are
    /// `code × lsb_m`); the disk and coil frames are for loggers. A packed frame returns its
    /// newest sample (`code × lsb_m`), and [`Self::packed_samples`] has them all.
    pub fn next_frame(&mut self, timeout: Duration, lsb_m: f64) -> Option<SensorFrame> {
        let start = Instant::now();
        loop {
            while let Ok(frame) = self.socket.read_frame() {
                self.counters.frames_received += 1;
                if matches!(frame, CanAnyFrame::Error(_)) {
                    self.counters.error_frames += 1;
                    continue;
                }
                let Some(id) = standard_id(&frame) else {
                    continue;
                };
                let d = frame.data();
                let got = match (self.layout, id) {
                    (Layout::Fd, can::ID_SENSOR_FD) => {
                        can::decode_sensor_fd(d, self.last_step).ok()
                    }
                    (Layout::Packed, can::ID_SENSOR_PACKED_FD) => {
                        match can::decode_sensor_packed(d, self.last_step) {
                            Ok(p) => {
                                self.packed = p;
                                let newest = p.samples()[p.count - 1];
                                Some(SensorFrame {
                                    version: PROTOCOL_VERSION,
                                    status: p.status,
                                    step: p.step,
                                    amb_x_code: i32::from(newest.amb_x_code),
                                    amb_y_code: i32::from(newest.amb_y_code),
                                    disk_x_code: i32::from(newest.disk_x_code),
                                    disk_y_code: i32::from(newest.disk_y_code),
                                    amb_x_m: f64::from(newest.amb_x_code) * lsb_m,
                                    amb_y_m: f64::from(newest.amb_y_code) * lsb_m,
                                    ..SensorFrame::default()
                                })
                            }
                            Err(_) => {
                                self.counters.bad_frames += 1;
                                None
                            }
                        }
                    }
                    (Layout::Classic, can::ID_SENSOR_AMB) if d.len() >= 8 => {
                        let step16 = u16::from_le_bytes([d[0], d[1]]);
                        let x = i16::from_le_bytes([d[2], d[3]]);
                        let y = i16::from_le_bytes([d[4], d[5]]);
                        let f = SensorFrame {
                            version: u16::from(d[7]),
                            status: u16::from(d[6]),
                            step: can::widen_step(u64::from(step16), 16, self.last_step),
                            amb_x_code: i32::from(x),
                            amb_y_code: i32::from(y),
                            amb_x_m: f64::from(x) * lsb_m,
                            amb_y_m: f64::from(y) * lsb_m,
                            ..SensorFrame::default()
                        };
                        (f.version == PROTOCOL_VERSION).then_some(f)
                    }
                    _ => None,
                };
                if let Some(f) = got {
                    self.last_step = f.step;
                    return Some(f);
                }
            }
            if start.elapsed() >= timeout {
                return None;
            }
            // Spin politely: a blocking read would need the socket switched per call.
            std::thread::yield_now();
        }
    }

    /// Sends the command answering `answers_step`.
    pub fn send(&mut self, answers_step: u64, current_x_a: f64, current_y_a: f64) -> bool {
        let c = CommandFrame::new(answers_step, current_x_a, current_y_a, 0);
        let (p, fd) = match self.layout {
            Layout::Fd | Layout::Packed => (can::encode_command_fd(&c), true),
            Layout::Classic => (can::encode_command_classic(&c), false),
        };
        let ok = write(&self.socket, &p, fd);
        if ok {
            self.counters.frames_sent += 1;
        } else {
            self.counters.send_failures += 1;
        }
        ok
    }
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
        // 4 frames of 135 bits every 50 µs: 10.8 times the bus.
        let full = bus_load(Layout::Classic, 1, 50e-6, classic);
        assert!((full - 10.8).abs() < 1e-9, "{full}");
        assert!(bus_load(Layout::Classic, 20, 50e-6, classic) < 0.7);
        let fd = BitRates {
            nominal_bit_per_s: 1e6,
            data_bit_per_s: 5e6,
        };
        assert!(
            bus_load(Layout::Fd, 1, 50e-6, fd) > 1.0,
            "FD at 20 kHz still overloads a 1/5 Mbit/s bus"
        );
    }
}
