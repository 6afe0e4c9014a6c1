//! One control step of the paper's method against one step of the VFF baseline, on the same
//! recorded sonar input, side by side in one criterion group.

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use models::config::{Config, PlannerKind};
use models::navigator::{NavInputs, Navigator};
use models::plant::world::World;
use std::hint::black_box;
use std::time::Duration;

fn step_paper_vs_vff(c: &mut Criterion) {
    let world = World::builtin("paper", 0).unwrap();
    let frames = common::record_frames(&world);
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
