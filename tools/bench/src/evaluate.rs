//! Evaluating a case's checks: one streaming pass over its recording, then the summary JSON.

use std::path::Path;

use nalgebra::DVector;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_record::RecordingReader;
use rotorhil_rt::lockstep::CurrentAxis;

use crate::checks::{CheckSpec, Context, Frame};
use crate::result::CheckResult;

/// Every check's verdict, or the first reason a check could not be evaluated.
pub fn evaluate(
    checks: &[&CheckSpec],
    ctx: &Context,
    rig: &Rig,
    recording: &Path,
) -> Result<Vec<CheckResult>, String> {
    let mut evals = checks
        .iter()
        .map(|c| c.evaluator(ctx))
        .collect::<Result<Vec<_>, String>>()?;
    let needs_state = checks.iter().any(|c| c.needs_state());
    let plant = if needs_state {
        Some(
            Plant::new(rig, false)
                .map_err(|e| format!("building the plant for true displacements: {e}"))?,
        )
    } else {
        None
    };
    let mut reader = RecordingReader::open(recording, needs_state).map_err(|e| e.to_string())?;
    if reader.manifest().id != ctx.manifest.id {
        return Err(format!(
            "{}: recorded with manifest {:#010x}, the case's rig has {:#010x}",
            recording.display(),
            reader.manifest().id,
            ctx.manifest.id
        ));
    }
    let mut x = DVector::<f64>::zeros(plant.as_ref().map_or(0, |p| p.state_count()));
    while let Some(step) = reader.next_step().map_err(|e| e.to_string())? {
        let s = &step.sensor;
        let c = &step.command;
        let injected = match c.injected_axis {
            CurrentAxis::X => [c.injected_a, 0.0],
            CurrentAxis::Y => [0.0, c.injected_a],
        };
        let mut frame = Frame {
            step: s.step,
            t_s: s.sim_time_ns as f64 * 1e-9,
            sensed_m: s.sensor_m,
            true_m: [f64::NAN; 6],
            // The RK-4 axes x, y (the coil checks' axes).
            coil_a: [s.coil_current_a[0], s.coil_current_a[1]],
            command_a: [0, 1].map(|k| c.current_a.get(k).copied().unwrap_or(0.0)),
            injected_a: injected,
            in_contact: s.status & rotorhil_protocol::STATUS_IN_CONTACT != 0,
        };
        if let (Some(p), Some(st)) = (&plant, &step.state) {
            if st.x.len() == x.len() {
                x.as_mut_slice().copy_from_slice(&st.x);
                for (t, d) in frame.true_m.iter_mut().zip(p.displacements_of(&x)) {
                    *t = d;
                }
            }
        }
        for e in evals.iter_mut() {
            e.feed(&frame);
        }
    }
    evals.into_iter().map(|e| e.finish(ctx)).collect()
}
