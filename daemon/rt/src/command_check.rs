//! What the loop does with a command: a non-finite or out-of-range current is rejected with a
//! counted reason and the last good command is held, so bad input never reaches the plant and
//! never stops the loop.

use rotorhil_plant::plant::Command;
use serde::Serialize;

/// Counts of rejected commands by reason.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct Rejections {
    pub not_finite: u64,
    pub out_of_range: u64,
}

impl Rejections {
    pub fn total(&self) -> u64 {
        self.not_finite + self.out_of_range
    }
}

/// Checks commands against the amplifier's range and holds the last good one.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandCheck {
    max_abs_current_a: f64,
    last_good: Command,
    pub rejections: Rejections,
}

impl CommandCheck {
    /// Accepts currents within `±max_abs_current_a`.
    pub fn new(max_abs_current_a: f64) -> Self {
        CommandCheck {
            max_abs_current_a,
            last_good: Command::default(),
            rejections: Rejections::default(),
        }
    }

    /// The command to apply: `candidate` if valid, else the last good one (counted).
    pub fn check(&mut self, candidate: Command) -> Command {
        let values = [candidate.current_x_a, candidate.current_y_a];
        if values.iter().any(|v| !v.is_finite()) {
            self.rejections.not_finite += 1;
        } else if values.iter().any(|v| v.abs() > self.max_abs_current_a) {
            self.rejections.out_of_range += 1;
        } else {
            self.last_good = candidate;
        }
        self.last_good
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_commands_are_counted_and_the_last_good_one_held() {
        let mut c = CommandCheck::new(2.5);
        let good = Command {
            current_x_a: 0.1,
            current_y_a: -0.2,
        };
        assert_eq!(c.check(good), good);
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            assert_eq!(
                c.check(Command {
                    current_x_a: bad,
                    current_y_a: 0.0
                }),
                good
            );
        }
        assert_eq!(
            c.check(Command {
                current_x_a: 0.0,
                current_y_a: 3.0
            }),
            good
        );
        assert_eq!(
            c.rejections,
            Rejections {
                not_finite: 3,
                out_of_range: 1
            }
        );
    }
}
