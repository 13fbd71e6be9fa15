//! Runs without a fault keep the bits they had before fault injection existed: the sensor
//! digests below were taken at commit 498e2be (before `Plant::apply_fault` did anything), on
//! the built-in rig with its noise and converter, for the linear and the force-law AMB, and
//! for the three-mass model. A change to the healthy sensing or stepping path fails here.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::{AmbForceModel, Rig};
use rotorhil_rt::lockstep::{run_lockstep, Event, LockstepOptions, ScheduledEvent};
use rotorhil_tests::internal_controller;

fn digest(plant: &Plant, rig: &Rig, rpm: f64) -> (String, u64) {
    let mut ctl = internal_controller(rig, plant, "B");
    let mut state = plant.initial_state(rpm * RAD_PER_S_PER_RPM);
    let options = LockstepOptions {
        steps: 20_000,
        input_delay_steps: 1,
        // An AMB drop and re-lift, so the touchdown path is pinned too.
        events: vec![
            ScheduledEvent {
                step: 8_000,
                event: Event::AmbEnabled { enabled: false },
            },
            ScheduledEvent {
                step: 11_000,
                event: Event::AmbEnabled { enabled: true },
            },
        ],
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let out = run_lockstep(plant, &mut state, &mut ctl, &options, &mut |_, _| {});
    (out.sensor_digest, out.touchdown_contacts)
}

#[test]
fn no_fault_runs_keep_the_bits_of_before_fault_injection() {
    let rig = Rig::builtin().expect("rig");
    let linear = Plant::new(&rig, false).expect("plant");
    let mut law_rig = Rig::builtin().expect("rig");
    law_rig.spec.amb.force_model = AmbForceModel::ForceLaw;
    let law = Plant::new(&law_rig, false).expect("plant");
    let three = Plant::from_mechanical(
        &rig,
        &MechanicalModel::three_mass(&rig, Supports::Supported).expect("three-mass"),
    )
    .expect("plant");
    let got = [
        digest(&linear, &rig, 2000.0),
        digest(&law, &law_rig, 2000.0),
        digest(&three, &rig, 1000.0),
    ];
    let want = [
        (
            "342685fac653614c3ee5a49fefcca483b05a98ddd33e9ed3b00abeb78266080f",
            10,
        ),
        (
            "7ac265bb638e77a1d7fc857a1122d7ed15f9f9c2926f5a3e125a96911c19e5ae",
            7,
        ),
        (
            "504050804a99749bd649a4dadc268ee68033669b9bc1556b014d4509afde09f3",
            29,
        ),
    ];
    let got: Vec<(&str, u64)> = got.iter().map(|(d, c)| (d.as_str(), *c)).collect();
    assert_eq!(got, want);
}
