//! The firmware core of rotorhil's reference AMB controller: the continuous controller of the
//! thesis (Table VII), `G = G_N · G_L · (K_P + K_D s + K_I/s)`, discretised at a fixed sample
//! period (default 50 µs, 20 kHz). `no_std`, no heap, every type `Copy`, and deterministic:
//! the same inputs give the same output bits. It is meant to be stepped from the daemon's
//! real-time loop and, later, wrapped for a C firmware.
//!
//! ```
//! use rotorhil_controller::{AxisDesign, Controller, OutputLimits, DEFAULT_SAMPLE_PERIOD_S};
//!
//! // Controller B, in SI: Table VII's gains × total gain 1e-4 × 1e6 µm/m.
//! let x = AxisDesign {
//!     kp_a_per_m: 8800.0,
//!     kd_a_s_per_m: 20.0,
//!     ki_a_per_m_s: 0.0,
//!     lowpass_hz: 1500.0,
//!     lowpass_damping_ratio: 0.707,
//!     notch_hz: 514.0,
//!     notch_damping_ratio: 0.2,
//! };
//! let y = AxisDesign { ki_a_per_m_s: 1000.0, ..x };
//! let mut c = Controller::new(&x, &y, DEFAULT_SAMPLE_PERIOD_S, OutputLimits::symmetric(2.0))
//!     .expect("valid design");
//! let (ix, iy) = c.step(10.0e-6, -5.0e-6); // sensor displacements (m) -> current commands (A)
//! assert!(ix < 0.0 && iy > 0.0); // negative feedback: the command is −G·x
//! ```
//!
//! # Signal flow of one axis
//!
//! Per sample, from the sensor displacement `x` (m):
//!
//! - `z₁ = G_L x`, the low-passed displacement, and `ż₁ = (s·G_L) x`, its rate, from two
//!   sections in parallel on `x`. The D term is `K_D ż₁`, a band-limited derivative: there is
//!   no raw differentiator anywhere, as in the continuous state space of
//!   `rotorhil-plant`'s `controller_spec.rs` (states `z₁`, `z₂ = ż₁`).
//! - `I = K_I ∫z₁ dt` by the trapezoid rule (the continuous model integrates `z₁` too).
//! - `v = K_P z₁ + K_D ż₁ + I`, then the notch `y = G_N v`.
//! - The command is `−y` (A), clamped to the [`OutputLimits`].
//!
//! Each section is a biquad in Direct Form II Transposed, in `f64`: two state values per
//! section, and the states stay of the order of the signals (Direct Form I/II's internal node
//! grows like `1/(1 − pole)`). A step costs about 35 floating-point operations per axis.
//!
//! # Discretisation, and why not plain pre-warped Tustin
//!
//! The obvious method — each second-order section by Tustin with pre-warping at its own
//! frequency, the PD term discretised together with the low-pass — misses a 1 % / 2°
//! tolerance on `G(jω)` over 1–2000 Hz at 20 kHz. For controller B its worst magnitude error
//! is 1.66 % (at 273 Hz, phase 1.26° at 2 kHz; test
//! `prewarped_tustin_would_miss_the_1_percent_tolerance`). The cause is the bilinear map
//! itself: the discrete response at ω is the continuous one at `c·tan(ωT/2)`, so frequencies
//! are off by a factor that varies by 3.4 % across 0–2 kHz, and a single pre-warp point can
//! only choose where the error sits. Pre-warped at 1.5 kHz, the derivative gain below the
//! corner comes out `(ω_lT/2)/tan(ω_lT/2) = 0.981` of `K_D`. Pre-warping each break frequency
//! on its own instead moves the same error to the corner (+1.9 % at 1.5 kHz). The derivative
//! dominates `G` from 70 Hz (`K_P/K_D`) upward, so the error shows in the whole mid band.
//!
//! So each section is placed, in closed form, to be exact at DC and at its characteristic
//! frequency, plus one more condition chosen for that section:
//!
//! - **Low-pass `G_L`**: poles *matched*, `z = e^{pT}`, so the discrete transient is the
//!   continuous one and is stable for every ζ > 0. The three numerator coefficients solve a
//!   3×3 system: DC gain 1, and `G_L(e^{jω_lT}) = G_L(jω_l) = −j/(2ζ)` in magnitude and phase.
//!   The corner lands exactly at 1500 Hz, at −90°. Error over 1–2 kHz: 0.027 %, 0.036°.
//! - **Rate `s·G_L`** (the D term's section): the Tustin form `g(1 − z⁻²)/(1 + a₁z⁻¹ + a₂z⁻²)`,
//!   with its three numbers fixed by the response at the corner (`ω_l/(2ζ)`, zero phase) and
//!   by the *derivative gain at low frequency* being exactly `K_D`. In closed form:
//!   `q = ω_lT/(4ζ sin²(ω_lT/2))`, `a₂ = (q−1)/(q+1)`, `a₁ = −(1+a₂)cos ω_lT`,
//!   `g = (1 + a₁ + a₂)/(2T)`. Pre-warped Tustin is this same form with `q = 1/(ζ sin ω_lT)`,
//!   so only `q` differs. Error over 1–2 kHz: 0.50 %, 0.68°, against 1.86 %, 1.07° for
//!   pre-warped Tustin.
//! - **Notch `G_N`**: Tustin form with its zeros exactly at `e^{±jω_nT}`, so the null is exactly
//!   at 514 Hz. It has unity DC gain, and `q = 1/(ζ_n ω_nT)` makes the slope of the response
//!   through the null (the notch's width) the continuous one. Pre-warped Tustin's
//!   `q = 1/(ζ_n sin ω_nT)` widens it by `ω_nT/sin ω_nT` (0.44 % at 514 Hz). Error: 0.054 %,
//!   0.19°.
//! - **Integral**: the trapezoid rule on `z₁`, `K_I (T/2)(1 + z⁻¹)/(1 − z⁻¹)`. Its error
//!   (`θ/tan θ`, `θ = ωT/2`) is largest where `K_I/ω` is negligible beside `K_P`.
//!
//! The per-section errors are checked by test `each_section_is_as_accurate_as_the_docs_state`.
//! For every `0 < ωT < π` and ζ > 0, all three sections are stable by construction. The
//! matched poles lie inside the unit circle, and the Tustin-form denominator with `q > 0` has
//! `|a₂| < 1` and `|a₁| = (1+a₂)|cos ω₀T| < 1 + a₂` (test
//! `every_section_is_stable_for_every_accepted_design`, from 1 Hz to Nyquist and ζ from 0.001
//! to 100). Accuracy degrades as a corner approaches Nyquist, as it does for any discrete
//! section.
//!
//! **Measured for controller B at 20 kHz** (both axes; test
//! `discrete_response_matches_the_continuous_design_within_1_percent_and_2_degrees`, 1–2000 Hz
//! every 1 Hz plus every 0.01 Hz through the notch): `|G_d|/|G| − 1` is at most 0.42 % and the
//! phase error at most 0.88°, both worst at 2000 Hz. The notch null is exact: numerically
//! −273 dB relative to `|G_L·PID|` at 514 Hz, and −279 dB measured by driving `step` with a
//! 514 Hz sine.
//!
//! # Anti-windup
//!
//! Conditional integration. When the command would lie beyond a limit and this sample's
//! integral increment pushes it further that way, the increment is dropped. The integrator
//! therefore holds still while the output is saturated in the direction of the error, and the
//! command leaves the limit as soon as the error reverses. A naive integrator wound up over a
//! long saturation holds it there for seconds (test
//! `anti_windup_lets_the_output_leave_saturation_within_a_few_samples`).
//!
//! # Bad samples
//!
//! A NaN or infinite input — or a finite one so large that a state would overflow — is
//! rejected. [`AxisController::step`] returns the previous command, leaves every state
//! untouched and counts the sample in [`AxisController::rejected_inputs`]. A NaN that enters
//! a recursive filter never leaves it, so one bad ADC sample would otherwise disable the
//! controller until reset.
//!
//! # Determinism
//!
//! `step` uses only IEEE-754 `+ − × ÷` and comparisons, and Rust never contracts them into
//! fused multiply-adds, so the same inputs give the same bits, run to run and build to build.
//! Its only branches are the finiteness check, the anti-windup test and the clamp, so a sample
//! costs about the same every time. The coefficients come from the `libm` crate (pure Rust),
//! not from the platform's maths library, so they are the same bits on every target with
//! binary64 arithmetic too. `step` never panics: the limits it clamps to were checked by
//! `new`.
#![no_std]

#[cfg(test)]
extern crate std;

mod axes;
pub mod builtin;
mod complex;
mod controller;
mod design;
mod linear;
mod sections;
#[cfg(test)]
mod tests;

pub use axes::{AxesController, AxesError};
pub use builtin::{TableController, TableSection};
pub use complex::Complex;
pub use controller::{AxisController, AxisState, Controller};
pub use design::{
    Axis, AxisDesign, DesignError, DesignField, OutputLimits, DAMPING_RATIO_RANGE,
    MAX_KD_A_S_PER_M, MAX_KI_A_PER_M_S, MAX_KP_A_PER_M, MIN_FILTER_HZ,
};
pub use linear::{LinearModel, LINEAR_STATES};

/// The default sample period, 50 µs (20 kHz).
pub const DEFAULT_SAMPLE_PERIOD_S: f64 = 50.0e-6;
