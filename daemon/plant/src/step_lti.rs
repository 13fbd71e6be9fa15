//! The linear part of the plant the daemon steps, as one state-space model.
//!
//! States `[q, q̇, i_x, i_y]`: the mechanical model and the two amplifier currents
//! (`i̇ = ω_a (u − i)`). With the linear AMB the force `K_i i` and the stiffness `K_x` are inside
//! the model; with the force law they are not, and the force enters as a held input. Every
//! other nonlinear or external force (unbalance, touchdown contact, gravity) is a held input too,
//! so one exact zero-order-hold discretisation covers the whole linear part.

use nalgebra::DMatrix;

use crate::lti::{Lti, LtiError, Signal};
use crate::mechanical::{Axis, Location, MechanicalModel, ModelError};
use crate::rig::Rig;

/// Inputs of the step model, in column order.
pub const STEP_INPUTS: [Signal; 9] = [
    Signal::Current(0),
    Signal::Current(1),
    Signal::AxisForce(0),
    Signal::AxisForce(1),
    Signal::DiskForce(Axis::X),
    Signal::DiskForce(Axis::Y),
    Signal::TouchdownForce(Axis::X),
    Signal::TouchdownForce(Axis::Y),
    Signal::Gravity,
];

/// Outputs of the step model, in row order.
pub const STEP_OUTPUTS: [Signal; 12] = [
    Signal::Sensor(0),
    Signal::Sensor(1),
    Signal::Sensor(2),
    Signal::Sensor(3),
    Signal::CoilCurrent(0),
    Signal::CoilCurrent(1),
    Signal::TouchdownPosition(Axis::X),
    Signal::TouchdownPosition(Axis::Y),
    Signal::TouchdownVelocity(Axis::X),
    Signal::TouchdownVelocity(Axis::Y),
    Signal::AmbForcePosition(Axis::X),
    Signal::AmbForcePosition(Axis::Y),
];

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
        let ns = n + 2;
        // The thesis layout (also checked by `Plant::new`): one AMB, its axes x and y.
        rig.spec.has_thesis_layout().map_err(LtiError::Layout)?;
        let amb = rig
            .spec
            .amb(0)
            .ok_or(ModelError::NoSuchLocation(Location::AmbForce))?;
        let wa = std::f64::consts::TAU * amb.amplifier.bandwidth_hz;
        let ki = amb.current_stiffness_n_per_a;
        let m_inv = model
            .mass
            .clone()
            .try_inverse()
            .ok_or(LtiError::SingularMass)?;

        let mut a0 = DMatrix::zeros(ns, ns);
        a0.view_mut((0, 0), (n, n)).copy_from(&mech.a0);
        let mut a_speed = DMatrix::zeros(ns, ns);
        a_speed.view_mut((0, 0), (n, n)).copy_from(&mech.a_speed);
        let mut b = DMatrix::zeros(ns, STEP_INPUTS.len());
        let force_column = |loc: Location, axis: Axis| -> Result<_, LtiError> {
            Ok(&m_inv * model.translation_row(loc, axis)?.transpose())
        };
        for (k, axis) in [Axis::X, Axis::Y].into_iter().enumerate() {
            let amp = n + k;
            a0[(amp, amp)] = -wa;
            b[(amp, k)] = wa;
            let amb = force_column(Location::AmbForce, axis)?;
            if linear_amb {
                a0.view_mut((m, amp), (m, 1)).copy_from(&(&amb * ki));
            }
            b.view_mut((m, 2 + k), (m, 1)).copy_from(&amb);
            b.view_mut((m, 4 + k), (m, 1))
                .copy_from(&force_column(Location::Unbalance, axis)?);
            b.view_mut((m, 6 + k), (m, 1))
                .copy_from(&force_column(Location::Touchdown, axis)?);
        }
        b.view_mut((m, 8), (m, 1))
            .copy_from(&(&m_inv * &model.gravity_load_per_m_per_s2));

        let mut c = DMatrix::zeros(STEP_OUTPUTS.len(), ns);
        for (row, sig) in STEP_OUTPUTS.iter().enumerate() {
            match *sig {
                Signal::Sensor(k) => c.view_mut((row, 0), (1, m)).copy_from(
                    &model.channel_row(model.sensors.get(usize::from(k)).ok_or(
                        LtiError::NoSuchSignal {
                            kind: "sensor",
                            signal: *sig,
                            available: format!("{} sensors", model.sensors.len()),
                        },
                    )?),
                ),
                Signal::TouchdownPosition(a) => c
                    .view_mut((row, 0), (1, m))
                    .copy_from(&model.translation_row(Location::Touchdown, a)?),
                Signal::TouchdownVelocity(a) => c
                    .view_mut((row, m), (1, m))
                    .copy_from(&model.translation_row(Location::Touchdown, a)?),
                Signal::AmbForcePosition(a) => c
                    .view_mut((row, 0), (1, m))
                    .copy_from(&model.translation_row(Location::AmbForce, a)?),
                Signal::CoilCurrent(k) => c[(row, n + usize::from(k))] = 1.0,
                _ => unreachable!("STEP_OUTPUTS lists outputs only"),
            }
        }
        Ok(Lti {
            a0,
            a_speed,
            b,
            d: DMatrix::zeros(STEP_OUTPUTS.len(), STEP_INPUTS.len()),
            c,
            inputs: STEP_INPUTS.to_vec(),
            outputs: STEP_OUTPUTS.to_vec(),
            mechanical: model.clone(),
        })
    }
}
