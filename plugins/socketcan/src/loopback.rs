//! The reference controller behind the CAN codec, with no bus (`rotorhild --controller
//! internal:B --transport can-loopback[,classic]`): every step's frame is encoded in the run's
//! layout and decoded again as a controller's end decodes it, and the controller's currents go
//! through the command encoding and the daemon's assembly the same way back.
//!
//! **Why.** It is the run an external controller gives over a perfect CAN bus of that layout,
//! so a vcan run is checked against it bit for bit: over CAN FD it is the internal run itself
//! (the frames carry `f64`s), over classic CAN it has the classic layout's 0.1 mA currents,
//! which no in-process run has otherwise. The packed layout and dividers are not looped back:
//! their answers are held for several steps, which a lockstep source that answers every step
//! does not model.
//!
//! Nothing here allocates: the codec works on fixed arrays.

use rotorhil_protocol::can::{
    decode_command_part, encode_command, encode_sensors, CommandAssembler, Counts, Layout,
    SensorDecoder,
};
use rotorhil_protocol::v2::{self, MAX_AXES};
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{CommandSource, InternalController};
use rotorhil_rt::wire::command_v2;

use crate::CanSpec;

/// Why a loopback was refused.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum LoopbackError {
    #[error("CAN loopback `{spec}`: only the FD and classic layouts of every step are looped back (drop packed= and divider=)")]
    NotEveryStep { spec: String },
}

/// The internal controller behind the CAN codec of one layout.
pub struct CodecLoopback {
    controller: InternalController,
    layout: Layout,
    axes: usize,
    decoder: SensorDecoder,
    commands: CommandAssembler,
    /// Steps whose frames or command did not come through the codec whole (a codec bug: the
    /// step then goes unanswered, and counts late).
    pub codec_errors: u64,
}

impl CodecLoopback {
    /// `controller` behind the codec of `spec`'s layout (`spec`'s interface is not opened),
    /// for a run of `manifest`.
    pub fn new(
        controller: InternalController,
        spec: &CanSpec,
        manifest: &v2::Manifest,
    ) -> Result<Self, LoopbackError> {
        if spec.layout == Layout::Packed || spec.stride_steps != Some(1) {
            return Err(LoopbackError::NotEveryStep {
                spec: spec.to_string(),
            });
        }
        let axes = Counts::of(manifest).axes;
        Ok(CodecLoopback {
            controller,
            layout: spec.layout,
            axes,
            decoder: SensorDecoder::new(spec.layout, manifest),
            commands: CommandAssembler::new(spec.layout, axes),
            codec_errors: 0,
        })
    }

    /// The layout looped back.
    pub fn layout(&self) -> Layout {
        self.layout
    }

    /// The frame of step `f` as a controller's end decodes it.
    fn through_sensors(&mut self, f: &v2::SensorFrame) -> Option<v2::SensorFrame> {
        let payloads = encode_sensors(self.layout, f, &[]);
        let mut whole = None;
        for p in payloads.as_slice() {
            match self.decoder.accept(p.id, p.bytes(), f.step) {
                Ok(got) => whole = got.or(whole),
                Err(_) => return None,
            }
        }
        whole.filter(|w| w.step == f.step)
    }

    /// The command `c` as the daemon assembles it.
    fn through_command(&mut self, c: &v2::CommandFrame) -> Option<v2::CommandFrame> {
        let payloads = encode_command(self.layout, c);
        let mut whole = None;
        for p in payloads.as_slice() {
            let part = decode_command_part(p.id, p.bytes(), self.axes, c.answers_step).ok()?;
            whole = self.commands.add(&part).or(whole);
        }
        whole
    }
}

impl CommandSource for CodecLoopback {
    fn on_frame(&mut self, f: &v2::SensorFrame, sink: &mut CommandSink) {
        let Some(seen) = self.through_sensors(f) else {
            self.codec_errors += 1;
            return;
        };
        let mut currents = [0.0; MAX_AXES];
        let n = self.controller.currents(&seen, &mut currents);
        let sent = v2::CommandFrame::new(f.step, &currents[..n], 0);
        match self.through_command(&sent) {
            Some(c) => sink.submit(c.answers_step, command_v2(&c)),
            None => self.codec_errors += 1,
        }
    }
}

/// The frames of one step of `counts` in `layout` (for the description).
pub fn frames_per_step(layout: Layout, counts: Counts) -> usize {
    match layout {
        Layout::Fd => counts.fd_parts(),
        Layout::Classic => counts.sensor_groups() + counts.current_groups(),
        Layout::Packed => 1,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_protocol::v2::{name_field, AxisChannel, SensorChannel};
    use rotorhil_rt::lockstep::InternalController;

    /// A manifest of `n` sensors and `m` axes, axis `i` on sensor `i`, 1e-8 m per code.
    fn manifest(n: usize, m: usize) -> v2::Manifest {
        let mut man = v2::Manifest {
            sensor_count: n as u8,
            axis_count: m as u8,
            step_ns: 50_000,
            ..v2::Manifest::default()
        };
        for i in 0..n {
            man.sensors[i] = SensorChannel {
                name: name_field(&format!("s{i}")).expect("name"),
                metres_per_code: 1e-8,
                ..SensorChannel::default()
            };
        }
        for a in 0..m {
            man.axes[a] = AxisChannel {
                name: name_field(&format!("a{a}")).expect("name"),
                sensor: a as u8,
                current_limit_a: 2.5,
                angle_rad: if a % 2 == 0 { 0.0 } else { 1.5 },
                ..AxisChannel::default()
            };
        }
        man.with_id()
    }

    fn controller(m: &v2::Manifest) -> InternalController {
        let spec = rotorhil_plant::controller_spec::ControllerSpec::resolve("B").expect("B");
        let axes =
            rotorhil_rt::controller_bridge::reference_axes(&spec, m, 50e-6, 2.5).expect("axes");
        InternalController::per_axis(axes, m).expect("controller")
    }

    fn frame(m: &v2::Manifest, step: u64) -> v2::SensorFrame {
        let mut f = v2::SensorFrame {
            step,
            sensor_count: m.sensor_count,
            axis_count: m.axis_count,
            manifest_id: m.id,
            ..v2::SensorFrame::default()
        };
        for i in 0..usize::from(m.sensor_count) {
            f.sensor_code[i] = 37 * (i as i32 + 1) - 5 * step as i32;
            f.sensor_m[i] = f64::from(f.sensor_code[i]) * 1e-8;
        }
        f
    }

    /// The currents the loopback applies to `steps` frames, and the ones the bare controller
    /// computes.
    fn run(spec: &str, n: usize, m: usize, steps: u64) -> (Vec<f64>, Vec<f64>, u64) {
        let man = manifest(n, m);
        let spec = CanSpec::parse(spec).expect("spec");
        let mut lb = CodecLoopback::new(controller(&man), &spec, &man).expect("loopback");
        let mut bare = controller(&man);
        let mut sink = CommandSink::new(1, 2.5);
        let (mut looped, mut direct) = (Vec::new(), Vec::new());
        for k in 0..steps {
            let f = frame(&man, k);
            sink.published(k);
            lb.on_frame(&f, &mut sink);
            sink.published(k + 1);
            looped.extend_from_slice(&sink.command_for(k + 1).current_a[..m]);
            direct.extend_from_slice(&bare.command(&f).current_a[..m]);
        }
        (looped, direct, lb.codec_errors)
    }

    #[test]
    fn over_can_fd_the_loopback_is_the_controller_itself_on_any_rig() {
        for (n, m) in [(4, 2), (6, 4), (16, 8)] {
            let (looped, direct, errors) = run("loopback", n, m, 50);
            assert_eq!(errors, 0);
            assert!(
                looped
                    .iter()
                    .zip(&direct)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{n}/{m}"
            );
        }
    }

    #[test]
    fn over_classic_can_the_currents_are_those_of_the_classic_frames() {
        for (n, m) in [(4, 2), (6, 4), (16, 8)] {
            let (looped, direct, errors) = run("loopback,classic", n, m, 50);
            assert_eq!(errors, 0);
            let q = rotorhil_protocol::can::CURRENT_A_PER_BIT;
            for (a, b) in looped.iter().zip(&direct) {
                assert!((a - b).abs() <= q / 2.0 + 1e-12, "{n}/{m}: {a} vs {b}");
                assert!(
                    ((a / q) - (a / q).round()).abs() < 1e-6,
                    "{a} is on the 0.1 mA grid"
                );
            }
            assert!(looped.iter().zip(&direct).any(|(a, b)| a != b), "quantised");
        }
    }

    #[test]
    fn packed_and_divided_layouts_are_refused_naming_the_spec() {
        let man = manifest(4, 2);
        for spec in ["loopback,packed=2", "loopback,divider=4"] {
            let s = CanSpec::parse(spec).expect("spec");
            let e = CodecLoopback::new(controller(&man), &s, &man)
                .err()
                .expect("refused")
                .to_string();
            assert!(e.contains(spec), "{e}");
        }
    }
}
