//! The ends of fault durations: a fixed table of (step, target) the loop clears at, so a fault
//! with a duration never allocates on the loop's thread. A fault replaces an earlier one of its
//! kind on its target, and with it that one's pending end; so at most one end is pending per
//! target, and the table (larger than the number of distinct targets) does not fill.

use rotorhil_plant::fault::{FaultNames, FaultTarget};

use crate::keyframe::PendingClear;

/// Pending ends held at once: one per distinct target, 8 sensor kinds × 16 channels
/// ([`rotorhil_protocol::v2::MAX_SENSORS`]), 8 coil axes and the 11 other kinds are 147.
pub const MAX_PENDING_CLEARS: usize = 160;

const UNUSED: (u64, FaultTarget) = (u64::MAX, FaultTarget::ALL);

/// See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct PendingClears {
    entries: [(u64, FaultTarget); MAX_PENDING_CLEARS],
    len: usize,
}

impl Default for PendingClears {
    fn default() -> Self {
        PendingClears {
            entries: [UNUSED; MAX_PENDING_CLEARS],
            len: 0,
        }
    }
}

impl PendingClears {
    /// Clears `target` at `step`, replacing a pending end of the same target; false when the
    /// table is full.
    pub fn schedule(&mut self, step: u64, target: FaultTarget) -> bool {
        self.cancel_exact(&target);
        if self.len == MAX_PENDING_CLEARS {
            return false;
        }
        self.entries[self.len] = (step, target);
        self.len += 1;
        true
    }

    /// Forgets the pending end of exactly `target` (a new fault on it replaced the old one).
    pub fn cancel_exact(&mut self, target: &FaultTarget) {
        self.retain(|t| !t.same_target(target));
    }

    /// Forgets every pending end a clear of `clear` covers (it cleared them already).
    pub fn cancel_covered(&mut self, clear: &FaultTarget) {
        self.retain(|t| !clear.covers(t));
    }

    /// The first end due at or before `step`, taken out of the table.
    pub fn take_due(&mut self, step: u64) -> Option<FaultTarget> {
        let i = self.entries[..self.len]
            .iter()
            .position(|(at, _)| *at <= step)?;
        let target = self.entries[i].1;
        self.remove(i);
        Some(target)
    }

    /// Pending ends.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn retain(&mut self, keep: impl Fn(&FaultTarget) -> bool) {
        let mut i = 0;
        while i < self.len {
            if keep(&self.entries[i].1) {
                i += 1;
            } else {
                self.remove(i);
            }
        }
    }

    /// Removes entry `i`, keeping the order of the rest (ends due at one step clear in the
    /// order they were scheduled).
    fn remove(&mut self, i: usize) {
        self.entries.copy_within(i + 1..self.len, i);
        self.len -= 1;
        self.entries[self.len] = UNUSED;
    }
}

impl PendingClears {
    /// The pending ends for a keyframe, in the order they were scheduled.
    pub(crate) fn to_keyframe(&self) -> Vec<PendingClear> {
        self.entries[..self.len]
            .iter()
            .map(|&(step, target)| PendingClear { step, target })
            .collect()
    }

    /// The pending ends of a keyframe, each target resolved against the rig's `names`; an
    /// error names what does not fit.
    pub(crate) fn from_keyframe(
        clears: &[PendingClear],
        names: &FaultNames,
    ) -> Result<Self, String> {
        let mut p = PendingClears::default();
        if clears.len() > MAX_PENDING_CLEARS {
            return Err(format!(
                "{} pending ends of fault durations, at most {MAX_PENDING_CLEARS}",
                clears.len()
            ));
        }
        for c in clears {
            let mut target = c.target;
            if !target.resolve_quietly(names) {
                return Err(format!(
                    "the pending end at step {} names {:?}, which this rig does not have",
                    c.step, c.target
                ));
            }
            p.entries[p.len] = (c.step, target);
            p.len += 1;
        }
        Ok(p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rotorhil_plant::fault::{ChannelName, FaultKind};

    fn t(fault: FaultKind, channel: Option<ChannelName>) -> FaultTarget {
        FaultTarget {
            fault,
            channel,
            axis: None,
        }
    }

    #[test]
    fn ends_come_due_in_order_and_a_new_fault_replaces_its_targets_end() {
        let mut p = PendingClears::default();
        let stuck_x = t(FaultKind::SensorStuck, Some(ChannelName::of("amb_x")));
        let stuck_y = t(FaultKind::SensorStuck, Some(ChannelName::of("amb_y")));
        assert!(p.schedule(10, stuck_x));
        assert!(p.schedule(5, stuck_y));
        assert!(p.schedule(20, stuck_x), "replaces the end at 10");
        assert_eq!(p.len(), 2);
        assert_eq!(p.take_due(9), Some(stuck_y));
        assert_eq!(p.take_due(19), None);
        assert_eq!(p.take_due(20), Some(stuck_x));
        assert!(p.is_empty());
        p.schedule(3, stuck_x);
        p.schedule(3, stuck_y);
        p.schedule(3, t(FaultKind::PowerLoss, None));
        p.cancel_covered(&t(FaultKind::SensorStuck, None));
        assert_eq!(p.len(), 1);
        p.cancel_covered(&FaultTarget::ALL);
        assert!(p.is_empty());
    }

    #[test]
    fn one_axis_by_two_names_is_one_target_once_resolved() {
        let rig = rotorhil_plant::rig::Rig::builtin().expect("rig");
        let names =
            rotorhil_plant::fault::FaultNames::of(&rotorhil_plant::manifest::manifest(&rig));
        let coil = |axis: &str| {
            let mut t = FaultTarget {
                fault: FaultKind::CoilOpen,
                channel: None,
                axis: Some(ChannelName::of(axis)),
            };
            t.resolve(&names).expect("an axis of the thesis rig");
            t
        };
        let mut p = PendingClears::default();
        assert!(p.schedule(10, coil("x")));
        assert!(p.schedule(20, coil("amb_x")), "replaces the end at 10");
        assert!(p.schedule(30, coil("y")));
        assert_eq!(p.len(), 2);
        p.cancel_covered(&coil("amb_y"));
        assert_eq!(p.take_due(u64::MAX), Some(coil("amb_x")));
        assert!(p.is_empty());
    }

    #[test]
    fn a_full_table_refuses_instead_of_growing() {
        let mut p = PendingClears::default();
        for i in 0..MAX_PENDING_CLEARS {
            // Distinct targets only matter for replacement; fill with distinct steps.
            p.entries[i] = (i as u64, t(FaultKind::PowerLoss, None));
        }
        p.len = MAX_PENDING_CLEARS;
        assert!(!p.schedule(1, t(FaultKind::BiasLoss, None)));
    }
}
