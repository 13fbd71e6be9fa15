//! `rotorhil latency report` on a crafted `.hlog` (a 200-byte line whose histogram header
//! claims a 4 GiB payload) and `rotorhil export` on a recording whose chunk length claims
//! exabytes: a clear error naming the file (and the line), in a process whose address space
//! is limited to 1 GiB (`ulimit -v`), where the allocations the files ask for would fail.
//! Also `export --out` refuses to write through a symlink and creates its file 0600.

use std::process::{Command, Output};

mod common;
use common::scratch;

/// `rotorhil ARGS` with at most 1 GiB of address space.
fn limited(args: &[&str]) -> Output {
    Command::new("sh")
        .arg("-c")
        .arg("ulimit -v 1048576 && exec \"$0\" \"$@\"")
        .arg(env!("CARGO_BIN_EXE_rotorhil"))
        .args(args)
        .output()
        .expect("runs")
}

fn base64(bytes: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut out = String::new();
    for c in bytes.chunks(3) {
        let n = (u32::from(c[0]) << 16)
            | (u32::from(*c.get(1).unwrap_or(&0)) << 8)
            | u32::from(*c.get(2).unwrap_or(&0));
        for i in 0..4 {
            if i <= c.len() {
                out.push(A[(n >> (18 - 6 * i) & 63) as usize] as char);
            } else {
                out.push('=');
            }
        }
    }
    out
}

#[test]
fn a_crafted_hlog_line_is_an_error_naming_file_and_line() {
    let dir = scratch("hlog-limits");
    let file = dir.join("step_compute_ns.hlog");
    // V2: cookie, payload length u32::MAX, offset, 3 digits, 1 .. 10 s, ratio 1.0.
    let mut h = Vec::new();
    h.extend(0x1c84_9313u32.to_be_bytes());
    h.extend(u32::MAX.to_be_bytes());
    h.extend(0u32.to_be_bytes());
    h.extend(3u32.to_be_bytes());
    h.extend(1u64.to_be_bytes());
    h.extend(10_000_000_000u64.to_be_bytes());
    h.extend(1.0f64.to_be_bytes());
    h.extend([0u8; 64]);
    let line = format!("0.000,1.000,1.000,{}\n", base64(&h));
    assert!(line.len() < 200, "{}", line.len());
    std::fs::write(&file, format!("#[StartTime: 1.000 (s)]\n{line}")).expect("write");
    let out = limited(&["latency", "report", file.to_str().expect("utf8")]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains(&format!("{}: line 2: interval 1:", file.display()))
            && err.contains("payload"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}

#[test]
fn export_refuses_a_corrupt_length_and_a_symlinked_output() {
    use std::os::unix::fs::PermissionsExt;
    let dir = scratch("export-limits");
    let file = dir.join("r.mcap");
    let daemon = common::daemon();
    let ran = Command::new(daemon)
        .args(["--mode", "lockstep", "--steps", "3000", "--quiet"])
        .arg("--record")
        .arg(&file)
        .arg("--control-socket")
        .arg(dir.join("c.sock"))
        .output()
        .expect("rotorhild runs");
    assert!(
        ran.status.success(),
        "{}",
        String::from_utf8_lossy(&ran.stderr)
    );
    let f = file.to_str().expect("utf8");

    // Owner-only, and never through a symlink.
    let csv = dir.join("out.csv");
    let out = limited(&["export", f, "--csv", "--out", csv.to_str().expect("utf8")]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mode = std::fs::metadata(&csv).expect("csv").permissions().mode() & 0o777;
    assert_eq!(mode, 0o600);
    assert_eq!(
        std::fs::read_to_string(&csv).expect("csv").lines().count(),
        3001
    );
    let target = dir.join("not-ours.txt");
    std::fs::write(&target, "keep\n").expect("write");
    let link = dir.join("link.csv");
    std::os::unix::fs::symlink(&target, &link).expect("symlink");
    let out = limited(&["export", f, "--csv", "--out", link.to_str().expect("utf8")]);
    assert!(!out.status.success());
    assert_eq!(std::fs::read_to_string(&target).expect("target"), "keep\n");

    // The first chunk's length claims exabytes.
    let mut bytes = std::fs::read(&file).expect("recording");
    let chunk = (8..bytes.len())
        .find(|&i| {
            bytes[i] == 0x06
                && u64::from_le_bytes(bytes[i + 1..i + 9].try_into().expect("8"))
                    < bytes.len() as u64
        })
        .expect("a chunk");
    bytes[chunk + 1..chunk + 9].copy_from_slice(&(u64::MAX / 8).to_le_bytes());
    let bad = dir.join("bad.mcap");
    std::fs::write(&bad, bytes).expect("write");
    let out = limited(&["export", bad.to_str().expect("utf8"), "--csv"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains(&bad.display().to_string()) && err.contains("corrupt") && err.contains("byte"),
        "{err}"
    );
    std::fs::remove_dir_all(dir).ok();
}
