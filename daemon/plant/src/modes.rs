//! Eigen-analysis of a state-space model: every eigenvalue as a mode with its frequency,
//! damping, whirl direction and whether it is a rigid-body motion.
//!
//! Eigenvalues come from the real Schur form; each mode's eigenvector from one shifted inverse
//! iteration, from which the whirl direction is read at the rotor's points.

use nalgebra::{Complex, DMatrix, DVector, Schur};
use serde::Serialize;

use crate::balance::balance;
use crate::lti::Lti;

/// Whirl direction of a mode relative to the spin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Whirl {
    Forward,
    Backward,
    /// A real root, a planar mode, or any mode at standstill (no spin, no direction).
    None,
}

/// One eigenvalue `λ` of the system, as a mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Mode {
    /// `|Im λ| / 2π`: the frequency at which the mode rings.
    pub frequency_hz: f64,
    /// `|λ| / 2π`.
    pub natural_frequency_hz: f64,
    /// `−Re λ / |λ|` (0 for `λ = 0`).
    pub damping_ratio: f64,
    /// `Re λ`: positive means the mode grows (unstable).
    pub growth_rate_per_s: f64,
    pub whirl: Whirl,
    /// The mode shape is at least 99 % (by kinetic energy) a rigid-body motion of the rotor.
    pub rigid: bool,
}

/// Why modes could not be computed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModesError {
    #[error("the eigenvalue iteration did not converge")]
    NoConvergence,
}

/// Share of kinetic energy in the rigid-body subspace above which a mode counts as rigid.
const RIGID_SHARE: f64 = 0.99;
/// `|r|` below which a mode counts as planar, `r ∈ [−1, 1]` being the whirl ratio.
const PLANAR_WHIRL_RATIO: f64 = 1e-3;

/// All modes of `lti` at `speed_rad_per_s`, sorted by frequency then natural frequency; one
/// entry per complex-conjugate pair, every real root listed (unstable ones included).
pub fn modes(lti: &Lti, speed_rad_per_s: f64) -> Result<Vec<Mode>, ModesError> {
    modes_with_planar_threshold(lti, speed_rad_per_s, PLANAR_WHIRL_RATIO)
}

/// [`modes`] with the whirl ratio `|r|` below which a mode counts as planar: 0 classifies every
/// oscillating mode at speed as forward or backward by the sign of `r` alone, which a Campbell
/// diagram needs at low speed, where anisotropic supports make the modes nearly planar.
pub fn modes_with_planar_threshold(
    lti: &Lti,
    speed_rad_per_s: f64,
    planar_threshold: f64,
) -> Result<Vec<Mode>, ModesError> {
    let unbalanced = lti.a(speed_rad_per_s);
    let scale = unbalanced.abs().max().max(1.0);
    let (a, d) = balance(&unbalanced);
    let schur = Schur::try_new(a.clone(), f64::EPSILON, 10_000).ok_or(ModesError::NoConvergence)?;
    let unbalance =
        |v: Option<DVector<Complex<f64>>>| v.map(|v| DVector::from_fn(v.len(), |i, _| v[i] * d[i]));
    let eigenvalues = schur.complex_eigenvalues();
    // A rigid-body mode is a double root at 0 (a Jordan block), which rounding splits into a
    // pair of size up to ~√(ε‖A‖), real or imaginary. Such roots are snapped to 0 and reported
    // once per pair, so a free-free rotor shows one zero mode per rigid-body mode.
    let zero_tolerance = 100.0 * (f64::EPSILON * scale).sqrt();
    let zero_roots = eigenvalues
        .iter()
        .filter(|l| l.norm() < zero_tolerance)
        .count();
    let mut out = Vec::new();
    for _ in 0..zero_roots.div_ceil(2) {
        let vector = unbalance(eigenvector(&a, Complex::new(0.0, 0.0)));
        out.push(describe(
            lti,
            Complex::new(0.0, 0.0),
            vector.as_ref(),
            speed_rad_per_s,
            planar_threshold,
        ));
    }
    for &lambda in eigenvalues.iter() {
        if lambda.im < 0.0 || lambda.norm() < zero_tolerance {
            continue;
        }
        let vector = unbalance(eigenvector(&a, lambda));
        out.push(describe(
            lti,
            lambda,
            vector.as_ref(),
            speed_rad_per_s,
            planar_threshold,
        ));
    }
    out.sort_by(|p, q| {
        p.frequency_hz
            .total_cmp(&q.frequency_hz)
            .then(p.natural_frequency_hz.total_cmp(&q.natural_frequency_hz))
            .then(p.growth_rate_per_s.total_cmp(&q.growth_rate_per_s))
    });
    Ok(out)
}

fn describe(
    lti: &Lti,
    lambda: Complex<f64>,
    vector: Option<&DVector<Complex<f64>>>,
    speed: f64,
    planar: f64,
) -> Mode {
    let tau = std::f64::consts::TAU;
    let magnitude = lambda.norm();
    let (mut whirl, mut rigid) = (Whirl::None, false);
    if let Some(v) = vector {
        let mech = &lti.mechanical;
        let m = mech.dof_count();
        let q = v.rows(0, m).into_owned();
        if lambda.im > 0.0 && speed != 0.0 {
            whirl = whirl_of(mech, &q, planar);
        }
        rigid = rigid_share(mech, &q) >= RIGID_SHARE;
    }
    Mode {
        frequency_hz: lambda.im.abs() / tau,
        natural_frequency_hz: magnitude / tau,
        damping_ratio: if magnitude > 0.0 {
            -lambda.re / magnitude
        } else {
            0.0
        },
        growth_rate_per_s: lambda.re,
        whirl,
        rigid,
    }
}

/// Whirl from the translations `X_j`, `Y_j` of every point: with `x = Re(X e^{iωt})`, a forward
/// (x → y, with the spin) circular orbit has `Y = −iX`, so `r = 2 Σ Im(X̄ Y) / Σ(|X|² + |Y|²)`
/// is −1 for forward, +1 for backward and 0 for a planar mode.
fn whirl_of(
    mech: &crate::mechanical::MechanicalModel,
    q: &DVector<Complex<f64>>,
    planar: f64,
) -> Whirl {
    let t = mech.translation.map(|v| Complex::new(v, 0.0));
    let u = t * q;
    let p = mech.points.len();
    let (mut cross, mut norm) = (0.0, 0.0);
    for j in 0..p {
        let (x, y) = (u[j], u[p + j]);
        cross += (x.conj() * y).im;
        norm += x.norm_sqr() + y.norm_sqr();
    }
    if norm == 0.0 {
        return Whirl::None;
    }
    let r = 2.0 * cross / norm;
    if r < -planar {
        Whirl::Forward
    } else if r > planar {
        Whirl::Backward
    } else {
        Whirl::None
    }
}

/// Kinetic-energy share of `q` in the rigid-body subspace `R` (M-orthonormal):
/// `‖Rᵀ M q‖² / (qᴴ M q)`.
fn rigid_share(mech: &crate::mechanical::MechanicalModel, q: &DVector<Complex<f64>>) -> f64 {
    if mech.rigid_modes.ncols() == 0 {
        return 0.0;
    }
    let mass = mech.mass.map(|v| Complex::new(v, 0.0));
    let mq = &mass * q;
    let total = q.dotc(&mq).re;
    if total <= 0.0 {
        return 0.0;
    }
    let r = mech.rigid_modes.map(|v| Complex::new(v, 0.0));
    let proj = r.transpose() * mq;
    proj.norm_squared() / total
}

/// One shifted inverse iteration `(A − μI) v = v₀` with `μ` a hair off `λ` (relative 1e-9):
/// it converges to `λ`'s eigenvector in one or two solves because `μ` is so close.
fn eigenvector(a: &DMatrix<f64>, lambda: Complex<f64>) -> Option<DVector<Complex<f64>>> {
    let n = a.nrows();
    let shift = lambda + Complex::new(1.0, 1.0) * (1e-9 * lambda.norm().max(1.0));
    let m = a.map(|v| Complex::new(v, 0.0)) - DMatrix::<Complex<f64>>::identity(n, n) * shift;
    let lu = m.lu();
    let mut v = DVector::from_fn(n, |i, _| {
        Complex::new(1.0 + (i as f64 * 0.618).fract(), 0.0)
    });
    for _ in 0..2 {
        let w = lu.solve(&v)?;
        let norm = w.norm();
        if !norm.is_finite() || norm == 0.0 {
            return None;
        }
        v = w / Complex::new(norm, 0.0);
    }
    Some(v)
}
