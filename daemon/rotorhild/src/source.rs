//! Where the commands come from: the reference controller in-process, or a controller in
//! another process over a transport.

use std::sync::atomic::AtomicBool;
use std::sync::Arc;

use rotorhil_iceoryx2::DaemonTransport;
use rotorhil_socketcan::{CodecLoopback, DaemonCan};

use crate::summary::TransportSummary;
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::lockstep::{CommandSource, InternalController};

/// One per run, made once and never moved inside the loop, so variant sizes do not matter.
#[allow(clippy::large_enum_variant)]
pub enum Source {
    Internal(InternalController),
    /// The internal controller behind the CAN codec (`--transport can-loopback[,classic]`).
    CanLoopback(CodecLoopback),
    Iceoryx2(DaemonTransport),
    Can(DaemonCan),
}

impl Source {
    /// Tells an external controller the run is over.
    pub fn finish(&mut self, step: u64) {
        match self {
            Source::Internal(_) | Source::CanLoopback(_) => {}
            Source::Iceoryx2(t) => t.publish_final(step),
            Source::Can(t) => t.publish_final(step),
        }
    }

    /// Hands the stop signals' flag to an external transport, so a stop signal ends its
    /// handshake and lockstep waits at once (not after `--wait-timeout-s` or
    /// `--connect-timeout-s`). The internal controller never waits.
    pub fn set_stop_flag(&mut self, stop: &Arc<AtomicBool>) {
        match self {
            Source::Internal(_) | Source::CanLoopback(_) => {}
            Source::Iceoryx2(t) => t.set_stop_flag(Arc::clone(stop)),
            Source::Can(t) => t.set_stop_flag(Arc::clone(stop)),
        }
    }

    /// Waits for an external controller to connect (true at once for an internal one).
    pub fn wait_for_peer(&mut self, timeout: std::time::Duration) -> bool {
        match self {
            Source::Internal(_) | Source::CanLoopback(_) => true,
            Source::Iceoryx2(t) => t.wait_for_controller(timeout),
            // CAN has no connection: a HELLO handshake stands for it.
            Source::Can(t) => t.wait_for_controller(timeout),
        }
    }

    /// What the transport found worth a warning at its start (a CAN bus load above 70 %).
    pub fn warnings(&self) -> Vec<String> {
        match self {
            Source::Can(t) => t.warnings().to_vec(),
            Source::Internal(_) | Source::CanLoopback(_) | Source::Iceoryx2(_) => Vec::new(),
        }
    }

    /// CAN: the protocol version of a refused frame from a controller of another version.
    pub fn foreign_version(&self) -> Option<u8> {
        match self {
            Source::Can(t) => t.foreign_version,
            Source::Internal(_) | Source::CanLoopback(_) | Source::Iceoryx2(_) => None,
        }
    }

    /// Steps between two published frames, and so between two answers.
    pub fn answer_stride_steps(&self) -> u64 {
        match self {
            Source::Can(t) => t.answer_stride_steps(),
            Source::Internal(_) | Source::CanLoopback(_) | Source::Iceoryx2(_) => 1,
        }
    }

    /// The transport's counters, for the summary.
    pub fn transport_counters(&self) -> Option<TransportSummary> {
        match self {
            Source::Internal(_) | Source::CanLoopback(_) => None,
            Source::Iceoryx2(t) => Some(TransportSummary::from(t.counters)),
            Source::Can(t) => Some(TransportSummary::from(t.counters)),
        }
    }
}

impl CommandSource for Source {
    fn on_frame(&mut self, frame: &SensorFrame, sink: &mut CommandSink) {
        match self {
            Source::Internal(c) => c.on_frame(frame, sink),
            Source::CanLoopback(c) => c.on_frame(frame, sink),
            Source::Iceoryx2(t) => t.on_frame(frame, sink),
            Source::Can(t) => t.on_frame(frame, sink),
        }
    }

    fn await_answer(&mut self, step: u64, sink: &mut CommandSink) {
        match self {
            Source::Internal(c) => c.await_answer(step, sink),
            Source::CanLoopback(c) => c.await_answer(step, sink),
            Source::Iceoryx2(t) => t.await_answer(step, sink),
            Source::Can(t) => t.await_answer(step, sink),
        }
    }

    fn latency_sample(&mut self) -> rotorhil_rt::lockstep::LatencySample {
        match self {
            Source::Internal(c) => c.latency_sample(),
            Source::CanLoopback(c) => c.latency_sample(),
            Source::Iceoryx2(t) => t.latency_sample(),
            Source::Can(t) => t.latency_sample(),
        }
    }

    /// The in-process controller's state for a keyframe (none behind the CAN codec or in
    /// another process).
    fn controller_state(&self, out: &mut rotorhil_rt::keyframe::ControllerSnapshot) -> bool {
        match self {
            Source::Internal(c) => c.controller_state(out),
            Source::CanLoopback(_) | Source::Iceoryx2(_) | Source::Can(_) => false,
        }
    }
}
