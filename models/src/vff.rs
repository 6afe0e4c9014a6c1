//! The baseline the paper compares against: Borenstein and Koren's Virtual Force Field (VFF).
//!
//! Source: J. Borenstein and Y. Koren, "Real-time obstacle avoidance for fast mobile robots",
//! IEEE Trans. Systems, Man, and Cybernetics 19(5), 1989, pp. 1179–1187. The method, as built
//! here:
//!
//! 1. **Histogramic certainty grid.** A grid of certainty values C ∈ [0, `c_max`] over global
//!    cells of `cell_size` (10 cm in the paper). For every valid sonar reading only the cell on
//!    the beam's *axis* at the measured range is incremented (by `increment`, up to `c_max`),
//!    however wide the beam: repeated readings from a moving robot make a histogram whose high
//!    cells are the obstacles. Cells on the axis in front of the echo are decremented (by
//!    `decrement`, down to 0), and so is the whole axis up to `clear_range` when a sonar reads no
//!    echo. The +3 / −1 / 15 values are those of the histogramic in-motion mapping that the same
//!    authors published for VFF's successor (Borenstein and Koren, "The vector field histogram",
//!    IEEE Trans. Robotics and Automation 7(3), 1991, §II.A); the 1989 paper increments by 1.
//! 2. **Active window.** Only the `window_cells` × `window_cells` square of cells centred on the
//!    robot's cell acts on it (33 × 33 in the paper, 3.3 m at 10 cm).
//! 3. **Repulsion.** Every active cell (i, j) with C > 0 pushes the robot away from itself with
//!    F_ij = F_cr · C_ij / d^x · (p_robot − p_cell) / d, where d is the distance between the
//!    robot's centre and the cell's centre and x = `distance_exponent` (the paper writes d^x and
//!    uses x = 2). Cells nearer than half a cell count at d = half a cell. F_r = Σ F_ij.
//! 4. **Attraction.** F_t = F_ct · (p_target − p_robot) / |p_target − p_robot|: a constant
//!    magnitude toward the target.
//! 5. **Steering.** R = F_t + F_r; its direction δ is the desired heading. The commanded turn
//!    rate is Ω = K_s · (δ ⊖ θ) (⊖ the shortest signed angle, K_s = `steering_gain`), limited to
//!    what the wheels can do, and passed through a first-order low-pass filter of time constant
//!    `filter_time_constant` (the paper low-pass filters the steering command against the
//!    oscillation the forces cause in narrow passages).
//! 6. **Speed.** The forward speed is v = v_max · (1 − min(1, |F_r| / `slow_force`)) ·
//!    max(0, cos(δ ⊖ θ)): slower as the repulsion grows (near obstacles) and as the steering error
//!    grows, zero (turning in place) when the resultant points behind the robot. The paper
//!    reduces the speed with the repulsive force; the cosine factor is ours, so that a
//!    differential-drive robot turns before it drives away from a wall.
//!
//! The outputs are the navigator's: wheel rim speeds left = v − ω·b/2, right = v + ω·b/2 (b the
//! wheel base, limited as in [`crate::navigator::mix`]), `phi` = δ ⊖ θ, `delta_omega` = ω·b/2,
//! `speed` = v. VFF has no trap detection: the goal is reached within `goal.tolerance`, and the
//! navigator's no-progress timeout (`traps.no_progress_time`, `traps.progress_distance` on the
//! straight distance to the goal) ends a run that no longer comes nearer.
//!
//! The force constants are not given as numbers in the paper (they depend on the robot, its
//! sonars and the grid); the defaults below were chosen once, by a coarse sweep (F_ct ∈ {40, 100,
//! 200, 400, 600, 800, 1500}, `slow_force` ∈ {400, 1500, 4000}, K_s ∈ {2.5, 5}) over the `paper`,
//! `corridor` and `clutter` 1–5 worlds and the three BARN arenas in `tests/data/barn`, for the
//! most arrivals without a collision, and left alone for every other world. With them a wall
//! cell of full certainty 0.8 m away pushes with 23 units, so about 25 such cells balance the
//! attraction: weaker attraction left the robot circling in front of the first wall it saw,
//! stronger attraction drove it into the cylinders of the BARN arenas.

use crate::geom::{wrap_angle, Pose};
use crate::navigator::{first_invalid, mix, NavOutputs, NavState, TrapReason};
use crate::text::Num;
use serde::{Deserialize, Serialize};

/// Parameters of the VFF baseline (`[vff]` in the configuration).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VffParams {
    /// Side of a certainty-grid cell, m (default 0.1, as in the paper).
    pub cell_size: f64,
    /// Side of the active window in cells, odd (default 33, as in the paper).
    pub window_cells: usize,
    /// Certainty added to the on-axis cell at an echo's range (default 3).
    pub increment: u8,
    /// Certainty taken from each on-axis cell in front of an echo (default 1).
    pub decrement: u8,
    /// Largest certainty value (default 15).
    pub c_max: u8,
    /// Repulsive force constant F_cr, force units · m^x per certainty unit (default 1.0).
    pub f_cr: f64,
    /// Attractive force magnitude F_ct, force units (default 600).
    pub f_ct: f64,
    /// Exponent x of the distance in the repulsion F_cr·C/d^x (default 2, as in the paper).
    pub distance_exponent: f64,
    /// Steering gain K_s, 1/s (default 2.5).
    pub steering_gain: f64,
    /// Time constant of the low-pass filter on the turn rate, s (default 0.2).
    pub filter_time_constant: f64,
    /// Repulsive force magnitude at which the forward speed reaches zero, force units
    /// (default 1500).
    pub slow_force: f64,
    /// A sonar with no echo clears its axis up to this range, m (default 2.0).
    pub clear_range: f64,
}

impl Default for VffParams {
    fn default() -> Self {
        VffParams {
            cell_size: 0.1,
            window_cells: 33,
            increment: 3,
            decrement: 1,
            c_max: 15,
            f_cr: 1.0,
            f_ct: 600.0,
            distance_exponent: 2.0,
            steering_gain: 2.5,
            filter_time_constant: 0.2,
            slow_force: 1500.0,
            clear_range: 2.0,
        }
    }
}

impl VffParams {
    /// Checks every field; the error names the first bad key.
    pub fn validate(&self) -> Result<(), String> {
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("vff.{key} must be positive (got {})", Num(v)))
            }
        };
        positive("cell_size", self.cell_size)?;
        if self.window_cells & 1 == 0 || !(3..=201).contains(&self.window_cells) {
            return Err(format!(
                "vff.window_cells must be odd and in [3, 201] (got {})",
                self.window_cells
            ));
        }
        if self.c_max == 0 {
            return Err("vff.c_max must be at least 1 (got 0)".into());
        }
        if self.increment == 0 {
            return Err("vff.increment must be at least 1 (got 0)".into());
        }
        positive("f_cr", self.f_cr)?;
        positive("f_ct", self.f_ct)?;
        if !(self.distance_exponent.is_finite() && self.distance_exponent >= 0.0) {
            return Err(format!(
                "vff.distance_exponent must be non-negative (got {})",
                Num(self.distance_exponent)
            ));
        }
        positive("steering_gain", self.steering_gain)?;
        if !(self.filter_time_constant.is_finite() && self.filter_time_constant >= 0.0) {
            return Err(format!(
                "vff.filter_time_constant must be non-negative (got {})",
                Num(self.filter_time_constant)
            ));
        }
        positive("slow_force", self.slow_force)?;
        positive("clear_range", self.clear_range)?;
        Ok(())
    }
}

/// How many cells the certainty grid grows by at least when a reading falls outside it.
const GROW_CHUNK: i64 = 64;

/// The histogramic certainty grid: a dense array over global cells (ix, iy) = (⌊x/s⌋, ⌊y/s⌋)
/// with an origin offset, grown on demand; cells never touched hold 0.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CertaintyGrid {
    cell_size: f64,
    ix0: i64,
    iy0: i64,
    width: i64,
    height: i64,
    cells: Vec<u8>,
}

impl CertaintyGrid {
    /// An empty grid of cells of `cell_size` m.
    pub fn new(cell_size: f64) -> Self {
        CertaintyGrid {
            cell_size,
            ix0: 0,
            iy0: 0,
            width: 0,
            height: 0,
            cells: Vec::new(),
        }
    }

    /// Whether the grid holds together as the method leaves it: cells of the configured size,
    /// its size within `max` cells a side and matching its cells, its origin within
    /// [`crate::grid::CELL_COORD_LIMIT`]. For a grid read back from a snapshot.
    pub fn check_consistent(&self, cell_size: f64, max: i64) -> Result<(), String> {
        let (w, h) = (self.width, self.height);
        if self.cell_size.to_bits() != cell_size.to_bits() {
            return Err(format!(
                "VFF cells of {} m, not the configured {cell_size} m",
                self.cell_size
            ));
        }
        let limit = crate::grid::CELL_COORD_LIMIT.unsigned_abs();
        if !((w == 0) == (h == 0) && (0..=max).contains(&w) && (0..=max).contains(&h))
            || self.ix0.unsigned_abs() >= limit
            || self.iy0.unsigned_abs() >= limit
            || self.cells.len() as i64 != w * h
        {
            return Err(format!(
                "a VFF grid of {w} × {h} cells at ({}, {}) holding {} values",
                self.ix0,
                self.iy0,
                self.cells.len()
            ));
        }
        Ok(())
    }

    /// The cell that holds the point (x, y).
    pub fn cell_of(&self, x: f64, y: f64) -> (i64, i64) {
        (
            (x / self.cell_size).floor() as i64,
            (y / self.cell_size).floor() as i64,
        )
    }

    /// The centre of cell (ix, iy), m.
    pub fn center(&self, ix: i64, iy: i64) -> (f64, f64) {
        (
            (ix as f64 + 0.5) * self.cell_size,
            (iy as f64 + 0.5) * self.cell_size,
        )
    }

    /// The certainty of cell (ix, iy) (0 for cells never touched).
    pub fn get(&self, ix: i64, iy: i64) -> u8 {
        // One unsigned compare per axis; a far cell's difference wraps far above the size (the
        // grid stays within `CELL_COORD_LIMIT`, see `fits`).
        let (cx, cy) = (
            ix.wrapping_sub(self.ix0) as u64,
            iy.wrapping_sub(self.iy0) as u64,
        );
        if cx >= self.width as u64 || cy >= self.height as u64 {
            return 0;
        }
        self.cells[(cy * self.width as u64 + cx) as usize]
    }

    /// Whether the grid, grown to hold the cells of the box [lo, hi] (inclusive, each corner
    /// (ix, iy)) with its growth margin, would still span at most `max` cells in x and y, with
    /// every cell within [`crate::grid::CELL_COORD_LIMIT`].
    pub fn fits(&self, lo: (i64, i64), hi: (i64, i64), max: i64) -> bool {
        // Cells of far points saturate at the ends of i64; spans are taken in i128.
        let chunk = GROW_CHUNK as i128;
        let span = |lo: i64, hi: i64, g0: i64, n: i64| {
            let (mut a, mut b) = (lo as i128 - chunk, hi as i128 + chunk);
            if n > 0 {
                a = a.min(g0 as i128);
                b = b.max(g0 as i128 + n as i128);
            }
            b - a
        };
        let near = |v: i64| v.unsigned_abs() < crate::grid::CELL_COORD_LIMIT as u64;
        near(lo.0)
            && near(lo.1)
            && near(hi.0)
            && near(hi.1)
            && span(lo.0, hi.0, self.ix0, self.width) <= max as i128
            && span(lo.1, hi.1, self.iy0, self.height) <= max as i128
    }

    /// Sets the certainty of cell (ix, iy).
    pub fn set(&mut self, ix: i64, iy: i64, value: u8) {
        let i = self.index_growing(ix, iy);
        self.cells[i] = value;
    }

    fn index_growing(&mut self, ix: i64, iy: i64) -> usize {
        let inside =
            |g: &Self| ix >= g.ix0 && iy >= g.iy0 && ix < g.ix0 + g.width && iy < g.iy0 + g.height;
        if !inside(self) {
            let (nx0, ny0, nx1, ny1) = if self.width == 0 {
                (
                    ix - GROW_CHUNK / 2,
                    iy - GROW_CHUNK / 2,
                    ix + GROW_CHUNK / 2,
                    iy + GROW_CHUNK / 2,
                )
            } else {
                (
                    self.ix0.min(ix - GROW_CHUNK),
                    self.iy0.min(iy - GROW_CHUNK),
                    (self.ix0 + self.width).max(ix + GROW_CHUNK),
                    (self.iy0 + self.height).max(iy + GROW_CHUNK),
                )
            };
            let (nw, nh) = (nx1 - nx0, ny1 - ny0);
            let mut cells = vec![0u8; (nw * nh) as usize];
            for cy in 0..self.height {
                for cx in 0..self.width {
                    let (gx, gy) = (self.ix0 + cx, self.iy0 + cy);
                    cells[((gy - ny0) * nw + (gx - nx0)) as usize] =
                        self.cells[(cy * self.width + cx) as usize];
                }
            }
            *self = CertaintyGrid {
                cell_size: self.cell_size,
                ix0: nx0,
                iy0: ny0,
                width: nw,
                height: nh,
                cells,
            };
        }
        ((iy - self.iy0) * self.width + (ix - self.ix0)) as usize
    }

    /// Adds `delta` to a cell, saturating at 0 and `c_max`.
    fn bump(&mut self, ix: i64, iy: i64, delta: i16, c_max: u8) {
        let i = self.index_growing(ix, iy);
        let v = (self.cells[i] as i16 + delta).clamp(0, c_max as i16);
        self.cells[i] = v as u8;
    }
}

/// The forces acting on the robot at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Forces {
    /// Attraction toward the target, F_t.
    pub attractive: (f64, f64),
    /// Sum of the repulsions of the active cells, F_r.
    pub repulsive: (f64, f64),
    /// R = F_t + F_r.
    pub resultant: (f64, f64),
}

/// What the VFF method carries from step to step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VffState {
    grid: CertaintyGrid,
    /// The low-pass filtered turn rate, rad/s.
    omega: f64,
    goal: Option<(f64, f64)>,
    state: NavState,
    best_distance: f64,
    best_time: f64,
    invalid_seen: u64,
}

/// Everything VFF takes from the navigator's configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct VffSetup {
    /// The method's own parameters.
    pub params: VffParams,
    /// Wheel base, m.
    pub wheel_base: f64,
    /// Largest wheel rim speed, m/s.
    pub max_wheel_speed: f64,
    /// The sonar ring.
    pub sonar: crate::config::SonarParams,
    /// Goal tolerance, m.
    pub goal_tolerance: f64,
    /// Time without progress after which the run is trapped, s.
    pub no_progress_time: f64,
    /// Progress is a gain of at least this much, m.
    pub progress_distance: f64,
    /// Largest number of cells the certainty grid may span in x or in y (the occupancy grid's
    /// `max_side_cells`): a reading that would grow it further is ignored and counted invalid.
    pub max_side_cells: i64,
}

impl VffSetup {
    /// The setup for a (validated) navigator configuration.
    pub fn from_config(cfg: &crate::config::Config) -> Self {
        VffSetup {
            params: cfg.vff.clone(),
            wheel_base: cfg.robot.wheel_base,
            max_wheel_speed: cfg.robot.max_wheel_speed,
            sonar: cfg.sonar.clone(),
            goal_tolerance: cfg.goal.tolerance,
            no_progress_time: cfg.traps.no_progress_time,
            progress_distance: cfg.traps.progress_distance,
            max_side_cells: cfg.grid.max_side_cells,
        }
    }
}

/// The VFF method: built from a setup, then stepped.
#[derive(Debug, Clone, PartialEq)]
pub struct Vff {
    setup: VffSetup,
    st: VffState,
}

impl Vff {
    /// A VFF driver with an empty certainty grid and no goal.
    pub fn new(setup: VffSetup) -> Self {
        let grid = CertaintyGrid::new(setup.params.cell_size);
        Vff {
            setup,
            st: VffState {
                grid,
                omega: 0.0,
                goal: None,
                state: NavState::Idle,
                best_distance: f64::INFINITY,
                best_time: 0.0,
                invalid_seen: 0,
            },
        }
    }

    /// The state that carries between steps (for snapshots).
    pub fn state(&self) -> &VffState {
        &self.st
    }

    /// Replaces the carried state (from a snapshot).
    pub fn restore_state(&mut self, st: VffState) -> Result<(), String> {
        st.grid
            .check_consistent(self.setup.params.cell_size, self.setup.max_side_cells)?;
        self.st = st;
        Ok(())
    }

    /// The certainty grid.
    pub fn grid(&self) -> &CertaintyGrid {
        &self.st.grid
    }

    /// The certainty grid, for tests and tools that place obstacles by hand.
    pub fn grid_mut(&mut self) -> &mut CertaintyGrid {
        &mut self.st.grid
    }

    /// Updates the certainty grid with one sonar scan taken at `pose`; returns the invalid
    /// readings and the sonars whose first invalid reading this was (bit i = sonar i).
    pub fn integrate(&mut self, pose: &Pose, ranges: &[f64]) -> (u32, u64) {
        let p = &self.setup.params;
        let sp = &self.setup.sonar;
        let s = p.cell_size;
        let (mut invalid, mut newly) = (0u32, 0u64);
        for (i, m) in sp.mounts.iter().enumerate() {
            let Some(&r) = ranges.get(i) else {
                continue;
            };
            if !(r.is_finite() && r >= sp.min_range) {
                invalid += 1;
                newly |= first_invalid(&mut self.st.invalid_seen, i);
                continue;
            }
            let echo = r < sp.max_range;
            let (ox, oy) = pose.transform_point(m.x, m.y);
            let a = pose.theta + m.angle;
            let (ux, uy) = (crate::fmath::cos(a), crate::fmath::sin(a));
            let reach = if echo { r } else { p.clear_range.min(r) };
            let grid = &mut self.st.grid;
            // A beam whose cells would take the grid past its limit (a pose far from where the
            // grid was built) is ignored, as the occupancy grid ignores it.
            let (a0, a1) = (
                grid.cell_of(ox, oy),
                grid.cell_of(ox + reach * ux, oy + reach * uy),
            );
            let lo = (a0.0.min(a1.0), a0.1.min(a1.1));
            let hi = (a0.0.max(a1.0), a0.1.max(a1.1));
            if !grid.fits(lo, hi, self.setup.max_side_cells) {
                invalid += 1;
                newly |= first_invalid(&mut self.st.invalid_seen, i);
                continue;
            }
            let hit = if echo {
                Some(grid.cell_of(ox + r * ux, oy + r * uy))
            } else {
                None
            };
            // Walk the axis in half-cell steps; every distinct cell before the echo cell loses.
            let n = (reach / (0.5 * s)).floor() as i64;
            let mut last = None;
            for k in 0..=n {
                let d = k as f64 * 0.5 * s;
                let c = grid.cell_of(ox + d * ux, oy + d * uy);
                if Some(c) == hit {
                    break;
                }
                if Some(c) != last {
                    grid.bump(c.0, c.1, -(p.decrement as i16), p.c_max);
                    last = Some(c);
                }
            }
            if let Some((hx, hy)) = hit {
                grid.bump(hx, hy, p.increment as i16, p.c_max);
            }
        }
        (invalid, newly)
    }

    /// The forces on a robot at (x, y) heading for `target`, from the current certainty grid.
    pub fn forces(&self, x: f64, y: f64, target: (f64, f64)) -> Forces {
        let p = &self.setup.params;
        let g = &self.st.grid;
        let (rx, ry) = g.cell_of(x, y);
        let half = (p.window_cells / 2) as i64;
        let d_min = 0.5 * p.cell_size;
        let (mut fx, mut fy) = (0.0, 0.0);
        // Saturating: the cells of a far pose lie at the ends of i64.
        for iy in ry.saturating_sub(half)..=ry.saturating_add(half) {
            for ix in rx.saturating_sub(half)..=rx.saturating_add(half) {
                let c = g.get(ix, iy);
                if c == 0 {
                    continue;
                }
                let (cx, cy) = g.center(ix, iy);
                let (dx, dy) = (x - cx, y - cy);
                let d = crate::fmath::hypot(dx, dy);
                let (ux, uy) = if d > 1e-12 {
                    (dx / d, dy / d)
                } else {
                    (0.0, 0.0)
                };
                let mag = p.f_cr * c as f64 / crate::fmath::powf(d.max(d_min), p.distance_exponent);
                fx += mag * ux;
                fy += mag * uy;
            }
        }
        let (tx, ty) = (target.0 - x, target.1 - y);
        let dt = crate::fmath::hypot(tx, ty);
        let attractive = if dt > 1e-12 {
            (p.f_ct * tx / dt, p.f_ct * ty / dt)
        } else {
            (0.0, 0.0)
        };
        Forces {
            attractive,
            repulsive: (fx, fy),
            resultant: (attractive.0 + fx, attractive.1 + fy),
        }
    }

    /// Steering and speed from the forces at `pose`: (filtered turn rate ω in rad/s, forward
    /// speed v in m/s, steering error δ ⊖ θ in rad). Advances the low-pass filter by `dt`.
    pub fn steer(&mut self, pose: &Pose, f: &Forces, dt: f64) -> (f64, f64, f64) {
        let p = &self.setup.params;
        let (rx, ry) = f.resultant;
        let err = if rx == 0.0 && ry == 0.0 {
            0.0
        } else {
            wrap_angle(crate::fmath::atan2(ry, rx) - pose.theta)
        };
        let vmax = self.setup.max_wheel_speed;
        let omega_max = 2.0 * vmax / self.setup.wheel_base;
        let target = (p.steering_gain * err).clamp(-omega_max, omega_max);
        let alpha = if p.filter_time_constant > 0.0 {
            dt / (p.filter_time_constant + dt)
        } else {
            1.0
        };
        self.st.omega += alpha * (target - self.st.omega);
        let fr = crate::fmath::hypot(f.repulsive.0, f.repulsive.1);
        let v = vmax * (1.0 - (fr / p.slow_force).min(1.0)) * crate::fmath::cos(err).max(0.0);
        (self.st.omega, v, err)
    }

    fn stopped(&mut self, state: NavState) -> NavOutputs {
        self.st.state = state;
        self.st.omega = 0.0;
        NavOutputs::stopped(state)
    }

    /// One control step: `pose` is finite, `now` the navigator's time after this step, s.
    pub fn step(
        &mut self,
        pose: &Pose,
        goal: Option<(f64, f64)>,
        ranges: &[f64],
        now: f64,
        dt: f64,
    ) -> NavOutputs {
        let (invalid, newly) = self.integrate(pose, ranges);
        let mut out = self.decide(pose, goal, now, dt);
        out.invalid_readings = invalid;
        out.newly_invalid = newly;
        out
    }

    fn decide(&mut self, pose: &Pose, goal: Option<(f64, f64)>, now: f64, dt: f64) -> NavOutputs {
        let Some(goal) = goal.filter(|g| g.0.is_finite() && g.1.is_finite()) else {
            self.st.goal = None;
            return self.stopped(NavState::Idle);
        };
        if self.st.goal != Some(goal) {
            self.st.goal = Some(goal);
            self.st.state = NavState::Navigating;
            self.st.best_distance = f64::INFINITY;
            self.st.best_time = now;
        }
        if matches!(self.st.state, NavState::Reached | NavState::Trapped(_)) {
            return self.stopped(self.st.state);
        }
        let dist = pose.distance_to(goal.0, goal.1);
        if dist <= self.setup.goal_tolerance {
            return self.stopped(NavState::Reached);
        }
        if dist < self.st.best_distance - self.setup.progress_distance
            || !self.st.best_distance.is_finite()
        {
            self.st.best_distance = dist;
            self.st.best_time = now;
        }
        if now - self.st.best_time >= self.setup.no_progress_time {
            return self.stopped(NavState::Trapped(TrapReason::NoProgress));
        }
        self.st.state = NavState::Navigating;
        let f = self.forces(pose.x, pose.y, goal);
        if !(f.resultant.0.is_finite() && f.resultant.1.is_finite()) {
            // The forces overflowed (a pose and a goal at far ends of the coordinates): stop,
            // and keep the steering filter finite, rather than steer on NaN.
            return self.stopped(NavState::Navigating);
        }
        let (omega, v, err) = self.steer(pose, &f, dt);
        let dw = omega * 0.5 * self.setup.wheel_base;
        let (left, right) = mix(v, dw, self.setup.max_wheel_speed);
        NavOutputs {
            left,
            right,
            phi: err,
            delta_omega: dw,
            speed: v,
            local_goal: Some(goal),
            state: NavState::Navigating,
            fallback: false,
            invalid_readings: 0,
            newly_invalid: 0,
            invalid_pose: false,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::{Config, SonarMount};

    /// One sonar at the robot's centre looking ahead; default VFF parameters.
    fn setup() -> VffSetup {
        let mut cfg = Config::default();
        cfg.sonar.mounts = vec![SonarMount {
            angle: 0.0,
            x: 0.0,
            y: 0.0,
        }];
        VffSetup::from_config(&cfg)
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
    }

    #[test]
    fn one_cell_pushes_with_f_cr_c_over_d_squared() {
        let mut v = Vff::new(setup());
        // Robot at the centre of cell (0, 0); the obstacle cell (10, 0) is 1 m east of it.
        v.grid_mut().set(10, 0, 15);
        let f = v.forces(0.05, 0.05, (0.05, 10.05));
        assert!(
            close(f.repulsive.0, -15.0) && close(f.repulsive.1, 0.0),
            "{f:?}"
        );
        assert!(
            close(f.attractive.0, 0.0) && close(f.attractive.1, 600.0),
            "{f:?}"
        );
        assert!(
            close(f.resultant.0, -15.0) && close(f.resultant.1, 600.0),
            "{f:?}"
        );
        // Half the distance, four times the push (x = 2); certainty scales it linearly.
        let mut v = Vff::new(setup());
        v.grid_mut().set(0, 5, 6);
        let f = v.forces(0.05, 0.05, (10.05, 0.05));
        assert!(
            close(f.repulsive.0, 0.0) && close(f.repulsive.1, -6.0 / 0.25),
            "{f:?}"
        );
        // A diagonal cell at (3, 4) cells: d = 0.5 m, the push points from it to the robot.
        let mut v = Vff::new(setup());
        v.grid_mut().set(3, 4, 15);
        let f = v.forces(0.05, 0.05, (10.05, 0.05));
        let mag = 15.0 / 0.25;
        assert!(close(f.repulsive.0, -0.6 * mag) && close(f.repulsive.1, -0.8 * mag));
    }

    #[test]
    fn cells_outside_the_active_window_do_not_act() {
        let mut v = Vff::new(setup());
        // 33 × 33 window: cells up to 16 away act, 17 away do not.
        v.grid_mut().set(17, 0, 15);
        v.grid_mut().set(0, -17, 15);
        let f = v.forces(0.05, 0.05, (0.05, 10.0));
        assert_eq!(f.repulsive, (0.0, 0.0));
        v.grid_mut().set(16, 0, 15);
        let f = v.forces(0.05, 0.05, (0.05, 10.0));
        assert!(close(f.repulsive.0, -15.0 / 1.6f64.powi(2)), "{f:?}");
    }

    #[test]
    fn steering_turns_toward_the_resultant_through_the_filter() {
        let mut v = Vff::new(setup());
        v.grid_mut().set(10, 0, 15);
        let pose = Pose::new(0.05, 0.05, std::f64::consts::FRAC_PI_2);
        let f = v.forces(pose.x, pose.y, (0.05, 10.05));
        let dt = 0.02;
        let (omega, speed, err) = v.steer(&pose, &f, dt);
        // The resultant (−15, 600) points 0.025 rad left of north.
        let want_err = crate::fmath::atan(15.0f64 / 600.0);
        assert!(close(err, want_err), "{err}");
        let alpha = dt / (0.2 + dt);
        assert!(close(omega, alpha * 2.5 * want_err), "{omega}");
        assert!(close(
            speed,
            0.5 * (1.0 - 15.0 / 1500.0) * crate::fmath::cos(want_err)
        ));
        // The filter keeps going toward the same target.
        let (omega2, _, _) = v.steer(&pose, &f, dt);
        assert!(close(omega2, omega + alpha * (2.5 * want_err - omega)));
        // Facing away from the resultant: turn in place at the wheels' limit (after filtering).
        let mut v = Vff::new(setup());
        let back = Pose::new(0.05, 0.05, -std::f64::consts::FRAC_PI_2);
        let f = v.forces(back.x, back.y, (0.05, 10.05));
        let (omega, speed, _) = v.steer(&back, &f, dt);
        assert_eq!(speed, 0.0);
        assert!(close(omega.abs(), alpha * 2.5), "{omega}");
    }

    #[test]
    fn an_echo_raises_its_axis_cell_and_lowers_the_cells_before_it() {
        let mut v = Vff::new(setup());
        for ix in 0..10 {
            v.grid_mut().set(ix, 0, 5);
        }
        let pose = Pose::new(0.05, 0.05, 0.0);
        // Echo at 0.7 m: the point (0.75, 0.05) is in cell (7, 0).
        v.integrate(&pose, &[0.7]);
        for ix in 0..7 {
            assert_eq!(v.grid().get(ix, 0), 4, "cell {ix}");
        }
        assert_eq!(v.grid().get(7, 0), 8);
        assert_eq!(v.grid().get(8, 0), 5, "beyond the echo: untouched");
        for _ in 0..5 {
            v.integrate(&pose, &[0.7]);
        }
        assert_eq!(v.grid().get(7, 0), 15, "saturates at c_max");
        assert_eq!(v.grid().get(3, 0), 0, "floors at 0");
        // No echo (max range): the axis is cleared up to clear_range, nothing is raised.
        v.integrate(&pose, &[3.0]);
        assert_eq!(v.grid().get(7, 0), 14);
        // Invalid readings are counted once per sonar.
        assert_eq!(v.integrate(&pose, &[f64::NAN]), (1, 1));
        assert_eq!(v.integrate(&pose, &[-1.0]), (1, 0));
    }

    #[test]
    fn readings_far_from_the_grid_are_ignored_not_grown_into() {
        let mut v = Vff::new(setup());
        let pose = Pose::new(0.05, 0.05, 0.0);
        assert_eq!(v.integrate(&pose, &[0.7]), (0, 0));
        let before = v.grid().clone();
        // A pose 1000 km away (a bad input): the grid would need 10⁷ cells a side.
        for far in [Pose::new(1e6, 0.05, 0.0), Pose::new(-1e300, 1e300, 0.0)] {
            assert_eq!(v.integrate(&far, &[0.7]).0, 1, "{far:?}");
            assert_eq!(v.grid(), &before);
            // The forces and the step still come out, with no panic.
            let out = v.step(&far, Some((0.0, 0.0)), &[0.7], 0.0, 0.02);
            assert!(out.left.is_finite() && out.right.is_finite());
        }
        // Within the limit the grid grows as before.
        let near = Pose::new(0.05 + 100.0, 0.05, 0.0);
        assert_eq!(v.integrate(&near, &[0.7]), (0, 0));
        assert_eq!(v.grid().get(1007, 0), setup().params.increment);
    }

    #[test]
    fn the_grid_grows_in_every_direction() {
        let mut g = CertaintyGrid::new(0.1);
        g.set(0, 0, 1);
        g.set(-500, 300, 2);
        g.set(700, -90, 3);
        assert_eq!((g.get(0, 0), g.get(-500, 300), g.get(700, -90)), (1, 2, 3));
        assert_eq!(g.get(1, 1), 0);
    }

    #[test]
    fn bad_parameters_are_named() {
        let p = VffParams {
            window_cells: 32,
            ..VffParams::default()
        };
        assert!(p.validate().unwrap_err().contains("vff.window_cells"));
        let p = VffParams {
            f_ct: f64::NAN,
            ..VffParams::default()
        };
        assert!(p.validate().unwrap_err().contains("vff.f_ct"));
        let e = Config::from_toml("[vff]\nbogus = 1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bogus"), "{e}");
        let c = Config::from_toml("planner = \"vff\"\n[vff]\nf_ct = 50.0\n").unwrap();
        assert_eq!(c.planner, crate::config::PlannerKind::Vff);
        assert_eq!(c.vff.f_ct, 50.0);
    }
}
