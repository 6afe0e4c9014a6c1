//! The elementary functions the project computes with, the same to the bit on every platform.
//!
//! `f64::sin`, `exp`, `atan2` and their kin call the platform's C math library, whose results
//! differ in the last bits from one library to another (the C libraries of Linux and of the
//! Windows toolchain disagree on `cos(π/2)`, say). Every result of the navigator, the plant
//! and the robot flows from these functions, so they come from one implementation compiled
//! into the program, the `libm` crate (a port of musl's). The FMU on Windows, the FMU on Linux
//! and the robot on its board then give the same outputs for the same inputs.
//!
//! The workspace's lint configuration forbids the `f64` methods that call the C library; the
//! operations IEEE 754 defines exactly (`sqrt`, `floor`, `mul_add`, comparisons, `powi` by
//! repeated multiplication) stay `f64`'s own.

/// sin x.
#[inline]
pub fn sin(x: f64) -> f64 {
    libm::sin(x)
}

/// cos x.
#[inline]
pub fn cos(x: f64) -> f64 {
    libm::cos(x)
}

/// (sin x, cos x), both as [`sin`] and [`cos`] give them.
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    libm::sincos(x)
}

/// tan x.
#[inline]
pub fn tan(x: f64) -> f64 {
    libm::tan(x)
}

/// atan x.
#[inline]
pub fn atan(x: f64) -> f64 {
    libm::atan(x)
}

/// The angle of the point (x, y), in (−π, π]: `atan2(y, x)`.
#[inline]
pub fn atan2(y: f64, x: f64) -> f64 {
    libm::atan2(y, x)
}

/// eˣ.
#[inline]
pub fn exp(x: f64) -> f64 {
    libm::exp(x)
}

/// ln x.
#[inline]
pub fn ln(x: f64) -> f64 {
    libm::log(x)
}

/// xʸ.
#[inline]
pub fn powf(x: f64, y: f64) -> f64 {
    libm::pow(x, y)
}

/// √(x² + y²) without overflow or underflow in between.
#[inline]
pub fn hypot(x: f64, y: f64) -> f64 {
    libm::hypot(x, y)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn values_to_the_bit() {
        // Each is the correctly rounded value.
        assert_eq!(cos(FRAC_PI_2), 6.123233995736766e-17);
        assert_eq!(sin(PI), 1.2246467991473532e-16);
        assert_eq!(sin_cos(FRAC_PI_2), (1.0, cos(FRAC_PI_2)));
        assert_eq!(atan2(1.0, -1.0), 3.0 * PI / 4.0);
        assert_eq!(atan2(0.0, -1.0), PI);
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(ln(1.0), 0.0);
        assert_eq!(hypot(3.0, 4.0), 5.0);
        assert_eq!(hypot(1e300, 1e300), 1e300 * std::f64::consts::SQRT_2);
        assert_eq!(powf(2.0, 10.0), 1024.0);
        assert_eq!(tan(0.0), 0.0);
        assert_eq!(atan(1.0), PI / 4.0);
    }

    #[test]
    fn sin_cos_is_sin_and_cos() {
        for i in -1000..1000 {
            let x = i as f64 * 0.0137;
            assert_eq!(sin_cos(x), (sin(x), cos(x)), "{x}");
        }
    }
}
