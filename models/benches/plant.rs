//! Benchmarks of the AGV plant: one 50 Hz step with all 16 sonar readings.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use models::geom::Pose;
use models::plant::world::World;
use models::plant::{Plant, PlantConfig};

fn step_and_sonars(c: &mut Criterion) {
    let world = World::paper();
    // Slowly circling near the start, so that every sonar sweeps walls and obstacles.
    let mut plant = Plant::in_world(PlantConfig::default(), &world).unwrap();
    c.bench_function("plant step + 16 sonars, paper world", |b| {
        b.iter(|| {
            plant.step(black_box(-0.2), black_box(0.3), 0.02).unwrap();
            black_box(plant.sonar_ranges()[0])
        })
    });
    // Mid-room, where beams reach farther before an echo, with all sensor noise on.
    let mut config = PlantConfig::default();
    config.noise.encoder.noise_per_sqrt_m = 0.01;
    config.noise.sonar.range_std = 0.01;
    config.noise.sonar.dropout_probability = 0.01;
    let mut plant = Plant::new(config, &world.map, Pose::new(3.0, 3.6, 0.0)).unwrap();
    c.bench_function("plant step + 16 noisy sonars, paper world centre", |b| {
        b.iter(|| {
            plant.step(black_box(-0.2), black_box(0.3), 0.02).unwrap();
            black_box(plant.sonar_ranges()[0])
        })
    });
    let barn = World::from_barn_arena(
        "barn-0",
        include_str!("../../tests/data/barn/world_0_arena.txt"),
    )
    .unwrap();
    let mut plant = Plant::in_world(PlantConfig::default(), &barn).unwrap();
    c.bench_function("plant step + 16 sonars, barn world 0", |b| {
        b.iter(|| {
            plant.step(black_box(-0.2), black_box(0.3), 0.02).unwrap();
            black_box(plant.sonar_ranges()[0])
        })
    });
}

criterion_group!(benches, step_and_sonars);
criterion_main!(benches);
