//! rotorhil recordings: every step's sensor frame, the command the step applied and the plant
//! state, in an MCAP file that Foxglove and PlotJuggler open (JSON messages with JSON schemas,
//! zstd chunks, log time = simulated time).
//!
//! The real-time side ([`RecordPort`]) only copies a step into a preallocated batch and swaps
//! full batches with a writer thread over bounded channels: no allocation, no lock, no I/O.
//! When the writer falls behind and no empty batch is left, the step is dropped and counted,
//! and the count is written into the file and reported: nothing is lost silently.
//!
//! Topics: `/rotorhil/sensors` (the protocol-2 frame), `/rotorhil/command`, `/rotorhil/state`,
//! `/rotorhil/keyframe` (every `keyframe_every_steps`: what a replay resumes from,
//! [`rotorhil_rt::keyframe`]);
//! metadata records `rotorhil.run` (at the start: rig, fingerprint, step, speed, delay, and the
//! run's manifest, which names the frames' channels) and
//! `rotorhil.summary` (at the end: steps, losses, events, the sensor digest).
//! [`RecordingReader`] reads a file back for replay and export step by step (memory bounded by
//! one chunk), with a clear error for a truncated or corrupt one; [`read`] collects it whole.

mod encoding;
mod keyframe_pb;
mod messages;
mod reader;
mod record_check;
mod state_read;
mod summary_read;
mod writer;

pub use messages::{
    CommandMsg, Encoding, RunInfo, StateMsg, Summary, FORMAT, FORMAT_2, KEYFRAME_TOPIC,
    MIN_KEYFRAME_EVERY_STEPS,
};
pub use reader::{read, Recording, RecordingReader, Step};
pub use summary_read::{MAX_STATE_COUNT, RECORD_LENGTH_LIMIT};
pub use writer::{start, start_with_keyframes, RecordPort, Recorder, RecordingOutcome};

/// A fingerprint of a rig as parsed (its spec and rotor, every value exact): a replay on
/// another rig could not give the same bits, so it is refused up front.
pub fn rig_fingerprint(rig: &rotorhil_plant::rig::Rig) -> String {
    let text = format!("{:?}\n{:?}", rig.spec, rig.rotor);
    blake3::hash(text.as_bytes()).to_hex().to_string()
}

/// Errors of writing or reading a recording, each naming the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{path}: {what}: {source}")]
    Io {
        path: String,
        what: &'static str,
        source: std::io::Error,
    },
    #[error("{path}: {what}: {source}")]
    Mcap {
        path: String,
        what: &'static str,
        source: mcap::McapError,
    },
    #[error("{path}: {message}")]
    Content { path: String, message: String },
}

impl RecordError {
    fn content(path: &str, message: impl Into<String>) -> Self {
        RecordError::Content {
            path: path.to_owned(),
            message: message.into(),
        }
    }
}
