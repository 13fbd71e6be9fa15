//! What a run measured at its sensors: peak and rms displacement per channel, peak coil
//! current, touchdown contacts. Updated once per step without allocating.

use rotorhil_plant::plant::SensorReadings;
use serde::Serialize;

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

/// Statistics of a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct RunStats {
    pub frames: u64,
    pub amb_sensor_x: Channel,
    pub amb_sensor_y: Channel,
    pub disk_probe_x: Channel,
    pub disk_probe_y: Channel,
    pub peak_coil_current_a: f64,
}

impl RunStats {
    /// Adds one frame.
    pub fn update(&mut self, r: &SensorReadings) {
        self.frames += 1;
        self.amb_sensor_x.add(r.amb_x.value_m);
        self.amb_sensor_y.add(r.amb_y.value_m);
        self.disk_probe_x.add(r.disk_x.value_m);
        self.disk_probe_y.add(r.disk_y.value_m);
        self.peak_coil_current_a = self
            .peak_coil_current_a
            .max(r.coil_current_x_a.abs())
            .max(r.coil_current_y_a.abs());
    }

    /// The statistics with the rms values computed.
    pub fn finished(mut self) -> Self {
        let n = self.frames;
        for c in [
            &mut self.amb_sensor_x,
            &mut self.amb_sensor_y,
            &mut self.disk_probe_x,
            &mut self.disk_probe_y,
        ] {
            c.finish(n);
        }
        self
    }
}
