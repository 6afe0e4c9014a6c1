//! One control step of the paper's method against one step of the VFF baseline, on the same
//! recorded sonar input, side by side in one criterion group.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use models::config::{Config, PlannerKind};
use models::geom::Pose;
use models::navigator::{NavInputs, Navigator};
use models::plant::world::World;
use models::plant::{Plant, PlantConfig};
use std::hint::black_box;
use std::time::Duration;

fn plant_for(cfg: &Config) -> PlantConfig {
    let mut p = PlantConfig::default();
    p.kinematics.wheel_base = cfg.robot.wheel_base;
    p.kinematics.max_wheel_speed = cfg.robot.max_wheel_speed;
    p.kinematics.robot_radius = cfg.robot.radius;
    p.sonar = cfg.sonar.clone();
    p
}

/// Poses and sonar ranges of a run of the paper's method through the `paper` world.
fn frames(world: &World) -> Vec<(Pose, Vec<f64>)> {
    let cfg = Config::default();
    let mut plant = Plant::in_world(plant_for(&cfg), world).unwrap();
    let mut nav = Navigator::new(cfg).unwrap();
    let mut out = Vec::new();
    for _ in 0..900 {
        let ranges = plant.sonar_ranges().to_vec();
        let pose = plant.true_pose();
        let o = nav.step(
            &NavInputs {
                pose,
                goal: Some(world.goal),
                ranges: &ranges,
            },
            0.02,
        );
        plant.step(o.left, o.right, 0.02).unwrap();
        out.push((pose, ranges));
    }
    out
}

fn step_paper_vs_vff(c: &mut Criterion) {
    let world = World::builtin("paper", 0).unwrap();
    let frames = frames(&world);
    let mut g = c.benchmark_group("paper vs vff step");
    // One iteration is the 500 steps 400..900 from the same warmed-up navigator; criterion's
    // throughput is then steps per second.
    g.throughput(Throughput::Elements(500));
    g.measurement_time(Duration::from_secs(4));
    for (label, planner) in [
        ("paper (fallback) step", PlannerKind::Fallback),
        ("vff step", PlannerKind::Vff),
    ] {
        let cfg = Config {
            planner,
            ..Config::default()
        };
        // Warm up on the first 400 frames; every iteration then steps a clone through 400..900.
        let mut warm = Navigator::new(cfg).unwrap();
        for (pose, ranges) in &frames[..400] {
            warm.step(
                &NavInputs {
                    pose: *pose,
                    goal: Some(world.goal),
                    ranges,
                },
                0.02,
            );
        }
        g.bench_function(label, |b| {
            b.iter_batched_ref(
                || warm.clone(),
                |nav| {
                    for (pose, ranges) in &frames[400..] {
                        black_box(nav.step(
                            &NavInputs {
                                pose: *pose,
                                goal: Some(world.goal),
                                ranges,
                            },
                            0.02,
                        ));
                    }
                },
                criterion::BatchSize::LargeInput,
            )
        });
    }
    g.finish();
}

criterion_group!(benches, step_paper_vs_vff);
criterion_main!(benches);
