//! The built-in controllers as data: Table VII's A and B (the RK-4 rig) and B2 (the two-AMB
//! rig, `config/rk4-two-amb.toml`). This is the one copy of their numbers: `rotorhil-plant`'s
//! `ControllerSpec::resolve("A" | "B" | "B2")` builds its spec from these, and a client (the C
//! library, `rotorhil-ctrl`) builds its controller from them without the plant or a TOML
//! parser. `config/controller-{a,b,b2}.toml` are the same controllers in the file form (a
//! user's starting point); a test of `rotorhil-plant` checks that each parses to exactly
//! these numbers.

use rotorhil_protocol::v2::{name_str, AxisChannel};

use crate::design::AxisDesign;

/// µm per m: Table VII quotes gains per µm.
const MICROMETRES_PER_METRE: f64 = 1.0e6;

/// One axis's section as Table VII quotes it: gains before the thesis's total gain `K_t` (the
/// effective proportional gain is `kp_a_per_um · K_t` A/µm), filters in Hz and damping ratios.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TableSection {
    pub kp_a_per_um: f64,
    pub kd_a_s_per_um: f64,
    pub ki_a_per_um_s: f64,
    pub lowpass_hz: f64,
    pub lowpass_damping_ratio: f64,
    pub notch_hz: f64,
    pub notch_damping_ratio: f64,
}

impl TableSection {
    /// The SI design of this section under `total_gain`: each gain × (`total_gain` × 10⁶), the
    /// same operations in the same order as `rotorhil-plant`'s `AxisController::si_gains`, so
    /// both give the same bits.
    pub fn design(&self, total_gain: f64) -> AxisDesign {
        let k = total_gain * MICROMETRES_PER_METRE;
        AxisDesign {
            kp_a_per_m: self.kp_a_per_um * k,
            kd_a_s_per_m: self.kd_a_s_per_um * k,
            ki_a_per_m_s: self.ki_a_per_um_s * k,
            lowpass_hz: self.lowpass_hz,
            lowpass_damping_ratio: self.lowpass_damping_ratio,
            notch_hz: self.notch_hz,
            notch_damping_ratio: self.notch_damping_ratio,
        }
    }
}

/// A decentralised controller as a controller file gives it: `x` and `y`, the sections of the
/// horizontal and vertical axes, and sections of single axes by name that replace them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TableController {
    pub name: &'static str,
    pub total_gain: f64,
    pub x: TableSection,
    pub y: TableSection,
    /// `[axis.<name>]` sections (the axis's name in the manifest), in name order.
    pub axes: &'static [(&'static str, TableSection)],
}

/// Whether an axis at `angle_rad` from x takes the `y` section: nearer vertical than
/// horizontal (|sin| > |cos|), so the thesis's 0° axis is x. The one rule of every client.
pub fn nearer_y(angle_rad: f64) -> bool {
    libm::sin(angle_rad).abs() > libm::cos(angle_rad).abs()
}

impl TableController {
    /// The section of the axis `name` at `angle_rad`: its own if it has one, else `x` or `y`
    /// by [`nearer_y`].
    pub fn section(&self, name: &str, angle_rad: f64) -> &TableSection {
        match self.axes.iter().find(|(n, _)| *n == name) {
            Some((_, s)) => s,
            None if nearer_y(angle_rad) => &self.y,
            None => &self.x,
        }
    }

    /// The SI design of a manifest axis.
    pub fn design_for(&self, axis: &AxisChannel) -> AxisDesign {
        self.section(name_str(&axis.name), axis.angle_rad)
            .design(self.total_gain)
    }
}

/// The built-in controllers, by the names `rotorhil --controller` takes.
pub const BUILTIN: [&TableController; 3] = [&A, &B, &B2];

/// The built-in controller `name` (`A`, `B` or `B2`, either case).
pub fn builtin(name: &str) -> Option<&'static TableController> {
    BUILTIN
        .into_iter()
        .find(|c| c.name.eq_ignore_ascii_case(name))
}

/// Table VII's total gain `K_t` of every built-in.
const TOTAL_GAIN: f64 = 1.0e-4;

/// Controller A's and B's x: no integral (the weight is vertical).
const fn table_vii(kp_a_per_um: f64, ki_a_per_um_s: f64) -> TableSection {
    TableSection {
        kp_a_per_um,
        kd_a_s_per_um: 0.2,
        ki_a_per_um_s,
        lowpass_hz: 1500.0,
        lowpass_damping_ratio: 0.707,
        notch_hz: 514.0,
        notch_damping_ratio: 0.2,
    }
}

/// Controller A of the thesis (Table VII), designed on the three-mass model.
pub const A: TableController = TableController {
    name: "A",
    total_gain: TOTAL_GAIN,
    x: table_vii(70.0, 0.0),
    // The integral term on y carries the rotor's weight (section 4.4).
    y: table_vii(70.0, 10.0),
    axes: &[],
};

/// Controller B of the thesis (Table VII), designed on the finite-element model.
pub const B: TableController = TableController {
    name: "B",
    total_gain: TOTAL_GAIN,
    x: table_vii(88.0, 0.0),
    y: table_vii(88.0, 10.0),
    axes: &[],
};

/// B2, the two-AMB rig's controller (ours, not the thesis's): B on every axis except the
/// motor-end AMB `amb1`, whose axes have less derivative gain, a 5 kHz low-pass and a narrower
/// notch (why: `config/controller-b2.toml`).
pub const B2: TableController = TableController {
    name: "B2",
    total_gain: TOTAL_GAIN,
    x: B.x,
    y: B.y,
    axes: &[("amb1_x", amb1(0.0)), ("amb1_y", amb1(10.0))],
};

/// B2's motor-end AMB: B with kd 0.15, a 5 kHz low-pass and a 0.05-damped notch.
const fn amb1(ki_a_per_um_s: f64) -> TableSection {
    TableSection {
        kd_a_s_per_um: 0.15,
        lowpass_hz: 5000.0,
        notch_damping_ratio: 0.05,
        ..table_vii(88.0, ki_a_per_um_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtins_are_found_by_name_in_either_case_and_nothing_else_is() {
        assert_eq!(builtin("a"), Some(&A));
        assert_eq!(builtin("B"), Some(&B));
        assert_eq!(builtin("b2").map(|c| c.name), Some("B2"));
        for other in ["C", "", "B3", "config/controller-b.toml"] {
            assert_eq!(builtin(other), None, "{other}");
        }
    }

    #[test]
    fn a_named_section_replaces_x_or_y_for_its_axis_only() {
        let y = core::f64::consts::FRAC_PI_2;
        assert_eq!(B2.section("amb1_x", 0.0).lowpass_hz, 5000.0);
        assert_eq!(B2.section("amb1_y", y).ki_a_per_um_s, 10.0);
        assert_eq!(B2.section("amb2_x", 0.0), &B.x);
        assert_eq!(B2.section("amb2_y", y), &B.y);
        // The thesis's 0° axis is x, 90° is y, and -90° is y too.
        assert!(!nearer_y(0.0) && nearer_y(y) && nearer_y(-y));
    }

    #[test]
    fn the_si_design_carries_the_total_gain() {
        let d = B.y.design(B.total_gain);
        assert_eq!(d.kp_a_per_m, 88.0 * (1.0e-4 * 1.0e6));
        assert!((d.kp_a_per_m - 8800.0).abs() < 1e-9);
        assert!((d.ki_a_per_m_s - 1000.0).abs() < 1e-9);
        assert_eq!(d.notch_hz, 514.0);
    }
}
