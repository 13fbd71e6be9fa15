//! `--live`: the live view's start and finish around the loop (the view itself is the
//! `rotorhil-live` crate), and the observer that lets it share the loop's one observer slot
//! with the recorder.

use std::cell::RefCell;

use crossbeam_channel::Sender;
use rotorhil_live::{Live, LiveOptions, LiveOutcome, LivePort};
use rotorhil_plant::plant::PlantState;
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_record::RecordPort;
use rotorhil_rt::control::ControlServer;
use rotorhil_rt::histogram_log::IntervalLatency;
use rotorhil_rt::lockstep::Stepper;
use rotorhil_rt::manifest_json::ManifestJson;
use rotorhil_rt::realtime::StepObserver;

use crate::args::Args;
use crate::signals::StopSignals;

/// A live view in progress: the loop's port and the live thread.
pub type LiveView = (RefCell<LivePort>, Live);

/// `--live-control` on an address beyond this machine needs `--live-control-allow-remote`
/// (a usage error, exit 2, before anything starts); with it, a warning.
pub fn check_args(args: &Args) {
    let Some(addr) = args
        .live
        .filter(|a| args.live_control && !a.ip().is_loopback())
    else {
        return;
    };
    if !args.live_control_allow_remote {
        <Args as clap::CommandFactory>::command()
            .error(
                clap::error::ErrorKind::ArgumentConflict,
                format!(
                    "--live-control with --live {addr}: anyone who can reach {addr} could change the run (the live view has no authentication); serve on 127.0.0.1 and tunnel (ssh -L), or add --live-control-allow-remote"
                ),
            )
            .exit();
    }
    let warning = format!(
        "--live-control on {addr}: anyone who can reach it can change the run (speed, AMB, injections, faults); there is no authentication and no TLS"
    );
    eprintln!("rotorhild: warning: {warning}");
    tracing::warn!("{warning}");
}

/// Starts the server if `--live` asked for one. Returns the sender the histogram writer
/// should give its interval latencies to: with a live view, the live thread's, which passes
/// each on to `printer` (the status line's). The view logs `control`'s answered requests on
/// its events channel and, with `--live-control`, lets viewers make them.
pub fn start(
    args: &Args,
    manifest: &ManifestJson,
    printer: Sender<IntervalLatency>,
    control: &ControlServer,
) -> anyhow::Result<(Option<LiveView>, Sender<IntervalLatency>)> {
    let Some(addr) = args.live else {
        return Ok((None, printer));
    };
    let (tx, rx) = crossbeam_channel::bounded(1);
    let latency = Some((rx, printer));
    let options = LiveOptions {
        addr,
        rate_hz: args.live_rate_hz,
        control: args.live_control.then(|| control.handle()),
        requests: control.request_log(),
    };
    // The error names the flag and the address itself.
    let (port, live) = rotorhil_live::start(&options, manifest, latency)?;
    eprintln!(
        "rotorhild: live view on ws://{} ({} Hz, Foxglove WebSocket protocol, no authentication{})",
        live.addr(),
        1e9 / (port.every_steps() * manifest.step_ns) as f64,
        if args.live_control {
            "; viewers may control the run: service /rotorhil/control, parameters speed_rpm, amb_enabled"
        } else {
            "; read-only"
        }
    );
    Ok((Some((RefCell::new(port), live)), tx))
}

/// `--live-wait-s`: holds step 0 until a viewer subscribes to the sensors (or the wait ends,
/// or a signal stops the run).
pub fn wait_for_viewer(view: Option<&LiveView>, args: &Args, signals: &StopSignals) {
    let Some((_, live)) = view.filter(|_| args.live_wait_s > 0.0) else {
        return;
    };
    let wait = rotorhil_rt::cli_values::duration_s(args.live_wait_s);
    if live.wait_for_subscriber(wait, &signals.stop) {
        eprintln!("rotorhild: live view: a viewer subscribed");
    } else {
        eprintln!(
            "rotorhild: live view: no viewer subscribed within {} s; starting",
            args.live_wait_s
        );
    }
}

/// Stops the live thread (after the loop) and reports what the viewer got.
pub fn finish(view: LiveView) -> LiveOutcome {
    let (port, live) = view;
    live.finish(port.into_inner())
}

/// The recorder and the live view watching the loop through its one observer slot.
pub struct Both<'a> {
    record: Option<&'a RefCell<RecordPort>>,
    live: Option<&'a RefCell<LivePort>>,
}

impl<'a> Both<'a> {
    /// None when neither is on (the loop then has no observer at all).
    pub fn of(
        record: Option<&'a RefCell<RecordPort>>,
        live: Option<&'a RefCell<LivePort>>,
    ) -> Option<RefCell<Self>> {
        (record.is_some() || live.is_some()).then(|| RefCell::new(Both { record, live }))
    }
}

impl StepObserver for Both<'_> {
    fn stepped(&mut self, frame: &SensorFrame, stepper: &Stepper<'_>, state: &PlantState) {
        self.stepped_missing(frame, stepper, state, 0);
    }

    fn stepped_missing(
        &mut self,
        frame: &SensorFrame,
        stepper: &Stepper<'_>,
        state: &PlantState,
        missed: u64,
    ) {
        if let Some(r) = self.record {
            r.borrow_mut().stepped(frame, stepper, state);
        }
        if let Some(l) = self.live {
            l.borrow_mut()
                .stepped_missing(frame, stepper, state, missed);
        }
    }
}
