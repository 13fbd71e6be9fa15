//! The controller of one axis as a linear discrete state-space model, for analysis of the loop
//! it closes (its eigenvalues with the plant's, `rotorhil modes --discrete`).
//!
//! [`AxisController::step`] is linear between its limits and for finite inputs: with the state
//! `s = [l₁, l₂, r₁, r₂, n₁, n₂, I, z₁⁻]` (the low-pass, rate and notch sections' two values,
//! the integral and the previous low-passed sample) and the sensor displacement `x`,
//! `s' = A s + B x` and the command `u = C s + D x`. The coefficients are the controller's own
//! (rebuilt from its design and sample period exactly as [`AxisController::new`] builds them),
//! and a test checks the model against `step` sample by sample.

use crate::controller::AxisController;
use crate::sections::{self, Biquad};

/// Number of states of [`LinearModel`].
pub const LINEAR_STATES: usize = 8;

/// `s' = A s + B x`, `u = C s + D x` for one axis (`u` the current command, A; `x` the sensor
/// displacement, m). The state order is in the module docs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LinearModel {
    pub a: [[f64; LINEAR_STATES]; LINEAR_STATES],
    pub b: [f64; LINEAR_STATES],
    pub c: [f64; LINEAR_STATES],
    pub d: f64,
    /// How many of the leading states matter: 6 when `K_I = 0`, where the integral stays at
    /// its initial 0 (a pole at `z = 1` that no input reaches, which is not a pole of `G(z)`)
    /// and the previous sample feeds nothing else; 8 otherwise. The rest are exactly 0 from
    /// rest and can be left out of an analysis.
    pub order: usize,
}

/// The sections and gains of one axis, as `new` makes them.
struct Parts {
    lowpass: Biquad,
    rate: Biquad,
    notch: Biquad,
    kp: f64,
    kd: f64,
    ki_half_t: f64,
}

impl Parts {
    fn of(c: &AxisController) -> Parts {
        let d = c.design();
        let t = c.sample_period_s();
        Parts {
            lowpass: sections::lowpass(d.lowpass_hz, d.lowpass_damping_ratio, t),
            rate: sections::lowpass_rate(d.lowpass_hz, d.lowpass_damping_ratio, t),
            notch: sections::notch(d.notch_hz, d.notch_damping_ratio, t),
            kp: d.kp_a_per_m,
            kd: d.kd_a_s_per_m,
            ki_half_t: d.ki_a_per_m_s * 0.5 * t,
        }
    }

    /// One unclamped sample from state `s` with input `x`: the next state and the command, the
    /// same arithmetic as `step` without the limits.
    fn advance(&self, s: &[f64; LINEAR_STATES], x: f64) -> ([f64; LINEAR_STATES], f64) {
        let (mut lowpass, mut rate, mut notch) = (self.lowpass, self.rate, self.notch);
        lowpass.s = [s[0], s[1]];
        rate.s = [s[2], s[3]];
        notch.s = [s[4], s[5]];
        let (integral, lowpass_prev) = (s[6], s[7]);
        let z1 = lowpass.output(x);
        let r = rate.output(x);
        let pd = self.kp * z1 + self.kd * r;
        let integral = integral + self.ki_half_t * (z1 + lowpass_prev);
        let v = pd + integral;
        let y = notch.output(v);
        let [l1, l2] = lowpass.next_state(x, z1);
        let [r1, r2] = rate.next_state(x, r);
        let [n1, n2] = notch.next_state(v, y);
        ([l1, l2, r1, r2, n1, n2, integral, z1], -y)
    }
}

impl AxisController {
    /// This axis as a linear state-space model (the limits aside). The map from state and
    /// input to next state and command is linear, so its matrices are its values on the unit
    /// vectors.
    pub fn linear_model(&self) -> LinearModel {
        let parts = Parts::of(self);
        let mut m = LinearModel {
            a: [[0.0; LINEAR_STATES]; LINEAR_STATES],
            b: [0.0; LINEAR_STATES],
            c: [0.0; LINEAR_STATES],
            d: 0.0,
            order: if parts.ki_half_t == 0.0 {
                LINEAR_STATES - 2
            } else {
                LINEAR_STATES
            },
        };
        for j in 0..LINEAR_STATES {
            let mut e = [0.0; LINEAR_STATES];
            e[j] = 1.0;
            let (next, u) = parts.advance(&e, 0.0);
            for (i, v) in next.iter().enumerate() {
                m.a[i][j] = *v;
            }
            m.c[j] = u;
        }
        let (next, u) = parts.advance(&[0.0; LINEAR_STATES], 1.0);
        m.b = next;
        m.d = u;
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::{AxisDesign, OutputLimits};

    fn design(ki: f64) -> AxisDesign {
        AxisDesign {
            kp_a_per_m: 8800.0,
            kd_a_s_per_m: 20.0,
            ki_a_per_m_s: ki,
            lowpass_hz: 1500.0,
            lowpass_damping_ratio: 0.707,
            notch_hz: 514.0,
            notch_damping_ratio: 0.2,
        }
    }

    #[test]
    fn the_linear_model_reproduces_step_sample_by_sample() {
        for ki in [0.0, 1000.0] {
            let mut c =
                AxisController::new(&design(ki), 50e-6, OutputLimits::UNLIMITED).expect("valid");
            let m = c.linear_model();
            let mut s = [0.0; LINEAR_STATES];
            let mut worst = 0.0f64;
            for k in 0..2000 {
                // A deterministic, broadband input of tens of µm.
                let x = 1e-5 * ((k as f64 * 0.37).sin() + 0.5 * (k as f64 * 2.9).cos());
                let got = c.step(x);
                let mut u = m.d * x;
                let mut next = [0.0; LINEAR_STATES];
                for (i, n) in next.iter_mut().enumerate() {
                    u += m.c[i] * s[i];
                    *n = m.b[i] * x + m.a[i].iter().zip(&s).map(|(a, s)| a * s).sum::<f64>();
                }
                s = next;
                worst = worst.max(libm::fabs(got - u) / libm::fabs(got).max(1e-3));
            }
            assert!(
                worst < 1e-9,
                "ki = {ki}: worst relative difference {worst:e}"
            );
        }
    }
}
