//! Evaluating a case's checks: one streaming pass over its recording, then the summary JSON.

use std::path::Path;

use nalgebra::DVector;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_protocol::v2::{MAX_AXES, MAX_SENSORS};
use rotorhil_record::RecordingReader;

use crate::checks::{CheckSpec, Context, Frame, MAX_TOUCHDOWNS};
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
    let (sensors, axes) = (ctx.manifest.sensors().len(), ctx.manifest.axes().len());
    let touchdowns = ctx.touchdown_bearings.len().min(MAX_TOUCHDOWNS);
    while let Some(step) = reader.next_step().map_err(|e| e.to_string())? {
        let s = &step.sensor;
        let c = &step.command;
        let mut frame = Frame {
            step: s.step,
            t_s: s.sim_time_ns as f64 * 1e-9,
            sensor_count: sensors,
            axis_count: axes,
            touchdown_count: touchdowns,
            sensed_m: s.sensor_m,
            true_m: [f64::NAN; MAX_SENSORS],
            touchdown_m: [[f64::NAN; 2]; MAX_TOUCHDOWNS],
            coil_a: s.coil_current_a,
            command_a: [0.0; MAX_AXES],
            injected_a: [0.0; MAX_AXES],
            in_contact: s.status & rotorhil_protocol::STATUS_IN_CONTACT != 0,
        };
        for (a, i) in frame.command_a.iter_mut().zip(&c.current_a) {
            *a = *i;
        }
        // The injection's axis is a manifest index the reader checked against the manifest.
        if let Some(w) = frame.injected_a.get_mut(c.injected_axis as usize) {
            *w = c.injected_a;
        }
        if let (Some(p), Some(st)) = (&plant, &step.state) {
            if st.x.len() == x.len() {
                x.as_mut_slice().copy_from_slice(&st.x);
                // Every sensor channel's true displacement, then x, y of every touchdown
                // bearing ([`Plant::displacements_of`]).
                let d = p.displacements_of(&x);
                for (t, v) in frame.true_m[..sensors].iter_mut().zip(&d) {
                    *t = *v;
                }
                for (k, t) in frame.touchdown_m[..touchdowns].iter_mut().enumerate() {
                    if let [tx, ty] = d[sensors + 2 * k..].get(..2).unwrap_or(&[f64::NAN; 2]) {
                        *t = [*tx, *ty];
                    }
                }
            }
        }
        for e in evals.iter_mut() {
            e.feed(&frame);
        }
    }
    evals.into_iter().map(|e| e.finish(ctx)).collect()
}
