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
use rotorhil_rt::keyframe::Keyframe;

use crate::encoding::{decode_command, decode_frame, decode_keyframe, decode_state};
use crate::messages::{CommandMsg, Encoding, RunInfo, StateMsg, Summary, KEYFRAME_TOPIC};
use crate::summary_read::{read_some, SummaryIndex, RECORD_LENGTH_LIMIT};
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
    /// Empty unless the states were asked for; every keyframe, in step order.
    pub keyframes: Vec<Keyframe>,
}

/// Reads all of `path`; `with_state` also loads the plant state of every step. Holds every
/// message in memory: for long recordings use [`RecordingReader`].
pub fn read(path: &Path, with_state: bool) -> Result<Recording, RecordError> {
    let mut reader = RecordingReader::open(path, with_state)?;
    let (mut sensors, mut commands, mut states) = (Vec::new(), Vec::new(), Vec::new());
    let mut keyframes = Vec::new();
    while let Some(step) = reader.next_step()? {
        sensors.push(step.sensor);
        commands.push(step.command);
        states.extend(step.state);
        keyframes.extend(step.keyframe.map(|k| *k));
    }
    Ok(Recording {
        manifest: reader.manifest,
        info: reader.info,
        summary: reader.summary,
        sensors,
        commands,
        states,
        keyframes,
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
    /// The keyframe of this step (taken before it: a run resumed from it steps this step
    /// first), when the reader decodes keyframes (with the states) and the run wrote one.
    pub keyframe: Option<Box<Keyframe>>,
}

/// What the assembler puts out: a whole step, or the keyframe a seek was looking for (once a
/// read; moved out at once, never stored).
#[allow(clippy::large_enum_variant)]
enum Out {
    Step(Step),
    Keyframe(Box<Keyframe>),
}

/// A seek in progress: the keyframe of `step`, logged at `time_ns`; every message before it
/// is skipped without being decoded.
#[derive(Debug, Clone, Copy)]
struct KeyframeSeek {
    step: u64,
    time_ns: u64,
}

/// The topic a channel carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Topic {
    Sensors,
    Command,
    State,
    Keyframe,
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
    /// The keyframe read for the step whose messages come next (decoded with the states).
    keyframe: Option<Box<Keyframe>>,
    /// Looking for a keyframe (see [`RecordingReader::seek_keyframe`]); once found, the step
    /// reading starts at its step.
    seek: Option<KeyframeSeek>,
    /// The step the reading started at (0, or the keyframe's after a seek).
    first_step: u64,
}

impl Assembler {
    /// The channel `id` carries `topic` in `encoding` (from a channel record, or the summary's
    /// copy of it).
    fn channel(&mut self, id: u16, topic: &str, encoding: &str) -> Result<(), String> {
        let topic = match topic {
            "/rotorhil/sensors" => Topic::Sensors,
            "/rotorhil/command" => Topic::Command,
            "/rotorhil/state" => Topic::State,
            KEYFRAME_TOPIC => Topic::Keyframe,
            _ => Topic::Other,
        };
        let encoding = match (topic, encoding.parse::<Encoding>()) {
            (_, Ok(e)) => e,
            // Another topic's messages are skipped, whatever their encoding.
            (Topic::Other, Err(_)) => Encoding::Json,
            (_, Err(e)) => return Err(format!("channel {id} has message encoding {e}")),
        };
        self.topics.insert(id, (topic, encoding));
        Ok(())
    }

    /// Takes one record; a complete step (or a sought keyframe) comes out.
    fn on_record(&mut self, opcode: u8, data: &[u8]) -> Result<Option<Out>, String> {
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
                self.channel(c.id, &c.topic, &c.message_encoding)
                    .map_err(|e| format!("{e} ({})", c.topic))?;
                Ok(None)
            }
            Record::Message { header, data } if self.seek.is_some() => {
                self.on_seeking(header.channel_id, header.log_time, &data)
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
                Some(&(Topic::Keyframe, e)) if self.with_state => {
                    self.on_keyframe(decode_keyframe(e, &data)?)?;
                    Ok(None)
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

    /// A message while seeking: the sought keyframe, or a message before it (skipped, not
    /// decoded).
    fn on_seeking(
        &mut self,
        channel: u16,
        log_time: u64,
        data: &[u8],
    ) -> Result<Option<Out>, String> {
        let seek = self.seek.expect("seeking");
        let topic = self.topics.get(&channel).copied();
        if topic.is_none() {
            return Err(format!(
                "a message on channel {channel} that was never defined"
            ));
        }
        if log_time > seek.time_ns {
            return Err(format!(
                "no keyframe of step {} before the messages of later steps",
                seek.step
            ));
        }
        match topic {
            Some((Topic::Keyframe, e)) if log_time == seek.time_ns => {
                let kf = decode_keyframe(e, data)?;
                if kf.step != seek.step {
                    return Err(format!(
                        "the keyframe logged at the time of step {} is of step {}",
                        seek.step, kf.step
                    ));
                }
                self.seek = None;
                self.first_step = kf.step;
                // Reading goes on from this step: the steps before it count as read.
                for order in [&mut self.sensors, &mut self.commands] {
                    order.last = kf.step.checked_sub(1);
                }
                Ok(Some(Out::Keyframe(Box::new(kf))))
            }
            _ => Ok(None),
        }
    }

    fn on_keyframe(&mut self, kf: Keyframe) -> Result<(), String> {
        if self.sensor.is_some() || self.keyframe.is_some() {
            return Err(format!(
                "the keyframe of step {} is not between two steps' messages",
                kf.step
            ));
        }
        self.keyframe = Some(Box::new(kf));
        Ok(())
    }

    /// The step `sensor` with its command and state, and the keyframe read before it (which
    /// must be of its step).
    fn step(
        &mut self,
        sensor: SensorFrame,
        command: CommandMsg,
        state: Option<StateMsg>,
    ) -> Result<Option<Out>, String> {
        let keyframe = self.keyframe.take();
        if let Some(k) = &keyframe {
            if k.step != sensor.step {
                return Err(format!(
                    "a keyframe of step {} before the messages of step {}",
                    k.step, sensor.step
                ));
            }
        }
        Ok(Some(Out::Step(Step {
            sensor,
            command,
            state,
            keyframe,
        })))
    }

    fn incomplete(&self) -> Option<String> {
        let step = self.sensor.as_ref()?.step;
        Some(match self.command {
            None => format!("step {step} has a sensor message but no command message"),
            Some(_) => format!("step {step} has no state message"),
        })
    }

    fn on_sensor(&mut self, m: SensorFrame) -> Result<Option<Out>, String> {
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

    fn on_command(&mut self, m: CommandMsg) -> Result<Option<Out>, String> {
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
        self.step(sensor, m, None)
    }

    fn on_state(&mut self, m: StateMsg) -> Result<Option<Out>, String> {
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
        self.step(sensor, command, Some(m))
    }

    /// At the end of the data: no half step, and as many steps as the summary recorded (from
    /// the step the reading started at, which a recording that lost none has all of).
    fn finish(&self, steps_recorded: u64) -> Result<(), String> {
        if let Some(s) = self.seek {
            return Err(format!("no keyframe of step {} in the file", s.step));
        }
        if let Some(e) = self.incomplete() {
            return Err(e);
        }
        if let Some(k) = &self.keyframe {
            return Err(format!("a keyframe of step {} after the last step", k.step));
        }
        for (what, order) in [("sensor", &self.sensors), ("command", &self.commands)] {
            let count = order.count + self.first_step;
            let fits = if self.first_step == 0 || self.steps_lost == 0 {
                count == steps_recorded
            } else {
                count <= steps_recorded + self.steps_lost
            };
            if !fits {
                return Err(format!(
                    "{} {what} messages from step {}, but the summary says {steps_recorded} steps were recorded",
                    order.count, self.first_step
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
    /// The summary's channels and chunk indexes (for a seek).
    index: SummaryIndex,
    /// Whether anything of the data section has been read (a seek must come first).
    started: bool,
    /// Bytes of the data section read so far (a seek skips the chunks before its keyframe).
    bytes_read: u64,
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
        let reader = linear_reader(true);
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
                keyframe: None,
                seek: None,
                first_step: 0,
            },
            manifest: opened.manifest,
            info: opened.info,
            summary: opened.summary,
            done: false,
            failed: false,
            index: opened.index,
            started: false,
            bytes_read: 0,
        })
    }

    /// Positions the reader at the keyframe of step `step` and returns it: [`Self::next_step`]
    /// then yields step `step` and the ones after it. Must come before the first
    /// `next_step`. The chunk that holds the keyframe is found through the summary's chunk
    /// indexes and read from its start (the chunks before it are not read); a file without
    /// chunk indexes is read from its start, the messages before the keyframe skipped without
    /// being decoded. An error names the step when the file has no keyframe of it.
    pub fn seek_keyframe(&mut self, step: u64) -> Result<Keyframe, RecordError> {
        let every = self.info.keyframe_every_steps;
        if self.started {
            return Err(self.error("a seek after the reading has started"));
        }
        if every == 0 || step == 0 || !step.is_multiple_of(every) {
            return Err(RecordError::content(
                &self.path,
                format!(
                    "no keyframe of step {step}: the recording has keyframes {}",
                    match every {
                        0 => "at no step".to_owned(),
                        n => format!("at the multiples of {n} steps, from {n}"),
                    }
                ),
            ));
        }
        let time_ns = step.wrapping_mul(self.info.step_ns);
        let chunk = self
            .index
            .chunks
            .iter()
            .find(|c| c.end_time >= time_ns)
            .copied();
        if chunk.is_none() && !self.index.chunks.is_empty() {
            return Err(RecordError::content(
                &self.path,
                format!("no keyframe of step {step}: the recording's messages end before its time"),
            ));
        }
        if let Some(c) = chunk.filter(|c| c.offset >= 8 && c.offset < self.file_len) {
            self.src
                .seek(SeekFrom::Start(c.offset))
                .map_err(|source| RecordError::Io {
                    path: self.path.clone(),
                    what: "seeking in the recording",
                    source,
                })?;
            self.offset = c.offset;
            // Mid-file: no start magic, and the data section's CRC covers bytes not read.
            self.reader = linear_reader(false);
            for (id, topic, encoding) in std::mem::take(&mut self.index.channels) {
                if let Err(e) = self.parts.channel(id, &topic, &encoding) {
                    return Err(self.error(format!("the summary's {e} ({topic})")));
                }
            }
        }
        self.parts.seek = Some(KeyframeSeek { step, time_ns });
        self.started = true;
        match self.next_out() {
            Ok(Some(Out::Keyframe(kf))) => Ok(*kf),
            Ok(Some(Out::Step(_))) => unreachable!("no step comes out while seeking"),
            Ok(None) => {
                self.failed = true;
                Err(self.error(format!("no keyframe of step {step} in the file")))
            }
            Err(e) => {
                self.failed = true;
                Err(e)
            }
        }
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

    /// Bytes of the data section read so far (the summary section read at the open aside).
    pub fn bytes_read(&self) -> u64 {
        self.bytes_read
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
        self.started = true;
        match self.next_out()? {
            Some(Out::Step(s)) => Ok(Some(s)),
            Some(Out::Keyframe(_)) => unreachable!("a keyframe comes out only while seeking"),
            None => Ok(None),
        }
    }

    /// The next thing the assembler puts out; `None` at the end of the file (checked).
    fn next_out(&mut self) -> Result<Option<Out>, RecordError> {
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
                        Ok(Some(out)) => return Ok(Some(out)),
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
            self.bytes_read += got as u64;
        }
        self.parts
            .finish(self.summary.steps_recorded)
            .map_err(|e| self.error(e))?;
        self.done = true;
        Ok(None)
    }
}

/// The linear reader of the data section: every chunk checked whole before any of its messages
/// is yielded (a corrupt chunk yields none; a chunk is at most the length limit, decompressed).
/// `from_start`: at the file's start (its magic, and the data section's CRC checked); else at
/// a chunk a seek found.
fn linear_reader(from_start: bool) -> LinearReader {
    LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(!from_start)
            .with_prevalidate_chunk_crcs(true)
            .with_validate_data_section_crc(from_start)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(RECORD_LENGTH_LIMIT),
    )
}
