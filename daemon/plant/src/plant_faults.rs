//! The plant's active faults (sensor, amplifier/AMB and mechanical; link faults are the loop's)
//! and the sensor-fault pipeline of [`crate::plant::Plant::sense`].
//!
//! Everything lives in [`PlantFaults`], a fixed-size part of the plant state: applying,
//! clearing, sensing and stepping never allocate, and a cloned state carries its faults.
//!
//! Slots: one per sensor kind and channel, one per axis for an open coil, one each for the
//! other kinds. A fault in an occupied slot replaces it (a second offset on `amb_x` is the new
//! offset, not the sum; a new drift starts again from 0 at its own step). A clear uses [`FaultTarget::matches`] on every occupied slot, so
//! `{"fault": "all"}` clears every plant fault and `coil_open` without an axis both axes.
//!
//! Sensor pipeline, per channel (`d` the true displacement, `g`, `o`, `n` the sensor's own
//! gain, offset and noise):
//! 1. analog: `a = s · (f·g·d + o + n) + Δ + r·(k − k₀)·T + n_f` with `f` the gain fault's
//!    factor, `s = −1` for a sign flip (the whole probe wired the wrong way round), `Δ` the
//!    offset fault, `r` the drift rate from the fault's step `k₀` (integer steps, so the drift
//!    is exactly 0 at `k₀`), `n_f` the noise fault's extra noise;
//! 2. the converter (clamped, quantised) as for a healthy channel;
//! 3. a dropout replaces the code (0, the top or the bottom code);
//! 4. the result enters the channel's history ring (every sense, faults or not);
//! 5. a delay of `N` returns the ring's sample of `N` steps ago (the oldest there is while the
//!    ring holds fewer); a stuck channel returns the last sample it gave before the fault.
//!
//! The sensors' own noise is drawn for every channel in the same order whether or not a fault is
//! active, and the noise fault draws from a second generator (seeded from `plant.noise_seed`
//! with [`FAULT_NOISE_SALT`]) only while it is active: a run without faults keeps its bits, and
//! a fault on one channel leaves the noise of the others unchanged.

use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use rand_distr::{Distribution, StandardNormal};

use crate::fault::{
    Coil, DropoutReads, Fault, FaultKind, FaultNames, FaultTarget, MAX_SENSOR_DELAY_STEPS,
};
use crate::keyframe::{FaultsKeyframe, RngPosition};
use crate::plant::Sample;
use crate::plant::MAX_AXES;
use crate::rig::Sensor;
use crate::unbalance::Unbalance;
use rotorhil_protocol::v2::MAX_SENSORS;

/// XORed into `plant.noise_seed` for the fault noise generator ("faults!!" in ASCII): a fixed
/// constant, so a run is reproducible from the rig file alone.
pub const FAULT_NOISE_SALT: u64 = 0x6661_756c_7473_2121;

/// Samples kept per channel: the present one and [`MAX_SENSOR_DELAY_STEPS`] before it.
const RING: usize = MAX_SENSOR_DELAY_STEPS as usize + 1;

/// The sensor kinds, in slot order.
const SENSOR_KINDS: [FaultKind; 8] = [
    FaultKind::SensorStuck,
    FaultKind::SensorOffset,
    FaultKind::SensorDrift,
    FaultKind::SensorGain,
    FaultKind::SensorNoise,
    FaultKind::SensorDropout,
    FaultKind::SensorSignFlip,
    FaultKind::SensorDelay,
];

/// Slot indices: 8 sensor kinds × [`MAX_SENSORS`] channels (kind-major), one open coil per
/// axis, then the other kinds.
mod slot {
    use super::{MAX_AXES, MAX_SENSORS};
    pub const SENSORS: usize = 8 * MAX_SENSORS;
    pub const COIL_OPEN: usize = SENSORS;
    pub const CURRENT_LIMIT: usize = COIL_OPEN + MAX_AXES;
    pub const BANDWIDTH: usize = CURRENT_LIMIT + 1;
    pub const BIAS_LOSS: usize = CURRENT_LIMIT + 2;
    pub const POWER_LOSS: usize = CURRENT_LIMIT + 3;
    pub const FORCE_STEP: usize = CURRENT_LIMIT + 4;
    pub const UNBALANCE: usize = CURRENT_LIMIT + 5;
    pub const COUNT: usize = CURRENT_LIMIT + 6;
}

/// An active fault and the step it was applied at (the drift's and the force step's origin).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ActiveFault {
    pub fault: Fault,
    pub since_step: u64,
}

/// A held force at a station (see [`crate::station_force`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeldForce {
    pub station: usize,
    pub force_x_n: f64,
    pub force_y_n: f64,
    pub since_step: u64,
}

/// The faults acting on the plant, and what they need to remember (see the module docs).
#[derive(Debug, Clone)]
pub struct PlantFaults {
    slots: [Option<ActiveFault>; slot::COUNT],
    /// Whether any sensor fault is active on each channel (the healthy path is taken if not).
    channel_faulted: [bool; MAX_SENSORS],
    /// The last sample each channel gave (what a stuck channel repeats).
    last_output: [Sample; MAX_SENSORS],
    /// What each stuck channel repeats.
    stuck_at: [Sample; MAX_SENSORS],
    /// Pre-delay samples, `RING` per channel; `head` is the newest, `filled` how many are valid.
    history: [[Sample; RING]; MAX_SENSORS],
    head: usize,
    filled: usize,
    noise_rng: ChaCha8Rng,
    /// The bandwidth fault's desired current per axis (A), see `Plant::step`.
    pub(crate) desired_current_a: [f64; crate::plant::MAX_AXES],
}

/// The per-axis state of the magnet that the step's force computation needs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MagnetFaults {
    /// Positive coil open, negative coil open.
    pub open: [bool; 2],
    pub bias_lost: bool,
}

impl MagnetFaults {
    /// Whether the magnet deviates from its healthy law.
    pub fn any(&self) -> bool {
        self.open[0] || self.open[1] || self.bias_lost
    }
}

impl PlantFaults {
    /// No fault; the noise fault generator seeded from `noise_seed` (see [`FAULT_NOISE_SALT`]).
    pub fn new(noise_seed: u64) -> Self {
        PlantFaults {
            slots: [None; slot::COUNT],
            channel_faulted: [false; MAX_SENSORS],
            last_output: [Sample::default(); MAX_SENSORS],
            stuck_at: [Sample::default(); MAX_SENSORS],
            history: [[Sample::default(); RING]; MAX_SENSORS],
            head: 0,
            filled: 0,
            noise_rng: ChaCha8Rng::seed_from_u64(noise_seed ^ FAULT_NOISE_SALT),
            desired_current_a: [0.0; crate::plant::MAX_AXES],
        }
    }

    /// The slot of a plant fault; None for a link fault, an instant one (the impulse), or a
    /// channel or axis not resolved to an index within the frame's.
    fn slot_of(fault: &Fault) -> Option<usize> {
        let kind = fault.kind();
        if let Some(ch) = fault.channel() {
            let k = SENSOR_KINDS.iter().position(|&s| s == kind)?;
            let ch = ch.index().filter(|&c| c < MAX_SENSORS)?;
            return Some(k * MAX_SENSORS + ch);
        }
        Some(match *fault {
            Fault::CoilOpen { axis, .. } => {
                slot::COIL_OPEN + axis.index().filter(|&k| k < MAX_AXES)?
            }
            Fault::CurrentLimit { .. } => slot::CURRENT_LIMIT,
            Fault::AmplifierBandwidth { .. } => slot::BANDWIDTH,
            Fault::BiasLoss {} => slot::BIAS_LOSS,
            Fault::PowerLoss {} => slot::POWER_LOSS,
            Fault::ForceStep { .. } => slot::FORCE_STEP,
            Fault::UnbalanceChange { .. } => slot::UNBALANCE,
            _ => return None,
        })
    }

    /// Puts `fault` in its slot at `step`; returns what it replaced. A stuck channel freezes
    /// the last sample it gave. Link and instant faults are not kept (None, nothing stored).
    pub fn insert(&mut self, fault: Fault, step: u64) -> Option<ActiveFault> {
        let s = Self::slot_of(&fault)?;
        if let Fault::SensorStuck { .. } = fault {
            // A stuck channel that is stuck again keeps its frozen value (the last sample it
            // gave before the fault is that value).
            let ch = s % MAX_SENSORS;
            if self.slots[s].is_none() {
                self.stuck_at[ch] = self.last_output[ch];
            }
        }
        let old = self.slots[s].replace(ActiveFault {
            fault,
            since_step: step,
        });
        self.refresh_channels();
        old
    }

    /// Removes every fault `target` names, calling `on_clear` with each (before it is gone).
    pub fn remove_matching(&mut self, target: &FaultTarget, mut on_clear: impl FnMut(ActiveFault)) {
        for s in self.slots.iter_mut() {
            if let Some(a) = *s {
                if target.matches(&a.fault) {
                    on_clear(a);
                    *s = None;
                }
            }
        }
        self.refresh_channels();
    }

    fn refresh_channels(&mut self) {
        for ch in 0..MAX_SENSORS {
            self.channel_faulted[ch] =
                (0..SENSOR_KINDS.len()).any(|k| self.slots[k * MAX_SENSORS + ch].is_some());
        }
    }

    /// Every active plant fault with its step, in slot order (for reports and tests).
    pub fn active(&self) -> impl Iterator<Item = &ActiveFault> {
        self.slots.iter().flatten()
    }

    fn sensor_fault(&self, kind_index: usize, ch: usize) -> Option<ActiveFault> {
        self.slots[kind_index * MAX_SENSORS + ch]
    }

    /// Whether the amplifiers have lost power.
    pub fn power_lost(&self) -> bool {
        self.slots[slot::POWER_LOSS].is_some()
    }

    /// The lowered coil current limit (A), if any.
    pub fn current_limit_a(&self) -> Option<f64> {
        match self.slots[slot::CURRENT_LIMIT] {
            Some(ActiveFault {
                fault: Fault::CurrentLimit { limit_a },
                ..
            }) => Some(limit_a),
            _ => None,
        }
    }

    /// The lowered amplifier bandwidth (Hz), if any.
    pub fn bandwidth_hz(&self) -> Option<f64> {
        match self.slots[slot::BANDWIDTH] {
            Some(ActiveFault {
                fault: Fault::AmplifierBandwidth { bandwidth_hz },
                ..
            }) => Some(bandwidth_hz),
            _ => None,
        }
    }

    /// The magnet faults of axis `k` (manifest order: 0 x, 1 y on the RK-4 rig); the bias
    /// loss acts on every axis.
    pub fn magnet(&self, k: usize) -> MagnetFaults {
        let coil_slot = (k < MAX_AXES).then_some(slot::COIL_OPEN + k);
        let open = match coil_slot.and_then(|s| self.slots[s]) {
            Some(ActiveFault {
                fault: Fault::CoilOpen { coil, .. },
                ..
            }) => [coil == Coil::Positive, coil == Coil::Negative],
            _ => [false, false],
        };
        MagnetFaults {
            open,
            bias_lost: self.slots[slot::BIAS_LOSS].is_some(),
        }
    }

    /// The held force at a station, if any.
    pub fn held_force(&self) -> Option<HeldForce> {
        match self.slots[slot::FORCE_STEP] {
            Some(ActiveFault {
                fault:
                    Fault::ForceStep {
                        station,
                        force_x_n,
                        force_y_n,
                    },
                since_step,
            }) => Some(HeldForce {
                station,
                force_x_n,
                force_y_n,
                since_step,
            }),
            _ => None,
        }
    }

    /// The extra unbalance (added to the present one as a vector), if any.
    pub fn extra_unbalance(&self) -> Option<Unbalance> {
        match self.slots[slot::UNBALANCE] {
            Some(ActiveFault {
                fault:
                    Fault::UnbalanceChange {
                        magnitude_kg_m,
                        phase_deg,
                    },
                ..
            }) => Some(Unbalance {
                magnitude_kg_m,
                phase_rad: phase_deg.to_radians(),
            }),
            _ => None,
        }
    }

    /// One channel's sample at step `step` of true displacement `d` (draws the sensor's own
    /// noise from `rng` exactly as a healthy channel does), through the pipeline of the module
    /// docs; records it for the delay ring and the stuck value. Call for every channel in
    /// frame order, then [`PlantFaults::end_sense`].
    /// A channel beyond the frame's [`MAX_SENSORS`] (none passes the rig's checks) reads as a
    /// healthy channel and keeps no history.
    pub fn sample(
        &mut self,
        ch: usize,
        sensor: &Sensor,
        d: f64,
        step: u64,
        step_s: f64,
        rng: &mut ChaCha8Rng,
    ) -> Sample {
        let own = own_noise(sensor, rng);
        if ch >= MAX_SENSORS {
            return convert(sensor, sensor.gain * d + sensor.offset_m + own);
        }
        let pre = if !self.channel_faulted[ch] {
            convert(sensor, sensor.gain * d + sensor.offset_m + own)
        } else {
            self.faulted_pre_delay(ch, sensor, d, own, step, step_s)
        };
        let slot = (self.head + 1) % RING;
        self.history[ch][slot] = pre;
        let mut out = pre;
        if self.channel_faulted[ch] {
            if let Some(ActiveFault {
                fault: Fault::SensorDelay { delay_steps, .. },
                ..
            }) = self.sensor_fault(7, ch)
            {
                // `filled` counts the samples before this one; this one is in too.
                let back = (delay_steps as usize).min(RING - 1).min(self.filled);
                out = self.history[ch][(slot + RING - back) % RING];
            }
            if self.sensor_fault(0, ch).is_some() {
                out = self.stuck_at[ch];
            }
        }
        self.last_output[ch] = out;
        out
    }

    /// Advances the history ring after every channel of a sense.
    pub fn end_sense(&mut self) {
        self.head = (self.head + 1) % RING;
        self.filled = (self.filled + 1).min(RING - 1);
    }

    /// Steps 1–3 of the pipeline for a channel with some fault.
    fn faulted_pre_delay(
        &mut self,
        ch: usize,
        sensor: &Sensor,
        d: f64,
        own: f64,
        step: u64,
        step_s: f64,
    ) -> Sample {
        let gain = match self.sensor_fault(3, ch) {
            Some(ActiveFault {
                fault: Fault::SensorGain { factor, .. },
                ..
            }) => sensor.gain * factor,
            _ => sensor.gain,
        };
        let mut a = gain * d + sensor.offset_m + own;
        if self.sensor_fault(6, ch).is_some() {
            a = -a;
        }
        if let Some(ActiveFault {
            fault: Fault::SensorOffset { offset_m, .. },
            ..
        }) = self.sensor_fault(1, ch)
        {
            a += offset_m;
        }
        if let Some(ActiveFault {
            fault: Fault::SensorDrift { drift_m_per_s, .. },
            since_step,
        }) = self.sensor_fault(2, ch)
        {
            a += drift_m_per_s * (step.saturating_sub(since_step) as f64 * step_s);
        }
        if let Some(ActiveFault {
            fault: Fault::SensorNoise { noise_rms_m, .. },
            ..
        }) = self.sensor_fault(4, ch)
        {
            let z: f64 =
                <StandardNormal as Distribution<f64>>::sample(&StandardNormal, &mut self.noise_rng);
            a += noise_rms_m * z;
        }
        let s = convert(sensor, a);
        match self.sensor_fault(5, ch) {
            Some(ActiveFault {
                fault: Fault::SensorDropout { reads, .. },
                ..
            }) => {
                let (lsb, max_code) = converter(sensor);
                let code = match reads {
                    DropoutReads::Zero => 0,
                    DropoutReads::RailHigh => max_code,
                    DropoutReads::RailLow => -max_code - 1,
                } as i32;
                Sample {
                    code,
                    value_m: f64::from(code) * lsb,
                }
            }
            _ => s,
        }
    }
}

impl PlantFaults {
    /// The faults and the pipeline's memory for a keyframe: `sensors` channels, `axes` axes.
    pub(crate) fn to_keyframe(&self, sensors: usize, axes: usize) -> FaultsKeyframe {
        let sensors = sensors.min(MAX_SENSORS);
        FaultsKeyframe {
            active: self.active().copied().collect(),
            last_output: self.last_output[..sensors].to_vec(),
            stuck_at: self.stuck_at[..sensors].to_vec(),
            history: self.history[..sensors].iter().map(|r| r.to_vec()).collect(),
            head: self.head as u32,
            filled: self.filled as u32,
            noise_rng: RngPosition::of(&self.noise_rng),
            desired_current_a: self.desired_current_a[..axes.min(MAX_AXES)].to_vec(),
        }
    }

    /// The faults of a keyframe, checked against the rig (`names`, `sensors` channels, `axes`
    /// axes, the noise seed); the error says what does not fit.
    pub(crate) fn from_keyframe(
        kf: &FaultsKeyframe,
        names: &FaultNames,
        sensors: usize,
        axes: usize,
        noise_seed: u64,
    ) -> Result<Self, String> {
        let sensors = sensors.min(MAX_SENSORS);
        let axes = axes.min(MAX_AXES);
        let mut f = PlantFaults::new(noise_seed);
        if RngPosition::of(&f.noise_rng).seed != kf.noise_rng.seed {
            return Err(
                "its fault noise generator is not seeded from this rig's plant.noise_seed"
                    .to_owned(),
            );
        }
        f.noise_rng = kf.noise_rng.to_rng();
        for (what, len) in [
            ("last_output", kf.last_output.len()),
            ("stuck_at", kf.stuck_at.len()),
            ("history", kf.history.len()),
        ] {
            if len != sensors {
                return Err(format!(
                    "{what} has {len} sensor channels, the rig has {sensors}"
                ));
            }
        }
        if let Some((ch, ring)) = kf.history.iter().enumerate().find(|(_, r)| r.len() != RING) {
            return Err(format!(
                "the delay ring of channel {ch} has {} samples, not {RING}",
                ring.len()
            ));
        }
        if kf.head as usize >= RING || kf.filled as usize >= RING {
            return Err(format!(
                "delay ring head {} and fill {}: each must be below {RING}",
                kf.head, kf.filled
            ));
        }
        if kf.desired_current_a.len() != axes {
            return Err(format!(
                "desired_current_a has {} axes, the rig has {axes}",
                kf.desired_current_a.len()
            ));
        }
        f.last_output[..sensors].copy_from_slice(&kf.last_output);
        f.stuck_at[..sensors].copy_from_slice(&kf.stuck_at);
        for (ring, saved) in f.history.iter_mut().zip(&kf.history) {
            ring.copy_from_slice(saved);
        }
        f.head = kf.head as usize;
        f.filled = kf.filled as usize;
        f.desired_current_a[..axes].copy_from_slice(&kf.desired_current_a);
        for a in &kf.active {
            let mut fault = a.fault;
            let slot = fault
                .resolve_quietly(names)
                .then(|| Self::slot_of(&fault))
                .flatten()
                .ok_or_else(|| {
                    format!(
                        "the active fault {:?} is not one this rig's plant can hold",
                        a.fault
                    )
                })?;
            if f.slots[slot].is_some() {
                return Err(format!(
                    "two active faults of one kind on one target ({:?})",
                    a.fault
                ));
            }
            f.slots[slot] = Some(ActiveFault {
                fault,
                since_step: a.since_step,
            });
        }
        f.refresh_channels();
        Ok(f)
    }
}

/// The sensor's own noise for one sample (none drawn for a noiseless sensor).
pub(crate) fn own_noise(sensor: &Sensor, rng: &mut ChaCha8Rng) -> f64 {
    if sensor.noise_rms_m > 0.0 {
        sensor.noise_rms_m * <StandardNormal as Distribution<f64>>::sample(&StandardNormal, rng)
    } else {
        0.0
    }
}

/// The converter's step (m) and top code.
fn converter(sensor: &Sensor) -> (f64, i64) {
    // 2^bits exactly, as `2f64.powi(bits)` gave it, without the call (bits ≤ 32 by the rig's
    // validation; the `min` only keeps the shift defined).
    let lsb = 2.0 * sensor.adc_range_m / (1u64 << sensor.adc_bits.min(63)) as f64;
    (lsb, (1i64 << (sensor.adc_bits - 1)) - 1)
}

/// The converter: clamped to its range, quantised.
pub(crate) fn convert(sensor: &Sensor, analog_m: f64) -> Sample {
    let v = crate::plant::clamp_no_panic(analog_m, -sensor.adc_range_m, sensor.adc_range_m);
    let (lsb, max_code) = converter(sensor);
    // `as i32` saturates and maps NaN to 0: a non-finite displacement reads as code 0.
    let code =
        crate::plant::clamp_no_panic((v / lsb).round(), -(max_code as f64) - 1.0, max_code as f64)
            as i32;
    Sample {
        code,
        value_m: f64::from(code) * lsb,
    }
}
