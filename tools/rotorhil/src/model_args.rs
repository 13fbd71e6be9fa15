//! The arguments every analysis command shares: which rig, which model, which loop.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::discrete_loop::DiscreteLoop;
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::MAX_INPUT_DELAY_STEPS;
use serde::Serialize;

/// Which plant model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelKind {
    /// The finite-element rotor (Timoshenko, gyroscopic), reduced to the rig's mode cutoff.
    Fe,
    /// The approximate three-mass model of section 3.2 (Table III).
    ThreeMass,
}

#[derive(Debug, Clone, Args)]
pub struct ModelArgs {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Plant model.
    #[arg(long, value_enum, default_value_t = ModelKind::Fe)]
    pub model: ModelKind,
    /// Keep every FE degree of freedom instead of the reduced model (for checks).
    #[arg(long)]
    pub full_order: bool,
    /// The rotor alone, no supports.
    #[arg(long, conflicts_with_all = ["supported", "closed_loop"])]
    pub free_free: bool,
    /// Bushing and AMB negative stiffness, no controller: the open loop (the default).
    #[arg(long, conflicts_with = "closed_loop")]
    pub supported: bool,
    /// Close the loop with a controller: `A`, `B` (Table VII, built in) or a controller file.
    #[arg(long, value_name = "A|B|FILE")]
    pub closed_loop: Option<String>,
    /// Analyse the loop `rotorhild` and `simulate` step instead of the continuous one: the
    /// plant by zero-order hold at the rig's step, the controller's own discrete recursion,
    /// and `--input-delay-steps` of delay (needs `--closed-loop`).
    #[arg(long, requires = "closed_loop")]
    pub discrete: bool,
    /// With `--discrete`: steps between a sensor frame and the step its command is applied to
    /// (as `rotorhild --input-delay-steps`).
    #[arg(long, default_value_t = 1, requires = "discrete")]
    pub input_delay_steps: usize,
}

/// Which loop an analysis shows, for every report (text header and JSON field `loop`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LoopInfo {
    /// `continuous` or `discrete`.
    pub kind: &'static str,
    /// One line: what the loop is.
    pub description: String,
    /// Discrete only: the step (ns), the input delay (steps) and the Nyquist frequency (Hz),
    /// the highest frequency the discrete loop can show.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub step_ns: Option<u64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub input_delay_steps: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub nyquist_hz: Option<f64>,
}

/// Which loop the model is analysed in.
#[derive(Debug, Clone, PartialEq)]
pub enum LoopKind {
    FreeFree,
    Supported,
    ClosedLoop(ControllerSpec),
}

/// A model ready for analysis, with a line that says what it is.
pub struct BuiltModel {
    pub rig: Rig,
    pub mechanical: MechanicalModel,
    pub loop_kind: LoopKind,
    /// One line for reports: rig, source, model and loop.
    pub description: String,
    /// A few words for plot titles: model and loop.
    pub short: String,
    /// Which loop the analysis shows.
    pub loop_info: LoopInfo,
    input_delay_steps: usize,
}

impl ModelArgs {
    /// Loads the rig and builds the mechanical model with the requested supports.
    pub fn build(&self) -> anyhow::Result<BuiltModel> {
        anyhow::ensure!(
            self.input_delay_steps <= MAX_INPUT_DELAY_STEPS,
            "--input-delay-steps {} is more than the loop supports ({MAX_INPUT_DELAY_STEPS})",
            self.input_delay_steps
        );
        let rig = Rig::builtin_or_load(self.config.as_deref()).context("loading the rig")?;
        let loop_kind = if self.free_free {
            LoopKind::FreeFree
        } else if let Some(c) = &self.closed_loop {
            LoopKind::ClosedLoop(ControllerSpec::resolve(c).context("loading the controller")?)
        } else {
            LoopKind::Supported
        };
        let supports = match loop_kind {
            LoopKind::FreeFree => Supports::FreeFree,
            _ => Supports::Supported,
        };
        let mechanical = match self.model {
            ModelKind::Fe => MechanicalModel::finite_element(
                &rig,
                supports,
                self.full_order || rig.spec.reduction.full_order,
            )?,
            ModelKind::ThreeMass => MechanicalModel::three_mass(&rig, supports)?,
        };
        let loop_text = match &loop_kind {
            LoopKind::FreeFree => "free-free".to_owned(),
            // The supports by name: the linear bearings' stiffness and each AMB's negative
            // stiffness K_x (on the thesis rig "bushing + amb K_x").
            LoopKind::Supported => format!(
                "supported, open loop ({})",
                rig.spec
                    .linear_bearings()
                    .map(|b| b.name.clone())
                    .chain(rig.spec.ambs().map(|a| format!("{} K_x", a.name)))
                    .collect::<Vec<_>>()
                    .join(" + ")
            ),
            LoopKind::ClosedLoop(c) => format!("closed loop with controller {}", c.name),
        };
        let model_text = match self.model {
            ModelKind::ThreeMass => "three-mass model",
            ModelKind::Fe if self.full_order || rig.spec.reduction.full_order => {
                "FE model (full order)"
            }
            ModelKind::Fe => "FE model",
        };
        let short = match &loop_kind {
            LoopKind::FreeFree => format!("{model_text}, free-free"),
            LoopKind::Supported => format!("{model_text}, open loop"),
            LoopKind::ClosedLoop(c) => {
                format!("{model_text}, closed loop with controller {}", c.name)
            }
        };
        let description = format!(
            "rig {} ({}); {}; {}",
            rig.spec.rig.name, rig.source, mechanical.description, loop_text
        );
        let step_ns = rig.spec.rig.time_step_ns;
        let loop_info = if self.discrete {
            LoopInfo {
                kind: "discrete",
                description: format!(
                    "discrete, ZOH at {} µs, input delay {} step{}, the controller's discrete recursion (as rotorhild and simulate step it); frequencies up to Nyquist, {} Hz",
                    step_ns as f64 / 1000.0,
                    self.input_delay_steps,
                    if self.input_delay_steps == 1 { "" } else { "s" },
                    0.5e9 / step_ns as f64
                ),
                step_ns: Some(step_ns),
                input_delay_steps: Some(self.input_delay_steps),
                nyquist_hz: Some(0.5e9 / step_ns as f64),
            }
        } else {
            LoopInfo {
                kind: "continuous",
                description: match loop_kind {
                    LoopKind::ClosedLoop(_) => {
                        "continuous (ideal controller, no sampling, no delay)".to_owned()
                    }
                    _ => "continuous (no controller)".to_owned(),
                },
                step_ns: None,
                input_delay_steps: None,
                nyquist_hz: None,
            }
        };
        let short = if self.discrete {
            format!("{short}, discrete loop")
        } else {
            short
        };
        Ok(BuiltModel {
            rig,
            mechanical,
            loop_kind,
            description,
            short,
            loop_info,
            input_delay_steps: self.input_delay_steps,
        })
    }
}

impl BuiltModel {
    /// The state-space model for eigen-analysis: the mechanical system alone for free-free and
    /// supported (the amplifier's pole is not a rotor mode), the whole loop when closed.
    pub fn lti_for_modes(&self) -> anyhow::Result<Lti> {
        Ok(match &self.loop_kind {
            LoopKind::ClosedLoop(c) => Lti::closed_loop(&self.mechanical, &self.rig, c)?,
            _ => Lti::mechanical(&self.mechanical)?,
        })
    }

    /// The state-space model with current inputs (open loop through the amplifier, or the
    /// closed loop with current injection), for frequency responses.
    pub fn lti_for_response(&self) -> anyhow::Result<Lti> {
        Ok(match &self.loop_kind {
            LoopKind::ClosedLoop(c) => Lti::closed_loop(&self.mechanical, &self.rig, c)?,
            LoopKind::FreeFree | LoopKind::Supported => {
                Lti::open_loop(&self.mechanical, &self.rig)?
            }
        })
    }

    /// Whether the discrete loop is analysed (`--discrete`).
    pub fn is_discrete(&self) -> bool {
        self.loop_info.kind == "discrete"
    }

    /// The discrete loop at `speed_rpm` (`--discrete`): the step model of the same mechanical
    /// model (linear AMB) by ZOH at the rig's step, closed by the controller discretised at
    /// that step, with the input delay.
    pub fn discrete_loop(&self, speed_rpm: f64) -> anyhow::Result<DiscreteLoop> {
        let LoopKind::ClosedLoop(spec) = &self.loop_kind else {
            anyhow::bail!("--discrete needs --closed-loop A|B|FILE");
        };
        let step_s = self.rig.spec.rig.time_step_ns as f64 * 1e-9;
        let max_current = self.rig.max_control_current_a();
        // One controller per manifest axis, each from its own section and reading its own
        // sensor, as the daemon runs it.
        let manifest = rotorhil_plant::manifest::manifest(&self.rig);
        let controllers =
            rotorhil_rt::controller_bridge::reference_axes(spec, &manifest, step_s, max_current)
                .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))?;
        let axes: Vec<_> = controllers
            .iter()
            .zip(manifest.axes())
            .map(|(c, a)| (c, usize::from(a.sensor)))
            .collect();
        let step_lti = Lti::for_step(&self.mechanical, &self.rig, true)?;
        Ok(DiscreteLoop::per_axis(
            &step_lti,
            &axes,
            speed_rpm * RAD_PER_S_PER_RPM,
            self.input_delay_steps,
        )?)
    }
}
