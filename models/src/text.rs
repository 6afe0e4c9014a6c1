//! Numbers as the project's messages show them: as typed when they are short, in exponent form
//! when written out in full they would run to hundreds of digits.
//!
//! `f64`'s own `Display` never uses an exponent, so a configuration value of `1e308` came back in
//! an error message as 309 digits and `1e-300` as 301. [`Num`] shows those as `1e308` and
//! `1e-300`, and every ordinary value (`0.26`, `3`, `-0.5`, `NaN`, `inf`) as `Display` does.

use std::fmt;

/// An `f64` shown for people: `Display` between 1e-4 and 1e15 in magnitude (and zero), the
/// shortest exponent form that reads back to the same number beyond that.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Num(pub f64);

/// Below this magnitude a number is shown in exponent form (`0.0001` is still written out).
const SMALLEST_PLAIN: f64 = 1e-4;

/// From this magnitude on a number is shown in exponent form (`1e15` has 16 digits).
const LARGEST_PLAIN: f64 = 1e15;

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let v = self.0;
        let a = v.abs();
        if v.is_finite() && v != 0.0 && !(SMALLEST_PLAIN..LARGEST_PLAIN).contains(&a) {
            write!(f, "{v:e}")
        } else {
            write!(f, "{v}")
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Num;

    #[test]
    fn ordinary_values_read_as_display_writes_them() {
        for (v, shown) in [
            (0.26, "0.26"),
            (3.0, "3"),
            (-0.5, "-0.5"),
            (0.0, "0"),
            (-0.0, "-0"),
            (0.0001, "0.0001"),
            (123456.75, "123456.75"),
            (999999999999999.0, "999999999999999"),
            (f64::NAN, "NaN"),
            (f64::INFINITY, "inf"),
            (f64::NEG_INFINITY, "-inf"),
        ] {
            assert_eq!(Num(v).to_string(), shown, "{v:?}");
        }
    }

    #[test]
    fn huge_and_tiny_values_read_in_exponent_form_and_read_back_exactly() {
        for (v, shown) in [
            (1e308, "1e308"),
            (-1e300, "-1e300"),
            (1e15, "1e15"),
            (2.5e20, "2.5e20"),
            (1e-300, "1e-300"),
            (-3.25e-5, "-3.25e-5"),
            (f64::MAX, "1.7976931348623157e308"),
            (f64::MIN_POSITIVE, "2.2250738585072014e-308"),
            (5e-324, "5e-324"),
        ] {
            let text = Num(v).to_string();
            assert_eq!(text, shown, "{v:?}");
            assert_eq!(
                text.parse::<f64>().unwrap().to_bits(),
                v.to_bits(),
                "{text}"
            );
        }
    }
}
