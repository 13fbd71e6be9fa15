//! Rig files with numbers far off their values, generated from `config/rk4-amb.toml`: each is
//! either refused with an error naming the key, or builds a plant that runs 2000 lockstep steps
//! with controller B without a panic and with a finite state. Before the ranges, 16 of 1708
//! such files passed validation and then panicked or went NaN at the first step (issue 9).

use proptest::prelude::*;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::{Rig, RigError, RigSpec, BUILTIN_RIG_TOML, BUILTIN_ROTOR_FILE};
use rotorhil_plant::rotor_file::{parse_rotor_file, ParseErrorKind, RotorFileError};
use rotorhil_rt::controller_bridge::reference_controller;
use rotorhil_rt::lockstep::{run_lockstep, InternalController, LockstepOptions};

/// Every `key = number` line of the rig file: (line index, the number as written).
fn numeric_lines() -> Vec<(usize, String)> {
    BUILTIN_RIG_TOML
        .lines()
        .enumerate()
        .filter_map(|(i, line)| {
            let (key, value) = line.split_once(" = ")?;
            let value = value.trim();
            (!key.starts_with('#') && value.replace('_', "").parse::<f64>().is_ok())
                .then(|| (i, value.to_owned()))
        })
        .collect()
}

/// The `m`-th mutation of a number: scaled by 10^k (`m` < 5, the most likely, so that many
/// rigs pass and run), the extremes, its negative, zero.
fn mutated(original: &str, m: usize, k: i32) -> String {
    let m = m.saturating_sub(4);
    let plain = original.replace('_', "");
    let integer = plain.parse::<i64>().ok();
    let v: f64 = plain.parse().expect("a number");
    match (m, integer) {
        (0, Some(n)) => format!("{}", (n as f64 * 10f64.powi(k)).round() as i64),
        (0, None) => format!("{:e}", v * 10f64.powi(k)),
        (1, _) => "1e308".into(),
        (2, _) => "1e-300".into(),
        (3, _) => "inf".into(),
        (4, _) => "1e309".into(), // overflows to infinity as it is read
        (5, Some(n)) => format!("{}", -n),
        (5, None) => format!("{:e}", -v),
        (6, Some(_)) => "0".into(),
        (6, None) => "0.0".into(),
        (7, _) => "-1e308".into(),
        (_, Some(_)) => "9223372036854775807".into(),
        (_, None) => "nan".into(),
    }
}

fn with_numbers(changes: &[(usize, String)]) -> String {
    let mut lines: Vec<String> = BUILTIN_RIG_TOML.lines().map(str::to_owned).collect();
    for (i, value) in changes {
        let (key, _) = lines[*i].split_once(" = ").expect("a key line");
        lines[*i] = format!("{key} = {value}");
    }
    lines.join("\n")
}

/// Refused (Err) or run: then 2000 steps with controller B stay finite, or stop at a reported
/// plant fault.
fn check(text: &str) -> Result<(), String> {
    let spec = RigSpec::parse(text, "mutated.toml").map_err(|e| e.to_string())?;
    let rotor = parse_rotor_file(BUILTIN_ROTOR_FILE, "rotor").expect("built-in rotor");
    let rig = Rig::from_parts("mutated.toml".into(), spec, rotor).map_err(|e| e.to_string())?;
    let plant = Plant::new(&rig, false).map_err(|e| format!("plant: {e}"))?;
    let controller = ControllerSpec::resolve("B").expect("built-in B");
    let max = rig.max_control_current_a();
    let c = reference_controller(&controller, plant.step_s, max)
        .map_err(|e| format!("controller: {e}"))?;
    let mut source = InternalController::new(c, &rotorhil_plant::manifest::manifest(&rig))
        .expect("the RK-4 manifest has both axes");
    let mut state = plant.initial_state(3000.0 * RAD_PER_S_PER_RPM);
    let options = LockstepOptions {
        steps: 2000,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: max,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let out = run_lockstep(&plant, &mut state, &mut source, &options, &mut |_, _| {});
    // A value in range can still make an unstable plant (a position stiffness of −2.1e8 N/m,
    // 10⁴× the rig's, outruns the touchdown contact): the loop must then report it as a plant
    // fault at the step it diverged and stop there, never step on with NaN or panic.
    match &out.plant_fault {
        Some(f) => {
            assert_eq!(out.steps, f.step + 1, "the run stops at the fault:\n{text}");
            assert!(out.steps < 2000 || f.step == 1999, "{text}");
        }
        None => {
            assert_eq!(out.steps, 2000);
            assert!(state.x.iter().all(|v| v.is_finite()), "{text}");
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 160, ..ProptestConfig::default() })]

    #[test]
    fn a_mutated_rig_is_refused_or_runs_finite(
        picks in prop::collection::vec((any::<prop::sample::Index>(), 0usize..14, -6i32..=6), 1..=2)
    ) {
        let fields = numeric_lines();
        let changes: Vec<(usize, String)> = picks
            .iter()
            .map(|(i, m, k)| {
                let (line, value) = &fields[i.index(fields.len())];
                (*line, mutated(value, *m, *k))
            })
            .collect();
        let text = with_numbers(&changes);
        if let Err(e) = check(&text) {
            // A refusal names the file.
            prop_assert!(e.contains("mutated.toml") || e.starts_with("plant") || e.starts_with("controller"), "{e}");
        }
    }
}

#[test]
fn every_number_of_the_rig_file_is_refused_at_1e308_and_at_minus_1e308() {
    // 1e308 is above every range (no quantity of a rig is that large), and so is its negative
    // below; each refusal names the file, the key and the allowed range.
    for (line, _) in numeric_lines() {
        for big in ["1e308", "-1e308"] {
            let text = with_numbers(&[(line, big.into())]);
            let key = BUILTIN_RIG_TOML
                .lines()
                .nth(line)
                .and_then(|l| l.split_once(" = "))
                .map(|(k, _)| k.to_owned())
                .expect("key");
            match RigSpec::parse(&text, "mutated.toml") {
                Err(RigError::Invalid {
                    key: k, expected, ..
                }) => {
                    assert!(k.ends_with(&key), "{k} vs {key}");
                    assert!(expected.contains("expected"), "{expected}");
                }
                Err(RigError::Toml { message, .. }) => {
                    // Integer keys: 1e308 is not an integer.
                    assert!(message.contains(&key), "{message}");
                }
                other => panic!("{key} = {big} accepted: {other:?}"),
            }
        }
    }
}

#[test]
fn a_refused_number_is_told_with_file_key_value_and_range() {
    let text = BUILTIN_RIG_TOML.replace("bandwidth_hz = 1000.0", "bandwidth_hz = 1e300");
    let msg = RigSpec::parse(&text, "my-rig.toml")
        .expect_err("out of range")
        .to_string();
    for needle in [
        "my-rig.toml",
        "`bearing.amb.amplifier.bandwidth_hz`",
        "1e300",
        "[1, 1e6]",
        "PWM",
    ] {
        assert!(msg.contains(needle), "{msg} lacks {needle}");
    }
}

#[test]
fn the_builtin_rig_and_controllers_still_load() {
    Rig::builtin().expect("built-in rig");
    for c in ["A", "B"] {
        ControllerSpec::resolve(c).expect("built-in controller");
    }
}

#[test]
fn controller_gains_and_filters_have_ranges() {
    let b = rotorhil_plant::controller_spec::BUILTIN_CONTROLLER_B;
    for (from, to, key) in [
        ("kp_a_per_um = 88.0", "kp_a_per_um = 1e300", "kp_a_per_um"),
        ("lowpass_hz = 1500.0", "lowpass_hz = 1e-300", "lowpass_hz"),
        (
            "notch_damping_ratio = 0.2",
            "notch_damping_ratio = 1e6",
            "notch_damping_ratio",
        ),
        ("total_gain = 1.0e-4", "total_gain = 1e308", "total_gain"),
    ] {
        let text = b.replacen(from, to, 1);
        let msg = ControllerSpec::parse(&text, "c.toml")
            .expect_err(to)
            .to_string();
        assert!(
            msg.contains("c.toml") && msg.contains(key) && msg.contains("expected"),
            "{msg}"
        );
    }
}

fn rotor_error(text: &str) -> ParseErrorKind {
    match parse_rotor_file(text, "r.txt") {
        Err(RotorFileError::Parse { kind, .. }) => kind,
        other => panic!("expected a parse error, got {other:?}"),
    }
}

#[test]
fn rotor_files_are_limited_in_stations_and_values() {
    // 10⁶ stations was a 32 TB allocation; now line 3 is refused before anything is read.
    let many = BUILTIN_ROTOR_FILE.replacen("\n30\n", "\n1000000\n", 1);
    assert!(matches!(
        rotor_error(&many),
        ParseErrorKind::TooManyStations {
            found: 1_000_000,
            max: 1000
        }
    ));
    // Ip of 1e308 lb·in² passed before and overflowed the plant.
    let ip = BUILTIN_ROTOR_FILE.replacen("2.0589", "1e308", 1);
    match rotor_error(&ip) {
        ParseErrorKind::OutOfRange {
            field,
            value,
            expected,
        } => {
            assert!(
                field.contains("Ip") && value == 1e308 && expected.contains("1e8"),
                "{expected}"
            );
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn devices_and_huge_files_are_refused_as_rotor_rig_and_controller_files() {
    use rotorhil_plant::rotor_file::load_rotor_file;
    let e = load_rotor_file(std::path::Path::new("/dev/zero"))
        .expect_err("a device")
        .to_string();
    assert!(
        e.contains("/dev/zero") && e.contains("not a regular file"),
        "{e}"
    );
    let e = Rig::load(std::path::Path::new("/dev/zero"))
        .expect_err("a device")
        .to_string();
    assert!(
        e.contains("/dev/zero") && e.contains("not a regular file"),
        "{e}"
    );
    let e = ControllerSpec::resolve("/dev/zero")
        .expect_err("a device")
        .to_string();
    assert!(
        e.contains("/dev/zero") && e.contains("not a regular file"),
        "{e}"
    );
    let dir = std::env::temp_dir().join(format!("rotorhil-ranges-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let big = dir.join("big.txt");
    let f = std::fs::File::create(&big).expect("file");
    f.set_len(17 << 20).expect("a sparse 17 MiB file");
    let e = load_rotor_file(&big).expect_err("too big").to_string();
    assert!(e.contains("big.txt") && e.contains("16 MiB"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn an_in_range_but_unstable_rig_stops_at_a_reported_plant_fault() {
    // Found by the proptest above: a position stiffness of −2.1e8 N/m is inside its range
    // (−1e9 to 0) but no touchdown contact holds it; the run must end at a plant fault.
    let line = BUILTIN_RIG_TOML
        .lines()
        .position(|l| l.starts_with("position_stiffness_n_per_m"))
        .expect("the key");
    let text = with_numbers(&[(line, "-2.1e8".into())]);
    let spec = RigSpec::parse(&text, "mutated.toml").expect("in range");
    let rotor = parse_rotor_file(BUILTIN_ROTOR_FILE, "rotor").expect("built-in rotor");
    let rig = Rig::from_parts("mutated.toml".into(), spec, rotor).expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let max = rig.max_control_current_a();
    let controller = ControllerSpec::resolve("B").expect("built-in B");
    let c = reference_controller(&controller, plant.step_s, max).expect("controller");
    let mut state = plant.initial_state(0.0);
    let options = LockstepOptions {
        steps: 2000,
        input_delay_steps: 1,
        events: Vec::new(),
        max_current_a: max,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let out = run_lockstep(
        &plant,
        &mut state,
        &mut InternalController::new(c, &rotorhil_plant::manifest::manifest(&rig))
            .expect("the RK-4 manifest has both axes"),
        &options,
        &mut |_, _| {},
    );
    let fault = out.plant_fault.expect("a plant fault");
    assert_eq!(out.steps, fault.step + 1);
    assert!(
        fault.detail.contains("diverged") || fault.detail.contains("overflows"),
        "{}",
        fault.detail
    );
    check(&text).expect("the proptest's check accepts it");
}
