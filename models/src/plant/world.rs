//! Simulated worlds: built-in scenes, the BARN arena parser, disc collision and reachability.
//!
//! Every built-in world is surrounded by walls; outside a map counts as blocked anyway.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::geom::Pose;
use crate::grid::{Grid, KnownMap, Placement};
use crate::rng::Rng;

/// Names accepted by [`World::builtin`]; the first is the default.
pub const BUILTIN_WORLDS: [&str; 5] = ["paper", "u-trap", "corridor", "clutter", "narrow-gap"];

/// Robot radius the built-in worlds are checked against, m.
pub const DESIGN_ROBOT_RADIUS: f64 = 0.2;

/// Clearance beyond the design robot radius that `clutter` keeps along at least one route, m:
/// its passages are at least 2 × (0.2 + 0.1) m + half a cell wide, a gap that a ring of 15°
/// sonars resolves from a metre away. Tighter passages are what the BARN arenas test.
pub const CLUTTER_MARGIN: f64 = 0.1;

/// What went wrong building or reading a world.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum WorldError {
    /// The name is not a built-in world.
    #[error("unknown world `{name}`; valid names: {valid}")]
    UnknownWorld {
        /// The name asked for.
        name: String,
        /// The valid names, comma-separated.
        valid: String,
    },
    /// A BARN arena file has the wrong shape.
    #[error("barn arena: line {line}: {reason}")]
    BarnShape {
        /// 1-based line number.
        line: usize,
        /// What is wrong with it.
        reason: String,
    },
    /// A BARN arena file has a character other than '#' or '.'.
    #[error("barn arena: line {line}, column {column}: unexpected character {found:?}")]
    BarnChar {
        /// 1-based line number.
        line: usize,
        /// 1-based column number.
        column: usize,
        /// The character found.
        found: char,
    },
    /// The random world generator found no reachable layout.
    #[error("world `{name}`: no layout with a reachable goal after {attempts} attempts")]
    Unreachable {
        /// The world's name.
        name: String,
        /// How many layouts were drawn.
        attempts: usize,
    },
}

/// A scene for the simulated robot: the map, where it starts and where it should go.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct World {
    /// Name of the scene.
    pub name: String,
    /// Obstacles and their placement in the world frame.
    pub map: KnownMap,
    /// Start pose, m and rad.
    pub start: Pose,
    /// Goal position (x, y), m.
    pub goal: (f64, f64),
    /// The goal counts as reached within this distance, m.
    pub goal_radius: f64,
    /// A run that has not reached the goal after this long fails, s.
    pub time_limit_s: f64,
}

/// A walled map under construction, addressed by (column i, row j counted from the bottom).
struct Builder {
    grid: Grid<bool>,
    cell: f64,
}

impl Builder {
    fn walled(width: usize, height: usize, cell: f64) -> Self {
        let mut b = Builder {
            grid: Grid::new(width, height, false),
            cell,
        };
        b.cells(0, width, 0, 1);
        b.cells(0, width, height - 1, height);
        b.cells(0, 1, 0, height);
        b.cells(width - 1, width, 0, height);
        b
    }

    /// Blocks columns [i0, i1) × bottom-rows [j0, j1), clipped to the map.
    fn cells(&mut self, i0: usize, i1: usize, j0: usize, j1: usize) {
        let h = self.grid.height();
        for j in j0..j1.min(h) {
            for i in i0..i1.min(self.grid.width()) {
                if let Some(c) = self.grid.get_mut(h - 1 - j, i) {
                    *c = true;
                }
            }
        }
    }

    /// Blocks the cells whose centres lie in the rectangle [x0, x1] × [y0, y1], m.
    fn rect(&mut self, x0: f64, y0: f64, x1: f64, y1: f64) {
        let s = self.cell;
        let lo = |v: f64| ((v / s) - 0.5).ceil().max(0.0) as usize;
        let hi = |v: f64| (((v / s) - 0.5).floor() + 1.0).max(0.0) as usize;
        self.cells(lo(x0), hi(x1), lo(y0), hi(y1));
    }

    fn map(self) -> KnownMap {
        KnownMap {
            blocked: self.grid,
            placement: Placement {
                cell_size: self.cell,
                origin_x: 0.0,
                origin_y: 0.0,
            },
        }
    }
}

impl World {
    /// The built-in world called `name` (one of [`BUILTIN_WORLDS`]); `seed` draws `clutter`'s
    /// obstacles and is ignored by the others.
    pub fn builtin(name: &str, seed: u64) -> Result<World, WorldError> {
        match name {
            "paper" => Ok(Self::paper()),
            "u-trap" => Ok(Self::u_trap()),
            "corridor" => Ok(Self::corridor()),
            "clutter" => Self::clutter(seed),
            "narrow-gap" => Ok(Self::narrow_gap()),
            _ => Err(WorldError::UnknownWorld {
                name: name.to_string(),
                valid: BUILTIN_WORLDS.join(", "),
            }),
        }
    }

    /// The default scene, like the paper's: 30 columns × 40 rows of 0.2 m (6 m × 8 m), walled,
    /// with rectangular obstacles between a start in the lower-left corner and a goal in the
    /// upper-right one.
    pub fn paper() -> World {
        let mut b = Builder::walled(30, 40, 0.2);
        b.rect(1.0, 2.4, 2.8, 3.0);
        b.rect(3.8, 1.2, 4.4, 2.8);
        b.rect(3.2, 4.2, 5.0, 4.8);
        b.rect(1.4, 5.2, 2.4, 6.4);
        b.rect(3.6, 6.2, 4.0, 7.0);
        World {
            name: "paper".into(),
            map: b.map(),
            start: Pose::new(0.9, 0.9, std::f64::consts::FRAC_PI_2),
            goal: (5.1, 7.1),
            goal_radius: 0.2,
            time_limit_s: 120.0,
        }
    }

    /// A cul-de-sac: a U open towards the start, with the goal straight behind its closed end.
    /// A purely reactive robot heading for the goal drives into the U.
    pub fn u_trap() -> World {
        let mut b = Builder::walled(30, 40, 0.2);
        // Closed end at y ≈ 5, arms reaching down to y ≈ 3.2, 2.4 m wide inside.
        b.rect(1.6, 5.0, 4.4, 5.4);
        b.rect(1.6, 3.2, 2.0, 5.4);
        b.rect(4.0, 3.2, 4.4, 5.4);
        World {
            name: "u-trap".into(),
            map: b.map(),
            start: Pose::new(3.0, 1.1, std::f64::consts::FRAC_PI_2),
            goal: (3.0, 6.9),
            goal_radius: 0.2,
            time_limit_s: 150.0,
        }
    }

    /// A 12 m × 3 m corridor crossed by a wall with a 1 m doorway off its centre line.
    pub fn corridor() -> World {
        let mut b = Builder::walled(60, 15, 0.2);
        // Cross wall at x ∈ [6.0, 6.4), open for y ∈ [1.6, 2.6).
        b.cells(30, 32, 0, 8);
        b.cells(30, 32, 13, 15);
        World {
            name: "corridor".into(),
            map: b.map(),
            start: Pose::new(1.0, 1.1, 0.0),
            goal: (11.0, 1.1),
            goal_radius: 0.2,
            time_limit_s: 120.0,
        }
    }

    /// The paper's 6 m × 8 m room cut across by a 0.4 m thick wall with one gap of 0.8 m (twice
    /// the robot's diameter), off the straight line from the start to the goal. Koren and
    /// Borenstein (ICRA 1991) name such gaps among the inherent limits of potential fields: the
    /// repulsion of the two sides can outweigh the attraction through the gap.
    pub fn narrow_gap() -> World {
        let mut b = Builder::walled(30, 40, 0.2);
        // Wall at y ∈ [3.8, 4.2), open for x ∈ [3.6, 4.4).
        b.cells(0, 18, 19, 21);
        b.cells(22, 30, 19, 21);
        World {
            name: "narrow-gap".into(),
            map: b.map(),
            start: Pose::new(2.0, 1.1, std::f64::consts::FRAC_PI_2),
            goal: (2.4, 6.9),
            goal_radius: 0.2,
            time_limit_s: 120.0,
        }
    }

    /// Random rectangular obstacles (from `seed`) in the paper's 6 m × 8 m walled room, with the
    /// start and goal kept clear; layouts are re-drawn until the goal is reachable.
    pub fn clutter(seed: u64) -> Result<World, WorldError> {
        const ATTEMPTS: usize = 100;
        let mut rng = Rng::new(seed);
        let start = Pose::new(0.9, 0.9, std::f64::consts::FRAC_PI_4);
        let goal = (5.1, 7.1);
        let keep_clear = 0.8;
        for _ in 0..ATTEMPTS {
            let mut b = Builder::walled(30, 40, 0.2);
            for _ in 0..22 {
                let w = 1 + rng.below(4) as usize;
                let h = 1 + rng.below(4) as usize;
                let i = 1 + rng.below((29 - w) as u64) as usize;
                let j = 1 + rng.below((39 - h) as u64) as usize;
                let (x0, x1) = (i as f64 * 0.2, (i + w) as f64 * 0.2);
                let (y0, y1) = (j as f64 * 0.2, (j + h) as f64 * 0.2);
                let near = |(px, py): (f64, f64)| {
                    let dx = (x0 - px).max(px - x1).max(0.0);
                    let dy = (y0 - py).max(py - y1).max(0.0);
                    crate::fmath::hypot(dx, dy) < keep_clear
                };
                if near((start.x, start.y)) || near(goal) {
                    continue;
                }
                b.cells(i, i + w, j, j + h);
            }
            let map = b.map();
            if is_reachable(
                &map,
                (start.x, start.y),
                goal,
                DESIGN_ROBOT_RADIUS + CLUTTER_MARGIN,
            ) {
                return Ok(World {
                    name: "clutter".into(),
                    map,
                    start,
                    goal,
                    goal_radius: 0.2,
                    time_limit_s: 120.0,
                });
            }
        }
        Err(WorldError::Unreachable {
            name: "clutter".into(),
            attempts: ATTEMPTS,
        })
    }

    /// A known map as a world with no start and goal of its own: both are placed at the map's
    /// centre until the caller gives them (a MovingAI `.map` or a map_server `.yaml`, whose
    /// files hold neither). Success within 0.2 m, 600 s limit.
    pub fn from_map(name: &str, map: KnownMap) -> World {
        let (x0, y0, x1, y1) = map.extent();
        let c = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
        World {
            name: name.to_string(),
            map,
            start: Pose::new(c.0, c.1, 0.0),
            goal: c,
            goal_radius: 0.2,
            time_limit_s: 600.0,
        }
    }

    /// A BARN arena (`world_N_arena.txt`): 30 lines of 94 characters, '#' obstacle and '.' free,
    /// cells of 0.15 m. BARN's line index runs along +x and its character index along +y (cell
    /// centre x = −4.425 + 0.15·line, y = 5.175 + 0.15·(char − 34)), so the map is the transpose:
    /// 30 columns (x) by 94 rows (y, row 0 at the top, i.e. the last character), lower-left
    /// corner at (−4.5, 0.0). Start (−2.25, 3.0) heading +y, goal (−2.25, 13.0), success within
    /// 1 m, 100 s limit.
    pub fn from_barn_arena(name: &str, text: &str) -> Result<World, WorldError> {
        const LINES: usize = 30;
        const CHARS: usize = 94;
        let lines: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
        if lines.len() != LINES {
            return Err(WorldError::BarnShape {
                line: lines.len().min(LINES) + 1,
                reason: format!("expected {LINES} lines, found {}", lines.len()),
            });
        }
        // Map: width = LINES (x), height = CHARS (y); map row r holds BARN character CHARS-1-r.
        let mut grid = Grid::new(LINES, CHARS, false);
        for (li, line) in lines.iter().enumerate() {
            let line = line.trim_end();
            let n = line.chars().count();
            if n != CHARS {
                return Err(WorldError::BarnShape {
                    line: li + 1,
                    reason: format!("expected {CHARS} characters, found {n}"),
                });
            }
            for (ci, ch) in line.chars().enumerate() {
                let blocked = match ch {
                    '#' => true,
                    '.' => false,
                    found => {
                        return Err(WorldError::BarnChar {
                            line: li + 1,
                            column: ci + 1,
                            found,
                        })
                    }
                };
                if let Some(c) = grid.get_mut(CHARS - 1 - ci, li) {
                    *c = blocked;
                }
            }
        }
        Ok(World {
            name: name.to_string(),
            map: KnownMap {
                blocked: grid,
                placement: Placement {
                    cell_size: 0.15,
                    origin_x: -4.5,
                    origin_y: 0.0,
                },
            },
            start: Pose::new(-2.25, 3.0, std::f64::consts::FRAC_PI_2),
            goal: (-2.25, 13.0),
            goal_radius: 1.0,
            time_limit_s: 100.0,
        })
    }
}

/// True when a disc of radius `r` centred at (x, y) overlaps a blocked cell or leaves the map
/// (touching counts as free).
pub fn disc_collides(map: &KnownMap, x: f64, y: f64, r: f64) -> bool {
    let pl = map.placement;
    let s = pl.cell_size;
    let (w, h) = (map.blocked.width() as i64, map.blocked.height() as i64);
    let (fi0, fi1) = (
        ((x - r - pl.origin_x) / s).floor(),
        ((x + r - pl.origin_x) / s).floor(),
    );
    let (fj0, fj1) = (
        ((y - r - pl.origin_y) / s).floor(),
        ((y + r - pl.origin_y) / s).floor(),
    );
    // A disc 1e15 cells or more from the map's corner (or at NaN) is outside every map, which
    // is a wall; the casts below would saturate there and find the far cell clear.
    const FAR: f64 = 1e15;
    if !(fi0 > -FAR && fi1 < FAR && fj0 > -FAR && fj1 < FAR) {
        return true;
    }
    let (i0, i1, j0, j1) = (fi0 as i64, fi1 as i64, fj0 as i64, fj1 as i64);
    let data = map.blocked.data();
    for j in j0..=j1 {
        for i in i0..=i1 {
            let blocked =
                i < 0 || j < 0 || i >= w || j >= h || data[((h - 1 - j) * w + i) as usize];
            if !blocked {
                continue;
            }
            let cx0 = pl.origin_x + i as f64 * s;
            let cy0 = pl.origin_y + j as f64 * s;
            let dx = (cx0 - x).max(x - (cx0 + s)).max(0.0);
            let dy = (cy0 - y).max(y - (cy0 + s)).max(0.0);
            if dx * dx + dy * dy < r * r {
                return true;
            }
        }
    }
    false
}

/// True when a disc of radius `robot_radius` can drive from `start` to `goal`: a 4-connected
/// search over the cell centres where a disc of radius `robot_radius + cell_size/2` is free. The
/// inflation by half a cell makes every move between two such centres collision-free (each point
/// of the move is within half a cell of one end), so `true` is a proof of reachability.
pub fn is_reachable(
    map: &KnownMap,
    start: (f64, f64),
    goal: (f64, f64),
    robot_radius: f64,
) -> bool {
    let (w, h) = (map.blocked.width(), map.blocked.height());
    let inflated = robot_radius + 0.5 * map.placement.cell_size;
    let free = |r: usize, c: usize| {
        let (x, y) = map.cell_center(r, c);
        !disc_collides(map, x, y, inflated)
    };
    let (Some(s), Some(g)) = (map.cell_of(start.0, start.1), map.cell_of(goal.0, goal.1)) else {
        return false;
    };
    if !free(s.0, s.1) || !free(g.0, g.1) {
        return false;
    }
    let mut seen = vec![false; w * h];
    let mut queue = VecDeque::from([s]);
    seen[s.0 * w + s.1] = true;
    while let Some((r, c)) = queue.pop_front() {
        if (r, c) == g {
            return true;
        }
        let next = [
            (r.wrapping_sub(1), c),
            (r + 1, c),
            (r, c.wrapping_sub(1)),
            (r, c + 1),
        ];
        for (nr, nc) in next {
            if nr < h && nc < w && !seen[nr * w + nc] {
                seen[nr * w + nc] = true;
                if free(nr, nc) {
                    queue.push_back((nr, nc));
                }
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_world(world: &World) {
        let (sx, sy) = (world.start.x, world.start.y);
        assert!(
            !disc_collides(&world.map, sx, sy, DESIGN_ROBOT_RADIUS),
            "{}: start",
            world.name
        );
        assert!(
            !disc_collides(&world.map, world.goal.0, world.goal.1, DESIGN_ROBOT_RADIUS),
            "{}: goal",
            world.name
        );
        assert!(
            is_reachable(&world.map, (sx, sy), world.goal, DESIGN_ROBOT_RADIUS),
            "{}: goal not reachable",
            world.name
        );
    }

    #[test]
    fn builtin_worlds_are_free_and_reachable() {
        for name in BUILTIN_WORLDS {
            check_world(&World::builtin(name, 3).unwrap());
        }
        for seed in 0..50 {
            check_world(&World::clutter(seed).unwrap());
        }
        let paper = World::paper();
        assert_eq!(
            (paper.map.blocked.width(), paper.map.blocked.height()),
            (30, 40)
        );
    }

    #[test]
    fn clutter_follows_the_seed() {
        assert_eq!(World::clutter(4).unwrap(), World::clutter(4).unwrap());
        assert_ne!(
            World::clutter(4).unwrap().map,
            World::clutter(5).unwrap().map
        );
        let n = World::clutter(4)
            .unwrap()
            .map
            .blocked
            .data()
            .iter()
            .filter(|b| **b)
            .count();
        let walls = 2 * 30 + 2 * 38;
        assert!(n > walls + 20, "only {n} blocked cells");
    }

    #[test]
    fn the_u_trap_traps_and_the_corridor_has_one_door() {
        let u = World::u_trap();
        // Inside the U, straight below the goal: the closed end blocks the straight line.
        assert!(u.map.is_blocked_at(3.0, 5.2));
        assert!(!u.map.is_blocked_at(3.0, 4.0));
        assert!(u.map.is_blocked_at(1.8, 4.0) && u.map.is_blocked_at(4.2, 4.0));
        let c = World::corridor();
        let wall_x = 6.1;
        let open: Vec<bool> = (1..14)
            .map(|j| !c.map.is_blocked_at(wall_x, 0.1 + 0.2 * j as f64))
            .collect();
        assert_eq!(open.iter().filter(|o| **o).count(), 5, "{open:?}");
        // Blocking the door makes the goal unreachable.
        let mut shut = c.map.clone();
        for j in 8..13 {
            for i in 30..32 {
                *shut.blocked.get_mut(14 - j, i).unwrap() = true;
            }
        }
        assert!(is_reachable(
            &c.map,
            (1.0, 1.1),
            c.goal,
            DESIGN_ROBOT_RADIUS
        ));
        assert!(!is_reachable(
            &shut,
            (1.0, 1.1),
            c.goal,
            DESIGN_ROBOT_RADIUS
        ));
    }

    #[test]
    fn the_narrow_gap_has_one_gap_of_four_cells() {
        let g = World::narrow_gap();
        let open: Vec<usize> = (1..29)
            .filter(|&i| !g.map.is_blocked_at(0.1 + 0.2 * i as f64, 4.0))
            .collect();
        assert_eq!(open, vec![18, 19, 20, 21]);
        assert!(g.map.is_blocked_at(3.0, 3.9) && g.map.is_blocked_at(3.0, 4.1));
        assert!(!g.map.is_blocked_at(3.0, 3.7) && !g.map.is_blocked_at(3.0, 4.3));
    }

    #[test]
    fn unknown_names_list_the_valid_ones() {
        let e = World::builtin("moon", 0).unwrap_err().to_string();
        assert!(
            e.contains("moon") && e.contains("paper, u-trap, corridor, clutter"),
            "{e}"
        );
    }

    #[test]
    fn disc_collision_against_a_wall() {
        let w = World::paper();
        // The left wall occupies x ∈ [0, 0.2).
        assert!(!disc_collides(&w.map, 0.4, 1.0, 0.2));
        assert!(disc_collides(&w.map, 0.399, 1.0, 0.2));
        // Outside the map counts as blocked.
        assert!(disc_collides(&w.map, -1.0, 1.0, 0.2));
        // A corner is round: near the wall corner of the obstacle at x ∈ [3.8, 4.4], y ∈ [1.2, 2.8].
        assert!(w.map.is_blocked_at(3.9, 1.3) && !w.map.is_blocked_at(3.7, 1.1));
        let d = 0.2 / 2f64.sqrt();
        assert!(!disc_collides(&w.map, 3.8 - d - 1e-9, 1.2 - d - 1e-9, 0.2));
        assert!(disc_collides(&w.map, 3.8 - d + 0.01, 1.2 - d + 0.01, 0.2));
    }
}
