//! The shipped Foxglove layout (`config/foxglove-layout.json`) cannot silently rot: every topic
//! it names is one the live server advertises, every field of every message path is a field of
//! the schema that channel advertises (the descriptor set the server sends), every array index
//! is within the run's channel count (the channel's metadata names the entries), every label
//! that names a channel names the one at its index, each orbit pairs the two directions of one
//! sensor plane, and the user script the layout carries reads fields that exist and writes
//! the fields the panels read.
//!
//! What the server advertises is read from a real `rotorhild --live` on the built-in rig (a raw
//! WebSocket client, subprotocol `foxglove.sdk.v1`), not restated here. The checker is also fed
//! broken copies of the layout, each of which it must refuse, naming the fault.

mod support;

use std::collections::BTreeMap;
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
    /// Each output field, and the input field it maps entry by entry (`Array.from(event.message.F, ...)`).
    fields: BTreeMap<String, Option<String>>,
    /// The input fields the source reads (`event.message.F`).
    reads: Vec<String>,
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

fn parse_script(name: &str, src: &str, problems: &mut Vec<String>) -> Option<Script> {
    let inputs = between(src, "export const inputs", '[', ']').map(quoted);
    let output = between(src, "export const output", '"', '"').map(str::to_owned);
    let body = between(src, "type Output", '{', '}');
    let (Some(inputs), Some(output), Some(body)) = (inputs, output, body) else {
        problems.push(format!(
            "user script {name}: no `export const inputs = [...]`, `export const output = \"...\"` \
             and `type Output = {{ ... }}` to check"
        ));
        return None;
    };
    let mut fields = BTreeMap::new();
    for decl in body.split(';').map(str::trim).filter(|d| !d.is_empty()) {
        let field = decl.split(':').next().unwrap_or_default().trim().to_owned();
        let from = format!("{field}: Array.from(event.message.");
        let source = src.find(&from).map(|at| {
            src[at + from.len()..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect()
        });
        fields.insert(field, source);
    }
    let reads = src
        .match_indices("event.message.")
        .map(|(at, k)| {
            src[at + k.len()..]
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect()
        })
        .collect();
    Some(Script {
        name: name.to_owned(),
        inputs,
        output,
        fields,
        reads,
    })
}

/// Every problem of `layout` against what the server advertises; empty when it is sound.
fn check(layout: &Value, adv: &Advertised) -> Vec<String> {
    let mut problems = Vec::new();
    let mut channels = adv.channels.clone();
    // Script fields: message "script:<output>" with the field's entry names from its source.
    let mut messages = adv.messages.clone();

    // The user scripts: their inputs are advertised topics, what they read exists there, and
    // their outputs become channels the panels may name.
    for (id, node) in layout["userNodes"].as_object().into_iter().flatten() {
        let src = node["sourceCode"].as_str().unwrap_or_default();
        let Some(script) = parse_script(id, src, &mut problems) else {
            continue;
        };
        if !script.output.starts_with("/studio_script/") {
            problems.push(format!(
                "user script {}: output {} is not under /studio_script/",
                script.name, script.output
            ));
        }
        let [input] = script.inputs.as_slice() else {
            problems.push(format!(
                "user script {}: expected one input topic, got {:?}",
                script.name, script.inputs
            ));
            continue;
        };
        let Some(in_channel) = adv.channels.get(input) else {
            problems.push(format!(
                "user script {}: input {input} is not a topic the live server advertises ({:?})",
                script.name,
                adv.channels.keys().collect::<Vec<_>>()
            ));
            continue;
        };
        let in_fields = &adv.messages[&in_channel.schema];
        for read in &script.reads {
            if !in_fields.contains_key(read) {
                problems.push(format!(
                    "user script {}: reads event.message.{read}, which {} ({input}) has not",
                    script.name, in_channel.schema
                ));
            }
        }
        let schema = format!("script:{}", script.output);
        let mut out = Channel {
            schema: schema.clone(),
            names: BTreeMap::new(),
        };
        let mut fields = BTreeMap::new();
        for (field, source) in &script.fields {
            let repeated = source.is_some();
            if let Some(names) = source.as_ref().and_then(|s| in_channel.names.get(s)) {
                out.names.insert(field.clone(), names.clone());
            }
            let f = Field {
                repeated,
                message: None,
                numeric: true,
            };
            fields.insert(field.clone(), f);
        }
        messages.insert(schema, fields);
        channels.insert(script.output.clone(), out);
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
                let mut y = Vec::new();
                for p in config["paths"].as_array().into_iter().flatten() {
                    let value = p["value"].as_str().unwrap_or_default();
                    y.push(path_check(id, value, p["label"].as_str(), &mut problems));
                }
                if config["xAxisVal"] == "custom" || config["xAxisVal"] == "currentCustom" {
                    let x = config["xAxisPath"]["value"].as_str().unwrap_or_default();
                    let x = path_check(id, x, None, &mut problems);
                    // An orbit: x and y are the two directions of one sensor plane.
                    for y in y.iter().flatten() {
                        if let (Some((xt, xi)), (yt, yi)) = (&x, y) {
                            orbit_plane(
                                id,
                                adv,
                                (xt.as_str(), *xi),
                                (yt.as_str(), *yi),
                                &mut problems,
                            );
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
    problems
}

/// Resolves one message path (`/topic.field[i].field`); on success the (topic, index) of its
/// last indexed array of sensor channels, if any, for the orbit check.
fn resolve(
    panel: &str,
    path: &str,
    label: Option<&str>,
    channels: &BTreeMap<String, Channel>,
    messages: &BTreeMap<String, BTreeMap<String, Field>>,
    problems: &mut Vec<String>,
) -> Option<(String, Option<usize>)> {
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
    let mut message = channel.schema.clone();
    let rest = &path[topic.len()..];
    let mut last_index = None;
    let mut leaf_numeric = false;
    let mut leaf_repeated_unindexed = false;
    let mut is_message = true;
    for seg in rest.split('.').skip(1) {
        let (name, index) = match seg.split_once('[') {
            None => (seg, None),
            Some((name, idx)) => {
                let Some(idx) = idx.strip_suffix(']').and_then(|i| i.parse::<usize>().ok()) else {
                    return fail(format!("`{seg}`: only a plain [N] index is checked"));
                };
                (name, Some(idx))
            }
        };
        if !is_message {
            return fail(format!("`{name}`: the field before it is not a message"));
        }
        let Some(fields) = messages.get(&message) else {
            return fail(format!("no schema {message}"));
        };
        let Some(field) = fields.get(name) else {
            return fail(format!(
                "{message} has no field `{name}` (its fields: {:?})",
                fields.keys().collect::<Vec<_>>()
            ));
        };
        match (field.repeated, index) {
            (false, Some(_)) => return fail(format!("`{name}` is not an array")),
            (true, None) => leaf_repeated_unindexed = true,
            (true, Some(i)) => {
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
                    last_index = Some(i);
                }
                leaf_repeated_unindexed = false;
            }
            (false, None) => {}
        }
        leaf_numeric = field.numeric;
        is_message = field.message.is_some();
        if let Some(m) = &field.message {
            message = m.clone();
        }
    }
    // A Plot path must end in a number (a Table or a raw view may show a whole message).
    if panel.starts_with("Plot!") && (!leaf_numeric || leaf_repeated_unindexed) {
        return fail("a plotted path must end in one number".to_owned());
    }
    Some((topic.clone(), last_index))
}

/// An XY plot's two sensor channels are the two directions of one sensor plane (same station,
/// 90° apart), so the plot is an orbit.
fn orbit_plane(
    panel: &str,
    adv: &Advertised,
    (xt, xi): (&str, Option<usize>),
    (yt, yi): (&str, Option<usize>),
    problems: &mut Vec<String>,
) {
    let (Some(xi), Some(yi)) = (xi, yi) else {
        problems.push(format!(
            "panel {panel}: an XY plot of something other than two sensor channels"
        ));
        return;
    };
    if xt != yt {
        problems.push(format!("panel {panel}: x from {xt} and y from {yt}"));
        return;
    }
    let sensors = adv.manifest["sensors"]
        .as_array()
        .expect("manifest sensors");
    let (x, y) = (&sensors[xi], &sensors[yi]);
    let quarter = (y["angle_rad"].as_f64().unwrap()
        - x["angle_rad"].as_f64().unwrap()
        - std::f64::consts::FRAC_PI_2)
        .abs()
        < 1e-9;
    if x["station"] != y["station"] || !quarter {
        problems.push(format!(
            "panel {panel}: x is {} and y is {}: not the two directions of one sensor plane",
            x["name"], y["name"]
        ));
    }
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
    let problems = check(&shipped_layout(), adv);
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
    let cases: &[(&str, &str, &str)] = &[
        // (what to replace, by what, what the problem must say)
        (
            "/rotorhil/command.current_a[1]",
            "/rotorhil/command.current_amps[1]",
            "rotorhil.Command has no field `current_amps`",
        ),
        (
            "/rotorhil/command.current_a[1]",
            "/rotorhil/command.current_a[2]",
            "`current_a[2]`: the run has 2 entries",
        ),
        (
            "/studio_script/rotorhil_um.sensor_um[3]",
            "/studio_script/rotorhil_um.sensor_um[4]",
            "`sensor_um[4]`: the run has 4 entries",
        ),
        (
            "/rotorhil/status.step_compute_ns.p99",
            "/rotorhil/status.step_compute_ns.p95",
            "rotorhil.Percentiles has no field `p95`",
        ),
        (
            "/rotorhil/status.wake_lateness_ns.p99",
            "/rotorhil/state.wake_lateness_ns.p99",
            "no topic the live server advertises",
        ),
        (
            "/rotorhil/sensors.coil_current_a[0]",
            "/rotorhil/sensors.coil_current_a",
            "a plotted path must end in one number",
        ),
        (
            "event.message.sensor_m",
            "event.message.sensor_mm",
            "reads event.message.sensor_mm, which rotorhil.SensorFrame",
        ),
        (
            "\"topicToRender\":\"/rotorhil/events\"",
            "\"topicToRender\":\"/rotorhil/status\"",
            "carries rotorhil.LiveStatus, not foxglove.Log",
        ),
        (
            "\"label\":\"amb_y coil\"",
            "\"label\":\"amb_x coil\"",
            "entry 1 of coil_current_a is amb_y",
        ),
        (
            "\"first\":\"Plot!latency\"",
            "\"first\":\"Plot!lantecy\"",
            "panel Plot!lantecy is in the layout but has no configuration",
        ),
    ];
    for (from, to, expect) in cases {
        assert!(text.contains(from), "the shipped layout has no {from}");
        let broken: Value = serde_json::from_str(&text.replacen(from, to, 1)).unwrap();
        let problems = check(&broken, adv);
        assert!(
            problems.iter().any(|p| p.contains(expect)),
            "{from} -> {to}: expected a problem saying {expect:?}, got {problems:#?}"
        );
    }

    // An orbit of two channels of different planes (amb_x against disk_y).
    let mut broken = good.clone();
    broken["configById"]["Plot!orbit-amb"]["paths"][0]["value"] =
        "/studio_script/rotorhil_um.sensor_um[3]".into();
    broken["configById"]["Plot!orbit-amb"]["paths"][0]["label"] = "".into();
    let problems = check(&broken, adv);
    assert!(
        problems
            .iter()
            .any(|p| p.contains("not the two directions of one sensor plane")),
        "{problems:#?}"
    );

    // A panel type the checker cannot look into is a problem, not a pass.
    let mut broken = good.clone();
    let config = broken["configById"]["Plot!latency"].clone();
    broken["configById"]
        .as_object_mut()
        .unwrap()
        .insert("Gauge!latency".into(), config);
    let problems = check(&broken, adv);
    assert!(
        problems
            .iter()
            .any(|p| p.contains("type Gauge is not one this test knows how to check")),
        "{problems:#?}"
    );
}
