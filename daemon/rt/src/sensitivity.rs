//! The sensitivity function of an AMB loop, measured as ISO 14839-3 measures it: a sine `w`
//! injected at the summing point after the controller (on top of its current command `c`,
//! as `rotorhild --sine-sweep` and [`crate::lockstep::Event::InjectSine`] do), and the
//! signal after that point divided by the injection,
//!
//! `S(jω) = (c + w) / w = 1 / (1 + L(jω))`.
//!
//! Its peak is the stability margin the standard grades (zone A below 9.5 dB, …; see
//! [`rotorhil_plant::iso`]). [`measure`] reads `S` off the per-step commands of one axis (what
//! a recording's `CommandMsg` holds) for a [`SinePlan`], by single-bin DFT correlation over
//! a whole number of periods of each dwell after its settling part; [`peak`] grades it.
//! The model's `S` at the same frequencies is
//! [`crate::sine_sweep::DiscreteLoopModel::sensitivity`].

use nalgebra::Complex;
use rotorhil_plant::iso::{iso14839_3_zone, StabilityBoundaries, Zone};
use serde::Serialize;

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::Plant;

use crate::lockstep::{Event, InternalController, LockstepOptions, Stepper};
use crate::sine_sweep::SinePlan;

/// `S` at one frequency.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SensitivityPoint {
    pub frequency_hz: f64,
    /// `|S|` (dimensionless, A/A).
    pub magnitude: f64,
    /// `arg S` (degrees, −180 to 180).
    pub phase_deg: f64,
    /// `20 log₁₀ |S|`.
    pub magnitude_db: f64,
}

impl SensitivityPoint {
    /// The point for a complex value of `S`.
    pub fn new(frequency_hz: f64, s: Complex<f64>) -> Self {
        SensitivityPoint {
            frequency_hz,
            magnitude: s.norm(),
            phase_deg: s.arg().to_degrees(),
            magnitude_db: 20.0 * s.norm().log10(),
        }
    }
}

/// The peak of a sensitivity function and its ISO 14839-3 zone.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SensitivityPeak {
    pub frequency_hz: f64,
    pub magnitude: f64,
    pub magnitude_db: f64,
    pub zone: Zone,
}

/// The largest `|S|` of `points` and its zone; `None` for no points. A NaN point makes the
/// peak NaN (zone D): a loop that could not be measured has no margin to claim.
pub fn peak(points: &[SensitivityPoint], b: &StabilityBoundaries) -> Option<SensitivityPeak> {
    let nan = points.iter().find(|p| p.magnitude.is_nan());
    let best = nan.or_else(|| {
        points
            .iter()
            .max_by(|a, b| a.magnitude.total_cmp(&b.magnitude))
    })?;
    Some(SensitivityPeak {
        frequency_hz: best.frequency_hz,
        magnitude: best.magnitude,
        magnitude_db: best.magnitude_db,
        zone: iso14839_3_zone(best.magnitude_db, b),
    })
}

/// One step of one axis: the controller's command `c` and the injected current `w` (A).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisStep {
    pub step: u64,
    pub command_a: f64,
    pub injected_a: f64,
}

/// Why a sensitivity could not be measured.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SensitivityError {
    #[error("step {step} (dwell at {frequency_hz} Hz) is missing from the data, which holds steps {first} to {last}")]
    MissingStep {
        step: u64,
        frequency_hz: f64,
        first: u64,
        last: u64,
    },
    #[error(
        "the dwell at {frequency_hz} Hz leaves {steps} steps after settling, less than one period"
    )]
    TooShort { frequency_hz: f64, steps: u64 },
    #[error(
        "the injection at {frequency_hz} Hz is zero over its window (no injection on this axis?)"
    )]
    NoInjection { frequency_hz: f64 },
    #[error("frequency {frequency_hz} Hz of the plan is not between 0 and the Nyquist frequency {nyquist_hz} Hz")]
    BadFrequency { frequency_hz: f64, nyquist_hz: f64 },
    #[error("the plan injects on axis {axis}, which rig {rig} does not have (its axes: {axes})")]
    UnknownAxis {
        axis: String,
        rig: String,
        axes: String,
    },
}

/// `(window steps)` for a frequency: the most whole periods that fit in `available` steps,
/// rounded to the step (whole periods make the single-bin DFT reject the mean — gravity's
/// static current — and the other harmonics).
fn window_steps(frequency_hz: f64, step_s: f64, available: u64) -> u64 {
    let steps_per_period = 1.0 / (frequency_hz * step_s);
    let periods = (available as f64 / steps_per_period).floor();
    ((periods * steps_per_period).round() as u64).min(available)
}

/// `S` at each frequency of `plan`, from the per-step commands `data` of the plan's axis
/// (consecutive steps, e.g. a recording's `CommandMsg`s with `current_x_a`/`current_y_a`
/// and `injected_a` where `injected_axis` is the plan's axis, 0 elsewhere), `step_s` the
/// loop's step. Each dwell is analysed after its first `plan.settle_steps`, over the most
/// whole periods that fit in the rest, by correlating `c + w` and `w` with `e^{−jωt}`
/// (`t` from the dwell's start, where the sine starts at phase 0).
pub fn measure(
    data: &[AxisStep],
    plan: &SinePlan,
    step_s: f64,
) -> Result<Vec<SensitivityPoint>, SensitivityError> {
    let nyquist_hz = 0.5 / step_s;
    let (first, last) = match (data.first(), data.last()) {
        (Some(a), Some(b)) => (a.step, b.step),
        _ => (0, 0),
    };
    let mut out = Vec::with_capacity(plan.frequencies_hz.len());
    for (i, &f) in plan.frequencies_hz.iter().enumerate() {
        if !(f > 0.0 && f < nyquist_hz) {
            return Err(SensitivityError::BadFrequency {
                frequency_hz: f,
                nyquist_hz,
            });
        }
        let start = plan.dwell_start(i);
        let available = plan.dwell_steps.saturating_sub(plan.settle_steps);
        let n = window_steps(f, step_s, available);
        if n == 0 {
            return Err(SensitivityError::TooShort {
                frequency_hz: f,
                steps: available,
            });
        }
        let begin = start + plan.settle_steps;
        let omega_step = std::f64::consts::TAU * f * step_s;
        let (mut u, mut w) = (Complex::new(0.0, 0.0), Complex::new(0.0, 0.0));
        for k in begin..begin + n {
            let sample = k
                .checked_sub(first)
                .and_then(|j| data.get(j as usize))
                .filter(|s| s.step == k)
                .ok_or(SensitivityError::MissingStep {
                    step: k,
                    frequency_hz: f,
                    first,
                    last,
                })?;
            let e = Complex::from_polar(1.0, -omega_step * (k - start) as f64);
            u += e * (sample.command_a + sample.injected_a);
            w += e * sample.injected_a;
        }
        if w.norm() == 0.0 {
            return Err(SensitivityError::NoInjection { frequency_hz: f });
        }
        out.push(SensitivityPoint::new(f, u / w));
    }
    Ok(out)
}

/// What to run for [`run_plan`]: the plan, the rotor speed and the amplifier's range.
#[derive(Debug, Clone, PartialEq)]
pub struct InProcessRun {
    pub plan: SinePlan,
    pub speed_rpm: f64,
    /// The command limit (A), as the daemon's `--max-current`: the amplifier range minus bias.
    pub max_current_a: f64,
    /// Keep the disk unbalance (its 1× response disturbs the measurement, as on the rig).
    pub keep_unbalance: bool,
}

/// Runs `run.plan` on `plant` with `controller` in the loop, lockstep in this process with
/// the daemon's one step of input delay, and returns the plan axis's per-step commands from
/// step 0 to the plan's end (for [`measure`]). The plan's axis is resolved against the
/// plant's manifest (an error names one it does not have).
pub fn run_plan(
    plant: &Plant,
    controller: InternalController,
    run: &InProcessRun,
) -> Result<Vec<AxisStep>, SensitivityError> {
    let names = plant.fault_names();
    let plan_axis = run
        .plan
        .axis
        .index()
        .or_else(|| run.plan.axis.find_axis(names)?.index())
        .filter(|&a| a < names.axis_count())
        .ok_or_else(|| SensitivityError::UnknownAxis {
            axis: run.plan.axis.to_string(),
            rig: names.rig_name().to_owned(),
            axes: names.axis_list(),
        })?;
    let options = LockstepOptions {
        steps: u64::MAX,
        input_delay_steps: 1,
        events: run.plan.events(),
        max_current_a: run.max_current_a,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: *controller.manifest(),
    };
    let mut stepper = Stepper::new(plant, &options);
    let mut state = plant.initial_state(run.speed_rpm * RAD_PER_S_PER_RPM);
    if !run.keep_unbalance {
        stepper.apply_now(
            &mut state,
            Event::SetUnbalance {
                magnitude_kg_m: 0.0,
                phase_deg: 0.0,
            },
        );
    }
    let mut source = controller;
    let end = run.plan.end_step();
    let mut out = Vec::with_capacity(end as usize);
    for k in 0..end {
        stepper.tick(&mut state, &mut source, &mut |_, _| {});
        let (command, (axis, w)) = stepper.last_command();
        out.push(AxisStep {
            step: k,
            command_a: command.current_a[plan_axis],
            injected_a: if axis == plan_axis { w } else { 0.0 },
        });
        if stepper.plant_fault_step().is_some() {
            break;
        }
    }
    Ok(out)
}

/// [`run_plan`] then [`measure`]: the measured sensitivity of `controller` on `plant`.
pub fn measure_in_process(
    plant: &Plant,
    controller: InternalController,
    run: &InProcessRun,
) -> Result<Vec<SensitivityPoint>, SensitivityError> {
    measure(&run_plan(plant, controller, run)?, &run.plan, plant.step_s)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lockstep::ChannelName;

    fn plan(frequencies_hz: Vec<f64>, dwell_steps: u64, settle_steps: u64) -> SinePlan {
        SinePlan {
            axis: ChannelName::of("x"),
            amplitude_a: 0.1,
            frequencies_hz,
            start_step: 100,
            dwell_steps,
            settle_steps,
        }
    }

    /// A loop with a known `S`: `c = (S − 1) w` as a phase-shifted sine plus a static offset.
    fn synthetic(p: &SinePlan, s: Complex<f64>, step_s: f64) -> Vec<AxisStep> {
        let mut data = Vec::new();
        for (i, &f) in p.frequencies_hz.iter().enumerate() {
            let start = p.dwell_start(i);
            for k in start..start + p.dwell_steps {
                let t = (k - start) as f64 * step_s;
                let wt = std::f64::consts::TAU * f * t;
                let w = p.amplitude_a * wt.sin();
                let g = s - 1.0;
                // Im{g · A e^{jωt}} is the response of gain g to A sin ωt.
                let c = p.amplitude_a * (g * Complex::from_polar(1.0, wt)).im + 0.7;
                data.push(AxisStep {
                    step: k,
                    command_a: c,
                    injected_a: w,
                });
            }
        }
        data
    }

    #[test]
    fn a_known_sensitivity_is_read_back_at_frequencies_off_the_step_grid() {
        let step_s = 50e-6;
        let p = plan(vec![13.7, 101.3, 777.7], 4000, 1000);
        let s = Complex::from_polar(2.3, -1.1);
        let got = measure(&synthetic(&p, s, step_s), &p, step_s).unwrap();
        for q in &got {
            assert!((q.magnitude / 2.3 - 1.0).abs() < 2e-3, "{q:?}");
            assert!((q.phase_deg - (-1.1f64).to_degrees()).abs() < 0.2, "{q:?}");
        }
        let pk = peak(&got, &StabilityBoundaries::default()).unwrap();
        assert_eq!(pk.zone, Zone::A);
        assert!((pk.magnitude_db - 20.0 * 2.3f64.log10()).abs() < 0.02);
    }

    #[test]
    fn missing_steps_and_short_dwells_are_errors_that_say_where() {
        let step_s = 50e-6;
        let p = plan(vec![50.0], 4000, 1000);
        let mut data = synthetic(&p, Complex::new(1.0, 0.0), step_s);
        data.truncate(2000);
        let e = measure(&data, &p, step_s).unwrap_err();
        assert!(e.to_string().contains("step 2100"), "{e}");
        let short = plan(vec![10.0], 1000, 900);
        let e = measure(
            &synthetic(&short, Complex::new(1.0, 0.0), step_s),
            &short,
            step_s,
        )
        .unwrap_err();
        assert!(matches!(e, SensitivityError::TooShort { .. }), "{e}");
        let nyq = plan(vec![10_000.0], 1000, 0);
        assert!(matches!(
            measure(&[], &nyq, step_s),
            Err(SensitivityError::BadFrequency { .. })
        ));
    }

    #[test]
    fn a_plan_is_recovered_from_its_events_and_uneven_dwells_are_refused() {
        let p = SinePlan {
            settle_steps: 2000,
            ..plan(vec![10.0, 20.0, 40.0], 4000, 0)
        };
        let back = SinePlan::from_events(&p.events(), ChannelName::of("x")).unwrap();
        assert_eq!(back.frequencies_hz, p.frequencies_hz);
        assert_eq!((back.start_step, back.dwell_steps), (100, 4000));
        assert_eq!(back.settle_steps, 2000);
        assert!(SinePlan::from_events(&p.events(), ChannelName::of("y")).is_err());
        let mut uneven = p.events();
        uneven[1].step += 7;
        let e = SinePlan::from_events(&uneven, ChannelName::of("x")).unwrap_err();
        assert!(e.contains("injection 2"), "{e}");
    }

    #[test]
    fn the_peak_of_nothing_is_none_and_a_nan_point_grades_d() {
        let b = StabilityBoundaries::default();
        assert!(peak(&[], &b).is_none());
        let pts = [
            SensitivityPoint::new(10.0, Complex::new(1.5, 0.0)),
            SensitivityPoint::new(20.0, Complex::new(f64::NAN, 0.0)),
        ];
        assert_eq!(peak(&pts, &b).unwrap().zone, Zone::D);
        let pts = [
            SensitivityPoint::new(10.0, Complex::new(1.5, 0.0)),
            SensitivityPoint::new(20.0, Complex::new(0.0, 4.5)),
        ];
        let pk = peak(&pts, &b).unwrap();
        assert_eq!((pk.frequency_hz, pk.zone), (20.0, Zone::C));
    }
}
