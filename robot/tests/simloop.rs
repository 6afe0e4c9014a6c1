//! `robot sim`'s default loop: the designed worlds and seeded clutter driven through the robot's
//! runtime and the MAVLink codec in virtual time, as an operator's GUIDED goal.

use models::config::Config;
use models::plant::world::World;
use models::sim::{plant_for, SimOutcome};
use robot::params::RuntimeParams;

fn through_runtime(world: &World) -> SimOutcome {
    let cfg = Config::default();
    let (out, _) = robot::simloop::run(
        world,
        &cfg,
        &RuntimeParams::default(),
        &plant_for(&cfg),
        (None, None),
        |_| {},
    )
    .expect("a run");
    out
}

#[test]
fn designed_worlds_are_reached_through_the_runtime() {
    for name in ["paper", "corridor", "u-trap", "narrow-gap"] {
        let w = World::builtin(name, 0).unwrap();
        let out = through_runtime(&w);
        assert!(out.reached && !out.collided, "{name}: {out:?}");
        assert!(
            out.final_goal_distance_m <= w.goal_radius + 0.05,
            "{name}: {out:?}"
        );
    }
}

#[test]
fn runs_through_the_runtime_repeat_exactly() {
    let w = World::clutter(4).unwrap();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    let cfg = Config::default();
    let plant = plant_for(&cfg);
    let rt = RuntimeParams::default();
    for log in [&mut a, &mut b] {
        robot::simloop::run(&w, &cfg, &rt, &plant, (None, None), |r| {
            log.push((r.t, r.true_pose, r.nav.left, r.nav.right));
        })
        .unwrap();
    }
    assert!(a.len() > 100);
    assert_eq!(a, b);
}

#[test]
fn a_goal_inside_an_obstacle_ends_trapped_through_the_runtime() {
    let mut w = World::builtin("paper", 0).unwrap();
    let (x0, y0, x1, y1) = w.map.extent();
    // The first blocked cell's centre, away from the border walls.
    let s = w.map.placement.cell_size;
    let goal = (0..w.map.blocked.height())
        .flat_map(|r| (0..w.map.blocked.width()).map(move |c| (r, c)))
        .map(|(r, c)| {
            let h = w.map.blocked.height();
            (
                (r, c),
                (
                    w.map.placement.origin_x + (c as f64 + 0.5) * s,
                    w.map.placement.origin_y + ((h - 1 - r) as f64 + 0.5) * s,
                ),
            )
        })
        .find(|&((r, c), (x, y))| {
            *w.map.blocked.get(r, c).unwrap()
                && x > x0 + 1.0
                && x < x1 - 1.0
                && y > y0 + 1.0
                && y < y1 - 1.0
        })
        .map(|(_, p)| p)
        .expect("an inner obstacle");
    w.goal = goal;
    let out = through_runtime(&w);
    assert!(out.trapped && !out.reached && !out.collided, "{out:?}");
    assert!(out.time_s < w.time_limit_s, "{out:?}");
}
