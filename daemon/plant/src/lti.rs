//! Continuous-time state-space models of the rig: the mechanical model alone, the open loop
//! (current command → amplifier → `K_i` force → sensor), and the loop closed by a controller.
//!
//! `ẋ = (A₀ + Ω A_Ω) x + B u`, `y = C x + D u`: the speed `Ω` (rad/s) enters only through the
//! gyroscopic part `A_Ω`. The first `2m` states are always the mechanical `[q, q̇]`.

use std::fmt;
use std::str::FromStr;

use nalgebra::{Complex, DMatrix, DVector};

use crate::controller_spec::{ControllerSpec, SisoStateSpace};
use crate::mechanical::{Axis, Location, MechanicalModel, ModelError};
use crate::rig::Rig;

/// A named input or output of a state-space model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Signal {
    /// Input: AMB control current command (open loop) or a current injected on top of the
    /// controller's command (closed loop, like the rig analyser's sine sweep), A.
    AmbCurrent(Axis),
    /// Input: a force at the unbalance plane (the disk), N.
    DiskForce(Axis),
    /// Input: a force at the AMB force centre, N (the mechanical model's actuator input).
    AmbForce(Axis),
    /// Output: displacement at the AMB sensor, m.
    AmbSensor(Axis),
    /// Output: displacement at the disk probes, m.
    DiskProbe(Axis),
    /// Output: the coil control current delivered by the amplifier, A.
    CoilCurrent(Axis),
    /// Input: a force at the touchdown bearing's station, N.
    TouchdownForce(Axis),
    /// Input: gravity along −y, m/s² (the rig's `gravity_m_per_s2`).
    Gravity,
    /// Output: displacement at the touchdown bearing's station, m.
    TouchdownPosition(Axis),
    /// Output: velocity at the touchdown bearing's station, m/s.
    TouchdownVelocity(Axis),
    /// Output: displacement at the AMB force centre (the gap the force law sees), m.
    AmbForcePosition(Axis),
}

impl Signal {
    /// Every signal, for listing names in messages.
    pub const ALL: [Signal; 21] = [
        Signal::AmbCurrent(Axis::X),
        Signal::AmbCurrent(Axis::Y),
        Signal::DiskForce(Axis::X),
        Signal::DiskForce(Axis::Y),
        Signal::AmbForce(Axis::X),
        Signal::AmbForce(Axis::Y),
        Signal::AmbSensor(Axis::X),
        Signal::AmbSensor(Axis::Y),
        Signal::DiskProbe(Axis::X),
        Signal::DiskProbe(Axis::Y),
        Signal::CoilCurrent(Axis::X),
        Signal::CoilCurrent(Axis::Y),
        Signal::TouchdownForce(Axis::X),
        Signal::TouchdownForce(Axis::Y),
        Signal::Gravity,
        Signal::TouchdownPosition(Axis::X),
        Signal::TouchdownPosition(Axis::Y),
        Signal::TouchdownVelocity(Axis::X),
        Signal::TouchdownVelocity(Axis::Y),
        Signal::AmbForcePosition(Axis::X),
        Signal::AmbForcePosition(Axis::Y),
    ];

    /// SI unit of the signal.
    pub fn unit(self) -> &'static str {
        match self {
            Signal::AmbCurrent(_) | Signal::CoilCurrent(_) => "A",
            Signal::DiskForce(_) | Signal::AmbForce(_) | Signal::TouchdownForce(_) => "N",
            Signal::AmbSensor(_)
            | Signal::DiskProbe(_)
            | Signal::TouchdownPosition(_)
            | Signal::AmbForcePosition(_) => "m",
            Signal::TouchdownVelocity(_) => "m/s",
            Signal::Gravity => "m/s^2",
        }
    }
}

impl fmt::Display for Signal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (name, axis) = match self {
            Signal::Gravity => return write!(f, "gravity"),
            Signal::AmbCurrent(a) => ("amb-current", a),
            Signal::DiskForce(a) => ("disk-force", a),
            Signal::AmbForce(a) => ("amb-force", a),
            Signal::AmbSensor(a) => ("amb-sensor", a),
            Signal::DiskProbe(a) => ("disk-probe", a),
            Signal::CoilCurrent(a) => ("coil-current", a),
            Signal::TouchdownForce(a) => ("touchdown-force", a),
            Signal::TouchdownPosition(a) => ("touchdown-position", a),
            Signal::TouchdownVelocity(a) => ("touchdown-velocity", a),
            Signal::AmbForcePosition(a) => ("amb-force-position", a),
        };
        let axis = match axis {
            Axis::X => "x",
            Axis::Y => "y",
        };
        write!(f, "{name}-{axis}")
    }
}

impl FromStr for Signal {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Signal::ALL
            .into_iter()
            .find(|sig| sig.to_string() == s)
            .ok_or_else(|| {
                let names: Vec<String> = Signal::ALL.iter().map(|s| s.to_string()).collect();
                format!("unknown signal `{s}`; expected one of {}", names.join(", "))
            })
    }
}

/// Errors of building or using a state-space model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LtiError {
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("the mass matrix is singular")]
    SingularMass,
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
    /// The mechanical model alone: states `[q, q̇]`, force inputs at the disk and the AMB,
    /// displacement outputs.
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

        let inputs = vec![
            Signal::AmbForce(Axis::X),
            Signal::AmbForce(Axis::Y),
            Signal::DiskForce(Axis::X),
            Signal::DiskForce(Axis::Y),
        ];
        let mut b = DMatrix::zeros(2 * m, inputs.len());
        for (j, sig) in inputs.iter().enumerate() {
            let (loc, axis) = match *sig {
                Signal::AmbForce(a) => (Location::AmbForce, a),
                Signal::DiskForce(a) => (Location::Unbalance, a),
                _ => unreachable!("only force inputs are listed above"),
            };
            let t = model.translation_row(loc, axis)?;
            b.view_mut((m, j), (m, 1))
                .copy_from(&(&m_inv * t.transpose()));
        }
        let outputs = vec![
            Signal::AmbSensor(Axis::X),
            Signal::AmbSensor(Axis::Y),
            Signal::DiskProbe(Axis::X),
            Signal::DiskProbe(Axis::Y),
        ];
        let mut c = DMatrix::zeros(outputs.len(), 2 * m);
        for (i, sig) in outputs.iter().enumerate() {
            let (loc, axis) = match *sig {
                Signal::AmbSensor(a) => (Location::AmbSensor, a),
                Signal::DiskProbe(a) => (Location::DiskProbe, a),
                _ => unreachable!("only displacement outputs are listed above"),
            };
            c.view_mut((i, 0), (1, m))
                .copy_from(&model.translation_row(loc, axis)?);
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

    /// The open loop of the thesis (eq. 3.12): current commands through first-order amplifiers
    /// (`i̇ = ω_a (u − i)`) to the force `K_i i` at the AMB force centre. Inputs: the current
    /// commands and the disk forces; outputs: sensors, disk probes and the coil currents.
    pub fn open_loop(model: &MechanicalModel, rig: &Rig) -> Result<Self, LtiError> {
        let mech = Self::mechanical(model)?;
        let n = mech.a0.nrows();
        let wa = std::f64::consts::TAU * rig.spec.amplifier.bandwidth_hz;
        let ki = rig.spec.amb.current_stiffness_n_per_a;
        let ns = n + 2;
        let mut a0 = DMatrix::zeros(ns, ns);
        a0.view_mut((0, 0), (n, n)).copy_from(&mech.a0);
        let mut a_speed = DMatrix::zeros(ns, ns);
        a_speed.view_mut((0, 0), (n, n)).copy_from(&mech.a_speed);
        let inputs = vec![
            Signal::AmbCurrent(Axis::X),
            Signal::AmbCurrent(Axis::Y),
            Signal::DiskForce(Axis::X),
            Signal::DiskForce(Axis::Y),
        ];
        let mut b = DMatrix::zeros(ns, inputs.len());
        for (k, axis) in [Axis::X, Axis::Y].into_iter().enumerate() {
            let col = mech.input_index(Signal::AmbForce(axis))?;
            let amp = n + k;
            a0.view_mut((0, amp), (n, 1))
                .copy_from(&(mech.b.column(col) * ki));
            a0[(amp, amp)] = -wa;
            b[(amp, k)] = wa;
            let disk = mech.input_index(Signal::DiskForce(axis))?;
            b.view_mut((0, 2 + k), (n, 1))
                .copy_from(&mech.b.column(disk));
        }
        let mut outputs = mech.outputs.clone();
        outputs.push(Signal::CoilCurrent(Axis::X));
        outputs.push(Signal::CoilCurrent(Axis::Y));
        let mut c = DMatrix::zeros(outputs.len(), ns);
        c.view_mut((0, 0), (mech.c.nrows(), n)).copy_from(&mech.c);
        c[(mech.c.nrows(), n)] = 1.0;
        c[(mech.c.nrows() + 1, n + 1)] = 1.0;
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

    /// The open loop closed by `controller` on both axes: `u = w − G(s) y_sensor`, with `w`
    /// the injected current (the `AmbCurrent` inputs keep their names).
    pub fn closed_loop(
        model: &MechanicalModel,
        rig: &Rig,
        controller: &ControllerSpec,
    ) -> Result<Self, LtiError> {
        let mut lti = Self::open_loop(model, rig)?;
        for axis in [Axis::X, Axis::Y] {
            let ss = controller.axis(axis).state_space(controller.total_gain);
            lti = lti.with_feedback(&ss, Signal::AmbSensor(axis), Signal::AmbCurrent(axis))?;
        }
        Ok(lti)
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
