//! `--live`: the Foxglove WebSocket view of a running daemon, checked with a client written by
//! someone else (the Foxglove maintainers' `@foxglove/ws-protocol`, driven by `live/client.cjs`,
//! decoding with protobufjs from the schema the server advertises): what it decodes equals the
//! recording of the same lockstep run bit for bit. And a viewer that subscribes and never reads
//! cannot hold the loop up or grow the daemon's memory.
//!
//! The node client needs `node` and `npm ci` in `tests/live` (.ci/run does both); without them
//! the tests skip, except under `CI`, where they fail.

mod support;

use std::collections::BTreeMap;
use std::io::{Read, Write};
use std::net::{TcpListener, TcpStream};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use support::{scratch, spawn_in, summary, wait_bounded};

/// The node client's directory, if node and its packages are there (`npm ci` done).
fn node_client() -> Option<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/live");
    let node = Command::new("node").arg("--version").output();
    let missing = if node.map(|o| !o.status.success()).unwrap_or(true) {
        Some("node is not installed".to_owned())
    } else if !dir.join("node_modules/@foxglove/ws-protocol").is_dir() {
        Some(format!("run `npm ci` in {}", dir.display()))
    } else {
        None
    };
    match missing {
        None => Some(dir),
        Some(why) if std::env::var_os("CI").is_some() => {
            panic!("the live view's client cannot run under CI: {why}")
        }
        Some(why) => {
            eprintln!("skipping: {why}");
            None
        }
    }
}

/// A port nothing listens on right now.
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port()
}

fn hex_bits(v: f64) -> String {
    format!("{:016x}", v.to_bits())
}

fn strings(v: &serde_json::Value) -> Vec<String> {
    v.as_array()
        .unwrap_or_else(|| panic!("not an array: {v}"))
        .iter()
        .map(|x| x.as_str().expect("a hex string").to_owned())
        .collect()
}

/// The decoded sensor messages of a lockstep run equal its recording, step by step, bit for
/// bit; the channels carry the rotorhil schemas and the manifest is in the server's info.
#[test]
fn a_foxglove_client_decodes_the_recorded_sensor_values() {
    let Some(client_dir) = node_client() else {
        return;
    };
    let dir = scratch("live-view");
    let port = free_port();
    let addr = format!("127.0.0.1:{port}");
    let rec = dir.join("run.mcap");
    let sum = dir.join("summary.json");
    let mut daemon = spawn_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "20000",
            "--live",
            &addr,
            "--live-wait-s",
            "30",
            "--record",
            rec.to_str().unwrap(),
            "--summary-json",
            sum.to_str().unwrap(),
        ],
    );
    // The server is up once it accepts a connection (the daemon holds step 0 for a viewer).
    let deadline = Instant::now() + Duration::from_secs(60);
    while TcpStream::connect(&addr).is_err() {
        assert!(Instant::now() < deadline, "the live view never listened");
        if let Some(s) = daemon.try_wait().unwrap() {
            let mut err = String::new();
            daemon
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut err)
                .unwrap();
            panic!("rotorhild ended ({s}) before serving: {err}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let client = Command::new("node")
        .current_dir(&client_dir)
        .args([
            "client.cjs",
            &format!("ws://{addr}"),
            "/rotorhil/sensors,/rotorhil/status",
            "60",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("node starts");
    // Read as it writes: a full pipe would stall the client (and so the test's view of it).
    let client = std::thread::spawn(move || client.wait_with_output().expect("node ends"));
    let status = wait_bounded(&mut daemon, Duration::from_secs(120), "live view run");
    let mut err = String::new();
    daemon
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(status.success(), "rotorhild: {status}: {err}");
    assert!(err.contains("a viewer subscribed"), "{err}");
    let out = client.join().expect("the client's reader");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "node client: {}: {text}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();

    // What the viewer is told: the manifest, and every channel with its schema.
    let info = lines
        .iter()
        .find(|l| l.get("server_info").is_some())
        .expect("server info");
    let manifest: serde_json::Value = serde_json::from_str(
        info["metadata"]["rotorhil.manifest"]
            .as_str()
            .expect("manifest"),
    )
    .expect("manifest JSON");
    assert!(
        manifest["sensors"]
            .as_array()
            .is_some_and(|s| !s.is_empty()),
        "{manifest}"
    );
    let channels: BTreeMap<&str, (&str, &str)> = lines
        .iter()
        .filter_map(|l| {
            Some((
                l.get("channel")?.as_str()?,
                (l["schema_name"].as_str()?, l["encoding"].as_str()?),
            ))
        })
        .collect();
    assert_eq!(
        channels["/rotorhil/sensors"],
        ("rotorhil.SensorFrame", "protobuf")
    );
    assert_eq!(
        channels["/rotorhil/command"],
        ("rotorhil.Command", "protobuf")
    );
    assert_eq!(
        channels["/rotorhil/status"],
        ("rotorhil.LiveStatus", "protobuf")
    );
    assert_eq!(channels["/rotorhil/events"], ("foxglove.Log", "protobuf"));

    let recording = rotorhil_record::read(&rec, false).expect("the recording reads");
    let by_step: BTreeMap<u64, _> = recording.sensors.iter().map(|f| (f.step, f)).collect();
    let frames: Vec<&serde_json::Value> =
        lines.iter().filter(|l| l.get("step").is_some()).collect();
    // The status channel: every 100th decimated step (10 Hz of simulated time) and one at the
    // last step the view got, counters of a clean lockstep run.
    let status: Vec<&serde_json::Value> = lines
        .iter()
        .filter(|l| l["topic"] == "/rotorhil/status")
        .map(|l| &l["message"])
        .collect();
    assert!(!status.is_empty(), "no status message");
    let steps: Vec<u64> = status
        .iter()
        .map(|st| st["step"].as_str().unwrap().parse().unwrap())
        .collect();
    let want: Vec<u64> = (0..steps.len() as u64)
        .map(|i| (2000 * i).min(19_980))
        .collect();
    assert_eq!(steps, want);
    for st in &status {
        assert_eq!(st["late_commands"], "0", "{st}");
        assert_eq!(st["missed_deadlines"], "0", "{st}");
    }
    let s = summary(&sum);
    let live = &s["live"];
    assert_eq!(live["every_steps"], 20, "{live}");
    assert_eq!(live["steps_offered"], 1000, "{live}");
    let sent = live["steps_sent"].as_u64().unwrap();
    let dropped = live["steps_dropped"].as_u64().unwrap();
    assert_eq!(sent + dropped, 1000, "{live}");
    // The client subscribed before step 0, so it sees the run from its first step, in order.
    // The run (50 ms of lockstep) may end before a slow client has read everything, and what
    // is still in its outbox goes with the connection: a prefix arrives, most of it.
    eprintln!(
        "the client decoded {} of {sent} sensor messages",
        frames.len()
    );
    assert!(frames.len() as u64 <= sent, "{live}");
    assert!(
        frames.len() >= 500,
        "only {} of {sent} arrived",
        frames.len()
    );
    for (i, m) in frames.into_iter().enumerate() {
        let k: u64 = m["step"].as_str().unwrap().parse().unwrap();
        assert_eq!(k, 20 * i as u64, "message {i} is step {k}");
        let f = by_step[&k];
        let n = usize::from(f.sensor_count);
        let a = usize::from(f.axis_count);
        let want_m: Vec<String> = f.sensor_m[..n].iter().map(|v| hex_bits(*v)).collect();
        let want_i: Vec<String> = f.coil_current_a[..a].iter().map(|v| hex_bits(*v)).collect();
        assert_eq!(strings(&m["sensor_m"]), want_m, "sensor_m at step {k}");
        assert_eq!(
            strings(&m["coil_current_a"]),
            want_i,
            "coil_current_a at step {k}"
        );
        let codes: Vec<i64> = m["sensor_code"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c.as_i64().unwrap())
            .collect();
        let want_codes: Vec<i64> = f.sensor_code[..n].iter().map(|c| i64::from(*c)).collect();
        assert_eq!(codes, want_codes, "sensor_code at step {k}");
        assert_eq!(
            m["speed_rad_per_s"],
            hex_bits(f.speed_rad_per_s),
            "step {k}"
        );
        assert_eq!(
            m["rotor_angle_rad"],
            hex_bits(f.rotor_angle_rad),
            "step {k}"
        );
        assert_eq!(m["status"], u64::from(f.status), "step {k}");
        assert_eq!(m["manifest_id"], u64::from(f.manifest_id), "step {k}");
        assert_eq!(m["timestamp_ns"], f.sim_time_ns.to_string(), "step {k}");
    }
}

/// A viewer that subscribes to every channel at the full step rate and then never reads:
/// the run finishes in about the time it takes without it, memory stays bounded, and the
/// summary accounts for every decimated step.
#[test]
fn a_stalled_viewer_cannot_slow_the_loop_or_grow_memory() {
    let dir = scratch("live-stall");
    let run = |live: Option<&str>| -> (serde_json::Value, Duration) {
        let sum = dir.join("s.json");
        let mut args = vec![
            "--mode",
            "lockstep",
            "--steps",
            "200000",
            "--summary-json",
            sum.to_str().unwrap(),
        ];
        if let Some(addr) = live {
            args.extend([
                "--live",
                addr,
                "--live-rate-hz",
                "20000",
                "--live-wait-s",
                "30",
            ]);
        }
        let start = Instant::now();
        let mut d = spawn_in(&dir, &args);
        // Held open, never read, until the run is over.
        let _viewer = live.map(|addr| stall(addr, &mut d));
        let status = wait_bounded(&mut d, Duration::from_secs(300), "stalled viewer run");
        let elapsed = start.elapsed();
        let mut err = String::new();
        d.stderr.take().unwrap().read_to_string(&mut err).unwrap();
        assert!(status.success(), "{status}: {err}");
        (summary(&sum), elapsed)
    };
    let (plain, plain_wall) = run(None);
    let addr = format!("127.0.0.1:{}", free_port());
    let (stalled, stalled_wall) = run(Some(&addr));
    let live = &stalled["live"];
    eprintln!("without viewer {plain_wall:?}, with a stalled one {stalled_wall:?}: {live}");
    assert_eq!(stalled["steps"], 200_000);
    assert_eq!(live["max_clients"], 1, "{live}");
    assert_eq!(live["steps_offered"], 200_000, "{live}");
    assert_eq!(
        live["steps_sent"].as_u64().unwrap() + live["steps_dropped"].as_u64().unwrap(),
        200_000,
        "{live}"
    );
    // 200 000 steps × 2 messages: unbounded buffering would hold ~100 MB; the client's outbox
    // holds 1024 messages and the queue 2048 steps.
    let grew = stalled["peak_rss_bytes"].as_u64().unwrap() as f64
        - plain["peak_rss_bytes"].as_u64().unwrap() as f64;
    eprintln!(
        "peak RSS {:.1} MB without, {:.1} MB with the stalled viewer; loop wall {} s / {} s",
        plain["peak_rss_bytes"].as_f64().unwrap() / 1e6,
        stalled["peak_rss_bytes"].as_f64().unwrap() / 1e6,
        plain["wall_time_s"],
        stalled["wall_time_s"]
    );
    assert!(grew < 40e6, "peak memory grew by {:.1} MB", grew / 1e6);
    // Not held up: the loop's own time, not the viewer's. (Lockstep runs as fast as it can, so
    // this compares two runs of the same work; the live thread takes a second core.)
    let ratio = stalled["wall_time_s"].as_f64().unwrap() / plain["wall_time_s"].as_f64().unwrap();
    assert!(
        ratio < 3.0,
        "the stalled viewer slowed the loop {ratio:.2}×"
    );
}

/// SIGTERM ends a real-time run with a viewer connected (one that never reads, the hardest to
/// close) like any other: promptly, exit 0, the summary written with the live view's counts.
#[test]
fn sigterm_ends_a_live_run_cleanly() {
    use nix::sys::signal::{kill, Signal};
    let dir = scratch("live-sigterm");
    let sum = dir.join("s.json");
    let addr = format!("127.0.0.1:{}", free_port());
    let mut d = spawn_in(
        &dir,
        &[
            "--live",
            &addr,
            "--live-wait-s",
            "30",
            "--summary-json",
            sum.to_str().unwrap(),
        ],
    );
    let _viewer = stall(&addr, &mut d);
    std::thread::sleep(Duration::from_secs(1));
    kill(nix::unistd::Pid::from_raw(d.id() as i32), Signal::SIGTERM).expect("signal sent");
    let signalled = Instant::now();
    let status = wait_bounded(&mut d, Duration::from_secs(30), "after SIGTERM");
    let took = signalled.elapsed();
    let mut err = String::new();
    d.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    assert_eq!(status.code(), Some(0), "{err}");
    assert!(
        took < Duration::from_secs(5),
        "the run took {took:?} to stop"
    );
    let s = summary(&sum);
    assert_eq!(s["stopped_by_signal"], "SIGTERM", "{s}");
    let live = &s["live"];
    assert_eq!(live["max_clients"], 1, "{live}");
    assert!(live["steps_offered"].as_u64().unwrap() > 0, "{live}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(
        TcpStream::connect(&addr).is_err(),
        "still listening after the run"
    );
}

/// Connects a raw WebSocket client, subscribes to every advertised channel, and never reads
/// again (the daemon is waiting for a subscriber before step 0).
fn stall(addr: &str, daemon: &mut std::process::Child) -> TcpStream {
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
    // Read the handshake answer, then frames up to the advertisement of the channels.
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let mut got = Vec::new();
    let fill = |got: &mut Vec<u8>, s: &mut TcpStream| {
        let mut buf = [0u8; 65536];
        let n = s.read(&mut buf).expect("the server answers");
        assert!(n > 0, "the server closed");
        got.extend_from_slice(&buf[..n]);
    };
    let body = loop {
        if let Some(i) = got.windows(4).position(|w| w == b"\r\n\r\n") {
            let head = String::from_utf8_lossy(&got[..i]).into_owned();
            assert!(head.starts_with("HTTP/1.1 101"), "{head}");
            break i + 4;
        }
        fill(&mut got, &mut s);
    };
    let mut at = body;
    let ids: Vec<u64> = loop {
        match ws_frame(&got[at..]) {
            Some((len, payload)) => {
                at += len;
                let v: serde_json::Value = serde_json::from_slice(payload).unwrap_or_default();
                if v["op"] == "advertise" {
                    break v["channels"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|c| c["id"].as_u64().unwrap())
                        .collect();
                }
            }
            None => fill(&mut got, &mut s),
        }
    };
    assert_eq!(ids.len(), 4, "{ids:?}");
    let subs: Vec<String> = ids
        .iter()
        .enumerate()
        .map(|(i, id)| format!("{{\"id\":{i},\"channelId\":{id}}}"))
        .collect();
    let msg = format!(
        "{{\"op\":\"subscribe\",\"subscriptions\":[{}]}}",
        subs.join(",")
    );
    s.write_all(&ws_text_frame(msg.as_bytes())).unwrap();
    s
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

/// A masked client text frame (RFC 6455).
fn ws_text_frame(payload: &[u8]) -> Vec<u8> {
    let mask = [0x12u8, 0x34, 0x56, 0x78];
    let mut f = vec![0x81];
    match payload.len() {
        n if n < 126 => f.push(0x80 | n as u8),
        n => {
            f.push(0x80 | 126);
            f.extend_from_slice(&(n as u16).to_be_bytes());
        }
    }
    f.extend_from_slice(&mask);
    f.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
    f
}

/// A bad address is a usage error naming it; a port already taken fails the run before it
/// starts, naming the address; neither panics.
#[test]
fn bad_or_taken_addresses_are_refused_by_name() {
    let dir = scratch("live-addr");
    let out = support::run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "10",
            "--live",
            "localhost:99999",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("localhost:99999") && err.contains("IP:PORT"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    let taken = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let out = support::run_in(
        &dir,
        &["--mode", "lockstep", "--steps", "10", "--live", &addr],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains(&format!("--live {addr}: cannot serve there")),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    let out = support::run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "10",
            "--live",
            "--live-rate-hz",
            "40000",
        ],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--live-rate-hz 40000"),
        "{err}"
    );
}

/// Waits until `addr` accepts a connection (the daemon is serving), or fails naming why.
fn wait_listening(addr: &str, daemon: &mut std::process::Child) {
    let deadline = Instant::now() + Duration::from_secs(60);
    while TcpStream::connect(addr).is_err() {
        assert!(Instant::now() < deadline, "the live view never listened");
        if let Some(s) = daemon.try_wait().unwrap() {
            let mut err = String::new();
            daemon
                .stderr
                .take()
                .unwrap()
                .read_to_string(&mut err)
                .unwrap();
            panic!("rotorhild ended ({s}) before serving: {err}");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// What a live-control run left: the daemon's stderr, the client's lines, the summary.
struct Controlled {
    err: String,
    lines: Vec<serde_json::Value>,
    summary: serde_json::Value,
}

impl Controlled {
    /// The answers to the service calls, in order: (request, reply or failure).
    fn answers(&self) -> Vec<(&str, &serde_json::Value)> {
        self.lines
            .iter()
            .filter_map(|l| {
                let answer = l.get("reply").or_else(|| l.get("failure"))?;
                Some((l["request"].as_str()?, answer))
            })
            .collect()
    }

    /// The `/rotorhil/events` log lines of the control API (name `rotorhild.control`), their
    /// level and message parsed.
    fn control_logs(&self) -> Vec<(&str, serde_json::Value)> {
        self.lines
            .iter()
            .filter(|l| {
                l["topic"] == "/rotorhil/events" && l["message"]["name"] == "rotorhild.control"
            })
            .map(|l| {
                (
                    l["message"]["level"].as_str().unwrap(),
                    serde_json::from_str(l["message"]["message"].as_str().unwrap()).unwrap(),
                )
            })
            .collect()
    }
}

/// Runs the daemon with `args` and `--live ADDR`, and `live/control.cjs` with `script`
/// against it; both must end well.
fn run_controlled(
    client_dir: &Path,
    name: &str,
    args: &[&str],
    script: serde_json::Value,
) -> Controlled {
    let dir = scratch(name);
    let addr = format!("127.0.0.1:{}", free_port());
    let sum = dir.join("summary.json");
    let mut all: Vec<&str> = args.to_vec();
    all.extend(["--live", &addr, "--live-wait-s", "30", "--summary-json"]);
    all.push(sum.to_str().unwrap());
    let mut daemon = spawn_in(&dir, &all);
    wait_listening(&addr, &mut daemon);
    let client = Command::new("node")
        .current_dir(client_dir)
        .args([
            "control.cjs",
            &format!("ws://{addr}"),
            "90",
            &script.to_string(),
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("node starts");
    let client = std::thread::spawn(move || client.wait_with_output().expect("node ends"));
    let status = wait_bounded(&mut daemon, Duration::from_secs(120), name);
    let mut err = String::new();
    daemon
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(status.success(), "rotorhild: {status}: {err}");
    let out = client.join().expect("the client's reader");
    let text = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "node client: {}: {text}{}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<serde_json::Value> = text
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{e}: {l}")))
        .collect();
    assert!(
        lines.iter().any(|l| l["steps_done"] == true),
        "the client did not finish its script: {text}"
    );
    Controlled {
        err,
        lines,
        summary: summary(&sum),
    }
}

/// `--live-control`: a viewer's set_speed through the service is applied at the step its
/// reply names (the recording's speed changes there, the summary lists the event, the events
/// channel and the daemon's log name the viewer); bad values, an unknown command and a bad
/// parameter are refused with the value named, and nothing of them reaches the run. The
/// parameters read the plant's state and set it through the same checks.
#[test]
fn a_viewer_sets_the_speed_through_the_control_service_and_bad_values_are_refused_by_name() {
    let Some(client_dir) = node_client() else {
        return;
    };
    let rec = scratch("live-control-rec").join("run.mcap");
    let script = serde_json::json!({
        "steps": [
            {"wait_services": 20000},
            {"subscribe": ["/rotorhil/sensors"]},
            {"wait_ms": 300},
            {"get": []},
            {"call": {"cmd": "set_speed", "speed_rpm": 3000}},
            {"call": {"cmd": "set_speed", "speed_rpm": 1e308}},
            {"call": {"cmd": "warp"}},
            {"call": {"cmd": "inject", "axis": "x", "amplitude_a": 9, "frequency_hz": 100}},
            {"call": "{\"cmd\":\"inject\",\"axis\":\"x\",\"amplitude_a\":Infinity,\"frequency_hz\":100}"},
            {"call": {"cmd": "stats"}},
            {"wait_ms": 500},
            {"get": ["speed_rpm"]},
            {"set": [{"name": "speed_rpm", "value": 1e308}]},
            {"set": [{"name": "amb_enabled", "value": "yes"}]},
            {"set": [{"name": "warp", "value": 1}]},
            {"set": [{"name": "speed_rpm", "value": 2500.0}]},
        ],
        "until_close": true,
    });
    let run = run_controlled(
        &client_dir,
        "live-control",
        &[
            "--duration",
            "4s",
            "--live-control",
            "--record",
            rec.to_str().unwrap(),
        ],
        script,
    );
    let lines = &run.lines;
    let info = lines
        .iter()
        .find(|l| l.get("server_info").is_some())
        .unwrap();
    let caps: Vec<&str> = info["capabilities"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_str().unwrap())
        .collect();
    assert!(
        caps.contains(&"services") && caps.contains(&"parameters"),
        "{caps:?}"
    );
    let services = lines.iter().find(|l| l.get("services").is_some()).unwrap();
    let svc = &services["services"][0];
    assert_eq!(svc["name"], "/rotorhil/control", "{services}");
    assert_eq!(svc["request"]["encoding"], "json", "{services}");
    assert_eq!(svc["request"]["schemaEncoding"], "jsonschema", "{services}");

    let answers = run.answers();
    assert_eq!(answers.len(), 6, "{answers:?}");
    let (_, applied) = answers[0];
    assert_eq!(applied["ok"], true, "{applied}");
    let at = applied["applied_at_step"].as_u64().expect("the step");
    for ((request, reply), named) in answers[1..5].iter().zip([
        "speed_rpm = 1e308: expected 0 to 15000 rpm",
        "bad request: unknown variant `warp`",
        "amplitude_a = 9: expected 0 to 2.5 A",
        "bad request: expected value",
    ]) {
        assert_eq!(reply["ok"], false, "{request}: {reply}");
        assert!(
            reply["error"].as_str().unwrap().contains(named),
            "{request}: {reply}"
        );
    }
    let (_, stats) = answers[5];
    assert_eq!(stats["ok"], true, "{stats}");
    assert!(stats["stats"]["step"].as_u64().unwrap() > 0, "{stats}");

    // Parameters: the plant's state before and after, refusals as status errors naming the
    // value, and the accepted set echoed.
    let params: Vec<&serde_json::Value> =
        lines.iter().filter_map(|l| l.get("parameters")).collect();
    let value = |p: &serde_json::Value, name: &str| -> Option<serde_json::Value> {
        p.as_array()?
            .iter()
            .find(|x| x["name"] == name)
            .map(|x| x["value"].clone())
    };
    let first = params[0];
    assert!(
        (value(first, "speed_rpm").unwrap().as_f64().unwrap() - 2000.0).abs() < 1e-6,
        "{first}"
    );
    assert_eq!(value(first, "amb_enabled"), Some(true.into()), "{first}");
    let after = lines
        .iter()
        .find(|l| l["id"] == "p2")
        .map(|l| &l["parameters"])
        .unwrap();
    assert!(
        (value(after, "speed_rpm").unwrap().as_f64().unwrap() - 3000.0).abs() < 1e-6,
        "{after}"
    );
    assert_eq!(
        value(after, "amb_enabled"),
        None,
        "only the one asked for: {after}"
    );
    let statuses: Vec<&str> = lines
        .iter()
        .filter_map(|l| l["status"]["message"].as_str())
        .collect();
    for named in [
        "speed_rpm: speed_rpm = 1e308: expected 0 to 15000 rpm",
        "amb_enabled: bad request: invalid type: string \"yes\", expected a boolean",
        "no parameter `warp`",
    ] {
        assert!(
            statuses.iter().any(|s| s.contains(named)),
            "{named}: {statuses:?}"
        );
    }
    let set = lines
        .iter()
        .find(|l| l["id"] == "p6")
        .map(|l| &l["parameters"])
        .unwrap();
    assert_eq!(
        value(set, "speed_rpm").and_then(|v| v.as_f64()),
        Some(2500.0),
        "{set}"
    );

    // The run: exactly the two accepted changes, at the steps the replies named.
    let events: Vec<&serde_json::Value> =
        run.summary["events"].as_array().unwrap().iter().collect();
    assert_eq!(events.len(), 2, "{events:?}");
    assert_eq!(events[0]["event"], "set_speed");
    assert_eq!(events[0]["speed_rpm"], 3000.0);
    assert_eq!(events[0]["step"], at);
    assert_eq!(events[1]["speed_rpm"], 2500.0);
    let at2 = events[1]["step"].as_u64().unwrap();
    assert_eq!(run.summary["rejected_control_lines"], 6, "{}", run.summary);
    let live = &run.summary["live"];
    assert_eq!(live["control"], true, "{live}");
    assert_eq!(live["viewer_requests"], 10, "{live}");
    assert_eq!(live["viewer_busy"], 0, "{live}");
    let recording = rotorhil_record::read(&rec, false).expect("the recording reads");
    let rpm =
        |f: &rotorhil_protocol::v2::SensorFrame| f.speed_rad_per_s * 60.0 / std::f64::consts::TAU;
    for f in &recording.sensors {
        let want = if f.step < at {
            2000.0
        } else if f.step < at2 {
            3000.0
        } else {
            2500.0
        };
        // The step an event applies at samples before it.
        if f.step == at || f.step == at2 {
            continue;
        }
        assert!(
            (rpm(f) - want).abs() < 1e-6,
            "step {}: {} rpm",
            f.step,
            rpm(f)
        );
    }

    // Each request on the events channel, with its viewer; the daemon's log too.
    // Five calls (not stats) and four parameter sets.
    let logs = run.control_logs();
    assert_eq!(logs.len(), 9, "{logs:?}");
    let (level, first) = &logs[0];
    assert_eq!(*level, "INFO", "{first}");
    assert!(
        first["source"]
            .as_str()
            .unwrap()
            .starts_with("viewer client "),
        "{first}"
    );
    assert_eq!(first["request"], r#"{"cmd":"set_speed","speed_rpm":3000}"#);
    assert_eq!(first["applied_at_step"], at);
    let (level, refused) = &logs[1];
    assert_eq!(*level, "WARNING", "{refused}");
    assert!(
        refused["error"]
            .as_str()
            .unwrap()
            .contains("speed_rpm = 1e308"),
        "{refused}"
    );
    assert!(refused["applied_at_step"].is_null(), "{refused}");
    assert!(
        logs.iter()
            .any(|(_, l)| l["request"] == "set parameter warp = 1"),
        "{logs:?}"
    );
    assert!(run.err.contains("control: applied"), "{}", run.err);
    assert!(run.err.contains("control: refused"), "{}", run.err);
    assert!(run.err.contains("viewer client"), "{}", run.err);
}

/// Without `--live-control` the view is read-only: no service or parameter is advertised, a
/// service call is refused by the server, and nothing reaches the run.
#[test]
fn without_live_control_the_view_offers_no_service_and_refuses_a_call() {
    let Some(client_dir) = node_client() else {
        return;
    };
    let script = serde_json::json!({
        "steps": [
            {"wait_services": 1500},
            {"call_id": 1, "call": {"cmd": "set_speed", "speed_rpm": 3000}},
            {"subscribe": ["/rotorhil/sensors"]},
        ],
        "until_close": true,
    });
    let run = run_controlled(
        &client_dir,
        "live-readonly",
        &["--mode", "lockstep", "--steps", "20000"],
        script,
    );
    let info = run
        .lines
        .iter()
        .find(|l| l.get("server_info").is_some())
        .unwrap();
    let caps = info["capabilities"].as_array().unwrap();
    assert!(
        !caps.contains(&"services".into()) && !caps.contains(&"parameters".into()),
        "{info}"
    );
    assert!(run.lines.iter().any(|l| l["no_services"] == true));
    let answers = run.answers();
    assert_eq!(answers.len(), 1, "{answers:?}");
    assert_eq!(answers[0].1, "Server does not support services");
    assert_eq!(run.summary["events"], serde_json::json!([]));
    assert_eq!(run.summary["live"]["control"], false);
    assert!(run.err.contains("read-only"), "{}", run.err);
}

/// A flood of viewer requests while the loop cannot take them (held at step 0 for a
/// subscriber): one waits for the loop, [`VIEWER_QUEUE`] (16) queue, every other is answered
/// "busy" at once, and once the loop runs the queued ones are applied. Nothing grows.
#[test]
fn a_flood_of_viewer_requests_is_bounded_and_refused_as_busy() {
    let Some(client_dir) = node_client() else {
        return;
    };
    let script = serde_json::json!({
        "steps": [
            {"wait_services": 20000},
            {"flood": 40, "call": {"cmd": "set_speed", "speed_rpm": 1000}, "then_subscribe": ["/rotorhil/sensors"]},
        ],
        "until_close": true,
    });
    let run = run_controlled(
        &client_dir,
        "live-flood",
        &["--duration", "2s", "--live-control"],
        script,
    );
    let answers = run.answers();
    assert_eq!(answers.len(), 40, "every call is answered");
    let busy = answers
        .iter()
        .filter(|(_, a)| {
            a["error"]
                .as_str()
                .is_some_and(|e| e.starts_with("busy: 16 viewer requests are waiting"))
        })
        .count();
    let applied = answers.iter().filter(|(_, a)| a["ok"] == true).count();
    eprintln!("of 40 calls at once: {applied} applied, {busy} refused as busy");
    assert!((23..=24).contains(&busy), "{busy} busy");
    assert_eq!(applied + busy, 40, "{answers:?}");
    let events = run.summary["events"].as_array().unwrap();
    assert_eq!(events.len(), applied, "{events:?}");
    let live = &run.summary["live"];
    assert_eq!(live["viewer_busy"], busy as u64, "{live}");
    assert_eq!(live["viewer_requests"], 40, "{live}");
    let logs = run.control_logs();
    assert_eq!(
        logs.iter()
            .filter(|(_, l)| l["error"].as_str().is_some_and(|e| e.starts_with("busy")))
            .count(),
        busy,
        "{logs:?}"
    );
}

/// `--live-control` with an address beyond loopback is a usage error unless
/// `--live-control-allow-remote`, which warns; `--live-control` needs `--live`.
#[test]
fn live_control_beyond_loopback_needs_an_explicit_flag() {
    let dir = scratch("live-control-remote");
    let addr = format!("0.0.0.0:{}", free_port());
    let base = [
        "--mode",
        "lockstep",
        "--steps",
        "10",
        "--live",
        &addr,
        "--live-control",
    ];
    let out = support::run_in(&dir, &base);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!("--live-control with --live {addr}"))
            && err.contains("--live-control-allow-remote"),
        "{err}"
    );
    let mut allowed = base.to_vec();
    allowed.push("--live-control-allow-remote");
    let out = support::run_in(&dir, &allowed);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(
        err.contains(&format!(
            "warning: --live-control on {addr}: anyone who can reach it can change the run"
        )),
        "{err}"
    );
    let out = support::run_in(
        &dir,
        &["--mode", "lockstep", "--steps", "10", "--live-control"],
    );
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--live"), "{err}");
}
