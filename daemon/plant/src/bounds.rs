//! The physically meaningful range of a number read from a file, with the reason for it, so
//! that every accepted value keeps the plant finite and every refused one is told with its
//! range and why. Used by the rig file and the controller files.

use std::fmt;

/// An interval of finite numbers, each end open or closed, with a one-line reason.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub lo: f64,
    pub lo_inclusive: bool,
    pub hi: f64,
    pub hi_inclusive: bool,
    /// Why these bounds (units, the physics that limits them).
    pub reason: &'static str,
}

impl Bounds {
    /// `[lo, hi]`.
    pub const fn closed(lo: f64, hi: f64, reason: &'static str) -> Self {
        Bounds {
            lo,
            lo_inclusive: true,
            hi,
            hi_inclusive: true,
            reason,
        }
    }

    /// `(lo, hi]`.
    pub const fn above(lo: f64, hi: f64, reason: &'static str) -> Self {
        Bounds {
            lo,
            lo_inclusive: false,
            hi,
            hi_inclusive: true,
            reason,
        }
    }

    /// `[lo, hi)`.
    pub const fn below(lo: f64, hi: f64, reason: &'static str) -> Self {
        Bounds {
            lo,
            lo_inclusive: true,
            hi,
            hi_inclusive: false,
            reason,
        }
    }

    /// `(lo, hi)`.
    pub const fn open(lo: f64, hi: f64, reason: &'static str) -> Self {
        Bounds {
            lo,
            lo_inclusive: false,
            hi,
            hi_inclusive: false,
            reason,
        }
    }

    /// Whether `v` is finite and inside.
    pub fn contains(&self, v: f64) -> bool {
        let lo_ok = if self.lo_inclusive {
            v >= self.lo
        } else {
            v > self.lo
        };
        let hi_ok = if self.hi_inclusive {
            v <= self.hi
        } else {
            v < self.hi
        };
        v.is_finite() && lo_ok && hi_ok
    }

    /// `Ok` inside, else the text of what was expected (for an error naming file and key).
    pub fn check(&self, v: f64) -> Result<(), String> {
        if self.contains(v) {
            Ok(())
        } else {
            Err(self.to_string())
        }
    }
}

/// A value as read, for an error message: plain, but in exponent form when it is huge or tiny
/// (`1e300`, not 301 digits).
pub fn value_text(v: f64) -> String {
    let a = v.abs();
    if a >= 1e16 || (a != 0.0 && a < 1e-6) {
        format!("{v:e}")
    } else {
        v.to_string()
    }
}

/// A number as a person writes it: `1e10` rather than `10000000000`.
pub struct Num(pub f64);

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let a = self.0.abs();
        if a != 0.0 && !(1e-3..1e5).contains(&a) {
            write!(f, "{:e}", self.0)
        } else {
            write!(f, "{}", self.0)
        }
    }
}

impl fmt::Display for Bounds {
    /// `expected a finite number in [0, 1e10], i.e. >= 0 and <= 1e10 (reason)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (open, ge) = if self.lo_inclusive {
            ('[', ">=")
        } else {
            ('(', ">")
        };
        let (close, le) = if self.hi_inclusive {
            (']', "<=")
        } else {
            (')', "<")
        };
        let (lo, hi) = (Num(self.lo), Num(self.hi));
        write!(
            f,
            "expected a finite number in {open}{lo}, {hi}{close}, i.e. {ge} {lo} and {le} {hi} ({})",
            self.reason
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_are_open_or_closed_and_non_finite_is_outside() {
        let b = Bounds::above(0.0, 1.0, "r");
        assert!(!b.contains(0.0) && b.contains(1.0) && b.contains(0.5));
        assert!(!b.contains(f64::NAN) && !b.contains(f64::INFINITY));
        let b = Bounds::below(-1.0, 0.0, "r");
        assert!(b.contains(-1.0) && !b.contains(0.0));
        let msg = Bounds::closed(0.0, 1e10, "why")
            .check(-1.0)
            .expect_err("outside");
        assert_eq!(
            msg,
            "expected a finite number in [0, 1e10], i.e. >= 0 and <= 1e10 (why)"
        );
    }
}
