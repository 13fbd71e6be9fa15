//! Faults of the link between the plant and the controller: the same for the in-process
//! controller and every transport, because they act where the loop hands a frame to its
//! [`crate::lockstep::CommandSource`] and where an answer lands in the
//! [`crate::command_check::CommandSink`].
//!
//! - `drop_frames`: a dropped frame is not given to the controller at all; the sink knows its
//!   step will not be answered, so a lockstep step does not wait for it and the command is
//!   held (not late: nothing was expected). It counts as a missing answer for the safe
//!   action, as a lost link is what the safe action is for.
//! - `drop_commands`: an answer that arrived is discarded (counted `dropped_commands`, not
//!   late, not rejected); the command is held, and missing for the safe action likewise.
//! - `command_delay`: the step applies the answer to `k − (d + N)`: the sink keeps
//!   [`crate::command_check::SLOTS`] answers, so `d + N ≤ MAX_INPUT_DELAY_STEPS` always finds
//!   its answer (a larger `N` is refused).
//! - `duplicate_frames`: the frame is given to the controller twice; the second answer is a
//!   counted `duplicate_step` (the first valid answer wins).
//! - `freeze_input`: the controller keeps getting the values of the first frame under the
//!   fault, with the current step and time (a frozen converter or a stuck DMA buffer).
//!
//! The fractions are decided by a ChaCha8 generator seeded from the rig's noise seed and a
//! fixed constant, drawn once per frame (or answer) and fault only while that fault is
//! active, so a lockstep run with link faults is reproducible and one without them draws
//! nothing. The recorded commands carry the faults' effect, so a replay does not re-apply
//! them.

use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};
use rotorhil_plant::fault::{Fault, FaultKind, FaultTarget};
use rotorhil_plant::keyframe::RngPosition;
use rotorhil_protocol::v2::SensorFrame;
use serde::{Deserialize, Serialize};

use crate::keyframe::{CommandDropKeyframe, FrameKeyframe, FreezeKeyframe, LinkKeyframe};

/// Mixed into the rig's noise seed so the link's draws are not the sensors' noise.
pub const LINK_SEED_CONSTANT: u64 = 0x6c69_6e6b_6661_756c; // "linkfaul"

/// What the faults did, and how many fault events were applied, cleared and refused.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FaultCounters {
    /// Fault events applied (plant and link).
    pub applied: u64,
    /// Clear events applied (explicit ones and the ends of durations).
    pub cleared: u64,
    /// Fault events the loop refused (an extra command delay the sink cannot hold, or no
    /// room left for a duration's clear, or an injection on an axis the rig does not have);
    /// the control API adds the requests it refused.
    pub refused: u64,
    /// Frames not given to the controller.
    pub dropped_frames: u64,
    /// Answers discarded on their way to the plant.
    pub dropped_commands: u64,
    /// Frames given to the controller twice.
    pub duplicated_frames: u64,
    /// Steps whose frame the controller got frozen.
    pub frozen_steps: u64,
}

/// What happens to one frame on its way to the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameFate {
    Deliver,
    Drop,
    Duplicate,
}

// Boxing the frozen frame would allocate on the loop's thread when a freeze starts; the
// 320 bytes live in the one `LinkFaults` of the run.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq)]
enum Freeze {
    Off,
    /// Set: the next frame is the one that is frozen.
    Armed,
    On(SensorFrame),
}

/// A `drop_commands` fault: the steps whose answers it discards, `from_step` (the step it
/// was applied at) up to `until_step` (the step it was cleared at, none while active). The
/// answered step decides, not the arrival: an external controller's answer to the step
/// before the fault arrives during the fault's first step, an in-process controller's
/// before it, and both must give the same run.
#[derive(Debug, Clone, Copy, PartialEq)]
struct CommandDrop {
    fraction: f64,
    from_step: u64,
    until_step: Option<u64>,
}

/// The active link faults and their generator.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkFaults {
    drop_frames: Option<f64>,
    drop_commands: Option<CommandDrop>,
    duplicate_frames: Option<f64>,
    extra_delay_steps: u64,
    freeze: Freeze,
    rng: ChaCha8Rng,
    pub counters: FaultCounters,
}

impl LinkFaults {
    /// No fault active; draws from a generator seeded with `seed ^` [`LINK_SEED_CONSTANT`].
    pub fn new(seed: u64) -> Self {
        LinkFaults {
            drop_frames: None,
            drop_commands: None,
            duplicate_frames: None,
            extra_delay_steps: 0,
            freeze: Freeze::Off,
            rng: ChaCha8Rng::seed_from_u64(seed ^ LINK_SEED_CONSTANT),
            counters: FaultCounters::default(),
        }
    }

    /// Applies a link fault at the boundary before `step` (replacing one of its kind); false
    /// for a plant fault.
    pub fn apply(&mut self, fault: &Fault, step: u64) -> bool {
        match *fault {
            Fault::DropFrames { fraction } => self.drop_frames = Some(fraction),
            Fault::DropCommands { fraction } => {
                self.drop_commands = Some(CommandDrop {
                    fraction,
                    from_step: step,
                    until_step: None,
                })
            }
            Fault::DuplicateFrames { fraction } => self.duplicate_frames = Some(fraction),
            Fault::CommandDelay { delay_steps } => self.extra_delay_steps = delay_steps.into(),
            Fault::FreezeInput {} => self.freeze = Freeze::Armed,
            _ => return false,
        }
        true
    }

    /// Clears the link faults `target` names (none for a plant kind) at the boundary before
    /// `step`.
    pub fn clear(&mut self, target: &FaultTarget, step: u64) {
        let all = target.fault == FaultKind::All;
        let hit = |k: FaultKind| all || target.fault == k;
        if hit(FaultKind::DropFrames) {
            self.drop_frames = None;
        }
        if hit(FaultKind::DropCommands) {
            // Answers to the steps it covered may still arrive: they are still dropped.
            if let Some(d) = &mut self.drop_commands {
                d.until_step.get_or_insert(step);
            }
        }
        if hit(FaultKind::DuplicateFrames) {
            self.duplicate_frames = None;
        }
        if hit(FaultKind::CommandDelay) {
            self.extra_delay_steps = 0;
        }
        if hit(FaultKind::FreezeInput) {
            self.freeze = Freeze::Off;
        }
    }

    /// The extra command delay `N` (steps).
    pub fn extra_delay_steps(&self) -> u64 {
        self.extra_delay_steps
    }

    /// One draw against `fraction`: uniform in [0, 1) from the top 53 bits.
    fn draw(&mut self, fraction: f64) -> bool {
        let u = (self.rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
        u < fraction
    }

    /// Whether a `freeze_input` fault is active (only then does [`LinkFaults::frame_for`]
    /// differ from the frame: the loop skips the 312-byte copy otherwise).
    #[inline]
    pub fn freezes(&self) -> bool {
        self.freeze != Freeze::Off
    }

    /// The frame the controller gets for `readings` (frozen, or the frame itself).
    pub fn frame_for(&mut self, readings: &SensorFrame) -> SensorFrame {
        match self.freeze {
            Freeze::Off => *readings,
            Freeze::Armed => {
                self.freeze = Freeze::On(*readings);
                self.counters.frozen_steps += 1;
                *readings
            }
            Freeze::On(frozen) => {
                self.counters.frozen_steps += 1;
                SensorFrame {
                    step: readings.step,
                    sim_time_ns: readings.sim_time_ns,
                    ..frozen
                }
            }
        }
    }

    /// Whether this frame reaches the controller, once or twice (a draw per active fault).
    pub fn frame_fate(&mut self) -> FrameFate {
        if let Some(f) = self.drop_frames {
            if self.draw(f) {
                self.counters.dropped_frames += 1;
                return FrameFate::Drop;
            }
        }
        if let Some(f) = self.duplicate_frames {
            if self.draw(f) {
                self.counters.duplicated_frames += 1;
                return FrameFate::Duplicate;
            }
        }
        FrameFate::Deliver
    }

    /// Whether an answer to `answers_step` is discarded (a draw when `drop_commands` covers
    /// that step).
    pub fn drops_command(&mut self, answers_step: u64) -> bool {
        let Some(d) = self.drop_commands else {
            return false;
        };
        if answers_step < d.from_step || d.until_step.is_some_and(|u| answers_step >= u) {
            return false;
        }
        let dropped = self.draw(d.fraction);
        self.counters.dropped_commands += u64::from(dropped);
        dropped
    }
}

impl LinkFaults {
    /// The link faults' state for a keyframe.
    pub(crate) fn to_keyframe(&self) -> LinkKeyframe {
        LinkKeyframe {
            drop_frames: self.drop_frames,
            drop_commands: self.drop_commands.map(|d| CommandDropKeyframe {
                fraction: d.fraction,
                from_step: d.from_step,
                until_step: d.until_step,
            }),
            duplicate_frames: self.duplicate_frames,
            extra_delay_steps: self.extra_delay_steps,
            freeze: match &self.freeze {
                Freeze::Off => FreezeKeyframe::Off,
                Freeze::Armed => FreezeKeyframe::Armed,
                Freeze::On(f) => FreezeKeyframe::On {
                    frame: FrameKeyframe::of(f),
                },
            },
            rng: RngPosition::of(&self.rng),
            counters: self.counters,
        }
    }

    /// Puts back a keyframe's link faults; an error says what does not fit (a frozen frame
    /// larger than a frame).
    pub(crate) fn restore(&mut self, kf: &LinkKeyframe) -> Result<(), String> {
        self.freeze = match &kf.freeze {
            FreezeKeyframe::Off => Freeze::Off,
            FreezeKeyframe::Armed => Freeze::Armed,
            FreezeKeyframe::On { frame } => Freeze::On(frame.to_frame()?),
        };
        self.drop_frames = kf.drop_frames;
        self.drop_commands = kf.drop_commands.map(|d| CommandDrop {
            fraction: d.fraction,
            from_step: d.from_step,
            until_step: d.until_step,
        });
        self.duplicate_frames = kf.duplicate_frames;
        self.extra_delay_steps = kf.extra_delay_steps;
        self.rng = kf.rng.to_rng();
        self.counters = kf.counters;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fractions_draw_only_while_active_and_come_out_near_their_value() {
        let mut a = LinkFaults::new(1);
        let fresh = a.clone();
        for _ in 0..100 {
            assert_eq!(a.frame_fate(), FrameFate::Deliver);
            assert!(!a.drops_command(0));
        }
        assert_eq!(a, fresh, "nothing drawn without a fault");
        a.apply(&Fault::DropFrames { fraction: 0.25 }, 0);
        let dropped = (0..20_000)
            .filter(|_| a.frame_fate() == FrameFate::Drop)
            .count();
        assert!((4_500..5_500).contains(&dropped), "{dropped}");
        a.clear(&FaultTarget::ALL, 0);
        a.apply(&Fault::DropFrames { fraction: 1.0 }, 0);
        assert!((0..1000).all(|_| a.frame_fate() == FrameFate::Drop));
        a.apply(&Fault::DropFrames { fraction: 0.0 }, 0);
        assert!((0..1000).all(|_| a.frame_fate() == FrameFate::Deliver));
    }

    #[test]
    fn a_frozen_frame_keeps_its_values_with_the_current_step_and_time() {
        let mut l = LinkFaults::new(0);
        let frame = |k: u64| {
            let mut r = SensorFrame {
                step: k,
                sim_time_ns: k * 50_000,
                sensor_count: 4,
                ..Default::default()
            };
            r.sensor_m[0] = k as f64 * 1e-6;
            r
        };
        assert_eq!(l.frame_for(&frame(1)), frame(1));
        assert!(l.apply(&Fault::FreezeInput {}, 0));
        assert_eq!(l.frame_for(&frame(2)), frame(2));
        let got = l.frame_for(&frame(5));
        assert_eq!(
            (got.step, got.sim_time_ns, got.sensor_m[0]),
            (5, 250_000, 2e-6)
        );
        l.clear(
            &FaultTarget {
                fault: FaultKind::FreezeInput,
                channel: None,
                axis: None,
            },
            0,
        );
        assert_eq!(l.frame_for(&frame(6)), frame(6));
        assert_eq!(l.counters.frozen_steps, 2);
        assert!(!l.apply(&Fault::PowerLoss {}, 0));
    }

    #[test]
    fn a_command_drop_covers_the_answered_steps_of_its_window_whenever_they_arrive() {
        let mut l = LinkFaults::new(1);
        assert!(l.apply(&Fault::DropCommands { fraction: 1.0 }, 100));
        // The answer to step 99 arriving during step 100 was sent before the fault.
        assert!(!l.drops_command(99));
        assert!(l.drops_command(100));
        l.clear(&FaultTarget::ALL, 200);
        // The answer to step 199 arriving after the clear answers a step the fault covered.
        assert!(l.drops_command(199));
        assert!(!l.drops_command(200));
        assert_eq!(l.counters.dropped_commands, 2);
    }
}
