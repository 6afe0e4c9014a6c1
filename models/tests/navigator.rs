//! The navigator as a user relies on it: configuration, bad input, determinism, snapshots, traps.

use models::config::{Config, ConfigError, PlannerKind};
use models::geom::Pose;
use models::navigator::{mix, NavInputs, NavOutputs, NavState, Navigator, TrapReason};

fn no_echo(cfg: &Config) -> Vec<f64> {
    vec![cfg.sonar.max_range; cfg.sonar.mounts.len()]
}

/// The index of the sonar looking straight ahead.
fn front_sonar(cfg: &Config) -> usize {
    cfg.sonar
        .mounts
        .iter()
        .position(|m| m.angle == 0.0)
        .expect("a front sonar")
}

fn step(nav: &mut Navigator, pose: Pose, goal: (f64, f64), ranges: &[f64]) -> NavOutputs {
    nav.step(
        &NavInputs {
            pose,
            goal: Some(goal),
            ranges,
        },
        0.02,
    )
}

#[test]
fn default_config_round_trips_through_toml() {
    let cfg = Config::default();
    let text = cfg.to_toml();
    let back = Config::from_toml(&text).expect("printed configuration parses");
    assert_eq!(back, cfg);
    assert!(
        text.contains("[window]") && text.contains("width = 13") && text.contains("height = 8")
    );
    assert!(text.contains("mounts"), "the sonar layout is printed");
}

#[test]
fn a_planner_s_name_is_the_one_the_configuration_file_writes() {
    for p in PlannerKind::ALL {
        assert_eq!(PlannerKind::from_name(p.name()), Some(p));
        let cfg = Config {
            planner: p,
            ..Config::default()
        };
        assert!(
            cfg.to_toml()
                .contains(&format!("planner = \"{}\"", p.name())),
            "{p:?}"
        );
    }
    assert_eq!(
        PlannerKind::from_name("default"),
        Some(PlannerKind::Fallback)
    );
    assert_eq!(PlannerKind::from_name("astar"), None);
}

#[test]
fn partial_config_keeps_defaults() {
    let cfg = Config::from_toml("planner = \"paper\"\n[window]\nwidth = 21\n").unwrap();
    assert_eq!(cfg.planner, PlannerKind::Paper);
    assert_eq!(cfg.window.width, 21);
    assert_eq!(cfg.window.height, 8);
    assert_eq!(cfg.robot, Config::default().robot);
}

#[test]
fn a_fuzzy_controller_given_in_part_keeps_the_default_controller_s_other_parts() {
    let d = Config::default().fuzzy;
    // The resolution alone (refused for a missing `phi`).
    let cfg = Config::from_toml("[fuzzy.heading]\nresolution = 301\n").unwrap();
    assert_eq!(cfg.fuzzy.heading.resolution, 301);
    assert_eq!(
        (&cfg.fuzzy.heading.phi, &cfg.fuzzy.heading.rules),
        (&d.heading.phi, &d.heading.rules)
    );
    assert_eq!(cfg.fuzzy.speed, d.speed);
    // A whole variable, the rules and the other variables the default's.
    let text = "[fuzzy.speed.output]\nmin = 0.0\nmax = 1.0\n\
        [[fuzzy.speed.output.terms]]\nname = \"Z\"\ntri = [0.0, 0.0, 0.25]\n\
        [[fuzzy.speed.output.terms]]\nname = \"S\"\ntri = [0.0, 0.25, 0.5]\n\
        [[fuzzy.speed.output.terms]]\nname = \"M\"\ntri = [0.25, 0.5, 0.75]\n\
        [[fuzzy.speed.output.terms]]\nname = \"B\"\ntri = [0.5, 0.75, 1.0]\n\
        [[fuzzy.speed.output.terms]]\nname = \"VB\"\ntri = [0.75, 1.0, 1.0]\n";
    let cfg = Config::from_toml(text).unwrap();
    assert_eq!(cfg.fuzzy.speed.output.max, 1.0);
    assert_eq!(
        (&cfg.fuzzy.speed.prev, &cfg.fuzzy.speed.rules),
        (&d.speed.prev, &d.speed.rules)
    );
    cfg.validate().unwrap();
    // A variable is given whole; a misspelt part is named.
    let e = Config::from_toml("[fuzzy.heading.phi]\nmin = -1.0\n").unwrap_err();
    assert!(e.to_string().contains("missing field `max`"), "{e}");
    let e = Config::from_toml("[fuzzy.heading]\nresolutoin = 301\n").unwrap_err();
    assert!(e.to_string().contains("unknown field `resolutoin`"), "{e}");
    let e = Config::from_toml("[fuzzy]\nheadin = 1\n").unwrap_err();
    assert!(e.to_string().contains("unknown field `headin`"), "{e}");
}

#[test]
fn config_errors_name_the_key() {
    let cases = [
        ("[robot]\nwheel_bas = 0.4\n", "wheel_bas"),
        ("[window]\nrobot_behind = 9\n", "window.robot_behind"),
        ("[robot]\nradius = -1.0\n", "robot.radius"),
        ("[cost]\nrobot_radius = 0.3\n", "robot_radius"),
        ("planner = \"astar\"\n", "astar"),
        ("[traps]\nstall_time = 0\n", "traps.stall_time"),
        ("[heading]\nn_samples = 1\n", "heading.n_samples"),
        ("[safety]\ncreep_speed = 0.9\n", "safety.creep_speed"),
        ("[traps]\nplan_margin = 257\n", "traps.plan_margin"),
        // A beam of a half-plane or wider: the map would take none of its readings.
        ("[sonar]\nfov = 3.1416\n", "sonar.fov"),
        ("[sonar]\nfov = 0.0\n", "sonar.fov"),
        // Limits that keep a step's work bounded (a range of 1e5 m or a speed of 1e6 m/s hung
        // the simulation), a ring with no sonar, and bells wider than the stamp kernel.
        ("[sonar]\nmax_range = 1e5\n", "sonar.max_range"),
        ("[robot]\nmax_wheel_speed = 1e6\n", "robot.max_wheel_speed"),
        // A robot that cannot turn (it drove until trapped), or wider than a room.
        ("[robot]\nwheel_base = 1e300\n", "robot.wheel_base"),
        ("[robot]\nradius = 11.0\n", "robot.radius"),
        ("[sonar]\nmounts = []\n", "sonar.mounts"),
        ("[window]\nwidth = 513\n", "window.width"),
        ("[cost]\nbell_amplitude = 1e20\n", "bell_amplitude"),
        (
            "[[sonar.mounts]]\nangle = 0.0\nx = 1e300\ny = 0.0\n",
            "sonar.mounts[0]",
        ),
        ("[cost]\nbell_radius = 13.0\n", "bell_radius"),
    ];
    for (text, key) in cases {
        let err = Config::from_toml(text).expect_err(text);
        let msg = err.to_string();
        assert!(msg.contains(key), "{text:?}: {msg}");
        assert!(matches!(
            err,
            ConfigError::Parse(_) | ConfigError::Invalid(_)
        ));
    }
}

#[test]
fn invalid_ranges_are_ignored_and_reported_once() {
    let cfg = Config::default();
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let mut ranges = no_echo(&cfg);
    ranges[0] = f64::NAN;
    ranges[3] = -1.0;
    ranges[5] = f64::INFINITY;
    ranges[7] = f64::NEG_INFINITY;
    let pose = Pose::new(1.0, 1.0, 0.0);
    let out = step(&mut nav, pose, (5.0, 1.0), &ranges);
    assert_eq!(out.invalid_readings, 4);
    assert_eq!(out.newly_invalid, (1 << 0) | (1 << 3) | (1 << 5) | (1 << 7));
    assert!(out.left.is_finite() && out.right.is_finite());
    assert!(
        nav.map().bounds().is_some(),
        "the valid readings were integrated"
    );
    let out = step(&mut nav, pose, (5.0, 1.0), &ranges);
    assert_eq!(out.invalid_readings, 4);
    assert_eq!(out.newly_invalid, 0, "each sonar is reported once");
    // The invalid readings marked nothing: the same as a navigator that never saw them.
    let mut clean = Navigator::new(cfg.clone()).unwrap();
    let mut valid = no_echo(&cfg);
    for i in [0, 3, 5, 7] {
        valid[i] = f64::NAN;
    }
    step(&mut clean, pose, (5.0, 1.0), &valid);
    step(&mut clean, pose, (5.0, 1.0), &valid);
    assert_eq!(clean.map(), nav.map());
}

#[test]
fn non_finite_pose_stops_the_wheels() {
    let cfg = Config::default();
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let ranges = no_echo(&cfg);
    let moving = step(&mut nav, Pose::new(1.0, 1.0, 0.0), (5.0, 1.0), &ranges);
    assert!(moving.left > 0.0 || moving.right > 0.0, "{moving:?}");
    for bad in [
        Pose::new(f64::NAN, 1.0, 0.0),
        Pose::new(1.0, 1.0, f64::INFINITY),
    ] {
        let out = step(&mut nav, bad, (5.0, 1.0), &ranges);
        assert!(out.invalid_pose);
        assert_eq!((out.left, out.right), (0.0, 0.0));
    }
    let out = nav.step(
        &NavInputs {
            pose: Pose::new(1.0, 1.0, 0.0),
            goal: Some((f64::NAN, 0.0)),
            ranges: &ranges,
        },
        0.02,
    );
    assert_eq!(out.state, NavState::Idle);
    assert_eq!((out.left, out.right), (0.0, 0.0));
}

#[test]
fn drives_toward_a_goal_on_either_side() {
    let cfg = Config::default();
    let ranges = no_echo(&cfg);
    let pose = Pose::new(1.0, 1.0, 0.0);
    for (goal, left_turn) in [
        ((1.0, 5.0), true),
        ((1.0, -3.0), false),
        ((5.0, 3.0), true),
        ((5.0, -1.0), false),
    ] {
        let mut nav = Navigator::new(cfg.clone()).unwrap();
        let out = step(&mut nav, pose, goal, &ranges);
        assert_eq!(out.state, NavState::Navigating);
        assert_eq!(out.phi > 0.0, left_turn, "goal {goal:?}: phi {}", out.phi);
        assert_eq!(out.right > out.left, left_turn, "goal {goal:?}: {out:?}");
        assert!(out.local_goal.is_some());
    }
    // Straight ahead: no turn.
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let out = step(&mut nav, Pose::new(0.1, 0.1, 0.0), (8.1, 0.1), &ranges);
    assert_eq!(out.phi, 0.0);
    assert_eq!(out.left, out.right);
    assert!(out.speed > 0.0);
}

#[test]
fn reached_stops_and_stays_until_the_goal_changes() {
    let cfg = Config::default();
    let ranges = no_echo(&cfg);
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let out = step(&mut nav, Pose::new(1.0, 1.0, 0.0), (1.1, 1.05), &ranges);
    assert_eq!(out.state, NavState::Reached);
    assert_eq!((out.left, out.right), (0.0, 0.0));
    let out = step(&mut nav, Pose::new(2.0, 1.0, 0.0), (1.1, 1.05), &ranges);
    assert_eq!(out.state, NavState::Reached);
    let out = step(&mut nav, Pose::new(2.0, 1.0, 0.0), (4.0, 1.0), &ranges);
    assert_eq!(out.state, NavState::Navigating);
}

/// A scripted run: the robot turning on the spot with changing echoes, a goal change midway.
fn scripted(nav: &mut Navigator, from: usize, to: usize) -> Vec<NavOutputs> {
    let n = nav.config().sonar.mounts.len();
    (from..to)
        .map(|k| {
            let t = k as f64 * 0.02;
            let pose = Pose::new(
                1.0 + 0.01 * k as f64,
                1.0 + 0.004 * k as f64,
                0.3 * models::fmath::sin(t * 0.7),
            );
            let ranges: Vec<f64> = (0..n)
                .map(|i| 0.4 + ((i * 7 + k) % 23) as f64 * 0.12)
                .collect();
            let goal = if k < 150 { (6.0, 2.0) } else { (0.0, 5.0) };
            nav.step(
                &NavInputs {
                    pose,
                    goal: Some(goal),
                    ranges: &ranges,
                },
                0.02,
            )
        })
        .collect()
}

fn bits(v: &[NavOutputs]) -> Vec<[u64; 4]> {
    v.iter()
        .map(|o| {
            [
                o.left.to_bits(),
                o.right.to_bits(),
                o.phi.to_bits(),
                o.speed.to_bits(),
            ]
        })
        .collect()
}

#[test]
fn same_inputs_same_outputs_bit_for_bit() {
    let mut a = Navigator::new(Config::default()).unwrap();
    let mut b = Navigator::new(Config::default()).unwrap();
    let ra = scripted(&mut a, 0, 300);
    let rb = scripted(&mut b, 0, 300);
    assert_eq!(bits(&ra), bits(&rb));
    assert_eq!(ra, rb);
    assert!(
        ra.iter().any(|o| o.left != o.right),
        "the script exercises turns"
    );
}

#[test]
fn snapshot_restored_elsewhere_continues_identically() {
    let mut a = Navigator::new(Config::default()).unwrap();
    scripted(&mut a, 0, 120);
    let json = serde_json::to_string(&a.snapshot()).unwrap();
    let clone = a.clone();
    let rest_a = scripted(&mut a, 120, 300);
    let mut b = Navigator::restore(serde_json::from_str(&json).unwrap()).unwrap();
    let rest_b = scripted(&mut b, 120, 300);
    assert_eq!(bits(&rest_a), bits(&rest_b));
    let mut c = clone;
    assert_eq!(bits(&scripted(&mut c, 120, 300)), bits(&rest_a));
    // Reset forgets everything.
    b.reset();
    let mut fresh = Navigator::new(Config::default()).unwrap();
    assert_eq!(
        bits(&scripted(&mut b, 0, 50)),
        bits(&scripted(&mut fresh, 0, 50))
    );
}

#[test]
fn a_snapshot_that_does_not_hold_together_is_refused() {
    let mut nav = Navigator::new(Config::default()).unwrap();
    scripted(&mut nav, 0, 120);
    let good = serde_json::to_value(nav.snapshot()).unwrap();
    assert!(Navigator::restore(serde_json::from_value(good.clone()).unwrap()).is_ok());
    let cells = good["map"]["cells"].as_array().unwrap().len();
    assert!(cells > 0, "the script maps something");
    type Edit = fn(&mut serde_json::Value);
    let edits: [(&str, Edit); 9] = [
        ("cells cut short", |s| {
            s["map"]["cells"].as_array_mut().unwrap().truncate(10)
        }),
        ("width grown", |s| s["map"]["width"] = 1_000_000.into()),
        ("negative width", |s| s["map"]["width"] = (-5).into()),
        ("origin at the end of i64", |s| {
            s["map"]["ix0"] = i64::MIN.into()
        }),
        ("log-odds beyond the clamp", |s| {
            s["map"]["cells"][0] = 1e9.into()
        }),
        ("touched cells outside", |s| {
            s["map"]["touched"]["ix_max"] = i64::MAX.into()
        }),
        ("time not finite", |s| {
            s["memory"]["time"] = serde_json::Value::Null
        }),
        ("goal not finite", |s| {
            s["memory"]["goal"] = serde_json::json!([1.0, null])
        }),
        ("plan without its potentials", |s| {
            s["memory"]["plan"] = serde_json::json!({
                "rect": {"ix0": 0, "iy0": 0, "width": 40, "height": 40},
                "potential": [0.0, 1.0],
                "path": []
            })
        }),
    ];
    for (what, edit) in edits {
        let mut snap = good.clone();
        edit(&mut snap);
        // JSON null reads back as NaN for a float.
        let restored = serde_json::from_value(snap)
            .map_err(|e| e.to_string())
            .and_then(|s| Navigator::restore(s).map_err(|e| e.to_string()));
        let e = restored.err().unwrap_or_else(|| panic!("{what}: accepted"));
        assert!(
            e.contains("corrupt") || e.contains("invalid"),
            "{what}: {e}"
        );
    }
}

#[test]
fn goal_inside_a_seen_obstacle_is_a_trap() {
    let cfg = Config::default();
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    // A wall 1 m ahead seen by the front sonar, with the goal in it.
    let mut ranges = no_echo(&cfg);
    ranges[0] = 1.0 - 0.2;
    let pose = Pose::new(1.1, 1.1, 0.0);
    let goal = (2.1, 1.1);
    let mut last = None;
    for _ in 0..200 {
        let out = step(&mut nav, pose, goal, &ranges);
        last = Some(out.state);
        if matches!(out.state, NavState::Trapped(_)) {
            assert_eq!((out.left, out.right), (0.0, 0.0));
            break;
        }
    }
    assert_eq!(last, Some(NavState::Trapped(TrapReason::GoalBlocked)));
}

#[test]
fn mix_keeps_the_turn() {
    let close =
        |a: (f64, f64), b: (f64, f64)| (a.0 - b.0).abs() < 1e-12 && (a.1 - b.1).abs() < 1e-12;
    assert!(close(mix(0.3, 0.1, 0.5), (0.2, 0.4)));
    // Too fast: the average gives way, the difference stays.
    let (l, r) = mix(0.5, 0.2, 0.5);
    assert!((r - l - 0.4).abs() < 1e-12 && r <= 0.5 + 1e-12, "{l} {r}");
    // Even the turn alone is too much: clamp it.
    assert!(close(mix(0.3, 0.9, 0.5), (-0.5, 0.5)));
    assert!(close(mix(0.0, -0.2, 0.5), (0.2, -0.2)));
    // Unsure: both wheels stop, whichever input is not a number.
    for (v, dw, max) in [
        (f64::NAN, 0.1, 0.5),
        (0.1, f64::NAN, 0.5),
        (f64::INFINITY, 0.0, 0.5),
        (0.1, 0.1, f64::NAN),
        (0.1, 0.1, -1.0),
    ] {
        assert_eq!(mix(v, dw, max), (0.0, 0.0), "{v} {dw} {max}");
    }
}

#[test]
fn a_reading_left_out_of_the_fresh_mask_is_not_integrated_again() {
    let cfg = Config::default();
    let pose = Pose::new(1.1, 1.1, 0.0);
    let goal = (4.1, 3.1);
    let mut ranges = no_echo(&cfg);
    ranges[0] = 0.8;
    let inputs = |r| NavInputs {
        pose,
        goal: Some(goal),
        ranges: r,
    };
    // The reading once, then steps that only repeat it as not fresh…
    let mut once = Navigator::new(cfg.clone()).unwrap();
    once.step_with_fresh(&inputs(&ranges), u64::MAX, 0.02);
    // …the same reading once, then steps with no readings at all…
    let mut missing = Navigator::new(cfg.clone()).unwrap();
    missing.step(&inputs(&ranges), 0.02);
    // …and the reading integrated at every step.
    let mut every = Navigator::new(cfg.clone()).unwrap();
    every.step(&inputs(&ranges), 0.02);
    for _ in 0..20 {
        once.step_with_fresh(&inputs(&ranges), 0, 0.02);
        missing.step(&inputs(&[]), 0.02);
        every.step_with_fresh(&inputs(&ranges), u64::MAX, 0.02);
    }
    let b = every.map().bounds().expect("a map");
    let (mut same, mut differ) = (true, false);
    for ix in b.ix_min..=b.ix_max {
        for iy in b.iy_min..=b.iy_max {
            let o = once.map().log_odds(ix, iy);
            same &= o.to_bits() == missing.map().log_odds(ix, iy).to_bits();
            differ |= o != every.map().log_odds(ix, iy);
        }
    }
    assert!(same, "a reading outside the mask changed the map");
    assert!(
        differ,
        "integrating the reading every step should strengthen the map"
    );
}

#[test]
fn reused_window_potentials_give_what_fresh_ones_give() {
    // A navigator keeps its window's potentials while the window's costs and sources stay the
    // same (about half the steps of this run); a clone starts with none. Stepping a clone
    // taken before every step of a whole `paper` run must give the same outputs, bit for bit.
    let world = models::plant::world::World::builtin("paper", 0).unwrap();
    let cfg = Config::default();
    let mut frames = Vec::new();
    models::sim::run(
        &world,
        &cfg,
        &models::sim::plant_for(&cfg),
        &models::sim::SimParams::default(),
        |r| frames.push((r.believed_pose, r.ranges.to_vec())),
    )
    .unwrap();
    let mut nav = Navigator::new(cfg).unwrap();
    for (pose, ranges) in &frames {
        let mut cold = nav.clone();
        let warm = step(&mut nav, *pose, world.goal, ranges);
        let fresh = step(&mut cold, *pose, world.goal, ranges);
        assert_eq!(bits(&[warm]), bits(&[fresh]));
        assert_eq!(warm, fresh);
        assert_eq!(nav.last_window(), cold.last_window());
    }
    assert_eq!(nav.state(), NavState::Reached);
}

#[test]
fn large_windows_on_two_threads_give_what_one_thread_gives() {
    // A 41 × 31 window over a whole `paper` run and over the fallback's u-trap run: computed
    // with VA and VB on two threads (VB from a guessed local goal, again when the guess was
    // wrong), and on one.
    for (name, planner) in [
        ("paper", PlannerKind::Fallback),
        ("u-trap", PlannerKind::Fallback),
    ] {
        let world = models::plant::world::World::builtin(name, 0).unwrap();
        let mut cfg = Config {
            planner,
            ..Config::default()
        };
        cfg.window.width = 41;
        cfg.window.height = 31;
        cfg.window.robot_across = 20;
        cfg.window.robot_behind = 8;
        let run = |parallel_min_cells: usize| {
            let mut cfg = cfg.clone();
            cfg.window.parallel_min_cells = parallel_min_cells;
            let mut outs = Vec::new();
            let (out, _) = models::sim::run(
                &world,
                &cfg,
                &models::sim::plant_for(&cfg),
                &models::sim::SimParams::default(),
                |r| outs.push((r.nav, r.navigator.last_window().map(|(_, v)| v.to_vec()))),
            )
            .unwrap();
            (out, outs)
        };
        let (one, one_steps) = run(0);
        let (two, two_steps) = run(1);
        assert!(one_steps.len() > 100, "{name}: {one:?}");
        if name == "u-trap" {
            assert!(
                one_steps.iter().any(|s| s.0.fallback),
                "the fallback's local goals"
            );
        }
        assert_eq!(one, two, "{name}");
        for (k, (a, b)) in one_steps.iter().zip(&two_steps).enumerate() {
            assert_eq!(bits(&[a.0]), bits(&[b.0]), "{name}: step {k}");
            let same_v = match (&a.1, &b.1) {
                (Some(x), Some(y)) => x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()),
                (x, y) => x.is_none() && y.is_none(),
            };
            assert!(same_v, "{name}: V differs at step {k}");
        }
    }
}

#[test]
fn a_robot_standing_in_a_cell_marked_as_obstacle_still_drives() {
    // Echoes straight ahead mark the cell 1.2 m in front of the robot; then the robot is in
    // that cell (as after a dead-reckoning correction, or a wall echo spread over a wide beam).
    // The robot is there, so its cell cannot block it: it must still get a local goal and move.
    let cfg = Config::default();
    let n = cfg.sonar.mounts.len();
    let front = front_sonar(&cfg);
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let mut ranges = no_echo(&cfg);
    ranges[front] = 1.0;
    for _ in 0..40 {
        step(&mut nav, Pose::new(0.1, 0.1, 0.0), (4.1, 0.1), &ranges);
    }
    let (cx, cy) = (0.1 + cfg.sonar.mounts[front].x + 1.0, 0.1);
    let (ix, iy) = models::grid::cell_of_point(cx, cy, cfg.grid.cell_size);
    assert!(
        nav.map().is_obstacle(ix, iy),
        "the echo marked the robot's cell-to-be"
    );
    let clear = vec![cfg.sonar.max_range; n];
    let outs: Vec<NavOutputs> = (0..10)
        .map(|_| step(&mut nav, Pose::new(cx, cy, 0.0), (4.1, 0.1), &clear))
        .collect();
    assert!(
        outs.iter().all(|o| o.state == NavState::Navigating),
        "{outs:?}"
    );
    assert!(outs.iter().all(|o| o.local_goal.is_some()), "{outs:?}");
    assert!(
        outs.iter().any(|o| o.left > 0.0 && o.right > 0.0),
        "{outs:?}"
    );
}

#[test]
fn held_by_an_obstacle_in_front_the_robot_turns_in_place_one_way() {
    // An echo nearer than the stop distance straight ahead, the goal beyond it: no forward
    // speed, a turn in place of at least `safety.held_turn`, always the same way while held.
    let cfg = Config::default();
    let front = front_sonar(&cfg);
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let mut ranges = no_echo(&cfg);
    ranges[front] = 0.05;
    let min_turn = cfg.safety.held_turn * cfg.robot.max_wheel_speed;
    let outs: Vec<NavOutputs> = (0..30)
        .map(|k| {
            // The robot turns a little each step, as it would.
            let theta = 0.01 * k as f64;
            step(&mut nav, Pose::new(1.0, 1.0, theta), (4.0, 1.0), &ranges)
        })
        .collect();
    for o in &outs[1..] {
        assert_eq!(o.speed, 0.0, "{o:?}");
        assert!(o.delta_omega.abs() >= min_turn - 1e-12, "{o:?}");
        assert!((o.left + o.right).abs() < 1e-12, "in place: {o:?}");
    }
    let sign = outs[1].delta_omega.signum();
    assert!(
        outs[1..].iter().all(|o| o.delta_omega.signum() == sign),
        "{outs:?}"
    );
}

/// A navigator whose map holds exactly `obstacles` (global cells) in a free 11 × 11 patch
/// around cell (0, 0), as if the sonar had seen them, through its snapshot.
fn navigator_with_map(cfg: &Config, obstacles: &[(i64, i64)]) -> Navigator {
    let nav = Navigator::new(cfg.clone()).unwrap();
    let mut snap = serde_json::to_value(nav.snapshot()).unwrap();
    let (lo, side) = (-5i64, 11i64);
    let cells: Vec<f32> = (0..side * side)
        .map(|i| {
            let (ix, iy) = (lo + i % side, lo + i / side);
            if obstacles.contains(&(ix, iy)) {
                cfg.grid.log_odds_max as f32
            } else {
                cfg.grid.log_odds_min as f32
            }
        })
        .collect();
    let map = &mut snap["map"];
    map["ix0"] = lo.into();
    map["iy0"] = lo.into();
    map["width"] = side.into();
    map["height"] = side.into();
    map["cells"] = serde_json::to_value(cells).unwrap();
    map["touched"] = serde_json::json!({
        "ix_min": lo, "iy_min": lo, "ix_max": lo + side - 1, "iy_max": lo + side - 1
    });
    // JSON has no infinities; the first goal resets these two anyway.
    snap["memory"]["best_progress"] = 0.0.into();
    snap["memory"]["last_plan_time"] = 0.0.into();
    Navigator::restore(serde_json::from_value(snap).unwrap()).unwrap()
}

#[test]
fn a_robot_whose_free_cell_the_inflations_close_in_still_drives() {
    // Four obstacle cells in a pinwheel around the robot's cell: none touches it, but their
    // inflations cover its four side neighbours, so no move leaves it over traversable cells.
    // It must still get a local goal and move (leaving through the inflation), not stand still
    // for good with the same map in front of it.
    let cfg = Config::default();
    let mut nav = navigator_with_map(&cfg, &[(2, 1), (-2, -1), (1, 2), (-1, -2)]);
    assert!(!nav.map().is_obstacle(0, 0));
    let clear = no_echo(&cfg);
    let outs: Vec<NavOutputs> = (0..20)
        .map(|_| {
            // No reading is integrated (the map stays as drawn); none limits the speed.
            nav.step_with_fresh(
                &NavInputs {
                    pose: Pose::new(0.1, 0.1, 0.0),
                    goal: Some((2.1, 0.1)),
                    ranges: &clear,
                },
                0,
                0.02,
            )
        })
        .collect();
    assert!(outs.iter().all(|o| o.local_goal.is_some()), "{outs:?}");
    assert!(
        outs.iter().all(|o| o.left != 0.0 || o.right != 0.0),
        "{outs:?}"
    );
}

#[test]
fn short_of_the_stop_distance_the_robot_still_creeps_forward() {
    // An echo straight ahead just beyond the stop distance, the goal beyond it: the linear cap
    // alone would allow 5 mm/s (the robot would take ever longer to come nearer); the cap stays
    // at `safety.creep_speed`, so the robot reaches the stop distance and turns away there.
    let cfg = Config::default();
    let front = front_sonar(&cfg);
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let mut ranges = no_echo(&cfg);
    ranges[front] = cfg.safety.stop_distance + 0.005;
    let outs: Vec<NavOutputs> = (0..10)
        .map(|_| step(&mut nav, Pose::new(1.0, 1.0, 0.0), (4.0, 1.0), &ranges))
        .collect();
    for o in &outs[1..] {
        assert!(o.speed >= cfg.safety.creep_speed - 1e-12, "{o:?}");
        assert!(o.speed <= cfg.safety.creep_speed + 1e-12, "{o:?}");
    }
    // Nearer than the stop distance, nothing moves forward.
    ranges[front] = cfg.safety.stop_distance - 0.005;
    let o = step(&mut nav, Pose::new(1.0, 1.0, 0.0), (4.0, 1.0), &ranges);
    assert_eq!(o.speed, 0.0, "{o:?}");
}

#[test]
fn a_goal_beyond_the_maps_limit_is_out_of_reach_and_stops_the_wheels() {
    let cfg = Config::default();
    let limit = cfg.grid.max_side_cells as f64 * cfg.grid.cell_size;
    let ranges = no_echo(&cfg);
    let pose = Pose::new(1.0, 1.0, 0.0);
    // Far beyond the map's limit, as a mistyped or wrong-frame goal would be: no whole-map
    // rectangle is laid out for it (it would not fit in memory), the robot stops and says why.
    for goal in [(1.0 + 1.5 * limit, 1.0), (1.0, -1e9), (1e308, 1e308)] {
        let mut nav = Navigator::new(cfg.clone()).unwrap();
        let out = step(&mut nav, pose, goal, &ranges);
        assert_eq!(
            out.state,
            NavState::Trapped(TrapReason::OutOfReach),
            "{goal:?}"
        );
        assert_eq!((out.left, out.right), (0.0, 0.0));
        // A new goal within reach is taken up again.
        let out = step(&mut nav, pose, (3.0, 1.0), &ranges);
        assert_eq!(out.state, NavState::Navigating, "after {goal:?}");
        assert!(out.left > 0.0 && out.right > 0.0);
    }
    // Far, but within the limit: driven toward as before.
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let out = step(&mut nav, pose, (1.0 + 0.9 * limit, 1.0), &ranges);
    assert_eq!(out.state, NavState::Navigating);
    // A pose far from the map the robot has built counts too: the span includes the map.
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    step(&mut nav, pose, (3.0, 1.0), &ranges);
    let far = Pose::new(1e12, 1.0, 0.0);
    let out = step(&mut nav, far, (1e12 + 2.0, 1.0), &ranges);
    assert_eq!(out.state, NavState::Trapped(TrapReason::OutOfReach));
    // So does a robot and goal together at the far end of the coordinates, with no map yet
    // (its readings there are refused): no cell arithmetic may overflow.
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    let out = step(&mut nav, Pose::new(1e300, 0.0, 0.0), (1e300, 1.0), &ranges);
    assert_eq!(out.state, NavState::Trapped(TrapReason::OutOfReach));
}

/// A value as a faulty source may send it: ordinary most of the time, else NaN, ±∞ or huge.
fn faulty(rng: &mut models::rng::Rng, ordinary: f64) -> f64 {
    match rng.below(40) {
        0 => f64::NAN,
        1 => f64::INFINITY,
        2 => f64::NEG_INFINITY,
        3 => [1e308, -1e308, 1e12, -5e-324][rng.below(4) as usize],
        _ => ordinary,
    }
}

#[test]
fn random_and_faulty_inputs_give_bounded_wheel_speeds_and_repeat_exactly() {
    for planner in [PlannerKind::Fallback, PlannerKind::Paper, PlannerKind::Vff] {
        let cfg = Config {
            planner,
            ..Config::default()
        };
        let vmax = cfg.robot.max_wheel_speed;
        for seed in 0..12u64 {
            let mut rng = models::rng::Rng::new(0x5EED + seed);
            // A wandering pose with jumps, goals that change, ranges with dropouts.
            let (mut x, mut y, mut th) = (2.0, 2.0, 0.0);
            let mut goal = (6.0, 5.0);
            let mut frames = Vec::new();
            for _ in 0..300 {
                x += rng.range(-0.02, 0.02);
                y += rng.range(-0.02, 0.02);
                th += rng.range(-0.1, 0.1);
                if rng.chance(0.01) {
                    goal = (rng.range(-20.0, 20.0), rng.range(-20.0, 20.0));
                }
                let pose = Pose::new(
                    faulty(&mut rng, x),
                    faulty(&mut rng, y),
                    faulty(&mut rng, th),
                );
                let g = (faulty(&mut rng, goal.0), faulty(&mut rng, goal.1));
                let ranges: Vec<f64> = (0..cfg.sonar.mounts.len())
                    .map(|_| {
                        let r = rng.range(0.0, cfg.sonar.max_range * 1.2);
                        faulty(&mut rng, r)
                    })
                    .collect();
                frames.push((pose, g, ranges));
            }
            let run = || {
                let mut nav = Navigator::new(cfg.clone()).unwrap();
                frames
                    .iter()
                    .map(|(pose, g, ranges)| step(&mut nav, *pose, *g, ranges))
                    .collect::<Vec<_>>()
            };
            let outs = run();
            for (k, (out, (pose, _, _))) in outs.iter().zip(&frames).enumerate() {
                let at = format!("{planner:?} seed {seed} step {k}: {out:?}");
                for v in [out.left, out.right, out.phi, out.speed, out.delta_omega] {
                    assert!(v.is_finite(), "{at}");
                }
                assert!(
                    out.left.abs() <= vmax + 1e-9 && out.right.abs() <= vmax + 1e-9,
                    "{at}"
                );
                if !pose.is_finite() {
                    assert!(
                        out.invalid_pose && out.left == 0.0 && out.right == 0.0,
                        "{at}"
                    );
                }
                if matches!(
                    out.state,
                    NavState::Idle | NavState::Reached | NavState::Trapped(_)
                ) {
                    assert!(out.left == 0.0 && out.right == 0.0, "{at}");
                }
            }
            let bits = |o: &NavOutputs| [o.left.to_bits(), o.right.to_bits(), o.phi.to_bits()];
            let again = run();
            assert!(
                outs.iter()
                    .zip(&again)
                    .all(|(a, b)| bits(a) == bits(b) && a.state == b.state),
                "{planner:?} seed {seed}: the same inputs gave other outputs"
            );
        }
    }
}
