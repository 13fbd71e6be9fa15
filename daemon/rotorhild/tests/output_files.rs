//! `--record`, `--summary-json` and `--histograms` never write through a symbolic link, and
//! what they create is the run's own: files 0600, directories 0700.

mod support;

use std::os::unix::fs::symlink;

use support::*;

#[test]
fn a_symlink_at_any_output_path_is_refused_and_its_target_unchanged() {
    let dir = scratch("symlinks");
    let target = dir.join("precious");
    std::fs::write(&target, "not the run's").expect("target");
    let hist = dir.join("hist");
    std::fs::create_dir(&hist).expect("hist dir");
    symlink(&target, hist.join("step_compute_ns.hlog")).expect("hlog symlink");
    let link = dir.join("link");
    symlink(&target, &link).expect("symlink");
    let dir_link = dir.join("dir-link");
    symlink(&dir, &dir_link).expect("dir symlink");
    let l = link.to_str().expect("utf8");
    let base = ["--mode", "lockstep", "--steps", "200"];
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["--record", l], "--record"),
        (vec!["--summary-json", l], "--summary-json"),
        (
            vec!["--histograms", hist.to_str().expect("utf8")],
            "--histograms (a .hlog)",
        ),
        (
            vec!["--histograms", dir_link.to_str().expect("utf8")],
            "--histograms (the dir)",
        ),
    ];
    for (extra, what) in cases {
        let mut args = base.to_vec();
        args.extend(extra);
        let out = run_in(&dir, &args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(1), "{what}: {err}");
        assert!(err.contains("symbolic link"), "{what}: {err}");
        assert_eq!(
            std::fs::read_to_string(&target).expect("target"),
            "not the run's",
            "{what} wrote through the link"
        );
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn outputs_are_created_owner_only_and_replace_our_own_files() {
    let dir = scratch("modes");
    let (rec, sum, hist) = (dir.join("r.mcap"), dir.join("s.json"), dir.join("h"));
    // An earlier run's summary, world-readable: replaced, and made 0600.
    std::fs::write(&sum, "old").expect("old summary");
    let out = run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "500",
            "--record",
            rec.to_str().expect("utf8"),
            "--summary-json",
            sum.to_str().expect("utf8"),
            "--histograms",
            hist.to_str().expect("utf8"),
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(mode_of(&rec), 0o600);
    assert_eq!(mode_of(&sum), 0o600);
    assert_eq!(mode_of(&hist), 0o700);
    for e in std::fs::read_dir(&hist).expect("hist") {
        assert_eq!(mode_of(&e.expect("entry").path()), 0o600);
    }
    assert_eq!(summary(&sum)["steps"], 500);
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn another_users_file_is_never_written() {
    if !nix::unistd::geteuid().is_root() {
        eprintln!("skipped: needs root to give a file to another user");
        return;
    }
    let dir = scratch("other-user");
    let theirs = dir.join("theirs.json");
    std::fs::write(&theirs, "theirs").expect("file");
    std::os::unix::fs::chown(&theirs, Some(65534), Some(65534)).expect("chown");
    let out = run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "100",
            "--summary-json",
            theirs.to_str().expect("utf8"),
        ],
    );
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("owned by uid 65534"), "{err}");
    assert_eq!(std::fs::read_to_string(&theirs).expect("file"), "theirs");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn a_summary_into_a_missing_directory_is_refused_before_the_run() {
    let dir = scratch("missing-dir");
    let sum = dir.join("no-such-dir").join("s.json");
    let out = run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "100",
            "--summary-json",
            sum.to_str().expect("utf8"),
        ],
    );
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains("does not exist"), "{err}");
    assert!(
        !stdout(&out).contains("steps ("),
        "the run started: {}",
        stdout(&out)
    );
    std::fs::remove_dir_all(dir).ok();
}
