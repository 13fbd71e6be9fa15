//! `rotorhil-ctrl`: a controller process. Runs the reference AMB controller (the `no_std`
//! firmware core of `plugins/controller`, built for the host) against a running `rotorhild`:
//! the manifest first, then every sensor frame in, one command out, tagged with the step it
//! answers. One axis controller per axis of the manifest (`rotorhil_client::AxesController`):
//! no rig layout is assumed.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::Parser;
use rotorhil_client::v2::name_str;
use rotorhil_client::{
    AnswerTracker, AxesController, ControllerClient, Endpoint, FrameKind, Manifest, SensorFrame,
    WaitMode, PROTOCOL_VERSION,
};
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::rig::Rig;

use rotorhil_rt::controller_bridge::axis_design;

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
    /// Controller: A, B (Table VII, built in), B2 (the two-AMB rig's, built in) or a controller
    /// file.
    #[arg(long, default_value = "B")]
    controller: String,
    /// Rig file: its name names the iceoryx2 services; over CAN, which has no manifest
    /// service, its manifest is the one the daemon's HELLO must announce (default: the
    /// built-in rig). Everything else comes from the daemon's manifest.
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
    /// CAN, with the rig's manifest (CAN has no manifest service).
    Can(rotorhil_client::can::ControllerCan, Manifest),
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
        let spec = rotorhil_client::can::CanSpec::parse(spec)
            .with_context(|| format!("--transport {transport}"))?;
        let (iface, layout) = (spec.iface.as_str(), spec.layout);
        // CAN has no manifest service: the rig file's manifest, which the daemon's
        // HELLO_MANIFEST must announce (checked at the handshake).
        let manifest = rotorhil_plant::manifest::manifest(rig);
        let mut can = rotorhil_client::can::ControllerCan::open(iface, layout, &manifest)
            .context("opening the CAN interface")?;
        can.set_wait_mode(wait);
        Ok(Client::Can(can, manifest))
    }

    /// The run's manifest (over iceoryx2 the daemon's, waited for up to `timeout`).
    fn manifest(&mut self, timeout: Duration) -> anyhow::Result<Manifest> {
        match self {
            Client::Iceoryx2(c) => Ok(*c.manifest(timeout)?),
            Client::Can(_, m) => Ok(*m),
        }
    }

    /// The manifest changed (a daemon restarted with another rig), once.
    fn take_manifest_changed(&mut self) -> bool {
        match self {
            Client::Iceoryx2(c) => c.take_manifest_changed(),
            Client::Can(..) => false,
        }
    }

    fn next_frame(&mut self, timeout: Duration) -> anyhow::Result<Option<SensorFrame>> {
        match self {
            Client::Iceoryx2(c) => Ok(c.next_frame(timeout)?),
            Client::Can(c, _) => {
                let f = c.next_frame(timeout)?;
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

    fn send(&mut self, step: u64, currents_a: &[f64]) -> anyhow::Result<()> {
        match self {
            Client::Iceoryx2(c) => Ok(c.send(step, currents_a)?),
            Client::Can(c, _) => Ok(c.send(step, currents_a)?),
        }
    }

    /// The samples a packed CAN frame carried before its newest one (the frame holds the
    /// newest), as displacements of every sensor channel; empty on other layouts.
    fn earlier_samples(&self, out: &mut Vec<Vec<f64>>) {
        out.clear();
        if let Client::Can(c, m) = self {
            let s = c.packed_samples();
            if let Some((_, earlier)) = s.split_last() {
                out.extend(earlier.iter().map(|p| {
                    m.sensors()
                        .iter()
                        .zip(p.codes)
                        .map(|(ch, code)| f64::from(code) * ch.metres_per_code)
                        .collect()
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
    let timeout = frame_timeout(args.timeout_s)?;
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
    let mut manifest = client.manifest(timeout)?;
    // Each axis its own section of the controller (a named `[axis.<name>]` one, else `[x]` or
    // `[y]` by its direction), as the daemon's internal controller and the analyses use.
    let new_controller = |m: &Manifest| {
        AxesController::with_designs(m, |a| {
            axis_design(
                spec.for_axis(name_str(&a.name), a.angle_rad),
                spec.total_gain,
            )
        })
        .map_err(|e| anyhow::anyhow!("controller {} on rig {}: {e}", spec.name, m.rig_name()))
    };
    let mut controller = new_controller(&manifest)?;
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
            controller = new_controller(&manifest)?;
        }
        if client.take_manifest_changed() {
            manifest = client.manifest(timeout)?;
            eprintln!(
                "rotorhil-ctrl: a new manifest ({:08x}, rig {}, {} axes): the controller is rebuilt",
                manifest.id,
                manifest.rig_name(),
                manifest.axis_count
            );
            controller = new_controller(&manifest)?;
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
                controller = new_controller(&manifest)?;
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
        for sample in &earlier {
            controller.step(sample);
        }
        let currents = controller.step(frame.sensors_m());
        client.send(frame.step, currents)?;
    }
    eprintln!(
        "rotorhil-ctrl: controller {} on {} axes of rig {} answered {frames} frames ({gaps} gaps, {} skipped behind real time, {} of a wrong version, {} rejected inputs); protocol v{}",
        spec.name,
        manifest.axis_count,
        manifest.rig_name(),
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
