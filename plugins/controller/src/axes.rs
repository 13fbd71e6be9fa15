//! The reference controller over a protocol-2 manifest: one [`AxisController`] per current
//! axis the manifest lists, each fed by that axis's own position sensor (decentralised, the
//! usual industrial structure). A controller process built on it drives any rig, one AMB or
//! several, without knowing its layout. Fixed arrays of [`MAX_AXES`]: no heap, `Copy`.

use rotorhil_protocol::v2::{AxisChannel, Manifest, MAX_AXES, NO_INDEX};

use crate::builtin::{nearer_y, TableController};
use crate::controller::AxisController;
use crate::design::{AxisDesign, DesignError, OutputLimits};

/// Why a manifest cannot be controlled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum AxesError {
    /// The manifest lists no current axes.
    NoAxes,
    /// Axis `axis` has no position sensor (or one outside the manifest's sensors).
    NoSensor { axis: usize },
    /// The design refused for axis `axis`.
    Design { axis: usize, error: DesignError },
}

impl core::fmt::Display for AxesError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            AxesError::NoAxes => write!(f, "the manifest lists no current axes"),
            AxesError::NoSensor { axis } => write!(
                f,
                "the manifest's axis {axis} has no position sensor: the reference controller needs one per axis"
            ),
            AxesError::Design { axis, error } => write!(f, "axis {axis}: {error}"),
        }
    }
}

/// One axis controller per manifest axis.
#[derive(Clone, Copy, Debug)]
pub struct AxesController {
    /// The sensor channel of each axis, in manifest axis order.
    sensors: [usize; MAX_AXES],
    axes: [Option<AxisController>; MAX_AXES],
    count: usize,
    out: [f64; MAX_AXES],
}

impl AxesController {
    /// A controller for every axis of `manifest`, sampled at its step: `x` for an axis nearer
    /// the x direction ([`nearer_y`] false), `y` for one nearer y, each clamped to the axis's
    /// `current_limit_a`.
    pub fn new(x: &AxisDesign, y: &AxisDesign, manifest: &Manifest) -> Result<Self, AxesError> {
        Self::with_designs(manifest, |a| if nearer_y(a.angle_rad) { *y } else { *x })
    }

    /// The controller `table` (a built-in, [`crate::builtin`]) on every axis of `manifest`:
    /// each axis its own named section if the table has one, else `x` or `y`.
    pub fn from_table(table: &TableController, manifest: &Manifest) -> Result<Self, AxesError> {
        Self::with_designs(manifest, |a| table.design_for(a))
    }

    /// A controller for every axis of `manifest`, sampled at its step, with the design
    /// `design_of` gives for the axis, clamped to the axis's `current_limit_a`.
    pub fn with_designs(
        manifest: &Manifest,
        mut design_of: impl FnMut(&AxisChannel) -> AxisDesign,
    ) -> Result<Self, AxesError> {
        let step_s = manifest.step_ns as f64 * 1e-9;
        let mut c = AxesController {
            sensors: [0; MAX_AXES],
            axes: [None; MAX_AXES],
            count: manifest.axes().len(),
            out: [0.0; MAX_AXES],
        };
        if c.count == 0 {
            return Err(AxesError::NoAxes);
        }
        for (i, a) in manifest.axes().iter().enumerate() {
            if a.sensor == NO_INDEX || usize::from(a.sensor) >= manifest.sensors().len() {
                return Err(AxesError::NoSensor { axis: i });
            }
            c.sensors[i] = usize::from(a.sensor);
            c.axes[i] = Some(
                AxisController::new(
                    &design_of(a),
                    step_s,
                    OutputLimits::symmetric(a.current_limit_a),
                )
                .map_err(|error| AxesError::Design { axis: i, error })?,
            );
        }
        Ok(c)
    }

    /// The number of axes (the manifest's `axis_count`).
    pub fn len(&self) -> usize {
        self.count
    }

    /// Never true: a controller has at least one axis.
    pub fn is_empty(&self) -> bool {
        self.count == 0
    }

    /// One step on a sample of every sensor channel (m, manifest order; a channel missing
    /// from `sensors_m` is a rejected NaN input); the currents, one per axis (A).
    pub fn step(&mut self, sensors_m: &[f64]) -> &[f64] {
        for i in 0..self.count {
            if let Some(c) = &mut self.axes[i] {
                let x = sensors_m.get(self.sensors[i]).copied().unwrap_or(f64::NAN);
                self.out[i] = c.step(x);
            }
        }
        &self.out[..self.count]
    }

    /// [`AxisController::reset`] on every axis.
    pub fn reset(&mut self) {
        self.axes
            .iter_mut()
            .flatten()
            .for_each(AxisController::reset);
        self.out = [0.0; MAX_AXES];
    }

    /// Rejected samples of every axis together.
    pub fn rejected_inputs(&self) -> u64 {
        self.axes
            .iter()
            .flatten()
            .fold(0u64, |n, c| n.saturating_add(c.rejected_inputs()))
    }
}

#[cfg(test)]
mod tests {
    extern crate std;
    use super::*;
    use rotorhil_protocol::v2::{name_field, AxisChannel, SensorChannel};
    use std::format;
    use std::vec::Vec;

    fn design() -> AxisDesign {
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

    /// A manifest of `n` radial AMBs, each with x and y axes, the sensors listed in reverse so
    /// an index mix-up shows.
    fn manifest(n: usize) -> Manifest {
        let mut m = Manifest {
            sensor_count: (2 * n) as u8,
            axis_count: (2 * n) as u8,
            step_ns: 50_000,
            ..Manifest::default()
        };
        for i in 0..2 * n {
            let angle_rad = if i % 2 == 0 {
                0.0
            } else {
                core::f64::consts::FRAC_PI_2
            };
            let s = 2 * n - 1 - i;
            m.axes[i] = AxisChannel {
                name: name_field(&format!("axis{i}")).expect("name"),
                sensor: s as u8,
                bearing: (i / 2) as u8,
                angle_rad,
                current_limit_a: 2.5,
                ..AxisChannel::default()
            };
            m.sensors[s] = SensorChannel {
                name: name_field(&format!("sensor{s}")).expect("name"),
                axis: i as u8,
                angle_rad,
                ..SensorChannel::default()
            };
        }
        m.with_id()
    }

    #[test]
    fn every_axis_is_driven_by_its_own_sensor_on_any_number_of_bearings() {
        for n in [1, 2, 4] {
            let m = manifest(n);
            let mut c = AxesController::new(&design(), &design(), &m).expect("controller");
            let mut s = [0.0; 16];
            // Only the sensor of the last axis is displaced: only that axis answers.
            let last = 2 * n - 1;
            s[usize::from(m.axes[last].sensor)] = 1e-5;
            let out: Vec<f64> = c.step(&s[..2 * n]).to_vec();
            assert_eq!(out.len(), 2 * n);
            assert!(out[last] < 0.0, "{out:?}: pushes back");
            assert!(out[..last].iter().all(|&i| i == 0.0), "{out:?}");
        }
    }

    #[test]
    fn the_axes_match_the_two_axis_controller_bit_for_bit() {
        let (x, y) = (
            design(),
            AxisDesign {
                ki_a_per_m_s: 1000.0,
                ..design()
            },
        );
        let mut m = manifest(1);
        // Sensors in the order x, y as in the built-in rig.
        m.axes[0].sensor = 0;
        m.axes[1].sensor = 1;
        let m = m.with_id();
        let mut axes = AxesController::new(&x, &y, &m).expect("axes");
        let mut both = crate::Controller::new(&x, &y, 50e-6, OutputLimits::symmetric(2.5))
            .expect("controller");
        for k in 0..200 {
            let s = [
                1e-5 * libm::sin(k as f64 * 0.1),
                -2e-5 * libm::cos(k as f64 * 0.07),
            ];
            let (ix, iy) = both.step(s[0], s[1]);
            assert_eq!(axes.step(&s), &[ix, iy], "step {k}");
        }
    }

    #[test]
    fn a_table_gives_each_named_axis_its_own_section() {
        // Two AMBs named like the two-AMB rig's axes: amb1 gets B2's own sections.
        let mut m = manifest(2);
        for (i, name) in ["amb1_x", "amb1_y", "amb2_x", "amb2_y"].iter().enumerate() {
            m.axes[i].name = name_field(name).expect("name");
        }
        let m = m.with_id();
        let table = crate::builtin::B2;
        let c = AxesController::from_table(&table, &m).expect("B2");
        let designs: Vec<AxisDesign> = c.axes[..4]
            .iter()
            .map(|a| *a.as_ref().expect("axis").design())
            .collect();
        let t = table.total_gain;
        assert_eq!(designs[0], table.axes[0].1.design(t));
        assert_eq!(designs[1], table.axes[1].1.design(t));
        assert_eq!(designs[2], crate::builtin::B.x.design(t));
        assert_eq!(designs[3], crate::builtin::B.y.design(t));
        assert_ne!(designs[0], designs[2]);
    }

    #[test]
    fn an_axis_without_a_sensor_or_a_manifest_without_axes_is_refused() {
        let mut m = manifest(1);
        m.axes[1].sensor = NO_INDEX;
        assert_eq!(
            AxesController::new(&design(), &design(), &m).err(),
            Some(AxesError::NoSensor { axis: 1 })
        );
        assert_eq!(
            AxesController::new(&design(), &design(), &Manifest::default()).err(),
            Some(AxesError::NoAxes)
        );
    }
}
