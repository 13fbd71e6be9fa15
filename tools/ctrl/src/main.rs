//! `rotorhil-ctrl`: a controller process. Runs the reference AMB controller (the `no_std`
//! firmware core of `plugins/controller`, built for the host) against a running `rotorhild`:
//! every sensor frame in, one command out, tagged with the step it answers.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::Parser;
use rotorhil_iceoryx2::PROTOCOL_VERSION;
use rotorhil_iceoryx2::{AnswerTracker, ControllerClient, Endpoint, FrameKind, WaitMode};
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::rig::Rig;

#[derive(Debug, Parser)]
#[command(
    name = "rotorhil-ctrl",
    version,
    about = "The reference AMB controller as a separate process, over iceoryx2 or SocketCAN"
)]
struct Args {
    /// Transport to the daemon: iceoryx2, or can:IFACE[,classic|,packed[=N]][,divider=N] (the
    /// daemon's socketcan: spec is taken as it is; CAN FD by default; packed: every sample of a
    /// frame is filtered). Over CAN the controller answers the daemon's HELLO, so either may
    /// start first.
    #[arg(long, default_value = "iceoryx2")]
    transport: String,
    /// Controller: A, B (Table VII, built in) or a controller file.
    #[arg(long, default_value = "B")]
    controller: String,
    /// Rig file (for its name, step and current limit; default: the built-in rig).
    #[arg(long, value_name = "FILE")]
    config: Option<std::path::PathBuf>,
    /// iceoryx2 prefix; must match the daemon's.
    #[arg(long, default_value = "rotorhil")]
    iceoryx2_prefix: String,
    /// How to wait for the next sensor frame: block (on the event, or poll(2) on CAN), spin
    /// (poll, a busy core), hybrid (poll up to the default 200 µs, yielding the CPU after 5 µs, then block) or
    /// hybrid:<N>us. See docs/protocol.md, "Waiting".
    #[arg(long, value_name = "MODE", default_value_t = WaitMode::DEFAULT, value_parser = wait_mode)]
    wait: WaitMode,
    /// Deprecated: `--wait spin` (kept so existing scripts run).
    #[arg(long, hide = true, conflicts_with = "wait")]
    busy_poll: bool,
    /// Give up when no frame comes for this long (s; from 0.001 to 86400).
    #[arg(long, default_value_t = 10.0)]
    timeout_s: f64,
}

/// `--wait`: the one wait-spec parser of every end (`rotorhil_protocol::wait`).
fn wait_mode(s: &str) -> Result<WaitMode, String> {
    WaitMode::parse(s).map_err(|e| e.to_string())
}

impl Args {
    /// `--wait`, or `spin` for the deprecated `--busy-poll`.
    fn wait_mode(&self) -> WaitMode {
        if self.busy_poll {
            WaitMode::Spin
        } else {
            self.wait
        }
    }
}

fn main() -> ExitCode {
    match run(&Args::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("rotorhil-ctrl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

/// The controller's end of either transport.
/// One per process, made once, so variant sizes do not matter.
#[allow(clippy::large_enum_variant)]
enum Client {
    Iceoryx2(ControllerClient),
    Can(rotorhil_socketcan::ControllerCan, f64),
}

impl Client {
    fn open(
        transport: &str,
        endpoint: &Endpoint,
        wait: WaitMode,
        rig: &Rig,
    ) -> anyhow::Result<Self> {
        if transport == "iceoryx2" {
            return Ok(Client::Iceoryx2(
                ControllerClient::open(endpoint, "rotorhil-ctrl", wait)
                    .context("opening iceoryx2")?,
            ));
        }
        let Some(spec) = transport
            .strip_prefix("can:")
            .or_else(|| transport.strip_prefix("socketcan:"))
        else {
            bail!("--transport {transport}: expected iceoryx2 or can:IFACE[,classic|,packed[=N]][,divider=N]");
        };
        let spec = rotorhil_socketcan::CanSpec::parse(spec)
            .with_context(|| format!("--transport {transport}"))?;
        let (iface, layout) = (spec.iface.as_str(), spec.layout);
        let s = &rig.spec.sensor[0];
        let lsb_m = 2.0 * s.adc_range_m / 2f64.powi(s.adc_bits as i32);
        let mut can = rotorhil_socketcan::ControllerCan::open(iface, layout)
            .context("opening the CAN interface")?;
        can.set_wait_mode(wait);
        Ok(Client::Can(can, lsb_m))
    }

    fn next_frame(
        &mut self,
        timeout: Duration,
    ) -> anyhow::Result<Option<rotorhil_iceoryx2::SensorFrame>> {
        match self {
            Client::Iceoryx2(c) => Ok(c.next_frame(timeout)?),
            Client::Can(c, lsb) => {
                let f = c.next_frame(timeout, *lsb);
                if f.is_none() {
                    if let Some(h) = c.layout_mismatch {
                        bail!(
                            "the daemon's HELLO announces CAN layout {} (0 FD, 1 classic, 2 packed; a frame every {} steps), not this --transport's",
                            h.layout,
                            h.stride_steps
                        );
                    }
                }
                Ok(f)
            }
        }
    }

    fn send(&mut self, step: u64, x: f64, y: f64) -> anyhow::Result<()> {
        match self {
            Client::Iceoryx2(c) => Ok(c.send(step, x, y)?),
            Client::Can(c, _) => {
                if !c.send(step, x, y) {
                    bail!("the CAN write of the answer to step {step} failed");
                }
                Ok(())
            }
        }
    }

    /// The samples a packed CAN frame carried before its newest one (the frame holds the
    /// newest), as displacements; empty on other layouts.
    fn earlier_samples(&self, out: &mut Vec<(f64, f64)>) {
        out.clear();
        if let Client::Can(c, lsb) = self {
            let s = c.packed_samples();
            if let Some((_, earlier)) = s.split_last() {
                out.extend(earlier.iter().map(|p| {
                    (
                        f64::from(p.amb_x_code) * *lsb,
                        f64::from(p.amb_y_code) * *lsb,
                    )
                }));
            }
        }
    }

    /// Frames passed over to answer a newer one (iceoryx2 in real time).
    fn skipped(&self) -> u64 {
        match self {
            Client::Iceoryx2(c) => c.skipped,
            Client::Can(..) => 0,
        }
    }

    /// CAN: a HELLO with a new run id came (the daemon restarted), once. (iceoryx2 frames carry
    /// the run id themselves: the answer tracker sees it.)
    fn take_new_run(&mut self) -> bool {
        match self {
            Client::Iceoryx2(_) => false,
            Client::Can(c, _) => c.take_new_run(),
        }
    }

    fn wrong_version(&self) -> u64 {
        match self {
            Client::Iceoryx2(c) => c.wrong_version,
            Client::Can(c, _) => c.counters.wrong_version,
        }
    }
}

/// `--timeout-s` as a duration, refused unless it is a number from 1 ms to a day.
fn frame_timeout(timeout_s: f64) -> anyhow::Result<Duration> {
    const RANGE_S: std::ops::RangeInclusive<f64> = 0.001..=86_400.0;
    if !RANGE_S.contains(&timeout_s) {
        bail!(
            "--timeout-s {timeout_s}: expected a number of seconds from {} to {}",
            RANGE_S.start(),
            RANGE_S.end()
        );
    }
    Ok(Duration::from_secs_f64(timeout_s))
}

fn run(args: &Args) -> anyhow::Result<()> {
    let rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    let spec = ControllerSpec::resolve(&args.controller).context("loading the controller")?;
    let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
    let max_current = rig.max_control_current_a();
    let timeout = frame_timeout(args.timeout_s)?;
    let new_controller = || {
        rotorhil_rt::controller_bridge::reference_controller(&spec, step_s, max_current)
            .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))
    };
    let mut controller = new_controller()?;
    let endpoint = Endpoint {
        rig: rig.spec.rig.name.clone(),
        prefix: args.iceoryx2_prefix.clone(),
    };
    let mut client = Client::open(&args.transport, &endpoint, args.wait_mode(), &rig)?;
    // Scripts and tests may start the daemon once this line is out (over CAN either order works:
    // the daemon repeats its HELLO until this process answers it).
    eprintln!(
        "rotorhil-ctrl: ready on {} (wait {})",
        args.transport,
        args.wait_mode()
    );
    let (mut frames, mut gaps): (u64, u64) = (0, 0);
    let mut earlier = Vec::with_capacity(8);
    let mut order = AnswerTracker::new();
    loop {
        let Some(frame) = client.next_frame(timeout)? else {
            bail!(
                "no sensor frame from rotorhild for {} s (after {frames} frames)",
                args.timeout_s
            );
        };
        if client.take_new_run() && order.last_answered().is_some() {
            // A HELLO with a new run id: the daemon restarted and steps begin again at 0.
            eprintln!(
                "rotorhil-ctrl: a new run started (CAN HELLO); the controller's state is reset"
            );
            order = AnswerTracker::new();
            controller = new_controller()?;
        }
        let last = order.last_answered();
        match order.classify(&frame) {
            FrameKind::Final => break,
            // A frame seen already (or older): the controller steps once per sample.
            FrameKind::Repeat => continue,
            FrameKind::NewRun { previous_run_id } => {
                eprintln!(
                    "rotorhil-ctrl: a new run (id {:08x}, was {previous_run_id:08x}) starts at step {}: the controller's state is reset",
                    frame.run_id, frame.step
                );
                controller = new_controller()?;
            }
            FrameKind::Answer => {
                if let Some(l) = last {
                    client.earlier_samples(&mut earlier);
                    if frame.step != l + 1 + earlier.len() as u64 {
                        gaps += 1;
                    }
                }
            }
        }
        frames += 1;
        // A packed frame: the controller filters every sample, and answers the newest.
        client.earlier_samples(&mut earlier);
        for &(x, y) in &earlier {
            controller.step(x, y);
        }
        let (ix, iy) = controller.step(frame.amb_x_m, frame.amb_y_m);
        client.send(frame.step, ix, iy)?;
    }
    eprintln!(
        "rotorhil-ctrl: controller {} answered {frames} frames ({gaps} gaps, {} skipped behind real time, {} of a wrong version, {} rejected inputs); protocol v{}",
        spec.name,
        client.skipped(),
        client.wrong_version(),
        controller.rejected_inputs(),
        PROTOCOL_VERSION
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::frame_timeout;

    #[test]
    fn a_timeout_out_of_range_is_an_error_not_a_panic() {
        for bad in [1e300, f64::INFINITY, f64::NAN, -1.0, 0.0, 1e-9] {
            let e = frame_timeout(bad).expect_err("refused").to_string();
            assert!(e.contains("--timeout-s"), "{e}");
        }
        assert_eq!(
            frame_timeout(2.5).expect("fine"),
            std::time::Duration::from_millis(2500)
        );
    }
}
