//! Wheel encoders: cumulative wheel distances with seeded noise, scale errors and random slip.
//!
//! The encoder of a wheel reads the distance the wheel rolled, forward positive, corrupted by
//! three error sources (all zero by default, so the readings are exact):
//! - a scale factor error per wheel (a wrong wheel diameter in the odometry calibration), the
//!   systematic error that bends a dead-reckoned straight line into an arc;
//! - Gaussian noise whose variance grows linearly with the distance rolled (a random walk, so the
//!   drift after a given distance does not depend on the step size);
//! - random slip events: with a rate per metre rolled, the wheel spins on the floor and the
//!   encoder counts up to `slip_max` metres more than the ground travel.

use serde::{Deserialize, Serialize};

use super::PlantError;
use crate::rng::Rng;

/// Error model of the wheel encoders; all zero (exact readings) by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderNoise {
    /// Standard deviation of the reading error after 1 m of rolling, m/√m (default 0); the error
    /// after d metres has standard deviation `noise_per_sqrt_m·√d`.
    pub noise_per_sqrt_m: f64,
    /// Scale factor error of the left encoder, a fraction (default 0): 0.01 reads 1 % long.
    pub left_scale_error: f64,
    /// Scale factor error of the right encoder, a fraction (default 0).
    pub right_scale_error: f64,
    /// Expected number of slip events per metre rolled by a wheel, 1/m (default 0).
    pub slip_rate_per_m: f64,
    /// Largest extra distance counted in one slip event, m (default 0); uniform in [0, slip_max].
    pub slip_max: f64,
}

impl Default for EncoderNoise {
    fn default() -> Self {
        EncoderNoise {
            noise_per_sqrt_m: 0.0,
            left_scale_error: 0.0,
            right_scale_error: 0.0,
            slip_rate_per_m: 0.0,
            slip_max: 0.0,
        }
    }
}

impl EncoderNoise {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PlantError> {
        non_negative("noise.encoder.noise_per_sqrt_m", self.noise_per_sqrt_m)?;
        scale("noise.encoder.left_scale_error", self.left_scale_error)?;
        scale("noise.encoder.right_scale_error", self.right_scale_error)?;
        non_negative("noise.encoder.slip_rate_per_m", self.slip_rate_per_m)?;
        non_negative("noise.encoder.slip_max", self.slip_max)
    }
}

pub(crate) fn non_negative(field: &'static str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(PlantError::param(
            field,
            value,
            "must be zero or positive and finite",
        ))
    }
}

fn scale(field: &'static str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() && value.abs() < 0.5 {
        Ok(())
    } else {
        Err(PlantError::param(
            field,
            value,
            "must be a fraction in (-0.5, 0.5)",
        ))
    }
}

/// The two encoders' state: true and measured cumulative distances and the noise stream.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Encoders {
    true_left: f64,
    true_right: f64,
    left: f64,
    right: f64,
    rng: Rng,
}

impl Encoders {
    /// Encoders at zero, with their noise drawn from `seed`.
    pub fn new(seed: u64) -> Self {
        Encoders {
            true_left: 0.0,
            true_right: 0.0,
            left: 0.0,
            right: 0.0,
            rng: Rng::new(seed),
        }
    }

    /// Adds a step's true wheel travel (m, forward positive) and its corrupted reading.
    pub fn advance(&mut self, noise: &EncoderNoise, left_travel: f64, right_travel: f64) {
        self.true_left += left_travel;
        self.true_right += right_travel;
        self.left += Self::reading(&mut self.rng, noise, left_travel, noise.left_scale_error);
        self.right += Self::reading(&mut self.rng, noise, right_travel, noise.right_scale_error);
    }

    fn reading(rng: &mut Rng, noise: &EncoderNoise, travel: f64, scale_error: f64) -> f64 {
        let mut d = travel * (1.0 + scale_error);
        let dist = travel.abs();
        if noise.noise_per_sqrt_m > 0.0 && dist > 0.0 {
            d += noise.noise_per_sqrt_m * dist.sqrt() * rng.gaussian();
        }
        if noise.slip_rate_per_m > 0.0 && dist > 0.0 && rng.chance(noise.slip_rate_per_m * dist) {
            d += travel.signum() * rng.range(0.0, noise.slip_max);
        }
        d
    }

    /// Measured cumulative (left, right) distances, m.
    pub fn distances(&self) -> (f64, f64) {
        (self.left, self.right)
    }

    /// True cumulative (left, right) distances rolled, m.
    pub fn true_distances(&self) -> (f64, f64) {
        (self.true_left, self.true_right)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn drive(noise: &EncoderNoise, seed: u64) -> (f64, f64) {
        let mut e = Encoders::new(seed);
        for k in 0..5000 {
            // 0.01 m per step, forwards then some backwards.
            let d = if k < 4000 { 0.01 } else { -0.005 };
            e.advance(noise, d, 0.8 * d);
        }
        e.distances()
    }

    #[test]
    fn exact_by_default() {
        let mut e = Encoders::new(1);
        e.advance(&EncoderNoise::default(), 0.25, -0.125);
        e.advance(&EncoderNoise::default(), 0.5, 0.0);
        assert_eq!(e.distances(), (0.75, -0.125));
        assert_eq!(e.true_distances(), e.distances());
    }

    #[test]
    fn noise_is_seeded_and_bounded() {
        let noise = EncoderNoise {
            noise_per_sqrt_m: 0.01,
            slip_rate_per_m: 0.2,
            slip_max: 0.02,
            ..EncoderNoise::default()
        };
        let a = drive(&noise, 7);
        assert_eq!(a, drive(&noise, 7));
        let b = drive(&noise, 8);
        assert_ne!(a, b);
        // True: left 40 - 5 = 35 m over 45 m rolled; right 0.8 of that.
        for (got, truth, rolled) in [(a.0, 35.0, 45.0), (a.1, 28.0, 36.0), (b.0, 35.0, 45.0)] {
            let err = got - truth;
            assert!(err != 0.0);
            // 5σ of the noise plus the slip budget (rate·distance·max, with margin).
            let bound = 5.0 * 0.01 * f64::sqrt(rolled) + 3.0 * 0.2 * rolled * 0.02;
            assert!(err.abs() < bound, "error {err} beyond {bound}");
        }
    }

    #[test]
    fn scale_error_is_systematic() {
        let noise = EncoderNoise {
            left_scale_error: 0.02,
            right_scale_error: -0.01,
            ..EncoderNoise::default()
        };
        let (l, r) = drive(&noise, 0);
        assert!((l - 35.0 * 1.02).abs() < 1e-9 && (r - 28.0 * 0.99).abs() < 1e-9);
    }

    #[test]
    fn validate_names_the_field() {
        let bad = EncoderNoise {
            slip_max: -1.0,
            ..EncoderNoise::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("noise.encoder.slip_max"));
    }
}
