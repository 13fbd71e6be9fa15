//! A full disk under one output: its losses are counted and reported (terminal and JSON),
//! every other output is complete, and the exit code is 4 (the run completed, an output
//! failed) — after everything else was written.
//!
//! Each test mounts a 64 KiB tmpfs and fills it. Without permission to mount (not root) the
//! tests are skipped with a message, unless `CI` is set (CI runs them as root): then they fail.

mod support;

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;

use support::*;

/// A full 64 KiB tmpfs, unmounted on drop.
struct FullDisk {
    dir: PathBuf,
}

impl FullDisk {
    /// Mounts it and fills all but `free` bytes.
    fn mount(dir: &Path, free: usize) -> Option<FullDisk> {
        std::fs::create_dir_all(dir).expect("mount point");
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=64k", "tmpfs"])
            .arg(dir)
            .status()
            .is_ok_and(|s| s.success());
        if !ok {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI is set but a tmpfs cannot be mounted at {} (the disk-full tests need root)",
                dir.display()
            );
            eprintln!("skipped: cannot mount a tmpfs (needs root); set CI to make this fail");
            return None;
        }
        let mut f = std::fs::File::create(dir.join("filler")).expect("filler");
        let block = [0u8; 4096];
        while f.write_all(&block).is_ok() {}
        if free > 0 {
            let len = f.metadata().expect("filler").len();
            f.set_len(len.saturating_sub(free as u64))
                .expect("make room");
        }
        Some(FullDisk {
            dir: dir.to_path_buf(),
        })
    }
}

impl Drop for FullDisk {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(&self.dir).status();
    }
}

fn paths(dir: &Path, full: &Path, which: &str) -> [PathBuf; 3] {
    let on = |name: &str, disk: &str| {
        if which == disk {
            full.join(name)
        } else {
            dir.join(name)
        }
    };
    [
        on("run.mcap", "record"),
        on("hist", "histograms"),
        on("summary.json", "summary"),
    ]
}

fn run_with_full(which: &str) -> Option<(std::process::Output, [PathBuf; 3], PathBuf)> {
    let dir = scratch(&format!("disk-full-{which}"));
    let full = dir.join("full");
    // The recording's header fits in what is left (it starts), its first chunk does not.
    let free = if which == "record" { 16 * 1024 } else { 0 };
    let disk = FullDisk::mount(&full, free)?;
    let [rec, hist, sum] = paths(&dir, &full, which);
    let out = run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "20000",
            "--record",
            rec.to_str().expect("utf8"),
            "--histograms",
            hist.to_str().expect("utf8"),
            "--summary-json",
            sum.to_str().expect("utf8"),
        ],
    );
    drop(disk);
    Some((out, [rec, hist, sum], dir))
}

#[test]
fn a_recording_on_a_full_disk_counts_its_losses_and_the_rest_is_written() {
    let Some((out, [_, hist, sum], dir)) = run_with_full("record") else {
        return;
    };
    assert_eq!(out.status.code(), Some(4), "{}", stderr(&out));
    let s = summary(&sum);
    let r = &s["recording"];
    assert!(
        r["error"].as_str().is_some_and(|e| e.contains("No space")),
        "{r}"
    );
    assert!(r["steps_lost"].as_u64().expect("lost") > 0, "{r}");
    assert!(r["batches_lost"].as_u64().expect("batches") > 0, "{r}");
    let warnings = s["warnings"].to_string();
    assert!(warnings.contains("the recording failed"), "{warnings}");
    assert!(
        stdout(&out).contains("recording FAILED"),
        "{}",
        stdout(&out)
    );
    assert_hlogs_complete(&hist);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn histograms_on_a_full_disk_keep_the_summary_and_a_healthy_recording() {
    let Some((out, [rec, _, sum], dir)) = run_with_full("histograms") else {
        return;
    };
    assert_eq!(out.status.code(), Some(4), "{}", stderr(&out));
    let s = summary(&sum);
    assert!(!s["histograms"]["error"].is_null(), "{}", s["histograms"]);
    // The percentiles come from the in-memory totals: complete despite the logs.
    assert_eq!(s["latency"]["step_compute_ns"]["count"], 20000);
    assert_recording_complete(&rec, 20000);
    assert!(
        stdout(&out).contains("histograms FAILED"),
        "{}",
        stdout(&out)
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_summary_on_a_full_disk_keeps_the_terminal_summary_and_the_other_outputs() {
    let Some((out, [rec, hist, _], dir)) = run_with_full("summary") else {
        return;
    };
    assert_eq!(out.status.code(), Some(4), "{}", stderr(&out));
    assert!(
        stdout(&out).contains("rotorhild: 20000 steps"),
        "{}",
        stdout(&out)
    );
    assert!(
        stderr(&out).contains("writing the summary"),
        "{}",
        stderr(&out)
    );
    assert_recording_complete(&rec, 20000);
    assert_hlogs_complete(&hist);
    std::fs::remove_dir_all(dir).ok();
}
