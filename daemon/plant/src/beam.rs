//! Timoshenko beam element of a rotating shaft, one bending plane.
//!
//! Each element has two nodes with two degrees of freedom each, `(w₁, β₁, w₂, β₂)`: the lateral
//! displacement `w` and the cross-section rotation `β`, which tends to the slope `dw/dz` as shear
//! deformation vanishes. The same matrices serve both bending planes (x–z and y–z) because the
//! shaft is axisymmetric; the gyroscopic matrix couples the planes (see [`crate::rotor`]).
//!
//! Matrices follow Friswell, Penny, Garvey & Lees, *Dynamics of Rotating Machines* (2010), §5.4,
//! and Nelson (1980), written with the shear parameter `Φ = 12 E I / (κ G A L²)`: translational
//! and rotary consistent mass, stiffness with shear deformation, and the polar-inertia coupling
//! matrix from which the gyroscopic matrix is built.

use nalgebra::Matrix4;

/// Geometry and material of one uniform shaft element (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamElement {
    pub length_m: f64,
    pub outer_diameter_m: f64,
    pub inner_diameter_m: f64,
    pub youngs_modulus_pa: f64,
    pub density_kg_per_m3: f64,
    pub poisson_ratio: f64,
}

/// The element matrices of one bending plane, in `(w₁, β₁, w₂, β₂)` order.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ElementMatrices {
    /// Bending stiffness with shear deformation (N/m, N, N·m).
    pub stiffness: Matrix4<f64>,
    /// Translational plus rotary consistent mass.
    pub mass: Matrix4<f64>,
    /// `ρ I_p ∫ Nβᵀ Nβ dz`, the polar-inertia matrix: the gyroscopic coupling between the
    /// planes is `Ω` times this (it equals twice the rotary mass, since `I_p = 2 I`).
    pub polar: Matrix4<f64>,
}

impl BeamElement {
    /// Cross-section area (m²).
    pub fn area_m2(&self) -> f64 {
        std::f64::consts::FRAC_PI_4
            * (self.outer_diameter_m.powi(2) - self.inner_diameter_m.powi(2))
    }

    /// Second moment of area about a diameter (m⁴).
    pub fn second_moment_m4(&self) -> f64 {
        std::f64::consts::PI / 64.0
            * (self.outer_diameter_m.powi(4) - self.inner_diameter_m.powi(4))
    }

    /// Mass of the element (kg).
    pub fn mass_kg(&self) -> f64 {
        self.density_kg_per_m3 * self.area_m2() * self.length_m
    }

    /// Shear modulus of an isotropic material (Pa).
    pub fn shear_modulus_pa(&self) -> f64 {
        self.youngs_modulus_pa / (2.0 * (1.0 + self.poisson_ratio))
    }

    /// Cowper's (1966) shear coefficient of a hollow circular section; for a solid one it is
    /// `6(1+ν)/(7+6ν)` ≈ 0.886 at ν = 0.3.
    pub fn shear_coefficient(&self) -> f64 {
        let nu = self.poisson_ratio;
        let m = self.inner_diameter_m / self.outer_diameter_m;
        let q = (1.0 + m * m).powi(2);
        6.0 * (1.0 + nu) * q / ((7.0 + 6.0 * nu) * q + (20.0 + 12.0 * nu) * m * m)
    }

    /// Shear deformation parameter `Φ = 12 E I / (κ G A L²)`; zero gives Euler–Bernoulli.
    pub fn shear_parameter(&self) -> f64 {
        12.0 * self.youngs_modulus_pa * self.second_moment_m4()
            / (self.shear_coefficient()
                * self.shear_modulus_pa()
                * self.area_m2()
                * self.length_m.powi(2))
    }

    /// The element's stiffness, mass and polar-inertia matrices.
    pub fn matrices(&self) -> ElementMatrices {
        let l = self.length_m;
        let p = self.shear_parameter();
        let ei = self.youngs_modulus_pa * self.second_moment_m4();
        let rho_a = self.density_kg_per_m3 * self.area_m2();
        let rho_i = self.density_kg_per_m3 * self.second_moment_m4();
        let d = 1.0 + p;

        let ks = ei / (d * l.powi(3));
        #[rustfmt::skip]
        let stiffness = Matrix4::new(
            12.0,      6.0 * l,               -12.0,    6.0 * l,
            6.0 * l,   (4.0 + p) * l * l,     -6.0 * l, (2.0 - p) * l * l,
            -12.0,     -6.0 * l,              12.0,     -6.0 * l,
            6.0 * l,   (2.0 - p) * l * l,     -6.0 * l, (4.0 + p) * l * l,
        ) * ks;

        let m1 = 13.0 / 35.0 + 7.0 / 10.0 * p + p * p / 3.0;
        let m2 = (11.0 / 210.0 + 11.0 / 120.0 * p + p * p / 24.0) * l;
        let m3 = 9.0 / 70.0 + 3.0 / 10.0 * p + p * p / 6.0;
        let m4 = -(13.0 / 420.0 + 3.0 / 40.0 * p + p * p / 24.0) * l;
        let m5 = (1.0 / 105.0 + p / 60.0 + p * p / 120.0) * l * l;
        let m6 = -(1.0 / 140.0 + p / 60.0 + p * p / 120.0) * l * l;
        #[rustfmt::skip]
        let translational = Matrix4::new(
            m1,  m2,  m3,  m4,
            m2,  m5,  -m4, m6,
            m3,  -m4, m1,  -m2,
            m4,  m6,  -m2, m5,
        ) * (rho_a * l / (d * d));

        let r1 = 6.0 / 5.0;
        let r2 = (1.0 / 10.0 - p / 2.0) * l;
        let r3 = (2.0 / 15.0 + p / 6.0 + p * p / 3.0) * l * l;
        let r4 = (-1.0 / 30.0 - p / 6.0 + p * p / 6.0) * l * l;
        #[rustfmt::skip]
        let rotary = Matrix4::new(
            r1,  r2,  -r1, r2,
            r2,  r3,  -r2, r4,
            -r1, -r2, r1,  -r2,
            r2,  r4,  -r2, r3,
        ) * (rho_i / (d * d * l));

        ElementMatrices {
            stiffness,
            mass: translational + rotary,
            polar: rotary * 2.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn steel(length_m: f64, diameter_m: f64) -> BeamElement {
        BeamElement {
            length_m,
            outer_diameter_m: diameter_m,
            inner_diameter_m: 0.0,
            youngs_modulus_pa: 2.0e11,
            density_kg_per_m3: 7800.0,
            poisson_ratio: 0.3,
        }
    }

    #[test]
    fn matrices_are_symmetric_and_mass_positive_definite() {
        for (l, d) in [(0.02, 0.01), (0.005, 0.02), (1.0, 0.01)] {
            let m = steel(l, d).matrices();
            for mat in [m.stiffness, m.mass, m.polar] {
                let asym = (mat - mat.transpose()).abs().max();
                assert!(asym <= 1e-12 * mat.abs().max(), "asymmetry {asym}");
            }
            assert!(
                m.mass.cholesky().is_some(),
                "mass not positive definite for L={l}"
            );
        }
    }

    #[test]
    fn stiffness_has_exactly_the_two_rigid_body_null_vectors() {
        let e = steel(0.02, 0.01);
        let k = e.matrices().stiffness;
        let translation = nalgebra::Vector4::new(1.0, 0.0, 1.0, 0.0);
        let rotation = nalgebra::Vector4::new(0.0, 1.0, e.length_m, 1.0);
        assert!((k * translation).norm() < 1e-9 * k.norm());
        assert!((k * rotation).norm() < 1e-9 * k.norm());
        let eig = k.symmetric_eigen();
        let nonzero = eig
            .eigenvalues
            .iter()
            .filter(|v| v.abs() > 1e-9 * k.norm())
            .count();
        assert_eq!(nonzero, 2);
    }

    #[test]
    fn mass_matrix_carries_the_element_mass() {
        let e = steel(0.03, 0.01);
        let m = e.matrices().mass;
        // A rigid translation w = 1 has kinetic-energy mass uᵀ M u equal to the element mass
        // (rotary inertia contributes nothing to a pure translation).
        let u = nalgebra::Vector4::new(1.0, 0.0, 1.0, 0.0);
        let rel = ((u.transpose() * m * u)[0] - e.mass_kg()).abs() / e.mass_kg();
        assert!(rel < 1e-12, "relative error {rel}");
    }

    #[test]
    fn solid_shear_coefficient_is_cowper() {
        let e = steel(0.1, 0.01);
        assert!((e.shear_coefficient() - 6.0 * 1.3 / (7.0 + 1.8)).abs() < 1e-12);
    }
}
