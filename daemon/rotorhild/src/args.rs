//! Command-line arguments of `rotorhild`.

use std::path::PathBuf;
use std::time::Duration;

use clap::{Parser, ValueEnum};
use rotorhil_iceoryx2::WaitMode;
use rotorhil_rt::cli_values::{number_in, seconds_in};
use rotorhil_rt::pacing::Pacing;

/// How the loop is paced.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Mode {
    /// No clock: each step waits for the controller's answer; as fast as it allows.
    Lockstep,
    /// Absolute deadlines every step (SCHED_FIFO, pinned, memory locked where allowed).
    Realtime,
}

/// Which controller closes the loop.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ControllerChoice {
    /// The reference controller in-process, from `A`, `B` or a controller file.
    Internal(String),
    /// A controller in another process (iceoryx2 or SocketCAN).
    External,
}

impl std::str::FromStr for ControllerChoice {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "external" {
            return Ok(ControllerChoice::External);
        }
        match s.strip_prefix("internal:") {
            Some(name) if !name.is_empty() => Ok(ControllerChoice::Internal(name.to_owned())),
            _ => Err(format!(
                "`{s}`: expected internal:A, internal:B, internal:FILE or external"
            )),
        }
    }
}

/// The longest run `--duration` and `--steps` accept: a year of simulated time, far beyond any
/// bench run, and far from where step counts × step times overflow.
pub const MAX_RUN: Duration = Duration::from_secs(366 * 86_400);
/// Steps `--steps` accepts: a year at 20 kHz.
pub const MAX_STEPS: u64 = 366 * 86_400 * 20_000;

fn parse_duration(s: &str) -> Result<Duration, String> {
    let d = humantime::parse_duration(s)
        .map_err(|e| format!("`{s}`: {e} (examples: 10s, 500ms, 2m)"))?;
    if d.is_zero() {
        return Err(format!("`{s}` is zero: a run needs at least one step"));
    }
    if d > MAX_RUN {
        return Err(format!(
            "`{s}` is longer than {} days",
            MAX_RUN.as_secs() / 86_400
        ));
    }
    Ok(d)
}

fn parse_steps(s: &str) -> Result<u64, String> {
    let n: u64 = s
        .parse()
        .map_err(|_| format!("`{s}` is not a whole number of steps"))?;
    if !(1..=MAX_STEPS).contains(&n) {
        return Err(format!(
            "{n} is outside 1 to {MAX_STEPS} steps (a year at 20 kHz)"
        ));
    }
    Ok(n)
}

/// Every float-seconds flag goes through one checked parser (see `rotorhil_rt::cli_values`).
fn wait_timeout_s(s: &str) -> Result<f64, String> {
    seconds_in(s, 0.000_1..=86_400.0)
}

/// `--wait`: the one wait-spec parser of every end (`rotorhil_protocol::wait`).
fn wait_mode(s: &str) -> Result<WaitMode, String> {
    WaitMode::parse(s).map_err(|e| e.to_string())
}

/// At least 1 ms: a zero wait would never look for the controller at all (and over CAN it is
/// also the budget for taking a lost controller back).
fn connect_timeout_s(s: &str) -> Result<f64, String> {
    seconds_in(s, 0.001..=86_400.0)
}

fn live_wait_s(s: &str) -> Result<f64, String> {
    seconds_in(s, 0.0..=86_400.0)
}

/// Up to the loop's rate: at the built-in 50 µs step, 20 kHz is every step (the live view
/// checks it against the rig's step).
fn live_rate_hz(s: &str) -> Result<f64, String> {
    number_in(s, 0.001..=1e9, "Hz")
}

fn sweep_dwell_s(s: &str) -> Result<f64, String> {
    seconds_in(s, 0.001..=3_600.0)
}

fn speed_rpm(s: &str) -> Result<f64, String> {
    number_in(s, 0.0..=1e6, "rpm")
}

fn bitrate(s: &str) -> Result<f64, String> {
    number_in(s, 1e3..=1e8, "bit/s")
}

fn cpu(s: &str) -> Result<usize, String> {
    // CPU_SETSIZE: a larger index would overrun the affinity mask.
    let n: usize = s
        .parse()
        .map_err(|_| format!("`{s}` is not a CPU number"))?;
    if n >= 1024 {
        return Err(format!("{n} is outside CPUs 0 to 1023"));
    }
    Ok(n)
}

#[derive(Debug, Clone, Parser)]
#[command(
    name = "rotorhild",
    version,
    about = "The rotorhil plant daemon: the rig's rotor on its AMB, stepped at 20 kHz"
)]
pub struct Args {
    /// Rig file (default: the built-in config/rk4-amb.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Pacing.
    #[arg(long, value_enum, default_value_t = Mode::Realtime)]
    pub mode: Mode,
    /// The controller: internal:A, internal:B, internal:FILE or external.
    #[arg(long, default_value = "internal:B")]
    pub controller: ControllerChoice,
    /// Rotor speed (rpm).
    #[arg(long, default_value_t = 2000.0, value_parser = speed_rpm)]
    pub speed_rpm: f64,
    /// Run for this simulated time (e.g. 10s, 500ms).
    #[arg(long, value_parser = parse_duration, conflicts_with = "steps")]
    pub duration: Option<Duration>,
    /// Run for this many steps.
    #[arg(long, value_parser = parse_steps)]
    pub steps: Option<u64>,
    /// Steps between a sensor frame and the step its command is applied to (lockstep).
    #[arg(long, default_value_t = 1)]
    pub input_delay_steps: usize,
    /// Write HdrHistogram interval logs (.hlog) here.
    #[arg(long, value_name = "DIR")]
    pub histograms: Option<PathBuf>,
    /// Write the run's summary as JSON.
    #[arg(long, value_name = "FILE")]
    pub summary_json: Option<PathBuf>,
    /// SCHED_FIFO priority of the real-time loop (0 keeps SCHED_OTHER).
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(u8).range(0..=99))]
    pub fifo_priority: u8,
    /// CPU to pin the real-time loop to.
    #[arg(long, default_value_t = 1, value_parser = cpu)]
    pub cpu: usize,
    /// How the real-time loop waits for each deadline: `spin` on the clock (never sleeps; for
    /// a CPU of its own), `sleep` to `--spin-us` before it then spin, or `auto`: spin when the
    /// OS sets `--cpu` aside (isolcpus, nohz_full, an isolated cpuset) and the pin succeeds,
    /// else sleep. A spin under throttled RT (kernel.sched_rt_runtime_us) runs nice -20.
    #[arg(long, default_value_t = Pacing::Auto)]
    pub pacing: Pacing,
    /// Sleep pacing: wake this many µs before each deadline and spin the rest.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u64).range(0..=1_000_000))]
    pub spin_us: u64,
    /// Do not lock memory.
    #[arg(long)]
    pub no_mlock: bool,
    /// Stop at the first missed deadline instead of counting it.
    #[arg(long)]
    pub stop_on_overrun: bool,
    /// Only measure the pacing: a bare loop that waits for the same deadlines (as `--pacing`
    /// says) and does no work; `--summary-json` gets its figures.
    #[arg(long)]
    pub bare_loop: bool,
    /// Transport to an external controller: iceoryx2, or socketcan:IFACE[,classic|,packed=N][,divider=N]
    /// (CAN FD by default; classic CAN with scaled integers; a sensor frame every N steps, for
    /// real buses in real time). With an internal controller, can-loopback[,classic] puts it
    /// behind the CAN codec with no bus: the run of an external controller over a perfect bus.
    #[arg(long, default_value = "iceoryx2")]
    pub transport: String,
    /// Bit rates for the CAN bus-load estimate (vcan has none): nominal and data phase.
    #[arg(long, default_value_t = 1_000_000.0, value_parser = bitrate)]
    pub can_bitrate: f64,
    #[arg(long, default_value_t = 5_000_000.0, value_parser = bitrate)]
    pub can_data_bitrate: f64,
    /// iceoryx2 prefix: daemon and controllers must use the same; parallel runs use their own.
    #[arg(long, default_value = "rotorhil")]
    pub iceoryx2_prefix: String,
    /// How a lockstep wait for an external controller's answer waits: block (on the event, or
    /// poll(2) on CAN), spin (poll, a busy core), hybrid (poll up to the default 200 µs, yielding the CPU after 5 µs, then
    /// block) or hybrid:<N>us. A lost or gone controller is never spun for. See
    /// docs/protocol.md, "Waiting".
    #[arg(long, value_name = "MODE", default_value_t = WaitMode::DEFAULT, value_parser = wait_mode)]
    pub wait: WaitMode,
    /// Deprecated: `--wait spin` (kept so existing scripts run).
    #[arg(long, hide = true, conflicts_with = "wait")]
    pub busy_poll: bool,
    /// Lockstep: stop waiting for an external controller's answer after this long (s); the
    /// step goes on with the last good command and the answer counts late.
    #[arg(long, default_value_t = 2.0, value_parser = wait_timeout_s)]
    pub wait_timeout_s: f64,
    /// Wait this long for an external controller to connect before the first step (s).
    #[arg(long, default_value_t = 30.0, value_parser = connect_timeout_s)]
    pub connect_timeout_s: f64,
    /// Control-API socket (default: the rig's daemon.control_socket_path, else
    /// $XDG_RUNTIME_DIR/rotorhil/<rig>-<prefix>.sock, /run/rotorhil/ for root).
    #[arg(long, value_name = "PATH")]
    pub control_socket: Option<PathBuf>,
    /// No live status line.
    #[arg(long)]
    pub quiet: bool,
    /// Record every step's sensor frame and command, and the plant state (see
    /// `--record-state-every-steps`), to this MCAP file (written off the real-time thread; any
    /// step it could not keep is counted and reported).
    #[arg(long, value_name = "FILE", conflicts_with = "replay")]
    pub record: Option<PathBuf>,
    /// The recording's message encoding: `protobuf` (schema'd binary that Foxglove and the MCAP
    /// readers decode from the file; about a sixth of JSON's bytes) or `json`.
    #[arg(long, default_value = "protobuf", value_name = "ENCODING")]
    pub record_encoding: rotorhil_record::Encoding,
    /// Record the plant state at every N-th step (1: every step, which `rotorhil export
    /// --state` and the bench's true displacements read; the frames and commands are always
    /// recorded at every step).
    #[arg(long, default_value_t = 2000, value_name = "N",
          value_parser = clap::value_parser!(u64).range(1..=1_000_000_000))]
    pub record_state_every_steps: u64,
    /// Record a keyframe (the plant's and the loop's whole state) at every N-th step, from
    /// which `--replay FILE --from-step K` resumes instead of re-running from step 0 (0: none;
    /// at least 100). The default, 20000, is one a simulated second.
    #[arg(long, default_value_t = 20_000, value_name = "N", value_parser = keyframe_every_steps)]
    pub record_keyframe_every_steps: u64,
    /// Serve a live view over the Foxglove WebSocket protocol on IP:PORT (default
    /// 127.0.0.1:8765; port 0 lets the OS choose). No authentication, no TLS: anyone who can
    /// reach the address sees the run, so bind beyond 127.0.0.1 only on a trusted network
    /// (docs/live-view.md).
    #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = rotorhil_live::DEFAULT_ADDR,
          value_parser = rotorhil_live::parse_addr, conflicts_with_all = ["replay", "bare_loop"])]
    pub live: Option<std::net::SocketAddr>,
    /// Steps a second the live view sends (decimated from the loop's; what the viewer cannot
    /// take is dropped and counted, never waited for).
    #[arg(long, default_value_t = rotorhil_live::DEFAULT_RATE_HZ, value_name = "HZ", requires = "live",
          value_parser = live_rate_hz)]
    pub live_rate_hz: f64,
    /// Before step 0, wait up to this long for a viewer to subscribe to the sensor channel
    /// (0: start at once; a viewer then sees the run from when it connects).
    #[arg(long, default_value_t = 0.0, value_name = "S", requires = "live",
          value_parser = live_wait_s)]
    pub live_wait_s: f64,
    /// Let viewers change the run: the live view then offers the service `/rotorhil/control`
    /// (a request of `rotorhil ctl` in JSON, answered with its reply) and the parameters
    /// `speed_rpm` and `amb_enabled`, all through the control API's checks and queue, each
    /// request logged with its viewer. Refused with a --live address beyond this machine
    /// unless --live-control-allow-remote (no authentication: docs/live-view.md).
    #[arg(long, requires = "live")]
    pub live_control: bool,
    /// With --live-control, allow a --live address other than loopback: anyone who can reach
    /// it can then change the run (speed, AMB, injections, faults).
    #[arg(long, requires = "live_control")]
    pub live_control_allow_remote: bool,
    /// Stepped-sine injection like the rig's analyser, AXIS:AMPLITUDE_A:FROM_HZ:TO_HZ:POINTS
    /// (e.g. amb_x:0.1:10:800:30; AXIS as the rig's manifest names it, or x/y on a rig with
    /// one AMB): log-spaced frequencies from step 0, `--sweep-dwell-s` each, on top of the
    /// controller's command. Record it and read it with `rotorhil sweep --recording`.
    #[arg(long, value_name = "SPEC")]
    pub sine_sweep: Option<String>,
    /// Time at each sweep frequency (s): the first half settles, the second is measured.
    #[arg(long, default_value_t = 1.2, value_parser = sweep_dwell_s)]
    pub sweep_dwell_s: f64,
    /// Apply the events of the `timeline` array of this TOML file (e.g. a scenario file; its
    /// other keys are ignored) at their simulated times (`at_s`), each checked like a control
    /// request (see docs/protocol.md).
    #[arg(long, value_name = "FILE", conflicts_with = "replay")]
    pub timeline: Option<PathBuf>,
    /// A fault at a simulated time, TIME:KIND[:key=value,...] (repeatable), e.g.
    /// `0.5s:sensor_dropout:channel=amb_x,duration_s=0.1`: the keys of `rotorhil ctl fault`,
    /// checked against the rig like a control request.
    #[arg(long, value_name = "SPEC", value_parser = crate::fault_at::parse, conflicts_with = "replay")]
    pub fault_at: Vec<crate::fault_at::FaultAt>,
    /// Re-run a recording's command stream (and events) on the plant and check that it gives
    /// the recorded sensor stream bit for bit; exits non-zero at the first difference.
    #[arg(long, value_name = "FILE")]
    pub replay: Option<PathBuf>,
    /// With --replay: resume from the recording's latest keyframe at or before step K (from
    /// step 0 before the first keyframe) and check every frame from there on.
    #[arg(long, value_name = "K", requires = "replay")]
    pub from_step: Option<u64>,
}

/// `--record-keyframe-every-steps`: 0 (none) or at least
/// [`rotorhil_record::MIN_KEYFRAME_EVERY_STEPS`].
fn keyframe_every_steps(s: &str) -> Result<u64, String> {
    let n: u64 = s.parse().map_err(|e| format!("{e}"))?;
    let min = rotorhil_record::MIN_KEYFRAME_EVERY_STEPS;
    if n != 0 && !(min..=1_000_000_000).contains(&n) {
        return Err(format!(
            "{n}: expected 0 (no keyframes) or {min} to 1000000000 steps"
        ));
    }
    Ok(n)
}

impl Args {
    /// The transport's wait: `--wait`, or `spin` for the deprecated `--busy-poll`.
    pub fn wait_mode(&self) -> WaitMode {
        if self.busy_poll {
            WaitMode::Spin
        } else {
            self.wait
        }
    }
}
