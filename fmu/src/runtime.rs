//! The models behind the FMUs, over plain values: the navigator, the plant and the benchmark
//! passthrough. Built from the parameters at the end of initialization, stepped at each doStep.

use crate::spec::{ModelSpec, NavRefs, PlantRefs, Refs, Start};
use models::config::{Config, PlannerKind, SonarMount};
use models::geom::Pose;
use models::navigator::{NavInputs, NavOutputs, NavSnapshot, NavState, Navigator, TrapReason};
use models::odometry::Odometry;
use models::plant::world::{World, BUILTIN_WORLDS};
use models::plant::{Plant, PlantConfig};
use models::text::Num;
use models::worldfile::LoadedWorld;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Every variable's current value, indexed by value reference (unused slots stay default).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Values {
    /// fmi2Real values.
    pub real: Vec<f64>,
    /// fmi2Integer values.
    pub int: Vec<i32>,
    /// fmi2Boolean values.
    pub boolean: Vec<bool>,
    /// fmi2String values.
    pub string: Vec<String>,
}

impl Values {
    /// The start values of `spec` (calculated outputs start at zero).
    pub fn start(spec: &ModelSpec) -> Values {
        let n = spec.vars.len();
        let mut v = Values {
            real: vec![0.0; n],
            int: vec![0; n],
            boolean: vec![false; n],
            string: vec![String::new(); n],
        };
        for var in &spec.vars {
            let i = var.vr as usize;
            match &var.start {
                Start::Real(s) => v.real[i] = s.unwrap_or(0.0),
                Start::Integer(s) => v.int[i] = s.unwrap_or(0),
                Start::Boolean(s) => v.boolean[i] = s.unwrap_or(false),
                Start::String(s) => v.string[i] = s.clone().unwrap_or_default(),
            }
        }
        v
    }

    /// Writes the configuration `cfg` into the parameters that mirror it.
    pub fn apply_config(&mut self, refs: &Refs, cfg: &Config) -> Result<(), String> {
        match refs {
            Refs::Nav(r) => {
                if cfg.sonar.mounts.len() != r.mounts.len() {
                    return Err(format!(
                        "the configuration has {} sonars but the FMU has {}",
                        cfg.sonar.mounts.len(),
                        r.mounts.len()
                    ));
                }
                for (m, vr) in cfg.sonar.mounts.iter().zip(&r.mounts) {
                    self.real[vr[0] as usize] = m.angle;
                    self.real[vr[1] as usize] = m.x;
                    self.real[vr[2] as usize] = m.y;
                }
                let beam = [cfg.sonar.fov, cfg.sonar.min_range, cfg.sonar.max_range];
                for (vr, v) in r.beam.iter().zip(beam) {
                    self.real[*vr as usize] = v;
                }
                let geo = [
                    cfg.robot.wheel_base,
                    cfg.robot.max_wheel_speed,
                    cfg.robot.radius,
                    cfg.grid.cell_size,
                    cfg.goal.tolerance,
                ];
                for (vr, v) in r.geometry.iter().zip(geo) {
                    self.real[*vr as usize] = v;
                }
                for (vr, v) in r.window.iter().zip([cfg.window.width, cfg.window.height]) {
                    self.int[*vr as usize] =
                        i32::try_from(v).map_err(|_| format!("window size {v} is too large"))?;
                }
                for vr in &r.sonar {
                    self.real[*vr as usize] = cfg.sonar.max_range;
                }
                self.string[r.planner as usize] = cfg.planner.name().to_string();
            }
            Refs::Plant(r) => {
                if cfg.sonar.mounts.len() != r.sonar.len() {
                    return Err(format!(
                        "the configuration has {} sonars but the FMU has {}",
                        cfg.sonar.mounts.len(),
                        r.sonar.len()
                    ));
                }
                let geo = [
                    cfg.robot.wheel_base,
                    cfg.robot.max_wheel_speed,
                    cfg.robot.radius,
                ];
                for (vr, v) in r.geometry.iter().zip(geo) {
                    self.real[*vr as usize] = v;
                }
            }
        }
        Ok(())
    }

    fn reals<const N: usize>(&self, vrs: &[u32; N]) -> [f64; N] {
        vrs.map(|vr| self.real[vr as usize])
    }
}

/// The navigator's configuration: `base` with the parameters written over it.
pub fn nav_config(base: &Config, r: &NavRefs, v: &Values) -> Result<Config, String> {
    let mut cfg = base.clone();
    cfg.sonar.mounts = r
        .mounts
        .iter()
        .map(|[a, x, y]| SonarMount {
            angle: v.real[*a as usize],
            x: v.real[*x as usize],
            y: v.real[*y as usize],
        })
        .collect();
    [cfg.sonar.fov, cfg.sonar.min_range, cfg.sonar.max_range] = v.reals(&r.beam);
    [
        cfg.robot.wheel_base,
        cfg.robot.max_wheel_speed,
        cfg.robot.radius,
        cfg.grid.cell_size,
        cfg.goal.tolerance,
    ] = v.reals(&r.geometry);
    let size = |vr: u32, name: &str| {
        usize::try_from(v.int[vr as usize])
            .map_err(|_| format!("{name} must not be negative (got {})", v.int[vr as usize]))
    };
    cfg.window.width = size(r.window[0], "window_width")?;
    cfg.window.height = size(r.window[1], "window_height")?;
    let planner = &v.string[r.planner as usize];
    cfg.planner = PlannerKind::from_name(planner)
        .ok_or_else(|| format!("planner must be fallback, paper or vff (got {planner:?})"))?;
    cfg.validate()
        .map_err(|e| with_parameter_names(&e.to_string()))?;
    Ok(cfg)
}

/// The configuration keys that the navigator FMU's parameters set, and those parameters.
const PARAMETER_KEYS: [(&str, &str); 10] = [
    ("sonar.fov", "sonar_fov"),
    ("sonar.min_range", "sonar_min_range"),
    ("sonar.max_range", "sonar_max_range"),
    ("robot.wheel_base", "wheel_base"),
    ("robot.max_wheel_speed", "max_wheel_speed"),
    ("robot.radius", "robot_radius"),
    ("grid.cell_size", "cell_size"),
    ("goal.tolerance", "goal_tolerance"),
    ("window.width", "window_width"),
    ("window.height", "window_height"),
];

/// A configuration error with the FMU parameters it is about: the configuration names its
/// keys (`sonar.mounts[2].x`, counted from 0), an importer sets variables (`sonar_x[3]`).
fn with_parameter_names(msg: &str) -> String {
    let mut names: Vec<String> = PARAMETER_KEYS
        .iter()
        .filter(|(key, _)| msg.contains(key))
        .map(|(_, name)| name.to_string())
        .collect();
    let mut rest = msg;
    while let Some(at) = rest.find("sonar.mounts[") {
        rest = &rest[at + "sonar.mounts[".len()..];
        let digits = rest.bytes().take_while(u8::is_ascii_digit).count();
        let (Ok(k), Some(after)) = (
            rest[..digits].parse::<usize>(),
            rest[digits..].strip_prefix(']'),
        ) else {
            continue;
        };
        let i = k + 1;
        let fields: &[&str] = match ["angle", "x", "y"].iter().find(|f| {
            after
                .strip_prefix('.')
                .and_then(|a| a.strip_prefix(**f))
                .is_some_and(|a| !a.starts_with(|c: char| c.is_alphanumeric() || c == '_'))
        }) {
            Some(f) => std::slice::from_ref(f),
            None => &["x", "y"],
        };
        names.extend(fields.iter().map(|f| format!("sonar_{f}[{i}]")));
    }
    if names.is_empty() {
        msg.to_string()
    } else {
        let noun = if names.len() > 1 {
            "parameters"
        } else {
            "parameter"
        };
        format!("{msg} (the {noun} {})", names.join(", "))
    }
}

/// The navigator, what it has already reported and when it steps.
#[derive(Debug, Clone)]
pub struct NavRuntime {
    nav: Navigator,
    flags: NavFlags,
    clock: Clock,
    ranges: Vec<f64>,
}

/// The largest `control_period` accepted, s.
pub const MAX_CONTROL_PERIOD: f64 = 3600.0;
/// The smallest positive `control_period` accepted, s.
pub const MIN_CONTROL_PERIOD: f64 = 1e-6;
/// The most control steps one doStep may take (about ten seconds of computing); a doStep that
/// holds more sample instants is refused before it takes any.
pub const MAX_CONTROL_STEPS: u64 = 1_000_000;

/// How far apart two times near `t` may lie and still be one instant, among steps (or sample
/// periods) of `scale` seconds: a millionth of `scale` beyond the rounding of times near `t` (a
/// few units in their last place), the error of an importer's sums of steps. Relative to the
/// step, not to `t`: at t = 1.7e9 s (Unix time) it is some 3 µs, far below any step.
pub fn time_tolerance(t: f64, scale: f64) -> f64 {
    1e-6 * scale.abs() + 8.0 * f64::EPSILON * t.abs()
}

/// When the navigator steps: once at every doStep, for the step's length (period 0), or at the
/// sample instants origin + k·period, k = 0, 1, …, each a control step of one period on the
/// inputs of the doStep whose interval [t, t + h) holds the instant.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// The sample period, s; 0 for a control step per doStep.
    period: f64,
    /// The first doStep's time, the first sample instant (none before that doStep).
    origin: Option<f64>,
    /// The sample instants taken so far.
    ticks: u64,
}

impl Clock {
    /// A clock of `period` seconds (0, or within [MIN_CONTROL_PERIOD, MAX_CONTROL_PERIOD]).
    pub fn new(period: f64) -> Result<Clock, String> {
        if period == 0.0 || (MIN_CONTROL_PERIOD..=MAX_CONTROL_PERIOD).contains(&period) {
            Ok(Clock {
                period,
                origin: None,
                ticks: 0,
            })
        } else {
            Err(format!(
                "control_period must be 0 (a control step per doStep) or within \
                 [{MIN_CONTROL_PERIOD}, {MAX_CONTROL_PERIOD}] s (got {})",
                Num(period)
            ))
        }
    }

    /// Whether a clock read back from a state is one [`Clock::new`] and its steps can make.
    fn check(&self) -> Result<(), String> {
        Clock::new(self.period)?;
        match self.origin {
            Some(t) if !t.is_finite() => Err(format!("control clock origin {}", Num(t))),
            None if self.ticks != 0 => Err("control clock ticks with no origin".into()),
            _ => Ok(()),
        }
    }

    /// The control steps of the doStep from `current` over `h` seconds: how many, and how
    /// long each is; an error, with nothing taken, past [`MAX_CONTROL_STEPS`].
    fn steps(&mut self, current: f64, h: f64) -> Result<(u64, f64), String> {
        if self.period == 0.0 {
            return Ok((1, h));
        }
        let origin = *self.origin.get_or_insert(current);
        // The instants counted in time elapsed since the origin, where they are k·period
        // whatever the start time; an instant within rounding of the step's end is the next
        // step's first.
        let end = current + h;
        let limit = (end - origin) - time_tolerance(end, self.period.min(h));
        let mut k = self.ticks;
        while k as f64 * self.period < limit {
            k += 1;
            if k - self.ticks > MAX_CONTROL_STEPS {
                return Err(format!(
                    "a step of {h} s holds more than {MAX_CONTROL_STEPS} sample instants of \
                     control_period {} s: take shorter steps or a longer control_period",
                    self.period
                ));
            }
        }
        let n = k - self.ticks;
        self.ticks = k;
        Ok((n, self.period))
    }
}

/// Log-once flags of the navigator wrapper.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct NavFlags {
    pose_warned: bool,
    goal_warned: bool,
    /// The navigator is trapped with the goal out of reach (states saved before this flag
    /// existed read it as false).
    #[serde(default)]
    reach_warned: bool,
    /// The speed_limit input is not a limit (likewise false in older states).
    #[serde(default)]
    limit_warned: bool,
}

/// The plant with the dead reckoning that makes its pose outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlantRuntime {
    plant: Plant,
    odo: Odometry,
    goal: (f64, f64),
    cmd_warned: bool,
}

/// A model, running.
#[derive(Debug, Clone)]
pub enum Runtime {
    /// agvnav.
    Nav(Box<NavRuntime>),
    /// agvplant.
    Plant(Box<PlantRuntime>),
    /// agvpass.
    Pass,
}

/// A model's complete state as plain data (for FMU states and their serialization).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum RuntimeState {
    /// The navigator's snapshot, the wrapper's flags and its clock.
    Nav(Box<NavSnapshot>, NavFlags, Clock),
    /// The plant, its odometry and goal.
    Plant(Box<PlantRuntime>),
    /// The passthrough model has no state.
    Pass,
}

impl RuntimeState {
    /// Whether the state is of the model `kind` and holds together (the navigator's and the
    /// plant's own parts are checked as they are restored and read).
    pub fn check(&self, kind: crate::spec::ModelKind) -> Result<(), String> {
        use crate::spec::ModelKind;
        match (self, kind) {
            (RuntimeState::Nav(_, _, clock), ModelKind::Navigator) => clock.check(),
            (RuntimeState::Plant(_), ModelKind::Plant)
            | (RuntimeState::Pass, ModelKind::Passthrough) => Ok(()),
            _ => Err("the model's state is of another model".into()),
        }
    }
}

/// The largest file an FMU reads (a world or its configuration), bytes: far above any map or
/// configuration, far below what would strain an importer's memory.
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// The text of the regular file at `path`, of at most [`MAX_FILE_BYTES`], without the byte
/// order mark an editor may have begun it with (see [`models::text::file_text`]); `what`
/// names it in the error. A device, a pipe or a directory is refused before anything is read
/// from it.
pub fn read_text_file(path: &Path, what: &str) -> Result<String, String> {
    models::text::file_text(read_file(path, what)?)
        .map_err(|e| format!("cannot read {what} {}: {e}", path.display()))
}

/// The bytes of the regular file at `path`, as [`read_text_file`] reads its text.
pub fn read_file(path: &Path, what: &str) -> Result<Vec<u8>, String> {
    let shown = path.display();
    let meta = std::fs::metadata(path).map_err(|e| format!("cannot read {what} {shown}: {e}"))?;
    if !meta.is_file() {
        return Err(format!("{what} {shown} is not a regular file"));
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{what} {shown} has {} bytes, more than the {MAX_FILE_BYTES} read",
            meta.len()
        ));
    }
    let mut bytes = Vec::new();
    use std::io::Read;
    std::fs::File::open(path)
        .and_then(|f| f.take(MAX_FILE_BYTES + 1).read_to_end(&mut bytes))
        .map_err(|e| format!("cannot read {what} {shown}: {e}"))?;
    if bytes.len() as u64 > MAX_FILE_BYTES {
        return Err(format!(
            "{what} {shown} grew past {MAX_FILE_BYTES} bytes as it was read"
        ));
    }
    Ok(bytes)
}

/// The files of a world, read from disk with the FMU's size limit.
struct Disk;

impl models::worldfile::Files for Disk {
    fn text(&mut self, path: &Path, what: &str) -> Result<String, String> {
        read_text_file(path, what)
    }
    fn bytes(&mut self, path: &Path, what: &str) -> Result<Vec<u8>, String> {
        read_file(path, what)
    }
    fn exists(&mut self, path: &Path) -> bool {
        path.exists()
    }
}

/// The world `spec` names: a built-in world, or a file (found as given, or in the FMU's
/// resources): a BARN arena (with the `arena_meta.json` beside it), a MovingAI `.map` (cells of
/// `cell_size` m) or a map_server `.yaml` with its PGM or PNG image, as `robot sim` reads them.
fn load_world(
    spec: &str,
    seed: u64,
    cell_size: f64,
    resources: Option<&Path>,
) -> Result<LoadedWorld, String> {
    if BUILTIN_WORLDS.contains(&spec) {
        let world = World::builtin(spec, seed).map_err(|e| e.to_string())?;
        return Ok(LoadedWorld {
            world,
            own_poses: true,
            warnings: Vec::new(),
        });
    }
    let direct = Path::new(spec);
    let path = if direct.exists() {
        direct.to_path_buf()
    } else if let Some(p) = resources.map(|r| r.join(spec)).filter(|p| p.exists()) {
        p
    } else {
        return Err(format!(
            "world {spec:?} is neither a built-in world ({}) nor an existing file",
            BUILTIN_WORLDS.join(", ")
        ));
    };
    let movingai = models::worldfile::Kind::of(&path) == Some(models::worldfile::Kind::MovingAi);
    if movingai && !(cell_size.is_finite() && cell_size > 0.0) {
        return Err(format!(
            "map_cell_size must be positive for the MovingAI map {} (got {})",
            path.display(),
            Num(cell_size)
        ));
    }
    models::worldfile::load_world(&path, cell_size, &mut Disk)
}

/// The noise levels of `n`, in the order of [`crate::spec::PLANT_NOISE`].
fn noise_levels(n: &mut models::plant::NoiseParams) -> [&mut f64; 8] {
    let (e, s) = (&mut n.encoder, &mut n.sonar);
    [
        &mut e.noise_per_sqrt_m,
        &mut e.left_scale_error,
        &mut e.right_scale_error,
        &mut e.slip_rate_per_m,
        &mut e.slip_max,
        &mut s.range_std,
        &mut s.dropout_probability,
        &mut s.no_echo_probability,
    ]
}

/// The noise parameters' start values: the typical sensor errors (`robot sim --noise`), in the
/// order of [`crate::spec::PLANT_NOISE`].
pub fn typical_noise_levels() -> [f64; 8] {
    noise_levels(&mut models::plant::NoiseParams::typical(0)).map(|v| *v)
}

/// The plant's sensor errors set to `levels` (in the order of [`crate::spec::PLANT_NOISE`]).
fn noisy(p: &mut PlantConfig, levels: [f64; 8]) {
    for (level, v) in noise_levels(&mut p.noise).into_iter().zip(levels) {
        *level = v;
    }
}

/// A plant configuration error with the FMU parameters it is about in place of the
/// configuration's keys.
fn with_noise_names(msg: String) -> String {
    crate::spec::PLANT_NOISE
        .iter()
        .fold(msg, |m, (name, key, _, _)| m.replace(key, name))
}

impl Runtime {
    /// Builds the model from its parameters; `base` is the configuration the FMU was
    /// instantiated with. Writes the initial outputs; what the logger should be told (a map's
    /// yaw that is not applied) goes to `warnings`.
    pub fn build(
        spec: &ModelSpec,
        base: &Config,
        v: &mut Values,
        resources: Option<&Path>,
        warnings: &mut Vec<String>,
    ) -> Result<Runtime, String> {
        match (&spec.refs, spec.kind) {
            (Refs::Nav(_), crate::spec::ModelKind::Passthrough) => Ok(Runtime::Pass),
            (Refs::Nav(r), _) => {
                let cfg = nav_config(base, r, v)?;
                let clock = Clock::new(v.real[r.control_period as usize])?;
                let nav = Navigator::new(cfg).map_err(|e| e.to_string())?;
                Ok(Runtime::Nav(Box::new(NavRuntime {
                    nav,
                    flags: NavFlags::default(),
                    clock,
                    ranges: Vec::with_capacity(r.sonar.len()),
                })))
            }
            (Refs::Plant(r), _) => {
                let seed = v.int[r.seed as usize];
                let seed = u64::try_from(seed)
                    .map_err(|_| format!("seed must not be negative (got {seed})"))?;
                let spec = &v.string[r.world as usize];
                let cell_size = v.real[r.map_cell_size as usize];
                let LoadedWorld {
                    world,
                    own_poses,
                    warnings: said,
                } = load_world(spec, seed, cell_size, resources)?;
                warnings.extend(said);
                let use_start = v.boolean[r.use_world_start as usize];
                let use_goal = v.boolean[r.use_world_goal as usize];
                if !own_poses && (use_start || use_goal) {
                    let (flag, set) = if use_start {
                        ("use_world_start", "start_x, start_y, start_theta")
                    } else {
                        ("use_world_goal", "target_x, target_y")
                    };
                    return Err(format!(
                        "world {spec:?} is a map, with no start or goal of its own: set {flag} \
                         false and give {set}"
                    ));
                }
                let goal = if use_goal {
                    world.goal
                } else {
                    let [x, y] = v.reals(&r.target);
                    if !(x.is_finite() && y.is_finite()) {
                        return Err(format!(
                            "target_x and target_y must be finite (got {}, {})",
                            Num(x),
                            Num(y)
                        ));
                    }
                    (x, y)
                };
                let mut pc = PlantConfig::default();
                [
                    pc.kinematics.wheel_base,
                    pc.kinematics.max_wheel_speed,
                    pc.kinematics.robot_radius,
                ] = v.reals(&r.geometry);
                pc.sonar = base.sonar.clone();
                pc.noise.seed = seed;
                if v.boolean[r.noise as usize] {
                    noisy(&mut pc, v.reals(&r.noise_levels));
                }
                let start = if use_start {
                    world.start
                } else {
                    let [x, y, theta] = v.reals(&r.start);
                    Pose::new(x, y, theta)
                };
                let plant = Plant::new(pc, &world.map, start)
                    .map_err(|e| with_noise_names(e.to_string()))?;
                // The believed heading starts as the true one, wrapped to (−π, π] as every
                // step leaves it.
                let believed = Pose::new(start.x, start.y, models::geom::wrap_angle(start.theta));
                let mut odo = Odometry::new(believed, plant.config().kinematics.wheel_base);
                let (l, rr) = plant.wheel_distances();
                odo.update(l, rr);
                let mut rt = PlantRuntime {
                    plant,
                    odo,
                    goal,
                    cmd_warned: false,
                };
                rt.publish(r, v);
                Ok(Runtime::Plant(Box::new(rt)))
            }
        }
    }

    /// One communication step from `current` over `h` seconds from the inputs in `v`;
    /// outputs go to `v`. Messages for the logger go to `warnings`.
    pub fn step(
        &mut self,
        spec: &ModelSpec,
        v: &mut Values,
        current: f64,
        h: f64,
        warnings: &mut Vec<String>,
    ) -> Result<(), String> {
        match (self, &spec.refs) {
            (Runtime::Nav(n), Refs::Nav(r)) => n.step(r, v, current, h, warnings),
            (Runtime::Pass, Refs::Nav(r)) => {
                let [x, y, theta] = v.reals(&r.pose);
                v.real[r.wheels[0] as usize] = x;
                v.real[r.wheels[1] as usize] = y;
                v.real[r.phi as usize] = theta;
                v.boolean[r.reached as usize] = false;
                v.boolean[r.trapped as usize] = false;
                v.int[r.invalid_readings as usize] = 0;
                Ok(())
            }
            (Runtime::Plant(p), Refs::Plant(r)) => p.step(r, v, h, warnings),
            _ => Err("the model does not fit its interface".into()),
        }
    }

    /// The navigator's control period (0: a control step per doStep); none for the other
    /// models.
    pub fn control_period(&self) -> Option<f64> {
        match self {
            Runtime::Nav(n) => Some(n.clock.period),
            _ => None,
        }
    }

    /// The state as plain data.
    pub fn save(&self) -> RuntimeState {
        match self {
            Runtime::Nav(n) => RuntimeState::Nav(Box::new(n.nav.snapshot()), n.flags, n.clock),
            Runtime::Plant(p) => RuntimeState::Plant(p.clone()),
            Runtime::Pass => RuntimeState::Pass,
        }
    }

    /// The model continuing from `state`.
    pub fn restore(state: &RuntimeState) -> Result<Runtime, String> {
        Ok(match state {
            RuntimeState::Nav(snap, flags, clock) => {
                let nav = Navigator::restore((**snap).clone()).map_err(|e| e.to_string())?;
                let n = nav.config().sonar.mounts.len();
                Runtime::Nav(Box::new(NavRuntime {
                    nav,
                    flags: *flags,
                    clock: *clock,
                    ranges: Vec::with_capacity(n),
                }))
            }
            RuntimeState::Plant(p) => {
                p.check()?;
                Runtime::Plant(p.clone())
            }
            RuntimeState::Pass => Runtime::Pass,
        })
    }
}

/// The navigator FMU's `local_goal_x` and `local_goal_y` outputs after a step of `out` at
/// `pose`: the local goal, or the robot's position when there is none, or 0 where that is not
/// finite either (the outputs stay finite whatever the inputs).
pub fn local_goal_output(out: &NavOutputs, pose: &Pose) -> (f64, f64) {
    let (x, y) = out.local_goal.unwrap_or((pose.x, pose.y));
    let finite = |v: f64| if v.is_finite() { v } else { 0.0 };
    (finite(x), finite(y))
}

/// The navigator FMU's `trap_reason` output for `reason` (its description says which is which).
pub fn trap_code(reason: TrapReason) -> i32 {
    match reason {
        TrapReason::GoalBlocked => 1,
        TrapReason::GoalEnclosed => 2,
        TrapReason::NoProgress => 3,
        TrapReason::OutOfReach => 4,
    }
}

/// The reason a `trap_reason` output stands for.
pub fn trap_of_code(code: i32) -> Option<TrapReason> {
    [
        TrapReason::GoalBlocked,
        TrapReason::GoalEnclosed,
        TrapReason::NoProgress,
        TrapReason::OutOfReach,
    ]
    .into_iter()
    .find(|&r| trap_code(r) == code)
}

/// The goal inputs as the navigator takes them: none unless both are finite.
fn finite_goal((gx, gy): (f64, f64)) -> Option<(f64, f64)> {
    (gx.is_finite() && gy.is_finite()).then_some((gx, gy))
}

impl NavRuntime {
    fn step(
        &mut self,
        r: &NavRefs,
        v: &mut Values,
        current: f64,
        h: f64,
        warnings: &mut Vec<String>,
    ) -> Result<(), String> {
        let (n, dt) = self.clock.steps(current, h)?;
        if n == 0 {
            // No sample instant in this step: the outputs hold.
            return Ok(());
        }
        let [x, y, theta] = v.reals(&r.pose);
        let [gx, gy] = v.reals(&r.goal);
        let no_goal = finite_goal((gx, gy)).is_none();
        if no_goal && !self.flags.goal_warned {
            warnings.push(format!(
                "goal ({}, {}) is not finite: no goal, the wheels are stopped",
                Num(gx),
                Num(gy)
            ));
        }
        self.flags.goal_warned = no_goal;
        let limit = v.real[r.speed_limit as usize];
        let bad_limit = self
            .nav
            .set_speed_limit((limit != f64::INFINITY).then_some(limit))
            .is_err();
        if bad_limit {
            self.nav.set_speed_limit(None).ok();
            if !self.flags.limit_warned {
                warnings.push(format!(
                    "speed_limit {} m/s is not a limit (finite and positive, or +inf): no cap",
                    Num(limit)
                ));
            }
        }
        self.flags.limit_warned = bad_limit;
        self.ranges.clear();
        self.ranges
            .extend(r.sonar.iter().map(|vr| v.real[*vr as usize]));
        // The outputs are the last control step's; n ≥ 1 here.
        let (pose, goal) = (Pose::new(x, y, theta), (gx, gy));
        let mut out = self.tick(pose, goal, dt, warnings);
        for _ in 1..n {
            out = self.tick(pose, goal, dt, warnings);
        }
        for (vr, value, name) in [
            (r.wheels[0], out.left, "wheel_speed_left"),
            (r.wheels[1], out.right, "wheel_speed_right"),
            (r.phi, out.phi, "phi"),
            (r.speed, out.speed, "speed"),
            (r.delta_omega, out.delta_omega, "delta_omega"),
        ] {
            v.real[vr as usize] = if value.is_finite() {
                value
            } else {
                warnings.push(format!("{name} came out as {}: set to 0", Num(value)));
                0.0
            };
        }
        v.boolean[r.reached as usize] = out.state == NavState::Reached;
        v.boolean[r.trapped as usize] = matches!(out.state, NavState::Trapped(_));
        v.int[r.trap_reason as usize] = match out.state {
            NavState::Trapped(reason) => trap_code(reason),
            _ => 0,
        };
        v.int[r.invalid_readings as usize] =
            i32::try_from(out.invalid_readings).unwrap_or(i32::MAX);
        let (lx, ly) = local_goal_output(&out, &pose);
        v.real[r.local_goal[0] as usize] = lx;
        v.real[r.local_goal[1] as usize] = ly;
        v.boolean[r.fallback as usize] = out.fallback;
        Ok(())
    }

    /// One control step of `dt` on `pose`, the goal input (gx, gy) and the ranges in
    /// `self.ranges`; what it newly found wrong goes to `warnings`.
    fn tick(
        &mut self,
        pose: Pose,
        (gx, gy): (f64, f64),
        dt: f64,
        warnings: &mut Vec<String>,
    ) -> NavOutputs {
        let out = self.nav.step(
            &NavInputs {
                pose,
                goal: finite_goal((gx, gy)),
                ranges: &self.ranges,
            },
            dt,
        );
        let cfg = self.nav.config();
        // What the map refused each new reading for: the contract's invalid values, a range
        // below the sonar's minimum, or else a cone beyond the cells the map can span. One
        // message per reason and step, naming every sonar (a master that starts its
        // connections at 0 gives all sixteen at once).
        let mut refused: [Vec<(usize, f64)>; 3] = Default::default();
        for (i, &range) in self.ranges.iter().enumerate().take(64) {
            if out.newly_invalid & (1u64 << i) != 0 {
                let why = if !(range.is_finite() && range >= 0.0) {
                    0
                } else if range < cfg.sonar.min_range {
                    1
                } else {
                    2
                };
                refused[why].push((i + 1, range));
            }
        }
        for (why, list) in refused.iter().enumerate() {
            if list.is_empty() {
                continue;
            }
            let one = list.len() == 1;
            let (readings, cones) = if one {
                ("a reading", "cone lies")
            } else {
                ("readings", "cones lie")
            };
            let reason = match why {
                0 if one => "an invalid reading".to_string(),
                0 => "invalid readings".to_string(),
                1 => format!(
                    "{readings} below sonar_min_range {} m",
                    Num(cfg.sonar.min_range)
                ),
                _ => format!(
                    "{readings} whose {cones} beyond what the map can hold with the cells \
                     mapped so far ({} cells a side, grid.max_side_cells)",
                    cfg.grid.max_side_cells
                ),
            };
            let names: Vec<String> = list.iter().map(|(k, _)| format!("sonar[{k}]")).collect();
            let ranges: Vec<String> = list.iter().map(|(_, r)| Num(*r).to_string()).collect();
            warnings.push(format!(
                "{} gave {reason} ({}): ignored",
                names.join(", "),
                ranges.join(", ")
            ));
        }
        let (x, y, theta) = (pose.x, pose.y, pose.theta);
        if out.invalid_pose && !self.flags.pose_warned {
            warnings.push(format!(
                "pose ({}, {}, {}) is not finite: the wheels are stopped",
                Num(x),
                Num(y),
                Num(theta)
            ));
        }
        self.flags.pose_warned = out.invalid_pose;
        let out_of_reach = out.state == NavState::Trapped(TrapReason::OutOfReach);
        if out_of_reach && !self.flags.reach_warned {
            warnings.push(format!(
                "goal ({}, {}) is out of reach from ({}, {}): with the map they would span more than {} cells (grid.max_side_cells); trapped, the wheels are stopped",
                Num(gx),
                Num(gy),
                Num(x),
                Num(y),
                self.nav.config().grid.max_side_cells
            ));
        }
        self.flags.reach_warned = out_of_reach;
        out
    }
}

impl PlantRuntime {
    /// Whether a plant from a state can go on: its configuration valid, its true and
    /// dead-reckoned poses, its time and its goal finite, as no run makes them otherwise (an
    /// edited state with a NaN pose gave NaN outputs).
    fn check(&self) -> Result<(), String> {
        self.plant
            .config()
            .validate()
            .map_err(|e| format!("the plant's state is corrupt: {e}"))?;
        let wheel_base = self.odo.wheel_base();
        let bad = if !self.plant.true_pose().is_finite() || !self.plant.elapsed_s().is_finite() {
            Some("its true pose or time")
        } else if !self.odo.pose().is_finite() {
            Some("its dead-reckoned pose")
        } else if wheel_base.to_bits() != self.plant.config().kinematics.wheel_base.to_bits() {
            Some("its dead reckoning's wheel base")
        } else if !(self.goal.0.is_finite() && self.goal.1.is_finite()) {
            Some("its goal")
        } else {
            None
        };
        match bad {
            Some(what) => Err(format!(
                "the plant's state is corrupt: {what} is not one a run makes"
            )),
            None => Ok(()),
        }
    }

    /// For tests: the plant's state edited as a crafted serialized state could have it.
    #[cfg(test)]
    pub(crate) fn edit(&mut self, odometry_pose: Option<Pose>, goal: Option<(f64, f64)>) {
        if let Some(p) = odometry_pose {
            self.odo = Odometry::new(p, self.odo.wheel_base());
        }
        if let Some(g) = goal {
            self.goal = g;
        }
    }

    fn publish(&mut self, r: &PlantRefs, v: &mut Values) {
        let b = self.odo.pose();
        let t = self.plant.true_pose();
        for (vr, value) in r.pose.iter().zip([b.x, b.y, b.theta]) {
            v.real[*vr as usize] = value;
        }
        for (vr, value) in r.true_pose.iter().zip([t.x, t.y, t.theta]) {
            v.real[*vr as usize] = value;
        }
        v.real[r.goal[0] as usize] = self.goal.0;
        v.real[r.goal[1] as usize] = self.goal.1;
        for (vr, value) in r.sonar.iter().zip(self.plant.sonar_ranges()) {
            v.real[*vr as usize] = *value;
        }
        v.boolean[r.collided as usize] = self.plant.collided();
        let radius = self.plant.config().kinematics.robot_radius;
        let reach = crate::spec::CLEARANCE_REACH_M;
        v.real[r.clearance as usize] =
            models::sim::clearance(self.plant.map(), t.x, t.y, reach + radius) - radius;
    }

    fn step(
        &mut self,
        r: &PlantRefs,
        v: &mut Values,
        h: f64,
        warnings: &mut Vec<String>,
    ) -> Result<(), String> {
        let [mut left, mut right] = v.reals(&r.wheels);
        let finite = left.is_finite() && right.is_finite();
        if !finite {
            if !self.cmd_warned {
                warnings.push(format!(
                    "wheel speeds ({left}, {right}) are not finite: the wheels are stopped"
                ));
            }
            left = 0.0;
            right = 0.0;
        }
        self.cmd_warned = !finite;
        self.plant.step(left, right, h).map_err(|e| e.to_string())?;
        let (l, rr) = self.plant.wheel_distances();
        self.odo.update(l, rr);
        self.publish(r, v);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_clock_takes_each_instant_once_in_the_step_that_holds_it() {
        // The control steps of successive doSteps, a pattern that repeats; the times summed as
        // an importer sums them, from a start that is not 0.
        for (period, h, pattern) in [
            (0.02, 0.02, &[1][..]),
            (0.02, 0.005, &[1, 0, 0, 0]),
            (0.02, 0.01, &[1, 0]),
            (0.02, 0.06, &[3]),
            (0.03, 0.02, &[1, 1, 0]),
            (1e-3, 0.02, &[20]),
        ] {
            let mut clock = Clock::new(period).unwrap();
            let mut t = 0.25;
            for i in 0..600 {
                let n = pattern[i % pattern.len()];
                assert_eq!(clock.steps(t, h), Ok((n, period)), "{period} {h} step {i}");
                t += h;
            }
        }
    }

    #[test]
    fn the_clock_takes_its_instants_on_time_whatever_the_start_time() {
        // An importer's grid from a start time up to Unix time: t0 + n·h, each step the
        // difference of two of its points, rounded as they are (at 1.7e9 s, to 0.24 µs).
        for t0 in [0.0, 0.25, 3e7, 1.7e9] {
            for (period, h, pattern) in [
                (0.02, 0.02, &[1][..]),
                (0.02, 0.005, &[1, 0, 0, 0]),
                (0.02, 0.06, &[3]),
                (0.03, 0.02, &[1, 1, 0]),
            ] {
                let mut clock = Clock::new(period).unwrap();
                for n in 0..600 {
                    let t = t0 + n as f64 * h;
                    let step = (t0 + (n + 1) as f64 * h) - t;
                    let want = pattern[n % pattern.len()];
                    let got = clock.steps(t, step);
                    assert_eq!(got, Ok((want, period)), "t0 {t0} {period} {h} step {n}");
                }
            }
        }
    }

    #[test]
    fn the_tolerance_of_a_time_is_a_fraction_of_the_step() {
        assert_eq!(time_tolerance(0.0, 0.02), 2e-8);
        // At Unix time, a few microseconds: the rounding of the times, far below a step.
        let at_epoch = time_tolerance(1.7e9, 0.02);
        assert!(at_epoch > 1e-6 && at_epoch < 1e-5, "{at_epoch}");
    }

    #[test]
    fn only_regular_files_of_a_bounded_size_are_read() {
        let dir = std::env::temp_dir().join(format!("agvnav-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let small = dir.join("small.txt");
        std::fs::write(&small, "a world").unwrap();
        assert_eq!(read_text_file(&small, "world file"), Ok("a world".into()));
        std::fs::write(&small, "\u{feff}a world").unwrap();
        assert_eq!(read_text_file(&small, "world file"), Ok("a world".into()));
        std::fs::write(&small, [0xff, 0xfe, b'a', 0]).unwrap();
        let e = read_text_file(&small, "world file").unwrap_err();
        assert!(e.contains("small.txt: UTF-16 text"), "{e}");
        let e = read_text_file(&dir, "world file").unwrap_err();
        assert!(e.contains("is not a regular file"), "{e}");
        let e = read_text_file(&dir.join("none.txt"), "world file").unwrap_err();
        assert!(e.starts_with("cannot read world file"), "{e}");
        // A sparse file just past the limit: refused before it is read.
        let big = dir.join("big.txt");
        std::fs::File::create(&big)
            .unwrap()
            .set_len(MAX_FILE_BYTES + 1)
            .unwrap();
        let e = read_text_file(&big, "world file").unwrap_err();
        assert!(e.contains("more than the"), "{e}");
        #[cfg(unix)]
        {
            let e = read_text_file(Path::new("/dev/zero"), "world file").unwrap_err();
            assert!(e.contains("is not a regular file"), "{e}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_clock_read_back_must_be_one_that_new_and_its_steps_make() {
        let mut clock = Clock::new(0.02).unwrap();
        assert_eq!(clock.check(), Ok(()));
        clock.steps(0.5, 0.1).unwrap();
        assert_eq!(clock.check(), Ok(()));
        let clock = |period, origin, ticks| Clock {
            period,
            origin,
            ticks,
        };
        for bad in [
            clock(-0.02, None, 0),
            clock(1e-300, None, 0),
            clock(f64::NAN, None, 0),
            clock(0.02, Some(f64::INFINITY), 1),
            clock(0.02, None, 3),
        ] {
            assert!(bad.check().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn configuration_errors_name_the_fmu_parameters() {
        let spec = crate::spec::ModelSpec::navigator(&Config::default());
        let Refs::Nav(r) = &spec.refs else {
            panic!("a navigator")
        };
        let bad = |vr: u32, value: f64| {
            let mut v = Values::start(&spec);
            v.real[vr as usize] = value;
            nav_config(&Config::default(), r, &v).unwrap_err()
        };
        let e = bad(r.mounts[2][1], f64::INFINITY);
        assert!(e.contains("sonar.mounts[2].x is not finite"), "{e}");
        assert!(e.ends_with("(the parameter sonar_x[3])"), "{e}");
        let e = bad(r.mounts[10][0], f64::NAN);
        assert!(e.ends_with("(the parameter sonar_angle[11])"), "{e}");
        let e = bad(r.mounts[0][2], 50.0);
        assert!(
            e.ends_with("(the parameters sonar_x[1], sonar_y[1])"),
            "{e}"
        );
        let e = bad(r.beam[2], 0.0);
        assert!(e.ends_with("(the parameter sonar_max_range)"), "{e}");
        let e = bad(r.geometry[2], 1e9);
        assert!(e.ends_with("(the parameter robot_radius)"), "{e}");
    }

    #[test]
    fn a_step_past_the_limit_takes_no_instant() {
        let mut clock = Clock::new(1e-6).unwrap();
        assert_eq!(clock.steps(0.0, 1e-3), Ok((1000, 1e-6)));
        let e = clock.steps(1e-3, 5.0).unwrap_err();
        assert!(e.contains("more than 1000000 sample instants"), "{e}");
        assert_eq!(clock.ticks, 1000);
        assert_eq!(clock.steps(1e-3, 1e-3), Ok((1000, 1e-6)));
        assert_eq!(Clock::new(0.0).unwrap().steps(3.0, 0.7), Ok((1, 0.7)));
    }
}
