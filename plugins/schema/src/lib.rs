//! rotorhil's message schemas in protobuf, compiled from `proto/rotorhil.proto` (the one
//! source): the message types ([`pb`]), the descriptor set a file or a viewer decodes them with
//! ([`FILE_DESCRIPTOR_SET`]), and the exact conversions from and to the protocol-2 frame.
//!
//! Why protobuf: MCAP readers and Foxglove decode it from the schema in the file alone
//! (a `FileDescriptorSet`), it is several times smaller than JSON, and a `double` is its 8 bytes,
//! so a value reads back with the bits that were written.

mod frame;

pub use frame::{frame_from_pb, frame_to_pb};

/// The generated message types (package `rotorhil`).
#[allow(clippy::all)]
pub mod pb {
    include!(concat!(env!("OUT_DIR"), "/rotorhil.rs"));
}

/// The encoded `FileDescriptorSet` of `proto/rotorhil.proto`: an MCAP schema's data for every
/// message of the file (schema encoding `protobuf`).
pub const FILE_DESCRIPTOR_SET: &[u8] = include_bytes!(concat!(env!("OUT_DIR"), "/rotorhil.fds"));

/// The encoded `FileDescriptorSet` of `proto/keyframe.proto` and what it imports: the schema
/// data of a recording's keyframe channel ([`KEYFRAME`]). Apart from [`FILE_DESCRIPTOR_SET`],
/// which every other channel of a recording and the live view carry, so that theirs stays small.
pub const KEYFRAME_DESCRIPTOR_SET: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/keyframe.fds"));

/// The fully qualified names of the messages (an MCAP schema's name).
pub const SENSOR_FRAME: &str = "rotorhil.SensorFrame";
pub const COMMAND: &str = "rotorhil.Command";
pub const PLANT_STATE: &str = "rotorhil.PlantState";
/// A recording's keyframes (`rotorhild --record-keyframe-every-steps`).
pub const KEYFRAME: &str = "rotorhil.Keyframe";
/// The live view's counters and latency (`rotorhild --live`).
pub const LIVE_STATUS: &str = "rotorhil.LiveStatus";

pub use prost::Message;
