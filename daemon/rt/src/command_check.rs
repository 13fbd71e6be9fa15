//! Which command a step gets. Answers land in a [`CommandSink`] by the step they answer; the
//! step `k` applies the answer to `k − d`. A non-finite or out-of-range current, an answer to a
//! step not yet published (future) or too old to be used (stale) is rejected with a counted
//! reason; a step whose answer is missing is counted late. In every such case the last good
//! command is held, so bad input never reaches the plant and never stops the loop.
//!
//! With an answer stride `n` (a CAN publish divider or sample packing: the controller sees a
//! frame every `n` steps), only the published steps `0, n, 2n, …` are answered. Step `k`
//! applies a fresh answer when `k − d` is one of them and holds it for the `n − 1` steps after;
//! only a missing answer to a published step counts late, so a divided run that keeps up counts
//! none. The safe-action limit stays in steps: `n` held steps after a missing answer are `n`
//! missing steps.

use rotorhil_plant::plant::Command;
use serde::Serialize;

/// Counts of rejected commands by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Rejections {
    pub not_finite: u64,
    pub out_of_range: u64,
    /// Answers to a step the loop has not published yet.
    pub future_step: u64,
    /// Answers to a step older than the one they could still be applied to.
    pub stale_step: u64,
}

impl Rejections {
    pub fn total(&self) -> u64 {
        self.not_finite + self.out_of_range + self.future_step + self.stale_step
    }
}

/// Number of slots: the longest input delay plus the step being answered.
pub const SLOTS: usize = crate::lockstep::MAX_INPUT_DELAY_STEPS + 2;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot {
    step: u64,
    command: Option<Command>,
}

const EMPTY: Slot = Slot {
    step: u64::MAX,
    command: None,
};

/// Answers by step, checked, with the last good command held (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct CommandSink {
    slots: [Slot; SLOTS],
    delay: u64,
    /// Only steps that are multiples of this are published, so only they are answered.
    stride: u64,
    max_abs_current_a: f64,
    /// The newest step published (answers beyond it are from the future).
    published: u64,
    last_good: Command,
    pub rejections: Rejections,
    /// Steps whose answer had not arrived when they were stepped.
    pub late: u64,
    /// Missing answers in a row, and how many make the safe action apply.
    missing_in_a_row: u64,
    safe_action: Option<(u64, Command)>,
    /// Steps that applied the safe action.
    pub safe_action_steps: u64,
}

impl CommandSink {
    /// Accepts currents within `±max_abs_current_a`; step `k` uses the answer to `k − delay`.
    pub fn new(delay: u64, max_abs_current_a: f64) -> Self {
        CommandSink {
            slots: [EMPTY; SLOTS],
            delay,
            stride: 1,
            max_abs_current_a,
            published: 0,
            last_good: Command::default(),
            rejections: Rejections::default(),
            late: 0,
            missing_in_a_row: 0,
            safe_action: None,
            safe_action_steps: 0,
        }
    }

    /// After `limit` missing answers in a row, apply `command` (e.g. zero current) instead of
    /// holding the last good one, until answers come again.
    pub fn with_safe_action(mut self, limit: u64, command: Command) -> Self {
        self.safe_action = Some((limit, command));
        self
    }

    /// Only every `stride`-th step is published and answered (see the module docs).
    pub fn with_answer_stride(mut self, stride: u64) -> Self {
        self.stride = stride.max(1);
        self
    }

    /// The input delay `d` (steps).
    pub fn delay(&self) -> u64 {
        self.delay
    }

    /// The loop has published the frame of `step`.
    pub fn published(&mut self, step: u64) {
        self.published = step;
    }

    /// The step whose fresh answer step `k` applies, if any: none before the first `d` steps,
    /// and none where `k − d` was not published (a stride holds the last answer).
    pub fn needed_for(&self, k: u64) -> Option<u64> {
        k.checked_sub(self.delay)
            .filter(|n| n.is_multiple_of(self.stride))
    }

    /// Whether the answer to `step` has arrived (valid or rejected).
    pub fn has_answer(&self, step: u64) -> bool {
        self.slots[(step % SLOTS as u64) as usize].step == step
    }

    /// An answer to `answers_step`.
    pub fn submit(&mut self, answers_step: u64, candidate: Command) {
        if answers_step > self.published {
            self.rejections.future_step += 1;
            return;
        }
        if answers_step + self.delay < self.published {
            self.rejections.stale_step += 1;
            return;
        }
        let values = [candidate.current_x_a, candidate.current_y_a];
        let command = if values.iter().any(|v| !v.is_finite()) {
            self.rejections.not_finite += 1;
            None
        } else if values.iter().any(|v| v.abs() > self.max_abs_current_a) {
            self.rejections.out_of_range += 1;
            None
        } else {
            Some(candidate)
        };
        self.slots[(answers_step % SLOTS as u64) as usize] = Slot {
            step: answers_step,
            command,
        };
    }

    /// The command step `k` applies: the answer to `k − d` if it came and was good, else the
    /// last good one (a missing answer is counted late; a rejected one was counted already).
    pub fn command_for(&mut self, k: u64) -> Command {
        if k < self.delay {
            return Command::default();
        }
        let Some(needed) = self.needed_for(k) else {
            // Between two answers of a stride: hold, still missing if the last one was.
            if self.missing_in_a_row > 0 {
                return self.missing();
            }
            return self.last_good;
        };
        let slot = self.slots[(needed % SLOTS as u64) as usize];
        if slot.step != needed {
            self.late += 1;
            return self.missing();
        } else {
            self.missing_in_a_row = 0;
            if let Some(c) = slot.command {
                self.last_good = c;
            }
        }
        self.last_good
    }

    /// One more step without a fresh answer: the safe action past its limit, else the hold.
    fn missing(&mut self) -> Command {
        self.missing_in_a_row += 1;
        if let Some((limit, safe)) = self.safe_action {
            if self.missing_in_a_row > limit {
                self.safe_action_steps += 1;
                return safe;
            }
        }
        self.last_good
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_safe_action_applies_after_the_limit_and_ends_with_the_next_answer() {
        let mut s = CommandSink::new(1, 2.5).with_safe_action(3, Command::default());
        s.published(0);
        s.submit(0, cmd(0.4));
        s.published(1);
        assert_eq!(s.command_for(1), cmd(0.4));
        let applied: Vec<Command> = (2..8)
            .map(|k| {
                s.published(k);
                s.command_for(k)
            })
            .collect();
        // Steps 2, 3, 4 hold 0.4 (3 missing); from the 4th missing one on: zero.
        assert_eq!(
            applied,
            vec![
                cmd(0.4),
                cmd(0.4),
                cmd(0.4),
                Command::default(),
                Command::default(),
                Command::default()
            ]
        );
        assert_eq!(s.safe_action_steps, 3);
        s.submit(7, cmd(0.1));
        s.published(8);
        assert_eq!(s.command_for(8), cmd(0.1));
    }

    #[test]
    fn a_stride_answers_only_published_steps_and_counts_none_late_that_kept_up() {
        let mut s = CommandSink::new(1, 2.5)
            .with_answer_stride(4)
            .with_safe_action(6, Command::default());
        let mut applied = Vec::new();
        for k in 0..12u64 {
            s.published(k);
            if k.is_multiple_of(4) && k < 8 {
                s.submit(k, cmd(0.1 * (k / 4 + 1) as f64));
            }
            applied.push(s.command_for(k).current_x_a);
        }
        // Step 1 applies the answer to 0 and holds it to step 4; step 5 the answer to 4; the
        // answer to 8 never comes: late once, held 6 steps (9–14), then the safe action.
        let expect = [0.0, 0.1, 0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2];
        assert_eq!(applied, expect);
        assert_eq!(s.late, 1);
        for k in 12..17 {
            s.published(k);
            applied.push(s.command_for(k).current_x_a);
        }
        assert_eq!(
            &applied[12..],
            &[0.2, 0.2, 0.2, 0.0, 0.0],
            "safe after 6 missing steps"
        );
        assert_eq!((s.late, s.safe_action_steps), (2, 2));
        assert_eq!(s.needed_for(13), Some(12));
        assert_eq!(s.needed_for(14), None);
    }

    fn cmd(x: f64) -> Command {
        Command {
            current_x_a: x,
            current_y_a: 0.0,
        }
    }

    #[test]
    fn bad_commands_are_counted_and_the_last_good_one_held() {
        let mut s = CommandSink::new(1, 2.5);
        s.published(0);
        assert_eq!(s.command_for(0), Command::default());
        s.submit(0, cmd(0.1));
        s.published(1);
        assert_eq!(s.command_for(1), cmd(0.1));
        for (k, bad) in [(1, f64::NAN), (2, f64::INFINITY), (3, 3.0)] {
            s.submit(k, cmd(bad));
            s.published(k + 1);
            assert_eq!(s.command_for(k + 1), cmd(0.1), "step {}", k + 1);
        }
        s.submit(9, cmd(0.2)); // from the future
        s.submit(1, cmd(0.2)); // stale: step 1's answer was needed at step 2, now 4
        assert_eq!(
            s.rejections,
            Rejections {
                not_finite: 2,
                out_of_range: 1,
                future_step: 1,
                stale_step: 1
            }
        );
        s.published(5);
        assert_eq!(s.command_for(5), cmd(0.1));
        assert_eq!(s.late, 1, "no answer to step 4");
    }
}
