//! The shipped Foxglove layout (`config/foxglove-layout.json`) cannot silently rot: every topic
//! it names is one the live server advertises, every field of every message path is a field of
//! the schema that channel advertises (the descriptor set the server sends), every array index
//! is within the run's channel count (the channel's metadata names the entries), every label
//! that names a channel names the one at its index, each orbit pairs the two directions of one
//! sensor plane and every sensor plane of the rig has one, and the user script the layout
//! carries (the scope: the last 0.5 s in simulated time) reads inputs and fields that exist,
//! assumes the run's step, and writes the fields the panels read.
//!
//! What the server advertises is read from a real `rotorhild --live` on the built-in rig (a raw
//! WebSocket client, subprotocol `foxglove.sdk.v1`), not restated here. The checker is also fed
//! broken copies of the layout, each of which it must refuse, naming the fault. The viewer
//! itself is not run here (tools/live-screenshot does that, by hand).

mod support;

use std::collections::{BTreeMap, BTreeSet};
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::Path;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use prost::Message;
use prost_types::field_descriptor_proto::{Label, Type};
use prost_types::FileDescriptorSet;
use serde_json::Value;

use support::{scratch, spawn_in};

/// The panel types whose message paths the checker knows how to find.
const CHECKED_PANELS: &[&str] = &["Plot", "Table", "RosOut", "RawMessages", "Indicator"];

fn shipped_layout() -> Value {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/foxglove-layout.json");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{} is not JSON: {e}", path.display()))
}

/// One field of a message of an advertised schema.
#[derive(Clone, Debug)]
struct Field {
    repeated: bool,
    /// The fully qualified message type (no leading dot) for a message field.
    message: Option<String>,
    numeric: bool,
}

/// A channel as the server advertised it (or a user script's output).
#[derive(Clone, Debug, Default)]
struct Channel {
    schema: String,
    /// The entry names of each array field (from the channel's metadata).
    names: BTreeMap<String, Vec<String>>,
}

/// What the live server advertises: its channels, the messages of their schemas, the manifest.
#[derive(Debug, Default)]
struct Advertised {
    channels: BTreeMap<String, Channel>,
    messages: BTreeMap<String, BTreeMap<String, Field>>,
    manifest: Value,
}

impl Advertised {
    fn add_schema(&mut self, fds: &[u8]) {
        let set =
            FileDescriptorSet::decode(fds).expect("the advertised schema is a descriptor set");
        for file in &set.file {
            let package = file.package();
            for m in &file.message_type {
                let name = if package.is_empty() {
                    m.name().to_owned()
                } else {
                    format!("{package}.{}", m.name())
                };
                let fields = m
                    .field
                    .iter()
                    .map(|f| {
                        let message = (f.r#type() == Type::Message)
                            .then(|| f.type_name().trim_start_matches('.').to_owned());
                        let numeric = !matches!(
                            f.r#type(),
                            Type::Message | Type::String | Type::Bytes | Type::Group
                        );
                        let field = Field {
                            repeated: f.label() == Label::Repeated,
                            message,
                            numeric,
                        };
                        (f.name().to_owned(), field)
                    })
                    .collect();
                self.messages.insert(name, fields);
            }
        }
    }
}

/// Starts the daemon on the built-in rig with `--live` and reads what it advertises.
fn advertised() -> &'static Advertised {
    static ADVERTISED: OnceLock<Advertised> = OnceLock::new();
    ADVERTISED.get_or_init(|| {
        let dir = scratch("live-layout");
        let port = TcpListener::bind("127.0.0.1:0")
            .and_then(|l| l.local_addr())
            .expect("a free port")
            .port();
        let addr = format!("127.0.0.1:{port}");
        // Lockstep, held at step 0 until a viewer subscribes to the sensors (this one never
        // does): the run cannot end before the advertisement is read.
        let mut daemon = spawn_in(
            &dir,
            &[
                "--mode",
                "lockstep",
                "--controller",
                "internal:B",
                "--duration",
                "1s",
                "--live",
                &addr,
                "--live-wait-s",
                "60",
            ],
        );
        let got = read_advertisement(&addr, &mut daemon);
        let _ = daemon.kill();
        let _ = daemon.wait();
        let _ = std::fs::remove_dir_all(&dir);
        got
    })
}

fn read_advertisement(addr: &str, daemon: &mut std::process::Child) -> Advertised {
    let deadline = Instant::now() + Duration::from_secs(60);
    let mut s = loop {
        if let Ok(s) = TcpStream::connect(addr) {
            break s;
        }
        assert!(
            daemon.try_wait().unwrap().is_none(),
            "rotorhild ended before serving"
        );
        assert!(Instant::now() < deadline, "the live view never listened");
        std::thread::sleep(Duration::from_millis(50));
    };
    write!(
        s,
        "GET / HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    )
    .unwrap();
    s.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    let mut got = Vec::new();
    let fill = |got: &mut Vec<u8>, s: &mut TcpStream| {
        let mut buf = [0u8; 65536];
        let n = s.read(&mut buf).expect("the server answers");
        assert!(n > 0, "the server closed");
        got.extend_from_slice(&buf[..n]);
    };
    let mut at = loop {
        if let Some(i) = got.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&got[..i]).into_owned();
            assert!(head.starts_with("HTTP/1.1 101"), "{head}");
            break i + 4;
        }
        fill(&mut got, &mut s);
    };
    let mut out = Advertised::default();
    loop {
        let Some((len, payload)) = ws_frame(&got[at..]) else {
            fill(&mut got, &mut s);
            continue;
        };
        at += len;
        let v: Value = serde_json::from_slice(payload).unwrap_or_default();
        if v["op"] == "serverInfo" {
            let manifest = v["metadata"]["rotorhil.manifest"]
                .as_str()
                .expect("the server's info carries the manifest");
            out.manifest = serde_json::from_str(manifest).expect("the manifest is JSON");
        } else if v["op"] == "advertise" {
            for c in v["channels"].as_array().expect("channels") {
                let topic = c["topic"].as_str().expect("a topic").to_owned();
                assert_eq!(c["encoding"], "protobuf", "{topic}");
                assert_eq!(c["schemaEncoding"], "protobuf", "{topic}");
                out.add_schema(&base64(c["schema"].as_str().expect("a schema")));
                let names = c["metadata"]
                    .as_object()
                    .map(|m| {
                        m.iter()
                            .map(|(k, v)| {
                                let list = v.as_str().unwrap_or_default();
                                (k.clone(), list.split(',').map(str::to_owned).collect())
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                let schema = c["schemaName"].as_str().expect("a schema name").to_owned();
                out.channels.insert(topic, Channel { schema, names });
            }
            break;
        }
    }
    assert!(
        !out.manifest.is_null(),
        "no serverInfo before the advertisement"
    );
    out
}

/// The next whole server frame of `b` (unmasked, RFC 6455): its length and payload.
fn ws_frame(b: &[u8]) -> Option<(usize, &[u8])> {
    let (len, head) = match *b.get(1)? & 0x7f {
        126 => (
            u64::from(u16::from_be_bytes(b.get(2..4)?.try_into().ok()?)),
            4,
        ),
        127 => (u64::from_be_bytes(b.get(2..10)?.try_into().ok()?), 10),
        n => (u64::from(n), 2),
    };
    let end = head + len as usize;
    Some((end, b.get(head..end)?))
}

/// Standard base64 (the protocol's encoding of a binary schema).
fn base64(s: &str) -> Vec<u8> {
    let value = |c: u8| -> u32 {
        match c {
            b'A'..=b'Z' => u32::from(c - b'A'),
            b'a'..=b'z' => u32::from(c - b'a') + 26,
            b'0'..=b'9' => u32::from(c - b'0') + 52,
            b'+' => 62,
            b'/' => 63,
            _ => panic!("not base64: {c:?}"),
        }
    };
    let digits: Vec<u8> = s.bytes().filter(|&c| c != b'=').collect();
    let mut out = Vec::with_capacity(digits.len() * 3 / 4);
    for chunk in digits.chunks(4) {
        let mut n = 0u32;
        for (i, &c) in chunk.iter().enumerate() {
            n |= value(c) << (18 - 6 * i);
        }
        let bytes = n.to_be_bytes();
        out.extend_from_slice(&bytes[1..chunk.len()]);
    }
    out
}

/// A user script of the layout: what it reads and what it writes.
struct Script {
    name: String,
    inputs: Vec<String>,
    output: String,
    /// Its `type NAME = { field: type; ... }` declarations (`Output` is what it publishes):
    /// each field's type as written (`number`, `number[]`, `Sample[]`).
    types: BTreeMap<String, BTreeMap<String, String>>,
    /// The input field each array field copies entry by entry
    /// (`F: Array.from(event.message.G` or `F = Array.from(event.message.G`).
    copies: BTreeMap<String, String>,
    /// The input fields the source reads (`event.message.F`).
    reads: Vec<String>,
    /// `const STEP_S = ...;`, the rig step the script assumes (s).
    step_s: Option<f64>,
}

/// The text between the first `open` after `key` and its `close`.
fn between<'a>(src: &'a str, key: &str, open: char, close: char) -> Option<&'a str> {
    let at = src.find(key)? + key.len();
    let start = at + src[at..].find(open)? + 1;
    let end = start + src[start..].find(close)?;
    Some(&src[start..end])
}

fn quoted(s: &str) -> Vec<String> {
    s.split('"').skip(1).step_by(2).map(str::to_owned).collect()
}

fn ident_after(src: &str, at: usize) -> String {
    src[at..]
        .chars()
        .take_while(|c| c.is_alphanumeric() || *c == '_')
        .collect()
}

fn parse_script(name: &str, src: &str, problems: &mut Vec<String>) -> Option<Script> {
    let inputs = between(src, "export const inputs", '[', ']').map(quoted);
    let output = between(src, "export const output", '"', '"').map(str::to_owned);
    let (Some(inputs), Some(output)) = (inputs, output) else {
        problems.push(format!(
            "user script {name}: no `export const inputs = [...]` and `export const output = \"...\"` \
             to check"
        ));
        return None;
    };
    let mut types = BTreeMap::new();
    for (at, _) in src.match_indices("type ") {
        let head = ident_after(src, at + 5);
        let Some(body) = between(&src[at..], "=", '{', '}') else {
            continue;
        };
        if head.is_empty() || !src[at + 5 + head.len()..].trim_start().starts_with('=') {
            continue;
        }
        let fields: BTreeMap<String, String> = body
            .split(';')
            .filter_map(|decl| decl.split_once(':'))
            .map(|(f, t)| (f.trim().to_owned(), t.trim().to_owned()))
            .collect();
        types.insert(head, fields);
    }
    if !types.contains_key("Output") {
        problems.push(format!(
            "user script {name}: no `type Output = {{ ... }}` to check"
        ));
        return None;
    }
    let mut copies = BTreeMap::new();
    for fields in types.values() {
        for field in fields.keys() {
            for sep in [": ", " = "] {
                let pat = format!("{field}{sep}Array.from(event.message.");
                if let Some(at) = src.find(&pat) {
                    copies.insert(field.clone(), ident_after(src, at + pat.len()));
                }
            }
        }
    }
    let reads = src
        .match_indices("event.message.")
        .map(|(at, k)| ident_after(src, at + k.len()))
        .collect();
    let step_s = between(src, "const STEP_S", '=', ';').and_then(|v| v.trim().parse().ok());
    Some(Script {
        name: name.to_owned(),
        inputs,
        output,
        types,
        copies,
        reads,
        step_s,
    })
}

/// Adds a user script's output to the channels and messages a path may name.
fn add_script(
    script: &Script,
    adv: &Advertised,
    channels: &mut BTreeMap<String, Channel>,
    messages: &mut BTreeMap<String, BTreeMap<String, Field>>,
    problems: &mut Vec<String>,
) {
    let who = format!("user script {}", script.name);
    if !script.output.starts_with("/studio_script/") {
        problems.push(format!(
            "{who}: output {} is not under /studio_script/",
            script.output
        ));
    }
    let mut ins = Vec::new();
    for input in &script.inputs {
        match adv.channels.get(input) {
            Some(c) => ins.push(c),
            None => problems.push(format!(
                "{who}: input {input} is not a topic the live server advertises ({:?})",
                adv.channels.keys().collect::<Vec<_>>()
            )),
        }
    }
    let has = |field: &str| {
        ins.iter()
            .any(|c| adv.messages[&c.schema].contains_key(field))
    };
    for read in &script.reads {
        if !has(read) {
            problems.push(format!(
                "{who}: reads event.message.{read}, which no input ({:?}) has",
                script.inputs
            ));
        }
    }
    if let Some(step_s) = script.step_s {
        let step_ns = adv.manifest["step_ns"]
            .as_f64()
            .expect("the manifest's step_ns");
        if (step_s * 1e9 - step_ns).abs() > 1e-6 {
            problems.push(format!(
                "{who}: STEP_S = {step_s} s, but the run's step is {step_ns} ns"
            ));
        }
    }
    let mut out = Channel {
        schema: format!("script:{}:Output", script.output),
        names: BTreeMap::new(),
    };
    for (ty, fields) in &script.types {
        let mut decoded = BTreeMap::new();
        for (field, written) in fields {
            let (base, repeated) = match written.strip_suffix("[]") {
                Some(b) => (b, true),
                None => (written.as_str(), false),
            };
            let message = script
                .types
                .contains_key(base)
                .then(|| format!("script:{}:{base}", script.output));
            let numeric = base == "number";
            if message.is_none() && !numeric {
                problems.push(format!("{who}: {ty}.{field} is a {written}, not a number"));
            }
            if let Some(source) = script.copies.get(field) {
                match ins.iter().find_map(|c| c.names.get(source)) {
                    Some(names) => {
                        out.names.insert(field.clone(), names.clone());
                    }
                    None => problems.push(format!(
                        "{who}: {field} copies {source}, whose entries no input channel names"
                    )),
                }
            }
            let f = Field {
                repeated,
                message,
                numeric,
            };
            decoded.insert(field.clone(), f);
        }
        messages.insert(format!("script:{}:{ty}", script.output), decoded);
    }
    channels.insert(script.output.clone(), out);
}

/// Every problem of `layout` against what the server advertises; empty when it is sound.
fn check(layout: &Value, adv: &Advertised) -> Vec<String> {
    let mut problems = Vec::new();
    let mut channels = adv.channels.clone();
    // A script's types become messages "script:<output>:<type>".
    let mut messages = adv.messages.clone();

    // The user scripts: their inputs are advertised topics, what they read exists there, and
    // their outputs become channels the panels may name.
    for (id, node) in layout["userNodes"].as_object().into_iter().flatten() {
        let src = node["sourceCode"].as_str().unwrap_or_default();
        if let Some(script) = parse_script(id, src, &mut problems) {
            add_script(&script, adv, &mut channels, &mut messages, &mut problems);
        }
    }

    // The mosaic and the panel configurations name the same panels.
    let mut leaves = Vec::new();
    fn walk(node: &Value, leaves: &mut Vec<String>) {
        match node {
            Value::String(id) => leaves.push(id.clone()),
            Value::Object(o) => {
                for k in ["first", "second"] {
                    if let Some(n) = o.get(k) {
                        walk(n, leaves);
                    }
                }
            }
            _ => {}
        }
    }
    walk(&layout["layout"], &mut leaves);
    let configs = layout["configById"]
        .as_object()
        .cloned()
        .unwrap_or_default();
    for leaf in &leaves {
        if !configs.contains_key(leaf) {
            problems.push(format!(
                "panel {leaf} is in the layout but has no configuration"
            ));
        }
    }
    for id in configs.keys() {
        if !leaves.contains(id) {
            problems.push(format!("panel {id} is configured but not in the layout"));
        }
    }

    let path_check = |panel: &str, path: &str, label: Option<&str>, problems: &mut Vec<String>| {
        resolve(panel, path, label, &channels, &messages, problems)
    };
    let mut orbits = BTreeSet::new();
    for (id, config) in &configs {
        let kind = id.split('!').next().unwrap_or_default();
        if !CHECKED_PANELS.contains(&kind) {
            problems.push(format!(
                "panel {id}: type {kind} is not one this test knows how to check"
            ));
            continue;
        }
        match kind {
            "Plot" => {
                let mode = config["xAxisVal"].as_str().unwrap_or_default();
                let mut paths: Vec<(&str, Option<&str>)> = config["paths"]
                    .as_array()
                    .into_iter()
                    .flatten()
                    .map(|p| (p["value"].as_str().unwrap_or_default(), p["label"].as_str()))
                    .collect();
                let xy = match mode {
                    "timestamp" | "index" => false,
                    "custom" | "currentCustom" => true,
                    _ => {
                        problems.push(format!(
                            "panel {id}: xAxisVal {mode:?} is not one of the Plot's"
                        ));
                        false
                    }
                };
                if xy {
                    paths.insert(
                        0,
                        (
                            config["xAxisPath"]["value"].as_str().unwrap_or_default(),
                            None,
                        ),
                    );
                }
                let resolved: Vec<_> = paths
                    .iter()
                    .map(|(path, label)| (path, path_check(id, path, *label, &mut problems)))
                    .collect();
                // "currentCustom" plots the arrays of the latest message: every path slices one;
                // the other modes plot one number per message.
                for (path, r) in &resolved {
                    if let Some(r) = r {
                        if r.sliced != (mode == "currentCustom" || mode == "index") {
                            problems.push(format!(
                                "panel {id}: {path}: an xAxisVal {mode:?} plot needs {} slice ([:])",
                                if r.sliced { "no" } else { "a" }
                            ));
                        }
                    }
                }
                // An orbit (x is a sensor channel): x and y are the two directions of one plane.
                if let [(_, Some(x)), ys @ ..] = resolved.as_slice() {
                    if xy && x.sensor.is_some() {
                        for (_, y) in ys {
                            if let Some(y) = y {
                                orbits.extend(orbit_plane(id, adv, x, y, &mut problems));
                            }
                        }
                    }
                }
            }
            "Table" | "RawMessages" => {
                let path = config["topicPath"].as_str().unwrap_or_default();
                path_check(id, path, None, &mut problems);
            }
            "Indicator" => {
                let path = config["path"].as_str().unwrap_or_default();
                path_check(id, path, None, &mut problems);
            }
            "RosOut" => {
                let topic = config["topicToRender"].as_str().unwrap_or_default();
                match channels.get(topic) {
                    None => problems.push(format!(
                        "panel {id}: topic {topic} is not one the live server advertises"
                    )),
                    Some(c) if c.schema != "foxglove.Log" => problems.push(format!(
                        "panel {id}: topic {topic} carries {}, not foxglove.Log",
                        c.schema
                    )),
                    Some(_) => {}
                }
            }
            _ => unreachable!(),
        }
    }
    // Every sensor plane of the rig (two channels at one station) has its orbit.
    let mut planes: BTreeMap<u64, Vec<&str>> = BTreeMap::new();
    for sensor in adv.manifest["sensors"]
        .as_array()
        .expect("manifest sensors")
    {
        let station = sensor["station"].as_u64().expect("a station");
        planes
            .entry(station)
            .or_default()
            .push(sensor["name"].as_str().expect("a name"));
    }
    for (station, names) in planes {
        if names.len() >= 2 && !orbits.contains(&station) {
            problems.push(format!(
                "no orbit plot of the sensor plane at station {station} ({names:?})"
            ));
        }
    }
    problems
}

/// A message path that resolved: its topic, the last sensor channel it indexes, whether it
/// slices an array (`[:]`).
struct Resolved {
    topic: String,
    sensor: Option<usize>,
    sliced: bool,
}

/// Resolves one message path (`/topic.field[i].field`, `/topic.items[:].field`).
fn resolve(
    panel: &str,
    path: &str,
    label: Option<&str>,
    channels: &BTreeMap<String, Channel>,
    messages: &BTreeMap<String, BTreeMap<String, Field>>,
    problems: &mut Vec<String>,
) -> Option<Resolved> {
    let mut fail = |why: String| {
        problems.push(format!("panel {panel}: {path}: {why}"));
        None
    };
    // The topic is the longest advertised name the path starts with, followed by '.' or end.
    let Some(topic) = channels
        .keys()
        .filter(|t| path == t.as_str() || path.starts_with(&format!("{t}.")))
        .max_by_key(|t| t.len())
    else {
        return fail(format!(
            "no topic the live server advertises ({:?})",
            channels.keys().collect::<Vec<_>>()
        ));
    };
    let channel = &channels[topic];
    let mut message = Some(channel.schema.clone());
    let mut sensor = None;
    let mut sliced = false;
    let mut leaf: Option<(&str, Field, bool)> = None;
    for seg in path[topic.len()..].split('.').skip(1) {
        enum Sub {
            None,
            Index(usize),
            Slice,
        }
        let (name, sub) = match seg.split_once('[') {
            None => (seg, Sub::None),
            Some((name, "]")) => return fail(format!("`{name}[]`: not a message path index")),
            Some((name, ":]")) => (name, Sub::Slice),
            Some((name, idx)) => {
                let Some(i) = idx.strip_suffix(']').and_then(|i| i.parse::<usize>().ok()) else {
                    return fail(format!("`{seg}`: only [N] and [:] are checked"));
                };
                (name, Sub::Index(i))
            }
        };
        if let Some((prev, f, open)) = &leaf {
            if *open {
                return fail(format!(
                    "`{prev}` is an array: index ([N]) or slice ([:]) it before `.{name}`"
                ));
            }
            if f.message.is_none() {
                return fail(format!("`{prev}` is not a message, so it has no `{name}`"));
            }
        }
        let Some(schema) = message.clone() else {
            return fail(format!("no schema before `{name}`"));
        };
        let Some(fields) = messages.get(&schema) else {
            return fail(format!("no schema {schema}"));
        };
        let Some(field) = fields.get(name) else {
            return fail(format!(
                "{schema} has no field `{name}` (its fields: {:?})",
                fields.keys().collect::<Vec<_>>()
            ));
        };
        let open = match (field.repeated, sub) {
            (false, Sub::None) => false,
            (false, _) => return fail(format!("`{name}` is not an array")),
            (true, Sub::None) => true,
            (true, Sub::Slice) => {
                if sliced {
                    return fail("more than one slice ([:])".to_owned());
                }
                sliced = true;
                false
            }
            (true, Sub::Index(i)) => {
                // Only a field whose entries the channel names has a known length.
                let Some(names) = channel.names.get(name) else {
                    return fail(format!(
                        "`{name}[{i}]`: the channel's metadata gives no entry count for {name}"
                    ));
                };
                if i >= names.len() {
                    return fail(format!(
                        "`{name}[{i}]`: the run has {} entries ({names:?})",
                        names.len()
                    ));
                }
                if let Some(label) = label {
                    let words: Vec<&str> = label
                        .split(|c: char| !(c.is_alphanumeric() || c == '_'))
                        .collect();
                    if words.iter().any(|w| names.iter().any(|n| n == w))
                        && !words.contains(&names[i].as_str())
                    {
                        return fail(format!(
                            "label {label:?} names a channel, but entry {i} of {name} is {}",
                            names[i]
                        ));
                    }
                }
                if name.starts_with("sensor") {
                    sensor = Some(i);
                }
                false
            }
        };
        message = field.message.clone();
        leaf = Some((name, field.clone(), open));
    }
    // A plotted path ends in one number (a raw view or a table may show a whole message).
    if panel.starts_with("Plot!") {
        match &leaf {
            Some((_, f, false)) if f.numeric => {}
            _ => return fail("a plotted path must end in one number".to_owned()),
        }
    }
    Some(Resolved {
        topic: topic.clone(),
        sensor,
        sliced,
    })
}

/// An orbit's two sensor channels are the two directions of one sensor plane (same station,
/// 90° apart), from the same message.
fn orbit_plane(
    panel: &str,
    adv: &Advertised,
    x: &Resolved,
    y: &Resolved,
    problems: &mut Vec<String>,
) -> Option<u64> {
    let (Some(xi), Some(yi)) = (x.sensor, y.sensor) else {
        problems.push(format!(
            "panel {panel}: an orbit of something other than two sensor channels"
        ));
        return None;
    };
    if x.topic != y.topic {
        problems.push(format!(
            "panel {panel}: x from {} and y from {}",
            x.topic, y.topic
        ));
        return None;
    }
    let sensors = adv.manifest["sensors"]
        .as_array()
        .expect("manifest sensors");
    let (xs, ys) = (&sensors[xi], &sensors[yi]);
    let quarter = (ys["angle_rad"].as_f64().unwrap()
        - xs["angle_rad"].as_f64().unwrap()
        - std::f64::consts::FRAC_PI_2)
        .abs()
        < 1e-9;
    if xs["station"] != ys["station"] || !quarter {
        problems.push(format!(
            "panel {panel}: x is {} and y is {}: not the two directions of one sensor plane",
            xs["name"], ys["name"]
        ));
        return None;
    }
    xs["station"].as_u64()
}

#[test]
fn the_shipped_layout_names_only_what_the_live_server_publishes() {
    let adv = advertised();
    // What the layout is written against: the four channels, on the built-in rig.
    let topics: Vec<&str> = adv.channels.keys().map(String::as_str).collect();
    assert_eq!(
        topics,
        [
            rotorhil_live::TOPIC_COMMAND,
            rotorhil_live::TOPIC_EVENTS,
            rotorhil_live::TOPIC_SENSORS,
            rotorhil_live::TOPIC_STATUS
        ]
    );
    let layout = shipped_layout();
    let problems = check(&layout, adv);
    assert!(
        problems.is_empty(),
        "config/foxglove-layout.json:\n  {}",
        problems.join("\n  ")
    );
}

/// Each broken copy of the shipped layout is refused, with a message naming its fault.
#[test]
fn a_rotten_layout_is_refused_naming_the_fault() {
    let adv = advertised();
    let good = shipped_layout();
    let text = serde_json::to_string(&good).unwrap();
    let scope = "/studio_script/rotorhil_scope.samples[:]";
    let cases: &[(String, String, &str)] = &[
        // (what to replace, by what, what the problem must say)
        (
            format!("{scope}.command_a[1]"),
            format!("{scope}.command_a[2]"),
            "`command_a[2]`: the run has 2 entries",
        ),
        (
            format!("{scope}.sensor_um[3]"),
            format!("{scope}.sensor_um[4]"),
            "`sensor_um[4]`: the run has 4 entries",
        ),
        (
            format!("{scope}.coil_current_a[0]"),
            format!("{scope}.coil_currents[0]"),
            "has no field `coil_currents`",
        ),
        (
            format!("{scope}.sensor_um[0]\""),
            format!("{scope}.sensor_um\""),
            "a plotted path must end in one number",
        ),
        (
            format!("{scope}.t_ms"),
            "/studio_script/rotorhil_scope.samples.t_ms".to_owned(),
            "`samples` is an array: index ([N]) or slice ([:]) it before `.t_ms`",
        ),
        (
            format!("{scope}.t_ms"),
            "/rotorhil/status.step".to_owned(),
            "an xAxisVal \"currentCustom\" plot needs a slice ([:])",
        ),
        (
            "/rotorhil/status.step_compute_ns.p99".to_owned(),
            "/rotorhil/status.step_compute_ns.p95".to_owned(),
            "rotorhil.Percentiles has no field `p95`",
        ),
        (
            "/rotorhil/status.wake_lateness_ns.p99".to_owned(),
            "/rotorhil/state.wake_lateness_ns.p99".to_owned(),
            "no topic the live server advertises",
        ),
        (
            "/rotorhil/status.wake_lateness_ns.p99".to_owned(),
            "/rotorhil/status.wake_lateness_ns".to_owned(),
            "a plotted path must end in one number",
        ),
        (
            "event.message.sensor_m".to_owned(),
            "event.message.sensor_mm".to_owned(),
            "reads event.message.sensor_mm, which no input",
        ),
        (
            "const STEP_S = 50e-6;".to_owned(),
            "const STEP_S = 100e-6;".to_owned(),
            "STEP_S = 0.0001 s, but the run's step is 50000 ns",
        ),
        (
            // (in the script's source, inside the JSON string)
            "/rotorhil/command\\\"]".to_owned(),
            "/rotorhil/commands\\\"]".to_owned(),
            "input /rotorhil/commands is not a topic the live server advertises",
        ),
        (
            "\"topicToRender\":\"/rotorhil/events\"".to_owned(),
            "\"topicToRender\":\"/rotorhil/status\"".to_owned(),
            "carries rotorhil.LiveStatus, not foxglove.Log",
        ),
        (
            "\"label\":\"amb_y coil\"".to_owned(),
            "\"label\":\"amb_x coil\"".to_owned(),
            "entry 1 of coil_current_a is amb_y",
        ),
        (
            "\"first\":\"Plot!step-compute\"".to_owned(),
            "\"first\":\"Plot!step-compute2\"".to_owned(),
            "panel Plot!step-compute2 is in the layout but has no configuration",
        ),
    ];
    for (from, to, expect) in cases {
        assert!(text.contains(from), "the shipped layout has no {from}");
        let broken: Value = serde_json::from_str(&text.replacen(from.as_str(), to, 1)).unwrap();
        let problems = check(&broken, adv);
        assert!(
            problems.iter().any(|p| p.contains(expect)),
            "{from} -> {to}: expected a problem saying {expect:?}, got {problems:#?}"
        );
    }

    // An orbit of two channels of different planes (amb_x against disk_y).
    let mut broken = good.clone();
    broken["configById"]["Plot!orbit-amb"]["paths"][0]["value"] =
        format!("{scope}.sensor_um[3]").into();
    broken["configById"]["Plot!orbit-amb"]["paths"][0]["label"] = "".into();
    let problems = check(&broken, adv);
    assert!(
        problems
            .iter()
            .any(|p| p.contains("not the two directions of one sensor plane"))
            && problems
                .iter()
                .any(|p| p.contains("no orbit plot of the sensor plane at station 26")),
        "{problems:#?}"
    );

    // A panel type the checker cannot look into is a problem, not a pass.
    let mut broken = good.clone();
    let config = broken["configById"]["Plot!step-compute"].clone();
    broken["configById"]
        .as_object_mut()
        .unwrap()
        .insert("Gauge!step-compute".into(), config);
    let problems = check(&broken, adv);
    assert!(
        problems
            .iter()
            .any(|p| p.contains("type Gauge is not one this test knows how to check")),
        "{problems:#?}"
    );
}
