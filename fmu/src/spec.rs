//! The FMUs' interfaces, declared once: every variable's name, value reference, type, causality,
//! unit, start value and description. The model description XML and the runtime both read these.

use models::config::Config;
use models::plant::world::World;
use models::text::Num;
use serde::{Deserialize, Serialize};

/// Who sets a variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Causality {
    /// Fixed before the simulation starts (settable until the end of initialization).
    Parameter,
    /// Set by the importer before each step.
    Input,
    /// Computed by the FMU.
    Output,
}

impl Causality {
    /// The attribute value in the model description.
    pub fn as_str(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::Input => "input",
            Causality::Output => "output",
        }
    }
}

/// A variable's FMI type with its start value (or none for calculated outputs).
#[derive(Debug, Clone, PartialEq)]
pub enum Start {
    /// fmi2Real.
    Real(Option<f64>),
    /// fmi2Integer.
    Integer(Option<i32>),
    /// fmi2Boolean.
    Boolean(Option<bool>),
    /// fmi2String.
    String(Option<String>),
}

/// The four FMI 2 variable types.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VarType {
    /// fmi2Real.
    Real,
    /// fmi2Integer.
    Integer,
    /// fmi2Boolean.
    Boolean,
    /// fmi2String.
    String,
}

impl VarType {
    /// The element name in the model description.
    pub fn as_str(self) -> &'static str {
        match self {
            VarType::Real => "Real",
            VarType::Integer => "Integer",
            VarType::Boolean => "Boolean",
            VarType::String => "String",
        }
    }
}

/// One scalar variable.
#[derive(Debug, Clone, PartialEq)]
pub struct Var {
    /// Structured name, e.g. `sonar[3]`.
    pub name: String,
    /// Value reference; equal to the variable's index in [`ModelSpec::vars`].
    pub vr: u32,
    /// Who sets it.
    pub causality: Causality,
    /// Real outputs that only change at communication points are `discrete`.
    pub discrete: bool,
    /// Type and start value.
    pub start: Start,
    /// Unit name, one of [`UNITS`].
    pub unit: Option<&'static str>,
    /// What it means.
    pub description: String,
}

impl Var {
    /// Its type.
    pub fn ty(&self) -> VarType {
        match self.start {
            Start::Real(_) => VarType::Real,
            Start::Integer(_) => VarType::Integer,
            Start::Boolean(_) => VarType::Boolean,
            Start::String(_) => VarType::String,
        }
    }

    /// `continuous`, `discrete` or `fixed`.
    pub fn variability(&self) -> &'static str {
        match (self.causality, self.ty()) {
            (Causality::Parameter, _) => "fixed",
            (_, VarType::Real) if !self.discrete => "continuous",
            _ => "discrete",
        }
    }
}

/// Units used by the models, with their SI base-unit exponents (m, s, rad).
pub const UNITS: [(&str, i32, i32, i32); 6] = [
    ("1", 0, 0, 0),
    ("1/m", -1, 0, 0),
    ("m", 1, 0, 0),
    ("m/s", 1, -1, 0),
    ("rad", 0, 0, 1),
    ("s", 0, 1, 0),
];

/// Log categories every model declares.
pub const LOG_CATEGORIES: [(&str, &str); 3] = [
    ("logEvents", "mode changes, resets, state save and restore"),
    ("logStatusWarning", "invalid inputs that were ignored"),
    (
        "logStatusError",
        "errors: misuse of the API, bad parameters",
    ),
];

/// Which model an instance runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ModelKind {
    /// The navigator (`agvnav`).
    Navigator,
    /// The simulated AGV in its world (`agvplant`).
    Plant,
    /// A trivial model with the navigator's variables, for benchmarks (`agvpass`).
    Passthrough,
}

/// Value references of the navigator's (and the passthrough model's) variables.
#[derive(Debug, Clone, PartialEq)]
pub struct NavRefs {
    /// Pose inputs x, y, theta.
    pub pose: [u32; 3],
    /// Goal inputs.
    pub goal: [u32; 2],
    /// Sonar range inputs, in sonar order.
    pub sonar: Vec<u32>,
    /// Wheel speed outputs, left then right.
    pub wheels: [u32; 2],
    /// Output phi.
    pub phi: u32,
    /// Output `reached`.
    pub reached: u32,
    /// Output `trapped`.
    pub trapped: u32,
    /// Output `invalid_readings`.
    pub invalid_readings: u32,
    /// Parameters: mounts (angle, x, y) per sonar.
    pub mounts: Vec<[u32; 3]>,
    /// Parameters fov, min range, max range.
    pub beam: [u32; 3],
    /// Parameters wheel_base, max_wheel_speed, robot_radius, cell_size, goal_tolerance.
    pub geometry: [u32; 5],
    /// Parameters window_width, window_height (Integer).
    pub window: [u32; 2],
    /// Parameter control_period: 0 = a control step per doStep, else the navigator's own
    /// sample period.
    pub control_period: u32,
    /// Parameter `planner` (String): fallback, paper or vff.
    pub planner: u32,
    /// Output `trap_reason` (Integer): why the navigator is trapped, 0 when it is not.
    pub trap_reason: u32,
    /// Input `speed_limit`: the cap on the average wheel speed (a ground station's change of
    /// speed on the robot).
    pub speed_limit: u32,
    /// Output `speed`: the speed controller's average wheel speed, after the caps.
    pub speed: u32,
    /// Output `delta_omega`: the heading controller's turn.
    pub delta_omega: u32,
    /// Outputs `local_goal_x`, `local_goal_y`.
    pub local_goal: [u32; 2],
    /// Output `fallback` (Boolean): the local goal comes from the whole-map plan.
    pub fallback: u32,
}

/// Value references of the plant's variables.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantRefs {
    /// Wheel speed inputs, left then right.
    pub wheels: [u32; 2],
    /// Dead-reckoned pose outputs x, y, theta.
    pub pose: [u32; 3],
    /// True pose outputs.
    pub true_pose: [u32; 3],
    /// The world's goal (outputs goal_x, goal_y).
    pub goal: [u32; 2],
    /// Sonar range outputs.
    pub sonar: Vec<u32>,
    /// Output `collided`.
    pub collided: u32,
    /// Parameter `world` (String).
    pub world: u32,
    /// Parameter `use_world_start` (Boolean).
    pub use_world_start: u32,
    /// Parameters start_x, start_y, start_theta.
    pub start: [u32; 3],
    /// Parameter `noise` (Boolean).
    pub noise: u32,
    /// Parameter `seed` (Integer).
    pub seed: u32,
    /// Parameters wheel_base, max_wheel_speed, robot_radius.
    pub geometry: [u32; 3],
    /// Parameter `use_world_goal` (Boolean).
    pub use_world_goal: u32,
    /// Parameters target_x, target_y: the goal when use_world_goal is false.
    pub target: [u32; 2],
    /// Parameter `map_cell_size`: the cell size of a MovingAI `.map` world.
    pub map_cell_size: u32,
    /// The noise levels with `noise` on, in the order of [`PLANT_NOISE`].
    pub noise_levels: [u32; 8],
    /// Output `clearance`: from the robot's disc to the nearest obstacle, m.
    pub clearance: u32,
}

/// How far the plant's `clearance` output looks from the robot's disc, m: the output is this
/// when no obstacle is nearer.
pub const CLEARANCE_REACH_M: f64 = 1.0;

/// The plant FMU's noise parameters: name, the plant configuration's key (which its errors
/// name), unit, description. Their start values are `robot sim --noise`'s levels.
pub const PLANT_NOISE: [(&str, &str, &str, &str); 8] = [
    (
        "encoder_noise_per_sqrt_m",
        "noise.encoder.noise_per_sqrt_m",
        "m",
        "with noise: standard deviation of an encoder's error after 1 m of rolling (per sqrt m)",
    ),
    (
        "encoder_left_scale_error",
        "noise.encoder.left_scale_error",
        "1",
        "with noise: scale factor error of the left encoder (0.01 reads 1 % long)",
    ),
    (
        "encoder_right_scale_error",
        "noise.encoder.right_scale_error",
        "1",
        "with noise: scale factor error of the right encoder",
    ),
    (
        "encoder_slip_rate_per_m",
        "noise.encoder.slip_rate_per_m",
        "1/m",
        "with noise: expected slip events per metre a wheel rolls",
    ),
    (
        "encoder_slip_max",
        "noise.encoder.slip_max",
        "m",
        "with noise: largest extra distance one slip counts",
    ),
    (
        "sonar_range_std",
        "noise.sonar.range_std",
        "m",
        "with noise: standard deviation of the error added to an echo",
    ),
    (
        "sonar_dropout_probability",
        "noise.sonar.dropout_probability",
        "1",
        "with noise: probability that a reading is missing (NaN)",
    ),
    (
        "sonar_no_echo_probability",
        "noise.sonar.no_echo_probability",
        "1",
        "with noise: probability that an echo is lost (reads the max range)",
    ),
];

/// Value references by model.
#[derive(Debug, Clone, PartialEq)]
pub enum Refs {
    /// Navigator or passthrough.
    Nav(NavRefs),
    /// Plant.
    Plant(PlantRefs),
}

/// A model's whole interface.
///
/// No input of these models feeds straight through to an output: an output changes only in
/// fmi2ExitInitializationMode, fmi2DoStep, fmi2Reset and fmi2SetFMUstate, never because an input
/// was set. The navigator computes its outputs in doStep from the inputs set before it, the plant
/// from the state doStep integrates, and the trivial model copies its pose inputs in doStep. The
/// model description says so ([`ModelSpec::output_dependencies`]), and
/// `fmu/tests/dependencies.rs` checks it on every model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelSpec {
    /// Which model.
    pub kind: ModelKind,
    /// modelIdentifier: also the name of the shared library in the FMU.
    pub model_identifier: &'static str,
    /// One-line description.
    pub description: &'static str,
    /// Every variable; `vars[i].vr == i`.
    pub vars: Vec<Var>,
    /// Value references by role.
    pub refs: Refs,
    /// DefaultExperiment: stop time, s.
    pub stop_time: f64,
    /// DefaultExperiment: communication step, s.
    pub step_size: f64,
    /// A hash of the interface, formatted as a GUID: it changes whenever a variable does.
    pub guid: String,
}

struct Builder {
    vars: Vec<Var>,
    /// Plant outputs are calculated at initialization, so they carry no start value.
    calculated_outputs: bool,
}

impl Builder {
    fn add(
        &mut self,
        name: impl Into<String>,
        causality: Causality,
        start: Start,
        unit: Option<&'static str>,
        description: impl Into<String>,
    ) -> u32 {
        let vr = self.vars.len() as u32;
        self.vars.push(Var {
            name: name.into(),
            vr,
            causality,
            discrete: false,
            start,
            unit,
            description: description.into(),
        });
        vr
    }

    fn real(
        &mut self,
        name: impl Into<String>,
        c: Causality,
        start: f64,
        unit: &'static str,
        d: impl Into<String>,
    ) -> u32 {
        let start = if c == Causality::Output && self.calculated_outputs {
            None
        } else {
            Some(start)
        };
        self.add(name, c, Start::Real(start), Some(unit), d)
    }
}

impl ModelSpec {
    /// The variable with value reference `vr`.
    pub fn var(&self, vr: u32) -> Option<&Var> {
        self.vars.get(vr as usize)
    }

    /// The variable called `name`.
    pub fn by_name(&self, name: &str) -> Option<&Var> {
        self.vars.iter().find(|v| v.name == name)
    }

    /// A navigator's inputs that the plant drives, in value-reference order: the pose, the goal
    /// and the ranges (not `speed_limit`, an operator's setting); none for the plant.
    pub fn driven_inputs(&self) -> Vec<&Var> {
        match &self.refs {
            Refs::Nav(r) => r
                .pose
                .iter()
                .chain(&r.goal)
                .chain(&r.sonar)
                .map(|&vr| &self.vars[vr as usize])
                .collect(),
            Refs::Plant(_) => Vec::new(),
        }
    }

    /// The variables (value references, ascending) that the outputs depend on at a
    /// communication point: none, for every model here (see [`ModelSpec`]). An importer that
    /// orders the FMUs of a system by their feedthrough, or looks for algebraic loops, finds
    /// none in the closed loop of navigator and plant.
    pub fn output_dependencies(&self) -> Vec<u32> {
        Vec::new()
    }

    /// The variables (value references, ascending) that the outputs calculated at
    /// initialization (the plant's) may depend on: the parameters, not the inputs. A superset:
    /// some parameters (such as `max_wheel_speed`) change none of them.
    pub fn initial_dependencies(&self) -> Vec<u32> {
        self.vars
            .iter()
            .filter(|v| v.causality == Causality::Parameter)
            .map(|v| v.vr)
            .collect()
    }

    /// The navigator's interface for the configuration `cfg` (the default one in the FMU).
    pub fn navigator(cfg: &Config) -> ModelSpec {
        nav_like(cfg, ModelKind::Navigator)
    }

    /// The trivial benchmark model: the navigator's variables, outputs copied from inputs.
    pub fn passthrough(cfg: &Config) -> ModelSpec {
        nav_like(cfg, ModelKind::Passthrough)
    }

    /// The plant's interface for the configuration `cfg` (robot geometry and sonar ring).
    pub fn plant(cfg: &Config) -> ModelSpec {
        use Causality::*;
        let mut b = Builder {
            vars: Vec::new(),
            calculated_outputs: true,
        };
        let wheels = [
            b.real(
                "wheel_speed_left",
                Input,
                0.0,
                "m/s",
                "left wheel rim speed command",
            ),
            b.real(
                "wheel_speed_right",
                Input,
                0.0,
                "m/s",
                "right wheel rim speed command",
            ),
        ];
        let pose = [
            b.real(
                "x",
                Output,
                0.0,
                "m",
                "x from dead reckoning of the wheel encoders",
            ),
            b.real(
                "y",
                Output,
                0.0,
                "m",
                "y from dead reckoning of the wheel encoders",
            ),
            b.real(
                "theta",
                Output,
                0.0,
                "rad",
                "heading from dead reckoning of the wheel encoders",
            ),
        ];
        let true_pose = [
            b.real("true_x", Output, 0.0, "m", "true x in the world"),
            b.real("true_y", Output, 0.0, "m", "true y in the world"),
            b.real(
                "true_theta",
                Output,
                0.0,
                "rad",
                "true heading in the world",
            ),
        ];
        let goal = [
            b.real("goal_x", Output, 0.0, "m", "x of the world's goal"),
            b.real("goal_y", Output, 0.0, "m", "y of the world's goal"),
        ];
        let sonar = (1..=cfg.sonar.mounts.len())
            .map(|i| {
                let d = format!("range measured by sonar {i}; the max range means no echo");
                b.real(format!("sonar[{i}]"), Output, 0.0, "m", d)
            })
            .collect();
        let collided = b.add(
            "collided",
            Output,
            Start::Boolean(None),
            None,
            "the robot has touched an obstacle",
        );
        let world = b.add(
            "world",
            Parameter,
            Start::String(Some("paper".into())),
            None,
            format!(
                "a built-in world ({}), a BARN arena file, or a MovingAI .map or map_server .yaml \
                 (these two hold no start or goal: set use_world_start and use_world_goal false)",
                models::plant::world::BUILTIN_WORLDS.join(", ")
            ),
        );
        let use_world_start = b.add(
            "use_world_start",
            Parameter,
            Start::Boolean(Some(true)),
            None,
            "start at the world's start pose (false: at start_x, start_y, start_theta)",
        );
        let paper = World::paper();
        let start = [
            b.real(
                "start_x",
                Parameter,
                paper.start.x,
                "m",
                "start x when use_world_start is false",
            ),
            b.real(
                "start_y",
                Parameter,
                paper.start.y,
                "m",
                "start y when use_world_start is false",
            ),
            b.real(
                "start_theta",
                Parameter,
                paper.start.theta,
                "rad",
                "start heading when use_world_start is false",
            ),
        ];
        let noise = b.add(
            "noise",
            Parameter,
            Start::Boolean(Some(false)),
            None,
            "encoder drift and slip, sonar noise, dropouts and missed echoes",
        );
        let seed = b.add(
            "seed",
            Parameter,
            Start::Integer(Some(0)),
            None,
            "seed of the noise and of the clutter world (not negative)",
        );
        let geometry = [
            b.real(
                "wheel_base",
                Parameter,
                cfg.robot.wheel_base,
                "m",
                "distance between the wheels",
            ),
            b.real(
                "max_wheel_speed",
                Parameter,
                cfg.robot.max_wheel_speed,
                "m/s",
                "largest wheel rim speed",
            ),
            b.real(
                "robot_radius",
                Parameter,
                cfg.robot.radius,
                "m",
                "radius of the robot's disc",
            ),
        ];
        // Added after the others, so that the earlier value references stay as they were.
        let use_world_goal = b.add(
            "use_world_goal",
            Parameter,
            Start::Boolean(Some(true)),
            None,
            "the goal outputs give the world's goal (false: target_x, target_y)",
        );
        let target = [
            b.real(
                "target_x",
                Parameter,
                paper.goal.0,
                "m",
                "goal x when use_world_goal is false",
            ),
            b.real(
                "target_y",
                Parameter,
                paper.goal.1,
                "m",
                "goal y when use_world_goal is false",
            ),
        ];
        let map_cell_size = b.real(
            "map_cell_size",
            Parameter,
            0.2,
            "m",
            "cell size of a MovingAI .map world (the other worlds carry their own)",
        );
        let levels = crate::runtime::typical_noise_levels();
        let noise_levels = std::array::from_fn(|i| {
            let (name, _, unit, description) = PLANT_NOISE[i];
            b.real(name, Parameter, levels[i], unit, description)
        });
        let clearance = b.real(
            "clearance",
            Output,
            0.0,
            "m",
            format!(
                "true distance from the robot's disc to the nearest obstacle ({} when none is \
                 nearer; below 0 when the disc overlaps one)",
                Num(CLEARANCE_REACH_M)
            ),
        );
        let refs = Refs::Plant(PlantRefs {
            wheels,
            pose,
            true_pose,
            goal,
            sonar,
            collided,
            world,
            use_world_start,
            start,
            noise,
            seed,
            geometry,
            use_world_goal,
            target,
            map_cell_size,
            noise_levels,
            clearance,
        });
        finish(
            ModelKind::Plant,
            "agvplant",
            "a differential-drive AGV with a sonar ring in a grid world",
            b.vars,
            refs,
            120.0,
        )
    }
}

fn nav_like(cfg: &Config, kind: ModelKind) -> ModelSpec {
    use Causality::*;
    let mut b = Builder {
        vars: Vec::new(),
        calculated_outputs: false,
    };
    let pose = [
        b.real("x", Input, 0.0, "m", "robot x in the world frame"),
        b.real("y", Input, 0.0, "m", "robot y in the world frame"),
        b.real(
            "theta",
            Input,
            0.0,
            "rad",
            "robot heading in the world frame",
        ),
    ];
    let goal = [
        b.real("goal_x", Input, 0.0, "m", "goal x; not finite = no goal"),
        b.real("goal_y", Input, 0.0, "m", "goal y; not finite = no goal"),
    ];
    let max_range = cfg.sonar.max_range;
    let sonar = (1..=cfg.sonar.mounts.len())
        .map(|i| {
            let d = format!(
                "range of sonar {i}; >= the max range = no echo; NaN, inf or < 0 = invalid (ignored, logged once)"
            );
            b.real(format!("sonar[{i}]"), Input, max_range, "m", d)
        })
        .collect();
    let wheels = [
        b.real(
            "wheel_speed_left",
            Output,
            0.0,
            "m/s",
            "left wheel rim speed command",
        ),
        b.real(
            "wheel_speed_right",
            Output,
            0.0,
            "m/s",
            "right wheel rim speed command",
        ),
    ];
    let phi = b.real(
        "phi",
        Output,
        0.0,
        "rad",
        "direction of minimum potential relative to the robot axis",
    );
    for vr in wheels.iter().chain([&phi]) {
        b.vars[*vr as usize].discrete = true;
    }
    let reached = b.add(
        "reached",
        Output,
        Start::Boolean(Some(false)),
        None,
        "goal reached within the goal tolerance",
    );
    let trapped = b.add(
        "trapped",
        Output,
        Start::Boolean(Some(false)),
        None,
        "no way to the goal was found; the wheels are stopped",
    );
    let invalid_readings = b.add(
        "invalid_readings",
        Output,
        Start::Integer(Some(0)),
        None,
        "sonar readings ignored in the last step (NaN, inf, negative, below sonar_min_range, or whose cone lies beyond what the map can hold)",
    );
    let mounts = cfg
        .sonar
        .mounts
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let i = k + 1;
            [
                b.real(
                    format!("sonar_angle[{i}]"),
                    Parameter,
                    m.angle,
                    "rad",
                    format!("mounting angle of sonar {i} in the robot frame"),
                ),
                b.real(
                    format!("sonar_x[{i}]"),
                    Parameter,
                    m.x,
                    "m",
                    format!("mounting x of sonar {i} in the robot frame"),
                ),
                b.real(
                    format!("sonar_y[{i}]"),
                    Parameter,
                    m.y,
                    "m",
                    format!("mounting y of sonar {i} in the robot frame"),
                ),
            ]
        })
        .collect();
    let beam = [
        b.real(
            "sonar_fov",
            Parameter,
            cfg.sonar.fov,
            "rad",
            "beam width of every sonar",
        ),
        b.real(
            "sonar_min_range",
            Parameter,
            cfg.sonar.min_range,
            "m",
            "shortest measurable range",
        ),
        b.real(
            "sonar_max_range",
            Parameter,
            cfg.sonar.max_range,
            "m",
            "longest measurable range (no echo)",
        ),
    ];
    let geometry = [
        b.real(
            "wheel_base",
            Parameter,
            cfg.robot.wheel_base,
            "m",
            "distance between the wheels",
        ),
        b.real(
            "max_wheel_speed",
            Parameter,
            cfg.robot.max_wheel_speed,
            "m/s",
            "largest wheel rim speed",
        ),
        b.real(
            "robot_radius",
            Parameter,
            cfg.robot.radius,
            "m",
            "radius of the robot's disc",
        ),
        b.real(
            "cell_size",
            Parameter,
            cfg.grid.cell_size,
            "m",
            "side of a grid cell",
        ),
        b.real(
            "goal_tolerance",
            Parameter,
            cfg.goal.tolerance,
            "m",
            "distance within which the goal is reached",
        ),
    ];
    let window = [
        b.add(
            "window_width",
            Parameter,
            Start::Integer(Some(cfg.window.width as i32)),
            None,
            "moving window: cells across the direction of travel",
        ),
        b.add(
            "window_height",
            Parameter,
            Start::Integer(Some(cfg.window.height as i32)),
            None,
            "moving window: cells along the direction of travel",
        ),
    ];
    // Last, so that the value references before it stay those of the FMUs without it.
    let control_period = b.real(
        "control_period",
        Parameter,
        0.0,
        "s",
        "0: each doStep is one control step of its length; > 0: the navigator steps every \
         control_period s from the start time (the robot's period: 0.02 s at 50 Hz) on the \
         inputs of the doStep that holds the instant, its outputs held in between",
    );
    // After control_period, for the same reason.
    let planner = b.add(
        "planner",
        Parameter,
        Start::String(Some(cfg.planner.name().into())),
        None,
        "fallback: the paper's window method with whole-map planning out of cul-de-sacs; \
         paper: the window method as published; vff: the Virtual Force Field baseline",
    );
    let trap_reason = b.add(
        "trap_reason",
        Output,
        Start::Integer(Some(0)),
        None,
        "why the navigator is trapped: 0 it is not, 1 the goal lies inside an obstacle, 2 no \
         path over the known map leads to it, 3 no progress toward it, 4 it is beyond the \
         map's limit",
    );
    // After trap_reason, for the same reason.
    let speed_limit = b.real(
        "speed_limit",
        Input,
        cfg.robot.max_wheel_speed,
        "m/s",
        "cap on the average wheel speed, as a ground station's DO_CHANGE_SPEED sets it on the \
         robot; the start value, the top speed, caps nothing, and neither does +inf; NaN or \
         <= 0 = invalid (no cap, logged once)",
    );
    // The controllers' command and the local goal, as `robot sim --log` has them for each
    // step: after speed_limit, for the same reason.
    let speed = b.real(
        "speed",
        Output,
        0.0,
        "m/s",
        "average wheel rim speed of the command (the speed controller's, after the sonar's and \
         speed_limit's caps): the wheels are speed - delta_omega and speed + delta_omega, limited \
         to max_wheel_speed (the speed giving way first)",
    );
    let delta_omega = b.real(
        "delta_omega",
        Output,
        0.0,
        "m/s",
        "turn of the command (the heading controller's output): half the difference of the \
         right and left wheel rim speeds, positive to the left",
    );
    let local_goal = [
        b.real(
            "local_goal_x",
            Output,
            0.0,
            "m",
            "x of the local goal VB is computed from (a cell centre on the window's border, or \
             on the whole-map plan), world frame; the robot's x when it has none (stopped: no \
             goal, reached, trapped, or the vff planner), 0 before the first step",
        ),
        b.real(
            "local_goal_y",
            Output,
            0.0,
            "m",
            "y of the local goal, as local_goal_x",
        ),
    ];
    for vr in [speed, delta_omega, local_goal[0], local_goal[1]] {
        b.vars[vr as usize].discrete = true;
    }
    let fallback = b.add(
        "fallback",
        Output,
        Start::Boolean(Some(false)),
        None,
        "the local goal comes from the plan over the whole known map (the fallback planner \
         getting out of a cul-de-sac), not from the window alone",
    );
    let refs = Refs::Nav(NavRefs {
        pose,
        goal,
        sonar,
        wheels,
        phi,
        reached,
        trapped,
        invalid_readings,
        mounts,
        beam,
        geometry,
        window,
        control_period,
        planner,
        trap_reason,
        speed_limit,
        speed,
        delta_omega,
        local_goal,
        fallback,
    });
    let (id, description) = match kind {
        ModelKind::Passthrough => (
            "agvpass",
            "benchmark model with the navigator's variables: outputs copy inputs",
        ),
        _ => (
            "agvnav",
            "the agvnav navigator: sonar ranges and pose in, wheel speeds out",
        ),
    };
    finish(kind, id, description, b.vars, refs, 120.0)
}

fn finish(
    kind: ModelKind,
    model_identifier: &'static str,
    description: &'static str,
    vars: Vec<Var>,
    refs: Refs,
    stop_time: f64,
) -> ModelSpec {
    let guid = interface_guid(model_identifier, &vars);
    ModelSpec {
        kind,
        model_identifier,
        description,
        vars,
        refs,
        stop_time,
        step_size: 0.02,
        guid,
    }
}

/// FNV-1a over the interface, widened to 128 bits by two seeds, in GUID form.
fn interface_guid(id: &str, vars: &[Var]) -> String {
    let mut text = format!("{id};");
    for v in vars {
        text.push_str(&format!(
            "{}|{}|{}|{:?}|{:?};",
            v.name,
            v.vr,
            v.causality.as_str(),
            v.start,
            v.unit
        ));
    }
    let fnv = |seed: u64| {
        text.bytes()
            .fold(seed, |h, b| (h ^ b as u64).wrapping_mul(0x100_0000_01b3))
    };
    let (a, b) = (fnv(0xcbf2_9ce4_8422_2325), fnv(0x6c62_272e_07bb_0142));
    format!(
        "{{{:08x}-{:04x}-{:04x}-{:04x}-{:012x}}}",
        a >> 32,
        (a >> 16) & 0xffff,
        a & 0xffff,
        b >> 48,
        b & 0xffff_ffff_ffff
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn value_references_are_indices_and_names_unique() {
        let cfg = Config::default();
        for spec in [
            ModelSpec::navigator(&cfg),
            ModelSpec::plant(&cfg),
            ModelSpec::passthrough(&cfg),
        ] {
            for (i, v) in spec.vars.iter().enumerate() {
                assert_eq!(v.vr as usize, i);
                assert_eq!(
                    spec.by_name(&v.name).map(|w| w.vr),
                    Some(v.vr),
                    "{}",
                    v.name
                );
            }
        }
    }

    #[test]
    fn guids_differ_between_models_and_follow_the_interface() {
        let cfg = Config::default();
        let nav = ModelSpec::navigator(&cfg);
        let pass = ModelSpec::passthrough(&cfg);
        let plant = ModelSpec::plant(&cfg);
        assert_ne!(nav.guid, pass.guid);
        assert_ne!(nav.guid, plant.guid);
        assert_eq!(nav.guid, ModelSpec::navigator(&cfg).guid);
        let mut other = cfg.clone();
        other.robot.wheel_base = 0.5;
        assert_ne!(nav.guid, ModelSpec::navigator(&other).guid);
    }

    #[test]
    fn contract_variables_are_declared() {
        let nav = ModelSpec::navigator(&Config::default());
        for name in [
            "x",
            "theta",
            "goal_y",
            "sonar[16]",
            "wheel_speed_left",
            "phi",
            "reached",
            "trapped",
            "sonar_angle[1]",
            "sonar_y[16]",
            "sonar_fov",
            "sonar_max_range",
            "wheel_base",
            "max_wheel_speed",
            "robot_radius",
            "cell_size",
        ] {
            assert!(nav.by_name(name).is_some(), "{name}");
        }
        assert!(nav.by_name("sonar[17]").is_none());
    }
}
