//! The daemon's end on a CAN interface (feature `daemon`): publishes each step's frames,
//! encoded directly from the loop's [`v2::SensorFrame`] and laid out for the run's manifest,
//! and assembles the controller's N-axis commands into the loop's command sink.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::{Duration, Instant};

use rotorhil_protocol::can::{
    self, CommandAssembler, Counts, Hello, HelloManifest, Layout, PackedSample, SensorPayloads,
    MAX_PACKED_SAMPLES,
};
use rotorhil_protocol::{v2, WaitMode, STATUS_FINAL};
use rotorhil_rt::command_check::{CommandSink, SLOTS};
use rotorhil_rt::lockstep::CommandSource;
use socketcan::{CanAnyFrame, CanFdSocket, EmbeddedFrame, Socket};

use crate::answers::{Answer, AnswerLog};
use crate::incoming::{classify, Incoming};
use crate::recovery::{self, Peer, PeerWait, StopWait};
use crate::{open, standard_id, write, BitRates, CanCounters, CanError, CanSpec};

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
    payloads: SensorPayloads,
}

const NOTHING_SENT: Sent = Sent {
    step: u64::MAX,
    payloads: SensorPayloads::EMPTY,
};

/// How long a lockstep wait lets an awaited frame go unanswered before sending it again (a
/// controller that started or restarted after it went out gets it then).
pub const REOFFER_AFTER: Duration = Duration::from_millis(100);

/// Every id the daemon reads: the command frames of both layouts (0x200–0x21F) and
/// HELLO_REPLY.
const FILTERS: [(u16, u16); 2] = [(can::ID_COMMAND, 0x7E0), (can::ID_HELLO_REPLY, 0x7FF)];

/// The daemon's end on a CAN interface.
pub struct DaemonCan {
    socket: CanFdSocket,
    layout: Layout,
    divider: u64,
    run_id: u32,
    manifest: v2::Manifest,
    counts: Counts,
    wait: PeerWait,
    /// Packed layout: the samples since the last packed frame.
    pending: [PackedSample; MAX_PACKED_SAMPLES],
    pending_count: usize,
    /// The frames of recent published steps, by `step % SLOTS`.
    sent: Box<[Sent; SLOTS]>,
    /// The frames of the command being received.
    commands: CommandAssembler,
    /// Steps that had a valid answer (the first counts).
    answers: AnswerLog,
    warnings: Vec<String>,
    /// A stop signal ends the waits (see [`Self::set_stop_flag`]).
    stop: StopWait,
    /// How a wait for a live controller's answer waits ([`Self::set_wait_mode`]).
    wait_mode: WaitMode,
    /// A frame a blocking wait read, handled before the socket is read again.
    woke_by: Option<CanAnyFrame>,
    /// The protocol version of the last frame refused for its version (a version-1
    /// controller), for the message of a handshake that fails.
    pub foreign_version: Option<u8>,
    pub counters: CanCounters,
}

impl DaemonCan {
    /// Opens `iface` for a run of `manifest`, receiving only command ids and HELLO_REPLY (and
    /// error frames). The packed layout takes a divider of 1 to what a frame holds of the
    /// manifest's channels ([`Counts::max_packed_samples`]). `wait_timeout` bounds one lockstep
    /// wait; the reconnect budget is the connect timeout given to
    /// [`Self::wait_for_controller`] (else `wait_timeout`).
    pub fn open(
        iface: &str,
        layout: Layout,
        divider: u64,
        wait_timeout: Duration,
        manifest: &v2::Manifest,
    ) -> Result<Self, CanError> {
        let counts = Counts::of(manifest);
        let max = counts.max_packed_samples();
        if layout == Layout::Packed && !(1..=max as u64).contains(&divider) {
            return Err(CanError::Packing {
                samples: divider,
                max,
                sensors: counts.sensors,
            });
        }
        Ok(DaemonCan {
            socket: open(iface, &FILTERS)?,
            layout,
            divider: divider.max(1),
            run_id: new_run_id(),
            manifest: *manifest,
            counts,
            wait: PeerWait::new(wait_timeout, wait_timeout),
            pending: [PackedSample::default(); MAX_PACKED_SAMPLES],
            pending_count: 0,
            sent: Box::new([NOTHING_SENT; SLOTS]),
            commands: CommandAssembler::new(layout, counts.axes),
            answers: AnswerLog::default(),
            warnings: Vec::new(),
            stop: StopWait::default(),
            wait_mode: WaitMode::DEFAULT,
            woke_by: None,
            foreign_version: None,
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
    /// it for a run of `manifest`. Returns the transport, with the bus-load warning (if any) in
    /// [`Self::warnings`], and a description of the run's CAN settings with the bus load at
    /// `rates` for steps of `step_s`.
    pub fn from_spec(
        spec: &str,
        manifest: &v2::Manifest,
        step_s: f64,
        rates: BitRates,
        wait_timeout: Duration,
    ) -> Result<(Self, String), CanError> {
        let spec = CanSpec::parse(spec)?;
        let stride = spec.stride()?;
        let counts = Counts::of(manifest);
        let load = spec.bus_load(counts, step_s, rates);
        let mut t = DaemonCan::open(&spec.iface, spec.layout, stride, wait_timeout, manifest)?;
        t.warnings.extend(load.warning);
        let frames = match spec.layout {
            Layout::Fd => counts.fd_parts(),
            Layout::Classic => counts.sensor_groups() + counts.current_groups(),
            Layout::Packed => 1,
        };
        let description = format!(
            "external:socketcan:{spec} ({:?}, protocol {}, manifest {:#010x}: {frames} frame(s) every {stride} step(s), bus load {:.0} % at {} / {} bit/s)",
            spec.layout,
            can::PROTOCOL_VERSION,
            manifest.id,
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
            layout: self.layout.hello_byte(),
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

    /// The start handshake: sends HELLO_MANIFEST and HELLO every [`can::HELLO_PERIOD_MS`] ms
    /// until a controller answers with this run's id (true), or `timeout` passes (false).
    /// Before the first step, so the clock of a real-time run starts only with a controller
    /// listening, and either start order works. `timeout` is also the budget a lost controller
    /// has to come back (see [`recovery`]). A reply of another protocol version is refused
    /// and counted ([`Self::foreign_version`]).
    pub fn wait_for_controller(&mut self, timeout: Duration) -> bool {
        let announce = can::encode_hello_manifest(&HelloManifest::of(&self.manifest));
        let hello = can::encode_hello(&self.hello());
        let period = Duration::from_millis(can::HELLO_PERIOD_MS);
        let start = Instant::now();
        let mut last_hello: Option<Instant> = None;
        loop {
            if last_hello.is_none_or(|t| t.elapsed() >= period) {
                if write(&self.socket, &announce, false) && write(&self.socket, &hello, false) {
                    self.counters.hellos_sent += 1;
                } else {
                    self.counters.send_failures += 1;
                }
                last_hello = Some(Instant::now());
            }
            while let Some((fd, id, data, len)) = self.read() {
                match classify(self.layout, fd, id, &data[..len], self.counts.axes, 0) {
                    Incoming::HelloReply { run_id } if run_id == self.run_id => return true,
                    // A reply to another run's HELLO, or commands before step 0: not ours.
                    Incoming::HelloReply { .. } | Incoming::CommandPart(_) => {}
                    other => self.count_refused(other),
                }
            }
            if start.elapsed() >= timeout || self.stop.is_set() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(1));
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
            Incoming::WrongVersion { version } => {
                self.counters.wrong_version += 1;
                self.foreign_version = Some(version);
            }
            Incoming::WrongAxisCount => self.counters.wrong_axis_count += 1,
            Incoming::Bad => self.counters.bad_frames += 1,
            Incoming::CommandPart(_) | Incoming::HelloReply { .. } => {}
        }
    }

    /// Sends the frame(s) of a step, encoded from `r` as it is; `extra_status` may carry
    /// [`STATUS_FINAL`].
    pub fn publish(&mut self, r: &v2::SensorFrame, extra_status: u16) {
        let mut f = *r;
        f.status |= extra_status;
        if self.layout == Layout::Packed {
            if extra_status & STATUS_FINAL != 0 {
                // The FINAL frame carries no samples: the ones sensed since the last frame
                // were never published, and none is of the final step.
                self.pending_count = 0;
            } else if self.pending_count == 0 {
                self.pending[0] = PackedSample::of(&f);
                self.pending_count = 1;
            }
        }
        let slot = (f.step % SLOTS as u64) as usize;
        self.sent[slot] = Sent {
            step: f.step,
            payloads: can::encode_sensors(self.layout, &f, &self.pending[..self.pending_count]),
        };
        self.pending_count = 0;
        let fd = self.layout.is_fd();
        for p in self.sent[slot].payloads.as_slice() {
            if write(&self.socket, p, fd) {
                self.counters.frames_sent += 1;
            } else {
                self.counters.send_failures += 1;
            }
        }
    }

    /// Tells a controller the run is over: a frame of the manifest's counts, values zero.
    pub fn publish_final(&mut self, step: u64) {
        self.publish(
            &v2::SensorFrame {
                step,
                sensor_count: self.manifest.sensor_count,
                axis_count: self.manifest.axis_count,
                manifest_id: self.manifest.id,
                ..v2::SensorFrame::default()
            },
            STATUS_FINAL,
        );
    }

    /// Sends the frames of `step` again, if they are still kept.
    fn reoffer(&mut self, step: u64) {
        let sent = &self.sent[(step % SLOTS as u64) as usize];
        if sent.step != step {
            return;
        }
        for p in sent.payloads.as_slice() {
            if !write(&self.socket, p, self.layout.is_fd()) {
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
            let part = match classify(
                self.layout,
                fd,
                id,
                &data[..len],
                self.counts.axes,
                reference_step,
            ) {
                Incoming::CommandPart(p) => p,
                // A late reply to the HELLO: harmless.
                Incoming::HelloReply { .. } => continue,
                other => {
                    self.count_refused(other);
                    continue;
                }
            };
            let torn = self.commands.torn_commands;
            let command = self.commands.add(&part);
            self.counters.torn += self.commands.torn_commands - torn;
            let Some(c) = command else {
                continue;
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
            // Full only if a frame was skipped; then the oldest sample gives way.
            if self.pending_count == MAX_PACKED_SAMPLES {
                self.pending.copy_within(1.., 0);
                self.pending_count -= 1;
            }
            self.pending[self.pending_count] = PackedSample::of(r);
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
