//! The ISO 14839-3 sensitivity function measured on the daemon's loop (stepped sine on top
//! of the command, `rotorhil_rt::sensitivity`) agrees with the model's discrete loop
//! (`DiscreteLoopModel::sensitivity`: ZOH plant, discrete `G(z)`, one step of delay) on the
//! built-in rig — sensor noise, ADC and gravity included — for controllers A and B at rest:
//! every point within 0.5 dB and 3°, the peak within 0.3 dB and in the same zone.

use rotorhil_plant::iso::StabilityBoundaries;
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::Rig;
use rotorhil_rt::lockstep::ChannelName;
use rotorhil_rt::sensitivity::{measure_in_process, peak, InProcessRun, SensitivityPoint};
use rotorhil_rt::sine_sweep::{DiscreteLoopModel, SinePlan};
use rotorhil_tests::internal_controller;

fn check(controller: &str, axis: usize) {
    let rig = Rig::builtin().expect("built-in rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let ctl = internal_controller(&rig, &plant, controller);
    // 0.85 s dwells (0.6 s settling: the first mode near 30 Hz rings for a while) at 14
    // log-spaced frequencies over the loop's bandwidth; 0.2 s of levitation first, for
    // gravity's transient.
    let mut plan = SinePlan::log_spaced(
        ChannelName::of(["x", "y"][axis]),
        0.1,
        20.0,
        1500.0,
        14,
        17000,
        12000,
    );
    plan.start_step = 4000;
    let run = InProcessRun {
        plan,
        speed_rpm: 0.0,
        max_current_a: rig.max_control_current_a(),
        keep_unbalance: false,
    };
    let pair = rotorhil_controller::Controller {
        x: *ctl.axis(0),
        y: *ctl.axis(1),
    };
    let measured = measure_in_process(&plant, ctl, &run).expect("measured");
    let model = DiscreteLoopModel::new(&rig, &pair, 0.0).expect("model");
    let modelled: Vec<SensitivityPoint> = measured
        .iter()
        .map(|p| {
            let s = model.sensitivity(axis, p.frequency_hz).expect("model");
            SensitivityPoint::new(p.frequency_hz, s)
        })
        .collect();
    for (m, d) in measured.iter().zip(&modelled) {
        let db = m.magnitude_db - d.magnitude_db;
        let deg = (m.phase_deg - d.phase_deg + 540.0) % 360.0 - 180.0;
        assert!(
            db.abs() < 0.5 && deg.abs() < 3.0,
            "controller {controller} at {:.1} Hz: measured {:.3} dB {:.2}°, model {:.3} dB {:.2}°",
            m.frequency_hz,
            m.magnitude_db,
            m.phase_deg,
            d.magnitude_db,
            d.phase_deg
        );
    }
    let b = StabilityBoundaries::default();
    let (pm, pd) = (peak(&measured, &b).unwrap(), peak(&modelled, &b).unwrap());
    eprintln!("controller {controller}: peak measured {pm:?}, model {pd:?}");
    assert!(
        (pm.magnitude_db - pd.magnitude_db).abs() < 0.3,
        "{pm:?} vs {pd:?}"
    );
    assert_eq!(pm.zone, pd.zone);
    // A stable AMB loop amplifies disturbances somewhere: the peak is above 0 dB.
    assert!(pm.magnitude_db > 0.0, "{pm:?}");
}

#[test]
fn controller_b_sensitivity_at_rest_matches_the_model() {
    check("B", 0);
}

#[test]
fn controller_a_sensitivity_at_rest_matches_the_model() {
    check("A", 1);
}
