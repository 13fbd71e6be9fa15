//! Wiring: rig → plant, controller, pacing, then the summary.

use std::sync::atomic::Ordering;

use std::sync::atomic::AtomicBool;
use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, ensure, Context};
use rotorhil_iceoryx2::{DaemonTransport, Endpoint};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::control::{ControlServer, EventLimits};
use rotorhil_rt::controller_bridge::internal_controller;
use rotorhil_rt::histogram_log;
use rotorhil_rt::histograms::{Histograms, Metric};
use rotorhil_rt::link_faults::FaultCounters;
use rotorhil_rt::lockstep::{InternalController, LockstepOptions, Stepper, MAX_INPUT_DELAY_STEPS};
use rotorhil_rt::timeline::Timeline;

use crate::source::Source;
use rotorhil_rt::realtime::{
    run_bare_loop, run_realtime, LoopLinks, OverrunPolicy, RealtimeOptions, Status,
};
use rotorhil_rt::rt_setup::{setup_paced_thread, PacedSetup};

use crate::args::{Args, ControllerChoice, Mode};
use crate::exit::Ended;
use crate::signals::StopSignals;
use crate::summary::{Latency, RejectedCommands, Summary};
use rotorhil_rt::cli_values::duration_s;

/// Steps between two status snapshots (0.25 s of simulated time at 50 µs).
const STATUS_EVERY_STEPS: u64 = 5_000;

pub fn run(args: &Args) -> anyhow::Result<Ended> {
    if let Some(path) = &args.replay {
        crate::replay::run(args, path)?;
        return Ok(Ended::Completed);
    }
    ensure!(
        args.input_delay_steps <= MAX_INPUT_DELAY_STEPS,
        "--input-delay-steps {} is above the maximum {MAX_INPUT_DELAY_STEPS}",
        args.input_delay_steps
    );
    crate::outputs::check_summary_path(args.summary_json.as_deref())?;
    crate::live::check_args(args);
    let rig = Rig::builtin_or_load(args.config.as_deref()).context("loading the rig")?;
    ensure!(
        args.speed_rpm <= rig.spec.plant.max_speed_rpm,
        "--speed-rpm {} is above the rig's plant.max_speed_rpm {}",
        args.speed_rpm,
        rig.spec.plant.max_speed_rpm
    );
    let step_ns = rig.spec.rig.time_step_ns;
    let rt_options = RealtimeOptions {
        period_ns: step_ns,
        spin_ns: args.spin_us * 1000,
        fifo_priority: (args.fifo_priority > 0).then_some(args.fifo_priority),
        cpu: Some(args.cpu),
        lock_memory: !args.no_mlock,
        overrun: if args.stop_on_overrun
            || rig.spec.daemon.overrun_policy == rotorhil_plant::rig::OverrunPolicy::Stop
        {
            OverrunPolicy::Stop
        } else {
            OverrunPolicy::CountAndContinue
        },
        max_steps: None,
    };
    let event_limits = EventLimits::from_rig(&rig, args.input_delay_steps as u64);
    let sweep_events = match &args.sine_sweep {
        Some(spec) => sine_sweep_events(spec, args.sweep_dwell_s, step_ns, &event_limits)?,
        None => Vec::new(),
    };
    // A sweep alone sets the run's length (its last point); a timeline does not.
    let sweep_end = sweep_events.last().map(|e| e.step + 1);
    let mut events = sweep_events;
    if let Some(path) = &args.timeline {
        events.extend(
            Timeline::load_scheduled(path, &event_limits, step_ns)
                .map_err(|e| anyhow::anyhow!("--timeline: {e}"))?,
        );
    }
    for f in &args.fault_at {
        let mut event = f.event;
        if let Err(e) = event.event.resolve(&event_limits) {
            // A usage error like clap's own (exit 2), naming the flag and the value.
            <Args as clap::CommandFactory>::command()
                .error(
                    clap::error::ErrorKind::ValueValidation,
                    format!("invalid value '{}' for '--fault-at <SPEC>': {e}", f.spec),
                )
                .exit();
        }
        events.push(event.scheduled(step_ns));
    }
    let steps = args
        .steps
        .or(args
            .duration
            .map(|d| d.as_nanos().div_ceil(u128::from(step_ns)) as u64))
        .or(sweep_end);
    // Simulated time in ns must fit a u64 (584 years; the flags allow one).
    ensure!(
        steps.is_none_or(|n| n.checked_mul(step_ns).is_some()),
        "--steps/--duration: {} steps of {step_ns} ns overflow the simulated clock",
        steps.unwrap_or(0)
    );
    if args.bare_loop {
        bare_loop(args, &rt_options, steps.unwrap_or(20_000 * 10))?;
        return Ok(Ended::Completed);
    }
    // Before anything the run must finish (the bare loop above has nothing to finish and keeps
    // the default: a signal ends it), so a stop signal from here on ends the run cleanly.
    let signals = StopSignals::install()?;
    let plant = Plant::new(&rig, false).context("building the plant")?;
    let manifest = rotorhil_plant::manifest::manifest(&rig);
    let max_current = rig.max_control_current_a();
    let (mut source, controller_name) = match &args.controller {
        ControllerChoice::Internal(name) => {
            let spec = ControllerSpec::resolve(name).context("loading the controller")?;
            let c = internal_controller(&spec, &manifest, plant.step_s, max_current)
                .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))?;
            if args.transport.starts_with(CAN_LOOPBACK) {
                can_loopback(args, c, &manifest, &spec.name)?
            } else {
                (Source::Internal(c), format!("internal:{}", spec.name))
            }
        }
        ControllerChoice::External if args.transport.starts_with("socketcan:") => {
            can_source(args, &args.transport["socketcan:".len()..], &rig)?
        }
        ControllerChoice::External => {
            if args.transport != "iceoryx2" {
                bail!(
                    "--transport {}: expected iceoryx2 or socketcan:IFACE[,classic|,packed=N][,divider=N]",
                    args.transport
                );
            }
            let endpoint = Endpoint {
                rig: rig.spec.rig.name.clone(),
                prefix: args.iceoryx2_prefix.clone(),
            };
            let manifest = rotorhil_plant::manifest::manifest(&rig);
            let mut t = DaemonTransport::open(
                &endpoint,
                &manifest,
                args.wait_mode(),
                duration_s(args.wait_timeout_s),
            )
            .context("opening the iceoryx2 transport")?;
            t.set_lockstep(args.mode == Mode::Lockstep);
            t.set_reconnect_timeout(duration_s(args.connect_timeout_s));
            (
                Source::Iceoryx2(t),
                format!(
                    "external:iceoryx2 ({}/{})",
                    args.iceoryx2_prefix,
                    endpoint.service("*")
                ),
            )
        }
    };

    // From here on a stop signal also ends the transport's waits (the handshake and lockstep).
    source.set_stop_flag(&signals.stop);
    if !wait_for_peer(&mut source, args.connect_timeout_s, &signals) {
        if let Some(sig) = signals.name() {
            bail!("stopped by {sig} while waiting for the controller to connect (no run)");
        }
        let hint = if let Some(v) = source.foreign_version() {
            format!("a controller of protocol version {v} answered; this daemon speaks CAN protocol version {}: update the controller", rotorhil_socketcan::codec::PROTOCOL_VERSION)
        } else if args.transport.starts_with("socketcan:") {
            "start rotorhil-ctrl --transport can:IFACE with the same rig file on the same interface; it answers the daemon's HELLO".to_owned()
        } else {
            format!(
                "start rotorhil-ctrl with --iceoryx2-prefix {}",
                args.iceoryx2_prefix
            )
        };
        bail!(
            "no controller connected over {} within {} s ({hint})",
            args.transport,
            args.connect_timeout_s,
        );
    }
    let stop = Arc::clone(&signals.stop);
    let options = LockstepOptions {
        steps: steps.unwrap_or(u64::MAX),
        input_delay_steps: args.input_delay_steps,
        events,
        max_current_a: max_current,
        answer_stride_steps: source.answer_stride_steps(),
        safe_action: match rig.spec.daemon.missing_command_action {
            rotorhil_plant::rig::MissingCommandAction::Hold => None,
            rotorhil_plant::rig::MissingCommandAction::Zero => Some((
                rig.spec.daemon.missing_command_limit_steps,
                rotorhil_plant::plant::Command::default(),
            )),
        },
        manifest,
    };
    let mut state = plant.initial_state(args.speed_rpm * RAD_PER_S_PER_RPM);
    let mut stepper = Stepper::new(&plant, &options);
    stepper.set_link_seed(rig.spec.plant.noise_seed);
    let loop_log = rotorhil_rt::loop_log::LoopLog::new(rotorhil_rt::loop_log::LOOP_LOG_CAPACITY);
    stepper.set_loop_log(Arc::clone(&loop_log));
    let logger_stop = Arc::new(AtomicBool::new(false));
    let logger = rotorhil_rt::loop_log::spawn_logger(loop_log, Arc::clone(&logger_stop));
    let recording = match &args.record {
        Some(path) => {
            let info = rotorhil_record::RunInfo {
                format: rotorhil_record::FORMAT.to_owned(),
                rig_source: rig.source.clone(),
                rig_fingerprint: rotorhil_record::rig_fingerprint(&rig),
                plant: plant.description.clone(),
                step_ns,
                speed_rpm: args.speed_rpm,
                input_delay_steps: stepper.input_delay_steps(),
                controller: controller_name.clone(),
                mode: format!("{:?}", args.mode).to_lowercase(),
                state_count: plant.state_count(),
                manifest: rotorhil_rt::manifest_json::ManifestJson::of(&manifest),
                message_encoding: args.record_encoding,
                state_every_steps: args.record_state_every_steps,
                keyframe_every_steps: args.record_keyframe_every_steps,
            };
            stepper.set_keyframe_every(args.record_keyframe_every_steps);
            let keyframe = rotorhil_rt::keyframe::KeyframeBuf::for_plant(&plant);
            Some(crate::outputs::start_recording(
                path,
                &info,
                &keyframe,
                args.mode == Mode::Lockstep,
            )?)
        }
        None => None,
    };
    let (tx, rx) = crossbeam_channel::bounded::<Status>(4);
    let (latency_tx, latency_rx) = crossbeam_channel::bounded(1);
    let manifest_json = rotorhil_rt::manifest_json::ManifestJson::of(&manifest);
    let socket = rotorhil_rt::control::socket_path::daemon_socket_path(
        args.control_socket.as_deref(),
        rig.spec.daemon.control_socket_path.as_deref(),
        &rig.spec.rig.name,
        &args.iceoryx2_prefix,
    )
    .context("choosing the control socket")?;
    // Before the live view, which logs its requests and lets viewers make them.
    let (control, port) = ControlServer::start(&socket, event_limits, &manifest)
        .with_context(|| format!("starting the control API on {}", socket.display()))?;
    let (live, latency_tx) = crate::live::start(args, &manifest_json, latency_tx, &control)?;
    let interval_ns = (rig.spec.daemon.histogram_interval_s * 1e9) as u64;
    let (mut histograms, hlog_writer) =
        histogram_log::start(args.histograms.as_deref(), interval_ns, Some(latency_tx))
            .context("starting the histogram writer (--histograms)")?;
    let printer = (!args.quiet).then(|| {
        std::thread::spawn(move || crate::status::print_status(rx, latency_rx, step_ns, &manifest))
    });

    let both = crate::live::Both::of(
        recording.as_ref().map(|r| &r.0),
        live.as_ref().map(|l| &l.0),
    );
    let links = LoopLinks {
        observer: both
            .as_ref()
            .map(|b| b as &std::cell::RefCell<dyn rotorhil_rt::realtime::StepObserver>),
        status: Some(&tx),
        control: Some(&port),
        status_every: STATUS_EVERY_STEPS,
        stop: &stop,
        planes: rotorhil_rt::sensor_planes::Planes::new(&manifest),
        window_max_m2: std::cell::Cell::new([0.0; rotorhil_protocol::v2::MAX_SENSORS]),
    };
    let mut warnings = source.warnings();
    let mut pacing = None;
    crate::live::wait_for_viewer(live.as_ref(), args, &signals);
    let started = Instant::now();
    let (done_steps, missed) = match args.mode {
        Mode::Lockstep => {
            let limit = steps.unwrap_or(u64::MAX);
            let k = crate::lockstep_loop::run(
                limit,
                &mut stepper,
                &mut state,
                &mut source,
                &mut histograms,
                &links,
                started,
            );
            (k, 0)
        }
        Mode::Realtime => {
            stepper.set_waits_for_answers(false);
            // Every helper thread (status, control API, histogram writer, recorder, logger,
            // transport) is running by now, so the set-up can move them all off the loop's CPU.
            let setup = setup_paced_thread(&rt_options, args.pacing);
            report_setup(&setup);
            pacing = Some(setup.plan.name().to_owned());
            warnings.extend(setup.warnings);
            let rt = RealtimeOptions {
                max_steps: steps,
                ..rt_options.clone()
            };
            let c = run_realtime(
                &mut stepper,
                &mut state,
                &mut source,
                &rt,
                setup.plan.wait,
                &mut histograms,
                &links,
            );
            (c.steps, c.missed_deadlines)
        }
    };
    // The run is over (its steps, or a signal): finish everything, each output on its own.
    source.finish(state.step);
    logger_stop.store(true, Ordering::Release);
    let _ = logger.join();
    let wall_time_s = started.elapsed().as_secs_f64();
    histograms.finish(started.elapsed().as_nanos() as u64);
    let log = hlog_writer.join();
    // No request can be applied any more: one waiting for the loop is answered at once.
    control.stop_serving();
    let live = live.map(crate::live::finish);
    drop(tx);
    let control_rejected = control.rejected_lines.load(Ordering::Relaxed);
    let control_refused_faults = control.refused_faults.load(Ordering::Relaxed);
    drop(control);
    if let Some(p) = printer {
        let _ = p.join();
    }
    let rejected = stepper.rejections();
    let outcome = stepper.finish(&state);
    let recording = recording.map(|r| crate::outputs::finish_recording(r, &outcome));
    if let Some(f) = &outcome.plant_fault {
        warnings.push(format!(
            "the plant faulted at step {}: {}; the run stopped there",
            f.step, f.detail
        ));
    }
    let sim_time_s = (done_steps * step_ns) as f64 * 1e-9;
    let transport = source.transport_counters();
    let mut summary = Summary {
        mode: format!("{:?}", args.mode).to_lowercase(),
        pacing,
        controller: controller_name,
        transport,
        plant: plant.description.clone(),
        speed_rpm: args.speed_rpm,
        step_ns,
        steps: done_steps,
        sim_time_s,
        wall_time_s,
        realtime_factor: if wall_time_s > 0.0 {
            sim_time_s / wall_time_s
        } else {
            0.0
        },
        missed_deadlines: missed,
        late_commands: outcome.late_commands,
        safe_action_steps: outcome.safe_action_steps,
        rejected_commands: RejectedCommands::new(rejected, transport.as_ref()),
        rejected_control_lines: control_rejected,
        touchdown_contacts: outcome.touchdown_contacts,
        peak_coil_current_a: outcome.stats.peak_coil_current_a,
        sensors: outcome.stats,
        latency: latency(&log.totals),
        sensor_digest: outcome.sensor_digest.clone(),
        events: outcome.applied_events.clone(),
        faults: FaultCounters {
            refused: outcome.faults.refused + control_refused_faults,
            ..outcome.faults
        },
        warnings: Vec::new(),
        stopped_by_signal: signals.name().map(str::to_owned),
        recording,
        histograms: crate::outputs::histogram_logs(args.histograms.as_deref(), &log),
        peak_rss_bytes: crate::summary::peak_rss_bytes(),
        plant_fault: outcome.plant_fault.clone(),
        live,
    };
    warnings.extend(summary.derived_warnings());
    summary.warnings = warnings;
    crate::print::print_summary(&summary);
    let mut ended = if summary.plant_fault.is_some() {
        Ended::PlantFault
    } else if summary.output_failed() {
        Ended::OutputFailed
    } else {
        Ended::Completed
    };
    if let Some(path) = &args.summary_json {
        if let Err(e) = crate::outputs::write_summary_json(path, &summary) {
            eprintln!("rotorhild: error: {e:#} (the summary above is complete)");
            if ended == Ended::Completed {
                ended = Ended::OutputFailed;
            }
        }
    }
    Ok(ended)
}

/// Waits for an external controller in short slices, so a stop signal is not held up by a
/// long `--connect-timeout-s`.
fn wait_for_peer(source: &mut Source, timeout_s: f64, signals: &StopSignals) -> bool {
    let deadline = Instant::now() + duration_s(timeout_s);
    loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if source.wait_for_peer(left.min(std::time::Duration::from_millis(100))) {
            return true;
        }
        if left.is_zero() || signals.stopped() {
            return false;
        }
    }
}

/// The SocketCAN source of `--transport socketcan:IFACE[,classic|,packed=N][,divider=N]` (parsed
/// by `rotorhil_socketcan::CanSpec`), with the bus load the configured bit rates would see
/// reported (a warning above 70 %, also kept on the transport for the summary).
fn can_source(args: &Args, spec: &str, rig: &Rig) -> anyhow::Result<(Source, String)> {
    let rates = rotorhil_socketcan::BitRates {
        nominal_bit_per_s: args.can_bitrate,
        data_bit_per_s: args.can_data_bitrate,
    };
    let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
    let wait = duration_s(args.wait_timeout_s);
    let manifest = rotorhil_plant::manifest::manifest(rig);
    let (mut t, description) =
        rotorhil_socketcan::DaemonCan::from_spec(spec, &manifest, step_s, rates, wait)
            .with_context(|| format!("--transport {}", args.transport))?;
    eprintln!("rotorhild: {description}");
    for w in t.warnings() {
        eprintln!("rotorhild: warning: {w}");
    }
    t.set_reconnect_timeout(duration_s(args.connect_timeout_s));
    t.set_wait_mode(args.wait_mode());
    Ok((Source::Can(t), description))
}

/// `--transport can-loopback[,classic]` with an internal controller: the controller behind the
/// CAN codec of that layout, no bus (`rotorhil_socketcan::loopback`): the run an external
/// controller gives over a perfect CAN bus, which the vcan tests compare a classic run with.
const CAN_LOOPBACK: &str = "can-loopback";

/// The internal controller `c` behind the CAN codec of `--transport can-loopback[,…]` (parsed
/// by `rotorhil_socketcan::CanSpec`, the interface part being `can-loopback`).
fn can_loopback(
    args: &Args,
    c: InternalController,
    manifest: &rotorhil_protocol::v2::Manifest,
    name: &str,
) -> anyhow::Result<(Source, String)> {
    let spec = rotorhil_socketcan::CanSpec::parse(&args.transport)
        .with_context(|| format!("--transport {}", args.transport))?;
    ensure!(
        spec.iface == CAN_LOOPBACK,
        "--transport {}: expected {CAN_LOOPBACK}[,classic]",
        args.transport
    );
    let layout = spec.layout;
    let c = rotorhil_socketcan::CodecLoopback::new(c, &spec, manifest)
        .with_context(|| format!("--transport {}", args.transport))?;
    let frames = rotorhil_socketcan::loopback::frames_per_step(
        layout,
        rotorhil_socketcan::codec::Counts::of(manifest),
    );
    Ok((
        Source::CanLoopback(c),
        format!(
            "internal:{name} behind the CAN codec ({layout:?}, {frames} frame(s) a step, no bus)"
        ),
    ))
}

/// `--sine-sweep AXIS:AMPLITUDE_A:FROM_HZ:TO_HZ:POINTS` as scheduled injection events, the
/// axis named as the rig's manifest names it and resolved against `limits`' rig.
fn sine_sweep_events(
    spec: &str,
    dwell_s: f64,
    step_ns: u64,
    limits: &EventLimits,
) -> anyhow::Result<Vec<rotorhil_rt::lockstep::ScheduledEvent>> {
    use rotorhil_rt::lockstep::ChannelName;
    let parts: Vec<&str> = spec.split(':').collect();
    let [axis, amplitude, from, to, points] = parts.as_slice() else {
        bail!("--sine-sweep {spec}: expected AXIS:AMPLITUDE_A:FROM_HZ:TO_HZ:POINTS, e.g. amb_x:0.1:10:800:30");
    };
    let axis = ChannelName::new(axis).map_err(|e| anyhow::anyhow!("--sine-sweep {spec}: {e}"))?;
    let num = |name: &str, t: &str| -> anyhow::Result<f64> {
        t.parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v > 0.0)
            .ok_or_else(|| {
                anyhow::anyhow!("--sine-sweep {spec}: {name} `{t}` is not a positive number")
            })
    };
    let (amplitude, from, to) = (
        num("amplitude", amplitude)?,
        num("FROM_HZ", from)?,
        num("TO_HZ", to)?,
    );
    let nyquist = 0.5e9 / step_ns as f64;
    ensure!(
        from <= to && to < nyquist,
        "--sine-sweep {spec}: expected FROM_HZ <= TO_HZ < {nyquist} Hz (the loop's Nyquist frequency)"
    );
    let points: usize = points
        .parse()
        .ok()
        .filter(|p| (1..=10_000).contains(p))
        .ok_or_else(|| {
            anyhow::anyhow!("--sine-sweep {spec}: POINTS `{points}` is not 1 to 10000")
        })?;
    let dwell_steps = ((dwell_s * 1e9) / step_ns as f64).round().max(20.0) as u64;
    let mut events =
        rotorhil_rt::sine_sweep::schedule(axis, amplitude, from, to, points, dwell_steps);
    // Every injection through the events' one check: the amplitude's range, and the axis
    // resolved against the rig (an unknown one is named with the rig's axes).
    for e in &mut events {
        e.event
            .resolve(limits)
            .map_err(|e| anyhow::anyhow!("--sine-sweep {spec}: {e}"))?;
    }
    Ok(events)
}

fn latency(h: &Histograms) -> Latency {
    Latency {
        step_compute_ns: h.percentiles(Metric::StepCompute),
        wake_lateness_ns: h.percentiles(Metric::WakeLateness),
        command_latency_ns: h.percentiles(Metric::CommandLatency),
        command_age_steps: h.percentiles(Metric::CommandAge),
        transport_send_ns: h.percentiles(Metric::TransportSend),
        controller_response_ns: h.percentiles(Metric::ControllerResponse),
    }
}

/// The pacing set-up's outcome on stderr: the plan (what waits how, and why) and warnings.
fn report_setup(setup: &PacedSetup) {
    eprintln!(
        "rotorhild: pacing: {}; {} other thread(s) moved off the loop's CPU",
        setup.plan.reason, setup.threads_moved
    );
    for w in &setup.warnings {
        eprintln!("rotorhild: warning: {w}");
    }
}

/// What `--bare-loop --summary-json` writes: the pacing's own figures.
#[derive(serde::Serialize)]
struct BareLoopSummary {
    mode: &'static str,
    pacing: &'static str,
    pacing_reason: String,
    step_ns: u64,
    steps: u64,
    wall_time_s: f64,
    missed_deadlines: u64,
    wake_lateness_ns: rotorhil_rt::histograms::Percentiles,
    warnings: Vec<String>,
}

fn bare_loop(args: &Args, options: &RealtimeOptions, steps: u64) -> anyhow::Result<()> {
    let (mut recorder, writer) =
        histogram_log::start(args.histograms.as_deref(), 1_000_000_000, None)?;
    let setup = setup_paced_thread(options, args.pacing);
    report_setup(&setup);
    let c = run_bare_loop(options, setup.plan.wait, steps, &mut recorder);
    recorder.finish(c.wall_ns);
    let log = writer.join();
    if let Some(e) = &log.error {
        bail!("writing the histograms: {e}");
    }
    let w = log.totals.percentiles(Metric::WakeLateness);
    println!(
        "bare loop ({}): {} deadlines of {} ns in {:.3} s: wake lateness p50 {} ns p90 {} ns p99 {} ns p99.9 {} ns max {} ns; missed {} ({:.3} %)",
        setup.plan.name(),
        c.steps,
        options.period_ns,
        c.wall_ns as f64 * 1e-9,
        w.p50,
        w.p90,
        w.p99,
        w.p999,
        w.max,
        c.missed_deadlines,
        100.0 * c.missed_deadlines as f64 / c.steps.max(1) as f64
    );
    if let Some(path) = &args.summary_json {
        let s = BareLoopSummary {
            mode: "bare_loop",
            pacing: setup.plan.name(),
            pacing_reason: setup.plan.reason.clone(),
            step_ns: options.period_ns,
            steps: c.steps,
            wall_time_s: c.wall_ns as f64 * 1e-9,
            missed_deadlines: c.missed_deadlines,
            wake_lateness_ns: w,
            warnings: setup.warnings,
        };
        crate::outputs::write_summary_json(path, &s)?;
    }
    Ok(())
}
