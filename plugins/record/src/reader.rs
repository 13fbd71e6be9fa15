//! Reading a recording back: the run's metadata, every step's sensor frame and command (and
//! optionally the state), and the summary; a truncated or corrupt file is an error that says
//! so, never a shorter recording.

use std::collections::BTreeMap;
use std::path::Path;

use mcap::read::{ChunkFlattener, Options};
use mcap::records::Record;

use crate::messages::{CommandMsg, RunInfo, SensorMsg, StateMsg, Summary, FORMAT};
use crate::RecordError;

/// A whole recording, in step order.
#[derive(Debug, Clone, PartialEq)]
pub struct Recording {
    pub info: RunInfo,
    pub summary: Summary,
    pub sensors: Vec<SensorMsg>,
    pub commands: Vec<CommandMsg>,
    /// Empty unless asked for.
    pub states: Vec<StateMsg>,
}

fn json<T: serde::de::DeserializeOwned>(
    path: &str,
    what: &str,
    data: &[u8],
) -> Result<T, RecordError> {
    serde_json::from_slice(data)
        .map_err(|e| RecordError::content(path, format!("a {what} message is not valid: {e}")))
}

/// Reads `path`; `with_state` also loads the plant state of every step.
pub fn read(path: &Path, with_state: bool) -> Result<Recording, RecordError> {
    let name = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|source| RecordError::Io {
        path: name.clone(),
        what: "reading the recording",
        source,
    })?;
    if bytes.len() < 8 || &bytes[..8] != mcap::MAGIC {
        return Err(RecordError::content(
            &name,
            "not an MCAP file (it does not start with the MCAP magic bytes)",
        ));
    }
    if !bytes.ends_with(mcap::MAGIC) {
        return Err(RecordError::content(
            &name,
            format!(
                "truncated: the MCAP file ends after {} bytes without its footer and end magic (the recording did not finish, or the file was cut)",
                bytes.len()
            ),
        ));
    }
    let reader = ChunkFlattener::new_with_options(&bytes, Options::ValidateChunkCrcs.into())
        .map_err(|source| RecordError::Mcap {
            path: name.clone(),
            what: "opening",
            source,
        })?;
    let mut topics: BTreeMap<u16, String> = BTreeMap::new();
    let (mut info, mut summary) = (None, None);
    let (mut sensors, mut commands, mut states) = (Vec::new(), Vec::new(), Vec::new());
    for record in reader {
        let record = record.map_err(|source| RecordError::Mcap {
            path: name.clone(),
            what: "corrupt MCAP data",
            source,
        })?;
        match record {
            Record::Channel(c) => {
                topics.insert(c.id, c.topic.clone());
            }
            Record::Metadata(m) => {
                let text = m.metadata.get("json").cloned().unwrap_or_default();
                match m.name.as_str() {
                    "rotorhil.run" => {
                        info = Some(json::<RunInfo>(&name, "run metadata", text.as_bytes())?)
                    }
                    "rotorhil.summary" => {
                        summary = Some(json::<Summary>(&name, "summary", text.as_bytes())?)
                    }
                    _ => {}
                }
            }
            Record::Message { header, data } => {
                match topics.get(&header.channel_id).map(String::as_str) {
                    Some("/rotorhil/sensors") => sensors.push(json(&name, "sensor", &data)?),
                    Some("/rotorhil/command") => commands.push(json(&name, "command", &data)?),
                    Some("/rotorhil/state") if with_state => {
                        states.push(json(&name, "state", &data)?)
                    }
                    Some(_) => {}
                    None => {
                        return Err(RecordError::content(
                            &name,
                            format!(
                                "a message on channel {} that was never defined",
                                header.channel_id
                            ),
                        ))
                    }
                }
            }
            _ => {}
        }
    }
    let info = info.ok_or_else(|| {
        RecordError::content(&name, "not a rotorhil recording: no rotorhil.run metadata")
    })?;
    if info.format != FORMAT {
        return Err(RecordError::content(
            &name,
            format!("format {:?}; this rotorhil reads {FORMAT:?}", info.format),
        ));
    }
    let summary = summary.ok_or_else(|| {
        RecordError::content(&name, "no rotorhil.summary: the recording did not finish")
    })?;
    for (what, steps) in [
        (
            "sensor",
            sensors
                .iter()
                .map(|m: &SensorMsg| m.step)
                .collect::<Vec<_>>(),
        ),
        (
            "command",
            commands.iter().map(|m: &CommandMsg| m.step).collect(),
        ),
    ] {
        // Steps rise one by one, or, where the writer lost steps, with gaps that add up to no
        // more than the losses the summary counts.
        let mut missing = 0u64;
        for (i, pair) in steps.windows(2).enumerate() {
            if pair[1] <= pair[0] {
                return Err(RecordError::content(
                    &name,
                    format!(
                        "{what} message {} (step {}) is not after step {}",
                        i + 1,
                        pair[1],
                        pair[0]
                    ),
                ));
            }
            missing += pair[1] - pair[0] - 1;
        }
        missing += steps.first().copied().unwrap_or(0);
        if missing > summary.steps_lost {
            return Err(RecordError::content(
                &name,
                format!(
                    "{missing} steps are missing from the {what} messages, but the summary counts {} lost",
                    summary.steps_lost
                ),
            ));
        }
        if steps.len() as u64 != summary.steps_recorded {
            return Err(RecordError::content(
                &name,
                format!(
                    "{} {what} messages, but the summary says {} steps were recorded",
                    steps.len(),
                    summary.steps_recorded
                ),
            ));
        }
    }
    if sensors.iter().zip(&commands).any(|(s, c)| s.step != c.step) {
        return Err(RecordError::content(
            &name,
            "the sensor and command messages are not of the same steps",
        ));
    }
    Ok(Recording {
        info,
        summary,
        sensors,
        commands,
        states,
    })
}
