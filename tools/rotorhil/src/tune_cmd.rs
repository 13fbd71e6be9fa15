//! `rotorhil tune`: the cost-function PD tuning of thesis chapter 4 over a K_P × K_D grid
//! (see `rotorhil_plant::tune` for the method and its decisions), in parallel over the grid.

use std::fmt::Write as _;
use std::io::IsTerminal;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use indicatif::{ParallelProgressIterator, ProgressBar, ProgressStyle};
use rayon::prelude::*;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::rig::Rig;
use rotorhil_plant::tune::{CostSettings, GainRange, PdTuning};
use serde::Serialize;

use crate::model_args::ModelKind;

#[derive(Debug, Clone, Args)]
pub struct TuneArgs {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Plant model.
    #[arg(long, value_enum, default_value_t = ModelKind::Fe)]
    pub model: ModelKind,
    /// K_P grid START:STOP:STEP in A/µm, before the total gain (the thesis's units).
    #[arg(long, default_value = "50:100:1")]
    pub kp: GainRange,
    /// K_D grid START:STOP:STEP in A·s/µm, before the total gain.
    #[arg(long, default_value = "0.1:0.4:0.01")]
    pub kd: GainRange,
    /// Total gain K_t the grid's gains are multiplied by (thesis: 1e-4).
    #[arg(long, default_value_t = 1e-4)]
    pub total_gain: f64,
    /// Weight of the displacement term (per µm²·s).
    #[arg(long, default_value_t = 1.0)]
    pub w1: f64,
    /// Weight of the control-current term (per A²·s).
    #[arg(long, default_value_t = 19_000.0)]
    pub w2: f64,
    /// Print the result as JSON: {"kp", "kd", "cost", "model"} and the grid.
    #[arg(long)]
    pub json: bool,
    /// Draw the cost surface (log10 J over K_P × K_D, fig. 4.3/4.4) as SVG.
    #[arg(long, value_name = "FILE")]
    pub svg: Option<PathBuf>,
}

/// One grid cell, in the thesis's units.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Cell {
    pub kp: f64,
    pub kd: f64,
    /// `None` (JSON null) where the loop is unstable.
    pub cost: Option<f64>,
}

/// What `--json` prints.
#[derive(Debug, Clone, Serialize)]
pub struct TuneResult {
    pub kp: f64,
    pub kd: f64,
    pub cost: f64,
    pub model: &'static str,
    pub total_gain: f64,
    pub w1: f64,
    pub w2: f64,
    pub kp_values: Vec<f64>,
    pub kd_values: Vec<f64>,
    /// Row-major: `cost[i_kp * kd_values.len() + i_kd]`.
    pub grid: Vec<Cell>,
    pub unstable_cells: usize,
}

pub fn run(out: &mut String, args: &TuneArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.total_gain.is_finite() && args.total_gain > 0.0,
        "--total-gain {} must be a positive number",
        args.total_gain
    );
    for (name, w) in [("--w1", args.w1), ("--w2", args.w2)] {
        anyhow::ensure!(
            w.is_finite() && w >= 0.0,
            "{name} {w} must be a number >= 0"
        );
    }
    let rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    let (mechanical, model) = match args.model {
        ModelKind::Fe => (
            MechanicalModel::finite_element(&rig, Supports::Supported, false)?,
            "fe",
        ),
        ModelKind::ThreeMass => (
            MechanicalModel::three_mass(&rig, Supports::Supported)?,
            "three-mass",
        ),
    };
    let tuning = PdTuning::new(&mechanical, &rig)?;
    let settings = CostSettings {
        w1: args.w1,
        w2: args.w2,
        ..CostSettings::default()
    };
    let kp_values = args.kp.values();
    let kd_values = args.kd.values();
    let pairs: Vec<(f64, f64)> = kp_values
        .iter()
        .flat_map(|&kp| kd_values.iter().map(move |&kd| (kp, kd)))
        .collect();
    let progress = if std::io::stderr().is_terminal() {
        ProgressBar::new(pairs.len() as u64).with_style(
            ProgressStyle::with_template("tune {bar:40} {pos}/{len} cells, {eta} left")
                .expect("a valid template"),
        )
    } else {
        ProgressBar::hidden()
    };
    // Gains in the thesis's units (A/µm before K_t) to SI: × K_t × 10⁶ µm/m.
    let si = args.total_gain * 1e6;
    let grid: Vec<Cell> = pairs
        .par_iter()
        .progress_with(progress.clone())
        .map(|&(kp, kd)| Cell {
            kp,
            kd,
            cost: tuning.cost(kp * si, kd * si, &settings).cost,
        })
        .collect();
    progress.finish_and_clear();
    let best = grid
        .iter()
        .filter_map(|c| c.cost.map(|j| (c, j)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map(|(c, _)| *c)
        .ok_or_else(|| anyhow::anyhow!("no gain pair of the grid gives a stable loop"))?;
    let result = TuneResult {
        kp: best.kp,
        kd: best.kd,
        cost: best.cost.unwrap_or(f64::NAN),
        model,
        total_gain: args.total_gain,
        w1: args.w1,
        w2: args.w2,
        unstable_cells: grid.iter().filter(|c| c.cost.is_none()).count(),
        kp_values,
        kd_values,
        grid,
    };
    if let Some(path) = &args.svg {
        crate::heatmap::write_cost_surface(&result, path)?;
    }
    if args.json {
        out.push_str(&serde_json::to_string_pretty(&result)?);
        out.push('\n');
    } else {
        writeln!(
            out,
            "rotorhil tune: {model} model, {} x {} grid ({} unstable), W1 {} W2 {}, K_t {}",
            result.kp_values.len(),
            result.kd_values.len(),
            result.unstable_cells,
            args.w1,
            args.w2,
            args.total_gain
        )?;
        writeln!(
            out,
            "minimum J = {:.6e} at K_P = {} A/um, K_D = {} A.s/um (x K_t: {} A/m, {} A.s/m)",
            result.cost,
            trim(result.kp),
            trim(result.kd),
            trim(result.kp * si),
            trim(result.kd * si)
        )?;
    }
    Ok(())
}

/// A grid value without float noise (`0.21000000000000002` → `0.21`).
fn trim(v: f64) -> String {
    format!("{:.10}", v)
        .trim_end_matches('0')
        .trim_end_matches('.')
        .to_owned()
}
