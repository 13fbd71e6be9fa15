//! Stability margin: the peak of the sensitivity function from the scenario's stepped-sine
//! injection (`sine_sweep`), in dB and as an ISO 14839-3 zone.
//!
//! The plan is read back from the run's logged injections ([`SinePlan::from_events`]: back to
//! back dwells of one length, the first half of each taken as its settling part), and `S` is
//! measured off the recorded commands by [`rotorhil_rt::sensitivity::measure`]: the same
//! function `rotorhil sweep` and `rotorhil bode --recording` use.

use rotorhil_plant::iso::StabilityBoundaries;
use rotorhil_rt::lockstep::{ChannelName, FaultNames, ScheduledEvent};
use rotorhil_rt::sensitivity::{measure, peak, AxisStep};
use rotorhil_rt::sine_sweep::SinePlan;

use super::current::Axis;
use super::{show, Context, Evaluator, Frame};
use crate::iso::{iso14839_3_boundaries_db, letter, zone_upper};
use crate::result::CheckResult;

pub struct Eval {
    axis: Axis,
    /// The manifest axis measured, resolved (a sweep injects on one axis).
    on: ChannelName,
    index: usize,
    /// The run's names, to resolve its logged events against.
    names: FaultNames,
    zone: Option<char>,
    limit_db: Option<f64>,
    steps: Vec<AxisStep>,
}

impl Eval {
    /// The check of `axis` on the rig of `ctx`: one axis by name, or `x`/`y` (the first axis
    /// at 0° or 90°); `xy` means the first axis. An error names an axis the rig does not have.
    pub fn new(
        axis: Axis,
        zone: Option<char>,
        limit_db: Option<f64>,
        ctx: &Context,
    ) -> Result<Self, String> {
        let names = FaultNames::of(&ctx.manifest);
        let index = axis
            .resolve(&ctx.manifest)
            .map_err(|e| format!("stability_margin: {e}"))?
            .first();
        let on = names
            .axis_name(index)
            .ok_or_else(|| format!("stability_margin: no axis {index} on the rig"))?;
        Ok(Eval {
            axis,
            on,
            index,
            names,
            zone,
            limit_db,
            steps: Vec::new(),
        })
    }
}

impl Evaluator for Eval {
    fn feed(&mut self, f: &Frame) {
        let i = self.index;
        self.steps.push(AxisStep {
            step: f.step,
            command_a: f.command_a[i],
            injected_a: f.injected_a[i],
        });
    }

    fn finish(self: Box<Self>, ctx: &Context) -> Result<CheckResult, String> {
        // No `events` (no event was applied) reads as none, so the plan error below says what
        // is missing.
        let mut events: Vec<ScheduledEvent> = match ctx.summary.get("events") {
            Some(v) => serde_json::from_value(v.clone())
                .map_err(|e| format!("stability_margin: the summary's events: {e}"))?,
            None => Vec::new(),
        };
        // The log keeps the names the events gave (`x` or `amb_x`): one axis once resolved.
        for e in &mut events {
            e.event.resolve_names_quietly(&self.names);
        }
        let plan = SinePlan::from_events(&events, self.on).map_err(|e| {
            format!(
                "stability_margin: {e} (give the scenario a sine_sweep on axis {})",
                self.on
            )
        })?;
        let points = measure(&self.steps, &plan, ctx.step_s)
            .map_err(|e| format!("stability_margin: {e}"))?;
        let p = peak(&points, &StabilityBoundaries::default())
            .ok_or("stability_margin: the sweep has no frequencies")?;
        let boundaries = iso14839_3_boundaries_db();
        let (limit_db, wanted) = match (self.zone, self.limit_db) {
            (Some(z), _) => (zone_upper(z, boundaries), format!("zone {z}")),
            (None, Some(l)) => (l, format!("{l} dB")),
            (None, None) => return Err("stability_margin: no zone or limit_db".into()),
        };
        let got = letter(p.zone);
        let passed = match self.zone {
            Some(z) => got <= z,
            None => p.magnitude_db < limit_db,
        };
        let detail = format!(
            "peak |S| {} at {:.2} Hz: ISO 14839-3 zone {got}, allowed {wanted} ({} points {:.1}–{:.1} Hz)",
            show(p.magnitude_db, "dB"),
            p.frequency_hz,
            points.len(),
            plan.frequencies_hz.first().copied().unwrap_or(0.0),
            plan.frequencies_hz.last().copied().unwrap_or(0.0),
        );
        Ok(CheckResult {
            name: format!("stability margin axis {} ≤ {wanted}", self.axis.name()),
            kind: "stability_margin".into(),
            measured: p.magnitude_db,
            limit: limit_db,
            unit: "dB".into(),
            passed,
            detail,
            trace: None,
        })
    }
}
