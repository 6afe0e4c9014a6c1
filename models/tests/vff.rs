//! The VFF baseline in the closed loop: open space, the narrow-corridor oscillation, snapshots.

use models::config::{Config, PlannerKind};
use models::geom::Pose;
use models::grid::{Grid, KnownMap, Placement};
use models::navigator::{NavInputs, Navigator};
use models::plant::world::World;
use models::plant::Plant;
use models::sim::{plant_for, run, SimOutcome, SimParams};

fn vff_config() -> Config {
    Config {
        planner: PlannerKind::Vff,
        ..Config::default()
    }
}

/// A walled room of `w` × `h` cells of 0.2 m with the cells for which `blocked(i, j)` holds
/// (column i, row j from the bottom) blocked too.
fn room(w: usize, h: usize, blocked: impl Fn(usize, usize) -> bool) -> KnownMap {
    let mut g = Grid::new(w, h, false);
    for j in 0..h {
        for i in 0..w {
            if i == 0 || j == 0 || i == w - 1 || j == h - 1 || blocked(i, j) {
                *g.get_mut(h - 1 - j, i).unwrap() = true;
            }
        }
    }
    KnownMap {
        blocked: g,
        placement: Placement {
            cell_size: 0.2,
            origin_x: 0.0,
            origin_y: 0.0,
        },
    }
}

fn world(name: &str, map: KnownMap, start: Pose, goal: (f64, f64)) -> World {
    World {
        name: name.into(),
        map,
        start,
        goal,
        goal_radius: 0.2,
        time_limit_s: 120.0,
    }
}

fn sim_trace(w: &World, cfg: &Config) -> (SimOutcome, Vec<Pose>) {
    let mut trace = Vec::new();
    let (out, _) = run(w, cfg, &plant_for(cfg), &SimParams::default(), |r| {
        trace.push(r.true_pose)
    })
    .unwrap();
    (out, trace)
}

#[test]
fn vff_reaches_the_goal_in_open_space() {
    // 10 m × 10 m, empty: start in one corner, goal across the diagonal, 8.5 m away.
    let w = world(
        "open",
        room(50, 50, |_, _| false),
        Pose::new(2.0, 2.0, 0.0),
        (8.0, 8.0),
    );
    let (out, _) = sim_trace(&w, &vff_config());
    assert!(out.reached && !out.collided, "{out:?}");
    let straight = 6.0 * 2f64.sqrt();
    assert!(
        out.path_length_m < straight * 1.05,
        "path {:.2} m for {straight:.2} m straight",
        out.path_length_m
    );
}

/// Sign changes of the heading error about the corridor's axis, and its largest swing, while
/// the robot is well inside a corridor along x ∈ [x0, x1].
fn heading_oscillation(trace: &[Pose], x0: f64, x1: f64) -> (usize, f64) {
    let inside: Vec<f64> = trace
        .iter()
        .filter(|p| p.x > x0 && p.x < x1)
        .map(|p| p.theta)
        .collect();
    let mut changes = 0;
    let mut last_sign = 0.0;
    let mut swing: f64 = 0.0;
    for th in &inside {
        swing = swing.max(th.abs());
        // A sign counts only when the heading is off the axis by more than 1°.
        if th.abs() > 1f64.to_radians() {
            let s = th.signum();
            if last_sign != 0.0 && s != last_sign {
                changes += 1;
            }
            last_sign = s;
        }
    }
    (changes, swing)
}

#[test]
fn vff_oscillates_in_a_narrow_corridor() {
    // A 1 m corridor (2.5 robot diameters) from x = 3 m to x = 9 m; the robot enters it off its
    // axis. Koren and Borenstein (ICRA 1991, "Potential field methods and their
    // inherent limitations") describe the robot swinging between the two walls: every push
    // off one wall overshoots toward the other.
    let map = room(60, 15, |i, j| {
        (15..45).contains(&i) && !(6..=10).contains(&j)
    });
    let w = world("narrow", map, Pose::new(1.0, 1.2, 0.3), (11.0, 1.7));
    let (out, trace) = sim_trace(&w, &vff_config());
    let (changes, swing) = heading_oscillation(&trace, 4.0, 8.0);
    assert!(!out.collided, "{out:?}");
    assert!(
        changes >= 3 && swing > 5f64.to_radians(),
        "VFF: {changes} heading sign changes, swing {:.1}°",
        swing.to_degrees()
    );
    // The paper's window method goes down the same corridor without swinging.
    let (p_out, trace) = sim_trace(&w, &Config::default());
    assert!(p_out.reached, "{p_out:?}");
    let (p_changes, p_swing) = heading_oscillation(&trace, 4.0, 8.0);
    assert!(
        p_swing < swing && p_changes < changes,
        "paper: {p_changes} changes, {:.1}°; VFF: {changes}, {:.1}°",
        p_swing.to_degrees(),
        swing.to_degrees()
    );
}

#[test]
fn vff_snapshots_continue_bit_for_bit() {
    let w = World::builtin("paper", 0).unwrap();
    let cfg = vff_config();
    let mut plant = Plant::in_world(plant_for(&cfg), &w).unwrap();
    let mut nav = Navigator::new(cfg).unwrap();
    let mut frames = Vec::new();
    for _ in 0..300 {
        let ranges = plant.sonar_ranges().to_vec();
        let pose = plant.true_pose();
        let inp = NavInputs {
            pose,
            goal: Some(w.goal),
            ranges: &ranges,
        };
        let out = nav.step(&inp, 0.02);
        plant.step(out.left, out.right, 0.02).unwrap();
        frames.push((pose, ranges));
    }
    let mut copy = Navigator::restore(nav.snapshot()).unwrap();
    let mut moved = false;
    for (pose, ranges) in frames.iter().rev().take(100) {
        let inp = NavInputs {
            pose: *pose,
            goal: Some(w.goal),
            ranges,
        };
        let (a, b) = (nav.step(&inp, 0.02), copy.step(&inp, 0.02));
        assert_eq!(a, b);
        moved |= a.left != 0.0 || a.right != 0.0;
    }
    assert!(moved, "the VFF navigator never drove");
}
