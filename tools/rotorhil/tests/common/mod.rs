//! What the `rotorhil` tests that also run the daemon share.

use std::path::PathBuf;

/// `rotorhild`, built beside `rotorhil` (`cargo test --workspace` builds both).
pub fn daemon() -> PathBuf {
    let p = PathBuf::from(env!("CARGO_BIN_EXE_rotorhil")).with_file_name("rotorhild");
    assert!(
        p.exists(),
        "{} is missing: build the workspace first (cargo test --workspace does)",
        p.display()
    );
    p
}

/// A fresh directory for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorhil-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}
