//! Diagonal balancing of a matrix before its eigenvalues are computed (Parlett & Reinsch 1969,
//! LAPACK `xGEBAL` without permutation).
//!
//! A full-order rotor's state matrix mixes entries of order 1 (`q̇ = q̇`) with entries of order
//! `ω²_max` ~ 10¹² (`M⁻¹K`); without balancing, QR iteration loses the low modes' accuracy
//! (seen here: 0.4 % on the first bending mode). Balancing is a similarity `D⁻¹ A D` with `D`
//! powers of two, so it changes no eigenvalue and rounds nothing.

use nalgebra::{DMatrix, DVector};

/// Returns `(D⁻¹ A D, diag(D))`.
pub fn balance(a: &DMatrix<f64>) -> (DMatrix<f64>, DVector<f64>) {
    let n = a.nrows();
    let mut b = a.clone();
    let mut d = DVector::from_element(n, 1.0);
    const RADIX: f64 = 2.0;
    let mut converged = false;
    let mut sweeps = 0;
    while !converged && sweeps < 100 {
        converged = true;
        sweeps += 1;
        for i in 0..n {
            let mut c = 0.0;
            let mut r = 0.0;
            for j in 0..n {
                if j != i {
                    c += b[(j, i)].abs();
                    r += b[(i, j)].abs();
                }
            }
            if c == 0.0 || r == 0.0 {
                continue;
            }
            let s = c + r;
            // The power of two f that best equalises the column norm c·f and the row norm r/f.
            let mut f = 1.0;
            let mut scaled_c = c;
            while scaled_c < r / RADIX {
                scaled_c *= RADIX * RADIX;
                f *= RADIX;
            }
            while scaled_c >= r * RADIX {
                scaled_c /= RADIX * RADIX;
                f /= RADIX;
            }
            // Scale only when it reduces the row+column norm noticeably.
            if (c * f + r / f) < 0.95 * s {
                converged = false;
                d[i] *= f;
                for j in 0..n {
                    b[(i, j)] /= f;
                    b[(j, i)] *= f;
                }
            }
        }
    }
    (b, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn balancing_is_a_similarity() {
        let a = DMatrix::from_row_slice(3, 3, &[1.0, 1e6, 0.0, 1e-6, 2.0, 1e8, 0.0, 1e-8, 3.0]);
        let (b, d) = balance(&a);
        let dm = DMatrix::from_diagonal(&d);
        let dinv = DMatrix::from_diagonal(&d.map(|v| 1.0 / v));
        let back = &dm * &b * &dinv;
        assert!((back - &a).abs().max() <= 1e-12 * a.abs().max());
        assert!(
            b.abs().max() < a.abs().max(),
            "balancing should shrink the largest entry"
        );
    }
}
