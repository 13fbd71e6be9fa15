//! Whole lockstep runs: `rotorhild --mode lockstep --controller external --duration D --wait M`
//! against each external controller waiting by the same mode, beside the internal controller
//! (no transport at all). Each run prints the real-time factor the daemon measured over its
//! loop (simulated s / wall s, from its summary) and the CPU time of both processes (user +
//! system, from getrusage once reaped) as a share of the daemon's wall time from spawn to exit.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use anyhow::{bail, Context};
use rotorhil_iceoryx2::WaitMode;

use crate::cpu;
use crate::support::{loadavg, prefix};

/// The external controllers a lockstep run can close the loop with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Controller {
    /// `rotorhil-ctrl --controller B`.
    Ctrl,
    /// The C firmware of tools/client-c/examples (controller B through the C API).
    Firmware,
    /// tools/python-client/pd_controller.py (a PD controller in Python: its own digest).
    Python,
}

impl Controller {
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "ctrl" => Ok(Controller::Ctrl),
            "firmware" => Ok(Controller::Firmware),
            "python" => Ok(Controller::Python),
            _ => Err(format!(
                "controller {s:?}: expected ctrl, firmware or python"
            )),
        }
    }

    fn name(self) -> &'static str {
        match self {
            Controller::Ctrl => "rotorhil-ctrl B",
            Controller::Firmware => "C firmware B",
            Controller::Python => "Python PD",
        }
    }
}

/// Where the programs of a run are.
pub struct Programs {
    pub daemon: PathBuf,
    pub ctrl: PathBuf,
    pub firmware: PathBuf,
    pub python: String,
    pub pd_controller: PathBuf,
}

impl Programs {
    /// The binaries beside this one (one cargo target directory), the firmware as
    /// `tools/client-c/build-firmware.sh` puts it there, and the Python controller of this
    /// source tree.
    pub fn beside_this(python: String) -> anyhow::Result<Self> {
        let exe = std::env::current_exe()?;
        Ok(Programs {
            daemon: exe.with_file_name("rotorhild"),
            ctrl: exe.with_file_name("rotorhil-ctrl"),
            firmware: exe.with_file_name("rotorhil-firmware"),
            python,
            pd_controller: Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../python-client/pd_controller.py"),
        })
    }

    /// Why `c` cannot run here, if it cannot.
    fn missing(&self, c: Controller) -> Option<String> {
        match c {
            Controller::Ctrl => (!self.ctrl.exists()).then(|| {
                format!(
                    "{} is missing (cargo build -p rotorhil-ctrl)",
                    self.ctrl.display()
                )
            }),
            Controller::Firmware => (!self.firmware.exists()).then(|| {
                format!(
                    "{} is missing (bash tools/client-c/build-firmware.sh {})",
                    self.firmware.display(),
                    self.firmware.display()
                )
            }),
            Controller::Python => {
                let check = "import importlib.metadata as m, iceoryx2; \
                             assert m.version('iceoryx2') == '0.10.0', m.version('iceoryx2')";
                match Command::new(&self.python).args(["-c", check]).output() {
                    Ok(o) if o.status.success() => None,
                    Ok(_) | Err(_) => Some(format!(
                        "{} lacks the iceoryx2 0.10.0 wheel (python3 -m pip install iceoryx2==0.10.0)",
                        self.python
                    )),
                }
            }
        }
    }

    fn controller(&self, c: Controller, prefix: &str, wait: WaitMode) -> Command {
        let wait = wait.to_string();
        match c {
            Controller::Ctrl => {
                let mut cmd = Command::new(&self.ctrl);
                cmd.args(["--controller", "B", "--iceoryx2-prefix", prefix])
                    .args(["--timeout-s", "120", "--wait", &wait]);
                cmd
            }
            Controller::Firmware => {
                let mut cmd = Command::new(&self.firmware);
                cmd.args([prefix, &wait]);
                cmd
            }
            Controller::Python => {
                let mut cmd = Command::new(&self.python);
                cmd.arg(&self.pd_controller).args([
                    "--prefix",
                    prefix,
                    "--timeout",
                    "120",
                    "--wait",
                    &wait,
                ]);
                cmd
            }
        }
    }
}

/// What one run measured.
struct Run {
    realtime_factor: f64,
    loop_wall_s: f64,
    digest: String,
    late: u64,
    daemon: cpu::Used,
    controller: Option<cpu::Used>,
    /// The daemon's own p50s (ns): the whole tick (plant, publish, wait), the publish, publish →
    /// the controller's stamped send, publish → the daemon has the answer.
    p50_ns: [Option<u64>; 4],
}

fn scratch(tag: &str) -> anyhow::Result<PathBuf> {
    let d = std::env::temp_dir().join(format!("rotorhil-roundtrip-{}-{tag}", std::process::id()));
    std::fs::create_dir_all(&d)?;
    Ok(d)
}

/// One daemon run, against `controller` (None: the internal controller B).
fn run(
    p: &Programs,
    duration_s: f64,
    wait: WaitMode,
    controller: Option<Controller>,
    tag: &str,
) -> anyhow::Result<Run> {
    let dir = scratch(tag)?;
    let prefix = prefix(tag);
    let summary = dir.join("summary.json");
    let mut daemon = Command::new(&p.daemon);
    daemon
        .args([
            "--mode",
            "lockstep",
            "--duration",
            &format!("{duration_s}s"),
        ])
        .args(["--quiet", "--iceoryx2-prefix", &prefix, "--control-socket"])
        .arg(dir.join("ctl.sock"))
        .arg("--summary-json")
        .arg(&summary)
        .stdout(Stdio::null());
    if controller.is_some() {
        daemon.args(["--controller", "external", "--wait", &wait.to_string()]);
    }
    // The controller first (each waits for the other), its output kept out of the table.
    let ctrl = controller
        .map(|c| {
            p.controller(c, &prefix, wait)
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .with_context(|| format!("starting {}", c.name()))
                .map(cpu::Timed::new)
        })
        .transpose()?;
    let d = cpu::Timed::new(daemon.spawn().context("starting rotorhild")?);
    // Generous: a blocking run on a loaded machine may run well below real time.
    let deadline = Instant::now() + Duration::from_secs_f64(60.0 + 60.0 * duration_s);
    let daemon_used = d.reap(deadline);
    let controller_used = ctrl.map(|c| c.reap(Instant::now() + Duration::from_secs(10)));
    if !daemon_used.status.is_some_and(|s| s.success()) {
        bail!("rotorhild ended with {:?}", daemon_used.status);
    }
    let s: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&summary).context("reading the daemon's summary")?,
    )?;
    std::fs::remove_dir_all(&dir).ok();
    Ok(Run {
        realtime_factor: s["realtime_factor"].as_f64().unwrap_or(f64::NAN),
        loop_wall_s: s["wall_time_s"].as_f64().unwrap_or(f64::NAN),
        digest: s["sensor_digest"].as_str().unwrap_or("").to_owned(),
        late: s["late_commands"].as_u64().unwrap_or(u64::MAX),
        p50_ns: [
            "step_compute_ns",
            "transport_send_ns",
            "controller_response_ns",
            "command_latency_ns",
        ]
        .map(|k| s["latency"][k]["p50"].as_u64()),
        daemon: daemon_used,
        controller: controller_used,
    })
}

fn cpu_cell(u: &cpu::Used) -> String {
    format!("{:>5.0} % ({:.2} s)", u.percent(), u.cpu.as_secs_f64())
}

/// Every controller with every mode, and the internal reference, as one table.
pub fn bench(
    p: &Programs,
    duration_s: f64,
    waits: &[WaitMode],
    controllers: &[Controller],
) -> anyhow::Result<()> {
    println!(
        "\nlockstep runs: rotorhild --mode lockstep --duration {duration_s}s ({} steps of 50 µs), loadavg {}",
        (duration_s * 20_000.0).round(),
        loadavg()
    );
    println!(
        "  RT = simulated s / wall s of the daemon's loop; CPU = user+sys of each process over the daemon's wall time (spawn to exit; 100 % = one core)"
    );
    println!(
        "{:<8} {:<16} {:>8} {:>8} {:>18} {:>18}  {:<7} digest",
        "wait", "controller", "RT", "loop s", "daemon CPU", "controller CPU", "late"
    );
    let internal = run(p, duration_s, WaitMode::DEFAULT, None, "int")?;
    println!(
        "{:<8} {:<16} {:>7.1}x {:>8.3} {:>18} {:>18}  {:<7} {}",
        "-",
        "internal:B",
        internal.realtime_factor,
        internal.loop_wall_s,
        cpu_cell(&internal.daemon),
        "-",
        internal.late,
        &internal.digest[..internal.digest.len().min(16)]
    );
    for &c in controllers {
        if let Some(why) = p.missing(c) {
            println!("{:<8} {:<16} skipped: {why}", "-", c.name());
            continue;
        }
        for &wait in waits {
            let tag = format!("{}{}", crate::bare::tag(wait), c as u8);
            match run(p, duration_s, wait, Some(c), &tag) {
                Ok(r) => {
                    let digest = match c {
                        Controller::Python => "(PD: its own)".to_owned(),
                        _ if r.digest == internal.digest => "= internal".to_owned(),
                        _ => format!("DIFFERS: {}", &r.digest[..r.digest.len().min(16)]),
                    };
                    println!(
                        "{:<8} {:<16} {:>7.1}x {:>8.3} {:>18} {:>18}  {:<7} {digest}",
                        short(wait),
                        c.name(),
                        r.realtime_factor,
                        r.loop_wall_s,
                        cpu_cell(&r.daemon),
                        r.controller.as_ref().map_or("-".into(), cpu_cell),
                        r.late,
                    );
                    let us =
                        |v: Option<u64>| v.map_or("-".into(), |n| format!("{:.2}", n as f64 / 1e3));
                    println!(
                        "{:<8} {:<16} p50 µs: tick {} = publish {} + … ; publish → controller's send {}; publish → answer in the daemon {}",
                        "",
                        "",
                        us(r.p50_ns[0]),
                        us(r.p50_ns[1]),
                        us(r.p50_ns[2]),
                        us(r.p50_ns[3]),
                    );
                }
                Err(e) => println!("{:<8} {:<16} failed: {e:#}", short(wait), c.name()),
            }
        }
    }
    println!("loadavg after the runs: {}", loadavg());
    Ok(())
}

fn short(w: WaitMode) -> String {
    match w {
        WaitMode::Hybrid { spin_ns } if spin_ns == WaitMode::DEFAULT_SPIN_NS => "hybrid".into(),
        w => w.to_string(),
    }
}
