//! Numbers from a command line, checked where they are parsed: every float-seconds value is
//! finite and in a range that makes sense for what it times, so nothing further on can hit
//! `Duration::from_secs_f64`'s panic ("cannot convert float seconds to Duration") or turn a
//! `1e300` into a loop that never ends. The functions return `String` errors so they plug
//! straight into clap's `value_parser`, whose message then names the flag:
//! `invalid value 'inf' for '--wait-timeout-s <S>': inf is not a finite number of seconds`.

use std::ops::RangeInclusive;
use std::time::Duration;

/// Parses a finite number in `range` (inclusive); `unit` is for the message.
pub fn number_in(text: &str, range: RangeInclusive<f64>, unit: &str) -> Result<f64, String> {
    let v: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a number ({unit})"))?;
    if !v.is_finite() {
        return Err(format!("{text} is not a finite number of {unit}"));
    }
    if !range.contains(&v) {
        return Err(format!(
            "{text} {unit} is outside {} to {} {unit}",
            range.start(),
            range.end()
        ));
    }
    Ok(v)
}

/// Parses float seconds in `range`.
pub fn seconds_in(text: &str, range: RangeInclusive<f64>) -> Result<f64, String> {
    number_in(text, range, "s")
}

/// `s` as a [`Duration`], saturating rather than panicking (for values already checked by
/// [`seconds_in`], a second line of defence).
pub fn duration_s(s: f64) -> Duration {
    Duration::try_from_secs_f64(s.max(0.0)).unwrap_or(Duration::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seconds_refuse_what_duration_would_panic_on() {
        for bad in ["inf", "-inf", "NaN", "1e300", "-1", "x", ""] {
            assert!(seconds_in(bad, 0.0..=3600.0).is_err(), "{bad}");
        }
        assert_eq!(seconds_in("2.5", 0.0..=3600.0), Ok(2.5));
        assert!(seconds_in("1e300", 0.0..=3600.0)
            .unwrap_err()
            .contains("outside 0 to 3600"));
    }

    #[test]
    fn duration_s_saturates() {
        assert_eq!(duration_s(f64::INFINITY), Duration::MAX);
        assert_eq!(duration_s(f64::NAN), Duration::ZERO);
        assert_eq!(duration_s(-1.0), Duration::ZERO);
    }
}
