//! Dead reckoning from cumulative wheel distances, integrated exactly along circular arcs.
//!
//! Between two encoder readings the wheels are assumed to have turned at constant speeds, so the
//! robot moved on a circular arc (a line when both wheels moved equally). For a travel Δs of the
//! centre and a turn Δθ, the chord has length Δs·sinc(Δθ/2) and points along θ + Δθ/2; this form is
//! exact for arcs, lines and spins, and stays accurate for tiny Δθ (the sinc is a series there).

use crate::geom::{wrap_angle, Pose};
use serde::{Deserialize, Serialize};

/// sin(x)/x, accurate near zero.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        let x2 = x * x;
        1.0 - x2 / 6.0 + x2 * x2 / 120.0
    } else {
        crate::fmath::sin(x) / x
    }
}

/// Moves `pose` by the arc that wheel travels `dl` (left) and `dr` (right) describe.
pub fn integrate_arc(pose: Pose, dl: f64, dr: f64, wheel_base: f64) -> Pose {
    let ds = 0.5 * (dl + dr);
    let dtheta = (dr - dl) / wheel_base;
    let half = 0.5 * dtheta;
    let chord = ds * sinc(half);
    let dir = pose.theta + half;
    Pose {
        x: pose.x + chord * crate::fmath::cos(dir),
        y: pose.y + chord * crate::fmath::sin(dir),
        theta: wrap_angle(pose.theta + dtheta),
    }
}

/// Dead reckoning state: the believed pose and the last cumulative wheel distances seen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pose: Pose,
    wheel_base: f64,
    last: Option<(f64, f64)>,
}

impl Odometry {
    /// Dead reckoning that starts at `pose`; the first reading only sets the reference.
    pub fn new(pose: Pose, wheel_base: f64) -> Self {
        Odometry {
            pose,
            wheel_base,
            last: None,
        }
    }

    /// The believed pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// The wheel base the arcs are integrated with, m.
    pub fn wheel_base(&self) -> f64 {
        self.wheel_base
    }

    /// Takes new cumulative wheel distances (metres, forward positive) and returns the new pose.
    ///
    /// Non-finite readings are ignored (the pose stays where it was) and reported as `false`;
    /// so are readings whose travel or pose would not be finite (totals at the ends of the
    /// f64 range), which become the new reference.
    pub fn update(&mut self, left_total: f64, right_total: f64) -> bool {
        if !(left_total.is_finite() && right_total.is_finite()) {
            return false;
        }
        let old = self.last.replace((left_total, right_total));
        if let Some((l0, r0)) = old {
            let pose = integrate_arc(
                self.pose,
                left_total - l0,
                right_total - r0,
                self.wheel_base,
            );
            if !pose.is_finite() {
                return false;
            }
            self.pose = pose;
        }
        true
    }

    /// The cumulative wheel distances of the last reading taken (the encoder reference), or
    /// `None` before the first.
    pub fn reference(&self) -> Option<(f64, f64)> {
        self.last
    }

    /// Takes `left_total` and `right_total` as the new encoder reference without moving the
    /// pose (a board that restarted its counters); non-finite readings are ignored.
    pub fn rebase(&mut self, left_total: f64, right_total: f64) {
        if left_total.is_finite() && right_total.is_finite() {
            self.last = Some((left_total, right_total));
        }
    }

    /// Restarts dead reckoning at `pose`, keeping the encoder reference.
    pub fn reset_pose(&mut self, pose: Pose) {
        self.pose = pose;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn close(a: Pose, b: Pose, tol: f64) -> bool {
        (a.x - b.x).abs() < tol
            && (a.y - b.y).abs() < tol
            && wrap_angle(a.theta - b.theta).abs() < tol
    }

    #[test]
    fn travel_that_overflows_keeps_the_pose() {
        let mut o = Odometry::new(Pose::new(1.0, 2.0, 0.5), 0.4);
        o.update(f64::MAX, -f64::MAX);
        assert!(!o.update(-f64::MAX, f64::MAX), "the travel overflows");
        assert_eq!(o.pose(), Pose::new(1.0, 2.0, 0.5));
        // The refused reading is the new reference: the same totals again are no travel.
        assert!(o.update(-f64::MAX, f64::MAX));
        assert_eq!(o.pose(), Pose::new(1.0, 2.0, 0.5));
        let mut o = Odometry::new(Pose::new(0.0, 0.0, 0.0), 0.4);
        o.update(0.0, 0.0);
        assert!(o.update(1.0, 1.0));
        assert!(close(o.pose(), Pose::new(1.0, 0.0, 0.0), 1e-12));
    }

    #[test]
    fn rebase_keeps_the_pose() {
        let mut o = Odometry::new(Pose::new(1.0, 2.0, 0.0), 0.4);
        assert_eq!(o.reference(), None, "no reference yet");
        o.update(10.0, 10.0);
        assert_eq!(o.reference(), Some((10.0, 10.0)));
        o.rebase(f64::NAN, 0.0);
        assert_eq!(
            o.reference(),
            Some((10.0, 10.0)),
            "a non-finite one is ignored"
        );
        o.rebase(0.0, 0.0);
        assert_eq!(o.pose(), Pose::new(1.0, 2.0, 0.0));
        o.update(1.0, 1.0);
        assert!(
            close(o.pose(), Pose::new(2.0, 2.0, 0.0), 1e-12),
            "{:?}",
            o.pose()
        );
    }

    #[test]
    fn straight_line() {
        let p = integrate_arc(Pose::new(1.0, 2.0, PI / 4.0), 1.0, 1.0, 0.4);
        let s = 0.5f64.sqrt();
        assert!(
            close(p, Pose::new(1.0 + s, 2.0 + s, PI / 4.0), 1e-12),
            "{p:?}"
        );
    }

    #[test]
    fn spin_in_place() {
        let b = 0.4;
        // Each wheel travels a quarter of the circle of radius b/2.
        let d = 0.25 * PI * b / 2.0 * 2.0;
        let p = integrate_arc(Pose::new(0.0, 0.0, 0.0), -d / 2.0, d / 2.0, b);
        assert!(close(p, Pose::new(0.0, 0.0, PI / 4.0), 1e-12), "{p:?}");
    }

    #[test]
    fn quarter_circle_arc() {
        // Radius R about the centre at (0, R): a quarter turn ends at (R, R) heading +y.
        let (b, r) = (0.4, 1.0);
        let q = PI / 2.0;
        let p = integrate_arc(
            Pose::new(0.0, 0.0, 0.0),
            q * (r - b / 2.0),
            q * (r + b / 2.0),
            b,
        );
        assert!(close(p, Pose::new(r, r, PI / 2.0), 1e-12), "{p:?}");
    }

    #[test]
    fn many_small_steps_equal_one_arc() {
        let b = 0.4;
        let mut odo = Odometry::new(Pose::default(), b);
        let (vl, vr) = (0.3, 0.5);
        for k in 0..=1000 {
            let t = k as f64 * 0.01;
            assert!(odo.update(vl * t, vr * t));
        }
        let one = integrate_arc(Pose::default(), vl * 10.0, vr * 10.0, b);
        assert!(close(odo.pose(), one, 1e-9), "{:?} vs {one:?}", odo.pose());
    }

    #[test]
    fn non_finite_readings_are_ignored() {
        let mut odo = Odometry::new(Pose::default(), 0.4);
        assert!(odo.update(0.0, 0.0));
        assert!(!odo.update(f64::NAN, 1.0));
        assert!(odo.update(1.0, 1.0));
        assert!(close(odo.pose(), Pose::new(1.0, 0.0, 0.0), 1e-12));
    }
}
