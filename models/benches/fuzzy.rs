//! Micro-benchmarks of the per-step hot paths: fuzzy evaluation, window cost fill, sonar integration.

use criterion::{criterion_group, criterion_main, Criterion};
use models::costmap::{CellRect, CostKernel, CostParams};
use models::fuzzy::{FuzzyConfig, FuzzyController};
use models::occupancy::{OccupancyGrid, OccupancyParams, SonarReading};
use std::hint::black_box;

fn fuzzy(c: &mut Criterion) {
    let heading = FuzzyController::new(&FuzzyConfig::heading(0.25)).unwrap();
    let speed = FuzzyController::new(&FuzzyConfig::speed(0.5)).unwrap();
    // Inputs between term peaks, so that four rules fire, as in most real steps.
    c.bench_function("fuzzy heading evaluate", |b| {
        b.iter(|| heading.evaluate(black_box(0.31), black_box(-0.07)))
    });
    c.bench_function("fuzzy speed evaluate", |b| {
        b.iter(|| speed.evaluate(black_box(-0.52), black_box(0.21)))
    });
}

fn costmap(c: &mut Criterion) {
    let kernel = CostKernel::new(&CostParams::default(), 0.2).unwrap();
    let rect = CellRect {
        ix0: 100,
        iy0: -40,
        width: 13,
        height: 8,
    };
    // Ten obstacle cells in and around the window, looked up in a dense mask as a map would be.
    let r = kernel.radius_cells();
    let (mw, mh) = (13 + 2 * r, 8 + 2 * r);
    let mut mask = vec![false; (mw * mh) as usize];
    for (x, y) in [
        (3, 2),
        (4, 2),
        (5, 2),
        (9, 6),
        (9, 7),
        (12, 0),
        (-1, 4),
        (0, 9),
        (14, 3),
        (6, -2),
    ] {
        mask[((y + r) * mw + x + r) as usize] = true;
    }
    let is_obstacle = |ix: i64, iy: i64| {
        let (x, y) = (ix - rect.ix0 + r, iy - rect.iy0 + r);
        x >= 0 && y >= 0 && x < mw && y < mh && mask[(y * mw + x) as usize]
    };
    let mut out = Vec::with_capacity(rect.n_cells());
    c.bench_function("fill_costs 13x8, 10 obstacles", |b| {
        b.iter(|| {
            kernel.fill_costs(black_box(rect), is_obstacle, &mut out);
            black_box(&out);
        })
    });
}

fn occupancy(c: &mut Criterion) {
    let mut grid = OccupancyGrid::new(OccupancyParams::default()).unwrap();
    // A ring of 16 sonars on a 0.2 m radius robot; a few see nothing within their 3 m range.
    let readings: Vec<SonarReading> = (0..16)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / 16.0;
            SonarReading {
                origin_x: 5.0 + 0.2 * models::fmath::cos(a),
                origin_y: 3.0 + 0.2 * models::fmath::sin(a),
                direction: a,
                fov: 0.35,
                range: if i % 4 == 3 {
                    3.0
                } else {
                    0.5 + 0.15 * i as f64
                },
                min_range: 0.05,
                max_range: 3.0,
            }
        })
        .collect();
    for r in &readings {
        grid.integrate(r).unwrap();
    }
    c.bench_function("occupancy integrate 16 readings", |b| {
        b.iter(|| {
            for r in &readings {
                let _ = black_box(grid.integrate(black_box(r)));
            }
        })
    });
    // The previous cell loop (same updates), as the in-run baseline.
    c.bench_function("occupancy integrate 16 readings, row-scan baseline", |b| {
        b.iter(|| {
            for r in &readings {
                let _ = black_box(grid.integrate_row_scan(black_box(r)));
            }
        })
    });
    // The default sonar beam (0.26 rad), as the navigator integrates it.
    let narrow: Vec<SonarReading> = readings
        .iter()
        .map(|r| SonarReading { fov: 0.26, ..*r })
        .collect();
    c.bench_function("occupancy integrate 16 readings, fov 0.26", |b| {
        b.iter(|| {
            for r in &narrow {
                let _ = black_box(grid.integrate(black_box(r)));
            }
        })
    });
    // One 3 m beam with no echo, near the x axis and near the y axis: rows across the first,
    // columns across the second (walked along the beam either way), and the row-scan baseline
    // of the second, which walks its rows.
    for (name, deg) in [("10°", 10.0f64), ("80°", 80.0)] {
        let a = deg.to_radians();
        let r = SonarReading {
            origin_x: 5.03,
            origin_y: 3.07,
            direction: a,
            fov: 0.26,
            range: 3.0,
            min_range: 0.05,
            max_range: 3.0,
        };
        grid.integrate(&r).unwrap();
        c.bench_function(
            &format!("occupancy integrate one 3 m beam at {name}"),
            |b| b.iter(|| black_box(grid.integrate(black_box(&r)))),
        );
        if deg > 45.0 {
            c.bench_function(
                &format!("occupancy integrate one 3 m beam at {name}, row-scan baseline"),
                |b| b.iter(|| black_box(grid.integrate_row_scan(black_box(&r)))),
            );
        }
    }
}

criterion_group!(benches, fuzzy, costmap, occupancy);
criterion_main!(benches);
