//! The continuous design of one axis, the output limits, and why a design may be refused.

use core::f64::consts::TAU;
use core::fmt;

use crate::complex::Complex;

/// One axis's continuous design, in SI (A/m, A·s/m, A/(m·s), Hz, ratios).
///
/// `G(s) = G_N(s) · G_L(s) · (K_P + K_D s + K_I / s)` with the low-pass
/// `G_L = ω_l² / (s² + 2ζ_l ω_l s + ω_l²)` and the notch
/// `G_N = (s² + ω_n²) / (s² + 2ζ_n ω_n s + ω_n²)`; the current command is `−G · x`.
/// Table VII quotes gains in A/µm before the total gain `K_t`: multiply by `K_t · 10⁶` to get
/// these fields (controller B: `88 · 10⁻⁴ · 10⁶ = 8800` A/m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AxisDesign {
    pub kp_a_per_m: f64,
    pub kd_a_s_per_m: f64,
    pub ki_a_per_m_s: f64,
    pub lowpass_hz: f64,
    pub lowpass_damping_ratio: f64,
    pub notch_hz: f64,
    pub notch_damping_ratio: f64,
}

impl AxisDesign {
    /// The continuous `G(j·2πf)` (the command is `−G·x`), the reference the discretisation is
    /// measured against. Infinite at `f = 0` when `K_I > 0`.
    pub fn frequency_response(&self, frequency_hz: f64) -> Complex {
        let s = Complex::new(0.0, TAU * frequency_hz);
        let wl = TAU * self.lowpass_hz;
        let wn = TAU * self.notch_hz;
        let s2 = s * s;
        let lowpass = Complex::real(wl * wl)
            / (s2 + s.scale(2.0 * self.lowpass_damping_ratio * wl) + Complex::real(wl * wl));
        let notch = (s2 + Complex::real(wn * wn))
            / (s2 + s.scale(2.0 * self.notch_damping_ratio * wn) + Complex::real(wn * wn));
        let pid = Complex::real(self.kp_a_per_m)
            + s.scale(self.kd_a_s_per_m)
            + Complex::real(self.ki_a_per_m_s) / s;
        notch * lowpass * pid
    }
}

/// The range the current command is clamped to (A). Infinite bounds mean "no limit".
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OutputLimits {
    pub min_a: f64,
    pub max_a: f64,
}

impl OutputLimits {
    /// No clamping (and so no anti-windup): for analysis, not for a real amplifier.
    pub const UNLIMITED: OutputLimits = OutputLimits {
        min_a: f64::NEG_INFINITY,
        max_a: f64::INFINITY,
    };

    /// `±max_a`, the usual symmetric amplifier range.
    pub const fn symmetric(max_a: f64) -> Self {
        OutputLimits {
            min_a: -max_a,
            max_a,
        }
    }
}

/// Largest proportional gain accepted (A/m): 100 A per µm saturates any amplifier at a
/// displacement below the resolution of any probe (controller B: 8800 A/m).
pub const MAX_KP_A_PER_M: f64 = 1e8;
/// Largest derivative gain accepted (A·s/m), for the same reason (controller B: 20 A·s/m).
pub const MAX_KD_A_S_PER_M: f64 = 1e5;
/// Largest integral gain accepted (A/(m·s)), for the same reason (controller B's y: 1000).
pub const MAX_KI_A_PER_M_S: f64 = 1e12;
/// Lowest filter frequency accepted (Hz): every section is tested stable from here to Nyquist
/// (`every_section_is_stable_for_every_accepted_design`); below it the poles round towards 1.
pub const MIN_FILTER_HZ: f64 = 0.1;
/// Damping ratios accepted: the range over which every section is tested stable.
pub const DAMPING_RATIO_RANGE: (f64, f64) = (1e-3, 100.0);

/// Which axis a [`DesignError`] is about, when it comes from [`crate::Controller::new`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    X,
    Y,
}

impl Axis {
    /// `"x"` or `"y"`.
    pub const fn name(self) -> &'static str {
        match self {
            Axis::X => "x",
            Axis::Y => "y",
        }
    }
}

/// A field of [`AxisDesign`], named in errors.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DesignField {
    Kp,
    Kd,
    Ki,
    LowpassHz,
    LowpassDampingRatio,
    NotchHz,
    NotchDampingRatio,
}

impl DesignField {
    /// The field's name in [`AxisDesign`].
    pub const fn name(self) -> &'static str {
        match self {
            DesignField::Kp => "kp_a_per_m",
            DesignField::Kd => "kd_a_s_per_m",
            DesignField::Ki => "ki_a_per_m_s",
            DesignField::LowpassHz => "lowpass_hz",
            DesignField::LowpassDampingRatio => "lowpass_damping_ratio",
            DesignField::NotchHz => "notch_hz",
            DesignField::NotchDampingRatio => "notch_damping_ratio",
        }
    }
}

/// Why a design cannot be discretised. Every variant names the offending field and value;
/// `axis` is set when the error comes from [`crate::Controller::new`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DesignError {
    /// A gain is negative, NaN, infinite or above its maximum ([`MAX_KP_A_PER_M`], …).
    /// (Zero is fine: `K_I = 0` is controller B's x.)
    InvalidGain {
        axis: Option<Axis>,
        field: DesignField,
        value: f64,
    },
    /// A filter frequency is below [`MIN_FILTER_HZ`], not finite, or at/above the Nyquist
    /// frequency `1/(2T)`, where no discrete section can place it.
    InvalidFrequency {
        axis: Option<Axis>,
        field: DesignField,
        value_hz: f64,
        nyquist_hz: f64,
    },
    /// A damping ratio is outside [`DAMPING_RATIO_RANGE`] or not finite (≤ 0 would not be
    /// stable; the ends are where stability is tested).
    InvalidDamping {
        axis: Option<Axis>,
        field: DesignField,
        value: f64,
    },
    /// The sample period is ≤ 0 or not finite.
    InvalidSamplePeriod { value_s: f64 },
    /// `min_a ≥ max_a`, or a bound is NaN.
    InvalidLimits { min_a: f64, max_a: f64 },
}

impl DesignError {
    /// The same error, attributed to `axis`.
    pub(crate) fn on_axis(self, axis: Axis) -> Self {
        match self {
            DesignError::InvalidGain { field, value, .. } => DesignError::InvalidGain {
                axis: Some(axis),
                field,
                value,
            },
            DesignError::InvalidFrequency {
                field,
                value_hz,
                nyquist_hz,
                ..
            } => DesignError::InvalidFrequency {
                axis: Some(axis),
                field,
                value_hz,
                nyquist_hz,
            },
            DesignError::InvalidDamping { field, value, .. } => DesignError::InvalidDamping {
                axis: Some(axis),
                field,
                value,
            },
            other => other,
        }
    }
}

/// `x.kp_a_per_m` or `kp_a_per_m`.
struct FieldName(Option<Axis>, DesignField);

impl fmt::Display for FieldName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if let Some(axis) = self.0 {
            write!(f, "{}.", axis.name())?;
        }
        f.write_str(self.1.name())
    }
}

impl fmt::Display for DesignError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            DesignError::InvalidGain { axis, field, value } => write!(
                f,
                "{} = {value}: expected a finite gain >= 0 and <= {:e}",
                FieldName(axis, field),
                max_gain(field)
            ),
            DesignError::InvalidFrequency {
                axis,
                field,
                value_hz,
                nyquist_hz,
            } => write!(
                f,
                "{} = {value_hz} Hz: expected a finite frequency >= {MIN_FILTER_HZ} Hz and below \
                 the Nyquist frequency {nyquist_hz} Hz",
                FieldName(axis, field)
            ),
            DesignError::InvalidDamping { axis, field, value } => write!(
                f,
                "{} = {value}: expected a finite damping ratio from {} to {} (where every \
                 section is tested stable)",
                FieldName(axis, field),
                DAMPING_RATIO_RANGE.0,
                DAMPING_RATIO_RANGE.1
            ),
            DesignError::InvalidSamplePeriod { value_s } => write!(
                f,
                "sample_period_s = {value_s} s: expected a finite period > 0"
            ),
            DesignError::InvalidLimits { min_a, max_a } => write!(
                f,
                "output limits min_a = {min_a} A, max_a = {max_a} A: expected min_a < max_a"
            ),
        }
    }
}

/// The largest accepted value of a gain field (infinite for the others).
fn max_gain(field: DesignField) -> f64 {
    match field {
        DesignField::Kp => MAX_KP_A_PER_M,
        DesignField::Kd => MAX_KD_A_S_PER_M,
        DesignField::Ki => MAX_KI_A_PER_M_S,
        _ => f64::INFINITY,
    }
}

/// Checks everything [`DesignError`] lists, in the order of its variants' fields.
pub(crate) fn validate(
    design: &AxisDesign,
    sample_period_s: f64,
    limits: OutputLimits,
) -> Result<(), DesignError> {
    if !(sample_period_s.is_finite() && sample_period_s > 0.0) {
        return Err(DesignError::InvalidSamplePeriod {
            value_s: sample_period_s,
        });
    }
    let gains = [
        (DesignField::Kp, design.kp_a_per_m),
        (DesignField::Kd, design.kd_a_s_per_m),
        (DesignField::Ki, design.ki_a_per_m_s),
    ];
    for (field, value) in gains {
        if !(value.is_finite() && value >= 0.0 && value <= max_gain(field)) {
            return Err(DesignError::InvalidGain {
                axis: None,
                field,
                value,
            });
        }
    }
    let nyquist_hz = 0.5 / sample_period_s;
    let filters = [
        (
            DesignField::LowpassHz,
            design.lowpass_hz,
            DesignField::LowpassDampingRatio,
            design.lowpass_damping_ratio,
        ),
        (
            DesignField::NotchHz,
            design.notch_hz,
            DesignField::NotchDampingRatio,
            design.notch_damping_ratio,
        ),
    ];
    for (f_field, f_hz, z_field, zeta) in filters {
        if !(f_hz.is_finite() && f_hz >= MIN_FILTER_HZ && f_hz < nyquist_hz) {
            return Err(DesignError::InvalidFrequency {
                axis: None,
                field: f_field,
                value_hz: f_hz,
                nyquist_hz,
            });
        }
        let (z_min, z_max) = DAMPING_RATIO_RANGE;
        if !(zeta.is_finite() && (z_min..=z_max).contains(&zeta)) {
            return Err(DesignError::InvalidDamping {
                axis: None,
                field: z_field,
                value: zeta,
            });
        }
    }
    if limits.min_a.is_nan() || limits.max_a.is_nan() || limits.min_a >= limits.max_a {
        return Err(DesignError::InvalidLimits {
            min_a: limits.min_a,
            max_a: limits.max_a,
        });
    }
    Ok(())
}
