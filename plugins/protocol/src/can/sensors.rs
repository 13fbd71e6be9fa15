//! The sensor frames of a step on CAN: encoded from the daemon's [`v2::SensorFrame`] (its
//! counts say how many frames), and assembled again into one by [`SensorDecoder`].
//!
//! **CAN FD**, part `p` on `0x110 + p`, 64 bytes: step (low 32 bits, bytes 0–3), status
//! (4–5), version (6), the number of parts of the step (7), then 7 `f64` values (8–63): the
//! step's values in the order every sensor's displacement (m), every coil current (A), the
//! speed (rad/s), value `v` in part `v / 7`, slot `v % 7`; unused slots are zero. The
//! converter codes are not sent: a displacement is `code × metres_per_code` exactly, so the
//! decoder recovers the code by the manifest.
//!
//! **Classic**, sensor group `g` on `0x100 + g`: step (low 16 bits, 0–1), the codes of
//! channels `2g` and `2g + 1` (2–3, 4–5, `i16`, saturated), status (6), version (7). Current
//! group `g` on `0x108 + g`: step (0–1), the currents of axes `2g` and `2g + 1` in 0.1 mA
//! (2–3, 4–5), the speed in 0.25 rpm (6–7). The current frames go first, so the step is whole
//! when its last sensor frame comes.
//!
//! **Packed**, `0x118`, 64 bytes: step of the newest sample (0–3), status (4–5), version (6),
//! sample count (7), then the samples oldest first, each the `i16` codes of every channel.
//!
//! **Torn steps.** Every frame carries its step. The decoder returns a step only when every
//! frame of it came; a frame of another step while one is half-assembled drops the half and
//! counts it in [`SensorDecoder::torn_steps`], so a controller never reads values of two
//! steps as one.

use super::{
    check_version, code_i16, f64_at, i16_at, need, scaled_i16, u16_at, u32_at, widen_step,
    CanPayload, Counts, DecodeError, Layout, CURRENT_A_PER_BIT, FD_VALUES_PER_FRAME,
    ID_CURRENT_CLASSIC, ID_SENSOR_CLASSIC, ID_SENSOR_FD, ID_SENSOR_PACKED_FD, MAX_CURRENT_GROUPS,
    MAX_PACKED_SAMPLES, MAX_SENSOR_GROUPS, PROTOCOL_VERSION, SPEED_RPM_PER_BIT,
};
use crate::v2::{self, MAX_SENSORS};
use crate::STATUS_FINAL;

/// The most frames one step takes (classic: 8 sensor and 4 current frames).
pub const MAX_SENSOR_FRAMES: usize = MAX_SENSOR_GROUPS + MAX_CURRENT_GROUPS;

/// The frames of one published step, in sending order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SensorPayloads {
    pub count: usize,
    pub payloads: [CanPayload; MAX_SENSOR_FRAMES],
}

impl SensorPayloads {
    /// No frames.
    pub const EMPTY: SensorPayloads = SensorPayloads {
        count: 0,
        payloads: [CanPayload::new(0, 0); MAX_SENSOR_FRAMES],
    };

    /// The frames, in sending order.
    pub fn as_slice(&self) -> &[CanPayload] {
        &self.payloads[..self.count]
    }

    fn push(&mut self, p: CanPayload) {
        self.payloads[self.count] = p;
        self.count += 1;
    }
}

/// One step's raw converter codes in a packed frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PackedSample {
    /// Channel `i`'s code, saturated to 16 bits; entries past the count are zero.
    pub codes: [i16; MAX_SENSORS],
}

impl PackedSample {
    /// The codes of a sensor frame.
    pub fn of(f: &v2::SensorFrame) -> Self {
        let mut codes = [0; MAX_SENSORS];
        for (c, &code) in codes.iter_mut().zip(f.codes()) {
            *c = code_i16(code);
        }
        PackedSample { codes }
    }
}

/// The counts of a frame (its own `sensor_count` / `axis_count`).
fn counts_of(f: &v2::SensorFrame) -> Counts {
    Counts {
        sensors: usize::from(f.sensor_count).min(MAX_SENSORS),
        axes: usize::from(f.axis_count).min(v2::MAX_AXES),
    }
}

/// Value `v` of a CAN FD step: sensors, then currents, then the speed (0 past the end).
fn fd_value(f: &v2::SensorFrame, c: Counts, v: usize) -> f64 {
    if v < c.sensors {
        f.sensor_m[v]
    } else if v < c.sensors + c.axes {
        f.coil_current_a[v - c.sensors]
    } else if v == c.sensors + c.axes {
        f.speed_rad_per_s
    } else {
        0.0
    }
}

fn speed_code(speed_rad_per_s: f64) -> u16 {
    let rpm = speed_rad_per_s * 60.0 / core::f64::consts::TAU;
    let v = libm::round(rpm / SPEED_RPM_PER_BIT);
    if v.is_nan() {
        0
    } else {
        v.clamp(0.0, f64::from(u16::MAX)) as u16
    }
}

/// The frames of step `f` in `layout`, laid out by `f`'s counts. `packed` is the samples of a
/// packed frame (oldest first, at most [`MAX_PACKED_SAMPLES`] and at most
/// [`Counts::max_packed_samples`]; extra ones are ignored); no samples is for the FINAL frame.
pub fn encode_sensors(
    layout: Layout,
    f: &v2::SensorFrame,
    packed: &[PackedSample],
) -> SensorPayloads {
    let c = counts_of(f);
    let mut out = SensorPayloads::EMPTY;
    match layout {
        Layout::Fd => {
            let parts = c.fd_parts();
            for part in 0..parts {
                let mut p = CanPayload::new(ID_SENSOR_FD + part as u16, 64);
                p.put(0, &(f.step as u32).to_le_bytes());
                p.put(4, &f.status.to_le_bytes());
                p.data[6] = PROTOCOL_VERSION;
                p.data[7] = parts as u8;
                for slot in 0..FD_VALUES_PER_FRAME {
                    let v = fd_value(f, c, part * FD_VALUES_PER_FRAME + slot);
                    p.put(8 + 8 * slot, &v.to_le_bytes());
                }
                out.push(p);
            }
        }
        Layout::Classic => {
            let step = (f.step as u16).to_le_bytes();
            let speed = speed_code(f.speed_rad_per_s).to_le_bytes();
            let current = |i: usize| {
                let a = if i < c.axes { f.coil_current_a[i] } else { 0.0 };
                scaled_i16(a, CURRENT_A_PER_BIT).to_le_bytes()
            };
            for g in 0..c.current_groups() {
                let mut p = CanPayload::new(ID_CURRENT_CLASSIC + g as u16, 8);
                p.put(0, &step);
                p.put(2, &current(2 * g));
                p.put(4, &current(2 * g + 1));
                p.put(6, &speed);
                out.push(p);
            }
            let code = |i: usize| {
                let v = if i < c.sensors { f.sensor_code[i] } else { 0 };
                code_i16(v).to_le_bytes()
            };
            for g in 0..c.sensor_groups() {
                let mut p = CanPayload::new(ID_SENSOR_CLASSIC + g as u16, 8);
                p.put(0, &step);
                p.put(2, &code(2 * g));
                p.put(4, &code(2 * g + 1));
                p.data[6] = f.status as u8;
                p.data[7] = PROTOCOL_VERSION;
                out.push(p);
            }
        }
        Layout::Packed => {
            let n = packed.len().min(c.max_packed_samples());
            let mut p = CanPayload::new(ID_SENSOR_PACKED_FD, 64);
            p.put(0, &(f.step as u32).to_le_bytes());
            p.put(4, &f.status.to_le_bytes());
            p.data[6] = PROTOCOL_VERSION;
            p.data[7] = n as u8;
            for (s, sample) in packed[..n].iter().enumerate() {
                for (ch, code) in sample.codes[..c.sensors].iter().enumerate() {
                    p.put(8 + 2 * (s * c.sensors + ch), &code.to_le_bytes());
                }
            }
            out.push(p);
        }
    }
    out
}

/// Assembles a step's CAN frames into the [`v2::SensorFrame`] of the run's manifest: the
/// controller's end of the sensor frames.
#[derive(Debug, Clone)]
pub struct SensorDecoder {
    layout: Layout,
    counts: Counts,
    metres_per_code: [f64; MAX_SENSORS],
    step_ns: u64,
    manifest_id: u32,
    run_id: u32,
    /// Bits of the frames of `frame.step` that came (bit `i`: the `i`-th frame of the step).
    have: u32,
    frame: v2::SensorFrame,
    packed: [PackedSample; MAX_PACKED_SAMPLES],
    packed_count: usize,
    /// Steps of which only some frames came before a frame of another step (dropped).
    pub torn_steps: u64,
}

impl SensorDecoder {
    /// A decoder of `layout` frames for a run of `m`.
    pub fn new(layout: Layout, m: &v2::Manifest) -> Self {
        let mut metres_per_code = [0.0; MAX_SENSORS];
        for (slot, s) in metres_per_code.iter_mut().zip(m.sensors()) {
            *slot = s.metres_per_code;
        }
        SensorDecoder {
            layout,
            counts: Counts::of(m),
            metres_per_code,
            step_ns: m.step_ns,
            manifest_id: m.id,
            run_id: 0,
            have: 0,
            frame: v2::SensorFrame::default(),
            packed: [PackedSample::default(); MAX_PACKED_SAMPLES],
            packed_count: 0,
            torn_steps: 0,
        }
    }

    /// The counts the frames are laid out by.
    pub fn counts(&self) -> Counts {
        self.counts
    }

    /// The run id the decoded frames carry (the HELLO's; CAN frames have no room for it).
    pub fn set_run_id(&mut self, run_id: u32) {
        self.run_id = run_id;
        self.have = 0;
    }

    /// After [`Self::accept`] returned a packed frame: its samples, oldest first (none in the
    /// FINAL frame).
    pub fn packed_samples(&self) -> &[PackedSample] {
        &self.packed[..self.packed_count]
    }

    /// Which frame of a step `id` is in this layout (its bit), or none: not read.
    fn frame_index(&self, id: u16) -> Option<usize> {
        let c = self.counts;
        let within = |base: u16, n: usize| id.checked_sub(base).map(usize::from).filter(|&i| i < n);
        match self.layout {
            Layout::Fd => within(ID_SENSOR_FD, c.fd_parts()),
            Layout::Packed => within(ID_SENSOR_PACKED_FD, 1),
            Layout::Classic => within(ID_SENSOR_CLASSIC, c.sensor_groups()).or_else(|| {
                within(ID_CURRENT_CLASSIC, c.current_groups()).map(|g| g + MAX_SENSOR_GROUPS)
            }),
        }
    }

    fn frames_per_step(&self) -> u32 {
        let c = self.counts;
        match self.layout {
            Layout::Fd => (1u32 << c.fd_parts()) - 1,
            Layout::Packed => 1,
            Layout::Classic => {
                ((1u32 << c.sensor_groups()) - 1)
                    | (((1u32 << c.current_groups()) - 1) << MAX_SENSOR_GROUPS)
            }
        }
    }

    /// Starts step `step` unless it is the one being assembled; a half-assembled other step
    /// is dropped and counted.
    fn begin(&mut self, step: u64, status: Option<u16>) {
        if self.have != 0 && self.frame.step == step {
            if let Some(s) = status {
                self.frame.status = s;
            }
            return;
        }
        if self.have != 0 {
            self.torn_steps += 1;
        }
        self.have = 0;
        self.frame = v2::SensorFrame {
            status: status.unwrap_or(0),
            run_id: self.run_id,
            step,
            sim_time_ns: step.wrapping_mul(self.step_ns),
            sensor_count: self.counts.sensors as u8,
            axis_count: self.counts.axes as u8,
            manifest_id: self.manifest_id,
            ..v2::SensorFrame::default()
        };
    }

    fn set_code(&mut self, ch: usize, code: i16) {
        self.frame.sensor_code[ch] = i32::from(code);
        self.frame.sensor_m[ch] = f64::from(code) * self.metres_per_code[ch];
    }

    /// One received frame: the step's whole frame once its last frame came; none while it is
    /// incomplete or for an id this layout does not read. Steps widen next to `last_step`.
    pub fn accept(
        &mut self,
        id: u16,
        d: &[u8],
        last_step: u64,
    ) -> Result<Option<v2::SensorFrame>, DecodeError> {
        let Some(index) = self.frame_index(id) else {
            return Ok(None);
        };
        let c = self.counts;
        match self.layout {
            Layout::Fd => {
                need(id, d, 64)?;
                check_version(id, d[6])?;
                if usize::from(d[7]) != c.fd_parts() {
                    return Err(DecodeError::BadCount {
                        id,
                        count: usize::from(d[7]),
                    });
                }
                let step = widen_step(u64::from(u32_at(d, 0)), 32, last_step);
                self.begin(step, Some(u16_at(d, 4)));
                for slot in 0..FD_VALUES_PER_FRAME {
                    let v = index * FD_VALUES_PER_FRAME + slot;
                    let value = f64_at(d, 8 + 8 * slot);
                    if v < c.sensors {
                        self.frame.sensor_m[v] = value;
                        let lsb = self.metres_per_code[v];
                        self.frame.sensor_code[v] = if lsb > 0.0 {
                            // Exact: the daemon's value is the code times its step.
                            libm::round(value / lsb) as i32
                        } else {
                            0
                        };
                    } else if v < c.sensors + c.axes {
                        self.frame.coil_current_a[v - c.sensors] = value;
                    } else if v == c.sensors + c.axes {
                        self.frame.speed_rad_per_s = value;
                    }
                }
            }
            Layout::Classic if index < MAX_SENSOR_GROUPS => {
                need(id, d, 8)?;
                check_version(id, d[7])?;
                let step = widen_step(u64::from(u16_at(d, 0)), 16, last_step);
                self.begin(step, Some(u16::from(d[6])));
                for (k, at) in [(0, 2), (1, 4)] {
                    let ch = 2 * index + k;
                    if ch < c.sensors {
                        self.set_code(ch, i16_at(d, at));
                    }
                }
            }
            Layout::Classic => {
                need(id, d, 8)?;
                let g = index - MAX_SENSOR_GROUPS;
                let step = widen_step(u64::from(u16_at(d, 0)), 16, last_step);
                self.begin(step, None);
                for (k, at) in [(0, 2), (1, 4)] {
                    let axis = 2 * g + k;
                    if axis < c.axes {
                        self.frame.coil_current_a[axis] =
                            f64::from(i16_at(d, at)) * CURRENT_A_PER_BIT;
                    }
                }
                self.frame.speed_rad_per_s =
                    f64::from(u16_at(d, 6)) * SPEED_RPM_PER_BIT * core::f64::consts::TAU / 60.0;
            }
            Layout::Packed => {
                need(id, d, 8)?;
                check_version(id, d[6])?;
                let count = usize::from(d[7]);
                let status = u16_at(d, 4);
                if (count == 0 && status & STATUS_FINAL == 0) || count > c.max_packed_samples() {
                    return Err(DecodeError::BadCount { id, count });
                }
                need(id, d, 8 + 2 * c.sensors * count)?;
                let step = widen_step(u64::from(u32_at(d, 0)), 32, last_step);
                self.have = 0;
                self.begin(step, Some(status));
                for s in 0..count {
                    let mut sample = PackedSample::default();
                    for ch in 0..c.sensors {
                        sample.codes[ch] = i16_at(d, 8 + 2 * (s * c.sensors + ch));
                    }
                    self.packed[s] = sample;
                }
                self.packed_count = count;
                if let Some(newest) = count.checked_sub(1).map(|i| self.packed[i]) {
                    for ch in 0..c.sensors {
                        self.set_code(ch, newest.codes[ch]);
                    }
                }
            }
        }
        self.have |= 1 << index;
        if self.have == self.frames_per_step() {
            self.have = 0;
            return Ok(Some(self.frame));
        }
        Ok(None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::v2::{Manifest, MAX_AXES};

    /// A manifest of `n` sensors (16-bit over ±1 mm, so codes are exact) and `m` axes.
    pub(crate) fn manifest(n: usize, m: usize) -> Manifest {
        let mut man = Manifest {
            sensor_count: n as u8,
            axis_count: m as u8,
            step_ns: 50_000,
            ..Manifest::default()
        };
        for s in &mut man.sensors[..n] {
            s.metres_per_code = 2e-3 / 65536.0;
            s.adc_bits = 16;
        }
        man.with_id()
    }

    pub(crate) fn frame(m: &Manifest, step: u64) -> v2::SensorFrame {
        let c = Counts::of(m);
        let mut f = v2::SensorFrame {
            status: 3,
            step,
            sim_time_ns: step * m.step_ns,
            sensor_count: c.sensors as u8,
            axis_count: c.axes as u8,
            manifest_id: m.id,
            speed_rad_per_s: 209.43951023931956,
            ..v2::SensorFrame::default()
        };
        for i in 0..c.sensors {
            let code = (i as i32 * 977 - 7000) * if i % 2 == 0 { 1 } else { -1 };
            f.sensor_code[i] = code;
            f.sensor_m[i] = f64::from(code) * m.sensors[i].metres_per_code;
        }
        for a in 0..c.axes {
            f.coil_current_a[a] =
                0.123_456_789 * (a as f64 + 1.0) * if a % 2 == 0 { 1.0 } else { -1.0 };
        }
        f
    }

    fn decode_all(d: &mut SensorDecoder, p: &SensorPayloads, last: u64) -> Option<v2::SensorFrame> {
        let mut got = None;
        for (i, x) in p.as_slice().iter().enumerate() {
            let r = d.accept(x.id, x.bytes(), last).expect("decodes");
            if i + 1 < p.count {
                assert_eq!(r, None, "a step is whole only with its last frame");
            }
            got = r;
        }
        got
    }

    #[test]
    fn fd_round_trips_bit_for_bit_for_4_and_for_16_channels_and_8_axes() {
        for (n, m, parts) in [(4, 2, 1), (6, 4, 2), (MAX_SENSORS, MAX_AXES, 4)] {
            let man = manifest(n, m);
            let f = frame(&man, 70_001);
            let p = encode_sensors(Layout::Fd, &f, &[]);
            assert_eq!(p.count, parts, "{n} sensors, {m} axes");
            assert!(p.as_slice().iter().all(|x| x.len == 64));
            let mut d = SensorDecoder::new(Layout::Fd, &man);
            let back = decode_all(&mut d, &p, 69_990).expect("a whole step");
            assert_eq!(back, f, "{n} sensors, {m} axes");
        }
    }

    #[test]
    fn classic_round_trips_codes_exactly_and_currents_to_a_tenth_of_a_milliampere() {
        for (n, m, frames) in [(4, 2, 3), (MAX_SENSORS, MAX_AXES, 12), (5, 3, 5)] {
            let man = manifest(n, m);
            let f = frame(&man, 70_001);
            let p = encode_sensors(Layout::Classic, &f, &[]);
            assert_eq!(p.count, frames);
            let mut d = SensorDecoder::new(Layout::Classic, &man);
            let back = decode_all(&mut d, &p, 70_000).expect("a whole step");
            assert_eq!((back.step, back.status), (70_001, 3));
            assert_eq!(back.codes(), f.codes());
            assert_eq!(back.sensors_m(), f.sensors_m(), "code × step, exactly");
            for (a, b) in back.currents_a().iter().zip(f.currents_a()) {
                assert!((a - b).abs() <= 0.5e-4 + 1e-12, "{a} {b}");
            }
            assert!((back.speed_rad_per_s - f.speed_rad_per_s).abs() < 0.25 * 0.105);
        }
    }

    #[test]
    fn a_torn_fd_step_is_dropped_and_counted() {
        let man = manifest(MAX_SENSORS, MAX_AXES);
        let mut d = SensorDecoder::new(Layout::Fd, &man);
        let a = encode_sensors(Layout::Fd, &frame(&man, 10), &[]);
        let b = encode_sensors(Layout::Fd, &frame(&man, 11), &[]);
        // Parts 0 and 1 of step 10, then parts 2 and 3 of step 11: nothing is a whole step.
        for x in &a.as_slice()[..2] {
            assert_eq!(d.accept(x.id, x.bytes(), 10), Ok(None));
        }
        for x in &b.as_slice()[2..] {
            assert_eq!(d.accept(x.id, x.bytes(), 10), Ok(None));
        }
        assert_eq!(d.torn_steps, 1);
        // The rest of step 11: it is whole with its last missing part.
        let rest = &b.as_slice()[..2];
        assert_eq!(d.accept(rest[0].id, rest[0].bytes(), 10), Ok(None));
        let f = d.accept(rest[1].id, rest[1].bytes(), 10).expect("decodes");
        assert_eq!(f.map(|f| f.step), Some(11));
        assert_eq!(d.torn_steps, 1, "the half of 11 was completed, not torn");
        // A part count that is not the run's is refused.
        let mut bad = a.payloads[0];
        bad.data[7] = 3;
        assert!(matches!(
            d.accept(bad.id, bad.bytes(), 10),
            Err(DecodeError::BadCount { count: 3, .. })
        ));
    }

    #[test]
    fn packed_samples_round_trip_and_bad_counts_are_refused() {
        let man = manifest(4, 2);
        let samples: [PackedSample; 5] = core::array::from_fn(|i| {
            let mut s = PackedSample::default();
            for ch in 0..4 {
                s.codes[ch] = (100 * i as i16 - 32_767) + ch as i16;
            }
            s
        });
        let f = frame(&man, 70_004);
        let p = encode_sensors(Layout::Packed, &f, &samples);
        assert_eq!((p.count, p.payloads[0].len), (1, 64));
        let mut d = SensorDecoder::new(Layout::Packed, &man);
        let back = decode_all(&mut d, &p, 70_000).expect("a frame");
        assert_eq!((back.step, back.status), (70_004, 3));
        assert_eq!(d.packed_samples(), &samples[..]);
        assert_eq!(
            back.sensor_code[3],
            i32::from(samples[4].codes[3]),
            "the newest"
        );
        let mut bad = p.payloads[0];
        bad.data[7] = 8;
        assert!(matches!(
            d.accept(bad.id, bad.bytes(), 0),
            Err(DecodeError::BadCount { count: 8, .. })
        ));
        // 16 channels: one sample of 32 bytes fits, two do not.
        let big = manifest(MAX_SENSORS, 2);
        let mut d = SensorDecoder::new(Layout::Packed, &big);
        let p = encode_sensors(Layout::Packed, &frame(&big, 5), &samples);
        assert_eq!(p.payloads[0].data[7], 1, "cut to what fits");
        assert!(decode_all(&mut d, &p, 5).is_some());
        // The FINAL frame carries no samples.
        let fin = v2::SensorFrame {
            status: STATUS_FINAL,
            ..f
        };
        let p = encode_sensors(Layout::Packed, &fin, &[]);
        let mut d = SensorDecoder::new(Layout::Packed, &man);
        let back = decode_all(&mut d, &p, 70_000).expect("FINAL decodes");
        assert_eq!(
            (back.status & STATUS_FINAL, d.packed_samples().len()),
            (STATUS_FINAL, 0)
        );
        let empty = encode_sensors(Layout::Packed, &f, &[]);
        assert!(matches!(
            d.accept(empty.payloads[0].id, empty.payloads[0].bytes(), 70_000),
            Err(DecodeError::BadCount { count: 0, .. })
        ));
    }

    #[test]
    fn version_1_sensor_frames_are_refused_by_their_version() {
        let man = manifest(4, 2);
        let f = frame(&man, 7);
        let mut fd = encode_sensors(Layout::Fd, &f, &[]).payloads[0];
        fd.data[6] = 1;
        let mut d = SensorDecoder::new(Layout::Fd, &man);
        assert_eq!(
            d.accept(fd.id, fd.bytes(), 0),
            Err(DecodeError::WrongVersion {
                id: ID_SENSOR_FD,
                version: 1
            })
        );
        let p = encode_sensors(Layout::Classic, &f, &[]);
        let mut classic = p.as_slice()[p.count - 1];
        classic.data[7] = 1;
        let mut d = SensorDecoder::new(Layout::Classic, &man);
        assert!(matches!(
            d.accept(classic.id, classic.bytes(), 0),
            Err(DecodeError::WrongVersion { version: 1, .. })
        ));
        assert_eq!(
            d.accept(ID_SENSOR_FD, &[0; 64], 0),
            Ok(None),
            "another layout's frame is not read"
        );
    }
}
