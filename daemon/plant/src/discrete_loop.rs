//! The loop the daemon actually steps, as one linear discrete-time system: the plant's exact
//! zero-order hold at the rig's step, each axis closed by the controller's own discrete
//! recursion ([`rotorhil_controller::AxisController::linear_model`]), and the input delay of
//! `d` steps between a sensor frame and the step its command is applied to.
//!
//! At step `k` the loop senses `y_k = C x_k`, the controller answers `c_k`, and the plant steps
//! with `u_k = c_{k−d} + w_k` (`w` a current injected on top, as the sine sweep does):
//! `x_{k+1} = Φ_p x_k + Γ_p u_k`. With the controller states `ξ` and a delay line
//! `q₁ … q_d` per axis (`q₁ = c_{k−1}`, …, `q_d = c_{k−d}`) the whole loop is
//! `X_{k+1} = Φ X_k + Γ w_k`: one state-transition matrix whose eigenvalues `z` are the loop's
//! poles. Each maps to `s = ln z / T` (principal branch), comparable to the continuous
//! model's modes; only frequencies up to the Nyquist frequency `1/(2T)` are representable,
//! and a real negative `z` sits exactly at it.
//!
//! The continuous closed loop ([`crate::lti::Lti::closed_loop`]) is the ideal, unsampled
//! controller; the sampling, the hold and the delay cost phase, which shows as less damping.

use nalgebra::{Complex, DMatrix, DVector};
use rotorhil_controller::{AxisController, Controller, LinearModel};
use serde::Serialize;

use crate::lti::{Lti, LtiError, Signal};
use crate::modes::{modes_with_planar_threshold, Mode, ModesError};

/// A discrete closed loop at one speed.
#[derive(Debug, Clone)]
pub struct DiscreteLoop {
    pub step_s: f64,
    pub speed_rad_per_s: f64,
    pub input_delay_steps: usize,
    /// `X_{k+1} = Φ X_k + Γ w_k`, states `[plant, controller of each axis, delay line of each
    /// axis]`.
    pub phi: DMatrix<f64>,
    /// One column per input of the step model (`AmbCurrent` is the current injected on top of
    /// the controller's command; the forces are held over the step).
    pub gamma: DMatrix<f64>,
    /// The step model's outputs, `y = C X`.
    pub c: DMatrix<f64>,
    pub inputs: Vec<Signal>,
    pub outputs: Vec<Signal>,
    /// Per axis, the row giving the applied command `u = c_{k−d}` from `X` (the injection
    /// adds to it), for the sensitivity `u/w`.
    command_rows: Vec<DVector<f64>>,
    /// The step model, for the mechanical part of the eigenvectors.
    step_lti: Lti,
}

/// Why a discrete loop cannot be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DiscreteLoopError {
    #[error(transparent)]
    Lti(#[from] LtiError),
    #[error(transparent)]
    Modes(#[from] ModesError),
    #[error(
        "the controller samples every {controller_s:e} s but the plant steps every {plant_s:e} s; the loop needs one period"
    )]
    SamplePeriod { controller_s: f64, plant_s: f64 },
    #[error("the loop needs at least one current axis with its controller")]
    NoAxes,
    #[error("sensor index {0} is outside the step model's sensors")]
    Sensor(usize),
}

/// One pole of the discrete loop, as a mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DiscreteMode {
    /// The mode of `s = ln z / T`: frequency (at most Nyquist), damping, whirl, rigid.
    #[serde(flatten)]
    pub mode: Mode,
    pub z_re: f64,
    pub z_im: f64,
    /// `|z|`: below 1 the mode decays, by that factor per step.
    pub z_magnitude: f64,
    /// A real negative `z`: its `s` has `Im s = π/T`, it rings at the Nyquist frequency (a
    /// sampled-data effect; a continuous mode above Nyquist cannot be represented).
    pub at_nyquist: bool,
}

/// The modes of a discrete loop.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiscreteModes {
    pub modes: Vec<DiscreteMode>,
    /// Poles at `z = 0` (pure delays with nothing feeding back): no `s` corresponds; counted,
    /// not listed.
    pub poles_at_origin: usize,
}

impl DiscreteLoop {
    /// The loop of `step_lti` ([`Lti::for_step`] with the linear AMB) discretised by ZOH at
    /// the controller's sample period, at `speed_rad_per_s`, closed on the thesis rig's two
    /// axes (current 0 from sensor 0, current 1 from sensor 1) by `controller`, with
    /// `input_delay_steps` of delay. Any rig: [`DiscreteLoop::per_axis`].
    pub fn new(
        step_lti: &Lti,
        controller: &Controller,
        speed_rad_per_s: f64,
        input_delay_steps: usize,
    ) -> Result<Self, DiscreteLoopError> {
        Self::per_axis(
            step_lti,
            &[(&controller.x, 0), (&controller.y, 1)],
            speed_rad_per_s,
            input_delay_steps,
        )
    }

    /// The loop closed on every current axis of `step_lti`: `axes[k]` is the controller of
    /// current `k` and the index of the sensor it reads (decentralised, as the daemon runs it:
    /// `rotorhil_rt::controller_bridge::reference_axes` and the manifest's axis sensors).
    pub fn per_axis(
        step_lti: &Lti,
        axes: &[(&AxisController, usize)],
        speed_rad_per_s: f64,
        input_delay_steps: usize,
    ) -> Result<Self, DiscreteLoopError> {
        let step_s = axes
            .first()
            .map(|(c, _)| c.sample_period_s())
            .ok_or(DiscreteLoopError::NoAxes)?;
        if let Some((c, _)) = axes.iter().find(|(c, _)| c.sample_period_s() != step_s) {
            return Err(DiscreteLoopError::SamplePeriod {
                controller_s: c.sample_period_s(),
                plant_s: step_s,
            });
        }
        let plant = crate::discrete::DiscretePlant::zoh(step_lti, speed_rad_per_s, step_s);
        let n = plant.phi.nrows();
        let d = input_delay_steps;
        let models: Vec<LinearModel> = axes.iter().map(|(c, _)| c.linear_model()).collect();
        let controller_states: usize = models.iter().map(|m| m.order).sum();
        let total = n + controller_states + axes.len() * d;
        let mut phi = DMatrix::zeros(total, total);
        phi.view_mut((0, 0), (n, n)).copy_from(&plant.phi);
        let mut command_rows = Vec::with_capacity(axes.len());
        // Controller states follow the plant's, axis by axis; then the delay lines.
        let mut xi = n;
        for (a, (model, &(_, sensor))) in models.into_iter().zip(axes).enumerate() {
            let nc = model.order;
            let g = plant
                .gamma
                .column(plant.input_index(Signal::Current(a as u8))?)
                .into_owned();
            let sensor = u8::try_from(sensor).map_err(|_| DiscreteLoopError::Sensor(sensor))?;
            let cs = plant
                .c
                .row(plant.output_index(Signal::Sensor(sensor))?)
                .into_owned();
            let LinearModel {
                a: ac,
                b: bc,
                c: cc,
                d: dc,
                ..
            } = model;
            // The controller's answer c_k = Cc ξ + Dc C_s x, as a row over X.
            let mut answer = DVector::zeros(total);
            for j in 0..nc {
                answer[xi + j] = cc[j];
            }
            for j in 0..n {
                answer[j] = dc * cs[j];
            }
            for i in 0..nc {
                for j in 0..nc {
                    phi[(xi + i, xi + j)] = ac[i][j];
                }
                for j in 0..n {
                    phi[(xi + i, j)] = bc[i] * cs[j];
                }
            }
            xi += nc;
            let command = if d == 0 {
                answer
            } else {
                let q = n + controller_states + a * d;
                for j in 0..total {
                    phi[(q, j)] = answer[j];
                }
                for s in 1..d {
                    phi[(q + s, q + s - 1)] = 1.0;
                }
                let mut row = DVector::zeros(total);
                row[q + d - 1] = 1.0;
                row
            };
            // x' += Γ_u u.
            for i in 0..n {
                for j in 0..total {
                    phi[(i, j)] += g[i] * command[j];
                }
            }
            command_rows.push(command);
        }
        let mut gamma = DMatrix::zeros(total, plant.gamma.ncols());
        gamma
            .view_mut((0, 0), (n, plant.gamma.ncols()))
            .copy_from(&plant.gamma);
        let mut c = DMatrix::zeros(plant.c.nrows(), total);
        c.view_mut((0, 0), (plant.c.nrows(), n)).copy_from(&plant.c);
        Ok(DiscreteLoop {
            step_s,
            speed_rad_per_s,
            input_delay_steps,
            phi,
            gamma,
            c,
            inputs: plant.inputs,
            outputs: plant.outputs,
            command_rows,
            step_lti: step_lti.clone(),
        })
    }

    /// The Nyquist frequency `1/(2T)` (Hz): the highest frequency a pole can ring at.
    pub fn nyquist_hz(&self) -> f64 {
        0.5 / self.step_s
    }

    /// The loop's poles as modes (see [`DiscreteMode`]), sorted like [`crate::modes::modes`];
    /// whirl and rigidity from the eigenvectors at the rotor's points, classified with the
    /// same code and `planar_threshold` as the continuous modes.
    ///
    /// The eigen-analysis runs on `(Φ − I)/T`: the same eigenvectors as `Φ`, eigenvalues
    /// `(z − 1)/T` of the size of the continuous ones (so the continuous code's tolerances
    /// apply), from which `z` is recovered exactly up to rounding.
    pub fn modes(&self, planar_threshold: f64) -> Result<DiscreteModes, DiscreteLoopError> {
        let t = self.step_s;
        let n = self.phi.nrows();
        let surrogate = Lti {
            a0: (&self.phi - DMatrix::identity(n, n)) / t,
            a_speed: DMatrix::zeros(n, n),
            b: self.gamma.clone(),
            c: self.c.clone(),
            d: DMatrix::zeros(self.c.nrows(), self.gamma.ncols()),
            inputs: self.inputs.clone(),
            outputs: self.outputs.clone(),
            mechanical: self.step_lti.mechanical.clone(),
        };
        let found =
            modes_with_planar_threshold(&surrogate, self.speed_rad_per_s, planar_threshold)?;
        let mut poles_at_origin = 0;
        let mut modes = Vec::with_capacity(found.len());
        for m in found {
            let lambda = Complex::new(m.growth_rate_per_s, std::f64::consts::TAU * m.frequency_hz);
            let z = Complex::new(1.0, 0.0) + lambda * t;
            if z.norm() == 0.0 {
                poles_at_origin += 1;
                continue;
            }
            let s = z.ln() / t;
            let magnitude = s.norm();
            modes.push(DiscreteMode {
                mode: Mode {
                    frequency_hz: s.im.abs() / std::f64::consts::TAU,
                    natural_frequency_hz: magnitude / std::f64::consts::TAU,
                    damping_ratio: if magnitude > 0.0 {
                        -s.re / magnitude
                    } else {
                        0.0
                    },
                    growth_rate_per_s: s.re,
                    ..m
                },
                z_re: z.re,
                z_im: z.im,
                z_magnitude: z.norm(),
                at_nyquist: z.im == 0.0 && z.re < 0.0,
            });
        }
        modes.sort_by(|p, q| {
            let (p, q) = (p.mode, q.mode);
            p.frequency_hz
                .total_cmp(&q.frequency_hz)
                .then(p.natural_frequency_hz.total_cmp(&q.natural_frequency_hz))
                .then(p.growth_rate_per_s.total_cmp(&q.growth_rate_per_s))
        });
        Ok(DiscreteModes {
            modes,
            poles_at_origin,
        })
    }

    /// Input column of a signal.
    pub fn input_index(&self, signal: Signal) -> Result<usize, LtiError> {
        Lti::signal_index(&self.inputs, signal, "input")
    }

    /// Output row of a signal.
    pub fn output_index(&self, signal: Signal) -> Result<usize, LtiError> {
        Lti::signal_index(&self.outputs, signal, "output")
    }

    /// `(zI − Φ)⁻¹ Γ_input` at `z = e^{j2πfT}` (`None`: a pole exactly there).
    fn state_response(&self, input: usize, frequency_hz: f64) -> Option<DVector<Complex<f64>>> {
        let n = self.phi.nrows();
        let z = Complex::from_polar(1.0, std::f64::consts::TAU * frequency_hz * self.step_s);
        let m =
            DMatrix::<Complex<f64>>::identity(n, n) * z - self.phi.map(|v| Complex::new(v, 0.0));
        m.lu()
            .solve(&self.gamma.column(input).map(|v| Complex::new(v, 0.0)))
    }

    /// The loop's frequency response `output/input` at each frequency (Hz, up to Nyquist):
    /// `C (zI − Φ)⁻¹ Γ` at `z = e^{j2πfT}`, the steady response to a sampled sine.
    pub fn frequency_response(
        &self,
        input: Signal,
        output: Signal,
        frequencies_hz: &[f64],
    ) -> Result<Vec<Complex<f64>>, LtiError> {
        let i = self.input_index(input)?;
        let o = self.output_index(output)?;
        let c = self.c.row(o).map(|v| Complex::new(v, 0.0));
        Ok(frequencies_hz
            .iter()
            .map(|&f| match self.state_response(i, f) {
                Some(x) => (&c * x)[0],
                None => Complex::new(f64::INFINITY, 0.0),
            })
            .collect())
    }

    /// The ISO 14839-3 sensitivity `S = u/w = 1/(1 + L)` on current axis `axis` (its index
    /// in the rig's axis order, any rig; on the thesis rig 0 is x, 1 is y): the applied command
    /// per current injected on top of it, every loop closed. An axis the loop does not close
    /// is an error naming the inputs it has.
    pub fn sensitivity(&self, axis: usize, frequency_hz: f64) -> Result<Complex<f64>, LtiError> {
        let signal = Signal::Current(u8::try_from(axis).unwrap_or(u8::MAX));
        let i = self.input_index(signal)?;
        let Some(row) = self.command_rows.get(axis) else {
            return Err(LtiError::NoSuchSignal {
                kind: "closed current axis",
                signal,
                available: format!("{} closed axes", self.command_rows.len()),
            });
        };
        Ok(match self.state_response(i, frequency_hz) {
            Some(x) => row.map(|v| Complex::new(v, 0.0)).dot(&x) + Complex::new(1.0, 0.0),
            None => Complex::new(f64::INFINITY, 0.0),
        })
    }
}
