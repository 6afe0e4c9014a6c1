//! Benchmarks of the whole navigator step and of the closed loop in simulation.

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use models::config::Config;
use models::navigator::{NavInputs, Navigator};
use models::plant::world::World;
use models::sim::{plant_for, run, SimParams};
use std::hint::black_box;

/// Steady-state navigator steps on the paper world: the sonar readings and poses of a recorded
/// run, fed to a navigator that has already seen the first 400 steps.
fn navigator_step(c: &mut Criterion) {
    let world = World::builtin("paper", 0).unwrap();
    let cfg = Config::default();
    let frames = common::record_frames(&world);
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
    let mut g = c.benchmark_group("navigator");
    g.throughput(Throughput::Elements(1));
    g.bench_function("step 13x8 window, 16 sonars", |b| {
        b.iter_batched_ref(
            || (warm.clone(), 400usize),
            |(nav, k)| {
                let (pose, ranges) = &frames[*k];
                *k = if *k + 1 < frames.len() { *k + 1 } else { 400 };
                black_box(nav.step(
                    &NavInputs {
                        pose: *pose,
                        goal: Some(world.goal),
                        ranges,
                    },
                    0.02,
                ))
            },
            criterion::BatchSize::LargeInput,
        )
    });
    // A clone starts with empty scratch buffers, so the step above also pays for allocating
    // them. Here each clone first takes the step of frame 400 (untimed), and the timed step is
    // the next frame's, with the buffers in place, as in a running navigator.
    g.bench_function("step 13x8 window, 16 sonars, warm buffers", |b| {
        b.iter_batched_ref(
            || {
                let mut nav = warm.clone();
                let (pose, ranges) = &frames[400];
                nav.step(
                    &NavInputs {
                        pose: *pose,
                        goal: Some(world.goal),
                        ranges,
                    },
                    0.02,
                );
                (nav, 401usize)
            },
            |(nav, k)| {
                let (pose, ranges) = &frames[*k];
                *k = if *k + 1 < frames.len() { *k + 1 } else { 401 };
                black_box(nav.step(
                    &NavInputs {
                        pose: *pose,
                        goal: Some(world.goal),
                        ranges,
                    },
                    0.02,
                ))
            },
            criterion::BatchSize::LargeInput,
        )
    });
    // One navigator driven on through the recorded frames 400..900, round and round: every step
    // of a running navigator, the periodic whole-map checks (every 0.5 s) included.
    g.bench_function("step 13x8 window, 16 sonars, running", |b| {
        let mut nav = warm.clone();
        let mut k = 400usize;
        b.iter(|| {
            let (pose, ranges) = &frames[k];
            k = if k + 1 < frames.len() { k + 1 } else { 400 };
            black_box(nav.step(
                &NavInputs {
                    pose: *pose,
                    goal: Some(world.goal),
                    ranges,
                },
                0.02,
            ))
        })
    });
    g.finish();
}

/// The `paper` world from start to goal at 50 Hz; throughput in simulated seconds.
fn closed_loop(c: &mut Criterion) {
    let world = World::builtin("paper", 0).unwrap();
    let cfg = Config::default();
    let plant = plant_for(&cfg);
    let (out, _) = run(&world, &cfg, &plant, &SimParams::default(), |_| {}).unwrap();
    let mut g = c.benchmark_group("closed loop");
    g.sample_size(10);
    // Elements are simulated milliseconds: elements/s ÷ 1000 = simulated seconds per wall second.
    g.throughput(Throughput::Elements((out.time_s * 1000.0).round() as u64));
    g.bench_function("paper world at 50 Hz (elements = simulated ms)", |b| {
        b.iter(|| black_box(run(&world, &cfg, &plant, &SimParams::default(), |_| {}).unwrap()))
    });
    g.finish();
}

criterion_group!(benches, navigator_step, closed_loop);
criterion_main!(benches);
