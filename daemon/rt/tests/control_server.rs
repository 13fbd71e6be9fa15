//! The control server against hostile and careless clients (issue 9 items 3 and 15): many at
//! once, idle ones, ones that never read, endless lines, invalid UTF-8, and a stop while all of
//! them are connected. No loop runs here; the test publishes snapshots itself.

use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::net::UnixStream;
use std::path::PathBuf;
use std::sync::atomic::Ordering;
use std::time::Duration;

use rotorhil_rt::control::{
    ControlPort, ControlServer, Limits, Snapshot, MAX_CLIENTS, MAX_LINE_BYTES,
};

const LIMITS: Limits = Limits {
    max_speed_rpm: 15000.0,
    max_accel_rpm_per_s: 150_000.0,
    max_unbalance_kg_m: 1.2e-4,
    max_injection_hz: 10_000.0,
};

/// Generous bound on anything that should take milliseconds, so a bug fails instead of hangs.
const HANG: Duration = Duration::from_secs(20);

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorhil-control-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

fn start(name: &str) -> (ControlServer, ControlPort, PathBuf) {
    let path = scratch(name).join("ctl.sock");
    let (server, port) = ControlServer::start(&path, LIMITS).expect("starts");
    (server, port, path)
}

fn client(path: &PathBuf) -> UnixStream {
    let s = UnixStream::connect(path).expect("connects");
    s.set_read_timeout(Some(HANG)).expect("timeout");
    s
}

/// Sends a line and reads one reply line.
fn ask(stream: &UnixStream, line: &[u8]) -> serde_json::Value {
    let mut w = stream;
    w.write_all(line).expect("send");
    w.write_all(b"\n").expect("send");
    let mut reply = String::new();
    BufReader::new(stream).read_line(&mut reply).expect("reply");
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("{e}: `{reply}`"))
}

fn snapshot(step: u64) -> Snapshot {
    Snapshot {
        step,
        sim_time_s: step as f64 * 50e-6,
        ..Snapshot::default()
    }
}

/// Drops the server on another thread; true if that ended within `limit`.
fn stops_within(server: ControlServer, limit: Duration) -> bool {
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        drop(server);
        let _ = tx.send(());
    });
    rx.recv_timeout(limit).is_ok()
}

#[test]
fn stats_answers_the_newest_snapshot_not_the_oldest_unread_one() {
    // Issue 9 item 15: after 10 s, stats said sim_time_s 0.25 (the first snapshot offered).
    let (server, port, path) = start("newest");
    for k in 1..=40 {
        port.publish(snapshot(k * 5000));
    }
    let c = client(&path);
    let stats = ask(&c, br#"{"cmd":"stats"}"#);
    assert_eq!(stats["stats"]["step"], 200_000, "{stats}");
    assert_eq!(stats["stats"]["sim_time_s"], 10.0, "{stats}");
    port.publish(snapshot(205_000));
    port.publish(snapshot(210_000));
    assert_eq!(ask(&c, br#"{"cmd":"stats"}"#)["stats"]["step"], 210_000);
    // Nothing new: the newest one is answered again.
    assert_eq!(ask(&c, br#"{"cmd":"stats"}"#)["stats"]["step"], 210_000);
    drop(server);
}

#[test]
fn an_idle_client_does_not_block_others_and_the_seventeenth_is_told_busy() {
    // Issue 9 item 3: one idle connection blocked the whole API.
    let (server, port, path) = start("busy");
    port.publish(snapshot(5000));
    let idle = client(&path);
    let half = client(&path);
    (&half).write_all(br#"{"cmd":"st"#).expect("half a line");
    let mut served = vec![idle, half];
    while served.len() < MAX_CLIENTS {
        let c = client(&path);
        assert_eq!(ask(&c, br#"{"cmd":"stats"}"#)["ok"], true);
        served.push(c);
    }
    let extra = client(&path);
    let mut reply = String::new();
    BufReader::new(&extra)
        .read_to_string(&mut reply)
        .expect("reply, then closed");
    assert!(reply.contains("busy"), "{reply}");
    // The ones already served still are.
    assert_eq!(ask(&served[5], br#"{"cmd":"stats"}"#)["ok"], true);
    // A slot that is given back is taken by the next client.
    drop(served.pop());
    let next = (0..200)
        .find_map(|_| {
            std::thread::sleep(Duration::from_millis(20));
            let c = client(&path);
            let v = ask(&c, br#"{"cmd":"stats"}"#);
            (v["ok"] == true).then_some(c)
        })
        .expect("a freed slot is reused");
    drop(next);
    assert_eq!(server.rejected_lines.load(Ordering::Relaxed), 0);
    drop(server);
}

#[test]
fn a_line_longer_than_the_limit_is_answered_counted_and_its_connection_closed() {
    let (server, _port, path) = start("long");
    let c = client(&path);
    let mut w = c.try_clone().expect("clone");
    // A writer that would go on for 16 MB; the server stops reading after the limit.
    let writer = std::thread::spawn(move || {
        let chunk = vec![b'a'; 64 * 1024];
        for _ in 0..256 {
            if w.write_all(&chunk).is_err() {
                return true;
            }
        }
        false
    });
    let mut reply = String::new();
    BufReader::new(&c).read_line(&mut reply).expect("reply");
    assert!(
        reply.contains(&format!("longer than {MAX_LINE_BYTES} bytes")),
        "{reply}"
    );
    assert!(
        writer.join().expect("writer"),
        "the server closed the connection"
    );
    assert_eq!(server.rejected_lines.load(Ordering::Relaxed), 1);
    drop(server);
}

#[test]
fn invalid_utf8_is_answered_and_counted_and_the_connection_goes_on() {
    // Issue 9 item 3: invalid UTF-8 closed the connection without an answer, uncounted.
    let (server, _port, path) = start("utf8");
    let c = client(&path);
    let bad = ask(&c, b"{\"cmd\":\"stats\xff\"}");
    assert_eq!(bad["ok"], false);
    assert!(
        bad["error"]
            .as_str()
            .expect("error")
            .contains("not valid UTF-8 (at byte 13)"),
        "{bad}"
    );
    assert_eq!(ask(&c, br#"{"cmd":"stats"}"#)["ok"], true);
    assert_eq!(server.rejected_lines.load(Ordering::Relaxed), 1);
    // Out of range values are refused with the key, value and range, and counted.
    let huge = ask(&c, br#"{"cmd":"set_unbalance","magnitude_kg_m":1e308}"#);
    assert!(
        huge["error"]
            .as_str()
            .expect("error")
            .contains("magnitude_kg_m = 1e308: expected 0 to 1.2e-4"),
        "{huge}"
    );
    assert_eq!(server.rejected_lines.load(Ordering::Relaxed), 2);
    drop(server);
}

#[test]
fn stopping_never_waits_on_a_client_that_never_reads_stalls_mid_line_or_awaits_the_loop() {
    // Issue 9 item 3: a client that never read its replies kept the daemon alive forever.
    let (server, port, path) = start("stop");
    port.publish(snapshot(5000));
    // Asks and asks and never reads, until its replies fill both socket buffers.
    let deaf = client(&path);
    deaf.set_nonblocking(true).expect("nonblocking");
    let request = br#"{"cmd":"stats"}
"#
    .repeat(1000);
    let (mut stuck, mut sent) = (0, 0);
    while stuck < 50 {
        match (&deaf).write(&request) {
            Ok(n) => {
                sent += n;
                stuck = 0;
            }
            Err(_) => {
                stuck += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
        }
    }
    assert!(sent > 0, "the deaf client sent its requests");
    // Sends half a line and stalls.
    let half = client(&path);
    (&half).write_all(br#"{"cmd":"set_sp"#).expect("half");
    // Waits for a change no loop will ever take (nothing services the port).
    let waiting = client(&path);
    let waiter = std::thread::spawn(move || {
        (&waiting)
            .write_all(b"{\"cmd\":\"amb\",\"enabled\":true}\n")
            .expect("send");
        let mut reply = String::new();
        let _ = BufReader::new(&waiting).read_line(&mut reply);
        reply
    });
    std::thread::sleep(Duration::from_millis(300));
    assert!(
        stops_within(server, Duration::from_secs(10)),
        "the server did not stop"
    );
    // Its connection is closed, or answered with an error: never left hanging.
    let answer = waiter.join().expect("waiter");
    assert!(!answer.contains("\"ok\":true"), "{answer}");
    assert!(!path.exists(), "the socket is removed at stop");
    drop(port);
}

#[test]
fn a_client_of_another_user_is_refused_even_if_the_socket_mode_lets_it_in() {
    use std::os::unix::fs::PermissionsExt;
    use std::os::unix::process::CommandExt;
    let python = std::path::Path::new("/usr/bin/python3");
    if rotorhil_rt::control::socket_path::current_uid() != 0 || !python.exists() {
        eprintln!("skipped: needs root (to run a client as another user) and /usr/bin/python3");
        return;
    }
    let (server, _port, path) = start("peer");
    // A careless chmod opens the socket to everyone: the peer-uid check still holds.
    let dir = path.parent().expect("dir");
    std::fs::set_permissions(dir, std::fs::Permissions::from_mode(0o755)).expect("chmod");
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o666)).expect("chmod");
    let out = std::process::Command::new(python)
        .arg("-c")
        .arg(
            "import socket, sys\n\
             s = socket.socket(socket.AF_UNIX)\n\
             s.settimeout(20)\n\
             s.connect(sys.argv[1])\n\
             s.sendall(b'{\"cmd\":\"stats\"}\\n')\n\
             print(s.makefile().readline())",
        )
        .arg(&path)
        .uid(65534)
        .gid(65534)
        .output()
        .expect("python runs");
    let reply = String::from_utf8_lossy(&out.stdout);
    assert!(
        reply.contains("refused: uid 65534 may not control a daemon of uid 0"),
        "{reply} {}",
        String::from_utf8_lossy(&out.stderr)
    );
    drop(server);
}
