//! Plant faults (sensor, amplifier/AMB, mechanical) applied at a step boundary of a closed loop
//! with the built-in rig and controller B: visible from their step on (a sensor fault in that
//! step's frame, a plant fault in the next one, since it acts over the step), not before;
//! cleared, the effect is gone; two runs give the same bits.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::fault::{ChannelName, Coil, DropoutReads, Fault, FaultKind, FaultTarget};
use rotorhil_plant::plant::{Command, Plant};
use rotorhil_plant::rig::{AmbForceModel, Rig};
use rotorhil_rt::lockstep::{LockstepOptions, Stepper};
use rotorhil_tests::Rk4Readings as SensorReadings;
use rotorhil_tests::{ideal_sensor_rig, internal_controller};

#[derive(Clone, Copy)]
enum Act {
    Apply(Fault),
    Clear(FaultTarget),
}

struct Run {
    frames: Vec<SensorReadings>,
    /// True displacements at each frame (`Plant::displacements`).
    truth: Vec<Vec<f64>>,
    digest: String,
    contacts: u64,
}

fn run(plant: &Plant, rig: &Rig, rpm: f64, steps: u64, acts: &[(u64, Act)]) -> Run {
    let mut ctl = internal_controller(rig, plant, "B");
    let mut state = plant.initial_state(rpm * RAD_PER_S_PER_RPM);
    let opts = LockstepOptions {
        steps,
        input_delay_steps: 1,
        events: vec![],
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(rig),
    };
    let mut stepper = Stepper::new(plant, &opts);
    let (mut frames, mut truth) = (Vec::new(), Vec::new());
    for k in 0..steps {
        for (_, a) in acts.iter().filter(|(s, _)| *s == k) {
            match a {
                Act::Apply(f) => plant.apply_fault(&mut state, f),
                Act::Clear(t) => plant.clear_faults(&mut state, t),
            }
        }
        stepper.tick(&mut state, &mut ctl, &mut |r, s| {
            frames.push(rotorhil_tests::readings_of(r));
            truth.push(plant.displacements(s));
        });
    }
    let out = stepper.finish(&state);
    Run {
        frames,
        truth,
        digest: out.sensor_digest,
        contacts: out.touchdown_contacts,
    }
}

fn clear_of(f: &Fault) -> Act {
    Act::Clear(f.target())
}

const K0: u64 = 3_000;
const K1: u64 = 5_000;

fn sensor_faults(channel: ChannelName) -> Vec<Fault> {
    vec![
        Fault::SensorStuck { channel },
        Fault::SensorOffset {
            channel,
            offset_m: 2e-5,
        },
        Fault::SensorDrift {
            channel,
            drift_m_per_s: 1e-3,
        },
        Fault::SensorGain {
            channel,
            factor: 2.0,
        },
        Fault::SensorNoise {
            channel,
            noise_rms_m: 1e-6,
        },
        Fault::SensorDropout {
            channel,
            reads: DropoutReads::Zero,
        },
        Fault::SensorDropout {
            channel,
            reads: DropoutReads::RailHigh,
        },
        Fault::SensorDropout {
            channel,
            reads: DropoutReads::RailLow,
        },
        Fault::SensorSignFlip { channel },
        Fault::SensorDelay {
            channel,
            delay_steps: 5,
        },
    ]
}

#[test]
fn each_sensor_fault_shows_on_its_channel_from_its_step_and_clear_restores() {
    // The disk probes are not fed back (controller B reads the AMB sensor), so the loop is the
    // baseline's and the faulted channel can be compared with the baseline sample for sample.
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let base = run(&plant, &rig, 2000.0, 6_000, &[]);
    let lsb = 2.0 * rig.spec.sensor[2].adc_range_m / 2f64.powi(32);
    let t = plant.step_s;
    for f in sensor_faults(ChannelName::of("disk_x")) {
        let r = run(
            &plant,
            &rig,
            2000.0,
            6_000,
            &[(K0, Act::Apply(f)), (K1, clear_of(&f))],
        );
        assert_eq!(r.frames[..K0 as usize], base.frames[..K0 as usize], "{f:?}");
        for (k, (a, b)) in r.frames.iter().zip(&base.frames).enumerate() {
            assert_eq!(
                (a.amb_x, a.amb_y, a.disk_y, a.coil_current_x_a),
                (b.amb_x, b.amb_y, b.disk_y, b.coil_current_x_a),
                "{f:?} step {k}: other channels untouched"
            );
            if k as u64 >= K1 {
                assert_eq!(a.disk_x, b.disk_x, "{f:?} step {k}: cleared");
            }
        }
        let window = K0 as usize..K1 as usize;
        let got: Vec<f64> = r.frames[window.clone()]
            .iter()
            .map(|s| s.disk_x.value_m)
            .collect();
        let want: Vec<f64> = base.frames[window.clone()]
            .iter()
            .map(|s| s.disk_x.value_m)
            .collect();
        let first_visible = if matches!(f, Fault::SensorDrift { .. }) {
            1
        } else {
            0
        };
        assert_eq!(got[0] == want[0], first_visible == 1, "{f:?}: at its step");
        assert_ne!(got[1], want[1], "{f:?}: the step after");
        let close = |a: f64, b: f64| (a - b).abs() <= 2.0 * lsb;
        for (j, (&g, &w)) in got.iter().zip(&want).enumerate() {
            let k = K0 as usize + j;
            let ok = match f {
                Fault::SensorStuck { .. } => {
                    r.frames[k].disk_x == base.frames[K0 as usize - 1].disk_x
                }
                Fault::SensorOffset { offset_m, .. } => close(g, w + offset_m),
                Fault::SensorDrift { drift_m_per_s, .. } => {
                    close(g, w + drift_m_per_s * j as f64 * t)
                }
                Fault::SensorGain { factor, .. } => close(g, factor * w),
                Fault::SensorNoise { .. } => true,
                Fault::SensorDropout { reads, .. } => {
                    r.frames[k].disk_x.code
                        == match reads {
                            DropoutReads::Zero => 0,
                            DropoutReads::RailHigh => i32::MAX,
                            DropoutReads::RailLow => i32::MIN,
                        }
                }
                Fault::SensorSignFlip { .. } => close(g, -w),
                Fault::SensorDelay { delay_steps, .. } => {
                    r.frames[k].disk_x == base.frames[k - delay_steps as usize].disk_x
                }
                _ => unreachable!(),
            };
            assert!(ok, "{f:?} step {k}: read {g:e}, healthy {w:e}");
        }
        if let Fault::SensorNoise { noise_rms_m, .. } = f {
            let d: Vec<f64> = got.iter().zip(&want).map(|(g, w)| g - w).collect();
            let rms = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
            let mean = d.iter().sum::<f64>() / d.len() as f64;
            assert!((rms / noise_rms_m - 1.0).abs() < 0.1, "rms {rms:e}");
            assert!(mean.abs() < 0.1 * noise_rms_m, "mean {mean:e}");
        }
    }
}

#[test]
fn a_delay_longer_than_the_history_reads_the_oldest_sample() {
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let base = run(&plant, &rig, 2000.0, 20, &[]);
    let f = Fault::SensorDelay {
        channel: ChannelName::of("disk_x"),
        delay_steps: 64,
    };
    let r = run(&plant, &rig, 2000.0, 20, &[(3, Act::Apply(f))]);
    for k in 3..20 {
        assert_eq!(r.frames[k].disk_x, base.frames[0].disk_x, "step {k}");
    }
}

#[test]
fn sensor_faults_in_the_loop_read_the_true_displacement_through_the_fault() {
    // On the AMB sensor the controller sees the fault: the reading is the fault applied to the
    // true displacement, before, during and after it.
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let base = run(&plant, &rig, 2000.0, 6_000, &[]);
    let lsb = 2.0 * rig.spec.sensor[0].adc_range_m / 2f64.powi(32);
    for f in [
        Fault::SensorOffset {
            channel: ChannelName::of("amb_x"),
            offset_m: 2e-5,
        },
        Fault::SensorGain {
            channel: ChannelName::of("amb_y"),
            factor: 1.5,
        },
        Fault::SensorDrift {
            channel: ChannelName::of("amb_x"),
            drift_m_per_s: 2e-4,
        },
        Fault::SensorSignFlip {
            channel: ChannelName::of("amb_y"),
        },
    ] {
        let r = run(
            &plant,
            &rig,
            2000.0,
            6_000,
            &[(K0, Act::Apply(f)), (K1, clear_of(&f))],
        );
        assert_eq!(r.frames[..K0 as usize], base.frames[..K0 as usize]);
        // Coil currents are state: the loop reacts two frames later (one step of input delay).
        assert_eq!(
            r.frames[K0 as usize + 1].coil_current_x_a,
            base.frames[K0 as usize + 1].coil_current_x_a
        );
        assert_ne!(
            r.frames[K0 as usize + 2],
            base.frames[K0 as usize + 2],
            "{f:?}"
        );
        for (k, (fr, tr)) in r.frames.iter().zip(&r.truth).enumerate() {
            let in_fault = (K0..K1).contains(&(k as u64));
            let (got, d) = match f.channel() {
                Some(c) if c.as_str() == "amb_x" => (fr.amb_x.value_m, tr[0]),
                _ => (fr.amb_y.value_m, tr[1]),
            };
            let want = match f {
                _ if !in_fault => d,
                Fault::SensorOffset { offset_m, .. } => d + offset_m,
                Fault::SensorGain { factor, .. } => factor * d,
                Fault::SensorDrift { drift_m_per_s, .. } => {
                    d + drift_m_per_s * (k as u64 - K0) as f64 * plant.step_s
                }
                Fault::SensorSignFlip { .. } => -d,
                _ => unreachable!(),
            };
            assert!(
                (got - want).abs() <= lsb,
                "{f:?} step {k}: read {got:e}, expected {want:e}"
            );
        }
    }
}

#[test]
fn a_noise_fault_leaves_the_sensors_own_noise_alone() {
    // With the rig's noisy sensors: a noise burst on disk_y changes nothing else, and after it
    // disk_y reads what it would have (its own noise is drawn the same way throughout).
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let base = run(&plant, &rig, 2000.0, 6_000, &[]);
    let f = Fault::SensorNoise {
        channel: ChannelName::of("disk_y"),
        noise_rms_m: 5e-6,
    };
    let r = run(
        &plant,
        &rig,
        2000.0,
        6_000,
        &[(K0, Act::Apply(f)), (K1, clear_of(&f))],
    );
    for (k, (a, b)) in r.frames.iter().zip(&base.frames).enumerate() {
        assert_eq!((a.amb_x, a.amb_y, a.disk_x), (b.amb_x, b.amb_y, b.disk_x));
        let in_fault = (K0..K1).contains(&(k as u64));
        assert_eq!(a.disk_y == b.disk_y, !in_fault || a.disk_y == b.disk_y);
        if !in_fault {
            assert_eq!(a.disk_y, b.disk_y, "step {k}");
        }
    }
    assert_ne!(r.digest, base.digest);
}

fn plant_faults() -> Vec<Fault> {
    vec![
        Fault::CoilOpen {
            axis: ChannelName::of("x"),
            coil: Coil::Positive,
        },
        Fault::CoilOpen {
            axis: ChannelName::of("y"),
            coil: Coil::Negative,
        },
        Fault::CurrentLimit { limit_a: 0.501 },
        Fault::AmplifierBandwidth { bandwidth_hz: 50.0 },
        Fault::BiasLoss {},
        Fault::PowerLoss {},
        Fault::ForceStep {
            station: 14,
            force_x_n: 5.0,
            force_y_n: -3.0,
        },
        Fault::UnbalanceChange {
            magnitude_kg_m: 2e-5,
            phase_deg: 90.0,
        },
    ]
}

#[test]
fn each_plant_fault_acts_from_the_step_after_its_boundary() {
    // Applied at the boundary before step K0, a plant fault acts over step K0: frame K0 is the
    // healthy one, frame K0 + 1 differs. The impulse likewise. Both AMB models.
    for model in [AmbForceModel::Linear, AmbForceModel::ForceLaw] {
        let mut rig = ideal_sensor_rig(false);
        rig.spec.amb_mut(0).expect("an AMB").force_model = model;
        each_plant_fault_acts_from_the_step_after(&rig);
    }
}

fn each_plant_fault_acts_from_the_step_after(rig: &Rig) {
    let rig = rig.clone();
    let plant = Plant::new(&rig, false).expect("plant");
    let base = run(&plant, &rig, 2000.0, K0 + 50, &[]);
    let mut faults = plant_faults();
    faults.push(Fault::ForceImpulse {
        station: 20,
        impulse_x_n_s: 1e-3,
        impulse_y_n_s: 0.0,
    });
    for f in faults {
        let r = run(&plant, &rig, 2000.0, K0 + 50, &[(K0, Act::Apply(f))]);
        let k = K0 as usize;
        let mut at_k0 = r.frames[k];
        if f == (Fault::PowerLoss {}) {
            // The frame shows the effective AMB state at once; the currents still flow.
            assert!(!at_k0.amb_enabled);
            at_k0.amb_enabled = true;
        }
        assert!(r.frames[..k] == base.frames[..k], "{f:?} before");
        assert!(at_k0 == base.frames[k], "{f:?} at its step");
        assert!(
            r.frames[k + 1] != base.frames[k + 1],
            "{f:?} the step after"
        );
    }
}

#[test]
fn a_fault_cleared_at_the_boundary_it_was_applied_at_leaves_no_trace() {
    // Clear removes a fault entirely: applied and cleared before any step acts, every fault
    // (sensor and plant) leaves the run bit for bit the baseline's.
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let base = run(&plant, &rig, 2000.0, 4_000, &[]);
    let mut faults = plant_faults();
    faults.extend(sensor_faults(ChannelName::of("amb_x")));
    for f in faults {
        let r = run(
            &plant,
            &rig,
            2000.0,
            4_000,
            &[(K0, Act::Apply(f)), (K0, clear_of(&f))],
        );
        assert_eq!(r.digest, base.digest, "{f:?}");
    }
    // `all` clears everything at once.
    let mut acts: Vec<(u64, Act)> = plant_faults()
        .into_iter()
        .map(|f| (K0, Act::Apply(f)))
        .collect();
    acts.push((K0, Act::Clear(FaultTarget::ALL)));
    assert_eq!(run(&plant, &rig, 2000.0, 4_000, &acts).digest, base.digest);
}

#[test]
fn two_runs_with_every_plant_fault_give_the_same_bits() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut acts = Vec::new();
    let mut k = 1_000;
    for f in sensor_faults(ChannelName::of("amb_x"))
        .into_iter()
        .chain(sensor_faults(ChannelName::of("disk_y")))
        .chain(plant_faults())
    {
        acts.push((k, Act::Apply(f)));
        acts.push((k + 150, clear_of(&f)));
        k += 200;
    }
    acts.push((
        k,
        Act::Apply(Fault::ForceImpulse {
            station: 14,
            impulse_x_n_s: 2e-3,
            impulse_y_n_s: 1e-3,
        }),
    ));
    let a = run(&plant, &rig, 2000.0, k + 2_000, &acts);
    let b = run(&plant, &rig, 2000.0, k + 2_000, &acts);
    let healthy = run(&plant, &rig, 2000.0, k + 2_000, &[]);
    assert_eq!(a.digest, b.digest);
    assert_eq!(a.frames, b.frames);
    assert_ne!(a.digest, healthy.digest);
}

#[test]
fn power_loss_at_speed_drops_the_rotor_onto_the_touchdown_bearing() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let (k0, k1) = (4_000u64, 14_000u64);
    let f = Fault::PowerLoss {};
    let r = run(
        &plant,
        &rig,
        3000.0,
        30_000,
        &[(k0, Act::Apply(f)), (k1, clear_of(&f))],
    );
    assert!(r.contacts > 0, "the rotor lands");
    for (k, fr) in r.frames.iter().enumerate() {
        let k = k as u64;
        assert_eq!(fr.amb_enabled, !(k0..k1).contains(&k), "step {k}");
        if k < k0 {
            assert!(!fr.in_contact);
        }
        if (k0 + 1..=k1).contains(&k) {
            assert_eq!((fr.coil_current_x_a, fr.coil_current_y_a), (0.0, 0.0));
        }
    }
    assert!(r.frames[k0 as usize..k1 as usize]
        .iter()
        .any(|f| f.in_contact));
    assert!(
        r.frames[k1 as usize + 2].coil_current_y_a != 0.0,
        "power back"
    );
}

#[test]
fn a_lowered_current_limit_caps_the_control_current_until_cleared() {
    let rig = Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let bias = rig.spec.amb(0).expect("an AMB").bias_current_a;
    let base = run(&plant, &rig, 2000.0, 10_000, &[]);
    let peak = |fr: &[SensorReadings]| {
        fr.iter()
            .map(|f| f.coil_current_x_a.abs().max(f.coil_current_y_a.abs()))
            .fold(0.0, f64::max)
    };
    let cap = 0.5 * peak(&base.frames[2_000..]);
    let f = Fault::CurrentLimit {
        limit_a: bias + cap,
    };
    let r = run(
        &plant,
        &rig,
        2000.0,
        10_000,
        &[(K0, Act::Apply(f)), (6_000, clear_of(&f))],
    );
    assert!(peak(&r.frames[2_000..K0 as usize]) > cap);
    assert!(peak(&r.frames[K0 as usize + 1..=6_000]) <= cap + 1e-15);
    assert!(peak(&r.frames[6_001..]) > cap, "cleared");
}

#[test]
fn a_lowered_bandwidth_makes_the_coil_current_lag_at_the_new_time_constant() {
    // Open loop, a 0.1 A current step: the sampled coil current is 0.1 (1 − e^{−ω₁ k T})
    // exactly (to rounding) with ω₁ the faulted bandwidth, against ω₀ = 1 kHz healthy.
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let n = plant.state_count();
    let command = Command::xy(0.1, 0.0);
    let tau = |bandwidth_hz: Option<f64>| {
        let mut state = plant.initial_state(0.0);
        if let Some(b) = bandwidth_hz {
            plant.apply_fault(&mut state, &Fault::AmplifierBandwidth { bandwidth_hz: b });
        }
        let mut i = vec![0.0];
        for _ in 0..100 {
            let _ = plant.sense(&mut state);
            plant.step(&mut state, &command);
            i.push(state.x[n - 2]);
        }
        let w = std::f64::consts::TAU
            * bandwidth_hz.unwrap_or(rig.spec.amb(0).expect("an AMB").amplifier.bandwidth_hz);
        for (k, &ik) in i.iter().enumerate() {
            let want = 0.1 * (1.0 - (-w * k as f64 * plant.step_s).exp());
            assert!((ik - want).abs() < 1e-12, "step {k}: {ik} vs {want}");
        }
        // The time constant from two samples 10 steps apart.
        let (a, b) = (0.1 - i[20], 0.1 - i[30]);
        (10.0 * plant.step_s / (a / b).ln(), 1.0 / w)
    };
    for bw in [None, Some(100.0), Some(20.0)] {
        let (got, want) = tau(bw);
        assert!((got / want - 1.0).abs() < 1e-6, "{bw:?}: τ {got} vs {want}");
    }
}

/// The eq. 2.1 force of one magnet with per-coil currents, from the rig data.
fn eq_2_1(rig: &Rig, x: f64, top_a: f64, bottom_a: f64) -> f64 {
    let a = rig.spec.amb(0).expect("an AMB");
    let k = 4e-7
        * std::f64::consts::PI
        * f64::from(a.coil_turns).powi(2)
        * a.pole_area_m2
        * a.pole_angle_deg.to_radians().cos()
        / 4.0;
    let g = a.nominal_gap_m;
    k * (top_a * top_a / ((g - x) * (g - x)) - bottom_a * bottom_a / ((g + x) * (g + x)))
}

#[test]
fn an_open_coil_and_a_lost_bias_follow_eq_2_1_in_both_amb_models() {
    for model in [AmbForceModel::Linear, AmbForceModel::ForceLaw] {
        let mut rig = ideal_sensor_rig(false);
        rig.spec.amb_mut(0).expect("an AMB").force_model = model;
        let plant = Plant::new(&rig, false).expect("plant");
        let n = plant.state_count();
        let ib = rig.spec.amb(0).expect("an AMB").bias_current_a;
        let mut state = plant.initial_state(0.0);
        state.x[n - 2] = 0.2;
        state.x[n - 1] = -0.1;
        let healthy = plant.amb_force_n(&state);
        let rel = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs().max(1e-9);
        let open = Fault::CoilOpen {
            axis: ChannelName::of("x"),
            coil: Coil::Positive,
        };
        plant.apply_fault(&mut state, &open);
        let f = plant.amb_force_n(&state);
        assert!(
            rel(f[0], eq_2_1(&rig, 0.0, 0.0, ib - 0.2)),
            "{model:?}: {f:?}"
        );
        assert_eq!(f[1], healthy[1], "{model:?}: y untouched");
        // The other coil on the same axis replaces it.
        plant.apply_fault(
            &mut state,
            &Fault::CoilOpen {
                axis: ChannelName::of("x"),
                coil: Coil::Negative,
            },
        );
        let f = plant.amb_force_n(&state);
        assert!(
            rel(f[0], eq_2_1(&rig, 0.0, ib + 0.2, 0.0)),
            "{model:?}: {f:?}"
        );
        plant.clear_faults(&mut state, &open.target());
        assert_eq!(plant.amb_force_n(&state), healthy, "{model:?}: cleared");
        plant.apply_fault(&mut state, &Fault::BiasLoss {});
        let f = plant.amb_force_n(&state);
        assert!(rel(f[0], eq_2_1(&rig, 0.0, 0.2, 0.0)), "{model:?}: {f:?}");
        assert!(rel(f[1], eq_2_1(&rig, 0.0, 0.0, 0.1)), "{model:?}: {f:?}");
        plant.clear_faults(&mut state, &FaultTarget::ALL);
        assert_eq!(plant.amb_force_n(&state), healthy, "{model:?}: cleared");
        assert_eq!(state.faults().active().count(), 0);
    }
}

#[test]
fn linear_and_force_law_plants_agree_on_an_open_coil_axis() {
    // At rest, no current command, one x coil open: the other one pulls the rotor with about
    // 1.4 N. The linear plant (eq. 2.1 through the AMB force input) and the force-law plant
    // move the same way over 2 ms, within 1 %.
    let mut moved = Vec::new();
    for model in [AmbForceModel::Linear, AmbForceModel::ForceLaw] {
        let mut rig = ideal_sensor_rig(false);
        rig.spec.amb_mut(0).expect("an AMB").force_model = model;
        let plant = Plant::new(&rig, false).expect("plant");
        let mut state = plant.initial_state(0.0);
        plant.apply_fault(
            &mut state,
            &Fault::CoilOpen {
                axis: ChannelName::of("x"),
                coil: Coil::Positive,
            },
        );
        for _ in 0..40 {
            let _ = plant.sense(&mut state);
            plant.step(&mut state, &Command::default());
        }
        moved.push(plant.displacements(&state));
    }
    let (a, b) = (moved[0][0], moved[1][0]);
    assert!(a < -1e-7, "pulled toward −x: {a:e}");
    assert!(
        (a - b).abs() < 0.01 * b.abs(),
        "linear {a:e}, force law {b:e}"
    );
    assert!(moved[0][1].abs() < 1e-15 && moved[1][1].abs() < 1e-15);
}

#[test]
fn an_extra_unbalance_opposite_the_present_one_cancels_it_and_clearing_restores_it() {
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let u = &rig.spec.unbalance[0];
    let f = Fault::UnbalanceChange {
        magnitude_kg_m: u.magnitude_kg_m,
        phase_deg: u.phase_deg + 180.0,
    };
    // From rest at 2000 rpm with the extra applied at once: no net unbalance force, no orbit.
    // Cleared at 20 000, the orbit grows as the baseline's did from rest.
    let base = run(&plant, &rig, 2000.0, 20_000, &[]);
    let r = run(
        &plant,
        &rig,
        2000.0,
        40_000,
        &[(0, Act::Apply(f)), (20_000, clear_of(&f))],
    );
    let amp = |fr: &[SensorReadings]| {
        fr.iter()
            .map(|f| f.disk_x.value_m.abs())
            .fold(0.0, f64::max)
    };
    let healthy = amp(&base.frames[18_000..]);
    let during = amp(&r.frames[..20_000]);
    let after = amp(&r.frames[38_000..]);
    assert!(healthy > 1e-6, "{healthy:e}");
    assert!(
        during < 1e-9 * healthy,
        "cancelled: {during:e} vs {healthy:e}"
    );
    assert!(
        (after / healthy - 1.0).abs() < 0.01,
        "{after:e} vs {healthy:e}"
    );
}

#[test]
fn clear_targets_follow_fault_target_matches() {
    let rig = ideal_sensor_rig(false);
    let plant = Plant::new(&rig, false).expect("plant");
    let mut state = plant.initial_state(0.0);
    for f in sensor_faults(ChannelName::of("amb_x"))
        .into_iter()
        .chain(sensor_faults(ChannelName::of("disk_y")))
        .chain(plant_faults())
    {
        plant.apply_fault(&mut state, &f);
    }
    // Three dropouts share a slot: the last replaced the others.
    assert_eq!(state.faults().active().count(), 2 * 8 + 8);
    plant.apply_fault(&mut state, &Fault::DropFrames { fraction: 0.5 });
    assert_eq!(
        state.faults().active().count(),
        24,
        "link faults are not the plant's"
    );
    let t = FaultTarget {
        fault: FaultKind::SensorStuck,
        channel: Some(ChannelName::of("disk_y")),
        axis: None,
    };
    plant.clear_faults(&mut state, &t);
    assert_eq!(state.faults().active().count(), 23);
    let coils = FaultTarget {
        fault: FaultKind::CoilOpen,
        channel: None,
        axis: None,
    };
    plant.clear_faults(&mut state, &coils);
    assert_eq!(state.faults().active().count(), 21, "both axes");
    plant.clear_faults(&mut state, &FaultTarget::ALL);
    assert_eq!(state.faults().active().count(), 0);
}
