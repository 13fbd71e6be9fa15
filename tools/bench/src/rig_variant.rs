//! A campaign variant's rig: the scenario's rig file (or the built-in one) with the variant's
//! values written in, as a rig TOML in the case directory (comments kept).

use std::path::{Path, PathBuf};

use rotorhil_plant::rig::{Rig, BUILTIN_RIG_TOML, BUILTIN_ROTOR_FILE};

use crate::campaign::{Change, Variant, INPUT_DELAY_KEY};
use crate::files::write_private;
use crate::scenario::{key_error, Scenario};

/// The rig a case runs on: `None` for the scenario's own rig unchanged.
pub fn write_variant_rig(
    scenario: &Scenario,
    variant: &Variant,
    dir: &Path,
) -> anyhow::Result<Option<PathBuf>> {
    let rig_changes: Vec<_> = variant
        .iter()
        .filter(|(k, _)| k != INPUT_DELAY_KEY)
        .collect();
    if rig_changes.is_empty() {
        return Ok(None);
    }
    let (text, rotor_file) = match &scenario.rig {
        None => {
            write_private(&dir.join("rk4-rotor.txt"), BUILTIN_ROTOR_FILE.as_bytes())?;
            (BUILTIN_RIG_TOML.to_owned(), None)
        }
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .map_err(|e| anyhow::anyhow!("{}: cannot read the rig: {e}", p.display()))?;
            (text, Some(p.clone()))
        }
    };
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e| anyhow::anyhow!("rig of {}: {e}", scenario.file.display()))?;
    if let Some(rig_path) = rotor_file {
        // The variant lives in the case directory: point at the original rotor file.
        let rel = doc["rig"]["rotor_file"]
            .as_str()
            .unwrap_or_default()
            .to_owned();
        let abs = rig_path
            .parent()
            .unwrap_or(Path::new("."))
            .join(rel)
            .canonicalize()
            .map_err(|e| anyhow::anyhow!("{}: rig.rotor_file: {e}", rig_path.display()))?;
        doc["rig"]["rotor_file"] = toml_edit::value(abs.display().to_string());
    }
    for (key, change) in rig_changes {
        set_number(&mut doc, key, *change)
            .map_err(|m| key_error(&scenario.file, &format!("campaign.parameter `{key}`"), m))?;
    }
    let path = dir.join("rig.toml");
    write_private(&path, doc.to_string().as_bytes())?;
    // The daemon would refuse a value out of range too; checking here names the campaign.
    Rig::load(&path).map_err(|e| {
        key_error(
            &scenario.file,
            "campaign",
            format!("the variant's rig is refused: {e}"),
        )
    })?;
    Ok(Some(path))
}

/// Writes one campaign change. A key addresses a list entry by its name
/// (`bearing.amb.current_stiffness_n_per_a`, `sensor.amb_x.gain`, see
/// `rotorhil_plant::rig_keys`); `a|b` in the name part changes several entries alike
/// (`sensor.amb_x|amb_y.gain`: both probes of the AMB ring).
fn set_number(doc: &mut toml_edit::DocumentMut, key: &str, change: Change) -> Result<(), String> {
    let parts: Vec<&str> = key.split('.').collect();
    if let Some(i) = parts.iter().position(|p| p.contains('|')) {
        for name in parts[i].split('|') {
            let mut one = parts.clone();
            one[i] = name;
            set_number(doc, &one.join("."), change)?;
        }
        return Ok(());
    }
    let item = rotorhil_plant::rig_keys::find_mut(doc.as_item_mut(), key)
        .ok_or_else(|| "not a key of the rig file".to_owned())?;
    let value = item
        .as_value()
        .ok_or_else(|| "not a number in the rig file".to_owned())?;
    let apply = |nominal: f64| match change {
        Change::Percent(p) => nominal * (1.0 + p / 100.0),
        Change::Value(v) => v,
    };
    let new = if let Some(i) = value.as_integer() {
        let v = apply(i as f64).round();
        if !(v.is_finite() && v.abs() < 9.0e15) {
            return Err(format!("{v} is not a whole number for this integer key"));
        }
        toml_edit::value(v as i64)
    } else if let Some(f) = value.as_float() {
        toml_edit::value(apply(f))
    } else {
        return Err("not a number in the rig file".into());
    };
    *item = new;
    Ok(())
}
