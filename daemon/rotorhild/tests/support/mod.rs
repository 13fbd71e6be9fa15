//! Helpers shared by the end-to-end tests of rotorhild's outputs, signals and flags.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::time::{Duration, Instant};

/// A fresh scratch directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("rotorhild-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("scratch dir");
    dir
}

pub fn daemon() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rotorhild"))
}

/// Runs rotorhild to its end with the arguments (always its own control socket in `dir`).
pub fn run_in(dir: &Path, args: &[&str]) -> Output {
    daemon()
        .args(args)
        .arg("--control-socket")
        .arg(dir.join("control.sock"))
        .arg("--quiet")
        .output()
        .expect("rotorhild runs")
}

pub fn spawn_in(dir: &Path, args: &[&str]) -> Child {
    daemon()
        .args(args)
        .arg("--control-socket")
        .arg(dir.join("control.sock"))
        .arg("--quiet")
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("rotorhild starts")
}

/// Waits for `child` up to `limit`, killing it (and failing) if it does not end.
pub fn wait_bounded(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let deadline = Instant::now() + limit;
    loop {
        if let Some(s) = child.try_wait().expect("try_wait") {
            return s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what}: rotorhild did not end within {limit:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Waits until `path` exists (the daemon is up), failing after `limit`.
pub fn wait_for_file(path: &Path, limit: Duration, child: &mut Child) {
    let deadline = Instant::now() + limit;
    while !path.exists() {
        if let Some(s) = child.try_wait().expect("try_wait") {
            panic!("rotorhild ended ({s}) before {} appeared", path.display());
        }
        assert!(
            Instant::now() < deadline,
            "{} never appeared",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

pub fn summary(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("summary {}: {e}", path.display()));
    serde_json::from_str(&text).expect("summary is JSON")
}

/// Every `.hlog` in `dir`: six of them, each non-empty and parsing to at least one interval.
pub fn assert_hlogs_complete(dir: &Path) {
    use hdrhistogram::serialization::interval_log::{IntervalLogIterator, LogEntry};
    let mut n = 0;
    for e in std::fs::read_dir(dir).expect("histogram dir") {
        let p = e.expect("entry").path();
        if p.extension().is_none_or(|x| x != "hlog") {
            continue;
        }
        n += 1;
        let bytes = std::fs::read(&p).expect("hlog");
        assert!(!bytes.is_empty(), "{} is empty", p.display());
        let mut intervals = 0;
        for entry in IntervalLogIterator::new(&bytes) {
            match entry {
                Ok(LogEntry::Interval(_)) => intervals += 1,
                Ok(_) => {}
                Err(e) => panic!("{}: {e:?}", p.display()),
            }
        }
        assert!(intervals > 0, "{} has no interval", p.display());
    }
    assert_eq!(n, 6, "expected six .hlog files in {}", dir.display());
}

/// The recording reads back whole (footer, summary) and holds `steps` steps.
pub fn assert_recording_complete(path: &Path, steps: u64) {
    let r = rotorhil_record::read(path, false)
        .unwrap_or_else(|e| panic!("recording {}: {e}", path.display()));
    assert_eq!(r.summary.steps_recorded, steps, "{}", path.display());
    assert_eq!(r.summary.steps_lost, 0, "{}", path.display());
}

/// The recording reads back whole (footer, summary), and its kept and lost steps add up to
/// `steps`.
pub fn assert_recording_accounts_for_every_step(path: &Path, steps: u64) {
    let r = rotorhil_record::read(path, false)
        .unwrap_or_else(|e| panic!("recording {}: {e}", path.display()));
    assert_eq!(
        r.summary.steps_recorded + r.summary.steps_lost,
        steps,
        "{}",
        path.display()
    );
}

pub fn mode_of(path: &Path) -> u32 {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(path)
        .expect("metadata")
        .permissions()
        .mode()
        & 0o777
}

pub fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

pub fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}
