"""Reads a rotorhil recording with the MCAP project's own Python reader (`pip install mcap
zstandard mcap-protobuf-support`), independent of rotorhil's, and prints what a viewer would see
as JSON: channels, schemas, every message decoded (protobuf from the descriptor set in the file,
JSON as text) with its log time, and the metadata names."""
import json
import sys

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory


def plain(message):
    """A decoded protobuf message as a dict of every field (proto3 leaves defaults out of the
    bytes: they read as 0), repeated ones as lists, nested messages as dicts (None when
    absent), bytes as lists of their values."""
    out = {}
    for field in message.DESCRIPTOR.fields:
        value = getattr(message, field.name)
        nested = field.message_type is not None
        if isinstance(value, bytes):
            value = list(value)
        elif isinstance(value, str):
            pass
        elif hasattr(value, "__len__"):
            value = [plain(v) for v in value] if nested else list(value)
        elif nested:
            value = plain(value) if message.HasField(field.name) else None
        out[field.name] = value
    return out


with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    topics = {c.topic: c.message_encoding for c in summary.channels.values()}
    schemas = {s.name: s.encoding for s in summary.schemas.values()}
    protobuf = DecoderFactory()
    decoders = {}
    messages = {}
    for schema, channel, message in reader.iter_messages(log_time_order=True):
        if channel.message_encoding == "json":
            value = json.loads(message.data)
        else:
            decode = decoders.get(channel.id)
            if decode is None:
                decode = protobuf.decoder_for(channel.message_encoding, schema)
                if decode is None:
                    sys.exit(f"no decoder for {channel.topic}: {channel.message_encoding}")
                decoders[channel.id] = decode
            value = plain(decode(message.data))
        value["log_time"] = message.log_time
        messages.setdefault(channel.topic, []).append(value)
    metadata = [m.name for m in reader.iter_metadata()]
print(json.dumps({"topics": topics, "schemas": schemas, "messages": messages,
                  "metadata": metadata}))
