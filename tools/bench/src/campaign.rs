//! Tolerance campaigns: variations of rig parameters (and the input delay) as a grid or as
//! seeded random draws. Each variant is its own case, named by its parameters, next to the
//! nominal case.

use rand_chacha::ChaCha8Rng;
use rand_core::{RngCore, SeedableRng};
use serde::Deserialize;

use crate::checks::KeyError;

/// The largest number of variants one scenario may expand to (a guard against a typo in a
/// grid that would run for a day).
pub const MAX_VARIANTS: usize = 1000;

/// `[campaign]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CampaignSpec {
    /// `grid` (every combination of the values) or `random` (`draws` seeded draws).
    pub kind: CampaignKind,
    pub draws: Option<usize>,
    #[serde(default)]
    pub seed: u64,
    pub parameter: Vec<Parameter>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CampaignKind {
    Grid,
    Random,
}

/// `[[campaign.parameter]]`: a rig key (`bearing.bushing.kxx_n_per_m`,
/// `bearing.amb.current_stiffness_n_per_a`, `sensor.amb_x|amb_y.gain`,
/// `bearing.amb.amplifier.bandwidth_hz`, `plant.noise_seed`, …) or `input_delay_steps`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Parameter {
    pub key: String,
    /// Grid: relative changes from the nominal value, in percent (`[-20, 0, 20]`).
    pub percent: Option<Vec<f64>>,
    /// Grid or random: absolute values (random picks one per draw).
    pub values: Option<Vec<f64>>,
    /// Random: uniform within ± this percentage of the nominal value.
    pub spread_percent: Option<f64>,
}

/// One parameter's value in a variant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Change {
    /// Relative change (%) from the nominal value.
    Percent(f64),
    Value(f64),
}

/// One variant: each parameter key with its change.
pub type Variant = Vec<(String, Change)>;

/// The input delay is the scenario's own; every other key is the rig's.
pub const INPUT_DELAY_KEY: &str = "input_delay_steps";

impl CampaignSpec {
    pub fn validate(&self) -> Result<(), KeyError> {
        if self.parameter.is_empty() {
            return Err(("parameter".into(), "no [[campaign.parameter]] given".into()));
        }
        for (i, p) in self.parameter.iter().enumerate() {
            let k = |s: &str| format!("parameter[{i}].{s}");
            if p.key.is_empty() {
                return Err((k("key"), "is empty".into()));
            }
            let given = [
                p.percent.is_some(),
                p.values.is_some(),
                p.spread_percent.is_some(),
            ]
            .iter()
            .filter(|b| **b)
            .count();
            if given != 1 {
                return Err((
                    k("percent"),
                    "give exactly one of percent, values, spread_percent".into(),
                ));
            }
            match self.kind {
                CampaignKind::Grid if p.spread_percent.is_some() => {
                    return Err((
                        k("spread_percent"),
                        "is for kind = \"random\"; a grid takes percent or values".into(),
                    ))
                }
                CampaignKind::Random if p.percent.is_some() => {
                    return Err((
                        k("percent"),
                        "is for kind = \"grid\"; random draws take spread_percent or values".into(),
                    ))
                }
                _ => {}
            }
            for (name, list) in [("percent", &p.percent), ("values", &p.values)] {
                if let Some(l) = list {
                    if l.is_empty() || l.iter().any(|v| !v.is_finite()) {
                        return Err((k(name), "must be a non-empty list of finite numbers".into()));
                    }
                    if name == "percent" && l.iter().any(|v| *v <= -100.0) {
                        return Err((k(name), "a change of -100 % or less".into()));
                    }
                }
            }
            if let Some(s) = p.spread_percent {
                if !(s > 0.0 && s < 100.0) {
                    return Err((k("spread_percent"), format!("{s} is outside (0, 100) %")));
                }
            }
        }
        match (self.kind, self.draws) {
            (CampaignKind::Random, None) => {
                return Err(("draws".into(), "kind = \"random\" needs draws = N".into()))
            }
            (CampaignKind::Grid, Some(_)) => {
                return Err(("draws".into(), "is for kind = \"random\"".into()))
            }
            _ => {}
        }
        let n = self.variant_count();
        if n == 0 || n > MAX_VARIANTS {
            return Err((
                "parameter".into(),
                format!("{n} variants: expected 1 to {MAX_VARIANTS}"),
            ));
        }
        Ok(())
    }

    fn variant_count(&self) -> usize {
        match self.kind {
            CampaignKind::Random => self.draws.unwrap_or(0),
            CampaignKind::Grid => self.parameter.iter().fold(1usize, |n, p| {
                let k = p.percent.as_ref().or(p.values.as_ref()).map_or(1, Vec::len);
                n.saturating_mul(k)
            }),
        }
    }

    /// Every variant, in a stable order (grid: the last parameter varies fastest; random: draw
    /// order from the seed).
    pub fn variants(&self) -> Vec<Variant> {
        let options = |p: &Parameter| -> Vec<Change> {
            match (&p.percent, &p.values) {
                (Some(l), _) => l.iter().map(|v| Change::Percent(*v)).collect(),
                (_, Some(l)) => l.iter().map(|v| Change::Value(*v)).collect(),
                _ => vec![],
            }
        };
        match self.kind {
            CampaignKind::Grid => {
                let mut out: Vec<Variant> = vec![vec![]];
                for p in &self.parameter {
                    out = out
                        .into_iter()
                        .flat_map(|v| {
                            options(p).into_iter().map(move |c| {
                                let mut v = v.clone();
                                v.push((p.key.clone(), c));
                                v
                            })
                        })
                        .collect();
                }
                out
            }
            CampaignKind::Random => {
                let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
                (0..self.draws.unwrap_or(0))
                    .map(|_| {
                        self.parameter
                            .iter()
                            .map(|p| {
                                let u = (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
                                let c = match (p.spread_percent, &p.values) {
                                    (Some(s), _) => Change::Percent((2.0 * u - 1.0) * s),
                                    (_, Some(l)) => Change::Value(
                                        l[((u * l.len() as f64) as usize).min(l.len() - 1)],
                                    ),
                                    _ => Change::Percent(0.0),
                                };
                                (p.key.clone(), c)
                            })
                            .collect()
                    })
                    .collect()
            }
        }
    }
}

/// A variant's case name: `levitate[bearing.bushing.kxx_n_per_m=+20%,plant.noise_seed=3]`.
pub fn variant_name(scenario: &str, variant: &Variant) -> String {
    let parts: Vec<String> = variant
        .iter()
        .map(|(k, c)| match c {
            Change::Percent(p) => format!("{k}={:+}%", (p * 1000.0).round() / 1000.0),
            Change::Value(v) => format!("{k}={v}"),
        })
        .collect();
    format!("{scenario}[{}]", parts.join(","))
}
