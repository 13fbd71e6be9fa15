//! Stepped-sine identification, like the rig's MBScope analyser (thesis figs. 2.12, 5.1, 5.2):
//! the loop injects a sine current on top of the controller's command ([`Event::InjectSine`]),
//! one frequency after another, and the response is read off the recorded signals by a
//! single-bin DFT over a whole number of periods after the transient has settled.
//!
//! Any rig: the sine goes onto one current axis of the manifest, and every sensor channel is
//! read. Three responses come from the same run: the **closed loop** `y / w` (a sensor per
//! injected current), the **open loop** `y / u` (a sensor per applied command on the injected
//! axis, controller plus injection), which at the axis's own sensor is the plant measured while
//! levitated, and the **sensitivity** `u / w`. Each frequency is nudged so the window holds a
//! whole number of periods of the 20 kHz step exactly (bin-exact DFT, no leakage); the
//! frequency used is reported.
//!
//! [`DiscreteLoopModel`] gives the same responses of the model the loop steps (the ZOH plant
//! at the speed, each axis's discrete `G(z)` from its own sensor, one step of input delay), for
//! the check that the sweep recovers it.

use nalgebra::{Complex, DMatrix, DVector};
use rotorhil_controller::{AxisController, Controller};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::discrete::DiscretePlant;
use rotorhil_plant::lti::{Lti, LtiError, Signal};
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;

use crate::lockstep::{ChannelName, Event, InternalController, LockstepOptions, Stepper};

/// What to inject and how long to wait and measure at each frequency.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepSettings {
    /// The current axis to inject on: its index among the manifest's axes.
    pub axis: usize,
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

/// One measured point: the phasors of every sensor channel, of the applied command on the
/// injected axis and of the injection, on one common scale (single-bin DFT sums over the
/// window, or fitted amplitudes off a recording), so only their ratios are responses.
#[derive(Debug, Clone, PartialEq)]
pub struct SweepPoint {
    /// The frequency used (a whole number of periods in the window).
    pub frequency_hz: f64,
    /// Every sensor channel, manifest order (m).
    pub sensor_m: Vec<Complex<f64>>,
    /// The command applied on the injected axis, controller's plus injected (A).
    pub applied_a: Complex<f64>,
    /// The injected current (A).
    pub injected_a: Complex<f64>,
}

impl SweepPoint {
    /// Sensor `sensor` per injected current (m/A); NaN for a sensor the point does not have.
    pub fn closed_loop(&self, sensor: usize) -> Complex<f64> {
        self.sensor(sensor) / self.injected_a
    }

    /// Sensor `sensor` per applied command (m/A); NaN for a sensor the point does not have.
    pub fn open_loop(&self, sensor: usize) -> Complex<f64> {
        self.sensor(sensor) / self.applied_a
    }

    /// The sensitivity `u/w`: applied command per injected current (A/A).
    pub fn sensitivity(&self) -> Complex<f64> {
        self.applied_a / self.injected_a
    }

    fn sensor(&self, k: usize) -> Complex<f64> {
        self.sensor_m
            .get(k)
            .copied()
            .unwrap_or(Complex::new(f64::NAN, f64::NAN))
    }
}

/// `(window steps, periods)` for a frequency: at least `min_steps` and 10 periods, with
/// `periods / (steps · T)` as close to `f` as whole numbers allow.
fn window(frequency_hz: f64, step_s: f64, min_steps: u64) -> (u64, u64) {
    let steps_per_period = 1.0 / (frequency_hz * step_s);
    let periods = ((min_steps as f64 / steps_per_period).ceil() as u64).max(10);
    let steps = (periods as f64 * steps_per_period).round() as u64;
    (steps.max(1), periods)
}

/// Runs the sweep on `plant` with `controller` in the loop, as the daemon steps it, injecting
/// on current axis `s.axis` (any axis of the controller's manifest; an error names one beyond
/// it) and reading every sensor channel.
pub fn run_sweep(
    plant: &Plant,
    controller: InternalController,
    s: &SweepSettings,
) -> Result<Vec<SweepPoint>, String> {
    let options = LockstepOptions {
        steps: u64::MAX,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: s.max_current_a,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: *controller.manifest(),
    };
    let sensors = controller.manifest().sensors().len();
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
        stepper.inject_sine_on(&state, s.axis, s.amplitude_a, f_used)?;
        for _ in 0..settle {
            stepper.tick(&mut state, &mut source, &mut |_, _| {});
        }
        let zero = Complex::new(0.0f64, 0.0);
        let (mut y, mut u, mut w) = (vec![zero; sensors], zero, zero);
        let step_angle = std::f64::consts::TAU * periods as f64 / n as f64;
        for j in 0..n {
            let r = stepper.tick(&mut state, &mut source, &mut |_, _| {});
            let (command, _) = stepper.last_command();
            let (on, injected) = stepper.last_injection();
            let mut applied = command.current_a[s.axis];
            if on == s.axis {
                applied += injected;
            }
            let e = Complex::from_polar(1.0, -step_angle * j as f64);
            for (y, &sensor) in y.iter_mut().zip(&r.sensor_m[..sensors]) {
                *y += e * sensor;
            }
            u += e * applied;
            w += e * injected;
        }
        out.push(SweepPoint {
            frequency_hz: f_used,
            sensor_m: y,
            applied_a: u,
            injected_a: w,
        });
    }
    stepper.inject_sine_on(&state, s.axis, 0.0, 0.0)?;
    Ok(out)
}

/// The loop the daemon steps, as a model: the linear-AMB step model of the rig by exact ZOH at
/// one speed, every current axis closed by its controller's discrete `G(z)` from the sensor it
/// reads, with one step of delay, `u = w − G z⁻¹ y`. The controllers enter as their frequency
/// responses, so the solve is over the plant's states only.
pub struct DiscreteLoopModel {
    plant: DiscretePlant,
    /// Per current axis (manifest order): its controller and the index of its sensor.
    axes: Vec<(AxisController, usize)>,
}

impl DiscreteLoopModel {
    /// The thesis rig's loop: `controller.x` on current axis 0 from sensor 0, `controller.y`
    /// on axis 1 from sensor 1. Any rig: [`DiscreteLoopModel::per_axis`].
    pub fn new(rig: &Rig, controller: &Controller, speed_rpm: f64) -> Result<Self, LtiError> {
        Self::per_axis(rig, &[(controller.x, 0), (controller.y, 1)], speed_rpm)
    }

    /// The loop of any rig: `axes[k]` is the controller of current axis `k` and the index of
    /// the sensor it reads (the manifest's axis sensor, as the daemon runs it).
    pub fn per_axis(
        rig: &Rig,
        axes: &[(AxisController, usize)],
        speed_rpm: f64,
    ) -> Result<Self, LtiError> {
        let mech = MechanicalModel::finite_element(rig, Supports::Supported, false)?;
        let lti = Lti::for_step(&mech, rig, true)?;
        let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
        Ok(DiscreteLoopModel {
            plant: DiscretePlant::zoh(&lti, speed_rpm * RAD_PER_S_PER_RPM, step_s),
            axes: axes.to_vec(),
        })
    }

    /// The loop `controller` closes (its axes in manifest order, each from its own sensor).
    pub fn of_controller(
        rig: &Rig,
        controller: &InternalController,
        speed_rpm: f64,
    ) -> Result<Self, LtiError> {
        let axes: Vec<(AxisController, usize)> = controller
            .axes()
            .iter()
            .zip(controller.manifest().axes())
            .map(|(c, a)| (*c, usize::from(a.sensor)))
            .collect();
        Self::per_axis(rig, &axes, speed_rpm)
    }

    /// The closed-loop (`y/w`) and open-loop (`y/u`) responses of sensor `sensor` to current
    /// injected on axis `axis` at `frequency_hz`.
    pub fn response(
        &self,
        axis: usize,
        sensor: usize,
        frequency_hz: f64,
    ) -> Result<(Complex<f64>, Complex<f64>), LtiError> {
        let (y, u) = self.per_injected(axis, sensor, frequency_hz)?;
        Ok((y, y / u))
    }

    /// The ISO 14839-3 sensitivity function on `axis` at `frequency_hz`: the applied command
    /// per injected current, `S = u/w = (c + w)/w = 1/(1 + L)` with `L = G z⁻¹ P`, every
    /// loop closed (so the coupling through the other axes, the gyroscopic one at speed and
    /// the rotor's between bearings, is in it).
    pub fn sensitivity(&self, axis: usize, frequency_hz: f64) -> Result<Complex<f64>, LtiError> {
        let sensor = self.axes.get(axis).map_or(0, |a| a.1);
        Ok(self.per_injected(axis, sensor, frequency_hz)?.1)
    }

    /// Sensor `sensor`'s reading `y` and the applied command `u` on `axis` per unit injected
    /// current `w` on `axis`.
    fn per_injected(
        &self,
        axis: usize,
        sensor: usize,
        frequency_hz: f64,
    ) -> Result<(Complex<f64>, Complex<f64>), LtiError> {
        let d = &self.plant;
        let z = Complex::from_polar(1.0, std::f64::consts::TAU * frequency_hz * d.step_s);
        let c = |v: f64| Complex::new(v, 0.0);
        let n = d.phi.nrows();
        let mut m = DMatrix::<Complex<f64>>::identity(n, n) * z - d.phi.map(c);
        let mut loops = Vec::with_capacity(self.axes.len());
        for (a, (controller, read)) in self.axes.iter().enumerate() {
            let g = controller.frequency_response(frequency_hz);
            let gamma = d
                .gamma
                .column(d.input_index(Signal::Current(index_u8(a)?))?)
                .map(c);
            let own =
                d.c.row(d.output_index(Signal::Sensor(index_u8(*read)?))?)
                    .map(c);
            let g = Complex::new(g.re, g.im) / z;
            m += &gamma * &own * g;
            loops.push((gamma, g));
        }
        let Some((gamma, g)) = loops.get(axis) else {
            return Err(LtiError::Layout(format!(
                "current axis {axis} (the loop has {} axes)",
                self.axes.len()
            )));
        };
        let own =
            d.c.row(d.output_index(Signal::Sensor(index_u8(self.axes[axis].1)?))?)
                .map(c);
        let out =
            d.c.row(d.output_index(Signal::Sensor(index_u8(sensor)?))?)
                .map(c);
        let Some(x): Option<DVector<Complex<f64>>> = m.lu().solve(gamma) else {
            // A pole exactly on the unit circle at this frequency.
            let inf = Complex::new(f64::INFINITY, 0.0);
            return Ok((inf, inf));
        };
        let y = (out * &x)[0];
        let u = Complex::new(1.0, 0.0) - g * (own * &x)[0];
        Ok((y, u))
    }
}

/// A channel index as the signal's `u8` (a frame has at most 16 sensors and 8 axes, so only a
/// hostile index is refused here).
fn index_u8(k: usize) -> Result<u8, LtiError> {
    u8::try_from(k).map_err(|_| LtiError::Layout(format!("channel index {k}")))
}

/// The steps of a stepped-sine schedule: `points` log-spaced frequencies from `from_hz` to
/// `to_hz`, `dwell_steps` each, from step 0, then the injection off. For the daemon's
/// `--sine-sweep`; [`analyse`] reads the response back off its recording.
pub fn schedule(
    axis: ChannelName,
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
    pub axis: ChannelName,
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
        axis: ChannelName,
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
    /// the first half of each dwell is taken as its settling part, as [`analyse`] does. The
    /// events and `axis` are compared by index where both are resolved (a recording's events
    /// are, against its own manifest), else by spelling.
    pub fn from_events(
        events: &[crate::lockstep::ScheduledEvent],
        axis: ChannelName,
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
                if a.same_target(&axis) && amplitude_a != 0.0 && frequency_hz > 0.0 {
                    on.push((e.step, amplitude_a, frequency_hz));
                } else if !on.is_empty() && end.is_none() {
                    end = Some(e.step);
                }
            }
        }
        let Some(&(first, amplitude_a, _)) = on.first() else {
            return Err(format!("no sine injection on axis {axis} in the events"));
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

/// The responses in recorded signals (indexed by step; `sensors_m` one series per sensor
/// channel): for each injection on `axis` in `events`, the second half of its span (the first
/// half lets the transient settle) is fitted at its frequency
/// ([`crate::unbalance_run::fit_phasor`], exact over any window), giving the phasors
/// [`run_sweep`] gives. Spans shorter than 10 steps are skipped.
pub fn analyse(
    sensors_m: &[Vec<f64>],
    applied_a: &[f64],
    injected_a: &[f64],
    events: &[crate::lockstep::ScheduledEvent],
    axis: ChannelName,
    step_s: f64,
) -> Vec<SweepPoint> {
    use crate::unbalance_run::fit_phasor;
    let shortest = sensors_m.iter().map(Vec::len).min().unwrap_or(0);
    let n = shortest.min(applied_a.len()).min(injected_a.len()) as u64;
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
        if !a.same_target(&axis) || amplitude_a == 0.0 || frequency_hz <= 0.0 {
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
        out.push(SweepPoint {
            frequency_hz,
            sensor_m: sensors_m
                .iter()
                .map(|v| fit_phasor(&series(v), omega))
                .collect(),
            applied_a: fit_phasor(&series(applied_a), omega),
            injected_a: fit_phasor(&series(injected_a), omega),
        });
    }
    out
}
