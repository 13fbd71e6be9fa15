//! Unbalance runs (thesis figs. 4.8–4.26, Table VIII): the daemon's plant step in lockstep with
//! the reference controller in-process, at a constant speed until steady state and then
//! recorded for a window; and a run-up at constant acceleration whose response envelope shows
//! the critical speed.
//!
//! The cost of a window is eq. 4.4 on one axis, `J = ∫ (W1 x² + W2 I_c²) dt` with `x` the AMB
//! sensor in µm and `I_c` the coil control current in A (the units `rotorhil_plant::tune`
//! decides), by the trapezoidal rule over the recorded samples, as the thesis evaluated Table
//! VIII.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::Plant;
use rotorhil_protocol::v2::{Manifest, SensorFrame};
use serde::Serialize;

use crate::lockstep::{run_lockstep, Event, InternalController, LockstepOptions, ScheduledEvent};

/// How long to settle and to record, and the cost weights.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RunSettings {
    pub settle_s: f64,
    pub record_s: f64,
    pub w1: f64,
    pub w2: f64,
    /// Commands beyond this are rejected (the amplifier's control range).
    pub max_current_a: f64,
}

/// One recorded sample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Sample {
    pub time_s: f64,
    pub amb_x_m: f64,
    pub amb_y_m: f64,
    pub disk_x_m: f64,
    pub disk_y_m: f64,
    pub current_x_a: f64,
    pub current_y_a: f64,
}

impl Sample {
    /// The sample of a frame of the RK-4 channel order (`amb_x, amb_y, disk_x, disk_y`; axes
    /// x, y).
    fn of(r: &SensorFrame, t0_s: f64) -> Self {
        Sample {
            time_s: r.sim_time_ns as f64 * 1e-9 - t0_s,
            amb_x_m: r.sensor_m[0],
            amb_y_m: r.sensor_m[1],
            disk_x_m: r.sensor_m[2],
            disk_y_m: r.sensor_m[3],
            current_x_a: r.coil_current_a[0],
            current_y_a: r.coil_current_a[1],
        }
    }
}

/// The 1× harmonic of a channel: amplitude and phase of `a cos(Ωt) + b sin(Ωt)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Harmonic {
    pub amplitude_m: f64,
    pub phase_deg: f64,
}

/// What a constant-speed run gives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpeedRun {
    pub speed_rpm: f64,
    pub amb_x: Harmonic,
    pub amb_y: Harmonic,
    pub disk_x: Harmonic,
    pub disk_y: Harmonic,
    /// Eq. 4.4 over the window, per axis.
    pub cost_x: f64,
    pub cost_y: f64,
    /// The steady-state window, from its first sample (t = 0).
    #[serde(skip)]
    pub samples: Vec<Sample>,
}

/// One point of a run-up envelope.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct EnvelopePoint {
    pub speed_rpm: f64,
    /// Half the peak-to-peak over one window, per channel.
    pub amb_x_m: f64,
    pub amb_y_m: f64,
    pub disk_x_m: f64,
    pub disk_y_m: f64,
}

fn options(
    steps: u64,
    events: Vec<ScheduledEvent>,
    max_current_a: f64,
    manifest: &Manifest,
) -> LockstepOptions {
    LockstepOptions {
        steps,
        input_delay_steps: 1,
        events,
        max_current_a,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: *manifest,
    }
}

/// Least-squares fit of `c₀ + c₁ t + a cos(Ωt) + b sin(Ωt)` (the trend absorbs a slow drift,
/// such as an integrator still pulling the rotor up against gravity), as the phasor
/// `P = a − j b` (so the signal is `Re(P e^{jΩt})` plus the trend); NaN where the fit is
/// singular. Exact for a sinusoid over any window, whole number of periods or not.
pub fn fit_phasor(samples: &[(f64, f64)], omega_rad_per_s: f64) -> nalgebra::Complex<f64> {
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    let mut atb = nalgebra::Vector4::<f64>::zeros();
    for &(t, v) in samples {
        let (s, c) = (omega_rad_per_s * t).sin_cos();
        let row = nalgebra::Vector4::new(1.0, t, c, s);
        ata += row * row.transpose();
        atb += row * v;
    }
    match ata.lu().solve(&atb) {
        Some(p) => nalgebra::Complex::new(p[2], -p[3]),
        None => nalgebra::Complex::new(f64::NAN, f64::NAN),
    }
}

/// The 1× harmonic of `samples` at `omega_rad_per_s` ([`fit_phasor`]).
pub fn fit_harmonic(samples: &[(f64, f64)], omega_rad_per_s: f64) -> Harmonic {
    let p = fit_phasor(samples, omega_rad_per_s);
    let (a, b) = (p.re, -p.im);
    Harmonic {
        amplitude_m: a.hypot(b),
        phase_deg: b.atan2(a).to_degrees(),
    }
}

/// Eq. 4.4 over `samples` by the trapezoidal rule (x in µm, current in A).
pub fn window_cost(samples: &[(f64, f64, f64)], w1: f64, w2: f64) -> f64 {
    let f = |&(_, x_m, i_a): &(f64, f64, f64)| {
        let x_um = x_m * 1e6;
        w1 * x_um * x_um + w2 * i_a * i_a
    };
    samples
        .windows(2)
        .map(|w| 0.5 * (f(&w[0]) + f(&w[1])) * (w[1].0 - w[0].0))
        .sum()
}

/// Runs `controller` at `speed_rpm`: `settle_s` to steady state, then `record_s` recorded.
pub fn run_at_speed(
    plant: &Plant,
    controller: InternalController,
    speed_rpm: f64,
    s: &RunSettings,
) -> SpeedRun {
    let omega = speed_rpm * RAD_PER_S_PER_RPM;
    let settle = (s.settle_s / plant.step_s).round() as u64;
    let record = (s.record_s / plant.step_s).round() as u64 + 1;
    let mut state = plant.initial_state(omega);
    let manifest = *controller.manifest();
    let mut source = controller;
    let t0 = settle as f64 * plant.step_s;
    let mut samples = Vec::with_capacity(record as usize);
    run_lockstep(
        plant,
        &mut state,
        &mut source,
        &options(settle + record, Vec::new(), s.max_current_a, &manifest),
        &mut |r, _| {
            if r.step >= settle {
                samples.push(Sample::of(r, t0));
            }
        },
    );
    let channel = |f: fn(&Sample) -> f64| -> Vec<(f64, f64)> {
        samples.iter().map(|p| (p.time_s, f(p))).collect()
    };
    let cost = |x: fn(&Sample) -> f64, i: fn(&Sample) -> f64| {
        let v: Vec<(f64, f64, f64)> = samples.iter().map(|p| (p.time_s, x(p), i(p))).collect();
        window_cost(&v, s.w1, s.w2)
    };
    SpeedRun {
        speed_rpm,
        amb_x: fit_harmonic(&channel(|p| p.amb_x_m), omega),
        amb_y: fit_harmonic(&channel(|p| p.amb_y_m), omega),
        disk_x: fit_harmonic(&channel(|p| p.disk_x_m), omega),
        disk_y: fit_harmonic(&channel(|p| p.disk_y_m), omega),
        cost_x: cost(|p| p.amb_x_m, |p| p.current_x_a),
        cost_y: cost(|p| p.amb_y_m, |p| p.current_y_a),
        samples,
    }
}

/// A run-up from rest to `to_rpm` at `accel_rpm_per_s`: the response envelope in windows of
/// `window_s` (half the peak-to-peak in each), against the speed at the window's middle.
pub fn run_up(
    plant: &Plant,
    controller: InternalController,
    to_rpm: f64,
    accel_rpm_per_s: f64,
    window_s: f64,
    max_current_a: f64,
) -> Vec<EnvelopePoint> {
    let ramp_s = to_rpm / accel_rpm_per_s;
    let steps = (ramp_s / plant.step_s).round() as u64;
    let window = ((window_s / plant.step_s).round() as usize).max(2);
    let mut state = plant.initial_state(0.0);
    let manifest = *controller.manifest();
    let mut source = controller;
    let events = vec![ScheduledEvent {
        step: 0,
        event: Event::SetSpeed {
            speed_rpm: to_rpm,
            accel_rpm_per_s,
        },
    }];
    let mut out = Vec::new();
    let mut lo = [f64::INFINITY; 4];
    let mut hi = [f64::NEG_INFINITY; 4];
    let (mut n, mut speed_sum) = (0usize, 0.0);
    run_lockstep(
        plant,
        &mut state,
        &mut source,
        &options(steps, events, max_current_a, &manifest),
        &mut |r, _| {
            // The RK-4 order: amb_x, amb_y, disk_x, disk_y.
            let v = [r.sensor_m[0], r.sensor_m[1], r.sensor_m[2], r.sensor_m[3]];
            for k in 0..4 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
            speed_sum += r.speed_rad_per_s;
            n += 1;
            if n == window {
                let half = |k: usize| 0.5 * (hi[k] - lo[k]);
                out.push(EnvelopePoint {
                    speed_rpm: speed_sum / n as f64 / RAD_PER_S_PER_RPM,
                    amb_x_m: half(0),
                    amb_y_m: half(1),
                    disk_x_m: half(2),
                    disk_y_m: half(3),
                });
                lo = [f64::INFINITY; 4];
                hi = [f64::NEG_INFINITY; 4];
                n = 0;
                speed_sum = 0.0;
            }
        },
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_fit_recovers_a_harmonic_on_a_drift_over_a_fractional_number_of_periods() {
        let omega = 2000.0 * RAD_PER_S_PER_RPM;
        let samples: Vec<(f64, f64)> = (0..2001)
            .map(|k| {
                let t = k as f64 * 50e-6;
                (t, 3e-6 + 1e-5 * t + 2e-5 * (omega * t - 0.5).cos())
            })
            .collect();
        let h = fit_harmonic(&samples, omega);
        assert!((h.amplitude_m / 2e-5 - 1.0).abs() < 1e-9, "{h:?}");
        assert!((h.phase_deg - 0.5f64.to_degrees()).abs() < 1e-6, "{h:?}");
    }

    #[test]
    fn the_cost_of_a_constant_is_its_integral() {
        // x = 2 µm, I = 0.01 A for 0.1 s: (4 + 19000 × 1e-4) × 0.1 = 0.59.
        let v: Vec<(f64, f64, f64)> = (0..=100).map(|k| (k as f64 * 1e-3, 2e-6, 0.01)).collect();
        assert!((window_cost(&v, 1.0, 19_000.0) - 0.59).abs() < 1e-12);
    }
}
