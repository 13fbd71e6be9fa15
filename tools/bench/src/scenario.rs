//! Scenario files: what to run and what to check (the schema is documented key by key in
//! `docs/scenarios.md`). Every error names the file and the key, so a typo in a CI suite
//! is found before any case runs.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::checks::CheckSpec;

/// The built-in controllers (`rotorhil_plant::controller_spec`): A and B (Table VII, the
/// RK-4 rig), B2 (B for the two-AMB rig).
pub const BUILTIN_CONTROLLERS: [&str; 3] = ["A", "B", "B2"];

/// The reference controllers `rotorhil test --controller` replaces: B, and B2 where the rig
/// needs B's two-AMB design. Scenarios written for A or a controller file keep theirs.
pub const REFERENCE_CONTROLLERS: [&str; 2] = ["B", "B2"];

/// The largest scenario file read (a scenario is a few dozen lines; this refuses a mistake).
const MAX_SCENARIO_BYTES: u64 = 1 << 20;

/// How the loop is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// No clock: reproducible and as fast as the machine allows; runs in parallel.
    #[default]
    Lockstep,
    /// Real deadlines: one case at a time, so cases never disturb each other's timing.
    Realtime,
}

impl Mode {
    pub fn flag(self) -> &'static str {
        match self {
            Mode::Lockstep => "lockstep",
            Mode::Realtime => "realtime",
        }
    }
}

/// Who closes the loop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Controller {
    /// `internal:A`, `internal:B`, or `internal:FILE` (made absolute from the scenario's folder).
    Internal(String),
    /// A command line the runner starts itself (see [`crate::run`] for the prefix/interface).
    External(Vec<String>),
}

impl Controller {
    /// As the scenario names it, for results and tables.
    pub fn describe(&self) -> String {
        match self {
            Controller::Internal(name) => format!("internal:{name}"),
            Controller::External(argv) => argv.join(" "),
        }
    }
}

/// How an external controller is reached.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Transport {
    Iceoryx2,
    /// `socketcan:IFACE[,options]`, passed to the daemon as it is.
    SocketCan(String),
}

/// The file as written (private: [`Scenario::load`] checks it and gives the resolved form).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    #[serde(default)]
    description: String,
    rig: Option<PathBuf>,
    #[serde(default = "default_controller")]
    controller: toml::Value,
    #[serde(default = "default_transport")]
    transport: String,
    #[serde(default)]
    mode: Mode,
    duration_s: f64,
    #[serde(default)]
    speed_rpm: f64,
    #[serde(default = "default_input_delay")]
    input_delay_steps: u64,
    sine_sweep: Option<String>,
    sweep_dwell_s: Option<f64>,
    timeout_s: Option<f64>,
    #[serde(default)]
    timeline: Vec<toml::Table>,
    expected_failure: Option<String>,
    #[serde(default)]
    check: Vec<CheckSpec>,
    campaign: Option<crate::campaign::CampaignSpec>,
}

fn default_controller() -> toml::Value {
    toml::Value::String("internal:B".into())
}
fn default_transport() -> String {
    "iceoryx2".into()
}
fn default_input_delay() -> u64 {
    1
}

/// A checked scenario.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub file: PathBuf,
    pub name: String,
    pub description: String,
    /// The rig file (absolute or relative to the working directory), or `None` for the built-in.
    pub rig: Option<PathBuf>,
    pub controller: Controller,
    /// The built-in controller the scenario names (`A`, `B`, `B2`), kept when `--controller`
    /// replaces it: what an external command's `{controller}` stands for (see
    /// [`crate::run::controller_argv`]).
    pub reference_controller: Option<String>,
    pub transport: Transport,
    pub mode: Mode,
    pub duration_s: f64,
    pub speed_rpm: f64,
    pub input_delay_steps: u64,
    pub sine_sweep: Option<String>,
    pub sweep_dwell_s: Option<f64>,
    /// Wall-clock limit of one case (s), after which its processes are killed.
    pub timeout_s: f64,
    /// Whether the file has `[[timeline]]` entries (the daemon reads them itself).
    pub has_timeline: bool,
    pub expected_failure: Option<String>,
    pub checks: Vec<CheckSpec>,
    pub campaign: Option<crate::campaign::CampaignSpec>,
}

/// An error in a scenario file, naming the file and the key.
pub fn key_error(file: &Path, key: &str, message: impl std::fmt::Display) -> anyhow::Error {
    anyhow::anyhow!("{}: {key}: {message}", file.display())
}

impl Scenario {
    /// Reads and checks a scenario file.
    pub fn load(file: &Path) -> anyhow::Result<Self> {
        let meta = std::fs::metadata(file)
            .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", file.display()))?;
        if !meta.is_file() {
            anyhow::bail!("{}: not a regular file", file.display());
        }
        if meta.len() > MAX_SCENARIO_BYTES {
            anyhow::bail!(
                "{}: {} bytes, more than the {MAX_SCENARIO_BYTES} a scenario may have",
                file.display(),
                meta.len()
            );
        }
        let text = std::fs::read_to_string(file)
            .map_err(|e| anyhow::anyhow!("{}: cannot read: {e}", file.display()))?;
        Self::parse(&text, file)
    }

    /// Parses a scenario's text; `file` names it in errors and anchors its relative paths.
    pub fn parse(text: &str, file: &Path) -> anyhow::Result<Self> {
        let raw: ScenarioFile = toml::from_str(text)
            .map_err(|e| anyhow::anyhow!("{}: {}", file.display(), e.to_string().trim_end()))?;
        let dir = file.parent().unwrap_or(Path::new("."));
        let rel = |p: &Path| {
            if p.is_absolute() {
                p.to_owned()
            } else {
                dir.join(p)
            }
        };
        if raw.name.trim().is_empty() {
            return Err(key_error(file, "name", "is empty"));
        }
        if !raw
            .name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
        {
            return Err(key_error(
                file,
                "name",
                format!(
                    "`{}`: use letters, digits, `-`, `_` and `.` (it names the case directory)",
                    raw.name
                ),
            ));
        }
        let controller = parse_controller(&raw.controller, file, &rel)?;
        let transport = parse_transport(&raw.transport)
            .map_err(|m| key_error(file, "transport", format!("`{}`: {m}", raw.transport)))?;
        check_pairing(&controller, &transport).map_err(|m| key_error(file, "transport", m))?;
        // A day of simulated time: far beyond any bench case, and it bounds the step count.
        if !(raw.duration_s > 0.0 && raw.duration_s <= 86_400.0) {
            return Err(key_error(
                file,
                "duration_s",
                format!("{} is outside (0, 86400] s", raw.duration_s),
            ));
        }
        // The rig's motor reaches 15 000 rpm; the daemon checks the rig's own limit.
        if !(0.0..=1e6).contains(&raw.speed_rpm) {
            return Err(key_error(
                file,
                "speed_rpm",
                format!("{} is outside 0 to 1e6 rpm", raw.speed_rpm),
            ));
        }
        if raw.input_delay_steps > 10_000 {
            return Err(key_error(
                file,
                "input_delay_steps",
                format!("{} is more than 10000 steps", raw.input_delay_steps),
            ));
        }
        if let Some(d) = raw.sweep_dwell_s {
            if !(0.001..=3600.0).contains(&d) {
                return Err(key_error(
                    file,
                    "sweep_dwell_s",
                    format!("{d} is outside 0.001 to 3600 s"),
                ));
            }
        }
        let timeout_s = match raw.timeout_s {
            Some(t) if !(t > 0.0 && t <= 86_400.0) => {
                return Err(key_error(
                    file,
                    "timeout_s",
                    format!("{t} is outside (0, 86400] s"),
                ))
            }
            Some(t) => t,
            // Lockstep runs at several times real time even in a dev build; realtime at 1×.
            None => 60.0 + 10.0 * raw.duration_s,
        };
        for (i, entry) in raw.timeline.iter().enumerate() {
            let key = format!("timeline[{i}].at_s");
            match entry
                .get("at_s")
                .and_then(|v| v.as_float().or_else(|| v.as_integer().map(|n| n as f64)))
            {
                Some(t) if (0.0..=raw.duration_s).contains(&t) => {}
                Some(t) => {
                    return Err(key_error(
                        file,
                        &key,
                        format!(
                            "{t} is outside the run, 0 to duration_s = {} s",
                            raw.duration_s
                        ),
                    ))
                }
                None => return Err(key_error(file, &key, "missing, or not a number of seconds")),
            }
            if !entry.contains_key("event") {
                return Err(key_error(file, &format!("timeline[{i}].event"), "missing"));
            }
        }
        if let Some(reason) = &raw.expected_failure {
            if reason.trim().is_empty() {
                return Err(key_error(
                    file,
                    "expected_failure",
                    "is empty: say why, with the measured value",
                ));
            }
        }
        for (i, c) in raw.check.iter().enumerate() {
            c.validate(raw.duration_s)
                .map_err(|m| key_error(file, &format!("check[{i}].{}", m.0), m.1))?;
        }
        if let Some(c) = &raw.campaign {
            c.validate()
                .map_err(|m| key_error(file, &format!("campaign.{}", m.0), m.1))?;
        }
        Ok(Scenario {
            file: file.to_owned(),
            name: raw.name,
            description: raw.description,
            rig: raw.rig.as_deref().map(rel),
            reference_controller: match &controller {
                Controller::Internal(n) if BUILTIN_CONTROLLERS.contains(&n.as_str()) => {
                    Some(n.clone())
                }
                _ => None,
            },
            controller,
            transport,
            mode: raw.mode,
            duration_s: raw.duration_s,
            speed_rpm: raw.speed_rpm,
            input_delay_steps: raw.input_delay_steps,
            sine_sweep: raw.sine_sweep,
            sweep_dwell_s: raw.sweep_dwell_s,
            timeout_s,
            has_timeline: !raw.timeline.is_empty(),
            expected_failure: raw.expected_failure,
            checks: raw.check,
            campaign: raw.campaign,
        })
    }
}

/// `iceoryx2` or `socketcan:IFACE[,options]`.
fn parse_transport(t: &str) -> Result<Transport, String> {
    match t {
        "iceoryx2" => Ok(Transport::Iceoryx2),
        t if t.starts_with("socketcan:") && t.len() > "socketcan:".len() => {
            Ok(Transport::SocketCan(t.to_owned()))
        }
        _ => Err("expected \"iceoryx2\" or \"socketcan:IFACE\"".into()),
    }
}

/// An internal controller runs inside the daemon: it has no transport to speak over CAN.
fn check_pairing(controller: &Controller, transport: &Transport) -> Result<(), String> {
    if matches!(transport, Transport::SocketCan(_)) && matches!(controller, Controller::Internal(_))
    {
        Err("a transport needs an external controller (controller.external)".into())
    } else {
        Ok(())
    }
}

impl Scenario {
    /// The controller as results and tables show it: an external command with its
    /// `{controller}` filled in (the other placeholders are per case).
    pub fn describe_controller(&self) -> String {
        let d = self.controller.describe();
        match &self.reference_controller {
            Some(c) if matches!(self.controller, Controller::External(_)) => {
                d.replace("{controller}", c)
            }
            _ => d,
        }
    }

    /// The scenario with its controller and/or transport replaced, as `rotorhil test
    /// --controller/--transport` give them: the same suite against another controller. Only a
    /// scenario of a reference controller (`internal:B`, or `internal:B2` on the two-AMB rig)
    /// takes another controller; an external command's `{controller}` is then that name.
    /// `controller` is `internal:A|B|FILE` or `external:PROGRAM ARG ...` (split at spaces;
    /// a relative controller file is relative to the working directory).
    pub fn with_overrides(
        mut self,
        controller: Option<&str>,
        transport: Option<&str>,
    ) -> anyhow::Result<Scenario> {
        // Only the suite's reference controller is replaced: a scenario written for another
        // one (controller A, a deliberately broken file) keeps it.
        let reference = matches!(&self.controller, Controller::Internal(n) if REFERENCE_CONTROLLERS.contains(&n.as_str()));
        if let Some(c) = controller.filter(|_| reference) {
            self.controller = match c.strip_prefix("external:") {
                Some(cmd) => {
                    let mut argv: Vec<String> = cmd.split_whitespace().map(str::to_owned).collect();
                    if argv.is_empty() {
                        anyhow::bail!("--controller `{c}`: give the program after external:");
                    }
                    // A program given with a relative path is relative to where the user
                    // typed it, not to each scenario's folder.
                    let program = Path::new(&argv[0]);
                    if program.is_relative() && argv[0].contains('/') {
                        argv[0] = std::env::current_dir()?.join(program).display().to_string();
                    }
                    Controller::External(argv)
                }
                None => parse_controller(
                    &toml::Value::String(c.to_owned()),
                    Path::new("--controller"),
                    &|p: &Path| p.to_owned(),
                )?,
            };
        }
        if let Some(t) = transport {
            self.transport =
                parse_transport(t).map_err(|m| anyhow::anyhow!("--transport `{t}`: {m}"))?;
        }
        check_pairing(&self.controller, &self.transport)
            .map_err(|m| anyhow::anyhow!("{}: with the overrides: {m}", self.file.display()))?;
        Ok(self)
    }
}

fn parse_controller(
    value: &toml::Value,
    file: &Path,
    rel: &dyn Fn(&Path) -> PathBuf,
) -> anyhow::Result<Controller> {
    let expected = "expected \"internal:A\", \"internal:B\", \"internal:B2\", \
                    \"internal:FILE\" or { external = [\"program\", \"arg\", ...] }";
    match value {
        toml::Value::String(s) => match s.strip_prefix("internal:") {
            Some(n) if BUILTIN_CONTROLLERS.contains(&n) => Ok(Controller::Internal(n.to_owned())),
            Some(f) if !f.is_empty() => Ok(Controller::Internal(
                rel(Path::new(f)).display().to_string(),
            )),
            _ => Err(key_error(file, "controller", format!("`{s}`: {expected}"))),
        },
        toml::Value::Table(t) => {
            if let Some(k) = t.keys().find(|k| *k != "external") {
                return Err(key_error(
                    file,
                    &format!("controller.{k}"),
                    format!("unknown key: {expected}"),
                ));
            }
            let argv: Vec<String> = match t.get("external") {
                Some(toml::Value::Array(a)) => a
                    .iter()
                    .map(|v| v.as_str().map(str::to_owned))
                    .collect::<Option<_>>()
                    .ok_or_else(|| {
                        key_error(file, "controller.external", "every entry must be a string")
                    })?,
                _ => {
                    return Err(key_error(
                        file,
                        "controller.external",
                        "missing, or not a list of strings",
                    ))
                }
            };
            if argv.is_empty() || argv[0].is_empty() {
                return Err(key_error(
                    file,
                    "controller.external",
                    "is empty: give the program and its arguments",
                ));
            }
            Ok(Controller::External(argv))
        }
        other => Err(key_error(
            file,
            "controller",
            format!("a {}: {expected}", other.type_str()),
        )),
    }
}
