//! Coil current: the peak, and the time spent at the amplifier's current limit.

use rotorhil_protocol::v2::{name_field, name_str, Manifest, NAME_LEN};
use serde::Deserialize;

use super::{in_window, show, Context, Envelope, Evaluator, Frame};
use crate::result::CheckResult;

/// Which coil axes a check looks at: `x` every axis at 0°, `y` every axis at 90°, `xy` (the
/// default) every axis, or one axis by its manifest name (`amb2_x`). On the RK-4 rig `x` and
/// `y` are its two axes, as they always were.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(try_from = "String")]
pub enum Axis {
    X,
    Y,
    /// Every axis: the largest.
    #[default]
    Xy,
    Named([u8; NAME_LEN]),
}

impl TryFrom<String> for Axis {
    type Error = String;

    fn try_from(s: String) -> Result<Self, String> {
        Ok(match s.as_str() {
            "x" => Axis::X,
            "y" => Axis::Y,
            "xy" => Axis::Xy,
            n => Axis::Named(name_field(n).map_err(|e| {
                format!("axis {n:?}: expected x, y, xy or an axis name of the rig ({e:?})")
            })?),
        })
    }
}

/// A set of axes (bit `k`: manifest axis `k`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AxisSet(u16);

impl Axis {
    pub fn name(self) -> String {
        match self {
            Axis::X => "x".into(),
            Axis::Y => "y".into(),
            Axis::Xy => "xy".into(),
            Axis::Named(n) => name_str(&n).to_owned(),
        }
    }

    /// The manifest axes this names; an error when none (naming the axes there are).
    pub fn resolve(self, m: &Manifest) -> Result<AxisSet, String> {
        let along = |angle: f64| {
            m.axes()
                .iter()
                .enumerate()
                .filter(|(_, a)| (a.angle_rad - angle).abs() < 1e-9)
                .fold(0u16, |set, (k, _)| set | 1 << k)
        };
        let set = match self {
            Axis::X => along(0.0),
            Axis::Y => along(std::f64::consts::FRAC_PI_2),
            Axis::Xy => (1u16 << m.axes().len()) - 1,
            Axis::Named(n) => m.axis_index(name_str(&n)).map_or(0, |k| 1 << k),
        };
        if set == 0 {
            let names: Vec<&str> = m.axes().iter().map(|a| name_str(&a.name)).collect();
            return Err(format!(
                "axis {:?}: the rig's manifest has no such axis (its axes: {}; or x, y, xy)",
                self.name(),
                names.join(", ")
            ));
        }
        Ok(AxisSet(set))
    }
}

impl AxisSet {
    /// The largest |coil current| of the set's axes (NaN only if every one is NaN, as
    /// `f64::max` gives it).
    fn abs_value(self, f: &Frame) -> f64 {
        let mut v: Option<f64> = None;
        for (k, i) in f.coil_a.iter().enumerate() {
            if self.0 & (1 << k) != 0 {
                v = Some(v.map_or(i.abs(), |m| m.max(i.abs())));
            }
        }
        v.unwrap_or(f64::NAN)
    }

    /// The set's first axis (manifest order); a resolved set is never empty.
    pub fn first(self) -> usize {
        self.0.trailing_zeros() as usize
    }

    /// Every axis of `m`.
    fn all(m: &Manifest) -> Self {
        AxisSet((1u16 << m.axes().len()) - 1)
    }
}

pub struct PeakEval {
    axis: Axis,
    axes: AxisSet,
    window: (f64, f64),
    limit_a: f64,
    env: Envelope,
    peak: f64,
    at: f64,
    over: Option<(f64, f64)>,
}

impl PeakEval {
    pub fn new(axis: Axis, axes: AxisSet, window: (f64, f64), limit_a: f64, ctx: &Context) -> Self {
        PeakEval {
            axis,
            axes,
            window,
            limit_a,
            env: Envelope::new(ctx.duration_s, ctx.step_s),
            peak: 0.0,
            at: 0.0,
            over: None,
        }
    }
}

impl Evaluator for PeakEval {
    fn feed(&mut self, f: &Frame) {
        let v = self.axes.abs_value(f);
        self.env.feed(f.t_s, v);
        if !in_window(f.t_s, self.window) {
            return;
        }
        let v = if v.is_nan() { f64::INFINITY } else { v };
        if v > self.peak {
            self.peak = v;
            self.at = f.t_s;
        }
        if v > self.limit_a {
            self.over = Some(self.over.map_or((f.t_s, f.t_s), |(a, _)| (a, f.t_s)));
        }
    }

    fn finish(self: Box<Self>, _ctx: &Context) -> Result<CheckResult, String> {
        let (w0, w1) = self.window;
        let axis = self.axis.name();
        let passed = self.peak <= self.limit_a;
        Ok(CheckResult {
            name: format!("peak coil current {axis} {w0}–{w1} s"),
            kind: "coil_current_peak".into(),
            measured: self.peak,
            limit: self.limit_a,
            unit: "A".into(),
            passed,
            detail: format!(
                "peak |coil current {axis}| {} at {:.4} s (limit {})",
                show(self.peak, "A"),
                self.at,
                show(self.limit_a, "A")
            ),
            trace: Some(self.env.trace(
                &format!("|coil_current_{axis}|"),
                "A",
                vec![self.limit_a],
                self.window,
                if passed { None } else { self.over },
            )),
        })
    }
}

/// Steps with either coil's current within this of the limit count as at the limit (the
/// amplifier clamps exactly; this only absorbs the recording's float formatting).
const AT_LIMIT_TOLERANCE_A: f64 = 1e-9;

pub struct LimitTimeEval {
    axes: AxisSet,
    window: (f64, f64),
    max_time_s: f64,
    current_limit_a: f64,
    step_s: f64,
    env: Envelope,
    steps_at_limit: u64,
    span: Option<(f64, f64)>,
}

impl LimitTimeEval {
    pub fn new(window: (f64, f64), max_time_s: f64, current_limit_a: f64, ctx: &Context) -> Self {
        LimitTimeEval {
            axes: AxisSet::all(&ctx.manifest),
            window,
            max_time_s,
            current_limit_a,
            step_s: ctx.step_s,
            env: Envelope::new(ctx.duration_s, ctx.step_s),
            steps_at_limit: 0,
            span: None,
        }
    }
}

impl Evaluator for LimitTimeEval {
    fn feed(&mut self, f: &Frame) {
        let v = self.axes.abs_value(f);
        self.env.feed(f.t_s, v);
        if in_window(f.t_s, self.window)
            && (v.is_nan() || v >= self.current_limit_a - AT_LIMIT_TOLERANCE_A)
        {
            self.steps_at_limit += 1;
            self.span = Some(self.span.map_or((f.t_s, f.t_s), |(a, _)| (a, f.t_s)));
        }
    }

    fn finish(self: Box<Self>, _ctx: &Context) -> Result<CheckResult, String> {
        let (w0, w1) = self.window;
        let t = self.steps_at_limit as f64 * self.step_s;
        let passed = t <= self.max_time_s + 1e-12;
        Ok(CheckResult {
            name: format!("time at the current limit {w0}–{w1} s"),
            kind: "time_at_current_limit".into(),
            measured: t,
            limit: self.max_time_s,
            unit: "s".into(),
            passed,
            detail: format!(
                "{} steps ({}) with a coil at ±{} (allowed {})",
                self.steps_at_limit,
                show(t, "s"),
                show(self.current_limit_a, "A"),
                show(self.max_time_s, "s")
            ),
            trace: Some(self.env.trace(
                "|coil_current|",
                "A",
                vec![self.current_limit_a],
                self.window,
                if passed { None } else { self.span },
            )),
        })
    }
}
