//! `rotorhil dbc [--rig FILE] [--out FILE]`: the DBC of a rig's CAN frames (protocol 2), generated
//! from its manifest by `rotorhil_protocol::dbc`: signal names are the manifest's channel
//! names, the classic and packed factors its converter steps, the ranges its converter and
//! amplifier limits. `config/rotorhil.dbc` is this command's output for the built-in rig; a
//! test fails while it differs (`ROTORHIL_BLESS=1 cargo test -p rotorhil dbc` rewrites it).

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use rotorhil_plant::rig::Rig;

#[derive(Debug, Clone, Args)]
pub struct DbcArgs {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, visible_alias = "config", value_name = "FILE")]
    pub rig: Option<PathBuf>,
    /// Write the DBC here instead of to standard output.
    #[arg(
        short = 'o',
        long = "out",
        visible_alias = "output",
        value_name = "FILE"
    )]
    pub output: Option<PathBuf>,
}

/// The DBC of the rig `rig` (the built-in one without).
pub fn dbc_of(rig: Option<&std::path::Path>) -> anyhow::Result<String> {
    let rig = Rig::builtin_or_load(rig).context("loading the rig")?;
    Ok(rotorhil_protocol::dbc::dbc(
        &rotorhil_plant::manifest::manifest(&rig),
    ))
}

pub fn run(out: &mut String, args: &DbcArgs) -> anyhow::Result<()> {
    let text = dbc_of(args.rig.as_deref())?;
    match &args.output {
        Some(path) => std::fs::write(path, text)
            .with_context(|| format!("--out {}: writing the DBC", path.display()))?,
        None => out.push_str(&text),
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_checked_in_dbc_is_the_generated_one_for_the_builtin_rig() {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rotorhil.dbc");
        let generated = dbc_of(None).expect("generates");
        if std::env::var_os("ROTORHIL_BLESS").is_some() {
            std::fs::write(path, &generated).expect("write the DBC");
        }
        let checked_in = std::fs::read_to_string(path).expect("read the DBC");
        assert!(
            checked_in == generated,
            "config/rotorhil.dbc is stale: regenerate it with `ROTORHIL_BLESS=1 cargo test -p rotorhil dbc` (or `rotorhil dbc --out config/rotorhil.dbc`)"
        );
        // It names the built-in rig's channels.
        for name in [
            " amb_x :",
            " disk_y :",
            " coil_current_amb_x :",
            " current_amb_y :",
        ] {
            assert!(checked_in.contains(name), "{name}");
        }
    }

    #[test]
    fn the_two_amb_rig_gets_its_own_channels_and_two_fd_parts() {
        let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rk4-two-amb.toml");
        let text = dbc_of(Some(std::path::Path::new(rig))).expect("generates");
        for name in [
            " amb2_y :",
            " current_amb2_x :",
            " SENSOR_FD_1:",
            " SENSOR_2:",
            " CURRENT_1:",
        ] {
            assert!(text.contains(name), "{name}");
        }
        assert!(
            !text.contains(" SENSOR_FD_2:"),
            "6 + 4 + 1 values fit two frames"
        );
    }

    /// cantools (CI installs it; skipped without, unless `CI` is set) reads the checked-in
    /// file and decodes a real CAN FD step and command of the built-in rig by the manifest's
    /// channel names, bit for bit.
    #[test]
    fn cantools_decodes_real_frames_of_the_builtin_rig_with_the_checked_in_dbc() {
        use rotorhil_protocol::can::{encode_command, encode_sensors, Layout};
        use rotorhil_protocol::v2;
        let have = std::process::Command::new("python3")
            .args(["-c", "import cantools"])
            .output()
            .is_ok_and(|o| o.status.success());
        if !have {
            assert!(
                std::env::var_os("CI").is_none(),
                "CI is set but python3 has no cantools (pip install cantools)"
            );
            eprintln!("skipped: python3 has no cantools (pip install cantools)");
            return;
        }
        let m = rotorhil_plant::manifest::manifest(&Rig::builtin().expect("rig"));
        let mut f = v2::SensorFrame {
            step: 70_001,
            sensor_count: m.sensor_count,
            axis_count: m.axis_count,
            speed_rad_per_s: 209.4,
            ..v2::SensorFrame::default()
        };
        for i in 0..usize::from(m.sensor_count) {
            f.sensor_code[i] = 41 * i as i32 - 100;
            f.sensor_m[i] = f64::from(f.sensor_code[i]) * m.sensors[i].metres_per_code;
        }
        f.coil_current_a[..2].copy_from_slice(&[0.1234, -1.0]);
        let sensors = encode_sensors(Layout::Fd, &f, &[]);
        let command = encode_command(
            Layout::Fd,
            &v2::CommandFrame::new(70_001, &[0.5678, -0.25], 0),
        );
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        let script = r#"
import sys, cantools
db = cantools.database.load_file(sys.argv[1])
for arg in sys.argv[2:]:
    i, d = arg.split(":")
    for k, v in sorted(db.decode_message(int(i), bytes.fromhex(d), decode_choices=False).items()):
        print(k, repr(float(v)))
"#;
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rotorhil.dbc");
        let out = std::process::Command::new("python3")
            .args(["-c", script, path])
            .arg(format!(
                "{}:{}",
                sensors.payloads[0].id,
                hex(sensors.payloads[0].bytes())
            ))
            .arg(format!(
                "{}:{}",
                command.payloads[0].id,
                hex(command.payloads[0].bytes())
            ))
            .output()
            .expect("python3 runs");
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        assert!(
            out.status.success(),
            "{text}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let value = |name: &str| -> f64 {
            text.lines()
                .find_map(|l| l.strip_prefix(&format!("{name} ")))
                .unwrap_or_else(|| panic!("no {name}: {text}"))
                .parse()
                .expect("float")
        };
        assert_eq!(
            (sensors.count, value("parts"), value("step")),
            (1, 1.0, 70_001.0)
        );
        for (i, name) in ["amb_x", "amb_y", "disk_x", "disk_y"]
            .into_iter()
            .enumerate()
        {
            assert_eq!(value(name).to_bits(), f.sensor_m[i].to_bits(), "{name}");
        }
        assert_eq!(value("coil_current_amb_y"), -1.0);
        assert_eq!(value("current_amb_x").to_bits(), 0.5678f64.to_bits());
        assert_eq!(value("axis_count"), 2.0);
    }

    #[test]
    fn out_writes_the_rigs_dbc_to_the_file_and_nothing_to_stdout() {
        let dir = std::env::temp_dir().join(format!("rotorhil-dbc-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("two-amb.dbc");
        let rig = concat!(env!("CARGO_MANIFEST_DIR"), "/../../config/rk4-two-amb.toml");
        let mut out = String::new();
        let args = DbcArgs {
            rig: Some(rig.into()),
            output: Some(path.clone()),
        };
        run(&mut out, &args).expect("writes");
        assert!(out.is_empty(), "{out}");
        let written = std::fs::read_to_string(&path).expect("the DBC");
        assert_eq!(
            written,
            dbc_of(Some(std::path::Path::new(rig))).expect("DBC")
        );
        let bad = DbcArgs {
            rig: None,
            output: Some(dir.join("no/such/dir/x.dbc")),
        };
        let e = run(&mut out, &bad).expect_err("refused").to_string();
        assert!(e.contains("--out") && e.contains("x.dbc"), "{e}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn a_bad_rig_file_is_an_error_naming_it() {
        let e = dbc_of(Some(std::path::Path::new("/nonexistent/rig.toml")))
            .expect_err("refused")
            .to_string();
        assert!(e.contains("loading the rig"), "{e}");
    }
}
