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
use rotorhil_plant::plant::{Command, SensorReadings};
use rotorhil_rt::lockstep::{CurrentAxis, ScheduledEvent, Stepper};
use rotorhil_rt::realtime::StepObserver;

use crate::messages::{schemas, CommandMsg, RunInfo, SensorMsg, Summary};
use crate::RecordError;

/// Steps per batch (0.1 s at 20 kHz) and batches in the pool (0.8 s of slack for the writer).
const BATCH_STEPS: usize = 2048;
const POOL_BATCHES: usize = 8;

#[derive(Clone, Copy)]
struct StepRecord {
    readings: SensorReadings,
    command: Command,
    injection: (CurrentAxis, f64),
}

struct Batch {
    steps: Vec<StepRecord>,
    /// `state_count` values per step.
    states: Vec<f64>,
}

impl Batch {
    fn new(state_count: usize) -> Self {
        Batch {
            steps: Vec::with_capacity(BATCH_STEPS),
            states: Vec::with_capacity(BATCH_STEPS * state_count),
        }
    }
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
}

impl RecordPort {
    /// Records one step: its frame, the sink's command, the injection, and the plant state
    /// after the step (`state.len()` must be the run's state count).
    pub fn push(
        &mut self,
        readings: &SensorReadings,
        command: Command,
        injection: (CurrentAxis, f64),
        state: &[f64],
    ) {
        if state.len() != self.state_count {
            self.lost += 1;
            return;
        }
        if self.current.steps.len() == BATCH_STEPS && !self.swap() {
            self.lost += 1;
            return;
        }
        self.current.steps.push(StepRecord {
            readings: *readings,
            command,
            injection,
        });
        self.current.states.extend_from_slice(state);
        self.recorded += 1;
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
        readings: &SensorReadings,
        stepper: &Stepper<'_>,
        state: &rotorhil_plant::plant::PlantState,
    ) {
        let (command, injection) = stepper.last_command();
        self.push(readings, command, injection, state.x.as_slice());
    }
}

/// [`crate::StateMsg`] without copying the state out of the batch.
#[derive(serde::Serialize)]
struct StateRef<'a> {
    step: u64,
    x: &'a [f64],
}

struct Thread {
    writer: Writer<BufWriter<File>>,
    messages: u64,
}

/// The writer side: joins the thread and closes the file.
pub struct Recorder {
    path: String,
    handle: JoinHandle<Result<Thread, RecordError>>,
}

/// What a finished recording holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct RecordingOutcome {
    pub steps_recorded: u64,
    pub steps_lost: u64,
    pub messages: u64,
    pub bytes: u64,
}

fn mcap_err<'a>(path: &'a str, what: &'static str) -> impl Fn(mcap::McapError) -> RecordError + 'a {
    move |source| RecordError::Mcap {
        path: path.to_owned(),
        what,
        source,
    }
}

/// Creates `path`, writes the run's metadata and starts the writer thread.
pub fn start(path: &Path, info: &RunInfo) -> Result<(RecordPort, Recorder), RecordError> {
    let name = path.display().to_string();
    let file = File::create(path).map_err(|source| RecordError::Io {
        path: name.clone(),
        what: "creating the recording",
        source,
    })?;
    let mut writer = WriteOptions::new()
        // Level 1: on these JSON messages it is both the fastest and (measured) the smallest of
        // levels 1, 3 (the default), 6 and 12.
        .compression(Some(mcap::Compression::Zstd))
        .compression_level(1)
        .profile("")
        .library(concat!("rotorhil ", env!("CARGO_PKG_VERSION")))
        .create(BufWriter::new(file))
        .map_err(mcap_err(&name, "starting the MCAP file"))?;
    let mut channels = [0u16; 3];
    for (slot, (topic, schema_name, schema)) in channels.iter_mut().zip(schemas()) {
        let schema_id = writer
            .add_schema(schema_name, "jsonschema", schema.to_string().as_bytes())
            .map_err(mcap_err(&name, "writing a schema"))?;
        *slot = writer
            .add_channel(schema_id, topic, "json", &BTreeMap::new())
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
        let _ = empty_tx.try_send(Batch::new(info.state_count));
    }
    let thread_name = name.clone();
    let handle = std::thread::Builder::new()
        .name("rotorhil-record".to_owned())
        .spawn(move || write_batches(writer, channels, full_rx, empty_tx, &thread_name))
        .map_err(|source| RecordError::Io {
            path: name.clone(),
            what: "starting the writer thread",
            source,
        })?;
    Ok((
        RecordPort {
            current: Batch::new(info.state_count),
            state_count: info.state_count,
            full: full_tx,
            empty: empty_rx,
            recorded: 0,
            lost: 0,
            blocking: false,
        },
        Recorder { path: name, handle },
    ))
}

fn write_batches(
    mut writer: Writer<BufWriter<File>>,
    [sensors, command, state]: [u16; 3],
    full: Receiver<Batch>,
    empty: Sender<Batch>,
    path: &str,
) -> Result<Thread, RecordError> {
    let mut buf = Vec::with_capacity(4096);
    let mut messages = 0u64;
    let mut sequence = 0u32;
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
        let n = if batch.steps.is_empty() {
            0
        } else {
            batch.states.len() / batch.steps.len()
        };
        for (i, s) in batch.steps.iter().enumerate() {
            let step = s.readings.step;
            let x = &batch.states[i * n..(i + 1) * n];
            for channel in [sensors, command, state] {
                buf.clear();
                let written = if channel == sensors {
                    serde_json::to_writer(&mut buf, &SensorMsg::from(&s.readings))
                } else if channel == command {
                    serde_json::to_writer(&mut buf, &CommandMsg::new(step, s.command, s.injection))
                } else {
                    serde_json::to_writer(&mut buf, &StateRef { step, x })
                };
                written.expect("messages serialise to a Vec");
                writer
                    .write_to_known_channel(
                        &MessageHeader {
                            channel_id: channel,
                            sequence,
                            log_time: s.readings.time_ns,
                            publish_time: s.readings.time_ns,
                        },
                        &buf,
                    )
                    .map_err(mcap_err(path, "writing a message"))?;
                messages += 1;
            }
            sequence = sequence.wrapping_add(1);
        }
        let _ = empty.try_send(batch);
    }
    Ok(Thread { writer, messages })
}

impl Recorder {
    /// Flushes what `port` still holds, waits for the writer, writes the summary (steps, losses,
    /// events, digest) and closes the file.
    pub fn finish(
        self,
        mut port: RecordPort,
        events: &[ScheduledEvent],
        unlogged_events: u64,
        sensor_digest: &str,
    ) -> Result<RecordingOutcome, RecordError> {
        let last = std::mem::replace(&mut port.current, Batch::new(0));
        // Blocking is fine now: the run is over.
        let _ = port.full.send(last);
        let (recorded, lost) = (port.recorded, port.lost);
        drop(port);
        let mut t = self
            .handle
            .join()
            .map_err(|_| RecordError::content(&self.path, "the recording thread panicked"))??;
        let summary = Summary {
            steps_recorded: recorded,
            steps_lost: lost,
            sensor_digest: sensor_digest.to_owned(),
            events: events.to_vec(),
            unlogged_events,
        };
        t.writer
            .write_metadata(&Metadata {
                name: "rotorhil.summary".to_owned(),
                metadata: BTreeMap::from([(
                    "json".to_owned(),
                    serde_json::to_string(&summary).expect("Summary serialises"),
                )]),
            })
            .map_err(mcap_err(&self.path, "writing the summary"))?;
        t.writer
            .finish()
            .map_err(mcap_err(&self.path, "finishing the MCAP file"))?;
        drop(t.writer);
        let bytes = std::fs::metadata(&self.path).map(|m| m.len()).unwrap_or(0);
        Ok(RecordingOutcome {
            steps_recorded: recorded,
            steps_lost: lost,
            messages: t.messages,
            bytes,
        })
    }
}
