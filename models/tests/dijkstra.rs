//! Dijkstra potentials against a brute-force fixed point, and the VA + VB band property.

use models::dijkstra::{descend_path, path_cost, CostGrid, Dijkstra, QueueKind};
use models::rng::Rng;
use proptest::prelude::*;

/// The paper's iteration V(i,j) = min over neighbours [V(i,j), V(k,l) + c_kl], written out
/// independently of the library, repeated until nothing changes.
fn brute_force(width: usize, height: usize, cost: &[f64], source: usize) -> Vec<f64> {
    let inf = f64::INFINITY;
    let free = |r: i64, c: i64| {
        r >= 0
            && c >= 0
            && (r as usize) < height
            && (c as usize) < width
            && cost[r as usize * width + c as usize] < inf
    };
    let mut v = vec![inf; width * height];
    if cost[source] < inf {
        v[source] = 0.0;
    }
    loop {
        let mut changed = false;
        for r in 0..height as i64 {
            for c in 0..width as i64 {
                if !free(r, c) {
                    continue;
                }
                let i = r as usize * width + c as usize;
                for dr in -1..=1i64 {
                    for dc in -1..=1i64 {
                        let (kr, kc) = (r + dr, c + dc);
                        if (dr, dc) == (0, 0) || !free(kr, kc) {
                            continue;
                        }
                        let diagonal = dr != 0 && dc != 0;
                        if diagonal && !(free(r + dr, c) && free(r, c + dc)) {
                            continue;
                        }
                        let k = kr as usize * width + kc as usize;
                        let step = if diagonal { 2f64.sqrt() } else { 1.0 };
                        let via = v[k] + step * (cost[i] + cost[k]) / 2.0;
                        if via < v[i] {
                            v[i] = via;
                            changed = true;
                        }
                    }
                }
            }
        }
        if !changed {
            return v;
        }
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    a == b || (a - b).abs() <= rel * a.abs().max(b.abs())
}

fn random_grid() -> impl Strategy<Value = (usize, usize, Vec<f64>, usize)> {
    (1usize..12, 1usize..12).prop_flat_map(|(w, h)| {
        let cell = prop_oneof![
            1 => Just(f64::INFINITY),
            1 => Just(0.0),
            4 => 0.0f64..10.0,
        ];
        (
            Just(w),
            Just(h),
            proptest::collection::vec(cell, w * h),
            0..w * h,
        )
    })
}

/// Grids whose traversable costs are all positive, so `QueueKind::Bucket` uses its buckets.
fn positive_grid() -> impl Strategy<Value = (usize, usize, Vec<f64>, usize)> {
    (1usize..12, 1usize..12).prop_flat_map(|(w, h)| {
        let cell = prop_oneof![
            1 => Just(f64::INFINITY),
            2 => Just(1.0),
            4 => 0.01f64..10.0,
        ];
        (
            Just(w),
            Just(h),
            proptest::collection::vec(cell, w * h),
            0..w * h,
        )
    })
}

fn check_against_brute_force(
    w: usize,
    h: usize,
    cost: Vec<f64>,
    source: usize,
) -> Result<(), TestCaseError> {
    let expected = brute_force(w, h, &cost, source);
    let grid = CostGrid::new(w, h, cost).unwrap();
    let mut reference = Vec::new();
    Dijkstra::with_queue(QueueKind::Binary)
        .potential(&grid, source, &mut reference)
        .unwrap();
    for i in 0..w * h {
        prop_assert!(
            close(reference[i], expected[i], 1e-12),
            "cell {}: dijkstra {} brute force {}",
            i,
            reference[i],
            expected[i]
        );
    }
    for kind in [QueueKind::Bucket, QueueKind::Radix] {
        let mut out = Vec::new();
        Dijkstra::with_queue(kind)
            .potential(&grid, source, &mut out)
            .unwrap();
        for i in 0..w * h {
            prop_assert_eq!(
                out[i].to_bits(),
                reference[i].to_bits(),
                "{:?} cell {}",
                kind,
                i
            );
        }
    }
    Ok(())
}

proptest! {
    #[test]
    fn dijkstra_equals_fixed_point((w, h, cost, source) in random_grid()) {
        check_against_brute_force(w, h, cost, source)?;
    }

    #[test]
    fn dijkstra_equals_fixed_point_positive_costs((w, h, cost, source) in positive_grid()) {
        check_against_brute_force(w, h, cost, source)?;
    }

    #[test]
    fn early_exit_agrees_on_target(
        (w, h, cost, source) in prop_oneof![random_grid(), positive_grid()],
        t in 0usize..144,
        kind in prop_oneof![Just(QueueKind::Bucket), Just(QueueKind::Radix), Just(QueueKind::Binary)],
    ) {
        let target = t % (w * h);
        let grid = CostGrid::new(w, h, cost).unwrap();
        let mut d = Dijkstra::with_queue(kind);
        let mut full = Vec::new();
        let mut part = Vec::new();
        d.potential(&grid, source, &mut full).unwrap();
        let v = d.potential_until(&grid, source, target, &mut part).unwrap();
        prop_assert_eq!(v.to_bits(), full[target].to_bits());
        for i in 0..w * h {
            if part[i] <= v {
                prop_assert_eq!(part[i].to_bits(), full[i].to_bits());
            }
        }
    }
}

/// A 64 × 48 window with about 10 % blocked cells and random costs in [1, 4).
fn window(seed: u64) -> CostGrid {
    let mut rng = Rng::new(seed);
    let (w, h) = (64, 48);
    let cost = (0..w * h)
        .map(|_| {
            if rng.chance(0.1) {
                f64::INFINITY
            } else {
                1.0 + 3.0 * rng.uniform()
            }
        })
        .collect();
    CostGrid::new(w, h, cost).unwrap()
}

#[test]
fn va_plus_vb_band_contains_an_optimal_path() {
    for seed in 0..20 {
        let grid = window(seed);
        let (a, b) = (grid.width() + 1, grid.n_cells() - grid.width() - 2);
        let mut d = Dijkstra::new();
        let (mut va, mut vb) = (Vec::new(), Vec::new());
        d.potential(&grid, a, &mut va).unwrap();
        d.potential(&grid, b, &mut vb).unwrap();
        if va[b] == f64::INFINITY {
            assert!(
                vb[a] == f64::INFINITY,
                "seed {seed}: reachability is not symmetric"
            );
            continue;
        }
        assert!(
            close(va[b], vb[a], 1e-12),
            "seed {seed}: VA(B) {} VB(A) {}",
            va[b],
            vb[a]
        );
        let v: Vec<f64> = va.iter().zip(&vb).map(|(x, y)| x + y).collect();
        let min = v.iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            close(min, va[b], 1e-12),
            "seed {seed}: min V {min}, VA(B) {}",
            va[b]
        );
        let path = descend_path(&grid, &va, b).expect("B is reachable");
        assert_eq!((path[0], *path.last().unwrap()), (b, a));
        assert!(close(path_cost(&grid, &path).unwrap(), va[b], 1e-9));
        for &cell in &path {
            assert!(
                close(v[cell], min, 1e-9),
                "seed {seed}: path cell {cell} has V {}",
                v[cell]
            );
        }
    }
}

#[test]
fn potentials_pair_is_bit_identical_to_sequential() {
    for seed in 0..5 {
        let grid = window(seed);
        let (a, b) = (grid.width() + 1, grid.n_cells() - grid.width() - 2);
        let mut d = Dijkstra::new();
        let (mut va, mut vb) = (Vec::new(), Vec::new());
        d.potential(&grid, a, &mut va).unwrap();
        d.potential(&grid, b, &mut vb).unwrap();
        let (mut pa, mut pb) = (Vec::new(), Vec::new());
        let mut other = Dijkstra::with_queue(QueueKind::Binary);
        d.potentials_pair(&mut other, &grid, a, b, &mut pa, &mut pb)
            .unwrap();
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&pa), bits(&va), "seed {seed}");
        assert_eq!(bits(&pb), bits(&vb), "seed {seed}");
    }
}
