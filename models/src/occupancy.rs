//! Map memory from sonar: a log-odds occupancy grid (Elfes, Moravec) that grows as the robot explores.
//!
//! # Cells
//! The world is cut into square cells of `cell_size` s; the cell (ix, iy) = (⌊x/s⌋, ⌊y/s⌋) covers
//! x ∈ [ix·s, (ix+1)·s), y ∈ [iy·s, (iy+1)·s). Coordinates are global and may be negative; no
//! world size is needed. The grid is a dense array with an origin offset; when a reading touches
//! a cell outside it, the array is re-allocated with room to spare (at least [`GROW_CHUNK`] cells,
//! or as much again as its current size, on each side that grew), so growth is amortised and
//! earlier cells keep their values. Iteration is in a fixed order, so everything is
//! deterministic.
//!
//! # Sensor model
//! Each cell holds the log-odds l = ln(p / (1 − p)) of being occupied, 0 (p = ½) when unknown.
//! A reading is a cone from (`origin_x`, `origin_y`) along `direction` with full width `fov`.
//! A cell is in the cone when its centre is ahead of the sensor and within `fov/2` of the axis,
//! or within half a cell of the axis (so narrow beams still see whole cells). With d the distance
//! from the sensor to the cell centre and r the range:
//! - an echo (`min_range ≤ r < max_range`): the echo came from somewhere on the arc of cells with
//!   |d − r| ≤ `hit_thickness`/2, so (after Moravec and Elfes) the evidence is spread over it
//!   rather than given whole to every arc cell. A cell of the arc at angle θ from the axis gains
//!   `h · w(θ)`, with the angular weight w(θ) = max(0, 1 − (tan θ / tan(fov/2))²) (1 on the
//!   axis, 0 at the cone's edges) and the per-reading share h = `log_odds_hit` / max(1,
//!   [`ARC_WEIGHT`] · r · fov / `cell_size`): the arc is r · fov / `cell_size` cells long and the
//!   weights average about ⅔ over it, so a long arc gives each cell less. The cell containing
//!   the echo point on the axis gains h (so narrow beams still mark a cell). One reading of a
//!   wide arc thus marks at most its middle, never its edges; an obstacle seen from several
//!   poses gathers evidence where their arcs overlap, and the arc cells where nothing is are
//!   cleared by other beams passing through them. Cells with d < r − `hit_thickness`/2 gain
//!   `log_odds_miss` (negative), across the whole cone: the nearest obstacle in the cone is at r,
//!   so the beam went through them;
//! - explained echoes (`explained_echoes`, on by default): before an echo at r ≥
//!   `explained_min_range` is added, the cells whose square may touch the arc (centre within
//!   s/√2 of the arc's radius r and of the cone, s the cell size) are looked at; if one of them
//!   is already an obstacle, the echo is explained by it, and the arc cells whose log-odds are
//!   below `explained_free_below` (seen through more than seen occupied), the axis cell
//!   included, gain only `explained_hit_scale` of their hit from this echo. A beam that only
//!   grazes the side of a gap then no longer marks the free cells on its axis inside the gap,
//!   while unknown and already-marked cells of the arc are marked as before;
//! - no echo (r ≥ `max_range`): every cell of the cone with d ≤ `max_range` gains
//!   `log_odds_miss`, none is marked;
//! - invalid (r NaN, ±∞, negative or below `min_range`, or bad geometry): nothing changes and
//!   [`OccupancyGrid::integrate`] returns an [`InvalidReading`] for the caller to report.
//!
//! Log-odds are clamped to [`log_odds_min`, `log_odds_max`] so that a cell that was seen for a
//! long time can still be cleared by a few readings when the obstacle goes away. A cell is an
//! obstacle when its log-odds exceed `occupied_threshold`. With the defaults (hit 1.5, miss
//! −0.5, clamps [−2, 1.5], threshold 0.5, hit band one cell thick) one echo marks the axis cell
//! at any range up to 3 m with a 15° beam (and, below about 1.1 m, its neighbours within 0.8 ·
//! fov/2 of the axis), two or three echoes mark a wall over most of the arc, a saturated cell is cleared
//! by two readings that pass through it, and a cell at the edge of the cone is only marked
//! when other readings, from elsewhere, see it nearer their axis.
//!
//! [`log_odds_min`]: OccupancyParams::log_odds_min
//! [`log_odds_max`]: OccupancyParams::log_odds_max

use crate::costmap::CellRect;
use crate::text::Num;
use serde::{Deserialize, Serialize};

/// The share of the arc's cells that its hit evidence is spread over: the mean of the angular
/// weight 1 − (tan θ / tan(fov/2))² across the beam is about ⅔.
pub const ARC_WEIGHT: f64 = 2.0 / 3.0;

/// The largest `max_side_cells` accepted: a map of 1 GiB, whose whole-map plans take about 5
/// GiB more. Beyond it a far goal or pose could ask for more memory than a machine has.
pub const MAX_SIDE_CELLS: i64 = 16384;

/// Minimum number of cells added on a side when the grid grows.
pub const GROW_CHUNK: i64 = 16;

/// A bad occupancy parameter: which key, its value and what was expected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("invalid occupancy parameter {key} = {}: {expected}", Num(*.value))]
pub struct OccupancyError {
    /// The parameter's key.
    pub key: &'static str,
    /// The rejected value.
    pub value: f64,
    /// What the value must be.
    pub expected: &'static str,
}

/// A sonar reading that was ignored, and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidReading {
    /// The range is NaN, infinite or negative.
    #[error("sonar range {} is not a distance", Num(*.range))]
    Range {
        /// The range in metres.
        range: f64,
    },
    /// The range is below the sensor's minimum range.
    #[error("sonar range {} m is below the minimum range {} m", Num(*.range), Num(*.min_range))]
    BelowMinRange {
        /// The range in metres.
        range: f64,
        /// The minimum range in metres.
        min_range: f64,
    },
    /// A geometric field of the reading is out of range.
    #[error("sonar reading field {field} = {}: {expected}", Num(*.value))]
    Geometry {
        /// The field's name.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What it must be.
        expected: &'static str,
    },
    /// The cone would make the grid larger than `max_side_cells`.
    #[error(
        "sonar cone reaches cells {}..={}, beyond the grid limit of {max} cells a side",
        Num(*.lo),
        Num(*.hi)
    )]
    TooFar {
        /// Lowest cell coordinate needed (column or row).
        lo: f64,
        /// Highest cell coordinate needed.
        hi: f64,
        /// The limit.
        max: i64,
    },
}

/// Occupancy grid parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OccupancyParams {
    /// Edge of a square cell in metres, > 0. Default 0.2 m (the paper's grid).
    pub cell_size: f64,
    /// Hit evidence of one echo, > 0: the log-odds added to the cell on the beam axis at the
    /// echo distance when the arc is at most 1 / [`ARC_WEIGHT`] cells long, less on longer arcs
    /// and off the axis (see the module docs). Default 1.5.
    pub log_odds_hit: f64,
    /// Log-odds added to a cell the beam passed through, < 0. Default −0.5 (p ≈ 0.38).
    pub log_odds_miss: f64,
    /// Lower clamp of the log-odds, < 0. Default −2.0.
    pub log_odds_min: f64,
    /// Upper clamp of the log-odds, > 0. Default 1.5 (two readings through a saturated cell
    /// clear it).
    pub log_odds_max: f64,
    /// A cell is an obstacle when its log-odds exceed this; in [`log_odds_min`, `log_odds_max`).
    /// Default 0.5 (p ≈ 0.62).
    ///
    /// [`log_odds_min`]: Self::log_odds_min
    /// [`log_odds_max`]: Self::log_odds_max
    pub occupied_threshold: f64,
    /// Radial thickness of the band of cells marked at the echo distance, in metres, ≥ 0.
    /// Default 0.2 m (one cell: centres within half a cell of the range).
    pub hit_thickness: f64,
    /// Largest number of cells the grid may span in x or in y, in [1, [`MAX_SIDE_CELLS`]]
    /// (readings that would grow it further are rejected, and goals that would take the whole-map
    /// plans further are out of reach). Default 4096 (819 m at 0.2 m cells, 64 MiB at most).
    pub max_side_cells: i64,
    /// Explained echoes: when a cell already marked as an obstacle lies on a reading's arc
    /// (its square within reach of the arc, see the module docs), the echo is taken to come from
    /// it, and cells of the arc that earlier readings saw through gain less or no hit evidence
    /// from it. Without it, a beam whose cone only grazes the edge of a gap marks the free cell
    /// on its axis inside the gap, and one such cell closes a gap of twice the robot's diameter
    /// (0.8 m, four cells) for the planner. Default true: with it the default planner passes
    /// the 0.8 m `narrow-gap` and reaches more BARN arenas. Its cost: a real obstacle cell that
    /// grazing beams cleared next to a marked one is not marked again; `explained_free_below`
    /// and `explained_min_range` keep that to cells seen through several times and to echoes
    /// from farther away.
    pub explained_echoes: bool,
    /// With `explained_echoes`, the arc cells whose log-odds are below this count as seen
    /// through; ≤ 0. Default −1.0 (with the default evidence, three misses from unknown: a cell
    /// that only one or two beams saw through does not count as seen through yet).
    pub explained_free_below: f64,
    /// With `explained_echoes`, the share of its hit evidence that a cell seen through still
    /// gains from an explained echo, in [0, 1]. Default 0.0 (none).
    pub explained_hit_scale: f64,
    /// With `explained_echoes`, echoes nearer than this, in metres, are never explained; ≥ 0.
    /// Default 0.3 m (an echo that near comes from what the robot is about to touch).
    pub explained_min_range: f64,
}

impl Default for OccupancyParams {
    fn default() -> Self {
        OccupancyParams {
            cell_size: 0.2,
            log_odds_hit: 1.5,
            log_odds_miss: -0.5,
            log_odds_min: -2.0,
            log_odds_max: 1.5,
            occupied_threshold: 0.5,
            hit_thickness: 0.2,
            max_side_cells: 4096,
            explained_echoes: true,
            explained_free_below: -1.0,
            explained_hit_scale: 0.0,
            explained_min_range: 0.3,
        }
    }
}

impl OccupancyParams {
    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<(), OccupancyError> {
        let bad = |key, value, expected| {
            Err(OccupancyError {
                key,
                value,
                expected,
            })
        };
        let p = self;
        if !(p.cell_size.is_finite() && p.cell_size > 0.0) {
            return bad("cell_size", p.cell_size, "must be finite and positive");
        }
        if !(p.log_odds_hit.is_finite() && p.log_odds_hit > 0.0) {
            return bad(
                "log_odds_hit",
                p.log_odds_hit,
                "must be finite and positive",
            );
        }
        if !(p.log_odds_miss.is_finite() && p.log_odds_miss < 0.0) {
            return bad(
                "log_odds_miss",
                p.log_odds_miss,
                "must be finite and negative",
            );
        }
        if !(p.log_odds_min.is_finite() && p.log_odds_min < 0.0) {
            return bad(
                "log_odds_min",
                p.log_odds_min,
                "must be finite and negative",
            );
        }
        if !(p.log_odds_max.is_finite() && p.log_odds_max > 0.0) {
            return bad(
                "log_odds_max",
                p.log_odds_max,
                "must be finite and positive",
            );
        }
        if !(p.occupied_threshold >= p.log_odds_min && p.occupied_threshold < p.log_odds_max) {
            return bad(
                "occupied_threshold",
                p.occupied_threshold,
                "must be in [log_odds_min, log_odds_max)",
            );
        }
        if !(p.hit_thickness.is_finite() && p.hit_thickness >= 0.0) {
            return bad(
                "hit_thickness",
                p.hit_thickness,
                "must be finite and not negative",
            );
        }
        if !(p.explained_free_below.is_finite() && p.explained_free_below <= 0.0) {
            return bad(
                "explained_free_below",
                p.explained_free_below,
                "must be finite and not positive",
            );
        }
        if !(p.explained_hit_scale >= 0.0 && p.explained_hit_scale <= 1.0) {
            return bad(
                "explained_hit_scale",
                p.explained_hit_scale,
                "must be in [0, 1]",
            );
        }
        if !(p.explained_min_range.is_finite() && p.explained_min_range >= 0.0) {
            return bad(
                "explained_min_range",
                p.explained_min_range,
                "must be finite and not negative",
            );
        }
        if !(1..=MAX_SIDE_CELLS).contains(&p.max_side_cells) {
            return bad(
                "max_side_cells",
                p.max_side_cells as f64,
                "must be in [1, 16384]",
            );
        }
        Ok(())
    }
}

/// One sonar reading in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SonarReading {
    /// World x of the transducer in metres.
    pub origin_x: f64,
    /// World y of the transducer in metres.
    pub origin_y: f64,
    /// Beam axis in the world frame, radians counter-clockwise from +x.
    pub direction: f64,
    /// Full beam width in radians, in (0, π).
    pub fov: f64,
    /// Measured range in metres; ≥ `max_range` means no echo.
    pub range: f64,
    /// Shortest range the sensor can measure, in metres.
    pub min_range: f64,
    /// Longest range the sensor can measure, in metres.
    pub max_range: f64,
}

/// What a valid reading did to the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Integrated {
    /// An echo: cells at the range were marked, cells before it cleared.
    Echo,
    /// No echo: the cone was cleared up to the maximum range.
    NoEcho,
}

/// Inclusive bounds of a set of cells.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CellBounds {
    /// Smallest column.
    pub ix_min: i64,
    /// Smallest row.
    pub iy_min: i64,
    /// Largest column.
    pub ix_max: i64,
    /// Largest row.
    pub iy_max: i64,
}

/// A growing log-odds occupancy grid over global cell coordinates.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
pub struct OccupancyGrid {
    params: OccupancyParams,
    /// Global coordinates of local cell (0, 0).
    ix0: i64,
    iy0: i64,
    width: i64,
    height: i64,
    /// Log-odds, row-major from the bottom row: local (x, y) at `y · width + x`.
    cells: Vec<f32>,
    touched: Option<CellBounds>,
}

impl Clone for OccupancyGrid {
    fn clone(&self) -> Self {
        OccupancyGrid {
            params: self.params.clone(),
            ix0: self.ix0,
            iy0: self.iy0,
            width: self.width,
            height: self.height,
            cells: self.cells.clone(),
            touched: self.touched,
        }
    }

    /// A copy into `self`'s own cell array where it is large enough: no new memory to map, which
    /// for a large grid costs more than the copy (`robot run` copies its map this way for each
    /// write while it drives).
    fn clone_from(&mut self, source: &Self) {
        self.params.clone_from(&source.params);
        self.ix0 = source.ix0;
        self.iy0 = source.iy0;
        self.width = source.width;
        self.height = source.height;
        self.cells.clone_from(&source.cells);
        self.touched = source.touched;
    }
}

impl OccupancyGrid {
    /// An empty grid (every cell unknown).
    pub fn new(params: OccupancyParams) -> Result<Self, OccupancyError> {
        params.validate()?;
        Ok(OccupancyGrid {
            params,
            ix0: 0,
            iy0: 0,
            width: 0,
            height: 0,
            cells: Vec::new(),
            touched: None,
        })
    }

    /// The parameters.
    pub fn params(&self) -> &OccupancyParams {
        &self.params
    }

    /// The cell containing world point (x, y) (coordinates saturate for absurd inputs).
    pub fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        let s = self.params.cell_size;
        ((x / s).floor() as i64, (y / s).floor() as i64)
    }

    /// The world position of the centre of cell (ix, iy).
    pub fn cell_center(&self, ix: i64, iy: i64) -> (f64, f64) {
        let s = self.params.cell_size;
        ((ix as f64 + 0.5) * s, (iy as f64 + 0.5) * s)
    }

    #[inline]
    fn local_idx(&self, ix: i64, iy: i64) -> Option<usize> {
        // PERF: one unsigned compare per axis (the map is queried for every cell around the
        // window each step). The origin stays within ±2⁶² (readings beyond `CELL_COORD_LIMIT` are
        // refused), so a difference that wraps lands far above any width, as it must.
        let x = ix.wrapping_sub(self.ix0) as u64;
        let y = iy.wrapping_sub(self.iy0) as u64;
        (x < self.width as u64 && y < self.height as u64)
            .then(|| (y * self.width as u64 + x) as usize)
    }

    /// The log-odds of cell (ix, iy); 0 for a cell never seen.
    #[inline]
    pub fn log_odds(&self, ix: i64, iy: i64) -> f64 {
        self.local_idx(ix, iy).map_or(0.0, |i| self.cells[i] as f64)
    }

    /// True when the log-odds of (ix, iy) exceed the occupied threshold.
    #[inline]
    pub fn is_obstacle(&self, ix: i64, iy: i64) -> bool {
        self.log_odds(ix, iy) > self.params.occupied_threshold
    }

    /// Inclusive bounds of the cells any reading has changed, or `None` before the first one.
    pub fn bounds(&self) -> Option<CellBounds> {
        self.touched
    }

    /// Whether the grid holds together as [`OccupancyGrid::integrate`] leaves it: its size
    /// within the limits and matching its cells, every log-odds within the clamp, the touched
    /// bounds inside the grid. For a grid read back from a snapshot; the error says what is off.
    pub fn check_consistent(&self) -> Result<(), String> {
        let p = &self.params;
        p.validate().map_err(|e| e.to_string())?;
        let (w, h) = (self.width, self.height);
        if !((w == 0) == (h == 0) && w >= 0 && h >= 0) {
            return Err(format!("a map of {w} × {h} cells"));
        }
        if w > p.max_side_cells || h > p.max_side_cells {
            return Err(format!(
                "a map of {w} × {h} cells, more than {} a side",
                p.max_side_cells
            ));
        }
        let limit = crate::grid::CELL_COORD_LIMIT.unsigned_abs();
        if self.ix0.unsigned_abs() >= limit || self.iy0.unsigned_abs() >= limit {
            return Err(format!(
                "map origin cell ({}, {}) beyond the cell coordinate limit",
                self.ix0, self.iy0
            ));
        }
        if self.cells.len() as i64 != w * h {
            return Err(format!(
                "a map of {w} × {h} cells holds {} values",
                self.cells.len()
            ));
        }
        let (lo, hi) = (p.log_odds_min as f32, p.log_odds_max as f32);
        if let Some(v) = self.cells.iter().find(|v| !(lo..=hi).contains(*v)) {
            return Err(format!(
                "a map cell holds log-odds {v}, outside [{lo}, {hi}]"
            ));
        }
        if let Some(b) = self.touched {
            let inside = w > 0
                && b.ix_min <= b.ix_max
                && b.iy_min <= b.iy_max
                && b.ix_min >= self.ix0
                && b.iy_min >= self.iy0
                && b.ix_max < self.ix0 + w
                && b.iy_max < self.iy0 + h;
            if !inside {
                return Err(format!("the map's changed cells {b:?} lie outside it"));
            }
        }
        Ok(())
    }

    /// The cells of `rect` that lie in the grid, as half-open column and row ranges
    /// (x_lo, y_lo, x_hi, y_hi): columns x_lo..x_hi, rows y_lo..y_hi (empty when none).
    fn clip(&self, rect: CellRect) -> (i64, i64, i64, i64) {
        let x_hi = rect
            .ix0
            .saturating_add(rect.width as i64)
            .min(self.ix0 + self.width);
        let y_hi = rect
            .iy0
            .saturating_add(rect.height as i64)
            .min(self.iy0 + self.height);
        (rect.ix0.max(self.ix0), rect.iy0.max(self.iy0), x_hi, y_hi)
    }

    /// The obstacle cells inside `rect`, bottom row first, left to right.
    pub fn obstacles_in(&self, rect: CellRect) -> impl Iterator<Item = (i64, i64)> + '_ {
        let (x_lo, y_lo, x_hi, y_hi) = self.clip(rect);
        (y_lo..y_hi)
            .flat_map(move |iy| (x_lo..x_hi).map(move |ix| (ix, iy)))
            .filter(|&(ix, iy)| self.is_obstacle(ix, iy))
    }

    /// Calls `f` on the obstacle cells inside `rect` in the order of [`Self::obstacles_in`]
    /// (bottom row first, left to right).
    pub fn for_each_obstacle_in(&self, rect: CellRect, mut f: impl FnMut(i64, i64)) {
        // PERF: a row of the grid is read as one slice, with no per-cell bounds test; the
        // navigator asks this for every cell around its window each step.
        let (x_lo, y_lo, x_hi, y_hi) = self.clip(rect);
        if x_lo >= x_hi {
            return;
        }
        let threshold = f32_below(self.params.occupied_threshold);
        let n = (x_hi - x_lo) as usize;
        for iy in y_lo..y_hi {
            let start = ((iy - self.iy0) * self.width + (x_lo - self.ix0)) as usize;
            // PERF: eight cells are compared at once (vector compares into a bit mask), and
            // only the obstacles among them are visited.
            for (j, chunk) in self.cells[start..start + n].chunks(8).enumerate() {
                let mut mask = chunk
                    .iter()
                    .enumerate()
                    .fold(0u32, |m, (k, &c)| m | (u32::from(c > threshold) << k));
                while mask != 0 {
                    let k = mask.trailing_zeros() as i64;
                    mask &= mask - 1;
                    f(x_lo + 8 * j as i64 + k, iy);
                }
            }
        }
    }

    fn check(r: &SonarReading) -> Result<(), InvalidReading> {
        let geom = |field, value, expected| {
            Err(InvalidReading::Geometry {
                field,
                value,
                expected,
            })
        };
        if !r.origin_x.is_finite() {
            return geom("origin_x", r.origin_x, "must be finite");
        }
        if !r.origin_y.is_finite() {
            return geom("origin_y", r.origin_y, "must be finite");
        }
        if !r.direction.is_finite() {
            return geom("direction", r.direction, "must be finite");
        }
        if !(r.fov > 0.0 && r.fov < std::f64::consts::PI) {
            return geom("fov", r.fov, "must be in (0, π)");
        }
        if !(r.min_range.is_finite() && r.min_range >= 0.0) {
            return geom("min_range", r.min_range, "must be finite and not negative");
        }
        if !(r.max_range.is_finite() && r.max_range > r.min_range) {
            return geom(
                "max_range",
                r.max_range,
                "must be finite and above min_range",
            );
        }
        if !(r.range.is_finite() && r.range >= 0.0) {
            return Err(InvalidReading::Range { range: r.range });
        }
        if r.range < r.min_range {
            return Err(InvalidReading::BelowMinRange {
                range: r.range,
                min_range: r.min_range,
            });
        }
        Ok(())
    }

    /// Makes the array cover the inclusive cell box [x_lo, x_hi] × [y_lo, y_hi].
    fn ensure(&mut self, x_lo: i64, y_lo: i64, x_hi: i64, y_hi: i64) {
        let (old_x_hi, old_y_hi) = (self.ix0 + self.width - 1, self.iy0 + self.height - 1);
        if self.width > 0
            && x_lo >= self.ix0
            && y_lo >= self.iy0
            && x_hi <= old_x_hi
            && y_hi <= old_y_hi
        {
            return;
        }
        let max = self.params.max_side_cells;
        // One axis: the union of old and needed, plus slack on each side that grew, trimmed so
        // that the side stays within the limit (the caller checked the needed part fits).
        let axis = |lo: i64, hi: i64, old_lo: i64, old_n: i64| -> (i64, i64) {
            let (u_lo, u_hi) = if old_n > 0 {
                (lo.min(old_lo), hi.max(old_lo + old_n - 1))
            } else {
                (lo, hi)
            };
            let slack = GROW_CHUNK.max(old_n);
            let mut s_lo = if old_n == 0 || lo < old_lo { slack } else { 0 };
            let mut s_hi = if old_n == 0 || hi > old_lo + old_n - 1 {
                slack
            } else {
                0
            };
            let mut excess = (u_hi - u_lo + 1 + s_lo + s_hi - max).max(0);
            let take = excess.min(s_lo);
            s_lo -= take;
            excess -= take;
            s_hi -= excess.min(s_hi);
            (u_lo - s_lo, u_hi + s_hi - (u_lo - s_lo) + 1)
        };
        let (nx0, nw) = axis(x_lo, x_hi, self.ix0, self.width);
        let (ny0, nh) = axis(y_lo, y_hi, self.iy0, self.height);
        let mut cells = vec![0.0f32; (nw * nh) as usize];
        for y in 0..self.height {
            let src = (y * self.width) as usize;
            let dst = ((y + self.iy0 - ny0) * nw + (self.ix0 - nx0)) as usize;
            cells[dst..dst + self.width as usize]
                .copy_from_slice(&self.cells[src..src + self.width as usize]);
        }
        self.cells = cells;
        self.ix0 = nx0;
        self.iy0 = ny0;
        self.width = nw;
        self.height = nh;
    }

    /// Whether a cell already marked as an obstacle may touch the arc of echo `r`: its centre
    /// ahead of the sensor, within s/√2 of the range radially and of the cone sideways (the
    /// cell's circumscribed circle meets the arc, roughly). Cells outside the grid are unknown.
    ///
    /// `(sin, cos)` is the beam's axis and `tan_half` is `(0.5 * r.fov).tan()`, which the caller
    /// has at hand.
    fn arc_explained(&self, r: &SonarReading, sin: f64, cos: f64, tan_half: f64) -> bool {
        let p = &self.params;
        let s = p.cell_size;
        let rho = s * std::f64::consts::FRAC_1_SQRT_2;
        let band = 0.5 * p.hit_thickness + rho;
        // Bounding box of the arc's band: the arc's chord ends and the axis point, at the
        // outer radius, grown by the sideways margin.
        let outer = r.range + band;
        let half_w = outer * tan_half.min(1e3) + rho;
        let (ax, ay) = (r.origin_x + outer * cos, r.origin_y + outer * sin);
        let (nx, ny) = (-sin, cos);
        let inner = (r.range - band).max(0.0);
        let (bx, by) = (r.origin_x + inner * cos, r.origin_y + inner * sin);
        let xs = [
            ax + half_w * nx,
            ax - half_w * nx,
            bx + half_w * nx,
            bx - half_w * nx,
        ];
        let ys = [
            ay + half_w * ny,
            ay - half_w * ny,
            by + half_w * ny,
            by - half_w * ny,
        ];
        let fold = |v: &[f64; 4], f: fn(f64, f64) -> f64| v[1..].iter().fold(v[0], |a, &b| f(a, b));
        // Only cells inside the grid can be marked.
        let x_lo = floor_i64(fold(&xs, fmin) / s).max(self.ix0);
        let x_hi = floor_i64(fold(&xs, fmax) / s).min(self.ix0 + self.width - 1);
        let y_lo = floor_i64(fold(&ys, fmin) / s).max(self.iy0);
        let y_hi = floor_i64(fold(&ys, fmax) / s).min(self.iy0 + self.height - 1);
        let threshold = p.occupied_threshold as f32;
        if x_lo > x_hi {
            return false;
        }
        let w = self.width as usize;
        for iy in y_lo..=y_hi {
            // PERF: the box is clipped to the grid: each row is one slice, scanned for marked
            // cells (few) before any geometry, with no bounds test per cell.
            let start = (iy - self.iy0) as usize * w + (x_lo - self.ix0) as usize;
            let row = &self.cells[start..start + (x_hi - x_lo) as usize + 1];
            for (ix, &c) in (x_lo..).zip(row) {
                if c <= threshold {
                    continue;
                }
                let vx = (ix as f64 + 0.5) * s - r.origin_x;
                let vy = (iy as f64 + 0.5) * s - r.origin_y;
                let along = vx * cos + vy * sin;
                if along <= 0.0 {
                    continue;
                }
                let d = crate::fmath::hypot(vx, vy);
                let lateral = (vy * cos - vx * sin).abs();
                if (d - r.range).abs() <= band && lateral <= along * tan_half + rho {
                    return true;
                }
            }
        }
        false
    }

    /// Adds one sonar reading (see the module docs for the model).
    ///
    /// An invalid reading changes nothing and is returned as the error, so the caller can
    /// report it (once) and go on.
    pub fn integrate(&mut self, r: &SonarReading) -> Result<Integrated, InvalidReading> {
        self.integrate_with(r, CellLoop::Spans, None, None)
    }

    /// [`OccupancyGrid::integrate`] of a reading whose beam width is `beam`'s, with the beam's
    /// trigonometry taken from `beam` (the same updates; a reading of another width is
    /// integrated as `integrate` does).
    pub fn integrate_beam(
        &mut self,
        r: &SonarReading,
        beam: &BeamShape,
    ) -> Result<Integrated, InvalidReading> {
        self.integrate_with(r, CellLoop::Spans, Some(beam), None)
    }

    /// [`OccupancyGrid::integrate_beam`] with the sine and cosine of the beam's axis given as
    /// `axis` = (sin, cos), in place of `r.direction.sin_cos()`: for beams whose axis is
    /// computed by rotation (a pose's heading and a mounting angle). `axis` must be the unit
    /// vector at `r.direction` to within rounding; the beam updates the cells of that axis.
    pub fn integrate_beam_along(
        &mut self,
        r: &SonarReading,
        beam: &BeamShape,
        axis: (f64, f64),
    ) -> Result<Integrated, InvalidReading> {
        self.integrate_with(r, CellLoop::Spans, Some(beam), Some(axis))
    }

    /// [`OccupancyGrid::integrate`] with the previous cell loop, which tests every cell of a
    /// wider box per row: the same updates, kept as the reference for the tests and as the
    /// baseline of the `integrate` benchmark.
    #[doc(hidden)]
    pub fn integrate_row_scan(&mut self, r: &SonarReading) -> Result<Integrated, InvalidReading> {
        self.integrate_with(r, CellLoop::RowScan, None, None)
    }

    fn integrate_with(
        &mut self,
        r: &SonarReading,
        cell_loop: CellLoop,
        beam: Option<&BeamShape>,
        axis: Option<(f64, f64)>,
    ) -> Result<Integrated, InvalidReading> {
        Self::check(r)?;
        let p = &self.params;
        let s = p.cell_size;
        let echo = r.range < r.max_range;
        let half_t = 0.5 * p.hit_thickness;
        let reach = if echo { r.range + half_t } else { r.max_range };
        let (sin, cos) = axis.unwrap_or_else(|| crate::fmath::sin_cos(r.direction));
        // PERF: `tan_arc` is `(0.5 * fov).tan()` for the explained-echo check, which used to
        // compute it (and the axis's sine and cosine) again for every reading.
        // PERF: and `tan_half` with its inverse square, two divisions, once per beam width.
        let own;
        let b = match beam {
            Some(b) if b.fov.to_bits() == r.fov.to_bits() => b,
            _ => {
                own = BeamShape::new(r.fov);
                &own
            }
        };
        let (sin_h, cos_h, tan_arc, tan_half) = (b.sin_h, b.cos_h, b.tan_h, b.tan_ratio);
        // The edge rays at direction ± fov/2, by rotation rather than more trigonometry.
        let (cl, sl) = (cos * cos_h - sin * sin_h, sin * cos_h + cos * sin_h);
        let (cr, sr) = (cos * cos_h + sin * sin_h, sin * cos_h - cos * sin_h);
        let half_cell = 0.5 * s;

        // Bounding box of the cone: the sensor, the two edge rays and the arc's extreme points
        // that lie between them; padded by a cell for the half-cell axis band.
        let (mut bx_lo, mut bx_hi) = (r.origin_x, r.origin_x);
        let (mut by_lo, mut by_hi) = (r.origin_y, r.origin_y);
        let mut add = |ux: f64, uy: f64| {
            let (x, y) = (r.origin_x + reach * ux, r.origin_y + reach * uy);
            // PERF: plain compares, not NaN-aware `f64::min`/`max`: every point is finite (the
            // reading was checked). A zero's sign may differ, which the floor below ignores.
            bx_lo = fmin(bx_lo, x);
            bx_hi = fmax(bx_hi, x);
            by_lo = fmin(by_lo, y);
            by_hi = fmax(by_hi, y);
        };
        add(cl, sl);
        add(cr, sr);
        add(cos, sin);
        for (ux, uy) in [(1.0, 0.0), (0.0, 1.0), (-1.0, 0.0), (0.0, -1.0)] {
            // A world axis within fov/2 of the beam axis.
            if ux * cos + uy * sin >= cos_h {
                add(ux, uy);
            }
        }
        let lo_x = floor_f64(bx_lo / s) - 1.0;
        let hi_x = floor_f64(bx_hi / s) + 1.0;
        let lo_y = floor_f64(by_lo / s) - 1.0;
        let hi_y = floor_f64(by_hi / s) + 1.0;
        let max = p.max_side_cells;
        let limit = crate::grid::CELL_COORD_LIMIT as f64;
        for (lo, hi) in [(lo_x, hi_x), (lo_y, hi_y)] {
            if !(lo.abs() < limit && hi.abs() < limit && hi - lo + 1.0 <= max as f64) {
                return Err(InvalidReading::TooFar { lo, hi, max });
            }
        }
        let (x_lo, x_hi, y_lo, y_hi) = (lo_x as i64, hi_x as i64, lo_y as i64, hi_y as i64);
        // The whole grid, old and new, must stay within the limit too.
        if self.width > 0 {
            let span_x = x_hi.max(self.ix0 + self.width - 1) - x_lo.min(self.ix0) + 1;
            let span_y = y_hi.max(self.iy0 + self.height - 1) - y_lo.min(self.iy0) + 1;
            if span_x > max || span_y > max {
                let (lo, hi) = if span_x > max {
                    (lo_x, hi_x)
                } else {
                    (lo_y, hi_y)
                };
                return Err(InvalidReading::TooFar { lo, hi, max });
            }
        }
        self.ensure(x_lo, y_lo, x_hi, y_hi);

        let p = &self.params;
        // The hit evidence of the reading, spread over the arc: a cell at angle θ from the axis
        // gets `hit_axis · w(θ)` (see the module docs).
        let hit_axis = p.log_odds_hit / (ARC_WEIGHT * r.range * r.fov / s).max(1.0);
        let end_cell = if echo {
            let (ex, ey) = (r.origin_x + r.range * cos, r.origin_y + r.range * sin);
            Some((floor_f64(ex / s) as i64, floor_f64(ey / s) as i64))
        } else {
            None
        };
        let reach2 = reach * reach;
        // Squared distance limits: free before `free2`, in the hit band within [band_lo2, reach2].
        let free_limit = r.range - half_t;
        let free2 = if !echo {
            f64::INFINITY
        } else if free_limit > 0.0 {
            free_limit * free_limit
        } else {
            -1.0
        };
        let cone = Cone {
            ox: r.origin_x,
            oy: r.origin_y,
            s,
            cos,
            sin,
            tan_half,
            half_cell,
            reach2,
            free2,
            band_lo2: if echo { free2.max(0.0) } else { f64::INFINITY },
            inv_tan2: b.inv_tan2,
            hit_axis,
            miss: p.log_odds_miss as f32,
            l_min: p.log_odds_min as f32,
            l_max: p.log_odds_max as f32,
            explained: echo
                && p.explained_echoes
                && r.range >= p.explained_min_range
                && self.arc_explained(r, sin, cos, tan_arc),
            free_below: p.explained_free_below as f32,
            explained_scale: p.explained_hit_scale,
        };
        let mut t = CellBounds {
            ix_min: i64::MAX,
            iy_min: i64::MAX,
            ix_max: i64::MIN,
            iy_max: i64::MIN,
        };
        let (skip_x, skip_y) = end_cell.unwrap_or((i64::MIN, i64::MIN));
        let mut frame = Frame {
            cells: &mut self.cells,
            width: self.width,
            ix0: self.ix0,
            iy0: self.iy0,
        };
        match cell_loop {
            CellLoop::Spans => {
                // PERF: each line's span is solved, not scanned for. Half-planes
                // a·vx + b·vy ≤ c, loosened by `eps` (far above the rounding of the cell test,
                // far below a cell), so that the span holds every cell the exact test below can
                // accept: the hull of the wedge (its two edges) and the axis band (|cross| ≤ half
                // a cell, ahead of the sensor), cut by the reach circle. Each edge is affine in
                // the line index, in cell units, with its constants computed once here.
                let eps = 1e-9 * (1.0 + r.origin_x.abs() + r.origin_y.abs() + reach);
                let planes = [
                    (-sl, cl, 0.0),
                    (sr, -cr, 0.0),
                    (-sin, cos, half_cell),
                    (sin, -cos, half_cell),
                    (-cos, -sin, 0.0),
                ];
                // PERF: a beam closer to the y axis than to the x axis is walked column by
                // column, so that the lines run along the beam: half as many lines on average,
                // each with its square root and span. Every cell gets the same test from the
                // same numbers either way, and each cell is updated at most once per reading,
                // so the updates are the same.
                let steep = sin.abs() > cos.abs();
                let lines = Lines::new(
                    planes,
                    eps,
                    s,
                    reach + eps,
                    (r.origin_x, r.origin_y),
                    [(x_lo, x_hi, bx_lo, bx_hi), (y_lo, y_hi, by_lo, by_hi)],
                    steep,
                );
                // The echo cell, as (its line, its index along the line).
                let (skip_line, skip_at) = if steep {
                    (skip_x, skip_y)
                } else {
                    (skip_y, skip_x)
                };
                lines.walk(|line, w, lo, hi| {
                    let skip = if line == skip_line { skip_at } else { i64::MIN };
                    cone.line(&mut frame, &mut t, steep, line, w, lo, hi, skip);
                });
            }
            CellLoop::RowScan => {
                // PERF: each row only scans the x span allowed by the cone's two edges (moved
                // out by half a cell, which covers the axis band), the sensor's front and the
                // reach circle; the exact test then decides cell by cell, with squared
                // distances (no square root), and the touched bounds are updated once a row.
                // Half-planes a·vx + b·vy ≤ c.
                let planes = [
                    (-sl, cl, half_cell),
                    (sr, -cr, half_cell),
                    (-cos, -sin, 0.0),
                ];
                for iy in y_lo..=y_hi {
                    let vy = (iy as f64 + 0.5) * s - r.origin_y;
                    let w2 = reach2 - vy * vy;
                    if w2 < 0.0 {
                        continue;
                    }
                    let (mut lo, mut hi) = (-w2.sqrt(), w2.sqrt());
                    for &(a, b, c) in &planes {
                        let rhs = c - b * vy;
                        if a > 0.0 {
                            hi = hi.min(rhs / a);
                        } else if a < 0.0 {
                            lo = lo.max(rhs / a);
                        } else if rhs < 0.0 {
                            hi = lo - 1.0;
                        }
                    }
                    if lo > hi {
                        continue;
                    }
                    // One cell of margin each side against rounding; the exact test decides.
                    let ix_lo = x_lo.max(((r.origin_x + lo) / s - 0.5).ceil() as i64 - 1);
                    let ix_hi = x_hi.min(((r.origin_x + hi) / s - 0.5).floor() as i64 + 1);
                    let skip = if iy == skip_y { skip_x } else { i64::MIN };
                    cone.line(&mut frame, &mut t, false, iy, vy, ix_lo, ix_hi, skip);
                }
            }
        }
        if let Some((ix, iy)) = end_cell {
            let i = ((iy - frame.iy0) * frame.width + (ix - frame.ix0)) as usize;
            let c = &mut frame.cells[i];
            let h = if cone.explained && *c < cone.free_below {
                hit_axis * cone.explained_scale
            } else {
                hit_axis
            };
            *c = (*c + h as f32).clamp(cone.l_min, cone.l_max);
            t.ix_min = t.ix_min.min(ix);
            t.ix_max = t.ix_max.max(ix);
            t.iy_min = t.iy_min.min(iy);
            t.iy_max = t.iy_max.max(iy);
        }
        if t.ix_min <= t.ix_max {
            self.touched = Some(match self.touched {
                None => t,
                Some(b) => CellBounds {
                    ix_min: b.ix_min.min(t.ix_min),
                    iy_min: b.iy_min.min(t.iy_min),
                    ix_max: b.ix_max.max(t.ix_max),
                    iy_max: b.iy_max.max(t.iy_max),
                },
            });
        }
        Ok(if echo {
            Integrated::Echo
        } else {
            Integrated::NoEcho
        })
    }
}

/// The trigonometry of a beam width, computed once for the readings that share it (see
/// [`OccupancyGrid::integrate_beam`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BeamShape {
    fov: f64,
    sin_h: f64,
    cos_h: f64,
    /// The tangent of half the width, as `tan` gives it (not `sin_h / cos_h`).
    tan_h: f64,
    /// `sin_h / cos_h`, the tangent of the cone test, and `1 / tan_ratio²`.
    tan_ratio: f64,
    inv_tan2: f64,
}

impl BeamShape {
    /// The shape of beams `fov` radians wide.
    pub fn new(fov: f64) -> Self {
        let (sin_h, cos_h) = crate::fmath::sin_cos(0.5 * fov);
        let tan_ratio = sin_h / cos_h;
        BeamShape {
            fov,
            sin_h,
            cos_h,
            tan_h: crate::fmath::tan(0.5 * fov),
            tan_ratio,
            inv_tan2: 1.0 / (tan_ratio * tan_ratio),
        }
    }
}

/// Which cell loop [`OccupancyGrid::integrate_with`] runs; both make the same updates.
#[derive(Clone, Copy)]
enum CellLoop {
    /// Each row's span from the cone's edges, axis band and reach circle.
    Spans,
    /// The previous loop: a wider box per row, one cell of margin each side.
    RowScan,
}

/// The grid's cells and placement, borrowed for one reading.
struct Frame<'a> {
    cells: &'a mut [f32],
    width: i64,
    ix0: i64,
    iy0: i64,
}

/// The bounds a set of `N` half-planes puts on the cells of each line (a row, or a column for
/// a transposed walk): every half-plane a·u + b·w ≤ c (u along the line and w across it, from
/// the sensor to a cell centre) bounds the cell index along the line from above (a > 0) or
/// below (a < 0) by `k + m·line`. Unused slots hold neutral bounds.
#[derive(Clone, Copy)]
struct LineEdges<const N: usize> {
    /// (k, m) of the lower bounds.
    lower: [(f64, f64); N],
    /// (k, m) of the upper bounds.
    upper: [(f64, f64); N],
}

impl<const N: usize> LineEdges<N> {
    /// The half-planes a·u + b·w ≤ c + eps of a sensor at `o_cell` along the lines and
    /// `o_line` across them, on cells of side s.
    ///
    /// With w = (line + ½)·s − o_line the bound u ≤ (c − b·w)/a becomes, in cell units
    /// ((o_cell + u)/s − ½), affine in the line index. A zero `a` (an edge along the lines) is
    /// taken as a tiny positive one: as c is loosened by `eps`, a line that meets the
    /// half-plane gets a bound far outside the grid box and a line that misses it gets an empty
    /// span.
    fn new(planes: [(f64, f64, f64); N], eps: f64, o_cell: f64, o_line: f64, s: f64) -> Self {
        let mut e = LineEdges {
            lower: [(-1e300, 0.0); N],
            upper: [(1e300, 0.0); N],
        };
        let (mut n_lower, mut n_upper) = (0, 0);
        // PERF: one division per half-plane, by products with reciprocals, where there were
        // three: the bounds move by a few roundings, far less than `eps` loosens them.
        let inv_s = 1.0 / s;
        for (a, b, c) in planes {
            let a = if a == 0.0 { 1e-200 } else { a };
            let inv_a = 1.0 / a;
            let (k0, k1) = ((c + eps) * inv_a, b * inv_a);
            let bound = ((o_cell + k0 + k1 * (o_line - 0.5 * s)) * inv_s - 0.5, -k1);
            if a > 0.0 {
                e.upper[n_upper] = bound;
                n_upper += 1;
            } else {
                e.lower[n_lower] = bound;
                n_lower += 1;
            }
        }
        e
    }

    /// The cell interval [lo, hi] of line `line` inside all the half-planes (empty when
    /// lo > hi).
    #[inline(always)]
    fn span(&self, line: f64) -> (f64, f64) {
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        for &(k, m) in &self.lower {
            lo = fmax(lo, k + m * line);
        }
        for &(k, m) in &self.upper {
            hi = fmin(hi, k + m * line);
        }
        (lo, hi)
    }
}

/// The lines of a cone's cells: rows, or columns with every x and y swapped. The planes are the
/// wedge's two edges then the axis band's three half-planes, as a·u + b·w ≤ c with u along the
/// lines.
struct Lines {
    planes: [(f64, f64, f64); 5],
    eps: f64,
    s: f64,
    /// The sensor's coordinate along the lines and across them.
    o_cell: f64,
    o_line: f64,
    /// The reach, loosened by `eps`.
    reach: f64,
    /// The grid box's line indices and the cone's box across the lines (coordinates).
    line_box: (i64, i64, f64, f64),
    /// The grid box's cell indices along the lines.
    cell_box: (i64, i64),
}

impl Lines {
    /// The rows of a cone, or its columns when `columns`: `planes` as a·vx + b·vy ≤ c, the
    /// sensor at `origin`, and per axis (x, then y) the grid box's cell indices and the cone's
    /// box (coordinates).
    fn new(
        planes: [(f64, f64, f64); 5],
        eps: f64,
        s: f64,
        reach: f64,
        origin: (f64, f64),
        boxes: [(i64, i64, f64, f64); 2],
        columns: bool,
    ) -> Self {
        let [bx, by] = boxes;
        let (planes, (o_cell, o_line), across, along) = if columns {
            (
                planes.map(|(a, b, c)| (b, a, c)),
                (origin.1, origin.0),
                bx,
                by,
            )
        } else {
            (planes, origin, by, bx)
        };
        Lines {
            planes,
            eps,
            s,
            o_cell,
            o_line,
            reach,
            line_box: across,
            cell_box: (along.0, along.1),
        }
    }

    /// Calls `f(line, w, lo, hi)` for every line whose span [lo, hi] of cell indices (within
    /// the grid box) is not empty, `w` being the line centre's offset from the sensor.
    #[inline(always)]
    fn walk(&self, mut f: impl FnMut(i64, f64, i64, i64)) {
        let p = &self.planes;
        let wedge = LineEdges::new([p[0], p[1]], self.eps, self.o_cell, self.o_line, self.s);
        let band = LineEdges::new(
            [p[2], p[3], p[4]],
            self.eps,
            self.o_cell,
            self.o_line,
            self.s,
        );
        let s = self.s;
        let rr2 = self.reach * self.reach;
        let inv_s = 1.0 / s;
        let o_cells = self.o_cell * inv_s - 0.5;
        let (line_lo, line_hi, b_lo, b_hi) = self.line_box;
        let (cell_lo, cell_hi) = self.cell_box;
        // PERF: only the lines whose centre can hold an accepted cell: the cone lies in the box
        // [b_lo, b_hi] and the axis band reaches half a cell beyond the axis, which the box
        // holds; the box lines padded for the grid are two more, which had to work out an empty
        // span.
        let half_cell = 0.5 * s;
        let lo_line = line_lo.max(ceil_i64_not_nan(
            (b_lo - half_cell - self.eps) * inv_s - 0.5,
        ));
        let hi_line = line_hi.min(floor_i64_not_nan(
            (b_hi + half_cell + self.eps) * inv_s - 0.5,
        ));
        #[allow(clippy::range_plus_one)] // PERF: a half-open range loops with less overhead
        for line in lo_line..hi_line + 1 {
            let w = (line as f64 + 0.5) * s - self.o_line;
            let u2 = rr2 - w * w;
            if u2 < 0.0 {
                continue;
            }
            let ur = u2.sqrt() * inv_s;
            let l = line as f64;
            let (wl, wh) = wedge.span(l);
            let (bl, bh) = band.span(l);
            let lo = fmax(fmin(wl, bl), o_cells - ur);
            let hi = fmin(fmax(wh, bh), o_cells + ur);
            // Cells whose centre index lies in [lo, hi] (neither is NaN: the reach circle's
            // bounds are finite).
            let c_lo = cell_lo.max(ceil_i64_not_nan(lo));
            let c_hi = cell_hi.min(floor_i64_not_nan(hi));
            if c_lo <= c_hi {
                f(line, w, c_lo, c_hi);
            }
        }
    }
}

/// The largest `f32` not above `t`, which is not NaN: for every `f32` c, `c > f32_below(t)`
/// exactly when `c as f64 > t` (no `f32` lies strictly between the two).
fn f32_below(t: f64) -> f32 {
    let r = t as f32;
    if r as f64 > t {
        r.next_down()
    } else {
        r
    }
}

/// The larger of two numbers that are not NaN (one `maxsd`).
#[inline(always)]
fn fmax(a: f64, b: f64) -> f64 {
    if a > b {
        a
    } else {
        b
    }
}

/// The smaller of two numbers that are not NaN (one `minsd`).
#[inline(always)]
fn fmin(a: f64, b: f64) -> f64 {
    if a < b {
        a
    } else {
        b
    }
}

/// Per-reading constants of the cell test.
struct Cone {
    ox: f64,
    oy: f64,
    s: f64,
    cos: f64,
    sin: f64,
    tan_half: f64,
    half_cell: f64,
    reach2: f64,
    free2: f64,
    band_lo2: f64,
    inv_tan2: f64,
    hit_axis: f64,
    miss: f32,
    l_min: f32,
    l_max: f32,
    /// The echo is explained by a cell already marked: cells below `free_below` gain no hit.
    explained: bool,
    free_below: f32,
    explained_scale: f64,
}

impl Cone {
    /// The exact cell test and update of cell `c` (offset (vx, vy) from the sensor), given
    /// `along` = vx·cos + vy·sin, `d2` = vx² + vy² and `cross` = ±(vy·cos − vx·sin) (only its
    /// magnitude counts); whether the cell was updated.
    #[inline(always)]
    fn update(&self, c: &mut f32, along: f64, d2: f64, cross: f64) -> bool {
        if along <= 0.0 || d2 > self.reach2 {
            return false;
        }
        let lateral = cross.abs();
        let edge = along * self.tan_half;
        if lateral > edge && lateral > self.half_cell {
            return false;
        }
        let delta = if d2 < self.free2 {
            self.miss
        } else if d2 >= self.band_lo2 {
            let q = lateral / along;
            let w = 1.0 - q * q * self.inv_tan2;
            if w <= 0.0 {
                return false;
            }
            let mut w = w;
            if self.explained && *c < self.free_below {
                w *= self.explained_scale;
                if w <= 0.0 {
                    return false;
                }
            }
            (self.hit_axis * w) as f32
        } else {
            return false;
        };
        // PERF: `f32::clamp` without its check that l_min ≤ l_max (validated with the
        // parameters), which it would repeat for every cell; the same values.
        let v = *c + delta;
        *c = if v < self.l_min {
            self.l_min
        } else if v > self.l_max {
            self.l_max
        } else {
            v
        };
        true
    }

    /// The cell test and update over cells `lo..=hi` of one line, row `line` or, with
    /// `columns`, column `line`, whose centre lies `w` from the sensor across the line (vy for
    /// a row, vx for a column); leaving out cell `skip` (the echo cell, updated on its own).
    ///
    /// With u the offset along the line, a row's cell has along = u·cos + w·sin and
    /// cross = w·cos − u·sin, a column's along = w·cos + u·sin and cross = u·cos − w·sin: the
    /// same products either way, and sums that do not depend on their order; the cross is
    /// taken as u·k − w·k′ for both, which for a row is its negative, of the same magnitude
    /// (the test uses only that).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn line(
        &self,
        frame: &mut Frame<'_>,
        t: &mut CellBounds,
        columns: bool,
        line: i64,
        w: f64,
        lo: i64,
        hi: i64,
        skip: i64,
    ) {
        let (o_u, o_w, k_along, k_cross) = if columns {
            (self.oy, self.ox, self.sin, self.cos)
        } else {
            (self.ox, self.oy, self.cos, self.sin)
        };
        debug_assert_eq!(w, (line as f64 + 0.5) * self.s - o_w);
        let (w_along, w_cross) = (w * k_cross, w * k_along);
        let w2 = w * w;
        // The cell at index i of the line is cells[start + i·stride].
        let (start, stride) = if columns {
            (line - frame.ix0 - frame.iy0 * frame.width, frame.width)
        } else {
            ((line - frame.iy0) * frame.width - frame.ix0, 1)
        };
        let (mut first, mut last) = (i64::MAX, i64::MIN);
        #[allow(clippy::range_plus_one)] // PERF: a half-open range loops with less overhead
        for i in lo..hi + 1 {
            if i == skip {
                continue;
            }
            let u = (i as f64 + 0.5) * self.s - o_u;
            let c = &mut frame.cells[(start + i * stride) as usize];
            if self.update(c, u * k_along + w_along, u * u + w2, u * k_cross - w_cross) {
                // Cells only grow along the line.
                if first == i64::MAX {
                    first = i;
                }
                last = i;
            }
        }
        if first <= last {
            let (x, y) = if columns {
                ((line, line), (first, last))
            } else {
                ((first, last), (line, line))
            };
            t.ix_min = t.ix_min.min(x.0);
            t.ix_max = t.ix_max.max(x.1);
            t.iy_min = t.iy_min.min(y.0);
            t.iy_max = t.iy_max.max(y.1);
        }
    }
}

/// ⌊x⌋ for finite x, without a call to the C library (x86-64 without SSE4.1 has no rounding
/// instruction); x itself when |x| ≥ 2⁵² (already an integer) or x is not finite.
#[inline(always)]
fn floor_f64(x: f64) -> f64 {
    if x.abs() < 4_503_599_627_370_496.0 {
        let t = x as i64 as f64;
        if t > x {
            t - 1.0
        } else {
            t
        }
    } else {
        x
    }
}

/// ⌊x⌋ as an integer, saturating far outside the i64 range (callers clamp to the grid box).
#[inline(always)]
fn floor_i64(x: f64) -> i64 {
    let x = x.clamp(-1e15, 1e15);
    let t = x as i64;
    t - i64::from((t as f64) > x)
}

/// 1.5 · 2⁵²: a number of [−10¹⁵, 10¹⁵] plus this lies in [2⁵², 2⁵³), where the spacing of
/// doubles is 1, so the sum is rounded to an integer and its bits count in units.
const ROUND_SHIFT: f64 = 6_755_399_441_055_744.0;

/// x rounded to the nearest integer, as an integer and as a double, for |x| ≤ 10¹⁵.
#[inline(always)]
fn round_shifted(x: f64) -> (i64, f64) {
    let y = x + ROUND_SHIFT;
    (
        y.to_bits() as i64 - ROUND_SHIFT.to_bits() as i64,
        y - ROUND_SHIFT,
    )
}

/// [`floor_i64`] of a number that is not NaN (the same value).
#[inline(always)]
fn floor_i64_not_nan(x: f64) -> i64 {
    // PERF: plain compares instead of the NaN-aware clamp, and the rounding by the shift
    // instead of the saturating float-to-integer conversion; once per end of every row of
    // every sonar cone.
    let x = fmin(fmax(x, -1e15), 1e15);
    let (n, r) = round_shifted(x);
    n - i64::from(r > x)
}

/// ⌈x⌉ as an integer of a number that is not NaN, saturating at ±10¹⁵ like
/// [`floor_i64_not_nan`].
#[inline(always)]
fn ceil_i64_not_nan(x: f64) -> i64 {
    let x = fmin(fmax(x, -1e15), 1e15);
    let (n, r) = round_shifted(x);
    n + i64::from(r < x)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn grid() -> OccupancyGrid {
        OccupancyGrid::new(OccupancyParams::default()).unwrap()
    }

    fn reading(x: f64, y: f64, direction: f64, range: f64) -> SonarReading {
        SonarReading {
            origin_x: x,
            origin_y: y,
            direction,
            fov: 0.35,
            range,
            min_range: 0.05,
            max_range: 3.0,
        }
    }

    fn all_cells(g: &OccupancyGrid) -> Vec<(i64, i64, f64)> {
        let b = g.bounds().unwrap();
        let mut v = Vec::new();
        for iy in b.iy_min..=b.iy_max {
            for ix in b.ix_min..=b.ix_max {
                v.push((ix, iy, g.log_odds(ix, iy)));
            }
        }
        v
    }

    #[test]
    fn a_wall_seen_repeatedly_is_marked_and_the_space_before_it_cleared() {
        let mut g = grid();
        // A wall along x = 2.0 .. 2.2 (column 10), seen from (0.1, 1.1) looking east.
        for _ in 0..3 {
            assert_eq!(
                g.integrate(&reading(0.1, 1.1, 0.0, 2.0)),
                Ok(Integrated::Echo)
            );
        }
        // The cells on the axis at the range: column 10 row 5 (centre 2.1, 1.1).
        assert!(g.is_obstacle(10, 5));
        assert!((g.log_odds(10, 5) - 1.5).abs() < 1e-6, "clamped at the max");
        // The beam widens: at 2 m, ±0.35 m, so rows 4 and 6 are marked too.
        assert!(g.is_obstacle(10, 4) && g.is_obstacle(10, 6));
        assert!(!g.is_obstacle(10, 9));
        // Cells in front are free, with negative log-odds.
        for ix in 1..9 {
            assert!(g.log_odds(ix, 5) < 0.0, "column {ix}");
        }
        // Behind the wall stays unknown.
        assert_eq!(g.log_odds(12, 5), 0.0);
        let rect = CellRect {
            ix0: 0,
            iy0: 0,
            width: 20,
            height: 20,
        };
        let obstacles: Vec<_> = g.obstacles_in(rect).collect();
        assert!(obstacles.contains(&(10, 5)));
        assert!(obstacles.iter().all(|&(ix, _)| ix == 10 || ix == 9));
    }

    #[test]
    fn a_copy_into_another_grid_is_the_grid_whatever_that_one_held() {
        let mut small = grid();
        small.integrate(&reading(0.1, 1.1, 0.0, 1.0)).unwrap();
        let mut large = grid();
        for k in 0..20 {
            let d = f64::from(k);
            large.integrate(&reading(d, -d, 0.7, 2.0)).unwrap();
        }
        // Into a grid of another size and place, both ways, and into itself as it was.
        for (mut into, from) in [
            (small.clone(), large.clone()),
            (large.clone(), small.clone()),
            (grid(), large.clone()),
        ] {
            into.clone_from(&from);
            assert_eq!(into, from);
            assert_eq!(into.bounds(), from.bounds());
            assert_eq!(all_cells(&into), all_cells(&from));
        }
    }

    #[test]
    fn a_removed_obstacle_is_cleared_by_later_readings() {
        let mut g = grid();
        for _ in 0..10 {
            g.integrate(&reading(0.1, 1.1, 0.0, 1.0)).unwrap();
        }
        assert!(g.is_obstacle(5, 5));
        // The obstacle is gone: now the echo comes from 2.5 m.
        let mut n = 0;
        while g.is_obstacle(5, 5) {
            g.integrate(&reading(0.1, 1.1, 0.0, 2.5)).unwrap();
            n += 1;
            assert!(n < 10, "not cleared after {n} readings");
        }
        assert_eq!(n, 2);
        assert!(g.is_obstacle(13, 5));
    }

    #[test]
    fn max_range_readings_mark_nothing_and_clear_the_cone() {
        let mut g = grid();
        for a in 0..16 {
            let dir = a as f64 * PI / 8.0;
            assert_eq!(
                g.integrate(&reading(0.0, 0.0, dir, 3.0)),
                Ok(Integrated::NoEcho)
            );
            assert_eq!(
                g.integrate(&reading(0.0, 0.0, dir, 7.0)),
                Ok(Integrated::NoEcho)
            );
        }
        let cells = all_cells(&g);
        assert!(cells.iter().all(|&(_, _, l)| l <= 0.0));
        assert!(cells.iter().filter(|c| c.2 < 0.0).count() > 400);
        // Nothing beyond max range was touched.
        let b = g.bounds().unwrap();
        assert!(b.ix_max <= 15 && b.ix_min >= -16 && b.iy_max <= 15 && b.iy_min >= -16);
    }

    #[test]
    fn invalid_readings_are_ignored_and_reported() {
        let mut g = grid();
        let before = g.clone();
        for (range, want) in [
            (f64::NAN, "sonar range NaN is not a distance"),
            (f64::INFINITY, "sonar range inf is not a distance"),
            (f64::NEG_INFINITY, "sonar range -inf is not a distance"),
            (-0.5, "sonar range -0.5 is not a distance"),
            (0.01, "sonar range 0.01 m is below the minimum range 0.05 m"),
        ] {
            let e = g.integrate(&reading(0.0, 0.0, 0.0, range)).unwrap_err();
            assert_eq!(e.to_string(), want);
        }
        let mut bad = reading(0.0, 0.0, 0.0, 1.0);
        bad.fov = 0.0;
        assert!(matches!(
            g.integrate(&bad),
            Err(InvalidReading::Geometry { field: "fov", .. })
        ));
        let far = reading(1e300, 0.0, 0.0, 1.0);
        assert!(matches!(
            g.integrate(&far),
            Err(InvalidReading::TooFar { .. })
        ));
        assert_eq!(g, before);
        assert_eq!(g.bounds(), None);
    }

    #[test]
    fn growth_in_all_four_directions_keeps_earlier_cells() {
        let mut g = grid();
        let mut snapshot: Vec<(i64, i64, f64)> = Vec::new();
        // Walk far east, north, west and south, looking outward, checking earlier cells survive.
        let spots = [
            (0.0, 0.0, 0.0),
            (30.0, 0.0, 0.0),
            (30.0, 40.0, PI / 2.0),
            (-25.0, 40.0, PI),
            (-25.0, -35.0, -PI / 2.0),
            (-3.3, -7.1, -2.5),
        ];
        for (x, y, dir) in spots {
            g.integrate(&reading(x, y, dir, 1.5)).unwrap();
            for &(ix, iy, l) in &snapshot {
                assert_eq!(g.log_odds(ix, iy), l, "cell ({ix},{iy}) changed");
            }
            // The cells seen so far (the cones do not overlap, so none is seen twice).
            snapshot = all_cells(&g).into_iter().filter(|c| c.2 != 0.0).collect();
        }
        let b = g.bounds().unwrap();
        assert!(b.ix_min < -125 && b.ix_max > 155 && b.iy_min < -180 && b.iy_max > 200);
        // The echo at (−25, −36.5) of the fifth reading.
        assert!(g.is_obstacle(-125, -183));
        // The grid limit: a reading that would stretch the grid beyond it is refused.
        let mut small = OccupancyGrid::new(OccupancyParams {
            max_side_cells: 100,
            ..OccupancyParams::default()
        })
        .unwrap();
        small.integrate(&reading(0.0, 0.0, 0.0, 1.0)).unwrap();
        assert!(small.integrate(&reading(15.0, 0.0, 0.0, 1.0)).is_ok());
        assert!(matches!(
            small.integrate(&reading(25.0, 0.0, 0.0, 1.0)),
            Err(InvalidReading::TooFar { max: 100, .. })
        ));
        assert!(small.is_obstacle(5, 0) && small.is_obstacle(80, 0));
    }

    /// The model of the module docs, cell by cell over a generous box: the log-odds change one
    /// reading makes on a fresh grid.
    fn reference_delta(p: &OccupancyParams, r: &SonarReading, ix: i64, iy: i64) -> f64 {
        let s = p.cell_size;
        let echo = r.range < r.max_range;
        let (ex, ey) = (
            r.origin_x + r.range * crate::fmath::cos(r.direction),
            r.origin_y + r.range * crate::fmath::sin(r.direction),
        );
        let hit_axis = p.log_odds_hit / (ARC_WEIGHT * r.range * r.fov / s).max(1.0);
        if echo && ((ex / s).floor() as i64, (ey / s).floor() as i64) == (ix, iy) {
            return hit_axis;
        }
        let (vx, vy) = (
            (ix as f64 + 0.5) * s - r.origin_x,
            (iy as f64 + 0.5) * s - r.origin_y,
        );
        let d = crate::fmath::hypot(vx, vy);
        let off_axis = crate::geom::wrap_angle(crate::fmath::atan2(vy, vx) - r.direction).abs();
        let lateral = d * crate::fmath::sin(off_axis);
        let ahead = off_axis < std::f64::consts::FRAC_PI_2;
        if !(ahead && (off_axis <= 0.5 * r.fov || lateral <= 0.5 * s)) {
            return 0.0;
        }
        let half_t = 0.5 * p.hit_thickness;
        if !echo {
            return if d <= r.max_range {
                p.log_odds_miss
            } else {
                0.0
            };
        }
        if d < r.range - half_t {
            p.log_odds_miss
        } else if (d - r.range).abs() <= half_t {
            let q = crate::fmath::tan(off_axis) / crate::fmath::tan(0.5 * r.fov);
            hit_axis * (1.0 - q * q).max(0.0)
        } else {
            0.0
        }
    }

    #[test]
    fn integrate_matches_the_cell_by_cell_model() {
        let p = OccupancyParams::default();
        let mut rng = crate::rng::Rng::new(7);
        let mut mismatches = 0;
        let mut changed = 0;
        for _ in 0..300 {
            let r = SonarReading {
                origin_x: rng.range(-3.0, 3.0),
                origin_y: rng.range(-3.0, 3.0),
                direction: rng.range(-4.0, 4.0),
                fov: rng.range(0.01, 1.2),
                range: rng.range(0.05, 3.5),
                min_range: 0.05,
                max_range: 3.0,
            };
            let mut g = grid();
            g.integrate(&r).unwrap();
            let (cx, cy) = g.cell_of(r.origin_x, r.origin_y);
            for iy in cy - 20..=cy + 20 {
                for ix in cx - 20..=cx + 20 {
                    let want = reference_delta(&p, &r, ix, iy);
                    let got = g.log_odds(ix, iy);
                    changed += usize::from(got != 0.0);
                    // Cells right on a boundary may fall either way between the two formulas.
                    if (got - want as f32 as f64).abs() > 1e-6 {
                        mismatches += 1;
                    }
                }
            }
        }
        assert!(changed > 10_000, "{changed}");
        assert!(mismatches <= 3, "{mismatches} cells differ from the model");
    }

    #[test]
    fn span_loop_makes_the_same_updates_as_the_row_scan() {
        // Bit-identical grids (cells, placement and touched bounds) after the same readings,
        // over random poses, beams, ranges, cell sizes and hit bands, far from the origin too.
        let mut rng = crate::rng::Rng::new(11);
        for case in 0..400 {
            let p = OccupancyParams {
                cell_size: [0.2, 0.2, 0.05, 0.5, 0.13][case % 5],
                hit_thickness: [0.2, 0.0, 0.4, 0.05][case % 4],
                ..OccupancyParams::default()
            };
            let (mut fast, mut slow) = (
                OccupancyGrid::new(p.clone()).unwrap(),
                OccupancyGrid::new(p).unwrap(),
            );
            let far = if case % 7 == 0 { 300.0 } else { 0.0 };
            for _ in 0..8 {
                let r = SonarReading {
                    origin_x: far + rng.range(-3.0, 3.0),
                    origin_y: -far + rng.range(-3.0, 3.0),
                    direction: [rng.range(-4.0, 4.0), 0.0, FRAC_PI_2, -PI, 0.25 * PI][case % 5],
                    fov: [rng.range(0.01, 1.2), 0.26, 0.35, 3.0, 1e-4][(case / 5) % 5],
                    range: [rng.range(0.05, 3.5), 3.0, 0.05, 1.0][(case / 3) % 4],
                    min_range: 0.05,
                    max_range: 3.0,
                };
                assert_eq!(fast.integrate(&r), slow.integrate_row_scan(&r), "{r:?}");
                assert!(fast == slow, "case {case}: grids differ after {r:?}");
            }
        }
    }

    #[test]
    fn a_rotated_axis_updates_the_cells_of_the_beam_direction() {
        // The navigator gives each beam the axis of its pose and mounting by rotation; over a
        // ring of 16 sonars on random poses, the grids match those of the direction's sin_cos.
        let mut rng = crate::rng::Rng::new(5);
        let p = OccupancyParams::default();
        let beam = BeamShape::new(0.26);
        let (mut rotated, mut direct) = (
            OccupancyGrid::new(p.clone()).unwrap(),
            OccupancyGrid::new(p).unwrap(),
        );
        for _ in 0..300 {
            let pose = crate::geom::Pose::new(
                rng.range(-5.0, 5.0),
                rng.range(-5.0, 5.0),
                rng.range(-PI, PI),
            );
            let frame = pose.frame();
            for k in 0..16 {
                let m = k as f64 * PI / 8.0;
                let r = SonarReading {
                    origin_x: pose.x,
                    origin_y: pose.y,
                    direction: pose.theta + m,
                    fov: 0.26,
                    range: rng.range(0.05, 3.5),
                    min_range: 0.05,
                    max_range: 3.0,
                };
                let axis = frame.rotate(crate::fmath::cos(m), crate::fmath::sin(m));
                assert_eq!(
                    rotated.integrate_beam_along(&r, &beam, axis),
                    direct.integrate_beam(&r, &beam),
                    "{r:?}"
                );
            }
        }
        assert!(rotated == direct);
    }

    /// ⌈x⌉ as an integer, saturating far outside the i64 range: the general form of
    /// `ceil_i64_not_nan` (the row loop's before it), kept as its reference.
    fn ceil_i64(x: f64) -> i64 {
        let x = x.clamp(-1e15, 1e15);
        let t = x as i64;
        t + i64::from((t as f64) < x)
    }

    #[test]
    fn floor_and_ceil_without_nan_match_the_general_ones() {
        let mut rng = crate::rng::Rng::new(23);
        let mut xs = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.0,
            -1.0,
            2.5,
            -2.5,
            1e15,
            -1e15,
            1e15 + 0.5,
            -1e15 - 0.5,
            9.99e14 + 0.25,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            4_503_599_627_370_496.0,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        for _ in 0..20_000 {
            let scale = [1.0, 1e3, 1e9, 1e14, 1e16][rng.below(5) as usize];
            xs.push(rng.range(-scale, scale));
            let n = rng.range(-1e6, 1e6).round();
            xs.extend([n, n + 1e-9, n - 1e-9, n + 0.5, n - 0.5]);
        }
        for x in xs {
            assert_eq!(floor_i64_not_nan(x), floor_i64(x), "floor {x:e}");
            assert_eq!(ceil_i64_not_nan(x), ceil_i64(x), "ceil {x:e}");
        }
    }

    #[test]
    fn a_shared_beam_shape_makes_the_same_updates() {
        let mut rng = crate::rng::Rng::new(17);
        let beam = BeamShape::new(0.35);
        let (mut shared, mut plain) = (grid(), grid());
        for k in 0..300 {
            // Every fifth reading has another width: it must not take the shared shape's.
            let fov = if k % 5 == 0 {
                rng.range(0.01, 1.2)
            } else {
                0.35
            };
            let r = SonarReading {
                fov,
                ..reading(
                    rng.range(-3.0, 3.0),
                    rng.range(-3.0, 3.0),
                    rng.range(-4.0, 4.0),
                    rng.range(0.0, 3.5),
                )
            };
            assert_eq!(
                shared.integrate_beam(&r, &beam),
                plain.integrate(&r),
                "{r:?}"
            );
            assert!(shared == plain, "grids differ after {r:?}");
        }
    }

    #[test]
    fn a_single_oblique_reading_does_not_mark_the_edges_of_a_wide_arc() {
        let mut g = grid();
        // 2.5 m at 20°: the arc is about 4.4 cells long.
        g.integrate(&reading(0.1, 1.1, 0.35, 2.5)).unwrap();
        let cells = all_cells(&g);
        let evidence = cells.iter().filter(|c| c.2 > 0.0).count();
        let marked: Vec<_> = cells.iter().filter(|c| c.2 > 0.5).collect();
        assert!(
            evidence >= 3,
            "the evidence is spread over the arc: {evidence}"
        );
        assert!(marked.len() <= 1, "{marked:?}");
        // The cells at the arc's ends, about fov/2 off the axis, hold little evidence.
        for a in [0.35 - 0.16, 0.35 + 0.16] {
            let (ix, iy) = g.cell_of(
                0.1 + 2.5 * crate::fmath::cos(a),
                1.1 + 2.5 * crate::fmath::sin(a),
            );
            assert!(!g.is_obstacle(ix, iy), "({ix},{iy})");
            assert!(
                g.log_odds(ix, iy) < 0.25,
                "({ix},{iy}) {}",
                g.log_odds(ix, iy)
            );
        }
    }

    #[test]
    fn two_readings_from_different_poses_mark_the_point_both_see() {
        let wide = |x: f64, y: f64, dir: f64| SonarReading {
            fov: 0.5,
            ..reading(x, y, dir, 2.5)
        };
        // Both beams have their echo at (2.1, 1.1), the centre of cell (10, 5).
        let (px, py) = (2.1, 1.1);
        let a = wide(px - 2.5, py, 0.0);
        let b = wide(
            px - 2.5 * crate::fmath::cos(1.2),
            py - 2.5 * crate::fmath::sin(1.2),
            1.2,
        );
        for r in [a, b] {
            let mut g = grid();
            g.integrate(&r).unwrap();
            assert!(g.log_odds(10, 5) > 0.0 && !g.is_obstacle(10, 5));
        }
        let mut g = grid();
        g.integrate(&a).unwrap();
        g.integrate(&b).unwrap();
        assert!(g.is_obstacle(10, 5));
        // Where only one arc lies, nothing is marked.
        let rect = CellRect {
            ix0: -20,
            iy0: -20,
            width: 40,
            height: 40,
        };
        assert_eq!(g.obstacles_in(rect).collect::<Vec<_>>(), vec![(10, 5)]);
    }

    #[test]
    fn cells_far_outside_the_grid_are_unknown() {
        let mut g = grid();
        g.integrate(&reading(-40.0, 70.0, 0.3, 1.0)).unwrap();
        let b = g.bounds().unwrap();
        assert!(g.is_obstacle(-196, 351), "the echo cell is inside");
        for (ix, iy) in [
            (i64::MIN, i64::MIN),
            (i64::MAX, i64::MAX),
            (i64::MIN, b.iy_min),
            (b.ix_min, i64::MAX),
            (b.ix_min - 1_000_000, b.iy_min),
            (b.ix_max, b.iy_max + (1 << 40)),
        ] {
            assert_eq!(g.log_odds(ix, iy), 0.0, "({ix}, {iy})");
            assert!(!g.is_obstacle(ix, iy));
        }
    }

    #[test]
    fn an_echo_explained_by_a_marked_cell_does_not_mark_a_cell_seen_through() {
        // Any miss evidence counts as seen through here, and every echo may be explained.
        let with = |explained_echoes| {
            OccupancyGrid::new(OccupancyParams {
                explained_echoes,
                explained_free_below: 0.0,
                explained_min_range: 0.0,
                ..OccupancyParams::default()
            })
            .unwrap()
        };
        let narrow = |y: f64, range: f64| SonarReading {
            fov: 0.1,
            ..reading(1.1, y, 0.0, range)
        };
        // A beam that grazes the marked cell (10, 5) (centre (2.1, 1.1)) with its echo on its
        // axis in cell (10, 6), the first cell of a gap.
        let grazing = SonarReading {
            fov: 0.26,
            ..reading(1.1, 1.3, 0.0, 1.0)
        };
        let mut results = Vec::new();
        for on in [false, true] {
            let mut g = with(on);
            // The edge of the gap, marked head-on.
            g.integrate(&narrow(1.1, 1.0)).unwrap();
            assert!(g.is_obstacle(10, 5));
            // A beam through the gap saw (10, 6) free.
            g.integrate(&narrow(1.3, 3.0)).unwrap();
            assert!(g.log_odds(10, 6) < 0.0);
            g.integrate(&grazing).unwrap();
            assert!(g.is_obstacle(10, 5));
            results.push(g.is_obstacle(10, 6));
        }
        assert_eq!(results, vec![true, false], "marked without, free with");
        // A cell never seen through is still marked by an explained echo.
        let mut g = with(true);
        g.integrate(&narrow(1.1, 1.0)).unwrap();
        g.integrate(&grazing).unwrap();
        assert!(g.is_obstacle(10, 6));
        // On by default.
        assert!(OccupancyParams::default().explained_echoes);
    }

    #[test]
    fn by_default_a_cell_counts_as_seen_through_after_more_than_two_misses() {
        let narrow = |y: f64, range: f64| SonarReading {
            fov: 0.1,
            ..reading(1.1, y, 0.0, range)
        };
        let grazing = SonarReading {
            fov: 0.26,
            ..reading(1.1, 1.3, 0.0, 1.0)
        };
        // As in the test above, with the defaults: the gap's edge (10, 5) marked, then the gap's
        // cell (10, 6) seen through `through` times; what the grazing echo adds to it.
        let hit_from_grazing = |through: usize| {
            let mut g = OccupancyGrid::new(OccupancyParams::default()).unwrap();
            g.integrate(&narrow(1.1, 1.0)).unwrap();
            for _ in 0..through {
                g.integrate(&narrow(1.3, 3.0)).unwrap();
            }
            let before = g.log_odds(10, 6);
            g.integrate(&grazing).unwrap();
            (g.log_odds(10, 6) - before, g.is_obstacle(10, 6))
        };
        let hit = OccupancyParams::default().log_odds_hit;
        assert_eq!(
            hit_from_grazing(1),
            (hit, true),
            "seen through once: marked"
        );
        assert_eq!(
            hit_from_grazing(2).0,
            hit,
            "at -1.0, not below: not explained"
        );
        assert_eq!(hit_from_grazing(3), (0.0, false), "below -1.0: explained");
    }

    #[test]
    fn bad_explained_echo_params_name_the_field() {
        for (p, key) in [
            (
                OccupancyParams {
                    explained_free_below: 0.5,
                    ..OccupancyParams::default()
                },
                "explained_free_below",
            ),
            (
                OccupancyParams {
                    explained_hit_scale: f64::NAN,
                    ..OccupancyParams::default()
                },
                "explained_hit_scale",
            ),
            (
                OccupancyParams {
                    explained_min_range: -1.0,
                    ..OccupancyParams::default()
                },
                "explained_min_range",
            ),
        ] {
            assert_eq!(p.validate().unwrap_err().key, key);
        }
    }

    #[test]
    fn narrow_beams_still_mark_the_echo_cell() {
        let mut g = grid();
        let mut r = reading(0.05, 0.05, 0.7, 0.9);
        r.fov = 1e-4;
        g.integrate(&r).unwrap();
        let (ex, ey) = g.cell_of(
            0.05 + 0.9 * crate::fmath::cos(0.7f64),
            0.05 + 0.9 * crate::fmath::sin(0.7f64),
        );
        assert!(g.is_obstacle(ex, ey));
    }

    #[test]
    fn f32_below_compares_as_the_f64_threshold() {
        let mut rng = crate::rng::Rng::new(29);
        let mut ts = vec![
            0.5, -2.0, 1.5, 0.1, 0.3, -0.0, 0.0, 1e300, -1e300, 1e-45, -1e-45,
        ];
        ts.extend((0..200).map(|_| rng.range(-3.0, 3.0)));
        for t in ts {
            let b = f32_below(t);
            assert!(b as f64 <= t, "{t}");
            for c in [
                b,
                b.next_up(),
                b.next_down(),
                b.next_up().next_up(),
                0.0,
                -0.0,
            ] {
                assert_eq!(c > b, c as f64 > t, "{c} against {t}");
            }
        }
    }

    #[test]
    fn for_each_obstacle_in_lists_what_obstacles_in_lists() {
        let mut rng = crate::rng::Rng::new(5);
        let mut g = grid();
        let rect = |ix0, iy0, width, height| CellRect {
            ix0,
            iy0,
            width,
            height,
        };
        let listed = |g: &OccupancyGrid, r: CellRect| {
            let mut v = Vec::new();
            g.for_each_obstacle_in(r, |ix, iy| v.push((ix, iy)));
            v
        };
        // An empty grid has no obstacle anywhere.
        assert!(listed(&g, rect(-5, -5, 10, 10)).is_empty());
        for _ in 0..60 {
            let r = SonarReading {
                origin_x: rng.range(-2.0, 2.0),
                origin_y: rng.range(-2.0, 2.0),
                direction: rng.range(-4.0, 4.0),
                ..reading(0.0, 0.0, 0.0, rng.range(0.2, 2.0))
            };
            g.integrate(&r).unwrap();
            // Rectangles inside, across and outside the grid, and empty ones.
            for _ in 0..10 {
                let r = rect(
                    rng.range(-40.0, 30.0) as i64,
                    rng.range(-40.0, 30.0) as i64,
                    rng.range(0.0, 40.0) as usize,
                    rng.range(0.0, 40.0) as usize,
                );
                let want: Vec<_> = g.obstacles_in(r).collect();
                assert_eq!(listed(&g, r), want, "{r:?}");
            }
        }
        let all = rect(-1000, -1000, 2000, 2000);
        assert!(!listed(&g, all).is_empty());
        assert_eq!(listed(&g, all), g.obstacles_in(all).collect::<Vec<_>>());
    }

    #[test]
    fn bad_params_name_the_field() {
        let p = OccupancyParams {
            log_odds_miss: 0.3,
            ..OccupancyParams::default()
        };
        assert_eq!(
            OccupancyGrid::new(p).unwrap_err().to_string(),
            "invalid occupancy parameter log_odds_miss = 0.3: must be finite and negative"
        );
        let p = OccupancyParams {
            occupied_threshold: 3.0,
            ..OccupancyParams::default()
        };
        assert_eq!(p.validate().unwrap_err().key, "occupied_threshold");
        for n in [0, MAX_SIDE_CELLS + 1, i64::MAX] {
            let p = OccupancyParams {
                max_side_cells: n,
                ..OccupancyParams::default()
            };
            let e = p.validate().unwrap_err();
            assert_eq!(e.key, "max_side_cells", "{n}");
            assert!(e.expected.contains(&MAX_SIDE_CELLS.to_string()), "{e}");
        }
        let text = toml::to_string(&OccupancyParams::default()).unwrap();
        assert_eq!(
            toml::from_str::<OccupancyParams>(&text).unwrap(),
            OccupancyParams::default()
        );
        assert!(toml::from_str::<OccupancyParams>("cellsize = 1.0")
            .unwrap_err()
            .to_string()
            .contains("cellsize"));
    }
}
