//! Unbalance runs (thesis figs. 4.8–4.26, Table VIII): the daemon's plant step in lockstep with
//! the reference controller in-process, at a constant speed until steady state and then
//! recorded for a window; and a run-up at constant acceleration whose response envelope shows
//! the critical speed.
//!
//! Any rig: every sensor channel and current axis of the manifest, by its names. The cost of a
//! window is eq. 4.4 on one current axis, `J = ∫ (W1 x² + W2 I_c²) dt` with `x` the sensor the
//! manifest says the axis is controlled from (its position sensor: on the thesis rig `amb_x`
//! for axis `amb_x`) in µm and `I_c` the axis's coil control current in A (the units
//! `rotorhil_plant::tune` decides), by the trapezoidal rule over the recorded samples, as the
//! thesis evaluated Table VIII.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::plant::Plant;
use rotorhil_protocol::v2::{name_str, Manifest, SensorFrame};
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

/// What a run's signals are called, from the manifest: every sensor channel, and every
/// current axis with the sensor it is controlled from (its position sensor, the manifest's
/// `AxisChannel::sensor`), which is the sensor its eq. 4.4 cost weighs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RunChannels {
    pub sensors: Vec<SensorName>,
    pub axes: Vec<AxisName>,
}

/// A sensor channel of the manifest.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SensorName {
    pub name: String,
    /// The rotor station it measures at (1-based, as in the rotor file).
    pub station: u16,
    /// Its direction: angle from x towards y (degrees).
    pub angle_deg: f64,
}

/// A current axis of the manifest and the sensor it is controlled from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisName {
    pub name: String,
    pub sensor: String,
    /// Index of `sensor` among the manifest's sensor channels.
    #[serde(skip)]
    pub sensor_index: usize,
}

/// A signal name the rig does not have; the message lists the ones it has.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("no {kind} `{name}` on this rig; it has: {valid}")]
pub struct UnknownName {
    /// `sensor channel` or `current axis`.
    pub kind: &'static str,
    pub name: String,
    /// The valid names, comma-separated, in manifest order.
    pub valid: String,
}

impl RunChannels {
    /// The channels of `manifest`. An axis without a position sensor in the manifest (no rig
    /// file allows one) names sensor index 0, so nothing downstream indexes out of range.
    pub fn of(manifest: &Manifest) -> Self {
        let sensors: Vec<SensorName> = manifest
            .sensors()
            .iter()
            .map(|c| SensorName {
                name: name_str(&c.name).to_owned(),
                station: c.station,
                angle_deg: c.angle_rad.to_degrees(),
            })
            .collect();
        let axes = manifest
            .axes()
            .iter()
            .map(|a| {
                let sensor_index = Some(usize::from(a.sensor))
                    .filter(|&s| s < sensors.len())
                    .unwrap_or(0);
                AxisName {
                    name: name_str(&a.name).to_owned(),
                    sensor: sensors
                        .get(sensor_index)
                        .map(|s| s.name.clone())
                        .unwrap_or_default(),
                    sensor_index,
                }
            })
            .collect();
        RunChannels { sensors, axes }
    }

    /// The index of the sensor channel called `name`.
    pub fn sensor_index(&self, name: &str) -> Result<usize, UnknownName> {
        self.sensors
            .iter()
            .position(|s| s.name == name)
            .ok_or_else(|| UnknownName {
                kind: "sensor channel",
                name: name.to_owned(),
                valid: join(self.sensors.iter().map(|s| s.name.as_str())),
            })
    }

    /// The index of the current axis called `name`.
    pub fn axis_index(&self, name: &str) -> Result<usize, UnknownName> {
        self.axes
            .iter()
            .position(|a| a.name == name)
            .ok_or_else(|| UnknownName {
                kind: "current axis",
                name: name.to_owned(),
                valid: join(self.axes.iter().map(|a| a.name.as_str())),
            })
    }

    /// The orbit planes: pairs of radial channels at one station whose directions are
    /// perpendicular, each ordered so the second is 90° on from the first (the orbit is drawn
    /// with the first horizontal, the second vertical, as x and y). A channel pairs at most
    /// once, with the first perpendicular partner after it in manifest order; one with no
    /// partner is in no plane (its time response still shows).
    pub fn orbit_planes(&self) -> Vec<OrbitPlane> {
        let mut used = vec![false; self.sensors.len()];
        let mut planes = Vec::new();
        for i in 0..self.sensors.len() {
            if used[i] {
                continue;
            }
            let a = &self.sensors[i];
            let partner = (i + 1..self.sensors.len()).find(|&j| {
                let b = &self.sensors[j];
                !used[j]
                    && b.station == a.station
                    && (b.angle_deg - a.angle_deg).to_radians().cos().abs() < 1e-6
            });
            let Some(j) = partner else { continue };
            used[i] = true;
            used[j] = true;
            let b = &self.sensors[j];
            // +90° from `first` to `second` (counter-clockwise, x towards y).
            let turn = (b.angle_deg - a.angle_deg).to_radians().sin();
            let (first, second) = if turn > 0.0 { (i, j) } else { (j, i) };
            planes.push(OrbitPlane {
                station: a.station,
                first,
                second,
            });
        }
        planes
    }
}

/// Two perpendicular sensor channels at one station (indices into the manifest's sensors),
/// `second` 90° on from `first`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct OrbitPlane {
    pub station: u16,
    pub first: usize,
    pub second: usize,
}

fn join<'a>(names: impl Iterator<Item = &'a str>) -> String {
    names.collect::<Vec<_>>().join(", ")
}

/// A value with the name of its channel, serialized as one entry of a JSON object keyed by
/// the names ([`by_name`]), so a client reads e.g. `harmonics.amb_x.amplitude_m`.
#[derive(Debug, Clone, PartialEq)]
pub struct Named<T> {
    pub name: String,
    pub value: T,
}

/// Serializes named values as an object in their order (the manifest's): names are unique
/// within a rig (the rig file refuses duplicates).
pub fn by_name<T: Serialize, S: serde::Serializer>(
    values: &[Named<T>],
    s: S,
) -> Result<S::Ok, S::Error> {
    use serde::ser::SerializeMap;
    let mut m = s.serialize_map(Some(values.len()))?;
    for v in values {
        m.serialize_entry(&v.name, &v.value)?;
    }
    m.end()
}

fn find<'a, T>(values: &'a [Named<T>], name: &str) -> Option<&'a T> {
    values.iter().find(|v| v.name == name).map(|v| &v.value)
}

/// The steady-state window of a run, from its first sample (t = 0).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Window {
    pub time_s: Vec<f64>,
    /// Per sensor channel (manifest order), its reading at each time (m).
    pub sensor_m: Vec<Vec<f64>>,
    /// Per current axis (manifest order), the coil control current the frame reports (A).
    pub current_a: Vec<Vec<f64>>,
}

impl Window {
    fn new(sensors: usize, axes: usize, capacity: usize) -> Self {
        Window {
            time_s: Vec::with_capacity(capacity),
            sensor_m: vec![Vec::with_capacity(capacity); sensors],
            current_a: vec![Vec::with_capacity(capacity); axes],
        }
    }

    fn push(&mut self, r: &SensorFrame, t0_s: f64) {
        self.time_s.push(r.sim_time_ns as f64 * 1e-9 - t0_s);
        for (k, v) in self.sensor_m.iter_mut().enumerate() {
            v.push(r.sensor_m.get(k).copied().unwrap_or(f64::NAN));
        }
        for (k, v) in self.current_a.iter_mut().enumerate() {
            v.push(r.coil_current_a.get(k).copied().unwrap_or(f64::NAN));
        }
    }

    /// `(t, value)` pairs of one signal.
    fn series(&self, values: &[f64]) -> Vec<(f64, f64)> {
        self.time_s
            .iter()
            .copied()
            .zip(values.iter().copied())
            .collect()
    }
}

/// The 1× harmonic of a channel: amplitude and phase of `a cos(Ωt) + b sin(Ωt)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Harmonic {
    pub amplitude_m: f64,
    pub phase_deg: f64,
}

/// What one current axis did over the window.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct AxisRun {
    /// The sensor the axis is controlled from, whose reading the cost weighs.
    pub sensor: String,
    /// Eq. 4.4 over the window (W1 µm²·s + W2 A²·s).
    pub cost: f64,
    /// The 1× harmonic of the coil control current (amplitude in A).
    pub current_amplitude_a: f64,
    pub current_phase_deg: f64,
}

/// What a constant-speed run gives.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SpeedRun {
    pub speed_rpm: f64,
    /// The 1× harmonic of every sensor channel, manifest order.
    #[serde(serialize_with = "by_name")]
    pub harmonics: Vec<Named<Harmonic>>,
    /// Every current axis: its cost and current, manifest order.
    #[serde(serialize_with = "by_name")]
    pub axes: Vec<Named<AxisRun>>,
    /// The steady-state window.
    #[serde(skip)]
    pub window: Window,
}

impl SpeedRun {
    /// The harmonic of the sensor channel called `name`.
    pub fn harmonic(&self, name: &str) -> Option<Harmonic> {
        find(&self.harmonics, name).copied()
    }

    /// What the current axis called `name` did.
    pub fn axis(&self, name: &str) -> Option<&AxisRun> {
        find(&self.axes, name)
    }
}

/// One point of a run-up envelope.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EnvelopePoint {
    pub speed_rpm: f64,
    /// Half the peak-to-peak over one window, per sensor channel (manifest order).
    #[serde(serialize_with = "by_name")]
    pub half_peak_to_peak_m: Vec<Named<f64>>,
}

impl EnvelopePoint {
    /// The envelope of the sensor channel called `name`.
    pub fn of(&self, name: &str) -> Option<f64> {
        find(&self.half_peak_to_peak_m, name).copied()
    }
}

/// The point of `envelope` where sensor channel `sensor` (its index) is largest; `None` for
/// an empty envelope.
pub fn envelope_peak(envelope: &[EnvelopePoint], sensor: usize) -> Option<&EnvelopePoint> {
    let at = |p: &EnvelopePoint| {
        p.half_peak_to_peak_m
            .get(sensor)
            .map_or(f64::NEG_INFINITY, |v| v.value)
    };
    envelope.iter().max_by(|a, b| at(a).total_cmp(&at(b)))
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

/// Runs `controller` at `speed_rpm`: `settle_s` to steady state, then `record_s` recorded;
/// every sensor channel and current axis of the controller's manifest, by its names.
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
    let channels = RunChannels::of(&manifest);
    let mut source = controller;
    let t0 = settle as f64 * plant.step_s;
    let mut window = Window::new(channels.sensors.len(), channels.axes.len(), record as usize);
    run_lockstep(
        plant,
        &mut state,
        &mut source,
        &options(settle + record, Vec::new(), s.max_current_a, &manifest),
        &mut |r, _| {
            if r.step >= settle {
                window.push(r, t0);
            }
        },
    );
    let harmonics = channels
        .sensors
        .iter()
        .zip(&window.sensor_m)
        .map(|(c, v)| Named {
            name: c.name.clone(),
            value: fit_harmonic(&window.series(v), omega),
        })
        .collect();
    let axes = channels
        .axes
        .iter()
        .zip(&window.current_a)
        .map(|(a, i)| {
            let x = &window.sensor_m[a.sensor_index];
            let v: Vec<(f64, f64, f64)> = window
                .time_s
                .iter()
                .zip(x.iter().zip(i))
                .map(|(&t, (&x, &i))| (t, x, i))
                .collect();
            let current = fit_harmonic(&window.series(i), omega);
            Named {
                name: a.name.clone(),
                value: AxisRun {
                    sensor: a.sensor.clone(),
                    cost: window_cost(&v, s.w1, s.w2),
                    current_amplitude_a: current.amplitude_m,
                    current_phase_deg: current.phase_deg,
                },
            }
        })
        .collect();
    SpeedRun {
        speed_rpm,
        harmonics,
        axes,
        window,
    }
}

/// A run-up from rest to `to_rpm` at `accel_rpm_per_s`: the response envelope of every sensor
/// channel in windows of `window_s` (half the peak-to-peak in each), against the speed at the
/// window's middle.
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
    let names: Vec<String> = RunChannels::of(&manifest)
        .sensors
        .into_iter()
        .map(|c| c.name)
        .collect();
    let mut source = controller;
    let events = vec![ScheduledEvent {
        step: 0,
        event: Event::SetSpeed {
            speed_rpm: to_rpm,
            accel_rpm_per_s,
        },
    }];
    let mut out = Vec::new();
    let channels = names.len();
    let mut lo = vec![f64::INFINITY; channels];
    let mut hi = vec![f64::NEG_INFINITY; channels];
    let (mut n, mut speed_sum) = (0usize, 0.0);
    run_lockstep(
        plant,
        &mut state,
        &mut source,
        &options(steps, events, max_current_a, &manifest),
        &mut |r, _| {
            for (k, &v) in r.sensor_m.iter().take(channels).enumerate() {
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
            speed_sum += r.speed_rad_per_s;
            n += 1;
            if n == window {
                out.push(EnvelopePoint {
                    speed_rpm: speed_sum / n as f64 / RAD_PER_S_PER_RPM,
                    half_peak_to_peak_m: names
                        .iter()
                        .zip(lo.iter().zip(&hi))
                        .map(|(name, (lo, hi))| Named {
                            name: name.clone(),
                            value: 0.5 * (hi - lo),
                        })
                        .collect(),
                });
                lo.fill(f64::INFINITY);
                hi.fill(f64::NEG_INFINITY);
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
