//! The ordered channel lists of a rig, as the frame and its manifest carry them: the sensor
//! channels in `[[sensor]]` order, and the AMB current axes in `[[bearing]]` order then
//! `axis_angles_deg` order. Frame slot `i` of the sensors is [`RigSpec::sensor_channels`]`[i]`,
//! slot `k` of the currents is [`RigSpec::amb_axes`]`[k]`.

use crate::rig::{RigSpec, Sensor};

/// One sensor channel (frame sensor slot `index`).
#[derive(Debug, Clone, PartialEq)]
pub struct SensorChannel {
    pub index: usize,
    pub name: String,
    /// 1-based rotor station.
    pub station: usize,
    /// Direction it reads, radians from x toward y.
    pub angle_rad: f64,
    pub adc_bits: u32,
    /// Metres per converter code (the LSB), `2 · adc_range_m / 2^adc_bits`.
    pub metres_per_code: f64,
    /// The converter's ±range, m.
    pub range_m: f64,
    /// The AMB axis (index into [`RigSpec::amb_axes`]) this sensor is the position sensor of.
    pub axis: Option<usize>,
}

/// One AMB current axis (frame current slot `index`).
#[derive(Debug, Clone, PartialEq)]
pub struct AmbAxis {
    pub index: usize,
    /// The axis's name: the name of its position sensor (`amb_x`).
    pub name: String,
    /// Index of its AMB among the rig's AMBs ([`RigSpec::ambs`]).
    pub amb: usize,
    /// The AMB's `[[bearing]]` name.
    pub bearing_name: String,
    /// 1-based station of the AMB's force centre.
    pub station: usize,
    /// Direction of the axis, radians from x toward y.
    pub angle_rad: f64,
    /// Its position sensor (index into [`RigSpec::sensor_channels`]).
    pub sensor: usize,
    /// The amplifier's coil current limit, A.
    pub current_limit_a: f64,
    /// The AMB's bias current, A.
    pub bias_current_a: f64,
    /// Largest control current, `current_limit_a − bias_current_a`, A.
    pub max_control_current_a: f64,
    /// The AMB's current stiffness `K_i`, N/A.
    pub current_stiffness_n_per_a: f64,
    /// The amplifier's bandwidth, Hz.
    pub amplifier_bandwidth_hz: f64,
}

/// `(cos, sin)` of an angle in degrees, exact at multiples of 90° (so a 0° or 90° channel is
/// exactly the x or y translation, bit for bit).
pub fn direction(angle_deg: f64) -> (f64, f64) {
    let turns = angle_deg / 90.0;
    if turns == turns.round() && turns.is_finite() {
        match (turns as i64).rem_euclid(4) {
            0 => (1.0, 0.0),
            1 => (0.0, 1.0),
            2 => (-1.0, 0.0),
            _ => (0.0, -1.0),
        }
    } else {
        let r = angle_deg.to_radians();
        (r.cos(), r.sin())
    }
}

/// An angle in degrees as radians, exact at multiples of 90° (`90.0` gives `FRAC_PI_2`).
pub fn angle_rad(angle_deg: f64) -> f64 {
    let turns = angle_deg / 90.0;
    if turns == turns.round() && turns.is_finite() {
        let (c, s) = direction(angle_deg);
        s.atan2(c)
    } else {
        angle_deg.to_radians()
    }
}

fn lsb_m(s: &Sensor) -> f64 {
    2.0 * s.adc_range_m / (1u64 << s.adc_bits.min(63)) as f64
}

impl RigSpec {
    /// The sensor channels in frame order.
    pub fn sensor_channels(&self) -> Vec<SensorChannel> {
        let axes = self.amb_axes();
        self.sensor
            .iter()
            .enumerate()
            .map(|(index, s)| SensorChannel {
                index,
                name: s.name.clone(),
                station: s.station,
                angle_rad: angle_rad(s.angle_deg),
                adc_bits: s.adc_bits,
                metres_per_code: lsb_m(s),
                range_m: s.adc_range_m,
                axis: axes.iter().position(|a| a.sensor == index),
            })
            .collect()
    }

    /// The AMB current axes in frame order.
    pub fn amb_axes(&self) -> Vec<AmbAxis> {
        let mut v = Vec::new();
        for (k, a) in self.ambs().enumerate() {
            for (angle_deg, sensor) in a.axis_angles_deg.iter().zip(&a.sensors) {
                v.push(AmbAxis {
                    index: v.len(),
                    name: sensor.clone(),
                    amb: k,
                    bearing_name: a.name.clone(),
                    station: a.force_station,
                    angle_rad: angle_rad(*angle_deg),
                    sensor: self
                        .sensor
                        .iter()
                        .position(|s| &s.name == sensor)
                        .unwrap_or(usize::MAX),
                    current_limit_a: a.amplifier.current_limit_a,
                    bias_current_a: a.bias_current_a,
                    max_control_current_a: a.amplifier.current_limit_a - a.bias_current_a,
                    current_stiffness_n_per_a: a.current_stiffness_n_per_a,
                    amplifier_bandwidth_hz: a.amplifier.bandwidth_hz,
                });
            }
        }
        v
    }

    /// Whether the rig has the thesis rig's channel layout: one AMB with axes at 0° and 90°
    /// read by sensors 0 and 1, sensors 2 and 3 at 0° and 90°, four sensors, one touchdown
    /// bearing (of the AMB) and one unbalance. The plant, the faults and the tools step and
    /// name any rig; `rotorhil simulate` asks this before printing Table VIII beside its costs.
    pub fn has_thesis_layout(&self) -> Result<(), String> {
        let axes = self.amb_axes();
        let angles: Vec<f64> = self.sensor.iter().map(|s| s.angle_deg).collect();
        let ok = self.ambs().count() == 1
            && axes.len() == 2
            && axes[0].angle_rad == 0.0
            && axes[1].angle_rad == std::f64::consts::FRAC_PI_2
            && axes[0].sensor == 0
            && axes[1].sensor == 1
            && angles == [0.0, 90.0, 0.0, 90.0]
            && self.touchdown.len() == 1
            && self.unbalance.len() == 1
            && self.ambs().next().map(|a| &a.name) == Some(&self.touchdown[0].bearing);
        if ok {
            Ok(())
        } else {
            Err(format!(
                "this rig has {} AMB(s) with {} current axes, {} sensors, {} touchdown bearing(s) and {} unbalance(s), \
                 not the thesis layout (one AMB with axes at 0° and 90° read by sensors 1 and 2, \
                 four sensors at 0°/90°/0°/90°, one touchdown bearing, one unbalance)",
                self.ambs().count(),
                axes.len(),
                self.sensor.len(),
                self.touchdown.len(),
                self.unbalance.len()
            ))
        }
    }
}
