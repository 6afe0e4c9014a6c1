//! The model descriptions declare that no output depends on an input at a communication point
//! (`dependencies=""`) and that the outputs calculated at initialization depend on parameters
//! only. These tests hold every model to it: setting inputs, in Initialization Mode or between
//! doSteps, leaves every output as it was until the next doStep, and the plant's initial outputs
//! are the same whatever inputs were set before fmi2ExitInitializationMode.

use agvfmu::instance::{specs, Call, Instance, Status};
use agvfmu::spec::{Causality, ModelSpec, VarType};
use agvfmu::xml::model_description;
use models::rng::Rng;

/// Every output of the model, by type: reals as bits, so that equality is bit for bit.
#[derive(Debug, PartialEq)]
struct Outputs {
    real: Vec<u64>,
    int: Vec<i32>,
    boolean: Vec<bool>,
}

fn vrs(spec: &ModelSpec, causality: Causality, ty: VarType) -> Vec<u32> {
    spec.vars
        .iter()
        .filter(|v| v.causality == causality && v.ty() == ty)
        .map(|v| v.vr)
        .collect()
}

fn ok(s: Status, what: &str) {
    assert!(matches!(s, Status::Ok | Status::Warning), "{what}: {s:?}");
}

fn outputs(inst: &mut Instance) -> Outputs {
    let spec = inst.spec().clone();
    let (r, i, b) = (
        vrs(&spec, Causality::Output, VarType::Real),
        vrs(&spec, Causality::Output, VarType::Integer),
        vrs(&spec, Causality::Output, VarType::Boolean),
    );
    let (mut real, mut int, mut boolean) =
        (vec![0.0; r.len()], vec![0; i.len()], vec![false; b.len()]);
    ok(
        inst.call("fmi2GetReal", Call::Get, |x| x.get_real(&r, &mut real)),
        "fmi2GetReal",
    );
    ok(
        inst.call("fmi2GetInteger", Call::Get, |x| x.get_integer(&i, &mut int)),
        "fmi2GetInteger",
    );
    ok(
        inst.call("fmi2GetBoolean", Call::Get, |x| {
            x.get_boolean(&b, &mut boolean)
        }),
        "fmi2GetBoolean",
    );
    Outputs {
        real: real.iter().map(|v| v.to_bits()).collect(),
        int,
        boolean,
    }
}

/// Sets every input of the model to a value an importer may send: mostly ordinary, a goal near
/// the pose so that the navigator drives, sometimes NaN or infinite.
fn set_inputs(inst: &mut Instance, rng: &mut Rng) {
    let spec = inst.spec().clone();
    let reals = vrs(&spec, Causality::Input, VarType::Real);
    let values: Vec<f64> = reals
        .iter()
        .map(|_| match rng.below(20) {
            0 => f64::NAN,
            1 => f64::INFINITY,
            _ => rng.range(-1.0, 3.0),
        })
        .collect();
    ok(
        inst.call("fmi2SetReal", Call::SetReal, |x| {
            x.set_real(&reals, &values)
        }),
        "fmi2SetReal",
    );
    // The models have inputs of type Real only; the others would be set here.
    for ty in [VarType::Integer, VarType::Boolean, VarType::String] {
        assert!(vrs(&spec, Causality::Input, ty).is_empty(), "{ty:?} inputs");
    }
}

fn initialized(spec: &ModelSpec, rng: Option<&mut Rng>) -> Instance {
    let mut inst =
        Instance::new("deps", &spec.guid, None, Box::new(()), false).expect("instantiate");
    ok(
        inst.call("fmi2SetupExperiment", Call::SetupExperiment, |x| {
            x.setup_experiment(0.0, None)
        }),
        "fmi2SetupExperiment",
    );
    ok(
        inst.call(
            "fmi2EnterInitializationMode",
            Call::EnterInitializationMode,
            |x| x.enter_initialization_mode(),
        ),
        "fmi2EnterInitializationMode",
    );
    if let Some(rng) = rng {
        let before = outputs(&mut inst);
        set_inputs(&mut inst, rng);
        assert_eq!(
            outputs(&mut inst),
            before,
            "{}: inputs set in Initialization Mode changed an output",
            spec.model_identifier
        );
    }
    ok(
        inst.call(
            "fmi2ExitInitializationMode",
            Call::ExitInitializationMode,
            |x| x.exit_initialization_mode(),
        ),
        "fmi2ExitInitializationMode",
    );
    inst
}

#[test]
fn setting_inputs_changes_no_output_before_the_next_do_step() {
    for spec in specs() {
        for seed in 0..5u64 {
            let mut rng = Rng::new(0xDE9 + seed);
            let mut inst = initialized(&spec, Some(&mut rng));
            let mut changes = 0;
            let mut last = outputs(&mut inst);
            for k in 0..200 {
                set_inputs(&mut inst, &mut rng);
                assert_eq!(
                    outputs(&mut inst),
                    last,
                    "{} seed {seed} step {k}: setting inputs changed an output",
                    spec.model_identifier
                );
                ok(
                    inst.call("fmi2DoStep", Call::DoStep, |x| {
                        x.do_step(k as f64 * 0.02, 0.02)
                    }),
                    "fmi2DoStep",
                );
                let now = outputs(&mut inst);
                changes += usize::from(now != last);
                last = now;
            }
            // The outputs do move with the inputs, through doStep: the check above is not empty.
            assert!(
                changes > 50,
                "{} seed {seed}: the outputs changed at {changes} of 200 doSteps",
                spec.model_identifier
            );
        }
    }
}

#[test]
fn the_outputs_calculated_at_initialization_do_not_depend_on_the_inputs() {
    for spec in specs() {
        let plain = outputs(&mut initialized(&spec, None));
        for seed in 0..5u64 {
            let mut rng = Rng::new(0x1A1 + seed);
            assert_eq!(
                outputs(&mut initialized(&spec, Some(&mut rng))),
                plain,
                "{} seed {seed}: the initial outputs depend on the inputs set before them",
                spec.model_identifier
            );
        }
    }
}

#[test]
fn the_model_descriptions_declare_no_feedthrough_and_initial_outputs_from_parameters() {
    for spec in specs() {
        let xml = model_description(&spec, "test");
        let structure = &xml[xml.find("<ModelStructure>").expect("ModelStructure")..];
        let outputs = spec
            .vars
            .iter()
            .filter(|v| v.causality == Causality::Output)
            .count();
        assert_eq!(
            structure.matches("dependencies=\"\"/>").count(),
            outputs,
            "{}: {structure}",
            spec.model_identifier
        );
        if let Some(at) = structure.find("<InitialUnknowns>") {
            let params: Vec<String> = spec
                .vars
                .iter()
                .filter(|v| v.causality == Causality::Parameter)
                .map(|v| (v.vr + 1).to_string())
                .collect();
            let attr = format!("dependencies=\"{}\"/>", params.join(" "));
            let initial = &structure[at..];
            assert!(
                initial.matches("<Unknown ").count() > 0
                    && initial.matches("<Unknown ").count() == initial.matches(&attr).count(),
                "{}: {initial}",
                spec.model_identifier
            );
        }
    }
}
