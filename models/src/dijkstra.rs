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
    /// Per padded cell, bit i set when move `MOVES[i]` out of it is legal (both ends
    /// traversable, and for a diagonal both orthogonal cells it passes); 0 on blocked cells.
    moves: Vec<u8>,
    /// Scratch: 1 per traversable padded cell, 0 otherwise (used to build `moves`).
    free: Vec<u8>,
    /// Smallest traversable cost (`+inf` when there is none).
    lo: f64,
    /// Largest traversable cost (0 when there is none).
    hi: f64,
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
            self.moves.clear();
            self.free.clear();
            self.lo = f64::INFINITY;
            self.hi = 0.0;
        }
        r
    }

    /// Checks `self.cost` against the size and lays out the padded half-costs.
    fn fill_padded(&mut self, width: usize, height: usize) -> Result<(), DijkstraError> {
        let cost = &self.cost;
        check_len(width, height, cost.len())?;
        let padded_len = padded_len(width, height)?;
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
        // PERF: one pass lays out the half costs and the smallest and largest traversable cost.
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for (row, costs) in cost.chunks_exact(width.max(1)).enumerate().take(height) {
            let start = (row + 1) * pw + 1;
            for (h, &c) in self.padded_half[start..start + width].iter_mut().zip(costs) {
                *h = c * 0.5;
                if c < f64::INFINITY {
                    lo = lo.min(c);
                    hi = hi.max(c);
                }
            }
        }
        // PERF: the corner rule and blocked neighbours are folded into one byte per cell here,
        // once per grid, so the bucket queue's inner loop selects moves without branching on
        // neighbour costs. The byte is bit logic on the eight neighbours' traversability.
        // Traversability as one byte per padded cell, then the move bytes from it.
        let free = &mut self.free;
        free.clear();
        free.extend(
            self.padded_half
                .iter()
                .map(|&h| u8::from(h < f64::INFINITY)),
        );
        lay_out_moves(free, width, height, &mut self.moves);
        self.lo = lo;
        self.hi = hi;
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
        padded_index(self.width, cell_idx)
    }
}

/// The padded index of row-major cell `cell_idx` of a grid `width` cells wide.
fn padded_index(width: usize, cell_idx: usize) -> usize {
    (cell_idx / width + 1) * (width + 2) + cell_idx % width + 1
}

/// That `free` is a `width × height` grid and `cells` are cells of it.
fn check_free_grid(
    width: usize,
    height: usize,
    free: &[u8],
    cells: [usize; 2],
) -> Result<(), DijkstraError> {
    check_len(width, height, free.len())?;
    cells
        .into_iter()
        .try_for_each(|c| check_index(c, free.len()))
}

/// That a row-major array of `len` values is a `width × height` grid.
fn check_len(width: usize, height: usize, len: usize) -> Result<(), DijkstraError> {
    let expected = width.checked_mul(height);
    if expected == Some(len) {
        Ok(())
    } else {
        Err(DijkstraError::LengthMismatch {
            width,
            height,
            expected: expected.unwrap_or(usize::MAX),
            found: len,
        })
    }
}

/// (width + 2) × (height + 2), the length of a grid's padded layout, when it fits u32 indices.
fn padded_len(width: usize, height: usize) -> Result<usize, DijkstraError> {
    (width + 2)
        .checked_mul(height + 2)
        .filter(|&n| n <= u32::MAX as usize)
        .ok_or(DijkstraError::TooLarge { width, height })
}

/// The move bytes of a `width × height` grid from its padded traversability `free` (1 or 0 per
/// padded cell): bit i of a cell's byte set when move `MOVES[i]` out of it is legal (both ends
/// traversable, and for a diagonal both orthogonal cells it passes); 0 on blocked cells.
///
/// PERF: byte arithmetic on shifted slices, row by row, which the compiler turns into 16-byte
/// vector ops.
fn lay_out_moves(free: &[u8], width: usize, height: usize, moves: &mut Vec<u8>) {
    let pw = width + 2;
    moves.clear();
    moves.resize(free.len(), 0);
    for row in 1..=height {
        let (up, mid, down) = (
            &free[(row - 1) * pw..row * pw],
            &free[row * pw..(row + 1) * pw],
            &free[(row + 1) * pw..(row + 2) * pw],
        );
        let row_moves = &mut moves[row * pw + 1..row * pw + 1 + width];
        // Column c of `moves` is padded column c + 1; each slice below starts at the
        // neighbour column it reads (c, c + 1 or c + 2).
        let cols = row_moves
            .iter_mut()
            .zip(&mid[1..=width])
            .zip(
                up[..width]
                    .iter()
                    .zip(&up[1..=width])
                    .zip(&up[2..width + 2]),
            )
            .zip(mid[..width].iter().zip(&mid[2..width + 2]))
            .zip(
                down[..width]
                    .iter()
                    .zip(&down[1..=width])
                    .zip(&down[2..width + 2]),
            );
        for ((((m, &c), ((&u_w, &u), &u_e)), (&w, &e)), ((&d_w, &d), &d_e)) in cols {
            let (nw, ne, sw, se) = (u_w & u & w, u_e & u & e, d_w & d & w, d_e & d & e);
            // Bit i is move MOVES[i]: N, S, W, E, NW, NE, SW, SE.
            let bits = u | d << 1 | w << 2 | e << 3 | nw << 4 | ne << 5 | sw << 6 | se << 7;
            *m = bits * c;
        }
    }
}

/// The word of 64 cells: bit k set when cell k is not 0.
///
/// PERF: eight cells at a time. Adding 0x7f to each byte's low seven bits sets its high bit
/// when any of them is set (no carry leaves the byte), and or-ing the byte in adds its own high
/// bit; one multiply then gathers the eight high bits (moved to each byte's bit 0) into the
/// top byte, cell k at bit k. A compare and shift per cell took about a third of the fill.
#[inline]
fn open_bits(cells: &[u8; 64]) -> u64 {
    const LOW7: u64 = 0x7f7f_7f7f_7f7f_7f7f;
    const HIGH: u64 = 0x8080_8080_8080_8080;
    const GATHER: u64 = 0x0102_0408_1020_4080;
    let mut word = 0u64;
    for (k, eight) in cells.chunks_exact(8).enumerate() {
        let x = u64::from_le_bytes(eight.try_into().expect("8 cells"));
        let nonzero = (((x & LOW7) + LOW7) | x) & HIGH;
        word |= ((nonzero >> 7).wrapping_mul(GATHER) >> 56) << (8 * k);
    }
    word
}

/// Closes `reached` (a row of bits, 64 cells a word, cell k of word w at bit k) along the free
/// runs of `open`: every open cell joined to a reached one by open cells of the row is reached.
/// `reached` must lie within `open`.
fn fill_along(open: &[u64], reached: &mut [u64]) {
    debug_assert_eq!(open.len(), reached.len());
    // Toward higher cells: adding the reached cells to the open ones carries through each run
    // from its lowest reached cell to its end; the bits that flip (and the reached ones) are
    // the run's cells from there on. The carry out of a word enters the next one at bit 0.
    let mut carry = false;
    for (r, &o) in reached.iter_mut().zip(open) {
        let (sum, c1) = o.overflowing_add(*r);
        let (sum, c2) = sum.overflowing_add(u64::from(carry));
        // A carry into a closed bit 0 stops there: it is no cell of a run. A carry leaves the
        // word only through an open bit 63 that the fill reached.
        *r = o & ((sum ^ o) | *r);
        carry = c1 | c2;
    }
    // Toward lower cells: the same on the bit-reversed words, from the last word down.
    let mut carry = false;
    for (r, &o) in reached.iter_mut().zip(open).rev() {
        let (ro, rr) = (o.reverse_bits(), r.reverse_bits());
        let (sum, c1) = ro.overflowing_add(rr);
        let (sum, c2) = sum.overflowing_add(u64::from(carry));
        let filled = ro & ((sum ^ ro) | rr);
        carry = c1 | c2;
        *r = filled.reverse_bits();
    }
}

/// Depth-first flood fill over the move bytes of a padded grid (row length `pw`) from padded
/// cell `src`, when `src_free`, marking `seen`; true when padded cell `stop` was reached (the
/// fill stops there).
fn flood_moves(
    moves: &[u8],
    src_free: bool,
    src: usize,
    stop: usize,
    pw: usize,
    seen: &mut Vec<bool>,
    stack: &mut Vec<u32>,
) -> bool {
    seen.clear();
    seen.resize(moves.len(), false);
    stack.clear();
    if src_free {
        seen[src] = true;
        stack.push(src as u32);
    }
    let pw = pw as isize;
    // Bit i of a cell's `moves` byte is `MOVES[i]`.
    let offsets = MOVES.map(|m| m.dr * pw + m.dc);
    while let Some(u) = stack.pop() {
        let u = u as usize;
        if u == stop {
            return true;
        }
        let m = moves[u];
        for (bit, &off) in offsets.iter().enumerate() {
            if (m >> bit) & 1 != 0 {
                // Padding keeps a legal move's target inside the padded grid.
                let v = u.wrapping_add_signed(off);
                if !seen[v] {
                    seen[v] = true;
                    stack.push(v as u32);
                }
            }
        }
    }
    false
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
    /// The previous loops of [`QueueKind::Bucket`] (same results), kept so that benchmarks can
    /// compare the two in one run.
    #[doc(hidden)]
    BucketPrev,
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

/// Dial's buckets over real keys: bucket k holds keys in [(k − ½)·δ, (k + ½)·δ), δ below every
/// edge cost.
#[derive(Debug, Default)]
struct BucketQueue {
    ring: Ring,
    /// Set for [`QueueKind::BucketPrev`]: run the previous bucket loops.
    prev: bool,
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
    /// Flood-fill buffers of [`Dijkstra::reachable`]: padded marks and the cell stack.
    seen: Vec<bool>,
    stack: Vec<u32>,
    /// The padded traversability and move bytes of [`Dijkstra::reaches_free_by_moves`].
    pad: Vec<u8>,
    pad_moves: Vec<u8>,
    /// The rows of bits of [`Dijkstra::reaches_free`]: the open cells, then the reached ones.
    row_bits: Vec<u64>,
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
            QueueKind::BucketPrev => Queue::Bucket(BucketQueue {
                prev: true,
                ..BucketQueue::default()
            }),
            QueueKind::Radix => Queue::Radix(RadixHeap::default()),
            QueueKind::Binary => Queue::Binary(BinaryHeap::new()),
        };
        Dijkstra {
            dist: Vec::new(),
            queue,
            seen: Vec::new(),
            stack: Vec::new(),
            pad: Vec::new(),
            pad_moves: Vec::new(),
            row_bits: Vec::new(),
        }
    }

    /// The queue this solver uses.
    pub fn queue_kind(&self) -> QueueKind {
        match self.queue {
            Queue::Bucket(BucketQueue { prev: true, .. }) => QueueKind::BucketPrev,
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

    /// Which cells the potential from `source` reaches, row-major in `out`: exactly the cells
    /// where [`Dijkstra::potential`] is finite (none when `source` is not traversable), found by
    /// a flood fill over the same legal moves, with no queue and no arithmetic.
    pub fn reachable(
        &mut self,
        grid: &CostGrid,
        source: usize,
        out: &mut Vec<bool>,
    ) -> Result<(), DijkstraError> {
        check_cell(grid, source)?;
        self.flood(grid, source, usize::MAX);
        let (w, pw) = (grid.width, grid.width + 2);
        out.clear();
        out.reserve(grid.n_cells());
        for row in 0..grid.height {
            let start = (row + 1) * pw + 1;
            out.extend_from_slice(&self.seen[start..start + w]);
        }
        Ok(())
    }

    /// Whether the potential from `source` reaches `target` (is finite there): the flood fill
    /// of [`Dijkstra::reachable`], stopped as soon as it gets to `target`.
    pub fn reaches(
        &mut self,
        grid: &CostGrid,
        source: usize,
        target: usize,
    ) -> Result<bool, DijkstraError> {
        check_cell(grid, source)?;
        check_cell(grid, target)?;
        Ok(self.flood(grid, source, grid.padded(target)))
    }

    /// [`Dijkstra::reaches`] on the `width × height` grid whose traversable cells are those
    /// where `free` (row-major) is not 0, with the same moves and corner rule, without building
    /// a [`CostGrid`]: for a check of reachability alone, as on the whole known map.
    ///
    /// PERF: a fill over rows of bits, 64 cells a word. A diagonal move is legal only when both
    /// cells beside it are traversable (the corner rule), so it can always be made as two
    /// orthogonal moves: the cells reached are those of a fill over the four orthogonal moves.
    /// Each row holds the cells reached in it, closed along the row's free runs; a row that
    /// gained cells passes them to the rows above and below, until no row gains any. The fill
    /// by move bytes ([`Dijkstra::reaches_free_by_moves`]) took about 38 instructions a cell.
    pub fn reaches_free(
        &mut self,
        width: usize,
        height: usize,
        free: &[u8],
        source: usize,
        target: usize,
    ) -> Result<bool, DijkstraError> {
        check_free_grid(width, height, free, [source, target])?;
        padded_len(width, height)?;
        if free[source] == 0 {
            return Ok(false);
        }
        let words = width.div_ceil(64);
        let bits = &mut self.row_bits;
        bits.clear();
        bits.resize(2 * words * height, 0);
        let (open, reached) = bits.split_at_mut(words * height);
        for (cells, out) in free.chunks_exact(width).zip(open.chunks_exact_mut(words)) {
            // PERF: whole words from arrays of 64 cells, eight cells at a time (`open_bits`);
            // the row's last, partial word through a copy padded with closed cells.
            let mut chunks = cells.chunks_exact(64);
            for (word, chunk) in out.iter_mut().zip(&mut chunks) {
                let chunk: &[u8; 64] = chunk.try_into().expect("64 cells");
                *word = open_bits(chunk);
            }
            let rest = chunks.remainder();
            if !rest.is_empty() {
                // The cells past the row's end are closed.
                let mut last = [0u8; 64];
                last[..rest.len()].copy_from_slice(rest);
                out[words - 1] = open_bits(&last);
            }
        }
        let row_of = |i: usize| (i / width, i % width);
        let (sr, sc) = row_of(source);
        let (tr, tc) = row_of(target);
        let has =
            |r: &[u64], row: usize, col: usize| r[row * words + col / 64] >> (col % 64) & 1 != 0;
        let rows = &mut self.stack;
        rows.clear();
        let queued = &mut self.seen;
        queued.clear();
        queued.resize(height, false);
        reached[sr * words + sc / 64] = 1 << (sc % 64);
        let span = |row: usize| row * words..(row + 1) * words;
        fill_along(&open[span(sr)], &mut reached[span(sr)]);
        rows.push(sr as u32);
        queued[sr] = true;
        while let Some(row) = rows.pop() {
            let row = row as usize;
            queued[row] = false;
            if row == tr && has(reached, tr, tc) {
                return Ok(true);
            }
            for next in [row.wrapping_sub(1), row + 1] {
                if next >= height {
                    continue;
                }
                // The cells of `next` entered from `row`, new to `next`.
                let mut gained = false;
                for w in 0..words {
                    let (from, to) = (row * words + w, next * words + w);
                    let new = reached[from] & open[to] & !reached[to];
                    reached[to] |= new;
                    gained |= new != 0;
                }
                if gained {
                    fill_along(&open[span(next)], &mut reached[span(next)]);
                    if !queued[next] {
                        queued[next] = true;
                        rows.push(next as u32);
                    }
                }
            }
        }
        Ok(has(reached, tr, tc))
    }

    /// [`Dijkstra::reaches_free`] by a fill over the padded grid's move bytes, as
    /// [`Dijkstra::reaches`] fills: the same answers, kept as the reference for the tests and
    /// as the baseline of the benchmark.
    #[doc(hidden)]
    pub fn reaches_free_by_moves(
        &mut self,
        width: usize,
        height: usize,
        free: &[u8],
        source: usize,
        target: usize,
    ) -> Result<bool, DijkstraError> {
        check_free_grid(width, height, free, [source, target])?;
        let pw = width + 2;
        // A ring of blocked cells around the grid, then the same move bytes as a cost grid's,
        // so the fill follows the same moves and corner rule.
        let pad = &mut self.pad;
        pad.clear();
        pad.resize(padded_len(width, height)?, 0);
        for (row, cells) in free.chunks_exact(width.max(1)).enumerate().take(height) {
            let start = (row + 1) * pw + 1;
            for (p, &f) in pad[start..start + width].iter_mut().zip(cells) {
                *p = u8::from(f != 0);
            }
        }
        lay_out_moves(pad, width, height, &mut self.pad_moves);
        let (src, stop) = (padded_index(width, source), padded_index(width, target));
        Ok(flood_moves(
            &self.pad_moves,
            pad[src] != 0,
            src,
            stop,
            pw,
            &mut self.seen,
            &mut self.stack,
        ))
    }

    /// Marks in `self.seen` (padded) the cells reached from `source`; true when padded cell
    /// `stop` was among them (the fill stops there).
    fn flood(&mut self, grid: &CostGrid, source: usize, stop: usize) -> bool {
        let src = grid.padded(source);
        flood_moves(
            &grid.moves,
            grid.padded_half[src] < f64::INFINITY,
            src,
            stop,
            grid.width + 2,
            &mut self.seen,
            &mut self.stack,
        )
    }

    /// VA and VB at once: the potential from `a` into `va` with this solver, and from `b` into
    /// `vb` with `other` on a second thread (`std::thread::scope`).
    ///
    /// Opt-in concurrency: each potential is computed by its own solver exactly as
    /// [`Dijkstra::potential`] would, so the results are bit-identical to the two calls in
    /// sequence and do not depend on thread timing. Spawning a thread costs some tens of µs, so
    /// this pays off only on grids large enough and when a second core is free.
    #[allow(clippy::too_many_arguments)]
    pub fn potentials_pair(
        &mut self,
        other: &mut Dijkstra,
        grid: &CostGrid,
        a: usize,
        b: usize,
        va: &mut Vec<f64>,
        vb: &mut Vec<f64>,
    ) -> Result<(), DijkstraError> {
        check_cell(grid, a)?;
        check_cell(grid, b)?;
        std::thread::scope(|s| {
            let second = s.spawn(|| other.potential(grid, b, vb));
            let first = self.potential(grid, a, va);
            let second = second
                .join()
                .unwrap_or_else(|e| std::panic::resume_unwind(e));
            first.and(second)
        })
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
                Queue::Bucket(q) => {
                    let moves = &grid.moves[..];
                    let bucket = bucket_width(grid);
                    let uniform = grid.lo == grid.hi;
                    match bucket {
                        Some((delta, n)) => {
                            let run: BucketLoop = match (q.prev, uniform) {
                                (false, true) => run_buckets_uniform,
                                (false, false) => run_buckets::<false, false>,
                                (true, true) => run_buckets::<true, true>,
                                (true, false) => run_buckets::<false, true>,
                            };
                            run(&mut q.ring, delta, n, half, moves, dist, src, stop, pw)
                        }
                        None => run_radix(&mut q.fallback, half, dist, src, stop, pw),
                    }
                }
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

/// The bucket width δ and the number of buckets in the ring (a power of two), or `None` when
/// buckets do not fit (a zero cost, or costs spread wider than [`MAX_BUCKET_COST_RATIO`]).
fn bucket_width(grid: &CostGrid) -> Option<(f64, usize)> {
    let (lo, hi) = (grid.lo, grid.hi);
    if !(lo > 0.0 && hi <= lo * MAX_BUCKET_COST_RATIO) {
        return None;
    }
    // Every edge costs at least `lo` (orthogonal, both ends at `lo`). The margin keeps a
    // relaxed key out of its parent's bucket despite rounding in `key / δ`.
    let delta = lo * (1.0 - 1e-6);
    let max_edge = SQRT_2 * hi;
    // PERF: a power of two, so the ring slot is `k & mask` rather than a division.
    Some((
        delta,
        ((max_edge / delta).ceil() as usize + 2).next_power_of_two(),
    ))
}

/// Bucket index given to unreached (+inf) keys; above every bucket of a real key, and below
/// 2⁵¹ so that adding [`MANTISSA_SHIFT`] rounds to an integer.
const BUCKET_LIMIT: f64 = (1u64 << 50) as f64;

/// Added to a move's key: +inf when the move is illegal (index 0), 0 when legal (index 1).
const BAR: [f64; 2] = [f64::INFINITY, 0.0];

/// 2⁵²: adding it to x in [0, 2⁵¹) leaves x rounded to the nearest integer in the mantissa.
const MANTISSA_SHIFT: f64 = (1u64 << 52) as f64;

/// The mantissa bits of an f64.
const MANTISSA_MASK: u64 = (1u64 << 52) - 1;

/// One bucket of the ring: `data[..len]` are its cells; `data` is always longer than `len`,
/// so a push writes `data[len]` unconditionally and only the length depends on the test.
#[derive(Debug, Default)]
struct Slot {
    data: Vec<u32>,
    len: usize,
}

impl Slot {
    /// Appends `v` when `keep`, without a branch on `keep`.
    #[inline(always)]
    fn push(&mut self, v: u32, keep: bool) {
        self.data[self.len] = v;
        self.len += usize::from(keep);
        if self.len == self.data.len() {
            self.grow();
        }
    }

    /// Appends the cells whose flag is set, in order, without a branch on the flags; returns how
    /// many.
    #[inline(always)]
    fn push4(&mut self, cells: [u32; 4], keep: [bool; 4]) -> usize {
        if self.len + 4 >= self.data.len() {
            self.grow();
        }
        let tail: &mut [u32; 4] = (&mut self.data[self.len..self.len + 4])
            .try_into()
            .expect("room for four");
        let mut j = 0usize;
        for (&v, &k) in cells.iter().zip(&keep) {
            tail[j & 3] = v;
            j += usize::from(k);
        }
        self.len += j;
        j
    }

    #[cold]
    #[inline(never)]
    fn grow(&mut self) {
        let n = 2 * self.data.len();
        self.data.resize(n, 0);
    }
}

/// The ring of Dial's buckets.
#[derive(Debug, Default)]
struct Ring {
    slots: Vec<Slot>,
    /// Stands in for the data of the bucket being settled: pushes that are not kept may still
    /// write to that slot, so it needs room for them.
    spare: Vec<u32>,
}

impl Ring {
    /// Empties the first `n_ring` slots, each with room for 16 cells, and the spare buffer;
    /// returns them.
    #[inline(always)]
    fn prepare(&mut self, n_ring: usize) -> (&mut [Slot], &mut Vec<u32>) {
        let Ring { slots, spare } = self;
        if spare.len() < 16 {
            spare.resize(16, 0);
        }
        // PERF: slots are kept when a later grid needs fewer, so that windows whose cost spread
        // differs do not free and reallocate bucket buffers on every call.
        if slots.len() < n_ring {
            slots.resize_with(n_ring, Slot::default);
        }
        let slots = &mut slots[..n_ring];
        for sl in slots.iter_mut() {
            sl.len = 0;
            if sl.data.len() < 16 {
                sl.data.resize(16, 0);
            }
        }
        (slots, spare)
    }
}

/// The signature shared by the bucket loops, so that [`Dijkstra`] picks one and calls it.
type BucketLoop = fn(&mut Ring, f64, usize, &[f64], &[u8], &mut [f64], usize, usize, usize);

/// The bucket of `key` for buckets of width 1 / `inv`: the key in units of the width rounded to
/// the nearest integer.
///
/// PERF: read from the mantissa after adding 2⁵² (an add, a move and a mask; the float-to-usize
/// cast took about ten instructions). Rounding instead of truncating shifts every bucket by half
/// a width, which keeps the two facts the loops rely on: the bucket never decreases with the
/// key, and an edge (more than a width) always moves a key to a later bucket. +inf (unreached)
/// clamps to 2⁵⁰, above every real bucket. A `u64`, not a `usize`: on a 32-bit target 2⁵⁰ as a
/// `usize` would be 0, below every real bucket, and no cell would ever leave the source.
#[inline(always)]
fn bucket_index(key: f64, inv: f64) -> u64 {
    let x = key * inv;
    // Keys are never NaN: a plain compare (one `minsd`) instead of `f64::min`.
    let x = if x < BUCKET_LIMIT { x } else { BUCKET_LIMIT };
    debug_assert!(x >= 0.0);
    (x + MANTISSA_SHIFT).to_bits() & MANTISSA_MASK
}

/// Dijkstra with Dial's buckets of width `delta` (below every edge cost), in a ring of
/// `n_ring` (a power of two) buckets: bucket k lives in slot `k & (n_ring - 1)`.
///
/// A cell in the lowest non-empty bucket cannot be improved: anything still to be settled is
/// at least that bucket's lower bound, and one more edge adds more than a bucket width, which
/// takes it past the bucket's upper bound. So each bucket is settled in any order; the result
/// is the same fixed point as with a heap.
///
/// With `UNIFORM`, every traversable cell has the half cost of the source, and edge costs are
/// the two constants `h + h` and `√2 (h + h)`: the same values as computed from the half costs.
/// Without `PREV`, an illegal move's key is +inf and the update a float minimum; with it, the
/// previous selects ([`QueueKind::BucketPrev`], which the compiler turned into a branch that
/// mispredicts on about one move in ten on smooth costs).
#[allow(clippy::too_many_arguments)]
fn run_buckets<const UNIFORM: bool, const PREV: bool>(
    ring: &mut Ring,
    delta: f64,
    n_ring: usize,
    half: &[f64],
    moves: &[u8],
    dist: &mut [f64],
    src: usize,
    stop: usize,
    pw: usize,
) {
    debug_assert!(n_ring.is_power_of_two());
    assert!(moves.len() == dist.len() && half.len() == dist.len());
    // Bucket numbers are u64 (see `bucket_index`); a slot is one masked to the ring.
    let mask = n_ring as u64 - 1;
    let inv = 1.0 / delta;
    let bucket_of = |key: f64| bucket_index(key, inv);
    let (slots, cur) = ring.prepare(n_ring);
    let h = half[src];
    let (w_orth, w_diag) = (h + h, SQRT_2 * (h + h));
    slots[0].push(src as u32, true);
    let mut pending = 1usize;
    let mut k = 0u64;
    let pw = pw as isize;
    while pending > 0 {
        let slot = (k & mask) as usize;
        if slots[slot].len == 0 {
            // PERF: empty buckets (common where costs are high) cost no buffer swaps.
            k += 1;
            continue;
        }
        // The bucket being settled keeps no pushes (they go to later buckets), so its cells
        // are moved out, the spare buffer stands in, and they swap back afterwards.
        std::mem::swap(cur, &mut slots[slot].data);
        let n = std::mem::take(&mut slots[slot].len);
        pending -= n;
        for &u in &cur[..n] {
            let u = u as usize;
            let d = dist[u];
            // Stale: the cell was improved into an earlier bucket and settled there. PERF: a
            // cell is pushed only when it changes bucket, so a bucket never holds it twice and
            // there is no separate settled flag.
            if bucket_of(d) != k {
                continue;
            }
            if u == stop {
                std::mem::swap(cur, &mut slots[slot].data);
                return;
            }
            let m = moves[u];
            let hu = half[u];
            // PERF: the kept moves are gathered here, under a count held in a register, and
            // pushed after the eight. Pushed as they come (as the previous loop still does),
            // each goes through its bucket's length in memory, and a move pushed to the bucket
            // of the one before waits for that store: VA + VB on the 256 × 256 window with
            // bells took about 60 % longer. The same cells in the same order.
            let mut kept_cell = [0u32; 8];
            let mut kept_bucket = [0u64; 8];
            let mut n_kept = 0usize;
            // PERF: the eight moves unrolled, with the move's offset and kind as constants.
            macro_rules! relax {
                ($bit:literal, $off:expr, $diagonal:literal) => {{
                    let v = u.wrapping_add_signed($off);
                    let w = if UNIFORM {
                        if $diagonal {
                            w_diag
                        } else {
                            w_orth
                        }
                    } else if $diagonal {
                        SQRT_2 * (hu + half[v])
                    } else {
                        hu + half[v]
                    };
                    let old = dist[v];
                    let (b, keep);
                    if PREV {
                        let legal = (m >> $bit) & 1 != 0;
                        let nd = d + w;
                        dist[v] = if legal & (nd < old) { nd } else { old };
                        b = bucket_of(nd);
                        keep = legal & (b < bucket_of(old));
                    } else {
                        // PERF: an illegal move (blocked, off the grid or cutting a corner) adds
                        // +inf to the key, so the update is a float minimum (no branch) and the
                        // key's bucket is past every real one; padding keeps `v` in bounds.
                        // PERF: the table is indexed by the move's bit as an integer (indexed
                        // by a bool, it became a branch).
                        let nd = d + w + BAR[usize::from((m >> $bit) & 1)];
                        dist[v] = if nd < old { nd } else { old };
                        b = bucket_of(nd);
                        keep = b < bucket_of(old);
                    }
                    debug_assert!(!keep || (b > k && b < k + n_ring as u64));
                    if PREV {
                        slots[(b & mask) as usize].push(v as u32, keep);
                        pending += usize::from(keep);
                    } else {
                        kept_cell[n_kept] = v as u32;
                        kept_bucket[n_kept] = b;
                        n_kept += usize::from(keep);
                    }
                }};
            }
            relax!(0, -pw, false);
            relax!(1, pw, false);
            relax!(2, -1, false);
            relax!(3, 1, false);
            relax!(4, -pw - 1, true);
            relax!(5, -pw + 1, true);
            relax!(6, pw - 1, true);
            relax!(7, pw + 1, true);
            for (&v, &b) in kept_cell[..n_kept].iter().zip(&kept_bucket[..n_kept]) {
                slots[(b & mask) as usize].push(v, true);
            }
            pending += n_kept;
        }
        std::mem::swap(cur, &mut slots[slot].data);
        k += 1;
    }
}

/// [`run_buckets`] for a grid of uniform cost: every traversable cell has the source's half cost
/// `h`, so an edge costs `h + h` (orthogonal) or `√2 (h + h)` (diagonal).
///
/// All four orthogonal moves out of a cell give the same key, and so do the four diagonal ones:
/// each cell computes two keys and two buckets instead of eight. A move is kept whenever it
/// improves the neighbour, without asking whether it changes the neighbour's bucket, so a
/// cell may sit twice in one bucket; every cell in the bucket being settled is final all the
/// same (the usual argument), so the second visit relaxes its neighbours with the same distance
/// as the first and changes nothing. For the same reason an entry left in a later bucket by an
/// improvement is visited without a test: it relaxes from the cell's final distance again.
#[allow(clippy::too_many_arguments)]
fn run_buckets_uniform(
    ring: &mut Ring,
    delta: f64,
    n_ring: usize,
    half: &[f64],
    moves: &[u8],
    dist: &mut [f64],
    src: usize,
    stop: usize,
    pw: usize,
) {
    debug_assert!(n_ring.is_power_of_two());
    assert!(moves.len() == dist.len() && half.len() == dist.len());
    // Bucket numbers are u64 (see `bucket_index`); a slot is one masked to the ring.
    let mask = n_ring as u64 - 1;
    let inv = 1.0 / delta;
    let bucket_of = |key: f64| bucket_index(key, inv);
    let (slots, cur) = ring.prepare(n_ring);
    let h = half[src];
    let (w_orth, w_diag) = (h + h, SQRT_2 * (h + h));
    slots[0].push(src as u32, true);
    let mut pending = 1usize;
    let mut k = 0u64;
    while pending > 0 {
        let slot = (k & mask) as usize;
        if slots[slot].len == 0 {
            k += 1;
            continue;
        }
        std::mem::swap(cur, &mut slots[slot].data);
        let n = std::mem::take(&mut slots[slot].len);
        pending -= n;
        for &u in &cur[..n] {
            let u = u as usize;
            if u == stop {
                std::mem::swap(cur, &mut slots[slot].data);
                return;
            }
            let m = moves[u];
            let d = dist[u];
            let (nd_orth, nd_diag) = (d + w_orth, d + w_diag);
            // Moves N, S, W, E, NW, NE, SW, SE are bits 0..8 of `m`; each gets its key, +inf
            // when illegal (`BAR`). PERF: so the update is a float minimum and a compare, with
            // no select that the compiler would turn into a mispredicted branch.
            let nd = |bit: u8, base: f64| base + BAR[usize::from((m >> bit) & 1)];
            // Padding: a cell in a bucket is traversable and inside the grid, so its 3 × 3 block
            // is in bounds. PERF: each row of the block as a 3-array (one bounds check a row);
            // the updates first, then the pushes grouped by bucket.
            let relax_row = |row: &mut [f64], keys: [f64; 3]| -> [bool; 3] {
                let row: &mut [f64; 3] = row.try_into().expect("a row of three cells");
                let mut keep = [false; 3];
                for i in 0..3 {
                    let (old, key) = (row[i], keys[i]);
                    keep[i] = key < old;
                    row[i] = if key < old { key } else { old };
                }
                keep
            };
            let up = relax_row(
                &mut dist[u - pw - 1..u - pw + 2],
                [nd(4, nd_diag), nd(0, nd_orth), nd(5, nd_diag)],
            );
            // The middle entry is the cell itself: its key +inf never undercuts it.
            let mid = relax_row(
                &mut dist[u - 1..u + 2],
                [nd(2, nd_orth), f64::INFINITY, nd(3, nd_orth)],
            );
            let down = relax_row(
                &mut dist[u + pw - 1..u + pw + 2],
                [nd(6, nd_diag), nd(1, nd_orth), nd(7, nd_diag)],
            );
            // A repeated visit keeps nothing, so its buckets (possibly this one's slot, or one
            // already settled) receive no cells.
            let (b_orth, b_diag) = (
                (bucket_of(nd_orth) & mask) as usize,
                (bucket_of(nd_diag) & mask) as usize,
            );
            let (n_, s_, w_, e_) = (u - pw, u + pw, u - 1, u + 1);
            let before = pending;
            pending += slots[b_orth].push4(
                [n_ as u32, s_ as u32, w_ as u32, e_ as u32],
                [up[1], down[1], mid[0], mid[2]],
            );
            pending += slots[b_diag].push4(
                [
                    (n_ - 1) as u32,
                    (n_ + 1) as u32,
                    (s_ - 1) as u32,
                    (s_ + 1) as u32,
                ],
                [up[0], up[2], down[0], down[2]],
            );
            debug_assert!(pending == before || (b_orth != slot && b_diag != slot));
        }
        std::mem::swap(cur, &mut slots[slot].data);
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
    check_index(cell_idx, grid.n_cells())
}

/// That `cell_idx` is one of `n_cells` cells.
fn check_index(cell_idx: usize, n_cells: usize) -> Result<(), DijkstraError> {
    if cell_idx < n_cells {
        Ok(())
    } else {
        Err(DijkstraError::CellOutOfRange { cell_idx, n_cells })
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
    fn bucket_loops_match_the_binary_heap_bit_for_bit() {
        // Grids large enough for buckets to outgrow their first buffers; uniform, smooth and
        // widely spread costs, with blocked cells; full potentials and early stops.
        let mut rng = crate::rng::Rng::new(3);
        for case in 0..24 {
            let (w, h) = (20 + case * 7 % 60, 15 + case * 11 % 50);
            let cost: Vec<f64> = (0..w * h)
                .map(|i| {
                    if rng.chance(0.15) {
                        f64::INFINITY
                    } else {
                        match case % 3 {
                            0 => 1.0,
                            1 => 1.0 + 5.0 * (crate::fmath::sin((i % w) as f64 * 0.3) + 1.0),
                            _ => rng.range(0.5, 60.0),
                        }
                    }
                })
                .collect();
            let grid = CostGrid::new(w, h, cost).unwrap();
            let mut reference = Dijkstra::with_queue(QueueKind::Binary);
            let mut solvers = [
                Dijkstra::with_queue(QueueKind::Bucket),
                Dijkstra::with_queue(QueueKind::BucketPrev),
            ];
            let (mut want, mut got) = (Vec::new(), Vec::new());
            for _ in 0..3 {
                let source = (rng.range(0.0, (w * h) as f64) as usize).min(w * h - 1);
                let target = (rng.range(0.0, (w * h) as f64) as usize).min(w * h - 1);
                reference.potential(&grid, source, &mut want).unwrap();
                for d in &mut solvers {
                    d.potential(&grid, source, &mut got).unwrap();
                    assert!(
                        want.iter()
                            .zip(&got)
                            .all(|(a, b)| a.to_bits() == b.to_bits()),
                        "case {case}, {:?}",
                        d.queue_kind()
                    );
                    let v = d.potential_until(&grid, source, target, &mut got).unwrap();
                    assert_eq!(v.to_bits(), want[target].to_bits());
                }
            }
        }
    }

    #[test]
    fn a_word_of_cells_has_a_bit_for_every_cell_that_is_not_zero() {
        // Every byte value at every place in the word, beside neighbours of every kind.
        for v in 0..=255u8 {
            for k in 0..64 {
                for fill in [0u8, 1, 0x80, 0xff] {
                    let mut cells = [fill; 64];
                    cells[k] = v;
                    let want = (0..64).fold(0u64, |m, i| m | u64::from(cells[i] != 0) << i);
                    assert_eq!(super::open_bits(&cells), want, "{v} at {k} among {fill}");
                }
            }
        }
    }

    #[test]
    fn the_fill_over_rows_of_bits_reaches_what_the_fill_over_moves_reaches() {
        // Rows of one to four words, their ends and the words' edges included: every pair of
        // cells gets the same answer from both fills. Serpentine walls make paths that turn
        // back many times, through gaps at either end of a row and across the words' edges.
        let mut rng = crate::rng::Rng::new(23);
        let mut solver = Dijkstra::new();
        let mut reference = Dijkstra::new();
        let (mut yes, mut no) = (0, 0);
        for (case, &(w, h)) in [
            (1, 1),
            (1, 9),
            (9, 1),
            (63, 5),
            (64, 6),
            (65, 7),
            (127, 4),
            (128, 9),
            (129, 3),
            (200, 11),
            (70, 40),
        ]
        .iter()
        .enumerate()
        {
            for pattern in 0..4 {
                let free: Vec<u8> = (0..w * h)
                    .map(|i| {
                        let (row, col) = (i / w, i % w);
                        match pattern {
                            // A serpentine: every other row a wall with one gap, at alternate ends.
                            0 if row % 2 == 1 => {
                                let gap = if row % 4 == 1 { w - 1 } else { 0 };
                                u8::from(col == gap)
                            }
                            0 => 1,
                            1 => u8::from(!rng.chance(0.3)),
                            2 => u8::from(!rng.chance(0.45)) * 7,
                            _ => u8::from(!rng.chance(0.6)),
                        }
                    })
                    .collect();
                let cells = [0, w - 1, w * h / 2, w * (h - 1), w * h - 1];
                let picks: Vec<usize> =
                    (0..6).map(|_| rng.below((w * h) as u64) as usize).collect();
                for &s in cells.iter().chain(&picks) {
                    for &t in cells.iter().chain(&picks) {
                        let want = reference.reaches_free_by_moves(w, h, &free, s, t).unwrap();
                        let got = solver.reaches_free(w, h, &free, s, t).unwrap();
                        assert_eq!(
                            got, want,
                            "case {case} ({w} x {h}), pattern {pattern}, {s} -> {t}"
                        );
                        if want {
                            yes += 1;
                        } else {
                            no += 1;
                        }
                    }
                }
            }
        }
        assert!(yes > 100 && no > 100, "{yes} reached, {no} not");
        // The serpentine's far end is reached only along the whole winding path.
        let (w, h) = (130, 21);
        let free: Vec<u8> = (0..w * h)
            .map(|i| {
                let (row, col) = (i / w, i % w);
                let gap = if row % 4 == 1 { w - 1 } else { 0 };
                u8::from(row % 2 == 0 || col == gap)
            })
            .collect();
        assert!(solver.reaches_free(w, h, &free, 0, w * h - 1).unwrap());
        let mut cut = free.clone();
        cut[9 * w + w - 1] = 0;
        assert!(!solver.reaches_free(w, h, &cut, 0, w * h - 1).unwrap());
        assert!(solver.reaches_free(w, h, &cut, 0, 8 * w + 5).unwrap());
    }

    #[test]
    fn reachable_cells_are_the_finite_potentials() {
        // Random grids dense enough to split into several regions, sources blocked or free.
        let mut rng = crate::rng::Rng::new(11);
        let mut solver = Dijkstra::new();
        let (mut v, mut r) = (Vec::new(), Vec::new());
        let mut split = false;
        for case in 0..30 {
            let (w, h) = (5 + case % 23, 4 + case * 7 % 19);
            let p = [0.2, 0.35, 0.5][case % 3];
            let cost: Vec<f64> = (0..w * h)
                .map(|_| {
                    if rng.chance(p) {
                        f64::INFINITY
                    } else {
                        rng.range(0.5, 3.0)
                    }
                })
                .collect();
            let grid = CostGrid::new(w, h, cost).unwrap();
            for source in [0, w * h / 2, w * h - 1] {
                solver.potential(&grid, source, &mut v).unwrap();
                solver.reachable(&grid, source, &mut r).unwrap();
                let finite: Vec<bool> = v.iter().map(|x| x.is_finite()).collect();
                assert_eq!(r, finite, "case {case}, source {source}");
                let free: Vec<u8> = (0..w * h)
                    .map(|i| u8::from(grid.is_traversable(i)))
                    .collect();
                for target in [0, w - 1, w * h / 3, w * h - 1] {
                    let got = solver.reaches(&grid, source, target).unwrap();
                    assert_eq!(got, finite[target], "case {case}, {source} -> {target}");
                    let got = solver.reaches_free(w, h, &free, source, target).unwrap();
                    assert_eq!(got, finite[target], "case {case}, {source} -> {target}");
                }
                let n = finite.iter().filter(|&&f| f).count();
                let free = (0..w * h).filter(|&i| grid.is_traversable(i)).count();
                split |= n > 1 && n < free;
            }
        }
        assert!(split, "some grid should have unreachable free cells");
        assert!(solver.reaches_free(2, 2, &[1; 4], 0, 4).is_err());
        assert!(solver.reaches_free(2, 2, &[1; 3], 0, 1).is_err());
        assert!(solver
            .reachable(&CostGrid::new(2, 2, vec![1.0; 4]).unwrap(), 4, &mut r)
            .is_err());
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
