//! The rotorhil wire protocol: what the plant daemon publishes every step and what a controller
//! sends back. `no_std`, plain `#[repr(C)]` frames with fixed-width fields, so a controller in
//! C (see `include/rotorhil_protocol.h`, generated from [`v2`] by `c_header.rs`, a test failing
//! while it is stale) or Python (ctypes) reads the same bytes.
//!
//! The current protocol is version 2 ([`v2`]). The version-1 frames at this crate's root
//! ([`SensorFrame`], [`CommandFrame`], [`PROTOCOL_VERSION`] = 1) stay only so the daemon can
//! refuse version-1 clients in their own terms (`rotorhil-iceoryx2`'s `v1` module) and the CAN
//! codec, until it speaks version 2, keeps its frames.
//!
//! # Timing
//! The daemon publishes [`SensorFrame`] `step = k`, sampled at `sim_time_ns = k · step_ns`. A
//! controller answers with a [`CommandFrame`] whose `answers_step = k`. The daemon applies that
//! answer over the step `k + d` (`d` = input delay, default 1). In lockstep it waits for the
//! answer; in real time it uses what has arrived by the tick and counts a missing one as late.
//! Answers with a future or stale step, a wrong version, or a non-finite or out-of-range
//! current are rejected and counted, and the last good command is held. A step's answer is its
//! first valid answer: an invalid one does not answer it, later ones are duplicates.
//!
//! # Runs
//! [`SensorFrame::run_id`] names the daemon's run (random, nonzero, new at every start): a
//! controller that outlives a daemon sees it change with the steps restarting at 0.
//!
//! # Units
//! SI: metres, amperes, rad/s, rad, nanoseconds. Currents are *control* currents `I_c` (the
//! coils carry `I_b ± I_c`).
#![no_std]
// The ZeroCopySend derive expands to an `unsafe impl`; the frames are plain-old-data.
#![cfg_attr(feature = "iceoryx2", allow(unsafe_code))]

#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_derive_macros::ZeroCopySend;
#[cfg(feature = "iceoryx2")]
use iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend;

#[cfg(test)]
mod c_header;
pub mod can;
pub mod v2;
pub mod wait;

pub use wait::{WaitMode, WaitPhase, WaitSpecError, WaitSpecProblem};

/// Version of both frames; a frame of another version is rejected.
pub const PROTOCOL_VERSION: u16 = 1;

/// [`SensorFrame::status`] bit: the AMB is powered (bias and control current).
pub const STATUS_AMB_ENABLED: u16 = 1 << 0;
/// [`SensorFrame::status`] bit: the rotor touches the touchdown bearing.
pub const STATUS_IN_CONTACT: u16 = 1 << 1;
/// [`SensorFrame::status`] bit: the daemon's last frame of the run; a controller may exit.
/// It carries the run's last step count in `step`, the version, the run id and a publish time;
/// every measurement field is zero. Not a sample: never answer it.
pub const STATUS_FINAL: u16 = 1 << 2;
/// [`SensorFrame::status`] bit: a lockstep run. The daemon waits for the answer to every frame,
/// so answer every frame once, in step order. Without it (real time) a controller that falls
/// behind should skip to the newest frame and answer that one: older answers arrive too late
/// to be used.
pub const STATUS_LOCKSTEP: u16 = 1 << 3;

/// What the daemon publishes at every step (112 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("rotorhil::SensorFrame::v1")
)]
pub struct SensorFrame {
    /// [`PROTOCOL_VERSION`].
    pub version: u16,
    /// `STATUS_*` bits.
    pub status: u16,
    /// The daemon's run: a random nonzero number drawn at each daemon start, the same in every
    /// frame of the run (0 from a transport that has none, such as CAN). Steps restart at 0
    /// with a new run, so a controller that sees it change forgets what it answered and
    /// resets its state. Not part of the plant: never in the digest. (Was `reserved`, zero.)
    pub run_id: u32,
    /// The step `k` this frame samples.
    pub step: u64,
    /// `k · step_ns`: simulated time (ns).
    pub sim_time_ns: u64,
    /// The daemon's `CLOCK_MONOTONIC` when it published the frame (ns); for latency only.
    pub publish_monotonic_ns: u64,
    /// AMB sensor (station 26) displacement, x and y (m), as converted by the ADC.
    pub amb_x_m: f64,
    pub amb_y_m: f64,
    /// Disk probes (station 14), x and y (m).
    pub disk_x_m: f64,
    pub disk_y_m: f64,
    /// Raw converter codes of the four channels (signed).
    pub amb_x_code: i32,
    pub amb_y_code: i32,
    pub disk_x_code: i32,
    pub disk_y_code: i32,
    /// Coil control currents the amplifier delivers (A).
    pub coil_current_x_a: f64,
    pub coil_current_y_a: f64,
    /// Spin speed (rad/s) and rotor angle in [0, 2π) (rad).
    pub speed_rad_per_s: f64,
    pub rotor_angle_rad: f64,
}

/// What a controller sends back (40 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("rotorhil::CommandFrame::v1")
)]
pub struct CommandFrame {
    /// [`PROTOCOL_VERSION`].
    pub version: u16,
    /// Zero.
    pub reserved: [u16; 3],
    /// The sensor step this command answers.
    pub answers_step: u64,
    /// The controller's `CLOCK_MONOTONIC` when it sent the command (ns); for latency only.
    pub send_monotonic_ns: u64,
    /// Control-current commands, x and y (A).
    pub current_x_a: f64,
    pub current_y_a: f64,
}

impl CommandFrame {
    /// A command of this protocol version.
    pub fn new(
        answers_step: u64,
        current_x_a: f64,
        current_y_a: f64,
        send_monotonic_ns: u64,
    ) -> Self {
        CommandFrame {
            version: PROTOCOL_VERSION,
            reserved: [0; 3],
            answers_step,
            send_monotonic_ns,
            current_x_a,
            current_y_a,
        }
    }
}
