//! The closed loop in simulation: the worlds a newcomer runs, the traps, determinism.

use models::config::{Config, PlannerKind};
use models::plant::world::World;
use models::sim::{plant_for, run, SimOutcome, SimParams};

fn sim(world: &World, planner: PlannerKind) -> SimOutcome {
    let cfg = Config {
        planner,
        ..Config::default()
    };
    let (out, _) = run(world, &cfg, &plant_for(&cfg), &SimParams::default(), |_| {}).unwrap();
    out
}

fn assert_reached(out: &SimOutcome) {
    assert!(
        out.reached && !out.collided,
        "{}: reached {} collided {} trapped {:?} after {:.1} s, {:.2} m from the goal",
        out.world,
        out.reached,
        out.collided,
        out.trap_reason,
        out.time_s,
        out.final_goal_distance_m
    );
}

#[test]
fn paper_world_is_reached() {
    let out = sim(&World::builtin("paper", 0).unwrap(), PlannerKind::Fallback);
    assert_reached(&out);
    assert!(out.min_clearance_m > 0.0);
}

#[test]
fn corridor_with_doorway_is_reached() {
    assert_reached(&sim(
        &World::builtin("corridor", 0).unwrap(),
        PlannerKind::Fallback,
    ));
}

#[test]
fn narrow_gap_is_reached() {
    // One 0.8 m gap (twice the robot's diameter) in a wall across the room.
    assert_reached(&sim(
        &World::builtin("narrow-gap", 0).unwrap(),
        PlannerKind::Fallback,
    ));
}

#[test]
fn twenty_clutter_worlds_are_reached() {
    let mut failed = Vec::new();
    for seed in 1..=20 {
        let out = sim(&World::clutter(seed).unwrap(), PlannerKind::Fallback);
        if !out.reached || out.collided {
            failed.push((seed, out.collided, out.trap_reason.clone()));
        }
    }
    assert!(
        failed.is_empty(),
        "clutter seeds that failed (seed, collided, trap): {failed:?}"
    );
}

#[test]
fn u_trap_needs_the_fallback() {
    let world = World::builtin("u-trap", 0).unwrap();
    assert_reached(&sim(&world, PlannerKind::Fallback));
    let out = sim(&world, PlannerKind::Paper);
    assert!(out.trapped && !out.collided && !out.timed_out, "{out:?}");
    assert_eq!(out.trap_reason.as_deref(), Some("no_progress"));
}

#[test]
fn goal_inside_an_obstacle_ends_trapped_in_time() {
    let mut world = World::builtin("paper", 0).unwrap();
    // The centre of a blocked cell of the inner obstacles.
    let m = &world.map;
    let (w, h) = (m.blocked.width(), m.blocked.height());
    let inner = (0..w * h)
        .filter(|&i| m.blocked.data()[i])
        .map(|i| (i / w, i % w))
        .find(|&(r, c)| {
            r > 3 && c > 3 && r < h - 4 && c < w - 4 && {
                // Surrounded by blocked cells: well inside an obstacle.
                (0..9).all(|k| m.blocked.get(r + k / 3 - 1, c + k % 3 - 1) == Some(&true))
            }
        })
        .expect("the paper world has a thick obstacle");
    world.goal = m.cell_center(inner.0, inner.1);
    let out = sim(&world, PlannerKind::Fallback);
    assert!(out.trapped && !out.collided, "{out:?}");
    assert!(out.time_s < world.time_limit_s);
}

#[test]
fn enclosed_goal_ends_trapped_in_time() {
    use models::grid::{Grid, KnownMap, Placement};
    // A walled room with a closed ring of wall around the goal, free inside the ring.
    let (w, h) = (30usize, 30usize);
    let mut blocked = Grid::new(w, h, false);
    for r in 0..h {
        for c in 0..w {
            let border = r == 0 || c == 0 || r == h - 1 || c == w - 1;
            let ring = (18..=26).contains(&c)
                && (3..=11).contains(&r)
                && (c == 18 || c == 26 || r == 3 || r == 11);
            if border || ring {
                *blocked.get_mut(r, c).unwrap() = true;
            }
        }
    }
    let map = KnownMap {
        blocked,
        placement: Placement {
            cell_size: 0.2,
            origin_x: 0.0,
            origin_y: 0.0,
        },
    };
    let goal = map.cell_center(7, 22);
    let world = World {
        name: "enclosed".into(),
        map,
        start: models::geom::Pose::new(1.0, 1.0, 0.0),
        goal,
        goal_radius: 0.2,
        time_limit_s: 120.0,
    };
    for planner in [PlannerKind::Fallback, PlannerKind::Paper] {
        let out = sim(&world, planner);
        assert!(out.trapped && !out.collided, "{planner:?}: {out:?}");
        assert!(out.time_s < world.time_limit_s);
    }
}

#[test]
fn same_seed_same_run() {
    let world = World::clutter(7).unwrap();
    let cfg = Config::default();
    let mut plant = plant_for(&cfg);
    plant.noise.seed = 11;
    plant.noise.encoder.noise_per_sqrt_m = 0.002;
    plant.noise.sonar.range_std = 0.02;
    plant.noise.sonar.dropout_probability = 0.02;
    let record = || {
        let mut log = Vec::new();
        let (out, _) = run(&world, &cfg, &plant, &SimParams::default(), |r| {
            log.push([
                r.true_pose.x.to_bits(),
                r.believed_pose.y.to_bits(),
                r.nav.left.to_bits(),
                r.nav.right.to_bits(),
            ]);
        })
        .unwrap();
        (out, log)
    };
    let (a, la) = record();
    let (b, lb) = record();
    assert_eq!(la, lb);
    assert_eq!(a, b);
    assert!(
        a.final_odometry_error_m > 0.0,
        "the encoder noise made dead reckoning drift"
    );
}

/// The paper world driven with the navigator's speed capped at `limit` (none: `None`), by each
/// planner: whether it reached the goal without a collision, in how many steps, and the fastest
/// average wheel speed it commanded.
fn capped_run(planner: PlannerKind, limit: Option<f64>) -> (bool, u32, f64) {
    use models::navigator::{NavInputs, NavState, Navigator};
    use models::odometry::Odometry;
    use models::plant::Plant;
    let world = World::builtin("paper", 0).unwrap();
    let cfg = Config {
        planner,
        ..Config::default()
    };
    let mut nav = Navigator::new(cfg.clone()).unwrap();
    nav.set_speed_limit(limit).unwrap();
    let mut plant = Plant::in_world(plant_for(&cfg), &world).unwrap();
    let mut odo = Odometry::new(world.start, cfg.robot.wheel_base);
    let (l, r) = plant.wheel_distances();
    odo.update(l, r);
    let mut fastest = 0.0f64;
    for k in 1..=6000 {
        let ranges = plant.sonar_ranges().to_vec();
        let out = nav.step(
            &NavInputs {
                pose: odo.pose(),
                goal: Some(world.goal),
                ranges: &ranges,
            },
            0.02,
        );
        fastest = fastest.max(0.5 * (out.left + out.right));
        plant.step(out.left, out.right, 0.02).unwrap();
        let (l, r) = plant.wheel_distances();
        odo.update(l, r);
        if plant.collided() {
            return (false, k, fastest);
        }
        if out.state == NavState::Reached {
            return (true, k, fastest);
        }
    }
    (false, 6000, fastest)
}

#[test]
fn a_speed_limit_caps_the_wheels_and_the_goal_is_still_reached() {
    // A ground station's change of speed: the average wheel speed stays within it, for every
    // planner, and the run takes longer for it.
    for planner in PlannerKind::ALL {
        let (free_reached, free_steps, free_fastest) = capped_run(planner, None);
        let (reached, steps, fastest) = capped_run(planner, Some(0.15));
        assert!(free_reached && reached, "{planner:?}");
        assert!(free_fastest > 0.2, "{planner:?}: {free_fastest}");
        assert!(fastest <= 0.15 + 1e-12, "{planner:?}: {fastest}");
        assert!(steps > free_steps, "{planner:?}: {steps} <= {free_steps}");
    }
}

#[test]
fn a_speed_limit_is_finite_and_positive() {
    let mut nav = models::navigator::Navigator::new(Config::default()).unwrap();
    assert_eq!(nav.speed_limit(), None);
    for bad in [0.0, -0.1, f64::NAN, f64::INFINITY] {
        let e = nav.set_speed_limit(Some(bad)).unwrap_err();
        assert!(e.contains("finite and positive"), "{e}");
        assert_eq!(nav.speed_limit(), None);
    }
    nav.set_speed_limit(Some(0.2)).unwrap();
    assert_eq!(nav.speed_limit(), Some(0.2));
    nav.set_speed_limit(None).unwrap();
    assert_eq!(nav.speed_limit(), None);
}
