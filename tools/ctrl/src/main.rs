//! `rotorhil-ctrl`: a controller process. Runs the reference AMB controller (the `no_std`
//! firmware core of `plugins/controller`, built for the host) against a running `rotorhild`:
//! every sensor frame in, one command out, tagged with the step it answers.

use std::process::ExitCode;
use std::time::Duration;

use anyhow::{bail, Context};
use clap::Parser;
use rotorhil_iceoryx2::{ControllerClient, Endpoint};
use rotorhil_iceoryx2::{PROTOCOL_VERSION, STATUS_FINAL};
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
    /// Spin instead of blocking on the sensor event.
    #[arg(long)]
    busy_poll: bool,
    /// Give up when no frame comes for this long (s).
    #[arg(long, default_value_t = 10.0)]
    timeout_s: f64,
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
        busy_poll: bool,
        rig: &Rig,
    ) -> anyhow::Result<Self> {
        if transport == "iceoryx2" {
            return Ok(Client::Iceoryx2(
                ControllerClient::open(endpoint, "rotorhil-ctrl", busy_poll)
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
        let s = &rig.spec.sensors.amb;
        let lsb_m = 2.0 * s.adc_range_m / 2f64.powi(s.adc_bits as i32);
        Ok(Client::Can(
            rotorhil_socketcan::ControllerCan::open(iface, layout)
                .context("opening the CAN interface")?,
            lsb_m,
        ))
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

    /// CAN: a HELLO with a new run id came (the daemon restarted), once.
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

fn run(args: &Args) -> anyhow::Result<()> {
    let rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    let spec = ControllerSpec::resolve(&args.controller).context("loading the controller")?;
    let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
    let max_current = rig.spec.amplifier.current_limit_a - rig.spec.amb.bias_current_a;
    let mut controller =
        rotorhil_rt::controller_bridge::reference_controller(&spec, step_s, max_current)
            .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))?;
    let endpoint = Endpoint {
        rig: rig.spec.rig.name.clone(),
        prefix: args.iceoryx2_prefix.clone(),
    };
    let mut client = Client::open(&args.transport, &endpoint, args.busy_poll, &rig)?;
    // Scripts and tests may start the daemon once this line is out (over CAN either order works:
    // the daemon repeats its HELLO until this process answers it).
    eprintln!("rotorhil-ctrl: ready on {}", args.transport);
    let timeout = Duration::from_secs_f64(args.timeout_s.max(0.001));
    let (mut frames, mut gaps, mut last): (u64, u64, Option<u64>) = (0, 0, None);
    let mut earlier = Vec::with_capacity(8);
    loop {
        let Some(frame) = client.next_frame(timeout)? else {
            bail!(
                "no sensor frame from rotorhild for {} s (after {frames} frames)",
                args.timeout_s
            );
        };
        if frame.status & STATUS_FINAL != 0 {
            break;
        }
        if client.take_new_run() && last.is_some() {
            // A HELLO with a new run id: the daemon restarted and steps begin again at 0.
            eprintln!("rotorhil-ctrl: a new run started; resetting the controller");
            last = None;
            controller =
                rotorhil_rt::controller_bridge::reference_controller(&spec, step_s, max_current)
                    .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))?;
        }
        if let Some(l) = last {
            if frame.step <= l {
                // A frame seen already (or older): the controller steps once per sample.
                continue;
            }
            client.earlier_samples(&mut earlier);
            if frame.step != l + 1 + earlier.len() as u64 {
                gaps += 1;
            }
        }
        last = Some(frame.step);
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
        "rotorhil-ctrl: controller {} answered {frames} frames ({gaps} gaps, {} of a wrong version, {} rejected inputs); protocol v{}",
        spec.name,
        client.wrong_version(),
        controller.rejected_inputs(),
        PROTOCOL_VERSION
    );
    Ok(())
}
