//! The direction of minimum potential on a 180° arc ahead of the robot.
//!
//! V = VA + VB is sampled at `n_samples` points evenly spread over the half circle of radius
//! `lookahead` in front of the robot (angles −90° … +90° from its axis), by bilinear interpolation
//! between the four cell centres around each point. Beside impassable cells the interpolation runs
//! over the passable corners only (so a passage one cell wide is seen from the arc); a point with
//! no passable corner, or outside the window, is not a candidate. φ is the angle of the smallest
//! sample.
//!
//! **Ties.** On an 8-connected grid many paths have the same cost, so the minimum is often a band
//! of equal values. Samples within `tie_tolerance` (relative) of the minimum all count as minimal,
//! and among them the one whose angle is nearest to the bearing of the local goal wins (the lower
//! angle on an exact tie): the robot heads along the straightest of the optimal paths.
//! When no arc sample is a candidate, φ points to the neighbour of the robot's cell with the least
//! potential, clamped to ±90°.

use crate::geom::{wrap_angle, Pose, PoseFrame};
use crate::grid::CellRect;
use crate::text::Num;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI};

/// Parameters of the arc scan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HeadingParams {
    /// Radius of the arc ahead of the robot, in metres (default 0.4 m, two cells).
    pub lookahead: f64,
    /// Number of samples on the arc, both ends included (default 37: every 5°).
    pub n_samples: usize,
    /// Relative tolerance within which samples tie with the minimum (default 1e-9).
    pub tie_tolerance: f64,
}

impl Default for HeadingParams {
    fn default() -> Self {
        HeadingParams {
            lookahead: 0.4,
            n_samples: 37,
            tie_tolerance: 1e-9,
        }
    }
}

impl HeadingParams {
    /// Checks the values; the error names the bad field.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.lookahead.is_finite() && self.lookahead > 0.0) {
            return Err(format!(
                "heading.lookahead must be positive (got {})",
                Num(self.lookahead)
            ));
        }
        if !(3..=3601).contains(&self.n_samples) {
            return Err(format!(
                "heading.n_samples must be in 3..=3601 (got {})",
                self.n_samples
            ));
        }
        if !(self.tie_tolerance.is_finite() && self.tie_tolerance >= 0.0) {
            return Err(format!(
                "heading.tie_tolerance must be non-negative (got {})",
                Num(self.tie_tolerance)
            ));
        }
        Ok(())
    }
}

/// Bilinear interpolation of a potential laid over `rect` at world point (x, y), over the
/// corners with a finite potential; `None` outside the rectangle or when no corner is finite.
pub fn bilinear(v: &[f64], rect: &CellRect, s: f64, x: f64, y: f64) -> Option<f64> {
    let u = x / s - 0.5 - rect.ix0 as f64;
    let w = y / s - 0.5 - rect.iy0 as f64;
    // The four corners must lie in the rectangle: u and w within [0, width − 1] and
    // [0, height − 1] (a corner beyond the last column or row is only needed when u or w
    // lies past it).
    if !(u >= 0.0 && w >= 0.0 && u <= rect.width as f64 - 1.0 && w <= rect.height as f64 - 1.0) {
        return None;
    }
    // PERF: 0 ≤ u, w < 2⁶³ here, so the conversion to i64 is the floor, without the libm call
    // `f64::floor` makes on x86-64 without SSE4.1 nor the unsigned conversion's fix-ups.
    let (i, j) = (u as i64 as usize, w as i64 as usize);
    let (fx, fy) = (u - i as f64, w - j as f64);
    let (i1, j1) = (
        if fx > 0.0 { i + 1 } else { i },
        if fy > 0.0 { j + 1 } else { j },
    );
    let at = |c: usize, r: usize| v[r * rect.width + c];
    blend([at(i, j), at(i1, j), at(i, j1), at(i1, j1)], fx, fy)
}

/// The interpolation of the corner potentials [v00, v10, v01, v11] at fractions (fx, fy) of
/// the cell, over the finite corners only; `None` when no corner with a weight is finite.
fn blend([v00, v10, v01, v11]: [f64; 4], fx: f64, fy: f64) -> Option<f64> {
    if v00.is_finite() && v10.is_finite() && v01.is_finite() && v11.is_finite() {
        return Some(
            (v00 * (1.0 - fx) + v10 * fx) * (1.0 - fy) + (v01 * (1.0 - fx) + v11 * fx) * fy,
        );
    }
    // Beside an impassable cell: interpolate over the passable corners only, so that a
    // passage one cell wide is still seen from the arc.
    let corners = [
        (v00, (1.0 - fx) * (1.0 - fy)),
        (v10, fx * (1.0 - fy)),
        (v01, (1.0 - fx) * fy),
        (v11, fx * fy),
    ];
    let (mut sum, mut weight) = (0.0, 0.0);
    for (val, w) in corners {
        if val.is_finite() && w > 0.0 {
            sum += val * w;
            weight += w;
        }
    }
    (weight > 0.0).then(|| sum / weight)
}

/// φ, the angle from the robot's axis to the direction of minimum potential (rule in the module
/// docs), or `None` when neither the arc nor the robot cell's neighbours have a finite potential.
///
/// `goal_bearing` is the bearing of the local goal relative to the robot's axis. This is
/// [`ArcSamples::min_potential_direction`] with the samples laid out for this one call.
pub fn min_potential_direction(
    pose: &Pose,
    v: &[f64],
    rect: &CellRect,
    s: f64,
    goal_bearing: f64,
    p: &HeadingParams,
) -> Option<f64> {
    ArcSamples::new(p).min_potential_direction(pose, &pose.frame(), v, rect, s, goal_bearing)
}

/// The arc's samples in the robot's frame: each one's angle from the robot's axis and its point
/// at the lookahead distance, laid out once for a configuration.
///
/// PERF: a sample's world point is its robot-frame point rotated by the pose, so a step takes no
/// sine or cosine per sample (37 samples by default).
#[derive(Debug, Clone, PartialEq)]
pub struct ArcSamples {
    /// (angle, lookahead · cos angle, lookahead · sin angle) per sample, from −90° to +90°.
    samples: Vec<(f64, f64, f64)>,
    tie_tolerance: f64,
}

impl ArcSamples {
    /// The samples of `p` (`n_samples` from −90° to +90°, at `lookahead`).
    pub fn new(p: &HeadingParams) -> Self {
        let n = p.n_samples.max(2);
        let samples = (0..n)
            .map(|k| {
                let a = -FRAC_PI_2 + PI * k as f64 / (n - 1) as f64;
                let (sin, cos) = crate::fmath::sin_cos(a);
                (a, p.lookahead * cos, p.lookahead * sin)
            })
            .collect();
        ArcSamples {
            samples,
            tie_tolerance: p.tie_tolerance,
        }
    }

    /// φ as [`min_potential_direction`] defines it, for the robot at `pose`, whose frame is
    /// `frame` (`pose.frame()`).
    pub fn min_potential_direction(
        &self,
        pose: &Pose,
        frame: &PoseFrame,
        v: &[f64],
        rect: &CellRect,
        s: f64,
        goal_bearing: f64,
    ) -> Option<f64> {
        let preferred = wrap_angle(goal_bearing).clamp(-FRAC_PI_2, FRAC_PI_2);
        let mut best: Option<(f64, f64)> = None; // (value, angle)
        for &(a, px, py) in &self.samples {
            let (x, y) = frame.point(px, py);
            let Some(val) = bilinear(v, rect, s, x, y) else {
                continue;
            };
            best = Some(match best {
                None => (val, a),
                Some((bv, ba)) => {
                    let tol = self.tie_tolerance * bv.abs().max(val.abs()).max(1.0);
                    if val < bv - tol {
                        (val, a)
                    } else if val <= bv + tol {
                        // A tie: the angle nearer the goal bearing wins, keeping the lower value.
                        let keep = (ba - preferred).abs() <= (a - preferred).abs();
                        if keep {
                            (bv.min(val), ba)
                        } else {
                            (bv.min(val), a)
                        }
                    } else {
                        (bv, ba)
                    }
                }
            });
        }
        if let Some((_, a)) = best {
            return Some(a);
        }
        // No arc sample: descend from the robot's cell.
        let (ix, iy) = ((pose.x / s).floor() as i64, (pose.y / s).floor() as i64);
        let mut best_n: Option<(f64, f64)> = None;
        for (dx, dy) in [
            (1, 0),
            (1, 1),
            (0, 1),
            (-1, 1),
            (-1, 0),
            (-1, -1),
            (0, -1),
            (1, -1),
        ] {
            if let Some(idx) = rect.idx(ix + dx, iy + dy) {
                let val = v[idx];
                if val.is_finite() && best_n.is_none_or(|(bv, _)| val < bv) {
                    let a = wrap_angle(crate::fmath::atan2(dy as f64, dx as f64) - pose.theta);
                    best_n = Some((val, a.clamp(-FRAC_PI_2, FRAC_PI_2)));
                }
            }
        }
        best_n.map(|(_, a)| a)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: f64 = 0.2;

    fn rect() -> CellRect {
        CellRect {
            ix0: 0,
            iy0: 0,
            width: 13,
            height: 13,
        }
    }

    /// A potential that is the distance from the centre of cell (gx, gy).
    fn cone(gx: f64, gy: f64) -> Vec<f64> {
        let r = rect();
        (0..r.n_cells())
            .map(|i| {
                let (ix, iy) = r.cell(i);
                ((ix as f64 - gx).powi(2) + (iy as f64 - gy).powi(2)).sqrt()
            })
            .collect()
    }

    /// The interpolation as it was before its corners were bounded up front: the reference of
    /// `bilinear`'s bounds and cell indices (the weighting of the corners, `blend`, is shared).
    fn bilinear_before(v: &[f64], rect: &CellRect, s: f64, x: f64, y: f64) -> Option<f64> {
        let u = x / s - 0.5 - rect.ix0 as f64;
        let w = y / s - 0.5 - rect.iy0 as f64;
        if !(u >= 0.0 && w >= 0.0) {
            return None;
        }
        let (i, j) = (u as usize, w as usize);
        let (fx, fy) = (u - i as f64, w - j as f64);
        let (i1, j1) = (
            if fx > 0.0 { i + 1 } else { i },
            if fy > 0.0 { j + 1 } else { j },
        );
        if i1 >= rect.width || j1 >= rect.height {
            return None;
        }
        let at = |c: usize, r: usize| v[r * rect.width + c];
        blend([at(i, j), at(i1, j), at(i, j1), at(i1, j1)], fx, fy)
    }

    #[test]
    fn bilinear_gives_what_it_gave_before_bit_for_bit() {
        let mut rng = crate::rng::Rng::new(31);
        for case in 0..400 {
            let r = CellRect {
                ix0: rng.range(-30.0, 30.0) as i64,
                iy0: rng.range(-30.0, 30.0) as i64,
                width: 1 + (case % 14),
                height: 1 + (case % 9),
            };
            let v: Vec<f64> = (0..r.n_cells())
                .map(|_| {
                    if rng.below(6) == 0 {
                        f64::INFINITY
                    } else {
                        rng.range(0.0, 50.0)
                    }
                })
                .collect();
            for _ in 0..50 {
                // Points inside, on and around the rectangle, on cell centres too.
                let (mut x, mut y) = (
                    (r.ix0 as f64 + rng.range(-2.0, r.width as f64 + 2.0)) * S,
                    (r.iy0 as f64 + rng.range(-2.0, r.height as f64 + 2.0)) * S,
                );
                if rng.below(4) == 0 {
                    x = ((x / S).floor() + 0.5) * S;
                }
                if rng.below(4) == 0 {
                    y = ((y / S).floor() + 0.5) * S;
                }
                let bits = |o: Option<f64>| o.map(f64::to_bits);
                assert_eq!(
                    bits(bilinear(&v, &r, S, x, y)),
                    bits(bilinear_before(&v, &r, S, x, y)),
                    "{r:?} at ({x}, {y})"
                );
            }
        }
    }

    #[test]
    fn bilinear_is_exact_at_centres_and_linear_between() {
        let r = rect();
        let v: Vec<f64> = (0..r.n_cells())
            .map(|i| (i % 13) as f64 * 2.0 + (i / 13) as f64)
            .collect();
        assert_eq!(bilinear(&v, &r, S, 0.5 * S, 0.5 * S), Some(0.0));
        let got = bilinear(&v, &r, S, 3.25 * S, 4.75 * S).unwrap();
        assert!((got - (2.75 * 2.0 + 4.25)).abs() < 1e-12);
        assert_eq!(bilinear(&v, &r, S, -0.1, 0.5), None);
        // An impassable corner drops out: the others are weighted as before, renormalised.
        let mut w = v.clone();
        w[4 * 13 + 3] = f64::INFINITY;
        let got = bilinear(&w, &r, S, 3.25 * S, 4.75 * S).unwrap();
        // Corners (column, row): (2, 4) = 8, (2, 5) = 9 and (3, 5) = 11 stay; (3, 4) is blocked.
        let (a, b, c) = ((8.0, 0.25 * 0.75), (9.0, 0.25 * 0.25), (11.0, 0.75 * 0.25));
        let want = (a.0 * a.1 + b.0 * b.1 + c.0 * c.1) / (a.1 + b.1 + c.1);
        assert!((got - want).abs() < 1e-12, "{got} vs {want}");
        for k in [4 * 13 + 2, 5 * 13 + 2, 5 * 13 + 3] {
            w[k] = f64::INFINITY;
        }
        assert_eq!(bilinear(&w, &r, S, 3.25 * S, 4.75 * S), None);
    }

    #[test]
    fn arc_samples_lie_on_the_arc_at_their_angles() {
        let p = HeadingParams::default();
        let arc = ArcSamples::new(&p);
        assert_eq!(arc.samples.len(), p.n_samples);
        assert_eq!(arc.samples[0].0, -FRAC_PI_2);
        assert_eq!(arc.samples[p.n_samples - 1].0, FRAC_PI_2);
        let pose = Pose::new(1.3, 0.7, 2.1);
        let frame = pose.frame();
        for &(a, px, py) in &arc.samples {
            let (x, y) = frame.point(px, py);
            let dir = pose.theta + a;
            let (wx, wy) = (
                pose.x + p.lookahead * crate::fmath::cos(dir),
                pose.y + p.lookahead * crate::fmath::sin(dir),
            );
            assert!((x - wx).abs() < 1e-15 && (y - wy).abs() < 1e-15, "{a}");
        }
    }

    #[test]
    fn phi_points_at_the_minimum() {
        let p = HeadingParams::default();
        // Robot at the centre of cell (6, 6) facing +x; minimum of V toward cell (6, 12) (left).
        let pose = Pose::new(6.5 * S, 6.5 * S, 0.0);
        let phi = min_potential_direction(&pose, &cone(6.0, 12.0), &rect(), S, 0.0, &p).unwrap();
        assert!((phi - FRAC_PI_2).abs() < 1e-9, "{phi}");
        let phi = min_potential_direction(&pose, &cone(12.0, 0.0), &rect(), S, 0.0, &p).unwrap();
        assert!((phi + std::f64::consts::FRAC_PI_4).abs() < 0.09, "{phi}");
    }

    #[test]
    fn ties_go_toward_the_goal_bearing() {
        let p = HeadingParams::default();
        let pose = Pose::new(6.5 * S, 6.5 * S, 0.0);
        let flat = vec![1.0; rect().n_cells()];
        for g in [-1.0, -0.3, 0.0, 0.5, 1.2] {
            let phi = min_potential_direction(&pose, &flat, &rect(), S, g, &p).unwrap();
            assert!(
                (phi - g).abs() <= PI / 36.0 / 2.0 + 1e-12,
                "goal {g} phi {phi}"
            );
        }
    }

    #[test]
    fn no_arc_sample_descends_from_the_robot_cell() {
        let p = HeadingParams {
            lookahead: 5.0,
            ..HeadingParams::default()
        };
        let pose = Pose::new(6.5 * S, 6.5 * S, 0.0);
        let v = cone(12.0, 7.0);
        let phi = min_potential_direction(&pose, &v, &rect(), S, 0.0, &p).unwrap();
        assert!((phi - std::f64::consts::FRAC_PI_4).abs() < 1e-12, "{phi}");
        let none = vec![f64::INFINITY; rect().n_cells()];
        assert_eq!(
            min_potential_direction(&pose, &none, &rect(), S, 0.0, &p),
            None
        );
    }
}
