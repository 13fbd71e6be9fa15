// The live control test client (daemon/rotorhild/tests/live_view.rs): the Foxglove
// maintainers' WebSocket client (@foxglove/ws-protocol) calls the rotorhild --live-control
// service and parameters as a script says, and prints one JSON line per thing it sees: the
// server's capabilities, the advertised services, each call's reply or failure, parameter
// values, status messages and the /rotorhil/events log lines (decoded with protobufjs from the
// schema the server advertised).
//
// usage: node control.cjs ws://HOST:PORT TIMEOUT_S SCRIPT_JSON
//
// SCRIPT_JSON: {"steps": [STEP…], "until_close": bool, "linger_ms": N}; each STEP one of
//   {"wait_services": ms}      wait up to ms for the service (prints {no_services} if none)
//   {"call": REQUEST}          call /rotorhil/control (REQUEST an object, or a string sent as is)
//   {"call_id": N, "call": R}  call service id N whether advertised or not
//   {"flood": N, "call": R, "then_subscribe": [TOPIC…]}   N calls at once, then the
//                              subscriptions (none: nothing), then wait for every answer
//   {"subscribe": [TOPIC…]}    subscribe (e.g. /rotorhil/sensors, which starts a --live-wait-s run)
//   {"get": [NAME…]}  {"set": [{name, value}…]}   parameters (answered by parameterValues)
//   {"wait_ms": N}
// Every topic's messages but the sensors' are printed; /rotorhil/events from the start.
"use strict";
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");
const protobuf = require("protobufjs");
const descriptor = require("protobufjs/ext/descriptor");

const [url, timeoutS, scriptText] = process.argv.slice(2);
const script = JSON.parse(scriptText);
const out = (o) => process.stdout.write(JSON.stringify(o) + "\n");
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

const timer = setTimeout(() => {
  out({ error: `timed out after ${timeoutS} s` });
  process.exit(2);
}, Number(timeoutS) * 1000);

const client = new FoxgloveClient({ ws: new WebSocket(url, ["foxglove.sdk.v1"]) });
const channels = new Map(); // topic -> {id, type}
const subs = new Map(); // subscription id -> {topic, type}
const pending = new Map(); // call id -> resolve
const paramWaits = new Map(); // request id -> resolve
let service = null;
let serviceWait = null;
let nextCall = 1;
let nextParams = 1;
let closed = false;
const encoder = new TextEncoder();
const decoder = new TextDecoder();

function subscribe(topic) {
  const ch = channels.get(topic);
  if (!ch) throw new Error(`no channel ${topic}`);
  const id = client.subscribe(ch.id);
  subs.set(id, { topic, type: ch.type });
  out({ subscribed: topic });
}

client.on("serverInfo", (info) => out({ server_info: info.name, capabilities: info.capabilities }));
client.on("advertise", (list) => {
  for (const ch of list) {
    const fds = descriptor.FileDescriptorSet.decode(Buffer.from(ch.schema, "base64"));
    const type = protobuf.Root.fromDescriptor(fds).lookupType(ch.schemaName);
    channels.set(ch.topic, { id: ch.id, type });
  }
  if (channels.has("/rotorhil/events") && ![...subs.values()].some((s) => s.topic === "/rotorhil/events")) {
    subscribe("/rotorhil/events");
  }
});
client.on("advertiseServices", (services) => {
  out({ services: services.map((s) => ({ id: s.id, name: s.name, type: s.type, request: s.request, response: s.response })) });
  service = services.find((s) => s.name === "/rotorhil/control") ?? service;
  if (service && serviceWait) serviceWait();
});
client.on("serviceCallResponse", (r) => {
  const text = decoder.decode(new Uint8Array(r.data.buffer, r.data.byteOffset, r.data.byteLength));
  let reply;
  try {
    reply = JSON.parse(text);
  } catch (e) {
    reply = { unparsed: text };
  }
  const done = pending.get(r.callId);
  pending.delete(r.callId);
  if (done) done({ reply, encoding: r.encoding });
});
client.on("serviceCallFailure", (f) => {
  const done = pending.get(f.callId);
  pending.delete(f.callId);
  if (done) done({ failure: f.message });
});
client.on("parameterValues", (p) => {
  out({ parameters: p.parameters, id: p.id ?? null });
  const done = p.id != null && paramWaits.get(p.id);
  if (done) {
    paramWaits.delete(p.id);
    done();
  }
});
client.on("status", (s) => out({ status: { level: s.level, message: s.message } }));
client.on("message", ({ subscriptionId, timestamp, data }) => {
  const sub = subs.get(subscriptionId);
  if (!sub || sub.topic === "/rotorhil/sensors") return;
  const m = sub.type.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  const o = sub.type.toObject(m, { longs: String, enums: String, defaults: true });
  out({ topic: sub.topic, timestamp_ns: timestamp.toString(), message: o });
});
client.on("error", (e) => out({ error: String(e && e.message ? e.message : e) }));
client.on("close", () => {
  closed = true;
  clearTimeout(timer);
  out({ closed: true });
  process.exit(0);
});

function call(request, serviceId) {
  const callId = nextCall++;
  const text = typeof request === "string" ? request : JSON.stringify(request);
  return new Promise((resolve) => {
    pending.set(callId, (answer) => {
      out({ request: text, ...answer });
      resolve(answer);
    });
    client.sendServiceCallRequest({
      serviceId: serviceId ?? service.id,
      callId,
      encoding: "json",
      data: encoder.encode(text),
    });
  });
}

function params(op, arg) {
  const id = `p${nextParams++}`;
  return new Promise((resolve) => {
    paramWaits.set(id, resolve);
    if (op === "get") client.getParameters(arg, id);
    else client.setParameters(arg, id);
  });
}

async function run() {
  // The channels come first (the SDK advertises them at connection).
  while (!channels.has("/rotorhil/events")) await sleep(10);
  for (const step of script.steps) {
    if (step.wait_services !== undefined) {
      if (!service) {
        await Promise.race([new Promise((r) => (serviceWait = r)), sleep(step.wait_services)]);
      }
      if (!service) out({ no_services: true });
    } else if (step.flood !== undefined) {
      const calls = [];
      for (let i = 0; i < step.flood; i++) calls.push(call(step.call));
      (step.then_subscribe ?? []).forEach(subscribe);
      await Promise.all(calls);
    } else if (step.call !== undefined) {
      await call(step.call, step.call_id);
    } else if (step.subscribe) {
      step.subscribe.forEach(subscribe);
    } else if (step.get) {
      await params("get", step.get);
    } else if (step.set) {
      await params("set", step.set);
    } else if (step.wait_ms !== undefined) {
      await sleep(step.wait_ms);
    }
  }
  out({ steps_done: true });
  if (!script.until_close) {
    await sleep(script.linger_ms ?? 300);
    if (!closed) {
      clearTimeout(timer);
      process.exit(0);
    }
  }
}
client.on("open", () => {
  run().catch((e) => {
    out({ error: String(e && e.stack ? e.stack : e) });
    process.exit(3);
  });
});
