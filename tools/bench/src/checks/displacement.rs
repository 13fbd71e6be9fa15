//! Displacement max / rms / peak-to-peak of one signal over a window.

use serde::Deserialize;

use super::{in_window, show, Context, Envelope, Evaluator, Frame, Resolved};
use crate::result::CheckResult;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stat {
    /// Largest |value|.
    Max,
    /// Root mean square (about zero, not about the mean: an offset counts).
    Rms,
    /// Largest minus smallest value.
    PeakToPeak,
}

pub struct Eval {
    signal: Resolved,
    stat: Stat,
    window: (f64, f64),
    limit: f64,
    env: Envelope,
    max_abs: f64,
    lo: f64,
    hi: f64,
    sum_sq: f64,
    n: u64,
    non_finite: u64,
    /// First and last time |value| exceeded the limit (for `max`).
    over: Option<(f64, f64)>,
}

impl Eval {
    pub fn new(
        signal: Resolved,
        stat: Stat,
        window: (f64, f64),
        limit: f64,
        ctx: &Context,
    ) -> Self {
        Eval {
            signal,
            stat,
            window,
            limit,
            env: Envelope::new(ctx.duration_s, ctx.step_s),
            max_abs: 0.0,
            lo: f64::INFINITY,
            hi: f64::NEG_INFINITY,
            sum_sq: 0.0,
            n: 0,
            non_finite: 0,
            over: None,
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
        if !v.is_finite() {
            self.non_finite += 1;
            return;
        }
        self.n += 1;
        self.max_abs = self.max_abs.max(v.abs());
        self.lo = self.lo.min(v);
        self.hi = self.hi.max(v);
        self.sum_sq += v * v;
        if v.abs() > self.limit {
            self.over = Some(match self.over {
                Some((a, _)) => (a, f.t_s),
                None => (f.t_s, f.t_s),
            });
        }
    }

    fn finish(self: Box<Self>, _ctx: &Context) -> Result<CheckResult, String> {
        let name = self.signal.name();
        let (w0, w1) = self.window;
        if self.n == 0 {
            return Err(format!(
                "{name}: no finite sample in {w0}–{w1} s (the state was not recorded?)"
            ));
        }
        let (label, measured) = match self.stat {
            Stat::Max => ("max", self.max_abs),
            Stat::Rms => ("rms", (self.sum_sq / self.n as f64).sqrt()),
            Stat::PeakToPeak => ("peak-to-peak", self.hi - self.lo),
        };
        let passed = measured <= self.limit && self.non_finite == 0;
        let failing = match self.stat {
            Stat::Max => self.over,
            _ if !passed => Some(self.window),
            _ => None,
        };
        let mut detail = format!(
            "{label} {name} {} over {w0}–{w1} s (limit {})",
            show(measured, "m"),
            show(self.limit, "m")
        );
        if let (false, Some((a, b))) = (passed, failing) {
            detail.push_str(&format!("; over the limit {a:.4}–{b:.4} s"));
        }
        if self.non_finite > 0 {
            detail.push_str(&format!("; {} non-finite samples", self.non_finite));
        }
        let lines = match self.stat {
            Stat::Max => vec![self.limit, -self.limit],
            Stat::Rms => vec![self.limit],
            Stat::PeakToPeak => vec![],
        };
        Ok(CheckResult {
            name: format!("{label} |{name}| {w0}–{w1} s"),
            kind: "displacement".into(),
            measured,
            limit: self.limit,
            unit: "m".into(),
            passed,
            detail,
            trace: Some(self.env.trace(&name, "m", lines, self.window, failing)),
        })
    }
}
