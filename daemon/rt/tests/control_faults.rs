//! Faults through the control API: a `fault` request lands at a step boundary, is logged in
//! the run's events (its duration's end too), `clear_fault` ends one; a bad request (unknown
//! channel, NaN, a bandwidth at or above Nyquist, station 0, an unknown key) is answered with
//! its message, counted, and the loop goes on.

use std::io::{BufRead, BufReader, Write};
use std::os::unix::net::UnixStream;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::command_check::CommandSink;
use rotorhil_rt::control::{ControlServer, EventLimits};
use rotorhil_rt::lockstep::{CommandSource, Event, LockstepOptions, LockstepOutcome, Stepper};

struct Zero;
impl CommandSource for Zero {
    fn on_frame(&mut self, r: &rotorhil_protocol::v2::SensorFrame, sink: &mut CommandSink) {
        sink.submit(r.step, Default::default());
    }
}

fn ask(stream: &UnixStream, line: &str) -> serde_json::Value {
    let mut w = stream;
    w.write_all(line.as_bytes()).expect("send");
    w.write_all(b"\n").expect("send");
    let mut reply = String::new();
    BufReader::new(stream).read_line(&mut reply).expect("reply");
    serde_json::from_str(&reply).unwrap_or_else(|e| panic!("{e}: `{reply}`"))
}

#[test]
fn faults_land_are_logged_and_bad_ones_are_refused_while_the_loop_goes_on() {
    let dir = std::env::temp_dir().join(format!("rotorhil-ctlfault-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("ctl.sock");
    let rig = Rig::builtin().expect("rig");
    let (server, port) = ControlServer::start(
        &path,
        EventLimits::from_rig(&rig, 1),
        &rotorhil_plant::manifest::manifest(&rig),
    )
    .expect("starts");
    let stop = Arc::new(AtomicBool::new(false));
    let loop_stop = Arc::clone(&stop);
    // The loop on its own thread, servicing the port at every step boundary (slowed down a
    // little so the requests land well inside the run).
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
    let ok = ask(
        &c,
        r#"{"cmd":"fault","fault":"sensor_stuck","channel":"amb_x","duration_s":0.001}"#,
    );
    assert_eq!(ok["ok"], true, "{ok}");
    let at = ok["applied_at_step"].as_u64().expect("step");
    // Well past its 20 steps, so its end comes before the clear of everything below.
    std::thread::sleep(Duration::from_millis(100));
    for (line, named) in [
        (
            r#"{"cmd":"fault","fault":"sensor_stuck","channel":"amb_z"}"#,
            "amb_z",
        ),
        (
            r#"{"cmd":"fault","fault":"sensor_offset","channel":"amb_x","offset_m":"NaN"}"#,
            "bad request",
        ),
        (
            r#"{"cmd":"fault","fault":"amplifier_bandwidth","bandwidth_hz":10000}"#,
            "Nyquist",
        ),
        (
            r#"{"cmd":"fault","fault":"force_step","station":0,"force_x_n":1,"force_y_n":0}"#,
            "station = 0",
        ),
        (
            r#"{"cmd":"fault","fault":"power_loss","duration_s":-1}"#,
            "duration_s = -1",
        ),
        (r#"{"cmd":"fault","fault":"power_loss","extra":1}"#, "extra"),
        (
            r#"{"cmd":"clear_fault","fault":"sensor_stuck"}"#,
            "needs channel=",
        ),
        (
            r#"{"cmd":"clear_fault","fault":"all","chanel":"amb_x"}"#,
            "chanel",
        ),
    ] {
        let r = ask(&c, line);
        assert_eq!(r["ok"], false, "{line}: {r}");
        let e = r["error"].as_str().expect("error");
        assert!(e.contains(named), "{line}: {e}");
    }
    let delay = ask(
        &c,
        r#"{"cmd":"fault","fault":"command_delay","delay_steps":4}"#,
    );
    assert_eq!(delay["ok"], true, "{delay}");
    let cleared = ask(&c, r#"{"cmd":"clear_fault","fault":"all"}"#);
    assert_eq!(cleared["ok"], true, "{cleared}");
    assert_eq!(
        ask(&c, r#"{"cmd":"stats"}"#)["ok"],
        true,
        "the loop goes on"
    );
    stop.store(true, Ordering::Relaxed);
    let out = looping.join().expect("loop");
    assert_eq!(server.rejected_lines.load(Ordering::Relaxed), 8);
    assert_eq!(server.refused_faults.load(Ordering::Relaxed), 8);
    let events: Vec<(u64, serde_json::Value)> = out
        .applied_events
        .iter()
        .map(|e| (e.step, serde_json::to_value(e.event).expect("json")))
        .collect();
    assert_eq!(events[0].0, at);
    assert_eq!(
        events[0].1,
        serde_json::json!({"event":"fault","fault":"sensor_stuck","channel":"amb_x","duration_s":0.001})
    );
    // 1 ms is 20 steps: the end is logged as a clear at its step.
    assert!(events.iter().any(|(k, e)| *k == at + 20
        && *e == serde_json::json!({"event":"clear_fault","fault":"sensor_stuck","channel":"amb_x"})));
    assert!(events
        .iter()
        .any(|(_, e)| e["event"] == "clear_fault" && e["fault"] == "all"));
    assert_eq!((out.faults.applied, out.faults.cleared), (2, 2));
    assert!(out
        .applied_events
        .iter()
        .all(|e| matches!(e.event, Event::Fault { .. } | Event::ClearFault { .. })));
    drop(server);
    std::fs::remove_dir_all(&dir).ok();
}
