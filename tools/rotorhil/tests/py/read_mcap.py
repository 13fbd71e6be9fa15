"""Reads a rotorhil recording with the MCAP project's own Python reader (`pip install mcap
zstandard`), independent of rotorhil's, and prints what a viewer would see as JSON."""
import json
import sys

from mcap.reader import make_reader

with open(sys.argv[1], "rb") as f:
    reader = make_reader(f)
    summary = reader.get_summary()
    topics = {c.topic: c.message_encoding for c in summary.channels.values()}
    schemas = {s.name: s.encoding for s in summary.schemas.values()}
    counts = {}
    first = {}
    for schema, channel, message in reader.iter_messages():
        counts[channel.topic] = counts.get(channel.topic, 0) + 1
        first.setdefault(channel.topic, json.loads(message.data))
    metadata = [m.name for m in reader.iter_metadata()]
print(json.dumps({"topics": topics, "schemas": schemas, "counts": counts, "first": first,
                  "metadata": metadata}))
