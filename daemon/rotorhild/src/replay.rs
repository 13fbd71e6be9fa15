//! `rotorhild --replay FILE`: re-runs a recording's command stream and events on the plant, in
//! lockstep, and checks every sensor frame against the recorded one bit for bit.

use std::path::Path;

use anyhow::{bail, ensure, Context};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::{Plant, SensorReadings};
use rotorhil_plant::rig::Rig;
use rotorhil_record::{CommandMsg, SensorMsg};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{run_lockstep, CommandSource, LockstepOptions};
use serde::Serialize;

use crate::args::Args;

/// Answers each frame with the command the recording applied `d` steps later, so the sink
/// hands every step exactly the recorded command.
struct Recorded<'a> {
    commands: &'a [CommandMsg],
    delay: u64,
}

impl CommandSource for Recorded<'_> {
    fn on_frame(&mut self, r: &SensorReadings, sink: &mut CommandSink) {
        if let Some(c) = self.commands.get((r.step + self.delay) as usize) {
            sink.submit(r.step, c.command());
        }
    }
}

/// What a replay found.
#[derive(Debug, Clone, Serialize)]
struct ReplaySummary {
    recording: String,
    steps: u64,
    sensor_digest: String,
    recorded_sensor_digest: String,
    identical: bool,
    mismatched_steps: u64,
    first_mismatch_step: Option<u64>,
}

pub fn run(args: &Args, path: &Path) -> anyhow::Result<()> {
    let rec = rotorhil_record::read(path, false).context("reading the recording")?;
    ensure!(
        rec.summary.steps_lost == 0,
        "{}: the recording lost {} steps, so its command stream is incomplete and cannot be replayed bit for bit",
        path.display(),
        rec.summary.steps_lost
    );
    ensure!(
        rec.summary.unlogged_events == 0,
        "{}: {} events of the run were applied after its event log was full, so a replay cannot re-apply them",
        path.display(),
        rec.summary.unlogged_events
    );
    let rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    let fingerprint = rotorhil_record::rig_fingerprint(&rig);
    if fingerprint != rec.info.rig_fingerprint {
        bail!(
            "{} was recorded on rig {} (fingerprint {}), not on {} (fingerprint {}): pass the same --config",
            path.display(),
            rec.info.rig_source,
            &rec.info.rig_fingerprint[..16.min(rec.info.rig_fingerprint.len())],
            rig.source,
            &fingerprint[..16]
        );
    }
    let plant = Plant::new(&rig, false).context("building the plant")?;
    ensure!(
        plant.state_count() == rec.info.state_count,
        "{}: {} states recorded, the plant has {}",
        path.display(),
        rec.info.state_count,
        plant.state_count()
    );
    let steps = rec.sensors.len() as u64;
    let options = LockstepOptions {
        steps,
        input_delay_steps: rec.info.input_delay_steps as usize,
        events: rec.summary.events.clone(),
        max_current_a: rig.spec.amplifier.current_limit_a - rig.spec.amb.bias_current_a,
        safe_action: None,
        answer_stride_steps: 1,
    };
    let mut state = plant.initial_state(rec.info.speed_rpm * RAD_PER_S_PER_RPM);
    let mut source = Recorded {
        commands: &rec.commands,
        delay: rec.info.input_delay_steps,
    };
    let (mut mismatched, mut first) = (0u64, None);
    let outcome = run_lockstep(&plant, &mut state, &mut source, &options, &mut |r, _| {
        let same = rec
            .sensors
            .get(r.step as usize)
            .is_some_and(|m| m.same_bits(&SensorMsg::from(r)));
        if !same {
            mismatched += 1;
            first.get_or_insert(r.step);
        }
    });
    let s = ReplaySummary {
        recording: path.display().to_string(),
        steps: outcome.steps,
        identical: mismatched == 0 && outcome.sensor_digest == rec.summary.sensor_digest,
        sensor_digest: outcome.sensor_digest,
        recorded_sensor_digest: rec.summary.sensor_digest.clone(),
        mismatched_steps: mismatched,
        first_mismatch_step: first,
    };
    if let Some(p) = &args.summary_json {
        std::fs::write(p, serde_json::to_string_pretty(&s)? + "\n")
            .with_context(|| format!("writing {}", p.display()))?;
    }
    println!(
        "rotorhild replay: {} steps of {} ({}, controller {}), sensor_digest {}",
        s.steps, s.recording, rec.info.mode, rec.info.controller, s.sensor_digest
    );
    if !s.identical {
        bail!(
            "the replay differs from the recording: {} of {} steps differ, the first at step {:?}; recorded digest {}",
            s.mismatched_steps,
            s.steps,
            s.first_mismatch_step,
            s.recorded_sensor_digest
        );
    }
    println!("  the sensor stream is identical to the recording, bit for bit");
    Ok(())
}
