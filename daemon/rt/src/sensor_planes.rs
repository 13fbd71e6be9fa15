//! The measurement planes of a rig: its radial sensor channels grouped by station (the x and y
//! probe beside a bearing, at a disk), so the status line can show each plane's orbit radius
//! whatever the rig's channels are.

use rotorhil_protocol::v2::{name_str, Manifest, SensorFrame, KIND_RADIAL, MAX_SENSORS, NAME_LEN};

/// Planes of a manifest, worked out once before the loop starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Planes {
    count: usize,
    /// The plane of each sensor channel ([`NO_PLANE`] for an axial one).
    of_channel: [u8; MAX_SENSORS],
    /// Each plane's label: its first channel's name up to its last `_` (`amb_x` → `amb`), or
    /// the whole name for a plane of one channel.
    labels: [[u8; NAME_LEN]; MAX_SENSORS],
    label_lens: [usize; MAX_SENSORS],
}

/// [`Planes`]: a channel in no plane.
const NO_PLANE: u8 = u8::MAX;

impl Planes {
    pub fn new(m: &Manifest) -> Self {
        let mut p = Planes {
            count: 0,
            of_channel: [NO_PLANE; MAX_SENSORS],
            labels: [[0; NAME_LEN]; MAX_SENSORS],
            label_lens: [0; MAX_SENSORS],
        };
        let mut stations = [0u16; MAX_SENSORS];
        let mut members = [0usize; MAX_SENSORS];
        for (i, c) in m.sensors().iter().enumerate() {
            if c.kind != KIND_RADIAL {
                continue;
            }
            let plane = match stations[..p.count].iter().position(|&s| s == c.station) {
                Some(j) => j,
                None => {
                    let j = p.count;
                    stations[j] = c.station;
                    p.labels[j] = c.name;
                    p.count += 1;
                    j
                }
            };
            members[plane] += 1;
            p.of_channel[i] = plane as u8;
        }
        for ((label, len), &n) in p.labels[..p.count]
            .iter()
            .zip(&mut p.label_lens)
            .zip(&members)
        {
            let name = name_str(label);
            *len = match name.rfind('_') {
                Some(cut) if n > 1 && cut > 0 => cut,
                _ => name.len(),
            };
        }
        p
    }

    /// Planes in use.
    pub fn count(&self) -> usize {
        self.count
    }

    /// Plane `j`'s label (`amb`, `disk`).
    pub fn label(&self, j: usize) -> &str {
        let name = name_str(&self.labels[j]);
        &name[..self.label_lens[j].min(name.len())]
    }

    /// Raises `max_r2[j]` to plane `j`'s squared radius in `f` (m²), for every plane.
    #[inline]
    pub fn track_max_r2(&self, f: &SensorFrame, max_r2: &mut [f64; MAX_SENSORS]) {
        let mut r2 = [0.0; MAX_SENSORS];
        for (&v, &j) in f.sensors_m().iter().zip(&self.of_channel) {
            if let Some(slot) = r2.get_mut(usize::from(j)) {
                *slot += v * v;
            }
        }
        for (m, r) in max_r2[..self.count].iter_mut().zip(&r2) {
            *m = m.max(*r);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_rig_has_an_amb_and_a_disk_plane() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let m = rotorhil_plant::manifest::manifest(&rig);
        let p = Planes::new(&m);
        assert_eq!(p.count(), 2);
        assert_eq!((p.label(0), p.label(1)), ("amb", "disk"));
        let mut f = SensorFrame {
            sensor_count: 4,
            ..SensorFrame::default()
        };
        f.sensor_m[..4].copy_from_slice(&[3e-6, 4e-6, 1e-6, 0.0]);
        let mut max = [0.0; MAX_SENSORS];
        p.track_max_r2(&f, &mut max);
        assert!((max[0].sqrt() - 5e-6).abs() < 1e-18);
        assert_eq!(max[1].sqrt(), 1e-6);
        assert_eq!(max[2], 0.0);
    }
}
