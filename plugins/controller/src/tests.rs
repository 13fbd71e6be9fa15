//! The crate's tests: accuracy of the discretisation against the continuous design, the time
//! behaviour (DC gain, integral, anti-windup), determinism, rejected inputs and design errors.

use std::println;
use std::string::ToString;
use std::vec::Vec;

use core::f64::consts::TAU;

use crate::{
    Axis, AxisController, AxisDesign, Complex, Controller, DesignError, DesignField, OutputLimits,
    DEFAULT_SAMPLE_PERIOD_S,
};

const T: f64 = DEFAULT_SAMPLE_PERIOD_S;

/// Controller B of Table VII, x axis: 88e-4 A/µm = 8800 A/m, 0.2e-4 A·s/µm = 20 A·s/m, no I.
fn b_x() -> AxisDesign {
    AxisDesign {
        kp_a_per_m: 8800.0,
        kd_a_s_per_m: 20.0,
        ki_a_per_m_s: 0.0,
        lowpass_hz: 1500.0,
        lowpass_damping_ratio: 0.707,
        notch_hz: 514.0,
        notch_damping_ratio: 0.2,
    }
}

/// Controller B, y axis: the same with K_I = 10e-4 A/(µm·s) = 1000 A/(m·s) for the weight.
fn b_y() -> AxisDesign {
    AxisDesign {
        ki_a_per_m_s: 1000.0,
        ..b_x()
    }
}

fn controller(design: &AxisDesign, limits: OutputLimits) -> AxisController {
    AxisController::new(design, T, limits).expect("valid design")
}

/// `G_L(jω)·PID(jω)`: the continuous gain without the notch, the reference for notch depth.
fn continuous_without_notch(d: &AxisDesign, f_hz: f64) -> Complex {
    let s = Complex::new(0.0, TAU * f_hz);
    let wl = TAU * d.lowpass_hz;
    let lowpass = Complex::real(wl * wl)
        / (s * s + s.scale(2.0 * d.lowpass_damping_ratio * wl) + Complex::real(wl * wl));
    let pid =
        Complex::real(d.kp_a_per_m) + s.scale(d.kd_a_s_per_m) + Complex::real(d.ki_a_per_m_s) / s;
    lowpass * pid
}

/// Pre-warped Tustin of the same design (low-pass and PD together at ω_l, notch at ω_n,
/// trapezoid integral), evaluated analytically: the method the crate docs reject.
fn prewarped_tustin(d: &AxisDesign, f_hz: f64) -> Complex {
    let zinv = Complex::unit(-TAU * f_hz * T);
    let one = Complex::real(1.0);
    let bilinear = |w0: f64| ((one - zinv) / (one + zinv)).scale(w0 / libm::tan(0.5 * w0 * T));
    let wl = TAU * d.lowpass_hz;
    let wn = TAU * d.notch_hz;
    let sl = bilinear(wl);
    let sn = bilinear(wn);
    let lowpass = Complex::real(wl * wl)
        / (sl * sl + sl.scale(2.0 * d.lowpass_damping_ratio * wl) + Complex::real(wl * wl));
    let notch = (sn * sn + Complex::real(wn * wn))
        / (sn * sn + sn.scale(2.0 * d.notch_damping_ratio * wn) + Complex::real(wn * wn));
    let integral = ((one + zinv) / (one - zinv)).scale(d.ki_a_per_m_s * 0.5 * T);
    notch * lowpass * (Complex::real(d.kp_a_per_m) + sl.scale(d.kd_a_s_per_m) + integral)
}

/// 1–2000 Hz every 1 Hz, plus every 0.01 Hz through the notch, without the exact null (where
/// the continuous G is 0 and a ratio means nothing; the null is tested on its own).
fn sweep(notch_hz: f64) -> Vec<f64> {
    let mut f: Vec<f64> = (1..=2000).map(f64::from).collect();
    f.extend((0..=2800).map(|i| 500.0 + 0.01 * f64::from(i)));
    f.retain(|&f| f != notch_hz);
    f
}

#[derive(Debug)]
struct Accuracy {
    max_magnitude_error: f64,
    at_magnitude_hz: f64,
    max_phase_error_deg: f64,
    at_phase_hz: f64,
}

fn accuracy(d: &AxisDesign, discrete: impl Fn(f64) -> Complex) -> Accuracy {
    let mut acc = Accuracy {
        max_magnitude_error: 0.0,
        at_magnitude_hz: 0.0,
        max_phase_error_deg: 0.0,
        at_phase_hz: 0.0,
    };
    for f in sweep(d.notch_hz) {
        let ratio = discrete(f) / d.frequency_response(f);
        let mag = (ratio.norm() - 1.0).abs();
        let phase = ratio.arg().abs().to_degrees();
        if mag > acc.max_magnitude_error {
            acc.max_magnitude_error = mag;
            acc.at_magnitude_hz = f;
        }
        if phase > acc.max_phase_error_deg {
            acc.max_phase_error_deg = phase;
            acc.at_phase_hz = f;
        }
    }
    acc
}

#[test]
fn discrete_response_matches_the_continuous_design_within_1_percent_and_2_degrees() {
    for (name, d) in [("x", b_x()), ("y", b_y())] {
        let c = controller(&d, OutputLimits::UNLIMITED);
        let acc = accuracy(&d, |f| c.frequency_response(f));
        println!("controller B {name}: {acc:?}");
        assert!(acc.max_magnitude_error < 0.01, "{name}: {acc:?}");
        assert!(acc.max_phase_error_deg < 2.0, "{name}: {acc:?}");
    }
}

#[test]
fn prewarped_tustin_would_miss_the_1_percent_tolerance() {
    // Why the crate does not use plain pre-warped Tustin for the PD/low-pass section (docs).
    let d = b_x();
    let acc = accuracy(&d, |f| prewarped_tustin(&d, f));
    println!("pre-warped Tustin, controller B x: {acc:?}");
    assert!(acc.max_magnitude_error > 0.015, "{acc:?}");
}

/// Drives `c` with `amplitude·sin(2πf kT)`, lets it settle, and returns the measured `G`
/// (command `= −G·x`) by correlation over `n` samples (a whole number of periods).
fn measured_response(c: &mut AxisController, f_hz: f64, amplitude: f64) -> Complex {
    let settle = 20_000;
    let n = 20_000; // 1 s: a whole number of periods for every integer frequency
    let (mut s, mut co) = (0.0, 0.0);
    for k in 0..settle + n {
        let phase = TAU * f_hz * T * f64::from(k);
        let u = c.step(amplitude * libm::sin(phase));
        if k >= settle {
            s += u * libm::sin(phase);
            co += u * libm::cos(phase);
        }
    }
    let scale = 2.0 / (f64::from(n) * amplitude);
    Complex::new(-s * scale, -co * scale)
}

#[test]
fn simulated_sine_response_is_the_analytic_discrete_response() {
    // The step really implements the coefficients that the frequency-response tests check.
    for d in [b_x(), b_y()] {
        for f in [5.0, 30.0, 200.0, 600.0, 1500.0, 2000.0] {
            let mut c = controller(&d, OutputLimits::UNLIMITED);
            let got = measured_response(&mut c, f, 10.0e-6);
            let want = c.frequency_response(f);
            let err = (got - want).norm() / want.norm();
            assert!(err < 1e-6, "f = {f} Hz: {got:?} vs {want:?} ({err:e})");
        }
    }
}

#[test]
fn notch_is_a_null_exactly_at_514_hz() {
    for d in [b_x(), b_y()] {
        let reference = continuous_without_notch(&d, d.notch_hz).norm();
        let c = controller(&d, OutputLimits::UNLIMITED);
        let analytic_db = 20.0 * libm::log10(c.frequency_response(d.notch_hz).norm() / reference);
        let mut sim = controller(&d, OutputLimits::UNLIMITED);
        let simulated_db =
            20.0 * libm::log10(measured_response(&mut sim, d.notch_hz, 10.0e-6).norm() / reference);
        println!(
            "notch depth at 514 Hz: analytic {analytic_db:.1} dB, simulated {simulated_db:.1} dB"
        );
        assert!(analytic_db < -40.0, "{analytic_db}");
        assert!(simulated_db < -40.0, "{simulated_db}");
        // ...and only there: 1 % off the notch frequency it is already much shallower.
        let beside = c.frequency_response(1.01 * d.notch_hz).norm()
            / continuous_without_notch(&d, 1.01 * d.notch_hz).norm();
        assert!(20.0 * libm::log10(beside) > -30.0, "{beside}");
    }
}

#[test]
fn constant_input_without_integral_settles_to_minus_kp_x() {
    let d = b_x();
    let mut c = controller(&d, OutputLimits::UNLIMITED);
    let x = 1.0e-4;
    let mut u = 0.0;
    for _ in 0..5000 {
        u = c.step(x);
    }
    let want = -d.kp_a_per_m * x;
    assert!(
        ((u - want) / want).abs() < 1e-9,
        "{u} vs {want}: {:e}",
        (u - want) / want
    );
}

#[test]
fn integral_ramps_the_output_at_minus_ki_x() {
    let d = b_y();
    let mut c = controller(&d, OutputLimits::UNLIMITED);
    let x = 1.0e-5;
    for _ in 0..10_000 {
        c.step(x);
    }
    let u0 = c.output_a();
    let n = 10_000;
    for _ in 0..n {
        c.step(x);
    }
    let slope = (c.output_a() - u0) / (f64::from(n) * T);
    let want = -d.ki_a_per_m_s * x;
    assert!(((slope - want) / want).abs() < 1e-6, "{slope} vs {want}");
    // After settling the command is −K_P x − K_I x t: the ramp sits on the proportional part.
    assert!(c.output_a() < -d.kp_a_per_m * x);
}

/// Saturation test: the limit (A), the error while saturated (m), for how long (samples),
/// and the reversed error (m). A long saturation, so that a naive integrator winds up
/// `K_I·x·t = 1000 · 1e-5 · 10 = 0.1` A, more than the 0.068 A between the limit and the
/// final command; the reversal is a 10 ms ramp, because controller B's linear response to a
/// step rings (the notch, ζ = 0.2) between ±0.8 A per 12 µm for ~100 samples, which would
/// hold even a perfect controller at the limit on and off.
const LIMIT_A: f64 = 0.05;
const SATURATING_M: f64 = -1.0e-5; // the command wants −K_P·x = +0.088 A
const SATURATED_SAMPLES: usize = 200_000; // 10 s
const REVERSED_M: f64 = 2.0e-6; // unsaturated, the command settles at −K_P·x = −0.0176 A
const RAMP_SAMPLES: u32 = 200;

/// After 10 s saturated at `limit`, the error is ramped to the other side: the number of
/// samples, counted from the one where the error changes sign, until the command has left
/// the limit for good (within 2000 samples; 2001 means it has not). `sign` = +1 for the upper
/// limit, −1 for the lower; `clamp_outside` clamps an unlimited controller from outside
/// instead, so that it winds up.
fn samples_at_limit_after_reversal(
    c: &mut AxisController,
    sign: f64,
    clamp_outside: Option<f64>,
) -> u32 {
    let clamp = |u: f64| clamp_outside.map_or(u, |m| u.clamp(-m, m));
    let limit = clamp_outside.unwrap_or(LIMIT_A);
    let at_limit = |u: f64| sign * u >= limit;
    for _ in 0..SATURATED_SAMPLES {
        clamp(c.step(sign * SATURATING_M));
    }
    assert!(at_limit(clamp(c.output_a())));
    let window = 2000;
    let mut last_at_limit = 0;
    let mut since_reversal = 0;
    for k in 1..=RAMP_SAMPLES + window {
        let r = f64::from(k.min(RAMP_SAMPLES)) / f64::from(RAMP_SAMPLES);
        let x = SATURATING_M + (REVERSED_M - SATURATING_M) * r;
        let u = clamp(c.step(sign * x));
        if x >= 0.0 {
            since_reversal += 1;
            if at_limit(u) {
                last_at_limit = since_reversal;
            }
        }
    }
    if last_at_limit == since_reversal {
        window + 1
    } else {
        last_at_limit
    }
}

#[test]
fn anti_windup_lets_the_output_leave_saturation_within_a_few_samples() {
    for sign in [1.0, -1.0] {
        let mut c = controller(&b_y(), OutputLimits::symmetric(LIMIT_A));
        let with = samples_at_limit_after_reversal(&mut c, sign, None);
        let mut naive = controller(&b_y(), OutputLimits::UNLIMITED);
        let without = samples_at_limit_after_reversal(&mut naive, sign, Some(LIMIT_A));
        println!(
            "limit {sign:+}: samples at the limit after the error reversed: {with} with \
             anti-windup, {without} without"
        );
        assert!(with <= 5, "{with}");
        // Wound up by 0.1 A, the naive one unwinds at K_I·x = 0.002 A/s: ~16 s.
        assert!(without > 2000, "{without}");
    }
}

#[test]
fn the_integrator_holds_still_while_saturated() {
    for sign in [1.0, -1.0] {
        let mut c = controller(&b_y(), OutputLimits::symmetric(LIMIT_A));
        for _ in 0..SATURATED_SAMPLES {
            c.step(sign * SATURATING_M);
        }
        assert_eq!(c.output_a(), sign * LIMIT_A);
        // Only the few samples in which the start-up transient was inside the limits
        // integrated: a thousandth of the 0.1 A a naive integrator collects.
        println!("integral after 10 s saturated: {:e} A", c.integral_a());
        assert!(c.integral_a().abs() < 1e-4, "{}", c.integral_a());
    }
}

/// A deterministic, roughly uniform sequence in ±100 µm (a 64-bit LCG, Knuth's constants).
fn inputs(n: usize) -> Vec<f64> {
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    (0..n)
        .map(|_| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let unit = (state >> 11) as f64 / (1u64 << 53) as f64;
            (unit - 0.5) * 200.0e-6
        })
        .collect()
}

#[test]
fn same_inputs_give_bit_identical_outputs() {
    let xs = inputs(10_000);
    let ys: Vec<f64> = xs.iter().rev().copied().collect();
    let limits = OutputLimits::symmetric(2.0);
    let mut a = Controller::new(&b_x(), &b_y(), T, limits).expect("valid");
    let mut b = a;
    let run = |c: &mut Controller| -> Vec<(u64, u64)> {
        xs.iter()
            .zip(&ys)
            .map(|(&x, &y)| {
                let (ux, uy) = c.step(x, y);
                (ux.to_bits(), uy.to_bits())
            })
            .collect()
    };
    let first = run(&mut a);
    assert_eq!(first, run(&mut b));
    // The sequence exercises the clamp, so the anti-windup path is in the comparison too.
    assert!(first.iter().any(|&(ux, _)| f64::from_bits(ux).abs() == 2.0));
    a.reset();
    assert_eq!(first, run(&mut a), "reset gives the as-new controller back");
}

#[test]
fn non_finite_input_is_rejected_counted_and_the_output_held() {
    let xs = inputs(300);
    let mut c = controller(&b_y(), OutputLimits::symmetric(2.0));
    let mut reference = c;
    for &x in &xs[..100] {
        c.step(x);
        reference.step(x);
    }
    let held = c.output_a();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1.0e308] {
        assert_eq!(c.step(bad).to_bits(), held.to_bits(), "{bad}");
    }
    assert_eq!(c.rejected_inputs(), 4);
    assert_eq!(reference.rejected_inputs(), 0);
    // The state was left untouched: from here on it is the controller that never saw them.
    for &x in &xs[100..] {
        assert_eq!(c.step(x).to_bits(), reference.step(x).to_bits());
    }
    c.reset();
    assert_eq!(c.rejected_inputs(), 4, "the count is a lifetime diagnostic");
    let mut both = Controller::new(&b_x(), &b_y(), T, OutputLimits::UNLIMITED).expect("valid");
    both.step(f64::NAN, 1.0e-6);
    both.step(1.0e-6, f64::NAN);
    assert_eq!(both.rejected_inputs(), 2);
}

#[test]
fn every_section_is_stable_for_every_accepted_design() {
    // The "stable by construction" claim of the crate docs, over corner frequencies from the
    // lowest accepted (0.1 Hz) to just below Nyquist and the accepted damping ratios.
    let nyquist = 0.5 / T;
    for i in 0..=60 {
        let f = crate::design::MIN_FILTER_HZ
            * libm::pow(
                0.999 * nyquist / crate::design::MIN_FILTER_HZ,
                f64::from(i) / 60.0,
            );
        for j in 0..=25 {
            let zeta = libm::pow(10.0, -3.0 + 5.0 * f64::from(j) / 25.0);
            let d = AxisDesign {
                lowpass_hz: f,
                lowpass_damping_ratio: zeta,
                notch_hz: f,
                notch_damping_ratio: zeta,
                ..b_y()
            };
            let c = controller(&d, OutputLimits::UNLIMITED);
            assert!(c.sections_are_stable(), "f = {f} Hz, zeta = {zeta}");
            let response = c.frequency_response(0.3 * f);
            assert!(response.re.is_finite() && response.im.is_finite());
        }
    }
}

#[test]
fn each_section_is_exact_where_the_docs_say() {
    use crate::sections;
    let d = b_x();
    let at = |f_hz: f64| Complex::unit(-TAU * f_hz * T);
    let close = |a: Complex, b: Complex, tol: f64| (a - b).norm() <= tol * b.norm();
    let (fl, zl) = (d.lowpass_hz, d.lowpass_damping_ratio);
    let wl = TAU * fl;
    // Low-pass: DC gain 1 and G_L(jω_l) = −j/(2ζ), magnitude and phase.
    let lowpass = sections::lowpass(fl, zl, T);
    assert!(close(
        lowpass.response(Complex::real(1.0)),
        Complex::real(1.0),
        1e-14
    ));
    assert!(close(
        lowpass.response(at(fl)),
        Complex::new(0.0, -0.5 / zl),
        1e-13
    ));
    // Filtered derivative: ω_l/(2ζ) at the corner, and jω (the derivative gain) near DC.
    let rate = sections::lowpass_rate(fl, zl, T);
    assert!(close(
        rate.response(at(fl)),
        Complex::real(wl / (2.0 * zl)),
        1e-13
    ));
    // (Against s·G_L itself: at 0.01 Hz, s·G_L and jω still differ by 2ζω/ω_l ≈ 1e-5.)
    let f = 0.01;
    let s = Complex::new(0.0, TAU * f);
    let continuous_rate =
        s * Complex::real(wl * wl) / (s * s + s.scale(2.0 * zl * wl) + Complex::real(wl * wl));
    assert!(close(rate.response(at(f)), continuous_rate, 1e-7));
    // Notch: unity DC gain, a null at 514 Hz, and the continuous slope through the null.
    let (fn_, zn) = (d.notch_hz, d.notch_damping_ratio);
    let notch = sections::notch(fn_, zn, T);
    assert!(close(
        notch.response(Complex::real(1.0)),
        Complex::real(1.0),
        1e-13
    ));
    assert!(notch.response(at(fn_)).norm() < 1e-12);
    let wn = TAU * fn_;
    let continuous = |f: f64| {
        let s = Complex::new(0.0, TAU * f);
        (s * s + Complex::real(wn * wn)) / (s * s + s.scale(2.0 * zn * wn) + Complex::real(wn * wn))
    };
    let h = 1e-3;
    let slope_d = (notch.response(at(fn_ + h)) - notch.response(at(fn_ - h))).scale(0.5 / h);
    let slope_c = (continuous(fn_ + h) - continuous(fn_ - h)).scale(0.5 / h);
    assert!(close(slope_d, slope_c, 1e-6), "{slope_d:?} vs {slope_c:?}");
}

/// Worst `(|H_d/H − 1|, |arg H_d/H|°)` of one section over the accuracy sweep.
fn section_error(
    section: &crate::sections::Biquad,
    continuous: impl Fn(Complex) -> Complex,
    skip_hz: f64,
) -> (f64, f64) {
    sweep(skip_hz).into_iter().fold((0.0, 0.0), |(m, p), f| {
        let ratio =
            section.response(Complex::unit(-TAU * f * T)) / continuous(Complex::new(0.0, TAU * f));
        (
            f64::max(m, (ratio.norm() - 1.0).abs()),
            f64::max(p, ratio.arg().abs().to_degrees()),
        )
    })
}

#[test]
fn each_section_is_as_accurate_as_the_docs_state() {
    use crate::sections;
    let d = b_x();
    let (wl, zl) = (TAU * d.lowpass_hz, d.lowpass_damping_ratio);
    let (wn, zn) = (TAU * d.notch_hz, d.notch_damping_ratio);
    let lowpass = |s: Complex| {
        Complex::real(wl * wl) / (s * s + s.scale(2.0 * zl * wl) + Complex::real(wl * wl))
    };
    let notch = |s: Complex| {
        (s * s + Complex::real(wn * wn)) / (s * s + s.scale(2.0 * zn * wn) + Complex::real(wn * wn))
    };
    let lp = section_error(&sections::lowpass(d.lowpass_hz, zl, T), lowpass, d.notch_hz);
    let rate = section_error(
        &sections::lowpass_rate(d.lowpass_hz, zl, T),
        |s| s * lowpass(s),
        d.notch_hz,
    );
    let n = section_error(&sections::notch(d.notch_hz, zn, T), notch, d.notch_hz);
    println!("sections, 1-2000 Hz: low-pass {lp:?}, rate {rate:?}, notch {n:?}");
    assert!(lp.0 < 0.0003 && lp.1 < 0.04, "{lp:?}");
    assert!(rate.0 < 0.005 && rate.1 < 0.7, "{rate:?}");
    assert!(n.0 < 0.0006 && n.1 < 0.2, "{n:?}");
}

fn design_error(d: AxisDesign, t: f64, limits: OutputLimits) -> DesignError {
    AxisController::new(&d, t, limits).expect_err("invalid design")
}

/// Controller B's x axis with one field changed.
fn b_x_with(change: impl FnOnce(&mut AxisDesign)) -> AxisDesign {
    let mut d = b_x();
    change(&mut d);
    d
}

#[test]
fn each_design_error_names_the_field_and_value() {
    let ok = OutputLimits::symmetric(2.0);
    let nyquist = "below the Nyquist frequency 10000 Hz";
    let cases = [
        (
            b_x_with(|d| d.kp_a_per_m = -1.0),
            T,
            ok,
            "kp_a_per_m = -1: expected a finite gain >= 0",
        ),
        (
            b_x_with(|d| d.kd_a_s_per_m = f64::NAN),
            T,
            ok,
            "kd_a_s_per_m = NaN: expected",
        ),
        (
            b_x_with(|d| d.ki_a_per_m_s = f64::INFINITY),
            T,
            ok,
            "ki_a_per_m_s = inf: expected",
        ),
        (
            b_x_with(|d| d.lowpass_hz = 0.0),
            T,
            ok,
            "lowpass_hz = 0 Hz: expected",
        ),
        (b_x_with(|d| d.lowpass_hz = 10_000.0), T, ok, nyquist),
        (
            b_x_with(|d| d.notch_hz = -514.0),
            T,
            ok,
            "notch_hz = -514 Hz: expected",
        ),
        (
            b_x_with(|d| d.lowpass_hz = 400.0),
            1.0e-3,
            ok,
            "notch_hz = 514 Hz: expected",
        ),
        (
            b_x_with(|d| d.lowpass_damping_ratio = 0.0),
            T,
            ok,
            "lowpass_damping_ratio = 0: ",
        ),
        (
            b_x_with(|d| d.notch_damping_ratio = -0.2),
            T,
            ok,
            "notch_damping_ratio = -0.2: ",
        ),
        (
            b_x(),
            0.0,
            ok,
            "sample_period_s = 0 s: expected a finite period > 0",
        ),
        (b_x(), f64::NAN, ok, "sample_period_s = NaN s"),
        (
            b_x(),
            T,
            OutputLimits {
                min_a: 1.0,
                max_a: 1.0,
            },
            "min_a = 1 A, max_a = 1 A",
        ),
        (
            b_x(),
            T,
            OutputLimits {
                min_a: f64::NAN,
                max_a: 1.0,
            },
            "min_a = NaN A",
        ),
    ];
    for (d, t, limits, message) in cases {
        let text = design_error(d, t, limits).to_string();
        assert!(text.contains(message), "{text:?} lacks {message:?}");
        println!("{text}");
    }
    assert_eq!(
        design_error(b_x_with(|d| d.kp_a_per_m = -1.0), T, ok),
        DesignError::InvalidGain {
            axis: None,
            field: DesignField::Kp,
            value: -1.0
        }
    );
    assert_eq!(
        design_error(b_x_with(|d| d.lowpass_hz = 12_000.0), T, ok),
        DesignError::InvalidFrequency {
            axis: None,
            field: DesignField::LowpassHz,
            value_hz: 12_000.0,
            nyquist_hz: 10_000.0
        }
    );
    assert_eq!(
        design_error(b_x_with(|d| d.notch_damping_ratio = 0.0), T, ok),
        DesignError::InvalidDamping {
            axis: None,
            field: DesignField::NotchDampingRatio,
            value: 0.0
        }
    );
    assert_eq!(
        design_error(b_x(), -T, ok),
        DesignError::InvalidSamplePeriod { value_s: -T }
    );
    let reversed = OutputLimits {
        min_a: 2.0,
        max_a: -2.0,
    };
    assert_eq!(
        design_error(b_x(), T, reversed),
        DesignError::InvalidLimits {
            min_a: 2.0,
            max_a: -2.0
        }
    );
    // Zero gains are valid (K_I = 0 is controller B's x), and so are unlimited outputs.
    let zero = b_x_with(|d| {
        d.kp_a_per_m = 0.0;
        d.kd_a_s_per_m = 0.0;
    });
    assert!(AxisController::new(&zero, T, OutputLimits::UNLIMITED).is_ok());
}

#[test]
fn controller_errors_name_the_axis() {
    let limits = OutputLimits::symmetric(2.0);
    let bad = AxisDesign {
        notch_hz: f64::NAN,
        ..b_y()
    };
    let err = Controller::new(&b_x(), &bad, T, limits).expect_err("bad y");
    assert!(
        matches!(
            err,
            DesignError::InvalidFrequency {
                axis: Some(Axis::Y),
                field: DesignField::NotchHz,
                value_hz,
                ..
            } if value_hz.is_nan()
        ),
        "{err:?}"
    );
    assert!(err.to_string().starts_with("y.notch_hz = NaN Hz"), "{err}");
    let bad = AxisDesign {
        kd_a_s_per_m: -20.0,
        ..b_x()
    };
    let err = Controller::new(&bad, &b_y(), T, limits).expect_err("bad x");
    assert_eq!(
        err.to_string(),
        "x.kd_a_s_per_m = -20: expected a finite gain >= 0 and <= 1e5"
    );
    // Errors that belong to no axis stay without one.
    let err = Controller::new(&b_x(), &b_y(), 0.0, limits).expect_err("bad period");
    assert_eq!(err, DesignError::InvalidSamplePeriod { value_s: 0.0 });
}
