//! `foxglove::Encode` for the protobuf messages of `rotorhil-schema`, by hand: the schema a
//! viewer decodes them with is the crate's `FileDescriptorSet` (the one the recordings carry),
//! not one the SDK derives, so live and recorded messages are the same bytes.

use foxglove::{Encode, Schema};
use rotorhil_schema::{pb, Message};

/// A message of `proto/rotorhil.proto` by its fully qualified name.
pub trait Named: Message {
    const NAME: &'static str;
}

impl Named for pb::SensorFrame {
    const NAME: &'static str = rotorhil_schema::SENSOR_FRAME;
}
impl Named for pb::Command {
    const NAME: &'static str = rotorhil_schema::COMMAND;
}
impl Named for pb::LiveStatus {
    const NAME: &'static str = rotorhil_schema::LIVE_STATUS;
}

/// A schema message as a channel's message type (a newtype: the trait and the types are
/// both foreign here).
#[derive(Default)]
pub struct Proto<M>(pub M);

impl<M: Named> Encode for Proto<M> {
    type Error = prost::EncodeError;

    fn get_schema() -> Option<Schema> {
        Some(Schema::new(
            M::NAME,
            "protobuf",
            rotorhil_schema::FILE_DESCRIPTOR_SET,
        ))
    }

    fn get_message_encoding() -> String {
        "protobuf".to_owned()
    }

    fn encode(&self, buf: &mut impl bytes::BufMut) -> Result<(), Self::Error> {
        self.0.encode(buf)
    }

    fn encoded_len(&self) -> Option<usize> {
        Some(self.0.encoded_len())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bytes a channel sends decode back to the message, with the schema's name.
    #[test]
    fn encodes_as_the_schema_crate_does() {
        let m = pb::LiveStatus {
            step: 7,
            missed_deadlines: 2,
            ..Default::default()
        };
        let mut buf = Vec::new();
        Proto(m).encode(&mut buf).unwrap();
        assert_eq!(pb::LiveStatus::decode(buf.as_slice()).unwrap(), m);
        let s = <Proto<pb::LiveStatus> as Encode>::get_schema().unwrap();
        assert_eq!(s.name, "rotorhil.LiveStatus");
        assert_eq!(s.encoding, "protobuf");
    }
}
