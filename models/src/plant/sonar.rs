//! The sonar ring: mounting layout, exact cone ranging against a grid map, and seeded faults.
//!
//! A sonar hears the nearest obstacle anywhere inside its beam, not only on its axis. The beam is
//! modelled as a 2-D cone (a wedge of half-angle fov/2 with its apex at the transducer) and the
//! reading is the exact distance from the apex to the nearest point of a blocked cell (or of the
//! outside of the map, which counts as blocked) inside the wedge. For one cell square the nearest
//! point of square ∩ wedge is either the square's nearest point, when that lies in the wedge, or
//! where one of the two edge rays enters the square (the problem is convex, so the optimum lies
//! on an active constraint); both are closed-form.
//!
//! Readings: a distance in [min_range, max_range); exactly `max_range` means no echo (INTERFACES:
//! "≥ its max range = no echo"); an obstacle closer than `min_range` reads `min_range`; a dropout
//! reads NaN (an invalid reading).

use serde::{Deserialize, Serialize};

use super::encoders::non_negative;
use super::PlantError;
use crate::geom::{wrap_angle, Pose};
use crate::grid::KnownMap;
use crate::rng::Rng;

/// Where one sonar sits on the robot, in the robot frame (x forward, y left).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarMount {
    /// Beam axis, counter-clockwise from the robot's x axis, rad (default 0).
    pub angle: f64,
    /// Transducer position along the robot's x axis, m (default 0.2).
    pub x: f64,
    /// Transducer position along the robot's y axis, m (default 0).
    pub y: f64,
}

impl Default for SonarMount {
    fn default() -> Self {
        SonarMount {
            angle: 0.0,
            x: 0.2,
            y: 0.0,
        }
    }
}

/// The sonar ring: mounts and the beam shared by all sonars.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarLayout {
    /// One entry per sonar, in reading order (default: 16 evenly spaced on a 0.2 m rim, sonar k
    /// at angle 2πk/16).
    pub mounts: Vec<SonarMount>,
    /// Full beam width, rad (default 0.26, about 15°); must be in (0, π).
    pub fov: f64,
    /// Shortest measurable range, m (default 0.05); closer obstacles read this value.
    pub min_range: f64,
    /// Longest measurable range, m (default 3.0); a reading of this value means no echo.
    pub max_range: f64,
}

impl Default for SonarLayout {
    fn default() -> Self {
        SonarLayout {
            mounts: SonarLayout::ring(16, 0.2),
            fov: 0.26,
            min_range: 0.05,
            max_range: 3.0,
        }
    }
}

impl SonarLayout {
    /// `n` sonars evenly spaced on a rim of radius `radius`, sonar k at angle 2πk/n, pointing out.
    pub fn ring(n: usize, radius: f64) -> Vec<SonarMount> {
        (0..n)
            .map(|k| {
                let angle = wrap_angle(std::f64::consts::TAU * k as f64 / n as f64);
                SonarMount {
                    angle,
                    x: radius * crate::fmath::cos(angle),
                    y: radius * crate::fmath::sin(angle),
                }
            })
            .collect()
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PlantError> {
        if !(self.fov > 0.0 && self.fov < std::f64::consts::PI) {
            return Err(PlantError::param(
                "sonar.fov",
                self.fov,
                "must be in (0, π)",
            ));
        }
        non_negative("sonar.min_range", self.min_range)?;
        if !(self.max_range.is_finite() && self.max_range > self.min_range) {
            return Err(PlantError::param(
                "sonar.max_range",
                self.max_range,
                "must be finite and above min_range",
            ));
        }
        if self.max_range > super::MAX_SONAR_RANGE {
            return Err(PlantError::param(
                "sonar.max_range",
                self.max_range,
                "must be at most 50 m",
            ));
        }
        for m in &self.mounts {
            for (field, v) in [
                ("sonar.mounts.angle", m.angle),
                ("sonar.mounts.x", m.x),
                ("sonar.mounts.y", m.y),
            ] {
                if !v.is_finite() {
                    return Err(PlantError::param(field, v, "must be finite"));
                }
            }
        }
        Ok(())
    }

    /// Noise-free readings of every sonar from `pose` into `out` (one per mount).
    pub fn measure(&self, map: &KnownMap, pose: Pose, out: &mut [f64]) {
        let half = 0.5 * self.fov;
        for (m, r) in self.mounts.iter().zip(out.iter_mut()) {
            let apex = pose.transform_point(m.x, m.y);
            let d = cone_range(map, apex, pose.theta + m.angle, half, self.max_range);
            *r = if d >= self.max_range {
                self.max_range
            } else {
                d.max(self.min_range)
            };
        }
    }
}

/// Faults of the sonar readings; all zero (exact readings) by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SonarNoise {
    /// Standard deviation of the Gaussian error added to an echo, m (default 0); the result is
    /// kept in [min_range, max_range].
    pub range_std: f64,
    /// Probability that a reading is missing (reads NaN), per reading (default 0).
    pub dropout_probability: f64,
    /// Probability that an echo is lost (reads max_range), per reading (default 0).
    pub no_echo_probability: f64,
}

impl Default for SonarNoise {
    fn default() -> Self {
        SonarNoise {
            range_std: 0.0,
            dropout_probability: 0.0,
            no_echo_probability: 0.0,
        }
    }
}

impl SonarNoise {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), PlantError> {
        non_negative("noise.sonar.range_std", self.range_std)?;
        for (field, p) in [
            ("noise.sonar.dropout_probability", self.dropout_probability),
            ("noise.sonar.no_echo_probability", self.no_echo_probability),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(PlantError::param(
                    field,
                    p,
                    "must be a probability in [0, 1]",
                ));
            }
        }
        Ok(())
    }

    /// True when every fault is off.
    pub fn is_off(&self) -> bool {
        self.range_std == 0.0 && self.dropout_probability == 0.0 && self.no_echo_probability == 0.0
    }

    /// Corrupts noise-free readings in place, drawing from `rng`.
    pub fn apply(&self, layout: &SonarLayout, rng: &mut Rng, readings: &mut [f64]) {
        if self.is_off() {
            return;
        }
        for r in readings.iter_mut() {
            if rng.chance(self.dropout_probability) {
                *r = f64::NAN;
            } else if rng.chance(self.no_echo_probability) {
                *r = layout.max_range;
            } else if self.range_std > 0.0 && *r < layout.max_range {
                let noisy = *r + self.range_std * rng.gaussian();
                *r = noisy.clamp(layout.min_range, layout.max_range);
            }
        }
    }
}

/// Distance from `apex` to the nearest blocked point inside the wedge of half-angle `half_fov`
/// around direction `axis`, or `max_range` when there is none closer. Outside the map counts as
/// blocked. `half_fov` must be in (0, π/2).
pub fn cone_range(
    map: &KnownMap,
    apex: (f64, f64),
    axis: f64,
    half_fov: f64,
    max_range: f64,
) -> f64 {
    cone_range_with(map, apex, axis, half_fov, max_range, true)
}

/// [`cone_range`], with `row_spans` false scanning every cell of the sector's bounding box, with
/// a bounds check per cell (the previous loop, kept as the reference of the tests).
fn cone_range_with(
    map: &KnownMap,
    apex: (f64, f64),
    axis: f64,
    half_fov: f64,
    max_range: f64,
    row_spans: bool,
) -> f64 {
    let (px, py) = apex;
    let (s1, c1) = crate::fmath::sin_cos(axis - half_fov);
    let (s2, c2) = crate::fmath::sin_cos(axis + half_fov);
    let r = max_range;
    // Bounding box of the sector: apex, the two arc ends and any axis-extreme point of the arc.
    let (mut x0, mut x1) = (
        px.min(px + r * c1).min(px + r * c2),
        px.max(px + r * c1).max(px + r * c2),
    );
    let (mut y0, mut y1) = (
        py.min(py + r * s1).min(py + r * s2),
        py.max(py + r * s1).max(py + r * s2),
    );
    for (k, dir) in [0.0, 0.5, 1.0, 1.5].iter().enumerate() {
        if wrap_angle(dir * std::f64::consts::PI - axis).abs() <= half_fov {
            match k {
                0 => x1 = px + r,
                1 => y1 = py + r,
                2 => x0 = px - r,
                _ => y0 = py - r,
            }
        }
    }
    let pl = map.placement;
    let s = pl.cell_size;
    let w = map.blocked.width() as i64;
    let h = map.blocked.height() as i64;
    let data = map.blocked.data();
    // PERF: `floor_i64` instead of `f64::floor` (a libm call on x86-64 without SSE4.1); the
    // same integers for every coordinate within ±10¹⁵ cells.
    let i0 = floor_i64((x0 - pl.origin_x) / s);
    let i1 = floor_i64((x1 - pl.origin_x) / s);
    let j0 = floor_i64((y0 - pl.origin_y) / s);
    let j1 = floor_i64((y1 - pl.origin_y) / s);
    // Cell (i, j) counts j from the bottom row; cell edges relative to the apex.
    let bx = pl.origin_x - px;
    let by = pl.origin_y - py;
    let mut best2 = r * r;
    // PERF: rows nearest the apex first, so that `best2` shrinks early and prunes the rest.
    let ja = floor_i64((py - pl.origin_y) / s).clamp(j0, j1);
    let rows = (ja..=j1).chain((j0..ja).rev());
    // PERF: a square that misses either closed edge half-plane of the wedge misses the wedge,
    // and the loop below changes nothing for it; so each row only visits the columns whose
    // squares meet both half-planes n·p ≤ 0, loosened by `eps` and by one more column each
    // side. Edge normals: (s1, −c1) for the ray at axis − fov/2, (−s2, c2) for the other.
    let eps = 1e-9 * (1.0 + px.abs() + py.abs() + r);
    let edges = [(s1, -c1), (-s2, c2)];
    for j in rows {
        let ay0 = by + j as f64 * s;
        let ay1 = ay0 + s;
        let qy = 0f64.clamp(ay0, ay1);
        if qy * qy >= best2 {
            continue;
        }
        let (mut i_lo, mut i_hi) = (i0, i1);
        if row_spans {
            for (nx, ny) in edges {
                // The smallest n·p over the row's squares, less its x part.
                let m_y = (ny * ay0).min(ny * ay1);
                let x = (eps - m_y) / nx;
                if nx > 0.0 {
                    // Square [ax0, ax0 + s] with nx·ax0 + m_y ≤ eps.
                    i_hi = i_hi.min(floor_i64((x - bx) / s) + 1);
                } else if nx < 0.0 {
                    // nx·(ax0 + s) + m_y ≤ eps.
                    i_lo = i_lo.max(floor_i64((x - bx) / s) - 2);
                } else if m_y > eps {
                    i_hi = i_lo - 1;
                }
            }
        }
        // The blocked square of column i can lower `best2`.
        let mut visit = |i: i64| {
            let ax0 = bx + i as f64 * s;
            let ax1 = ax0 + s;
            let qx = 0f64.clamp(ax0, ax1);
            let d2 = qx * qx + qy * qy;
            if d2 >= best2 {
                return;
            }
            // Nearest point of the square inside the wedge: it is the answer for this square.
            if c1 * qy - s1 * qx >= 0.0 && qx * s2 - qy * c2 >= 0.0 {
                best2 = d2;
                return;
            }
            let t = ray_box(c1, s1, ax0, ax1, ay0, ay1).min(ray_box(c2, s2, ax0, ax1, ay0, ay1));
            if t * t < best2 {
                best2 = t * t;
            }
        };
        let row_inside = (0..h).contains(&j);
        if !row_spans || !row_inside {
            // Every column with a bounds check (the reference loop, and rows outside the map,
            // where every square is blocked).
            let base = if row_inside {
                ((h - 1 - j) * w) as usize
            } else {
                0
            };
            for i in i_lo..=i_hi {
                if !row_inside || i < 0 || i >= w || data[base + i as usize] {
                    visit(i);
                }
            }
            continue;
        }
        // PERF: the columns in ascending order as before, in three runs: left of the map
        // (blocked), the map's row as a slice (only its blocked cells visited, no per-cell
        // bounds checks), right of the map (blocked).
        for i in i_lo..=i_hi.min(-1) {
            visit(i);
        }
        let (a, b) = (i_lo.max(0), i_hi.min(w - 1));
        if a <= b {
            let base = ((h - 1 - j) * w) as usize;
            let row = &data[base + a as usize..=base + b as usize];
            for (k, &blocked) in row.iter().enumerate() {
                if blocked {
                    visit(a + k as i64);
                }
            }
        }
        for i in i_lo.max(w)..=i_hi {
            visit(i);
        }
    }
    best2.sqrt()
}

/// ⌊x⌋ as an integer, saturating far outside the i64 range (callers clamp to the bounding box).
#[inline]
fn floor_i64(x: f64) -> i64 {
    let x = x.clamp(-1e15, 1e15);
    let t = x as i64;
    t - i64::from((t as f64) > x)
}

/// Entry distance of the ray from the origin along unit (dx, dy) into the box, or infinity.
#[inline]
fn ray_box(dx: f64, dy: f64, x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
    let (mut t_in, mut t_out) = (0.0f64, f64::INFINITY);
    for (d, lo, hi) in [(dx, x0, x1), (dy, y0, y1)] {
        if d == 0.0 {
            if lo > 0.0 || hi < 0.0 {
                return f64::INFINITY;
            }
        } else {
            let (a, b) = (lo / d, hi / d);
            t_in = t_in.max(a.min(b));
            t_out = t_out.min(a.max(b));
        }
    }
    if t_in <= t_out {
        t_in
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Grid, Placement};
    use std::f64::consts::PI;

    /// A 10 m × 10 m open map at 0.1 m cells with the given blocked (col, row-from-bottom) cells.
    fn open_map(blocked: &[(usize, usize)]) -> KnownMap {
        let mut g = Grid::new(100, 100, false);
        for &(i, j) in blocked {
            *g.get_mut(99 - j, i).unwrap() = true;
        }
        KnownMap {
            blocked: g,
            placement: Placement {
                cell_size: 0.1,
                origin_x: 0.0,
                origin_y: 0.0,
            },
        }
    }

    fn walled_room() -> KnownMap {
        // A wall column at x ∈ [6.0, 6.1) and a wall row at y ∈ [7.0, 7.1).
        let mut cells: Vec<(usize, usize)> = (0..100).map(|j| (60, j)).collect();
        cells.extend((0..100).map(|i| (i, 70)));
        open_map(&cells)
    }

    #[test]
    fn distance_to_walls_at_several_angles() {
        let map = walled_room();
        let apex = (5.0, 5.0);
        let half = 0.13;
        let cases = [
            // Straight at the x wall: 1 m to its face.
            (0.0, 1.0),
            // Straight at the y wall: 2 m.
            (PI / 2.0, 2.0),
            // Tilted 30° towards +y: the nearest wall point in the cone is on the lower edge ray.
            (PI / 6.0, 1.0 / crate::fmath::cos(PI / 6.0 - half)),
            // Pointing away from both walls: the map edge at x = 0 is 5 m off, beyond 3 m.
            (PI, 3.0),
            // Down the diagonal: the lower edge ray hits the x wall at 1/cos(π/4 − half).
            (PI / 4.0, 1.0 / crate::fmath::cos(PI / 4.0 - half)),
        ];
        for (axis, expected) in cases {
            let d = cone_range(&map, apex, axis, half, 3.0);
            assert!(
                (d - expected).abs() < 1e-12,
                "axis {axis}: {d} vs {expected}"
            );
        }
    }

    #[test]
    fn cone_sees_an_obstacle_off_the_axis() {
        // One cell at x ∈ [6.0, 6.1), y ∈ [5.1, 5.2): 5.7° off the axis from (5, 5).
        let map = open_map(&[(60, 51)]);
        let d = cone_range(&map, (5.0, 5.0), 0.0, 0.13, 3.0);
        assert!((d - crate::fmath::hypot(1.0f64, 0.1)).abs() < 1e-12, "{d}");
        // A single ray along the axis, or a cone narrower than 5.7°, misses it.
        assert_eq!(cone_range(&map, (5.0, 5.0), 0.0, 0.05, 3.0), 3.0);
        // Seen with the cone's upper edge ray at 0.095 rad, below the cell's corner (0.0997 rad):
        // the nearest point in the cone is where that ray crosses the cell's bottom face.
        let d = cone_range(&map, (5.0, 5.0), 0.095 - 0.13, 0.13, 3.0);
        assert!((d - 0.1 / crate::fmath::sin(0.095f64)).abs() < 1e-12, "{d}");
    }

    #[test]
    fn outside_the_map_is_blocked_and_max_range_means_no_echo() {
        let map = open_map(&[]);
        let layout = SonarLayout {
            mounts: vec![
                SonarMount {
                    angle: 0.0,
                    x: 0.0,
                    y: 0.0,
                },
                SonarMount {
                    angle: PI,
                    x: 0.0,
                    y: 0.0,
                },
                SonarMount {
                    angle: PI / 2.0,
                    x: 0.0,
                    y: 0.0,
                },
            ],
            ..SonarLayout::default()
        };
        let mut out = [0.0; 3];
        layout.measure(&map, Pose::new(1.5, 0.5, 0.0), &mut out);
        assert_eq!(out[0], 3.0, "open space reads max range");
        assert!(
            (out[1] - 1.5).abs() < 1e-12,
            "map edge at x = 0: {}",
            out[1]
        );
        assert_eq!(out[2], 3.0);
        // The lower edge of the map 3 cm ahead is below min range, so it reads min range.
        layout.measure(&map, Pose::new(1.5, 0.03, -PI / 2.0), &mut out);
        assert!((out[0] - 0.05).abs() < 1e-12, "{}", out[0]);
    }

    #[test]
    fn faults_are_seeded() {
        let layout = SonarLayout::default();
        let noise = SonarNoise {
            range_std: 0.02,
            dropout_probability: 0.1,
            no_echo_probability: 0.1,
        };
        let clean: Vec<f64> = (0..16).map(|k| 0.5 + 0.1 * k as f64).collect();
        let run = |seed| {
            let mut rng = Rng::new(seed);
            let mut all = Vec::new();
            for _ in 0..100 {
                let mut r = clean.clone();
                noise.apply(&layout, &mut rng, &mut r);
                all.extend(r);
            }
            all
        };
        let a = run(5);
        let same = run(5);
        assert!(a.iter().zip(&same).all(|(x, y)| x.to_bits() == y.to_bits()));
        assert_ne!(format!("{a:?}"), format!("{:?}", run(6)));
        let nan = a.iter().filter(|r| r.is_nan()).count();
        let no_echo = a.iter().filter(|r| **r == 3.0).count();
        assert!((100..220).contains(&nan), "{nan} dropouts of 1600");
        assert!(
            (90..210).contains(&no_echo),
            "{no_echo} lost echoes of 1600"
        );
        for (k, r) in a.iter().enumerate() {
            if r.is_finite() && *r < 3.0 {
                assert!((r - clean[k % 16]).abs() < 0.15);
            }
        }
    }

    #[test]
    fn exact_cone_agrees_with_a_dense_ray_fan() {
        let world = crate::plant::world::World::clutter(2).unwrap();
        let map = &world.map;
        let s = map.placement.cell_size;
        let mut rng = Rng::new(9);
        let (half, max) = (0.13, 3.0);
        for _ in 0..100 {
            let apex = (rng.range(0.3, 5.7), rng.range(0.3, 7.7));
            let axis = rng.range(-PI, PI);
            let exact = cone_range(map, apex, axis, half, max);
            // Every ray hit is a point inside the cone, so the fan is never closer than the
            // exact answer, and with 1001 rays it is close to it.
            let (w, h) = (map.blocked.width(), map.blocked.height());
            let mut boxes = Vec::new();
            for (r, c) in (0..h).flat_map(|r| (0..w).map(move |c| (r, c))) {
                let (cx, cy) = map.cell_center(r, c);
                let (x0, y0) = (cx - 0.5 * s - apex.0, cy - 0.5 * s - apex.1);
                if map.blocked.data()[map.blocked.idx(r, c)]
                    && crate::fmath::hypot(x0, y0) < max + 2.0 * s
                {
                    boxes.push((x0, y0));
                }
            }
            let mut fan = max;
            for k in 0..=1000 {
                let (dy, dx) = crate::fmath::sin_cos(axis - half + 2.0 * half * k as f64 / 1000.0);
                for &(x0, y0) in &boxes {
                    fan = fan.min(ray_box(dx, dy, x0, x0 + s, y0, y0 + s));
                }
            }
            assert!(
                exact <= fan + 1e-9,
                "{apex:?} {axis}: exact {exact} > fan {fan}"
            );
            assert!(
                fan - exact < 0.01,
                "{apex:?} {axis}: exact {exact}, fan {fan}"
            );
        }
    }

    #[test]
    fn row_spans_give_the_same_ranges_as_the_full_box_scan() {
        // Random obstacles, random poses (some outside the map), every beam width; bit for bit.
        let mut rng = Rng::new(5);
        let cells: Vec<(usize, usize)> = (0..400)
            .map(|_| {
                (
                    rng.range(0.0, 99.99) as usize,
                    rng.range(0.0, 99.99) as usize,
                )
            })
            .collect();
        let map = open_map(&cells);
        for case in 0..3000 {
            let apex = (rng.range(-0.5, 10.5), rng.range(-0.5, 10.5));
            let axis = match case % 4 {
                0 => rng.range(-7.0, 7.0),
                1 => (case % 16) as f64 * PI / 8.0,
                2 => (case % 8) as f64 * PI / 2.0,
                _ => rng.range(-PI, PI),
            };
            let half = [0.13, 0.0005, rng.range(0.01, 1.5), 0.4][case % 4];
            let max_range = [3.0, 0.7, 5.0][case % 3];
            let fast = cone_range(&map, apex, axis, half, max_range);
            let slow = cone_range_with(&map, apex, axis, half, max_range, false);
            assert_eq!(fast.to_bits(), slow.to_bits(), "{apex:?} {axis} {half}");
        }
    }

    #[test]
    fn default_ring_points_outwards() {
        let l = SonarLayout::default();
        assert_eq!(l.mounts.len(), 16);
        let m = &l.mounts[4];
        assert!(
            (m.angle - PI / 2.0).abs() < 1e-12 && m.x.abs() < 1e-12 && (m.y - 0.2).abs() < 1e-12
        );
        assert!(l.validate().is_ok());
        let bad = SonarLayout {
            fov: 4.0,
            ..SonarLayout::default()
        };
        assert!(bad
            .validate()
            .unwrap_err()
            .to_string()
            .contains("sonar.fov"));
    }
}
