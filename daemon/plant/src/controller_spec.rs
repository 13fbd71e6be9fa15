//! Controller files (`config/controller-*.toml`, Table VII) and their continuous-time
//! state-space form, `G = G_N · G_L · (K_P + K_D s + K_I / s)`.
//!
//! Gains are written as the thesis quotes them, before its "total gain" `K_t`: the effective
//! proportional gain is `kp · K_t` A/µm, i.e. `kp · K_t · 10⁶` A/m (70 → 7000 A/m).

use std::f64::consts::TAU;
use std::path::{Path, PathBuf};

use nalgebra::{DMatrix, DVector, RowDVector};
use serde::Deserialize;

use rotorhil_controller::builtin::{TableController, TableSection};

/// The built-in controller A (designed on the three-mass model) in the file form,
/// `config/controller-a.toml`. The built-in itself is the data
/// [`rotorhil_controller::builtin::A`] (the one copy of its numbers, which a client builds
/// without this crate); the file parses to exactly it (test
/// `the_config_files_are_the_built_ins`).
pub const BUILTIN_CONTROLLER_A: &str = include_str!("../../../config/controller-a.toml");
/// The built-in controller B (designed on the FE model) in the file form,
/// `config/controller-b.toml` (the data: [`rotorhil_controller::builtin::B`]).
pub const BUILTIN_CONTROLLER_B: &str = include_str!("../../../config/controller-b.toml");
/// The built-in controller B2 in the file form: B per axis with its own sections for the
/// two-AMB rig's motor-end AMB, `config/controller-b2.toml` (the data:
/// [`rotorhil_controller::builtin::B2`]).
pub const BUILTIN_CONTROLLER_B2: &str = include_str!("../../../config/controller-b2.toml");

/// Errors of loading a controller file.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    #[error("cannot read controller file {}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{source_name}: {message}")]
    Toml {
        source_name: String,
        message: String,
    },
    #[error("{source_name}: `{key}` = {}: {expected}", crate::bounds::value_text(*value))]
    Invalid {
        source_name: String,
        key: String,
        value: f64,
        expected: String,
    },
}

/// One axis's gains and filters, as in Table VII.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisController {
    pub kp_a_per_um: f64,
    pub kd_a_s_per_um: f64,
    pub ki_a_per_um_s: f64,
    pub lowpass_hz: f64,
    pub lowpass_damping_ratio: f64,
    pub notch_hz: f64,
    pub notch_damping_ratio: f64,
}

/// A controller file. The reference controller is decentralised: each AMB axis of the rig
/// has its own section, driving the axis from its own position sensor. `[x]` and `[y]` are the
/// sections of the horizontal and vertical axes (Table VII's two); an `[axis.<name>]` section
/// (the axis's name, i.e. its position sensor's) replaces them for that one axis.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    pub name: String,
    pub total_gain: f64,
    pub x: AxisController,
    pub y: AxisController,
    /// Sections of single axes by name, overriding `[x]` / `[y]` for them.
    #[serde(default)]
    pub axis: std::collections::BTreeMap<String, AxisController>,
}

impl From<&TableSection> for AxisController {
    fn from(s: &TableSection) -> Self {
        AxisController {
            kp_a_per_um: s.kp_a_per_um,
            kd_a_s_per_um: s.kd_a_s_per_um,
            ki_a_per_um_s: s.ki_a_per_um_s,
            lowpass_hz: s.lowpass_hz,
            lowpass_damping_ratio: s.lowpass_damping_ratio,
            notch_hz: s.notch_hz,
            notch_damping_ratio: s.notch_damping_ratio,
        }
    }
}

/// A built-in controller as the spec a file of the same numbers parses to.
impl From<&TableController> for ControllerSpec {
    fn from(c: &TableController) -> Self {
        ControllerSpec {
            name: c.name.to_owned(),
            total_gain: c.total_gain,
            x: (&c.x).into(),
            y: (&c.y).into(),
            axis: c
                .axes
                .iter()
                .map(|(name, s)| ((*name).to_owned(), s.into()))
                .collect(),
        }
    }
}

/// Effective SI gains of one axis (after the total gain).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiGains {
    pub kp_a_per_m: f64,
    pub kd_a_s_per_m: f64,
    pub ki_a_per_m_s: f64,
}

/// A single-input single-output continuous state-space system.
#[derive(Debug, Clone, PartialEq)]
pub struct SisoStateSpace {
    pub a: DMatrix<f64>,
    pub b: DVector<f64>,
    pub c: RowDVector<f64>,
    pub d: f64,
}

const MICROMETRES_PER_METRE: f64 = 1.0e6;

impl AxisController {
    /// The gains in A/m, A·s/m and A/(m·s).
    pub fn si_gains(&self, total_gain: f64) -> SiGains {
        let k = total_gain * MICROMETRES_PER_METRE;
        SiGains {
            kp_a_per_m: self.kp_a_per_um * k,
            kd_a_s_per_m: self.kd_a_s_per_um * k,
            ki_a_per_m_s: self.ki_a_per_um_s * k,
        }
    }

    /// State-space form of `G(s)`, input the sensor displacement (m), output the current
    /// (A) that the controller asks to *subtract* (the command is `−G x`).
    ///
    /// States: the low-pass output `z₁` and its rate `z₂` (so `K_D s G_L x = K_D z₂` needs no
    /// differentiator), the integral of `z₁` when `K_I ≠ 0`, then the notch's two states:
    /// `G_N = 1 − 2ζₙωₙ s / (s² + 2ζₙωₙ s + ωₙ²)`.
    pub fn state_space(&self, total_gain: f64) -> SisoStateSpace {
        let g = self.si_gains(total_gain);
        let wl = TAU * self.lowpass_hz;
        let zl = self.lowpass_damping_ratio;
        let wn = TAU * self.notch_hz;
        let zn = self.notch_damping_ratio;
        let integral = g.ki_a_per_m_s != 0.0;
        let n = if integral { 5 } else { 4 };
        let (z1, z2) = (0, 1);
        let (n1, n2) = (n - 2, n - 1);
        let mut a = DMatrix::zeros(n, n);
        let mut b = DVector::zeros(n);
        a[(z1, z2)] = 1.0;
        a[(z2, z1)] = -wl * wl;
        a[(z2, z2)] = -2.0 * zl * wl;
        b[z2] = wl * wl;
        // v = K_P z₁ + K_D z₂ + K_I ∫z₁, the PID output that drives the notch.
        let mut v = RowDVector::zeros(n);
        v[z1] = g.kp_a_per_m;
        v[z2] = g.kd_a_s_per_m;
        if integral {
            a[(2, z1)] = 1.0;
            v[2] = g.ki_a_per_m_s;
        }
        a[(n1, n2)] = 1.0;
        let mut row = v.clone();
        row[n1] -= wn * wn;
        row[n2] -= 2.0 * zn * wn;
        a.set_row(n2, &row);
        let mut c = v;
        c[n2] -= 2.0 * zn * wn;
        SisoStateSpace { a, b, c, d: 0.0 }
    }
}

impl ControllerSpec {
    /// Parses and checks a controller file.
    pub fn parse(text: &str, source_name: &str) -> Result<Self, ControllerError> {
        let spec: ControllerSpec = toml::from_str(text).map_err(|e| ControllerError::Toml {
            source_name: source_name.to_owned(),
            message: e.to_string(),
        })?;
        spec.validate(source_name)?;
        Ok(spec)
    }

    /// Loads a controller file from disk.
    pub fn load(path: &Path) -> Result<Self, ControllerError> {
        let text = crate::bounded_read::read_text(path, crate::bounded_read::MAX_TOML_FILE_BYTES)
            .map_err(|source| ControllerError::Io {
            path: path.to_owned(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// `A` or `B` name the built-in controllers of Table VII, `B2` the two-AMB rig's (either
    /// case; the data of [`rotorhil_controller::builtin`]); anything else is a path.
    pub fn resolve(name_or_path: &str) -> Result<Self, ControllerError> {
        match rotorhil_controller::builtin::builtin(name_or_path) {
            Some(builtin) => Ok(builtin.into()),
            None => Self::load(Path::new(name_or_path)),
        }
    }

    /// The section of the AMB axis called `name` at `angle_rad` from x: its own
    /// `[axis.<name>]` if the file has one, else `[x]` for an axis nearer horizontal than
    /// vertical (|cos| ≥ |sin|, so the thesis's 0° axis) and `[y]` for the others (the weight
    /// carried by `[y]`'s integral is vertical).
    pub fn for_axis(&self, name: &str, angle_rad: f64) -> &AxisController {
        if let Some(c) = self.axis.get(name) {
            return c;
        }
        if angle_rad.cos().abs() >= angle_rad.sin().abs() {
            &self.x
        } else {
            &self.y
        }
    }

    /// The axis's controller.
    pub fn axis(&self, axis: crate::mechanical::Axis) -> &AxisController {
        match axis {
            crate::mechanical::Axis::X => &self.x,
            crate::mechanical::Axis::Y => &self.y,
        }
    }

    /// Every number with its range: the gains as written and, after the total gain, within
    /// the reference controller's limits ([`rotorhil_controller::MAX_KP_A_PER_M`], …); the
    /// filters within the frequencies and damping ratios its sections are tested stable for.
    fn validate(&self, source_name: &str) -> Result<(), ControllerError> {
        use crate::bounds::{Bounds, Num};
        let bad = |key: String, value: f64, expected: String| ControllerError::Invalid {
            source_name: source_name.to_owned(),
            key,
            value,
            expected,
        };
        let total = Bounds::above(
            0.0,
            1e3,
            "the thesis's total gain K_t scales the quoted A/µm gains; Table VII uses 1e-4",
        );
        total
            .check(self.total_gain)
            .map_err(|e| bad("total_gain".into(), self.total_gain, e))?;
        let frequency = Bounds::closed(
            rotorhil_controller::MIN_FILTER_HZ,
            1e6,
            "Hz: the sections are tested stable from 0.1 Hz; it must also lie below the loop's \
             Nyquist frequency, checked when the controller is discretised",
        );
        let (z_min, z_max) = rotorhil_controller::DAMPING_RATIO_RANGE;
        let damping = Bounds::closed(
            z_min,
            z_max,
            "the damping ratios every discrete section is tested stable for",
        );
        let k = self.total_gain * MICROMETRES_PER_METRE;
        let sections = [("x".to_owned(), &self.x), ("y".to_owned(), &self.y)]
            .into_iter()
            .chain(self.axis.iter().map(|(n, c)| (format!("axis.{n}"), c)));
        for (axis, c) in sections {
            let gains = [
                (
                    "kp_a_per_um",
                    c.kp_a_per_um,
                    rotorhil_controller::MAX_KP_A_PER_M,
                    "A/m",
                ),
                (
                    "kd_a_s_per_um",
                    c.kd_a_s_per_um,
                    rotorhil_controller::MAX_KD_A_S_PER_M,
                    "A·s/m",
                ),
                (
                    "ki_a_per_um_s",
                    c.ki_a_per_um_s,
                    rotorhil_controller::MAX_KI_A_PER_M_S,
                    "A/(m·s)",
                ),
            ];
            for (key, value, max_si, unit) in gains {
                if !(value.is_finite() && value >= 0.0 && value * k <= max_si) {
                    return Err(bad(
                        format!("{axis}.{key}"),
                        value,
                        format!(
                            "expected a finite number >= 0 with {key} × total_gain × 1e6 <= {} \
                             {unit} (a larger gain saturates any amplifier at a displacement \
                             below any probe's resolution)",
                            Num(max_si)
                        ),
                    ));
                }
            }
            let filters = [
                ("lowpass_hz", c.lowpass_hz, frequency),
                ("lowpass_damping_ratio", c.lowpass_damping_ratio, damping),
                ("notch_hz", c.notch_hz, frequency),
                ("notch_damping_ratio", c.notch_damping_ratio, damping),
            ];
            for (key, value, bounds) in filters {
                bounds
                    .check(value)
                    .map_err(|e| bad(format!("{axis}.{key}"), value, e))?;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Complex;

    /// Evaluates `c (sI − A)⁻¹ b + d` at `s`.
    fn eval(ss: &SisoStateSpace, s: Complex<f64>) -> Complex<f64> {
        let n = ss.a.nrows();
        let m = DMatrix::<Complex<f64>>::identity(n, n) * s - ss.a.map(|v| Complex::new(v, 0.0));
        let x = m
            .lu()
            .solve(&ss.b.map(|v| Complex::new(v, 0.0)))
            .expect("regular");
        (ss.c.map(|v| Complex::new(v, 0.0)) * x)[0] + ss.d
    }

    #[test]
    fn state_space_matches_the_transfer_function_of_table_vii() {
        let spec = ControllerSpec::resolve("B").expect("built-in");
        for axis in [&spec.x, &spec.y] {
            let ss = axis.state_space(spec.total_gain);
            let g = axis.si_gains(spec.total_gain);
            for f in [1.0, 30.0, 200.0, 514.0, 1500.0, 5000.0] {
                let s = Complex::new(0.0, TAU * f);
                let wl = TAU * axis.lowpass_hz;
                let wn = TAU * axis.notch_hz;
                let gl = wl * wl / (s * s + 2.0 * axis.lowpass_damping_ratio * wl * s + wl * wl);
                let gn =
                    (s * s + wn * wn) / (s * s + 2.0 * axis.notch_damping_ratio * wn * s + wn * wn);
                let pid = g.kp_a_per_m + g.kd_a_s_per_m * s + g.ki_a_per_m_s / s;
                let expected = gn * gl * pid;
                let got = eval(&ss, s);
                // Relative to the gain without the notch, which is exactly 0 at 514 Hz.
                let scale = (gl * pid).norm();
                assert!(
                    (got - expected).norm() <= 1e-9 * scale,
                    "f={f}: {got} vs {expected}"
                );
            }
        }
    }

    #[test]
    fn gains_carry_the_total_gain() {
        let a = ControllerSpec::resolve("A").expect("built-in");
        let g = a.x.si_gains(a.total_gain);
        assert!((g.kp_a_per_m - 7000.0).abs() < 1e-9);
        assert!((g.kd_a_s_per_m - 20.0).abs() < 1e-12);
        assert_eq!(a.x.ki_a_per_um_s, 0.0);
        assert!((a.y.si_gains(a.total_gain).ki_a_per_m_s - 1000.0).abs() < 1e-9);
    }

    /// FNV-1a over the bits of every built-in's sections as the reference controller gets
    /// them: the SI design of each section (x, y, then the named axes in name order) and the
    /// impulse response of its discretisation at 50 µs, ±2.5 A, for 64 samples. Pinned on main
    /// (5e5f0e4, the built-ins parsed from `config/controller-*.toml`) before the built-in
    /// numbers moved to `rotorhil-controller`, so the move cannot change a bit of any
    /// coefficient.
    fn coefficient_fingerprint(spec: &ControllerSpec) -> u64 {
        let sections = [&spec.x, &spec.y].into_iter().chain(spec.axis.values());
        fingerprint(sections.map(|c| {
            let g = c.si_gains(spec.total_gain);
            rotorhil_controller::AxisDesign {
                kp_a_per_m: g.kp_a_per_m,
                kd_a_s_per_m: g.kd_a_s_per_m,
                ki_a_per_m_s: g.ki_a_per_m_s,
                lowpass_hz: c.lowpass_hz,
                lowpass_damping_ratio: c.lowpass_damping_ratio,
                notch_hz: c.notch_hz,
                notch_damping_ratio: c.notch_damping_ratio,
            }
        }))
    }

    /// The same over the designs a client builds from the data without this crate (the C
    /// library's path: [`TableSection::design`]).
    fn table_fingerprint(c: &TableController) -> u64 {
        let sections = [&c.x, &c.y]
            .into_iter()
            .chain(c.axes.iter().map(|(_, s)| s));
        fingerprint(sections.map(|s| s.design(c.total_gain)))
    }

    fn fingerprint(designs: impl Iterator<Item = rotorhil_controller::AxisDesign>) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |v: f64| {
            for b in v.to_bits().to_le_bytes() {
                h = (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3);
            }
        };
        for design in designs {
            for v in [
                design.kp_a_per_m,
                design.kd_a_s_per_m,
                design.ki_a_per_m_s,
                design.lowpass_hz,
                design.lowpass_damping_ratio,
                design.notch_hz,
                design.notch_damping_ratio,
            ] {
                eat(v);
            }
            let mut d = rotorhil_controller::AxisController::new(
                &design,
                50e-6,
                rotorhil_controller::OutputLimits::symmetric(2.5),
            )
            .expect("a built-in discretises");
            for k in 0..64 {
                eat(d.step(if k == 0 { 1e-6 } else { 0.0 }));
            }
        }
        h
    }

    #[test]
    fn the_built_in_controllers_keep_their_coefficients_bit_for_bit() {
        let pinned = [
            ("A", 0xc8df_12e0_b9bc_278e_u64),
            ("B", 0x4ec3_2f4d_2412_08a2),
            ("B2", 0x4281_db0f_31bd_2762),
        ];
        let got: Vec<(&str, u64)> = pinned
            .iter()
            .map(|&(name, _)| {
                let spec = ControllerSpec::resolve(name).expect("built-in");
                (name, coefficient_fingerprint(&spec))
            })
            .collect();
        assert_eq!(got, pinned, "fingerprints {got:x?}");
        // The client's path over the same data (no plant): the same bits.
        let table: Vec<(&str, u64)> = rotorhil_controller::builtin::BUILTIN
            .iter()
            .map(|c| (c.name, table_fingerprint(c)))
            .collect();
        assert_eq!(table, pinned, "fingerprints of the data {table:x?}");
    }

    #[test]
    fn the_config_files_are_the_built_ins() {
        for (text, builtin) in [
            (BUILTIN_CONTROLLER_A, &rotorhil_controller::builtin::A),
            (BUILTIN_CONTROLLER_B, &rotorhil_controller::builtin::B),
            (BUILTIN_CONTROLLER_B2, &rotorhil_controller::builtin::B2),
        ] {
            let file = ControllerSpec::parse(text, builtin.name).expect("the file parses");
            let data = ControllerSpec::resolve(builtin.name).expect("built-in");
            assert_eq!(
                file, data,
                "config/controller-{}.toml and rotorhil_controller::builtin::{} differ: change both",
                builtin.name.to_lowercase(),
                builtin.name
            );
            assert_eq!(coefficient_fingerprint(&file), table_fingerprint(builtin));
            // And the data passes the file's checks.
            data.validate("<built-in>").expect("a valid built-in");
        }
    }

    #[test]
    fn bad_controller_files_name_the_key() {
        let text = BUILTIN_CONTROLLER_A.replace("notch_hz = 514.0", "notch_hz = -514.0");
        let err = ControllerSpec::parse(&text, "bad.toml").expect_err("negative notch");
        assert!(
            err.to_string().contains("bad.toml: `x.notch_hz` = -514"),
            "{err}"
        );
        let text = BUILTIN_CONTROLLER_A.replace("total_gain", "totl_gain");
        let err = ControllerSpec::parse(&text, "bad.toml").expect_err("unknown key");
        assert!(err.to_string().contains("totl_gain"), "{err}");
        let err = ControllerSpec::resolve("/nonexistent/c.toml").expect_err("missing file");
        assert!(err.to_string().contains("/nonexistent/c.toml"), "{err}");
    }
}
