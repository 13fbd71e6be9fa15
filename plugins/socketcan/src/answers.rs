//! Which answers reach the command sink over CAN. CAN frames carry no sender identity, so the
//! daemon cannot tell its controller from another node. **Decision:** the first *valid* answer
//! to a step counts; any later one for the same step (a repeat, or another node's) is dropped
//! and counted as a duplicate. An invalid answer (NaN, out of range, stale, future) is counted
//! by the sink and does not claim the step, so the controller's valid answer that follows still
//! counts.

use rotorhil_protocol::v2::CommandFrame;
use rotorhil_rt::command_check::{CommandSink, SLOTS};
use rotorhil_rt::wire::command_v2;

/// What became of one answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Answer {
    /// Accepted by the sink: proof of a live controller.
    Fresh,
    /// The step already had a valid answer: dropped.
    Duplicate,
    /// Refused by the sink (and counted there).
    Rejected,
}

/// The steps that already had a valid answer, by `step % SLOTS` (no allocation).
#[derive(Debug, Clone)]
pub struct AnswerLog {
    answered: [u64; SLOTS],
}

impl Default for AnswerLog {
    fn default() -> Self {
        AnswerLog {
            answered: [u64::MAX; SLOTS],
        }
    }
}

impl AnswerLog {
    /// Passes `c` to `sink` unless its step was answered already.
    pub fn submit(&mut self, sink: &mut CommandSink, c: &CommandFrame) -> Answer {
        let slot = (c.answers_step % SLOTS as u64) as usize;
        if self.answered[slot] == c.answers_step {
            return Answer::Duplicate;
        }
        let rejected = sink.rejections.total();
        sink.submit(c.answers_step, command_v2(c));
        if sink.rejections.total() != rejected {
            return Answer::Rejected;
        }
        self.answered[slot] = c.answers_step;
        Answer::Fresh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_valid_answer_counts_and_an_invalid_one_does_not_claim_the_step() {
        let mut sink = CommandSink::new(1, 2.5);
        let mut log = AnswerLog::default();
        sink.published(0);
        let answer = |x: f64| CommandFrame::new(0, &[x, 0.0], 0);
        assert_eq!(log.submit(&mut sink, &answer(f64::NAN)), Answer::Rejected);
        assert_eq!(log.submit(&mut sink, &answer(9.0)), Answer::Rejected);
        assert_eq!(log.submit(&mut sink, &answer(0.25)), Answer::Fresh);
        // Another node's (or a repeated) answer to the same step is dropped.
        assert_eq!(log.submit(&mut sink, &answer(-1.0)), Answer::Duplicate);
        sink.published(1);
        assert_eq!(sink.command_for(1).current_a[0], 0.25);
        assert_eq!(
            (sink.rejections.not_finite, sink.rejections.out_of_range),
            (1, 1)
        );
        // A step SLOTS later reuses the slot.
        let later = CommandFrame::new(SLOTS as u64, &[0.1, 0.0], 0);
        sink.published(SLOTS as u64);
        assert_eq!(log.submit(&mut sink, &later), Answer::Fresh);
    }
}
