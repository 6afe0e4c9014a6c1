//! The cost of one navigator doStep through the FMI calls, as a compiled importer makes them.
//!
//! Each pass plays the FMU's recorded inputs (`fmu/reference/agvnav_in.csv`) from a fresh
//! initialization: fmi2SetReal of the 21 inputs, fmi2DoStep, fmi2GetReal of the three outputs and
//! fmi2GetBoolean of the two flags, the loop of `tests/python/bench_fmu.py` without Python. The
//! calls go to the instance as the C entry points pass them on (`Instance::call`, with the state
//! machine's checks); the C boundary itself only adds its pointer checks. The same loop runs on
//! the trivial FMU (`agvpass`: the navigator's variables, a doStep that does nothing), so the two
//! lines show the navigator's own cost and the FMI layer's.

use agvfmu::instance::{Call, Instance, Status};
use agvfmu::spec::ModelSpec;
use agvfmu::table::{nav_input_names, select_columns};
use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use models::config::Config;
use std::time::{Duration, Instant};

/// The recorded input rows, in the order of `names`, one per 20 ms step.
fn recorded_inputs(names: &[String]) -> Vec<Vec<f64>> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/reference/agvnav_in.csv");
    let text = std::fs::read_to_string(path).expect("the recorded FMU inputs");
    select_columns(&text, names).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// An instance of one model of the library, with the value references of the loop.
struct Importer {
    inst: Instance,
    inputs: Vec<u32>,
    outputs: [u32; 3],
    flags: [u32; 2],
}

impl Importer {
    fn new(spec: &ModelSpec, input_names: &[String]) -> Self {
        let vr = |name: &str| {
            spec.by_name(name)
                .unwrap_or_else(|| panic!("no variable {name}"))
                .vr
        };
        // No resources: the built-in configuration, the default one.
        let inst = Instance::new("bench", &spec.guid, None, Box::new(()), false)
            .unwrap_or_else(|e| panic!("instantiate {}: {e}", spec.model_identifier));
        Importer {
            inst,
            inputs: input_names.iter().map(|n| vr(n)).collect(),
            outputs: [vr("wheel_speed_left"), vr("wheel_speed_right"), vr("phi")],
            flags: [vr("reached"), vr("trapped")],
        }
    }

    /// Reset and initialization, then the timed loop over `rows`.
    fn pass(&mut self, rows: &[Vec<f64>]) -> Duration {
        let (mut out, mut flags) = ([0.0f64; 3], [false; 2]);
        let inst = &mut self.inst;
        let ok = |s: Status| assert_eq!(s, Status::Ok);
        ok(inst.call("fmi2Reset", Call::Reset, |i| i.reset()));
        ok(
            inst.call("fmi2SetupExperiment", Call::SetupExperiment, |i| {
                i.setup_experiment(0.0, None)
            }),
        );
        ok(inst.call(
            "fmi2EnterInitializationMode",
            Call::EnterInitializationMode,
            |i| i.enter_initialization_mode(),
        ));
        ok(inst.call(
            "fmi2ExitInitializationMode",
            Call::ExitInitializationMode,
            |i| i.exit_initialization_mode(),
        ));
        let t0 = Instant::now();
        for (k, row) in rows.iter().enumerate() {
            let statuses = [
                inst.call("fmi2SetReal", Call::SetReal, |i| {
                    i.set_real(&self.inputs, row)
                }),
                inst.call("fmi2DoStep", Call::DoStep, |i| {
                    i.do_step(k as f64 * 0.02, 0.02)
                }),
                inst.call("fmi2GetReal", Call::Get, |i| {
                    i.get_real(&self.outputs, &mut out)
                }),
                inst.call("fmi2GetBoolean", Call::Get, |i| {
                    i.get_boolean(&self.flags, &mut flags)
                }),
            ];
            assert!(statuses.iter().all(|s| *s == Status::Ok), "step {k}");
        }
        let spent = t0.elapsed();
        std::hint::black_box((out, flags));
        spent
    }
}

fn dostep(c: &mut Criterion) {
    let cfg = Config::default();
    let names = nav_input_names(&cfg);
    let rows = recorded_inputs(&names);
    let mut g = c.benchmark_group("fmu doStep from a compiled importer");
    g.throughput(Throughput::Elements(rows.len() as u64));
    for (label, spec) in [
        ("navigator", ModelSpec::navigator(&cfg)),
        ("trivial FMU", ModelSpec::passthrough(&cfg)),
    ] {
        let mut imp = Importer::new(&spec, &names);
        g.bench_function(label, |b| {
            b.iter_custom(|iters| (0..iters).map(|_| imp.pass(&rows)).sum())
        });
    }
    g.finish();
}

criterion_group!(benches, dostep);
criterion_main!(benches);
