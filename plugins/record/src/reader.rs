//! Reading a recording back, step by step: [`RecordingReader::open`] reads the run's metadata
//! and summary by seeking (footer → summary section → metadata index), then
//! [`RecordingReader::next_step`] streams the data section through mcap's sans-io linear reader,
//! one chunk in memory at a time, so replaying or exporting a 5 GB recording needs about as
//! much memory as a 1 MiB one. A truncated or corrupt file is an error naming the file, the
//! byte offset the reader had reached and what is wrong — never a shorter recording, never an
//! allocation a length field asked for (every record and chunk length is limited to
//! [`RECORD_LENGTH_LIMIT`]).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom};
use std::path::Path;

use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};

use rotorhil_protocol::v2::{Manifest, SensorFrame};

use crate::encoding::{decode_command, decode_frame, decode_state};
use crate::messages::{CommandMsg, Encoding, RunInfo, StateMsg, Summary};
use crate::summary_read::{read_some, RECORD_LENGTH_LIMIT};
use crate::RecordError;

/// A whole recording, in step order: [`read`] collects a [`RecordingReader`]'s steps, for
/// tests and small files. Replay and export stream instead.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub info: RunInfo,
    pub summary: Summary,
    /// The run's manifest (checked against its id).
    pub manifest: Manifest,
    pub sensors: Vec<SensorFrame>,
    pub commands: Vec<CommandMsg>,
    /// Empty unless asked for; one per step that carries one (every
    /// [`RunInfo::state_every_steps`]-th).
    pub states: Vec<StateMsg>,
}

/// Reads all of `path`; `with_state` also loads the plant state of every step. Holds every
/// message in memory: for long recordings use [`RecordingReader`].
pub fn read(path: &Path, with_state: bool) -> Result<Recording, RecordError> {
    let mut reader = RecordingReader::open(path, with_state)?;
    let (mut sensors, mut commands, mut states) = (Vec::new(), Vec::new(), Vec::new());
    while let Some(step) = reader.next_step()? {
        sensors.push(step.sensor);
        commands.push(step.command);
        states.extend(step.state);
    }
    Ok(Recording {
        manifest: reader.manifest,
        info: reader.info,
        summary: reader.summary,
        sensors,
        commands,
        states,
    })
}

/// One recorded step: its sensor frame, the command it applied, and (if asked for) the plant
/// state after it.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// The frame as the plant sensed it (`run_id` and the publish time zero).
    pub sensor: SensorFrame,
    pub command: CommandMsg,
    pub state: Option<StateMsg>,
}

/// The topic a channel carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topic {
    Sensors,
    Command,
    State,
    Other,
}

/// Checks steps rise, with gaps no larger than the losses the summary counts.
#[derive(Default)]
struct StepOrder {
    last: Option<u64>,
    count: u64,
    missing: u64,
}

impl StepOrder {
    fn next(&mut self, what: &str, step: u64, lost: u64) -> Result<(), String> {
        let gap = match self.last {
            Some(last) if step <= last => {
                return Err(format!(
                    "{what} message {} (step {step}) is not after step {last}",
                    self.count
                ))
            }
            Some(last) => step - last - 1,
            None => step,
        };
        self.missing = self.missing.saturating_add(gap);
        if self.missing > lost {
            return Err(format!(
                "{} steps are missing from the {what} messages, but the summary counts {lost} lost",
                self.missing
            ));
        }
        self.last = Some(step);
        self.count += 1;
        Ok(())
    }
}

/// Pairs each step's messages (written sensor, command, state) into [`Step`]s.
struct Assembler {
    topics: BTreeMap<u16, (Topic, Encoding)>,
    with_state: bool,
    /// Steps that are multiples of this carry a state message.
    state_every: u64,
    steps_lost: u64,
    sensors: StepOrder,
    commands: StepOrder,
    sensor: Option<SensorFrame>,
    command: Option<CommandMsg>,
    state_count: usize,
    /// The run manifest's id, which every frame must carry.
    manifest_id: u32,
    /// The run manifest's AMB axes: a command's injection acts on one of them.
    axis_count: usize,
}

impl Assembler {
    /// Takes one record; a complete step comes out.
    fn on_record(&mut self, opcode: u8, data: &[u8]) -> Result<Option<Step>, String> {
        if opcode != op::CHANNEL && opcode != op::MESSAGE {
            // Metadata was read by seeking; indexes and the summary are not needed.
            return Ok(None);
        }
        crate::record_check::lengths_fit(opcode, data)
            .map_err(|e| format!("a corrupt record (opcode {opcode:#04x}): {e}"))?;
        let record = mcap::parse_record(opcode, data)
            .map_err(|e| format!("a corrupt record (opcode {opcode:#04x}) does not parse: {e}"))?;
        match record {
            Record::Channel(c) => {
                let topic = match c.topic.as_str() {
                    "/rotorhil/sensors" => Topic::Sensors,
                    "/rotorhil/command" => Topic::Command,
                    "/rotorhil/state" => Topic::State,
                    _ => Topic::Other,
                };
                let encoding = match (topic, c.message_encoding.parse::<Encoding>()) {
                    (_, Ok(e)) => e,
                    // Another topic's messages are skipped, whatever their encoding.
                    (Topic::Other, Err(_)) => Encoding::Json,
                    (_, Err(e)) => {
                        return Err(format!(
                            "channel {} ({}) has message encoding {e}",
                            c.id, c.topic
                        ))
                    }
                };
                self.topics.insert(c.id, (topic, encoding));
                Ok(None)
            }
            Record::Message { header, data } => match self.topics.get(&header.channel_id) {
                Some(&(Topic::Sensors, e)) => {
                    self.on_sensor(decode_frame(e, &data, header.log_time)?)
                }
                Some(&(Topic::Command, e)) => {
                    // The frame of its step came just before it, at the same log time.
                    let step = self
                        .sensor
                        .filter(|s| s.sim_time_ns == header.log_time)
                        .map(|s| s.step);
                    self.on_command(decode_command(e, &data, step)?)
                }
                Some(&(Topic::State, e)) if self.with_state => {
                    let state = decode_state(e, &data)?;
                    self.on_state(state)
                }
                Some(_) => Ok(None),
                None => Err(format!(
                    "a message on channel {} that was never defined",
                    header.channel_id
                )),
            },
            _ => Ok(None),
        }
    }

    fn incomplete(&self) -> Option<String> {
        let step = self.sensor.as_ref()?.step;
        Some(match self.command {
            None => format!("step {step} has a sensor message but no command message"),
            Some(_) => format!("step {step} has no state message"),
        })
    }

    fn on_sensor(&mut self, m: SensorFrame) -> Result<Option<Step>, String> {
        if let Some(e) = self.incomplete() {
            return Err(e);
        }
        if m.manifest_id != self.manifest_id {
            return Err(format!(
                "the frame of step {} is of manifest {:#010x}, the run's is {:#010x}",
                m.step, m.manifest_id, self.manifest_id
            ));
        }
        self.sensors.next("sensor", m.step, self.steps_lost)?;
        self.sensor = Some(m);
        Ok(None)
    }

    fn on_command(&mut self, m: CommandMsg) -> Result<Option<Step>, String> {
        self.commands.next("command", m.step, self.steps_lost)?;
        if m.injected_axis as usize >= self.axis_count {
            return Err(format!(
                "the command of step {} injects on axis {}; the run's manifest has {} axes",
                m.step, m.injected_axis, self.axis_count
            ));
        }
        match self.sensor {
            Some(s) if s.step == m.step && self.command.is_none() => {}
            _ => {
                return Err(format!(
                    "the sensor and command messages are not of the same steps (a command of step {} after the sensor message of step {:?})",
                    m.step,
                    self.sensor.map(|s| s.step)
                ))
            }
        }
        if self.with_state && m.step.is_multiple_of(self.state_every) {
            self.command = Some(m);
            return Ok(None);
        }
        let sensor = self.sensor.take().expect("checked above");
        Ok(Some(Step {
            sensor,
            command: m,
            state: None,
        }))
    }

    fn on_state(&mut self, m: StateMsg) -> Result<Option<Step>, String> {
        let (Some(sensor), Some(command)) = (self.sensor, self.command.take()) else {
            return Err(format!(
                "a state message of step {} without the sensor and command messages of its step",
                m.step
            ));
        };
        if m.step != sensor.step {
            return Err(format!(
                "a state message of step {} after the messages of step {}",
                m.step, sensor.step
            ));
        }
        if m.x.len() != self.state_count {
            return Err(format!(
                "the state message of step {} has {} values, the run has {} states",
                m.step,
                m.x.len(),
                self.state_count
            ));
        }
        self.sensor = None;
        self.command = None;
        Ok(Some(Step {
            sensor,
            command,
            state: Some(m),
        }))
    }

    /// At the end of the data: no half step, and as many steps as the summary recorded.
    fn finish(&self, steps_recorded: u64) -> Result<(), String> {
        if let Some(e) = self.incomplete() {
            return Err(e);
        }
        for (what, order) in [("sensor", &self.sensors), ("command", &self.commands)] {
            if order.count != steps_recorded {
                return Err(format!(
                    "{} {what} messages, but the summary says {steps_recorded} steps were recorded",
                    order.count
                ));
            }
        }
        Ok(())
    }
}

/// Streams a recording step by step; memory is bounded by one chunk (and
/// [`RECORD_LENGTH_LIMIT`]), not by the file.
pub struct RecordingReader<R: Read + Seek = BufReader<File>> {
    path: String,
    src: R,
    reader: LinearReader,
    /// Bytes handed to the linear reader so far: where it is in the file.
    offset: u64,
    file_len: u64,
    info: RunInfo,
    manifest: Manifest,
    summary: Summary,
    parts: Assembler,
    done: bool,
    failed: bool,
}

impl RecordingReader {
    /// Opens `path`: reads the run metadata and summary (by seeking), ready to stream the
    /// steps. `with_state` also yields every step's plant state.
    pub fn open(path: &Path, with_state: bool) -> Result<Self, RecordError> {
        let name = path.display().to_string();
        let file = File::open(path).map_err(|source| RecordError::Io {
            path: name.clone(),
            what: "opening the recording",
            source,
        })?;
        Self::from_source(&name, BufReader::with_capacity(256 << 10, file), with_state)
    }
}

impl<R: Read + Seek> RecordingReader<R> {
    /// As [`RecordingReader::open`], on any seekable source called `name` in errors.
    pub fn from_source(name: &str, mut src: R, with_state: bool) -> Result<Self, RecordError> {
        let opened = crate::summary_read::open(&mut src, name)?;
        src.seek(SeekFrom::Start(0))
            .map_err(|source| RecordError::Io {
                path: name.to_owned(),
                what: "seeking in the recording",
                source,
            })?;
        let reader = LinearReader::new_with_options(
            LinearReaderOptions::default()
                // Check a chunk whole before yielding any of its messages: a corrupt chunk
                // yields none (a chunk is at most the length limit, decompressed).
                .with_prevalidate_chunk_crcs(true)
                .with_validate_data_section_crc(true)
                .with_check_finishes_after_end_magic(true)
                .with_record_length_limit(RECORD_LENGTH_LIMIT),
        );
        Ok(RecordingReader {
            path: name.to_owned(),
            src,
            reader,
            offset: 0,
            file_len: opened.file_len,
            parts: Assembler {
                topics: BTreeMap::new(),
                with_state,
                state_every: opened.info.state_every_steps,
                steps_lost: opened.summary.steps_lost,
                sensors: StepOrder::default(),
                commands: StepOrder::default(),
                sensor: None,
                command: None,
                state_count: opened.info.state_count,
                manifest_id: opened.manifest.id,
                axis_count: opened.manifest.axes().len(),
            },
            manifest: opened.manifest,
            info: opened.info,
            summary: opened.summary,
            done: false,
            failed: false,
        })
    }

    /// The run's metadata (`rotorhil.run`).
    pub fn info(&self) -> &RunInfo {
        &self.info
    }

    /// The run's manifest (from `rotorhil.run`, its id checked): what the frames' channels are.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The run's summary (`rotorhil.summary`): steps, losses, events, digest.
    pub fn summary(&self) -> &Summary {
        &self.summary
    }

    /// The file's name as errors give it.
    pub fn path(&self) -> &str {
        &self.path
    }

    fn error(&self, message: impl std::fmt::Display) -> RecordError {
        RecordError::content(
            &self.path,
            format!(
                "{message} (reading at byte {} of {})",
                self.offset, self.file_len
            ),
        )
    }

    /// The next step, `None` after the last (once the whole file, to its end magic, has been
    /// read and checked against the summary). After an error every later call fails too, so
    /// a caller that goes on cannot mistake a corrupt file for a shorter one.
    pub fn next_step(&mut self) -> Result<Option<Step>, RecordError> {
        if self.failed {
            return Err(self.error("an earlier error stopped the reading"));
        }
        let step = self.next_step_inner();
        self.failed = step.is_err();
        step
    }

    fn next_step_inner(&mut self) -> Result<Option<Step>, RecordError> {
        if self.done {
            return Ok(None);
        }
        loop {
            let need = match self.reader.next_event() {
                None => break,
                Some(Err(e)) => {
                    let e = match e {
                        mcap::McapError::UnexpectedEof => {
                            format!("truncated: the MCAP data ends inside a record ({e})")
                        }
                        e => format!("corrupt MCAP data: {e}"),
                    };
                    return Err(self.error(e));
                }
                Some(Ok(LinearReadEvent::ReadRequest(n))) => n,
                Some(Ok(LinearReadEvent::Record { data, opcode })) => {
                    match self.parts.on_record(opcode, data) {
                        Ok(Some(step)) => return Ok(Some(step)),
                        Ok(None) => continue,
                        Err(e) => {
                            return Err(RecordError::content(
                                &self.path,
                                format!(
                                    "{e} (reading at byte {} of {})",
                                    self.offset, self.file_len
                                ),
                            ))
                        }
                    }
                }
            };
            // Never more than asked for (the reader allocates what it is handed), at most
            // 1 MiB at a time: a prevalidated chunk is read in pieces.
            let buf = self.reader.insert(need.clamp(1, 1 << 20));
            let got = read_some(&mut self.src, buf).map_err(|source| RecordError::Io {
                path: self.path.clone(),
                what: "reading the recording",
                source,
            })?;
            self.reader.notify_read(got);
            self.offset += got as u64;
        }
        self.parts
            .finish(self.summary.steps_recorded)
            .map_err(|e| self.error(e))?;
        self.done = true;
        Ok(None)
    }
}
