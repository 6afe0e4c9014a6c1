//! A safe FMU instance: the FMI 2.0 Co-Simulation state machine over one model, with its
//! values, its logger and its saved states. The FFI shell only converts arguments and calls in.

use crate::runtime::{Runtime, RuntimeState, Values};
use crate::spec::{Causality, ModelKind, ModelSpec, Refs, VarType, LOG_CATEGORIES};
use models::config::Config;
use models::text::Num;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// fmi2Status.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
#[repr(i32)]
pub enum Status {
    /// fmi2OK.
    Ok = 0,
    /// fmi2Warning.
    Warning = 1,
    /// fmi2Discard.
    Discard = 2,
    /// fmi2Error.
    Error = 3,
    /// fmi2Fatal.
    Fatal = 4,
}

/// The states of the FMI 2.0 Co-Simulation state machine that an instance can be in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Fsm {
    /// After fmi2Instantiate or fmi2Reset.
    Instantiated,
    /// Between fmi2EnterInitializationMode and fmi2ExitInitializationMode.
    InitializationMode,
    /// Ready for the next fmi2DoStep.
    StepComplete,
    /// A step failed; outputs may be read.
    StepFailed,
    /// After fmi2Terminate.
    Terminated,
    /// After a call returned fmi2Error: only reading, state restore, reset and free remain.
    Error,
    /// After fmi2Fatal: only free remains.
    Fatal,
}

impl Fsm {
    fn bit(self) -> u32 {
        1 << self as u32
    }
}

const INST: u32 = 1 << Fsm::Instantiated as u32;
const INIT: u32 = 1 << Fsm::InitializationMode as u32;
const DONE: u32 = 1 << Fsm::StepComplete as u32;
const FAIL: u32 = 1 << Fsm::StepFailed as u32;
const TERM: u32 = 1 << Fsm::Terminated as u32;
const ERR: u32 = 1 << Fsm::Error as u32;

/// The FMI functions, grouped by the states they are allowed in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Call {
    /// fmi2SetDebugLogging.
    SetDebugLogging,
    /// fmi2SetupExperiment.
    SetupExperiment,
    /// fmi2EnterInitializationMode.
    EnterInitializationMode,
    /// fmi2ExitInitializationMode.
    ExitInitializationMode,
    /// fmi2Terminate.
    Terminate,
    /// fmi2Reset (and fmi2FreeInstance).
    Reset,
    /// fmi2Get{Real,Integer,Boolean,String}.
    Get,
    /// fmi2SetReal.
    SetReal,
    /// fmi2Set{Integer,Boolean,String}.
    SetOther,
    /// fmi2{Get,Set,Free}FMUstate and the serialization functions.
    FmuState,
    /// fmi2GetDirectionalDerivative.
    DirectionalDerivative,
    /// fmi2SetRealInputDerivatives.
    SetRealInputDerivatives,
    /// fmi2GetRealOutputDerivatives.
    GetRealOutputDerivatives,
    /// fmi2DoStep.
    DoStep,
    /// fmi2CancelStep.
    CancelStep,
    /// fmi2Get*Status.
    GetStatus,
}

impl Call {
    /// The states the call is allowed in (the Reference FMUs' masks, without the model-exchange
    /// states and the asynchronous StepInProgress, which these FMUs never enter).
    pub fn mask(self) -> u32 {
        match self {
            Call::SetDebugLogging => INST | INIT | DONE | FAIL | TERM | ERR,
            Call::SetupExperiment | Call::EnterInitializationMode => INST,
            Call::ExitInitializationMode => INIT,
            Call::Terminate => DONE | FAIL,
            Call::Reset | Call::FmuState => INST | INIT | DONE | FAIL | TERM | ERR,
            Call::Get | Call::DirectionalDerivative => INIT | DONE | FAIL | TERM | ERR,
            Call::SetReal | Call::SetOther => INST | INIT | DONE,
            Call::SetRealInputDerivatives => INST | INIT | DONE,
            Call::GetRealOutputDerivatives => DONE | FAIL | TERM | ERR,
            Call::DoStep => DONE,
            Call::CancelStep => 0,
            Call::GetStatus => DONE | FAIL | TERM,
        }
    }
}

/// Where log messages go: the importer's logger callback, or a test's recorder.
pub trait Log {
    /// Reports `message` for the instance `instance` in `category` with `status`.
    fn log(&self, instance: &str, status: Status, category: &str, message: &str);
}

/// The logger that drops every message: an importer that passes no logger, or a harness that
/// does not read them.
impl Log for () {
    fn log(&self, _instance: &str, _status: Status, _category: &str, _message: &str) {}
}

/// A failed call: its status and what to log.
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    /// fmi2Discard (the state is kept), fmi2Error or fmi2Fatal (both sticky).
    pub status: Status,
    /// Lowercase, no trailing period.
    pub message: String,
}

/// A failure with status Error.
pub fn fail<T>(message: impl Into<String>) -> Result<T, Failure> {
    Err(Failure {
        status: Status::Error,
        message: message.into(),
    })
}

/// The serialized state's first bytes.
pub const STATE_MAGIC: &[u8; 8] = b"AGVFMUST";
/// The serialized state's format version; a state of another version is refused. Version 2
/// added the navigator's control clock (`control_period`).
pub const STATE_VERSION: u32 = 2;

/// A saved FMU state: everything that makes the instance continue identically.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FmuState {
    guid: String,
    fsm: Fsm,
    time: f64,
    stop_time: Option<f64>,
    values: Values,
    runtime: Option<RuntimeState>,
}

impl FmuState {
    /// The versioned, pointer-free byte form: a magic, the format version, then CBOR (a
    /// self-describing format, as the configuration skips absent optional keys).
    pub fn to_bytes(&self) -> Result<Vec<u8>, String> {
        let mut out = STATE_MAGIC.to_vec();
        out.extend_from_slice(&STATE_VERSION.to_le_bytes());
        ciborium::into_writer(self, &mut out)
            .map_err(|e| format!("cannot serialize the state: {e}"))?;
        Ok(out)
    }

    /// Reads [`FmuState::to_bytes`]' output.
    pub fn from_bytes(bytes: &[u8]) -> Result<FmuState, String> {
        let body = bytes
            .strip_prefix(STATE_MAGIC.as_slice())
            .ok_or("not a serialized agvnav FMU state")?;
        let (version, body) = body
            .split_first_chunk::<4>()
            .ok_or("serialized state is truncated")?;
        let version = u32::from_le_bytes(*version);
        if version != STATE_VERSION {
            return Err(format!(
                "serialized state version {version} is not supported (expected {STATE_VERSION})"
            ));
        }
        let mut rest = body;
        let state: FmuState = ciborium::from_reader(&mut rest)
            .map_err(|e| format!("serialized state is corrupt: {e}"))?;
        if !rest.is_empty() {
            return Err(format!(
                "serialized state is corrupt: {} bytes follow its end",
                rest.len()
            ));
        }
        Ok(state)
    }

    /// Whether the state is one of `spec`'s model that fmi2GetFMUstate can have made: an error
    /// that says what is off, for a state read back from bytes.
    fn check(&self, spec: &ModelSpec) -> Result<(), String> {
        if self.guid != spec.guid {
            return Err("the state belongs to another model".into());
        }
        let n = spec.vars.len();
        let v = &self.values;
        if [v.real.len(), v.int.len(), v.boolean.len(), v.string.len()] != [n; 4] {
            return Err("the state does not fit this model's variables".into());
        }
        if !self.time.is_finite() || self.stop_time.is_some_and(f64::is_nan) {
            return Err(format!(
                "the state's time {} or stop time {:?} is not a time",
                self.time, self.stop_time
            ));
        }
        let built = match self.fsm {
            Fsm::Instantiated | Fsm::InitializationMode => Some(false),
            Fsm::StepComplete | Fsm::StepFailed | Fsm::Terminated => Some(true),
            Fsm::Error => None,
            Fsm::Fatal => return Err("the state is of an instance in state Fatal".into()),
        };
        if built.is_some_and(|b| b != self.runtime.is_some()) {
            return Err(format!(
                "the state is in state {:?} {} its model",
                self.fsm,
                if self.runtime.is_some() {
                    "with"
                } else {
                    "without"
                }
            ));
        }
        match &self.runtime {
            Some(rs) => rs.check(spec.kind),
            None => Ok(()),
        }
    }
}

/// An FMU instance.
pub struct Instance {
    name: String,
    spec: ModelSpec,
    log: Box<dyn Log>,
    /// Which of [`LOG_CATEGORIES`] go to the logger: events as fmi2Instantiate's loggingOn
    /// says, warnings and errors from the start; fmi2SetDebugLogging switches each.
    categories: [bool; LOG_CATEGORIES.len()],
    fsm: Fsm,
    time: f64,
    stop_time: Option<f64>,
    base: Config,
    start_values: Values,
    values: Values,
    runtime: Option<Runtime>,
    resources: Option<PathBuf>,
    warnings: Vec<String>,
    /// The hint about `control_period` went out (once an instance, and again after a reset).
    step_hinted: bool,
    /// In Initialization Mode, the values with the outputs the model would start with from
    /// the parameters and inputs set so far; computed at the first fmi2Get* after a set.
    init_outputs: Option<Values>,
}

/// The specs of the models this library serves, for the default configuration.
pub fn specs() -> [ModelSpec; 3] {
    specs_for(&Config::default())
}

/// The specs of the models for the configuration `cfg` (its sonars, its start values): those
/// of FMUs packaged for another robot (`cargo run --release -p fmu -- --config FILE`), which ship
/// `cfg` in their resources.
pub fn specs_for(cfg: &Config) -> [ModelSpec; 3] {
    [
        ModelSpec::navigator(cfg),
        ModelSpec::plant(cfg),
        ModelSpec::passthrough(cfg),
    ]
}

/// The name of the configuration file in an FMU's resources.
pub const CONFIG_FILE: &str = "config.toml";

impl Instance {
    /// A new instance of the model whose GUID is `guid`. Reads `config.toml` from `resources`
    /// when it is there. On failure the message has already been logged.
    pub fn new(
        name: &str,
        guid: &str,
        resources: Option<PathBuf>,
        log: Box<dyn Log>,
        logging_on: bool,
    ) -> Result<Instance, String> {
        let report = |msg: String| {
            log.log(
                name,
                Status::Error,
                "logStatusError",
                &format!("fmi2Instantiate: {msg}"),
            );
            msg
        };
        // The configuration the FMU ships in its resources; the built-in one when the importer
        // gives no resource location, or (with a warning) one without the file.
        let base = match resources.as_ref().map(|r| r.join(CONFIG_FILE)) {
            Some(path) if path.exists() => {
                let text =
                    crate::runtime::read_text_file(&path, "configuration").map_err(report)?;
                Config::from_toml(&text)
                    .map_err(|e| report(format!("in {}: {e}", path.display())))?
            }
            Some(path) => {
                log.log(
                    name,
                    Status::Warning,
                    "logStatusWarning",
                    &format!(
                        "fmi2Instantiate: no {} in the resources: the built-in configuration",
                        path.display()
                    ),
                );
                Config::default()
            }
            None => Config::default(),
        };
        // An FMU packaged for this configuration, or (its resources edited by hand since) one
        // of the default configuration's.
        let spec = specs_for(&base)
            .into_iter()
            .chain(specs())
            .find(|s| s.guid == guid);
        let Some(spec) = spec else {
            return Err(report(format!(
                "unknown GUID {guid:?}: this library serves other models"
            )));
        };
        let mut start_values = Values::start(&spec);
        start_values
            .apply_config(&spec.refs, &base)
            .map_err(report)?;
        let inst = Instance {
            name: name.to_string(),
            values: start_values.clone(),
            start_values,
            spec,
            log,
            categories: [logging_on, true, true],
            fsm: Fsm::Instantiated,
            time: 0.0,
            stop_time: None,
            base,
            runtime: None,
            resources,
            warnings: Vec::new(),
            step_hinted: false,
            init_outputs: None,
        };
        inst.event(&format!(
            "fmi2Instantiate: {} instance {name:?}",
            inst.spec.model_identifier
        ));
        Ok(inst)
    }

    /// The model's interface.
    pub fn spec(&self) -> &ModelSpec {
        &self.spec
    }

    /// The state machine's state.
    pub fn fsm(&self) -> Fsm {
        self.fsm
    }

    /// Current communication time, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    fn emit(&self, status: Status, category: &str, message: &str) {
        self.log.log(&self.name, status, category, message);
    }

    /// The navigator's `reached` and `trap_reason` outputs (None for the other models).
    fn nav_outcome(&self) -> Option<(bool, i32)> {
        match (&self.spec.refs, self.spec.kind) {
            (Refs::Nav(r), ModelKind::Navigator) => Some((
                self.values.boolean[r.reached as usize],
                self.values.int[r.trap_reason as usize],
            )),
            _ => None,
        }
    }

    fn event(&self, message: &str) {
        if self.categories[0] {
            self.emit(Status::Ok, LOG_CATEGORIES[0].0, message);
        }
    }

    /// Runs `f` as the FMI function `fname`: checks the state, logs a failure and makes Error
    /// (and Fatal) sticky.
    pub fn call(
        &mut self,
        fname: &str,
        call: Call,
        f: impl FnOnce(&mut Instance) -> Result<Status, Failure>,
    ) -> Status {
        let outcome = if call.mask() & self.fsm.bit() == 0 {
            fail(format!(
                "illegal call sequence: not allowed in state {:?}",
                self.fsm
            ))
        } else {
            f(self)
        };
        let warnings = std::mem::take(&mut self.warnings);
        for w in warnings.iter().filter(|_| self.categories[1]) {
            self.emit(
                Status::Warning,
                "logStatusWarning",
                &format!("{fname}: {w}"),
            );
        }
        match outcome {
            Ok(s) if !warnings.is_empty() => s.max(Status::Warning),
            Ok(s) => s,
            Err(e) => self.failed(fname, e),
        }
    }

    /// Logs a failure of `fname` (unless logStatusError is switched off) and enters Error (or
    /// Fatal).
    pub fn failed(&mut self, fname: &str, e: Failure) -> Status {
        if self.categories[2] {
            self.emit(
                e.status,
                "logStatusError",
                &format!("{fname}: {}", e.message),
            );
        }
        match e.status {
            Status::Fatal => self.fsm = Fsm::Fatal,
            Status::Error if self.fsm != Fsm::Fatal => self.fsm = Fsm::Error,
            _ => {}
        }
        e.status
    }

    /// fmi2SetDebugLogging, as the Reference FMUs take it: switched on, the categories listed
    /// (every one when none is) go to the logger from now on, and an unknown name is an error
    /// that changes nothing; switched off, those listed (every one when none is) no longer do,
    /// and names are not checked. The categories not listed keep their setting.
    pub fn set_debug_logging(
        &mut self,
        on: bool,
        categories: &[String],
    ) -> Result<Status, Failure> {
        let mut listed = [categories.is_empty(); LOG_CATEGORIES.len()];
        for c in categories {
            match LOG_CATEGORIES.iter().position(|(n, _)| n == c) {
                Some(i) => listed[i] = true,
                None if on => {
                    let names: Vec<&str> = LOG_CATEGORIES.iter().map(|(n, _)| *n).collect();
                    return fail(format!(
                        "unknown log category {c:?} (the categories are {})",
                        names.join(", ")
                    ));
                }
                None => {}
            }
        }
        for (enabled, listed) in self.categories.iter_mut().zip(listed) {
            if listed {
                *enabled = on;
            }
        }
        Ok(Status::Ok)
    }

    /// fmi2SetupExperiment.
    pub fn setup_experiment(&mut self, start: f64, stop: Option<f64>) -> Result<Status, Failure> {
        if !start.is_finite() {
            return fail(format!("start time {} is not finite", Num(start)));
        }
        if let Some(s) = stop.filter(|s| s.is_nan() || *s < start) {
            return fail(format!(
                "stop time {} is before the start time {}",
                Num(s),
                Num(start)
            ));
        }
        self.time = start;
        self.stop_time = stop;
        Ok(Status::Ok)
    }

    /// fmi2EnterInitializationMode.
    pub fn enter_initialization_mode(&mut self) -> Result<Status, Failure> {
        self.fsm = Fsm::InitializationMode;
        self.init_outputs = None;
        Ok(Status::Ok)
    }

    /// fmi2ExitInitializationMode: builds the model from the parameters.
    pub fn exit_initialization_mode(&mut self) -> Result<Status, Failure> {
        let rt = Runtime::build(
            &self.spec,
            &self.base,
            &mut self.values,
            self.resources.as_deref(),
            &mut self.warnings,
        );
        match rt {
            Ok(rt) => self.runtime = Some(rt),
            Err(e) => return fail(format!("bad parameters: {e}")),
        }
        self.fsm = Fsm::StepComplete;
        self.event("fmi2ExitInitializationMode: model built");
        Ok(Status::Ok)
    }

    /// fmi2Terminate.
    pub fn terminate(&mut self) -> Result<Status, Failure> {
        self.fsm = Fsm::Terminated;
        Ok(Status::Ok)
    }

    /// fmi2Reset: back to the start values, as after fmi2Instantiate.
    pub fn reset(&mut self) -> Result<Status, Failure> {
        self.fsm = Fsm::Instantiated;
        self.init_outputs = None;
        self.values = self.start_values.clone();
        self.runtime = None;
        self.time = 0.0;
        self.stop_time = None;
        self.step_hinted = false;
        self.event("fmi2Reset: back to the start values");
        Ok(Status::Ok)
    }

    fn slot(&self, vr: u32, ty: VarType) -> Result<usize, Failure> {
        match self.spec.var(vr) {
            Some(v) if v.ty() == ty => Ok(vr as usize),
            Some(v) => fail(format!(
                "value reference {vr} is {} {:?}, not a {}",
                v.ty().as_str(),
                v.name,
                ty.as_str()
            )),
            None => fail(format!("unknown value reference {vr}")),
        }
    }

    fn settable(&self, vr: u32, ty: VarType) -> Result<usize, Failure> {
        let i = self.slot(vr, ty)?;
        let v = &self.spec.vars[i];
        match v.causality {
            Causality::Output => fail(format!("{:?} is an output and cannot be set", v.name)),
            Causality::Parameter
                if !matches!(self.fsm, Fsm::Instantiated | Fsm::InitializationMode) =>
            {
                fail(format!(
                    "parameter {:?} is fixed after initialization",
                    v.name
                ))
            }
            _ => Ok(i),
        }
    }

    /// In Initialization Mode, computes the outputs the model would start with from the values
    /// set so far, unless they are computed already (FMI 2.0 lets an importer read calculated
    /// outputs there, to settle the connections between FMUs before the first step). `output`
    /// names the output read, for the message.
    ///
    /// The parameters may not fit together yet while an importer sets them one by one: then
    /// only this read fails, with fmi2Discard, and the instance stays in Initialization Mode;
    /// fmi2ExitInitializationMode refuses the set if it is still wrong then.
    fn compute_init_outputs(&mut self, output: &str) -> Result<(), Failure> {
        if self.fsm != Fsm::InitializationMode || self.init_outputs.is_some() {
            return Ok(());
        }
        let mut v = self.values.clone();
        // Its warnings are told when the model is built for the run, at
        // fmi2ExitInitializationMode.
        let built = Runtime::build(
            &self.spec,
            &self.base,
            &mut v,
            self.resources.as_deref(),
            &mut Vec::new(),
        );
        if let Err(e) = built {
            return Err(Failure {
                status: Status::Discard,
                message: format!(
                    "cannot compute the initial value of output {output:?}: bad parameters: {e}"
                ),
            });
        }
        self.init_outputs = Some(v);
        Ok(())
    }

    /// The values fmi2Get* reads for `vrs`, all of type `ty`: the parameters and inputs as
    /// set, and the outputs, which in Initialization Mode are computed from them first.
    fn readable(&mut self, vrs: &[u32], ty: VarType) -> Result<&Values, Failure> {
        let mut output = None;
        for vr in vrs {
            let i = self.slot(*vr, ty)?;
            if output.is_none() && self.spec.vars[i].causality == Causality::Output {
                output = Some(i);
            }
        }
        if let Some(i) = output {
            let name = self.spec.vars[i].name.clone();
            self.compute_init_outputs(&name)?;
        }
        Ok(match &self.init_outputs {
            Some(v) if self.fsm == Fsm::InitializationMode => v,
            _ => &self.values,
        })
    }

    /// fmi2GetReal.
    pub fn get_real(&mut self, vrs: &[u32], out: &mut [f64]) -> Result<Status, Failure> {
        let v = self.readable(vrs, VarType::Real)?;
        for (vr, o) in vrs.iter().zip(out) {
            *o = v.real[*vr as usize];
        }
        Ok(Status::Ok)
    }

    /// fmi2GetInteger.
    pub fn get_integer(&mut self, vrs: &[u32], out: &mut [i32]) -> Result<Status, Failure> {
        let v = self.readable(vrs, VarType::Integer)?;
        for (vr, o) in vrs.iter().zip(out) {
            *o = v.int[*vr as usize];
        }
        Ok(Status::Ok)
    }

    /// fmi2GetBoolean.
    pub fn get_boolean(&mut self, vrs: &[u32], out: &mut [bool]) -> Result<Status, Failure> {
        let v = self.readable(vrs, VarType::Boolean)?;
        for (vr, o) in vrs.iter().zip(out) {
            *o = v.boolean[*vr as usize];
        }
        Ok(Status::Ok)
    }

    /// fmi2GetString: the values, valid until the next call.
    pub fn get_string(&mut self, vrs: &[u32], out: &mut Vec<String>) -> Result<Status, Failure> {
        out.clear();
        let v = self.readable(vrs, VarType::String)?;
        out.extend(vrs.iter().map(|vr| v.string[*vr as usize].clone()));
        Ok(Status::Ok)
    }

    /// fmi2SetReal. Non-finite inputs are accepted: the model reports and ignores them.
    pub fn set_real(&mut self, vrs: &[u32], vals: &[f64]) -> Result<Status, Failure> {
        for (vr, x) in vrs.iter().zip(vals) {
            let i = self.settable(*vr, VarType::Real)?;
            self.init_outputs = None;
            self.values.real[i] = *x;
        }
        Ok(Status::Ok)
    }

    /// fmi2SetInteger.
    pub fn set_integer(&mut self, vrs: &[u32], vals: &[i32]) -> Result<Status, Failure> {
        for (vr, x) in vrs.iter().zip(vals) {
            let i = self.settable(*vr, VarType::Integer)?;
            self.init_outputs = None;
            self.values.int[i] = *x;
        }
        Ok(Status::Ok)
    }

    /// fmi2SetBoolean.
    pub fn set_boolean(&mut self, vrs: &[u32], vals: &[bool]) -> Result<Status, Failure> {
        for (vr, x) in vrs.iter().zip(vals) {
            let i = self.settable(*vr, VarType::Boolean)?;
            self.init_outputs = None;
            self.values.boolean[i] = *x;
        }
        Ok(Status::Ok)
    }

    /// fmi2SetString.
    pub fn set_string(&mut self, vrs: &[u32], vals: &[String]) -> Result<Status, Failure> {
        for (vr, x) in vrs.iter().zip(vals) {
            let i = self.settable(*vr, VarType::String)?;
            self.init_outputs = None;
            self.values.string[i] = x.clone();
        }
        Ok(Status::Ok)
    }

    /// fmi2DoStep: the outputs from the inputs set before it, over [current, current + h].
    pub fn do_step(&mut self, current: f64, h: f64) -> Result<Status, Failure> {
        if !(h > 0.0 && h.is_finite()) {
            return fail(format!(
                "communication step size must be > 0 and finite but was {}",
                Num(h)
            ));
        }
        if !(current + h).is_finite() {
            return fail(format!(
                "a step of {} s from {} s would end at {} s, not a time",
                Num(h),
                Num(current),
                Num(current + h)
            ));
        }
        let eps = crate::runtime::time_tolerance(self.time, h);
        if current.is_nan() || (current - self.time).abs() > eps {
            return fail(format!(
                "expected currentCommunicationPoint = {} but was {}",
                Num(self.time),
                Num(current)
            ));
        }
        if let Some(stop) = self.stop_time {
            if current + h > stop + eps {
                return fail(format!(
                    "at communication point {} a step size of {} was requested but the stop time is {}",
                    Num(current),
                    Num(h),
                    Num(stop)
                ));
            }
        }
        let outcome_before = self.nav_outcome();
        let Some(rt) = self.runtime.as_mut() else {
            return fail("the model is not built");
        };
        if let Err(e) = rt.step(&self.spec, &mut self.values, current, h, &mut self.warnings) {
            self.fsm = Fsm::StepFailed;
            return Err(Failure {
                status: Status::Error,
                message: format!("step failed: {e}"),
            });
        }
        self.time = current + h;
        let every_step = rt.control_period() == Some(0.0);
        let outcome = self.nav_outcome();
        if outcome != outcome_before {
            let t = Num(self.time);
            match outcome {
                Some((true, _)) => self.event(&format!("fmi2DoStep: goal reached at {t} s")),
                Some((false, code)) => {
                    if let Some(reason) = crate::runtime::trap_of_code(code) {
                        self.event(&format!(
                            "fmi2DoStep: trapped at {t} s: {} (trap_reason {code}); the wheels \
                             are stopped until the goal changes",
                            reason.describe()
                        ));
                    }
                }
                None => {}
            }
        }
        if every_step && !self.step_hinted && (h - self.spec.step_size).abs() > 1e-9 * h {
            self.step_hinted = true;
            self.event(&format!(
                "fmi2DoStep: a step of {h} s is one control step of {h} s (control_period is 0); \
                 set control_period to {} to step the navigator every {} s as the robot does, \
                 whatever the communication step",
                self.spec.step_size, self.spec.step_size
            ));
        }
        Ok(Status::Ok)
    }

    /// fmi2GetFMUstate.
    pub fn save(&mut self) -> Result<FmuState, Failure> {
        self.event("fmi2GetFMUstate: state saved");
        Ok(FmuState {
            guid: self.spec.guid.clone(),
            fsm: self.fsm,
            time: self.time,
            stop_time: self.stop_time,
            values: self.values.clone(),
            runtime: self.runtime.as_ref().map(Runtime::save),
        })
    }

    /// fmi2SetFMUstate.
    pub fn restore(&mut self, state: &FmuState) -> Result<Status, Failure> {
        state.check(&self.spec).or_else(fail)?;
        let runtime = match &state.runtime {
            Some(rs) => match Runtime::restore(rs) {
                Ok(rt) => Some(rt),
                Err(e) => return fail(format!("cannot restore the state: {e}")),
            },
            None => None,
        };
        self.runtime = runtime;
        self.values = state.values.clone();
        self.time = state.time;
        self.stop_time = state.stop_time;
        self.fsm = state.fsm;
        self.init_outputs = None;
        self.event("fmi2SetFMUstate: state restored");
        Ok(Status::Ok)
    }

    /// fmi2SerializeFMUstate's bytes (and fmi2SerializedFMUstateSize's count of them), of a
    /// state of this model: another model's is refused, as fmi2SetFMUstate refuses it.
    pub fn serialize(&mut self, state: &FmuState) -> Result<Vec<u8>, Failure> {
        if state.guid != self.spec.guid {
            return fail("the state belongs to another model".to_string());
        }
        state.to_bytes().or_else(fail)
    }

    /// fmi2DeSerializeFMUstate.
    pub fn deserialize(&mut self, bytes: &[u8]) -> Result<FmuState, Failure> {
        let state = FmuState::from_bytes(bytes).or_else(fail)?;
        state
            .check(&self.spec)
            .map_err(|e| format!("serialized state: {e}"))
            .or_else(fail)?;
        // What restoring it would find wrong in the model's own state: an error now, before
        // the importer holds a state it cannot set.
        if let Some(rs) = &state.runtime {
            Runtime::restore(rs)
                .map_err(|e| format!("serialized state: cannot restore it: {e}"))
                .or_else(fail)?;
        }
        Ok(state)
    }

    /// fmi2GetRealStatus(fmi2LastSuccessfulTime).
    pub fn last_successful_time(&self) -> f64 {
        self.time
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::cell::RefCell;
    use std::rc::Rc;

    #[derive(Clone, Default)]
    struct Recorder(Rc<RefCell<Vec<(Status, String)>>>);

    impl Log for Recorder {
        fn log(&self, _instance: &str, status: Status, _category: &str, message: &str) {
            self.0.borrow_mut().push((status, message.to_string()));
        }
    }

    fn nav() -> (Instance, Recorder) {
        let rec = Recorder::default();
        let guid = specs()[0].guid.clone();
        let inst = Instance::new("nav", &guid, None, Box::new(rec.clone()), false).unwrap();
        (inst, rec)
    }

    fn init(inst: &mut Instance) {
        assert_eq!(
            inst.call("fmi2SetupExperiment", Call::SetupExperiment, |i| i
                .setup_experiment(0.0, Some(1.0))),
            Status::Ok
        );
        assert_eq!(
            inst.call("e", Call::EnterInitializationMode, |i| i
                .enter_initialization_mode()),
            Status::Ok
        );
        assert_eq!(
            inst.call("x", Call::ExitInitializationMode, |i| i
                .exit_initialization_mode()),
            Status::Ok
        );
    }

    #[test]
    fn resources_without_their_configuration_warn_and_a_configuration_that_is_no_file_fails() {
        let dir = std::env::temp_dir().join(format!("agvnav-res-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let guid = specs()[0].guid.clone();
        let rec = Recorder::default();
        assert!(Instance::new("n", &guid, Some(dir.clone()), Box::new(rec.clone()), false).is_ok());
        let (status, msg) = rec.0.borrow()[0].clone();
        assert_eq!(status, Status::Warning);
        assert!(msg.contains("built-in configuration"), "{msg}");
        std::fs::create_dir(dir.join(CONFIG_FILE)).unwrap();
        let rec = Recorder::default();
        assert!(
            Instance::new("n", &guid, Some(dir.clone()), Box::new(rec.clone()), false).is_err()
        );
        let (status, msg) = rec.0.borrow()[0].clone();
        assert_eq!(status, Status::Error);
        assert!(msg.contains("is not a regular file"), "{msg}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn wrong_guid_is_refused_and_logged() {
        let rec = Recorder::default();
        assert!(Instance::new("n", "{nope}", None, Box::new(rec.clone()), false).is_err());
        assert!(rec.0.borrow()[0].1.contains("unknown GUID"));
    }

    #[test]
    fn do_step_before_initialization_is_an_error_and_error_is_sticky() {
        let (mut inst, rec) = nav();
        assert_eq!(
            inst.call("fmi2DoStep", Call::DoStep, |i| i.do_step(0.0, 0.02)),
            Status::Error
        );
        assert_eq!(inst.fsm(), Fsm::Error);
        assert!(rec
            .0
            .borrow()
            .last()
            .unwrap()
            .1
            .contains("illegal call sequence"));
        assert_eq!(
            inst.call(
                "fmi2EnterInitializationMode",
                Call::EnterInitializationMode,
                |i| i.enter_initialization_mode()
            ),
            Status::Error
        );
        assert_eq!(inst.fsm(), Fsm::Error);
        assert_eq!(
            inst.call("fmi2Reset", Call::Reset, |i| i.reset()),
            Status::Ok
        );
        assert_eq!(inst.fsm(), Fsm::Instantiated);
        init(&mut inst);
        assert_eq!(
            inst.call("fmi2DoStep", Call::DoStep, |i| i.do_step(0.0, 0.02)),
            Status::Ok
        );
    }

    #[test]
    fn step_time_and_stop_time_are_checked() {
        let (mut inst, _) = nav();
        init(&mut inst);
        assert_eq!(
            inst.call("s", Call::DoStep, |i| i.do_step(0.0, 0.5)),
            Status::Ok
        );
        assert_eq!(inst.time(), 0.5);
        let (mut other, rec) = nav();
        init(&mut other);
        assert_eq!(
            other.call("s", Call::DoStep, |i| i.do_step(0.1, 0.5)),
            Status::Error
        );
        assert!(rec
            .0
            .borrow()
            .last()
            .unwrap()
            .1
            .contains("expected currentCommunicationPoint"));
        let (mut third, rec) = nav();
        init(&mut third);
        assert_eq!(
            third.call("s", Call::DoStep, |i| i.do_step(0.0, 1.5)),
            Status::Error
        );
        assert!(rec.0.borrow().last().unwrap().1.contains("stop time"));
        let (mut fourth, _) = nav();
        init(&mut fourth);
        assert_eq!(
            fourth.call("s", Call::DoStep, |i| i.do_step(0.0, -0.1)),
            Status::Error
        );
    }

    #[test]
    fn the_communication_point_is_checked_to_a_fraction_of_the_step_at_any_time() {
        let at = |t0: f64| {
            let (mut inst, rec) = nav();
            inst.call("fmi2SetupExperiment", Call::SetupExperiment, |i| {
                i.setup_experiment(t0, None)
            });
            inst.call("e", Call::EnterInitializationMode, |i| {
                i.enter_initialization_mode()
            });
            inst.call("x", Call::ExitInitializationMode, |i| {
                i.exit_initialization_mode()
            });
            (inst, rec)
        };
        for t0 in [0.0, 3e7, 1.7e9] {
            // An importer's grid t0 + n·h, its steps the differences of its points (rounded
            // apart from 0.02 at large times), and a step of 0.1 as three that sum with
            // rounding: all accepted.
            let (mut inst, _) = at(t0);
            for n in 0..50 {
                let t = t0 + n as f64 * 0.02;
                let h = (t0 + (n + 1) as f64 * 0.02) - t;
                assert_eq!(inst.do_step(t, h), Ok(Status::Ok), "{t0} step {n}");
            }
            let t = t0 + 50.0 * 0.02;
            let mut now = t;
            for h in [0.01, 0.07, 0.02] {
                assert_eq!(inst.do_step(now, h), Ok(Status::Ok), "{t0}");
                now += h;
            }
            assert_eq!(inst.do_step(t + 0.1, 0.02), Ok(Status::Ok), "{t0}");
            // A point off by a hundredth of the step is another point, at any time.
            let (mut inst, rec) = at(t0);
            let st = inst.call("s", Call::DoStep, |i| i.do_step(t0 + 2e-4, 0.02));
            assert_eq!(st, Status::Error, "{t0}");
            let log = rec.0.borrow();
            assert!(
                log.last()
                    .unwrap()
                    .1
                    .contains("expected currentCommunicationPoint"),
                "{log:?}"
            );
        }
    }

    #[test]
    fn parameters_are_fixed_after_initialization_and_outputs_never_settable() {
        let (mut inst, _) = nav();
        let wb = inst.spec().by_name("wheel_base").unwrap().vr;
        let out = inst.spec().by_name("phi").unwrap().vr;
        assert_eq!(
            inst.call("s", Call::SetReal, |i| i.set_real(&[wb], &[0.45])),
            Status::Ok
        );
        init(&mut inst);
        assert_eq!(
            inst.call("s", Call::SetReal, |i| i.set_real(&[wb], &[0.5])),
            Status::Error
        );
        let (mut inst, _) = nav();
        assert_eq!(
            inst.call("s", Call::SetReal, |i| i.set_real(&[out], &[0.5])),
            Status::Error
        );
        let (mut inst, rec) = nav();
        assert_eq!(
            inst.call("s", Call::SetReal, |i| i.set_real(&[100_000], &[0.5])),
            Status::Error
        );
        assert!(rec
            .0
            .borrow()
            .last()
            .unwrap()
            .1
            .contains("unknown value reference 100000"));
    }

    /// A navigator initialized and stepped once.
    fn stepped_nav() -> (Instance, Recorder) {
        let (mut inst, rec) = nav();
        init(&mut inst);
        assert_eq!(
            inst.call("s", Call::DoStep, |i| i.do_step(0.0, 0.02)),
            Status::Ok
        );
        (inst, rec)
    }

    #[test]
    fn serialized_state_round_trips_and_refuses_garbage() {
        let (mut inst, _) = stepped_nav();
        let st = inst.save().unwrap();
        let bytes = st.to_bytes().unwrap();
        assert_eq!(FmuState::from_bytes(&bytes).unwrap(), st);
        assert!(FmuState::from_bytes(&bytes[..20]).is_err());
        let mut other = bytes.clone();
        other[8] = 9;
        assert!(FmuState::from_bytes(&other)
            .unwrap_err()
            .contains("version 9"));
        assert!(FmuState::from_bytes(b"hello").is_err());
        let mut longer = bytes.clone();
        longer.extend_from_slice(&[0; 1000]);
        assert!(FmuState::from_bytes(&longer)
            .unwrap_err()
            .contains("1000 bytes follow its end"));
    }

    #[test]
    fn a_state_that_no_instance_could_have_saved_is_refused() {
        let (mut inst, rec) = stepped_nav();
        let good = inst.save().unwrap();
        assert!(inst.deserialize(&good.to_bytes().unwrap()).is_ok());
        type Edit = fn(&mut FmuState);
        let edits: [(Edit, &str); 7] = [
            (|s| s.fsm = Fsm::Fatal, "state Fatal"),
            (|s| s.time = f64::INFINITY, "time inf"),
            (|s| s.stop_time = Some(f64::NAN), "stop time"),
            (|s| s.values.int.clear(), "variables"),
            (|s| s.runtime = Some(RuntimeState::Pass), "another model"),
            (|s| s.runtime = None, "StepComplete without its model"),
            (|s| s.guid = "{other}".into(), "another model"),
        ];
        for (edit, says) in edits {
            let mut st = good.clone();
            edit(&mut st);
            let e = inst.deserialize(&st.to_bytes().unwrap()).unwrap_err();
            assert_eq!(e.status, Status::Error);
            assert!(e.message.contains(says), "{says}: {}", e.message);
            // Setting it directly (a state of this process) is refused alike, and the
            // instance keeps what it had.
            let before = inst.save().unwrap();
            let st = inst.call("fmi2SetFMUstate", Call::FmuState, |i| i.restore(&st));
            assert_eq!(st, Status::Error);
            assert!(rec.0.borrow().last().unwrap().1.contains(says));
            assert_eq!(inst.fsm(), Fsm::Error);
            assert_eq!(
                inst.call("r", Call::FmuState, |i| i.restore(&good)),
                Status::Ok
            );
            assert_eq!(inst.save().unwrap(), before);
        }
    }

    #[test]
    fn readings_the_map_cannot_hold_are_reported_for_what_they_are() {
        let (mut inst, rec) = nav();
        init(&mut inst);
        let crate::spec::Refs::Nav(r) = inst.spec().refs.clone() else {
            unreachable!()
        };
        // No echo on every sonar at the origin, then 1 km away: the map would have to span
        // both places, more cells than it may.
        let mut t = 0.0;
        for x in [0.0, 1000.0] {
            inst.set_real(&r.pose, &[x, 0.0, 0.0]).unwrap();
            inst.set_real(&r.goal, &[x + 4.0, 0.0]).unwrap();
            assert!(inst.call("s", Call::DoStep, |i| i.do_step(t, 0.02)) <= Status::Warning);
            t += 0.02;
        }
        let log = rec.0.borrow();
        let first = log
            .iter()
            .find(|(_, m)| m.contains("sonar[1]"))
            .expect("a message about sonar[1]");
        assert_eq!(first.0, Status::Warning);
        // All sixteen in one message, with their ranges.
        let threes = vec!["3"; 16].join(", ");
        assert!(
            first.1.contains("sonar[1], sonar[2], ")
                && first.1.contains(
                    ", sonar[16] gave readings whose cones lie beyond what the map can hold"
                )
                && first.1.contains(&format!("({threes}): ignored")),
            "{}",
            first.1
        );
        assert_eq!(log.iter().filter(|(_, m)| m.contains("sonar[")).count(), 1);
        assert!(!log.iter().any(|(_, m)| m.contains("invalid reading")));
    }

    #[test]
    fn calculated_outputs_can_be_read_in_initialization_mode() {
        let rec = Recorder::default();
        let guid = specs()[1].guid.clone();
        let mut inst = Instance::new("plant", &guid, None, Box::new(rec), false).unwrap();
        let crate::spec::Refs::Plant(r) = inst.spec().refs.clone() else {
            unreachable!()
        };
        inst.enter_initialization_mode().unwrap();
        let read = |inst: &mut Instance| {
            let mut pose = [0.0; 3];
            let mut goal = [0.0; 2];
            let mut front = [0.0];
            inst.get_real(&r.pose, &mut pose).unwrap();
            inst.get_real(&r.goal, &mut goal).unwrap();
            inst.get_real(&r.sonar[..1], &mut front).unwrap();
            (pose, goal, front[0])
        };
        let at_world_start = read(&mut inst);
        // The paper world's start and goal, and an echo or no echo in front: not zeros.
        assert_ne!(at_world_start.0, [0.0; 3]);
        assert_ne!(at_world_start.1, [0.0; 2]);
        assert!(at_world_start.2 > 0.0);
        // A start set in Initialization Mode shows at the next read, as after it.
        inst.set_boolean(&[r.use_world_start], &[false]).unwrap();
        inst.set_real(&r.start, &[2.5, 3.5, 0.7]).unwrap();
        let set = read(&mut inst);
        assert_eq!(set.0, [2.5, 3.5, 0.7]);
        inst.exit_initialization_mode().unwrap();
        assert_eq!(read(&mut inst), set);
        // A start that cannot be built fails the read of an output, as at the exit.
        inst.reset().unwrap();
        inst.enter_initialization_mode().unwrap();
        inst.set_boolean(&[r.use_world_start], &[false]).unwrap();
        inst.set_real(&r.start, &[0.0, 0.0, 0.0]).unwrap();
        let e = inst.get_real(&r.pose, &mut [0.0; 3]).unwrap_err();
        assert!(e.message.contains("bad parameters"), "{}", e.message);
    }

    #[test]
    fn a_plant_state_with_a_pose_or_goal_no_run_makes_is_refused() {
        let guid = specs()[1].guid.clone();
        let rec = Recorder::default();
        let mut inst = Instance::new("plant", &guid, None, Box::new(rec), false).unwrap();
        inst.enter_initialization_mode().unwrap();
        inst.exit_initialization_mode().unwrap();
        inst.do_step(0.0, 0.02).unwrap();
        let good = inst.save().unwrap();
        let bytes = inst.serialize(&good).unwrap();
        assert_eq!(inst.deserialize(&bytes).unwrap(), good);
        let nan = models::geom::Pose::new(f64::NAN, 1.0, 0.0);
        for (pose, goal, what) in [
            (Some(nan), None, "its dead-reckoned pose"),
            (None, Some((f64::INFINITY, 1.0)), "its goal"),
        ] {
            let mut bad = good.clone();
            let Some(RuntimeState::Plant(p)) = bad.runtime.as_mut() else {
                unreachable!()
            };
            p.edit(pose, goal);
            // Set directly, and through its bytes (as a file edited by hand comes back).
            let e = inst.restore(&bad).unwrap_err();
            assert!(e.message.contains(what), "{}", e.message);
            let bytes = bad.to_bytes().unwrap();
            let e = inst.deserialize(&bytes).unwrap_err();
            assert!(e.message.contains(what), "{}", e.message);
        }
        // The instance goes on from its own state: its outputs finite.
        assert_eq!(inst.restore(&good), Ok(Status::Ok));
        assert_eq!(inst.do_step(0.02, 0.02), Ok(Status::Ok));
        // Another model's instance neither sets nor serializes it (the size was given).
        let (mut other, _) = nav();
        for e in [
            other.restore(&good).unwrap_err(),
            other.serialize(&good).unwrap_err(),
        ] {
            assert!(e.message.contains("another model"), "{}", e.message);
        }
    }

    /// A plant in Initialization Mode, through the calls as the FFI makes them, and its log.
    fn plant_in_initialization_mode() -> (Instance, Recorder, crate::spec::PlantRefs) {
        let rec = Recorder::default();
        let guid = specs()[1].guid.clone();
        let mut inst = Instance::new("plant", &guid, None, Box::new(rec.clone()), false).unwrap();
        let crate::spec::Refs::Plant(r) = inst.spec().refs.clone() else {
            unreachable!()
        };
        assert_eq!(
            inst.call("s", Call::SetupExperiment, |i| i
                .setup_experiment(0.0, None)),
            Status::Ok
        );
        assert_eq!(
            inst.call("e", Call::EnterInitializationMode, |i| i
                .enter_initialization_mode()),
            Status::Ok
        );
        (inst, rec, r)
    }

    #[test]
    fn parameters_set_one_by_one_can_be_read_back_before_they_fit_together() {
        let (mut inst, rec, r) = plant_in_initialization_mode();
        // A MovingAI map has no start of its own: with use_world_start still true the set is
        // incomplete, and a parameter or an input reads back what was set.
        let map = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/data/movingai/arena.map"
        );
        let st = inst.call("fmi2SetString", Call::SetOther, |i| {
            i.set_string(&[r.world], &[map.to_string()])
        });
        assert_eq!(st, Status::Ok);
        let mut world = Vec::new();
        let st = inst.call("fmi2GetString", Call::Get, |i| {
            i.get_string(&[r.world], &mut world)
        });
        assert_eq!(st, Status::Ok, "{:?}", rec.0.borrow());
        assert_eq!(world, [map]);
        let mut flag = [false];
        let st = inst.call("fmi2GetBoolean", Call::Get, |i| {
            i.get_boolean(&[r.use_world_start], &mut flag)
        });
        assert_eq!(st, Status::Ok);
        assert_eq!(flag, [true]);
        let mut wheels = [1.0; 2];
        let st = inst.call("fmi2GetReal", Call::Get, |i| {
            i.get_real(&r.wheels, &mut wheels)
        });
        assert_eq!((st, wheels), (Status::Ok, [0.0; 2]));
        // An output cannot be computed yet: that read fails, with what is wrong, and the
        // instance goes on.
        let st = inst.call("fmi2GetReal", Call::Get, |i| {
            i.get_real(&r.pose, &mut [0.0; 3])
        });
        assert_eq!(st, Status::Discard);
        let said = rec.0.borrow().last().unwrap().1.clone();
        assert!(
            said.contains("output \"x\"") && said.contains("set use_world_start false"),
            "{said}"
        );
        assert_eq!(inst.fsm(), Fsm::InitializationMode);
        // The rest of the set, then the outputs and the run.
        let st = inst.call("fmi2SetBoolean", Call::SetOther, |i| {
            i.set_boolean(&[r.use_world_start, r.use_world_goal], &[false, false])
        });
        assert_eq!(st, Status::Ok);
        let st = inst.call("fmi2SetReal", Call::SetReal, |i| {
            i.set_real(&r.start, &[1.5, 1.5, 0.0])
        });
        assert_eq!(st, Status::Ok);
        let mut pose = [0.0; 3];
        let st = inst.call("fmi2GetReal", Call::Get, |i| i.get_real(&r.pose, &mut pose));
        assert_eq!((st, pose), (Status::Ok, [1.5, 1.5, 0.0]));
        let st = inst.call("x", Call::ExitInitializationMode, |i| {
            i.exit_initialization_mode()
        });
        assert_eq!(st, Status::Ok, "{:?}", rec.0.borrow());
    }

    #[test]
    fn the_believed_heading_is_wrapped_from_the_start_as_the_true_one() {
        for start_theta in [4.712, -7.0, 1e300] {
            let (mut inst, rec, r) = plant_in_initialization_mode();
            inst.set_boolean(&[r.use_world_start], &[false]).unwrap();
            inst.set_real(&r.start, &[2.5, 3.5, start_theta]).unwrap();
            let thetas = |inst: &mut Instance| {
                let (mut believed, mut truth) = ([0.0], [0.0]);
                inst.get_real(&r.pose[2..], &mut believed).unwrap();
                inst.get_real(&r.true_pose[2..], &mut truth).unwrap();
                (believed[0], truth[0])
            };
            let wrapped = models::geom::wrap_angle(start_theta);
            assert_eq!(thetas(&mut inst), (wrapped, wrapped), "{start_theta}");
            let st = inst.call("x", Call::ExitInitializationMode, |i| {
                i.exit_initialization_mode()
            });
            assert_eq!(st, Status::Ok, "{:?}", rec.0.borrow());
            assert_eq!(thetas(&mut inst), (wrapped, wrapped), "{start_theta}");
            // At rest the heading holds: no jump of 2π at the first step.
            assert_eq!(inst.do_step(0.0, 0.02), Ok(Status::Ok));
            assert_eq!(thetas(&mut inst), (wrapped, wrapped), "{start_theta}");
        }
    }

    #[test]
    fn a_set_that_is_still_wrong_is_refused_at_the_exit() {
        let (mut inst, rec, r) = plant_in_initialization_mode();
        let map = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../tests/data/movingai/arena.map"
        );
        inst.set_string(&[r.world], &[map.to_string()]).unwrap();
        let mut world = Vec::new();
        inst.get_string(&[r.world], &mut world).unwrap();
        let st = inst.call("x", Call::ExitInitializationMode, |i| {
            i.exit_initialization_mode()
        });
        assert_eq!(st, Status::Error);
        assert_eq!(inst.fsm(), Fsm::Error);
        let said = rec.0.borrow().last().unwrap().1.clone();
        assert!(said.contains("bad parameters"), "{said}");
    }

    #[test]
    fn navigator_parameters_read_back_while_they_contradict_each_other() {
        let (mut inst, rec) = nav();
        let vr = |name: &str| inst.spec().by_name(name).unwrap().vr;
        let (min, max, phi) = (vr("sonar_min_range"), vr("sonar_max_range"), vr("phi"));
        inst.call("e", Call::EnterInitializationMode, |i| {
            i.enter_initialization_mode()
        });
        // The minimum raised first, above the maximum still in place, then the maximum.
        let st = inst.call("s", Call::SetReal, |i| i.set_real(&[min], &[4.0]));
        assert_eq!(st, Status::Ok);
        let mut got = [0.0];
        let st = inst.call("g", Call::Get, |i| i.get_real(&[min], &mut got));
        assert_eq!((st, got), (Status::Ok, [4.0]), "{:?}", rec.0.borrow());
        let st = inst.call("g", Call::Get, |i| i.get_real(&[phi], &mut got));
        assert_eq!(st, Status::Discard);
        let st = inst.call("s", Call::SetReal, |i| i.set_real(&[max], &[6.0]));
        assert_eq!(st, Status::Ok);
        let st = inst.call("g", Call::Get, |i| i.get_real(&[phi], &mut got));
        assert_eq!(st, Status::Ok);
        let st = inst.call("x", Call::ExitInitializationMode, |i| {
            i.exit_initialization_mode()
        });
        assert_eq!(st, Status::Ok, "{:?}", rec.0.borrow());
    }

    #[test]
    fn a_step_that_would_end_past_every_time_is_refused() {
        let (mut inst, _) = nav();
        inst.call("fmi2SetupExperiment", Call::SetupExperiment, |i| {
            i.setup_experiment(1e308, None)
        });
        inst.call("e", Call::EnterInitializationMode, |i| {
            i.enter_initialization_mode()
        });
        inst.call("x", Call::ExitInitializationMode, |i| {
            i.exit_initialization_mode()
        });
        let e = inst.do_step(1e308, 1e308).unwrap_err();
        assert!(e.message.contains("not a time"), "{}", e.message);
        assert_eq!(inst.last_successful_time(), 1e308);
    }

    #[test]
    fn unknown_log_category_is_an_error_when_logging_is_switched_on() {
        let (mut inst, rec) = nav();
        let st = inst.call("d", Call::SetDebugLogging, |i| {
            i.set_debug_logging(true, &["logNope".into()])
        });
        assert_eq!(st, Status::Error);
        let said = rec.0.borrow().last().unwrap().1.clone();
        assert!(
            said.contains("\"logNope\" (the categories are logEvents, logStatusWarning"),
            "{said}"
        );
        // Switched off, the names are not checked (as in the Reference FMUs).
        let (mut inst, rec) = nav();
        let st = inst.call("d", Call::SetDebugLogging, |i| {
            i.set_debug_logging(false, &["nope".into()])
        });
        assert_eq!((st, inst.fsm()), (Status::Ok, Fsm::Instantiated));
        assert!(rec.0.borrow().is_empty());
        init(&mut inst);
    }

    #[test]
    fn warnings_and_errors_can_be_switched_off_and_on_again() {
        let (mut inst, rec) = nav();
        init(&mut inst);
        let crate::spec::Refs::Nav(r) = inst.spec().refs.clone() else {
            unreachable!()
        };
        let logged = |rec: &Recorder| rec.0.borrow().len();
        let set = |inst: &mut Instance, on: bool, cats: &[&str]| {
            let cats: Vec<String> = cats.iter().map(|c| c.to_string()).collect();
            let st = inst.call("d", Call::SetDebugLogging, |i| {
                i.set_debug_logging(on, &cats)
            });
            assert_eq!(st, Status::Ok);
        };
        // A goal that is no goal warns (each time it becomes one); a step from the wrong time
        // fails, and a saved state takes the instance out of Error again.
        let warn = |inst: &mut Instance, t: f64| {
            inst.set_real(&r.goal, &[f64::NAN, 0.0]).unwrap();
            let st = inst.call("s", Call::DoStep, |i| i.do_step(t, 0.02));
            inst.set_real(&r.goal, &[1.0, 0.0]).unwrap();
            assert_eq!(
                inst.call("s", Call::DoStep, |i| i.do_step(t + 0.02, 0.02)),
                Status::Ok
            );
            st
        };
        let error = |inst: &mut Instance| {
            let saved = inst.save().unwrap();
            let st = inst.call("s", Call::DoStep, |i| i.do_step(-5.0, 0.02));
            assert_eq!(
                inst.call("r", Call::FmuState, |i| i.restore(&saved)),
                Status::Ok
            );
            st
        };
        let n = logged(&rec);
        assert_eq!(warn(&mut inst, 0.0), Status::Warning);
        assert_eq!(error(&mut inst), Status::Error);
        assert_eq!(logged(&rec), n + 2);
        // Each category alone: the status stays, only the message goes.
        set(&mut inst, false, &["logStatusWarning"]);
        let n = logged(&rec);
        assert_eq!(warn(&mut inst, 0.04), Status::Warning);
        assert_eq!(logged(&rec), n);
        assert_eq!(error(&mut inst), Status::Error);
        assert_eq!(logged(&rec), n + 1);
        set(&mut inst, false, &["logStatusError"]);
        let n = logged(&rec);
        assert_eq!(error(&mut inst), Status::Error);
        assert_eq!(logged(&rec), n);
        // Switched on by name again, and all at once: events too.
        set(&mut inst, true, &["logStatusError"]);
        assert_eq!(error(&mut inst), Status::Error);
        assert_eq!(logged(&rec), n + 1);
        set(&mut inst, false, &[]);
        let n = logged(&rec);
        assert_eq!(error(&mut inst), Status::Error);
        assert_eq!(warn(&mut inst, 0.08), Status::Warning);
        assert_eq!(logged(&rec), n);
        set(&mut inst, true, &[]);
        assert_eq!(warn(&mut inst, 0.12), Status::Warning);
        assert_eq!(error(&mut inst), Status::Error);
        // The warning, the error, and the events of the save and restore.
        assert_eq!(logged(&rec), n + 4);
    }
}
