//! Running one case: the daemon (and an external controller, started here with the case's own
//! iceoryx2 prefix or CAN interface) in the case's directory, with a wall-clock limit.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::campaign::{Change, INPUT_DELAY_KEY};
use crate::cases::Case;
use crate::scenario::{Controller, Transport};

/// Where the binaries are.
#[derive(Debug, Clone)]
pub struct Binaries {
    pub rotorhild: PathBuf,
    /// Searched first for an external controller named without a path (`rotorhil-ctrl`).
    pub bin_dir: PathBuf,
}

/// The files a finished run left in its case directory.
#[derive(Debug, Clone)]
pub struct RunFiles {
    pub summary_json: PathBuf,
    pub recording: PathBuf,
}

/// The case's input delay: the campaign's if it varies it, else the scenario's.
pub fn input_delay_steps(case: &Case) -> u64 {
    let nominal = case.scenario.input_delay_steps;
    case.variant
        .iter()
        .find(|(k, _)| k == INPUT_DELAY_KEY)
        .map_or(nominal, |(_, c)| match c {
            Change::Percent(p) => (nominal as f64 * (1.0 + p / 100.0)).round().max(0.0) as u64,
            Change::Value(v) => v.round().max(0.0) as u64,
        })
}

/// Runs the case's daemon (and controller) to the end of its steps.
pub fn run_case(
    case: &Case,
    bins: &Binaries,
    dir: &Path,
    rig: &CaseRig,
    steps: u64,
    prefix: &str,
) -> anyhow::Result<RunFiles> {
    let s = &case.scenario;
    let files = RunFiles {
        summary_json: dir.join("summary.json"),
        recording: dir.join("recording.mcap"),
    };
    let mut cmd = Command::new(&bins.rotorhild);
    cmd.args(["--mode", s.mode.flag(), "--quiet"])
        .args(["--steps", &steps.to_string()])
        .args(["--speed-rpm", &s.speed_rpm.to_string()])
        .args(["--input-delay-steps", &input_delay_steps(case).to_string()])
        .args(["--iceoryx2-prefix", prefix])
        .arg("--summary-json")
        .arg(&files.summary_json)
        .arg("--record")
        .arg(&files.recording)
        // The checks read the true displacements from the plant state of every step.
        .args(["--record-state-every-steps", "1"]);
    let sock = dir.join("ctl.sock");
    // A Unix socket path has at most 108 bytes; a long one falls back to the per-prefix default.
    if sock.as_os_str().len() < 100 {
        cmd.arg("--control-socket").arg(sock);
    }
    if let Some(r) = &rig.file {
        cmd.arg("--config").arg(r);
    }
    match &s.controller {
        Controller::Internal(name) => {
            cmd.args(["--controller", &format!("internal:{name}")]);
        }
        Controller::External(_) => {
            // The controller may take as long to come up as the case may take (an emulated
            // VM's start-up takes tens of seconds): the case's own timeout bounds both.
            let wait_s = format!("{}", s.timeout_s.max(1.0));
            cmd.args(["--controller", "external"])
                .args(["--connect-timeout-s", &wait_s]);
        }
    }
    if let Transport::SocketCan(t) = &s.transport {
        cmd.args(["--transport", t]);
    }
    if s.has_timeline {
        cmd.arg("--timeline").arg(&s.file);
    }
    if let Some(sweep) = &s.sine_sweep {
        cmd.args(["--sine-sweep", sweep]);
    }
    if let Some(d) = s.sweep_dwell_s {
        cmd.args(["--sweep-dwell-s", &d.to_string()]);
    }
    let daemon_log = dir.join("daemon.log");
    cmd.stdout(log_file(&dir.join("daemon.out"))?)
        .stderr(log_file(&daemon_log)?);
    let mut daemon = Guard(
        cmd.spawn()
            .map_err(|e| anyhow::anyhow!("cannot start {}: {e}", bins.rotorhild.display()))?,
    );
    let controller = match &s.controller {
        Controller::External(argv) => Some(Guard(start_controller(
            argv,
            &ControllerCase {
                transport: &s.transport,
                prefix,
                dir,
                rig,
                controller: s.reference_controller.as_deref(),
            },
            &s.file,
            bins,
            s.timeout_s,
        )?)),
        Controller::Internal(_) => None,
    };
    let deadline = Instant::now() + Duration::from_secs_f64(s.timeout_s);
    let status = loop {
        if let Some(st) = daemon.0.try_wait()? {
            break st;
        }
        if Instant::now() > deadline {
            anyhow::bail!(
                "rotorhild did not finish within timeout_s = {} s (killed); see {}",
                s.timeout_s,
                daemon_log.display()
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    drop(controller);
    // 0: completed; 3: the plant faulted, which the checks then see (non-finite signals).
    match status.code() {
        Some(0) | Some(3) => Ok(files),
        other => {
            let log = std::fs::read_to_string(&daemon_log).unwrap_or_default();
            let tail: Vec<&str> = log.lines().rev().take(5).collect();
            anyhow::bail!(
                "rotorhild exited with {}: {}",
                other.map_or("a signal".to_owned(), |c| format!("code {c}")),
                tail.into_iter().rev().collect::<Vec<_>>().join(" | ")
            )
        }
    }
}

/// A child process killed (and reaped) when dropped, if still running.
struct Guard(Child);

impl Drop for Guard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            // Give a controller a moment to notice the daemon's end and exit by itself.
            let until = Instant::now() + Duration::from_secs(2);
            while Instant::now() < until {
                if let Ok(Some(_)) = self.0.try_wait() {
                    return;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = self.0.kill();
        }
        let _ = self.0.wait();
    }
}

fn log_file(path: &Path) -> anyhow::Result<std::fs::File> {
    crate::files::write_private(path, b"")?;
    std::fs::OpenOptions::new()
        .append(true)
        .open(path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
}

/// The rig a case runs on, as an external controller needs it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CaseRig {
    /// The rig's `rig.name` (it names the iceoryx2 services).
    pub name: String,
    /// The rig file the daemon gets (`None`: the built-in rig).
    pub file: Option<PathBuf>,
}

/// What an external controller's command line is made for: the case's transport, iceoryx2
/// prefix, directory and rig, and the built-in controller the scenario names (`B`, `B2`)
/// that the external one stands in for.
#[derive(Debug, Clone, Copy)]
pub struct ControllerCase<'a> {
    pub transport: &'a Transport,
    pub prefix: &'a str,
    pub dir: &'a Path,
    pub rig: &'a CaseRig,
    pub controller: Option<&'a str>,
}

/// The external controller's command line: `{prefix}`, `{iface}`, `{case_dir}`, `{rig}` (the
/// rig's name) and `{controller}` (the scenario's built-in controller, `B` or `B2`) are
/// substituted. `rotorhil-ctrl` without `{prefix}` or `{iface}` gets `--iceoryx2-prefix P`
/// or `--transport can:IFACE` appended, without `--config` the case's rig file (if it has
/// one), and without `--controller` or `{controller}` the scenario's controller. An unknown
/// `{controller}` is an error naming it.
pub fn controller_argv(argv: &[String], case: &ControllerCase) -> Result<Vec<String>, String> {
    let iface = match case.transport {
        Transport::SocketCan(t) => t["socketcan:".len()..].to_owned(),
        Transport::Iceoryx2 => String::new(),
    };
    let has = |p: &str| argv.iter().any(|a| a.contains(p));
    let placeholders = has("{prefix}") || has("{iface}");
    if has("{controller}") && case.controller.is_none() {
        return Err(format!(
            "`{}`: {{controller}} is the built-in controller a scenario of internal:B or              internal:B2 names, and this scenario names none",
            argv.join(" ")
        ));
    }
    let controller = case.controller.unwrap_or_default();
    let mut out: Vec<String> = argv
        .iter()
        .map(|a| {
            a.replace("{prefix}", case.prefix)
                .replace("{iface}", &iface)
                .replace("{case_dir}", &case.dir.display().to_string())
                .replace("{rig}", &case.rig.name)
                .replace("{controller}", controller)
        })
        .collect();
    let is_ctrl = Path::new(&argv[0])
        .file_name()
        .is_some_and(|n| n == "rotorhil-ctrl");
    if is_ctrl {
        if !placeholders {
            match case.transport {
                Transport::Iceoryx2 => out.extend(["--iceoryx2-prefix".into(), case.prefix.into()]),
                Transport::SocketCan(_) => {
                    out.extend(["--transport".into(), format!("can:{iface}")])
                }
            }
        }
        let given = |flag: &str| {
            argv.iter()
                .any(|a| a == flag || a.starts_with(&format!("{flag}=")))
        };
        if let (false, Some(file)) = (given("--config"), &case.rig.file) {
            out.extend(["--config".into(), file.display().to_string()]);
        }
        if let (false, false, Some(c)) =
            (given("--controller"), has("{controller}"), case.controller)
        {
            out.extend(["--controller".into(), c.into()]);
        }
    }
    Ok(out)
}

fn start_controller(
    argv: &[String],
    case: &ControllerCase,
    scenario_file: &Path,
    bins: &Binaries,
    timeout_s: f64,
) -> anyhow::Result<Child> {
    let mut argv = controller_argv(argv, case)
        .map_err(|e| anyhow::anyhow!("{}: controller: {e}", scenario_file.display()))?;
    // rotorhil-ctrl gives up after 10 s without a frame by default; the daemon's start-up can
    // take longer (an emulated VM builds the plant for tens of seconds): the case's timeout
    // bounds the wait instead, unless the scenario sets its own.
    let is_ctrl = Path::new(&argv[0])
        .file_name()
        .is_some_and(|n| n == "rotorhil-ctrl");
    if is_ctrl && !argv.iter().any(|a| a.starts_with("--timeout-s")) {
        argv.extend(["--timeout-s".into(), format!("{}", timeout_s.max(1.0))]);
    }
    let program = Path::new(&argv[0]);
    let program = if program.components().count() > 1 {
        // A path: relative to the scenario's folder.
        scenario_file
            .parent()
            .unwrap_or(Path::new("."))
            .join(program)
    } else if bins.bin_dir.join(program).is_file() {
        bins.bin_dir.join(program)
    } else {
        program.to_owned()
    };
    Command::new(&program)
        .args(&argv[1..])
        .stdin(Stdio::null())
        .stdout(log_file(&case.dir.join("controller.out"))?)
        .stderr(log_file(&case.dir.join("controller.log"))?)
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start the controller {}: {e}", program.display()))
}
