//! From a controller file (`rotorhil-plant`'s `ControllerSpec`, thesis units) to the reference
//! controller (`rotorhil-controller`, SI, discretised at the plant's step).

use rotorhil_controller::{AxisDesign, Controller, DesignError, OutputLimits};
use rotorhil_plant::controller_spec::{AxisController, ControllerSpec};
use rotorhil_protocol::v2::{self, Manifest};

/// The SI design of one axis of a controller file.
pub fn axis_design(axis: &AxisController, total_gain: f64) -> AxisDesign {
    let g = axis.si_gains(total_gain);
    AxisDesign {
        kp_a_per_m: g.kp_a_per_m,
        kd_a_s_per_m: g.kd_a_s_per_m,
        ki_a_per_m_s: g.ki_a_per_m_s,
        lowpass_hz: axis.lowpass_hz,
        lowpass_damping_ratio: axis.lowpass_damping_ratio,
        notch_hz: axis.notch_hz,
        notch_damping_ratio: axis.notch_damping_ratio,
    }
}

/// The reference controller of `spec`, sampled at `step_s`, with its output clamped to
/// `±max_current_a` (the amplifier's control-current range).
pub fn reference_controller(
    spec: &ControllerSpec,
    step_s: f64,
    max_current_a: f64,
) -> Result<Controller, DesignError> {
    Controller::new(
        &axis_design(&spec.x, spec.total_gain),
        &axis_design(&spec.y, spec.total_gain),
        step_s,
        OutputLimits::symmetric(max_current_a),
    )
}

/// The reference controller of `spec` for every current axis of `manifest`, in its axis order
/// (decentralised: one controller per axis): each axis's own `[axis.<name>]` section if the
/// file has one, else `[x]` or `[y]` by the axis's direction ([`ControllerSpec::for_axis`]),
/// sampled at `step_s` and clamped to `±max_current_a`.
pub fn reference_axes(
    spec: &ControllerSpec,
    manifest: &Manifest,
    step_s: f64,
    max_current_a: f64,
) -> Result<Vec<rotorhil_controller::AxisController>, String> {
    manifest
        .axes()
        .iter()
        .map(|a| {
            let name = v2::name_str(&a.name);
            let design = axis_design(spec.for_axis(name, a.angle_rad), spec.total_gain);
            rotorhil_controller::AxisController::new(
                &design,
                step_s,
                OutputLimits::symmetric(max_current_a),
            )
            .map_err(|e| format!("axis {name}: {e}"))
        })
        .collect()
}
