//! Cost maps with Gaussian bells: the transition cost of every cell from the obstacles around it.
//!
//! The paper's section 3: a free cell costs `ck` per orthogonal move; on every obstacle cell a
//! Gaussian bell is drawn, and the cells take the MAX of all bells, so obstacles become plateaux
//! with smooth walls. We add the inflation the paper mentions ("the size of the objects can be
//! artificially augmented"): a cell whose centre lies within `robot_radius + cell_size / 2` of an
//! obstacle cell's centre is not traversable.
//!
//! ```text
//! cost(c) = ∞                                   if c is within the inflation radius of an obstacle
//!         = ck + max_o A·exp(−d(c,o)² / (2σ²))  over obstacle cells o with d(c,o) ≤ bell_radius
//!         = ck                                  otherwise (unknown cells count as free)
//! ```
//!
//! Distances are between cell centres. The bells of all obstacle offsets are precomputed once
//! into a [`CostKernel`] (a square stamp of side `2R+1` cells), so filling a window costs one
//! membership query per cell of the window grown by `R`, plus one stamp per obstacle found.

use crate::grid::KnownMap;
use crate::text::Num;
use serde::{Deserialize, Serialize};

/// A bad cost-map parameter: which key, its value and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CostError {
    /// A parameter is out of its range.
    #[error("invalid cost parameter {key} = {}: {expected}", Num(*.value))]
    Param {
        /// The parameter's key.
        key: &'static str,
        /// The rejected value.
        value: f64,
        /// What the value must be.
        expected: &'static str,
    },
    /// The bell or the inflation reaches too many cells for the stamp kernel.
    #[error(
        "{key} = {} m spans {} cells at cell size {} m, at most {max} allowed",
        Num(*.value),
        Num(*.cells),
        Num(*.cell_size)
    )]
    KernelTooLarge {
        /// The parameter that sets the reach.
        key: &'static str,
        /// Its value in metres.
        value: f64,
        /// The reach in cells.
        cells: f64,
        /// The cell size in metres.
        cell_size: f64,
        /// The largest reach allowed, in cells.
        max: i64,
    },
}

/// Shape of the cost map.
///
/// Defaults are chosen for 0.2 m cells and a robot of about 0.2 m radius: the inflation blocks
/// the 8 neighbours of an obstacle cell (centres 0.2 m and 0.28 m away, within 0.2 + 0.1 m), and
/// the bell then adds 2.05 at 0.4 m, 1.20 at 0.45 m, 0.68 at 0.6 m and 0.14 at 0.8 m, the
/// truncation radius, on top of `ck`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostParams {
    /// Transition cost of a free cell for an orthogonal move (diagonal moves cost √2 times it);
    /// dimensionless, > 0. Default 1.0.
    pub ck: f64,
    /// Height A of the Gaussian bell centred on each obstacle cell, added to `ck`; dimensionless,
    /// ≥ 0 (0 = no bells). Default 5.0.
    pub bell_amplitude: f64,
    /// Standard deviation σ of the bell in metres, > 0. Default 0.3 m.
    pub bell_sigma: f64,
    /// Truncation radius of the bell in metres (cells farther from every obstacle cost `ck`),
    /// ≥ 0. Default 0.8 m.
    pub bell_radius: f64,
    /// Robot radius in metres, ≥ 0: cells whose centre is within `robot_radius + cell_size / 2`
    /// of an obstacle cell's centre cost infinity. Default 0.2 m. Not a key of its own in a
    /// configuration file: the navigator takes it from `robot.radius`.
    #[serde(skip)]
    pub robot_radius: f64,
}

impl Default for CostParams {
    fn default() -> Self {
        CostParams {
            ck: 1.0,
            bell_amplitude: 5.0,
            bell_sigma: 0.3,
            bell_radius: 0.8,
            robot_radius: 0.2,
        }
    }
}

impl CostParams {
    /// The cost of an inflated cell that a robot inside an inflation may leave through: ten
    /// times the highest cost of a free cell.
    pub fn escape_cost(&self) -> f64 {
        10.0 * (self.ck + self.bell_amplitude)
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), CostError> {
        let bad = |key, value, expected| {
            Err(CostError::Param {
                key,
                value,
                expected,
            })
        };
        // Potentials are sums of costs along paths of thousands of cells: costs within a
        // million of each other keep the steps between neighbours well above the rounding
        // (at 1e20 times ck the descent along the potential found no way down).
        if !(self.ck > 0.0 && self.ck <= 1e6) {
            return bad("ck", self.ck, "must be positive and at most 1e6");
        }
        if !(self.bell_amplitude >= 0.0 && self.bell_amplitude <= 1e6 * self.ck) {
            return bad(
                "bell_amplitude",
                self.bell_amplitude,
                "must be in [0, 1e6 × ck]",
            );
        }
        if !(self.bell_sigma.is_finite() && self.bell_sigma > 0.0) {
            return bad("bell_sigma", self.bell_sigma, "must be finite and positive");
        }
        if !(self.bell_radius.is_finite() && self.bell_radius >= 0.0) {
            return bad(
                "bell_radius",
                self.bell_radius,
                "must be finite and not negative",
            );
        }
        if !(self.robot_radius.is_finite() && self.robot_radius >= 0.0) {
            return bad(
                "robot_radius",
                self.robot_radius,
                "must be finite and not negative",
            );
        }
        Ok(())
    }
}

pub use crate::grid::CellRect;

/// Largest reach of the stamp kernel in cells; keeps a mistyped radius from allocating a huge
/// kernel.
pub const MAX_KERNEL_RADIUS_CELLS: i64 = 64;

/// The precomputed stamp of one obstacle cell: for every offset within reach, the bell value or
/// infinity (inflation). Build it once from [`CostParams`] and the cell size.
#[derive(Debug, Clone, PartialEq)]
pub struct CostKernel {
    ck: f64,
    radius: i64,
    side: usize,
    /// `side × side` values, offset (dx, dy) at `(dy + radius) · side + (dx + radius)`;
    /// 0 beyond the bell's truncation.
    values: Vec<f64>,
}

impl CostKernel {
    /// The kernel for `params` on cells of `cell_size` metres.
    pub fn new(params: &CostParams, cell_size: f64) -> Result<Self, CostError> {
        params.validate()?;
        if !(cell_size.is_finite() && cell_size > 0.0) {
            return Err(CostError::Param {
                key: "cell_size",
                value: cell_size,
                expected: "must be finite and positive",
            });
        }
        // A relative tolerance so that a centre exactly on a radius counts as inside.
        let tol = 1e-9 * cell_size;
        let inflate = params.robot_radius + 0.5 * cell_size;
        let bell_reach = if params.bell_amplitude > 0.0 {
            params.bell_radius
        } else {
            0.0
        };
        let (key, value) = if bell_reach > inflate {
            ("bell_radius", params.bell_radius)
        } else {
            ("robot_radius", params.robot_radius)
        };
        let cells = (bell_reach.max(inflate) + tol) / cell_size;
        if cells > MAX_KERNEL_RADIUS_CELLS as f64 {
            return Err(CostError::KernelTooLarge {
                key,
                value,
                cells,
                cell_size,
                max: MAX_KERNEL_RADIUS_CELLS,
            });
        }
        let radius = cells.floor() as i64;
        let side = (2 * radius + 1) as usize;
        let mut values = vec![0.0; side * side];
        let two_sigma2 = 2.0 * params.bell_sigma * params.bell_sigma;
        for dy in -radius..=radius {
            for dx in -radius..=radius {
                let d2 = ((dx * dx + dy * dy) as f64) * cell_size * cell_size;
                let d = d2.sqrt();
                let v = if d <= inflate + tol {
                    f64::INFINITY
                } else if d <= bell_reach + tol {
                    params.bell_amplitude * crate::fmath::exp(-d2 / two_sigma2)
                } else {
                    0.0
                };
                values[((dy + radius) as usize) * side + (dx + radius) as usize] = v;
            }
        }
        Ok(CostKernel {
            ck: params.ck,
            radius,
            side,
            values,
        })
    }

    /// Reach of the kernel in cells (obstacles farther than this from a cell do not affect it).
    pub fn radius_cells(&self) -> i64 {
        self.radius
    }

    /// The transition cost of a free cell.
    pub fn ck(&self) -> f64 {
        self.ck
    }

    /// What one obstacle cell adds at offset (dx, dy) cells: infinity inside the inflation, the
    /// bell height within the truncation radius, 0 beyond.
    pub fn value(&self, dx: i64, dy: i64) -> f64 {
        if dx.abs() > self.radius || dy.abs() > self.radius {
            return 0.0;
        }
        self.values[((dy + self.radius) as usize) * self.side + (dx + self.radius) as usize]
    }

    /// Fills `out` with the costs of the cells of `rect` (row 0 at the bottom, see [`CellRect`]).
    ///
    /// `is_obstacle` is asked about every cell of `rect` grown by [`Self::radius_cells`], so
    /// obstacles just outside the rectangle still raise the cells near its border. `out` is
    /// cleared and resized; reuse it between calls to avoid allocating.
    pub fn fill_costs(
        &self,
        rect: CellRect,
        is_obstacle: impl Fn(i64, i64) -> bool,
        out: &mut Vec<f64>,
    ) {
        out.clear();
        out.resize(rect.n_cells(), 0.0);
        let r = self.radius;
        let (w, h) = (rect.width as i64, rect.height as i64);
        for oy in -r..h + r {
            for ox in -r..w + r {
                if is_obstacle(rect.ix0 + ox, rect.iy0 + oy) {
                    self.stamp(out, rect.width, rect.height, ox, oy);
                }
            }
        }
        for c in out.iter_mut() {
            *c += self.ck;
        }
    }

    /// [`Self::fill_costs`] of a `width × height` rectangle whose obstacles are listed:
    /// `obstacles` holds every obstacle cell of the rectangle grown by [`Self::radius_cells`],
    /// in any order (the MAX combination does not depend on it), as offsets (ix − ix0,
    /// iy − iy0) from the rectangle's first cell. Gives what `fill_costs` gives, bit for bit.
    pub fn fill_costs_listed(
        &self,
        width: usize,
        height: usize,
        obstacles: &[(i64, i64)],
        out: &mut Vec<f64>,
    ) {
        out.clear();
        out.resize(width * height, 0.0);
        for &(ox, oy) in obstacles {
            self.stamp(out, width, height, ox, oy);
        }
        for c in out.iter_mut() {
            *c += self.ck;
        }
    }

    /// Raises the cells of a `w × h` buffer around the obstacle at buffer cell (ox, oy), which may
    /// lie outside the buffer. The kernel is symmetric in dy, so the buffer's row direction does
    /// not matter.
    fn stamp(&self, out: &mut [f64], w: usize, h: usize, ox: i64, oy: i64) {
        let r = self.radius;
        let x_lo = (ox - r).max(0);
        let x_hi = (ox + r).min(w as i64 - 1);
        let y_lo = (oy - r).max(0);
        let y_hi = (oy + r).min(h as i64 - 1);
        if x_lo > x_hi || y_lo > y_hi {
            return;
        }
        let n = (x_hi - x_lo + 1) as usize;
        for y in y_lo..=y_hi {
            let k0 = ((y - oy + r) as usize) * self.side + (x_lo - ox + r) as usize;
            let o0 = y as usize * w + x_lo as usize;
            let krow = &self.values[k0..k0 + n];
            for (c, &k) in out[o0..o0 + n].iter_mut().zip(krow) {
                // MAX combination: overlapping bells do not add up.
                // PERF: a select rather than a conditional store, so the row compiles to
                // vector maxima (same values: no cost or kernel value is NaN).
                *c = if k > *c { k } else { *c };
            }
        }
    }
}

/// The costs of every cell of a known map, in the map's own row-major order (row 0 at the top).
///
/// Blocked cells are the obstacles; cells outside the map are not (planners treat the outside as
/// impassable anyway, and a map file draws its own border walls when it has them).
pub fn fill_costs_known_map(map: &KnownMap, params: &CostParams) -> Result<Vec<f64>, CostError> {
    let kernel = CostKernel::new(params, map.placement.cell_size)?;
    let (w, h) = (map.blocked.width(), map.blocked.height());
    let mut out = vec![0.0; w * h];
    for (idx, &blocked) in map.blocked.data().iter().enumerate() {
        if blocked {
            kernel.stamp(&mut out, w, h, (idx % w) as i64, (idx / w) as i64);
        }
    }
    for c in out.iter_mut() {
        *c += kernel.ck;
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::grid::{Grid, Placement};

    fn params(amplitude: f64, sigma: f64, bell_radius: f64, robot_radius: f64) -> CostParams {
        CostParams {
            ck: 1.0,
            bell_amplitude: amplitude,
            bell_sigma: sigma,
            bell_radius,
            robot_radius,
        }
    }

    fn costs(p: &CostParams, rect: CellRect, obstacles: &[(i64, i64)]) -> Vec<f64> {
        let k = CostKernel::new(p, 0.2).unwrap();
        let mut out = Vec::new();
        k.fill_costs(rect, |x, y| obstacles.contains(&(x, y)), &mut out);
        out
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-12
    }

    #[test]
    fn bell_values_at_hand_computed_distances() {
        // A = 5, σ = 0.3 m, truncated at 0.8 m; inflation 0.2 + 0.1 = 0.3 m.
        let p = CostParams::default();
        let rect = CellRect {
            ix0: -5,
            iy0: -5,
            width: 11,
            height: 11,
        };
        let c = costs(&p, rect, &[(0, 0)]);
        let at = |x: i64, y: i64| c[rect.idx(x, y).unwrap()];
        // Obstacle and its 8 neighbours (0.2 m, 0.283 m) are blocked.
        for (x, y) in [(0, 0), (1, 0), (0, -1), (1, 1), (-1, 1)] {
            assert_eq!(at(x, y), f64::INFINITY, "({x},{y})");
        }
        // d = 0.4 m: 1 + 5·exp(−0.16/0.18).
        assert!(close(
            at(2, 0),
            1.0 + 5.0 * crate::fmath::exp(-0.16f64 / 0.18)
        ));
        assert!(close(at(2, 0), 1.0 + 2.055_561_452_535_937));
        // d = √0.2 ≈ 0.447 m: 1 + 5·exp(−0.2/0.18).
        assert!(close(
            at(2, 1),
            1.0 + 5.0 * crate::fmath::exp(-0.2f64 / 0.18)
        ));
        // d = 0.6 m: 1 + 5·e^−2.
        assert!(close(at(0, 3), 1.0 + 5.0 * crate::fmath::exp(-2.0f64)));
        // d = 0.8 m is on the truncation radius, still inside.
        assert!(close(
            at(-4, 0),
            1.0 + 5.0 * crate::fmath::exp(-0.64f64 / 0.18)
        ));
        // d = √0.68 ≈ 0.825 m is beyond: plain ck.
        assert_eq!(at(4, 1), 1.0);
        assert_eq!(at(5, 5), 1.0);
    }

    #[test]
    fn listed_obstacles_give_the_costs_of_the_query_in_any_order() {
        let mut rng = crate::rng::Rng::new(3);
        let k = CostKernel::new(&CostParams::default(), 0.2).unwrap();
        let r = k.radius_cells();
        for case in 0..200 {
            let rect = CellRect {
                ix0: rng.range(-20.0, 20.0) as i64,
                iy0: rng.range(-20.0, 20.0) as i64,
                width: 1 + (case % 17),
                height: 1 + (case % 11),
            };
            let n = rng.below(30) as usize;
            let obstacles: Vec<(i64, i64)> = (0..n)
                .map(|_| {
                    (
                        rect.ix0 - r + rng.below(rect.width as u64 + 2 * r as u64) as i64,
                        rect.iy0 - r + rng.below(rect.height as u64 + 2 * r as u64) as i64,
                    )
                })
                .collect();
            let mut want = Vec::new();
            k.fill_costs(rect, |x, y| obstacles.contains(&(x, y)), &mut want);
            let mut offsets: Vec<_> = obstacles
                .iter()
                .map(|&(x, y)| (x - rect.ix0, y - rect.iy0))
                .collect();
            offsets.reverse();
            let mut got = vec![7.0; 3];
            k.fill_costs_listed(rect.width, rect.height, &offsets, &mut got);
            let bits = |v: &[f64]| v.iter().map(|c| c.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&want), "case {case}");
        }
    }

    #[test]
    fn overlapping_bells_take_the_max_not_the_sum() {
        let p = params(5.0, 0.3, 1.0, 0.0);
        let rect = CellRect {
            ix0: 0,
            iy0: 0,
            width: 7,
            height: 1,
        };
        // Obstacles at x = 0 and x = 6; the middle cell is 0.6 m from both.
        let both = costs(&p, rect, &[(0, 0), (6, 0)]);
        let one = costs(&p, rect, &[(0, 0)]);
        assert!(close(both[3], 1.0 + 5.0 * crate::fmath::exp(-2.0f64)));
        assert_eq!(both[3], one[3]);
        // x = 2: 0.4 m from the first, 0.8 m from the second; the nearer bell wins.
        assert!(close(
            both[2],
            1.0 + 5.0 * crate::fmath::exp(-0.16f64 / 0.18)
        ));
    }

    #[test]
    fn inflation_radius_is_robot_radius_plus_half_a_cell() {
        let rect = CellRect {
            ix0: -4,
            iy0: -4,
            width: 9,
            height: 9,
        };
        // No bells; robot radius 0.3 m: inflation 0.4 m reaches (2,0) but not (2,1) at 0.447 m.
        let p = params(0.0, 0.3, 0.0, 0.3);
        let c = costs(&p, rect, &[(0, 0)]);
        let at = |x: i64, y: i64| c[rect.idx(x, y).unwrap()];
        assert_eq!(at(2, 0), f64::INFINITY);
        assert_eq!(at(0, -2), f64::INFINITY);
        assert_eq!(at(1, 1), f64::INFINITY);
        assert_eq!(at(2, 1), 1.0);
        assert_eq!(at(3, 0), 1.0);
        // Robot radius 0: only the obstacle cell itself.
        let c = costs(&params(0.0, 0.3, 0.0, 0.0), rect, &[(0, 0)]);
        assert_eq!(c.iter().filter(|v| v.is_infinite()).count(), 1);
    }

    #[test]
    fn obstacles_just_outside_the_rect_still_count() {
        let p = CostParams::default();
        let rect = CellRect {
            ix0: 10,
            iy0: -3,
            width: 13,
            height: 8,
        };
        // Obstacle one cell left of the rect, and one 4 cells above it (bell reach is 4 cells).
        let c = costs(&p, rect, &[(9, 0), (15, 8)]);
        assert_eq!(c[rect.idx(10, 0).unwrap()], f64::INFINITY);
        assert!(close(
            c[rect.idx(11, 0).unwrap()],
            1.0 + 5.0 * crate::fmath::exp(-0.16f64 / 0.18)
        ));
        assert!(close(
            c[rect.idx(15, 4).unwrap()],
            1.0 + 5.0 * crate::fmath::exp(-0.64f64 / 0.18)
        ));
        // Six cells above the top row is out of reach.
        let c = costs(&p, rect, &[(15, 10)]);
        assert!(c.iter().all(|&v| v == 1.0));
    }

    #[test]
    fn known_map_costs_are_in_map_order_with_row_zero_on_top() {
        let mut blocked = Grid::new(5, 4, false);
        *blocked.get_mut(0, 0).unwrap() = true;
        let map = KnownMap {
            blocked,
            placement: Placement {
                cell_size: 0.2,
                origin_x: 0.0,
                origin_y: 0.0,
            },
        };
        let c = fill_costs_known_map(&map, &CostParams::default()).unwrap();
        assert_eq!(c.len(), 20);
        assert_eq!(c[0], f64::INFINITY);
        assert_eq!(c[5 + 1], f64::INFINITY);
        assert!(close(c[2], 1.0 + 5.0 * crate::fmath::exp(-0.16f64 / 0.18)));
        assert!(close(
            c[2 * 5],
            1.0 + 5.0 * crate::fmath::exp(-0.16f64 / 0.18)
        ));
        // Row 3 column 4: d = √(0.6² + 0.8²) = 1 m, beyond the bell.
        assert_eq!(c[3 * 5 + 4], 1.0);
    }

    #[test]
    fn bad_params_name_the_field() {
        let p = CostParams {
            bell_sigma: 0.0,
            ..CostParams::default()
        };
        let e = p.validate().unwrap_err().to_string();
        assert_eq!(
            e,
            "invalid cost parameter bell_sigma = 0: must be finite and positive"
        );
        let p = CostParams {
            ck: f64::NAN,
            ..CostParams::default()
        };
        assert!(p.validate().unwrap_err().to_string().contains("ck = NaN"));
        let p = CostParams {
            bell_radius: 100.0,
            ..CostParams::default()
        };
        let e = CostKernel::new(&p, 0.2).unwrap_err().to_string();
        assert!(e.starts_with("bell_radius = 100 m spans"), "{e}");
        let e = CostKernel::new(&CostParams::default(), -1.0).unwrap_err();
        assert!(e.to_string().contains("cell_size = -1"));
    }

    #[test]
    fn params_toml_round_trip_and_unknown_keys() {
        let p = CostParams::default();
        let text = toml::to_string(&p).unwrap();
        assert_eq!(toml::from_str::<CostParams>(&text).unwrap(), p);
        let partial: CostParams = toml::from_str("ck = 2.0").unwrap();
        assert_eq!(partial.ck, 2.0);
        assert_eq!(partial.bell_sigma, 0.3);
        let e = toml::from_str::<CostParams>("bell_width = 1.0").unwrap_err();
        assert!(e.to_string().contains("bell_width"));
    }
}
