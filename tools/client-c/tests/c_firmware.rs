//! The C firmware (`examples/firmware.c`), compiled with the system C compiler against this
//! crate's static library, run against a real `rotorhild` over iceoryx2: it must give the
//! digest of the daemon's internal controller B.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// The tests start daemons and busy controllers: one at a time (a 2-core machine).
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

const MANIFEST_DIR: &str = env!("CARGO_MANIFEST_DIR");

/// The profile directory this test was built into (`target/debug`, or
/// `target/<triple>/<profile>`): the parent of the `deps` directory holding this test binary.
fn profile_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary's path");
    exe.ancestors()
        .find(|a| a.file_name().is_some_and(|n| n == "deps"))
        .and_then(Path::parent)
        .unwrap_or_else(|| panic!("{} is not inside a deps directory", exe.display()))
        .to_path_buf()
}

/// This crate's static library, which cargo built for these tests: the uplifted
/// `<profile>/librotorhil_client_c.a` or a hashed `deps/librotorhil_client_c-*.a`, whichever is
/// newest.
fn static_lib() -> PathBuf {
    let profile = profile_dir();
    let mut candidates = vec![profile.join("librotorhil_client_c.a")];
    if let Ok(entries) = std::fs::read_dir(profile.join("deps")) {
        candidates.extend(
            entries
                .filter_map(Result::ok)
                .map(|e| e.path())
                .filter(|p| {
                    p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("librotorhil_client_c") && n.ends_with(".a"))
                }),
        );
    }
    candidates
        .into_iter()
        .filter_map(|p| Some((std::fs::metadata(&p).ok()?.modified().ok()?, p)))
        .max()
        .map(|(_, p)| p)
        .unwrap_or_else(|| {
            panic!(
                "no librotorhil_client_c.a in {} or its deps/ (cargo test builds it)",
                profile.display()
            )
        })
}

/// `rotorhild` is built into the same directory by `cargo test --workspace` (another package's
/// binary: cargo gives no variable for it).
fn daemon_bin() -> PathBuf {
    let p = profile_dir().join("rotorhild");
    assert!(
        p.exists(),
        "{} is missing: build it first (cargo build -p rotorhild, or cargo test --workspace)",
        p.display()
    );
    p
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("rotorhil-client-c-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// The system libraries the static library needs
/// (`cargo rustc -p rotorhil-client-c --lib -- --print native-static-libs`).
const NATIVE_LIBS: [&str; 7] = [
    "-lgcc_s",
    "-lutil",
    "-lrt",
    "-lpthread",
    "-lm",
    "-ldl",
    "-lc",
];

/// Compiles `examples/firmware.c` into `dir`, failing with the compiler's output.
fn compile_firmware(dir: &Path) -> PathBuf {
    let manifest = Path::new(MANIFEST_DIR);
    let out = dir.join("firmware");
    let compiler = std::env::var("CC").unwrap_or_else(|_| "cc".into());
    let mut cc = Command::new(&compiler);
    cc.args([
        "-O2",
        "-std=c11",
        "-Wall",
        "-Wextra",
        "-Werror",
        "-pedantic",
    ])
    .arg(format!(
        "-I{}",
        manifest.join("../../plugins/protocol/include").display()
    ))
    .arg(format!("-I{}", manifest.join("include").display()))
    .arg(manifest.join("examples/firmware.c"))
    .arg(static_lib())
    .args(NATIVE_LIBS)
    .arg("-o")
    .arg(&out);
    let result = cc
        .output()
        .unwrap_or_else(|e| panic!("{compiler} does not start: {e}"));
    assert!(
        result.status.success(),
        "{cc:?} failed:\n{}{}",
        String::from_utf8_lossy(&result.stdout),
        String::from_utf8_lossy(&result.stderr)
    );
    out
}

fn internal_digest(steps: &str, dir: &Path) -> String {
    let out = Command::new(daemon_bin())
        .args(["--mode", "lockstep", "--steps", steps, "--quiet"])
        .arg("--control-socket")
        .arg(dir.join("internal.sock"))
        .output()
        .expect("rotorhild runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    text.split("sensor_digest ")
        .nth(1)
        .unwrap_or_else(|| panic!("no digest in {text:?}"))
        .split_whitespace()
        .next()
        .expect("a digest")
        .to_owned()
}

#[test]
fn the_c_firmware_over_shared_memory_gives_the_internal_digest() {
    let _serial = serial();
    let dir = scratch("digest");
    let firmware = compile_firmware(&dir);
    let internal = internal_digest("20000", &dir);
    // Each wait mode on both ends (None: the firmware's default, hybrid): the same bits.
    for (i, wait) in [None, Some("block"), Some("spin"), Some("hybrid:20us")]
        .into_iter()
        .enumerate()
    {
        let prefix = format!("rhctest{}d{i}", std::process::id());
        let mut daemon = Command::new(daemon_bin());
        daemon
            .args(["--mode", "lockstep", "--controller", "external"])
            .args(["--steps", "20000", "--quiet", "--iceoryx2-prefix", &prefix])
            .arg("--control-socket")
            .arg(dir.join("ctl.sock"))
            .arg("--summary-json")
            .arg(dir.join("s.json"))
            .stdout(Stdio::null());
        let mut fw = Command::new(&firmware);
        fw.arg(&prefix).stderr(Stdio::piped());
        if let Some(w) = wait {
            daemon.args(["--wait", w]);
            fw.arg(w);
        }
        let mut daemon = daemon.spawn().expect("rotorhild starts");
        let fw = fw.spawn().expect("the firmware starts");
        assert!(
            daemon.wait().expect("rotorhild exits").success(),
            "{wait:?}"
        );
        let out = fw.wait_with_output().expect("the firmware exits");
        let err = String::from_utf8_lossy(&out.stderr).to_string();
        assert!(out.status.success(), "firmware {wait:?}: {err}");
        assert!(err.contains("firmware.c: answered 20000 frames"), "{err}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("s.json")).expect("summary"))
                .expect("JSON");
        assert_eq!(
            summary["sensor_digest"].as_str().expect("a digest"),
            internal,
            "{wait:?}"
        );
        assert_eq!(summary["late_commands"], 0, "{wait:?}");
    }
    std::fs::remove_dir_all(dir).ok();
}

/// The same firmware, unchanged, on the second built-in rig (two AMBs, four current axes, six
/// sensors) with B2: one axis controller per manifest axis, each from its own section, so the
/// run is the daemon's own `internal:B2` run bit for bit.
#[test]
fn the_c_firmware_runs_the_two_amb_rig_with_b2_and_gives_the_internal_digest() {
    let _serial = serial();
    let dir = scratch("two-amb");
    let firmware = compile_firmware(&dir);
    let rig = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/rk4-two-amb.toml");
    let run = |controller: &str, prefix: &str, summary: &str| {
        Command::new(daemon_bin())
            .arg("--config")
            .arg(&rig)
            .args(["--mode", "lockstep", "--controller", controller])
            .args(["--steps", "20000", "--quiet", "--iceoryx2-prefix", prefix])
            .arg("--control-socket")
            .arg(dir.join(format!("{summary}.sock")))
            .arg("--summary-json")
            .arg(dir.join(summary))
            .stdout(Stdio::null())
            .spawn()
            .expect("rotorhild starts")
    };
    let read = |summary: &str| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(dir.join(summary)).expect("summary"))
            .expect("JSON")
    };
    let internal_prefix = format!("rhctest{}2ai", std::process::id());
    assert!(run("internal:B2", &internal_prefix, "internal.json")
        .wait()
        .expect("rotorhild exits")
        .success());

    let prefix = format!("rhctest{}2ae", std::process::id());
    let mut daemon = run("external", &prefix, "external.json");
    let fw = Command::new(&firmware)
        .args([prefix.as_str(), "hybrid", "rk4-two-amb", "B2"])
        .stderr(Stdio::piped())
        .spawn()
        .expect("the firmware starts");
    assert!(daemon.wait().expect("rotorhild exits").success());
    let out = fw.wait_with_output().expect("the firmware exits");
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{err}");
    assert!(err.contains("firmware.c: answered 20000 frames"), "{err}");
    assert!(err.contains("rig rk4-two-amb, 6 sensors, 4 axes"), "{err}");
    let (internal, external) = (read("internal.json"), read("external.json"));
    assert_eq!(
        external["sensor_digest"], internal["sensor_digest"],
        "{external}\n{internal}"
    );
    assert_eq!(external["late_commands"], 0, "{external}");
    assert_eq!(external["touchdown_contacts"], 0, "{external}");
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn the_c_firmware_refuses_a_bad_wait_mode_naming_it() {
    let _serial = serial();
    let dir = scratch("badwait");
    let firmware = compile_firmware(&dir);
    let out = Command::new(&firmware)
        .args(["rhctestnone", "hybrid:0us"])
        .output()
        .expect("the firmware runs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("rotorhil_wait_parse: wait mode \"hybrid:0us\": "),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
