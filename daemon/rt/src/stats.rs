//! What a run measured at its sensors: peak and rms displacement per sensor channel (named by
//! the run's manifest), peak coil current, frames. Updated once per step without allocating.

use rotorhil_protocol::v2::{name_str, Manifest, SensorFrame, MAX_SENSORS, NAME_LEN};
use serde::ser::SerializeMap;
use serde::{Serialize, Serializer};

/// Peak and rms of one channel.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Channel {
    pub max_abs_m: f64,
    pub rms_m: f64,
    #[serde(skip)]
    sum_squares: f64,
}

impl Channel {
    fn add(&mut self, v: f64) {
        self.max_abs_m = self.max_abs_m.max(v.abs());
        self.sum_squares += v * v;
    }

    fn finish(&mut self, n: u64) {
        if n > 0 {
            self.rms_m = (self.sum_squares / n as f64).sqrt();
        }
    }
}

/// Every sensor channel's statistics, by manifest name (serialised as a map `name → channel`,
/// in manifest order). Fixed-size, so updating it never allocates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Channels {
    count: usize,
    names: [[u8; NAME_LEN]; MAX_SENSORS],
    values: [Channel; MAX_SENSORS],
}

impl Default for Channels {
    fn default() -> Self {
        Channels {
            count: 0,
            names: [[0; NAME_LEN]; MAX_SENSORS],
            values: [Channel::default(); MAX_SENSORS],
        }
    }
}

impl Channels {
    /// The channel called `name`, if the manifest has one.
    pub fn get(&self, name: &str) -> Option<&Channel> {
        self.iter().find(|(n, _)| *n == name).map(|(_, c)| c)
    }

    /// Every channel with its name, in manifest order.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &Channel)> {
        self.names[..self.count]
            .iter()
            .map(name_str)
            .zip(&self.values[..self.count])
    }
}

impl Serialize for Channels {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.count))?;
        for (name, c) in self.iter() {
            map.serialize_entry(name, c)?;
        }
        map.end()
    }
}

/// Statistics of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RunStats {
    pub frames: u64,
    /// Per sensor channel, by name.
    pub channels: Channels,
    /// Largest |current| over every axis in use (A).
    pub peak_coil_current_a: f64,
}

impl RunStats {
    /// Empty statistics of the channels of `manifest`.
    pub fn new(manifest: &Manifest) -> Self {
        let mut channels = Channels {
            count: manifest.sensors().len(),
            ..Channels::default()
        };
        for (slot, c) in channels.names.iter_mut().zip(manifest.sensors()) {
            *slot = c.name;
        }
        RunStats {
            channels,
            ..RunStats::default()
        }
    }

    /// Adds one frame (its channels beyond the manifest's count are not counted).
    pub fn update(&mut self, f: &SensorFrame) {
        self.frames += 1;
        let n = self.channels.count.min(f.sensors_m().len());
        for (c, &v) in self.channels.values[..n].iter_mut().zip(f.sensors_m()) {
            c.add(v);
        }
        for &i in f.currents_a() {
            self.peak_coil_current_a = self.peak_coil_current_a.max(i.abs());
        }
    }

    /// The statistics with the rms values computed.
    pub fn finished(mut self) -> Self {
        let n = self.frames;
        for c in &mut self.channels.values[..self.channels.count] {
            c.finish(n);
        }
        self
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_protocol::v2::name_field;

    #[test]
    fn channels_are_counted_and_serialised_by_manifest_name() {
        let mut m = Manifest {
            sensor_count: 2,
            axis_count: 1,
            ..Manifest::default()
        };
        m.sensors[0].name = name_field("probe_a").expect("name");
        m.sensors[1].name = name_field("probe_b").expect("name");
        let mut s = RunStats::new(&m);
        for k in 0..4 {
            let mut f = SensorFrame {
                sensor_count: 2,
                axis_count: 1,
                ..SensorFrame::default()
            };
            f.sensor_m[0] = 1e-6 * f64::from(k);
            f.sensor_m[1] = -3e-6;
            f.coil_current_a[0] = -0.5 * f64::from(k);
            s.update(&f);
        }
        let s = s.finished();
        assert_eq!(s.frames, 4);
        assert_eq!(s.channels.get("probe_a").expect("a").max_abs_m, 3e-6);
        assert_eq!(s.channels.get("probe_b").expect("b").rms_m, 3e-6);
        assert_eq!(s.peak_coil_current_a, 1.5);
        let v = serde_json::to_value(s).expect("json");
        assert_eq!(v["channels"]["probe_b"]["max_abs_m"], 3e-6);
        let keys: Vec<_> = v["channels"]
            .as_object()
            .expect("map")
            .keys()
            .cloned()
            .collect();
        assert_eq!(keys, ["probe_a", "probe_b"]);
    }
}
