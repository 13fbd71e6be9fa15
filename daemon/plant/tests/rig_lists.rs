//! The rig file's lists against hostile input: counts beyond what a frame carries, duplicate
//! names, references to missing parts, the first form of the file, absurd numbers. Each is a
//! clear error naming the file and the key (and the line where it has one), never a panic.

use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::modes::modes;
use rotorhil_plant::rig::{Rig, RigSpec, BUILTIN_RIG_TOML, BUILTIN_ROTOR_FILE};
use rotorhil_plant::rotor_file::parse_rotor_file;

const SOURCE: &str = "hostile.toml";

fn err(text: &str) -> String {
    RigSpec::parse(text, SOURCE)
        .expect_err("must be refused")
        .to_string()
}

fn sensor(name: &str, station: usize) -> String {
    format!("\n[[sensor]]\nname = \"{name}\"\nstation = {station}\nangle_deg = 0.0\ngain = 1.0\noffset_m = 0.0\nnoise_rms_m = 0.0\nadc_bits = 16\nadc_range_m = 1.0e-3\n")
}

#[test]
fn more_sensors_than_a_frame_carries_are_refused_naming_the_limit() {
    let mut text = BUILTIN_RIG_TOML.to_owned();
    for i in 0..13 {
        text.push_str(&sensor(&format!("extra{i}"), 14));
    }
    let e = err(&text);
    assert!(
        e.contains(SOURCE) && e.contains("17 entries") && e.contains("MAX_SENSORS"),
        "{e}"
    );
}

#[test]
fn a_million_bearings_are_refused_without_a_panic() {
    let one = "\n[[bearing]]\nname = \"b\"\nkind = \"linear\"\nstation = 2\nkxx_n_per_m = 1.0\nkyy_n_per_m = 1.0\ncxx_n_s_per_m = 0.0\ncyy_n_s_per_m = 0.0\n";
    let text = format!("{BUILTIN_RIG_TOML}{}", one.repeat(1_000_000));
    let e = err(&text);
    assert!(e.contains("`bearing`") && e.contains("at most 64"), "{e}");
}

#[test]
fn more_amb_axes_than_a_frame_carries_are_refused() {
    let text = BUILTIN_RIG_TOML.replace(
        "axis_angles_deg = [0.0, 90.0]\nsensors = [\"amb_x\", \"amb_y\"]",
        "axis_angles_deg = [0.0, 90.0, 0.0, 90.0, 0.0, 90.0, 0.0, 90.0, 45.0]\nsensors = [\"amb_x\", \"amb_y\", \"disk_x\", \"disk_y\", \"a\", \"b\", \"c\", \"d\", \"e\"]",
    );
    let e = err(&text);
    assert!(e.contains("9 AMB axes") && e.contains("MAX_AXES"), "{e}");
}

#[test]
fn duplicate_names_are_refused() {
    let text = format!("{BUILTIN_RIG_TOML}{}", sensor("disk_x", 14));
    let e = err(&text);
    assert!(
        e.contains("sensor.disk_x.name") && e.contains("twice"),
        "{e}"
    );
}

#[test]
fn an_amb_naming_a_missing_sensor_is_refused() {
    let text = BUILTIN_RIG_TOML.replace(
        "sensors = [\"amb_x\", \"amb_y\"]",
        "sensors = [\"amb_x\", \"amb_z\"]",
    );
    let e = err(&text);
    assert!(
        e.contains("bearing.amb.sensors[1]") && e.contains("amb_z") && e.contains("disk_x"),
        "{e}"
    );
}

#[test]
fn a_touchdown_of_a_missing_bearing_is_refused() {
    let text = BUILTIN_RIG_TOML.replace("bearing = \"amb\"", "bearing = \"amb9\"");
    let e = err(&text);
    assert!(
        e.contains("touchdown[0].bearing") && e.contains("amb9"),
        "{e}"
    );
}

#[test]
fn a_sensor_at_a_missing_station_is_refused_with_its_line() {
    let text = format!("{BUILTIN_RIG_TOML}{}", sensor("far", 99));
    let spec = RigSpec::parse(&text, SOURCE).expect("stations are checked against the rotor");
    let rotor = parse_rotor_file(BUILTIN_ROTOR_FILE, "rotor").expect("rotor");
    let e = Rig::from_parts(SOURCE.into(), spec, rotor)
        .expect_err("station 99")
        .to_string();
    assert!(
        e.contains("sensor.far.station") && e.contains("1..=30"),
        "{e}"
    );
    // Through a file, the error has the key's line.
    let dir = std::env::temp_dir().join(format!("rig-lists-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(dir.join("rk4-rotor.txt"), BUILTIN_ROTOR_FILE).expect("rotor");
    let path = dir.join("rig.toml");
    std::fs::write(&path, &text).expect("rig");
    let e = Rig::load(&path).expect_err("station 99").to_string();
    let line = text
        .lines()
        .position(|l| l == "station = 99")
        .expect("line")
        + 1;
    assert!(e.contains(&format!("line {line}:")), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn absurd_numbers_and_names_are_refused() {
    for (from, to, needle) in [
        (
            "kxy_n_per_m = 0.0",
            "kxy_n_per_m = 1e300",
            "bearing.bushing.kxy_n_per_m",
        ),
        (
            "angle_deg = 90.0",
            "angle_deg = nan",
            "sensor.amb_y.angle_deg",
        ),
        ("name = \"disk_x\"", "name = \"disk x\"", "sensor[2].name"),
        (
            "name = \"bushing\"",
            &format!("name = \"{}\"", "b".repeat(25)),
            "bearing[0].name",
        ),
        (
            "phase_deg = 0.0",
            "phase_deg = 1e9",
            "unbalance.disk.phase_deg",
        ),
    ] {
        let e = err(&BUILTIN_RIG_TOML.replacen(from, to, 1));
        assert!(e.contains(needle) && e.contains(SOURCE), "{from}: {e}");
    }
}

#[test]
fn the_first_form_of_the_rig_file_is_refused_with_how_to_convert() {
    let old = "[rig]\nname = \"rk4\"\n\n[bushing]\nstation = 2\nstiffness_x_n_per_m = 175.0e3\n\n[amb]\nforce_station = 28\n";
    let e = err(old);
    assert!(
        e.contains(SOURCE)
            && e.contains("`[bushing]`, line 4")
            && e.contains("kind = \"linear\"")
            && e.contains("docs/rig-file.md"),
        "{e}"
    );
    let e = err("[rig]\nname = \"x\"\n[sensors.amb]\nstation = 26\n");
    assert!(e.contains("`[sensors]`") && e.contains("amb_x"), "{e}");
}

#[test]
fn a_rotor_table_in_the_rig_file_gives_the_rotor_files_modes() {
    // The RK-4 rotor file written as a [rotor] table (SI units): the same free-free model,
    // so the same open-loop modes to 1e-9.
    let builtin = Rig::builtin().expect("rig");
    let mut table = String::from("\n[rotor]\n");
    for s in &builtin.rotor.stations {
        table.push_str(&format!(
            "[[rotor.station]]\nelement_length_m = {:e}\nouter_diameter_m = {:e}\ninner_diameter_m = {:e}\nyoungs_modulus_pa = {:e}\ndensity_kg_per_m3 = {:e}\nadded_mass_kg = {:e}\nadded_polar_inertia_kg_m2 = {:e}\nadded_transverse_inertia_kg_m2 = {:e}\n",
            s.element_length_m, s.outer_diameter_m, s.inner_diameter_m, s.youngs_modulus_pa,
            s.density_kg_per_m3, s.added_mass_kg, s.added_polar_inertia_kg_m2, s.added_transverse_inertia_kg_m2
        ));
    }
    let text = BUILTIN_RIG_TOML.replace("rotor_file = \"rk4-rotor.txt\"\n", "") + &table;
    let dir = std::env::temp_dir().join(format!("rig-table-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let path = dir.join("rig.toml");
    std::fs::write(&path, &text).expect("rig");
    let rig = Rig::load(&path).expect("the rig with a rotor table");
    std::fs::remove_dir_all(&dir).ok();
    assert_eq!(rig.rotor.stations.len(), 30);
    let m = |r: &Rig| {
        let mech = MechanicalModel::finite_element(r, Supports::Supported, false).expect("fe");
        modes(&Lti::open_loop(&mech, r).expect("open"), 0.0).expect("modes")
    };
    for (a, b) in m(&rig).iter().zip(m(&builtin).iter()) {
        assert!((a.frequency_hz - b.frequency_hz).abs() <= 1e-9 * b.frequency_hz.abs().max(1.0));
    }
    // Both or neither rotor: refused naming rig.rotor_file.
    let both = format!("{BUILTIN_RIG_TOML}{table}");
    std::fs::create_dir_all(&dir).expect("dir");
    std::fs::write(&path, &both).expect("rig");
    std::fs::write(dir.join("rk4-rotor.txt"), BUILTIN_ROTOR_FILE).expect("rotor");
    let e = Rig::load(&path).expect_err("two rotors").to_string();
    std::fs::remove_dir_all(&dir).ok();
    assert!(
        e.contains("rig.rotor_file") && e.contains("exactly one rotor"),
        "{e}"
    );
}

#[test]
fn campaign_keys_find_their_line() {
    use rotorhil_plant::rig_keys::line_of_key;
    let line = |needle: &str| {
        BUILTIN_RIG_TOML
            .lines()
            .position(|l| l == needle)
            .map(|i| i + 1)
    };
    assert_eq!(
        line_of_key(BUILTIN_RIG_TOML, "bearing.amb.bias_current_a"),
        line("bias_current_a = 0.5")
    );
    assert_eq!(
        line_of_key(BUILTIN_RIG_TOML, "bearing.amb.amplifier.bandwidth_hz"),
        line("bandwidth_hz = 1000.0")
    );
    assert_eq!(
        line_of_key(BUILTIN_RIG_TOML, "touchdown.amb.station"),
        line("station = 28").map(|_| {
            BUILTIN_RIG_TOML
                .lines()
                .enumerate()
                .filter(|(_, l)| *l == "station = 28")
                .map(|(i, _)| i + 1)
                .last()
                .expect("td")
        })
    );
    assert_eq!(line_of_key(BUILTIN_RIG_TOML, "sensor.nope.gain"), None);
    assert_eq!(
        line_of_key(BUILTIN_RIG_TOML, "sensor[2].name"),
        line("name = \"disk_x\"")
    );
    // Every number the bounds list has a line in the file.
    let spec = RigSpec::parse(BUILTIN_RIG_TOML, SOURCE).expect("rig");
    for (key, _, _) in spec.number_bounds() {
        assert!(line_of_key(BUILTIN_RIG_TOML, &key).is_some(), "{key}");
    }
}
