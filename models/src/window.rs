//! The moving window: where it lies around the robot and where its local goal is.
//!
//! The window is `width` × `height` cells of the global grid (13 × 8 by default, as in the paper).
//! It moves with the robot, whose cell keeps a fixed place in it: `robot_across` cells from the
//! window's right-hand edge and `robot_behind` cells from its back edge. The window faces the
//! cardinal direction (east, north, west or south) nearest to the bearing of the global goal, so
//! the `height` cells run toward the goal and the `width` cells across; it changes facing only when
//! the goal bearing is more than 45° plus `facing_hysteresis` away from the current facing. As the
//! facings are multiples of 90°, the window is always an axis-aligned [`CellRect`] of the global
//! grid and no cell is ever resampled.
//!
//! **Local goal rule.** When the global goal's cell lies in the window and can be reached, it is the
//! local goal. Otherwise the line from the robot to the global goal is followed to the ring of
//! border-cell centres, and the border cell there is the candidate. When that cell cannot be
//! reached (an obstacle, the inflation around one, or cut off inside the window), the border is
//! walked from it in both directions, one cell at a time, and the first reachable cell is taken;
//! when both directions find one at the same step, the one nearer the global goal wins, and the
//! counter-clockwise one on an exact tie. A global goal inside the window that cannot be reached
//! is replaced by the reachable window cell nearest to it (lowest index on a tie).

use crate::geom::wrap_angle;
use crate::grid::{cell_center, CellRect};
use crate::text::Num;
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

/// Size of the window and the robot's place in it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WindowParams {
    /// Cells across the direction of travel (the paper's 13).
    pub width: usize,
    /// Cells along the direction of travel (the paper's 8).
    pub height: usize,
    /// Cells between the robot's cell and the window's right-hand edge (default 6: centred).
    pub robot_across: usize,
    /// Cells between the robot's cell and the window's back edge (default 2).
    pub robot_behind: usize,
    /// Extra angle beyond 45° before the window turns to another facing, in radians.
    pub facing_hysteresis: f64,
    /// Windows of at least this many cells compute VA and VB on two threads at once (VB from
    /// the local goal the rule picks when every traversable cell counts as reachable, computed
    /// again when the goal picked from VA differs), with results bit-identical to one thread;
    /// 0 never does (default 16384, a 128 × 128 window: below that a thread costs more than it
    /// saves).
    pub parallel_min_cells: usize,
}

/// The most cells a side of the moving window may have.
pub const MAX_WINDOW_SIDE: usize = 512;

impl Default for WindowParams {
    fn default() -> Self {
        WindowParams {
            width: 13,
            height: 8,
            robot_across: 6,
            robot_behind: 2,
            facing_hysteresis: 10f64.to_radians(),
            parallel_min_cells: 16384,
        }
    }
}

impl WindowParams {
    /// Checks the sizes; the error names the bad field.
    pub fn validate(&self) -> Result<(), String> {
        if self.width < 3 || self.height < 3 {
            return Err(format!(
                "window.width and window.height must be at least 3 (got {} x {})",
                self.width, self.height
            ));
        }
        // Two potentials over the whole window every step: at 512 × 512 cells a step takes
        // tens of milliseconds; a 4096-cell side took seconds a step.
        if self.width > MAX_WINDOW_SIDE || self.height > MAX_WINDOW_SIDE {
            return Err(format!(
                "window.width and window.height must be at most {MAX_WINDOW_SIDE} (got {} x {})",
                self.width, self.height
            ));
        }
        if self.robot_across >= self.width {
            return Err(format!(
                "window.robot_across must be less than window.width ({} >= {})",
                self.robot_across, self.width
            ));
        }
        if self.robot_behind >= self.height {
            return Err(format!(
                "window.robot_behind must be less than window.height ({} >= {})",
                self.robot_behind, self.height
            ));
        }
        if !(self.facing_hysteresis.is_finite()
            && (0.0..FRAC_PI_4).contains(&self.facing_hysteresis))
        {
            return Err(format!(
                "window.facing_hysteresis must be in [0, pi/4) (got {})",
                Num(self.facing_hysteresis)
            ));
        }
        Ok(())
    }
}

/// The cardinal direction the window faces.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Facing {
    /// +x.
    East,
    /// +y.
    North,
    /// −x.
    West,
    /// −y.
    South,
}

impl Facing {
    /// The facing's angle in the world frame.
    pub fn angle(self) -> f64 {
        match self {
            Facing::East => 0.0,
            Facing::North => FRAC_PI_2,
            Facing::West => PI,
            Facing::South => -FRAC_PI_2,
        }
    }

    /// The facing nearest to `bearing` (ties go counter-clockwise).
    pub fn nearest(bearing: f64) -> Facing {
        let k = (wrap_angle(bearing) / FRAC_PI_2).round() as i64;
        match k.rem_euclid(4) {
            0 => Facing::East,
            1 => Facing::North,
            2 => Facing::West,
            _ => Facing::South,
        }
    }

    /// The facing to use for a goal at `bearing`, keeping `current` within the hysteresis.
    pub fn choose(current: Option<Facing>, bearing: f64, hysteresis: f64) -> Facing {
        match current {
            Some(f) if wrap_angle(bearing - f.angle()).abs() <= FRAC_PI_4 + hysteresis => f,
            _ => Facing::nearest(bearing),
        }
    }
}

/// The window's rectangle for the robot in global cell `robot` and the given facing.
pub fn window_rect(robot: (i64, i64), facing: Facing, p: &WindowParams) -> CellRect {
    let (ix, iy) = robot;
    let (w, h) = (p.width as i64, p.height as i64);
    let (across, behind) = (p.robot_across as i64, p.robot_behind as i64);
    // "Right-hand" is measured looking along the facing.
    match facing {
        Facing::East => CellRect {
            ix0: ix - behind,
            iy0: iy - across,
            width: p.height,
            height: p.width,
        },
        Facing::North => CellRect {
            ix0: ix - (w - 1 - across),
            iy0: iy - behind,
            width: p.width,
            height: p.height,
        },
        Facing::West => CellRect {
            ix0: ix - (h - 1 - behind),
            iy0: iy - (w - 1 - across),
            width: p.height,
            height: p.width,
        },
        Facing::South => CellRect {
            ix0: ix - across,
            iy0: iy - (h - 1 - behind),
            width: p.width,
            height: p.height,
        },
    }
}

/// The border cells of `rect` in counter-clockwise order, starting at the bottom-left corner.
pub fn border_cells(rect: &CellRect, out: &mut Vec<usize>) {
    out.clear();
    let (w, h) = (rect.width, rect.height);
    if w == 0 || h == 0 {
        return;
    }
    if w == 1 || h == 1 {
        out.extend(0..w * h);
        return;
    }
    out.extend(0..w); // bottom, left to right
    out.extend((1..h).map(|r| r * w + w - 1)); // right, upwards
    out.extend((0..w - 1).rev().map(|c| (h - 1) * w + c)); // top, right to left
    out.extend((1..h - 1).rev().map(|r| r * w)); // left, downwards
}

/// The candidate border cell where the line from `from` toward `goal` leaves the ring of
/// border-cell centres of `rect`.
pub fn border_crossing(rect: &CellRect, from: (f64, f64), goal: (f64, f64), s: f64) -> usize {
    let (x0, y0) = cell_center(rect.ix0, rect.iy0, s);
    let (x1, y1) = cell_center(
        rect.ix0 + rect.width as i64 - 1,
        rect.iy0 + rect.height as i64 - 1,
        s,
    );
    let (fx, fy) = (from.0.clamp(x0, x1), from.1.clamp(y0, y1));
    let (dx, dy) = (goal.0 - fx, goal.1 - fy);
    let mut t = f64::INFINITY;
    if dx > 0.0 {
        t = t.min((x1 - fx) / dx);
    } else if dx < 0.0 {
        t = t.min((x0 - fx) / dx);
    }
    if dy > 0.0 {
        t = t.min((y1 - fy) / dy);
    } else if dy < 0.0 {
        t = t.min((y0 - fy) / dy);
    }
    if !t.is_finite() {
        t = 0.0;
    }
    let (px, py) = (fx + t * dx, fy + t * dy);
    let col = (((px - x0) / s).round() as i64).clamp(0, rect.width as i64 - 1) as usize;
    let row = (((py - y0) / s).round() as i64).clamp(0, rect.height as i64 - 1) as usize;
    // Snap onto the border along the axis that is nearest to it.
    let (w, h) = (rect.width, rect.height);
    let d = [col, w - 1 - col, row, h - 1 - row];
    let k = (0..4).min_by_key(|&k| d[k]).unwrap_or(0);
    let (col, row) = match k {
        0 => (0, row),
        1 => (w - 1, row),
        2 => (col, 0),
        _ => (col, h - 1),
    };
    row * w + col
}

/// Picks the local goal in `rect` by the rule in the module docs.
///
/// `reachable(idx)` tells whether the robot can reach the window cell `idx`; `border` is a scratch
/// buffer. Returns `None` when no cell that the rule may pick is reachable.
pub fn local_goal(
    rect: &CellRect,
    robot: (f64, f64),
    goal: (f64, f64),
    s: f64,
    reachable: impl Fn(usize) -> bool,
    border: &mut Vec<usize>,
) -> Option<usize> {
    let dist2 = |idx: usize| {
        let (ix, iy) = rect.cell(idx);
        let (cx, cy) = cell_center(ix, iy, s);
        (cx - goal.0).powi(2) + (cy - goal.1).powi(2)
    };
    let (gx, gy) = ((goal.0 / s).floor() as i64, (goal.1 / s).floor() as i64);
    if let Some(g) = rect.idx(gx, gy) {
        if reachable(g) {
            return Some(g);
        }
        let mut best: Option<(f64, usize)> = None;
        for idx in 0..rect.n_cells() {
            if reachable(idx) {
                let d = dist2(idx);
                if best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, idx));
                }
            }
        }
        return best.map(|(_, i)| i);
    }
    let cand = border_crossing(rect, robot, goal, s);
    if reachable(cand) {
        return Some(cand);
    }
    border_cells(rect, border);
    let n = border.len();
    let p = border.iter().position(|&i| i == cand)?;
    for d in 1..=n / 2 {
        let ccw = border[(p + d) % n];
        let cw = border[(p + n - d) % n];
        match (reachable(ccw), reachable(cw)) {
            (true, true) => return Some(if dist2(cw) < dist2(ccw) { cw } else { ccw }),
            (true, false) => return Some(ccw),
            (false, true) => return Some(cw),
            (false, false) => {}
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const S: f64 = 0.2;

    #[test]
    fn robot_keeps_its_place_for_every_facing() {
        let p = WindowParams::default();
        for f in [Facing::East, Facing::North, Facing::West, Facing::South] {
            let r = window_rect((10, -4), f, &p);
            assert_eq!(r.n_cells(), 13 * 8);
            assert!(r.contains(10, -4));
            // The robot has `robot_behind` cells behind it and height-1-behind ahead.
            let (dx, dy) = match f {
                Facing::East => (1, 0),
                Facing::North => (0, 1),
                Facing::West => (-1, 0),
                Facing::South => (0, -1),
            };
            assert!(r.contains(10 + 5 * dx, -4 + 5 * dy), "{f:?}");
            assert!(!r.contains(10 + 6 * dx, -4 + 6 * dy), "{f:?}");
            assert!(r.contains(10 - 2 * dx, -4 - 2 * dy), "{f:?}");
            assert!(!r.contains(10 - 3 * dx, -4 - 3 * dy), "{f:?}");
            // Six cells on either side.
            assert!(r.contains(10 + 6 * dy, -4 + 6 * dx) && r.contains(10 - 6 * dy, -4 - 6 * dx));
            assert!(!r.contains(10 + 7 * dy, -4 + 7 * dx));
        }
    }

    #[test]
    fn facing_follows_goal_with_hysteresis() {
        let h = 10f64.to_radians();
        assert_eq!(Facing::choose(None, 0.3, h), Facing::East);
        assert_eq!(Facing::choose(None, 2.0, h), Facing::North);
        assert_eq!(Facing::choose(None, -3.0, h), Facing::West);
        assert_eq!(Facing::choose(None, -1.4, h), Facing::South);
        // 50° stays east, 60° turns north.
        assert_eq!(
            Facing::choose(Some(Facing::East), 50f64.to_radians(), h),
            Facing::East
        );
        assert_eq!(
            Facing::choose(Some(Facing::East), 60f64.to_radians(), h),
            Facing::North
        );
    }

    #[test]
    fn border_is_a_ring() {
        let r = CellRect {
            ix0: 0,
            iy0: 0,
            width: 5,
            height: 4,
        };
        let mut b = Vec::new();
        border_cells(&r, &mut b);
        assert_eq!(b.len(), 2 * (5 + 4) - 4);
        let mut sorted = b.clone();
        sorted.sort();
        sorted.dedup();
        assert_eq!(sorted.len(), b.len());
        assert!(b.iter().all(|&i| r.on_border(i)));
    }

    #[test]
    fn local_goal_on_line_to_goal_in_every_direction() {
        let p = WindowParams::default();
        let mut scratch = Vec::new();
        for k in 0..16 {
            let a = k as f64 * std::f64::consts::TAU / 16.0;
            let robot = (1.1, 1.1);
            let goal = (
                robot.0 + 20.0 * crate::fmath::cos(a),
                robot.1 + 20.0 * crate::fmath::sin(a),
            );
            let facing = Facing::nearest(a);
            let rect = window_rect((5, 5), facing, &p);
            let g = local_goal(&rect, robot, goal, S, |_| true, &mut scratch).unwrap();
            assert!(rect.on_border(g));
            let (ix, iy) = rect.cell(g);
            let (cx, cy) = cell_center(ix, iy, S);
            // The local goal lies within a cell of the line and ahead of the robot.
            let (dx, dy) = (cx - robot.0, cy - robot.1);
            let cross = (dx * crate::fmath::sin(a) - dy * crate::fmath::cos(a)).abs();
            assert!(cross <= S, "k={k} cross={cross}");
            assert!(
                dx * crate::fmath::cos(a) + dy * crate::fmath::sin(a) > 0.0,
                "k={k}"
            );
        }
    }

    #[test]
    fn goal_inside_window_is_the_local_goal() {
        let rect = window_rect((5, 5), Facing::East, &WindowParams::default());
        let mut scratch = Vec::new();
        let goal = cell_center(8, 6, S);
        let g = local_goal(&rect, (1.1, 1.1), goal, S, |_| true, &mut scratch).unwrap();
        assert_eq!(rect.cell(g), (8, 6));
    }

    #[test]
    fn blocked_local_goal_moves_along_the_border() {
        let rect = window_rect((5, 5), Facing::East, &WindowParams::default());
        let mut scratch = Vec::new();
        let robot = cell_center(5, 5, S);
        let goal = (robot.0 + 10.0, robot.1 + 0.3);
        let straight = local_goal(&rect, robot, goal, S, |_| true, &mut scratch).unwrap();
        assert_eq!(rect.cell(straight), (10, 5));
        // Block the far edge for iy in 3..=7: the nearest free border cell is at iy 8 (nearer the
        // goal than iy 2).
        let blocked = |idx: usize| {
            let (ix, iy) = rect.cell(idx);
            !(ix == 10 && (3..=7).contains(&iy))
        };
        let g = local_goal(&rect, robot, goal, S, blocked, &mut scratch).unwrap();
        assert_eq!(rect.cell(g), (10, 8));
        assert!(local_goal(&rect, robot, goal, S, |_| false, &mut scratch).is_none());
    }

    #[test]
    fn validate_names_the_field() {
        let p = WindowParams {
            robot_behind: 8,
            ..WindowParams::default()
        };
        assert!(p.validate().unwrap_err().contains("window.robot_behind"));
        assert!(WindowParams::default().validate().is_ok());
    }
}
