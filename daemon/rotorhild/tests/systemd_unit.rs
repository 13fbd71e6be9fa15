//! `config/rotorhild.service` is a unit systemd accepts (when `systemd-analyze` is here), and
//! its ExecStart is a command line rotorhild accepts and runs.

mod support;

use std::process::Command;

use support::*;

const UNIT: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../config/rotorhild.service"
);

fn unit() -> String {
    std::fs::read_to_string(UNIT).expect("config/rotorhild.service")
}

fn exec_start(unit: &str) -> Vec<String> {
    let line = unit
        .lines()
        .find_map(|l| l.strip_prefix("ExecStart="))
        .expect("an ExecStart line");
    line.split_whitespace().map(str::to_owned).collect()
}

#[test]
fn systemd_analyze_accepts_the_unit() {
    if Command::new("systemd-analyze")
        .arg("--version")
        .output()
        .is_err()
    {
        eprintln!("skipped: systemd-analyze is not installed");
        return;
    }
    let dir = scratch("unit");
    // verify checks that ExecStart's binary exists: point it at the one under test; nothing
    // else in the unit is changed.
    let text = unit().replace("/usr/local/bin/rotorhild", env!("CARGO_BIN_EXE_rotorhild"));
    let path = dir.join("rotorhild.service");
    std::fs::write(&path, text).expect("unit copy");
    let out = Command::new("systemd-analyze")
        .arg("verify")
        .arg(&path)
        .output()
        .expect("systemd-analyze runs");
    let err = stderr(&out);
    assert!(out.status.success(), "{err}");
    // Unknown or misspelt keys are only warnings for systemd: refuse them here.
    assert!(
        !err.contains("rotorhild.service"),
        "systemd-analyze warned: {err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_units_command_line_runs_and_keeps_its_summary() {
    let dir = scratch("unit-cmd");
    let args = exec_start(&unit());
    assert_eq!(args[0], "/usr/local/bin/rotorhild");
    let run_dir = dir.join("run");
    let state_dir = dir.join("state");
    std::fs::create_dir_all(&run_dir).expect("run dir");
    std::fs::create_dir_all(&state_dir).expect("state dir");
    let args: Vec<String> = args[1..]
        .iter()
        .map(|a| {
            a.replace("/run/rotorhil", run_dir.to_str().expect("utf8"))
                .replace("/var/lib/rotorhil", state_dir.to_str().expect("utf8"))
        })
        .collect();
    let out = daemon()
        .args(&args)
        .args(["--duration", "200ms", "--no-mlock", "--fifo-priority", "0"])
        .output()
        .expect("rotorhild runs");
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(summary(&state_dir.join("summary.json"))["steps"], 4000);
    assert_hlogs_complete(&state_dir.join("histograms"));
    std::fs::remove_dir_all(dir).ok();
}
