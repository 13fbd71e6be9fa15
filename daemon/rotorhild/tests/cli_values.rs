//! Absurd numeric flags are refused before anything starts, with a message naming the flag
//! (exit 2, clap's usage error), never a panic (exit 101).

mod support;

use support::*;

#[test]
fn absurd_numbers_are_refused_naming_the_flag() {
    let dir = scratch("cli-values");
    let cases: &[(&[&str], &str)] = &[
        (&["--connect-timeout-s", "inf"], "--connect-timeout-s"),
        (&["--connect-timeout-s=-1"], "--connect-timeout-s"),
        (&["--connect-timeout-s", "0"], "--connect-timeout-s"),
        (&["--wait-timeout-s", "1e300"], "--wait-timeout-s"),
        (&["--wait-timeout-s", "NaN"], "--wait-timeout-s"),
        (&["--wait-timeout-s", "0"], "--wait-timeout-s"),
        (&["--sweep-dwell-s", "1e300"], "--sweep-dwell-s"),
        (&["--sweep-dwell-s=-inf"], "--sweep-dwell-s"),
        (&["--duration", "0s"], "--duration"),
        (&["--duration", "100000000000s"], "--duration"),
        (&["--duration", "18446744073709551615s"], "--duration"),
        (&["--steps", "0"], "--steps"),
        (&["--steps", "18446744073709551615"], "--steps"),
        (&["--speed-rpm", "inf"], "--speed-rpm"),
        (&["--speed-rpm", "NaN"], "--speed-rpm"),
        (&["--speed-rpm=-5"], "--speed-rpm"),
        (&["--cpu", "100000"], "--cpu"),
        (&["--cpu=-1"], "--cpu"),
        (&["--can-bitrate", "0"], "--can-bitrate"),
        (&["--can-bitrate", "inf"], "--can-bitrate"),
        (&["--can-data-bitrate", "NaN"], "--can-data-bitrate"),
        (&["--spin-us", "18446744073709551615"], "--spin-us"),
        (&["--fifo-priority", "200"], "--fifo-priority"),
    ];
    for (args, flag) in cases {
        let out = run_in(&dir, args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(
            err.contains(flag),
            "{args:?}: the message does not name {flag}: {err}"
        );
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn an_external_run_with_an_infinite_wait_is_refused_not_a_panic() {
    // The case of the issue: `--connect-timeout-s inf` with an external controller panicked in
    // Duration::from_secs_f64.
    let dir = scratch("cli-external");
    let out = run_in(
        &dir,
        &[
            "--controller",
            "external",
            "--mode",
            "lockstep",
            "--connect-timeout-s",
            "inf",
        ],
    );
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn sensible_values_still_run() {
    let dir = scratch("cli-ok");
    let out = run_in(
        &dir,
        &[
            "--mode",
            "lockstep",
            "--steps",
            "100",
            "--wait-timeout-s",
            "0.5",
            "--connect-timeout-s",
            "0.001",
            "--speed-rpm",
            "0",
        ],
    );
    assert!(out.status.success(), "{}", stderr(&out));
    std::fs::remove_dir_all(dir).ok();
}
