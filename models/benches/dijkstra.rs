//! Dijkstra potential speed: one potential over the 2000 × 2000 Nav2 map, and VA + VB on
//! 256 × 256 windows (uniform and bell-shaped costs), each with every queue side by side, and
//! as the navigator computes large windows (VA and VB on two threads); and the whole-map
//! reachability check (`reaches_free`) over the Nav2 map, its two fills side by side.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use models::dijkstra::{CostGrid, Dijkstra, QueueKind};
use models::mapfile::{known_map_from_pgm, parse_map_yaml};
use models::rng::Rng;

const QUEUES: [(QueueKind, &str); 4] = [
    (QueueKind::Bucket, "bucket"),
    // The previous bucket loops, as the in-run baseline.
    (QueueKind::BucketPrev, "bucket_prev"),
    (QueueKind::Radix, "radix"),
    (QueueKind::Binary, "binary"),
];

fn nav2_grid() -> CostGrid {
    let dir = format!("{}/../tests/data/nav2_bench", env!("CARGO_MANIFEST_DIR"));
    let yaml = std::fs::read_to_string(format!("{dir}/100by100_10.yaml")).expect("yaml");
    let pgm = std::fs::read(format!("{dir}/100by100_10.pgm")).expect("pgm");
    let yaml = parse_map_yaml(&yaml).expect("valid yaml");
    let map = known_map_from_pgm(&pgm, &yaml).expect("valid pgm");
    CostGrid::from_blocked(&map.blocked, 1.0).expect("valid costs")
}

/// The first free cell at or after (row, col) in row-major order.
fn free_near(grid: &CostGrid, row: usize, col: usize) -> usize {
    (row * grid.width() + col..grid.n_cells())
        .find(|&i| grid.is_traversable(i))
        .expect("a free cell")
}

fn potential_2000(c: &mut Criterion) {
    let grid = nav2_grid();
    let source = free_near(&grid, 1000, 1000);
    let mut group = c.benchmark_group("potential_2000x2000");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(8));
    group.warm_up_time(Duration::from_secs(2));
    group.throughput(Throughput::Elements(grid.n_cells() as u64));
    for (kind, name) in QUEUES {
        let mut dijkstra = Dijkstra::with_queue(kind);
        let mut out = Vec::new();
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                dijkstra
                    .potential(&grid, black_box(source), &mut out)
                    .unwrap();
                black_box(out[0])
            })
        });
    }
    group.finish();
}

/// 256 × 256 with 10 % random obstacles (`Rng::new(7)`); free cells cost 1, or with `bells`
/// 1 + 5 × the highest of 12 Gaussian bells (`Rng::new(8)`, σ 12–40 cells), so costs vary
/// smoothly in [1, 6].
fn window_256(bells: bool) -> CostGrid {
    let (mut rng, mut bell_rng) = (Rng::new(7), Rng::new(8));
    let (w, h) = (256, 256);
    let centres: Vec<(f64, f64, f64)> = (0..12)
        .map(|_| {
            (
                bell_rng.range(0.0, 256.0),
                bell_rng.range(0.0, 256.0),
                bell_rng.range(12.0, 40.0),
            )
        })
        .collect();
    let cost = (0..w * h)
        .map(|i| {
            if rng.chance(0.1) {
                return f64::INFINITY;
            }
            if !bells {
                return 1.0;
            }
            let (x, y) = ((i % w) as f64, (i / w) as f64);
            let bell = centres
                .iter()
                .map(|&(cx, cy, s)| {
                    models::fmath::exp(-((x - cx).powi(2) + (y - cy).powi(2)) / (2.0 * s * s))
                })
                .fold(0.0, f64::max);
            1.0 + 5.0 * bell
        })
        .collect();
    CostGrid::new(w, h, cost).expect("valid costs")
}

fn va_vb_group(c: &mut Criterion, group_name: &str, grid: &CostGrid) {
    let a = free_near(grid, 128, 20);
    let b = free_near(grid, 128, 235);
    let mut group = c.benchmark_group(group_name);
    group.throughput(Throughput::Elements(2 * grid.n_cells() as u64));
    let mut v = Vec::new();
    for (kind, name) in QUEUES {
        let mut dijkstra = Dijkstra::with_queue(kind);
        let (mut va, mut vb) = (Vec::new(), Vec::new());
        group.bench_function(BenchmarkId::from_parameter(name), |bench| {
            bench.iter(|| {
                dijkstra.potential(grid, black_box(a), &mut va).unwrap();
                dijkstra.potential(grid, black_box(b), &mut vb).unwrap();
                v.clear();
                v.extend(va.iter().zip(&vb).map(|(x, y)| x + y));
                black_box(v[0])
            })
        });
    }
    // VA and VB on two threads (bit-identical results), as the navigator computes them for
    // windows of `window.parallel_min_cells` or more, and their sum.
    let (mut first, mut second) = (Dijkstra::new(), Dijkstra::new());
    let (mut va, mut vb) = (Vec::new(), Vec::new());
    group.bench_function(BenchmarkId::from_parameter("pair_2threads"), |bench| {
        bench.iter(|| {
            first
                .potentials_pair(
                    &mut second,
                    grid,
                    black_box(a),
                    black_box(b),
                    &mut va,
                    &mut vb,
                )
                .unwrap();
            v.clear();
            v.extend(va.iter().zip(&vb).map(|(x, y)| x + y));
            black_box(v[0])
        })
    });
    // The flood fill of the cells a potential reaches (the enclosed-goal check's), for scale.
    let mut reach = Vec::new();
    group.bench_function(
        BenchmarkId::from_parameter("reachable_flood_fill"),
        |bench| {
            bench.iter(|| {
                first.reachable(grid, black_box(a), &mut reach).unwrap();
                black_box(reach[b])
            })
        },
    );
    group.finish();
}

fn va_vb_256(c: &mut Criterion) {
    va_vb_group(c, "va_plus_vb_256x256", &window_256(false));
    va_vb_group(c, "va_plus_vb_256x256_bells", &window_256(true));
}

/// The enclosed-goal check's question over the 2000 × 2000 Nav2 map, from near the centre: to a
/// far corner that is reached, and to a cell walled in (the fill covers all it can reach).
fn reaches_free_2000(c: &mut Criterion) {
    let grid = nav2_grid();
    let (w, h) = (grid.width(), grid.height());
    let free: Vec<u8> = (0..grid.n_cells())
        .map(|i| u8::from(grid.is_traversable(i)))
        .collect();
    let source = free_near(&grid, 1000, 1000);
    let far = (0..grid.n_cells())
        .rev()
        .find(|&i| {
            free[i] != 0
                && Dijkstra::new()
                    .reaches_free(w, h, &free, source, i)
                    .unwrap()
        })
        .expect("a reached cell near the far corner");
    // A free cell of the map with its own four orthogonal neighbours blocked.
    let mut walled = free.clone();
    let cell = free_near(&grid, 500, 500);
    for n in [cell - 1, cell + 1, cell - w, cell + w] {
        walled[n] = 0;
    }
    let mut group = c.benchmark_group("reaches_free_2000x2000");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(6));
    group.warm_up_time(Duration::from_secs(1));
    group.throughput(Throughput::Elements(grid.n_cells() as u64));
    let mut solver = Dijkstra::new();
    for (case, map, target) in [("far_corner", &free, far), ("walled_in", &walled, cell)] {
        group.bench_function(BenchmarkId::new("rows_of_bits", case), |bench| {
            bench.iter(|| {
                solver
                    .reaches_free(w, h, map, black_box(source), target)
                    .unwrap()
            })
        });
        group.bench_function(BenchmarkId::new("move_bytes", case), |bench| {
            bench.iter(|| {
                solver
                    .reaches_free_by_moves(w, h, map, black_box(source), target)
                    .unwrap()
            })
        });
    }
    group.finish();
}

criterion_group!(benches, potential_2000, va_vb_256, reaches_free_2000);
criterion_main!(benches);
