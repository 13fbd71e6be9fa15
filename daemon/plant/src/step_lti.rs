//! The linear part of the plant the daemon steps, as one state-space model, for any rig.
//!
//! States `[q, q̇, i_0 … i_{A−1}]`: the mechanical model and one amplifier current per AMB axis
//! (`i̇ = ω_a (u − i)`). With the linear AMB the force `K_i i` and the stiffness `K_x` are inside
//! the model; with the force law they are not, and the force enters as a held input. Every
//! other nonlinear or external force (unbalance, touchdown contact, gravity) is a held input too,
//! so one exact zero-order-hold discretisation covers the whole linear part.
//!
//! Inputs, in column order ([`StepLayout`]): the current commands of the `A` axes, the AMB
//! forces along them, the disk force x and y, the contact force x and y of each touchdown
//! bearing, gravity. Outputs, in row order: the `S` sensors, the `A` coil currents, each
//! touchdown bearing's x and y position, then their velocities, and each axis's position at its
//! force centre. On the RK-4 rig (4 sensors, 2 axes, 1 touchdown bearing) this is the order the
//! two-axis plant had, so its matrices and bits are unchanged.

use nalgebra::DMatrix;

use crate::lti::{Lti, LtiError, Signal};
use crate::mechanical::{Axis, Location, MechanicalModel};
use crate::rig::Rig;

/// Where each held input and each output sits in the step model of a rig with `sensors`
/// sensors, `axes` AMB axes and `touchdowns` touchdown bearings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StepLayout {
    pub sensors: usize,
    pub axes: usize,
    pub touchdowns: usize,
}

impl StepLayout {
    /// The layout of a mechanical model (its channels and touchdown bearings).
    pub fn of(model: &MechanicalModel) -> Self {
        StepLayout {
            sensors: model.sensors.len(),
            axes: model.axes.len(),
            touchdowns: model.touchdowns.len(),
        }
    }

    /// Column of axis `k`'s current command.
    pub fn current(&self, k: usize) -> usize {
        k
    }
    /// Column of the AMB force along axis `k`.
    pub fn amb_force(&self, k: usize) -> usize {
        self.axes + k
    }
    /// Column of the disk force along `a`.
    pub fn disk_force(&self, a: Axis) -> usize {
        2 * self.axes + a as usize
    }
    /// Column of touchdown bearing `t`'s contact force along `a`.
    pub fn touchdown_force(&self, t: usize, a: Axis) -> usize {
        2 * self.axes + 2 + 2 * t + a as usize
    }
    /// Column of gravity.
    pub fn gravity(&self) -> usize {
        2 * self.axes + 2 + 2 * self.touchdowns
    }
    /// Number of inputs.
    pub fn input_count(&self) -> usize {
        self.gravity() + 1
    }

    /// Row of sensor `k`.
    pub fn sensor(&self, k: usize) -> usize {
        k
    }
    /// Row of axis `k`'s coil current.
    pub fn coil_current(&self, k: usize) -> usize {
        self.sensors + k
    }
    /// Row of touchdown bearing `t`'s position along `a`.
    pub fn touchdown_position(&self, t: usize, a: Axis) -> usize {
        self.sensors + self.axes + 2 * t + a as usize
    }
    /// Row of touchdown bearing `t`'s velocity along `a`.
    pub fn touchdown_velocity(&self, t: usize, a: Axis) -> usize {
        self.sensors + self.axes + 2 * self.touchdowns + 2 * t + a as usize
    }
    /// Row of axis `k`'s position at its force centre, along its direction.
    pub fn amb_force_position(&self, k: usize) -> usize {
        self.sensors + self.axes + 4 * self.touchdowns + k
    }
    /// Number of outputs.
    pub fn output_count(&self) -> usize {
        self.amb_force_position(self.axes)
    }

    /// The inputs, in column order.
    pub fn inputs(&self) -> Vec<Signal> {
        let mut v: Vec<Signal> = (0..self.axes).map(|k| Signal::Current(k as u8)).collect();
        v.extend((0..self.axes).map(|k| Signal::AxisForce(k as u8)));
        v.extend([Signal::DiskForce(Axis::X), Signal::DiskForce(Axis::Y)]);
        for t in 0..self.touchdowns as u8 {
            v.extend([
                Signal::TouchdownForce(t, Axis::X),
                Signal::TouchdownForce(t, Axis::Y),
            ]);
        }
        v.push(Signal::Gravity);
        v
    }

    /// The outputs, in row order.
    pub fn outputs(&self) -> Vec<Signal> {
        let mut v: Vec<Signal> = (0..self.sensors).map(|k| Signal::Sensor(k as u8)).collect();
        v.extend((0..self.axes).map(|k| Signal::CoilCurrent(k as u8)));
        for t in 0..self.touchdowns as u8 {
            v.extend([
                Signal::TouchdownPosition(t, Axis::X),
                Signal::TouchdownPosition(t, Axis::Y),
            ]);
        }
        for t in 0..self.touchdowns as u8 {
            v.extend([
                Signal::TouchdownVelocity(t, Axis::X),
                Signal::TouchdownVelocity(t, Axis::Y),
            ]);
        }
        v.extend((0..self.axes).map(|k| Signal::AmbForcePosition(k as u8)));
        v
    }
}

impl Lti {
    /// The step model of `model` (built with [`crate::mechanical::Supports::Supported`] for
    /// the linear AMB, [`crate::mechanical::Supports::BushingOnly`] for the force law).
    /// `linear_amb` couples the amplifier currents to the force `K_i i`.
    pub fn for_step(
        model: &MechanicalModel,
        rig: &Rig,
        linear_amb: bool,
    ) -> Result<Self, LtiError> {
        let mech = Self::mechanical(model)?;
        let m = model.dof_count();
        let n = 2 * m;
        let layout = StepLayout::of(model);
        let axes = rig.spec.amb_axes();
        let ns = n + layout.axes;
        let m_inv = model
            .mass
            .clone()
            .try_inverse()
            .ok_or(LtiError::SingularMass)?;

        let mut a0 = DMatrix::zeros(ns, ns);
        a0.view_mut((0, 0), (n, n)).copy_from(&mech.a0);
        let mut a_speed = DMatrix::zeros(ns, ns);
        a_speed.view_mut((0, 0), (n, n)).copy_from(&mech.a_speed);
        let mut b = DMatrix::zeros(ns, layout.input_count());
        for (k, (axis, channel)) in axes.iter().zip(&model.axes).enumerate() {
            let wa = std::f64::consts::TAU * axis.amplifier_bandwidth_hz;
            let amp = n + k;
            a0[(amp, amp)] = -wa;
            b[(amp, layout.current(k))] = wa;
            let amb = &m_inv * model.channel_row(channel).transpose();
            if linear_amb {
                a0.view_mut((m, amp), (m, 1))
                    .copy_from(&(&amb * axis.current_stiffness_n_per_a));
            }
            b.view_mut((m, layout.amb_force(k)), (m, 1)).copy_from(&amb);
        }
        for a in [Axis::X, Axis::Y] {
            b.view_mut((m, layout.disk_force(a)), (m, 1))
                .copy_from(&(&m_inv * model.translation_row(Location::Unbalance, a)?.transpose()));
            for (t, &point) in model.touchdowns.iter().enumerate() {
                b.view_mut((m, layout.touchdown_force(t, a)), (m, 1))
                    .copy_from(&(&m_inv * model.point_row(point, a).transpose()));
            }
        }
        b.view_mut((m, layout.gravity()), (m, 1))
            .copy_from(&(&m_inv * &model.gravity_load_per_m_per_s2));

        let outputs = layout.outputs();
        let mut c = DMatrix::zeros(outputs.len(), ns);
        for (row, sig) in outputs.iter().enumerate() {
            match *sig {
                Signal::Sensor(k) => c
                    .view_mut((row, 0), (1, m))
                    .copy_from(&model.channel_row(&model.sensors[usize::from(k)])),
                Signal::TouchdownPosition(t, a) => c
                    .view_mut((row, 0), (1, m))
                    .copy_from(&model.point_row(model.touchdowns[usize::from(t)], a)),
                Signal::TouchdownVelocity(t, a) => c
                    .view_mut((row, m), (1, m))
                    .copy_from(&model.point_row(model.touchdowns[usize::from(t)], a)),
                Signal::AmbForcePosition(k) => c
                    .view_mut((row, 0), (1, m))
                    .copy_from(&model.channel_row(&model.axes[usize::from(k)])),
                Signal::CoilCurrent(k) => c[(row, n + usize::from(k))] = 1.0,
                _ => unreachable!("StepLayout::outputs lists outputs only"),
            }
        }
        Ok(Lti {
            a0,
            a_speed,
            b,
            d: DMatrix::zeros(outputs.len(), layout.input_count()),
            c,
            inputs: layout.inputs(),
            outputs,
            mechanical: model.clone(),
        })
    }
}
