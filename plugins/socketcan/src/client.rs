//! The controller's end on a CAN interface: answers the daemon's HELLO (echoing the run id)
//! when the daemon speaks this protocol version, announces this controller's manifest and its
//! layout, assembles each step's frames into a [`v2::SensorFrame`], and sends the N-axis
//! command. Needs neither the plant nor the rt crate (built with `default-features = false`).
//!
//! **Decisions.** CAN has no manifest service: the controller is given its manifest (made from
//! the rig file) and the daemon announces the id of the one it runs in HELLO_MANIFEST, just
//! before each HELLO. Another id is refused at once ([`ClientError::ManifestMismatch`]): the
//! channels would not mean what the controller thinks. Any frame of another protocol version
//! (a version-1 daemon's HELLO or sensor frame) is refused at once too
//! ([`ClientError::ProtocolVersion`]), so a controller of the wrong version stops with that
//! message instead of a timeout. A HELLO of another layout is only noted
//! ([`ControllerCan::layout_mismatch`]): the caller says so when no frame comes.

use std::time::{Duration, Instant};

use rotorhil_protocol::can::{
    self, Counts, DecodeError, Hello, HelloManifest, Layout, PackedSample, SensorDecoder,
};
use rotorhil_protocol::{v2, WaitMode, STATUS_LOCKSTEP};
use socketcan::{CanAnyFrame, CanFdSocket, EmbeddedFrame, Socket};

use crate::{open, read_blocking, standard_id, write, CanCounters, CanError};

/// Why the controller's end stopped.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ClientError {
    #[error("the daemon speaks CAN protocol version {version} (its {what}), this controller speaks {}: update the older end", can::PROTOCOL_VERSION)]
    ProtocolVersion { version: u8, what: &'static str },
    #[error("the daemon runs manifest {:#010x} ({} sensors, {} axes), this controller's rig file gives {:#010x} ({} sensors, {} axes): start both with the same rig file (see rotorhil describe)", daemon.manifest_id, daemon.sensor_count, daemon.axis_count, ours.manifest_id, ours.sensor_count, ours.axis_count)]
    ManifestMismatch {
        daemon: HelloManifest,
        ours: HelloManifest,
    },
    #[error("a command of {given} currents; the manifest has {expected} axes")]
    AxisCount { given: usize, expected: usize },
    #[error("the CAN write of the answer to step {step} failed")]
    SendFailed { step: u64 },
}

/// Every id a controller reads: the sensor frames of any layout (0x100–0x11F), and the
/// HELLO_MANIFEST / HELLO pair (0x1FE–0x1FF).
const FILTERS: [(u16, u16); 2] = [
    (can::ID_SENSOR_CLASSIC, 0x7E0),
    (can::ID_HELLO_MANIFEST, 0x7FE),
];

/// A controller's end on a CAN interface.
pub struct ControllerCan {
    socket: CanFdSocket,
    layout: Layout,
    counts: Counts,
    ours: HelloManifest,
    decoder: SensorDecoder,
    last_step: u64,
    /// The HELLO_MANIFEST read since the last HELLO.
    announced: Option<HelloManifest>,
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

/// What a controller of `ours` does with a HELLO after the HELLO_MANIFEST `announced` (if one
/// came since the last HELLO). Ok(true): answer it.
fn check_hello(
    hello: &Hello,
    layout: Layout,
    announced: Option<HelloManifest>,
    ours: HelloManifest,
) -> Result<bool, ClientError> {
    let Some(daemon) = announced else {
        // The pair's first half came before this socket listened: wait for the next pair.
        return Ok(false);
    };
    if daemon != ours {
        return Err(ClientError::ManifestMismatch { daemon, ours });
    }
    Ok(hello.layout == layout.hello_byte())
}

fn version_error(e: DecodeError) -> Option<ClientError> {
    match e {
        DecodeError::WrongVersion { id, version } => Some(ClientError::ProtocolVersion {
            version,
            what: match id {
                can::ID_HELLO => "HELLO",
                can::ID_HELLO_MANIFEST => "HELLO_MANIFEST",
                _ => "sensor frame",
            },
        }),
        _ => None,
    }
}

impl ControllerCan {
    /// Opens `iface` for a controller of `layout` whose rig has `manifest`.
    pub fn open(iface: &str, layout: Layout, manifest: &v2::Manifest) -> Result<Self, CanError> {
        Ok(ControllerCan {
            socket: open(iface, &FILTERS)?,
            layout,
            counts: Counts::of(manifest),
            ours: HelloManifest::of(manifest),
            decoder: SensorDecoder::new(layout, manifest),
            last_step: 0,
            announced: None,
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

    /// After [`Self::next_frame`] returned a packed frame: its samples' codes, oldest first
    /// (the returned frame holds the newest).
    pub fn packed_samples(&self) -> &[PackedSample] {
        if self.layout == Layout::Packed {
            self.decoder.packed_samples()
        } else {
            &[]
        }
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

    /// Answers a HELLO of this layout, version and manifest (Ok(true)).
    fn on_hello(&mut self, d: &[u8]) -> Result<bool, ClientError> {
        let h = match can::decode_hello(d) {
            Ok(h) => h,
            Err(e) => {
                if let Some(err) = version_error(e) {
                    self.counters.wrong_version += 1;
                    return Err(err);
                }
                self.counters.bad_frames += 1;
                return Ok(false);
            }
        };
        let announced = self.announced.take();
        if !check_hello(&h, self.layout, announced, self.ours)? {
            if announced.is_some() {
                self.layout_mismatch = Some(h);
            }
            return Ok(false);
        }
        if self.run_id != Some(h.run_id) {
            self.run_id = Some(h.run_id);
            self.new_run = true;
            self.last_step = 0;
            self.decoder.set_run_id(h.run_id);
        }
        let reply = can::encode_hello_reply(h.run_id);
        if write(&self.socket, &reply, false) {
            self.counters.frames_sent += 1;
        } else {
            self.counters.send_failures += 1;
        }
        Ok(true)
    }

    /// One received data frame: the whole step it completes, if it does.
    fn on_frame(&mut self, id: u16, d: &[u8]) -> Result<Option<v2::SensorFrame>, ClientError> {
        if id == can::ID_HELLO_MANIFEST {
            match can::decode_hello_manifest(d) {
                Ok(m) => self.announced = Some(m),
                Err(e) => {
                    if let Some(err) = version_error(e) {
                        self.counters.wrong_version += 1;
                        return Err(err);
                    }
                    self.counters.bad_frames += 1;
                }
            }
            return Ok(None);
        }
        let torn = self.decoder.torn_steps;
        let got = self.decoder.accept(id, d, self.last_step);
        self.counters.torn += self.decoder.torn_steps - torn;
        match got {
            Ok(f) => Ok(f),
            Err(e) => {
                if let Some(err) = version_error(e) {
                    self.counters.wrong_version += 1;
                    return Err(err);
                }
                self.counters.bad_frames += 1;
                Ok(None)
            }
        }
    }

    /// The next whole sensor step, waiting up to `timeout` (counted afresh from each HELLO
    /// answered: the daemon is up and about to start); `Ok(None)` when none came. HELLOs are
    /// answered on the way. On classic CAN the codes come with `sensor_m = code ×
    /// metres_per_code` and the currents in 0.1 mA; a packed frame returns its newest sample
    /// and [`Self::packed_samples`] has them all (none in the FINAL frame).
    pub fn next_frame(
        &mut self,
        timeout: Duration,
    ) -> Result<Option<v2::SensorFrame>, ClientError> {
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
                    if self.on_hello(frame.data())? {
                        start = Instant::now();
                    }
                    continue;
                }
                if let Some(f) = self.on_frame(id, frame.data())? {
                    self.last_step = f.step;
                    self.last_status = f.status;
                    return Ok(Some(f));
                }
            }
            let waited = start.elapsed();
            if waited >= timeout {
                return Ok(None);
            }
            let waited_ns = u64::try_from(waited.as_nanos()).unwrap_or(u64::MAX);
            let lockstep = self.last_status & STATUS_LOCKSTEP != 0;
            if self.wait_mode.between(lockstep).spins_at(waited_ns) {
                // Spin politely: each read is a system call anyway, and on one CPU the daemon
                // gets to run.
                std::thread::yield_now();
            } else {
                if !blocked {
                    blocked = true;
                    self.counters.waits_blocked += 1;
                }
                self.woke_by = read_blocking(
                    &self.socket,
                    (timeout - waited).min(Duration::from_millis(10)),
                );
            }
        }
    }

    /// Sends the command answering `answers_step`: one current per manifest axis (A), CAN FD
    /// with the bit-rate switch or classic. A count other than the manifest's is refused
    /// before anything is sent.
    pub fn send(&mut self, answers_step: u64, currents_a: &[f64]) -> Result<(), ClientError> {
        if currents_a.len() != self.counts.axes {
            return Err(ClientError::AxisCount {
                given: currents_a.len(),
                expected: self.counts.axes,
            });
        }
        let c = v2::CommandFrame::new(answers_step, currents_a, 0);
        let frames = can::encode_command(self.layout, &c);
        for p in frames.as_slice() {
            if write(&self.socket, p, self.layout.is_fd()) {
                self.counters.frames_sent += 1;
            } else {
                self.counters.send_failures += 1;
                return Err(ClientError::SendFailed { step: answers_step });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn announced(id: u32) -> HelloManifest {
        HelloManifest {
            sensor_count: 4,
            axis_count: 2,
            manifest_id: id,
        }
    }

    #[test]
    fn a_hello_is_answered_only_after_the_controllers_own_manifest() {
        let h = Hello {
            layout: can::HELLO_LAYOUT_FD,
            stride_steps: 1,
            run_id: 9,
        };
        let ours = announced(0xabcd);
        assert_eq!(check_hello(&h, Layout::Fd, Some(ours), ours), Ok(true));
        assert_eq!(
            check_hello(&h, Layout::Fd, None, ours),
            Ok(false),
            "no HELLO_MANIFEST before it: wait for the next pair"
        );
        assert_eq!(
            check_hello(&h, Layout::Classic, Some(ours), ours),
            Ok(false),
            "another layout"
        );
        let e = check_hello(&h, Layout::Fd, Some(announced(0x1234)), ours).expect_err("mismatch");
        assert_eq!(
            e,
            ClientError::ManifestMismatch {
                daemon: announced(0x1234),
                ours
            }
        );
        let text = e.to_string();
        assert!(
            text.contains("0x00001234")
                && text.contains("0x0000abcd")
                && text.contains("same rig file"),
            "{text}"
        );
    }

    #[test]
    fn a_version_1_daemon_is_refused_with_the_protocol_version() {
        let mut v1 = can::encode_hello(&Hello {
            layout: can::HELLO_LAYOUT_FD,
            stride_steps: 1,
            run_id: 9,
        });
        v1.data[0] = 1;
        let e =
            version_error(can::decode_hello(v1.bytes()).expect_err("v1")).expect("a version error");
        assert_eq!(
            e,
            ClientError::ProtocolVersion {
                version: 1,
                what: "HELLO"
            }
        );
        assert!(e.to_string().contains("protocol version 1"), "{e}");
        assert!(e.to_string().contains("speaks 2"), "{e}");
        assert_eq!(version_error(DecodeError::UnknownId(3)), None);
    }
}
