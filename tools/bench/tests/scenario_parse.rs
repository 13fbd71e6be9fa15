//! Scenario files: every error names the file and the key.

use std::path::Path;

use rotorhil_bench::scenario::{Controller, Scenario, Transport};

fn parse(text: &str) -> anyhow::Result<Scenario> {
    Scenario::parse(text, Path::new("suite/s.toml"))
}

fn err(text: &str) -> String {
    format!("{:#}", parse(text).expect_err("refused"))
}

const MINIMAL: &str = "name = \"x\"\nduration_s = 1.0\n";

#[test]
fn a_minimal_scenario_gets_the_defaults() {
    let s = parse(MINIMAL).unwrap();
    assert_eq!(s.controller, Controller::Internal("B".into()));
    assert_eq!(s.transport, Transport::Iceoryx2);
    assert_eq!(s.input_delay_steps, 1);
    assert_eq!(s.speed_rpm, 0.0);
    assert!(s.rig.is_none() && s.checks.is_empty() && !s.has_timeline);
}

#[test]
fn an_unknown_top_level_key_is_named_with_the_file() {
    let e = err("name = \"x\"\nduration_s = 1.0\nspeed = 3\n");
    assert!(e.contains("suite/s.toml") && e.contains("speed"), "{e}");
}

#[test]
fn an_unknown_key_in_a_check_is_named() {
    let e = err(&format!(
        "{MINIMAL}[[check]]\nkind = \"touchdown_contacts\"\nmax_contacts = 0\n"
    ));
    assert!(
        e.contains("suite/s.toml") && e.contains("max_contacts"),
        "{e}"
    );
}

#[test]
fn an_unknown_check_kind_is_named() {
    let e = err(&format!("{MINIMAL}[[check]]\nkind = \"wobble\"\n"));
    assert!(e.contains("suite/s.toml") && e.contains("wobble"), "{e}");
}

#[test]
fn a_window_outside_the_run_names_the_check_and_key() {
    let e = err(&format!(
        "{MINIMAL}[[check]]\nkind = \"displacement\"\nsignal = \"amb_x\"\nstat = \"max\"\nfrom_s = 2.0\nlimit_m = 1e-5\n"
    ));
    assert!(e.contains("suite/s.toml: check[0].from_s"), "{e}");
}

#[test]
fn bad_values_name_their_keys() {
    for (text, key) in [
        ("name = \"x\"\nduration_s = -1.0\n", "duration_s"),
        ("name = \"x y\"\nduration_s = 1.0\n", "name"),
        (
            "name = \"x\"\nduration_s = 1.0\ncontroller = \"B\"\n",
            "controller",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\ncontroller = { external = [] }\n",
            "controller.external",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\ntransport = \"can0\"\n",
            "transport",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\ntransport = \"socketcan:vcan0\"\n",
            "transport",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\nexpected_failure = \" \"\n",
            "expected_failure",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\n[[timeline]]\nat_s = 5.0\nevent = \"set_speed\"\n",
            "timeline[0].at_s",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\n[[check]]\nkind = \"iso14839_2_zone\"\nzone = \"E\"\n",
            "check[0].zone",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\n[[check]]\nkind = \"sensor_digest\"\nexpected = \"abc\"\n",
            "check[0].expected",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\n[campaign]\nkind = \"random\"\n[[campaign.parameter]]\nkey = \"bearing.amb.bias_current_a\"\nspread_percent = 5\n",
            "campaign.draws",
        ),
        (
            "name = \"x\"\nduration_s = 1.0\n[campaign]\nkind = \"grid\"\n[[campaign.parameter]]\nkey = \"k\"\npercent = [1]\nvalues = [2]\n",
            "campaign.parameter[0].percent",
        ),
    ] {
        let e = err(text);
        assert!(
            e.contains(&format!("suite/s.toml: {key}")) || (e.contains("suite/s.toml") && e.contains(key)),
            "{key}: {e}"
        );
    }
}

#[test]
fn relative_paths_are_relative_to_the_scenario() {
    let s = parse(
        "name = \"x\"\nduration_s = 1.0\nrig = \"rigs/r.toml\"\ncontroller = \"internal:c/k.toml\"\n",
    )
    .unwrap();
    assert_eq!(s.rig.as_deref(), Some(Path::new("suite/rigs/r.toml")));
    assert_eq!(s.controller, Controller::Internal("suite/c/k.toml".into()));
}

#[test]
fn an_external_controller_is_a_command_line() {
    let s = parse(
        "name = \"x\"\nduration_s = 1.0\ncontroller.external = [\"rotorhil-ctrl\", \"--controller\", \"B\"]\ntransport = \"socketcan:vcan0\"\n",
    )
    .unwrap();
    assert_eq!(
        s.controller,
        Controller::External(vec![
            "rotorhil-ctrl".into(),
            "--controller".into(),
            "B".into()
        ])
    );
    assert_eq!(s.transport, Transport::SocketCan("socketcan:vcan0".into()));
}

#[test]
fn the_shipped_scenarios_parse() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/scenarios");
    let files = rotorhil_bench::cases::scenario_files(&[dir]).unwrap();
    assert!(files.len() >= 3);
    for f in files {
        Scenario::load(&f).unwrap_or_else(|e| panic!("{e:#}"));
    }
}

#[test]
fn a_b2_scenario_is_a_reference_one_and_keeps_its_name_for_external_runs() {
    let b2 = parse("name = \"x\"\nduration_s = 1.0\ncontroller = \"internal:B2\"\n").unwrap();
    assert_eq!(b2.controller, Controller::Internal("B2".into()));
    let ext = b2
        .with_overrides(
            Some("external:rotorhil-ctrl --controller {controller}"),
            None,
        )
        .unwrap();
    assert_eq!(ext.reference_controller.as_deref(), Some("B2"));
    assert_eq!(ext.describe_controller(), "rotorhil-ctrl --controller B2");
    // A scenario of controller A keeps it, and a scenario that names no built-in has none.
    let a = parse("name = \"x\"\nduration_s = 1.0\ncontroller = \"internal:A\"\n").unwrap();
    let a = a
        .with_overrides(Some("external:fw {controller}"), None)
        .unwrap();
    assert_eq!(a.controller, Controller::Internal("A".into()));
    let e = err("name = \"x\"\nduration_s = 1.0\ncontroller = \"internal:\"\n");
    assert!(e.contains("internal:B2"), "{e}");
}
