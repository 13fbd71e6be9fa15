//! Applying, clearing and running with every plant fault allocates nothing: a counting global
//! allocator read between the first and the last frame of a closed-loop run in which each
//! sensor, amplifier and mechanical fault is applied and later cleared (so each one's sensing
//! and stepping path runs, the touchdown sub-steps too after the power loss).

use rotorhil_tests::counting_alloc::{allocations, Counting};

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::fault::{ChannelName, Coil, DropoutReads, Fault};
use rotorhil_plant::plant::Plant;
use rotorhil_rt::lockstep::{LockstepOptions, Stepper};
use rotorhil_tests::internal_controller;

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn plant_faults_apply_clear_sense_and_step_without_allocating() {
    let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
    let plant = Plant::new(&rig, false).expect("plant");
    let mut ctl = internal_controller(&rig, &plant, "B");
    let mut state = plant.initial_state(2000.0 * RAD_PER_S_PER_RPM);
    let c = ChannelName::of("amb_x");
    let faults = [
        Fault::SensorStuck { channel: c },
        Fault::SensorOffset {
            channel: c,
            offset_m: 1e-5,
        },
        Fault::SensorDrift {
            channel: c,
            drift_m_per_s: 1e-4,
        },
        Fault::SensorGain {
            channel: c,
            factor: 1.2,
        },
        Fault::SensorNoise {
            channel: c,
            noise_rms_m: 1e-6,
        },
        Fault::SensorDropout {
            channel: ChannelName::of("disk_x"),
            reads: DropoutReads::RailHigh,
        },
        Fault::SensorSignFlip {
            channel: ChannelName::of("disk_y"),
        },
        Fault::SensorDelay {
            channel: c,
            delay_steps: 10,
        },
        Fault::CoilOpen {
            axis: ChannelName::of("y"),
            coil: Coil::Positive,
        },
        Fault::CurrentLimit { limit_a: 1.0 },
        Fault::AmplifierBandwidth {
            bandwidth_hz: 200.0,
        },
        Fault::BiasLoss {},
        Fault::ForceStep {
            station: 20,
            force_x_n: 2.0,
            force_y_n: 1.0,
        },
        Fault::ForceImpulse {
            station: 14,
            impulse_x_n_s: 1e-3,
            impulse_y_n_s: 0.0,
        },
        Fault::UnbalanceChange {
            magnitude_kg_m: 1e-5,
            phase_deg: 30.0,
        },
        Fault::PowerLoss {},
    ];
    let opts = LockstepOptions {
        steps: 0,
        input_delay_steps: 1,
        events: vec![],
        max_current_a: 2.5,
        safe_action: None,
        answer_stride_steps: 1,
        manifest: rotorhil_plant::manifest::manifest(&rig),
    };
    let mut stepper = Stepper::new(&plant, &opts);
    let (mut first, mut last) = (0, 0);
    let steps = 1_000 + 1_000 * faults.len() as u64 + 10_000;
    for k in 0..steps {
        if k >= 1_000 && k % 1_000 == 0 {
            let i = (k / 1_000 - 1) as usize;
            if let Some(f) = faults.get(i) {
                plant.apply_fault(&mut state, f);
            }
            if let Some(f) = i.checked_sub(1).and_then(|j| faults.get(j)) {
                plant.clear_faults(&mut state, &f.target());
            }
        }
        stepper.tick(&mut state, &mut ctl, &mut |_, _| {});
        let n = allocations();
        if k == 0 {
            first = n;
        }
        last = n;
    }
    assert!(
        state.touchdown_contacts > 0,
        "the power loss landed the rotor"
    );
    assert_eq!(last - first, 0, "allocations inside the loop");
}
