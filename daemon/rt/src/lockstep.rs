//! Lockstep pacing: no clock. At step `k` the loop samples the sensors, asks the controller,
//! and steps the plant with the command that answered step `k − d` (`d` = input delay, like a
//! digital controller whose output appears one sample later). Until the first answers arrive
//! the command is zero. As fast as the controller allows, and deterministic.

use rotorhil_controller::{AxisController, Controller};
use rotorhil_plant::plant::{Command, Plant, PlantState};
use rotorhil_protocol::v2::{self, Manifest, SensorFrame, MAX_AXES};
use serde::{Deserialize, Serialize};

use std::sync::Arc;

use crate::command_check::{CommandSink, Rejections};
use crate::digest::SensorDigest;
use crate::fault_clears::PendingClears;
use crate::keyframe::{AxisKeyframe, ControllerSnapshot, Keyframe, KeyframeBuf, KeyframeError};
use crate::link_faults::{FaultCounters, FrameFate, LinkFaults};
use crate::loop_log::{LoopEventKind, LoopLog, StepCounters, TransitionWatch};
use crate::stats::RunStats;
use crate::wire;

/// The longest input delay the loop supports (steps).
pub const MAX_INPUT_DELAY_STEPS: usize = 64;

/// Anything that answers sensor frames with commands: in-process, or a transport to a
/// controller in another process.
pub trait CommandSource {
    /// Sees the frame of step `k` (publishes it, for a transport) and submits whatever
    /// answers it has, each tagged with the step it answers. The frame's channels are in the
    /// order of the run's manifest; `run_id` and the publish time are the transport's to set.
    fn on_frame(&mut self, frame: &SensorFrame, sink: &mut CommandSink);

    /// Lockstep only: return once the answer to `step` is in `sink`, or when it never will be
    /// (the peer is gone); the step then counts it late. In-process sources answer at once.
    fn await_answer(&mut self, _step: u64, _sink: &mut CommandSink) {}

    /// For the histograms, once per step: what the transport measured since the last call.
    fn latency_sample(&mut self) -> LatencySample {
        LatencySample::default()
    }

    /// An in-process controller's state, for a keyframe: copied into `out` (no allocation),
    /// true; false for a controller whose state the loop cannot see (another process).
    fn controller_state(&self, _out: &mut ControllerSnapshot) -> bool {
        false
    }
}

/// A transport's latency figures of one step (ns), each where there is one.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LatencySample {
    /// Sensor publish → command arrival, as the daemon noticed it.
    pub command_latency_ns: Option<u64>,
    /// The sensor publish itself.
    pub transport_send_ns: Option<u64>,
    /// Sensor publish → the controller's send time stamped in the command.
    pub controller_response_ns: Option<u64>,
}

/// The reference controller run in-process, decentralised as industrial AMB controllers are:
/// one [`AxisController`] per current axis of the manifest, axis `i` reading the sensor channel
/// `manifest.axes[i].sensor` and driving current `i`.
#[derive(Debug, Clone)]
pub struct InternalController {
    axes: Vec<AxisController>,
    /// The sensor channel of each axis (index into the frame's `sensor_m`).
    sensors: Vec<usize>,
    /// The manifest it was made for (an in-process run's [`LockstepOptions::manifest`]).
    manifest: Manifest,
}

impl InternalController {
    /// One controller per axis of `manifest`, in its axis order; an error when the counts
    /// differ or an axis has no position sensor in the manifest.
    pub fn per_axis(axes: Vec<AxisController>, manifest: &Manifest) -> Result<Self, String> {
        let links = manifest.axes();
        if axes.len() != links.len() {
            return Err(format!(
                "the controller has {} axes but the rig's manifest has {} current axes",
                axes.len(),
                links.len()
            ));
        }
        let mut sensors = Vec::with_capacity(links.len());
        for a in links {
            let s = usize::from(a.sensor);
            if s >= manifest.sensors().len() {
                return Err(format!(
                    "current axis {} of the rig's manifest has no position sensor (sensor index {})",
                    v2::name_str(&a.name),
                    a.sensor
                ));
            }
            sensors.push(s);
        }
        Ok(InternalController {
            axes,
            sensors,
            manifest: *manifest,
        })
    }

    /// The RK-4 reference controller (`x`, `y`) on a manifest with those two axes.
    pub fn new(controller: Controller, manifest: &Manifest) -> Result<Self, String> {
        Self::per_axis(vec![controller.x, controller.y], manifest)
    }

    /// The manifest whose axes it controls.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// The controller of axis `i` (manifest order).
    pub fn axis(&self, i: usize) -> &AxisController {
        &self.axes[i]
    }

    /// The controllers of every axis (manifest order).
    pub fn axes(&self) -> &[AxisController] {
        &self.axes
    }

    /// One controller step on a frame: each axis's current (A), in manifest axis order, into
    /// `out`; returns how many.
    pub fn currents(&mut self, f: &SensorFrame, out: &mut [f64; MAX_AXES]) -> usize {
        let n = self.axes.len().min(MAX_AXES);
        for (i, (axis, &s)) in self.axes.iter_mut().zip(&self.sensors).take(n).enumerate() {
            out[i] = axis.step(f.sensor_m[s]);
        }
        n
    }

    /// Puts back the per-axis states of a keyframe ([`Keyframe::controller`]), manifest order;
    /// an error when the axis counts differ.
    pub fn restore(&mut self, axes: &[AxisKeyframe]) -> Result<(), String> {
        if axes.len() != self.axes.len() {
            return Err(format!(
                "the keyframe's controller has {} axes, this one {}",
                axes.len(),
                self.axes.len()
            ));
        }
        for (a, k) in self.axes.iter_mut().zip(axes) {
            a.set_state(&k.to_state());
        }
        Ok(())
    }

    /// One controller step on a frame, as the plant's command.
    pub fn command(&mut self, f: &SensorFrame) -> Command {
        let mut out = [0.0; MAX_AXES];
        let n = self.currents(f, &mut out);
        wire::plant_command(&out[..n])
    }
}

impl CommandSource for InternalController {
    fn on_frame(&mut self, f: &SensorFrame, sink: &mut CommandSink) {
        let c = self.command(f);
        sink.submit(f.step, c);
    }

    fn controller_state(&self, out: &mut ControllerSnapshot) -> bool {
        let n = self.axes.len().min(MAX_AXES);
        for (o, a) in out.axes.iter_mut().zip(&self.axes[..n]) {
            *o = a.state();
        }
        out.count = n;
        true
    }
}

/// A change that takes effect at a step boundary.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
pub enum Event {
    /// Ramp to a speed at an acceleration (0 jumps, the default as in the control API).
    SetSpeed {
        speed_rpm: f64,
        #[serde(default)]
        accel_rpm_per_s: f64,
    },
    /// Switch the AMB (bias and control current) on or off.
    AmbEnabled { enabled: bool },
    /// Replace the disk unbalance.
    SetUnbalance {
        magnitude_kg_m: f64,
        #[serde(default)]
        phase_deg: f64,
    },
    /// Add `amplitude_a · sin(2π f (k − k₀) T)` to one axis's current command from this step
    /// `k₀` on, like the rig analyser's sine sweep (amplitude 0 stops it). The phase is of the
    /// integer step count, so the run stays bit-reproducible. The axis is named as the rig's
    /// manifest names it (`amb_x`, `amb2_y`; `x`/`y` on a rig with one AMB at 0° and 90°) and
    /// resolved like a fault's ([`Event::resolve_names_quietly`], the control API's
    /// `Event::resolve`).
    InjectSine {
        axis: ChannelName,
        amplitude_a: f64,
        frequency_hz: f64,
    },
    /// A fault (its keys flat beside `event`: `{"event":"fault","fault":"sensor_dropout",
    /// "channel":"amb_x","duration_s":0.2}`). Without a duration it lasts until cleared; with
    /// one, the loop clears it `duration_s` later (rounded to the step) and logs that clear.
    Fault {
        #[serde(flatten)]
        fault: Fault,
        #[serde(default, skip_serializing_if = "Option::is_none")]
        duration_s: Option<f64>,
    },
    /// Clears the active faults a target names (`{"event":"clear_fault","fault":"all"}`).
    ClearFault {
        #[serde(flatten)]
        target: FaultTarget,
    },
}

pub use rotorhil_plant::fault::{ChannelName, Fault, FaultNames, FaultTarget};

impl Event {
    /// Resolves the channel or axis the event names against `names` (a fault's, a clear's,
    /// an injection's) without an error message, so without allocating: how the loop takes an
    /// event that reached it unresolved (a recording's event log, which keeps names only).
    /// False for a name the rig does not have.
    pub fn resolve_names_quietly(&mut self, names: &FaultNames) -> bool {
        match self {
            Event::Fault { fault, .. } => fault.resolve_quietly(names),
            Event::ClearFault { target } => target.resolve_quietly(names),
            Event::InjectSine { axis, .. } => match axis.index() {
                Some(_) => true,
                None => match axis.find_axis(names) {
                    Some(a) => {
                        *axis = a;
                        true
                    }
                    None => false,
                },
            },
            _ => true,
        }
    }
}

/// The sine being injected: axis (index into the manifest's current axes), amplitude, phase
/// advance per step, first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Injection {
    pub(crate) axis: usize,
    pub(crate) amplitude_a: f64,
    pub(crate) radians_per_step: f64,
    pub(crate) start_step: u64,
}

/// An event and the step at whose start it applies.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ScheduledEvent {
    pub step: u64,
    #[serde(flatten)]
    pub event: Event,
}

/// What a lockstep run produced.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LockstepOutcome {
    pub steps: u64,
    pub sensor_digest: String,
    pub stats: RunStats,
    pub rejected_commands: Rejections,
    pub late_commands: u64,
    /// Steps that applied the safe action because commands were missing.
    pub safe_action_steps: u64,
    pub touchdown_contacts: u64,
    /// Every event with the step it took effect at, for replay.
    pub applied_events: Vec<ScheduledEvent>,
    /// Events applied after the log was full (not in `applied_events`).
    pub unlogged_events: u64,
    /// The plant state became non-finite: the run stopped at that step.
    pub plant_fault: Option<PlantFault>,
    /// Fault events applied, cleared and refused, and what the link faults did.
    pub faults: FaultCounters,
}

/// A non-finite plant state, detected after a step (see [`Stepper::plant_fault_step`]): a
/// fault of the run (an unstable rig or event drove the state to overflow), reported instead
/// of stepping on with NaN.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlantFault {
    /// The step whose integration gave the non-finite state (its frame, the last one sensed,
    /// was still finite or already showed the growth).
    pub step: u64,
    /// Which part of the state was not finite.
    pub detail: String,
}

impl PlantFault {
    /// The fault at `step` with what `state` shows (off the loop's thread: this allocates).
    fn describe(step: u64, state: &PlantState) -> Self {
        let n = state.x.len();
        let detail = match state.x.iter().position(|v| !v.is_finite()) {
            Some(i) => format!(
                "linear state x[{i}] of {n} is {} (the state diverged)",
                state.x[i]
            ),
            None if !state.rotor.speed_rad_per_s.is_finite() => {
                format!("rotor speed is {} rad/s", state.rotor.speed_rad_per_s)
            }
            None if !state.rotor.angle_rad.is_finite() => {
                format!("rotor angle is {} rad", state.rotor.angle_rad)
            }
            None => format!(
                "the sum of the {n} linear states overflows (largest |x| = {:e})",
                state.x.amax()
            ),
        };
        PlantFault { step, detail }
    }
}

/// Whether a state is finite: one sum over the state (a NaN or an infinity, or values large
/// enough to overflow their sum, make it non-finite), so the check costs ~n additions a step.
pub fn state_is_finite(state: &PlantState) -> bool {
    // The plain slice (nalgebra's `sum` walks a strided iterator); the same additions in the
    // same order.
    let sum: f64 = state.x.as_slice().iter().fold(0.0, |a, v| a + v);
    (sum + state.rotor.speed_rad_per_s + state.rotor.angle_rad).is_finite()
}

/// Options of a lockstep run.
#[derive(Debug, Clone, PartialEq)]
pub struct LockstepOptions {
    pub steps: u64,
    pub input_delay_steps: usize,
    /// Events, in any order; each applies at the start of its step.
    pub events: Vec<ScheduledEvent>,
    /// Commands beyond `±max_current_a` are rejected.
    pub max_current_a: f64,
    /// After this many missing commands in a row, apply this one instead of holding.
    pub safe_action: Option<(u64, Command)>,
    /// Only every n-th step is published and answered (a CAN divider or sample packing).
    pub answer_stride_steps: u64,
    /// What the frames' channels are (`rotorhil_plant::manifest::manifest` of the rig).
    pub manifest: Manifest,
}

/// The body of one step, shared by every pacing mode: due events, sensors, digest and
/// statistics, the controller's answer (checked), and the plant step with the command that
/// answered `d` steps ago. Holds everything preallocated, so [`Stepper::tick`] allocates
/// nothing.
pub struct Stepper<'p> {
    plant: &'p Plant,
    manifest: Manifest,
    events: Vec<ScheduledEvent>,
    next_event: usize,
    applied_events: Vec<ScheduledEvent>,
    sink: CommandSink,
    /// Whether a step waits for its answer (lockstep) or takes what has arrived (real time).
    waits_for_answers: bool,
    digest: SensorDigest,
    stats: RunStats,
    steps: u64,
    unlogged_events: u64,
    injection: Option<Injection>,
    /// The last step's command (before injection) and what was injected on which axis (index
    /// into the manifest's current axes).
    last_command: Command,
    last_injection: (usize, f64),
    /// The step after which the state was found non-finite, once it was.
    fault_step: Option<u64>,
    /// Where loop transitions are told, if anywhere, and what tells them.
    loop_log: Option<Arc<LoopLog>>,
    watch: TransitionWatch,
    /// The ends of fault durations still to come.
    clears: PendingClears,
    /// Keyframes: every this many steps (0: none), the next step one is due at, whether the
    /// last tick ended on one, and the controller's state then.
    keyframe_every: u64,
    next_keyframe: u64,
    keyframe_now: bool,
    controller: ControllerSnapshot,
    controller_captured: bool,
    /// The step the run started at (0, or a keyframe's).
    start_step: u64,
}

/// Control-API events a run can log (beyond its scheduled ones) without allocating.
pub const EVENT_LOG_CAPACITY: usize = 65_536;

impl<'p> Stepper<'p> {
    pub fn new(plant: &'p Plant, options: &LockstepOptions) -> Self {
        let mut events = options.events.clone();
        events.sort_by_key(|e| e.step);
        Stepper {
            plant,
            manifest: options.manifest,
            applied_events: Vec::with_capacity(events.len() + EVENT_LOG_CAPACITY),
            unlogged_events: 0,
            events,
            next_event: 0,
            sink: {
                let sink = CommandSink::new(
                    options.input_delay_steps.min(MAX_INPUT_DELAY_STEPS) as u64,
                    options.max_current_a,
                )
                .with_answer_stride(options.answer_stride_steps);
                match options.safe_action {
                    Some((limit, c)) => sink.with_safe_action(limit, c),
                    None => sink,
                }
            },
            waits_for_answers: true,
            digest: SensorDigest::new(),
            stats: RunStats::new(&options.manifest),
            steps: 0,
            injection: None,
            last_command: Command::default(),
            last_injection: (0, 0.0),
            fault_step: None,
            loop_log: None,
            watch: TransitionWatch::default(),
            clears: PendingClears::default(),
            keyframe_every: 0,
            next_keyframe: u64::MAX,
            keyframe_now: false,
            controller: ControllerSnapshot::default(),
            controller_captured: false,
            start_step: 0,
        }
    }

    /// Resumes a run from `kf` bit for bit: the plant state, the command slots and held
    /// command, the link faults and their generator, the injection and the pending ends of
    /// fault durations are the keyframe's; `options` must be the run's (its events from the
    /// keyframe's step on apply; the earlier ones are taken as applied). An in-process
    /// controller's state is put back separately ([`InternalController::restore`]). Returns
    /// the stepper and the state to step; an error names what does not fit the plant or the
    /// options. The digest and the statistics of the resumed run start at the keyframe.
    pub fn resume(
        plant: &'p Plant,
        options: &LockstepOptions,
        kf: &Keyframe,
    ) -> Result<(Self, PlantState), KeyframeError> {
        let (mut s, state) = Self::resume_plant(plant, options, kf)?;
        let bad = |what: String| KeyframeError::new(kf.step, what);
        s.sink.restore(&kf.sink, kf.step)?;
        s.clears =
            PendingClears::from_keyframe(&kf.pending_clears, plant.fault_names()).map_err(bad)?;
        s.last_command =
            crate::keyframe::command_of(kf.step, "last_command_a", &kf.last_command_a)?;
        s.last_injection = (kf.last_injection.axis as usize, kf.last_injection.current_a);
        s.steps = kf.steps;
        s.unlogged_events = kf.unlogged_events;
        Ok((s, state))
    }

    /// The part of [`Stepper::resume`] a replay takes: the plant state and the injection from
    /// `kf`; the loop as it is at the start of a run (no link faults, no pending ends, empty
    /// command slots: a replay re-applies the recorded clears from its event log and primes
    /// the slots with the recorded commands, [`Stepper::prime_answer`]).
    pub fn resume_plant(
        plant: &'p Plant,
        options: &LockstepOptions,
        kf: &Keyframe,
    ) -> Result<(Self, PlantState), KeyframeError> {
        let bad = |what: String| KeyframeError::new(kf.step, what);
        if kf.version != crate::keyframe::KEYFRAME_VERSION {
            return Err(bad(format!(
                "keyframe version {}; this rotorhil reads version {}",
                kf.version,
                crate::keyframe::KEYFRAME_VERSION
            )));
        }
        if kf.plant.step != kf.step {
            return Err(bad(format!("its plant state is of step {}", kf.plant.step)));
        }
        let state = plant.restore_state(&kf.plant)?;
        let mut s = Stepper::new(plant, options);
        s.start_step = kf.step;
        s.next_event = s.events.partition_point(|e| e.step < kf.step);
        if let Some(i) = kf.injection {
            if i.axis as usize >= options.manifest.axes().len() {
                return Err(bad(format!(
                    "it injects on axis {}, the manifest has {} axes",
                    i.axis,
                    options.manifest.axes().len()
                )));
            }
            s.injection = Some(Injection {
                axis: i.axis as usize,
                amplitude_a: i.amplitude_a,
                radians_per_step: i.radians_per_step,
                start_step: i.start_step,
            });
        }
        Ok((s, state))
    }

    /// Before a resumed run's first tick: the answer to `step` (a step before the keyframe's,
    /// at most the input delay before it) is `command`, as if its frame had been published
    /// and answered. A replay gives the recorded commands the steps from the keyframe on
    /// applied.
    pub fn prime_answer(&mut self, step: u64, command: Command) {
        self.sink.published(step);
        self.sink.submit(step, command);
    }

    /// Takes a keyframe every `n` steps (0: none): after each tick that ends on a multiple of
    /// `n`, [`Stepper::keyframe_due`] is true and the in-process controller's state of that
    /// boundary is kept for [`Stepper::keyframe_into`].
    pub fn set_keyframe_every(&mut self, n: u64) {
        self.keyframe_every = n;
        self.next_keyframe = match n {
            0 => u64::MAX,
            n => (self.start_step / n + 1).saturating_mul(n),
        };
    }

    /// Whether the last tick ended on a keyframe's step (see [`Stepper::set_keyframe_every`]).
    pub fn keyframe_due(&self) -> bool {
        self.keyframe_now
    }

    /// Copies the keyframe of this boundary (the state after the last tick, `state`) into
    /// `out`, without allocating (`out` is of this run's plant: [`KeyframeBuf::for_plant`]).
    /// The controller's state is in it when the last tick ended on a keyframe's step and the
    /// controller is in-process.
    pub fn keyframe_into(&self, state: &PlantState, out: &mut KeyframeBuf) {
        out.state.copy_from(state);
        out.sink.clone_from(&self.sink);
        out.injection = self.injection;
        out.clears.clone_from(&self.clears);
        out.last_command = self.last_command;
        out.last_injection = self.last_injection;
        out.steps = self.steps;
        out.unlogged_events = self.unlogged_events;
        out.controller = (self.keyframe_now && self.controller_captured).then_some(self.controller);
    }

    /// The keyframe of this boundary, with `source`'s controller state (allocates: for tests
    /// and tools, not the loop).
    pub fn keyframe(&self, state: &PlantState, source: &dyn CommandSource) -> Keyframe {
        let mut buf = KeyframeBuf::for_plant(self.plant);
        self.keyframe_into(state, &mut buf);
        let mut c = ControllerSnapshot::default();
        buf.controller = source.controller_state(&mut c).then_some(c);
        buf.to_keyframe()
    }

    /// Seeds the link faults' generator (the daemon passes the rig's `plant.noise_seed`;
    /// mixed with a constant of its own, see [`crate::link_faults`]). Call before the run.
    pub fn set_link_seed(&mut self, seed: u64) {
        self.sink.link = LinkFaults::new(seed);
    }

    /// Fault events applied, cleared and refused so far, and the link faults' counts.
    pub fn fault_counters(&self) -> FaultCounters {
        self.sink.link().counters
    }

    /// Tells loop transitions (peer lost/back, safe action, touchdown, plant fault, overrun
    /// bursts) to `log`, a preallocated ring a non-RT thread drains.
    pub fn set_loop_log(&mut self, log: Arc<LoopLog>) {
        self.loop_log = Some(log);
    }

    /// The ring loop transitions go to, if any (the real-time loop adds its overrun bursts).
    pub fn loop_log(&self) -> Option<&LoopLog> {
        self.loop_log.as_deref()
    }

    /// After a real-time step `k`: whether its deadline was missed (for overrun bursts).
    pub fn deadline(&mut self, k: u64, missed: bool) {
        if let Some(log) = &self.loop_log {
            self.watch.deadline(log, k, missed);
        }
    }

    /// At the end of a run: closes an open overrun burst.
    pub fn end_of_run(&mut self, k: u64) {
        if let Some(log) = &self.loop_log {
            self.watch.end_burst(log, k);
        }
    }

    /// The step after which the plant state was found non-finite: the run must stop (every
    /// loop checks this after each tick). None while the state is finite.
    pub fn plant_fault_step(&self) -> Option<u64> {
        self.fault_step
    }

    fn counters(&self, state: &PlantState, k: u64) -> StepCounters {
        StepCounters {
            needed_answer: self.sink.needed_for(k).is_some(),
            late: self.sink.late,
            safe_action_steps: self.sink.safe_action_steps,
            touchdown_contacts: state.touchdown_contacts,
        }
    }

    /// Applies `event` to the plant state, or, for an injection or a link fault, to the loop;
    /// false when the loop refused it (a fault it cannot hold: see [`Stepper::apply_fault`]).
    fn apply(&mut self, state: &mut PlantState, event: &Event) -> bool {
        match *event {
            Event::Fault { fault, duration_s } => {
                return self.apply_fault(state, fault, duration_s)
            }
            Event::ClearFault { target } => {
                self.plant.clear_faults(state, &target);
                self.sink.link.clear(&target, state.step);
                self.clears.cancel_covered(&target);
                self.sink.link.counters.cleared += 1;
            }
            Event::InjectSine {
                axis,
                amplitude_a,
                frequency_hz,
            } => {
                let Some(a) = axis
                    .index()
                    .or_else(|| axis.find_axis(self.plant.fault_names())?.index())
                else {
                    // Only an event that skipped `Event::resolve` gets here (a tampered
                    // recording): refused and counted like a fault the loop cannot hold.
                    self.sink.link.counters.refused += 1;
                    return false;
                };
                self.start_injection(state, a, amplitude_a, frequency_hz);
            }
            _ => apply_event(self.plant, state, event),
        }
        true
    }

    /// Applies a fault, and schedules its end if it has a duration. Refused (and counted)
    /// when it cannot be held: an extra command delay beyond what the sink keeps, or no room
    /// for its end (neither happens to an event [`Event::validate`] passed).
    fn apply_fault(
        &mut self,
        state: &mut PlantState,
        fault: Fault,
        duration_s: Option<f64>,
    ) -> bool {
        let target = fault.target();
        let end = duration_s
            .filter(|_| fault.kind() != rotorhil_plant::fault::FaultKind::ForceImpulse)
            .map(|d| state.step + ((d / self.plant.step_s).round() as u64).max(1));
        let too_long = match fault {
            Fault::CommandDelay { delay_steps } => {
                self.sink.delay() + u64::from(delay_steps) > MAX_INPUT_DELAY_STEPS as u64
            }
            _ => false,
        };
        let scheduled = match end {
            _ if too_long => false,
            Some(step) => self.clears.schedule(step, target),
            None => {
                self.clears.cancel_exact(&target);
                true
            }
        };
        if !scheduled {
            self.sink.link.counters.refused += 1;
            return false;
        }
        if !self.sink.link.apply(&fault, state.step) {
            self.plant.apply_fault(state, &fault);
        }
        self.sink.link.counters.applied += 1;
        true
    }

    /// Starts (amplitude 0: stops) the sine on current axis `axis` from the next step on.
    fn start_injection(
        &mut self,
        state: &PlantState,
        axis: usize,
        amplitude_a: f64,
        frequency_hz: f64,
    ) {
        self.injection = (amplitude_a != 0.0).then_some(Injection {
            axis,
            amplitude_a,
            radians_per_step: std::f64::consts::TAU * frequency_hz * self.plant.step_s,
            start_step: state.step,
        });
    }

    /// Injects `amplitude_a · sin(2π f (k − k₀) T)` on current axis `axis` (an index into the
    /// manifest's axes) from the next step `k₀` on, as [`Event::InjectSine`] does; amplitude 0
    /// stops it. For in-process sweeps, which address axes by index: the injection is not an
    /// event, so it is not logged. An axis beyond the manifest's is refused.
    pub fn inject_sine_on(
        &mut self,
        state: &PlantState,
        axis: usize,
        amplitude_a: f64,
        frequency_hz: f64,
    ) -> Result<(), String> {
        let axes = self.manifest.axes();
        if axis >= axes.len() {
            return Err(format!(
                "current axis {axis} is beyond the manifest's {} axes",
                axes.len()
            ));
        }
        self.start_injection(state, axis, amplitude_a, frequency_hz);
        Ok(())
    }

    /// The current injected at step `k` on top of the command (0 without an injection), and
    /// the index of its axis.
    fn injected_at(&self, k: u64) -> (usize, f64) {
        match self.injection {
            Some(i) => (
                i.axis,
                i.amplitude_a * (i.radians_per_step * (k - i.start_step) as f64).sin(),
            ),
            None => (0, 0.0),
        }
    }

    /// One step; `observe` sees the frame and the state before the plant steps.
    pub fn tick(
        &mut self,
        state: &mut PlantState,
        source: &mut dyn CommandSource,
        observe: &mut dyn FnMut(&SensorFrame, &PlantState),
    ) -> SensorFrame {
        // The ends of durations first, so a fault scheduled at the step its predecessor ends
        // stays on.
        while let Some(target) = self.clears.take_due(state.step) {
            self.apply_now(state, Event::ClearFault { target });
        }
        while self.next_event < self.events.len() && self.events[self.next_event].step <= state.step
        {
            let event = self.events[self.next_event].event;
            self.apply_now(state, event);
            self.next_event += 1;
        }
        let k = state.step;
        // The one conversion of the plant's readings per step: everything below sees this frame.
        let frame = self.plant.sense(state);
        self.sink.published(k);
        // What the link makes of the frame (only the controller sees it: digest, statistics
        // and recording have the plant's own frame).
        let frozen;
        let delivered = if self.sink.link.freezes() {
            frozen = self.sink.link.frame_for(&frame);
            &frozen
        } else {
            &frame
        };
        match self.sink.link.frame_fate() {
            FrameFate::Deliver => source.on_frame(delivered, &mut self.sink),
            FrameFate::Drop => self.sink.frame_dropped(k),
            FrameFate::Duplicate => {
                source.on_frame(delivered, &mut self.sink);
                source.on_frame(delivered, &mut self.sink);
            }
        }
        // The frame is out: the digest, the statistics and the observer run while an external
        // controller computes its answer, off the lockstep round trip's critical path.
        self.digest.update(&frame);
        self.stats.update(&frame);
        observe(&frame, state);
        if self.waits_for_answers {
            if let Some(needed) = self.sink.needed_for(k) {
                if self.sink.expects_answer(needed) && !self.sink.has_answer(needed) {
                    source.await_answer(needed, &mut self.sink);
                }
            }
        }
        // Only a loop log looks at the transitions (computing them costs divisions).
        let before = self.loop_log.is_some().then(|| self.counters(state, k));
        let command = self.sink.command_for(k);
        let injection = self.injected_at(k);
        self.last_command = command;
        self.last_injection = injection;
        self.plant
            .step(state, &with_injection_on(command, injection.0, injection.1));
        self.steps += 1;
        if self.fault_step.is_none() && !state_is_finite(state) {
            self.fault_step = Some(k);
            if let Some(log) = &self.loop_log {
                log.push(k, LoopEventKind::PlantFault);
            }
        }
        if let (Some(log), Some(before)) = (&self.loop_log, before) {
            let after = self.counters(state, k);
            self.watch.stepped(log, k, before, after);
        }
        // A keyframe of the boundary after this step (none of a faulted state: there is
        // nothing to resume).
        self.keyframe_now = state.step >= self.next_keyframe && self.fault_step.is_none();
        if self.keyframe_now {
            self.controller_captured = source.controller_state(&mut self.controller);
            self.next_keyframe = (state.step / self.keyframe_every + 1) * self.keyframe_every;
        }
        frame
    }

    /// The run's manifest: what the frames' channels are.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Applies `event` now, at the boundary before the next step, and logs it with that step
    /// (a fault the loop refused is counted, not logged). The log has a fixed capacity so
    /// this never allocates; entries past it are counted.
    pub fn apply_now(&mut self, state: &mut PlantState, event: Event) -> u64 {
        if self.apply(state, &event) {
            self.log(ScheduledEvent {
                step: state.step,
                event,
            });
        }
        state.step
    }

    /// The last step's command as the sink gave it (the controller's answer, held or safe),
    /// and the current injected on top of it (A) with the index of its axis in the manifest;
    /// the plant got [`with_injection`] of the two.
    pub fn last_command(&self) -> (Command, (usize, f64)) {
        (self.last_command, self.last_injection)
    }

    /// The current injected on top of the last step's command: the index of its axis in the
    /// manifest, and the current (A).
    pub fn last_injection(&self) -> (usize, f64) {
        self.last_injection
    }

    /// Logs an applied event; past the log's fixed capacity it is only counted (never a
    /// reallocation on the loop's thread).
    fn log(&mut self, e: ScheduledEvent) {
        if self.applied_events.len() < self.applied_events.capacity() {
            self.applied_events.push(e);
        } else {
            self.unlogged_events += 1;
        }
    }

    /// Statistics so far (rms computed).
    pub fn stats(&self) -> RunStats {
        self.stats.finished()
    }

    /// Rejected commands so far.
    pub fn rejections(&self) -> Rejections {
        self.sink.rejections
    }

    /// Steps whose answer was missing (late or never sent) so far.
    pub fn late_commands(&self) -> u64 {
        self.sink.late
    }

    /// Steps that applied the safe action so far.
    pub fn safe_action_steps(&self) -> u64 {
        self.sink.safe_action_steps
    }

    /// The events applied so far, in order (up to the log's capacity; see `unlogged_events`).
    pub fn applied_events(&self) -> &[ScheduledEvent] {
        &self.applied_events
    }

    /// `k − answered_step` of the command the last step applied (`None`: no answer applied).
    pub fn applied_age_steps(&self) -> Option<u64> {
        self.sink.applied_age_steps()
    }

    /// Real-time pacing takes whatever answer has arrived instead of waiting for it.
    pub fn set_waits_for_answers(&mut self, waits: bool) {
        self.waits_for_answers = waits;
    }

    /// The input delay `d` in steps.
    pub fn input_delay_steps(&self) -> u64 {
        self.sink.delay()
    }

    /// The run's outcome.
    pub fn finish(self, state: &PlantState) -> LockstepOutcome {
        LockstepOutcome {
            steps: self.steps,
            sensor_digest: self.digest.hex(),
            stats: self.stats.finished(),
            rejected_commands: self.sink.rejections,
            late_commands: self.sink.late,
            safe_action_steps: self.sink.safe_action_steps,
            touchdown_contacts: state.touchdown_contacts,
            applied_events: self.applied_events,
            unlogged_events: self.unlogged_events,
            plant_fault: self.fault_step.map(|k| PlantFault::describe(k, state)),
            faults: self.sink.link().counters,
        }
    }
}

/// Runs `options.steps` steps, or up to a plant fault; `observe` sees every frame (after the
/// digest has it).
pub fn run_lockstep(
    plant: &Plant,
    state: &mut PlantState,
    source: &mut dyn CommandSource,
    options: &LockstepOptions,
    observe: &mut dyn FnMut(&SensorFrame, &PlantState),
) -> LockstepOutcome {
    let mut stepper = Stepper::new(plant, options);
    for _ in 0..options.steps {
        stepper.tick(state, source, observe);
        if stepper.plant_fault_step().is_some() {
            break;
        }
    }
    stepper.finish(state)
}

/// The command a step applies: `command` with the injected current added on its axis (an
/// index into the manifest's axes).
pub fn with_injection(command: Command, (axis, w): (usize, f64)) -> Command {
    with_injection_on(command, axis, w)
}

/// [`with_injection`] on the current axis of index `axis` (none beyond the command's axes).
pub fn with_injection_on(mut command: Command, axis: usize, w: f64) -> Command {
    if let Some(c) = command.current_a.get_mut(axis) {
        *c += w;
    }
    command
}

/// Applies one event to the plant state (an injection is the [`Stepper`]'s, and does nothing
/// here).
pub fn apply_event(plant: &Plant, state: &mut PlantState, event: &Event) {
    let rpm = rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
    match *event {
        Event::SetSpeed {
            speed_rpm,
            accel_rpm_per_s,
        } => plant.set_speed(state, speed_rpm * rpm, accel_rpm_per_s * rpm),
        Event::AmbEnabled { enabled } => state.amb_enabled = enabled,
        Event::SetUnbalance {
            magnitude_kg_m,
            phase_deg,
        } => {
            state.unbalance = rotorhil_plant::unbalance::Unbalance {
                magnitude_kg_m,
                phase_rad: phase_deg.to_radians(),
            }
        }
        Event::Fault { fault, .. } if !fault.is_link() => plant.apply_fault(state, &fault),
        Event::ClearFault { target } => plant.clear_faults(state, &target),
        Event::InjectSine { .. } | Event::Fault { .. } => {}
    }
}
