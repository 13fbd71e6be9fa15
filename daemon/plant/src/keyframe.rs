//! The plant's part of a keyframe: everything of a [`PlantState`] that the next steps read, as
//! plain data (serde), so a run can be resumed at a step bit for bit
//! ([`Plant::restore_state`]). The scratch buffers of the state (the step's inputs, the
//! output cache, the integrator's temporaries) are not in it: the step recomputes them.
//!
//! Taking one on the loop's thread copies the state into a preallocated [`PlantState`]
//! ([`PlantState::copy_from`], no allocation); [`PlantState::to_keyframe`] turns that copy
//! into this form off the loop (it allocates).
//!
//! The noise generators are kept by position: ChaCha8's seed, stream and word position give
//! back the generator exactly (its block buffer is regenerated from the position).

use rand_chacha::ChaCha8Rng;
use rand_core::SeedableRng;
use serde::{Deserialize, Serialize};

use crate::plant::{PlantState, Sample, SpeedRamp};
use crate::plant_faults::ActiveFault;
use crate::unbalance::Unbalance;

#[cfg(doc)]
use crate::plant::Plant;

/// Why a keyframe cannot be restored: what does not fit the plant or the loop, with the
/// keyframe's step.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the keyframe of step {step}: {what}")]
pub struct KeyframeError {
    pub step: u64,
    pub what: String,
}

impl KeyframeError {
    pub fn new(step: u64, what: impl Into<String>) -> Self {
        KeyframeError {
            step,
            what: what.into(),
        }
    }
}

/// A ChaCha8 generator's position: seed, stream and the index of the next 32-bit word.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngPosition {
    pub seed: [u8; 32],
    pub stream: u64,
    pub word_pos: u128,
}

impl RngPosition {
    /// Where `rng` is.
    pub fn of(rng: &ChaCha8Rng) -> Self {
        RngPosition {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    /// The generator at this position (the next word it gives is the one `rng` would have).
    pub fn to_rng(&self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        rng
    }
}

/// The plant state at the start of step `step`, before that step's events (see the module
/// docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantKeyframe {
    pub step: u64,
    /// The linear state `[q, q̇, i_0 … i_{A−1}]`.
    pub x: Vec<f64>,
    pub speed_rad_per_s: f64,
    pub angle_rad: f64,
    pub ramp: Option<SpeedRamp>,
    pub amb_enabled: bool,
    pub unbalance: Unbalance,
    pub touchdown_contacts: u64,
    pub in_contact: bool,
    /// The sensors' own noise.
    pub noise_rng: RngPosition,
    pub faults: FaultsKeyframe,
}

/// The active plant faults and what the sensor pipeline remembers (see
/// [`crate::plant_faults`]), for the rig's channels and axes in manifest order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultsKeyframe {
    /// Every active plant fault with the step it was applied at, in slot order.
    pub active: Vec<ActiveFault>,
    /// Per sensor channel: the last sample it gave (what a stuck fault freezes).
    pub last_output: Vec<Sample>,
    /// Per sensor channel: what a stuck channel repeats.
    pub stuck_at: Vec<Sample>,
    /// Per sensor channel: the delay ring of pre-delay samples, in ring order
    /// ([`crate::fault::MAX_SENSOR_DELAY_STEPS`] + 1 each).
    pub history: Vec<Vec<Sample>>,
    /// The ring's newest slot, and how many of its samples are valid.
    pub head: u32,
    pub filled: u32,
    /// The noise fault's generator.
    pub noise_rng: RngPosition,
    /// The bandwidth fault's desired current per AMB axis (A).
    pub desired_current_a: Vec<f64>,
}

impl PlantState {
    /// Copies everything of `other` that the next steps read into `self` (a state of the same
    /// plant, made once): no allocation when both have the same number of linear states, so
    /// the loop's thread can take a keyframe. The output cache is invalidated (the next sense
    /// recomputes `C x` from the same bits).
    pub fn copy_from(&mut self, other: &PlantState) {
        self.step = other.step;
        if self.x.len() == other.x.len() {
            self.x.copy_from(&other.x);
        } else {
            self.x = other.x.clone();
        }
        self.rotor = other.rotor;
        self.ramp = other.ramp;
        self.amb_enabled = other.amb_enabled;
        self.unbalance = other.unbalance;
        self.touchdown_contacts = other.touchdown_contacts;
        self.in_contact = other.in_contact;
        self.rng.clone_from(&other.rng);
        self.faults.clone_from(&other.faults);
        self.invalidate_output();
    }

    /// This state as a keyframe, for a rig of `sensors` channels and `axes` AMB axes (off the
    /// loop: it allocates).
    pub fn to_keyframe(&self, sensors: usize, axes: usize) -> PlantKeyframe {
        PlantKeyframe {
            step: self.step,
            x: self.x.as_slice().to_vec(),
            speed_rad_per_s: self.rotor.speed_rad_per_s,
            angle_rad: self.rotor.angle_rad,
            ramp: self.ramp,
            amb_enabled: self.amb_enabled,
            unbalance: self.unbalance,
            touchdown_contacts: self.touchdown_contacts,
            in_contact: self.in_contact,
            noise_rng: RngPosition::of(&self.rng),
            faults: self.faults.to_keyframe(sensors, axes),
        }
    }
}

/// A plant keyframe's generator must be the one this plant seeds: a keyframe of another rig
/// (or a damaged one) is refused rather than resumed with foreign noise.
pub(crate) fn check_seed(
    step: u64,
    what: &str,
    got: &RngPosition,
    seed: u64,
) -> Result<(), KeyframeError> {
    let want = ChaCha8Rng::seed_from_u64(seed).get_seed();
    if got.seed != want {
        return Err(KeyframeError::new(
            step,
            format!("its {what} generator is not seeded from this rig's plant.noise_seed"),
        ));
    }
    Ok(())
}
