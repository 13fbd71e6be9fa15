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
        mat_vec(out.as_mut_slice(), &self.c, state.x.as_slice(), None);
    }

    /// One step with the inputs `u` held (no allocation): `Φ x + Γ u` in one pass.
    pub fn step(&self, state: &mut PlantState, u: &DVector<f64>) {
        mat_vec(
            state.scratch.as_mut_slice(),
            &self.phi,
            state.x.as_slice(),
            Some((&self.gamma, u.as_slice())),
        );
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

/// Rows kept in registers at once by [`mat_vec`] (16 doubles: eight of the 16 SSE2
/// registers, the rest for the column's values).
const ROW_BLOCK: usize = 16;

/// `out = A x` or `out = A x + B u`, the plant step's product, allocation-free and with
/// nalgebra's `gemv` summation order, bit for bit: each `out[i]` is
/// `A[i,0]·x[0]`, then `+ A[i,j]·x[j]` for `j = 1, 2, …`, then `+ B[i,j]·u[j]` for
/// `j = 0, 1, …` (`gemv(1, A, x, 0)` followed by `gemv(1, B, u, 1)`: its `1·(A[i,j]·x[j])`
/// and `1·y` are exact, so they are the same numbers). The digests of every run depend on
/// this order, so it must not change (no reordered or fused multiply-add sums).
///
/// Why not `gemv`: nalgebra walks one column at a time through strided views (every column
/// re-reads and re-writes the whole of `out`, scalar); here a block of [`ROW_BLOCK`] rows is
/// accumulated in registers over all columns of both matrices (the column-major storage makes
/// each block's part of a column contiguous), which the compiler vectorises.
///
/// `A` is `out.len() × x.len()` and `B` `out.len() × u.len()` (the callers' shapes are fixed
/// at construction; a mismatch is a programming error and panics on the slice bounds).
pub fn mat_vec(out: &mut [f64], a: &DMatrix<f64>, x: &[f64], b: Option<(&DMatrix<f64>, &[f64])>) {
    let rows = out.len();
    debug_assert_eq!(a.shape(), (rows, x.len()));
    if rows == 0 {
        return;
    }
    let (b, u): (&[f64], &[f64]) = match b {
        Some((b, u)) => {
            debug_assert_eq!(b.shape(), (rows, u.len()));
            (b.as_slice(), u)
        }
        None => (&[], &[]),
    };
    let a = a.as_slice();
    // As few passes over the columns as the registers allow (30 rows: 16 + 12 + 2; the 12
    // outputs: one pass), each row's sum in the same order whatever the blocking.
    let mut i0 = 0;
    while i0 + ROW_BLOCK <= rows {
        row_block::<ROW_BLOCK>(out, a, x, b, u, i0);
        i0 += ROW_BLOCK;
    }
    if i0 + 12 <= rows {
        row_block::<12>(out, a, x, b, u, i0);
        i0 += 12;
    }
    if i0 + 8 <= rows {
        row_block::<8>(out, a, x, b, u, i0);
        i0 += 8;
    }
    if i0 + 4 <= rows {
        row_block::<4>(out, a, x, b, u, i0);
        i0 += 4;
    }
    if i0 + 2 <= rows {
        row_block::<2>(out, a, x, b, u, i0);
        i0 += 2;
    }
    if i0 < rows {
        row_block::<1>(out, a, x, b, u, i0);
    }
}

/// Rows `i0 .. i0 + R` of [`mat_vec`].
#[inline(always)]
fn row_block<const R: usize>(
    out: &mut [f64],
    a: &[f64],
    x: &[f64],
    b: &[f64],
    u: &[f64],
    i0: usize,
) {
    let rows = out.len();
    let mut acc = [0.0; R];
    let mut a_columns = a.chunks_exact(rows).zip(x);
    if let Some((column, &v)) = a_columns.next() {
        for (a, &m) in acc.iter_mut().zip(&column[i0..i0 + R]) {
            *a = m * v;
        }
    }
    accumulate(&mut acc, a_columns, i0);
    accumulate(&mut acc, b.chunks_exact(rows).zip(u), i0);
    out[i0..i0 + R].copy_from_slice(&acc);
}

/// `acc[r] = M[i0 + r, j]·v[j] + acc[r]` over the columns given (nalgebra's `axpy` order).
#[inline(always)]
fn accumulate<'a, const R: usize>(
    acc: &mut [f64; R],
    columns: impl Iterator<Item = (&'a [f64], &'a f64)>,
    i0: usize,
) {
    for (column, &v) in columns {
        for (a, &m) in acc.iter_mut().zip(&column[i0..i0 + R]) {
            // Written out, not `+=`: nalgebra's operand order `a·x + y`, so even a NaN's
            // payload is the one `gemv` gives.
            #[allow(clippy::assign_op_pattern)]
            {
                *a = m * v + *a;
            }
        }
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
    fn mat_vec_gives_the_bits_of_nalgebra_gemv() {
        // Every block size and remainder (rows 1..=40), with values whose sums round
        // differently in any other order, and both forms (A x, and A x + B u).
        for rows in 1..=40 {
            for cols in [1, 2, 7, 30] {
                let a = DMatrix::from_fn(rows, cols, |i, j| {
                    ((i * 31 + j * 17) % 13) as f64 * 0.37e-3 - 1.1e-3 + (j as f64).sin() * 1e3
                });
                let b = DMatrix::from_fn(rows, 9, |i, j| ((i + 3 * j) % 7) as f64 * 1e-7 - 2e-7);
                let x = DVector::from_fn(cols, |j, _| (j as f64 * 1.3).cos() * 1e-5);
                let u = DVector::from_fn(9, |j, _| j as f64 * 0.1 - 0.3);
                let mut expected = DVector::zeros(rows);
                expected.gemv(1.0, &a, &x, 0.0);
                let mut got = DVector::from_element(rows, f64::NAN);
                mat_vec(got.as_mut_slice(), &a, x.as_slice(), None);
                let bits = |v: &DVector<f64>| v.iter().map(|e| e.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&got), bits(&expected), "A x, {rows}x{cols}");
                expected.gemv(1.0, &b, &u, 1.0);
                mat_vec(
                    got.as_mut_slice(),
                    &a,
                    x.as_slice(),
                    Some((&b, u.as_slice())),
                );
                assert_eq!(bits(&got), bits(&expected), "A x + B u, {rows}x{cols}");
            }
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
