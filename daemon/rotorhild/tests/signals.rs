//! SIGTERM, SIGHUP and SIGINT end a run like the end of `--duration`: exit 0, the summary
//! printed and written, every `.hlog` complete, the recording finished (readable), the control
//! socket removed.

mod support;

use std::time::Duration;

use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use support::*;

fn stopped_by(signal: Signal, mode: &str) {
    stopped_by_with(signal, mode, &[]);
}

/// `stopped_by` with more flags (e.g. the pacing).
fn stopped_by_with(signal: Signal, mode: &str, more: &[&str]) {
    let dir = scratch(&format!("signal-{signal}-{mode}{}", more.join("")));
    let (sum, rec, hist, sock) = (
        dir.join("summary.json"),
        dir.join("run.mcap"),
        dir.join("hist"),
        dir.join("control.sock"),
    );
    let mut args = vec![
        "--mode",
        mode,
        "--controller",
        "internal:B",
        "--record",
        rec.to_str().expect("utf8"),
        "--histograms",
        hist.to_str().expect("utf8"),
        "--summary-json",
        sum.to_str().expect("utf8"),
    ];
    args.extend_from_slice(more);
    let mut child = spawn_in(&dir, &args);
    // The socket appears just before the loop starts; then let it run for about a second.
    wait_for_file(&sock, Duration::from_secs(60), &mut child);
    std::thread::sleep(Duration::from_secs(1));
    kill(Pid::from_raw(child.id() as i32), signal).expect("signal sent");
    let status = wait_bounded(&mut child, Duration::from_secs(120), "after the signal");
    let out = child.wait_with_output().expect("output");
    assert_eq!(
        status.code(),
        Some(0),
        "{signal} in {mode}: {}",
        stderr(&out)
    );
    let s = summary(&sum);
    assert_eq!(s["stopped_by_signal"], signal.as_str(), "{s}");
    let steps = s["steps"].as_u64().expect("steps");
    assert!(steps > 0);
    if let Some(i) = more.iter().position(|a| *a == "--pacing") {
        assert_eq!(s["pacing"], more[i + 1], "{s}");
    }
    assert!(stdout(&out).contains(&format!("stopped by {}", signal.as_str())));
    assert_hlogs_complete(&hist);
    if more.contains(&"spin") {
        // A spinning loop owns its CPU; on a loaded 2-CPU machine the recorder (on the other
        // CPU) may fall behind, and then counts each step it drops: complete, and every step
        // accounted for.
        assert_recording_accounts_for_every_step(&rec, steps);
    } else {
        assert_recording_complete(&rec, steps);
    }
    assert!(!sock.exists(), "the control socket was left behind");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sigterm_ends_a_realtime_run_with_every_output_complete() {
    stopped_by(Signal::SIGTERM, "realtime");
}

#[test]
fn sigterm_ends_a_spinning_realtime_run_with_every_output_complete() {
    // The loop spins to its deadlines and never sleeps; it must still see the stop flag at the
    // next step (the run has no end of its own: only the signal ends it).
    stopped_by_with(Signal::SIGTERM, "realtime", &["--pacing", "spin"]);
}

#[test]
fn sighup_ends_a_lockstep_run_with_every_output_complete() {
    stopped_by(Signal::SIGHUP, "lockstep");
}

#[test]
fn sigterm_and_sigint_end_a_lockstep_run_with_every_output_complete() {
    stopped_by(Signal::SIGTERM, "lockstep");
    stopped_by(Signal::SIGINT, "lockstep");
}

#[test]
fn a_second_signal_while_finishing_exits_at_once_with_128_plus_its_number() {
    // Three runs: the defect this guards against (both signals handled at once on two threads,
    // both taken as the first, exit 0) showed in about one CI run in ten.
    for run in 0..3 {
        let dir = scratch(&format!("signal-twice-{run}"));
        let sock = dir.join("control.sock");
        let mut child = spawn_in(&dir, &["--mode", "lockstep"]);
        wait_for_file(&sock, Duration::from_secs(60), &mut child);
        let pid = Pid::from_raw(child.id() as i32);
        // Two different signals (two of the same may merge while pending): the first stops
        // the run, the second, whichever is delivered second, exits at once.
        kill(pid, Signal::SIGTERM).expect("first signal");
        kill(pid, Signal::SIGINT).expect("second signal");
        let status = wait_bounded(&mut child, Duration::from_secs(60), "after two signals");
        assert!(
            matches!(status.code(), Some(130) | Some(143)),
            "run {run}: expected 130 or 143, got {status}"
        );
        std::fs::remove_dir_all(dir).ok();
    }
}
