//! Which command a step gets. Answers land in a [`CommandSink`] by the step they answer; the
//! step `k` applies the answer to `k − d`. A non-finite or out-of-range current, an answer to a
//! step not yet published (future) or too old to be used (stale), or a second valid answer to
//! a step (duplicate) is rejected with a counted reason; a step whose answer is missing is
//! counted late. In every such case the last good command is held, so bad input never reaches
//! the plant and never stops the loop.
//!
//! A step's answer is its first *valid* answer: an invalid one (non-finite, out of range) is
//! counted and does not answer the step, so a lockstep wait goes on waiting and a valid answer
//! to the same step that follows is still taken (not `stale_step`). Once a step has its valid
//! answer, every further answer to it is `duplicate_step`: the first valid answer wins, so a
//! second controller (or a retry) never replaces the command that was decided. A step that got
//! only invalid answers is not counted late (it is counted rejected), but it is a missing answer
//! for the safe action: a controller that sends only garbage is treated like one that is gone.
//!
//! With an answer stride `n` (a CAN publish divider or sample packing: the controller sees a
//! frame every `n` steps), only the published steps `0, n, 2n, …` are answered. Step `k`
//! applies a fresh answer when `k − d` is one of them and holds it for the `n − 1` steps after;
//! only a missing answer to a published step counts late, so a divided run that keeps up counts
//! none. The safe-action limit stays in steps: `n` held steps after a missing answer are `n`
//! missing steps.
//!
//! Link faults ([`crate::link_faults`]) act here too: a step whose frame was dropped is not
//! expected to be answered (no wait, not late), an answer may be discarded on arrival, and an
//! extra command delay `N` makes step `k` apply the answer to `k − (d + N)`.

use rotorhil_plant::plant::Command;
use serde::{Deserialize, Serialize};

use crate::keyframe::{AnswerKeyframe, AnswerKind, AppliedKeyframe, SinkKeyframe};
use crate::link_faults::LinkFaults;

/// Counts of rejected commands by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rejections {
    pub not_finite: u64,
    pub out_of_range: u64,
    /// Answers to a step the loop has not published yet.
    pub future_step: u64,
    /// Answers to a step older than the one they could still be applied to.
    pub stale_step: u64,
    /// Answers to a step that already had its valid answer (the first one wins).
    pub duplicate_step: u64,
}

impl Rejections {
    pub fn total(&self) -> u64 {
        self.not_finite
            + self.out_of_range
            + self.future_step
            + self.stale_step
            + self.duplicate_step
    }
}

/// Number of slots: the longest input delay plus the step being answered.
pub const SLOTS: usize = crate::lockstep::MAX_INPUT_DELAY_STEPS + 2;

/// What a step got (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Answer {
    /// Only invalid answers (so far).
    Invalid,
    /// Its valid answer.
    Valid(Command),
    /// Its frame never reached the controller: no answer is expected.
    FrameDropped,
    /// Its valid answer arrived and was discarded (a link fault).
    CommandDropped,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot {
    step: u64,
    answer: Answer,
}

const EMPTY: Slot = Slot {
    step: u64::MAX,
    answer: Answer::Invalid,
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
    /// The step `last_good` answered.
    last_good_step: Option<u64>,
    pub rejections: Rejections,
    /// Steps whose answer had not arrived when they were stepped.
    pub late: u64,
    /// Missing answers in a row, and how many make the safe action apply.
    missing_in_a_row: u64,
    safe_action: Option<(u64, Command)>,
    /// Steps that applied the safe action.
    pub safe_action_steps: u64,
    /// Valid answers accepted (each one answers a current step for the first time), and the
    /// newest step among them.
    accepted: u64,
    newest_answered: Option<u64>,
    /// The step whose answer the last [`CommandSink::command_for`] applied (fresh or held), and
    /// the step `k` it was applied at; `None` before the first answer and under the safe action.
    applied: Option<(u64, u64)>,
    /// The link faults acting on frames and answers.
    pub(crate) link: LinkFaults,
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
            accepted: 0,
            newest_answered: None,
            applied: None,
            last_good_step: None,
            link: LinkFaults::new(0),
        }
    }

    /// The link faults and their counters.
    pub fn link(&self) -> &LinkFaults {
        &self.link
    }

    /// The delay step `k` applies: `d` plus a link fault's extra command delay.
    pub fn effective_delay(&self) -> u64 {
        self.delay + self.link.extra_delay_steps()
    }

    /// The frame of `step` was dropped on its way to the controller: its answer is not
    /// expected (no wait, not late) and the command is held.
    pub fn frame_dropped(&mut self, step: u64) {
        self.slots[(step % SLOTS as u64) as usize] = Slot {
            step,
            answer: Answer::FrameDropped,
        };
    }

    /// Whether an answer to `step` is expected (its frame was not dropped).
    pub fn expects_answer(&self, step: u64) -> bool {
        let slot = &self.slots[(step % SLOTS as u64) as usize];
        !(slot.step == step && slot.answer == Answer::FrameDropped)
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
        let n = k.checked_sub(self.effective_delay())?;
        // Stride 1 (every step answered) is the common case: no division.
        (self.stride == 1 || n.is_multiple_of(self.stride)).then_some(n)
    }

    /// Whether the valid answer to `step` has arrived (an invalid one does not answer it; one
    /// a link fault discarded did).
    pub fn has_answer(&self, step: u64) -> bool {
        let slot = &self.slots[(step % SLOTS as u64) as usize];
        slot.step == step && matches!(slot.answer, Answer::Valid(_) | Answer::CommandDropped)
    }

    /// Valid answers accepted so far. A transport that sees this grow knows its controller
    /// answers current steps again (stale, future, duplicate and invalid answers do not count).
    pub fn accepted(&self) -> u64 {
        self.accepted
    }

    /// The newest step a valid answer was accepted for. A lockstep wait for an older step can
    /// end when this is newer: the controller has moved past the awaited frame (it skipped
    /// it) and will not answer it.
    pub fn newest_answered(&self) -> Option<u64> {
        self.newest_answered
    }

    /// `k − answered_step` of the command the last [`CommandSink::command_for`]`(k)` applied:
    /// `d` for a fresh answer, more while an answer is held; `None` before the first answer
    /// and while the safe action applies (no answer is applied then).
    pub fn applied_age_steps(&self) -> Option<u64> {
        self.applied.map(|(k, answered)| k - answered)
    }

    /// An answer to `answers_step` (see the module docs for what is accepted).
    pub fn submit(&mut self, answers_step: u64, candidate: Command) {
        if answers_step > self.published {
            self.rejections.future_step += 1;
            return;
        }
        if answers_step + self.effective_delay() < self.published {
            self.rejections.stale_step += 1;
            return;
        }
        let values = &candidate.current_a;
        if values.iter().any(|v| !v.is_finite()) {
            self.rejections.not_finite += 1;
        } else if values.iter().any(|v| v.abs() > self.max_abs_current_a) {
            self.rejections.out_of_range += 1;
        } else if self.has_answer(answers_step) {
            self.rejections.duplicate_step += 1;
            return;
        } else {
            self.accepted += 1;
            self.newest_answered = Some(
                self.newest_answered
                    .map_or(answers_step, |n| n.max(answers_step)),
            );
            let answer = if self.link.drops_command(answers_step) {
                Answer::CommandDropped
            } else {
                Answer::Valid(candidate)
            };
            self.slots[(answers_step % SLOTS as u64) as usize] = Slot {
                step: answers_step,
                answer,
            };
            return;
        }
        // Invalid: remember that the step had an answer (not late) unless it has a valid one.
        let slot = &mut self.slots[(answers_step % SLOTS as u64) as usize];
        if slot.step != answers_step {
            *slot = Slot {
                step: answers_step,
                answer: Answer::Invalid,
            };
        }
    }

    /// The command step `k` applies: the answer to `k − d` if it came and was good, else the
    /// last good one (a missing answer is counted late; a rejected one was counted already).
    pub fn command_for(&mut self, k: u64) -> Command {
        if k < self.effective_delay() {
            return Command::default();
        }
        let Some(needed) = self.needed_for(k) else {
            // Between two answers of a stride: hold, still missing if the last one was.
            if self.missing_in_a_row > 0 {
                return self.missing(k);
            }
            return self.hold(k);
        };
        let slot = self.slots[(needed % SLOTS as u64) as usize];
        if slot.step != needed {
            self.late += 1;
            return self.missing(k);
        }
        match slot.answer {
            Answer::Valid(c) => {
                self.missing_in_a_row = 0;
                self.last_good = c;
                self.last_good_step = Some(needed);
                self.hold(k)
            }
            // Only invalid answers: counted rejected already, not late; no fresh command. A
            // link fault's loss is counted by the fault, not late either.
            Answer::Invalid | Answer::FrameDropped | Answer::CommandDropped => self.missing(k),
        }
    }

    /// The last good command, applied at `k`.
    fn hold(&mut self, k: u64) -> Command {
        self.applied = self.last_good_step.map(|s| (k, s));
        self.last_good
    }

    /// One more step without a fresh answer: the safe action past its limit, else the hold.
    fn missing(&mut self, k: u64) -> Command {
        self.missing_in_a_row += 1;
        if let Some((limit, safe)) = self.safe_action {
            if self.missing_in_a_row > limit {
                self.safe_action_steps += 1;
                self.applied = None;
                return safe;
            }
        }
        self.hold(k)
    }
}

impl CommandSink {
    /// The sink's state for a keyframe (off the loop: it allocates).
    pub(crate) fn to_keyframe(&self) -> SinkKeyframe {
        let mut answers: Vec<AnswerKeyframe> = self
            .slots
            .iter()
            .filter(|s| s.step != EMPTY.step)
            .map(|s| {
                let (kind, current_a) = match s.answer {
                    Answer::Invalid => (AnswerKind::Invalid, Vec::new()),
                    Answer::Valid(c) => (AnswerKind::Valid, c.current_a.to_vec()),
                    Answer::FrameDropped => (AnswerKind::FrameDropped, Vec::new()),
                    Answer::CommandDropped => (AnswerKind::CommandDropped, Vec::new()),
                };
                AnswerKeyframe {
                    step: s.step,
                    kind,
                    current_a,
                }
            })
            .collect();
        answers.sort_by_key(|a| a.step);
        SinkKeyframe {
            delay: self.delay,
            stride: self.stride,
            published: self.published,
            answers,
            last_good_a: self.last_good.current_a.to_vec(),
            last_good_step: self.last_good_step,
            rejections: self.rejections,
            late: self.late,
            missing_in_a_row: self.missing_in_a_row,
            safe_action_steps: self.safe_action_steps,
            accepted: self.accepted,
            newest_answered: self.newest_answered,
            applied: self
                .applied
                .map(|(at_step, answered_step)| AppliedKeyframe {
                    at_step,
                    answered_step,
                }),
            link: self.link.to_keyframe(),
        }
    }

    /// Puts back a keyframe's state; the delay and stride must be this sink's (they are the
    /// run's options), the current limit and the safe action stay this sink's.
    pub(crate) fn restore(&mut self, kf: &SinkKeyframe, step: u64) -> Result<(), KeyframeError> {
        let bad = |what: String| KeyframeError::new(step, what);
        if (kf.delay, kf.stride) != (self.delay, self.stride) {
            return Err(bad(format!(
                "input delay {} and answer stride {}; this run has {} and {}",
                kf.delay, kf.stride, self.delay, self.stride
            )));
        }
        let mut slots = [EMPTY; SLOTS];
        for a in &kf.answers {
            let answer = match a.kind {
                AnswerKind::Invalid => Answer::Invalid,
                AnswerKind::Valid => Answer::Valid(command_of(step, "an answer", &a.current_a)?),
                AnswerKind::FrameDropped => Answer::FrameDropped,
                AnswerKind::CommandDropped => Answer::CommandDropped,
            };
            let slot = &mut slots[(a.step % SLOTS as u64) as usize];
            if a.step == EMPTY.step || slot.step != EMPTY.step {
                return Err(bad(format!(
                    "the answer to step {} does not fit the {SLOTS} command slots",
                    a.step
                )));
            }
            *slot = Slot {
                step: a.step,
                answer,
            };
        }
        self.slots = slots;
        self.published = kf.published;
        self.last_good = command_of(step, "the last good command", &kf.last_good_a)?;
        self.last_good_step = kf.last_good_step;
        self.rejections = kf.rejections;
        self.late = kf.late;
        self.missing_in_a_row = kf.missing_in_a_row;
        self.safe_action_steps = kf.safe_action_steps;
        self.accepted = kf.accepted;
        self.newest_answered = kf.newest_answered;
        self.applied = kf.applied.map(|a| (a.at_step, a.answered_step));
        self.link.restore(&kf.link).map_err(bad)
    }
}

use crate::keyframe::{command_of, KeyframeError};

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
            applied.push(s.command_for(k).current_a[0]);
        }
        // Step 1 applies the answer to 0 and holds it to step 4; step 5 the answer to 4; the
        // answer to 8 never comes: late once, held 6 steps (9–14), then the safe action.
        let expect = [0.0, 0.1, 0.1, 0.1, 0.1, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2];
        assert_eq!(applied, expect);
        assert_eq!(s.late, 1);
        for k in 12..17 {
            s.published(k);
            applied.push(s.command_for(k).current_a[0]);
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
        Command::xy(x, 0.0)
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
                stale_step: 1,
                duplicate_step: 0,
            }
        );
        s.published(5);
        assert_eq!(s.command_for(5), cmd(0.1));
        assert_eq!(s.late, 1, "no answer to step 4");
    }

    #[test]
    fn an_invalid_answer_does_not_answer_the_step_and_a_valid_one_after_it_is_taken() {
        let mut s = CommandSink::new(1, 2.5);
        s.published(0);
        s.submit(0, cmd(f64::NAN));
        assert!(
            !s.has_answer(0),
            "a NaN answer leaves the step unanswered (the wait goes on)"
        );
        s.submit(0, cmd(9.0));
        assert!(!s.has_answer(0), "so does an out-of-range one");
        s.submit(0, cmd(0.3));
        assert!(s.has_answer(0));
        assert_eq!(s.accepted(), 1);
        s.published(1);
        assert_eq!(s.command_for(1), cmd(0.3), "the valid answer is applied");
        assert_eq!((s.rejections.not_finite, s.rejections.out_of_range), (1, 1));
        assert_eq!(s.rejections.stale_step + s.rejections.duplicate_step, 0);
        assert_eq!(s.late, 0);
        // An invalid answer after the valid one is counted and changes nothing.
        s.submit(1, cmd(0.5));
        s.submit(1, cmd(f64::INFINITY));
        s.published(2);
        assert_eq!(s.command_for(2), cmd(0.5));
        assert_eq!(s.rejections.not_finite, 2);
    }

    #[test]
    fn a_step_with_only_invalid_answers_is_not_late_but_missing_for_the_safe_action() {
        let mut s = CommandSink::new(1, 2.5).with_safe_action(2, Command::default());
        s.published(0);
        s.submit(0, cmd(0.2));
        s.published(1);
        assert_eq!(s.command_for(1), cmd(0.2));
        let applied: Vec<f64> = (1..5)
            .map(|k| {
                s.submit(k, cmd(f64::NAN));
                s.published(k + 1);
                s.command_for(k + 1).current_a[0]
            })
            .collect();
        assert_eq!(
            applied,
            [0.2, 0.2, 0.0, 0.0],
            "held twice, then the safe action"
        );
        assert_eq!(s.late, 0, "every step had an answer, counted rejected");
        assert_eq!(s.rejections.not_finite, 4);
        assert_eq!(s.safe_action_steps, 2);
    }

    #[test]
    fn the_first_valid_answer_wins_and_later_ones_are_duplicates() {
        let mut s = CommandSink::new(1, 2.5);
        s.published(0);
        s.submit(0, cmd(0.1));
        s.submit(0, cmd(0.2)); // a second controller, or a retry
        s.submit(0, cmd(0.1));
        s.published(1);
        assert_eq!(s.command_for(1), cmd(0.1));
        assert_eq!(s.rejections.duplicate_step, 2);
        assert_eq!(s.rejections.total(), 2);
        assert_eq!(s.accepted(), 1);
    }

    #[test]
    fn the_applied_age_is_k_minus_the_answered_step_of_the_command_applied() {
        let mut s = CommandSink::new(2, 2.5).with_safe_action(3, Command::default());
        let mut ages = Vec::new();
        for k in 0..12u64 {
            s.published(k);
            // Answers to steps 0..=3 only, then the controller stops.
            if k <= 3 {
                s.submit(k, cmd(0.1 * k as f64));
            }
            s.command_for(k);
            ages.push(s.applied_age_steps());
        }
        // Steps 0, 1: no answer applies yet; 2..=5 fresh answers (age 2); 6, 7, 8 hold the
        // answer to 3 (ages 3, 4, 5); from step 9 on the safe action applies (no answer).
        let want = [
            None,
            None,
            Some(2),
            Some(2),
            Some(2),
            Some(2),
            Some(3),
            Some(4),
            Some(5),
            None,
            None,
            None,
        ];
        assert_eq!(ages, want);
        // A fresh answer again: the age is the delay.
        s.published(12);
        s.submit(10, cmd(0.0));
        s.command_for(12);
        assert_eq!(s.applied_age_steps(), Some(2));
    }

    #[test]
    fn only_valid_answers_to_current_steps_are_accepted() {
        let mut s = CommandSink::new(1, 2.5);
        s.published(5);
        s.submit(9, cmd(0.1)); // future
        s.submit(1, cmd(0.1)); // stale
        s.submit(5, cmd(f64::NAN));
        assert_eq!(s.accepted(), 0);
        s.submit(4, cmd(0.1));
        s.submit(5, cmd(0.1));
        s.submit(5, cmd(0.1)); // duplicate
        assert_eq!(s.accepted(), 2);
        s.submit(4, cmd(0.1)); // duplicate of an older one
        assert_eq!(s.newest_answered(), Some(5));
    }
}
