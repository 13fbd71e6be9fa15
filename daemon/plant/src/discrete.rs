//! Exact zero-order-hold discretisation of a linear plant and its allocation-free step.
//!
//! Over one step `[t_k, t_k + T)` the inputs are held; then
//! `x_{k+1} = Φ x_k + Γ u_k` with `Φ = e^{AT}` and `Γ = ∫₀ᵀ e^{As} ds B`, both read off one
//! matrix exponential of the augmented matrix `[[A, B], [0, 0]]·T` (Van Loan 1978). This is
//! exact for held inputs, stable for every stable mode whatever its frequency (no step-size
//! limit on the 1.2 kHz mode), and costs one matrix-vector product per step. The exponential
//! is computed once per speed, at start-up or off the real-time thread.

use nalgebra::{Complex, DMatrix, DVector};

use crate::lti::{Lti, LtiError, Signal};

/// A discretised plant at one speed.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscretePlant {
    pub step_s: f64,
    pub speed_rad_per_s: f64,
    pub phi: DMatrix<f64>,
    pub gamma: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub inputs: Vec<Signal>,
    pub outputs: Vec<Signal>,
}

/// The plant's state and the scratch vector the step writes into (preallocated, swapped).
#[derive(Debug, Clone, PartialEq)]
pub struct PlantState {
    pub x: DVector<f64>,
    scratch: DVector<f64>,
}

impl PlantState {
    /// The state at rest (all zeros) for `plant`.
    pub fn zeros(plant: &DiscretePlant) -> Self {
        let n = plant.phi.nrows();
        PlantState {
            x: DVector::zeros(n),
            scratch: DVector::zeros(n),
        }
    }
}

impl DiscretePlant {
    /// Zero-order-hold discretisation of `lti` at `speed_rad_per_s` with step `step_s`.
    pub fn zoh(lti: &Lti, speed_rad_per_s: f64, step_s: f64) -> Self {
        let a = lti.a(speed_rad_per_s);
        let n = a.nrows();
        let m = lti.b.ncols();
        let mut aug = DMatrix::zeros(n + m, n + m);
        aug.view_mut((0, 0), (n, n)).copy_from(&(a * step_s));
        aug.view_mut((0, n), (n, m)).copy_from(&(&lti.b * step_s));
        let e = aug.exp();
        DiscretePlant {
            step_s,
            speed_rad_per_s,
            phi: e.view((0, 0), (n, n)).into_owned(),
            gamma: e.view((0, n), (n, m)).into_owned(),
            c: lti.c.clone(),
            inputs: lti.inputs.clone(),
            outputs: lti.outputs.clone(),
        }
    }

    /// Input index of a signal.
    pub fn input_index(&self, signal: Signal) -> Result<usize, LtiError> {
        Lti::signal_index(&self.inputs, signal, "input")
    }

    /// Output index of a signal.
    pub fn output_index(&self, signal: Signal) -> Result<usize, LtiError> {
        Lti::signal_index(&self.outputs, signal, "output")
    }

    /// `y = C x` into `out` (no allocation).
    pub fn output(&self, state: &PlantState, out: &mut DVector<f64>) {
        out.gemv(1.0, &self.c, &state.x, 0.0);
    }

    /// One step with the inputs `u` held (no allocation).
    pub fn step(&self, state: &mut PlantState, u: &DVector<f64>) {
        state.scratch.gemv(1.0, &self.phi, &state.x, 0.0);
        state.scratch.gemv(1.0, &self.gamma, u, 1.0);
        std::mem::swap(&mut state.x, &mut state.scratch);
    }

    /// The discrete transfer matrix `C (zI − Φ)⁻¹ Γ` at `z = e^{jωT}`, for frequency checks.
    pub fn transfer_at(&self, frequency_hz: f64) -> Option<DMatrix<Complex<f64>>> {
        let n = self.phi.nrows();
        let z = Complex::from_polar(1.0, std::f64::consts::TAU * frequency_hz * self.step_s);
        let m =
            DMatrix::<Complex<f64>>::identity(n, n) * z - self.phi.map(|v| Complex::new(v, 0.0));
        let x = m.lu().solve(&self.gamma.map(|v| Complex::new(v, 0.0)))?;
        Some(self.c.map(|v| Complex::new(v, 0.0)) * x)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mechanical::{MechanicalModel, Supports};
    use crate::rig::Rig;

    #[test]
    fn zoh_matches_the_continuous_response_well_below_nyquist() {
        // Held inputs delay by half a step: at f ≪ 1/T the discrete response equals the
        // continuous one times e^{-jωT/2}, within (ωT)² relative.
        let rig = Rig::builtin().expect("rig");
        let m = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("fe");
        let lti = Lti::open_loop(&m, &rig).expect("open loop");
        let dt = 50e-6;
        let plant = DiscretePlant::zoh(&lti, 200.0, dt);
        let (i, o) = (0, 0);
        for f in [5.0, 36.0, 100.0, 267.0] {
            let hd = plant.transfer_at(f).expect("regular")[(o, i)];
            let hc = lti
                .frequency_response(lti.inputs[i], lti.outputs[o], 200.0, &[f])
                .expect("response")[0];
            let w = std::f64::consts::TAU * f;
            let delayed = hc * Complex::from_polar(1.0, -w * dt / 2.0);
            let err = (hd - delayed).norm() / hc.norm();
            assert!(
                err < 2.0 * (w * dt).powi(2) + 1e-9,
                "f={f}: relative error {err}"
            );
        }
    }

    #[test]
    fn step_is_phi_x_plus_gamma_u() {
        let rig = Rig::builtin().expect("rig");
        let m = MechanicalModel::three_mass(&rig, Supports::Supported).expect("3m");
        let plant = DiscretePlant::zoh(&Lti::open_loop(&m, &rig).expect("ol"), 0.0, 1e-4);
        let mut s = PlantState::zeros(&plant);
        s.x[0] = 1e-5;
        let u = DVector::from_vec(vec![0.1, -0.2, 0.0, 1.0]);
        let expected = &plant.phi * &s.x + &plant.gamma * &u;
        plant.step(&mut s, &u);
        assert_eq!(s.x, expected);
    }
}
