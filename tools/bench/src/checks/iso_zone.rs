//! The ISO 14839-2 vibration zone of the largest radial displacement over a window.

use super::{in_window, show, Context, Envelope, Evaluator, Frame, Resolved};
use crate::iso::{zone, zone_upper};
use crate::result::CheckResult;

pub struct Eval {
    signal: Resolved,
    zone: char,
    window: (f64, f64),
    c_min_m: f64,
    boundaries: [f64; 3],
    env: Envelope,
    max: f64,
    n: u64,
    over: Option<(f64, f64)>,
}

impl Eval {
    pub fn new(
        signal: Resolved,
        zone: char,
        window: (f64, f64),
        c_min_m: f64,
        boundaries: [f64; 3],
        ctx: &Context,
    ) -> Self {
        Eval {
            signal,
            zone,
            window,
            c_min_m,
            boundaries,
            env: Envelope::new(ctx.duration_s, ctx.step_s),
            max: 0.0,
            n: 0,
            over: None,
        }
    }
}

impl Evaluator for Eval {
    fn feed(&mut self, f: &Frame) {
        // A component signal is graded by its magnitude.
        let v = self.signal.value(f).abs();
        self.env.feed(f.t_s, v);
        if !in_window(f.t_s, self.window) {
            return;
        }
        self.n += 1;
        // NaN (a diverged plant) is worse than any zone.
        let v = if v.is_finite() { v } else { f64::INFINITY };
        self.max = self.max.max(v);
        let limit = zone_upper(self.zone, self.boundaries) * self.c_min_m;
        if v >= limit {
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
            return Err(format!("{name}: no sample in {w0}–{w1} s"));
        }
        let ratio = self.max / self.c_min_m;
        let got = zone(ratio, self.boundaries);
        let limit = zone_upper(self.zone, self.boundaries) * self.c_min_m;
        let passed = got <= self.zone;
        let detail = format!(
            "zone {got} (max {name} {} = {ratio:.3} C_min, C_min {}), allowed up to zone {} \
             (boundaries {:?} C_min)",
            show(self.max, "m"),
            show(self.c_min_m, "m"),
            self.zone,
            self.boundaries
        );
        let lines = self.boundaries.iter().map(|b| b * self.c_min_m).collect();
        Ok(CheckResult {
            name: format!("ISO 14839-2 zone of {name} {w0}–{w1} s ≤ {}", self.zone),
            kind: "iso14839_2_zone".into(),
            measured: self.max,
            limit,
            unit: "m".into(),
            passed,
            detail,
            trace: Some(self.env.trace(
                &name,
                "m",
                lines,
                self.window,
                if passed { None } else { self.over },
            )),
        })
    }
}
