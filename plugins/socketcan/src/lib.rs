//! rotorhil over SocketCAN: the frames of `rotorhil_protocol::can` (and `config/rotorhil.dbc`)
//! on a CAN interface, CAN FD (full precision, one 64-byte frame per step) or classic CAN
//! (three 8-byte frames per published step, scaled integers).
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
//! CAN has no connection and no sender identity. The daemon's [`DaemonCan::wait_for_controller`]
//! is a start handshake (HELLO / HELLO_REPLY, see `rotorhil_protocol::can`), a lockstep wait
//! follows [`recovery`]'s rule, and the first valid answer to a step is the one that counts:
//! any later one for the same step (a second node, or a repeat) is counted in
//! `duplicate_answers` and dropped. See `docs/protocol-can.md`.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rotorhil_protocol::can::{self, CanPayload, Hello, PackedSample, MAX_PACKED_SAMPLES};
use rotorhil_protocol::v2;
use rotorhil_protocol::{CommandFrame, SensorFrame, WaitMode, PROTOCOL_VERSION, STATUS_FINAL};
use rotorhil_rt::command_check::{CommandSink, SLOTS};
use rotorhil_rt::lockstep::CommandSource;
use socketcan::id::FdFlags;
use socketcan::{
    CanAnyFrame, CanFdFrame, CanFdSocket, CanFilter, CanFrame, EmbeddedFrame, Id, Socket,
    SocketOptions, StandardId,
};

pub mod answers;
pub mod incoming;
pub mod recovery;
pub mod spec;

pub use answers::{Answer, AnswerLog};
pub use incoming::{classify, Incoming};
pub use recovery::{Peer, PeerWait, StopWait};
/// The CAN codec, for controllers and tests that speak the frames directly.
pub use rotorhil_protocol::can as codec;
pub use spec::{BusLoadReport, CanSpec, SpecError};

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
    /// Frames published: sensor frames (and commands, on the controller's end).
    pub frames_sent: u64,
    /// Writes the kernel refused (queue full: the bus cannot keep up).
    pub send_failures: u64,
    pub frames_received: u64,
    pub error_frames: u64,
    /// Received frames that are not valid rotorhil frames of this run's layout (too short, an
    /// unknown or extended id, the other layout's command, an FD command over 24 bytes).
    pub bad_frames: u64,
    /// Of `bad_frames`: commands of the other layout or longer than the layout.
    pub wrong_layout: u64,
    /// Frames of another protocol version (not in `bad_frames`).
    pub wrong_version: u64,
    /// Well-formed commands of this run's layout and version, duplicates included.
    pub commands_received: u64,
    /// Later answers to a step that already had a valid one: dropped (the first counts).
    pub duplicate_answers: u64,
    /// Lockstep waits that ran out (see [`recovery`]).
    pub wait_timeouts: u64,
    /// Lost or gone controllers taken back by a fresh answer (see [`recovery`]).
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
    match layout {
        Layout::Fd => can::HELLO_LAYOUT_FD,
        Layout::Classic => can::HELLO_LAYOUT_CLASSIC,
        Layout::Packed => can::HELLO_LAYOUT_PACKED,
    }
}

/// A run id for the HELLO: new for every daemon process and start (never 0).
fn new_run_id() -> u32 {
    let t = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64);
    let x = t ^ (u64::from(std::process::id()) << 32) ^ rotorhil_rt::realtime::now_ns();
    // SplitMix64's finaliser: nearby times give unrelated ids.
    let mut z = x.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    ((z ^ (z >> 31)) as u32).max(1)
}

/// The frames of one published step, kept to re-offer them while the daemon waits.
#[derive(Debug, Clone, Copy)]
struct Sent {
    step: u64,
    count: usize,
    fd: bool,
    payloads: [CanPayload; 3],
}

const NOTHING_SENT: Sent = Sent {
    step: u64::MAX,
    count: 0,
    fd: false,
    payloads: [CanPayload {
        id: 0,
        len: 0,
        data: [0; 64],
    }; 3],
};

/// How long a lockstep wait lets an awaited frame go unanswered before sending it again (a
/// controller that started or restarted after it went out gets it then).
pub const REOFFER_AFTER: Duration = Duration::from_millis(100);

/// The daemon's end on a CAN interface.
pub struct DaemonCan {
    socket: CanFdSocket,
    layout: Layout,
    divider: u64,
    run_id: u32,
    wait: PeerWait,
    /// Packed layout: the samples since the last packed frame.
    pending: [PackedSample; MAX_PACKED_SAMPLES],
    pending_count: usize,
    /// The frames of recent published steps, by `step % SLOTS`.
    sent: Box<[Sent; SLOTS]>,
    /// Steps that had a valid answer (the first counts).
    answers: AnswerLog,
    warnings: Vec<String>,
    /// A stop signal ends the waits (see [`Self::set_stop_flag`]).
    stop: StopWait,
    /// How a wait for a live controller's answer waits ([`Self::set_wait_mode`]).
    wait_mode: WaitMode,
    /// A frame a blocking wait read, handled before the socket is read again.
    woke_by: Option<CanAnyFrame>,
    pub counters: CanCounters,
}

impl DaemonCan {
    /// Opens `iface`, receiving only command ids and HELLO_REPLY (and error frames). The
    /// packed layout takes a divider of 1 to [`MAX_PACKED_SAMPLES`] (the samples per frame).
    /// `wait_timeout` bounds one lockstep wait; the reconnect budget is the connect timeout
    /// given to [`Self::wait_for_controller`] (else `wait_timeout`).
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
            socket: open(
                iface,
                &[can::ID_COMMAND_FD, can::ID_COMMAND, can::ID_HELLO_REPLY],
            )?,
            layout,
            divider: divider.max(1),
            run_id: new_run_id(),
            wait: PeerWait::new(wait_timeout, wait_timeout),
            pending: [PackedSample::default(); MAX_PACKED_SAMPLES],
            pending_count: 0,
            sent: Box::new([NOTHING_SENT; SLOTS]),
            answers: AnswerLog::default(),
            warnings: Vec::new(),
            stop: StopWait::default(),
            wait_mode: WaitMode::DEFAULT,
            woke_by: None,
            counters: CanCounters::default(),
        })
    }

    /// How a lockstep wait for a live controller waits (`--wait`; default hybrid): yielding
    /// reads for the spin budget, then `poll(2)` on the socket. A lost or gone controller is
    /// never spun for.
    pub fn set_wait_mode(&mut self, mode: WaitMode) {
        self.wait_mode = mode;
    }

    /// Parses `spec` (`IFACE[,classic|,packed=N][,divider=N]`, see [`CanSpec::parse`]) and opens
    /// it. Returns the transport, with the bus-load warning (if any) in [`Self::warnings`], and
    /// a description of the run's CAN settings with the bus load at `rates` for steps of
    /// `step_s`.
    pub fn from_spec(
        spec: &str,
        step_s: f64,
        rates: BitRates,
        wait_timeout: Duration,
    ) -> Result<(Self, String), CanError> {
        let spec = CanSpec::parse(spec)?;
        let stride = spec.stride()?;
        let load = spec.bus_load(step_s, rates);
        let mut t = DaemonCan::open(&spec.iface, spec.layout, stride, wait_timeout)?;
        t.warnings.extend(load.warning);
        let description = format!(
            "external:socketcan:{spec} ({:?}, a sensor frame every {stride} step(s), bus load {:.0} % at {} / {} bit/s)",
            spec.layout,
            load.load * 100.0,
            rates.nominal_bit_per_s,
            rates.data_bit_per_s
        );
        Ok((t, description))
    }

    /// What the run's summary should warn about (the bus load above 70 %).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Steps between two sensor frames, and so between two expected answers.
    pub fn answer_stride_steps(&self) -> u64 {
        self.divider
    }

    /// This run's id, as the HELLO carries it.
    pub fn run_id(&self) -> u32 {
        self.run_id
    }

    /// The HELLO of this run.
    pub fn hello(&self) -> Hello {
        Hello {
            layout: hello_layout(self.layout),
            stride_steps: self.divider.min(255) as u8,
            run_id: self.run_id,
        }
    }

    /// How long a lost controller is waited for (re-offering the awaited frame) before the run
    /// steps on without it: the daemon passes its `--connect-timeout-s`.
    pub fn set_reconnect_timeout(&mut self, timeout: Duration) {
        self.wait.reconnect_timeout = timeout;
    }

    /// The flag a stop signal sets: the handshake and the hold of a lost controller return
    /// within a poll once it is set, a live wait within [`recovery::STOP_GRACE`], so a signal
    /// is not held up by `--wait-timeout-s` or `--connect-timeout-s`.
    pub fn set_stop_flag(&mut self, stop: Arc<AtomicBool>) {
        self.stop.set_flag(stop);
    }

    /// The start handshake: sends the HELLO every [`can::HELLO_PERIOD_MS`] ms until a
    /// controller answers with this run's id (true), or `timeout` passes (false). Before the
    /// first step, so the clock of a real-time run starts only with a controller listening, and
    /// either start order works. `timeout` is also the budget a lost controller has to come
    /// back (see [`recovery`]).
    pub fn wait_for_controller(&mut self, timeout: Duration) -> bool {
        let hello = can::encode_hello(&self.hello());
        let period = Duration::from_millis(can::HELLO_PERIOD_MS);
        let start = Instant::now();
        let mut last_hello: Option<Instant> = None;
        loop {
            if last_hello.is_none_or(|t| t.elapsed() >= period) {
                if write(&self.socket, &hello, false) {
                    self.counters.hellos_sent += 1;
                } else {
                    self.counters.send_failures += 1;
                }
                last_hello = Some(Instant::now());
            }
            while let Some((fd, id, data, len)) = self.read() {
                match classify(self.layout, fd, id, &data[..len], 0) {
                    Incoming::HelloReply { run_id } if run_id == self.run_id => return true,
                    // A reply to another run's HELLO, or commands before step 0: not ours.
                    Incoming::HelloReply { .. } | Incoming::Command(_) => {}
                    other => self.count_refused(other),
                }
            }
            if start.elapsed() >= timeout || self.stop.is_set() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    fn send(&mut self, p: &CanPayload, fd: bool) {
        if write(&self.socket, p, fd) {
            self.counters.frames_sent += 1;
        } else {
            self.counters.send_failures += 1;
        }
    }

    /// The next received data frame (FD?, standard id, data, length); error frames counted.
    fn read(&mut self) -> Option<(bool, Option<u16>, [u8; 64], usize)> {
        loop {
            let frame = match self.woke_by.take() {
                Some(f) => f,
                None => self.socket.read_frame().ok()?,
            };
            self.counters.frames_received += 1;
            if matches!(frame, CanAnyFrame::Error(_)) {
                self.counters.error_frames += 1;
                continue;
            }
            let d = frame.data();
            let mut data = [0u8; 64];
            let len = d.len().min(64);
            data[..len].copy_from_slice(&d[..len]);
            return Some((
                matches!(frame, CanAnyFrame::Fd(_)),
                standard_id(&frame),
                data,
                len,
            ));
        }
    }

    fn count_refused(&mut self, i: Incoming) {
        match i {
            Incoming::WrongLayout => {
                self.counters.wrong_layout += 1;
                self.counters.bad_frames += 1;
            }
            Incoming::WrongVersion => self.counters.wrong_version += 1,
            Incoming::Bad => self.counters.bad_frames += 1,
            Incoming::Command(_) | Incoming::HelloReply { .. } => {}
        }
    }

    /// Sends the frame(s) of a step; `extra_status` may carry [`STATUS_FINAL`].
    pub fn publish(&mut self, r: &v2::SensorFrame, extra_status: u16) {
        let mut f = rotorhil_rt::wire::sensor_frame_v1(r);
        f.status |= extra_status;
        let mut sent = Sent {
            step: f.step,
            ..NOTHING_SENT
        };
        match self.layout {
            Layout::Fd => {
                sent.payloads[0] = can::encode_sensor_fd(&f);
                (sent.count, sent.fd) = (1, true);
            }
            Layout::Packed => {
                if extra_status & STATUS_FINAL != 0 {
                    // The FINAL frame carries no samples: the ones sensed since the last
                    // frame were never published, and none is of the final step.
                    self.pending_count = 0;
                } else if self.pending_count == 0 {
                    self.pending[0] = PackedSample::of(&f);
                    self.pending_count = 1;
                }
                sent.payloads[0] = can::encode_sensor_packed(
                    f.step,
                    f.status,
                    &self.pending[..self.pending_count],
                );
                self.pending_count = 0;
                (sent.count, sent.fd) = (1, true);
            }
            Layout::Classic => {
                sent.payloads = can::encode_sensor_classic(&f);
                (sent.count, sent.fd) = (3, false);
            }
        }
        for p in &sent.payloads[..sent.count] {
            self.send(p, sent.fd);
        }
        self.sent[(f.step % SLOTS as u64) as usize] = sent;
    }

    /// Tells a controller the run is over.
    pub fn publish_final(&mut self, step: u64) {
        self.publish(
            &v2::SensorFrame {
                step,
                ..v2::SensorFrame::default()
            },
            STATUS_FINAL,
        );
    }

    /// Sends the frames of `step` again, if they are still kept.
    fn reoffer(&mut self, step: u64) {
        let sent = self.sent[(step % SLOTS as u64) as usize];
        if sent.step != step {
            return;
        }
        for p in &sent.payloads[..sent.count] {
            if !write(&self.socket, p, sent.fd) {
                self.counters.send_failures += 1;
            }
        }
        self.counters.reoffers += 1;
    }

    /// Moves every received command into the sink; true if one was fresh (accepted by the sink
    /// as a valid answer), which takes a lost controller back. Any command makes a gone
    /// controller waited for again.
    fn drain(&mut self, sink: &mut CommandSink, reference_step: u64) -> bool {
        let mut fresh = false;
        while let Some((fd, id, data, len)) = self.read() {
            let c = match classify(self.layout, fd, id, &data[..len], reference_step) {
                Incoming::Command(c) => c,
                // A late reply to the HELLO: harmless.
                Incoming::HelloReply { .. } => continue,
                other => {
                    self.count_refused(other);
                    continue;
                }
            };
            self.counters.commands_received += 1;
            self.wait.heard();
            match self.answers.submit(sink, &c) {
                Answer::Fresh => fresh = true,
                Answer::Duplicate => self.counters.duplicate_answers += 1,
                Answer::Rejected => {}
            }
        }
        if fresh {
            self.wait.answered();
            self.counters.taken_back = self.wait.taken_back;
        }
        fresh
    }

    /// Where the daemon stands with its controller (lockstep).
    pub fn peer(&self) -> Peer {
        self.wait.peer
    }
}

impl CommandSource for DaemonCan {
    fn on_frame(&mut self, r: &v2::SensorFrame, sink: &mut CommandSink) {
        if self.layout == Layout::Packed {
            let f = rotorhil_rt::wire::sensor_frame_v1(r);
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

    /// Waits by [`recovery`]'s rule, re-offering the awaited frame every [`REOFFER_AFTER`], until
    /// the answer, the rule's deadline, or a stop signal.
    fn await_answer(&mut self, step: u64, sink: &mut CommandSink) {
        let mut start = Instant::now();
        let mut offered = start;
        let mut blocked = false;
        loop {
            let was = self.wait.peer;
            self.drain(sink, step + 1);
            if was != Peer::Live && self.wait.peer == Peer::Live {
                // Taken back: it gets a whole --wait-timeout-s for this step.
                start = Instant::now();
            }
            if sink.has_answer(step) {
                return;
            }
            let Some(deadline) = self.wait.deadline(start) else {
                return;
            };
            let now = Instant::now();
            if self.stop.ends_wait(self.wait.peer, start, now) {
                return;
            }
            if now >= deadline {
                self.wait.expired(now);
                self.counters.wait_timeouts = self.wait.wait_timeouts;
                return;
            }
            if now.duration_since(offered) >= REOFFER_AFTER {
                self.reoffer(step);
                offered = now;
            }
            let waited_ns = u64::try_from(now.duration_since(start).as_nanos()).unwrap_or(u64::MAX);
            let pause = recovery::pause(&self.wait, self.wait_mode, waited_ns);
            if let recovery::Pause::Block(_) = pause {
                if !blocked {
                    blocked = true;
                    self.counters.waits_blocked += 1;
                }
            }
            self.woke_by = recovery::take(pause, &self.socket);
        }
    }
}

/// A controller's end on a CAN interface. It answers the daemon's HELLO by itself (echoing
/// the run id) when the HELLO's layout is its own, and treats a new run id as a new run.
pub struct ControllerCan {
    socket: CanFdSocket,
    layout: Layout,
    last_step: u64,
    /// The samples of the last packed frame, oldest first.
    packed: can::PackedSensors,
    /// The run id of the last HELLO answered.
    run_id: Option<u32>,
    new_run: bool,
    /// A HELLO of another layout (not answered): the daemon's settings, for the error.
    pub layout_mismatch: Option<Hello>,
    /// How [`Self::next_frame`] waits ([`Self::set_wait_mode`]).
    wait_mode: WaitMode,
    /// A frame a blocking wait read, handled before the socket is read again.
    woke_by: Option<CanAnyFrame>,
    /// The status of the last frame returned (a hybrid wait spins only after a lockstep one).
    last_status: u16,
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
                    can::ID_HELLO,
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
            run_id: None,
            new_run: false,
            layout_mismatch: None,
            wait_mode: WaitMode::DEFAULT,
            woke_by: None,
            last_status: 0,
            counters: CanCounters::default(),
        })
    }

    /// How [`Self::next_frame`] waits (default hybrid): yielding reads for the spin budget,
    /// then `poll(2)` on the socket.
    pub fn set_wait_mode(&mut self, mode: WaitMode) {
        self.wait_mode = mode;
    }

    /// After [`Self::next_frame`] returned a packed frame: its samples, oldest first (the
    /// returned frame holds the newest).
    pub fn packed_samples(&self) -> &[PackedSample] {
        self.packed.samples()
    }

    /// True once after a HELLO with a run id other than the last one answered, i.e. after the
    /// first HELLO and whenever the daemon restarted: steps begin again at 0, so a controller
    /// resets its state (and whatever step it remembers as answered).
    pub fn take_new_run(&mut self) -> bool {
        std::mem::take(&mut self.new_run)
    }

    /// The run id of the last HELLO answered.
    pub fn run_id(&self) -> Option<u32> {
        self.run_id
    }

    /// Answers a HELLO of this layout (true); a HELLO of another layout is only noted.
    fn on_hello(&mut self, d: &[u8]) -> bool {
        match can::decode_hello(d) {
            Ok(h) if h.layout != hello_layout(self.layout) => {
                self.layout_mismatch = Some(h);
                false
            }
            Ok(h) => {
                if self.run_id != Some(h.run_id) {
                    self.run_id = Some(h.run_id);
                    self.new_run = true;
                    self.last_step = 0;
                }
                let reply = can::encode_hello_reply(h.run_id);
                if write(&self.socket, &reply, false) {
                    self.counters.frames_sent += 1;
                } else {
                    self.counters.send_failures += 1;
                }
                true
            }
            Err(can::DecodeError::WrongVersion { .. }) => {
                self.counters.wrong_version += 1;
                false
            }
            Err(_) => {
                self.counters.bad_frames += 1;
                false
            }
        }
    }

    /// The next sensor frame, waiting up to `timeout` (counted afresh from each HELLO answered:
    /// the daemon is up and about to start). On classic CAN only the AMB frame is
    /// read (it carries what a controller needs, with the status and version; values are
    /// `code × lsb_m`); the disk and coil frames are for loggers. A packed frame returns its
    /// newest sample (`code × lsb_m`), and [`Self::packed_samples`] has them all (none in the
    /// FINAL frame). HELLOs are answered on the way.
    pub fn next_frame(&mut self, timeout: Duration, lsb_m: f64) -> Option<SensorFrame> {
        let mut start = Instant::now();
        let mut blocked = false;
        loop {
            while let Some(frame) = self
                .woke_by
                .take()
                .or_else(|| self.socket.read_frame().ok())
            {
                self.counters.frames_received += 1;
                if matches!(frame, CanAnyFrame::Error(_)) {
                    self.counters.error_frames += 1;
                    continue;
                }
                let Some(id) = standard_id(&frame) else {
                    continue;
                };
                if id == can::ID_HELLO {
                    // A daemon is there and starting: its first frame is on the way.
                    if self.on_hello(frame.data()) {
                        start = Instant::now();
                    }
                    continue;
                }
                let got = match decode_sensor(self.layout, id, frame.data(), self.last_step, lsb_m)
                {
                    Ok(Some((f, packed))) => {
                        if let Some(p) = packed {
                            self.packed = p;
                        }
                        Some(f)
                    }
                    Ok(None) => None,
                    Err(can::DecodeError::WrongVersion { .. }) => {
                        self.counters.wrong_version += 1;
                        None
                    }
                    Err(_) => {
                        self.counters.bad_frames += 1;
                        None
                    }
                };
                if let Some(f) = got {
                    self.last_step = f.step;
                    self.last_status = f.status;
                    return Some(f);
                }
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return None;
            }
            let waited_ns = u64::try_from(waited.as_nanos()).unwrap_or(u64::MAX);
            let lockstep = self.last_status & rotorhil_protocol::STATUS_LOCKSTEP != 0;
            if self.wait_mode.between(lockstep).spins_at(waited_ns) {
                // Spin politely: each read is a system call anyway, and on one CPU the daemon
                // gets to run.
                std::thread::yield_now();
            } else {
                if !blocked {
                    blocked = true;
                    self.counters.waits_blocked += 1;
                }
                self.woke_by = recovery::read_blocking(
                    &self.socket,
                    (timeout - waited).min(Duration::from_millis(10)),
                );
            }
        }
    }

    /// Sends the command answering `answers_step` (CAN FD with the bit-rate switch, or
    /// classic).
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

/// A sensor frame of `layout` on `id` (`None`: an id this layout does not read), with the
/// packed samples for the packed layout. Steps widen next to `last_step`.
fn decode_sensor(
    layout: Layout,
    id: u16,
    d: &[u8],
    last_step: u64,
    lsb_m: f64,
) -> Result<Option<(SensorFrame, Option<can::PackedSensors>)>, can::DecodeError> {
    Ok(match (layout, id) {
        (Layout::Fd, can::ID_SENSOR_FD) => Some((can::decode_sensor_fd(d, last_step)?, None)),
        (Layout::Packed, can::ID_SENSOR_PACKED_FD) => {
            let p = can::decode_sensor_packed(d, last_step)?;
            let newest = p.samples().last().copied().unwrap_or_default();
            let f = SensorFrame {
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
            };
            Some((f, Some(p)))
        }
        (Layout::Classic, can::ID_SENSOR_AMB) => {
            if d.len() < 8 {
                return Err(can::DecodeError::TooShort {
                    id,
                    len: d.len(),
                    expected: 8,
                });
            }
            if u16::from(d[7]) != PROTOCOL_VERSION {
                return Err(can::DecodeError::WrongVersion { id, version: d[7] });
            }
            let step16 = u16::from_le_bytes([d[0], d[1]]);
            let x = i16::from_le_bytes([d[2], d[3]]);
            let y = i16::from_le_bytes([d[4], d[5]]);
            Some((
                SensorFrame {
                    version: PROTOCOL_VERSION,
                    status: u16::from(d[6]),
                    step: can::widen_step(u64::from(step16), 16, last_step),
                    amb_x_code: i32::from(x),
                    amb_y_code: i32::from(y),
                    amb_x_m: f64::from(x) * lsb_m,
                    amb_y_m: f64::from(y) * lsb_m,
                    ..SensorFrame::default()
                },
                None,
            ))
        }
        _ => None,
    })
}

/// A decoded CAN frame (the four channels and two currents CAN carries) as the protocol-2
/// frame of `manifest`, in its channel order.
pub fn frame_v2_of_v1(
    f: &SensorFrame,
    manifest: &rotorhil_protocol::v2::Manifest,
) -> rotorhil_protocol::v2::SensorFrame {
    let mut out = rotorhil_protocol::v2::SensorFrame {
        status: f.status,
        run_id: f.run_id,
        step: f.step,
        sim_time_ns: f.sim_time_ns,
        publish_monotonic_ns: f.publish_monotonic_ns,
        sensor_count: manifest.sensor_count.min(4),
        axis_count: manifest.axis_count.min(2),
        manifest_id: manifest.id,
        speed_rad_per_s: f.speed_rad_per_s,
        rotor_angle_rad: f.rotor_angle_rad,
        ..Default::default()
    };
    let m = [f.amb_x_m, f.amb_y_m, f.disk_x_m, f.disk_y_m];
    let c = [f.amb_x_code, f.amb_y_code, f.disk_x_code, f.disk_y_code];
    out.sensor_m[..4].copy_from_slice(&m);
    out.sensor_code[..4].copy_from_slice(&c);
    out.coil_current_a[..2].copy_from_slice(&[f.coil_current_x_a, f.coil_current_y_a]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_packed_final_frame_decodes_with_no_samples_and_wrong_versions_are_told_apart() {
        let p = can::encode_sensor_packed(4003, STATUS_FINAL, &[]);
        let (f, packed) = decode_sensor(Layout::Packed, p.id, p.bytes(), 4000, 1e-6)
            .expect("decodes")
            .expect("a frame");
        assert_eq!((f.step, f.status & STATUS_FINAL), (4003, STATUS_FINAL));
        assert_eq!(packed.expect("packed").count, 0);
        let mut classic = can::encode_sensor_classic(&SensorFrame {
            version: PROTOCOL_VERSION,
            step: 7,
            ..SensorFrame::default()
        })[0];
        assert!(decode_sensor(Layout::Classic, classic.id, classic.bytes(), 0, 1e-6).is_ok());
        classic.data[7] = 9;
        assert_eq!(
            decode_sensor(Layout::Classic, classic.id, classic.bytes(), 0, 1e-6),
            Err(can::DecodeError::WrongVersion {
                id: can::ID_SENSOR_AMB,
                version: 9
            })
        );
        assert_eq!(
            decode_sensor(Layout::Fd, can::ID_SENSOR_AMB, &[0; 8], 0, 1e-6),
            Ok(None),
            "another layout's frame is not read"
        );
    }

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
