//! Writing: a real-time port that fills preallocated batches, and a writer thread that turns
//! full batches into MCAP messages and hands the emptied batches back.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;
use std::thread::JoinHandle;

use crossbeam_channel::{bounded, Receiver, Sender};
use mcap::records::{MessageHeader, Metadata};
use mcap::{WriteOptions, Writer};
use rotorhil_plant::plant::Command;
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_rt::keyframe::{Keyframe, KeyframeBuf};
use rotorhil_rt::lockstep::{ScheduledEvent, Stepper};
use rotorhil_rt::realtime::StepObserver;

use crate::encoding::Encoder;
use crate::messages::{schemas, Encoding, RunInfo, Summary, MIN_KEYFRAME_EVERY_STEPS};
use crate::RecordError;

/// zstd level of protobuf recordings (see `start`).
const PROTOBUF_ZSTD_LEVEL: u32 = 6;
/// Message bytes per chunk (before compression; the writer ends each chunk itself, see
/// `Thread::write`). JSON: 1 MiB, the MCAP writer's own default; protobuf: 3 MiB (about 16 000
/// RK-4 steps, 1.2 MB compressed), which compresses 7 % better. Both far below the reader's
/// record length limit.
const JSON_CHUNK_BYTES: usize = 1 << 20;
const PROTOBUF_CHUNK_BYTES: usize = 3 << 20;

/// The protobuf message of a topic (see `rotorhil-schema`).
fn protobuf_schema_name(topic: &str) -> &'static str {
    match topic {
        "/rotorhil/sensors" => rotorhil_schema::SENSOR_FRAME,
        "/rotorhil/command" => rotorhil_schema::COMMAND,
        crate::KEYFRAME_TOPIC => rotorhil_schema::KEYFRAME,
        _ => rotorhil_schema::PLANT_STATE,
    }
}

/// Steps per batch (0.1 s at 20 kHz) and batches in the pool (0.8 s of slack for the writer).
const BATCH_STEPS: usize = 2048;
const POOL_BATCHES: usize = 8;

#[derive(Clone, Copy)]
struct StepRecord {
    frame: SensorFrame,
    command: Command,
    injection: (usize, f64),
}

struct Batch {
    steps: Vec<StepRecord>,
    /// `state_count` values per step.
    states: Vec<f64>,
    /// Room for every keyframe the batch's steps can carry (made once: filled without
    /// allocating), and how many are filled, in step order. A keyframe of step `K` goes with
    /// the batch that holds step `K − 1`, after which it was taken.
    keyframes: Vec<KeyframeBuf>,
    keyframe_count: usize,
}

impl Batch {
    fn new(state_count: usize, keyframes: &Keyframes) -> Self {
        Batch {
            steps: Vec::with_capacity(BATCH_STEPS),
            states: Vec::with_capacity(BATCH_STEPS * state_count),
            keyframes: match &keyframes.template {
                Some(t) => vec![t.clone(); keyframes.per_batch],
                None => Vec::new(),
            },
            keyframe_count: 0,
        }
    }
}

/// What the batches keep room for: `per_batch` keyframes like `template`.
struct Keyframes {
    template: Option<KeyframeBuf>,
    per_batch: usize,
}

impl Keyframes {
    const NONE: Keyframes = Keyframes {
        template: None,
        per_batch: 0,
    };
}

/// The real-time side: [`RecordPort::push`] neither allocates nor blocks.
pub struct RecordPort {
    current: Batch,
    state_count: usize,
    full: Sender<Batch>,
    empty: Receiver<Batch>,
    /// Steps handed to the writer, and steps dropped because no batch was free.
    pub recorded: u64,
    pub lost: u64,
    /// Wait for the writer instead of dropping (lockstep: no deadline to keep).
    blocking: bool,
    /// Keyframes taken but not recorded (their step was lost, or no room: never, by the
    /// batches' sizing).
    pub keyframes_lost: u64,
}

impl RecordPort {
    /// Records one step: its frame, the sink's command, the injection, and the plant state
    /// after the step (`state.len()` must be the run's state count).
    pub fn push(
        &mut self,
        frame: &SensorFrame,
        command: Command,
        injection: (usize, f64),
        state: &[f64],
    ) -> bool {
        if state.len() != self.state_count {
            self.lost += 1;
            return false;
        }
        if self.current.steps.len() == BATCH_STEPS && !self.swap() {
            self.lost += 1;
            return false;
        }
        self.current.steps.push(StepRecord {
            frame: *frame,
            command,
            injection,
        });
        self.current.states.extend_from_slice(state);
        self.recorded += 1;
        true
    }

    /// Records the keyframe of the boundary after the step just pushed (the stepper's and the
    /// plant state after that step): a copy into the batch's room for it, no allocation.
    pub fn push_keyframe(
        &mut self,
        stepper: &Stepper<'_>,
        state: &rotorhil_plant::plant::PlantState,
    ) {
        let b = &mut self.current;
        match b.keyframes.get_mut(b.keyframe_count) {
            Some(slot) if !b.steps.is_empty() => {
                stepper.keyframe_into(state, slot);
                b.keyframe_count += 1;
            }
            _ => self.keyframes_lost += 1,
        }
    }

    /// In lockstep nothing needs dropping: a full pool waits for the writer.
    pub fn set_blocking(&mut self, blocking: bool) {
        self.blocking = blocking;
    }

    /// Hands the full batch over for an empty one, if one is free (or, blocking, once one is).
    fn swap(&mut self) -> bool {
        // Yielding rather than a blocking `recv`, which allocates its waker the first time.
        let next = loop {
            match self.empty.try_recv() {
                Ok(b) => break Some(b),
                Err(crossbeam_channel::TryRecvError::Empty) if self.blocking => {
                    std::thread::yield_now()
                }
                Err(_) => break None,
            }
        };
        let Some(mut next) = next else {
            return false;
        };
        next.steps.clear();
        next.states.clear();
        next.keyframe_count = 0;
        let full = std::mem::replace(&mut self.current, next);
        // The channel holds the whole pool, so it is never full; it fails only when the writer
        // has stopped (an I/O error), and then the batch's steps are lost, and counted so.
        // The writer polls rather than blocks, so this never takes the channel's waker lock
        // or wakes a thread.
        if let Err(e) = self.full.try_send(full) {
            let lost = e.into_inner().steps.len() as u64;
            self.recorded -= lost;
            self.lost += lost;
        }
        true
    }
}

impl StepObserver for RecordPort {
    fn stepped(
        &mut self,
        frame: &SensorFrame,
        stepper: &Stepper<'_>,
        state: &rotorhil_plant::plant::PlantState,
    ) {
        let (command, injection) = stepper.last_command();
        let pushed = self.push(frame, command, injection, state.x.as_slice());
        if stepper.keyframe_due() {
            if pushed {
                self.push_keyframe(stepper, state);
            } else {
                self.keyframes_lost += 1;
            }
        }
    }
}

struct Thread {
    /// None once a write failed: the file is abandoned (it cannot get its footer).
    writer: Option<Writer<BufWriter<File>>>,
    messages: u64,
    /// Steps of chunks written to the file, and steps/batches the writer could not write.
    steps_written: u64,
    steps_lost: u64,
    batches_lost: u64,
    /// Steps, batches and message bytes in the chunk being built (in memory: in the file only
    /// once it is flushed), and the bytes at which the writer ends a chunk.
    open_steps: u64,
    open_batches: u64,
    open_bytes: usize,
    chunk_bytes: usize,
    error: Option<String>,
}

impl Thread {
    fn new(writer: Option<Writer<BufWriter<File>>>, chunk_bytes: usize) -> Self {
        Thread {
            writer,
            messages: 0,
            steps_written: 0,
            steps_lost: 0,
            batches_lost: 0,
            open_steps: 0,
            open_batches: 0,
            open_bytes: 0,
            chunk_bytes,
            error: None,
        }
    }

    /// A write failed: the file is abandoned, and the open chunk's steps are lost with it.
    fn fail(&mut self, error: String) {
        self.error.get_or_insert(error);
        self.writer = None;
        self.lose_open_chunk();
    }

    fn lose_open_chunk(&mut self) {
        self.steps_lost += self.open_steps;
        self.batches_lost += self.open_batches;
        (self.open_steps, self.open_batches, self.open_bytes) = (0, 0, 0);
    }

    /// The open chunk reached the file.
    fn open_chunk_written(&mut self) {
        self.steps_written += self.open_steps;
        (self.open_steps, self.open_batches, self.open_bytes) = (0, 0, 0);
    }

    /// Writes one batch's messages, ending the chunk whenever it holds `chunk_bytes`. The
    /// writer ends every chunk itself (not the MCAP writer at a size), so it knows which steps
    /// are in the file: a write that fails (a full disk) abandons the file and counts exactly
    /// the open chunk's steps and the rest of the batch lost. After a failure the batches keep
    /// coming (the run goes on, and in lockstep the port would otherwise wait forever); their
    /// steps are counted lost.
    fn write(&mut self, batch: &Batch, out: &mut MessageOut, path: &str) {
        let steps = batch.steps.len() as u64;
        let Some(mut writer) = self.writer.take() else {
            self.steps_lost += steps;
            self.batches_lost += u64::from(steps > 0);
            return;
        };
        let mut in_open_chunk = false;
        let mut keyframe = 0;
        for i in 0..batch.steps.len() {
            let rest = steps - i as u64;
            match out.write_step(&mut writer, batch, i, &mut keyframe) {
                Ok((messages, bytes)) => {
                    self.messages += messages;
                    self.open_bytes += bytes;
                    self.open_steps += 1;
                    self.open_batches += u64::from(!in_open_chunk);
                    in_open_chunk = true;
                }
                Err(e) => {
                    self.batches_lost += u64::from(!in_open_chunk);
                    self.fail(format!("{path}: writing a message: {}", chain(&e)));
                    self.steps_lost += rest;
                    return;
                }
            }
            if self.open_bytes >= self.chunk_bytes {
                if let Err(e) = writer.flush() {
                    self.fail(format!("{path}: writing a chunk: {}", chain(&e)));
                    self.steps_lost += rest - 1;
                    return;
                }
                self.open_chunk_written();
                in_open_chunk = false;
            }
        }
        self.writer = Some(writer);
    }
}

/// What turns a batch's steps into messages: the channels, the encoder and its buffer, the
/// state interval, the message counter, and the keyframe waiting for its step.
struct MessageOut {
    channels: [u16; 3],
    /// The keyframe topic's channel, when the run writes keyframes.
    keyframe_channel: Option<u16>,
    encoder: Encoder,
    state_every: u64,
    sequence: u32,
    buf: Vec<u8>,
    /// The keyframe of the step after the last one written, written just before that step's
    /// messages (at its log time), so a reader that seeks to it reads that step next.
    pending_keyframe: Option<Keyframe>,
}

impl MessageOut {
    /// Writes step `i` of `batch` (the keyframe of its step if one was taken, its frame, its
    /// command and, every `state_every` steps, the state) and takes the batch's keyframe of
    /// the next step (at `*keyframe`, the batch's keyframes in step order); returns the
    /// messages and their bytes.
    fn write_step(
        &mut self,
        writer: &mut Writer<BufWriter<File>>,
        batch: &Batch,
        i: usize,
        keyframe: &mut usize,
    ) -> Result<(u64, usize), mcap::McapError> {
        let [sensors, command, state] = self.channels;
        let n = batch.states.len() / batch.steps.len().max(1);
        let s = &batch.steps[i];
        let step = s.frame.step;
        let with_state = step.is_multiple_of(self.state_every);
        let (mut messages, mut bytes) = (0, 0);
        if let (Some(channel), Some(kf)) = (self.keyframe_channel, self.pending_keyframe.take()) {
            // A keyframe whose step was lost is not written: nothing could resume from it.
            if kf.step == step {
                self.buf.clear();
                self.encoder.keyframe(&mut self.buf, &kf);
                writer.write_to_known_channel(
                    &MessageHeader {
                        channel_id: channel,
                        sequence: 0,
                        log_time: s.frame.sim_time_ns,
                        publish_time: s.frame.sim_time_ns,
                    },
                    &self.buf,
                )?;
                messages += 1;
                bytes += self.buf.len();
            }
        }
        while let Some(kf) = batch.keyframes[..batch.keyframe_count].get(*keyframe) {
            if kf.step() > step + 1 {
                break;
            }
            if kf.step() == step + 1 {
                self.pending_keyframe = Some(kf.to_keyframe());
            }
            *keyframe += 1;
        }
        for channel in [sensors, command, state] {
            let buf = &mut self.buf;
            buf.clear();
            if channel == sensors {
                self.encoder.frame(buf, &s.frame);
            } else if channel == command {
                let axes = usize::from(s.frame.axis_count).min(s.command.current_a.len());
                self.encoder
                    .command(buf, step, &s.command.current_a[..axes], s.injection);
            } else if with_state {
                self.encoder
                    .state(buf, step, &batch.states[i * n..(i + 1) * n]);
            } else {
                continue;
            }
            writer.write_to_known_channel(
                &MessageHeader {
                    channel_id: channel,
                    sequence: if self.encoder.numbers_messages() {
                        self.sequence
                    } else {
                        0
                    },
                    log_time: s.frame.sim_time_ns,
                    publish_time: s.frame.sim_time_ns,
                },
                buf,
            )?;
            messages += 1;
            bytes += buf.len();
        }
        self.sequence = self.sequence.wrapping_add(1);
        Ok((messages, bytes))
    }
}

/// The writer side: joins the thread and closes the file.
pub struct Recorder {
    path: String,
    handle: JoinHandle<Thread>,
}

/// What a finished recording holds, and what it lost: a recording that failed (a full disk)
/// still reports here, with the error and the counts, so the run's summary says what is
/// missing instead of `null`.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct RecordingOutcome {
    /// Steps in chunks that reached the file (the writer ends every chunk itself, so after a
    /// failure these are exactly the steps the file holds).
    pub steps_recorded: u64,
    /// Steps not in the file: dropped on the real-time side (no free batch), or in batches
    /// the writer could not write after a failure.
    pub steps_lost: u64,
    /// Batches of up to 2048 steps that the writer could not write.
    pub batches_lost: u64,
    pub messages: u64,
    pub bytes: u64,
    /// The first error (naming the file), if writing failed; the file then has no footer.
    pub error: Option<String>,
}

fn mcap_err<'a>(path: &'a str, what: &'static str) -> impl Fn(mcap::McapError) -> RecordError + 'a {
    move |source| RecordError::Mcap {
        path: path.to_owned(),
        what,
        source,
    }
}

/// Creates `path`, writes the run's metadata and starts the writer thread (a run without
/// keyframes: `info.keyframe_every_steps` must be 0, see [`start_with_keyframes`]).
pub fn start(path: &Path, info: &RunInfo) -> Result<(RecordPort, Recorder), RecordError> {
    start_with_keyframes(path, info, None)
}

/// [`start`], with room for keyframes like `keyframe` (made for the run's plant,
/// [`KeyframeBuf::for_plant`]) when `info.keyframe_every_steps` is not 0: at least
/// [`MIN_KEYFRAME_EVERY_STEPS`]. The run's stepper must take them at that interval
/// ([`Stepper::set_keyframe_every`]); the port records each one it sees.
pub fn start_with_keyframes(
    path: &Path,
    info: &RunInfo,
    keyframe: Option<&KeyframeBuf>,
) -> Result<(RecordPort, Recorder), RecordError> {
    let name = path.display().to_string();
    let every = info.keyframe_every_steps;
    let keyframes = match (every, keyframe) {
        (0, _) => Keyframes::NONE,
        (n, _) if n < MIN_KEYFRAME_EVERY_STEPS => {
            return Err(RecordError::content(
                &name,
                format!("a keyframe every {n} steps: at least every {MIN_KEYFRAME_EVERY_STEPS} (or 0, none)"),
            ))
        }
        (n, Some(t)) => Keyframes {
            template: Some(t.clone()),
            per_batch: BATCH_STEPS / n as usize + 1,
        },
        (_, None) => {
            return Err(RecordError::content(
                &name,
                "keyframes asked for without storage for them (start_with_keyframes)",
            ))
        }
    };
    let file = rotorhil_rt::output_file::create(path).map_err(|source| RecordError::Io {
        path: name.clone(),
        what: "creating the recording",
        source,
    })?;
    let options = match info.message_encoding {
        // Level 1: on the JSON messages it is both the fastest and (measured) the smallest of
        // levels 1, 3 (the default), 6 and 12.
        Encoding::Json => WriteOptions::new().compression_level(1).chunk_size(None),
        // Measured on a 1 s RK-4 run (README, "Compact recordings"): message indexes (16
        // bytes per message, uncompressed, which no reader of ours or Foxglove's needs: chunk
        // indexes locate the chunks) were a quarter of the file; level 6 and chunks of about
        // 3 MiB take another 7 % off level 3 and 1 MiB.
        Encoding::Protobuf => WriteOptions::new()
            .compression_level(PROTOBUF_ZSTD_LEVEL)
            .chunk_size(None)
            .emit_message_indexes(false),
    };
    let mut writer = options
        .compression(Some(mcap::Compression::Zstd))
        .profile("")
        .library(concat!("rotorhil ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(mcap_err(&name, "starting the MCAP file"))?;
    let mut channels = [0u16; 4];
    let encoding = info.message_encoding.mcap_name();
    let topics = if keyframes.template.is_some() { 4 } else { 3 };
    for (slot, (topic, json_schema_name, json_schema)) in
        channels.iter_mut().zip(schemas()).take(topics)
    {
        let schema_id = match info.message_encoding {
            Encoding::Json => writer.add_schema(
                json_schema_name,
                "jsonschema",
                json_schema.to_string().as_bytes(),
            ),
            Encoding::Protobuf => writer.add_schema(
                protobuf_schema_name(topic),
                "protobuf",
                if topic == crate::KEYFRAME_TOPIC {
                    rotorhil_schema::KEYFRAME_DESCRIPTOR_SET
                } else {
                    rotorhil_schema::FILE_DESCRIPTOR_SET
                },
            ),
        }
        .map_err(mcap_err(&name, "writing a schema"))?;
        *slot = writer
            .add_channel(schema_id, topic, encoding, &BTreeMap::new())
            .map_err(mcap_err(&name, "writing a channel"))?;
    }
    let info_json = serde_json::to_string(info).expect("RunInfo serialises");
    writer
        .write_metadata(&Metadata {
            name: "rotorhil.run".to_owned(),
            metadata: BTreeMap::from([("json".to_owned(), info_json)]),
        })
        .map_err(mcap_err(&name, "writing the run metadata"))?;
    let (full_tx, full_rx) = bounded::<Batch>(POOL_BATCHES);
    let (empty_tx, empty_rx) = bounded::<Batch>(POOL_BATCHES);
    for _ in 1..POOL_BATCHES {
        let _ = empty_tx.try_send(Batch::new(info.state_count, &keyframes));
    }
    let thread_name = name.clone();
    let (info_encoding, state_every) = (info.message_encoding, info.state_every_steps.max(1));
    let chunk_bytes = match info.message_encoding {
        Encoding::Json => JSON_CHUNK_BYTES,
        Encoding::Protobuf => PROTOBUF_CHUNK_BYTES,
    };
    let handle = std::thread::Builder::new()
        .name("rotorhil-record".to_owned())
        .spawn(move || {
            let out = MessageOut {
                channels: [channels[0], channels[1], channels[2]],
                keyframe_channel: (topics == 4).then_some(channels[3]),
                encoder: Encoder::new(info_encoding),
                state_every,
                sequence: 0,
                buf: Vec::with_capacity(4096),
                pending_keyframe: None,
            };
            write_batches(writer, out, chunk_bytes, full_rx, empty_tx, &thread_name)
        })
        .map_err(|source| RecordError::Io {
            path: name.clone(),
            what: "starting the writer thread",
            source,
        })?;
    Ok((
        RecordPort {
            current: Batch::new(info.state_count, &keyframes),
            state_count: info.state_count,
            full: full_tx,
            empty: empty_rx,
            recorded: 0,
            lost: 0,
            blocking: false,
            keyframes_lost: 0,
        },
        Recorder { path: name, handle },
    ))
}

fn write_batches(
    writer: Writer<BufWriter<File>>,
    mut out: MessageOut,
    chunk_bytes: usize,
    full: Receiver<Batch>,
    empty: Sender<Batch>,
    path: &str,
) -> Thread {
    let mut t = Thread::new(Some(writer), chunk_bytes);
    // Polled, never `recv`: a blocked receiver would make the real-time side's `try_send` lock
    // the channel's waker and wake this thread (a futex call) at every batch.
    loop {
        let batch = match full.try_recv() {
            Ok(b) => b,
            Err(crossbeam_channel::TryRecvError::Empty) => {
                std::thread::sleep(std::time::Duration::from_millis(2));
                continue;
            }
            Err(crossbeam_channel::TryRecvError::Disconnected) => break,
        };
        t.write(&batch, &mut out, path);
        let _ = empty.try_send(batch);
    }
    t
}

/// An error with its causes (`McapError` alone does not show the OS error, e.g. ENOSPC).
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        let c_text = c.to_string();
        if !text.contains(&c_text) {
            text.push_str(": ");
            text.push_str(&c_text);
        }
        cause = c.source();
    }
    text
}

impl Recorder {
    /// Flushes what `port` still holds, waits for the writer, writes the summary (steps, losses,
    /// events, digest) and closes the file; an error is returned as `Err` (see
    /// [`Recorder::finish_reporting`] for the counts that go with it).
    pub fn finish(
        self,
        port: RecordPort,
        events: &[ScheduledEvent],
        unlogged_events: u64,
        sensor_digest: &str,
    ) -> Result<RecordingOutcome, RecordError> {
        let path = self.path.clone();
        let outcome = self.finish_reporting(port, events, unlogged_events, sensor_digest);
        match &outcome.error {
            None => Ok(outcome),
            Some(e) => Err(RecordError::content(&path, e.clone())),
        }
    }

    /// Like [`Recorder::finish`], but never fails: a failed recording comes back with its
    /// error and what it lost, for the run's summary.
    pub fn finish_reporting(
        self,
        mut port: RecordPort,
        events: &[ScheduledEvent],
        unlogged_events: u64,
        sensor_digest: &str,
    ) -> RecordingOutcome {
        let last = std::mem::replace(&mut port.current, Batch::new(0, &Keyframes::NONE));
        // Blocking is fine now: the run is over.
        let _ = port.full.send(last);
        let (handed_over, dropped) = (port.recorded, port.lost);
        drop(port);
        let mut t = self.handle.join().unwrap_or_else(|_| Thread {
            steps_lost: handed_over,
            error: Some(format!("{}: the recording thread panicked", self.path)),
            ..Thread::new(None, 0)
        });
        if let Some(mut writer) = t.writer.take() {
            // The open chunk goes to the file with the summary: the file then holds it.
            let summary = Summary {
                steps_recorded: t.steps_written + t.open_steps,
                steps_lost: dropped + t.steps_lost,
                sensor_digest: sensor_digest.to_owned(),
                events: events.to_vec(),
                unlogged_events,
            };
            let closed = writer
                .write_metadata(&Metadata {
                    name: "rotorhil.summary".to_owned(),
                    metadata: BTreeMap::from([(
                        "json".to_owned(),
                        serde_json::to_string(&summary).expect("Summary serialises"),
                    )]),
                })
                .map_err(mcap_err(&self.path, "writing the summary"))
                .and_then(|()| {
                    writer
                        .finish()
                        .map(|_| ())
                        .map_err(mcap_err(&self.path, "finishing the MCAP file"))
                })
                .and_then(|()| {
                    // Flushed and synced here, so a full disk shows as an error, not as a
                    // file that silently lacks its end.
                    let file = writer
                        .into_inner()
                        .into_inner()
                        .map_err(|e| RecordError::Io {
                            path: self.path.clone(),
                            what: "flushing the recording",
                            source: e.into_error(),
                        })?;
                    file.sync_all().map_err(|source| RecordError::Io {
                        path: self.path.clone(),
                        what: "syncing the recording",
                        source,
                    })
                });
            match closed {
                Ok(()) => t.open_chunk_written(),
                Err(e) => {
                    t.error = Some(chain(&e));
                    t.lose_open_chunk();
                }
            }
        }
        let lost = dropped + t.steps_lost;
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        RecordingOutcome {
            steps_recorded: t.steps_written,
            steps_lost: lost,
            batches_lost: t.batches_lost,
            messages: t.messages,
            bytes,
            error: t.error,
        }
    }
}
