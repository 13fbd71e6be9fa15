//! Keyframes: everything a lockstep run needs to go on bit for bit from a step boundary — the
//! plant state ([`rotorhil_plant::keyframe`]), the loop's command slots and held command, the
//! link faults and their generator, the injection, the pending ends of fault durations, and the
//! in-process controller's filter states when the controller is in-process.
//!
//! A keyframe of step `K` is taken after step `K − 1` and before anything of step `K` (its
//! events, control requests, the ends of durations due then): resumed from it, a run applies
//! the events of step `K` on and gives the frames of step `K` on exactly as the run it was
//! taken from ([`crate::lockstep::Stepper::resume`]).
//!
//! Two forms: [`KeyframeBuf`], made once per run (it allocates then), into which the loop's
//! thread copies a keyframe without allocating ([`crate::lockstep::Stepper::keyframe_into`]);
//! and [`Keyframe`], plain serde data with the rig's channel counts, which a writer thread
//! makes of it ([`KeyframeBuf::to_keyframe`]) and which recordings carry.
//!
//! Not in a keyframe, because no later bit depends on them: the sensor digest and the
//! statistics (a resumed run's cover the steps from `K` on), the event log (the caller's list
//! holds the events from `K` on) and the loop log's transition watch.

use rotorhil_controller::AxisState;
use rotorhil_plant::fault::FaultTarget;
use rotorhil_plant::keyframe::{PlantKeyframe, RngPosition};
use rotorhil_plant::plant::{Command, Plant, PlantState};
use rotorhil_protocol::v2::{SensorFrame, MAX_AXES, MAX_SENSORS, PROTOCOL_VERSION};
use serde::{Deserialize, Serialize};

pub use rotorhil_plant::keyframe::KeyframeError;

use crate::command_check::{CommandSink, Rejections};
use crate::fault_clears::PendingClears;
use crate::link_faults::FaultCounters;
use crate::lockstep::Injection;

/// The version of [`Keyframe`]'s layout, written in every keyframe; a reader refuses another.
pub const KEYFRAME_VERSION: u32 = 1;

/// See the module docs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Keyframe {
    /// [`KEYFRAME_VERSION`].
    pub version: u32,
    /// The step a run resumed from it steps first.
    pub step: u64,
    pub plant: PlantKeyframe,
    pub sink: SinkKeyframe,
    /// The sine being injected, if any.
    pub injection: Option<InjectionKeyframe>,
    /// The ends of fault durations still to come, in the order they were scheduled.
    pub pending_clears: Vec<PendingClear>,
    /// The command step `K − 1` applied (before its injection), every axis of the frame.
    pub last_command_a: Vec<f64>,
    /// What step `K − 1` injected, on which axis (index into the manifest's current axes).
    pub last_injection: InjectedKeyframe,
    /// Steps the loop had stepped, and events it applied past its log's capacity.
    pub steps: u64,
    pub unlogged_events: u64,
    /// The in-process controller's state per axis (manifest order), when the run's
    /// controller was in-process; none for a controller in another process.
    pub controller: Option<Vec<AxisKeyframe>>,
}

/// The command slots ([`crate::command_check`]), the held command and the counters that
/// decide what later steps apply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SinkKeyframe {
    /// The input delay `d` and the answer stride (a resumed run must have the same).
    pub delay: u64,
    pub stride: u64,
    /// The newest step published.
    pub published: u64,
    /// The answers held, one per step, oldest first.
    pub answers: Vec<AnswerKeyframe>,
    /// The last good command, every axis of the frame, and the step it answered.
    pub last_good_a: Vec<f64>,
    pub last_good_step: Option<u64>,
    pub rejections: Rejections,
    pub late: u64,
    /// Missing answers in a row (the safe action counts them).
    pub missing_in_a_row: u64,
    pub safe_action_steps: u64,
    pub accepted: u64,
    pub newest_answered: Option<u64>,
    /// The step the last applied command answered, and the step it was applied at.
    pub applied: Option<AppliedKeyframe>,
    pub link: LinkKeyframe,
}

/// What a step's slot holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AnswerKeyframe {
    pub step: u64,
    pub kind: AnswerKind,
    /// The valid answer's currents (every axis of the frame); empty for the other kinds.
    pub current_a: Vec<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AnswerKind {
    /// Only invalid answers so far.
    Invalid,
    Valid,
    /// Its frame never reached the controller.
    FrameDropped,
    /// Its valid answer was discarded by a link fault.
    CommandDropped,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct AppliedKeyframe {
    pub at_step: u64,
    pub answered_step: u64,
}

/// The link faults ([`crate::link_faults`]) and their generator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkKeyframe {
    pub drop_frames: Option<f64>,
    pub drop_commands: Option<CommandDropKeyframe>,
    pub duplicate_frames: Option<f64>,
    pub extra_delay_steps: u64,
    pub freeze: FreezeKeyframe,
    pub rng: RngPosition,
    pub counters: FaultCounters,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandDropKeyframe {
    pub fraction: f64,
    pub from_step: u64,
    pub until_step: Option<u64>,
}

/// A `freeze_input` fault: none, armed (the next frame is the frozen one), or on with the
/// frame the controller keeps getting.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FreezeKeyframe {
    Off,
    Armed,
    On { frame: FrameKeyframe },
}

/// A sensor frame's deterministic fields and the array entries in use (as a recording's
/// sensor message holds them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FrameKeyframe {
    pub step: u64,
    pub sim_time_ns: u64,
    pub status: u16,
    pub manifest_id: u32,
    pub speed_rad_per_s: f64,
    pub rotor_angle_rad: f64,
    pub sensor_m: Vec<f64>,
    pub sensor_code: Vec<i32>,
    pub coil_current_a: Vec<f64>,
}

impl FrameKeyframe {
    pub fn of(f: &SensorFrame) -> Self {
        FrameKeyframe {
            step: f.step,
            sim_time_ns: f.sim_time_ns,
            status: f.status,
            manifest_id: f.manifest_id,
            speed_rad_per_s: f.speed_rad_per_s,
            rotor_angle_rad: f.rotor_angle_rad,
            sensor_m: f.sensors_m().to_vec(),
            sensor_code: f.codes().to_vec(),
            coil_current_a: f.currents_a().to_vec(),
        }
    }

    /// The frame (`run_id` and the publish time zero, as the plant senses it).
    pub fn to_frame(&self) -> Result<SensorFrame, String> {
        let n = self.sensor_m.len();
        let axes = self.coil_current_a.len();
        if n > MAX_SENSORS || self.sensor_code.len() != n || axes > MAX_AXES {
            return Err(format!(
                "a frozen frame of {n} sensor values, {} codes and {axes} currents",
                self.sensor_code.len()
            ));
        }
        let mut f = SensorFrame {
            version: PROTOCOL_VERSION,
            status: self.status,
            step: self.step,
            sim_time_ns: self.sim_time_ns,
            sensor_count: n as u8,
            axis_count: axes as u8,
            manifest_id: self.manifest_id,
            speed_rad_per_s: self.speed_rad_per_s,
            rotor_angle_rad: self.rotor_angle_rad,
            ..SensorFrame::default()
        };
        f.sensor_m[..n].copy_from_slice(&self.sensor_m);
        f.sensor_code[..n].copy_from_slice(&self.sensor_code);
        f.coil_current_a[..axes].copy_from_slice(&self.coil_current_a);
        Ok(f)
    }
}

/// The sine being injected: `amplitude_a · sin(radians_per_step · (k − start_step))` on axis
/// `axis` (index into the manifest's current axes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InjectionKeyframe {
    pub axis: u32,
    pub amplitude_a: f64,
    pub radians_per_step: f64,
    pub start_step: u64,
}

/// A current injected at a step, and on which axis (index).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct InjectedKeyframe {
    pub axis: u32,
    pub current_a: f64,
}

/// The end of a fault duration: the clear of `target` at the start of `step`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PendingClear {
    pub step: u64,
    pub target: FaultTarget,
}

/// One axis of the in-process controller ([`rotorhil_controller::AxisState`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AxisKeyframe {
    pub lowpass: [f64; 2],
    pub rate: [f64; 2],
    pub notch: [f64; 2],
    pub integral: f64,
    pub lowpass_prev: f64,
    pub output_a: f64,
    pub rejected: u64,
}

impl AxisKeyframe {
    pub fn of(s: &AxisState) -> Self {
        AxisKeyframe {
            lowpass: s.lowpass,
            rate: s.rate,
            notch: s.notch,
            integral: s.integral,
            lowpass_prev: s.lowpass_prev,
            output_a: s.output,
            rejected: s.rejected,
        }
    }

    pub fn to_state(&self) -> AxisState {
        AxisState {
            lowpass: self.lowpass,
            rate: self.rate,
            notch: self.notch,
            integral: self.integral,
            lowpass_prev: self.lowpass_prev,
            output: self.output_a,
            rejected: self.rejected,
        }
    }
}

/// An in-process controller's state, fixed-size (see
/// [`crate::lockstep::CommandSource::controller_state`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerSnapshot {
    pub axes: [AxisState; MAX_AXES],
    /// Axes in use.
    pub count: usize,
}

/// A keyframe as the loop's thread copies it (see the module docs): made once per run
/// ([`KeyframeBuf::for_plant`]), filled without allocating.
#[derive(Debug, Clone)]
pub struct KeyframeBuf {
    pub(crate) state: PlantState,
    pub(crate) sink: CommandSink,
    pub(crate) injection: Option<Injection>,
    pub(crate) clears: PendingClears,
    pub(crate) last_command: Command,
    pub(crate) last_injection: (usize, f64),
    pub(crate) steps: u64,
    pub(crate) unlogged_events: u64,
    pub(crate) controller: Option<ControllerSnapshot>,
    pub(crate) sensors: usize,
    pub(crate) axes: usize,
}

impl KeyframeBuf {
    /// Storage for keyframes of runs on `plant` (allocates its state once).
    pub fn for_plant(plant: &Plant) -> Self {
        let layout = plant.layout();
        KeyframeBuf {
            state: plant.initial_state(0.0),
            sink: CommandSink::new(0, 0.0),
            injection: None,
            clears: PendingClears::default(),
            last_command: Command::default(),
            last_injection: (0, 0.0),
            steps: 0,
            unlogged_events: 0,
            controller: None,
            sensors: layout.sensors,
            axes: layout.axes,
        }
    }

    /// The step it resumes at.
    pub fn step(&self) -> u64 {
        self.state.step
    }

    /// The serde form (off the loop: it allocates).
    pub fn to_keyframe(&self) -> Keyframe {
        Keyframe {
            version: KEYFRAME_VERSION,
            step: self.state.step,
            plant: self.state.to_keyframe(self.sensors, self.axes),
            sink: self.sink.to_keyframe(),
            injection: self.injection.map(|i| InjectionKeyframe {
                axis: i.axis as u32,
                amplitude_a: i.amplitude_a,
                radians_per_step: i.radians_per_step,
                start_step: i.start_step,
            }),
            pending_clears: self.clears.to_keyframe(),
            last_command_a: self.last_command.current_a.to_vec(),
            last_injection: InjectedKeyframe {
                axis: self.last_injection.0 as u32,
                current_a: self.last_injection.1,
            },
            steps: self.steps,
            unlogged_events: self.unlogged_events,
            controller: self
                .controller
                .map(|c| c.axes[..c.count].iter().map(AxisKeyframe::of).collect()),
        }
    }
}

/// A command of every axis of the frame from a keyframe's list (exactly [`MAX_AXES`] values).
pub(crate) fn command_of(step: u64, what: &str, a: &[f64]) -> Result<Command, KeyframeError> {
    if a.len() != MAX_AXES {
        return Err(KeyframeError::new(
            step,
            format!("{what} has {} currents, not {MAX_AXES}", a.len()),
        ));
    }
    Ok(Command::from_currents(a))
}
