//! The run's outputs — the recording, the histogram logs, the summary JSON — started before
//! the loop and finished after it, each on its own: one that fails (a full disk, a refused
//! path) is reported with what it lost and never takes another one, or the terminal summary,
//! down. Every file is created through `rotorhil_rt::output_file` (no symlinks followed, no
//! file of another user written, 0600).

use std::cell::RefCell;
use std::path::Path;

use anyhow::Context;
use rotorhil_record::{RecordPort, Recorder, RecordingOutcome, RunInfo};
use rotorhil_rt::histogram_log::LogOutcome;
use rotorhil_rt::lockstep::LockstepOutcome;

use crate::summary::HistogramLogs;

/// A recording in progress: the loop's port and the writer's side.
pub type Recording = (RefCell<RecordPort>, Recorder);

/// Starts `--record FILE` (a refused or unwritable path fails the run before it starts).
pub fn start_recording(
    path: &Path,
    info: &RunInfo,
    keyframe: &rotorhil_rt::keyframe::KeyframeBuf,
    lockstep: bool,
) -> anyhow::Result<Recording> {
    let (mut port, recorder) = rotorhil_record::start_with_keyframes(path, info, Some(keyframe))
        .with_context(|| format!("starting the recording {}", path.display()))?;
    // In lockstep nothing has a deadline: wait for the writer instead of dropping steps.
    port.set_blocking(lockstep);
    Ok((RefCell::new(port), recorder))
}

/// Finishes the recording; a failure comes back as an outcome carrying the error and the
/// counts of what was lost (the summary's `recording` is never null when one was asked for).
pub fn finish_recording(recording: Recording, outcome: &LockstepOutcome) -> RecordingOutcome {
    let (port, recorder) = recording;
    let r = recorder.finish_reporting(
        port.into_inner(),
        &outcome.applied_events,
        outcome.unlogged_events,
        &outcome.sensor_digest,
    );
    if let Some(e) = &r.error {
        eprintln!(
            "rotorhild: warning: the recording failed: {e} ({} steps lost)",
            r.steps_lost
        );
    }
    r
}

/// The `--histograms` part of the summary, with a warning on stderr if writing failed.
pub fn histogram_logs(dir: Option<&Path>, log: &LogOutcome) -> Option<HistogramLogs> {
    let dir = dir?;
    if let Some(e) = &log.error {
        eprintln!("rotorhild: warning: the histogram logs failed: {e}");
    }
    Some(HistogramLogs {
        dir: dir.display().to_string(),
        intervals_written: log.intervals_written,
        intervals_lost: log.intervals_lost,
        error: log.error.clone(),
    })
}

/// Checks `--summary-json FILE` before the run (written only at its end).
pub fn check_summary_path(path: Option<&Path>) -> anyhow::Result<()> {
    if let Some(p) = path {
        rotorhil_rt::output_file::check(p).context("--summary-json")?;
        if let Some(d) = p.parent().filter(|d| !d.as_os_str().is_empty()) {
            anyhow::ensure!(
                d.is_dir(),
                "--summary-json {}: the directory {} does not exist",
                p.display(),
                d.display()
            );
        }
    }
    Ok(())
}

/// Writes `--summary-json FILE` (0600, no symlink followed), synced, so a full disk is an
/// error here and not a truncated file found later.
pub fn write_summary_json(path: &Path, summary: &impl serde::Serialize) -> anyhow::Result<()> {
    use std::io::Write;
    let text = serde_json::to_string_pretty(summary)? + "\n";
    let mut f = rotorhil_rt::output_file::create(path)
        .with_context(|| format!("writing the summary {}", path.display()))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .with_context(|| format!("writing the summary {}", path.display()))
}
