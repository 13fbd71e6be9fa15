//! Residual-flexibility (static-correction) modes for the modal reduction (MacNeal 1971).
//!
//! Free-free modes below the cutoff alone give the rotor no flexibility from the modes cut off:
//! a stiff support or a heavily damped bushing, which deflects the shaft locally, then sees a
//! rotor too stiff there (the bushing-end root moves from 79.7 Hz to 100.3 Hz with the 1500 Hz
//! cutoff). The usual fix adds, for each station where a force acts or a sensor reads, the
//! static deflection that the truncated modes give under a unit force there:
//! `ψ_j = Φ_t Λ_t⁻¹ Φ_tᵀ e_j` (the residual flexibility; the free-free `K` is singular, but
//! the truncated modes are flexible, so this is the inertia-relief attachment mode restricted to
//! what the kept modes lack). These shapes lie in the span of the truncated modes, so they are
//! already M- and K-orthogonal to the kept modes; within their own span they are made
//! M-orthonormal and K-diagonal by a small symmetric eigenproblem, so the reduced model stays
//! `M = I`, `K = diag(ω²)` with a few extra "modes" above the cutoff. Reduced with this basis,
//! the model reproduces the full order's static response to every force at those stations.
//!
//! The damping is the full order's modal damping projected on the basis: diagonal on the kept
//! modes, a small full block on the residual ones (exact Rayleigh–Ritz, no new assumption).

use nalgebra::{DMatrix, DVector, SymmetricEigen};

use crate::modal::PlaneModes;

/// A reduced basis of one plane: kept modes then residual-flexibility modes.
#[derive(Debug, Clone, PartialEq)]
pub struct ReducedBasis {
    /// Mass-normalised shapes, one per column (`n × k`).
    pub shapes: DMatrix<f64>,
    /// `√(ψᵀKψ)` of each column (rad/s): the kept modes' natural frequencies, then the
    /// residual modes' pseudo-frequencies (above the cutoff).
    pub frequencies_rad_per_s: DVector<f64>,
    /// Projected modal damping `Φᵀ C Φ` (`k × k`), `C` the full order's modal damping.
    pub damping: DMatrix<f64>,
    /// How many columns are residual-flexibility modes (the last ones).
    pub residual_count: usize,
}

/// Singular values of the residual shapes below this share of the largest are dropped: two
/// stations close together (the AMB sensor and force centre) give nearly the same shape.
const RANK_TOLERANCE: f64 = 1e-9;

/// The first `kept` modes of `modes`, plus the residual-flexibility modes of the plane DOFs
/// `dofs` (indices into one plane's coordinates) when `correction` is set. `zeta` is the modal
/// damping ratio of every flexible mode.
pub fn reduced_basis(
    modes: &PlaneModes,
    kept: usize,
    dofs: &[usize],
    zeta: f64,
    correction: bool,
) -> ReducedBasis {
    let n = modes.shapes.nrows();
    let w = &modes.frequencies_rad_per_s;
    let kept_shapes = modes.shapes.columns(0, kept).into_owned();
    let kept_w = w.rows(0, kept).into_owned();
    let kept_c = DMatrix::from_diagonal(&kept_w.map(|w| 2.0 * zeta * w));
    let truncated = n - kept;
    if !correction || truncated == 0 || dofs.is_empty() {
        return ReducedBasis {
            shapes: kept_shapes,
            frequencies_rad_per_s: kept_w,
            damping: kept_c,
            residual_count: 0,
        };
    }
    // Residual shapes in the truncated modal coordinates: c_j = Λ_t⁻¹ Φ_tᵀ e_j.
    let phi_t = modes.shapes.columns(kept, truncated);
    let w_t = w.rows(kept, truncated);
    let coords = DMatrix::from_fn(truncated, dofs.len(), |i, j| {
        phi_t[(dofs[j], i)] / (w_t[i] * w_t[i])
    });
    // M-orthonormal basis of their span (M = I in these coordinates), rank-revealing.
    let svd = coords.svd(true, false);
    let u = svd.u.expect("svd with u");
    let s_max = svd.singular_values.max();
    let keep: Vec<usize> = (0..svd.singular_values.len())
        .filter(|&i| svd.singular_values[i] > RANK_TOLERANCE * s_max)
        .collect();
    let basis = DMatrix::from_fn(truncated, keep.len(), |i, j| u[(i, keep[j])]);
    // K-diagonalise within the span: Bᵀ Λ_t B z = σ z.
    let lambda_t = DMatrix::from_diagonal(&w_t.map(|w| w * w));
    let mut k_small = basis.transpose() * &lambda_t * &basis;
    k_small = (&k_small + k_small.transpose()) * 0.5;
    let eig = SymmetricEigen::new(k_small);
    let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
    order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
    let z = DMatrix::from_fn(keep.len(), keep.len(), |i, j| {
        eig.eigenvectors[(i, order[j])]
    });
    let residual_coords = &basis * z;
    let residual_w = DVector::from_fn(keep.len(), |j, _| eig.eigenvalues[order[j]].max(0.0).sqrt());
    let residual_c = residual_coords.transpose()
        * DMatrix::from_diagonal(&w_t.map(|w| 2.0 * zeta * w))
        * &residual_coords;
    let r = keep.len();
    let k = kept + r;
    let mut shapes = DMatrix::zeros(n, k);
    shapes.columns_mut(0, kept).copy_from(&kept_shapes);
    shapes
        .columns_mut(kept, r)
        .copy_from(&(phi_t * &residual_coords));
    let mut frequencies = DVector::zeros(k);
    frequencies.rows_mut(0, kept).copy_from(&kept_w);
    frequencies.rows_mut(kept, r).copy_from(&residual_w);
    let mut damping = DMatrix::zeros(k, k);
    damping.view_mut((0, 0), (kept, kept)).copy_from(&kept_c);
    damping
        .view_mut((kept, kept), (r, r))
        .copy_from(&((&residual_c + residual_c.transpose()) * 0.5));
    ReducedBasis {
        shapes,
        frequencies_rad_per_s: frequencies,
        damping,
        residual_count: r,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fixed-free chain of 6 unit masses and springs of 100 N/m (every mode above
    /// `RIGID_BODY_LIMIT_RAD_PER_S`): its static deflection under a tip force is exact with
    /// the correction and too small without it.
    #[test]
    fn the_corrected_basis_reproduces_the_static_deflection_exactly() {
        let n = 6;
        let mass = DMatrix::identity(n, n);
        let mut k = DMatrix::zeros(n, n);
        for i in 0..n {
            k[(i, i)] = if i + 1 < n { 200.0 } else { 100.0 };
            if i + 1 < n {
                k[(i, i + 1)] = -100.0;
                k[(i + 1, i)] = -100.0;
            }
        }
        let modes = PlaneModes::solve(&mass, &k).expect("modes");
        let tip = n - 1;
        let mut f = DVector::zeros(n);
        f[tip] = 1.0;
        let exact = k.clone().lu().solve(&f).expect("solve")[tip];
        let static_tip = |b: &ReducedBasis| {
            let kr = b.shapes.transpose() * &k * &b.shapes;
            let fr = b.shapes.transpose() * &f;
            (&b.shapes * kr.lu().solve(&fr).expect("solve"))[tip]
        };
        let plain = reduced_basis(&modes, 2, &[tip], 0.01, false);
        let corrected = reduced_basis(&modes, 2, &[tip], 0.01, true);
        assert_eq!(corrected.residual_count, 1);
        assert!(
            (static_tip(&plain) - exact).abs() > 1e-2 * exact,
            "two modes alone should miss the tip deflection: {} vs {exact}",
            static_tip(&plain)
        );
        assert!(
            (static_tip(&corrected) - exact).abs() < 1e-12 * exact,
            "{} vs {exact}",
            static_tip(&corrected)
        );
        // The basis stays M-orthonormal and K-diagonal.
        let mr = corrected.shapes.transpose() * &mass * &corrected.shapes;
        let kr = corrected.shapes.transpose() * &k * &corrected.shapes;
        let w2 = corrected.frequencies_rad_per_s.map(|w| w * w);
        assert!((mr - DMatrix::identity(3, 3)).abs().max() < 1e-12);
        assert!((kr - DMatrix::from_diagonal(&w2)).abs().max() < 1e-10 * w2.max());
    }
}
