//! The navigator's configuration: one TOML document, every key with a documented default.
//!
//! Unknown keys are rejected with their name (serde `deny_unknown_fields` on every section), and
//! [`Config::validate`] names the first bad value. `robot config` prints [`Config::to_toml`].

use crate::costmap::CostParams;
use crate::fuzzy::FuzzyParams;
use crate::heading::HeadingParams;
use crate::occupancy::OccupancyParams;
pub use crate::plant::sonar::{SonarLayout as SonarParams, SonarMount};
use crate::text::Num;
pub use crate::vff::VffParams;
use crate::window::WindowParams;
use serde::{Deserialize, Serialize};

/// Fixed-length arrays of numbers in a configuration, read with their length checked: serde's
/// own `[f64; N]` takes the first N values of a longer array and drops the rest without a word
/// (`start = [1, 2, 0.5, 9]` was a start of `[1, 2, 0.5]`). For `#[serde(with = ...)]`.
pub mod exact_len {
    use serde::{de::Error, Deserialize, Deserializer, Serialize, Serializer};

    fn check<const N: usize, E: Error>(v: Vec<f64>) -> Result<[f64; N], E> {
        let n = v.len();
        <[f64; N]>::try_from(v)
            .map_err(|_| E::custom(format!("expected an array of {N} numbers, found {n}")))
    }

    /// Reads `[a, b, …]` of exactly N numbers.
    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<[f64; N], D::Error> {
        check(Vec::<f64>::deserialize(d)?)
    }

    /// Writes the array as it is.
    pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
        v[..].serialize(s)
    }

    /// The same for an optional array (a key that may be left out).
    pub mod option {
        use serde::{Deserialize, Deserializer, Serialize, Serializer};

        /// Reads `[a, b, …]` of exactly N numbers, or nothing.
        pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
            d: D,
        ) -> Result<Option<[f64; N]>, D::Error> {
            Option::<Vec<f64>>::deserialize(d)?
                .map(super::check)
                .transpose()
        }

        /// Writes the array as it is.
        pub fn serialize<S: Serializer, const N: usize>(
            v: &Option<[f64; N]>,
            s: S,
        ) -> Result<S::Ok, S::Error> {
            v.as_ref().map(|a| &a[..]).serialize(s)
        }
    }
}

/// An error in a configuration document.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The TOML did not parse or did not fit the schema (unknown key, wrong type).
    #[error("{0}")]
    Parse(String),
    /// A value is out of its range; the text names the key.
    #[error("invalid configuration: {0}")]
    Invalid(String),
}

/// Which planner drives the robot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum PlannerKind {
    /// The paper's method inside the moving window, plus planning over the whole known map when
    /// the window is caught in a cul-de-sac.
    #[default]
    Fallback,
    /// The paper's method as published: the moving window only.
    Paper,
    /// The baseline: Borenstein and Koren's Virtual Force Field (see [`crate::vff`]).
    Vff,
}

impl PlannerKind {
    /// Every planner, in the order the names list them.
    pub const ALL: [PlannerKind; 3] = [PlannerKind::Fallback, PlannerKind::Paper, PlannerKind::Vff];

    /// The planner's name, as the configuration file writes it.
    pub fn name(self) -> &'static str {
        match self {
            PlannerKind::Fallback => "fallback",
            PlannerKind::Paper => "paper",
            PlannerKind::Vff => "vff",
        }
    }

    /// The planner called `name` (or `default`, the fallback planner's other name).
    pub fn from_name(name: &str) -> Option<PlannerKind> {
        match name {
            "default" => Some(PlannerKind::Fallback),
            _ => Self::ALL.into_iter().find(|p| p.name() == name),
        }
    }
}

/// Geometry and limits of the robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotParams {
    /// Distance between the wheels' contact points, in metres (default 0.4).
    pub wheel_base: f64,
    /// Radius of the disc that holds the robot, in metres (default 0.2).
    pub radius: f64,
    /// Largest wheel rim speed, forward or backward, in m/s (default 0.5).
    pub max_wheel_speed: f64,
}

impl Default for RobotParams {
    fn default() -> Self {
        RobotParams {
            wheel_base: 0.4,
            radius: 0.2,
            max_wheel_speed: 0.5,
        }
    }
}

/// When a goal counts as reached.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GoalParams {
    /// Distance from the goal within which it is reached, in metres (default 0.2).
    pub tolerance: f64,
}

impl Default for GoalParams {
    fn default() -> Self {
        GoalParams { tolerance: 0.2 }
    }
}

/// The widest free ring kept around the known map when planning over it, in cells: the plans
/// and the enclosed-goal check lay out the known map grown by it on every side, which must stay
/// as bounded as the map (`grid.max_side_cells`).
pub const MAX_PLAN_MARGIN: usize = 256;

/// Trap detection and the whole-map fallback.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrapParams {
    /// Time without progress after which the robot is trapped, in seconds (default 30).
    pub no_progress_time: f64,
    /// Progress is a gain of at least this much, in metres (default 0.3).
    pub progress_distance: f64,
    /// How long the goal's cell must be seen as an obstacle before the goal counts as blocked,
    /// in seconds (default 1).
    pub goal_blocked_time: f64,
    /// Time without progress after which the default planner plans over the whole known map,
    /// in seconds (default 3).
    pub stall_time: f64,
    /// Period of whole-map planning (and of the enclosed-goal check), in seconds (default 0.5).
    pub replan_period: f64,
    /// Free cells kept around the known map when planning over it (default 3, at most
    /// [`MAX_PLAN_MARGIN`]).
    pub plan_margin: usize,
    /// Whole-map paths that may be replaced (because the sonar found them blocked) before the
    /// robot counts as trapped (default 20); each new path restarts the progress clock.
    pub max_replans: u32,
}

impl Default for TrapParams {
    fn default() -> Self {
        TrapParams {
            no_progress_time: 30.0,
            progress_distance: 0.3,
            goal_blocked_time: 1.0,
            stall_time: 3.0,
            replan_period: 0.5,
            plan_margin: 3,
            max_replans: 20,
        }
    }
}

/// A speed limit from the sonar, beyond the paper: the average speed (not the turn) is capped
/// as obstacles come close in front, so the robot can still turn in place next to a wall.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SafetyParams {
    /// Echoes nearer than this stop the forward motion, in metres (default 0.1): those in front
    /// (`front_half_angle`), and for 2 s after the stop held the robot also those beside it up
    /// to ±90°.
    pub stop_distance: f64,
    /// Echoes farther than this do not limit the speed, in metres (default 0.6); in between the
    /// cap grows linearly from 0 to `robot.max_wheel_speed`, but not below `creep_speed`.
    pub slow_distance: f64,
    /// Sonars whose axis is within this angle of the robot's heading count as in front, in
    /// radians (default 1.0, about 57°).
    pub front_half_angle: f64,
    /// While the stop holds the robot, it turns in place at least at this Δω, as a fraction of
    /// `robot.max_wheel_speed` (default 0.25), keeping the direction it turns in, until its
    /// front clears.
    pub held_turn: f64,
    /// Echoes farther than `stop_distance` cap the speed at no less than this, in m/s (default
    /// 0.05; at most `robot.max_wheel_speed`): on the linear cap alone a robot driving at an
    /// obstacle slows down as fast as it comes nearer, and never reaches the stop distance.
    pub creep_speed: f64,
}

impl Default for SafetyParams {
    fn default() -> Self {
        SafetyParams {
            stop_distance: 0.1,
            slow_distance: 0.6,
            front_half_angle: 1.0,
            held_turn: 0.25,
            creep_speed: 0.05,
        }
    }
}

/// The whole configuration of a navigator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// `fallback` (default), `paper` or `vff`.
    pub planner: PlannerKind,
    /// Robot geometry and limits.
    pub robot: RobotParams,
    /// The sonar ring.
    pub sonar: SonarParams,
    /// Map memory (occupancy grid) built from the sonar.
    pub grid: OccupancyParams,
    /// Cost map: transition cost, Gaussian bells, inflation.
    pub cost: CostParams,
    /// The moving window.
    pub window: WindowParams,
    /// The 180° arc scan.
    pub heading: HeadingParams,
    /// The fuzzy controllers.
    pub fuzzy: FuzzyParams,
    /// Goal tolerance.
    pub goal: GoalParams,
    /// Trap detection and fallback planning.
    pub traps: TrapParams,
    /// Speed limit near obstacles.
    pub safety: SafetyParams,
    /// Echoes farther than this mark no obstacle, only clear the cone in front of them, in
    /// metres (default 1.2): a 15° beam's arc is a cell wide there, so farther echoes would
    /// paint obstacles a cell beside the real ones and close gaps the robot can pass.
    pub sonar_marking_range: f64,
    /// The VFF baseline's parameters (used when `planner = "vff"`).
    pub vff: VffParams,
}

impl Default for Config {
    fn default() -> Self {
        Config {
            planner: PlannerKind::default(),
            robot: RobotParams::default(),
            sonar: SonarParams::default(),
            grid: OccupancyParams::default(),
            cost: CostParams::default(),
            window: WindowParams::default(),
            heading: HeadingParams::default(),
            fuzzy: FuzzyParams::default(),
            goal: GoalParams::default(),
            traps: TrapParams::default(),
            safety: SafetyParams::default(),
            sonar_marking_range: 1.2,
            vff: VffParams::default(),
        }
    }
}

/// The farthest a sonar may sit from the robot's centre, m.
pub const MAX_MOUNT_OFFSET: f64 = 10.0;

fn positive(name: &str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Invalid(format!(
            "{name} must be positive (got {})",
            Num(v)
        )))
    }
}

/// A TOML error as the project's messages show it: at its line and column of `text` (the whole
/// document, whatever part of it was being read), each line cut to a readable length
/// ([`crate::text::clip_lines`]: TOML's messages quote the document's line), and in words a
/// user reads ([`plain_types`]).
pub fn toml_error(mut e: toml::de::Error, text: &str) -> String {
    e.set_input(Some(text));
    crate::text::clip_lines(&plain_types(&e.to_string()))
}

/// The Rust types a deserializer's message names, and what a configuration's reader calls them.
const TYPE_WORDS: [(&str, &str); 9] = [
    // The narrower ones with their range: `mission_max_items = 65536` is a whole number, 0 or
    // more, and was refused as "expected a whole number, 0 or more".
    ("usize", "a whole number, 0 or more"),
    ("u64", "a whole number, 0 or more"),
    ("u32", "a whole number from 0 to 4294967295"),
    ("u16", "a whole number from 0 to 65535"),
    ("u8", "a whole number from 0 to 255"),
    ("i64", "a whole number"),
    ("i32", "a whole number from -2147483648 to 2147483647"),
    ("f64", "a number"),
    ("f32", "a number"),
];

/// `msg` with "expected usize" and the like said in words ("expected a whole number, 0 or
/// more"), and a number it quotes in backticks that runs to more than 24 characters (`1e99` as
/// the deserializer writes it out: 100 digits) shown as [`Num`] shows it.
fn plain_types(msg: &str) -> String {
    let mut out = String::with_capacity(msg.len());
    let mut rest = msg;
    while let Some(i) = rest.find("expected ") {
        let (head, tail) = rest.split_at(i + "expected ".len());
        out.push_str(head);
        let word_end = tail
            .find(|c: char| !c.is_ascii_alphanumeric())
            .unwrap_or(tail.len());
        match TYPE_WORDS.iter().find(|(t, _)| *t == &tail[..word_end]) {
            Some((_, words)) => out.push_str(words),
            None => out.push_str(&tail[..word_end]),
        }
        rest = &tail[word_end..];
    }
    out.push_str(rest);
    // Long numbers in backticks.
    let mut shown = String::with_capacity(out.len());
    let mut parts = out.split('`');
    if let Some(first) = parts.next() {
        shown.push_str(first);
    }
    for (k, part) in parts.enumerate() {
        shown.push('`');
        // Every other part lies between two backticks.
        match part.parse::<f64>() {
            Ok(v) if k % 2 == 0 && part.len() > 24 => shown.push_str(&Num(v).to_string()),
            _ => shown.push_str(part),
        }
    }
    shown
}

impl Config {
    /// Parses a TOML document; keys not given keep their defaults.
    pub fn from_toml(text: &str) -> Result<Config, ConfigError> {
        let root =
            toml::de::DeTable::parse(text).map_err(|e| ConfigError::Parse(toml_error(e, text)))?;
        Self::from_document(root, text)
    }

    /// [`Config::from_toml`] of `root`, the parsed document `text`, from which the caller may
    /// have taken another program's tables (the robot binary's `[runtime]`). An error still
    /// names the line of `text` it is on. (The document with them taken out and written again
    /// would number its lines otherwise.)
    pub fn from_document(
        root: toml::Spanned<toml::de::DeTable<'_>>,
        text: &str,
    ) -> Result<Config, ConfigError> {
        let cfg = Config::deserialize(toml::de::Deserializer::from(root))
            .map_err(|e| ConfigError::Parse(toml_error(e, text)))?;
        cfg.validate()?;
        Ok(cfg)
    }

    /// The configuration as a TOML document.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).unwrap_or_else(|e| format!("# cannot print configuration: {e}\n"))
    }

    /// Checks every value; the error names the first bad key.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let inv = ConfigError::Invalid;
        positive("robot.wheel_base", self.robot.wheel_base)?;
        positive("robot.radius", self.robot.radius)?;
        positive("robot.max_wheel_speed", self.robot.max_wheel_speed)?;
        use crate::plant::{MAX_ROBOT_SIZE, MAX_SONAR_RANGE, MAX_WHEEL_SPEED, MIN_ROBOT_SIZE};
        for (key, v) in [
            ("robot.wheel_base", self.robot.wheel_base),
            ("robot.radius", self.robot.radius),
        ] {
            if v > MAX_ROBOT_SIZE {
                return Err(inv(format!(
                    "{key} must be at most {MAX_ROBOT_SIZE} m (got {})",
                    Num(v)
                )));
            }
            if v < MIN_ROBOT_SIZE {
                return Err(inv(format!(
                    "{key} must be at least {MIN_ROBOT_SIZE} m (got {})",
                    Num(v)
                )));
            }
        }
        if self.robot.max_wheel_speed > MAX_WHEEL_SPEED {
            return Err(inv(format!(
                "robot.max_wheel_speed must be at most {MAX_WHEEL_SPEED} m/s (got {})",
                Num(self.robot.max_wheel_speed)
            )));
        }
        // The sonar map takes beams narrower than a half-plane only (OccupancyGrid::integrate).
        if !(self.sonar.fov > 0.0 && self.sonar.fov < std::f64::consts::PI) {
            return Err(inv(format!(
                "sonar.fov must be in (0, π) rad (got {})",
                Num(self.sonar.fov)
            )));
        }
        positive("sonar.max_range", self.sonar.max_range)?;
        if self.sonar.max_range > MAX_SONAR_RANGE {
            return Err(inv(format!(
                "sonar.max_range must be at most {MAX_SONAR_RANGE} m (got {})",
                Num(self.sonar.max_range)
            )));
        }
        if self.sonar.mounts.is_empty() {
            return Err(inv(
                "sonar.mounts must hold at least one sonar (with none the robot drives blind)"
                    .into(),
            ));
        }
        if !(self.sonar.min_range.is_finite()
            && self.sonar.min_range >= 0.0
            && self.sonar.min_range < self.sonar.max_range)
        {
            return Err(inv(format!(
                "sonar.min_range must be in [0, sonar.max_range) (got {})",
                Num(self.sonar.min_range)
            )));
        }
        if self.sonar.mounts.len() > 64 {
            return Err(inv(format!(
                "sonar.mounts holds at most 64 sonars (got {})",
                self.sonar.mounts.len()
            )));
        }
        for (i, m) in self.sonar.mounts.iter().enumerate() {
            for (key, v) in [("angle", m.angle), ("x", m.x), ("y", m.y)] {
                if !v.is_finite() {
                    return Err(inv(format!(
                        "sonar.mounts[{i}].{key} is not finite (got {})",
                        Num(v)
                    )));
                }
            }
            // A sonar sits on the robot: within 10 m of its centre (the map's cells are
            // counted from the robot's pose, and 1e300 m put every reading beyond them).
            if m.x * m.x + m.y * m.y > MAX_MOUNT_OFFSET * MAX_MOUNT_OFFSET {
                return Err(inv(format!(
                    "sonar.mounts[{i}] at ({}, {}) m lies more than {MAX_MOUNT_OFFSET} m from the robot's centre",
                    Num(m.x),
                    Num(m.y)
                )));
            }
        }
        positive("goal.tolerance", self.goal.tolerance)?;
        positive("sonar_marking_range", self.sonar_marking_range)?;
        let t = &self.traps;
        positive("traps.no_progress_time", t.no_progress_time)?;
        positive("traps.progress_distance", t.progress_distance)?;
        positive("traps.goal_blocked_time", t.goal_blocked_time)?;
        positive("traps.stall_time", t.stall_time)?;
        positive("traps.replan_period", t.replan_period)?;
        if t.plan_margin > MAX_PLAN_MARGIN {
            return Err(inv(format!(
                "traps.plan_margin must be at most {MAX_PLAN_MARGIN} cells (got {})",
                t.plan_margin
            )));
        }
        let sa = &self.safety;
        if !(sa.stop_distance.is_finite() && sa.stop_distance >= 0.0) {
            return Err(inv(format!(
                "safety.stop_distance must be non-negative (got {})",
                Num(sa.stop_distance)
            )));
        }
        if !(sa.slow_distance.is_finite() && sa.slow_distance > sa.stop_distance) {
            return Err(inv(format!(
                "safety.slow_distance must be greater than safety.stop_distance (got {})",
                Num(sa.slow_distance)
            )));
        }
        positive("safety.front_half_angle", sa.front_half_angle)?;
        if !(sa.held_turn.is_finite() && (0.0..=1.0).contains(&sa.held_turn)) {
            return Err(inv(format!(
                "safety.held_turn must be in [0, 1] (got {})",
                Num(sa.held_turn)
            )));
        }
        if !(sa.creep_speed.is_finite()
            && sa.creep_speed >= 0.0
            && sa.creep_speed <= self.robot.max_wheel_speed)
        {
            return Err(inv(format!(
                "safety.creep_speed must be in [0, robot.max_wheel_speed] (got {})",
                Num(sa.creep_speed)
            )));
        }
        self.grid.validate().map_err(|e| inv(e.to_string()))?;
        self.vff.validate().map_err(inv)?;
        self.cost_params()
            .validate()
            .map_err(|e| inv(format!("cost: {e}")))?;
        // The bells' and the inflation's reach in cells, at the map's cell size.
        crate::costmap::CostKernel::new(&self.cost_params(), self.grid.cell_size)
            .map_err(|e| inv(format!("cost: {e}")))?;
        self.window.validate().map_err(inv)?;
        self.heading.validate().map_err(inv)?;
        self.fuzzy
            .validate()
            .map_err(|(section, e)| inv(format!("fuzzy.{section}: {e}")))?;
        Ok(())
    }

    /// The cost-map parameters with the inflation radius taken from `robot.radius`.
    pub fn cost_params(&self) -> CostParams {
        CostParams {
            robot_radius: self.robot.radius,
            ..self.cost.clone()
        }
    }
}
