//! The client stays thin: nothing of the simulator in its normal dependencies (the firmware
//! links it; issue 12 part 4). Reads the resolved graph from `cargo metadata`, walks it from
//! `rotorhil-client` over normal (not dev, not build) edges, and fails naming the chain to any
//! forbidden crate. `toml` is forbidden everywhere but under iceoryx2's own crates (iceoryx2
//! 0.10 parses its configuration with it, not optionally).

use std::collections::{BTreeMap, BTreeSet};
use std::process::Command;

use serde_json::Value;

/// What a firmware must not link: the plant and the loop, and the heavy crates they bring.
const FORBIDDEN: [&str; 8] = [
    "rotorhil-plant",
    "rotorhil-rt",
    "rotorhil-iceoryx2",
    "nalgebra",
    "hdrhistogram",
    "blake3",
    "thread-priority",
    "faer",
];

fn metadata() -> Value {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let manifest = concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml");
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--offline", "--locked"])
        .args(["--manifest-path", manifest])
        .output()
        .expect("cargo metadata runs");
    assert!(
        out.status.success(),
        "cargo metadata: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("cargo metadata's JSON")
}

/// The package name of a package id.
fn name_of(packages: &BTreeMap<String, String>, id: &str) -> String {
    packages.get(id).cloned().unwrap_or_else(|| id.to_owned())
}

#[test]
fn the_client_depends_on_nothing_of_the_simulator() {
    let m = metadata();
    let packages: BTreeMap<String, String> = m["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .map(|p| {
            (
                p["id"].as_str().expect("id").to_owned(),
                p["name"].as_str().expect("name").to_owned(),
            )
        })
        .collect();
    // The client's own optional dependencies (`can`) are off by default; the workspace's
    // resolve may enable them for another member, so they are not followed from the root.
    let client = m["packages"]
        .as_array()
        .expect("packages")
        .iter()
        .find(|p| p["name"] == "rotorhil-client")
        .expect("rotorhil-client is a workspace member");
    let features = &client["features"];
    let mut on: BTreeSet<String> = BTreeSet::new();
    let mut todo = vec!["default".to_owned()];
    while let Some(f) = todo.pop() {
        for item in features[&f].as_array().into_iter().flatten() {
            let item = item.as_str().expect("feature item");
            // `dep:x`, `x/feature`, `x?/feature` or another feature's name.
            let name = item.trim_start_matches("dep:");
            let name = name.split('/').next().unwrap_or(name).trim_end_matches('?');
            if on.insert(name.to_owned()) {
                todo.push(name.to_owned());
            }
        }
    }
    let optional_off: BTreeSet<&str> = client["dependencies"]
        .as_array()
        .expect("dependencies")
        .iter()
        .filter(|d| d["optional"] == true)
        .filter_map(|d| d["name"].as_str())
        .filter(|n| !on.contains(*n))
        .collect();
    assert!(
        optional_off.contains("rotorhil-socketcan"),
        "the `can` client end is off by default: {optional_off:?}"
    );
    let nodes: BTreeMap<&str, &Value> = m["resolve"]["nodes"]
        .as_array()
        .expect("resolve")
        .iter()
        .map(|n| (n["id"].as_str().expect("id"), n))
        .collect();
    let root = client["id"].as_str().expect("id");
    let optional_off = &optional_off;
    let packages = &packages;
    // Breadth first over normal edges, remembering how each crate was reached; `enter` says
    // whether to follow a crate's own dependencies.
    let walk = |enter: &dyn Fn(&str) -> bool| {
        let mut via: BTreeMap<String, String> = BTreeMap::new();
        let mut queue = vec![root.to_owned()];
        let mut seen = BTreeSet::from([root.to_owned()]);
        while let Some(id) = queue.pop() {
            if id != root && !enter(&name_of(packages, &id)) {
                continue;
            }
            for dep in nodes[id.as_str()]["deps"].as_array().expect("deps") {
                let normal = dep["dep_kinds"]
                    .as_array()
                    .expect("dep_kinds")
                    .iter()
                    .any(|k| k["kind"].is_null());
                let dep_id = dep["pkg"].as_str().expect("pkg").to_owned();
                let dep_name = name_of(packages, &dep_id);
                if !normal || (id == root && optional_off.contains(dep_name.as_str())) {
                    continue;
                }
                if seen.insert(dep_id.clone()) {
                    via.insert(dep_id.clone(), id.clone());
                    queue.push(dep_id);
                }
            }
        }
        (seen, via)
    };
    let check = |seen: &BTreeSet<String>, via: &BTreeMap<String, String>, bad: &str| {
        if let Some(id) = seen.iter().find(|id| name_of(packages, id) == bad) {
            let mut chain = vec![name_of(packages, id)];
            let mut at = id;
            while let Some(up) = via.get(at) {
                chain.push(name_of(packages, up));
                at = up;
            }
            chain.reverse();
            panic!("rotorhil-client depends on {bad}: {}", chain.join(" -> "));
        }
    };
    let (seen, via) = walk(&|_| true);
    for bad in FORBIDDEN {
        check(&seen, &via, bad);
    }
    // iceoryx2 0.10 itself reads its configuration with `toml` 0.9 (not optional there): the
    // one TOML parser allowed, and only under iceoryx2's own crates.
    let (ours, ours_via) = walk(&|name| !name.starts_with("iceoryx2"));
    check(&ours, &ours_via, "toml");
    let names: BTreeSet<String> = seen.iter().map(|id| name_of(packages, id)).collect();
    // The walk itself works: the crates the client does need are in it.
    for needed in [
        "iceoryx2",
        "rotorhil-protocol",
        "rotorhil-controller",
        "libc",
    ] {
        assert!(names.contains(needed), "{needed} not found: {names:?}");
    }
    eprintln!(
        "rotorhil-client: {} crates in its normal dependencies",
        names.len()
    );
}
