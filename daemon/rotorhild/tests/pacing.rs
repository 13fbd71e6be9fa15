//! `--pacing spin|sleep|auto` as a user meets it: a bad value is refused by name, the bare
//! loop runs with each pacing and reports which one ran (and why) in its summary and on
//! stderr. Wake-up figures are measured by tools/bench-pacing.sh, never asserted here.

mod support;

use support::*;

#[test]
fn an_unknown_pacing_is_refused_naming_the_value_and_the_choices() {
    let dir = scratch("pacing-bad");
    let out = run_in(&dir, &["--pacing", "busy", "--steps", "10"]);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("--pacing"), "{err}");
    assert!(
        err.contains("`busy`: expected spin, sleep or auto"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_bare_loop_runs_each_pacing_and_says_which_ran() {
    let dir = scratch("pacing-bare");
    for pacing in ["spin", "sleep", "auto"] {
        let sum = dir.join(format!("{pacing}.json"));
        let out = daemon()
            .args([
                "--bare-loop",
                "--steps",
                "2000",
                "--pacing",
                pacing,
                "--summary-json",
            ])
            .arg(&sum)
            .output()
            .expect("runs");
        let err = stderr(&out);
        assert!(out.status.success(), "{pacing}: {err}");
        let s = summary(&sum);
        assert_eq!(s["mode"], "bare_loop");
        assert_eq!(s["steps"], 2000, "{s}");
        assert_eq!(s["wake_lateness_ns"]["count"], 2000, "{s}");
        let ran = s["pacing"].as_str().expect("pacing").to_owned();
        let reason = s["pacing_reason"].as_str().expect("reason");
        match pacing {
            "auto" => {
                assert!(ran == "spin" || ran == "sleep", "{s}");
                assert!(reason.contains("(auto: "), "{reason}");
            }
            explicit => {
                assert_eq!(ran, explicit);
                assert!(
                    reason.contains(&format!("(--pacing {explicit})")),
                    "{reason}"
                );
            }
        }
        assert!(
            err.contains(&format!("rotorhild: pacing: {reason}")),
            "{err}"
        );
        assert!(
            stdout(&out).starts_with(&format!("bare loop ({ran}): 2000 deadlines")),
            "{}",
            stdout(&out)
        );
        assert!(s["missed_deadlines"].as_u64().expect("missed") <= 2000);
    }
    std::fs::remove_dir_all(dir).ok();
}
