//! A recording's messages in either encoding ([`Encoding`]): the writer thread's encoder, which
//! reuses its buffers, and the reader's decoders, which check what they read.

use rotorhil_protocol::v2::SensorFrame;
use rotorhil_schema::{pb, Message};

use rotorhil_rt::keyframe::Keyframe;

use crate::messages::{read_frame, write_frame, CommandMsg, Encoding, StateMsg};
use crate::state_read::BoundedState;

/// [`CommandMsg`] without copying the currents out of the batch.
#[derive(serde::Serialize)]
struct CommandRef<'a> {
    step: u64,
    current_a: &'a [f64],
    injected_axis: u32,
    injected_a: f64,
}

/// [`StateMsg`] without copying the state out of the batch.
#[derive(serde::Serialize)]
struct StateRef<'a> {
    step: u64,
    x: &'a [f64],
}

/// Encodes messages into a caller's buffer; its protobuf messages keep their vectors between
/// calls, so the writer thread stops allocating once they have grown.
pub(crate) struct Encoder {
    encoding: Encoding,
    frame: pb::SensorFrame,
    command: pb::Command,
    state: pb::PlantState,
}

impl Encoder {
    pub(crate) fn new(encoding: Encoding) -> Self {
        Encoder {
            encoding,
            frame: pb::SensorFrame::default(),
            command: pb::Command::default(),
            state: pb::PlantState::default(),
        }
    }

    /// Whether messages carry a sequence number. MCAP's is optional (0: none), the log time
    /// orders them, and in a compact recording a counter that changes in every message costs
    /// about a byte each after compression.
    pub(crate) fn numbers_messages(&self) -> bool {
        self.encoding == Encoding::Json
    }

    pub(crate) fn frame(&mut self, buf: &mut Vec<u8>, f: &SensorFrame) {
        match self.encoding {
            Encoding::Json => write_frame(buf, f).expect("a frame serialises to a Vec"),
            Encoding::Protobuf => {
                rotorhil_schema::frame_to_pb(f, &mut self.frame);
                self.frame.encode(buf).expect("a Vec grows");
            }
        }
    }

    pub(crate) fn command(
        &mut self,
        buf: &mut Vec<u8>,
        step: u64,
        current_a: &[f64],
        (axis, injected_a): (usize, f64),
    ) {
        match self.encoding {
            Encoding::Json => serde_json::to_writer(
                buf,
                &CommandRef {
                    step,
                    current_a,
                    injected_axis: axis as u32,
                    injected_a,
                },
            )
            .expect("a command serialises to a Vec"),
            Encoding::Protobuf => {
                let m = &mut self.command;
                m.current_a.clear();
                m.current_a.extend_from_slice(current_a);
                m.injected_axis = axis as u32;
                m.injected_a = Some(injected_a);
                m.encode(buf).expect("a Vec grows");
            }
        }
    }

    /// A keyframe (the writer thread made its serde form; the message is built fresh, a
    /// keyframe a second at most).
    pub(crate) fn keyframe(&mut self, buf: &mut Vec<u8>, kf: &Keyframe) {
        match self.encoding {
            Encoding::Json => serde_json::to_writer(buf, kf).expect("a keyframe serialises"),
            Encoding::Protobuf => crate::keyframe_pb::keyframe_to_pb(kf)
                .encode(buf)
                .expect("a Vec grows"),
        }
    }

    pub(crate) fn state(&mut self, buf: &mut Vec<u8>, step: u64, x: &[f64]) {
        match self.encoding {
            Encoding::Json => serde_json::to_writer(buf, &StateRef { step, x })
                .expect("a state serialises to a Vec"),
            Encoding::Protobuf => {
                self.state.step = step;
                self.state.x.clear();
                self.state.x.extend_from_slice(x);
                self.state.encode(buf).expect("a Vec grows");
            }
        }
    }
}

fn protobuf<M: Message + Default>(what: &str, data: &[u8]) -> Result<M, String> {
    M::decode(data).map_err(|e| format!("a {what} message is not valid protobuf: {e}"))
}

fn json<'a, T: serde::Deserialize<'a>>(what: &str, data: &'a [u8]) -> Result<T, String> {
    serde_json::from_slice(data).map_err(|e| format!("a {what} message is not valid: {e}"))
}

/// A sensor message logged at `log_time_ns` (a protobuf frame's simulated time).
pub(crate) fn decode_frame(
    encoding: Encoding,
    data: &[u8],
    log_time_ns: u64,
) -> Result<SensorFrame, String> {
    match encoding {
        Encoding::Json => read_frame(data),
        Encoding::Protobuf => {
            rotorhil_schema::frame_from_pb(&protobuf("sensor", data)?, log_time_ns)
        }
    }
    .map_err(|e| format!("a sensor message is not valid: {e}"))
}

/// A command message; `step` is the step of the sensor frame logged at the same time (a
/// protobuf command's step), if there is one.
pub(crate) fn decode_command(
    encoding: Encoding,
    data: &[u8],
    step: Option<u64>,
) -> Result<CommandMsg, String> {
    match encoding {
        Encoding::Json => json("command", data),
        Encoding::Protobuf => {
            let m: pb::Command = protobuf("command", data)?;
            let step = step.ok_or("a command message with no sensor message of its log time")?;
            Ok(CommandMsg {
                step,
                current_a: m.current_a,
                injected_axis: m.injected_axis,
                injected_a: m
                    .injected_a
                    .ok_or_else(|| format!("the command of step {step} has no injected_a"))?,
            })
        }
    }
}

pub(crate) fn decode_state(encoding: Encoding, data: &[u8]) -> Result<StateMsg, String> {
    match encoding {
        Encoding::Json => {
            let s: BoundedState = json("state", data)?;
            Ok(StateMsg {
                step: s.step,
                x: s.x.0,
            })
        }
        Encoding::Protobuf => {
            let m: pb::PlantState = protobuf("state", data)?;
            Ok(StateMsg {
                step: m.step,
                x: m.x,
            })
        }
    }
}

pub(crate) fn decode_keyframe(encoding: Encoding, data: &[u8]) -> Result<Keyframe, String> {
    match encoding {
        Encoding::Json => json("keyframe", data),
        Encoding::Protobuf => crate::keyframe_pb::keyframe_from_pb(&protobuf("keyframe", data)?)
            .map_err(|e| format!("a keyframe message is not valid: {e}")),
    }
}
