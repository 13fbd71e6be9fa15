//! The second built-in rig (`config/rk4-two-amb.toml`): the RK-4 rotor with its bushing
//! replaced by a second radial AMB at station 2, closed by the built-in controller B2
//! (decentralised: each of the four axes from its own sensor; B with its own sections for the
//! motor-end AMB, `config/controller-b2.toml`). Checked like the first rig in
//! the frequency domain: modes, closed-loop roots, Campbell, unbalance response, full order
//! against reduced. `cargo test -p rotorhil-plant --test two_amb_rig -- --nocapture` prints
//! the figures quoted in the report.

use nalgebra::Complex;
use rotorhil_plant::campbell::{campbell, CampbellOptions, RAD_PER_S_PER_RPM};
use rotorhil_plant::controller_spec::ControllerSpec;
use rotorhil_plant::lti::{Lti, Signal};
use rotorhil_plant::mechanical::{Axis, MechanicalModel, Supports};
use rotorhil_plant::modes::{modes, Mode};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;

fn rig() -> Rig {
    Rig::builtin_two_amb().expect("the two-AMB rig")
}

fn closed_with(controller: &str, full_order: bool) -> Lti {
    let rig = rig();
    let mech = MechanicalModel::finite_element(&rig, Supports::Supported, full_order).expect("fe");
    let c = ControllerSpec::resolve(controller).expect("built-in controller");
    Lti::closed_loop(&mech, &rig, &c).expect("closed loop")
}

fn closed(full_order: bool) -> Lti {
    closed_with("B2", full_order)
}

fn largest_real_part(lti: &Lti, rpm: f64) -> f64 {
    modes(lti, rpm * RAD_PER_S_PER_RPM)
        .expect("modes")
        .iter()
        .map(|m| m.growth_rate_per_s)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// The lightly damped oscillating modes (the rotor's, not the filters').
fn oscillating(ms: &[Mode]) -> Vec<Mode> {
    ms.iter()
        .copied()
        .filter(|m| m.frequency_hz > 1.0 && m.damping_ratio.abs() <= 0.5)
        .collect()
}

#[test]
fn the_rig_has_two_ambs_four_axes_and_six_sensors() {
    let rig = rig();
    let axes = rig.spec.amb_axes();
    let names: Vec<&str> = axes.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(names, ["amb1_x", "amb1_y", "amb2_x", "amb2_y"]);
    let stations: Vec<usize> = axes.iter().map(|a| a.station).collect();
    assert_eq!(stations, [2, 2, 28, 28]);
    assert_eq!(rig.spec.sensor_channels().len(), 6);
    assert_eq!(rig.spec.linear_bearings().count(), 0);
    // The time-domain plant steps it (checked in tests/tests/two_amb_time_domain.rs).
    let plant = Plant::new(&rig, false).expect("the time-domain plant");
    let l = plant.layout();
    assert_eq!((l.sensors, l.axes, l.touchdowns), (6, 4, 2));
}

#[test]
fn open_loop_is_unstable_and_b2_levitates_at_every_speed() {
    // Open loop: two negative stiffnesses and no bushing: divergent roots in both planes.
    let rig = rig();
    let mech = MechanicalModel::finite_element(&rig, Supports::Supported, false).expect("fe");
    let open = Lti::open_loop(&mech, &rig).expect("open loop");
    let unstable = modes(&open, 0.0)
        .expect("modes")
        .iter()
        .filter(|m| m.growth_rate_per_s > 0.0)
        .count();
    assert!(unstable >= 4, "{unstable} unstable open-loop roots");
    // B unchanged on all four axes does not levitate it (why B2 exists).
    let b = largest_real_part(&closed_with("B", false), 0.0);
    assert!(b > 10.0, "B on every axis: largest real part {b} 1/s");
    let lti = closed(false);
    assert_eq!(lti.inputs.len(), 4 + 2);
    for rpm in [0.0, 3000.0, 6000.0, 9000.0, 12_000.0, 15_000.0] {
        let ms = modes(&lti, rpm * RAD_PER_S_PER_RPM).expect("modes");
        let worst = ms
            .iter()
            .map(|m| m.growth_rate_per_s)
            .fold(f64::NEG_INFINITY, f64::max);
        // Every closed-loop root in the left half-plane; the slowest is the integrators'
        // real root (about −0.14 1/s, the same as on the RK-4 rig with B).
        assert!(worst < -0.1, "{rpm} rpm: largest real part {worst} 1/s");
        // Every oscillating mode below 1 kHz damped by at least ζ = 0.015 (the rotor's first
        // modes have ζ ≈ 0.04, a forward bending mode at 919 Hz, 15 000 rpm, 0.019), except at the notch: within ±5 % of B's 514 Hz notch a root
        // sits on the notch's own zero (a pole-zero pair of ζ down to 0.003, barely
        // observable); it is stable like every root (checked above). Above 1 kHz the shaft's
        // own 0.005 modal damping dominates (1215 Hz, ζ 0.0056).
        let at_notch = |f: f64| (f - 514.0).abs() < 0.05 * 514.0;
        for m in oscillating(&ms)
            .iter()
            .filter(|m| m.frequency_hz < 1000.0 && !at_notch(m.frequency_hz))
        {
            assert!(m.damping_ratio > 0.015, "{rpm} rpm: {m:?}");
        }
        if rpm == 0.0 {
            let first: Vec<String> = oscillating(&ms)
                .iter()
                .take(6)
                .map(|m| format!("{:.1} Hz (ζ {:.3})", m.frequency_hz, m.damping_ratio))
                .collect();
            println!(
                "two-AMB rig, B2, 0 rpm: first modes {}; largest real part {worst:.2} 1/s",
                first.join(", ")
            );
        }
    }
}

#[test]
fn full_order_and_reduced_agree_on_the_closed_loop_modes() {
    // The first four oscillating closed-loop modes (two per plane) within 1 %, and both stable.
    let reduced = oscillating(&modes(&closed(false), 0.0).expect("modes"));
    let full = oscillating(&modes(&closed(true), 0.0).expect("modes"));
    for (r, f) in reduced.iter().zip(&full).take(4) {
        let rel = (r.frequency_hz - f.frequency_hz).abs() / f.frequency_hz;
        assert!(
            rel < 0.01,
            "reduced {} Hz vs full {} Hz",
            r.frequency_hz,
            f.frequency_hz
        );
    }
    for rpm in [0.0, 15_000.0] {
        let worst = largest_real_part(&closed(true), rpm);
        assert!(
            worst < 0.0,
            "full order, {rpm} rpm: largest real part {worst} 1/s"
        );
    }
}

#[test]
fn campbell_has_critical_speeds_below_the_top_speed() {
    let options = CampbellOptions {
        max_speed_rpm: 15_000.0,
        points: 31,
        max_frequency_hz: 1000.0,
        max_damping_ratio: 0.5,
    };
    let c = campbell(&closed(false), &options).expect("campbell");
    let crit: Vec<String> = c
        .critical_speeds
        .iter()
        .map(|s| {
            format!(
                "{:?} {:.0} rpm ({:.1} Hz)",
                s.whirl, s.speed_rpm, s.frequency_hz
            )
        })
        .collect();
    println!(
        "two-AMB rig, B2: critical speeds up to 15 000 rpm: {}",
        crit.join(", ")
    );
    assert!(!c.critical_speeds.is_empty(), "no crossing of the 1× line");
    for s in &c.critical_speeds {
        assert!(s.speed_rpm > 0.0 && s.speed_rpm <= 15_000.0);
        // On the synchronous line: frequency = speed.
        assert!((s.frequency_hz - s.speed_rpm / 60.0).abs() < 0.02 * s.frequency_hz + 0.5);
    }
}

#[test]
fn unbalance_response_at_the_ambs_stays_inside_the_touchdown_clearance() {
    // Chapter 4's 2.3e-5 kg·m at the disk, steady state of the continuous closed loop at each
    // speed: the rotating force F = m e ω² (cos ωt, sin ωt) gives x = m e ω² (H_x − j H_y).
    // At both AMB sensors (beside the touchdown bearings) it stays below half the 0.2 mm
    // clearance at every speed to 15 000 rpm. The disk, mid-span with no backup bearing,
    // whirls most at the first critical speed (about 1800 rpm, ζ ≈ 0.04): reported, and
    // checked only to be finite and below 1 mm.
    let rig = rig();
    let lti = closed(false);
    let me = rig.spec.unbalance[0].magnitude_kg_m;
    let clearance = rig.spec.touchdown[0].radial_clearance_m;
    let mut peak = (0.0f64, 0.0f64);
    let mut amb_peak = 0.0f64;
    for k in 1..=60 {
        let rpm = 250.0 * k as f64;
        let w = rpm * RAD_PER_S_PER_RPM;
        let f = w / std::f64::consts::TAU;
        for sensor in [4u8, 0, 2] {
            let h = |input| {
                lti.frequency_response(input, Signal::Sensor(sensor), w, &[f])
                    .expect("response")[0]
            };
            let x = (h(Signal::DiskForce(Axis::X))
                - Complex::new(0.0, 1.0) * h(Signal::DiskForce(Axis::Y)))
                * (me * w * w);
            assert!(x.norm().is_finite());
            if sensor == 4 {
                assert!(x.norm() < 1e-3, "{rpm} rpm, disk: {} m", x.norm());
                if x.norm() > peak.1 {
                    peak = (rpm, x.norm());
                }
            } else {
                assert!(
                    x.norm() < 0.5 * clearance,
                    "{rpm} rpm, sensor {sensor}: {} m",
                    x.norm()
                );
                amb_peak = amb_peak.max(x.norm());
            }
        }
    }
    println!(
        "two-AMB rig, B2: largest unbalance response (250 to 15 000 rpm, 250 rpm steps) at the disk probe {:.1} µm at {} rpm; at the AMB sensors {:.1} µm",
        peak.1 * 1e6,
        peak.0,
        amb_peak * 1e6
    );
}
