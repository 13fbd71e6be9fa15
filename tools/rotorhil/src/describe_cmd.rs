//! `rotorhil describe [--json]`: the protocol-2 manifest of a rig — what every channel of the
//! daemon's frames is (name, station, kind, direction, converter scaling, axis links, current
//! limits) and the manifest id the frames carry. A controller author reads this instead of
//! assuming a channel layout.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use rotorhil_plant::rig::Rig;
use rotorhil_protocol::v2::{name_str, Manifest, KIND_AXIAL, KIND_RADIAL, NO_INDEX};
use rotorhil_rt::manifest_json::ManifestJson;

#[derive(Debug, Clone, Args)]
pub struct DescribeArgs {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, visible_alias = "config", value_name = "FILE")]
    pub rig: Option<PathBuf>,
    /// The manifest as JSON (the form recordings carry) instead of a table.
    #[arg(long)]
    pub json: bool,
}

pub fn run(out: &mut String, args: &DescribeArgs) -> anyhow::Result<()> {
    let rig = Rig::builtin_or_load(args.rig.as_deref()).context("loading the rig")?;
    let m = rotorhil_plant::manifest::manifest(&rig);
    if args.json {
        let text = serde_json::to_string_pretty(&ManifestJson::of(&m))?;
        writeln!(out, "{text}")?;
    } else {
        table(out, &m, &rig.source)?;
    }
    Ok(())
}

fn kind(k: u8) -> &'static str {
    match k {
        KIND_RADIAL => "radial",
        KIND_AXIAL => "axial",
        _ => "?",
    }
}

/// The name of entry `i` of `names`, or `-` for no link.
fn linked<'a>(i: u8, names: &[&'a str]) -> &'a str {
    if i == NO_INDEX {
        "-"
    } else {
        names.get(usize::from(i)).copied().unwrap_or("?")
    }
}

fn table(out: &mut String, m: &Manifest, source: &str) -> std::fmt::Result {
    let sensors: Vec<&str> = m.sensors().iter().map(|c| name_str(&c.name)).collect();
    let axes: Vec<&str> = m.axes().iter().map(|a| name_str(&a.name)).collect();
    writeln!(
        out,
        "rig {} ({source}): manifest id {:#010x}, protocol {}, step {} ns",
        m.rig_name(),
        m.id,
        m.version,
        m.step_ns
    )?;
    writeln!(out, "{} sensor channels (frame order):", m.sensors().len())?;
    writeln!(
        out,
        "  {:>2}  {:<24} {:>7}  {:<6} {:>9}  {:>4}  {:>14}  {:>10}  {:<10}",
        "#", "name", "station", "kind", "angle_deg", "bits", "m_per_code", "range_um", "axis"
    )?;
    for (i, c) in m.sensors().iter().enumerate() {
        writeln!(
            out,
            "  {i:>2}  {:<24} {:>7}  {:<6} {:>9.1}  {:>4}  {:>14.6e}  {:>10.1}  {:<10}",
            sensors[i],
            c.station,
            kind(c.kind),
            c.angle_rad.to_degrees(),
            c.adc_bits,
            c.metres_per_code,
            c.range_m * 1e6,
            linked(c.axis, &axes)
        )?;
    }
    writeln!(out, "{} current axes (frame order):", m.axes().len())?;
    writeln!(
        out,
        "  {:>2}  {:<24} {:>7}  {:<6} {:>9}  {:>7}  {:>15}  {:<10}",
        "#", "name", "station", "kind", "angle_deg", "bearing", "current_limit_a", "sensor"
    )?;
    for (i, a) in m.axes().iter().enumerate() {
        writeln!(
            out,
            "  {i:>2}  {:<24} {:>7}  {:<6} {:>9.1}  {:>7}  {:>15.3}  {:<10}",
            axes[i],
            a.station,
            kind(a.kind),
            a.angle_rad.to_degrees(),
            a.bearing,
            a.current_limit_a,
            linked(a.sensor, &sensors)
        )?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_builtin_rig_is_described_channel_by_channel() {
        let mut out = String::new();
        run(
            &mut out,
            &DescribeArgs {
                rig: None,
                json: false,
            },
        )
        .expect("describe");
        for name in ["amb_x", "amb_y", "disk_x", "disk_y"] {
            assert!(out.contains(name), "{out}");
        }
        let rig = Rig::builtin().expect("rig");
        let id = rotorhil_plant::manifest::manifest(&rig).id;
        assert!(out.contains(&format!("{id:#010x}")), "{out}");
        assert!(
            out.contains("4 sensor channels") && out.contains("2 current axes"),
            "{out}"
        );
        let mut json = String::new();
        run(
            &mut json,
            &DescribeArgs {
                rig: None,
                json: true,
            },
        )
        .expect("json");
        let back: ManifestJson = serde_json::from_str(&json).expect("parses");
        assert_eq!(back.to_manifest().expect("manifest").id, id);
        assert_eq!(back.sensors[0].axis, Some(0));
        assert_eq!(back.sensors[2].axis, None);
    }
}
