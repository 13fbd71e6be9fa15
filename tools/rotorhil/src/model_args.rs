//! The arguments every analysis command shares: which rig, which model, which loop.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, ValueEnum};
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::lti::Lti;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::rig::Rig;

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
}

impl ModelArgs {
    /// Loads the rig and builds the mechanical model with the requested supports.
    pub fn build(&self) -> anyhow::Result<BuiltModel> {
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
            LoopKind::Supported => "supported, open loop (bushing + AMB K_x)".to_owned(),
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
        Ok(BuiltModel {
            rig,
            mechanical,
            loop_kind,
            description,
            short,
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
}
