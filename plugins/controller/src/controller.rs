//! The discretised controller: one [`AxisController`] per axis, and [`Controller`] for both.

use core::f64::consts::TAU;

use crate::complex::Complex;
use crate::design::{validate, Axis, AxisDesign, DesignError, OutputLimits};
use crate::sections::{self, Biquad};

/// The discretised controller of one axis: state + coefficients, `Copy`, no heap.
///
/// Per sample: `z₁ = G_L x` and `ż₁ = (s G_L) x` (two parallel sections on the sensor
/// signal), `v = K_P z₁ + K_D ż₁ + I` with `I = K_I ∫z₁` by the trapezoid rule, `y = G_N v`, and
/// the command is `−y` clamped to the limits.
#[derive(Clone, Copy, Debug)]
pub struct AxisController {
    design: AxisDesign,
    sample_period_s: f64,
    limits: OutputLimits,
    lowpass: Biquad,
    rate: Biquad,
    notch: Biquad,
    kp: f64,
    kd: f64,
    /// `K_I · T/2`, the trapezoid's weight on each of the two samples.
    ki_half_t: f64,
    /// `I = K_I ∫z₁ dt` (A, the notch's input side).
    integral: f64,
    /// `z₁` of the previous accepted sample, the trapezoid's other end.
    lowpass_prev: f64,
    /// The last command returned (A), held when a sample is rejected.
    output: f64,
    rejected: u64,
}

/// The state of an [`AxisController`] between two samples: each section's two state values,
/// the integrator, the low-pass output of the last sample, the held command and the count of
/// rejected samples.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AxisState {
    pub lowpass: [f64; 2],
    pub rate: [f64; 2],
    pub notch: [f64; 2],
    pub integral: f64,
    pub lowpass_prev: f64,
    pub output: f64,
    pub rejected: u64,
}

impl AxisController {
    /// Discretises `design` at `sample_period_s` (the crate docs give the method), clamping the
    /// command to `limits`. Fails, naming the field, on anything [`DesignError`] lists.
    pub fn new(
        design: &AxisDesign,
        sample_period_s: f64,
        limits: OutputLimits,
    ) -> Result<Self, DesignError> {
        validate(design, sample_period_s, limits)?;
        let t = sample_period_s;
        Ok(AxisController {
            design: *design,
            sample_period_s: t,
            limits,
            lowpass: sections::lowpass(design.lowpass_hz, design.lowpass_damping_ratio, t),
            rate: sections::lowpass_rate(design.lowpass_hz, design.lowpass_damping_ratio, t),
            notch: sections::notch(design.notch_hz, design.notch_damping_ratio, t),
            kp: design.kp_a_per_m,
            kd: design.kd_a_s_per_m,
            ki_half_t: design.ki_a_per_m_s * 0.5 * t,
            integral: 0.0,
            lowpass_prev: 0.0,
            output: 0.0,
            rejected: 0,
        })
    }

    /// One sample: sensor displacement (m) in, current command (A) out, `−G·x` clamped to the
    /// limits.
    ///
    /// Anti-windup by conditional integration: when the command would be beyond a limit and
    /// this sample's integral increment pushes it further that way, the increment is dropped,
    /// so the integrator holds still while the output is saturated in the direction of the
    /// error and the command comes off the limit as soon as the error reverses.
    ///
    /// A NaN or infinite input — or a finite one so large that the state would overflow — is
    /// rejected: the previous command is returned, the state is left exactly as it was, and
    /// [`rejected_inputs`](Self::rejected_inputs) counts it. One bad sensor sample must not
    /// poison the filters for ever (a NaN in a recursive state never leaves it).
    #[inline]
    pub fn step(&mut self, displacement_m: f64) -> f64 {
        let x = displacement_m;
        if !x.is_finite() {
            return self.reject();
        }
        let z1 = self.lowpass.output(x);
        let rate = self.rate.output(x);
        let pd = self.kp * z1 + self.kd * rate;
        let increment = self.ki_half_t * (z1 + self.lowpass_prev);
        let mut integral = self.integral + increment;
        let mut y = self.notch.output(pd + integral);
        // The notch's b₀ > 0, so a positive increment lowers the command −y.
        let winding_up = (-y > self.limits.max_a && increment < 0.0)
            || (-y < self.limits.min_a && increment > 0.0);
        if winding_up {
            integral = self.integral;
            y = self.notch.output(pd + integral);
        }
        let v = pd + integral;
        let lowpass_state = self.lowpass.next_state(x, z1);
        let rate_state = self.rate.next_state(x, rate);
        let notch_state = self.notch.next_state(v, y);
        let all_finite = [
            y,
            integral,
            z1,
            lowpass_state[0],
            lowpass_state[1],
            rate_state[0],
            rate_state[1],
            notch_state[0],
            notch_state[1],
        ]
        .iter()
        .all(|v| v.is_finite());
        if !all_finite {
            return self.reject();
        }
        self.lowpass.s = lowpass_state;
        self.rate.s = rate_state;
        self.notch.s = notch_state;
        self.integral = integral;
        self.lowpass_prev = z1;
        self.output = (-y).clamp(self.limits.min_a, self.limits.max_a);
        self.output
    }

    fn reject(&mut self) -> f64 {
        self.rejected = self.rejected.saturating_add(1);
        self.output
    }

    /// Back to the state right after [`new`](Self::new): filters, integrator and held output
    /// zeroed. The [`rejected_inputs`](Self::rejected_inputs) count is kept: it is a
    /// diagnostic over the controller's life, not part of the control state.
    pub fn reset(&mut self) {
        for section in [&mut self.lowpass, &mut self.rate, &mut self.notch] {
            section.s = [0.0; 2];
        }
        self.integral = 0.0;
        self.lowpass_prev = 0.0;
        self.output = 0.0;
    }

    /// Everything [`step`](Self::step) remembers between samples (a keyframe of the loop
    /// keeps it to resume the run bit for bit); the coefficients are the design's.
    pub fn state(&self) -> AxisState {
        AxisState {
            lowpass: self.lowpass.s,
            rate: self.rate.s,
            notch: self.notch.s,
            integral: self.integral,
            lowpass_prev: self.lowpass_prev,
            output: self.output,
            rejected: self.rejected,
        }
    }

    /// Puts back a [`state`](Self::state): the next sample gives what this controller gave
    /// after the one the state was taken at.
    pub fn set_state(&mut self, s: &AxisState) {
        self.lowpass.s = s.lowpass;
        self.rate.s = s.rate;
        self.notch.s = s.notch;
        self.integral = s.integral;
        self.lowpass_prev = s.lowpass_prev;
        self.output = s.output;
        self.rejected = s.rejected;
    }

    /// How many samples [`step`](Self::step) has rejected (non-finite input, or a state that
    /// would have overflowed).
    pub fn rejected_inputs(&self) -> u64 {
        self.rejected
    }

    /// The last command returned (A); 0 before the first sample.
    pub fn output_a(&self) -> f64 {
        self.output
    }

    /// The integrator's contribution `K_I ∫z₁ dt` (A, before the notch and the sign).
    pub fn integral_a(&self) -> f64 {
        self.integral
    }

    /// The design this controller was built from.
    pub fn design(&self) -> &AxisDesign {
        &self.design
    }

    /// The sample period (s).
    pub fn sample_period_s(&self) -> f64 {
        self.sample_period_s
    }

    /// The output limits.
    pub fn limits(&self) -> OutputLimits {
        self.limits
    }

    /// The implemented discrete `G(z)` at `z = e^{j2πfT}`, from the coefficients (the clamp
    /// aside; the command is `−G·x`). Compare with [`AxisDesign::frequency_response`].
    /// Infinite at `f = 0` when `K_I > 0`.
    pub fn frequency_response(&self, frequency_hz: f64) -> Complex {
        let zinv = Complex::unit(-TAU * frequency_hz * self.sample_period_s);
        let lowpass = self.lowpass.response(zinv);
        let rate = self.rate.response(zinv);
        let notch = self.notch.response(zinv);
        let one = Complex::real(1.0);
        // Trapezoid: I/z₁ = K_I (T/2)(1 + z⁻¹)/(1 − z⁻¹).
        let integrator = ((one + zinv) / (one - zinv)).scale(self.ki_half_t);
        notch * (lowpass.scale(self.kp) + rate.scale(self.kd) + lowpass * integrator)
    }

    /// Whether every section's poles are strictly inside the unit circle (true by
    /// construction for every design [`new`](Self::new) accepts; kept as a checkable claim).
    pub fn sections_are_stable(&self) -> bool {
        self.lowpass.is_stable() && self.rate.is_stable() && self.notch.is_stable()
    }
}

/// Both axes of the bearing.
#[derive(Clone, Copy, Debug)]
pub struct Controller {
    pub x: AxisController,
    pub y: AxisController,
}

impl Controller {
    /// Discretises both axes at the same sample period and limits. An error names its axis.
    pub fn new(
        x: &AxisDesign,
        y: &AxisDesign,
        sample_period_s: f64,
        limits: OutputLimits,
    ) -> Result<Self, DesignError> {
        Ok(Controller {
            x: AxisController::new(x, sample_period_s, limits).map_err(|e| e.on_axis(Axis::X))?,
            y: AxisController::new(y, sample_period_s, limits).map_err(|e| e.on_axis(Axis::Y))?,
        })
    }

    /// One sample of both axes: displacements (m) in, current commands (A) out.
    #[inline]
    pub fn step(&mut self, x_m: f64, y_m: f64) -> (f64, f64) {
        (self.x.step(x_m), self.y.step(y_m))
    }

    /// [`AxisController::reset`] on both axes.
    pub fn reset(&mut self) {
        self.x.reset();
        self.y.reset();
    }

    /// Rejected samples, both axes together.
    pub fn rejected_inputs(&self) -> u64 {
        self.x
            .rejected_inputs()
            .saturating_add(self.y.rejected_inputs())
    }
}
