//! The free-free finite-element rotor assembled from a rotor file.
//!
//! Degrees of freedom: each station has four, the displacements `x`, `y` and the cross-section
//! rotations `βx ≈ ∂x/∂z`, `βy ≈ ∂y/∂z`. (In the rotation-vector convention of Friswell et al.,
//! `θy = βx` and `θx = −βy`; slopes let both planes share one set of element matrices.) The
//! global vector is ordered plane by plane, `[x₁, βx₁, …, x_n, βx_n, y₁, βy₁, …, y_n, βy_n]`, so
//! `M` and `K` are block-diagonal with one plane block repeated, and the gyroscopic matrix is
//! `G = [[0, P], [−P, 0]]` with `P` the polar-inertia matrix: `M q̈ + Ω G q̇ + K q = f`.

use nalgebra::DMatrix;

use crate::beam::BeamElement;
use crate::rotor_file::RotorSpec;

/// One of a station's four degrees of freedom.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dof {
    X,
    BetaX,
    Y,
    BetaY,
}

/// The assembled free-free rotor: one plane's matrices, since both planes are the same.
#[derive(Debug, Clone, PartialEq)]
pub struct FreeFreeRotor {
    /// Mass of one plane, `2n × 2n`, order `(w₁, β₁, …)`.
    pub plane_mass: DMatrix<f64>,
    /// Bending stiffness of one plane.
    pub plane_stiffness: DMatrix<f64>,
    /// Polar inertia `P`, the block of the gyroscopic matrix.
    pub plane_polar: DMatrix<f64>,
    /// Axial position of each station from station 1 (m).
    pub station_positions_m: Vec<f64>,
}

impl FreeFreeRotor {
    /// Assembles shaft elements (Timoshenko) and the lumped masses and inertias of every station.
    pub fn assemble(rotor: &RotorSpec, poisson_ratio: f64) -> Self {
        let n = rotor.stations.len();
        let mut mass = DMatrix::zeros(2 * n, 2 * n);
        let mut stiffness = DMatrix::zeros(2 * n, 2 * n);
        let mut polar = DMatrix::zeros(2 * n, 2 * n);
        let mut positions = Vec::with_capacity(n);
        let mut z = 0.0;
        for (i, st) in rotor.stations.iter().enumerate() {
            positions.push(z);
            mass[(2 * i, 2 * i)] += st.added_mass_kg;
            mass[(2 * i + 1, 2 * i + 1)] += st.added_transverse_inertia_kg_m2;
            polar[(2 * i + 1, 2 * i + 1)] += st.added_polar_inertia_kg_m2;
            if st.element_length_m > 0.0 && i + 1 < n {
                let element = BeamElement {
                    length_m: st.element_length_m,
                    outer_diameter_m: st.outer_diameter_m,
                    inner_diameter_m: st.inner_diameter_m,
                    youngs_modulus_pa: st.youngs_modulus_pa,
                    density_kg_per_m3: st.density_kg_per_m3,
                    poisson_ratio,
                };
                let m = element.matrices();
                for r in 0..4 {
                    for c in 0..4 {
                        mass[(2 * i + r, 2 * i + c)] += m.mass[(r, c)];
                        stiffness[(2 * i + r, 2 * i + c)] += m.stiffness[(r, c)];
                        polar[(2 * i + r, 2 * i + c)] += m.polar[(r, c)];
                    }
                }
                z += st.element_length_m;
            }
        }
        FreeFreeRotor {
            plane_mass: mass,
            plane_stiffness: stiffness,
            plane_polar: polar,
            station_positions_m: positions,
        }
    }

    /// Number of stations (nodes).
    pub fn station_count(&self) -> usize {
        self.station_positions_m.len()
    }

    /// Number of degrees of freedom of the whole rotor (4 per station).
    pub fn dof_count(&self) -> usize {
        4 * self.station_count()
    }

    /// Index of a 0-based station's degree of freedom in the global vector.
    pub fn dof(&self, station_index: usize, dof: Dof) -> usize {
        let n = self.station_count();
        match dof {
            Dof::X => 2 * station_index,
            Dof::BetaX => 2 * station_index + 1,
            Dof::Y => 2 * n + 2 * station_index,
            Dof::BetaY => 2 * n + 2 * station_index + 1,
        }
    }

    /// Total mass: what a rigid unit translation carries, `1ᵀ M_w 1` over displacements.
    pub fn total_mass_kg(&self) -> f64 {
        let n = self.station_count();
        let mut sum = 0.0;
        for i in 0..n {
            for j in 0..n {
                sum += self.plane_mass[(2 * i, 2 * j)];
            }
        }
        sum
    }

    /// Global mass matrix (both planes).
    pub fn mass(&self) -> DMatrix<f64> {
        block_diagonal(&self.plane_mass)
    }

    /// Global stiffness matrix (both planes).
    pub fn stiffness(&self) -> DMatrix<f64> {
        block_diagonal(&self.plane_stiffness)
    }

    /// Global gyroscopic matrix `[[0, P], [−P, 0]]`, skew-symmetric.
    pub fn gyroscopic(&self) -> DMatrix<f64> {
        let h = self.plane_polar.nrows();
        let mut g = DMatrix::zeros(2 * h, 2 * h);
        g.view_mut((0, h), (h, h)).copy_from(&self.plane_polar);
        g.view_mut((h, 0), (h, h)).copy_from(&(-&self.plane_polar));
        g
    }
}

/// `[[a, 0], [0, a]]`.
pub fn block_diagonal(a: &DMatrix<f64>) -> DMatrix<f64> {
    let h = a.nrows();
    let mut m = DMatrix::zeros(2 * h, 2 * h);
    m.view_mut((0, 0), (h, h)).copy_from(a);
    m.view_mut((h, h), (h, h)).copy_from(a);
    m
}
