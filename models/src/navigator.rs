//! The navigator: the paper's method end to end, from sonar ranges and a pose to wheel speeds.
//!
//! One [`Navigator::step`] does, in order:
//! 1. integrates every valid sonar reading into the occupancy grid (map memory);
//! 2. checks the goal: reached, blocked (its cell seen as an obstacle for a while), enclosed (no
//!    path over the whole known map, unknown cells free), or no progress for too long;
//! 3. lays the moving window around the robot, draws the cost map in it (Gaussian bells, MAX
//!    combination, inflation by the robot radius), computes VA from the robot's cell, picks the
//!    local goal (window rule, or the whole-map path in fallback mode), computes VB from it;
//! 4. scans V = VA + VB on the 180° arc ahead for φ;
//! 5. runs the two fuzzy controllers (φ and their previous outputs) and mixes
//!    left = speed − Δω, right = speed + Δω, limited to ±max_wheel_speed keeping the turn.
//!
//! Beyond the paper, two rules keep the robot from dithering on the spot, and a third keeps the
//! turn in place that frees it from sweeping its side into what held it (measured on the 300
//! BARN arenas: together they take the default planner from 73.7 % to 81.3 % reached, 86.3 %
//! through the robot's runtime, with no collision):
//! - when the minimum-cost path leaves beside or behind the robot, φ is ±90° the way the robot
//!   already turns (the sign of the last Δω), not by the path's bearing, whose sign flips with
//!   every small turn when the path leaves straight behind;
//! - when the sonar speed cap holds the robot (`safety`), it turns in place at least at
//!   `safety.held_turn`, in the direction it was turning while held, until its front clears;
//! - for 2 s after the stop last held the robot, an echo nearer than `safety.stop_distance`
//!   anywhere in the front half (±90°), not only in the front cone, also stops the forward
//!   motion;
//! - short of the stop distance the sonar speed cap does not fall below `safety.creep_speed`,
//!   so a robot driving at an obstacle reaches the stop distance (and turns away, by the rule
//!   above) instead of creeping ever slower toward it.
//!
//! A robot inside an inflation may leave it through inflated (not obstacle) cells at a high
//! cost, in the window and in the whole-map plan; so may a robot whose free cells lead to no
//! local goal, or to no whole-map path, because overlapping inflations close them in (without
//! it, that robot stands still for good with the same map in front of it: 81.3 -> 85.0 % of
//! the BARN arenas direct, 86.3 -> 88.3 % through the runtime).
//!
//! The default planner enters fallback mode when no window cell on the local-goal rule can be
//! reached, or after `traps.stall_time` without progress: from then on a potential from the goal
//! over the whole known map (replanned every `traps.replan_period`) tells the window which of its
//! reachable cells lies nearest to the goal along a path, and that cell is the local goal. With
//! `planner = "paper"` the window alone decides and a cul-de-sac ends as trapped (no progress).
//! With `planner = "vff"` every step goes to the Virtual Force Field baseline ([`crate::vff`])
//! instead, with its own certainty grid; the paper's map and window are then left untouched.
//!
//! **Invariant:** the same sequence of inputs gives the same outputs, bit for bit. No clock, no
//! randomness, no iteration over hashed containers; scratch buffers carry nothing from one step
//! to the next but the window's last potentials, which are reused only when the grid and source
//! they were computed from are unchanged (so a reuse gives what a new run would, bit for bit).

use crate::config::{Config, ConfigError, PlannerKind};
use crate::costmap::CostKernel;
use crate::dijkstra::{CostGrid, Dijkstra};
use crate::fuzzy::FuzzyController;
use crate::geom::{wrap_angle, Pose, PoseFrame};
use crate::grid::{cell_center, cell_of_point, CellRect, CELL_COORD_LIMIT};
use crate::heading::ArcSamples;
use crate::occupancy::{BeamShape, OccupancyGrid, SonarReading};
use crate::vff::{Vff, VffSetup, VffState};
use crate::window::{local_goal, window_rect, Facing};
use serde::{Deserialize, Serialize};

/// Why the navigator gave up on a goal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum TrapReason {
    /// The goal's cell is an obstacle.
    GoalBlocked,
    /// No path leads to the goal over the whole known map (unknown cells counted free).
    GoalEnclosed,
    /// The robot came no nearer the goal for `traps.no_progress_time`.
    NoProgress,
    /// The robot, the goal and the known map span more than `grid.max_side_cells` cells in x
    /// or y: beyond what the map can hold, so no path over it can be laid out.
    OutOfReach,
}

impl TrapReason {
    /// A short lowercase description.
    pub fn describe(self) -> &'static str {
        match self {
            TrapReason::GoalBlocked => "goal inside an obstacle",
            TrapReason::GoalEnclosed => "goal enclosed: no path over the known map",
            TrapReason::NoProgress => "no progress toward the goal",
            TrapReason::OutOfReach => "goal out of reach: beyond the map's limit",
        }
    }
}

/// What the navigator is doing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum NavState {
    /// No valid goal: the wheels are stopped.
    Idle,
    /// Driving toward the goal.
    Navigating,
    /// Within the goal tolerance: the wheels are stopped until the goal changes.
    Reached,
    /// Gave up: the wheels are stopped until the goal changes.
    Trapped(TrapReason),
}

/// One step's inputs.
#[derive(Debug, Clone, Copy)]
pub struct NavInputs<'a> {
    /// The pose the robot believes (dead reckoning), world frame.
    pub pose: Pose,
    /// The global goal, world frame; `None` = no goal.
    pub goal: Option<(f64, f64)>,
    /// Sonar ranges in metres, index = sonar id; missing entries count as no reading.
    pub ranges: &'a [f64],
}

/// One step's outputs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NavOutputs {
    /// Left wheel rim speed command, m/s.
    pub left: f64,
    /// Right wheel rim speed command, m/s.
    pub right: f64,
    /// Direction of minimum potential relative to the robot axis, rad (0 when not driving).
    pub phi: f64,
    /// Output of the heading controller, m/s.
    pub delta_omega: f64,
    /// Output of the speed controller, m/s.
    pub speed: f64,
    /// The local goal (cell centre), when one was chosen this step.
    pub local_goal: Option<(f64, f64)>,
    /// The state after this step.
    pub state: NavState,
    /// Whole-map fallback planning is active.
    pub fallback: bool,
    /// Readings ignored this step (NaN, infinite, negative, below the minimum range).
    pub invalid_readings: u32,
    /// Sonars whose first invalid reading came this step (bit i = sonar i): report these once.
    pub newly_invalid: u64,
    /// The pose input was not finite: the wheels are stopped and nothing else was done.
    pub invalid_pose: bool,
}

impl NavOutputs {
    pub(crate) fn stopped(state: NavState) -> Self {
        NavOutputs {
            left: 0.0,
            right: 0.0,
            phi: 0.0,
            delta_omega: 0.0,
            speed: 0.0,
            local_goal: None,
            state,
            fallback: false,
            invalid_readings: 0,
            newly_invalid: 0,
            invalid_pose: false,
        }
    }
}

/// The whole-map plan of fallback mode: a potential from the goal over `rect`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct GlobalPlan {
    rect: CellRect,
    potential: Vec<f64>,
    /// The path the robot follows: the descent from its cell at planning time to the goal,
    /// as global cells. Following this fixed path (rather than descending again from wherever
    /// the robot is) keeps it from flipping between two routes of nearly equal cost.
    path: Vec<(i64, i64)>,
}

/// Everything that carries from one step to the next, apart from the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Memory {
    time: f64,
    goal: Option<(f64, f64)>,
    state: NavState,
    prev_delta_omega: f64,
    prev_speed: f64,
    facing: Option<Facing>,
    /// Best progress measure so far and when it was reached.
    best_progress: f64,
    best_progress_time: f64,
    goal_blocked_since: Option<f64>,
    enclosed_since: Option<f64>,
    fallback: bool,
    plan: Option<GlobalPlan>,
    last_plan_time: f64,
    invalid_seen: u64,
    /// Whole-map paths replaced because they became blocked, for the current goal.
    replans: u32,
    /// Until when echoes beside the front also stop the robot (set while the stop holds it).
    side_watch_until: Option<f64>,
}

impl Memory {
    /// Whether the memory read back from a snapshot holds together: a finite clock and goal,
    /// and a whole-map plan with a potential for every cell of its rectangle.
    fn check(&self) -> Result<(), String> {
        if !self.time.is_finite() {
            return Err(format!("navigator time {}", self.time));
        }
        if let Some((gx, gy)) = self.goal.filter(|(x, y)| !(x.is_finite() && y.is_finite())) {
            return Err(format!("goal ({gx}, {gy})"));
        }
        if let Some(plan) = &self.plan {
            let r = plan.rect;
            let limit = crate::grid::CELL_COORD_LIMIT.unsigned_abs();
            let cells = r.width.checked_mul(r.height);
            if cells != Some(plan.potential.len())
                || r.ix0.unsigned_abs() >= limit
                || r.iy0.unsigned_abs() >= limit
            {
                return Err(format!(
                    "a plan over {} × {} cells at ({}, {}) holding {} potentials",
                    r.width,
                    r.height,
                    r.ix0,
                    r.iy0,
                    plan.potential.len()
                ));
            }
        }
        Ok(())
    }

    fn new() -> Self {
        Memory {
            time: 0.0,
            goal: None,
            state: NavState::Idle,
            prev_delta_omega: 0.0,
            prev_speed: 0.0,
            facing: None,
            best_progress: f64::INFINITY,
            best_progress_time: 0.0,
            goal_blocked_since: None,
            enclosed_since: None,
            fallback: false,
            plan: None,
            last_plan_time: f64::NEG_INFINITY,
            invalid_seen: 0,
            replans: 0,
            side_watch_until: None,
        }
    }
}

/// Buffers reused from step to step; apart from the window's potentials (below), which are
/// reused only when everything they are computed from is unchanged, they hold nothing between
/// steps.
#[derive(Debug, Default)]
struct Scratch {
    dijkstra: Dijkstra,
    /// The second solver of large windows, where VB is computed beside VA on another thread.
    dijkstra_b: Dijkstra,
    costs: Vec<f64>,
    /// The traversable cells (1) of the enclosed-goal check.
    free: Vec<u8>,
    /// The grid of the whole-map checks and plans.
    grid: CostGrid,
    /// The window's cost grid, as last built by `drive`.
    win_grid: CostGrid,
    va: Vec<f64>,
    vb: Vec<f64>,
    /// PERF: the source cells `va` and `vb` were computed from on `win_grid` (`None` when
    /// they are not valid for it). A potential depends only on the grid's size and costs and
    /// on its source, and from one 20 ms step to the next the window's obstacle cells, and so
    /// its costs, and the robot's and local goal's cells are mostly the same: then the
    /// Dijkstra runs (and the grid's rebuild) are skipped, with bit-identical results.
    va_source: Option<usize>,
    vb_source: Option<usize>,
    v: Vec<f64>,
    border: Vec<usize>,
    /// The obstacle cells around this step's window or plan rectangle, as offsets from its
    /// first cell (see [`list_obstacles`]).
    obstacles: Vec<(i64, i64)>,
    /// PERF: `win_costs` holds the cost map of a window of this (width, height, robot cell
    /// index) with the obstacles `win_obstacles` (`None` when unknown), before any escape from
    /// an inflation. The cost map depends on nothing else, so when a step finds the same, it is
    /// copied instead of drawn again.
    win_key: Option<(usize, usize, usize)>,
    win_obstacles: Vec<(i64, i64)>,
    win_costs: Vec<f64>,
    /// The window of the last step that computed V.
    window: Option<CellRect>,
    /// Nearest valid echo in front this step, m (infinity when none).
    front_clearance: f64,
}

impl Clone for Scratch {
    /// Scratch holds nothing between steps, so a clone starts with empty buffers.
    fn clone(&self) -> Self {
        Scratch::default()
    }
}

/// A navigator's complete state as plain data: restoring it continues bit for bit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavSnapshot {
    /// Format version of this snapshot.
    pub version: u32,
    config: Config,
    map: OccupancyGrid,
    memory: Memory,
    /// The VFF baseline's state, when the planner is `vff`.
    #[serde(default)]
    vff: Option<VffState>,
}

/// The current snapshot format version.
pub const SNAPSHOT_VERSION: u32 = 2;

/// The navigator: built once from a [`Config`], then stepped.
#[derive(Debug, Clone)]
pub struct Navigator {
    config: Config,
    heading_ctl: FuzzyController,
    speed_ctl: FuzzyController,
    kernel: CostKernel,
    /// The arc scan's samples in the robot frame.
    arc: ArcSamples,
    /// The cosine and sine of each sonar's mounting angle: a beam's world direction is this
    /// rotated by the pose.
    mount_axes: Vec<(f64, f64)>,
    map: OccupancyGrid,
    mem: Memory,
    scratch: Scratch,
    /// The VFF baseline, when the planner is `vff`.
    vff: Option<Vff>,
    /// The cap on the average wheel speed, m/s (+inf: none): a setting, like the configuration,
    /// so not part of a [`NavSnapshot`].
    speed_limit: f64,
}

impl Navigator {
    /// A navigator for `config` with an empty map and no goal.
    pub fn new(config: Config) -> Result<Navigator, ConfigError> {
        config.validate()?;
        let inv = |e: String| ConfigError::Invalid(e);
        let heading_ctl = FuzzyController::new(&config.fuzzy.heading)
            .map_err(|e| inv(format!("fuzzy.heading: {e}")))?;
        let speed_ctl = FuzzyController::new(&config.fuzzy.speed)
            .map_err(|e| inv(format!("fuzzy.speed: {e}")))?;
        let kernel = CostKernel::new(&config.cost_params(), config.grid.cell_size)
            .map_err(|e| inv(e.to_string()))?;
        let map = OccupancyGrid::new(config.grid.clone()).map_err(|e| inv(e.to_string()))?;
        let vff =
            (config.planner == PlannerKind::Vff).then(|| Vff::new(VffSetup::from_config(&config)));
        let arc = ArcSamples::new(&config.heading);
        let mount_axes = config
            .sonar
            .mounts
            .iter()
            .map(|m| {
                let (sin, cos) = crate::fmath::sin_cos(m.angle);
                (cos, sin)
            })
            .collect();
        Ok(Navigator {
            config,
            heading_ctl,
            speed_ctl,
            kernel,
            arc,
            mount_axes,
            map,
            mem: Memory::new(),
            scratch: Scratch::default(),
            vff,
            speed_limit: f64::INFINITY,
        })
    }

    /// Caps the average of the wheel speeds at `limit` m/s from the next step on, whatever the
    /// planner (a ground station's change of speed); `None` lifts the cap. The speed control
    /// meets the cap as it meets the safety slow-down near obstacles: the speed it last
    /// commanded, its input, is the capped one. A limit must be finite and positive (stopping
    /// is a matter of modes, not speeds); the error says so.
    pub fn set_speed_limit(&mut self, limit: Option<f64>) -> Result<(), String> {
        match limit {
            None => self.speed_limit = f64::INFINITY,
            Some(v) if v.is_finite() && v > 0.0 => self.speed_limit = v,
            Some(v) => {
                return Err(format!(
                    "a speed limit must be finite and positive (got {} m/s)",
                    crate::text::Num(v)
                ))
            }
        }
        Ok(())
    }

    /// The cap set by [`Navigator::set_speed_limit`], if any, m/s.
    pub fn speed_limit(&self) -> Option<f64> {
        self.speed_limit.is_finite().then_some(self.speed_limit)
    }

    /// The configuration it was built from.
    pub fn config(&self) -> &Config {
        &self.config
    }

    /// The map memory.
    pub fn map(&self) -> &OccupancyGrid {
        &self.map
    }

    /// The current state.
    pub fn state(&self) -> NavState {
        self.mem.state
    }

    /// The window and its potential V = VA + VB from the last step that computed them (for
    /// figures; row 0 at the bottom, see [`CellRect`]).
    pub fn last_window(&self) -> Option<(CellRect, &[f64])> {
        let rect = self.scratch.window?;
        (self.scratch.v.len() == rect.n_cells()).then_some((rect, &self.scratch.v[..]))
    }

    /// Simulated time accumulated from the `dt` of every step, in seconds.
    pub fn time(&self) -> f64 {
        self.mem.time
    }

    /// The complete state as plain data.
    pub fn snapshot(&self) -> NavSnapshot {
        NavSnapshot {
            version: SNAPSHOT_VERSION,
            config: self.config.clone(),
            map: self.map.clone(),
            memory: self.mem.clone(),
            vff: self.vff.as_ref().map(|v| v.state().clone()),
        }
    }

    /// A navigator that continues exactly where `snap` was taken.
    pub fn restore(snap: NavSnapshot) -> Result<Navigator, ConfigError> {
        if snap.version != SNAPSHOT_VERSION {
            return Err(ConfigError::Invalid(format!(
                "snapshot version {} is not supported (expected {SNAPSHOT_VERSION})",
                snap.version
            )));
        }
        let mut nav = Navigator::new(snap.config)?;
        if snap.map.params() != nav.map.params() {
            return Err(ConfigError::Invalid(
                "snapshot map parameters differ from its configuration".into(),
            ));
        }
        let corrupt = |e: String| ConfigError::Invalid(format!("snapshot is corrupt: {e}"));
        snap.map.check_consistent().map_err(corrupt)?;
        snap.memory.check().map_err(corrupt)?;
        nav.map = snap.map;
        nav.mem = snap.memory;
        match (nav.vff.as_mut(), snap.vff) {
            (Some(v), Some(st)) => v.restore_state(st).map_err(corrupt)?,
            (None, None) => {}
            _ => {
                return Err(ConfigError::Invalid(
                    "snapshot VFF state does not match its planner".into(),
                ))
            }
        }
        Ok(nav)
    }

    /// Forgets the map and the goal: as new.
    pub fn reset(&mut self) {
        if let Ok(map) = OccupancyGrid::new(self.config.grid.clone()) {
            self.map = map;
        }
        self.mem = Memory::new();
        if self.vff.is_some() {
            self.vff = Some(Vff::new(VffSetup::from_config(&self.config)));
        }
    }

    /// One control step of `dt` seconds.
    pub fn step(&mut self, inp: &NavInputs<'_>, dt: f64) -> NavOutputs {
        self.step_with_fresh(inp, u64::MAX, dt)
    }

    /// One control step of `dt` seconds in which only the sonars whose bit is set in `fresh`
    /// (bit i = sonar i) have a new reading: those are integrated into the map, at this step's
    /// pose; the others count as missing (a reading is integrated once, where it was taken).
    /// Every finite reading in `ranges` still counts for the front clearance, which limits the
    /// speed. `step` is `step_with_fresh` with every bit set.
    pub fn step_with_fresh(&mut self, inp: &NavInputs<'_>, fresh: u64, dt: f64) -> NavOutputs {
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
        self.mem.time += dt;
        if !inp.pose.is_finite() {
            // Unsure where we are: stop, touch nothing.
            self.mem.prev_speed = 0.0;
            self.mem.prev_delta_omega = 0.0;
            let mut out = NavOutputs::stopped(self.mem.state);
            out.invalid_pose = true;
            return out;
        }
        let pose = Pose {
            theta: wrap_angle(inp.pose.theta),
            ..inp.pose
        };
        if let Some(vff) = self.vff.as_mut() {
            let mut out = vff.step(&pose, inp.goal, inp.ranges, self.mem.time, dt);
            self.mem.state = out.state;
            // The forward speed is no state of VFF's (its filter holds the turn rate only):
            // capped after the step, the wheels mixed again.
            if out.speed > self.speed_limit {
                out.speed = self.speed_limit;
                let max = self.config.robot.max_wheel_speed;
                (out.left, out.right) = mix(out.speed, out.delta_omega, max);
            }
            return out;
        }
        // The pose's sine and cosine, for the beams and the arc scan alike.
        let frame = pose.frame();
        let (invalid, newly) = self.integrate_sonar(&pose, &frame, inp.ranges, fresh);
        let mut out = self.navigate(&pose, &frame, inp.goal);
        out.invalid_readings = invalid;
        out.newly_invalid = newly;
        out.fallback = self.mem.fallback;
        out
    }

    fn integrate_sonar(
        &mut self,
        pose: &Pose,
        frame: &PoseFrame,
        ranges: &[f64],
        fresh: u64,
    ) -> (u32, u64) {
        let sp = &self.config.sonar;
        let (mut invalid, mut newly) = (0u32, 0u64);
        let mut front = f64::INFINITY;
        let sa = &self.config.safety;
        // For a while after the stop held the robot, an echo within the stop distance beside
        // the front (up to ±90°) stops the forward motion too: having turned in place next to
        // an obstacle, driving on at once would sweep the disc's side into it.
        let side_watch = self.mem.side_watch_until.is_some_and(|t| self.mem.time < t);
        // PERF: the pose's sine and cosine (`frame`) and the beam's half-width trigonometry are
        // the same for every sonar: computed once per step, not once per reading.
        let beam = BeamShape::new(sp.fov);
        for (i, m) in sp.mounts.iter().enumerate() {
            let Some(&range) = ranges.get(i) else {
                continue;
            };
            let off_axis = wrap_angle(m.angle).abs();
            let in_front = range < sp.max_range && off_axis <= sa.front_half_angle;
            let beside =
                side_watch && range < sa.stop_distance && off_axis <= std::f64::consts::FRAC_PI_2;
            if range.is_finite() && range >= sp.min_range && (in_front || beside) {
                front = front.min(range);
            }
            if fresh & (1u64 << i) == 0 {
                continue;
            }
            let (ox, oy) = frame.point(m.x, m.y);
            // PERF: the beam's axis by rotating the mounting direction, not `sin_cos` per beam.
            let (cos_m, sin_m) = self.mount_axes[i];
            let axis = frame.rotate(cos_m, sin_m);
            // An echo beyond the marking range only clears the cone in front of it: far away,
            // a wide beam cannot say where across its arc the obstacle is.
            let mark = self.config.sonar_marking_range;
            let (range, max_range) = if range.is_finite() && range > mark && range < sp.max_range {
                let clear_to = (range - 0.5 * self.config.grid.hit_thickness).max(sp.min_range);
                (clear_to, clear_to)
            } else {
                (range, sp.max_range)
            };
            let reading = SonarReading {
                origin_x: ox,
                origin_y: oy,
                direction: pose.theta + m.angle,
                fov: sp.fov,
                range,
                min_range: sp.min_range,
                max_range,
            };
            if self
                .map
                .integrate_beam_along(&reading, &beam, axis)
                .is_err()
            {
                invalid += 1;
                newly |= first_invalid(&mut self.mem.invalid_seen, i);
            }
        }
        self.scratch.front_clearance = front;
        (invalid, newly)
    }

    fn stop(&mut self, state: NavState) -> NavOutputs {
        self.scratch.window = None;
        self.mem.state = state;
        self.mem.prev_speed = 0.0;
        self.mem.prev_delta_omega = 0.0;
        NavOutputs::stopped(state)
    }

    fn navigate(&mut self, pose: &Pose, frame: &PoseFrame, goal: Option<(f64, f64)>) -> NavOutputs {
        let goal = goal.filter(|g| g.0.is_finite() && g.1.is_finite());
        let Some(goal) = goal else {
            self.mem.goal = None;
            return self.stop(NavState::Idle);
        };
        if self.mem.goal != Some(goal) {
            self.new_goal(goal);
        }
        if matches!(self.mem.state, NavState::Reached | NavState::Trapped(_)) {
            return self.stop(self.mem.state);
        }
        let dist = pose.distance_to(goal.0, goal.1);
        if dist <= self.config.goal.tolerance {
            return self.stop(NavState::Reached);
        }
        if !self.within_map_limit(pose, goal) {
            return self.stop(NavState::Trapped(TrapReason::OutOfReach));
        }
        if let Some(reason) = self.check_traps(pose, goal, dist) {
            return self.stop(NavState::Trapped(reason));
        }
        self.mem.state = NavState::Navigating;
        match self.drive(pose, frame, goal) {
            Some(out) => out,
            None => {
                // Nowhere to go inside the window: stand still this step.
                if self.config.planner == PlannerKind::Fallback && !self.mem.fallback {
                    self.enter_fallback(pose, goal);
                }
                self.stop(NavState::Navigating)
            }
        }
    }

    fn new_goal(&mut self, goal: (f64, f64)) {
        let m = &mut self.mem;
        m.goal = Some(goal);
        m.state = NavState::Navigating;
        m.facing = None;
        m.best_progress = f64::INFINITY;
        m.best_progress_time = m.time;
        m.goal_blocked_since = None;
        m.enclosed_since = None;
        m.fallback = false;
        m.plan = None;
        m.last_plan_time = f64::NEG_INFINITY;
        m.replans = 0;
    }

    fn enter_fallback(&mut self, pose: &Pose, goal: (f64, f64)) {
        self.mem.fallback = true;
        self.mem.best_progress = f64::INFINITY;
        self.mem.best_progress_time = self.mem.time;
        self.plan_whole_map(pose, goal);
    }

    /// Trap checks; `dist` is the straight distance to the goal.
    fn check_traps(&mut self, pose: &Pose, goal: (f64, f64), dist: f64) -> Option<TrapReason> {
        let t = self.config.traps.clone();
        let now = self.mem.time;
        let s = self.config.grid.cell_size;
        // Goal inside an obstacle, persistently.
        let (gx, gy) = cell_of_point(goal.0, goal.1, s);
        if self.map.is_obstacle(gx, gy) {
            let since = *self.mem.goal_blocked_since.get_or_insert(now);
            if now - since >= t.goal_blocked_time {
                return Some(TrapReason::GoalBlocked);
            }
        } else {
            self.mem.goal_blocked_since = None;
        }
        // Periodically: is the goal enclosed by known obstacles? Is the fallback plan still good?
        if now - self.mem.last_plan_time >= t.replan_period {
            self.mem.last_plan_time = now;
            if self.goal_reachable(pose, goal) {
                self.mem.enclosed_since = None;
            } else {
                let since = *self.mem.enclosed_since.get_or_insert(now);
                if now - since >= t.goal_blocked_time {
                    return Some(TrapReason::GoalEnclosed);
                }
            }
            if self.mem.fallback && !self.plan_still_good(pose) {
                self.plan_whole_map(pose, goal);
                // Progress now counts along the new path; a robot that keeps needing new
                // paths is trapped after `traps.max_replans` of them.
                self.mem.replans += 1;
                if self.mem.replans > t.max_replans {
                    return Some(TrapReason::NoProgress);
                }
                self.mem.best_progress = f64::INFINITY;
                self.mem.best_progress_time = now;
            }
        }
        // Progress: straight distance, or path potential in fallback mode.
        let measure = if self.mem.fallback {
            self.plan_potential_at(pose.x, pose.y).unwrap_or(dist)
        } else {
            dist
        };
        if measure < self.mem.best_progress - t.progress_distance
            || !self.mem.best_progress.is_finite()
        {
            self.mem.best_progress = measure;
            self.mem.best_progress_time = now;
        }
        let stalled = now - self.mem.best_progress_time;
        if stalled >= t.no_progress_time {
            return Some(TrapReason::NoProgress);
        }
        if self.config.planner == PlannerKind::Fallback
            && !self.mem.fallback
            && stalled >= t.stall_time
        {
            self.enter_fallback(pose, goal);
        }
        None
    }

    /// The whole-map plan's potential at a world point, scaled to metres.
    fn plan_potential_at(&self, x: f64, y: f64) -> Option<f64> {
        let plan = self.mem.plan.as_ref()?;
        let s = self.config.grid.cell_size;
        let (ix, iy) = cell_of_point(x, y, s);
        let v = plan.potential[plan.rect.idx(ix, iy)?];
        v.is_finite().then(|| v * s / self.config.cost.ck)
    }

    /// Whether the robot's cell, the goal's and the known map fit in `grid.max_side_cells` cells
    /// in x and in y, with the robot and the goal within [`CELL_COORD_LIMIT`] of the origin as
    /// the map's readings are: the whole-map checks and plans lay out that rectangle (see
    /// [`Self::known_rect`]), which must stay as bounded as the map itself, and its cell
    /// arithmetic must not overflow.
    fn within_map_limit(&self, pose: &Pose, goal: (f64, f64)) -> bool {
        let s = self.config.grid.cell_size;
        // Cells of far points saturate at the ends of i64; their spans are taken in i128.
        let (rx, ry) = cell_of_point(pose.x, pose.y, s);
        let (gx, gy) = cell_of_point(goal.0, goal.1, s);
        if [rx, ry, gx, gy]
            .iter()
            .any(|v| v.unsigned_abs() >= CELL_COORD_LIMIT as u64)
        {
            return false;
        }
        let (mut x_lo, mut x_hi) = (rx.min(gx) as i128, rx.max(gx) as i128);
        let (mut y_lo, mut y_hi) = (ry.min(gy) as i128, ry.max(gy) as i128);
        if let Some(b) = self.map.bounds() {
            x_lo = x_lo.min(b.ix_min as i128);
            x_hi = x_hi.max(b.ix_max as i128);
            y_lo = y_lo.min(b.iy_min as i128);
            y_hi = y_hi.max(b.iy_max as i128);
        }
        let max = self.config.grid.max_side_cells as i128;
        x_hi - x_lo < max && y_hi - y_lo < max
    }

    /// The rectangle of the known map (every cell the sonar touched), the robot and the goal,
    /// grown by the planning margin plus the cost kernel's reach: unknown cells count as free and
    /// the free ring around everything lets a path go round.
    fn known_rect(&self, robot: (i64, i64), goal_cell: (i64, i64)) -> CellRect {
        let one = |(ix, iy): (i64, i64)| CellRect {
            ix0: ix,
            iy0: iy,
            width: 1,
            height: 1,
        };
        let mut rect = one(robot).union(&one(goal_cell));
        if let Some(b) = self.map.bounds() {
            rect = rect.union(&CellRect {
                ix0: b.ix_min,
                iy0: b.iy_min,
                width: (b.ix_max - b.ix_min + 1) as usize,
                height: (b.iy_max - b.iy_min + 1) as usize,
            });
        }
        rect.grown(self.config.traps.plan_margin.max(1) + self.kernel.radius_cells() as usize)
    }

    /// Whether a path over the known map joins the robot's cell to the goal's cell, moving
    /// through any cell that is not an obstacle (no inflation: a gap too narrow for the robot is
    /// the no-progress check's business, not an enclosure).
    fn goal_reachable(&mut self, pose: &Pose, goal: (f64, f64)) -> bool {
        let s = self.config.grid.cell_size;
        let robot = cell_of_point(pose.x, pose.y, s);
        let goal_cell = cell_of_point(goal.0, goal.1, s);
        let rect = self.known_rect(robot, goal_cell);
        let (Some(gi), Some(ri)) = (
            rect.idx(goal_cell.0, goal_cell.1),
            rect.idx(robot.0, robot.1),
        ) else {
            return false;
        };
        let sc = &mut self.scratch;
        let free = &mut sc.free;
        free.clear();
        free.resize(rect.n_cells(), 1);
        // PERF: the obstacles are read row by row from the map, not asked for cell by cell.
        self.map.for_each_obstacle_in(rect, |ix, iy| {
            free[(iy - rect.iy0) as usize * rect.width + (ix - rect.ix0) as usize] = 0;
        });
        free[ri] = 1;
        free[gi] = 1;
        // PERF: only whether the robot is reached matters: a flood fill over the free cells,
        // with no cost grid and no potentials.
        sc.dijkstra
            .reaches_free(rect.width, rect.height, free, gi, ri)
            .unwrap_or(false)
    }

    /// Whether the fallback plan can still be followed: part of its path lies near the robot,
    /// and no cell of the path from there on has become impassable on the current map.
    fn plan_still_good(&mut self, pose: &Pose) -> bool {
        let Some(plan) = self.mem.plan.as_ref() else {
            return false;
        };
        let s = self.config.grid.cell_size;
        let robot = cell_of_point(pose.x, pose.y, s);
        let reach = (self.config.window.width.max(self.config.window.height) / 2) as i64;
        let Some(from) = plan
            .path
            .iter()
            .rposition(|&(ix, iy)| (ix - robot.0).abs() <= reach && (iy - robot.1).abs() <= reach)
        else {
            return false;
        };
        let guard = self.escape_reach();
        let sc = &mut self.scratch;
        let r = self.kernel.radius_cells();
        list_obstacles(&self.map, plan.rect, r, None, &mut sc.obstacles);
        let (w, h) = (plan.rect.width, plan.rect.height);
        self.kernel
            .fill_costs_listed(w, h, &sc.obstacles, &mut sc.costs);
        let goal_end = plan.path.len().saturating_sub(1);
        plan.path[from..].iter().enumerate().all(|(k, &(ix, iy))| {
            // The goal's own cell may sit in an inflation (it is reached within tolerance), and
            // so may the cells the robot leaves an inflation by (see `plan_whole_map`).
            from + k == goal_end
                || ((ix - robot.0).abs() <= guard && (iy - robot.1).abs() <= guard)
                || plan
                    .rect
                    .idx(ix, iy)
                    .is_some_and(|i| sc.costs[i].is_finite())
        })
    }

    /// How far, in cells (square neighbourhood), a robot inside an inflation may plan through
    /// inflated cells to leave it: the inflation's width plus one cell.
    fn escape_reach(&self) -> i64 {
        (self.config.robot.radius / self.config.grid.cell_size).ceil() as i64 + 1
    }

    /// Plans from the goal over the known map (unknown cells free) and keeps the plan for the
    /// fallback mode's local goals.
    fn plan_whole_map(&mut self, pose: &Pose, goal: (f64, f64)) {
        let s = self.config.grid.cell_size;
        let robot = cell_of_point(pose.x, pose.y, s);
        let goal_cell = cell_of_point(goal.0, goal.1, s);
        let rect = self.known_rect(robot, goal_cell);
        self.mem.plan = None;
        let (Some(gi), Some(ri)) = (
            rect.idx(goal_cell.0, goal_cell.1),
            rect.idx(robot.0, robot.1),
        ) else {
            return;
        };
        let guard = self.escape_reach();
        let map = &self.map;
        let sc = &mut self.scratch;
        let r = self.kernel.radius_cells();
        list_obstacles(map, rect, r, Some(robot), &mut sc.obstacles);
        self.kernel
            .fill_costs_listed(rect.width, rect.height, &sc.obstacles, &mut sc.costs);
        let ck = self.config.cost.ck;
        let escape = self.config.cost.escape_cost();
        // As in the window, a robot inside an inflation (it came close to an obstacle) may leave
        // through the inflated cells around it at a high cost, or no path would start from its
        // cell at all; so may a robot that no path leaves otherwise (overlapping inflations
        // close it in).
        let leave_through_inflation = |costs: &mut [f64]| {
            for (idx, c) in costs.iter_mut().enumerate() {
                let (ix, iy) = rect.cell(idx);
                if !c.is_finite()
                    && (ix - robot.0).abs() <= guard
                    && (iy - robot.1).abs() <= guard
                    && !map.is_obstacle(ix, iy)
                {
                    *c = escape;
                }
            }
        };
        let mut escaped = !sc.costs[ri].is_finite();
        if escaped {
            leave_through_inflation(&mut sc.costs);
        }
        let mut potential = Vec::new();
        loop {
            // The robot's own cell is a ground node even inside the inflation or marked (the
            // robot is there), and so is the goal's cell inside the inflation but not inside an
            // obstacle (the goal counts within its tolerance).
            for (idx, (ix, iy)) in [(ri, robot), (gi, goal_cell)] {
                if !sc.costs[idx].is_finite() && (idx == ri || !map.is_obstacle(ix, iy)) {
                    sc.costs[idx] = ck;
                }
            }
            if sc.grid.reset(rect.width, rect.height, &sc.costs).is_err() {
                return;
            }
            let ok = sc.dijkstra.potential(&sc.grid, gi, &mut potential).is_ok();
            if ok && potential[ri].is_finite() {
                break;
            }
            if !ok || escaped {
                return;
            }
            escaped = true;
            leave_through_inflation(&mut sc.costs);
        }
        let mut path = vec![robot];
        let mut idx = ri;
        while potential[idx] > 0.0 {
            match descend(&potential, &rect, idx) {
                Some(next) => {
                    idx = next;
                    path.push(rect.cell(idx));
                }
                None => break,
            }
        }
        self.mem.plan = Some(GlobalPlan {
            rect,
            potential,
            path,
        });
    }

    /// The fallback local goal: the farthest cell of the plan's path that lies in the window
    /// and that the robot can reach there; when none can, the reachable window cell with the
    /// lowest plan potential.
    fn plan_local_goal(
        plan: &GlobalPlan,
        rect: &CellRect,
        reachable: impl Fn(usize) -> bool,
    ) -> Option<usize> {
        let on_path = plan.path.iter().rev().find_map(|&(ix, iy)| {
            let wi = rect.idx(ix, iy)?;
            reachable(wi).then_some(wi)
        });
        if on_path.is_some() {
            return on_path;
        }
        let mut low: Option<(f64, usize)> = None;
        for idx in 0..rect.n_cells() {
            if !reachable(idx) {
                continue;
            }
            let (ix, iy) = rect.cell(idx);
            let Some(pi) = plan.rect.idx(ix, iy) else {
                continue;
            };
            let g = plan.potential[pi];
            if g.is_finite() && low.is_none_or(|(bg, _)| g < bg) {
                low = Some((g, idx));
            }
        }
        low.map(|(_, i)| i)
    }

    /// The window step: costs, VA, local goal, VB, φ, fuzzy, wheels. `None` when no local goal
    /// or direction can be found.
    fn drive(&mut self, pose: &Pose, frame: &PoseFrame, goal: (f64, f64)) -> Option<NavOutputs> {
        let s = self.config.grid.cell_size;
        let bearing = crate::fmath::atan2(goal.1 - pose.y, goal.0 - pose.x);
        let facing = Facing::choose(
            self.mem.facing,
            bearing,
            self.config.window.facing_hysteresis,
        );
        self.mem.facing = Some(facing);
        let robot = cell_of_point(pose.x, pose.y, s);
        let rect = window_rect(robot, facing, &self.config.window);
        let ri = rect.idx(robot.0, robot.1)?;
        let map = &self.map;
        let sc = &mut self.scratch;
        // The robot's own cell is never an obstacle: the robot is there. (An echo spread over a
        // wide beam can mark it when a wall is close; taken as an obstacle it would leave no
        // potential at all and stop the robot for good.)
        list_obstacles(
            map,
            rect,
            self.kernel.radius_cells(),
            Some(robot),
            &mut sc.obstacles,
        );
        let key = (rect.width, rect.height, ri);
        if sc.win_key != Some(key) || sc.win_obstacles != sc.obstacles {
            sc.win_key = None;
            self.kernel.fill_costs_listed(
                rect.width,
                rect.height,
                &sc.obstacles,
                &mut sc.win_costs,
            );
            std::mem::swap(&mut sc.win_obstacles, &mut sc.obstacles);
            sc.win_key = Some(key);
        }
        sc.costs.clear();
        sc.costs.extend_from_slice(&sc.win_costs);
        let escape = self.config.cost.escape_cost();
        let leave_through_inflation = |costs: &mut [f64]| {
            for (idx, c) in costs.iter_mut().enumerate() {
                let (ix, iy) = rect.cell(idx);
                if !c.is_finite() && (idx == ri || !map.is_obstacle(ix, iy)) {
                    *c = escape;
                }
            }
        };
        // The robot inside an inflation (a close echo) may leave through inflated cells at a
        // high cost; obstacle cells stay impassable. So may a robot whose free cells in the
        // window hold no local goal (overlapping inflations close it in): standing still, it
        // would see the same map, and stay there for good.
        let mut escaped = !sc.costs[ri].is_finite();
        if escaped {
            leave_through_inflation(&mut sc.costs);
        }
        let plan = self.mem.plan.as_ref().filter(|_| self.mem.fallback);
        let wp = &self.config.window;
        let parallel = wp.parallel_min_cells > 0 && rect.n_cells() >= wp.parallel_min_cells;
        let lg = loop {
            let same_grid = sc.win_grid.width() == rect.width
                && sc.win_grid.height() == rect.height
                && same_bits(sc.win_grid.costs(), &sc.costs);
            if !same_grid {
                sc.va_source = None;
                sc.vb_source = None;
                sc.win_grid.reset(rect.width, rect.height, &sc.costs).ok()?;
            }
            if sc.va_source != Some(ri) {
                sc.va_source = None;
                // A large window computes VB beside VA on a second thread, from a guess of the
                // local goal made with every traversable cell counted reachable. The local goal
                // is then chosen from VA as always; when the guess was right (the usual case)
                // its VB is ready, otherwise VB is computed again below.
                let guess = if parallel {
                    let grid = &sc.win_grid;
                    choose_local_goal(
                        plan,
                        &rect,
                        pose,
                        goal,
                        s,
                        |i| grid.is_traversable(i),
                        &mut sc.border,
                    )
                } else {
                    None
                };
                match guess {
                    Some(g) => {
                        sc.vb_source = None;
                        sc.dijkstra
                            .potentials_pair(
                                &mut sc.dijkstra_b,
                                &sc.win_grid,
                                ri,
                                g,
                                &mut sc.va,
                                &mut sc.vb,
                            )
                            .ok()?;
                        sc.vb_source = Some(g);
                    }
                    None => sc.dijkstra.potential(&sc.win_grid, ri, &mut sc.va).ok()?,
                }
                sc.va_source = Some(ri);
            }
            let va = &sc.va;
            let found = choose_local_goal(
                plan,
                &rect,
                pose,
                goal,
                s,
                |i| va[i].is_finite(),
                &mut sc.border,
            );
            match found {
                Some(lg) => break lg,
                None if !escaped => {
                    escaped = true;
                    leave_through_inflation(&mut sc.costs);
                }
                None => return None,
            }
        };
        if sc.vb_source != Some(lg) {
            sc.vb_source = None;
            sc.dijkstra.potential(&sc.win_grid, lg, &mut sc.vb).ok()?;
            sc.vb_source = Some(lg);
        }
        sc.v.clear();
        sc.v.extend(sc.va.iter().zip(&sc.vb).map(|(a, b)| a + b));
        sc.window = Some(rect);
        let (lix, liy) = rect.cell(lg);
        let lgp = cell_center(lix, liy, s);
        let goal_bearing =
            wrap_angle(crate::fmath::atan2(lgp.1 - pose.y, lgp.0 - pose.x) - pose.theta);
        use std::f64::consts::FRAC_PI_2;
        /// How long after the stop last held the robot echoes beside the front also stop it, s.
        const SIDE_WATCH_S: f64 = 2.0;
        let phi = if lg == ri {
            goal_bearing.clamp(-FRAC_PI_2, FRAC_PI_2)
        } else {
            // Where the minimum-cost path is one lookahead from the robot: down VB from the
            // robot's cell. When it lies beside or behind the robot, the 180° arc cannot see it
            // and its minimum may sit on the wrong side: turn toward the path instead.
            let steps = (self.config.heading.lookahead / s).ceil().max(1.0) as usize;
            let mut idx = ri;
            for _ in 0..steps {
                match descend(&sc.vb, &rect, idx) {
                    Some(next) => idx = next,
                    None => break,
                }
            }
            let (tix, tiy) = rect.cell(idx);
            let tp = cell_center(tix, tiy, s);
            let path_bearing =
                wrap_angle(crate::fmath::atan2(tp.1 - pose.y, tp.0 - pose.x) - pose.theta);
            if idx != ri && path_bearing.abs() > FRAC_PI_2 {
                // A path behind: keep turning the way the robot already turns (the sign of the
                // last Δω). Following the bearing's sign instead, the robot dithers on the spot
                // where the path leaves straight behind it, as the sign flips with each turn.
                let prev = self.mem.prev_delta_omega;
                if prev != 0.0 {
                    FRAC_PI_2.copysign(prev)
                } else {
                    FRAC_PI_2.copysign(path_bearing)
                }
            } else {
                self.arc
                    .min_potential_direction(pose, frame, &sc.v, &rect, s, goal_bearing)?
            }
        };
        let dw = self.heading_ctl.evaluate(phi, self.mem.prev_delta_omega);
        let sa = &self.config.safety;
        let ramp = ((sc.front_clearance - sa.stop_distance)
            / (sa.slow_distance - sa.stop_distance))
            .clamp(0.0, 1.0);
        // Short of the stop distance the cap does not fall below `safety.creep_speed`: on the
        // linear ramp alone the speed shrinks with the distance left, the robot comes ever
        // closer to the stop distance without reaching it, and it neither stops (and turns
        // away, below) nor gets anywhere.
        let cap = if ramp > 0.0 {
            (self.config.robot.max_wheel_speed * ramp).max(sa.creep_speed)
        } else {
            0.0
        };
        let cap = cap.min(self.speed_limit);
        let speed = self.speed_ctl.evaluate(phi, self.mem.prev_speed).min(cap);
        // Held by the safety stop (nothing may move forward), the robot turns in place at
        // least at `safety.held_turn`, the way it was already turning while held, until its
        // front clears. Following φ alone, which swings from side to side as the robot turns
        // by a few degrees, it dithers on the spot in front of the obstacle.
        if cap <= 0.0 {
            self.mem.side_watch_until = Some(self.mem.time + SIDE_WATCH_S);
        }
        let dw = if cap <= 0.0 {
            let prev = self.mem.prev_delta_omega;
            let side = if self.mem.prev_speed <= 0.0 && prev != 0.0 {
                prev
            } else if phi != 0.0 {
                phi
            } else {
                1.0
            };
            let min_turn = sa.held_turn * self.config.robot.max_wheel_speed;
            dw.abs().max(min_turn).copysign(side)
        } else {
            dw
        };
        self.mem.prev_delta_omega = dw;
        self.mem.prev_speed = speed;
        let (left, right) = mix(speed, dw, self.config.robot.max_wheel_speed);
        Some(NavOutputs {
            left,
            right,
            phi,
            delta_omega: dw,
            speed,
            local_goal: Some(lgp),
            state: NavState::Navigating,
            fallback: self.mem.fallback,
            invalid_readings: 0,
            newly_invalid: 0,
            invalid_pose: false,
        })
    }
}

/// Lists in `out` the obstacle cells of `map` in `rect` grown by `margin` cells, leaving out
/// `except`, as offsets (ix − ix0, iy − iy0) from `rect`'s first cell: the obstacles that
/// [`crate::costmap::CostKernel::fill_costs`] of `rect` finds, for `fill_costs_listed`.
fn list_obstacles(
    map: &OccupancyGrid,
    rect: CellRect,
    margin: i64,
    except: Option<(i64, i64)>,
    out: &mut Vec<(i64, i64)>,
) {
    out.clear();
    map.for_each_obstacle_in(rect.grown(margin as usize), |ix, iy| {
        if Some((ix, iy)) != except {
            out.push((ix - rect.ix0, iy - rect.iy0));
        }
    });
}

/// Whether two cost arrays are equal bit for bit.
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
}

/// The local goal among the window cells that `reachable` admits: from the whole-map path in
/// fallback mode (`plan`), by the window rule otherwise.
fn choose_local_goal(
    plan: Option<&GlobalPlan>,
    rect: &CellRect,
    pose: &Pose,
    goal: (f64, f64),
    s: f64,
    reachable: impl Fn(usize) -> bool,
    border: &mut Vec<usize>,
) -> Option<usize> {
    match plan {
        Some(plan) => Navigator::plan_local_goal(plan, rect, reachable),
        None => local_goal(rect, (pose.x, pose.y), goal, s, reachable, border),
    }
}

/// The neighbour of `idx` with the lowest potential, when it is lower than `idx`'s (fixed
/// neighbour order breaks ties).
fn descend(potential: &[f64], rect: &CellRect, idx: usize) -> Option<usize> {
    let (ix, iy) = rect.cell(idx);
    let mut best = (potential[idx], None);
    for (dx, dy) in [
        (1, 0),
        (0, 1),
        (-1, 0),
        (0, -1),
        (1, 1),
        (-1, 1),
        (-1, -1),
        (1, -1),
    ] {
        if let Some(n) = rect.idx(ix + dx, iy + dy) {
            if potential[n] < best.0 {
                best = (potential[n], Some(n));
            }
        }
    }
    best.1
}

/// Marks sonar `i` in `seen` as having given an invalid reading; returns its bit when this was
/// its first (to be reported once), else 0.
pub(crate) fn first_invalid(seen: &mut u64, i: usize) -> u64 {
    let bit = 1u64 << i;
    let first = *seen & bit == 0;
    *seen |= bit;
    if first {
        bit
    } else {
        0
    }
}

/// left = speed − Δω, right = speed + Δω, limited to ±`max` keeping the turn: the average speed
/// gives way first, then Δω itself is clamped to ±`max`. A speed or Δω that is not finite (or a
/// `max` that is not a finite non-negative number) stops both wheels.
pub fn mix(speed: f64, delta_omega: f64, max: f64) -> (f64, f64) {
    if !(speed.is_finite() && delta_omega.is_finite() && max.is_finite() && max >= 0.0) {
        return (0.0, 0.0);
    }
    let dw = delta_omega.clamp(-max, max);
    let room = max - dw.abs();
    let v = speed.clamp(-room, room);
    (v - dw, v + dw)
}
