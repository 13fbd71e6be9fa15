//! `rotorhil latency` on interval logs written by the daemon: the report's percentiles equal
//! the daemon's own summary (both add up the same intervals), and compare pairs the metrics.

use std::process::Command;

mod common;
use common::{daemon, scratch};

fn daemon_run(dir: &std::path::Path, extra: &[&str]) -> serde_json::Value {
    let summary = dir.join("s.json");
    let out = Command::new(daemon())
        .args(["--quiet", "--fifo-priority", "0"])
        .args(extra)
        .arg("--histograms")
        .arg(dir.join("h"))
        .arg("--summary-json")
        .arg(&summary)
        .arg("--control-socket")
        .arg(dir.join("c.sock"))
        .output()
        .expect("rotorhild runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(summary).expect("summary")).expect("JSON")
}

fn latency(args: &[&str]) -> serde_json::Value {
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .arg("latency")
        .args(args)
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn the_report_of_a_daemon_run_has_the_summary_percentiles() {
    let dir = scratch("report");
    // Real time, so wake lateness is recorded, over several 1 s histogram intervals.
    let s = daemon_run(&dir, &["--mode", "realtime", "--duration", "2500ms"]);
    let h = dir.join("h");
    let r = latency(&["report", h.to_str().expect("utf8"), "--json"]);
    for metric in ["step_compute_ns", "wake_lateness_ns", "command_age_steps"] {
        let (got, want) = (&r[metric], &s["latency"][metric]);
        for key in ["count", "p50", "p90", "p99", "p999", "max"] {
            assert_eq!(
                got[key], want[key],
                "{metric} {key}: report {got}, summary {want}"
            );
        }
        assert!(got["intervals"].as_u64().expect("intervals") >= 2, "{got}");
    }
    assert_eq!(r["step_compute_ns"]["count"], 50_000);
    let svg = dir.join("d.svg");
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["latency", "report"])
        .arg(&h)
        .arg("--svg")
        .arg(&svg)
        .output()
        .expect("runs");
    assert!(out.status.success());
    assert!(std::fs::read_to_string(&svg)
        .expect("svg")
        .starts_with("<svg"));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn compare_puts_two_runs_side_by_side_and_bad_input_is_named() {
    let (a, b) = (scratch("a"), scratch("b"));
    let sa = daemon_run(&a, &["--mode", "lockstep", "--steps", "20000"]);
    let sb = daemon_run(
        &b,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "30000",
            "--controller",
            "internal:A",
        ],
    );
    let c = latency(&[
        "compare",
        a.join("h").to_str().expect("utf8"),
        b.join("h").to_str().expect("utf8"),
        "--json",
    ]);
    assert_eq!(
        c["step_compute_ns"]["a"]["p99"],
        sa["latency"]["step_compute_ns"]["p99"]
    );
    assert_eq!(c["step_compute_ns"]["b"]["count"], 30_000);
    assert_eq!(
        c["step_compute_ns"]["b"]["max"],
        sb["latency"]["step_compute_ns"]["max"]
    );
    let junk = a.join("junk.hlog");
    std::fs::write(&junk, "#[StartTime: 0]\n0.000,1.000,5.0,notbase64!!\n").expect("write");
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["latency", "report"])
        .arg(&junk)
        .output()
        .expect("runs");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("junk.hlog"));
    let empty = scratch("empty");
    let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .args(["latency", "report"])
        .arg(&empty)
        .output()
        .expect("runs");
    assert!(String::from_utf8_lossy(&out.stderr).contains("no .hlog files"));
    for d in [a, b, empty] {
        std::fs::remove_dir_all(d).ok();
    }
}
