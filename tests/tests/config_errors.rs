//! Bad rig files, case by case: each gives its own error, naming the key and the source.
//!
//! Every case starts from the built-in rig file, applies one string replacement, and parses it
//! under the name `bad-rig.toml`.

use std::path::{Path, PathBuf};

use rotorhil_plant::rig::{Rig, RigError, RigSpec, BUILTIN_RIG_TOML, BUILTIN_ROTOR_FILE};
use rotorhil_plant::rotor_file::{parse_rotor_file, RotorFileError};

const SOURCE: &str = "bad-rig.toml";

/// `text` with `from` replaced by `to`: its only occurrence, or with `first_only` the first of
/// several. Asserting the occurrence keeps a case from silently testing the unmodified file.
fn patched(text: &str, from: &str, to: &str, first_only: bool) -> String {
    let occurrences = text.matches(from).count();
    if first_only {
        assert!(occurrences >= 1, "`{from}` is not in the rig file");
        text.replacen(from, to, 1)
    } else {
        assert_eq!(
            occurrences, 1,
            "`{from}` must occur exactly once in the rig file"
        );
        text.replace(from, to)
    }
}

fn builtin_with(from: &str, to: &str) -> String {
    patched(BUILTIN_RIG_TOML, from, to, false)
}

/// Parses `text` as `bad-rig.toml`, which must fail.
fn parse_err(text: &str) -> RigError {
    match RigSpec::parse(text, SOURCE) {
        Ok(_) => panic!("the bad rig file was accepted"),
        Err(e) => e,
    }
}

/// A TOML (syntax or schema) error whose message names the source and contains every needle.
fn assert_toml(err: &RigError, needles: &[&str]) {
    let msg = err.to_string();
    println!("{msg}\n---");
    match err {
        RigError::Toml { source_name, .. } => assert_eq!(source_name, SOURCE),
        other => panic!("expected a Toml error, got {other:?}"),
    }
    assert!(
        msg.contains(SOURCE),
        "message does not name {SOURCE}: {msg}"
    );
    for n in needles {
        assert!(msg.contains(n), "message does not contain `{n}`: {msg}");
    }
}

/// A range error for `key` whose message names the source and the key, and contains every
/// needle.
fn assert_invalid(err: &RigError, key: &str, needles: &[&str]) {
    let msg = err.to_string();
    println!("{msg}\n---");
    match err {
        RigError::Invalid {
            source_name,
            key: k,
            ..
        } => {
            assert_eq!(source_name, SOURCE);
            assert_eq!(*k, key, "wrong key reported: {msg}");
        }
        other => panic!("expected an Invalid error for `{key}`, got {other:?}"),
    }
    assert!(
        msg.contains(SOURCE),
        "message does not name {SOURCE}: {msg}"
    );
    assert!(
        msg.contains(&format!("`{key}`")),
        "message does not name `{key}`: {msg}"
    );
    for n in needles {
        assert!(msg.contains(n), "message does not contain `{n}`: {msg}");
    }
}

#[test]
fn the_builtin_rig_file_parses() {
    RigSpec::parse(BUILTIN_RIG_TOML, SOURCE).expect("the unmodified rig file is valid");
}

#[test]
fn unknown_key_is_a_toml_error_naming_the_key() {
    let text = builtin_with("kxx_n_per_m = 175.0e3", "kxxx_n_per_m = 175.0e3");
    assert_toml(&parse_err(&text), &["kxxx_n_per_m", "unknown field"]);
}

#[test]
fn missing_section_is_a_toml_error_naming_the_section() {
    let start = BUILTIN_RIG_TOML
        .find("[shaft_damping]")
        .expect("[shaft_damping]");
    let end = BUILTIN_RIG_TOML.find("[[bearing]]").expect("[[bearing]]");
    let section = &BUILTIN_RIG_TOML[start..end];
    let text = builtin_with(section, "");
    assert_toml(&parse_err(&text), &["shaft_damping", "missing field"]);
}

#[test]
fn wrong_type_is_a_toml_error_naming_the_key() {
    let text = builtin_with("poisson_ratio = 0.3", "poisson_ratio = \"0.3\"");
    assert_toml(
        &parse_err(&text),
        &["poisson_ratio", "invalid type: string"],
    );
}

#[test]
fn unknown_force_model_is_a_toml_error_naming_the_key_and_the_choices() {
    let text = builtin_with("force_model = \"linear\"", "force_model = \"quadratic\"");
    assert_toml(
        &parse_err(&text),
        &["force_model", "quadratic", "linear", "force_law"],
    );
}

#[test]
fn negative_bushing_stiffness_is_invalid() {
    let text = builtin_with("kxx_n_per_m = 175.0e3", "kxx_n_per_m = -175.0e3");
    // The error names the line of the key in the file.
    let line = 1 + BUILTIN_RIG_TOML[..BUILTIN_RIG_TOML.find("kxx_n_per_m").expect("kxx")]
        .matches('\n')
        .count();
    assert_invalid(
        &parse_err(&text),
        "bearing.bushing.kxx_n_per_m",
        &["-175000", ">= 0", &format!("line {line}:")],
    );
}

#[test]
fn positive_amb_position_stiffness_is_invalid() {
    let text = builtin_with(
        "position_stiffness_n_per_m = -2.1e4",
        "position_stiffness_n_per_m = 2.1e4",
    );
    assert_invalid(
        &parse_err(&text),
        "bearing.amb.position_stiffness_n_per_m",
        &["21000", "< 0"],
    );
}

#[test]
fn nan_amplifier_bandwidth_is_invalid() {
    let text = builtin_with("bandwidth_hz = 1000.0", "bandwidth_hz = nan");
    assert_invalid(
        &parse_err(&text),
        "bearing.amb.amplifier.bandwidth_hz",
        &["NaN", "finite"],
    );
}

#[test]
fn zero_time_step_is_invalid() {
    let text = builtin_with("time_step_ns = 50_000", "time_step_ns = 0");
    assert_invalid(
        &parse_err(&text),
        "rig.time_step_ns",
        &["= 0", "1 ns to 10 ms"],
    );
}

#[test]
fn poisson_ratio_of_0_6_is_invalid() {
    let text = builtin_with("poisson_ratio = 0.3", "poisson_ratio = 0.6");
    assert_invalid(&parse_err(&text), "rig.poisson_ratio", &["0.6", "(0, 0.5)"]);
}

#[test]
fn touchdown_clearance_not_below_the_amb_gap_is_invalid() {
    // Above the 401.55 µm gap, and exactly equal to it.
    for clearance in ["0.5e-3", "401.55e-6"] {
        let text = builtin_with(
            "radial_clearance_m = 0.2e-3",
            &format!("radial_clearance_m = {clearance}"),
        );
        assert_invalid(
            &parse_err(&text),
            "touchdown.amb.radial_clearance_m",
            &["bearing.amb.nominal_gap_m", "0.00040155"],
        );
    }
}

#[test]
fn bias_current_above_the_current_limit_is_invalid() {
    let text = builtin_with("bias_current_a = 0.5", "bias_current_a = 3.5");
    assert_invalid(
        &parse_err(&text),
        "bearing.amb.bias_current_a",
        &["3.5", "bearing.amb.amplifier.current_limit_a = 3"],
    );
}

#[test]
fn zero_adc_bits_is_invalid_for_each_sensor() {
    // The first `adc_bits = 16` is sensor amb_x, the last disk_y.
    let amb = patched(BUILTIN_RIG_TOML, "adc_bits = 16", "adc_bits = 0", true);
    assert_invalid(&parse_err(&amb), "sensor.amb_x.adc_bits", &["1 to 32 bits"]);
    let disk = BUILTIN_RIG_TOML
        .rsplit_once("adc_bits = 16")
        .map(|(head, tail)| format!("{head}adc_bits = 0{tail}"))
        .expect("adc_bits");
    assert_invalid(
        &parse_err(&disk),
        "sensor.disk_y.adc_bits",
        &["1 to 32 bits"],
    );
}

#[test]
fn station_beyond_the_rotor_is_invalid() {
    let rotor = parse_rotor_file(BUILTIN_ROTOR_FILE, "r.txt").expect("built-in rotor file");
    assert_eq!(rotor.stations.len(), 30);
    for (station, value) in [("station = 31", "31"), ("station = 0", "0")] {
        let text = patched(BUILTIN_RIG_TOML, "station = 26", station, true);
        let spec = RigSpec::parse(&text, SOURCE).expect("station numbers are checked later");
        let err = Rig::from_parts(SOURCE.to_owned(), spec, rotor.clone())
            .expect_err("a station outside the rotor must be rejected");
        assert_invalid(
            &err,
            "sensor.amb_x.station",
            &[&format!("= {value}:"), "1..=30", "r.txt"],
        );
    }
}

#[test]
fn missing_rig_file_is_an_io_error_naming_the_path() {
    let dir = TempDir::new("missing");
    let path = dir.path().join("no-such-rig.toml");
    let err = Rig::load(&path).expect_err("a missing file cannot load");
    let msg = err.to_string();
    println!("{msg}");
    match &err {
        RigError::Io { path: p, source } => {
            assert_eq!(p, &path);
            assert_eq!(source.kind(), std::io::ErrorKind::NotFound);
        }
        other => panic!("expected an Io error, got {other:?}"),
    }
    assert!(
        msg.contains(&path.display().to_string()),
        "message does not name {}: {msg}",
        path.display()
    );
}

#[test]
fn corrupted_rotor_file_is_a_rotor_error_with_path_line_and_column() {
    let dir = TempDir::new("corrupt-rotor");
    let rig_path = dir.path().join("rig.toml");
    let rotor_path = dir.path().join("rk4-rotor.txt");
    std::fs::write(&rig_path, BUILTIN_RIG_TOML).expect("write rig file");
    // Line 19 is the disk station; its first field (column 1) is the added mass.
    assert_eq!(
        BUILTIN_ROTOR_FILE.lines().nth(18).map(|l| &l[..6]),
        Some("1.8301")
    );
    let corrupted = patched(BUILTIN_ROTOR_FILE, "1.8301", "1.8x01", false);
    std::fs::write(&rotor_path, corrupted).expect("write rotor file");

    // The pristine copy loads, so the failure below is the corruption alone.
    std::fs::write(dir.path().join("ok-rotor.txt"), BUILTIN_ROTOR_FILE).expect("write");
    let ok_rig = dir.path().join("ok-rig.toml");
    std::fs::write(
        &ok_rig,
        builtin_with(
            "rotor_file = \"rk4-rotor.txt\"",
            "rotor_file = \"ok-rotor.txt\"",
        ),
    )
    .expect("write");
    Rig::load(&ok_rig).expect("the uncorrupted copy loads");

    let err = Rig::load(&rig_path).expect_err("a corrupted rotor file cannot load");
    let msg = err.to_string();
    println!("{msg}");
    match &err {
        RigError::Rotor { source_name, error } => {
            assert_eq!(source_name, &rig_path.display().to_string());
            match error {
                RotorFileError::Parse {
                    source_name,
                    line,
                    column,
                    ..
                } => {
                    assert_eq!(source_name, &rotor_path.display().to_string());
                    assert_eq!((*line, *column), (19, 1));
                }
                other => panic!("expected a rotor parse error, got {other:?}"),
            }
        }
        other => panic!("expected a Rotor error, got {other:?}"),
    }
    let located = format!("{}:19:1:", rotor_path.display());
    assert!(
        msg.contains(&located),
        "message does not contain `{located}`: {msg}"
    );
    assert!(
        msg.contains(&rig_path.display().to_string()),
        "message does not name the rig file: {msg}"
    );
    assert!(
        msg.contains("1.8x01"),
        "message does not quote the field: {msg}"
    );
}

#[test]
fn missing_rotor_file_is_a_rotor_io_error() {
    let dir = TempDir::new("missing-rotor");
    let rig_path = dir.path().join("rig.toml");
    std::fs::write(&rig_path, BUILTIN_RIG_TOML).expect("write rig file");
    let err = Rig::load(&rig_path).expect_err("the rotor file is missing");
    let msg = err.to_string();
    println!("{msg}");
    let rotor_path = dir.path().join("rk4-rotor.txt");
    match &err {
        RigError::Rotor {
            error: RotorFileError::Io { path, .. },
            ..
        } => assert_eq!(path, &rotor_path),
        other => panic!("expected a Rotor Io error, got {other:?}"),
    }
    assert!(
        msg.contains(&rotor_path.display().to_string()),
        "message does not name the rotor path: {msg}"
    );
}

/// A fresh directory under the system temp dir, removed on drop (also when a test fails).
struct TempDir(PathBuf);

impl TempDir {
    fn new(tag: &str) -> Self {
        let nanos = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        let path = std::env::temp_dir().join(format!(
            "rotorhil-config-errors-{tag}-{}-{nanos}",
            std::process::id()
        ));
        std::fs::create_dir_all(&path).expect("create temp dir");
        TempDir(path)
    }

    fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}
