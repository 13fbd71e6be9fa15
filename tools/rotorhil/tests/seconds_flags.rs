//! Float-seconds flags of `rotorhil` subcommands are checked where they are parsed: `1e300`,
//! `inf` or `NaN` seconds are refused naming the flag, instead of a run that never ends.

use std::process::Command;

#[test]
fn absurd_seconds_are_refused_naming_the_flag() {
    for (args, flag) in [
        (["simulate", "--settle-s", "1e300"], "--settle-s"),
        (["simulate", "--record-s", "inf"], "--record-s"),
        (
            ["simulate", "--accel-rpm-per-s", "1e-300"],
            "--accel-rpm-per-s",
        ),
        (["sweep", "--settle-s", "NaN"], "--settle-s"),
        (["sweep", "--measure-s", "1e300"], "--measure-s"),
    ] {
        let out = Command::new(env!("CARGO_BIN_EXE_rotorhil"))
            .args(args)
            .output()
            .expect("rotorhil runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{args:?}: {err}");
        assert!(err.contains(flag), "{args:?}: {err}");
    }
}
