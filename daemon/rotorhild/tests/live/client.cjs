// The live view's test client (daemon/rotorhild/tests/live_view.rs): the Foxglove maintainers'
// WebSocket client (@foxglove/ws-protocol) subscribes to the sensor channel of a rotorhild
// --live server, decodes each message with protobufjs from the schema the server advertised
// (a FileDescriptorSet), and prints one JSON line per message. Doubles are printed as the hex
// of their 64 bits so the Rust side compares them bit for bit (-0.0 and all).
//
// usage: node client.cjs ws://HOST:PORT TOPIC[,TOPIC…] TIMEOUT_S (other topics than the sensors
// are printed as {topic, timestamp_ns, message}, the message as protobufjs's object)
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [url, topicList, timeoutS] = process.argv.slice(2);
const topics = topicList.split(",");
const out = (o) => process.stdout.write(JSON.stringify(o) + "\n");
const hex = (d) => {
  const v = new DataView(new ArrayBuffer(8));
  v.setFloat64(0, d);
  return v.getBigUint64(0).toString(16).padStart(16, "0");
};

const timer = setTimeout(() => {
  out({ error: `timed out after ${timeoutS} s` });
  process.exit(2);
}, Number(timeoutS) * 1000);

// The client takes the socket it is given; the SDK's server (foxglove 0.30) names the spec's
// version 1 `foxglove.sdk.v1` (inline schemas in `advertise`, as the spec; the older name
// `foxglove.websocket.v1`, this client's SUPPORTED_SUBPROTOCOL, it no longer accepts).
const client = new FoxgloveClient({
  ws: new WebSocket(url, ["foxglove.sdk.v1"]),
});
const decoders = new Map();
let messages = 0;

client.on("serverInfo", (info) => out({ server_info: info.name, metadata: info.metadata ?? {} }));
client.on("advertise", (channels) => {
  // The sensor channel last: subscribing to it starts a --live-wait-s run, and the server
  // takes a client's messages in order, so every other channel is subscribed by then (else the
  // status message of step 0 may go out before the status subscription arrives).
  const sensorsLast = (a, b) => (a.topic === "/rotorhil/sensors") - (b.topic === "/rotorhil/sensors");
  for (const ch of [...channels].sort(sensorsLast)) {
    out({ channel: ch.topic, encoding: ch.encoding, schema_name: ch.schemaName, schema_encoding: ch.schemaEncoding });
    if (!topics.includes(ch.topic)) continue;
    const fds = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(fds).lookupType(ch.schemaName);
    const id = client.subscribe(ch.id);
    decoders.set(id, { topic: ch.topic, type });
    out({ subscribed: ch.topic });
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const sub = decoders.get(subscriptionId);
  if (!sub) return;
  const m = sub.type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  const o = sub.type.toObject(m, { longs: String, enums: String, defaults: true });
  messages += 1;
  if (sub.topic !== "/rotorhil/sensors") {
    // process.hrtime is CLOCK_MONOTONIC on Linux, the clock of LiveStatus.loop_monotonic_ns.
    out({
      topic: sub.topic,
      timestamp_ns: timestamp.toString(),
      received_monotonic_ns: process.hrtime.bigint().toString(),
      message: o,
    });
    return;
  }
  out({
    step: o.step,
    timestamp_ns: timestamp.toString(),
    status: o.status,
    manifest_id: o.manifest_id,
    speed_rad_per_s: hex(o.speed_rad_per_s),
    rotor_angle_rad: hex(o.rotor_angle_rad),
    sensor_m: o.sensor_m.map(hex),
    sensor_code: o.sensor_code,
    coil_current_a: o.coil_current_a.map(hex),
  });
});
client.on("error", (e) => out({ error: String(e && e.message ? e.message : e) }));
client.on("close", () => {
  clearTimeout(timer);
  out({ closed: true, messages });
  process.exit(0);
});
