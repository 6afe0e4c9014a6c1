//! The navigator FMU's `control_period`: with it set, the navigator steps at its own sample
//! instants whatever the importer's communication step, as the robot steps at its control rate.
//!
//! On the recorded FMU inputs (`fmu/reference/agvnav_in.csv`, one row per 20 ms): a period of
//! 20 ms at 20 ms steps is the default's run bit for bit; at 5 ms steps with the inputs held for
//! 20 ms each it gives the same outputs at every sample, and holds them between; at 60 ms steps
//! it takes three control steps per doStep on that step's inputs. Saved and restored between two
//! sample instants, it continues identically. Bad periods are refused by name, and a step other
//! than 20 ms without a period logs, once, how to set one. A doStep of more than a million
//! samples is refused.

use agvfmu::instance::{Call, FmuState, Instance, Log, Status};
use agvfmu::spec::ModelSpec;
use agvfmu::table::{nav_input_names, select_columns};
use models::config::Config;

/// Records the messages, for the refused parameters.
#[derive(Clone, Default)]
struct Recorder(std::rc::Rc<std::cell::RefCell<Vec<String>>>);

impl Log for Recorder {
    fn log(&self, _instance: &str, _status: Status, _category: &str, message: &str) {
        self.0.borrow_mut().push(message.to_string());
    }
}

/// Every output after a doStep: the wheel speeds and phi, the two flags, the invalid count.
type Outputs = ([f64; 3], [bool; 2], i32);

struct Nav {
    inst: Instance,
    inputs: Vec<u32>,
    reals: [u32; 3],
    flags: [u32; 2],
    invalid: u32,
    period: u32,
}

fn ok(s: Status) {
    assert_eq!(s, Status::Ok);
}

impl Nav {
    /// A navigator instance (logging on: every category); `period` set before initialization
    /// when given.
    fn new(period: Option<f64>, log: Box<dyn Log>) -> (Nav, Status) {
        let spec = ModelSpec::navigator(&Config::default());
        let vr = |name: &str| spec.by_name(name).expect(name).vr;
        let names = nav_input_names(&Config::default());
        let inst = Instance::new("nav", &spec.guid, None, log, true).expect("an instance");
        let mut nav = Nav {
            inputs: names.iter().map(|n| vr(n)).collect(),
            reals: [vr("wheel_speed_left"), vr("wheel_speed_right"), vr("phi")],
            flags: [vr("reached"), vr("trapped")],
            invalid: vr("invalid_readings"),
            period: vr("control_period"),
            inst,
        };
        let i = &mut nav.inst;
        ok(i.call("fmi2SetupExperiment", Call::SetupExperiment, |i| {
            i.setup_experiment(0.0, None)
        }));
        if let Some(p) = period {
            let vr = [nav.period];
            ok(i.call("fmi2SetReal", Call::SetReal, |i| i.set_real(&vr, &[p])));
        }
        ok(i.call(
            "fmi2EnterInitializationMode",
            Call::EnterInitializationMode,
            |i| i.enter_initialization_mode(),
        ));
        let exit = i.call(
            "fmi2ExitInitializationMode",
            Call::ExitInitializationMode,
            |i| i.exit_initialization_mode(),
        );
        (nav, exit)
    }

    fn with_period(period: Option<f64>) -> Nav {
        let (nav, exit) = Nav::new(period, Box::new(()));
        ok(exit);
        nav
    }

    /// Sets `row`, steps from `t` over `h` and reads every output.
    fn step(&mut self, t: f64, h: f64, row: &[f64]) -> Outputs {
        let (mut reals, mut flags, mut invalid) = ([0.0; 3], [false; 2], [0]);
        let i = &mut self.inst;
        ok(i.call("fmi2SetReal", Call::SetReal, |i| {
            i.set_real(&self.inputs, row)
        }));
        ok(i.call("fmi2DoStep", Call::DoStep, |i| i.do_step(t, h)));
        ok(i.call("fmi2GetReal", Call::Get, |i| {
            i.get_real(&self.reals, &mut reals)
        }));
        ok(i.call("fmi2GetBoolean", Call::Get, |i| {
            i.get_boolean(&self.flags, &mut flags)
        }));
        ok(i.call("fmi2GetInteger", Call::Get, |i| {
            i.get_integer(&[self.invalid], &mut invalid)
        }));
        (reals, flags, invalid[0])
    }

    fn save(&mut self) -> FmuState {
        let mut state = None;
        ok(self.inst.call("fmi2GetFMUstate", Call::FmuState, |i| {
            state = Some(i.save()?);
            Ok(Status::Ok)
        }));
        state.expect("a state")
    }

    fn restore(&mut self, state: &FmuState) {
        ok(self
            .inst
            .call("fmi2SetFMUstate", Call::FmuState, |i| i.restore(state)));
    }
}

/// Outputs compared bit for bit (NaN never comes out: the FMU sets non-finite outputs to 0).
fn bits(o: &Outputs) -> ([u64; 3], [bool; 2], i32) {
    (o.0.map(f64::to_bits), o.1, o.2)
}

/// The first `n` recorded input rows, in the FMU's input order (pose, goal, sonars).
fn rows(n: usize) -> Vec<Vec<f64>> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/reference/agvnav_in.csv");
    let text = std::fs::read_to_string(path).expect("the recorded FMU inputs");
    let mut rows =
        select_columns(&text, &nav_input_names(&Config::default())).expect("the recorded inputs");
    rows.truncate(n);
    rows
}

/// The default run: a control step per 20 ms doStep.
fn default_run(rows: &[Vec<f64>]) -> Vec<Outputs> {
    let mut nav = Nav::with_period(None);
    rows.iter()
        .enumerate()
        .map(|(k, row)| nav.step(k as f64 * 0.02, 0.02, row))
        .collect()
}

#[test]
fn a_period_equal_to_the_step_is_the_default_bit_for_bit() {
    let rows = rows(150);
    let reference = default_run(&rows);
    let mut nav = Nav::with_period(Some(0.02));
    for (k, row) in rows.iter().enumerate() {
        let out = nav.step(k as f64 * 0.02, 0.02, row);
        assert_eq!(bits(&out), bits(&reference[k]), "step {k}");
    }
    // The run moves: the comparison is not of zeros.
    assert!(reference.iter().any(|o| o.0[0] != 0.0 && o.0[0] != o.0[1]));
}

#[test]
fn finer_steps_give_the_same_samples_and_hold_them_between() {
    let rows = rows(150);
    let reference = default_run(&rows);
    let mut nav = Nav::with_period(Some(0.02));
    // Four 5 ms steps per sample; the time accumulated as an importer does, with its rounding.
    let mut t = 0.0;
    for (k, row) in rows.iter().enumerate() {
        for j in 0..4 {
            let out = nav.step(t, 0.005, row);
            assert_eq!(bits(&out), bits(&reference[k]), "sample {k}, sub-step {j}");
            t += 0.005;
        }
    }
}

#[test]
fn coarser_steps_take_every_sample_on_their_inputs() {
    let rows = rows(60);
    // A 60 ms doStep holds three sample instants, each stepped on that doStep's inputs: the
    // default run on every row repeated three times.
    let tripled: Vec<Vec<f64>> = rows
        .iter()
        .flat_map(|r| std::iter::repeat_n(r.clone(), 3))
        .collect();
    let reference = default_run(&tripled);
    let mut nav = Nav::with_period(Some(0.02));
    for (k, row) in rows.iter().enumerate() {
        let out = nav.step(k as f64 * 0.06, 0.06, row);
        assert_eq!(bits(&out), bits(&reference[3 * k + 2]), "step {k}");
    }
}

#[test]
fn a_state_saved_between_samples_continues_identically() {
    let rows = rows(80);
    let steps: Vec<(f64, &Vec<f64>)> = rows
        .iter()
        .enumerate()
        .flat_map(|(k, r)| (0..4).map(move |j| ((4 * k + j) as f64 * 0.005, r)))
        .collect();
    let mut nav = Nav::with_period(Some(0.02));
    let mut saved = None;
    let mut first = Vec::new();
    for (n, (t, row)) in steps.iter().enumerate() {
        // After the first two sub-steps of sample 40: its next instant is in the third doStep.
        if n == 162 {
            saved = Some(nav.save());
        }
        first.push(nav.step(*t, 0.005, row));
    }
    let state = saved.expect("saved");
    let bytes = state.to_bytes().expect("serialized");
    // Restored into a new instance from its serialized form, and into the same one.
    let mut other = Nav::with_period(Some(0.02));
    other.restore(&FmuState::from_bytes(&bytes).expect("deserialized"));
    nav.restore(&state);
    for (n, (t, row)) in steps.iter().enumerate().skip(162) {
        for inst in [&mut nav, &mut other] {
            let out = inst.step(*t, 0.005, row);
            assert_eq!(bits(&out), bits(&first[n]), "doStep {n}");
        }
    }
}

#[test]
fn bad_periods_are_refused_by_name() {
    for bad in [-0.02, f64::NAN, f64::INFINITY, 1e-9, 1e5] {
        let rec = Recorder::default();
        let (_nav, exit) = Nav::new(Some(bad), Box::new(rec.clone()));
        assert_eq!(exit, Status::Error, "{bad}");
        let log = rec.0.borrow();
        assert!(
            log.iter().any(|m| m.contains("control_period")
                && m.contains(&format!("(got {})", models::text::Num(bad)))),
            "{bad}: {log:?}"
        );
    }
}

#[test]
fn another_step_without_a_period_is_pointed_at_it_once() {
    let rows = rows(3);
    let hints = |period: Option<f64>, h: f64| {
        let rec = Recorder::default();
        let (mut nav, exit) = Nav::new(period, Box::new(rec.clone()));
        ok(exit);
        for (k, row) in rows.iter().enumerate() {
            nav.step(k as f64 * h, h, row);
        }
        let n = rec
            .0
            .borrow()
            .iter()
            .filter(|m| m.contains("set control_period to 0.02"))
            .count();
        n
    };
    assert_eq!(hints(None, 0.005), 1);
    assert_eq!(hints(None, 0.1), 1);
    assert_eq!(hints(None, 0.02), 0);
    assert_eq!(hints(Some(0.02), 0.005), 0);
}

#[test]
fn a_step_of_more_samples_than_the_limit_is_refused_before_any() {
    let rows = rows(1);
    let rec = Recorder::default();
    let (mut nav, exit) = Nav::new(Some(1e-6), Box::new(rec.clone()));
    ok(exit);
    let i = &mut nav.inst;
    let inputs = nav.inputs.clone();
    ok(i.call("fmi2SetReal", Call::SetReal, |i| {
        i.set_real(&inputs, &rows[0])
    }));
    // Five million sample instants: refused (and none taken: see the clock's unit tests).
    let status = i.call("fmi2DoStep", Call::DoStep, |i| i.do_step(0.0, 5.0));
    assert_eq!(status, Status::Error);
    assert!(
        rec.0
            .borrow()
            .iter()
            .any(|m| m.contains("more than 1000000 sample instants")),
        "{:?}",
        rec.0.borrow()
    );
    // A thousand are taken.
    let (mut nav, exit) = Nav::new(Some(1e-6), Box::new(()));
    ok(exit);
    let out = nav.step(0.0, 1e-3, &rows[0]);
    assert!(out.0[0] > 0.0, "{out:?}");
}
