//! `rotorhil modes`: the eigenvalues of the model as a table or JSON, of the continuous loop
//! or (`--discrete`) of the loop the daemon steps.

use clap::Args;
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::discrete_loop::DiscreteMode;
use rotorhil_plant::modes::{modes, modes_with_planar_threshold, Mode, Whirl};
use serde::Serialize;
use std::fmt::Write as _;

use crate::model_args::{LoopInfo, ModelArgs};

/// The whirl ratio below which a mode counts as planar, as `modes` has it.
const PLANAR_WHIRL_RATIO: f64 = 1e-3;

/// How many of the lowest oscillating modes `--discrete` compares with the continuous loop.
const COMPARED_MODES: usize = 6;

#[derive(Debug, Clone, Args)]
pub struct ModesArgs {
    #[command(flatten)]
    pub model: ModelArgs,
    /// Rotor speed (rpm).
    #[arg(long, default_value_t = 0.0)]
    pub speed_rpm: f64,
    /// Print JSON instead of a table.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct ModesReport<'a> {
    model: &'a str,
    #[serde(rename = "loop")]
    loop_info: &'a LoopInfo,
    speed_rpm: f64,
    modes: &'a [Mode],
}

#[derive(Serialize)]
struct DiscreteReport<'a> {
    model: &'a str,
    #[serde(rename = "loop")]
    loop_info: &'a LoopInfo,
    speed_rpm: f64,
    modes: &'a [DiscreteMode],
    poles_at_origin: usize,
    /// The lowest oscillating discrete modes beside their continuous counterparts.
    compared_with_continuous: &'a [Comparison],
}

/// A discrete mode and the continuous mode nearest it in the s-plane.
#[derive(Serialize)]
struct Comparison {
    discrete: Mode,
    continuous: Mode,
    /// `(ζ_discrete − ζ_continuous) / ζ_continuous` (%).
    damping_change_percent: f64,
}

pub fn run(out: &mut String, args: &ModesArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.speed_rpm.is_finite(),
        "--speed-rpm {} is not a finite number",
        args.speed_rpm
    );
    let built = args.model.build()?;
    let lti = built.lti_for_modes()?;
    let omega = args.speed_rpm * RAD_PER_S_PER_RPM;
    if built.is_discrete() {
        let dl = built.discrete_loop(args.speed_rpm)?;
        let found = dl.modes(PLANAR_WHIRL_RATIO)?;
        let continuous = modes_with_planar_threshold(&lti, omega, PLANAR_WHIRL_RATIO)?;
        let compared = compare(&found.modes, &continuous);
        if args.json {
            let report = DiscreteReport {
                model: &built.description,
                loop_info: &built.loop_info,
                speed_rpm: args.speed_rpm,
                modes: &found.modes,
                poles_at_origin: found.poles_at_origin,
                compared_with_continuous: &compared,
            };
            writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
            return Ok(());
        }
        writeln!(out, "{}", built.description)?;
        writeln!(out, "loop: {}", built.loop_info.description)?;
        writeln!(
            out,
            "{} states, speed {} rpm; s = ln(z)/T",
            dl.phi.nrows(),
            args.speed_rpm
        )?;
        let ms: Vec<Mode> = found.modes.iter().map(|m| m.mode).collect();
        table(out, &ms, |i| {
            let m = &found.modes[i];
            let mut note = format!("  |z| {:.6}", m.z_magnitude);
            if m.at_nyquist {
                note.push_str("  AT NYQUIST");
            }
            note
        })?;
        if found.poles_at_origin > 0 {
            writeln!(
                out,
                "{} poles at z = 0 (pure delay, no s-plane equivalent) not listed",
                found.poles_at_origin
            )?;
        }
        writeln!(
            out,
            "lowest lightly damped modes (zeta < 0.5), discrete against continuous (nearest in the s-plane):"
        )?;
        writeln!(
            out,
            "{:>14} {:>10} {:>14} {:>10} {:>10}",
            "cont_hz", "cont_zeta", "discrete_hz", "disc_zeta", "zeta_change"
        )?;
        for c in &compared {
            writeln!(
                out,
                "{:>14.3} {:>10.4} {:>14.3} {:>10.4} {:>9.2}%",
                c.continuous.frequency_hz,
                c.continuous.damping_ratio,
                c.discrete.frequency_hz,
                c.discrete.damping_ratio,
                c.damping_change_percent
            )?;
        }
        return Ok(());
    }
    let ms = modes(&lti, omega)?;
    if args.json {
        let report = ModesReport {
            model: &built.description,
            loop_info: &built.loop_info,
            speed_rpm: args.speed_rpm,
            modes: &ms,
        };
        writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
        return Ok(());
    }
    writeln!(out, "{}", built.description)?;
    writeln!(out, "loop: {}", built.loop_info.description)?;
    writeln!(
        out,
        "{} states, speed {} rpm",
        lti.state_count(),
        args.speed_rpm
    )?;
    table(out, &ms, |_| String::new())
}

/// The modes table; `extra(i)` is appended to row `i`.
fn table(out: &mut String, ms: &[Mode], extra: impl Fn(usize) -> String) -> anyhow::Result<()> {
    writeln!(
        out,
        "{:>4} {:>14} {:>14} {:>10} {:>14} {:>9} {:>6}",
        "#", "frequency_hz", "natural_hz", "damping", "growth_per_s", "whirl", "rigid"
    )?;
    for (i, m) in ms.iter().enumerate() {
        let whirl = match m.whirl {
            Whirl::Forward => "forward",
            Whirl::Backward => "backward",
            Whirl::None => "-",
        };
        let note = if m.growth_rate_per_s > 0.0 {
            "  UNSTABLE"
        } else {
            ""
        };
        writeln!(
            out,
            "{:>4} {:>14.3} {:>14.3} {:>10.4} {:>14.3} {:>9} {:>6}{}{}",
            i + 1,
            m.frequency_hz,
            m.natural_frequency_hz,
            m.damping_ratio,
            m.growth_rate_per_s,
            whirl,
            if m.rigid { "yes" } else { "" },
            note,
            extra(i)
        )?;
    }
    Ok(())
}

/// The lowest [`COMPARED_MODES`] lightly damped discrete modes (`0 < ζ < 0.5`, as the
/// Campbell diagram keeps them; below Nyquist), each with the continuous mode whose `s` is
/// nearest.
fn compare(discrete: &[DiscreteMode], continuous: &[Mode]) -> Vec<Comparison> {
    let s = |m: &Mode| {
        nalgebra::Complex::new(m.growth_rate_per_s, std::f64::consts::TAU * m.frequency_hz)
    };
    discrete
        .iter()
        .filter(|m| {
            !m.at_nyquist
                && m.mode.frequency_hz > 0.0
                && m.mode.damping_ratio > 0.0
                && m.mode.damping_ratio < 0.5
        })
        .take(COMPARED_MODES)
        .filter_map(|d| {
            let near = continuous
                .iter()
                .filter(|c| c.frequency_hz > 0.0)
                .min_by(|p, q| {
                    (s(p) - s(&d.mode))
                        .norm()
                        .total_cmp(&(s(q) - s(&d.mode)).norm())
                })?;
            Some(Comparison {
                discrete: d.mode,
                continuous: *near,
                damping_change_percent: 100.0 * (d.mode.damping_ratio - near.damping_ratio)
                    / near.damping_ratio,
            })
        })
        .collect()
}
