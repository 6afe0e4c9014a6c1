//! Closed-form and behavioural checks of the whole AGV plant: motion, encoders, sonars, worlds.

use std::f64::consts::{FRAC_PI_2, PI};

use models::geom::{wrap_angle, Pose};
use models::grid::{Grid, KnownMap, Placement};
use models::plant::encoders::EncoderNoise;
use models::plant::kinematics::{arc, KinematicsParams};
use models::plant::sonar::{SonarLayout, SonarMount};
use models::plant::world::{disc_collides, is_reachable, World, DESIGN_ROBOT_RADIUS};
use models::plant::{NoiseParams, Plant, PlantConfig, PlantError, MAX_COLLISION_CHECKS};

const DT: f64 = 0.02;

fn barn(n: u32) -> &'static str {
    match n {
        0 => include_str!("../../tests/data/barn/world_0_arena.txt"),
        150 => include_str!("../../tests/data/barn/world_150_arena.txt"),
        _ => include_str!("../../tests/data/barn/world_299_arena.txt"),
    }
}

/// An open 20 m × 20 m room at 0.1 m cells; only the map edge (outside = blocked) bounds it.
fn open_room() -> KnownMap {
    KnownMap {
        blocked: Grid::new(200, 200, false),
        placement: Placement {
            cell_size: 0.1,
            origin_x: 0.0,
            origin_y: 0.0,
        },
    }
}

fn instant_config() -> PlantConfig {
    PlantConfig {
        kinematics: KinematicsParams {
            max_wheel_accel: f64::INFINITY,
            ..KinematicsParams::default()
        },
        ..PlantConfig::default()
    }
}

fn run(plant: &mut Plant, left: f64, right: f64, seconds: f64) {
    for _ in 0..(seconds / DT).round() as usize {
        plant.step(left, right, DT).unwrap();
    }
}

fn assert_pose(got: Pose, want: Pose, tol: f64) {
    let ok = (got.x - want.x).abs() < tol
        && (got.y - want.y).abs() < tol
        && wrap_angle(got.theta - want.theta).abs() < tol;
    assert!(ok, "pose {got:?}, expected {want:?}");
}

#[test]
fn plant_follows_closed_form_motions() {
    let map = open_room();
    let start = Pose::new(10.0, 10.0, 0.5);
    // Straight: 0.4 m/s for 5 s.
    let mut p = Plant::new(instant_config(), &map, start).unwrap();
    run(&mut p, 0.4, 0.4, 5.0);
    assert_pose(
        p.true_pose(),
        Pose::new(
            10.0 + 2.0 * models::fmath::cos(0.5f64),
            10.0 + 2.0 * models::fmath::sin(0.5f64),
            0.5,
        ),
        1e-9,
    );
    // Turn in place: ω = 0.6/0.4 = 1.5 rad/s for 2 s.
    let mut p = Plant::new(instant_config(), &map, start).unwrap();
    run(&mut p, -0.3, 0.3, 2.0);
    assert_pose(p.true_pose(), Pose::new(10.0, 10.0, 0.5 + 3.0), 1e-9);
    // Arc: v = 0.3, ω = 0.5 → radius 0.6 m; a full circle in 4π s returns to the start.
    let mut p = Plant::new(instant_config(), &map, start).unwrap();
    run(&mut p, 0.2, 0.4, 4.0 * PI);
    let t = (4.0 * PI / DT).round() * DT;
    let th = 0.5 + 0.5 * t;
    let want = Pose::new(
        10.0 + 0.6 * (models::fmath::sin(th) - models::fmath::sin(0.5f64)),
        10.0 - 0.6 * (models::fmath::cos(th) - models::fmath::cos(0.5f64)),
        th,
    );
    assert_pose(p.true_pose(), want, 1e-9);
}

#[test]
fn acceleration_limit_delays_the_motion() {
    let map = open_room();
    let start = Pose::new(10.0, 10.0, 0.0);
    let mut p = Plant::new(PlantConfig::default(), &map, start).unwrap();
    // 2 m/s² to 0.5 m/s takes 0.25 s, covering 0.0625 m; then 0.75 s at 0.5 m/s.
    run(&mut p, 0.5, 0.5, 1.0);
    assert_pose(
        p.true_pose(),
        Pose::new(10.0 + 0.0625 + 0.375, 10.0, 0.0),
        1e-12,
    );
    assert_eq!(p.wheel_speeds().left, 0.5);
    // Commands above the limit are clamped.
    run(&mut p, 5.0, -5.0, 1.0);
    assert_eq!((p.wheel_speeds().left, p.wheel_speeds().right), (0.5, -0.5));
}

#[test]
fn noise_free_encoders_give_exact_dead_reckoning() {
    let map = open_room();
    let start = Pose::new(10.0, 10.0, -1.0);
    let mut p = Plant::new(instant_config(), &map, start).unwrap();
    let mut dr = start;
    let mut last = (0.0, 0.0);
    let commands = [
        (0.3, 0.3),
        (0.1, 0.5),
        (-0.2, 0.2),
        (0.45, 0.05),
        (-0.3, -0.1),
    ];
    for (k, &(l, r)) in commands.iter().cycle().take(20).enumerate() {
        for _ in 0..(10 + 7 * k) {
            p.step(l, r, DT).unwrap();
            let (el, er) = p.wheel_distances();
            // Constant wheel speeds within a step: the arc through the encoder increments.
            dr = arc(dr, (el - last.0) / DT, (er - last.1) / DT, 0.4, DT);
            last = (el, er);
        }
    }
    assert!(!p.collided());
    assert_eq!(p.wheel_distances(), p.true_wheel_distances());
    assert_pose(p.true_pose(), dr, 1e-9);
}

#[test]
fn encoder_travel_equals_integrated_wheel_travel_with_ramps() {
    let map = open_room();
    let mut p = Plant::new(PlantConfig::default(), &map, Pose::new(10.0, 10.0, 0.0)).unwrap();
    let mut integrated = (0.0, 0.0);
    for k in 0..500 {
        let cmd = if (k / 50) % 2 == 0 {
            (0.5, -0.2)
        } else {
            (-0.3, 0.4)
        };
        let before = p.wheel_speeds();
        p.step(cmd.0, cmd.1, DT).unwrap();
        let after = p.wheel_speeds();
        // Trapezoid of the speeds is exact unless a wheel reached its command mid-step.
        integrated.0 += 0.5 * (before.left + after.left) * DT;
        integrated.1 += 0.5 * (before.right + after.right) * DT;
    }
    let (l, r) = p.wheel_distances();
    // Mid-step arrivals at 2 m/s² err by at most a·dt²/8 each; there are 20 of them.
    assert!((l - integrated.0).abs() < 20.0 * 2.0 * DT * DT / 8.0 + 1e-12);
    assert!((r - integrated.1).abs() < 20.0 * 2.0 * DT * DT / 8.0 + 1e-12);
    assert_eq!(p.wheel_distances(), p.true_wheel_distances());
}

fn drift(seed: u64) -> (f64, f64) {
    let mut config = instant_config();
    config.noise = NoiseParams {
        seed,
        encoder: EncoderNoise {
            noise_per_sqrt_m: 0.005,
            left_scale_error: 0.01,
            slip_rate_per_m: 0.1,
            slip_max: 0.01,
            ..EncoderNoise::default()
        },
        ..NoiseParams::default()
    };
    let mut p = Plant::new(config, &open_room(), Pose::new(5.0, 5.0, 0.0)).unwrap();
    run(&mut p, 0.4, 0.4, 20.0);
    let (l, r) = p.wheel_distances();
    let (tl, tr) = p.true_wheel_distances();
    (l - tl, r - tr)
}

#[test]
fn noisy_encoders_drift_by_a_seeded_bounded_amount() {
    let a = drift(11);
    assert_eq!(a, drift(11));
    assert_ne!(a, drift(12));
    // 8 m per wheel: left reads 1 % long (0.08 m) plus noise (σ ≈ 0.014 m) and slip (≤ ~0.03 m).
    assert!((a.0 - 0.08).abs() < 0.1, "left drift {}", a.0);
    assert!(a.1.abs() < 0.1 && a.1 != 0.0, "right drift {}", a.1);
    assert!(a.0 > a.1, "the scale error makes the left wheel read long");
}

#[test]
fn sonars_read_hand_computed_wall_distances_in_the_paper_world() {
    let world = World::paper();
    // At (0.9, 0.9) facing +y: wall faces at x = 0.2 (left) and y = 0.2 (below).
    let mut p = Plant::in_world(PlantConfig::default(), &world).unwrap();
    let ranges = p.sonar_ranges().to_vec();
    let half: f64 = 0.13;
    // Sonar 4 (robot +y, world −x) at (0.7, 0.9): 0.5 m to the left wall.
    assert!((ranges[4] - 0.5).abs() < 1e-12, "{}", ranges[4]);
    // Sonar 8 (robot −x, world −y) at (0.9, 0.7): 0.5 m to the floor wall.
    assert!((ranges[8] - 0.5).abs() < 1e-12, "{}", ranges[8]);
    // Sonar 6 (world −x−y diagonal) from (0.9 − 0.2 cos 45°, …): both walls at 45° ± half.
    let d = 0.7 - 0.2 * 0.5f64.sqrt();
    assert!(
        (ranges[6] - d / models::fmath::cos(PI / 4.0 - half)).abs() < 1e-12,
        "{}",
        ranges[6]
    );
    // Sonar 0 (world +y) at (0.9, 1.1): the obstacle x ∈ [1.0, 2.8], y ∈ [2.4, 3.0]; its
    // corner (1.0, 2.4) is at 4.4° off the axis, inside the cone: distance to the corner.
    assert!(
        (ranges[0] - models::fmath::hypot(0.1f64, 1.3)).abs() < 1e-12,
        "{}",
        ranges[0]
    );
    for r in &ranges {
        assert!(*r >= 0.05 && *r <= 3.0);
    }
}

#[test]
fn dropouts_and_no_echo_faults() {
    let mut config = PlantConfig::default();
    config.noise.sonar.dropout_probability = 1.0;
    let world = World::paper();
    let mut p = Plant::in_world(config.clone(), &world).unwrap();
    assert!(p.sonar_ranges().iter().all(|r| r.is_nan()));
    config.noise.sonar.dropout_probability = 0.0;
    config.noise.sonar.no_echo_probability = 1.0;
    let mut p = Plant::in_world(config, &world).unwrap();
    assert!(p.sonar_ranges().iter().all(|r| *r == 3.0));
}

#[test]
fn sonar_readings_are_stable_until_the_next_step() {
    let mut config = PlantConfig::default();
    config.noise.sonar.range_std = 0.05;
    let mut p = Plant::in_world(config, &World::paper()).unwrap();
    let a = p.sonar_ranges().to_vec();
    assert_eq!(a, p.sonar_ranges());
    p.step(0.0, 0.0, DT).unwrap();
    assert_ne!(a, p.sonar_ranges());
}

#[test]
fn driving_into_a_wall_stops_at_contact() {
    let world = World::paper();
    // Face the left wall (x < 0.2) from x = 0.9 and drive at it.
    let start = Pose::new(0.9, 0.9, PI);
    let mut p = Plant::new(PlantConfig::default(), &world.map, start).unwrap();
    run(&mut p, 0.5, 0.5, 3.0);
    assert!(p.collided() && p.in_contact());
    let pose = p.true_pose();
    assert!(
        (pose.x - 0.4).abs() < 1e-6 && (pose.y - 0.9).abs() < 1e-12,
        "{pose:?}"
    );
    assert!(!disc_collides(&world.map, pose.x, pose.y, 0.2));
    // The encoders saw the travel up to the contact only.
    let (l, _) = p.wheel_distances();
    assert!((l - 0.5).abs() < 1e-6, "{l}");
    // Backing off works and the flag stays latched.
    run(&mut p, -0.3, -0.3, 1.0);
    assert!(p.collided() && !p.in_contact());
    assert!(p.true_pose().x > 0.6);
}

#[test]
fn long_steps_do_not_tunnel_through_thin_walls() {
    let mut map = open_room();
    for r in 0..200 {
        *map.blocked.get_mut(r, 100).unwrap() = true; // x ∈ [10.0, 10.1)
    }
    let mut p = Plant::new(instant_config(), &map, Pose::new(9.5, 5.0, 0.0)).unwrap();
    p.step(0.5, 0.5, 4.0).unwrap();
    assert!(p.collided());
    assert!((p.true_pose().x - 9.8).abs() < 1e-6, "{:?}", p.true_pose());
}

#[test]
fn a_disc_far_outside_the_map_collides_with_its_edge() {
    let world = World::paper();
    // Far enough that a cell index would saturate: outside the map all the same.
    for (x, y) in [
        (1e19, 1.0),
        (-1e19, 1.0),
        (1.0, 1e300),
        (f64::NAN, 1.0),
        (-50.0, 3.0),
    ] {
        assert!(disc_collides(&world.map, x, y, 0.2), "({x}, {y})");
    }
    let e = Plant::new(
        PlantConfig::default(),
        &world.map,
        Pose::new(1e19, 1.0, 0.0),
    )
    .unwrap_err();
    assert!(matches!(e, PlantError::StartCollides { .. }), "{e}");
    assert!(!disc_collides(
        &world.map,
        world.start.x,
        world.start.y,
        0.2
    ));
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let world = World::paper();
    let mut p = Plant::in_world(PlantConfig::default(), &world).unwrap();
    let before = p.clone();
    assert!(matches!(
        p.step(f64::NAN, 0.0, DT),
        Err(PlantError::InvalidInput {
            what: "left_cmd",
            ..
        })
    ));
    assert!(matches!(
        p.step(0.0, 0.0, -1.0),
        Err(PlantError::InvalidInput { what: "dt", .. })
    ));
    // A step so long that its collision checks would take hours (a robot turning on the spot
    // never collides, so nothing would end them early) is refused at once.
    let e = p.step(-0.5, 0.5, 1e9).unwrap_err().to_string();
    assert!(
        e.contains(&format!(
            "more than {MAX_COLLISION_CHECKS} collision checks"
        )),
        "{e}"
    );
    assert_eq!(p, before);
    // A parked robot told to stay parked sweeps nothing: a day in one step is one check.
    let mut parked = p.clone();
    parked.step(0.0, 0.0, 86_400.0).unwrap();
    assert_eq!(parked.true_pose(), before.true_pose());
    let e = Plant::new(PlantConfig::default(), &world.map, Pose::new(0.1, 0.1, 0.0)).unwrap_err();
    assert!(matches!(e, PlantError::StartCollides { .. }));
    let mut map = world.map.clone();
    map.placement.cell_size = f64::NAN;
    let e = Plant::new(PlantConfig::default(), &map, world.start).unwrap_err();
    assert!(e.to_string().contains("map.cell_size"), "{e}");
    let mut bad = PlantConfig::default();
    bad.sonar.max_range = 0.0;
    let e = Plant::in_world(bad, &world).unwrap_err().to_string();
    assert!(e.contains("sonar.max_range"), "{e}");
}

#[test]
fn config_reads_from_toml_and_rejects_unknown_keys() {
    let text =
        "[kinematics]\nwheel_base = 0.5\n[noise]\nseed = 9\n[noise.encoder]\nslip_max = 0.01\n\
                [[sonar.mounts]]\nangle = 0.0\nx = 0.2\ny = 0.0\n";
    let c: PlantConfig = toml::from_str(text).unwrap();
    assert_eq!(c.kinematics.wheel_base, 0.5);
    assert_eq!(c.kinematics.max_wheel_speed, 0.5);
    assert_eq!(c.noise.seed, 9);
    assert_eq!(c.sonar.mounts, vec![SonarMount::default()]);
    let e = toml::from_str::<PlantConfig>("[kinematics]\nwheelbase = 0.5\n").unwrap_err();
    assert!(e.to_string().contains("wheelbase"), "{e}");
    let back: PlantConfig =
        toml::from_str(&toml::to_string(&PlantConfig::default()).unwrap()).unwrap();
    assert_eq!(back, PlantConfig::default());
}

#[test]
fn snapshots_restore_bit_identically() {
    let mut config = PlantConfig::default();
    config.noise.seed = 3;
    config.noise.encoder.noise_per_sqrt_m = 0.01;
    config.noise.sonar.range_std = 0.02;
    config.noise.sonar.dropout_probability = 0.05;
    let world = World::paper();
    let mut p = Plant::in_world(config, &world).unwrap();
    run(&mut p, 0.3, 0.35, 2.0);
    let snap = serde_json::to_string(p.state()).unwrap();
    let whole = serde_json::to_string(&p).unwrap();
    let trace = |p: &mut Plant| {
        let mut out = Vec::new();
        for _ in 0..100 {
            p.step(0.4, 0.2, DT).unwrap();
            out.extend(p.sonar_ranges().iter().map(|r| r.to_bits()));
            let pose = p.true_pose();
            out.extend([
                pose.x.to_bits(),
                pose.y.to_bits(),
                p.wheel_distances().0.to_bits(),
            ]);
        }
        out
    };
    let first = trace(&mut p);
    p.restore(serde_json::from_str(&snap).unwrap()).unwrap();
    assert_eq!(trace(&mut p), first);
    let mut copy: Plant = serde_json::from_str(&whole).unwrap();
    assert_eq!(trace(&mut copy), first);
    // A corrupt whole-plant snapshot is refused when read.
    let corrupt = whole.replacen("\"cell_size\":0.2", "\"cell_size\":-0.2", 1);
    assert_ne!(corrupt, whole);
    let e = serde_json::from_str::<Plant>(&corrupt)
        .unwrap_err()
        .to_string();
    assert!(e.contains("map.cell_size"), "{e}");
    // A state for another sonar count is refused.
    let mut small = PlantConfig::default();
    small.sonar.mounts.truncate(4);
    let mut q = Plant::in_world(small, &world).unwrap();
    assert!(matches!(
        q.restore(p.state().clone()),
        Err(PlantError::StateMismatch(_))
    ));
}

#[test]
fn barn_arenas_parse_transposed() {
    for n in [0, 150, 299] {
        let w = World::from_barn_arena(&format!("barn-{n}"), barn(n)).unwrap();
        assert_eq!((w.map.blocked.width(), w.map.blocked.height()), (30, 94));
        let (x0, y0, x1, y1) = w.map.extent();
        for (got, want) in [(x0, -4.5), (y0, 0.0), (x1, 0.0), (y1, 14.1)] {
            assert!((got - want).abs() < 1e-9, "extent {:?}", w.map.extent());
        }
        assert!(
            !disc_collides(&w.map, w.start.x, w.start.y, DESIGN_ROBOT_RADIUS),
            "barn {n} start"
        );
        assert!(
            !disc_collides(&w.map, w.goal.0, w.goal.1, DESIGN_ROBOT_RADIUS),
            "barn {n} goal"
        );
        assert!(
            is_reachable(&w.map, (w.start.x, w.start.y), w.goal, DESIGN_ROBOT_RADIUS),
            "barn {n}"
        );
        assert_eq!((w.goal_radius, w.time_limit_s), (1.0, 100.0));
        assert!(Plant::in_world(PlantConfig::default(), &w).is_ok());
    }
    let w = World::from_barn_arena("barn-0", barn(0)).unwrap();
    // world_0 line 1, character 35 is '#': centre x = −4.425 + 0.15, y = 5.175 + 0.15.
    assert!(w.map.is_blocked_at(-4.275, 5.325));
    // Its neighbours along the line (characters 34 and 36) are free.
    assert!(!w.map.is_blocked_at(-4.275, 5.175) && !w.map.is_blocked_at(-4.275, 5.475));
    // Line 0 is wall up to character 63 and open after it.
    assert!(w.map.is_blocked_at(-4.425, 5.175 + 0.15 * 29.0));
    assert!(!w.map.is_blocked_at(-4.425, 5.175 + 0.15 * 30.0));
}

#[test]
fn barn_errors_say_where() {
    let good = barn(0);
    let e = World::from_barn_arena("x", &good.replacen('.', "x", 1)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "barn arena: line 1, column 65: unexpected character 'x'"
    );
    let short: String = good.lines().take(29).map(|l| format!("{l}\n")).collect();
    assert!(World::from_barn_arena("x", &short)
        .unwrap_err()
        .to_string()
        .contains("expected 30 lines"));
    let cut = good.replacen("..\n", ".\n", 1);
    assert!(World::from_barn_arena("x", &cut)
        .unwrap_err()
        .to_string()
        .contains("line 1: expected 94"));
}

#[test]
fn sonar_layout_is_configurable() {
    let layout = SonarLayout {
        mounts: vec![SonarMount {
            angle: FRAC_PI_2,
            x: 0.0,
            y: 0.1,
        }],
        fov: 0.1,
        min_range: 0.1,
        max_range: 5.0,
    };
    let config = PlantConfig {
        sonar: layout,
        ..PlantConfig::default()
    };
    let mut p = Plant::new(config, &open_room(), Pose::new(10.0, 18.0, 0.0)).unwrap();
    // Looking at +y from y = 18.1: the map edge at y = 20 is 1.9 m away.
    assert_eq!(p.sonar_ranges().len(), 1);
    assert!(
        (p.sonar_ranges()[0] - 1.9).abs() < 1e-9,
        "{}",
        p.sonar_ranges()[0]
    );
}
