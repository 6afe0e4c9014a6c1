//! Differential-drive kinematics: wheel speed and acceleration limits and exact pose integration.
//!
//! Within one step each wheel's rim speed is piecewise linear in time: it ramps towards the
//! (clamped) command at the acceleration limit and stays constant once the command is reached.
//! The step is split where a wheel reaches its command, so every piece has linear wheel speeds.
//! Pieces with constant speeds are integrated exactly with the arc formula. Pieces where a wheel
//! accelerates have an exact heading (quadratic in time) and exact wheel travel; the position is
//! the integral of `v(t)·(cos θ(t), sin θ(t))`, evaluated with 5-point Gauss–Legendre quadrature
//! on sub-pieces of at most [`MAX_QUADRATURE_PIECE_S`] seconds (error far below 1e-12 m).

use serde::{Deserialize, Serialize};

use super::PlantError;
use crate::geom::{wrap_angle, Pose};

/// Longest sub-piece integrated with one Gauss–Legendre rule while a wheel accelerates, in s.
pub const MAX_QUADRATURE_PIECE_S: f64 = 0.02;

/// Geometry and limits of the differential-drive base.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct KinematicsParams {
    /// Distance between the two wheel contact points, m (default 0.4).
    pub wheel_base: f64,
    /// Largest wheel rim speed in either direction, m/s (default 0.5); commands are clamped to it.
    pub max_wheel_speed: f64,
    /// Largest wheel rim acceleration, m/s² (default 2.0); `inf` makes speed changes instantaneous.
    pub max_wheel_accel: f64,
    /// Radius of the robot's footprint disc, centred on the wheel axle midpoint, m (default 0.2).
    pub robot_radius: f64,
}

impl Default for KinematicsParams {
    fn default() -> Self {
        KinematicsParams {
            wheel_base: 0.4,
            max_wheel_speed: 0.5,
            max_wheel_accel: 2.0,
            robot_radius: 0.2,
        }
    }
}

impl KinematicsParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PlantError> {
        positive_finite("kinematics.wheel_base", self.wheel_base)?;
        positive_finite("kinematics.max_wheel_speed", self.max_wheel_speed)?;
        if self.max_wheel_speed > super::MAX_WHEEL_SPEED {
            return Err(PlantError::param(
                "kinematics.max_wheel_speed",
                self.max_wheel_speed,
                "must be at most 10 m/s",
            ));
        }
        positive_finite("kinematics.robot_radius", self.robot_radius)?;
        for (field, v) in [
            ("kinematics.wheel_base", self.wheel_base),
            ("kinematics.robot_radius", self.robot_radius),
        ] {
            if v > super::MAX_ROBOT_SIZE {
                return Err(PlantError::param(field, v, "must be at most 10 m"));
            }
            if v < super::MIN_ROBOT_SIZE {
                return Err(PlantError::param(field, v, "must be at least 0.01 m"));
            }
        }
        if self.max_wheel_accel.is_nan() || self.max_wheel_accel <= 0.0 {
            return Err(PlantError::param(
                "kinematics.max_wheel_accel",
                self.max_wheel_accel,
                "must be positive (inf for no limit)",
            ));
        }
        Ok(())
    }
}

pub(crate) fn positive_finite(field: &'static str, value: f64) -> Result<(), PlantError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(PlantError::param(
            field,
            value,
            "must be positive and finite",
        ))
    }
}

/// Rim speeds of the two wheels, m/s, forward positive.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WheelSpeeds {
    /// Left wheel, m/s.
    pub left: f64,
    /// Right wheel, m/s.
    pub right: f64,
}

impl WheelSpeeds {
    /// Speeds from their parts.
    pub const fn new(left: f64, right: f64) -> Self {
        WheelSpeeds { left, right }
    }
}

/// The outcome of integrating the base over an interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Motion {
    /// Pose at the end of the interval (θ wrapped to (−π, π]).
    pub pose: Pose,
    /// Wheel speeds at the end of the interval.
    pub speeds: WheelSpeeds,
    /// Distance rolled by the left wheel, m, forward positive.
    pub left_travel: f64,
    /// Distance rolled by the right wheel, m, forward positive.
    pub right_travel: f64,
}

/// `sin(x)/x`, with its series near zero.
fn sinc(x: f64) -> f64 {
    if x.abs() < 1e-4 {
        let x2 = x * x;
        1.0 - x2 / 6.0 + x2 * x2 / 120.0
    } else {
        crate::fmath::sin(x) / x
    }
}

/// The pose after `dt` seconds at constant wheel speeds: the exact arc (a straight line when the
/// wheel speeds are equal). θ is not wrapped.
pub fn arc(pose: Pose, left: f64, right: f64, wheel_base: f64, dt: f64) -> Pose {
    let v = 0.5 * (left + right);
    let dtheta = (right - left) / wheel_base * dt;
    // Chord length and direction of the arc: exact for any turn, well conditioned as ω → 0.
    let chord = v * dt * sinc(0.5 * dtheta);
    let mid = pose.theta + 0.5 * dtheta;
    let (s, c) = crate::fmath::sin_cos(mid);
    Pose::new(pose.x + chord * c, pose.y + chord * s, pose.theta + dtheta)
}

/// Gauss–Legendre nodes and weights on [-1, 1], 5 points.
const GL_NODES: [f64; 5] = [
    0.0,
    -0.538_469_310_105_683,
    0.538_469_310_105_683,
    -0.906_179_845_938_664,
    0.906_179_845_938_664,
];
const GL_WEIGHTS: [f64; 5] = [
    0.568_888_888_888_889,
    0.478_628_670_499_366,
    0.478_628_670_499_366,
    0.236_926_885_056_189,
    0.236_926_885_056_189,
];

/// Integrates a piece of length `h` with linear wheel speeds `v0 + a·t`. θ is not wrapped.
fn linear_piece(
    mut pose: Pose,
    (vl, al): (f64, f64),
    (vr, ar): (f64, f64),
    wheel_base: f64,
    h: f64,
) -> Pose {
    if al == 0.0 && ar == 0.0 {
        return arc(pose, vl, vr, wheel_base, h);
    }
    let n = (h / MAX_QUADRATURE_PIECE_S).ceil().max(1.0) as usize;
    let hp = h / n as f64;
    for k in 0..n {
        let t0 = k as f64 * hp;
        let v0 = 0.5 * ((vl + al * t0) + (vr + ar * t0));
        let w0 = ((vr + ar * t0) - (vl + al * t0)) / wheel_base;
        let av = 0.5 * (al + ar);
        let alpha = (ar - al) / wheel_base;
        let (mut dx, mut dy) = (0.0, 0.0);
        for (node, weight) in GL_NODES.iter().zip(GL_WEIGHTS) {
            let t = 0.5 * hp * (node + 1.0);
            let v = v0 + av * t;
            let th = pose.theta + w0 * t + 0.5 * alpha * t * t;
            let (s, c) = crate::fmath::sin_cos(th);
            dx += weight * v * c;
            dy += weight * v * s;
        }
        pose = Pose::new(
            pose.x + 0.5 * hp * dx,
            pose.y + 0.5 * hp * dy,
            pose.theta + w0 * hp + 0.5 * alpha * hp * hp,
        );
    }
    pose
}

/// One wheel over the step: its start speed, its signed acceleration while ramping, and the time
/// at which it reaches its target.
#[derive(Clone, Copy)]
struct Ramp {
    v0: f64,
    accel: f64,
    t_reach: f64,
    target: f64,
}

impl Ramp {
    fn new(v0: f64, target: f64, max_accel: f64) -> Self {
        let diff = target - v0;
        if diff == 0.0 || max_accel.is_infinite() {
            return Ramp {
                v0: target,
                accel: 0.0,
                t_reach: 0.0,
                target,
            };
        }
        Ramp {
            v0,
            accel: max_accel.copysign(diff),
            t_reach: diff.abs() / max_accel,
            target,
        }
    }

    /// Speed at time `t`.
    fn speed(&self, t: f64) -> f64 {
        if t >= self.t_reach {
            self.target
        } else {
            self.v0 + self.accel * t
        }
    }

    /// Acceleration on a piece that starts at `t` (pieces never straddle `t_reach`).
    fn accel_from(&self, t: f64) -> f64 {
        if t < self.t_reach {
            self.accel
        } else {
            0.0
        }
    }

    /// Distance rolled in [0, t].
    fn travel(&self, t: f64) -> f64 {
        let tr = t.min(self.t_reach);
        self.v0 * tr + 0.5 * self.accel * tr * tr + self.target * (t - tr)
    }
}

/// Integrates the base for `dt` seconds from `pose` with wheel speeds `speeds`, the wheels
/// ramping towards `cmd` (clamped to ±`max_wheel_speed`) at `max_wheel_accel`.
///
/// The caller passes finite values and `dt ≥ 0` ([`super::Plant::step`] checks them).
pub fn integrate(
    params: &KinematicsParams,
    pose: Pose,
    speeds: WheelSpeeds,
    cmd: WheelSpeeds,
    dt: f64,
) -> Motion {
    let vmax = params.max_wheel_speed;
    let left = Ramp::new(
        speeds.left,
        cmd.left.clamp(-vmax, vmax),
        params.max_wheel_accel,
    );
    let right = Ramp::new(
        speeds.right,
        cmd.right.clamp(-vmax, vmax),
        params.max_wheel_accel,
    );
    let mut cuts = [left.t_reach.min(dt), right.t_reach.min(dt), dt];
    if cuts[0] > cuts[1] {
        cuts.swap(0, 1);
    }
    let mut p = pose;
    let mut t = 0.0;
    for &cut in &cuts {
        let h = cut - t;
        if h > 0.0 {
            p = linear_piece(
                p,
                (left.speed(t), left.accel_from(t)),
                (right.speed(t), right.accel_from(t)),
                params.wheel_base,
                h,
            );
            t = cut;
        }
    }
    p.theta = wrap_angle(p.theta);
    Motion {
        pose: p,
        speeds: WheelSpeeds::new(left.speed(dt), right.speed(dt)),
        left_travel: left.travel(dt),
        right_travel: right.travel(dt),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    fn instant() -> KinematicsParams {
        KinematicsParams {
            max_wheel_accel: f64::INFINITY,
            ..KinematicsParams::default()
        }
    }

    fn close(a: Pose, b: Pose, tol: f64) -> bool {
        (a.x - b.x).abs() < tol
            && (a.y - b.y).abs() < tol
            && wrap_angle(a.theta - b.theta).abs() < tol
    }

    #[test]
    fn sizes_beyond_any_agv_are_refused_by_name() {
        assert!(KinematicsParams::default().validate().is_ok());
        for (wheel_base, robot_radius, field) in [
            (1e300, 0.2, "kinematics.wheel_base"),
            (0.4, 10.5, "kinematics.robot_radius"),
        ] {
            let p = KinematicsParams {
                wheel_base,
                robot_radius,
                ..KinematicsParams::default()
            };
            let e = p.validate().unwrap_err().to_string();
            assert!(e.contains(field) && e.contains("at most 10 m"), "{e}");
        }
    }

    #[test]
    fn straight_line() {
        let p = instant();
        let m = integrate(
            &p,
            Pose::new(1.0, 2.0, PI / 4.0),
            WheelSpeeds::default(),
            WheelSpeeds::new(0.3, 0.3),
            2.0,
        );
        let d = 0.6 / 2f64.sqrt();
        assert!(close(m.pose, Pose::new(1.0 + d, 2.0 + d, PI / 4.0), 1e-12));
        assert_eq!((m.left_travel, m.right_travel), (0.6, 0.6));
    }

    #[test]
    fn turn_in_place() {
        let p = instant();
        // ω = 2·0.2/0.4 = 1 rad/s; half a turn in π s.
        let m = integrate(
            &p,
            Pose::new(0.5, -0.5, 0.0),
            WheelSpeeds::default(),
            WheelSpeeds::new(-0.2, 0.2),
            PI,
        );
        assert!(
            close(m.pose, Pose::new(0.5, -0.5, PI), 1e-12),
            "{:?}",
            m.pose
        );
    }

    #[test]
    fn arcs_match_closed_form() {
        let p = instant();
        for &(l, r) in &[
            (0.1, 0.4),
            (0.4, 0.1),
            (-0.3, 0.5),
            (0.25, 0.2500001),
            (-0.2, -0.5),
        ] {
            let (v, w) = (0.5 * (l + r), (r - l) / p.wheel_base);
            let start = Pose::new(0.3, 0.7, 1.1);
            for &t in &[0.02, 0.7, 5.0] {
                // Steps of 0.02 s must compose to the same arc as one long step.
                let mut pose = start;
                let mut speeds = WheelSpeeds::default();
                let n = (t / 0.02f64).round() as usize;
                for _ in 0..n {
                    let m = integrate(&p, pose, speeds, WheelSpeeds::new(l, r), t / n as f64);
                    pose = m.pose;
                    speeds = m.speeds;
                }
                let th = start.theta + w * t;
                let expected = Pose::new(
                    start.x + v / w * (crate::fmath::sin(th) - crate::fmath::sin(start.theta)),
                    start.y - v / w * (crate::fmath::cos(th) - crate::fmath::cos(start.theta)),
                    th,
                );
                assert!(
                    close(pose, expected, 1e-9),
                    "{l} {r} {t}: {pose:?} vs {expected:?}"
                );
            }
        }
    }

    #[test]
    fn commands_are_clamped() {
        let m = integrate(
            &instant(),
            Pose::default(),
            WheelSpeeds::default(),
            WheelSpeeds::new(3.0, -3.0),
            1.0,
        );
        assert_eq!(m.speeds, WheelSpeeds::new(0.5, -0.5));
    }

    /// Fine Euler-midpoint reference for a ramp, independent of the piecewise logic.
    fn reference(p: &KinematicsParams, cmd: WheelSpeeds, dt: f64) -> (Pose, f64, f64) {
        let n = 200_000;
        let h = dt / n as f64;
        let (mut pose, mut vl, mut vr, mut dl, mut dr) =
            (Pose::new(0.0, 0.0, 0.3), 0.0, 0.0, 0.0, 0.0);
        let a = p.max_wheel_accel;
        for _ in 0..n {
            let nl = vl + (cmd.left - vl).clamp(-a * h, a * h);
            let nr = vr + (cmd.right - vr).clamp(-a * h, a * h);
            let (ml, mr) = (0.5 * (vl + nl), 0.5 * (vr + nr));
            pose = arc(pose, ml, mr, p.wheel_base, h);
            dl += ml * h;
            dr += mr * h;
            vl = nl;
            vr = nr;
        }
        (pose, dl, dr)
    }

    #[test]
    fn acceleration_limit_ramps_and_integrates_accurately() {
        let p = KinematicsParams::default();
        for &(cmd, dt) in &[
            (WheelSpeeds::new(0.5, -0.3), 0.4),
            (WheelSpeeds::new(0.1, 0.5), 0.02),
            (WheelSpeeds::new(-0.5, 0.5), 1.3),
        ] {
            let m = integrate(
                &p,
                Pose::new(0.0, 0.0, 0.3),
                WheelSpeeds::default(),
                cmd,
                dt,
            );
            let (rp, dl, dr) = reference(&p, cmd, dt);
            assert!(
                close(m.pose, rp, 1e-9),
                "{cmd:?} {dt}: {:?} vs {rp:?}",
                m.pose
            );
            assert!((m.left_travel - dl).abs() < 1e-9 && (m.right_travel - dr).abs() < 1e-9);
            let expect = |c: f64| c.signum() * (c.abs().min(p.max_wheel_accel * dt));
            assert!((m.speeds.left - expect(cmd.left)).abs() < 1e-12);
            assert!((m.speeds.right - expect(cmd.right)).abs() < 1e-12);
        }
    }

    #[test]
    fn validate_names_the_field() {
        let bad = KinematicsParams {
            wheel_base: -1.0,
            ..KinematicsParams::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("kinematics.wheel_base"));
        let bad = KinematicsParams {
            max_wheel_accel: f64::NAN,
            ..KinematicsParams::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("max_wheel_accel"));
        assert!(instant().validate().is_ok());
    }

    #[test]
    fn sizes_outside_an_agv_s_are_refused_with_their_bound() {
        // Below 1 cm the plant's collision checks (a quarter radius apart) made every step too
        // long: a robot of radius 1e-9 m never moved. The bounds in the texts are the constants.
        assert_eq!(super::super::MIN_ROBOT_SIZE, 0.01);
        assert_eq!(super::super::MAX_ROBOT_SIZE, 10.0);
        for (radius, wheel_base, says) in [
            (
                1e-9,
                0.4,
                "kinematics.robot_radius = 1e-9: must be at least 0.01 m",
            ),
            (
                0.2,
                0.005,
                "kinematics.wheel_base = 0.005: must be at least 0.01 m",
            ),
            (
                11.0,
                0.4,
                "kinematics.robot_radius = 11: must be at most 10 m",
            ),
        ] {
            let bad = KinematicsParams {
                robot_radius: radius,
                wheel_base,
                ..KinematicsParams::default()
            };
            let e = bad.validate().unwrap_err().to_string();
            assert!(e.contains(says), "{e}");
        }
        let smallest = KinematicsParams {
            robot_radius: 0.01,
            wheel_base: 0.01,
            ..KinematicsParams::default()
        };
        assert!(smallest.validate().is_ok());
    }
}
