//! Random sequences of FMI calls on every model, misuse and bad values included, as an importer
//! may make them: no call panics, every failed call logs why (unless fmi2SetDebugLogging switched
//! its category off), fmi2Error is sticky until a reset
//! or a restored state, the navigator's outputs stay finite, and the same calls on a fresh
//! instance give the same results bit for bit.

use agvfmu::instance::{specs, Call, FmuState, Instance, Log, Status};
use agvfmu::spec::{Causality, ModelKind, ModelSpec, VarType, LOG_CATEGORIES};
use models::rng::Rng;
use std::cell::RefCell;
use std::rc::Rc;

/// The log messages of one instance, in order.
#[derive(Clone, Default)]
struct Recorder(Rc<RefCell<Vec<(Status, String)>>>);

impl Log for Recorder {
    fn log(&self, _instance: &str, status: Status, category: &str, message: &str) {
        self.0
            .borrow_mut()
            .push((status, format!("{category}: {message}")));
    }
}

/// One FMI call with its arguments.
#[derive(Debug, Clone)]
enum Op {
    Setup {
        start: f64,
        stop: Option<f64>,
    },
    Enter,
    Exit,
    Terminate,
    Reset,
    SetReal(Vec<u32>, Vec<f64>),
    SetInteger(Vec<u32>, Vec<i32>),
    SetBoolean(Vec<u32>, Vec<bool>),
    SetString(Vec<u32>, Vec<String>),
    GetReal(Vec<u32>),
    GetInteger(Vec<u32>),
    GetBoolean(Vec<u32>),
    GetString(Vec<u32>),
    /// doStep from the instance's own time plus `offset` (0 most of the time).
    DoStep {
        offset: f64,
        h: f64,
    },
    GetState,
    SetState(usize),
    /// Serializes saved state `usize`, damages the bytes as `Damage` says, and deserializes.
    RoundTrip(usize, Damage),
    DebugLogging(bool, Vec<String>),
}

#[derive(Debug, Clone, Copy)]
enum Damage {
    None,
    Flip(usize, u8),
    Cut(usize),
}

/// A real value as an importer may send it: ordinary most of the time, else NaN, ±∞, huge, tiny.
fn real(rng: &mut Rng) -> f64 {
    match rng.below(10) {
        0 => f64::NAN,
        1 => [f64::INFINITY, f64::NEG_INFINITY][rng.below(2) as usize],
        2 => [1e308, -1e308, 5e-324, -0.0][rng.below(4) as usize],
        _ => rng.range(-10.0, 10.0),
    }
}

/// 1 to 4 value references: the model's own of type `ty` mostly, sometimes any of the model's,
/// sometimes one that does not exist.
fn refs(rng: &mut Rng, spec: &ModelSpec, ty: VarType) -> Vec<u32> {
    let of_type: Vec<u32> = spec
        .vars
        .iter()
        .filter(|v| v.ty() == ty)
        .map(|v| v.vr)
        .collect();
    let n = 1 + rng.below(4) as usize;
    (0..n)
        .map(|_| match rng.below(12) {
            0 => spec.vars.len() as u32 + rng.below(3) as u32,
            1 => u32::MAX,
            2 => rng.below(spec.vars.len() as u64) as u32,
            _ if of_type.is_empty() => 0,
            _ => of_type[rng.below(of_type.len() as u64) as usize],
        })
        .collect()
}

fn op(rng: &mut Rng, spec: &ModelSpec, saved: usize) -> Op {
    let pick = rng.below(100);
    match pick {
        0..=4 => Op::Setup {
            start: if rng.chance(0.8) { 0.0 } else { real(rng) },
            stop: match rng.below(4) {
                0 => None,
                1 => Some(real(rng)),
                _ => Some(rng.range(0.5, 40.0)),
            },
        },
        5..=9 => Op::Enter,
        10..=14 => Op::Exit,
        15..=16 => Op::Terminate,
        17..=19 => Op::Reset,
        20..=34 => {
            let vrs = refs(rng, spec, VarType::Real);
            let vals = (0..vrs.len()).map(|_| real(rng)).collect();
            Op::SetReal(vrs, vals)
        }
        35..=37 => {
            let vrs = refs(rng, spec, VarType::Integer);
            let vals = (0..vrs.len())
                .map(|_| match rng.below(4) {
                    0 => i32::MIN,
                    1 => i32::MAX,
                    _ => rng.below(40) as i32 - 20,
                })
                .collect();
            Op::SetInteger(vrs, vals)
        }
        38..=39 => {
            let vrs = refs(rng, spec, VarType::Boolean);
            let vals = (0..vrs.len()).map(|_| rng.chance(0.5)).collect();
            Op::SetBoolean(vrs, vals)
        }
        40..=41 => {
            let vrs = refs(rng, spec, VarType::String);
            let words = ["paper", "corridor", "", "no-such-world", "u-trap"];
            let vals = (0..vrs.len())
                .map(|_| words[rng.below(words.len() as u64) as usize].to_string())
                .collect();
            Op::SetString(vrs, vals)
        }
        42..=49 => Op::GetReal(refs(rng, spec, VarType::Real)),
        50..=51 => Op::GetInteger(refs(rng, spec, VarType::Integer)),
        52..=53 => Op::GetBoolean(refs(rng, spec, VarType::Boolean)),
        54 => Op::GetString(refs(rng, spec, VarType::String)),
        55..=84 => Op::DoStep {
            offset: match rng.below(12) {
                0 => 0.5,
                1 => f64::NAN,
                _ => 0.0,
            },
            h: match rng.below(14) {
                0 => 0.0,
                1 => -0.02,
                2 => f64::NAN,
                3 => f64::INFINITY,
                4 => 5.0,
                5 => 1e-9,
                _ => 0.02,
            },
        },
        85..=88 => Op::GetState,
        89..=92 => Op::SetState(rng.below(saved as u64) as usize),
        93..=97 => Op::RoundTrip(
            rng.below(saved as u64) as usize,
            match rng.below(3) {
                0 => Damage::None,
                1 => Damage::Flip(rng.below(4096) as usize, 1 + rng.below(255) as u8),
                _ => Damage::Cut(rng.below(4096) as usize),
            },
        ),
        _ => {
            let mut cats: Vec<String> = Vec::new();
            for _ in 0..rng.below(3) {
                cats.push(if rng.chance(0.8) {
                    let i = rng.below(LOG_CATEGORIES.len() as u64) as usize;
                    LOG_CATEGORIES[i].0.to_string()
                } else {
                    "logBogus".to_string()
                });
            }
            Op::DebugLogging(rng.chance(0.5), cats)
        }
    }
}

/// A sequence of four episodes, each from a reset through initialization to forty calls that
/// mostly set inputs and step, with a random call (misuse included) one time in twenty.
fn sequence(rng: &mut Rng, spec: &ModelSpec) -> Vec<Op> {
    let of = |causality: Causality| -> Vec<u32> {
        spec.vars
            .iter()
            .filter(|v| v.causality == causality && v.ty() == VarType::Real)
            .map(|v| v.vr)
            .collect()
    };
    let (inputs, outputs) = (of(Causality::Input), of(Causality::Output));
    let mut ops = Vec::new();
    let mut saved = 1;
    for _ in 0..4 {
        ops.push(Op::Reset);
        ops.push(Op::Setup {
            start: 0.0,
            stop: rng.chance(0.5).then(|| rng.range(0.3, 2.0)),
        });
        ops.push(Op::Enter);
        ops.push(Op::Exit);
        for _ in 0..40 {
            let u = rng.uniform();
            let o = if u < 0.05 {
                op(rng, spec, saved)
            } else if u < 0.45 && !inputs.is_empty() {
                let vals = inputs
                    .iter()
                    .map(|_| {
                        if rng.chance(0.03) {
                            real(rng)
                        } else {
                            rng.range(0.0, 8.0)
                        }
                    })
                    .collect();
                Op::SetReal(inputs.clone(), vals)
            } else if u < 0.9 {
                Op::DoStep {
                    offset: 0.0,
                    h: 0.02,
                }
            } else if u < 0.95 {
                Op::GetReal(outputs.clone())
            } else {
                match rng.below(3) {
                    0 => Op::GetState,
                    1 => Op::SetState(rng.below(saved as u64) as usize),
                    _ => Op::RoundTrip(rng.below(saved as u64) as usize, Damage::None),
                }
            };
            if matches!(o, Op::GetState | Op::RoundTrip(..)) {
                saved += 1;
            }
            ops.push(o);
        }
    }
    ops
}

/// What one call gave: its status and the values it read, as bits.
#[derive(Debug, PartialEq)]
struct Outcome {
    status: Status,
    read: Vec<u64>,
}

/// An instance under test, with the states it saved (the first one saved from another model,
/// which it must refuse).
struct Run {
    inst: Instance,
    log: Recorder,
    spec: ModelSpec,
    /// Saved states, each with whether the instance was in Error when it was saved.
    saved: Vec<(FmuState, bool)>,
    in_error: bool,
    /// Whether warnings and errors go to the logger, as fmi2SetDebugLogging last set them.
    logged: [bool; 2],
}

impl Run {
    fn new(spec: &ModelSpec, foreign: &FmuState) -> Run {
        let log = Recorder::default();
        let inst = Instance::new("seq", &spec.guid, None, Box::new(log.clone()), false)
            .expect("instantiate");
        Run {
            inst,
            log,
            spec: spec.clone(),
            saved: vec![(foreign.clone(), false)],
            in_error: false,
            logged: [true; 2],
        }
    }

    fn apply(&mut self, op: &Op, step: usize) -> Outcome {
        let logged_before = self.log.0.borrow().len();
        let was_in_error = self.in_error;
        let mut read = Vec::new();
        let inst = &mut self.inst;
        let status = match op {
            Op::Setup { start, stop } => {
                inst.call("fmi2SetupExperiment", Call::SetupExperiment, |i| {
                    i.setup_experiment(*start, *stop)
                })
            }
            Op::Enter => inst.call(
                "fmi2EnterInitializationMode",
                Call::EnterInitializationMode,
                |i| i.enter_initialization_mode(),
            ),
            Op::Exit => inst.call(
                "fmi2ExitInitializationMode",
                Call::ExitInitializationMode,
                |i| i.exit_initialization_mode(),
            ),
            Op::Terminate => inst.call("fmi2Terminate", Call::Terminate, |i| i.terminate()),
            Op::Reset => inst.call("fmi2Reset", Call::Reset, |i| i.reset()),
            Op::SetReal(vrs, vals) => {
                inst.call("fmi2SetReal", Call::SetReal, |i| i.set_real(vrs, vals))
            }
            Op::SetInteger(vrs, vals) => inst.call("fmi2SetInteger", Call::SetOther, |i| {
                i.set_integer(vrs, vals)
            }),
            Op::SetBoolean(vrs, vals) => inst.call("fmi2SetBoolean", Call::SetOther, |i| {
                i.set_boolean(vrs, vals)
            }),
            Op::SetString(vrs, vals) => {
                inst.call("fmi2SetString", Call::SetOther, |i| i.set_string(vrs, vals))
            }
            Op::GetReal(vrs) => {
                let mut out = vec![0.0; vrs.len()];
                let s = inst.call("fmi2GetReal", Call::Get, |i| i.get_real(vrs, &mut out));
                if s == Status::Ok {
                    read.extend(out.iter().map(|v| v.to_bits()));
                    for (vr, v) in vrs.iter().zip(&out) {
                        let var = &self.spec.vars[*vr as usize];
                        if self.spec.kind == ModelKind::Navigator
                            && var.causality == Causality::Output
                        {
                            assert!(v.is_finite(), "step {step}: output {} = {v}", var.name);
                        }
                    }
                }
                s
            }
            Op::GetInteger(vrs) => {
                let mut out = vec![0; vrs.len()];
                let s = inst.call("fmi2GetInteger", Call::Get, |i| {
                    i.get_integer(vrs, &mut out)
                });
                read.extend(out.iter().map(|v| *v as u64));
                s
            }
            Op::GetBoolean(vrs) => {
                let mut out = vec![false; vrs.len()];
                let s = inst.call("fmi2GetBoolean", Call::Get, |i| {
                    i.get_boolean(vrs, &mut out)
                });
                read.extend(out.iter().map(|v| u64::from(*v)));
                s
            }
            Op::GetString(vrs) => {
                let mut out = Vec::new();
                let s = inst.call("fmi2GetString", Call::Get, |i| i.get_string(vrs, &mut out));
                read.extend(out.iter().map(|v| v.len() as u64));
                s
            }
            Op::DoStep { offset, h } => {
                let current = inst.time() + offset;
                let s = inst.call("fmi2DoStep", Call::DoStep, |i| i.do_step(current, *h));
                if s == Status::Ok {
                    assert_eq!(inst.time(), current + h, "step {step}: time after doStep");
                }
                s
            }
            Op::GetState => {
                let mut got = None;
                let s = inst.call("fmi2GetFMUstate", Call::FmuState, |i| {
                    got = Some(i.save()?);
                    Ok(Status::Ok)
                });
                if let Some(state) = got {
                    self.saved.push((state, was_in_error));
                }
                s
            }
            Op::SetState(k) => {
                let (state, error_then) = &self.saved[*k % self.saved.len()];
                let s = inst.call("fmi2SetFMUstate", Call::FmuState, |i| i.restore(state));
                if s == Status::Ok {
                    self.in_error = *error_then;
                }
                s
            }
            Op::RoundTrip(k, damage) => {
                let (state, error_then) = self.saved[*k % self.saved.len()].clone();
                let mut bytes = None;
                let s = inst.call("fmi2SerializeFMUstate", Call::FmuState, |i| {
                    bytes = Some(i.serialize(&state)?);
                    Ok(Status::Ok)
                });
                match bytes {
                    None => s,
                    Some(mut b) => {
                        let sent = b.clone();
                        let intact = match *damage {
                            Damage::None => true,
                            Damage::Flip(at, x) => {
                                let n = b.len();
                                b[at % n] ^= x;
                                false
                            }
                            Damage::Cut(at) => {
                                b.truncate(at % b.len());
                                false
                            }
                        };
                        let mut back = None;
                        let s = inst.call("fmi2DeSerializeFMUstate", Call::FmuState, |i| {
                            back = Some(i.deserialize(&b)?);
                            Ok(Status::Ok)
                        });
                        if let Some(back) = back {
                            if intact {
                                // As bytes: a state may hold NaN values, which `==` refuses.
                                let again = inst.serialize(&back).expect("serialize again");
                                assert_eq!(again, sent, "step {step}: a state's round trip");
                            }
                            self.saved.push((back, error_then));
                        }
                        s
                    }
                }
            }
            Op::DebugLogging(on, cats) => {
                inst.call("fmi2SetDebugLogging", Call::SetDebugLogging, |i| {
                    i.set_debug_logging(*on, cats)
                })
            }
        };
        let log = self.log.0.borrow();
        let new = &log[logged_before..];
        let shown = match status {
            Status::Ok => false,
            Status::Warning => self.logged[0],
            _ => self.logged[1],
        };
        if shown {
            assert!(
                new.iter().any(|(s, _)| *s == status),
                "step {step}: {op:?} returned {status:?} and logged {new:?}"
            );
        }
        assert!(
            !new.iter().any(|(_, m)| m.contains("internal error")),
            "step {step}: {op:?} logged {new:?}"
        );
        if was_in_error {
            let must_fail = matches!(
                op,
                Op::Setup { .. }
                    | Op::Enter
                    | Op::Exit
                    | Op::Terminate
                    | Op::SetReal(..)
                    | Op::SetInteger(..)
                    | Op::SetBoolean(..)
                    | Op::SetString(..)
                    | Op::DoStep { .. }
            );
            if must_fail {
                assert_eq!(status, Status::Error, "step {step}: {op:?} after an error");
            }
        }
        if let (Op::DebugLogging(on, cats), Status::Ok) = (op, status) {
            for (logged, name) in self
                .logged
                .iter_mut()
                .zip(["logStatusWarning", "logStatusError"])
            {
                if cats.is_empty() || cats.iter().any(|c| c == name) {
                    *logged = *on;
                }
            }
        }
        match (op, status) {
            (Op::Reset, Status::Ok) => self.in_error = false,
            (Op::SetState(_), Status::Ok) => {}
            (_, Status::Error | Status::Fatal) => self.in_error = true,
            _ => {}
        }
        Outcome { status, read }
    }
}

/// A saved state of another model, for the instance to refuse.
fn foreign_state(spec: &ModelSpec) -> FmuState {
    let other = specs()
        .into_iter()
        .find(|s| s.guid != spec.guid)
        .expect("another model");
    let mut inst = Instance::new(
        "other",
        &other.guid,
        None,
        Box::new(Recorder::default()),
        false,
    )
    .expect("instantiate");
    inst.save().expect("a state")
}

/// Plays `ops` on a fresh instance; returns what each call gave and how many doSteps succeeded.
fn play(spec: &ModelSpec, ops: &[Op]) -> (Vec<Outcome>, usize) {
    let mut run = Run::new(spec, &foreign_state(spec));
    let outcomes: Vec<Outcome> = ops
        .iter()
        .enumerate()
        .map(|(k, op)| run.apply(op, k))
        .collect();
    let steps = ops
        .iter()
        .zip(&outcomes)
        .filter(|(op, o)| matches!(op, Op::DoStep { .. }) && o.status == Status::Ok)
        .count();
    (outcomes, steps)
}

#[test]
fn random_call_sequences_never_panic_log_every_failure_and_repeat_exactly() {
    let (mut sequences, mut steps_ok) = (0, 0);
    for spec in specs() {
        for seed in 0..40u64 {
            let mut rng = Rng::new(0xF41 + seed);
            let ops = sequence(&mut rng, &spec);
            let (first, steps) = play(&spec, &ops);
            let (again, _) = play(&spec, &ops);
            assert_eq!(
                first, again,
                "{} seed {seed}: the same calls gave other results",
                spec.model_identifier
            );
            sequences += 1;
            steps_ok += steps;
        }
    }
    // The sequences must reach stepping often enough to test it.
    assert!(
        steps_ok > sequences * 15,
        "{steps_ok} successful doSteps in {sequences} sequences"
    );
}
