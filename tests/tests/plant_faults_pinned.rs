//! Runs without a fault keep the bits they had before fault injection existed: the digests
//! below were taken at commit 498e2be (before `Plant::apply_fault` did anything), on the
//! built-in rig with its noise and converter, for the linear and the force-law AMB, and for
//! the three-mass model. A change to the healthy sensing or stepping path fails here.
//!
//! The run's `sensor_digest` hashes the protocol-2 frame (issue 12); [`legacy_digest`] is the
//! digest of before it, over the same frames' RK-4 channels (the 14 words and 2 flags of
//! commit 498e2be's `SensorReadings`), so the frame refactor is checked against the original
//! bits, every channel value, code and current, not only against a re-pinned digest.

use rotorhil_plant::campbell::RAD_PER_S_PER_RPM;
use rotorhil_plant::mechanical::{MechanicalModel, Supports};
use rotorhil_plant::plant::Plant;
use rotorhil_plant::rig::{AmbForceModel, Rig};
use rotorhil_protocol::v2::SensorFrame;
use rotorhil_protocol::{STATUS_AMB_ENABLED, STATUS_IN_CONTACT};
use rotorhil_rt::lockstep::{run_lockstep, Event, LockstepOptions, ScheduledEvent};
use rotorhil_tests::internal_controller;

/// The sensor digest of before protocol 2: per frame the words step, time, the four codes
/// (as u32), the four values, the two currents, speed and angle, then the contact and enabled
/// flags, little-endian, all hashed as one stream.
#[derive(Default)]
struct LegacyDigest(blake3::Hasher);

impl LegacyDigest {
    fn update(&mut self, f: &SensorFrame) {
        let (m, c, i) = (&f.sensor_m, &f.sensor_code, &f.coil_current_a);
        let words = [
            f.step,
            f.sim_time_ns,
            u64::from(c[0] as u32),
            u64::from(c[1] as u32),
            u64::from(c[2] as u32),
            u64::from(c[3] as u32),
            m[0].to_bits(),
            m[1].to_bits(),
            m[2].to_bits(),
            m[3].to_bits(),
            i[0].to_bits(),
            i[1].to_bits(),
            f.speed_rad_per_s.to_bits(),
            f.rotor_angle_rad.to_bits(),
        ];
        for w in words {
            self.0.update(&w.to_le_bytes());
        }
        self.0.update(&[
            u8::from(f.status & STATUS_IN_CONTACT != 0),
            u8::from(f.status & STATUS_AMB_ENABLED != 0),
        ]);
    }
}

/// The run's digest, its legacy digest and its touchdown contacts.
fn digest(plant: &Plant, rig: &Rig, rpm: f64) -> (String, String, u64) {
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
        manifest: rotorhil_plant::manifest::manifest(rig),
    };
    let mut legacy = LegacyDigest::default();
    let out = run_lockstep(plant, &mut state, &mut ctl, &options, &mut |f, _| {
        legacy.update(f)
    });
    let legacy = legacy.0.finalize().to_hex().to_string();
    (out.sensor_digest, legacy, out.touchdown_contacts)
}

#[test]
fn no_fault_runs_keep_the_bits_of_before_fault_injection() {
    let rig = Rig::builtin().expect("rig");
    let linear = Plant::new(&rig, false).expect("plant");
    let mut law_rig = Rig::builtin().expect("rig");
    law_rig.spec.amb_mut(0).expect("an AMB").force_model = AmbForceModel::ForceLaw;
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
    // The bits of commit 498e2be, through the protocol-2 frames.
    let want_legacy = [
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
    let legacy: Vec<(&str, u64)> = got.iter().map(|(_, l, c)| (l.as_str(), *c)).collect();
    assert_eq!(legacy, want_legacy);
    // The same runs' digests of the protocol-2 frame.
    let want = [
        "d64917ee2c23f57ba98eb03e4cd30fe83441ac94ee0bb37e4eff4756be3b7901",
        "f6711062a5bf74be84601a5e69e4fec7cbf7b49aeffce1ec9b4ce675ed54189d",
        "ecd21753cde09601623b8c1c07b098d2a237d7d04aece88ee530d94d26cad759",
    ];
    let digests: Vec<&str> = got.iter().map(|(d, _, _)| d.as_str()).collect();
    assert_eq!(digests, want);
}
