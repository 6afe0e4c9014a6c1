//! Poses, angles and small geometric helpers in the world frame (x east, y north, θ CCW from +x).

use serde::{Deserialize, Serialize};

/// A planar pose in the world frame: metres and radians.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// East coordinate in metres.
    pub x: f64,
    /// North coordinate in metres.
    pub y: f64,
    /// Heading, counter-clockwise from +x, in radians.
    pub theta: f64,
}

impl Pose {
    /// A pose from its parts.
    pub const fn new(x: f64, y: f64, theta: f64) -> Self {
        Pose { x, y, theta }
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.x.is_finite() && self.y.is_finite() && self.theta.is_finite()
    }

    /// A point given in this pose's frame (x forward, y left), expressed in the world frame.
    pub fn transform_point(&self, px: f64, py: f64) -> (f64, f64) {
        self.frame().point(px, py)
    }

    /// This pose's frame with its rotation computed once, for many points.
    pub fn frame(&self) -> PoseFrame {
        let (sin, cos) = crate::fmath::sin_cos(self.theta);
        PoseFrame {
            x: self.x,
            y: self.y,
            sin,
            cos,
        }
    }

    /// Euclidean distance between the positions of two poses.
    pub fn distance_to(&self, x: f64, y: f64) -> f64 {
        crate::fmath::hypot(x - self.x, y - self.y)
    }
}

/// A pose's position and the sine and cosine of its heading: [`Pose::transform_point`] without
/// the trigonometry on every point (the same values, bit for bit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseFrame {
    x: f64,
    y: f64,
    sin: f64,
    cos: f64,
}

impl PoseFrame {
    /// A point given in the pose's frame (x forward, y left), expressed in the world frame.
    #[inline]
    pub fn point(&self, px: f64, py: f64) -> (f64, f64) {
        let (s, c) = (self.sin, self.cos);
        (self.x + c * px - s * py, self.y + s * px + c * py)
    }

    /// A direction given in the pose's frame as its cosine and sine, expressed in the world
    /// frame as the sine and cosine of its world angle (by rotation, without trigonometry).
    #[inline]
    pub fn rotate(&self, cos: f64, sin: f64) -> (f64, f64) {
        let (s, c) = (self.sin, self.cos);
        (s * cos + c * sin, c * cos - s * sin)
    }
}

/// Wraps an angle to (−π, π].
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    if a > -PI && a <= PI {
        return a;
    }
    let mut r = a.rem_euclid(TAU);
    if r > PI {
        r -= TAU;
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn rotate_turns_a_robot_frame_direction_into_the_world_angle() {
        for i in -40..=40 {
            let theta = i as f64 * 0.173;
            let frame = Pose::new(1.0, -2.0, theta).frame();
            for k in 0..16 {
                let m = -PI + k as f64 * PI / 8.0;
                let (sin, cos) = frame.rotate(crate::fmath::cos(m), crate::fmath::sin(m));
                let (want_sin, want_cos) = crate::fmath::sin_cos(theta + m);
                assert!((sin - want_sin).abs() < 1e-15 && (cos - want_cos).abs() < 1e-15);
                assert!((sin * sin + cos * cos - 1.0).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn wrap_angle_keeps_range() {
        for k in -20..=20 {
            let a = k as f64 * 0.7;
            let w = wrap_angle(a);
            assert!(w > -PI && w <= PI, "{a} -> {w}");
            assert!(((a - w) / (2.0 * PI)).round() * 2.0 * PI - (a - w) < 1e-9);
        }
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
    }

    #[test]
    fn transform_point_rotates_ccw() {
        let p = Pose::new(1.0, 2.0, PI / 2.0);
        let (x, y) = p.transform_point(1.0, 0.0);
        assert!((x - 1.0).abs() < 1e-12 && (y - 3.0).abs() < 1e-12);
    }
}
