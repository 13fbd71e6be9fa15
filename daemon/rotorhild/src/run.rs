//! Wiring: rig → plant, controller, pacing, then the summary.

use std::sync::atomic::{AtomicBool, Ordering};

use std::sync::Arc;
use std::time::Instant;

use anyhow::{bail, ensure, Context};
use rotorhil_iceoryx2::{DaemonTransport, Endpoint};
use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::control::ControlServer;
use rotorhil_rt::controller_bridge::reference_controller;
use rotorhil_rt::histogram_log;
use rotorhil_rt::histograms::{Histograms, Metric};
use rotorhil_rt::lockstep::{
    CommandSource, InternalController, LockstepOptions, Stepper, MAX_INPUT_DELAY_STEPS,
};

use crate::source::Source;
use rotorhil_rt::realtime::{
    now_ns, run_bare_loop, run_realtime, setup_current_thread, LoopLinks, OverrunPolicy,
    RealtimeOptions, Status,
};

use crate::args::{Args, ControllerChoice, Mode};
use crate::summary::{Latency, Summary};

/// Steps between two status snapshots (0.25 s of simulated time at 50 µs).
const STATUS_EVERY_STEPS: u64 = 5_000;

pub fn run(args: &Args) -> anyhow::Result<()> {
    if let Some(path) = &args.replay {
        return crate::replay::run(args, path);
    }
    ensure!(
        args.speed_rpm.is_finite() && args.speed_rpm >= 0.0,
        "--speed-rpm {} must be a finite number >= 0",
        args.speed_rpm
    );
    ensure!(
        args.input_delay_steps <= MAX_INPUT_DELAY_STEPS,
        "--input-delay-steps {} is above the maximum {MAX_INPUT_DELAY_STEPS}",
        args.input_delay_steps
    );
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
    let sweep_events = match &args.sine_sweep {
        Some(spec) => sine_sweep_events(spec, args.sweep_dwell_s, step_ns)?,
        None => Vec::new(),
    };
    let steps = args
        .steps
        .or(args
            .duration
            .map(|d| d.as_nanos().div_ceil(u128::from(step_ns)) as u64))
        .or(sweep_events.last().map(|e| e.step + 1));
    if args.bare_loop {
        return bare_loop(args, &rt_options, steps.unwrap_or(20_000 * 10));
    }
    let plant = Plant::new(&rig, false).context("building the plant")?;
    let max_current = rig.spec.amplifier.current_limit_a - rig.spec.amb.bias_current_a;
    let (mut source, controller_name) = match &args.controller {
        ControllerChoice::Internal(name) => {
            let spec = ControllerSpec::resolve(name).context("loading the controller")?;
            let c = reference_controller(&spec, plant.step_s, max_current)
                .map_err(|e| anyhow::anyhow!("controller {}: {e}", spec.name))?;
            (
                Source::Internal(InternalController(c)),
                format!("internal:{}", spec.name),
            )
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
            ensure!(
                args.wait_timeout_s.is_finite() && args.wait_timeout_s > 0.0,
                "--wait-timeout-s {} must be a positive number",
                args.wait_timeout_s
            );
            let endpoint = Endpoint {
                rig: rig.spec.rig.name.clone(),
                prefix: args.iceoryx2_prefix.clone(),
            };
            let t = DaemonTransport::open(
                &endpoint,
                args.busy_poll,
                std::time::Duration::from_secs_f64(args.wait_timeout_s),
            )
            .context("opening the iceoryx2 transport")?;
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

    if !source.wait_for_peer(std::time::Duration::from_secs_f64(
        args.connect_timeout_s.max(0.0),
    )) {
        bail!(
            "no controller connected over {} within {} s (start rotorhil-ctrl with --iceoryx2-prefix {})",
            args.transport,
            args.connect_timeout_s,
            args.iceoryx2_prefix
        );
    }
    let stop = Arc::new(AtomicBool::new(false));
    {
        let stop = Arc::clone(&stop);
        ctrlc::set_handler(move || stop.store(true, Ordering::Relaxed))
            .context("installing the Ctrl-C handler")?;
    }
    let options = LockstepOptions {
        steps: steps.unwrap_or(u64::MAX),
        input_delay_steps: args.input_delay_steps,
        events: sweep_events,
        max_current_a: max_current,
        answer_stride_steps: source.answer_stride_steps(),
        safe_action: match rig.spec.daemon.missing_command_action {
            rotorhil_plant::rig::MissingCommandAction::Hold => None,
            rotorhil_plant::rig::MissingCommandAction::Zero => Some((
                rig.spec.daemon.missing_command_limit_steps,
                rotorhil_plant::plant::Command::default(),
            )),
        },
    };
    let mut state = plant.initial_state(args.speed_rpm * RAD_PER_S_PER_RPM);
    let mut stepper = Stepper::new(&plant, &options);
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
            };
            let (mut port, recorder) = rotorhil_record::start(path, &info)
                .with_context(|| format!("starting the recording {}", path.display()))?;
            port.set_blocking(args.mode == Mode::Lockstep);
            Some((std::cell::RefCell::new(port), recorder))
        }
        None => None,
    };
    let (tx, rx) = crossbeam_channel::bounded::<Status>(4);
    let (latency_tx, latency_rx) = crossbeam_channel::bounded(1);
    let interval_ns = (rig.spec.daemon.histogram_interval_s * 1e9) as u64;
    let (mut histograms, hlog_writer) =
        histogram_log::start(args.histograms.as_deref(), interval_ns, Some(latency_tx))
            .context("starting the histogram writer")?;
    let printer = (!args.quiet)
        .then(|| std::thread::spawn(move || crate::status::print_status(rx, latency_rx, step_ns)));

    let socket = args
        .control_socket
        .clone()
        .unwrap_or_else(|| rig.spec.daemon.control_socket_path.clone());
    let limits = rotorhil_rt::control::Limits {
        max_speed_rpm: rig.spec.plant.max_speed_rpm,
        max_injection_hz: 0.5e9 / step_ns as f64,
    };
    let (control, port) = ControlServer::start(&socket, limits)
        .with_context(|| format!("starting the control API on {}", socket.display()))?;
    let links = LoopLinks {
        observer: recording
            .as_ref()
            .map(|(port, _)| port as &std::cell::RefCell<dyn rotorhil_rt::realtime::StepObserver>),
        status: Some(&tx),
        control: Some(&port),
        status_every: STATUS_EVERY_STEPS,
        stop: &stop,
    };
    let mut warnings = Vec::new();
    let started = Instant::now();
    let t_start = now_ns();
    let (done_steps, missed) = match args.mode {
        Mode::Lockstep => {
            let limit = steps.unwrap_or(u64::MAX);
            let mut k = 0;
            while k < limit && !(k.is_multiple_of(1024) && stop.load(Ordering::Relaxed)) {
                links.before_step(&mut stepper, &mut state);
                let t0 = now_ns();
                let r = stepper.tick(&mut state, &mut source, &mut |_, _| {});
                let t1 = now_ns();
                histograms.record(Metric::StepCompute, t1 - t0);
                histograms.record(Metric::CommandAge, args.input_delay_steps as u64);
                histograms.record_sample(&source.latency_sample());
                histograms.maybe_rotate(t1.saturating_sub(t_start));
                k += 1;
                links.after_step(
                    k,
                    &r,
                    &state,
                    &stepper,
                    0,
                    started.elapsed().as_nanos() as u64,
                );
            }
            (k, 0)
        }
        Mode::Realtime => {
            stepper.set_waits_for_answers(false);
            let report = setup_current_thread(&rt_options);
            for w in &report.warnings {
                eprintln!("rotorhild: warning: {w}");
            }
            warnings = report.warnings;
            let rt = RealtimeOptions {
                max_steps: steps,
                ..rt_options.clone()
            };
            let c = run_realtime(
                &mut stepper,
                &mut state,
                &mut source,
                &rt,
                &mut histograms,
                &links,
            );
            (c.steps, c.missed_deadlines)
        }
    };
    source.finish(state.step);
    let wall_time_s = started.elapsed().as_secs_f64();
    histograms.finish(started.elapsed().as_nanos() as u64);
    let totals = hlog_writer
        .join()
        .with_context(|| format!("writing the histograms to {:?}", args.histograms))?;
    drop(tx);
    let control_rejected = control.rejected_lines.load(Ordering::Relaxed);
    drop(control);
    if let Some(p) = printer {
        let _ = p.join();
    }
    let rejected = stepper.rejections();
    let outcome = stepper.finish(&state);
    let recording = match recording {
        Some((port, recorder)) => {
            // A failed recording is reported, not allowed to take the run's summary with it.
            match recorder.finish(
                port.into_inner(),
                &outcome.applied_events,
                outcome.unlogged_events,
                &outcome.sensor_digest,
            ) {
                Ok(r) => {
                    if r.steps_lost > 0 {
                        warnings.push(format!(
                            "the recording lost {} of {} steps (the writer fell behind)",
                            r.steps_lost,
                            r.steps_lost + r.steps_recorded
                        ));
                    }
                    Some(r)
                }
                Err(e) => {
                    warnings.push(format!("the recording failed: {e}"));
                    None
                }
            }
        }
        None => None,
    };
    let sim_time_s = (done_steps * step_ns) as f64 * 1e-9;
    let summary = Summary {
        mode: format!("{:?}", args.mode).to_lowercase(),
        controller: controller_name,
        transport: source.transport_counters(),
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
        rejected_commands: rejected,
        rejected_control_lines: control_rejected,
        touchdown_contacts: outcome.touchdown_contacts,
        peak_coil_current_a: outcome.stats.peak_coil_current_a,
        sensors: outcome.stats,
        latency: latency(&totals),
        sensor_digest: outcome.sensor_digest.clone(),
        events: outcome.applied_events.clone(),
        warnings,
        recording,
        peak_rss_bytes: crate::summary::peak_rss_bytes(),
    };
    print_summary(&summary);
    if let Some(path) = &args.summary_json {
        std::fs::write(path, serde_json::to_string_pretty(&summary)? + "\n")
            .with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// The SocketCAN source of `--transport socketcan:IFACE[,classic|,packed=N][,divider=N]` (parsed
/// by `rotorhil_socketcan::CanSpec`), with the bus load the configured bit rates would see
/// reported (a warning above 70 %, also kept on the transport for the summary).
fn can_source(args: &Args, spec: &str, rig: &Rig) -> anyhow::Result<(Source, String)> {
    ensure!(
        args.wait_timeout_s.is_finite() && args.wait_timeout_s > 0.0,
        "--wait-timeout-s {} must be a positive number",
        args.wait_timeout_s
    );
    let rates = rotorhil_socketcan::BitRates {
        nominal_bit_per_s: args.can_bitrate,
        data_bit_per_s: args.can_data_bitrate,
    };
    let step_s = rig.spec.rig.time_step_ns as f64 * 1e-9;
    let wait = std::time::Duration::from_secs_f64(args.wait_timeout_s);
    let (t, description) = rotorhil_socketcan::DaemonCan::from_spec(spec, step_s, rates, wait)
        .with_context(|| format!("--transport {}", args.transport))?;
    eprintln!("rotorhild: {description}");
    for w in t.warnings() {
        eprintln!("rotorhild: warning: {w}");
    }
    Ok((Source::Can(t), description))
}

/// `--sine-sweep AXIS:AMPLITUDE_A:FROM_HZ:TO_HZ:POINTS` as scheduled injection events.
fn sine_sweep_events(
    spec: &str,
    dwell_s: f64,
    step_ns: u64,
) -> anyhow::Result<Vec<rotorhil_rt::lockstep::ScheduledEvent>> {
    use rotorhil_rt::lockstep::CurrentAxis;
    let parts: Vec<&str> = spec.split(':').collect();
    let [axis, amplitude, from, to, points] = parts.as_slice() else {
        bail!("--sine-sweep {spec}: expected AXIS:AMPLITUDE_A:FROM_HZ:TO_HZ:POINTS, e.g. x:0.1:10:800:30");
    };
    let axis = match *axis {
        "x" => CurrentAxis::X,
        "y" => CurrentAxis::Y,
        other => bail!("--sine-sweep {spec}: axis `{other}` is not x or y"),
    };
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
        amplitude <= rotorhil_rt::control::MAX_INJECTION_A,
        "--sine-sweep {spec}: amplitude {amplitude} A is above {} A",
        rotorhil_rt::control::MAX_INJECTION_A
    );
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
    ensure!(
        dwell_s.is_finite() && dwell_s > 0.0,
        "--sweep-dwell-s {dwell_s} must be positive"
    );
    let dwell_steps = ((dwell_s * 1e9) / step_ns as f64).round().max(20.0) as u64;
    Ok(rotorhil_rt::sine_sweep::schedule(
        axis,
        amplitude,
        from,
        to,
        points,
        dwell_steps,
    ))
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

fn print_summary(s: &Summary) {
    println!("rotorhild: {} steps ({:.3} s simulated) in {:.3} s wall: {:.1}x real time, mode {}, controller {}", s.steps, s.sim_time_s, s.wall_time_s, s.realtime_factor, s.mode, s.controller);
    println!("  plant: {}", s.plant);
    println!(
        "  AMB sensor max |x| {:.3} µm |y| {:.3} µm; disk max |x| {:.3} µm |y| {:.3} µm; peak coil current {:.3} A; touchdown contacts {}",
        s.sensors.amb_sensor_x.max_abs_m * 1e6,
        s.sensors.amb_sensor_y.max_abs_m * 1e6,
        s.sensors.disk_probe_x.max_abs_m * 1e6,
        s.sensors.disk_probe_y.max_abs_m * 1e6,
        s.peak_coil_current_a,
        s.touchdown_contacts
    );
    let p = &s.latency.step_compute_ns;
    println!(
        "  step compute p50 {} ns p99 {} ns max {} ns",
        p.p50, p.p99, p.max
    );
    if s.mode == "realtime" {
        let w = &s.latency.wake_lateness_ns;
        println!(
            "  wake lateness p50 {} ns p99 {} ns max {} ns; missed deadlines {}",
            w.p50, w.p99, w.max, s.missed_deadlines
        );
    }
    println!(
        "  peak resident memory {:.1} MB",
        s.peak_rss_bytes as f64 / 1e6
    );
    if let Some(r) = &s.recording {
        println!(
            "  recording: {} steps ({} lost), {} messages, {:.1} MB ({:.2} MB per simulated second)",
            r.steps_recorded,
            r.steps_lost,
            r.messages,
            r.bytes as f64 / 1e6,
            if s.sim_time_s > 0.0 { r.bytes as f64 / 1e6 / s.sim_time_s } else { 0.0 }
        );
    }
    println!(
        "  rejected commands {}; sensor_digest {}",
        s.rejected_commands.total(),
        s.sensor_digest
    );
}

fn bare_loop(args: &Args, options: &RealtimeOptions, steps: u64) -> anyhow::Result<()> {
    let report = setup_current_thread(options);
    for w in &report.warnings {
        eprintln!("rotorhild: warning: {w}");
    }
    let (mut recorder, writer) =
        histogram_log::start(args.histograms.as_deref(), 1_000_000_000, None)?;
    let c = run_bare_loop(options, steps, &mut recorder);
    recorder.finish(c.wall_ns);
    let h = writer.join()?;
    let w = h.percentiles(Metric::WakeLateness);
    println!(
        "bare loop: {} deadlines of {} ns in {:.3} s: wake lateness p50 {} ns p90 {} ns p99 {} ns p99.9 {} ns max {} ns; missed {} ({:.3} %)",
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
    Ok(())
}
