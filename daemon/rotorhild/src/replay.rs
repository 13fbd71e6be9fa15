//! `rotorhild --replay FILE`: re-runs a recording's command stream and events on the plant, in
//! lockstep, and checks every sensor frame against the recorded one bit for bit.
//!
//! The recording is streamed ([`RecordingReader`]): the run's metadata and summary (events,
//! digest, losses) come from the summary section first, then the steps are read as the replay
//! reaches them, `d + 1` steps ahead at most, so memory does not grow with the recording.
//!
//! `--from-step K` resumes from the latest keyframe at or before `K` (step 0, the run's start,
//! before the first one): the reader seeks to the chunk holding it through the file's chunk
//! indexes, the plant state and the injection come from it, and the command slots are primed
//! with the recorded commands the steps from the keyframe on applied — the loop a replay from
//! step 0 would have there (a replay applies no link faults: the recorded commands carry them).
//! Every frame from the keyframe on is checked; the digest then covers those steps only.

use std::collections::VecDeque;
use std::path::Path;

use anyhow::{bail, ensure, Context};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_record::{RecordError, RecordingReader, Step};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{
    CommandSource, Event, LockstepOptions, ScheduledEvent, Stepper, MAX_INPUT_DELAY_STEPS,
};
use serde::Serialize;

use crate::args::Args;

/// Answers each frame with the command the recording applied `d` steps later, so the sink
/// hands every step exactly the recorded command, and compares the frame with the recorded one.
struct Recorded {
    reader: RecordingReader,
    /// Read-ahead: the steps from the current frame's up to `d` later.
    ahead: VecDeque<Step>,
    delay: u64,
    ended: bool,
    error: Option<RecordError>,
    mismatched: u64,
    first_mismatch: Option<u64>,
}

impl Recorded {
    /// Reads on until step `step` is in `ahead` (or the recording ends or fails).
    fn read_to(&mut self, step: u64) {
        while !self.ended && self.ahead.back().is_none_or(|s| s.sensor.step < step) {
            match self.reader.next_step() {
                Ok(Some(s)) => self.ahead.push_back(s),
                Ok(None) => self.ended = true,
                Err(e) => {
                    self.error = Some(e);
                    self.ended = true;
                }
            }
        }
    }

    /// After the last step: the rest of the file must read cleanly (its end is checked
    /// against the summary).
    fn finish(mut self) -> Result<(), RecordError> {
        self.read_to(u64::MAX);
        match self.error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}

impl CommandSource for Recorded {
    fn on_frame(&mut self, r: &SensorFrame, sink: &mut CommandSink) {
        self.read_to(r.step + self.delay);
        while self.ahead.front().is_some_and(|s| s.sensor.step < r.step) {
            self.ahead.pop_front();
        }
        let same = self
            .ahead
            .front()
            .is_some_and(|s| rotorhil_rt::wire::same_bits(&s.sensor, r));
        if !same {
            self.mismatched += 1;
            self.first_mismatch.get_or_insert(r.step);
        }
        if let Some(s) = self
            .ahead
            .iter()
            .find(|s| s.command.step == r.step + self.delay)
        {
            sink.submit(r.step, s.command.command());
        }
    }
}

/// What a replay found.
#[derive(Debug, Clone, Serialize)]
struct ReplaySummary {
    recording: String,
    /// Steps replayed (from `started_at_step` to the end).
    steps: u64,
    /// `--from-step`, and the step the replay started at: the keyframe's at or before it (0:
    /// the run's start).
    from_step: Option<u64>,
    started_at_step: u64,
    /// The digest of the steps replayed; compared with the recorded one only from step 0.
    sensor_digest: String,
    recorded_sensor_digest: String,
    identical: bool,
    mismatched_steps: u64,
    first_mismatch_step: Option<u64>,
}

/// The recorded events a replay applies: every one but the link faults (the recorded commands
/// already carry what they did to the loop: re-applying them would drop or delay the recorded
/// commands a second time), and plant faults without their durations (each end is in the log
/// as its own `clear_fault`, at the step it happened).
pub fn replayed_events(events: &[ScheduledEvent]) -> Vec<ScheduledEvent> {
    events
        .iter()
        .filter_map(|e| match e.event {
            Event::Fault { fault, .. } if fault.is_link() => None,
            Event::ClearFault { target } if target.fault.is_link() => None,
            Event::Fault { fault, .. } => Some(ScheduledEvent {
                step: e.step,
                event: Event::Fault {
                    fault,
                    duration_s: None,
                },
            }),
            _ => Some(*e),
        })
        .collect()
}

pub fn run(args: &Args, path: &Path) -> anyhow::Result<()> {
    let reader = RecordingReader::open(path, false).context("reading the recording")?;
    let (info, summary) = (reader.info().clone(), reader.summary().clone());
    ensure!(
        summary.steps_lost == 0,
        "{}: the recording lost {} steps, so its command stream is incomplete and cannot be replayed bit for bit",
        path.display(),
        summary.steps_lost
    );
    ensure!(
        summary.unlogged_events == 0,
        "{}: {} events of the run were applied after its event log was full, so a replay cannot re-apply them",
        path.display(),
        summary.unlogged_events
    );
    ensure!(
        info.input_delay_steps <= MAX_INPUT_DELAY_STEPS as u64,
        "{}: input delay {} steps in the run metadata; the loop supports at most {MAX_INPUT_DELAY_STEPS}",
        path.display(),
        info.input_delay_steps
    );
    let rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    let fingerprint = rotorhil_record::rig_fingerprint(&rig);
    if fingerprint != info.rig_fingerprint {
        bail!(
            "{} was recorded on rig {} (fingerprint {}), not on {} (fingerprint {}): pass the same --config",
            path.display(),
            info.rig_source,
            info.rig_fingerprint.get(..16).unwrap_or(&info.rig_fingerprint),
            rig.source,
            &fingerprint[..16]
        );
    }
    let plant = Plant::new(&rig, false).context("building the plant")?;
    ensure!(
        plant.state_count() == info.state_count,
        "{}: {} states recorded, the plant has {}",
        path.display(),
        info.state_count,
        plant.state_count()
    );
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    ensure!(
        manifest.id == reader.manifest().id,
        "{}: the recording's manifest (id {:#010x}) is not this rig's (id {:#010x})",
        path.display(),
        reader.manifest().id,
        manifest.id
    );
    let steps = summary.steps_recorded;
    let start = match args.from_step {
        None | Some(0) => 0,
        Some(k) => keyframe_step(path, k, steps, info.keyframe_every_steps)?,
    };
    let options = LockstepOptions {
        steps,
        input_delay_steps: info.input_delay_steps as usize,
        events: replayed_events(&summary.events),
        max_current_a: rig.max_control_current_a(),
        safe_action: None,
        answer_stride_steps: 1,
        manifest,
    };
    let mut reader = reader;
    let keyframe = match start {
        0 => None,
        k => Some(reader.seek_keyframe(k).with_context(|| {
            format!(
                "--from-step {}: reading the keyframe of step {k}",
                args.from_step.unwrap_or(k)
            )
        })?),
    };
    let mut source = Recorded {
        reader,
        ahead: VecDeque::with_capacity(MAX_INPUT_DELAY_STEPS + 2),
        delay: info.input_delay_steps,
        ended: false,
        error: None,
        mismatched: 0,
        first_mismatch: None,
    };
    let (mut stepper, mut state) = match &keyframe {
        None => (
            Stepper::new(&plant, &options),
            plant.initial_state(info.speed_rpm * RAD_PER_S_PER_RPM),
        ),
        Some(kf) => {
            let (mut stepper, state) = Stepper::resume_plant(&plant, &options, kf)
                .with_context(|| format!("{}: resuming from the keyframe", path.display()))?;
            // The answers to the `d` steps before the keyframe: the commands the recording
            // applied from its step on.
            let d = info.input_delay_steps;
            source.read_to(start + d.saturating_sub(1));
            for answered in start.saturating_sub(d)..start {
                let applied = answered + d;
                let Some(s) = source.ahead.iter().find(|s| s.command.step == applied) else {
                    break;
                };
                stepper.prime_answer(answered, s.command.command());
            }
            (stepper, state)
        }
    };
    // The loop of `run_lockstep`, stopping at the first read error.
    for _ in start..steps {
        stepper.tick(&mut state, &mut source, &mut |_, _| {});
        if source.error.is_some() {
            break;
        }
    }
    let (mismatched, first) = (source.mismatched, source.first_mismatch);
    source.finish().context("reading the recording")?;
    let outcome = stepper.finish(&state);
    let s = ReplaySummary {
        recording: path.display().to_string(),
        steps: outcome.steps,
        from_step: args.from_step,
        started_at_step: start,
        identical: mismatched == 0 && (start > 0 || outcome.sensor_digest == summary.sensor_digest),
        sensor_digest: outcome.sensor_digest,
        recorded_sensor_digest: summary.sensor_digest.clone(),
        mismatched_steps: mismatched,
        first_mismatch_step: first,
    };
    if let Some(p) = &args.summary_json {
        crate::outputs::write_summary_json(p, &s)?;
    }
    println!(
        "rotorhild replay: {} steps of {} ({}, controller {}), sensor_digest {}",
        s.steps, s.recording, info.mode, info.controller, s.sensor_digest
    );
    if let Some(k) = args.from_step {
        match start {
            0 => println!("  from step 0: no keyframe before --from-step {k}"),
            k0 => println!(
                "  from the keyframe of step {k0} (the latest at or before --from-step {k}); steps {k0} to {} checked",
                steps.saturating_sub(1)
            ),
        }
    }
    if !s.identical {
        match s.first_mismatch_step {
            Some(first) => bail!(
                "the replay differs from the recording: {} of {} steps differ, the first at step {first}",
                s.mismatched_steps,
                s.steps,
            ),
            None => bail!(
                "the replay's sensor digest {} differs from the recorded {}",
                s.sensor_digest,
                s.recorded_sensor_digest
            ),
        }
    }
    println!("  the sensor stream is identical to the recording, bit for bit");
    Ok(())
}

/// The keyframe a replay `--from-step k` starts at: the latest at or before `k` (0 before the
/// first); an error when `k` is beyond the recording's `steps` or the file has no keyframes
/// (`every` 0).
fn keyframe_step(path: &Path, k: u64, steps: u64, every: u64) -> anyhow::Result<u64> {
    ensure!(
        k < steps,
        "--from-step {k}: beyond the recording {}, which holds steps 0 to {} ({steps} steps)",
        path.display(),
        steps as i128 - 1
    );
    ensure!(
        every > 0,
        "--from-step {k}: the recording {} has no keyframes (recorded with --record-keyframe-every-steps 0, or by a rotorhil without them): replay it from step 0, without --from-step",
        path.display()
    );
    Ok(k - k % every)
}
