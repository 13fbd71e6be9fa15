//! `rotorhil test` end to end: real daemon runs of the shipped scenarios, a broken controller
//! failing the right checks, `--bless`, `--partition`, and scenario errors.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios")
}

fn rotorhil_test(args: &[&str], out: &Path) -> Output {
    common::daemon();
    Command::new(env!("CARGO_BIN_EXE_rotorhil"))
        .arg("test")
        .args(args)
        .arg("--out")
        .arg(out)
        .env("CI", "1")
        .output()
        .expect("rotorhil runs")
}

fn text(o: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

fn results(out: &Path) -> Vec<rotorhil_bench::result::CaseResult> {
    serde_json::from_str(&std::fs::read_to_string(out.join("results.json")).unwrap()).unwrap()
}

#[test]
fn the_levitate_scenario_passes_every_check() {
    let dir = common::scratch("test-levitate");
    let f = scenarios().join("levitate.toml");
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out"));
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    let r = results(&dir.join("out"));
    assert_eq!(r.len(), 1);
    assert_eq!(r[0].outcome, rotorhil_bench::result::Outcome::Pass, "{t}");
    assert!(r[0].checks.len() >= 8 && r[0].checks.iter().all(|c| c.passed));
    assert!(t.contains("levitate") && t.contains("PASS"), "{t}");
    // Case directories are owner-only.
    use std::os::unix::fs::PermissionsExt;
    let mode = std::fs::metadata(dir.join("out/levitate"))
        .unwrap()
        .permissions()
        .mode();
    assert_eq!(mode & 0o777, 0o700);
}

/// broken-no-kd.toml without its expected_failure declaration.
fn broken_scenario(dir: &Path, declared: bool) -> PathBuf {
    let text = std::fs::read_to_string(scenarios().join("broken-no-kd.toml")).unwrap();
    let ctrl = scenarios().join("controllers/controller-b-no-kd.toml");
    let mut text = text.replace(
        "internal:controllers/controller-b-no-kd.toml",
        &format!("internal:{}", ctrl.display()),
    );
    if !declared {
        text = text
            .lines()
            .filter(|l| !l.starts_with("expected_failure"))
            .collect::<Vec<_>>()
            .join("\n");
    }
    let f = dir.join(if declared {
        "declared.toml"
    } else {
        "broken.toml"
    });
    std::fs::write(&f, text).unwrap();
    f
}

#[test]
fn a_broken_controller_fails_the_right_checks_readably() {
    let dir = common::scratch("test-broken");
    let f = broken_scenario(&dir, false);
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out"));
    let t = text(&o);
    assert!(!o.status.success(), "{t}");
    let r = results(&dir.join("out"));
    assert_eq!(r[0].outcome, rotorhil_bench::result::Outcome::Fail);
    let failed: Vec<&str> = r[0]
        .checks
        .iter()
        .filter(|c| !c.passed)
        .map(|c| c.kind.as_str())
        .collect();
    assert_eq!(failed, ["touchdown_contacts", "iso14839_2_zone"], "{t}");
    // The table says what was measured, against what.
    assert!(t.contains("touchdown contacts in 0–1 s (allowed 0)"), "{t}");
    assert!(t.contains("zone D"), "{t}");
    assert!(t.contains("1 case(s) failed: broken-no-kd"), "{t}");

    // Declared as an expected failure it passes the suite, reported as such.
    let f = broken_scenario(&dir, true);
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out2"));
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    assert!(t.contains("EXPECTED FAIL"), "{t}");
}

#[test]
fn bless_rewrites_the_digest_and_nothing_else() {
    let dir = common::scratch("test-bless");
    let f = dir.join("pin.toml");
    let before = "# A pinned run.\nname = \"pin\"\nduration_s = 0.05\n\n[[check]]\nkind = \"touchdown_contacts\"\nmax_count = 0\n\n[[check]]\nkind = \"sensor_digest\"\nexpected = \"\"  # blessed below\n";
    std::fs::write(&f, before).unwrap();
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out"));
    assert!(
        !o.status.success(),
        "an empty golden digest fails: {}",
        text(&o)
    );
    assert!(text(&o).contains("--bless"));
    let o = rotorhil_test(&[f.to_str().unwrap(), "--bless"], &dir.join("out"));
    assert!(o.status.success(), "{}", text(&o));
    let digest = results(&dir.join("out"))[0].sensor_digest.clone().unwrap();
    let after = std::fs::read_to_string(&f).unwrap();
    assert_eq!(
        after,
        before.replace("expected = \"\"", &format!("expected = \"{digest}\""))
    );
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out"));
    assert!(
        o.status.success(),
        "the blessed digest passes: {}",
        text(&o)
    );
}

#[test]
fn partition_shares_are_disjoint_and_cover_the_cases() {
    let dir = common::scratch("test-partition");
    let f = dir.join("grid.toml");
    std::fs::write(
        &f,
        "name = \"grid\"\nduration_s = 0.02\n[campaign]\nkind = \"grid\"\n[[campaign.parameter]]\nkey = \"plant.noise_seed\"\nvalues = [1, 2, 3, 4]\n[[check]]\nkind = \"touchdown_contacts\"\nmax_count = 0\n",
    )
    .unwrap();
    let mut seen = std::collections::BTreeSet::new();
    for i in 0..2 {
        let out = dir.join(format!("share{i}"));
        let o = rotorhil_test(
            &[f.to_str().unwrap(), "--partition", &format!("{i}/2")],
            &out,
        );
        assert!(o.status.success(), "{}", text(&o));
        for r in results(&out) {
            assert!(seen.insert(r.name.clone()), "{} in two shares", r.name);
        }
    }
    let all: std::collections::BTreeSet<String> = ["grid"]
        .into_iter()
        .map(String::from)
        .chain((1..=4).map(|s| format!("grid[plant.noise_seed={s}]")))
        .collect();
    assert_eq!(seen, all);
}

#[test]
fn a_bad_scenario_is_refused_naming_file_and_key() {
    let dir = common::scratch("test-bad");
    let f = dir.join("bad.toml");
    std::fs::write(
        &f,
        "name = \"bad\"\nduration_s = 1.0\n[[check]]\nkind = \"displacement\"\nsignal = \"amb_z\"\nstat = \"max\"\nlimit_m = 1e-5\n",
    )
    .unwrap();
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out"));
    let t = text(&o);
    assert!(!o.status.success());
    assert!(t.contains("bad.toml") && t.contains("amb_z"), "{t}");
}

#[test]
fn a_timeline_drops_and_relevitates_the_rotor() {
    let dir = common::scratch("test-timeline");
    let f = scenarios().join("drop-relevitate.toml");
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out"));
    assert!(o.status.success(), "{}", text(&o));
    let summary: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("out/drop-relevitate/summary.json")).unwrap(),
    )
    .unwrap();
    // The timeline's events, at their steps; the drop touched down.
    assert_eq!(summary["events"][0]["step"], 6000);
    assert_eq!(summary["events"][1]["step"], 10000);
    assert!(summary["touchdown_contacts"].as_u64().unwrap() > 0);
}

#[test]
fn a_variant_rig_out_of_range_is_refused_naming_the_campaign() {
    let dir = common::scratch("test-variant-range");
    let f = dir.join("v.toml");
    std::fs::write(
        &f,
        "name = \"v\"\nduration_s = 0.02\n[campaign]\nkind = \"grid\"\n[[campaign.parameter]]\nkey = \"bearing.amb.amplifier.bandwidth_hz\"\npercent = [0, 1e9]\n[[check]]\nkind = \"touchdown_contacts\"\nmax_count = 0\n",
    )
    .unwrap();
    let o = rotorhil_test(&[f.to_str().unwrap()], &dir.join("out"));
    let t = text(&o);
    assert!(!o.status.success());
    let r = results(&dir.join("out"));
    let bad = r
        .iter()
        .find(|c| c.name.contains("+1000000000%"))
        .expect("the variant");
    assert_eq!(bad.outcome, rotorhil_bench::result::Outcome::Error);
    let e = bad.error.as_deref().unwrap();
    assert!(
        e.contains("v.toml: campaign") && e.contains("amplifier.bandwidth_hz"),
        "{e}\n{t}"
    );
    // The variant's rig is in its case directory.
    assert!(dir.join("out").read_dir().unwrap().any(|d| d
        .unwrap()
        .path()
        .join("rig.toml")
        .exists()));
}
