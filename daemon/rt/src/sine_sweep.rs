//! Stepped-sine identification, like the rig's MBScope analyser (thesis figs. 2.12, 5.1, 5.2):
//! the loop injects a sine current on top of the controller's command ([`Event::InjectSine`]),
//! one frequency after another, and the response is read off the recorded signals by a
//! single-bin DFT over a whole number of periods after the transient has settled.
//!
//! Two responses come from the same run: the **closed loop** `y / w` (AMB sensor per injected
//! current) and the **open loop** `y / u` (sensor per applied command, controller plus
//! injection), which is the plant measured while levitated. Each frequency is nudged so the
//! window holds a whole number of periods of the 20 kHz step exactly (bin-exact DFT, no
//! leakage); the frequency used is reported.
//!
//! [`discrete_loop_response`] gives the same two responses of the model the loop steps (the
//! ZOH plant at the speed, the controller's discrete `G(z)`, one step of input delay), for the
//! check that the sweep recovers it.

use nalgebra::{Complex, DMatrix, DVector};
use rotorhil_controller::Controller;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::discrete::DiscretePlant;
use rotorhil_plant::lti::{Lti, LtiError, Signal};
use rotorhil_plant::mechanical::{Axis, MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use serde::Serialize;

use crate::lockstep::{
    with_injection, CurrentAxis, Event, InternalController, LockstepOptions, Stepper,
};

/// What to inject and how long to wait and measure at each frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSettings {
    pub axis: CurrentAxis,
    pub amplitude_a: f64,
    pub frequencies_hz: Vec<f64>,
    pub speed_rpm: f64,
    /// Settling time after each change of frequency (s).
    pub settle_s: f64,
    /// Shortest measurement window (s); it is also at least 10 periods.
    pub measure_s: f64,
    pub max_current_a: f64,
    /// Keep the disk unbalance while rotating (its 1× response then disturbs the
    /// measurement, as on the rig); `false` removes it for the sweep.
    pub keep_unbalance: bool,
}

/// One measured point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SweepPoint {
    /// The frequency used (a whole number of periods in the window).
    pub frequency_hz: f64,
    /// Sensor per injected current (m/A).
    #[serde(serialize_with = "complex")]
    pub closed_loop: Complex<f64>,
    /// Sensor per applied command (m/A).
    #[serde(serialize_with = "complex")]
    pub open_loop: Complex<f64>,
}

fn complex<S: serde::Serializer>(c: &Complex<f64>, s: S) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeStruct;
    let mut st = s.serialize_struct("Complex", 4)?;
    st.serialize_field("re", &c.re)?;
    st.serialize_field("im", &c.im)?;
    st.serialize_field("magnitude_db", &(20.0 * c.norm().log10()))?;
    st.serialize_field("phase_deg", &c.arg().to_degrees())?;
    st.end()
}

/// `(window steps, periods)` for a frequency: at least `min_steps` and 10 periods, with
/// `periods / (steps · T)` as close to `f` as whole numbers allow.
fn window(frequency_hz: f64, step_s: f64, min_steps: u64) -> (u64, u64) {
    let steps_per_period = 1.0 / (frequency_hz * step_s);
    let periods = ((min_steps as f64 / steps_per_period).ceil() as u64).max(10);
    let steps = (periods as f64 * steps_per_period).round() as u64;
    (steps.max(1), periods)
}

/// Runs the sweep on `plant` with `controller` in the loop, as the daemon steps it.
pub fn run_sweep(
    plant: &Plant,
    controller: InternalController,
    s: &SweepSettings,
) -> Vec<SweepPoint> {
    let options = LockstepOptions {
        steps: u64::MAX,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: s.max_current_a,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: *controller.manifest(),
    };
    let mut stepper = Stepper::new(plant, &options);
    let mut state = plant.initial_state(s.speed_rpm * RAD_PER_S_PER_RPM);
    let mut source = controller;
    if !s.keep_unbalance {
        stepper.apply_now(
            &mut state,
            Event::SetUnbalance {
                magnitude_kg_m: 0.0,
                phase_deg: 0.0,
            },
        );
    }
    let settle = (s.settle_s / plant.step_s).round() as u64;
    let min_steps = (s.measure_s / plant.step_s).round() as u64;
    let mut out = Vec::with_capacity(s.frequencies_hz.len());
    for &f in &s.frequencies_hz {
        let (n, periods) = window(f, plant.step_s, min_steps);
        let f_used = periods as f64 / (n as f64 * plant.step_s);
        // Start on a whole period, so the sine starts at phase 0 after the settling time.
        stepper.apply_now(
            &mut state,
            Event::InjectSine {
                axis: s.axis,
                amplitude_a: s.amplitude_a,
                frequency_hz: f_used,
            },
        );
        for _ in 0..settle {
            stepper.tick(&mut state, &mut source, &mut |_, _| {});
        }
        let zero = Complex::new(0.0f64, 0.0);
        let (mut y, mut u, mut w) = (zero, zero, zero);
        let step_angle = std::f64::consts::TAU * periods as f64 / n as f64;
        for j in 0..n {
            let r = stepper.tick(&mut state, &mut source, &mut |_, _| {});
            let (command, injection) = stepper.last_command();
            let applied = with_injection(command, injection);
            let injected = injection.1;
            // Axis x is the AMB sensor channel 0 (`amb_x`), y channel 1 (`amb_y`).
            let (sensor, command) = (
                r.sensor_m[s.axis.index()],
                applied.current_a[s.axis.index()],
            );
            let e = Complex::from_polar(1.0, -step_angle * j as f64);
            y += e * sensor;
            u += e * command;
            w += e * injected;
        }
        out.push(SweepPoint {
            frequency_hz: f_used,
            closed_loop: y / w,
            open_loop: y / u,
        });
    }
    stepper.apply_now(
        &mut state,
        Event::InjectSine {
            axis: s.axis,
            amplitude_a: 0.0,
            frequency_hz: 0.0,
        },
    );
    out
}

/// The loop the daemon steps, as a model: the linear-AMB step model of the rig by exact ZOH at
/// one speed, each axis closed by the controller's discrete `G(z)` with one step of delay,
/// `u = w − G z⁻¹ y`.
pub struct DiscreteLoopModel {
    plant: DiscretePlant,
    controller: Controller,
}

impl DiscreteLoopModel {
    pub fn new(rig: &Rig, controller: &Controller, speed_rpm: f64) -> Result<Self, LtiError> {
        let mech = MechanicalModel::finite_element(rig, Supports::Supported, false)?;
        let lti = Lti::for_step(&mech, rig, true)?;
        let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
        Ok(DiscreteLoopModel {
            plant: DiscretePlant::zoh(&lti, speed_rpm * RAD_PER_S_PER_RPM, step_s),
            controller: *controller,
        })
    }

    /// The closed-loop (`y/w`) and open-loop (`y/u`) responses on `axis` at `frequency_hz`.
    pub fn response(
        &self,
        axis: CurrentAxis,
        frequency_hz: f64,
    ) -> Result<(Complex<f64>, Complex<f64>), LtiError> {
        let (y, u) = self.per_injected(axis, frequency_hz)?;
        Ok((y, y / u))
    }

    /// The ISO 14839-3 sensitivity function on `axis` at `frequency_hz`: the applied command
    /// per injected current, `S = u/w = (c + w)/w = 1/(1 + L)` with `L = G z⁻¹ P`, both
    /// loops closed (so at speed the gyroscopic coupling through the other axis is in it).
    pub fn sensitivity(
        &self,
        axis: CurrentAxis,
        frequency_hz: f64,
    ) -> Result<Complex<f64>, LtiError> {
        Ok(self.per_injected(axis, frequency_hz)?.1)
    }

    /// Sensor `y` and applied command `u` per unit injected current `w` on `axis`.
    fn per_injected(
        &self,
        axis: CurrentAxis,
        frequency_hz: f64,
    ) -> Result<(Complex<f64>, Complex<f64>), LtiError> {
        let d = &self.plant;
        let z = Complex::from_polar(1.0, std::f64::consts::TAU * frequency_hz * d.step_s);
        let c = |v: f64| Complex::new(v, 0.0);
        let n = d.phi.nrows();
        let mut m = DMatrix::<Complex<f64>>::identity(n, n) * z - d.phi.map(c);
        let mut loops = Vec::new();
        for (a, g) in [
            (Axis::X, self.controller.x.frequency_response(frequency_hz)),
            (Axis::Y, self.controller.y.frequency_response(frequency_hz)),
        ] {
            let gamma = d
                .gamma
                .column(d.input_index(Signal::Current(a as u8))?)
                .map(c);
            let sensor = d.c.row(d.output_index(Signal::Sensor(a as u8))?).map(c);
            let g = Complex::new(g.re, g.im) / z;
            m += &gamma * &sensor * g;
            loops.push((gamma, sensor, g));
        }
        let k = match axis {
            CurrentAxis::X => 0,
            CurrentAxis::Y => 1,
        };
        let (gamma, sensor, g) = &loops[k];
        let Some(x): Option<DVector<Complex<f64>>> = m.lu().solve(gamma) else {
            // A pole exactly on the unit circle at this frequency.
            let inf = Complex::new(f64::INFINITY, 0.0);
            return Ok((inf, inf));
        };
        let y = (sensor * x)[0];
        let u = Complex::new(1.0, 0.0) - g * y;
        Ok((y, u))
    }
}

/// The steps of a stepped-sine schedule: `points` log-spaced frequencies from `from_hz` to
/// `to_hz`, `dwell_steps` each, from step 0, then the injection off. For the daemon's
/// `--sine-sweep`; [`analyse`] reads the response back off its recording.
pub fn schedule(
    axis: CurrentAxis,
    amplitude_a: f64,
    from_hz: f64,
    to_hz: f64,
    points: usize,
    dwell_steps: u64,
) -> Vec<crate::lockstep::ScheduledEvent> {
    SinePlan::log_spaced(axis, amplitude_a, from_hz, to_hz, points, dwell_steps, 0).events()
}

/// A stepped-sine plan: one dwell of `dwell_steps` per frequency, back to back from
/// `start_step`, each starting the sine at phase 0; the first `settle_steps` of each dwell
/// are the transient and are not analysed. [`SinePlan::events`] is what the loop runs,
/// [`crate::sensitivity::measure`] reads the response back off the per-step commands.
#[derive(Debug, Clone, PartialEq)]
pub struct SinePlan {
    pub axis: CurrentAxis,
    pub amplitude_a: f64,
    pub frequencies_hz: Vec<f64>,
    pub start_step: u64,
    pub dwell_steps: u64,
    pub settle_steps: u64,
}

impl SinePlan {
    /// `points` log-spaced frequencies from `from_hz` to `to_hz` (one point: `from_hz`),
    /// from step 0.
    pub fn log_spaced(
        axis: CurrentAxis,
        amplitude_a: f64,
        from_hz: f64,
        to_hz: f64,
        points: usize,
        dwell_steps: u64,
        settle_steps: u64,
    ) -> SinePlan {
        let ratio = if points > 1 {
            (to_hz / from_hz).powf(1.0 / (points - 1) as f64)
        } else {
            1.0
        };
        SinePlan {
            axis,
            amplitude_a,
            frequencies_hz: (0..points)
                .map(|i| from_hz * ratio.powi(i as i32))
                .collect(),
            start_step: 0,
            dwell_steps,
            settle_steps,
        }
    }

    /// The first step of dwell `i`.
    pub fn dwell_start(&self, i: usize) -> u64 {
        self.start_step + i as u64 * self.dwell_steps
    }

    /// The step after the last dwell (the injection is off from there).
    pub fn end_step(&self) -> u64 {
        self.dwell_start(self.frequencies_hz.len())
    }

    /// The plan as loop events: one injection per dwell, then the injection off.
    pub fn events(&self) -> Vec<crate::lockstep::ScheduledEvent> {
        let mut events: Vec<crate::lockstep::ScheduledEvent> = self
            .frequencies_hz
            .iter()
            .enumerate()
            .map(|(i, &frequency_hz)| crate::lockstep::ScheduledEvent {
                step: self.dwell_start(i),
                event: Event::InjectSine {
                    axis: self.axis,
                    amplitude_a: self.amplitude_a,
                    frequency_hz,
                },
            })
            .collect();
        events.push(crate::lockstep::ScheduledEvent {
            step: self.end_step(),
            event: Event::InjectSine {
                axis: self.axis,
                amplitude_a: 0.0,
                frequency_hz: 0.0,
            },
        });
        events
    }

    /// The plan behind a run's logged events (a recording's summary): its injections on
    /// `axis`, which must be back to back with one dwell length (as [`schedule`] makes them);
    /// the first half of each dwell is taken as its settling part, as [`analyse`] does.
    pub fn from_events(
        events: &[crate::lockstep::ScheduledEvent],
        axis: CurrentAxis,
    ) -> Result<SinePlan, String> {
        let mut on: Vec<(u64, f64, f64)> = Vec::new();
        let mut end = None;
        for e in events {
            if let Event::InjectSine {
                axis: a,
                amplitude_a,
                frequency_hz,
            } = e.event
            {
                if a == axis && amplitude_a != 0.0 && frequency_hz > 0.0 {
                    on.push((e.step, amplitude_a, frequency_hz));
                } else if !on.is_empty() && end.is_none() {
                    end = Some(e.step);
                }
            }
        }
        let Some(&(first, amplitude_a, _)) = on.first() else {
            return Err(format!("no sine injection on axis {axis:?} in the events"));
        };
        let dwell = match (on.get(1), end) {
            (Some(second), _) => second.0 - first,
            (None, Some(end)) => end - first,
            (None, None) => return Err("a single injection with no end has no dwell".into()),
        };
        for (i, w) in on.iter().enumerate() {
            if w.0 != first + i as u64 * dwell {
                return Err(format!(
                    "injection {i} starts at step {}, not {} (the plan needs dwells of one length, {dwell} steps)",
                    w.0,
                    first + i as u64 * dwell
                ));
            }
        }
        Ok(SinePlan {
            axis,
            amplitude_a,
            frequencies_hz: on.iter().map(|w| w.2).collect(),
            start_step: first,
            dwell_steps: dwell,
            settle_steps: dwell / 2,
        })
    }
}

/// The responses in recorded signals (indexed by step): for each injection on `axis` in
/// `events`, the second half of its span (the first half lets the transient settle) is fitted
/// at its frequency ([`crate::unbalance_run::fit_phasor`], exact over any window), giving
/// `y/w` and `y/u` as [`run_sweep`] does. Spans shorter than 10 steps are skipped.
pub fn analyse(
    sensor_m: &[f64],
    applied_a: &[f64],
    injected_a: &[f64],
    events: &[crate::lockstep::ScheduledEvent],
    axis: CurrentAxis,
    step_s: f64,
) -> Vec<SweepPoint> {
    use crate::unbalance_run::fit_phasor;
    let n = sensor_m.len().min(applied_a.len()).min(injected_a.len()) as u64;
    let starts: Vec<u64> = events
        .iter()
        .filter(|e| matches!(e.event, Event::InjectSine { .. }))
        .map(|e| e.step)
        .collect();
    let mut out = Vec::new();
    for e in events {
        let Event::InjectSine {
            axis: a,
            amplitude_a,
            frequency_hz,
        } = e.event
        else {
            continue;
        };
        if a != axis || amplitude_a == 0.0 || frequency_hz <= 0.0 {
            continue;
        }
        let end = starts
            .iter()
            .copied()
            .filter(|&s| s > e.step)
            .min()
            .unwrap_or(n)
            .min(n);
        let begin = e.step + (end.saturating_sub(e.step)) / 2;
        if end <= begin + 10 {
            continue;
        }
        let omega = std::f64::consts::TAU * frequency_hz;
        let series = |v: &[f64]| -> Vec<(f64, f64)> {
            (begin..end)
                .map(|k| ((k - e.step) as f64 * step_s, v[k as usize]))
                .collect()
        };
        let (y, u, w) = (
            fit_phasor(&series(sensor_m), omega),
            fit_phasor(&series(applied_a), omega),
            fit_phasor(&series(injected_a), omega),
        );
        out.push(SweepPoint {
            frequency_hz,
            closed_loop: y / w,
            open_loop: y / u,
        });
    }
    out
}
