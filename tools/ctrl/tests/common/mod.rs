//! What the iceoryx2 process tests share: the binaries, one test at a time, per-process
//! prefixes and scratch directories. Each test file uses the part it needs.
#![allow(dead_code)]

use std::path::PathBuf;

/// Daemons and busy controllers, one test at a time (a 2-core machine).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

pub fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

pub fn ctrl_bin() -> PathBuf {
    PathBuf::from(env!("CARGO_BIN_EXE_rotorhil-ctrl"))
}

/// `rotorhild`, built beside `rotorhil-ctrl` (another package's binary).
pub fn daemon_bin() -> PathBuf {
    let p = ctrl_bin().with_file_name("rotorhild");
    assert!(
        p.exists(),
        "{} is missing: cargo build -p rotorhild (or cargo test --workspace)",
        p.display()
    );
    p
}

/// An iceoryx2 prefix of this test process: `<tag><pid><name>`.
pub fn prefix(tag: &str, name: &str) -> String {
    format!("{tag}{}{name}", std::process::id())
}

/// A scratch directory of this test process: `rotorhil-<tag>-<pid>-<name>`.
pub fn scratch(tag: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorhil-{tag}-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}
