//! Eigen-analysis of a state-space model: every eigenvalue as a mode with its frequency,
//! damping, whirl direction and whether it is a rigid-body motion.
//!
//! Eigenvalues and eigenvectors come from one balanced real Schur decomposition
//! ([`crate::eigen`]); the whirl direction and the rigid-body share are read from each mode's
//! eigenvector at the rotor's points.

use nalgebra::{Complex, DVector};
use serde::Serialize;

use crate::eigen::{eigen, EigenError};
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
    #[error("the state matrix has a non-finite entry")]
    NotFinite,
}

impl From<EigenError> for ModesError {
    fn from(e: EigenError) -> Self {
        match e {
            EigenError::NoConvergence => ModesError::NoConvergence,
            EigenError::NotFinite => ModesError::NotFinite,
        }
    }
}

/// Share of kinetic energy in the rigid-body subspace above which a mode counts as rigid.
const RIGID_SHARE: f64 = 0.99;
/// A root within this many first-order error bounds (`κ ε ‖A‖`) of 0 is snapped to 0.
const ZERO_SNAP: f64 = 100.0;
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
    modes_kept(lti, speed_rad_per_s, planar_threshold, |_| true)
}

/// [`modes_with_planar_threshold`] of only the roots `keep` accepts (given each root `λ` as
/// reported: rounding-level roots snapped to 0, a rounding-level real part to 0). The same
/// modes as the unfiltered call with the others left out, but a left-out root costs no
/// eigenvector classification: a full-order Campbell diagram keeps a few dozen of its
/// hundreds of roots.
pub fn modes_kept(
    lti: &Lti,
    speed_rad_per_s: f64,
    planar_threshold: f64,
    keep: impl Fn(Complex<f64>) -> bool,
) -> Result<Vec<Mode>, ModesError> {
    let a = lti.a(speed_rad_per_s);
    let decomposition = eigen(&a)?;
    let eigenvalues = &decomposition.values;
    let classify = Classifier::new(&lti.mechanical);
    let vector = |k: usize| decomposition.vectors.column(k).into_owned();
    // A rigid-body mode is a double root at 0 (a Jordan block), which rounding splits into a
    // pair, real or imaginary, of size ~√(ε‖A‖). Such roots are snapped to 0 and reported once
    // per pair, so a free-free rotor shows one zero mode per rigid-body mode. Which roots those
    // are is decided by each root's own first-order error bound, not by one absolute size: a
    // root within `ZERO_SNAP × κ × ε‖A‖` of 0 cannot be told from 0 by this decomposition
    // (a split Jordan block has κ ~ 1/√ε, so its bound is its own size), while a genuine slow
    // root, such as the free-free rotor's 1 Hz tilt nutation at speed, is well conditioned and
    // kept however slow it is.
    let is_zero = |k: usize| {
        eigenvalues[k].norm()
            <= ZERO_SNAP * decomposition.condition[k] * decomposition.backward_error
    };
    let zero_roots: Vec<usize> = (0..eigenvalues.len()).filter(|&k| is_zero(k)).collect();
    let mut out = Vec::new();
    let zero = Complex::new(0.0, 0.0);
    for pair in zero_roots.chunks(2).filter(|_| keep(zero)) {
        out.push(classify.describe(
            Complex::new(0.0, 0.0),
            &vector(pair[0]),
            speed_rad_per_s,
            planar_threshold,
        ));
    }
    for (k, &lambda) in eigenvalues.iter().enumerate() {
        if lambda.im < 0.0 || is_zero(k) {
            continue;
        }
        // Likewise a real part within the root's error bound is 0, not a growth: the undamped
        // tilt nutation of a free-free rotor must not come out "unstable" by rounding.
        let bound = ZERO_SNAP * decomposition.condition[k] * decomposition.backward_error;
        let lambda = if lambda.re.abs() <= bound {
            Complex::new(0.0, lambda.im)
        } else {
            lambda
        };
        if !keep(lambda) {
            continue;
        }
        out.push(classify.describe(lambda, &vector(k), speed_rad_per_s, planar_threshold));
    }
    out.sort_by(|p, q| {
        p.frequency_hz
            .total_cmp(&q.frequency_hz)
            .then(p.natural_frequency_hz.total_cmp(&q.natural_frequency_hz))
            .then(p.growth_rate_per_s.total_cmp(&q.growth_rate_per_s))
    });
    Ok(out)
}

/// Reads a mode's whirl and rigid-body share from its eigenvector, with the model's real
/// matrices split once rather than converted to complex per mode.
struct Classifier<'a> {
    mech: &'a crate::mechanical::MechanicalModel,
}

impl<'a> Classifier<'a> {
    fn new(mech: &'a crate::mechanical::MechanicalModel) -> Self {
        Classifier { mech }
    }

    fn describe(
        &self,
        lambda: Complex<f64>,
        vector: &DVector<Complex<f64>>,
        speed: f64,
        planar: f64,
    ) -> Mode {
        let tau = std::f64::consts::TAU;
        let magnitude = lambda.norm();
        let m = self.mech.dof_count();
        let q_re = DVector::from_fn(m, |i, _| vector[i].re);
        let q_im = DVector::from_fn(m, |i, _| vector[i].im);
        let whirl = if lambda.im > 0.0 && speed != 0.0 {
            self.whirl_of(&q_re, &q_im, planar)
        } else {
            Whirl::None
        };
        let rigid = self.rigid_share(&q_re, &q_im) >= RIGID_SHARE;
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

    /// Whirl from the translations `X_j`, `Y_j` of every point: with `x = Re(X e^{iωt})`, a
    /// forward (x → y, with the spin) circular orbit has `Y = −iX`, so
    /// `r = 2 Σ Im(X̄ Y) / Σ(|X|² + |Y|²)` is −1 for forward, +1 for backward and 0 for a
    /// planar mode.
    fn whirl_of(&self, q_re: &DVector<f64>, q_im: &DVector<f64>, planar: f64) -> Whirl {
        let t = &self.mech.translation;
        let (u_re, u_im) = (t * q_re, t * q_im);
        let p = self.mech.points.len();
        let (mut cross, mut norm) = (0.0, 0.0);
        for j in 0..p {
            let x = Complex::new(u_re[j], u_im[j]);
            let y = Complex::new(u_re[p + j], u_im[p + j]);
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
    fn rigid_share(&self, q_re: &DVector<f64>, q_im: &DVector<f64>) -> f64 {
        let r = &self.mech.rigid_modes;
        if r.ncols() == 0 {
            return 0.0;
        }
        let mass = &self.mech.mass;
        let (mq_re, mq_im) = (mass * q_re, mass * q_im);
        let total = q_re.dot(&mq_re) + q_im.dot(&mq_im);
        if total <= 0.0 {
            return 0.0;
        }
        let (p_re, p_im) = (r.tr_mul(&mq_re), r.tr_mul(&mq_im));
        (p_re.norm_squared() + p_im.norm_squared()) / total
    }
}
