//! Free-free modes of one bending plane: `K φ = ω² M φ`, mass-normalised (`Φᵀ M Φ = I`).
//!
//! Solved through the Cholesky factor of `M` (`M = L Lᵀ`, then the symmetric eigenproblem of
//! `L⁻¹ K L⁻ᵀ`), which keeps the modes exactly M-orthogonal. Rigid-body modes are those whose
//! natural frequency is below [`RIGID_BODY_LIMIT_RAD_PER_S`]; their stiffness is set to exactly
//! zero so rounding leaves no spurious spring.

use nalgebra::{DMatrix, DVector};

/// Modes slower than this (0.16 Hz) are rigid-body modes: the rig's first bending mode is at
/// ~80 Hz and rounding puts a rigid mode's `ω` near `√(ε‖K‖/‖M‖)` ≈ 0.01 rad/s.
pub const RIGID_BODY_LIMIT_RAD_PER_S: f64 = 1.0;

/// Why modes could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModalError {
    #[error("the mass matrix is not positive definite (a station without mass or inertia?)")]
    MassNotPositiveDefinite,
}

/// The modes of one plane, sorted by frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneModes {
    /// Natural frequencies (rad/s), ascending; exactly 0 for rigid-body modes.
    pub frequencies_rad_per_s: DVector<f64>,
    /// Mass-normalised mode shapes, one per column.
    pub shapes: DMatrix<f64>,
    /// How many of the first modes are rigid-body modes.
    pub rigid_count: usize,
}

impl PlaneModes {
    /// Solves the free-free eigenproblem of one plane.
    pub fn solve(mass: &DMatrix<f64>, stiffness: &DMatrix<f64>) -> Result<Self, ModalError> {
        let chol = mass
            .clone()
            .cholesky()
            .ok_or(ModalError::MassNotPositiveDefinite)?;
        let l = chol.l();
        let l_inv = l
            .clone()
            .try_inverse()
            .ok_or(ModalError::MassNotPositiveDefinite)?;
        let mut a = &l_inv * stiffness * l_inv.transpose();
        a = (&a + a.transpose()) * 0.5;
        let eig = a.symmetric_eigen();
        let mut order: Vec<usize> = (0..eig.eigenvalues.len()).collect();
        order.sort_by(|&i, &j| eig.eigenvalues[i].total_cmp(&eig.eigenvalues[j]));
        let n = order.len();
        let mut freqs = DVector::zeros(n);
        let mut shapes = DMatrix::zeros(n, n);
        let l_inv_t = l_inv.transpose();
        let mut rigid = 0;
        for (k, &i) in order.iter().enumerate() {
            let w2 = eig.eigenvalues[i];
            let w = w2.max(0.0).sqrt();
            if w < RIGID_BODY_LIMIT_RAD_PER_S {
                rigid += 1;
                freqs[k] = 0.0;
            } else {
                freqs[k] = w;
            }
            let mut phi = &l_inv_t * eig.eigenvectors.column(i);
            // A deterministic sign: the largest displacement component is positive.
            let (imax, _) =
                phi.iter()
                    .enumerate()
                    .step_by(2)
                    .fold((0, 0.0), |(bi, bv), (ii, v)| {
                        if v.abs() > bv {
                            (ii, v.abs())
                        } else {
                            (bi, bv)
                        }
                    });
            if phi[imax] < 0.0 {
                phi = -phi;
            }
            shapes.set_column(k, &phi);
        }
        Ok(PlaneModes {
            frequencies_rad_per_s: freqs,
            shapes,
            rigid_count: rigid,
        })
    }

    /// Number of modes below `cutoff_hz`, rigid-body modes always included.
    pub fn count_below(&self, cutoff_hz: f64) -> usize {
        let cutoff = cutoff_hz * std::f64::consts::TAU;
        let below = self
            .frequencies_rad_per_s
            .iter()
            .filter(|&&w| w < cutoff)
            .count();
        below.max(self.rigid_count)
    }
}
