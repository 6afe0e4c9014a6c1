//! The closed loop in simulation: navigator, dead reckoning and plant, stepped at a fixed period.
//!
//! The navigator sees only what a real robot sees: sonar ranges and the pose from dead reckoning
//! of the wheel encoders. The plant knows the true pose and the true map. A run ends when the
//! navigator reports the goal reached or a trap, the robot collides, or the time limit passes.

use crate::config::Config;
use crate::geom::{wrap_angle, Pose};
use crate::grid::KnownMap;
use crate::navigator::{NavInputs, NavOutputs, NavState, Navigator, TrapReason};
use crate::odometry::Odometry;
use crate::plant::world::World;
use crate::plant::{Plant, PlantConfig};
use crate::text::Num;
use serde::{Deserialize, Serialize};

/// Parameters of a simulated run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimParams {
    /// Control rate in Hz (default 50).
    pub control_rate_hz: f64,
    /// Time limit in seconds; `None` takes the world's.
    pub time_limit_s: Option<f64>,
    /// The navigator's speed limit from the start, m/s, as a ground station's change of speed
    /// sets it on the robot; `None` (the default): no cap.
    pub speed_limit: Option<f64>,
}

impl Default for SimParams {
    fn default() -> Self {
        SimParams {
            control_rate_hz: 50.0,
            time_limit_s: None,
            speed_limit: None,
        }
    }
}

/// An error that stops a run before it starts.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    /// The navigator's configuration is invalid.
    #[error("navigator: {0}")]
    Navigator(String),
    /// The plant refused its configuration or start.
    #[error("plant: {0}")]
    Plant(String),
    /// A simulation parameter is invalid.
    #[error("simulation: {0}")]
    Params(String),
    /// The goal lies outside the world's map.
    #[error(
        "goal ({}, {}) is outside the map (x in [{}, {}), y in [{}, {}))",
        Num(*.x),
        Num(*.y),
        Num(*.x0),
        Num(*.x1),
        Num(*.y0),
        Num(*.y1)
    )]
    GoalOutside {
        /// Goal x.
        x: f64,
        /// Goal y.
        y: f64,
        /// Map extent.
        x0: f64,
        /// Map extent.
        y0: f64,
        /// Map extent.
        x1: f64,
        /// Map extent.
        y1: f64,
    },
}

/// What one control step did, for logs and figures.
#[derive(Debug, Clone)]
pub struct StepRecord<'a> {
    /// Simulated time at the end of the step, s.
    pub t: f64,
    /// True pose after the step.
    pub true_pose: Pose,
    /// Believed pose the navigator used in the step.
    pub believed_pose: Pose,
    /// The navigator's outputs.
    pub nav: NavOutputs,
    /// The sonar ranges the navigator saw.
    pub ranges: &'a [f64],
    /// The navigator after the step (its map, its last window).
    pub navigator: &'a Navigator,
}

/// How a run ended, with its measures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimOutcome {
    /// Name of the world.
    pub world: String,
    /// The navigator reached the goal.
    pub reached: bool,
    /// The navigator gave up.
    pub trapped: bool,
    /// Why, when trapped.
    pub trap_reason: Option<String>,
    /// The robot touched an obstacle.
    pub collided: bool,
    /// The time limit passed first.
    pub timed_out: bool,
    /// Simulated time, s.
    pub time_s: f64,
    /// Length of the true trajectory, m.
    pub path_length_m: f64,
    /// Smallest distance between the robot's rim and an obstacle cell, m.
    pub min_clearance_m: f64,
    /// Sum of |Δθ| of the true pose, rad.
    pub total_turn_rad: f64,
    /// Control steps run.
    pub steps: u64,
    /// Distance from the final true pose to the goal, m.
    pub final_goal_distance_m: f64,
    /// Distance between the final believed and true positions, m.
    pub final_odometry_error_m: f64,
}

/// The plant that matches a navigator configuration: the same wheel base, top speed, radius
/// and sonar ring, exact sensors (no noise).
pub fn plant_for(cfg: &Config) -> PlantConfig {
    let mut p = PlantConfig::default();
    p.kinematics.wheel_base = cfg.robot.wheel_base;
    p.kinematics.max_wheel_speed = cfg.robot.max_wheel_speed;
    p.kinematics.robot_radius = cfg.robot.radius;
    p.sonar = cfg.sonar.clone();
    p
}

/// Distance from (x, y) to the nearest blocked cell's square, searched within `limit` metres
/// (returns `limit` when none is nearer).
pub fn clearance(map: &KnownMap, x: f64, y: f64, limit: f64) -> f64 {
    let s = map.placement.cell_size;
    let Some((r0, c0)) = map.cell_of(x, y) else {
        return 0.0;
    };
    let n = (limit / s).ceil() as i64 + 1;
    let mut best = limit;
    for dr in -n..=n {
        for dc in -n..=n {
            let (r, c) = (r0 as i64 + dr, c0 as i64 + dc);
            let blocked = map.blocked.get_signed(r, c).copied().unwrap_or(true);
            if !blocked {
                continue;
            }
            // The cell square, in world coordinates (cells outside the map count as blocked).
            let h = map.blocked.height() as i64;
            let x0 = map.placement.origin_x + c as f64 * s;
            let y0 = map.placement.origin_y + (h - 1 - r) as f64 * s;
            let dx = (x0 - x).max(0.0).max(x - (x0 + s));
            let dy = (y0 - y).max(0.0).max(y - (y0 + s));
            best = best.min(crate::fmath::hypot(dx, dy));
        }
    }
    best
}

/// The measures of a run, taken step by step: path length, turning, clearance, and how it
/// ended. The closed loop here and the runs through the robot's runtime share it, so that
/// both report the same quantities the same way.
#[derive(Debug, Clone)]
pub struct RunMeter {
    out: SimOutcome,
    prev: Pose,
    radius: f64,
}

impl RunMeter {
    /// A run of `world` from its start, for a robot of `radius` whose true pose is `start`.
    pub fn new(world: &World, start: Pose, radius: f64) -> Self {
        RunMeter {
            out: SimOutcome {
                world: world.name.clone(),
                reached: false,
                trapped: false,
                trap_reason: None,
                collided: false,
                timed_out: false,
                time_s: 0.0,
                path_length_m: 0.0,
                min_clearance_m: clearance(&world.map, world.start.x, world.start.y, 2.0) - radius,
                total_turn_rad: 0.0,
                steps: 0,
                final_goal_distance_m: 0.0,
                final_odometry_error_m: 0.0,
            },
            prev: start,
            radius,
        }
    }

    /// Step `k` (from 1) ended at time `t` with the robot at `now` on the true `map`.
    pub fn step(&mut self, map: &KnownMap, now: Pose, k: u64, t: f64) {
        let out = &mut self.out;
        out.path_length_m += self.prev.distance_to(now.x, now.y);
        out.total_turn_rad += wrap_angle(now.theta - self.prev.theta).abs();
        // PERF: only obstacles nearer than the smallest clearance so far can lower it, so the
        // search radius shrinks as the run goes on.
        let limit = (out.min_clearance_m + self.radius).clamp(0.0, 2.0) + 1e-9;
        let cl = clearance(map, now.x, now.y, limit) - self.radius;
        out.min_clearance_m = out.min_clearance_m.min(cl);
        self.prev = now;
        out.steps = k;
        out.time_s = t;
    }

    /// Records how the step ended; true when the run is over (a collision, the goal, a trap).
    pub fn end_step(&mut self, collided: bool, state: NavState) -> bool {
        let out = &mut self.out;
        if collided {
            out.collided = true;
            return true;
        }
        match state {
            NavState::Reached => {
                out.reached = true;
                true
            }
            NavState::Trapped(reason) => {
                out.trapped = true;
                out.trap_reason = Some(trap_name(reason).to_string());
                true
            }
            _ => false,
        }
    }

    /// The measures so far.
    pub fn outcome(&self) -> &SimOutcome {
        &self.out
    }

    /// The outcome, with the true pose `end` and the believed pose at the end: a run that was
    /// neither reached, trapped nor collided timed out.
    pub fn finish(mut self, end: Pose, believed: Pose, goal: (f64, f64)) -> SimOutcome {
        let out = &mut self.out;
        out.timed_out = !(out.reached || out.trapped || out.collided);
        out.final_goal_distance_m = end.distance_to(goal.0, goal.1);
        out.final_odometry_error_m = end.distance_to(believed.x, believed.y);
        self.out
    }
}

/// The time limit of a run of `world` (`time_limit_s`, or the world's own), after checking
/// that it is positive and that the world's goal lies on its map.
pub fn run_time_limit(world: &World, time_limit_s: Option<f64>) -> Result<f64, SimError> {
    let limit = time_limit_s.unwrap_or(world.time_limit_s);
    if !(limit.is_finite() && limit > 0.0) {
        return Err(SimError::Params(format!(
            "time limit must be positive (got {})",
            Num(limit)
        )));
    }
    let (x0, y0, x1, y1) = world.map.extent();
    let (gx, gy) = world.goal;
    // The map's cells cover [x0, x1) × [y0, y1): a goal on the far edges lies in no cell, as
    // `robot plan` says of it.
    if world.map.cell_of(gx, gy).is_none() {
        return Err(SimError::GoalOutside {
            x: gx,
            y: gy,
            x0,
            y0,
            x1,
            y1,
        });
    }
    Ok(limit)
}

/// Runs the closed loop on `world` from its start to its goal.
///
/// `on_step` sees every control step (for logs, figures and progress). Returns the outcome and
/// the navigator as it ended (its map memory, for figures).
pub fn run(
    world: &World,
    nav_config: &Config,
    plant_config: &PlantConfig,
    params: &SimParams,
    mut on_step: impl FnMut(&StepRecord<'_>),
) -> Result<(SimOutcome, Navigator), SimError> {
    if !(params.control_rate_hz.is_finite() && params.control_rate_hz > 0.0) {
        return Err(SimError::Params(format!(
            "control_rate_hz must be positive (got {})",
            Num(params.control_rate_hz)
        )));
    }
    let limit = run_time_limit(world, params.time_limit_s)?;
    let mut nav =
        Navigator::new(nav_config.clone()).map_err(|e| SimError::Navigator(e.to_string()))?;
    nav.set_speed_limit(params.speed_limit)
        .map_err(SimError::Params)?;
    let mut plant =
        Plant::in_world(plant_config.clone(), world).map_err(|e| SimError::Plant(e.to_string()))?;
    let mut odo = Odometry::new(world.start, nav_config.robot.wheel_base);
    let (l0, r0) = plant.wheel_distances();
    odo.update(l0, r0);
    let dt = 1.0 / params.control_rate_hz;
    let n_steps_max = (limit / dt).ceil() as u64;
    let mut meter = RunMeter::new(
        world,
        plant.true_pose(),
        plant_config.kinematics.robot_radius,
    );
    let mut ranges = Vec::new();
    for k in 1..=n_steps_max {
        ranges.clear();
        ranges.extend_from_slice(plant.sonar_ranges());
        let believed = odo.pose();
        let inputs = NavInputs {
            pose: believed,
            goal: Some(world.goal),
            ranges: &ranges,
        };
        let nav_out = nav.step(&inputs, dt);
        plant
            .step(nav_out.left, nav_out.right, dt)
            .map_err(|e| SimError::Plant(e.to_string()))?;
        let (l, r) = plant.wheel_distances();
        odo.update(l, r);
        let now = plant.true_pose();
        meter.step(&world.map, now, k, k as f64 * dt);
        on_step(&StepRecord {
            t: meter.outcome().time_s,
            true_pose: now,
            believed_pose: believed,
            nav: nav_out,
            ranges: &ranges,
            navigator: &nav,
        });
        if meter.end_step(plant.collided(), nav_out.state) {
            break;
        }
    }
    let out = meter.finish(plant.true_pose(), odo.pose(), world.goal);
    Ok((out, nav))
}

/// A trap reason's short name, as in logs and JSON.
pub fn trap_name(reason: TrapReason) -> &'static str {
    match reason {
        TrapReason::GoalBlocked => "goal_blocked",
        TrapReason::GoalEnclosed => "goal_enclosed",
        TrapReason::NoProgress => "no_progress",
        TrapReason::OutOfReach => "out_of_reach",
    }
}
