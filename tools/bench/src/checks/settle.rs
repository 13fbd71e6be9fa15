//! Settling: after `after_s`, |signal| is back inside the band within `within_s` and stays
//! there until the window's end. Measured: the settling time, from `after_s` to the end of
//! the last excursion outside the band.

use super::{in_window, show, Context, Envelope, Evaluator, Frame, Resolved};
use crate::result::CheckResult;

pub struct Eval {
    signal: Resolved,
    window: (f64, f64),
    within_s: f64,
    band_m: f64,
    step_s: f64,
    env: Envelope,
    last_outside: Option<f64>,
    n: u64,
}

impl Eval {
    pub fn new(
        signal: Resolved,
        window: (f64, f64),
        within_s: f64,
        band_m: f64,
        ctx: &Context,
    ) -> Self {
        Eval {
            signal,
            window,
            within_s,
            band_m,
            step_s: ctx.step_s,
            env: Envelope::new(ctx.duration_s, ctx.step_s),
            last_outside: None,
            n: 0,
        }
    }
}

impl Evaluator for Eval {
    fn feed(&mut self, f: &Frame) {
        let v = self.signal.value(f);
        self.env.feed(f.t_s, v);
        if !in_window(f.t_s, self.window) {
            return;
        }
        self.n += 1;
        // NaN is outside any band.
        if v.is_nan() || v.abs() > self.band_m {
            self.last_outside = Some(f.t_s);
        }
    }

    fn finish(self: Box<Self>, _ctx: &Context) -> Result<CheckResult, String> {
        let name = self.signal.name();
        let (after, end) = self.window;
        if self.n == 0 {
            return Err(format!("{name}: no sample in {after}–{end} s"));
        }
        let settle_s = match self.last_outside {
            Some(t) => t + self.step_s - after,
            None => 0.0,
        };
        let passed = settle_s <= self.within_s + 1e-12;
        let still_out = self
            .last_outside
            .is_some_and(|t| t + 1.5 * self.step_s >= end);
        let detail = if still_out {
            format!(
                "|{name}| still outside ±{} at the end ({end} s): did not settle after {after} s",
                show(self.band_m, "m")
            )
        } else {
            format!(
                "|{name}| inside ±{} {} after {after} s (allowed {})",
                show(self.band_m, "m"),
                show(settle_s, "s"),
                show(self.within_s, "s")
            )
        };
        let failing = if passed {
            None
        } else {
            self.last_outside.map(|t| (after + self.within_s, t))
        };
        Ok(CheckResult {
            name: format!("{name} settles within {} s after {after} s", self.within_s),
            kind: "settles".into(),
            measured: settle_s,
            limit: self.within_s,
            unit: "s".into(),
            passed,
            detail,
            trace: Some(self.env.trace(
                &name,
                "m",
                vec![self.band_m, -self.band_m],
                self.window,
                failing,
            )),
        })
    }
}
