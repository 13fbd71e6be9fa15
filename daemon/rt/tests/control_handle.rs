//! The control API's other way in ([`ControlHandle`], the live view's viewer control): a
//! request is answered exactly like the same socket line (parsed, checked against the rig,
//! applied at a step boundary, the same reply), and every change request from either way is
//! recorded with its source; `stats` is not. Once the loop is over, `stop_serving` ends a
//! request's wait at once instead of after the loop's 5 s.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::control::{ControlServer, EventLimits, RequestRecord};
use rotorhil_rt::lockstep::{CommandSource, Event, LockstepOptions, LockstepOutcome, Stepper};

struct Zero;
impl CommandSource for Zero {
    fn on_frame(&mut self, r: &rotorhil_protocol::v2::SensorFrame, sink: &mut CommandSink) {
        sink.submit(r.step, Default::default());
    }
}

fn ask(stream: &UnixStream, line: &str) -> String {
    let mut w = stream;
    w.write_all(line.as_bytes()).expect("send");
    w.write_all(b"\n").expect("send");
    let mut reply = String::new();
    BufReader::new(stream).read_line(&mut reply).expect("reply");
    reply.trim_end().to_owned()
}

fn json(s: &str) -> serde_json::Value {
    serde_json::from_str(s).unwrap_or_else(|e| panic!("{e}: `{s}`"))
}

fn scratch(name: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rotorhil-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    dir
}

#[test]
fn a_handle_request_is_answered_and_recorded_like_a_socket_line() {
    let path = scratch("ctlhandle").join("ctl.sock");
    let rig = Rig::builtin().expect("rig");
    let (server, port) = ControlServer::start(
        &path,
        EventLimits::from_rig(&rig, 1),
        &rotorhil_plant::manifest::manifest(&rig),
    )
    .expect("starts");
    let log = server.request_log().expect("the request log");
    assert!(server.request_log().is_none(), "taken once");
    let handle = server.handle();
    let stop = Arc::new(AtomicBool::new(false));
    let loop_stop = Arc::clone(&stop);
    let looping = std::thread::spawn(move || -> LockstepOutcome {
        let plant = Plant::new(&rig, false).expect("plant");
        let options = LockstepOptions {
            steps: u64::MAX,
            input_delay_steps: 1,
            events: Vec::new(),
            max_current_a: 2.5,
            safe_action: None,
            answer_stride_steps: 1,
            manifest: rotorhil_plant::manifest::manifest(&rig),
        };
        let mut state = plant.initial_state(0.0);
        let mut stepper = Stepper::new(&plant, &options);
        while !loop_stop.load(Ordering::Relaxed) {
            port.service(&mut stepper, &mut state);
            stepper.tick(&mut state, &mut Zero, &mut |_, _| {});
            std::thread::sleep(Duration::from_micros(50));
        }
        stepper.finish(&state)
    });
    let c = UnixStream::connect(&path).expect("connects");
    c.set_read_timeout(Some(Duration::from_secs(20)))
        .expect("timeout");

    let applied = json(&handle.answer(
        br#"{"cmd":"set_speed","speed_rpm":3000}"#,
        "viewer client 7",
    ));
    assert_eq!(applied["ok"], true, "{applied}");
    let at = applied["applied_at_step"].as_u64().expect("a step");
    let amb = json(&ask(&c, r#"{"cmd":"amb","enabled":false}"#));
    assert_eq!(amb["ok"], true, "{amb}");
    // A refusal is the socket's own reply, byte for byte, and names the value.
    for bad in [
        r#"{"cmd":"set_speed","speed_rpm":1e308}"#,
        r#"{"cmd":"warp"}"#,
        r#"{"cmd":"inject","axis":"x","amplitude_a":9,"frequency_hz":100}"#,
    ] {
        let by_socket = ask(&c, bad);
        let by_handle = handle.answer(bad.as_bytes(), "viewer client 7");
        assert_eq!(by_handle, by_socket, "{bad}");
        assert_eq!(json(&by_handle)["ok"], false, "{bad}");
    }
    assert!(handle
        .answer(br#"{"cmd":"set_speed","speed_rpm":1e308}"#, "v")
        .contains("speed_rpm = 1e308: expected 0 to 15000 rpm"));
    let empty = json(&handle.answer(b"  ", "viewer client 7"));
    assert!(
        empty["error"].as_str().unwrap().contains("empty request"),
        "{empty}"
    );
    let long = vec![b' '; rotorhil_rt::control::MAX_LINE_BYTES + 1];
    let long = json(&handle.answer(&long, "viewer client 7"));
    assert!(
        long["error"].as_str().unwrap().contains("longer than"),
        "{long}"
    );
    let busy = json(&handle.refuse(
        b"{\"cmd\":\"stats\"}",
        "viewer client 8",
        "busy: queue full",
    ));
    assert_eq!(
        busy,
        serde_json::json!({"ok": false, "error": "busy: queue full"})
    );
    // stats: answered, not recorded.
    let stats = json(&handle.answer(br#"{"cmd":"stats"}"#, "viewer client 7"));
    assert_eq!(stats["ok"], true, "{stats}");
    assert!(stats["stats"]["step"].as_u64().is_some(), "{stats}");

    stop.store(true, Ordering::Relaxed);
    let outcome = looping.join().expect("the loop");
    // 3 bad lines twice, one more 1e308, the empty and the long one; not the busy refusal.
    assert_eq!(server.rejected_lines.load(Ordering::Relaxed), 9);
    drop(server);
    assert!(outcome.applied_events.iter().any(|e| e.step == at
        && e.event
            == Event::SetSpeed {
                speed_rpm: 3000.0,
                accel_rpm_per_s: 0.0
            }));
    assert_eq!(
        outcome.applied_events.len(),
        2,
        "{:?}",
        outcome.applied_events
    );

    let records: Vec<RequestRecord> = log.try_iter().collect();
    let uid = nix::unistd::getuid().as_raw();
    let socket = format!("control socket (uid {uid})");
    let sources: Vec<&str> = records.iter().map(|r| r.source.as_str()).collect();
    assert_eq!(
        sources,
        [
            "viewer client 7",
            socket.as_str(),
            socket.as_str(),
            "viewer client 7",
            socket.as_str(),
            "viewer client 7",
            socket.as_str(),
            "viewer client 7",
            "v",
            "viewer client 7",
            "viewer client 7",
            "viewer client 8",
        ],
        "{records:#?}"
    );
    assert_eq!(records[0].applied_at_step, Some(at));
    assert_eq!(
        records[0].request,
        r#"{"cmd":"set_speed","speed_rpm":3000}"#
    );
    assert_eq!(records[0].error, None);
    assert!(records[1].applied_at_step.is_some());
    assert_eq!(records[2].applied_at_step, None);
    assert!(records[2]
        .error
        .as_deref()
        .unwrap()
        .contains("speed_rpm = 1e308"));
    assert_eq!(records[11].error.as_deref(), Some("busy: queue full"));
}

#[test]
fn stop_serving_ends_a_request_waiting_for_a_loop_that_is_over() {
    let path = scratch("ctlstop").join("ctl.sock");
    let rig = Rig::builtin().expect("rig");
    // Nobody services the port: a change waits for the loop's acknowledgement.
    let (server, _port) = ControlServer::start(
        &path,
        EventLimits::from_rig(&rig, 1),
        &rotorhil_plant::manifest::manifest(&rig),
    )
    .expect("starts");
    let handle = server.handle();
    let asking = std::thread::spawn(move || {
        let start = Instant::now();
        let reply = handle.answer(br#"{"cmd":"amb","enabled":true}"#, "viewer client 1");
        (reply, start.elapsed())
    });
    std::thread::sleep(Duration::from_millis(300));
    let stopped = Instant::now();
    server.stop_serving();
    let (reply, _) = asking.join().expect("the asking thread");
    let took = stopped.elapsed();
    assert!(took < Duration::from_secs(1), "took {took:?}");
    assert!(reply.contains("the run is ending"), "{reply}");
}
