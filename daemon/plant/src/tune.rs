//! Cost-function PD tuning, the method of thesis chapter 4: close the open loop (amplifier
//! included, rotor at rest) with a PD on each axis, `I_c = K_P x + K_D ẋ` at the AMB sensor
//! (eq. 4.2/4.3), hit it with a unit current impulse from rest, and integrate
//! `J = ∫ (W1 x² + W2 I_c²) dt` (eq. 4.4) over the response; the gain pair with the smallest
//! `J` is the controller.
//!
//! **Decisions** (the thesis does not say): `x` is in µm and `I_c` in A. With `K_P` = 70 A/µm ×
//! K_t = 7000 A/m the two terms are then of one size for `W2 = 19000` (`W2 K_P² ≈ 0.93` per µm²),
//! which is what such a weight is for; in metres `W1 x²` would be 10¹² times too small to
//! matter. The impulse is 1 A·s into the x current command (MATLAB `impulse`), the response is
//! the exact discretisation of the continuous loop at 0.1 ms over 0.5 s (the thesis's `impulse`
//! settings), integrated with the trapezoidal rule. An unstable loop has no cost.

use nalgebra::{DMatrix, DVector, RowDVector};

use crate::lti::{Lti, LtiError, Signal};
use crate::mechanical::MechanicalModel;
use crate::rig::Rig;

/// Settings of the cost (thesis defaults in [`CostSettings::default`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CostSettings {
    /// Weight of the displacement term (per µm²·s).
    pub w1: f64,
    /// Weight of the current term (per A²·s).
    pub w2: f64,
    /// Length of the impulse response (s).
    pub horizon_s: f64,
    /// Sample step of the response (s).
    pub step_s: f64,
    /// Impulse into the x current command (A·s).
    pub impulse_a_s: f64,
}

impl Default for CostSettings {
    fn default() -> Self {
        CostSettings {
            w1: 1.0,
            w2: 19_000.0,
            horizon_s: 0.5,
            step_s: 1e-4,
            impulse_a_s: 1.0,
        }
    }
}

/// The open loop prepared for PD closures: one per model, shared by every grid cell.
#[derive(Debug, Clone)]
pub struct PdTuning {
    a_open: DMatrix<f64>,
    /// Per AMB axis (rig order): the current-command column, and its position sensor's
    /// displacement and velocity rows.
    b_current: Vec<DVector<f64>>,
    c_position: Vec<DVector<f64>>,
    c_velocity: Vec<DVector<f64>>,
}

/// The impulse response's cost at one gain pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellCost {
    /// `J`, or `None` where the loop is unstable.
    pub cost: Option<f64>,
    /// The largest real part of the closed loop's eigenvalues (1/s).
    pub max_growth_rate_per_s: f64,
}

impl PdTuning {
    /// The open loop of `model` at rest (eq. 3.12: amplifier, `K_i`, `K_x`).
    pub fn new(model: &MechanicalModel, rig: &Rig) -> Result<Self, LtiError> {
        let lti = Lti::open_loop(model, rig)?;
        let m = model.dof_count();
        let axis_parts = |k: usize, sensor: usize| -> Result<_, LtiError> {
            let b = lti
                .b
                .column(lti.input_index(Signal::Current(k as u8))?)
                .into_owned();
            let c = lti
                .c
                .row(lti.output_index(Signal::Sensor(sensor as u8))?)
                .into_owned();
            // States are [q, q̇, amplifiers]: the sensor's velocity reads q̇ as c reads q.
            let mut v = RowDVector::zeros(c.ncols());
            v.columns_mut(m, m).copy_from(&c.columns(0, m));
            Ok((b, c.transpose(), v.transpose()))
        };
        let mut tuning = PdTuning {
            a_open: lti.a(0.0),
            b_current: Vec::new(),
            c_position: Vec::new(),
            c_velocity: Vec::new(),
        };
        for (k, axis) in rig.spec.amb_axes().iter().enumerate() {
            let (b, c, v) = axis_parts(k, axis.sensor)?;
            tuning.b_current.push(b);
            tuning.c_position.push(c);
            tuning.c_velocity.push(v);
        }
        Ok(tuning)
    }

    /// The closed loop `A_c = A − Σ B [K_P K_D] C` (eq. 4.2), gains in SI (A/m, A·s/m).
    pub fn closed_loop(&self, kp_a_per_m: f64, kd_a_s_per_m: f64) -> DMatrix<f64> {
        let mut a = self.a_open.clone();
        for k in 0..self.b_current.len() {
            let gain = &self.c_position[k] * kp_a_per_m + &self.c_velocity[k] * kd_a_s_per_m;
            a -= &self.b_current[k] * gain.transpose();
        }
        a
    }

    /// `J` of the impulse response at one gain pair (SI gains).
    pub fn cost(&self, kp_a_per_m: f64, kd_a_s_per_m: f64, settings: &CostSettings) -> CellCost {
        let a = self.closed_loop(kp_a_per_m, kd_a_s_per_m);
        let max_growth_rate_per_s = a
            .complex_eigenvalues()
            .iter()
            .map(|l| l.re)
            .fold(f64::NEG_INFINITY, f64::max);
        if max_growth_rate_per_s.is_nan() || max_growth_rate_per_s >= 0.0 {
            return CellCost {
                cost: None,
                max_growth_rate_per_s,
            };
        }
        let phi = (&a * settings.step_s).exp();
        let mut state = &self.b_current[0] * settings.impulse_a_s;
        let mut next = state.clone();
        let integrand = |s: &DVector<f64>| {
            let x = self.c_position[0].dot(s);
            let v = self.c_velocity[0].dot(s);
            let x_um = x * 1e6;
            let current_a = kp_a_per_m * x + kd_a_s_per_m * v;
            settings.w1 * x_um * x_um + settings.w2 * current_a * current_a
        };
        let steps = (settings.horizon_s / settings.step_s).round() as usize;
        let mut previous = integrand(&state);
        let mut sum = 0.0;
        for _ in 0..steps {
            phi.mul_to(&state, &mut next);
            std::mem::swap(&mut state, &mut next);
            let f = integrand(&state);
            sum += 0.5 * (previous + f) * settings.step_s;
            previous = f;
        }
        CellCost {
            cost: sum.is_finite().then_some(sum),
            max_growth_rate_per_s,
        }
    }
}

/// An inclusive range `start:stop:step`, as on the command line.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainRange {
    pub start: f64,
    pub stop: f64,
    pub step: f64,
}

impl GainRange {
    /// The values, `start + i·step` up to `stop` (within a millionth of a step).
    pub fn values(&self) -> Vec<f64> {
        let n = ((self.stop - self.start) / self.step + 1e-6).floor() as usize + 1;
        // Rounded to 12 significant digits, so 0.1 + 11 × 0.01 prints as 0.21.
        (0..n)
            .map(|i| {
                let v = self.start + i as f64 * self.step;
                let scale = 10f64.powi(11 - v.abs().log10().floor() as i32);
                (v * scale).round() / scale
            })
            .collect()
    }
}

impl std::str::FromStr for GainRange {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(':').collect();
        let [start, stop, step] = parts.as_slice() else {
            return Err(format!("`{s}`: expected START:STOP:STEP"));
        };
        let num = |t: &str| {
            t.trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{t}` in `{s}` is not a finite number"))
        };
        let r = GainRange {
            start: num(start)?,
            stop: num(stop)?,
            step: num(step)?,
        };
        if r.step <= 0.0 || r.stop < r.start || r.start <= 0.0 {
            return Err(format!("`{s}`: expected 0 < START <= STOP and STEP > 0"));
        }
        if (r.stop - r.start) / r.step > 1e6 {
            return Err(format!("`{s}`: more than a million values"));
        }
        Ok(r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_include_both_ends_and_refuse_nonsense() {
        let r: GainRange = "0.1:0.4:0.01".parse().expect("parses");
        let v = r.values();
        assert_eq!(v.len(), 31);
        assert!((v[30] - 0.4).abs() < 1e-12);
        for bad in ["1:2", "2:1:1", "1:2:0", "1:x:1", "0:1:0.5", "1:1e9:1e-3"] {
            assert!(bad.parse::<GainRange>().is_err(), "{bad}");
        }
    }
}
