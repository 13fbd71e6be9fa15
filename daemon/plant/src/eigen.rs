//! Every eigenvalue and right eigenvector of a real square matrix from one decomposition.
//!
//! The matrix is balanced first (Parlett & Reinsch, nalgebra's `balance_parlett_reinsch`: a
//! similarity `D⁻¹ A D` with `D` powers of two, so it changes no eigenvalue and rounds
//! nothing). A full-order rotor's state matrix mixes entries of order 1 (`q̇ = q̇`) with entries
//! of order `ω²_max` ~ 10¹²; without balancing, QR iteration loses the low modes' accuracy.
//! Then faer's real nonsymmetric eigendecomposition (Hessenberg, real Schur, vectors by
//! back-substitution in the quasi-triangular factor) gives the values and the vectors at once:
//! O(n³) in all, where one inverse iteration per eigenvalue costs O(n³) each. The left
//! vectors come along for each eigenvalue's condition number.

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self, ComputeEigenvectors};
use faer::{Mat, Par};
use nalgebra::{Complex, DMatrix};

/// Eigenvalues `λ_k` and right eigenvectors (column `k` of `vectors`, `A v_k = λ_k v_k`).
#[derive(Debug, Clone)]
pub struct Eigen {
    pub values: Vec<Complex<f64>>,
    /// `n × n`, in the coordinates of the matrix given (not the balanced ones).
    pub vectors: DMatrix<Complex<f64>>,
    /// Condition number `κ_k = ‖x‖‖y‖ / |yᴴx|` of each eigenvalue in the balanced matrix
    /// (`x`, `y` its right and left eigenvectors): to first order, rounding moves `λ_k` by at
    /// most `κ_k ‖E‖`, `‖E‖` ≈ [`Eigen::backward_error`].
    pub condition: Vec<f64>,
    /// `ε ‖D⁻¹ A D‖_F`: the size of the perturbation a backward-stable Schur decomposition of
    /// the balanced matrix is exact for, up to a modest factor of the dimension.
    pub backward_error: f64,
}

/// Why the decomposition failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EigenError {
    #[error("the eigenvalue iteration did not converge")]
    NoConvergence,
    #[error("the matrix has a non-finite entry")]
    NotFinite,
}

/// Balances `a`, decomposes it, and returns the eigenpairs in `a`'s own coordinates.
pub fn eigen(a: &DMatrix<f64>) -> Result<Eigen, EigenError> {
    if a.iter().any(|v| !v.is_finite()) {
        return Err(EigenError::NotFinite);
    }
    let n = a.nrows();
    let mut balanced = a.clone();
    let d = nalgebra::linalg::balancing::balance_parlett_reinsch(&mut balanced);
    let backward_error = f64::EPSILON * balanced.norm();
    let m = Mat::<f64>::from_fn(n, n, |i, j| balanced[(i, j)]);
    let mut s_re = faer::diag::Diag::<f64>::zeros(n);
    let mut s_im = faer::diag::Diag::<f64>::zeros(n);
    let mut left = Mat::<f64>::zeros(n, n);
    let mut right = Mat::<f64>::zeros(n, n);
    // Sequential: the analyses parallelise over speeds, and one thread keeps the bits fixed.
    let par = Par::Seq;
    let mut buffer = MemBuffer::new(evd::evd_scratch::<f64>(
        n,
        ComputeEigenvectors::Yes,
        ComputeEigenvectors::Yes,
        par,
        Default::default(),
    ));
    evd::evd_real(
        m.as_ref(),
        s_re.as_mut(),
        s_im.as_mut(),
        Some(left.as_mut()),
        Some(right.as_mut()),
        par,
        MemStack::new(&mut buffer),
        Default::default(),
    )
    .map_err(|_| EigenError::NoConvergence)?;
    let (s_re, s_im) = (s_re.column_vector(), s_im.column_vector());
    // Real storage: a complex pair (λ, λ̄) at (j, j+1) has the vectors u_j ± i u_{j+1}.
    let column = |u: &Mat<f64>, k: usize| -> Vec<Complex<f64>> {
        if s_im[k] == 0.0 {
            (0..n).map(|i| Complex::new(u[(i, k)], 0.0)).collect()
        } else if k + 1 < n && s_im[k] > 0.0 {
            (0..n)
                .map(|i| Complex::new(u[(i, k)], u[(i, k + 1)]))
                .collect()
        } else {
            (0..n)
                .map(|i| Complex::new(u[(i, k - 1)], -u[(i, k)]))
                .collect()
        }
    };
    let mut values = Vec::with_capacity(n);
    let mut vectors = DMatrix::zeros(n, n);
    let mut condition = Vec::with_capacity(n);
    for k in 0..n {
        values.push(Complex::new(s_re[k], s_im[k]));
        let x = column(&right, k);
        let y = column(&left, k);
        let (mut dot, mut nx, mut ny) = (Complex::new(0.0, 0.0), 0.0, 0.0);
        for i in 0..n {
            dot += y[i].conj() * x[i];
            nx += x[i].norm_sqr();
            ny += y[i].norm_sqr();
        }
        condition.push((nx * ny).sqrt() / dot.norm());
        for i in 0..n {
            // v = D v_balanced.
            vectors[(i, k)] = x[i] * d[i];
        }
    }
    Ok(Eigen {
        values,
        vectors,
        condition,
        backward_error,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eigenpairs_of_a_badly_scaled_matrix_satisfy_a_v_equals_lambda_v() {
        // A stiff oscillator pair in state-space form, entries from 1 to 1e12, plus a damper.
        let a = DMatrix::from_row_slice(
            4,
            4,
            &[
                0.0, 0.0, 1.0, 0.0, //
                0.0, 0.0, 0.0, 1.0, //
                -2e12, 1e12, -10.0, 0.0, //
                1e12, -1e12, 0.0, -1.0,
            ],
        );
        let e = eigen(&a).expect("eigen");
        for k in 0..4 {
            assert!(
                e.condition[k].is_finite() && e.condition[k] >= 1.0,
                "κ of pair {k}: {}",
                e.condition[k]
            );
        }
        let ac = a.map(|v| Complex::new(v, 0.0));
        for k in 0..4 {
            let v = e.vectors.column(k);
            let r = &ac * v - v * e.values[k];
            assert!(
                r.norm() <= 1e-9 * e.values[k].norm() * v.norm(),
                "pair {k}: λ = {}, residual {}",
                e.values[k],
                r.norm()
            );
        }
    }

    #[test]
    fn condition_numbers_are_one_for_a_normal_matrix_and_huge_near_a_jordan_block() {
        // A rotation plus a symmetric part: normal, so every κ is 1, the complex pair included.
        let normal = DMatrix::from_row_slice(3, 3, &[1.0, -2.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0, 5.0]);
        let e = eigen(&normal).expect("eigen");
        for k in 0..3 {
            assert!((e.condition[k] - 1.0).abs() < 1e-12, "κ {}", e.condition[k]);
        }
        // A Jordan block, which balancing cannot remove (a similarity keeps it): the right and
        // left vectors are orthogonal, κ = ∞ or at least 1/√ε.
        let jordan = DMatrix::from_row_slice(3, 3, &[0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 3.0]);
        let e = eigen(&jordan).expect("eigen");
        let defective = (0..3).filter(|&k| e.condition[k] > 1e7).count();
        assert_eq!(defective, 2, "κ {:?}", e.condition);
    }

    #[test]
    fn a_non_finite_matrix_is_an_error_not_a_panic() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 0.0, 1.0]);
        assert_eq!(eigen(&a).unwrap_err(), EigenError::NotFinite);
    }
}
