//! Parsers of the command lines' numeric arguments (seconds, rates), shared by `robot` and
//! `ground`: a NaN, an infinity, a negative or an absurd value is refused with an error that
//! names the bounds, before it can reach a timer (where it would panic or spin).

/// The longest duration or timeout taken on a command line, in seconds (about 31 years).
pub const MAX_SECONDS: f64 = 1e9;

/// The fastest control or board rate taken on a command line, in Hz.
pub const MAX_RATE_HZ: f64 = 10_000.0;

/// A duration or timeout in seconds: a number in (0, [`MAX_SECONDS`]].
pub fn seconds(s: &str) -> Result<f64, String> {
    bounded(s, MAX_SECONDS, "(0, 1e9] s")
}

/// A period in seconds that may be 0 (for "never"): a number in [0, [`MAX_SECONDS`]].
pub fn seconds_or_zero(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        // Not -0: a period is written as 0.
        Ok(v) if v == 0.0 && v.is_sign_positive() => Ok(0.0),
        _ => bounded(s, MAX_SECONDS, "[0, 1e9] s"),
    }
}

/// A speed cap in m/s: a number in (0, 1000].
pub fn speed(s: &str) -> Result<f64, String> {
    bounded(s, 1000.0, "(0, 1000] m/s")
}

/// The slowest control or board rate taken on a command line, in Hz: a board cycle must come
/// well within the robot's board timeout (0.5 s), or every step is a failsafe.
pub const MIN_RATE_HZ: f64 = 5.0;

/// A rate in Hz: a number in [[`MIN_RATE_HZ`], [`MAX_RATE_HZ`]].
pub fn rate_hz(s: &str) -> Result<f64, String> {
    const RANGE: &str = "[5, 10000] Hz (a board cycle well within the 0.5 s board timeout)";
    match bounded(s, MAX_RATE_HZ, RANGE) {
        Ok(v) if v >= MIN_RATE_HZ => Ok(v),
        Ok(_) => Err(format!("must be in {RANGE}")),
        Err(e) => Err(e),
    }
}

/// `secs` seconds as a timer's duration, clamped to [0, [`MAX_SECONDS`]] (NaN gives zero):
/// `Duration::from_secs_f64` panics on a negative, a NaN or a huge number.
pub fn duration(secs: f64) -> std::time::Duration {
    std::time::Duration::try_from_secs_f64(secs.clamp(0.0, MAX_SECONDS)).unwrap_or_default()
}

/// Whether `v` lies in (0, `max`] (NaN does not): the rule of every duration, timeout and rate
/// taken from outside, on a command line or in `[runtime]`.
pub fn within(v: f64, max: f64) -> bool {
    v > 0.0 && v <= max
}

/// `s` as a number in (0, `max`]; `range` spells the interval for the error.
fn bounded(s: &str, max: f64, range: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if within(v, max) => Ok(v),
        Ok(_) => Err(format!("must be in {range}")),
        Err(_) => Err(format!("expected a number in {range}")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_are_checked() {
        assert_eq!(seconds("2.5"), Ok(2.5));
        assert_eq!(seconds("1e9"), Ok(1e9));
        assert_eq!(rate_hz("50"), Ok(50.0));
        for bad in ["nan", "inf", "-inf", "-1", "0", "-0", "1e300", "abc", ""] {
            let e = seconds(bad).expect_err(bad);
            assert!(e.contains("(0, 1e9] s"), "{bad}: {e}");
        }
        assert_eq!(seconds_or_zero("0"), Ok(0.0));
        assert_eq!(seconds_or_zero("30"), Ok(30.0));
        for bad in ["nan", "inf", "-1", "-0", "1e300", "abc", ""] {
            let e = seconds_or_zero(bad).expect_err(bad);
            assert!(e.contains("[0, 1e9] s"), "{bad}: {e}");
        }
        assert_eq!(rate_hz("5"), Ok(5.0));
        // Below 5 Hz the board's cycles come too seldom for its timeout; 1e-300 Hz made a
        // step of 1e300 s.
        for bad in ["nan", "0", "10001", "1e300", "1e-300", "1.9", "4.99"] {
            let e = rate_hz(bad).expect_err(bad);
            assert!(e.contains("[5, 10000] Hz"), "{bad}: {e}");
        }
    }

    #[test]
    fn timer_durations_saturate() {
        use std::time::Duration;
        assert_eq!(duration(1.5), Duration::from_millis(1500));
        assert_eq!(duration(-3.0), Duration::ZERO);
        assert_eq!(duration(f64::NAN), Duration::ZERO);
        assert_eq!(duration(f64::INFINITY), Duration::from_secs(1_000_000_000));
        assert_eq!(duration(1e300), Duration::from_secs(1_000_000_000));
    }
}
