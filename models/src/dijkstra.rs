//! Exact 8-connected Dijkstra potentials over a cost grid: the surfaces VA and VB of the paper.
//!
//! A cell has a cost c ≥ 0, or `f64::INFINITY` when it cannot be entered. The edge between
//! neighbours a and b costs `step × (c_a + c_b) / 2`, with step 1 for orthogonal and √2 for
//! diagonal moves (see [`edge_cost`]); costs are symmetric, so V = VA + VB is minimal exactly on
//! the minimum-cost paths between A and B. A diagonal move needs both orthogonal neighbours it
//! passes to be traversable (no corner cutting, the MovingAI rule). With every c = 1 the
//! potential is the MovingAI octile distance.
//!
//! The potential is the fixed point of V(i,j) = min over neighbours (k,l) of
//! [V(i,j), V(k,l) + c_kl]; it does not depend on how the queue breaks ties, so all queues of
//! [`QueueKind`] give bit-identical results.

use std::cmp::Reverse;
use std::collections::BinaryHeap;
use std::f64::consts::SQRT_2;

use thiserror::Error;

use crate::grid::Grid;

/// What was wrong with a cost grid or a potential query.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DijkstraError {
    /// The cost vector does not have `width × height` entries.
    #[error("cost grid of {width}×{height} needs {expected} costs, got {found}")]
    LengthMismatch {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
        /// `width × height`.
        expected: usize,
        /// Length of the vector given.
        found: usize,
    },
    /// A cost is negative, NaN or negative infinity.
    #[error("cost at row {row}, column {col} is {value}, expected a finite value ≥ 0 or +inf")]
    BadCost {
        /// Row of the cell.
        row: usize,
        /// Column of the cell.
        col: usize,
        /// The cost found.
        value: f64,
    },
    /// The grid is too large for 32-bit cell indices.
    #[error("cost grid of {width}×{height} is too large")]
    TooLarge {
        /// Columns.
        width: usize,
        /// Rows.
        height: usize,
    },
    /// A cell index is outside the grid.
    #[error("cell index {cell_idx} is outside the grid of {n_cells} cells")]
    CellOutOfRange {
        /// The index given.
        cell_idx: usize,
        /// Number of cells in the grid.
        n_cells: usize,
    },
}

/// The cost of moving between neighbours with costs `c_a` and `c_b`: `step × (c_a + c_b) / 2`.
#[inline]
pub fn edge_cost(c_a: f64, c_b: f64, diagonal: bool) -> f64 {
    let step = if diagonal { SQRT_2 } else { 1.0 };
    // Halving is exact, so this is the same value as the internal `step * (h_a + h_b)`.
    step * (c_a * 0.5 + c_b * 0.5)
}

/// Per-cell traversal costs of a rectangular grid, row-major (`cell_idx = row * width + col`).
///
/// Invariant: every cost is finite and ≥ 0, or `+inf` (not traversable); the padded half-cost
/// array used by [`Dijkstra`] is built once here.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CostGrid {
    width: usize,
    height: usize,
    cost: Vec<f64>,
    /// `cost / 2` on a grid with one extra row and column of `+inf` on every side.
    padded_half: Vec<f64>,
}

impl CostGrid {
    /// A grid from row-major costs; each must be finite and ≥ 0, or `f64::INFINITY`.
    pub fn new(width: usize, height: usize, cost: Vec<f64>) -> Result<Self, DijkstraError> {
        let mut grid = CostGrid {
            cost,
            ..CostGrid::default()
        };
        grid.fill_padded(width, height)?;
        Ok(grid)
    }

    /// Replaces the grid's size and costs, reusing its buffers (no allocation once they are
    /// large enough). On an error the grid is left empty.
    pub fn reset(
        &mut self,
        width: usize,
        height: usize,
        cost: &[f64],
    ) -> Result<(), DijkstraError> {
        self.cost.clear();
        self.cost.extend_from_slice(cost);
        let r = self.fill_padded(width, height);
        if r.is_err() {
            self.width = 0;
            self.height = 0;
            self.cost.clear();
            self.padded_half.clear();
        }
        r
    }

    /// Checks `self.cost` against the size and lays out the padded half-costs.
    fn fill_padded(&mut self, width: usize, height: usize) -> Result<(), DijkstraError> {
        let cost = &self.cost;
        let expected = width.checked_mul(height);
        if expected != Some(cost.len()) {
            return Err(DijkstraError::LengthMismatch {
                width,
                height,
                expected: expected.unwrap_or(usize::MAX),
                found: cost.len(),
            });
        }
        let padded_len = (width + 2)
            .checked_mul(height + 2)
            .filter(|&n| n <= u32::MAX as usize);
        let Some(padded_len) = padded_len else {
            return Err(DijkstraError::TooLarge { width, height });
        };
        if let Some(i) = cost.iter().position(|&c| c.is_nan() || c < 0.0) {
            return Err(DijkstraError::BadCost {
                row: i / width,
                col: i % width,
                value: cost[i],
            });
        }
        let pw = width + 2;
        self.padded_half.clear();
        self.padded_half.resize(padded_len, f64::INFINITY);
        for (row, costs) in cost.chunks_exact(width.max(1)).enumerate().take(height) {
            let start = (row + 1) * pw + 1;
            for (h, &c) in self.padded_half[start..start + width].iter_mut().zip(costs) {
                *h = c * 0.5;
            }
        }
        self.width = width;
        self.height = height;
        Ok(())
    }

    /// A grid where free cells cost `free_cost` and blocked cells are not traversable.
    pub fn from_blocked(blocked: &Grid<bool>, free_cost: f64) -> Result<Self, DijkstraError> {
        let cost = blocked
            .data()
            .iter()
            .map(|&b| if b { f64::INFINITY } else { free_cost })
            .collect();
        CostGrid::new(blocked.width(), blocked.height(), cost)
    }

    /// Number of columns.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Number of rows.
    pub fn height(&self) -> usize {
        self.height
    }

    /// Number of cells.
    pub fn n_cells(&self) -> usize {
        self.cost.len()
    }

    /// All costs, row-major.
    pub fn costs(&self) -> &[f64] {
        &self.cost
    }

    /// The cost of a cell, or `None` outside the grid.
    pub fn cost(&self, cell_idx: usize) -> Option<f64> {
        self.cost.get(cell_idx).copied()
    }

    /// True when the cell is inside the grid and can be entered.
    pub fn is_traversable(&self, cell_idx: usize) -> bool {
        self.cost(cell_idx).is_some_and(|c| c < f64::INFINITY)
    }

    /// The cells reachable from `cell_idx` in one move, with the cost of that move.
    ///
    /// Applies the corner rule; empty when `cell_idx` is outside the grid or not traversable.
    pub fn neighbours(&self, cell_idx: usize) -> impl Iterator<Item = (usize, f64)> + '_ {
        let pw = self.width + 2;
        let ok = self.is_traversable(cell_idx);
        let p = if ok {
            (cell_idx / self.width + 1) * pw + cell_idx % self.width + 1
        } else {
            0
        };
        let half = &self.padded_half;
        MOVES.iter().filter_map(move |m| {
            if !ok {
                return None;
            }
            let q = offset(p, m.dr, m.dc, pw);
            let free = |i: usize| half[i] < f64::INFINITY;
            if !free(q) {
                return None;
            }
            if m.diagonal && !(free(offset(p, m.dr, 0, pw)) && free(offset(p, 0, m.dc, pw))) {
                return None;
            }
            let (r, c) = (q / pw - 1, q % pw - 1);
            let step = if m.diagonal { SQRT_2 } else { 1.0 };
            Some((r * self.width + c, step * (half[p] + half[q])))
        })
    }

    #[inline]
    fn padded(&self, cell_idx: usize) -> usize {
        (cell_idx / self.width + 1) * (self.width + 2) + cell_idx % self.width + 1
    }
}

struct Move {
    dr: isize,
    dc: isize,
    diagonal: bool,
}

const MOVES: [Move; 8] = [
    Move {
        dr: -1,
        dc: 0,
        diagonal: false,
    },
    Move {
        dr: 1,
        dc: 0,
        diagonal: false,
    },
    Move {
        dr: 0,
        dc: -1,
        diagonal: false,
    },
    Move {
        dr: 0,
        dc: 1,
        diagonal: false,
    },
    Move {
        dr: -1,
        dc: -1,
        diagonal: true,
    },
    Move {
        dr: -1,
        dc: 1,
        diagonal: true,
    },
    Move {
        dr: 1,
        dc: -1,
        diagonal: true,
    },
    Move {
        dr: 1,
        dc: 1,
        diagonal: true,
    },
];

#[inline]
fn offset(p: usize, dr: isize, dc: isize, pw: usize) -> usize {
    (p as isize + dr * pw as isize + dc) as usize
}

/// Which priority queue [`Dijkstra`] uses; all give bit-identical potentials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum QueueKind {
    /// Buckets of width just under the smallest edge cost (Dial's method for real costs): every
    /// cell in the lowest bucket is final, so a bucket is settled in any order without sorting.
    /// Falls back to [`QueueKind::Radix`] when a traversable cell costs 0 or the largest cost is
    /// more than [`MAX_BUCKET_COST_RATIO`] times the smallest.
    #[default]
    Bucket,
    /// A radix heap on the bit pattern of the (non-negative) f64 keys.
    Radix,
    /// `std::collections::BinaryHeap` with lazy deletion: the textbook reference.
    Binary,
}

/// A monotone radix heap: keys are non-negative f64 bit patterns, which order like the floats.
///
/// Bucket 0 holds keys equal to `last` (the last key popped); bucket i ≥ 1 holds keys whose
/// highest bit differing from `last` is bit i − 1. Each pop refills bucket 0 from the first
/// non-empty bucket, so an entry moves down at most 64 times in all.
#[derive(Debug, Default)]
struct RadixHeap {
    last: u64,
    len: usize,
    non_empty: u128,
    buckets: Vec<Vec<(u64, u32)>>,
}

impl RadixHeap {
    fn clear(&mut self) {
        if self.buckets.len() != 65 {
            self.buckets = (0..65).map(|_| Vec::new()).collect();
        }
        for b in &mut self.buckets {
            b.clear();
        }
        self.last = 0;
        self.len = 0;
        self.non_empty = 0;
    }

    #[inline]
    fn bucket_of(key: u64, last: u64) -> usize {
        (64 - (key ^ last).leading_zeros()) as usize
    }

    #[inline]
    fn push(&mut self, key: u64, value: u32) {
        debug_assert!(key >= self.last, "radix heap keys must not decrease");
        let b = Self::bucket_of(key, self.last);
        self.buckets[b].push((key, value));
        self.non_empty |= 1 << b;
        self.len += 1;
    }

    #[inline]
    fn pop(&mut self) -> Option<(u64, u32)> {
        if self.len == 0 {
            return None;
        }
        if self.non_empty & 1 == 0 {
            let i = self.non_empty.trailing_zeros() as usize;
            let mut from = std::mem::take(&mut self.buckets[i]);
            self.last = from.iter().map(|&(k, _)| k).min().unwrap_or(self.last);
            for &(k, v) in &from {
                let b = Self::bucket_of(k, self.last);
                self.buckets[b].push((k, v));
                self.non_empty |= 1 << b;
            }
            from.clear();
            self.buckets[i] = from;
            self.non_empty &= !(1 << i);
        }
        let item = self.buckets[0].pop();
        if self.buckets[0].is_empty() {
            self.non_empty &= !1;
        }
        self.len -= 1;
        item
    }
}

/// The largest ratio of largest to smallest traversable cost for which [`QueueKind::Bucket`]
/// uses buckets (their number grows with it).
pub const MAX_BUCKET_COST_RATIO: f64 = 1024.0;

/// Dial's buckets over real keys: bucket k holds keys in [k·δ, (k+1)·δ), δ below every edge cost.
#[derive(Debug, Default)]
struct BucketQueue {
    buckets: Vec<Vec<u32>>,
    fallback: RadixHeap,
}

enum Queue {
    Bucket(BucketQueue),
    Radix(RadixHeap),
    Binary(BinaryHeap<Reverse<(u64, u32)>>),
}

/// A Dijkstra solver that owns its buffers, so repeated potentials do not allocate once warm.
pub struct Dijkstra {
    dist: Vec<f64>,
    queue: Queue,
}

impl Default for Dijkstra {
    fn default() -> Self {
        Dijkstra::new()
    }
}

impl std::fmt::Debug for Dijkstra {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Dijkstra")
            .field("queue", &self.queue_kind())
            .finish_non_exhaustive()
    }
}

impl Dijkstra {
    /// A solver with the default queue.
    pub fn new() -> Self {
        Dijkstra::with_queue(QueueKind::default())
    }

    /// A solver with the given queue.
    pub fn with_queue(kind: QueueKind) -> Self {
        let queue = match kind {
            QueueKind::Bucket => Queue::Bucket(BucketQueue::default()),
            QueueKind::Radix => Queue::Radix(RadixHeap::default()),
            QueueKind::Binary => Queue::Binary(BinaryHeap::new()),
        };
        Dijkstra {
            dist: Vec::new(),
            queue,
        }
    }

    /// The queue this solver uses.
    pub fn queue_kind(&self) -> QueueKind {
        match self.queue {
            Queue::Bucket(_) => QueueKind::Bucket,
            Queue::Radix(_) => QueueKind::Radix,
            Queue::Binary(_) => QueueKind::Binary,
        }
    }

    /// The potential of every cell with `source` as ground node (potential 0), row-major in `out`.
    ///
    /// Cells that cannot be reached, and all cells when `source` is not traversable, get
    /// `f64::INFINITY`.
    pub fn potential(
        &mut self,
        grid: &CostGrid,
        source: usize,
        out: &mut Vec<f64>,
    ) -> Result<(), DijkstraError> {
        self.run(grid, source, None, out).map(|_| ())
    }

    /// Like [`Dijkstra::potential`], but stops once `target` is settled and returns its potential
    /// (`f64::INFINITY` when unreachable).
    ///
    /// After an early stop, cells with a potential ≤ the target's are exact; the others hold an
    /// upper bound (possibly `f64::INFINITY`).
    pub fn potential_until(
        &mut self,
        grid: &CostGrid,
        source: usize,
        target: usize,
        out: &mut Vec<f64>,
    ) -> Result<f64, DijkstraError> {
        check_cell(grid, target)?;
        let v = self.run(grid, source, Some(target), out)?;
        Ok(v)
    }

    fn run(
        &mut self,
        grid: &CostGrid,
        source: usize,
        target: Option<usize>,
        out: &mut Vec<f64>,
    ) -> Result<f64, DijkstraError> {
        check_cell(grid, source)?;
        let half = &grid.padded_half[..];
        let dist = &mut self.dist;
        dist.clear();
        dist.resize(half.len(), f64::INFINITY);
        let src = grid.padded(source);
        let stop = target.map(|t| grid.padded(t)).unwrap_or(usize::MAX);
        if half[src] < f64::INFINITY {
            dist[src] = 0.0;
            let pw = grid.width + 2;
            match &mut self.queue {
                Queue::Bucket(q) => match bucket_width(grid) {
                    Some((delta, n_buckets)) => {
                        run_buckets(&mut q.buckets, delta, n_buckets, half, dist, src, stop, pw)
                    }
                    None => run_radix(&mut q.fallback, half, dist, src, stop, pw),
                },
                Queue::Radix(q) => run_radix(q, half, dist, src, stop, pw),
                Queue::Binary(q) => {
                    q.clear();
                    q.push(Reverse((0, src as u32)));
                    while let Some(Reverse((key, u))) = q.pop() {
                        let u = u as usize;
                        if key != dist[u].to_bits() {
                            continue;
                        }
                        if u == stop {
                            break;
                        }
                        relax(half, dist, u, pw, |k, v| q.push(Reverse((k, v))));
                    }
                }
            }
        }
        let (w, pw) = (grid.width, grid.width + 2);
        out.clear();
        out.reserve(grid.n_cells());
        for row in 0..grid.height {
            let start = (row + 1) * pw + 1;
            out.extend_from_slice(&dist[start..start + w]);
        }
        Ok(target.map(|t| out[t]).unwrap_or(0.0))
    }
}

fn run_radix(
    q: &mut RadixHeap,
    half: &[f64],
    dist: &mut [f64],
    src: usize,
    stop: usize,
    pw: usize,
) {
    q.clear();
    q.push(0, src as u32);
    while let Some((key, u)) = q.pop() {
        let u = u as usize;
        if key != dist[u].to_bits() {
            continue;
        }
        if u == stop {
            break;
        }
        relax(half, dist, u, pw, |k, v| q.push(k, v));
    }
}

/// The bucket width δ and the number of buckets in the ring, or `None` when buckets do not fit
/// (a zero cost, or costs spread wider than [`MAX_BUCKET_COST_RATIO`]).
fn bucket_width(grid: &CostGrid) -> Option<(f64, usize)> {
    let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
    for &c in &grid.cost {
        if c < f64::INFINITY {
            lo = lo.min(c);
            hi = hi.max(c);
        }
    }
    if !(lo > 0.0 && hi <= lo * MAX_BUCKET_COST_RATIO) {
        return None;
    }
    // Every edge costs at least `lo` (orthogonal, both ends at `lo`). The margin keeps a
    // relaxed key out of its parent's bucket despite rounding in `key / δ`.
    let delta = lo * (1.0 - 1e-6);
    let max_edge = SQRT_2 * hi;
    Some((delta, (max_edge / delta).ceil() as usize + 2))
}

/// Dijkstra with Dial's buckets of width `delta` (below every edge cost).
///
/// A cell in the lowest non-empty bucket cannot be improved: anything still to be settled is
/// at least that bucket's lower bound, and one more edge adds more than a bucket width. So each
/// bucket is settled in any order; the result is the same fixed point as with a heap.
#[allow(clippy::too_many_arguments)]
fn run_buckets(
    buckets: &mut Vec<Vec<u32>>,
    delta: f64,
    n_buckets: usize,
    half: &[f64],
    dist: &mut [f64],
    src: usize,
    stop: usize,
    pw: usize,
) {
    let inv = 1.0 / delta;
    let bucket_of = |key: f64| (key * inv) as usize;
    if buckets.len() < n_buckets {
        buckets.resize_with(n_buckets, Vec::new);
    }
    for b in buckets.iter_mut() {
        b.clear();
    }
    buckets[0].push(src as u32);
    let mut pending = 1usize;
    let mut k = 0usize;
    while pending > 0 {
        let slot = k % n_buckets;
        let mut cur = std::mem::take(&mut buckets[slot]);
        pending -= cur.len();
        for &u in &cur {
            let u = u as usize;
            // Stale: the cell was improved into an earlier bucket and settled there.
            if bucket_of(dist[u]) != k {
                continue;
            }
            if u == stop {
                buckets[slot] = cur;
                return;
            }
            relax(half, dist, u, pw, |key, v| {
                let b = bucket_of(f64::from_bits(key));
                debug_assert!(b > k && b < k + n_buckets);
                buckets[b % n_buckets].push(v);
                pending += 1;
            });
        }
        cur.clear();
        buckets[slot] = cur;
        k += 1;
    }
}

/// Relaxes the 8 moves out of settled padded cell `u`.
///
/// PERF: the border of `+inf` cells makes every neighbour index valid without a bounds branch
/// on the grid edge, and a blocked cell is just an infinite half cost.
#[inline(always)]
fn relax(half: &[f64], dist: &mut [f64], u: usize, pw: usize, mut push: impl FnMut(u64, u32)) {
    let d = dist[u];
    let hu = half[u];
    let (n, s, wst, e) = (u - pw, u + pw, u - 1, u + 1);
    let (hn, hs, hw, he) = (half[n], half[s], half[wst], half[e]);
    let (fn_, fs, fw, fe) = (
        hn < f64::INFINITY,
        hs < f64::INFINITY,
        hw < f64::INFINITY,
        he < f64::INFINITY,
    );
    let mut try_cell = |v: usize, w: f64| {
        let nd = d + w;
        if nd < dist[v] {
            dist[v] = nd;
            push(nd.to_bits(), v as u32);
        }
    };
    if fn_ {
        try_cell(n, hu + hn);
    }
    if fs {
        try_cell(s, hu + hs);
    }
    if fw {
        try_cell(wst, hu + hw);
    }
    if fe {
        try_cell(e, hu + he);
    }
    let diag = |v: usize| SQRT_2 * (hu + half[v]);
    if fn_ && fw && half[n - 1] < f64::INFINITY {
        try_cell(n - 1, diag(n - 1));
    }
    if fn_ && fe && half[n + 1] < f64::INFINITY {
        try_cell(n + 1, diag(n + 1));
    }
    if fs && fw && half[s - 1] < f64::INFINITY {
        try_cell(s - 1, diag(s - 1));
    }
    if fs && fe && half[s + 1] < f64::INFINITY {
        try_cell(s + 1, diag(s + 1));
    }
}

fn check_cell(grid: &CostGrid, cell_idx: usize) -> Result<(), DijkstraError> {
    if cell_idx < grid.n_cells() {
        Ok(())
    } else {
        Err(DijkstraError::CellOutOfRange {
            cell_idx,
            n_cells: grid.n_cells(),
        })
    }
}

/// An optimal path from `from` back to the ground node of `potential`, both ends included.
///
/// Each step goes to the neighbour k minimising `potential[k] + edge cost`, which for a
/// potential computed by [`Dijkstra`] equals the current cell's potential. `None` when the
/// potential does not fit the grid, `from` is outside it or unreachable, or the descent does not
/// reach potential 0 (which can happen on plateaus of zero-cost cells).
pub fn descend_path(grid: &CostGrid, potential: &[f64], from: usize) -> Option<Vec<usize>> {
    if potential.len() != grid.n_cells() || from >= grid.n_cells() {
        return None;
    }
    let mut cur = from;
    if potential[cur].is_nan() || potential[cur] == f64::INFINITY {
        return None;
    }
    let mut path = vec![cur];
    while potential[cur] > 0.0 {
        if path.len() > grid.n_cells() {
            return None;
        }
        let (next, _) = grid
            .neighbours(cur)
            .map(|(k, w)| (k, (potential[k] + w, potential[k])))
            .filter(|&(_, (via, pk))| via <= potential[cur] && pk < f64::INFINITY)
            .min_by(|a, b| a.1.partial_cmp(&b.1).unwrap_or(std::cmp::Ordering::Equal))?;
        cur = next;
        path.push(cur);
    }
    Some(path)
}

/// The length of a path of consecutive neighbour cells in cell units: 1 per orthogonal step and
/// √2 per diagonal one (the octile metric). `None` when two consecutive cells are not neighbours.
pub fn path_length(grid: &CostGrid, path: &[usize]) -> Option<f64> {
    let w = grid.width.max(1);
    let (mut orth, mut diag) = (0usize, 0usize);
    for pair in path.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if a >= grid.n_cells() || b >= grid.n_cells() {
            return None;
        }
        let dr = (a / w).abs_diff(b / w);
        let dc = (a % w).abs_diff(b % w);
        match (dr, dc) {
            (0, 1) | (1, 0) => orth += 1,
            (1, 1) => diag += 1,
            _ => return None,
        }
    }
    Some(orth as f64 + diag as f64 * SQRT_2)
}

/// The cost of a path of consecutive neighbour cells: the sum of its [`edge_cost`]s.
/// `None` when a step is not a legal move.
pub fn path_cost(grid: &CostGrid, path: &[usize]) -> Option<f64> {
    let mut total = 0.0;
    for pair in path.windows(2) {
        let (_, w) = grid.neighbours(pair[0]).find(|&(k, _)| k == pair[1])?;
        total += w;
    }
    Some(total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radix_heap_pops_in_order() {
        let mut q = RadixHeap::default();
        q.clear();
        let keys = [5.0f64, 1.5, 3.25, 1.5, 100.0, 0.0, 7.0];
        for (i, k) in keys.iter().enumerate() {
            q.push(k.to_bits(), i as u32);
        }
        let mut popped = Vec::new();
        while let Some((k, _)) = q.pop() {
            popped.push(f64::from_bits(k));
            // Monotone use: push a key at or above the last one popped.
            if popped.len() == 2 {
                q.push(2.0f64.to_bits(), 99);
            }
        }
        assert_eq!(popped, vec![0.0, 1.5, 1.5, 2.0, 3.25, 5.0, 7.0, 100.0]);
    }

    #[test]
    fn corner_rule_blocks_diagonal() {
        let inf = f64::INFINITY;
        // . @
        // @ .
        let g = CostGrid::new(2, 2, vec![1.0, inf, inf, 1.0]).unwrap();
        let mut d = Dijkstra::new();
        let mut out = Vec::new();
        d.potential(&g, 0, &mut out).unwrap();
        assert_eq!(out, vec![0.0, inf, inf, inf]);
        let g = CostGrid::new(2, 2, vec![1.0, 1.0, inf, 1.0]).unwrap();
        d.potential(&g, 0, &mut out).unwrap();
        assert_eq!(out, vec![0.0, 1.0, inf, 2.0]);
    }

    #[test]
    fn bad_costs_are_rejected() {
        assert!(matches!(
            CostGrid::new(2, 1, vec![1.0, -1.0]),
            Err(DijkstraError::BadCost { row: 0, col: 1, .. })
        ));
        assert!(matches!(
            CostGrid::new(2, 2, vec![1.0]),
            Err(DijkstraError::LengthMismatch { found: 1, .. })
        ));
        assert!(CostGrid::new(1, 1, vec![f64::NAN]).is_err());
        assert!(CostGrid::new(1, 1, vec![f64::NEG_INFINITY]).is_err());
        let g = CostGrid::new(1, 1, vec![1.0]).unwrap();
        let mut out = Vec::new();
        assert!(Dijkstra::new().potential(&g, 1, &mut out).is_err());
    }
}
