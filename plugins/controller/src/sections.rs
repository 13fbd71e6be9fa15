//! The three second-order sections and their coefficient design (see the crate docs for the
//! method and why it is not plain pre-warped Tustin).
//!
//! Every section is `H(z) = (b₀ + b₁z⁻¹ + b₂z⁻²) / (1 + a₁z⁻¹ + a₂z⁻²)`, run in Direct Form II
//! Transposed: two state values, no delay line, and the state stays of the order of the
//! signal (unlike Direct Form I/II, whose internal node can be much larger with poles near
//! z = 1).

use crate::complex::Complex;

/// A biquad in Direct Form II Transposed.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Biquad {
    /// `b₀, b₁, b₂`.
    pub b: [f64; 3],
    /// `a₁, a₂` (`a₀ = 1`).
    pub a: [f64; 2],
    /// The two state values `s₁, s₂`.
    pub s: [f64; 2],
}

impl Biquad {
    fn new(b: [f64; 3], a: [f64; 2]) -> Self {
        Biquad { b, a, s: [0.0; 2] }
    }

    /// `y = b₀x + s₁`: the output for input `x`, before the state moves on.
    #[inline]
    pub fn output(&self, x: f64) -> f64 {
        self.b[0] * x + self.s[0]
    }

    /// The state after input `x` produced output `y`:
    /// `s₁ ← b₁x − a₁y + s₂`, `s₂ ← b₂x − a₂y`.
    #[inline]
    pub fn next_state(&self, x: f64, y: f64) -> [f64; 2] {
        [
            self.b[1] * x - self.a[0] * y + self.s[1],
            self.b[2] * x - self.a[1] * y,
        ]
    }

    /// `H(z)` at `z⁻¹ = zinv`.
    pub fn response(&self, zinv: Complex) -> Complex {
        let zinv2 = zinv * zinv;
        let num = Complex::real(self.b[0]) + zinv.scale(self.b[1]) + zinv2.scale(self.b[2]);
        let den = Complex::real(1.0) + zinv.scale(self.a[0]) + zinv2.scale(self.a[1]);
        num / den
    }

    /// Both poles strictly inside the unit circle (the stability triangle of `z² + a₁z + a₂`).
    pub fn is_stable(&self) -> bool {
        let [a1, a2] = self.a;
        libm::fabs(a2) < 1.0 && libm::fabs(a1) < 1.0 + a2
    }
}

/// The denominator `1 + a₁z⁻¹ + a₂z⁻²` that the Tustin form of a second-order section has
/// (pre-warped or not): `a₁ = −(1 + a₂) cos φ₀` with `φ₀ = ω₀T`, `a₂ = (q − 1)/(q + 1)`.
/// Multiplied by `e^{jφ}` it reads `(1 + a₂)(cos φ − cos φ₀) + j(1 − a₂) sin φ`: purely
/// imaginary at `φ₀` (so the band-pass is real and the notch's null sits there), and `q`
/// sets the width. For `q > 0` and `0 < φ₀ < π` it is always stable: `|a₂| < 1` and
/// `|a₁| = (1 + a₂)|cos φ₀| < 1 + a₂`.
fn tustin_form_denominator(phi0: f64, q: f64) -> [f64; 2] {
    let a2 = (q - 1.0) / (q + 1.0);
    [-(1.0 + a2) * libm::cos(phi0), a2]
}

/// The low-pass `G_L = ω²/(s² + 2ζωs + ω²)`.
///
/// Poles matched, `z = e^{pT}` (the discrete transient is the continuous one, and stable for
/// every ζ > 0); the three numerator coefficients solve DC gain = 1 and
/// `H(e^{jωT}) = G_L(jω) = −j/(2ζ)` at the corner — both exact, magnitude and phase.
pub(crate) fn lowpass(frequency_hz: f64, zeta: f64, t: f64) -> Biquad {
    let w = core::f64::consts::TAU * frequency_hz;
    let a = if zeta < 1.0 {
        let decay = libm::exp(-zeta * w * t);
        let wd = w * libm::sqrt(1.0 - zeta * zeta);
        [-2.0 * decay * libm::cos(wd * t), decay * decay]
    } else {
        // Real poles; the slow one written without the cancellation of −ζ + √(ζ² − 1).
        let r = libm::sqrt(zeta * zeta - 1.0);
        let slow = libm::exp(-w / (zeta + r) * t);
        let fast = libm::exp(-w * (zeta + r) * t);
        [-(slow + fast), libm::exp(-2.0 * zeta * w * t)]
    };
    let phi = w * t;
    let (s1, c1) = libm::sincos(phi);
    let (s2, c2) = libm::sincos(2.0 * phi);
    // D = A(1), so the realised DC gain is Σb / (1 + a₁ + a₂) = 1 with the stored a's.
    let dc = 1.0 + a[0] + a[1];
    // A(e^{jφ}) = Ar + j·Ai; the target numerator value is G_L(jω)·A = (Ai − j·Ar)/(2ζ).
    let ar = 1.0 + a[0] * c1 + a[1] * c2;
    let ai = -a[0] * s1 - a[1] * s2;
    let re = ai / (2.0 * zeta);
    let im = -ar / (2.0 * zeta);
    // b₀ + b₁ + b₂ = D;  b₀ + b₁cos φ + b₂cos 2φ = re;  −b₁ sin φ − b₂ sin 2φ = im.
    // Eliminating b₀: b₁(1 − cos φ) + b₂(1 − cos 2φ) = D − re,  b₁ sin φ + b₂ sin 2φ = −im.
    let half = libm::sin(0.5 * phi);
    let k1 = 2.0 * half * half; // 1 − cos φ without cancellation
    let k2 = 2.0 * s1 * s1; // 1 − cos 2φ
    let det = -4.0 * s1 * half * half; // k1·sin 2φ − k2·sin φ, never 0 for 0 < φ < π
    let r1 = dc - re;
    let r2 = -im;
    let b1 = (r1 * s2 - r2 * k2) / det;
    let b2 = (k1 * r2 - s1 * r1) / det;
    Biquad::new([dc - b1 - b2, b1, b2], a)
}

/// The filtered derivative `s·G_L = ω² s/(s² + 2ζωs + ω²)` (1/s units: multiply by `K_D`).
///
/// Tustin form `g (1 − z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²)` (zeros at DC and Nyquist), with its three
/// numbers from: the response at the corner exact (`ω/(2ζ)`, zero phase, which fixes
/// `a₁ = −(1 + a₂)cos ωT`), and the derivative gain exact at low frequency
/// (`H ≈ jω`, which fixes `g = A(1)/(2T)`); together `q = ωT / (4ζ sin²(ωT/2))`.
/// Pre-warped Tustin is the same form with `q = 1/(ζ sin ωT)`: exact at the corner, but its
/// low-frequency derivative gain is `(ωT/2)/tan(ωT/2)` (−1.9 % at 1.5 kHz, 20 kHz).
pub(crate) fn lowpass_rate(frequency_hz: f64, zeta: f64, t: f64) -> Biquad {
    let phi = core::f64::consts::TAU * frequency_hz * t;
    let half = libm::sin(0.5 * phi);
    let q = phi / (4.0 * zeta * half * half);
    let a = tustin_form_denominator(phi, q);
    let g = (1.0 + a[0] + a[1]) / (2.0 * t);
    Biquad::new([g, 0.0, -g], a)
}

/// The notch `G_N = (s² + ω²)/(s² + 2ζωs + ω²)`.
///
/// Tustin form: zeros exactly at `e^{±jωT}` (the null is exactly at the notch frequency),
/// unity DC gain, and `q = 1/(ζωT)` so that the slope of the response through the null — the
/// notch's width — is the continuous one. Pre-warped Tustin has `q = 1/(ζ sin ωT)`, a notch
/// `ωT/sin ωT` too wide (+0.44 % at 514 Hz, 20 kHz).
pub(crate) fn notch(frequency_hz: f64, zeta: f64, t: f64) -> Biquad {
    let phi = core::f64::consts::TAU * frequency_hz * t;
    let a = tustin_form_denominator(phi, 1.0 / (zeta * phi));
    let half = libm::sin(0.5 * phi);
    // Numerator b₀(1 − 2cos φ z⁻¹ + z⁻²) sums to b₀·4 sin²(φ/2); DC gain 1 with the stored a's.
    let b0 = (1.0 + a[0] + a[1]) / (4.0 * half * half);
    Biquad::new([b0, -2.0 * libm::cos(phi) * b0, b0], a)
}
