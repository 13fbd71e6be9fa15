//! Continuous-time state-space models of the rig: the mechanical model alone, the open loop
//! (current command → amplifier → `K_i` force → sensor), and the loop closed by a controller.
//!
//! `ẋ = (A₀ + Ω A_Ω) x + B u`, `y = C x + D u`: the speed `Ω` (rad/s) enters only through the
//! gyroscopic part `A_Ω`. The first `2m` states are always the mechanical `[q, q̇]`.

use std::fmt;

use nalgebra::{Complex, DMatrix, DVector};

use crate::controller_spec::{ControllerSpec, SisoStateSpace};
use crate::mechanical::{Axis, Location, MechanicalModel, ModelError};
use crate::rig::Rig;

/// A named input or output of a state-space model. Sensors and AMB axes are numbered in rig
/// order ([`crate::rig::RigSpec::sensor_channels`], [`crate::rig::RigSpec::amb_axes`]);
/// [`Lti::signal_name`] names them by the rig's names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Signal {
    /// Input: the current command of AMB axis `k` (open loop) or a current injected on top of
    /// the controller's command (closed loop, like the rig analyser's sine sweep), A.
    Current(u8),
    /// Input: a force at the (first) unbalance plane (the RK-4 disk), N.
    DiskForce(Axis),
    /// Input: a force at AMB axis `k`'s force centre along its direction, N (the mechanical
    /// model's actuator input).
    AxisForce(u8),
    /// Output: displacement read by sensor `k` along its direction, m.
    Sensor(u8),
    /// Output: the coil control current of AMB axis `k` delivered by its amplifier, A.
    CoilCurrent(u8),
    /// Input: a force at touchdown bearing `t`'s station (rig order), N.
    TouchdownForce(u8, Axis),
    /// Input: gravity along −y, m/s² (the rig's `gravity_m_per_s2`).
    Gravity,
    /// Output: displacement at touchdown bearing `t`'s station, m.
    TouchdownPosition(u8, Axis),
    /// Output: velocity at touchdown bearing `t`'s station, m/s.
    TouchdownVelocity(u8, Axis),
    /// Output: displacement of AMB axis `k`'s force centre along its direction (the gap the
    /// force law sees), m.
    AmbForcePosition(u8),
}

impl Signal {
    /// SI unit of the signal.
    pub fn unit(self) -> &'static str {
        match self {
            Signal::Current(_) | Signal::CoilCurrent(_) => "A",
            Signal::DiskForce(_) | Signal::AxisForce(_) | Signal::TouchdownForce(..) => "N",
            Signal::Sensor(_) | Signal::TouchdownPosition(..) | Signal::AmbForcePosition(_) => "m",
            Signal::TouchdownVelocity(..) => "m/s",
            Signal::Gravity => "m/s^2",
        }
    }
}

/// The rig-free name: channels by number (`sensor-2`, `current-0`); [`Lti::signal_name`] gives
/// the rig's names.
impl fmt::Display for Signal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Signal::Gravity => write!(f, "gravity"),
            Signal::Current(k) => write!(f, "current-{k}"),
            Signal::AxisForce(k) => write!(f, "force-{k}"),
            Signal::Sensor(k) => write!(f, "sensor-{k}"),
            Signal::CoilCurrent(k) => write!(f, "coil-current-{k}"),
            Signal::AmbForcePosition(k) => write!(f, "amb-force-position-{k}"),
            Signal::DiskForce(a) => write!(f, "disk-force-{}", axis_name(*a)),
            Signal::TouchdownForce(t, a) => write!(f, "touchdown-{t}-force-{}", axis_name(*a)),
            Signal::TouchdownPosition(t, a) => {
                write!(f, "touchdown-{t}-position-{}", axis_name(*a))
            }
            Signal::TouchdownVelocity(t, a) => {
                write!(f, "touchdown-{t}-velocity-{}", axis_name(*a))
            }
        }
    }
}

fn axis_name(a: Axis) -> &'static str {
    match a {
        Axis::X => "x",
        Axis::Y => "y",
    }
}

/// Errors of building or using a state-space model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LtiError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("the mass matrix is singular")]
    SingularMass,
    /// A model of the time-domain plant asked of a rig whose layout it does not step.
    #[error("{0}")]
    Layout(String),
    #[error("this model has no {kind} `{signal}`; it has {available}")]
    NoSuchSignal {
        kind: &'static str,
        signal: Signal,
        available: String,
    },
}

/// A speed-dependent linear state-space model with named inputs and outputs.
#[derive(Debug, Clone, PartialEq)]
pub struct Lti {
    pub a0: DMatrix<f64>,
    pub a_speed: DMatrix<f64>,
    pub b: DMatrix<f64>,
    pub c: DMatrix<f64>,
    pub d: DMatrix<f64>,
    pub inputs: Vec<Signal>,
    pub outputs: Vec<Signal>,
    /// The mechanical model behind the first `2m` states.
    pub mechanical: MechanicalModel,
}

impl Lti {
    /// The mechanical model alone: states `[q, q̇]`, force inputs along every AMB axis and at
    /// the (first) unbalance plane, one displacement output per sensor (rig order).
    pub fn mechanical(model: &MechanicalModel) -> Result<Self, LtiError> {
        let m = model.dof_count();
        let m_inv = model
            .mass
            .clone()
            .try_inverse()
            .ok_or(LtiError::SingularMass)?;
        let mut a0 = DMatrix::zeros(2 * m, 2 * m);
        a0.view_mut((0, m), (m, m))
            .copy_from(&DMatrix::identity(m, m));
        a0.view_mut((m, 0), (m, m))
            .copy_from(&(-&m_inv * &model.stiffness));
        a0.view_mut((m, m), (m, m))
            .copy_from(&(-&m_inv * &model.damping));
        let mut a_speed = DMatrix::zeros(2 * m, 2 * m);
        a_speed
            .view_mut((m, m), (m, m))
            .copy_from(&(-&m_inv * &model.gyroscopic));

        let mut inputs: Vec<Signal> = (0..model.axes.len())
            .map(|k| Signal::AxisForce(k as u8))
            .collect();
        let disk = model.point_of(Location::Unbalance).is_ok();
        if disk {
            inputs.extend([Signal::DiskForce(Axis::X), Signal::DiskForce(Axis::Y)]);
        }
        let mut b = DMatrix::zeros(2 * m, inputs.len());
        for (j, sig) in inputs.iter().enumerate() {
            let t = match *sig {
                Signal::AxisForce(k) => model.channel_row(&model.axes[usize::from(k)]),
                Signal::DiskForce(a) => model.translation_row(Location::Unbalance, a)?,
                _ => unreachable!("only force inputs are listed above"),
            };
            b.view_mut((m, j), (m, 1))
                .copy_from(&(&m_inv * t.transpose()));
        }
        let outputs: Vec<Signal> = (0..model.sensors.len())
            .map(|k| Signal::Sensor(k as u8))
            .collect();
        let mut c = DMatrix::zeros(outputs.len(), 2 * m);
        for (i, sensor) in model.sensors.iter().enumerate() {
            c.view_mut((i, 0), (1, m))
                .copy_from(&model.channel_row(sensor));
        }
        let d = DMatrix::zeros(outputs.len(), inputs.len());
        Ok(Lti {
            a0,
            a_speed,
            b,
            c,
            d,
            inputs,
            outputs,
            mechanical: model.clone(),
        })
    }

    /// The open loop of the thesis (eq. 3.12), for every AMB axis: current commands through
    /// first-order amplifiers (`i̇ = ω_a (u − i)`) to the force `K_i i` along the axis at its
    /// AMB's force centre. Inputs: the current commands (axis order) and the disk forces;
    /// outputs: the sensors (rig order) and the coil currents (axis order).
    pub fn open_loop(model: &MechanicalModel, rig: &Rig) -> Result<Self, LtiError> {
        let mech = Self::mechanical(model)?;
        let n = mech.a0.nrows();
        let axes = rig.spec.amb_axes();
        let na = axes.len();
        let ns = n + na;
        let mut a0 = DMatrix::zeros(ns, ns);
        a0.view_mut((0, 0), (n, n)).copy_from(&mech.a0);
        let mut a_speed = DMatrix::zeros(ns, ns);
        a_speed.view_mut((0, 0), (n, n)).copy_from(&mech.a_speed);
        let mut inputs: Vec<Signal> = (0..na).map(|k| Signal::Current(k as u8)).collect();
        let disk_inputs: Vec<Signal> = mech
            .inputs
            .iter()
            .copied()
            .filter(|s| matches!(s, Signal::DiskForce(_)))
            .collect();
        inputs.extend(&disk_inputs);
        let mut b = DMatrix::zeros(ns, inputs.len());
        for (k, axis) in axes.iter().enumerate() {
            let wa = std::f64::consts::TAU * axis.amplifier_bandwidth_hz;
            let col = mech.input_index(Signal::AxisForce(k as u8))?;
            let amp = n + k;
            a0.view_mut((0, amp), (n, 1))
                .copy_from(&(mech.b.column(col) * axis.current_stiffness_n_per_a));
            a0[(amp, amp)] = -wa;
            b[(amp, k)] = wa;
        }
        for (j, sig) in disk_inputs.iter().enumerate() {
            let disk = mech.input_index(*sig)?;
            b.view_mut((0, na + j), (n, 1))
                .copy_from(&mech.b.column(disk));
        }
        let mut outputs = mech.outputs.clone();
        outputs.extend((0..na).map(|k| Signal::CoilCurrent(k as u8)));
        let mut c = DMatrix::zeros(outputs.len(), ns);
        c.view_mut((0, 0), (mech.c.nrows(), n)).copy_from(&mech.c);
        for k in 0..na {
            c[(mech.c.nrows() + k, n + k)] = 1.0;
        }
        let d = DMatrix::zeros(outputs.len(), inputs.len());
        Ok(Lti {
            a0,
            a_speed,
            b,
            c,
            d,
            inputs,
            outputs,
            mechanical: mech.mechanical,
        })
    }

    /// The open loop closed by `controller`, decentralised: each AMB axis `k` (axis order) has
    /// its own section of the controller ([`ControllerSpec::for_axis`]) from its own position
    /// sensor, `u_k = w_k − G_k(s) y_sensor(k)`, with `w` the injected current (the `Current`
    /// inputs keep their names).
    pub fn closed_loop(
        model: &MechanicalModel,
        rig: &Rig,
        controller: &ControllerSpec,
    ) -> Result<Self, LtiError> {
        let mut lti = Self::open_loop(model, rig)?;
        for (k, axis) in rig.spec.amb_axes().iter().enumerate() {
            let ss = controller
                .for_axis(&axis.name, axis.angle_rad)
                .state_space(controller.total_gain);
            lti = lti.with_feedback(
                &ss,
                Signal::Sensor(axis.sensor as u8),
                Signal::Current(k as u8),
            )?;
        }
        Ok(lti)
    }

    /// The rig's name of a signal of this model: a sensor by its name (`disk_x`), an AMB axis
    /// by its axis name (`current-amb_x`, `coil-current-amb_x`, `force-amb_x`), the others by
    /// their rig-free name.
    pub fn signal_name(&self, signal: Signal) -> String {
        let m = &self.mechanical;
        let axis = |k: u8| m.axes.get(usize::from(k)).map(|c| c.name.clone());
        let named = match signal {
            Signal::Sensor(k) => m.sensors.get(usize::from(k)).map(|c| c.name.clone()),
            Signal::Current(k) => axis(k).map(|n| format!("current-{n}")),
            Signal::CoilCurrent(k) => axis(k).map(|n| format!("coil-current-{n}")),
            Signal::AxisForce(k) => axis(k).map(|n| format!("force-{n}")),
            _ => None,
        };
        named.unwrap_or_else(|| signal.to_string())
    }

    /// The input or output of this model called `name` (its [`Lti::signal_name`] or rig-free
    /// name). The names of the first version are accepted for the thesis rig's channels:
    /// `amb-sensor-x` (`amb_x`), `disk-probe-x` (`disk_x`), `amb-current-x`
    /// (`current-amb_x`), `coil-current-x`, `amb-force-x`, and their `-y`.
    pub fn signal_by_name(&self, name: &str) -> Result<Signal, String> {
        let alias = match name {
            "amb-sensor-x" => "amb_x".to_owned(),
            "amb-sensor-y" => "amb_y".to_owned(),
            "disk-probe-x" => "disk_x".to_owned(),
            "disk-probe-y" => "disk_y".to_owned(),
            other => match other.strip_suffix("-x").or(other.strip_suffix("-y")) {
                Some(base @ ("amb-current" | "coil-current" | "amb-force")) => {
                    let axis = format!("amb_{}", &other[other.len() - 1..]);
                    match base {
                        "amb-current" => format!("current-{axis}"),
                        "coil-current" => format!("coil-current-{axis}"),
                        _ => format!("force-{axis}"),
                    }
                }
                _ => other.to_owned(),
            },
        };
        self.inputs
            .iter()
            .chain(&self.outputs)
            .copied()
            .find(|&s| self.signal_name(s) == alias || s.to_string() == alias)
            .ok_or_else(|| {
                let names = |l: &[Signal]| {
                    l.iter()
                        .map(|&s| self.signal_name(s))
                        .collect::<Vec<_>>()
                        .join(", ")
                };
                format!(
                    "unknown signal `{name}`; inputs: {}; outputs: {}",
                    names(&self.inputs),
                    names(&self.outputs)
                )
            })
    }

    /// Negative feedback `input = w − K(s) · output` around a plant with no feedthrough from
    /// `input` to `output`; the controller's states are appended.
    pub fn with_feedback(
        &self,
        k: &SisoStateSpace,
        output: Signal,
        input: Signal,
    ) -> Result<Self, LtiError> {
        let o = self.output_index(output)?;
        let i = self.input_index(input)?;
        let n = self.a0.nrows();
        let nc = k.a.nrows();
        let c_o = self.c.row(o).into_owned();
        let b_i = self.b.column(i).into_owned();
        let mut a0 = DMatrix::zeros(n + nc, n + nc);
        a0.view_mut((0, 0), (n, n))
            .copy_from(&(&self.a0 - &b_i * &c_o * k.d));
        a0.view_mut((0, n), (n, nc)).copy_from(&(-&b_i * &k.c));
        a0.view_mut((n, 0), (nc, n)).copy_from(&(&k.b * &c_o));
        a0.view_mut((n, n), (nc, nc)).copy_from(&k.a);
        let mut a_speed = DMatrix::zeros(n + nc, n + nc);
        a_speed.view_mut((0, 0), (n, n)).copy_from(&self.a_speed);
        let mut b = DMatrix::zeros(n + nc, self.b.ncols());
        b.view_mut((0, 0), (n, self.b.ncols())).copy_from(&self.b);
        let mut c = DMatrix::zeros(self.c.nrows(), n + nc);
        c.view_mut((0, 0), (self.c.nrows(), n)).copy_from(&self.c);
        Ok(Lti {
            a0,
            a_speed,
            b,
            c,
            d: self.d.clone(),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            mechanical: self.mechanical.clone(),
        })
    }

    /// Number of states.
    pub fn state_count(&self) -> usize {
        self.a0.nrows()
    }

    /// The system matrix at speed `speed_rad_per_s`.
    pub fn a(&self, speed_rad_per_s: f64) -> DMatrix<f64> {
        &self.a0 + &self.a_speed * speed_rad_per_s
    }

    /// Column of `B` for a named input.
    pub fn input_index(&self, signal: Signal) -> Result<usize, LtiError> {
        index_of(&self.inputs, signal, "input")
    }

    /// Row of `C` for a named output.
    pub fn output_index(&self, signal: Signal) -> Result<usize, LtiError> {
        index_of(&self.outputs, signal, "output")
    }

    /// The frequency response `y/u` from `input` to `output` at each frequency (Hz).
    pub fn frequency_response(
        &self,
        input: Signal,
        output: Signal,
        speed_rad_per_s: f64,
        frequencies_hz: &[f64],
    ) -> Result<Vec<Complex<f64>>, LtiError> {
        let i = self.input_index(input)?;
        let o = self.output_index(output)?;
        let a = self.a(speed_rad_per_s).map(|v| Complex::new(v, 0.0));
        let b: DVector<Complex<f64>> = self.b.column(i).map(|v| Complex::new(v, 0.0));
        let c = self.c.row(o).map(|v| Complex::new(v, 0.0));
        let n = a.nrows();
        Ok(frequencies_hz
            .iter()
            .map(|&f| {
                let s = Complex::new(0.0, std::f64::consts::TAU * f);
                let m = DMatrix::<Complex<f64>>::identity(n, n) * s - &a;
                match m.lu().solve(&b) {
                    Some(x) => (&c * x)[0] + self.d[(o, i)],
                    // A pole exactly on the imaginary axis at this frequency.
                    None => Complex::new(f64::INFINITY, 0.0),
                }
            })
            .collect())
    }
}

impl Lti {
    /// Position of `signal` in a list of inputs or outputs (`kind` names which, for the error).
    pub fn signal_index(
        list: &[Signal],
        signal: Signal,
        kind: &'static str,
    ) -> Result<usize, LtiError> {
        index_of(list, signal, kind)
    }
}

fn index_of(list: &[Signal], signal: Signal, kind: &'static str) -> Result<usize, LtiError> {
    list.iter()
        .position(|&s| s == signal)
        .ok_or_else(|| LtiError::NoSuchSignal {
            kind,
            signal,
            available: list
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", "),
        })
}
