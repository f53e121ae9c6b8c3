//! The search's bounds on the cost to go: a free-space bound for any grid, and on small grids the
//! exact cost-to-go.
//!
//! The free-space bound of a node `s` at layer `k`, with `r` layers left, is
//!
//! `h(s) = min(1, w) |goal - s| + max(0, w - 1) dist(goal, B(s))`
//!
//! where `B(s)` is the box of positions reachable from `s` in `r` moves (the move set's per-axis
//! extremes times `r`, clipped to the map). By the triangle inequality any completion costs at
//! least `h(s)`, so `h` is admissible; `B` shrinks along every move, so `h` is also consistent. At
//! the last layer `h` equals the terminal term exactly.
//!
//! The layers form a DAG (every move advances one layer), so the exact cost-to-go of every node
//! follows from one backward sweep: the terminal term at the last layer, and at layer `k` the
//! cheapest move into a free node of layer `k + 1` plus that node's cost-to-go. The sweep covers
//! the nodes a path from the start can reach only ([`Reach`]). Each layer is stored column by
//! column with a border of blocked cells, so that every move is one fixed offset and a layer is
//! relaxed in one vectorized pass, without a check per row or per node. A sweep touches every
//! reachable node at a small fixed cost each, where A* pays far more per expansion and expands
//! many nodes wherever obstacles lie across the way, so the sweep pays up to [`SWEEP_UP_TO`]
//! nodes (`docs/benchmarks.md`, growth); beyond, its table would hold tens of megabytes per
//! thread, and on maps that large the obstacles usually leave A* a small fraction to search.

use std::cell::Cell;
use std::time::Instant;

use crate::stage1::grid::{Grid, Occupancy};

/// Grids up to this many nodes (4.2 million) are swept before the search. The sweep's table, kept
/// per thread, holds 8 bytes a cell: 35 MB on a 200 x 80 x 262 grid.
pub const SWEEP_UP_TO: usize = 1 << 22;

/// The widest border of the sweep's table, in cells: move sets with a longer step along an axis
/// are searched without the sweep.
pub const SWEEP_BORDER: usize = 2;

/// Cells of the sweep's table for a grid of `nx * ny * nt` nodes and moves of up to `px` and `py`
/// nodes per axis: per layer, `nx` columns between `px` border columns on each side and a lead
/// column, each of `ny` cells and `py` border cells.
pub const fn sweep_cells(nx: usize, ny: usize, nt: usize, px: usize, py: usize) -> usize {
    (nx + 2 * px + 1) * (ny + py) * nt
}

/// The longest step of the moves along x and along y, in nodes.
fn longest_steps(steps: &[(i32, i32)]) -> (usize, usize) {
    let ((di_lo, di_hi), (dj_lo, dj_hi)) = step_ranges(steps);
    let longest = |lo: i32, hi: i32| lo.unsigned_abs().max(hi.unsigned_abs()) as usize;
    (longest(di_lo, di_hi), longest(dj_lo, dj_hi))
}

/// Whether the search sweeps the exact cost-to-go on `grid` with these moves: grids of up to
/// [`SWEEP_UP_TO`] nodes and moves of up to [`SWEEP_BORDER`] nodes along each axis.
pub(crate) fn sweeps(grid: &Grid, steps: &[(i32, i32)]) -> bool {
    let (px, py) = longest_steps(steps);
    grid.nodes() <= SWEEP_UP_TO && px <= SWEEP_BORDER && py <= SWEEP_BORDER
}

thread_local! {
    /// The last sweep's table and its shape, kept per thread: a fresh one of more than glibc's
    /// mmap threshold would cost a page fault per 4 KiB on every search, and with the same shape
    /// its border is still blocked.
    static TABLE: Cell<(Vec<f64>, Shape)> = const { Cell::new((Vec::new(), Shape { columns: 0, height: 0, border: 0, layers: 0 })) };
}

/// The smallest and largest step of the moves along x and along y, in nodes.
fn step_ranges(steps: &[(i32, i32)]) -> ((i32, i32), (i32, i32)) {
    let range = |pick: fn(&(i32, i32)) -> i32| (steps.iter().map(pick).min().unwrap_or(0), steps.iter().map(pick).max().unwrap_or(0));
    (range(|s| s.0), range(|s| s.1))
}

/// The free-space bound of the module docs.
pub(crate) struct FreeSpace {
    goal: (f64, f64),
    near: f64,
    far: f64,
    lowest: (f64, f64),
    highest: (f64, f64),
    x_range: (f64, f64),
    y_range: (f64, f64),
    x_axis: (f64, f64),
    y_axis: (f64, f64),
    last_layer: usize,
}

impl FreeSpace {
    pub(crate) fn new(grid: &Grid, steps: &[(i32, i32)], goal: (f64, f64), weight: f64) -> FreeSpace {
        let ((di_lo, di_hi), (dj_lo, dj_hi)) = step_ranges(steps);
        let (x_lo, x_hi) = (di_lo as f64 * grid.x.step, di_hi as f64 * grid.x.step);
        let (y_lo, y_hi) = (dj_lo as f64 * grid.y.step, dj_hi as f64 * grid.y.step);
        FreeSpace {
            goal,
            near: weight.min(1.0),
            far: (weight - 1.0).max(0.0),
            lowest: (x_lo, y_lo),
            highest: (x_hi, y_hi),
            x_range: (grid.x.min, grid.x.max()),
            y_range: (grid.y.min, grid.y.max()),
            x_axis: (grid.x.min, grid.x.step),
            y_axis: (grid.y.min, grid.y.step),
            last_layer: grid.t.count - 1,
        }
    }
}

impl FreeSpace {
    /// The bound at node `(i, j, layer)`.
    #[inline]
    pub(crate) fn at(&self, i: usize, j: usize, layer: usize) -> f64 {
        let (x, y) = (self.x_axis.0 + i as f64 * self.x_axis.1, self.y_axis.0 + j as f64 * self.y_axis.1);
        let (gx, gy) = self.goal;
        // sqrt of the sum rather than hypot: the values are small and hypot is several times slower.
        let direct = ((gx - x) * (gx - x) + (gy - y) * (gy - y)).sqrt();
        if self.far == 0.0 {
            return self.near * direct;
        }
        let left = (self.last_layer - layer) as f64;
        let gap = |g: f64, p: f64, lo: f64, hi: f64, (min, max): (f64, f64)| {
            let (a, b) = ((p + left * lo).max(min), (p + left * hi).min(max));
            (a - g).max(g - b).max(0.0)
        };
        let ex = gap(gx, x, self.lowest.0, self.highest.0, self.x_range);
        let ey = gap(gy, y, self.lowest.1, self.highest.1, self.y_range);
        self.near * direct + self.far * (ex * ex + ey * ey).sqrt()
    }
}

/// The nodes a path from the start can reach, found by spreading bit rows forward one layer at a
/// time, and with them the nodes that a move from a reached node lands on, free or not: the
/// sweep needs the cost-to-go there only.
pub(crate) struct Reach {
    /// Words per row of bits.
    width: usize,
    /// Per layer and row, the nodes a move from a reached node of the previous layer lands on, and
    /// the start alone at the start layer; empty before it and past the deepest layer.
    touched: Vec<u64>,
    first_layer: usize,
    deepest_layer: usize,
}

impl Reach {
    /// Spreads from `[i0, j0, k0]`, leaving it by the moves `start_moves` allows only. The start
    /// counts as reached even when occupied: callers that pass `start_moves` vouch for it.
    pub(crate) fn spread(occupancy: &Occupancy, steps: &[(i32, i32)], start_moves: Option<&[bool]>, [i0, j0, k0]: [usize; 3]) -> Reach {
        let grid = occupancy.grid();
        let (nx, ny, nt) = (grid.x.count, grid.y.count, grid.t.count);
        let width = nx.div_ceil(64);
        let layer_words = width * ny;
        let mut touched = vec![0u64; layer_words * nt];
        touched[k0 * layer_words + j0 * width + i0 / 64] = 1 << (i0 % 64);
        let mut reached = touched[k0 * layer_words..(k0 + 1) * layer_words].to_vec();
        // Bits a right shift moves past the row's last node.
        let tail = if nx % 64 == 0 { u64::MAX } else { (1u64 << (nx % 64)) - 1 };
        for k in k0..nt - 1 {
            let next = &mut touched[(k + 1) * layer_words..(k + 2) * layer_words];
            for (m, &(di, dj)) in steps.iter().enumerate() {
                if k == k0 && start_moves.is_some_and(|allowed| !allowed[m]) {
                    continue;
                }
                // Rows j whose j + dj lies in the grid.
                let (from, to) = ((-dj).max(0) as usize, (ny as i64 - dj.max(0) as i64).max(0) as usize);
                if from >= to {
                    continue;
                }
                let first_target = (from as isize + dj as isize) as usize;
                if width == 1 {
                    // Rows of one word: one shift per row, the same for all rows, which vectorizes.
                    let targets = next[first_target..first_target + (to - from)].iter_mut().zip(&reached[from..to]);
                    match di {
                        0..64 => targets.for_each(|(target, &source)| *target |= source << di),
                        -63..0 => targets.for_each(|(target, &source)| *target |= source >> -di),
                        _ => {}
                    }
                    continue;
                }
                let targets = next[first_target * width..].chunks_exact_mut(width);
                for (target, source) in targets.zip(reached[from * width..to * width].chunks_exact(width)) {
                    shift_or(target, source, di as isize);
                }
            }
            let mut any = 0;
            if width == 1 {
                for ((touched, reached), &blocked) in next.iter_mut().zip(reached.iter_mut()).zip(occupancy.layer_words(k + 1)) {
                    *touched &= tail;
                    *reached = *touched & !blocked;
                    any |= *reached;
                }
            } else {
                for (row, (reached, blocked)) in
                    next.chunks_exact_mut(width).zip(reached.chunks_exact_mut(width).zip(occupancy.layer_words(k + 1).chunks_exact(width)))
                {
                    row[width - 1] &= tail;
                    for ((reached, &touched), &blocked) in reached.iter_mut().zip(row.iter()).zip(blocked) {
                        *reached = touched & !blocked;
                        any |= *reached;
                    }
                }
            }
            if any == 0 {
                return Reach { width, touched, first_layer: k0, deepest_layer: k };
            }
        }
        Reach { width, touched, first_layer: k0, deepest_layer: nt - 1 }
    }

    /// The last layer that a path from the start reaches through free nodes. An exhaustive search
    /// without a path expands exactly the reached nodes, so this is where its deepest expansion
    /// stops.
    pub(crate) fn deepest_layer(&self) -> usize {
        self.deepest_layer
    }

    /// The first and last column that hold touched nodes of layer `k`, if any.
    fn touched_columns(&self, k: usize, ny: usize) -> Option<(usize, usize)> {
        if self.width == 1 {
            return bit_range(&[self.touched[k * ny..(k + 1) * ny].iter().fold(0, |a, &b| a | b)]);
        }
        (0..ny).filter_map(|j| bit_range(self.touched_row(j, k, ny))).reduce(|a, b| (a.0.min(b.0), a.1.max(b.1)))
    }

    fn touched_row(&self, j: usize, k: usize, ny: usize) -> &[u64] {
        let row = (k * ny + j) * self.width;
        &self.touched[row..row + self.width]
    }
}

/// `target |= source` moved `shift` bits towards higher indices (lower when negative); bits
/// moved past either end are dropped. For rows of several words: the spread shifts rows of one
/// word itself, all rows of a layer at once.
#[inline]
fn shift_or(target: &mut [u64], source: &[u64], shift: isize) {
    let width = target.len() as isize;
    let (words, bits) = (shift.div_euclid(64), shift.rem_euclid(64) as u32);
    for (index, word) in target.iter_mut().enumerate() {
        // Bit b of target word w comes from bit b - shift: word w - words, carried from below.
        let from = index as isize - words;
        let at = |w: isize| if (0..width).contains(&w) { source[w as usize] } else { 0 };
        let low = if bits == 0 { 0 } else { at(from - 1) >> (64 - bits) };
        *word |= (at(from) << bits) | low;
    }
}

/// The first and last set bit of a row of bits, if any.
fn bit_range(words: &[u64]) -> Option<(usize, usize)> {
    let first = words.iter().position(|&w| w != 0)?;
    let last = words.iter().rposition(|&w| w != 0)?;
    Some((first * 64 + words[first].trailing_zeros() as usize, last * 64 + 63 - words[last].leading_zeros() as usize))
}

/// Cells relaxed together: eight lanes let the compiler keep the running minimum of every move
/// in registers.
const LANES: usize = 8;

/// The layout of the sweep's table: per layer `columns` columns of `height` cells, node `(i, j)`
/// at column `i + border + 1`, cell `j`; the cells past the nodes are blocked (infinite).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
struct Shape {
    columns: usize,
    height: usize,
    border: usize,
    layers: usize,
}

impl Shape {
    fn cell(&self, i: usize, j: usize) -> usize {
        (i + self.border + 1) * self.height + j
    }

    fn layer(&self) -> usize {
        self.columns * self.height
    }
}

/// `layer[c] = min over moves of next[c + offset] + length` for the cells `c` in `lo..hi`, where
/// each move is a fixed `offset` in the layout. Compiled also for wider vector units, chosen at
/// run time.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn relax(layer: &mut [f64], next: &[f64], moves: &[(isize, f64)], lo: usize, hi: usize) {
    let cell = |c: usize| {
        moves.iter().fold(f64::INFINITY, |best, &(offset, length)| {
            let through = next[c.wrapping_add_signed(offset)] + length;
            if through < best {
                through
            } else {
                best
            }
        })
    };
    if hi - lo < LANES {
        for (c, value) in layer.iter_mut().enumerate().take(hi).skip(lo) {
            *value = cell(c);
        }
        return;
    }
    let mut chunk = lo;
    loop {
        // The last chunk ends at `hi` and may overlap the one before: a cell's value depends on
        // the next layer only, so computing it twice gives the same value.
        let at = chunk.min(hi - LANES);
        let mut best = [f64::INFINITY; LANES];
        for &(offset, length) in moves {
            let targets = &next[at.wrapping_add_signed(offset)..][..LANES];
            for (best, &target) in best.iter_mut().zip(targets) {
                let through = target + length;
                *best = if through < *best { through } else { *best };
            }
        }
        layer[at..at + LANES].copy_from_slice(&best);
        if at + LANES >= hi {
            break;
        }
        chunk += LANES;
    }
}

/// The exact cost-to-go at every node a move from a reached node lands on (module docs):
/// infinite at occupied nodes and at nodes from which every path is blocked.
pub(crate) struct CostToGo {
    values: Vec<f64>,
    shape: Shape,
}

impl CostToGo {
    /// Sweeps the layers backward from the last to the one after the start's, relaxing at each
    /// layer the columns that hold touched nodes. Values of other nodes are whatever the
    /// relaxation or an earlier sweep left: a touched free node reads only nodes that a move from
    /// it lands on, which are touched themselves. For grids and moves that [`sweeps`] accepts;
    /// `None` when `deadline` passes first (checked once per layer).
    pub(crate) fn sweep(
        occupancy: &Occupancy,
        steps: &[(i32, i32)],
        lengths: &[f64],
        terminal: &FreeSpace,
        reach: &Reach,
        deadline: Option<Instant>,
    ) -> Option<CostToGo> {
        let grid = occupancy.grid();
        let (nx, ny, nt) = (grid.x.count, grid.y.count, grid.t.count);
        let (px, py) = longest_steps(steps);
        debug_assert!(sweeps(grid, steps));
        let shape = Shape { columns: nx + 2 * px + 1, height: ny + py, border: px, layers: nt };
        let (mut values, kept) = TABLE.take();
        if kept != shape {
            values.clear();
            values.resize(shape.layer() * nt, f64::INFINITY);
        }
        let mut cost_to_go = CostToGo { values, shape };
        let layer_size = shape.layer();
        let moves: Vec<(isize, f64)> =
            steps.iter().zip(lengths).map(|(&(di, dj), &length)| (di as isize * shape.height as isize + dj as isize, length)).collect();
        let last = nt - 1;
        // Occupied touched nodes must read as blocked; free ones got their value.
        let block = |layer: &mut [f64], k: usize| {
            let width = reach.width;
            let rows = reach.touched[k * ny * width..(k + 1) * ny * width].iter().zip(occupancy.layer_words(k));
            for (n, (&touched, &occupied)) in rows.enumerate() {
                // Rows of one word, the common case, need no division.
                let (j, w) = if width == 1 { (n, 0) } else { (n / width, n % width) };
                let mut bits = touched & occupied;
                while bits != 0 {
                    layer[shape.cell(w * 64 + bits.trailing_zeros() as usize, j)] = f64::INFINITY;
                    bits &= bits - 1;
                }
            }
        };
        if reach.first_layer < last {
            let layer = &mut cost_to_go.values[last * layer_size..nt * layer_size];
            for j in 0..ny {
                for (w, &touched) in reach.touched_row(j, last, ny).iter().enumerate() {
                    let mut bits = touched;
                    while bits != 0 {
                        let i = w * 64 + bits.trailing_zeros() as usize;
                        layer[shape.cell(i, j)] = terminal.at(i, j, last);
                        bits &= bits - 1;
                    }
                }
            }
            block(layer, last);
        }
        for k in (reach.first_layer + 1..last).rev() {
            if deadline.is_some_and(|deadline| Instant::now() >= deadline) {
                return None;
            }
            let Some((first, last_column)) = reach.touched_columns(k, ny) else { continue };
            let (layer, next) = cost_to_go.values[k * layer_size..(k + 2) * layer_size].split_at_mut(layer_size);
            relax(layer, next, &moves, shape.cell(first, 0), shape.cell(last_column, ny));
            // The relaxation wrote the border cells between the columns: block them again.
            for i in first..last_column {
                layer[shape.cell(i, ny)..shape.cell(i + 1, 0)].fill(f64::INFINITY);
            }
            block(layer, k);
        }
        Some(cost_to_go)
    }

    /// The cost-to-go of node `(i, j, k)`: exact at the nodes a move from a reached node lands
    /// on, meaningless elsewhere.
    #[inline]
    pub(crate) fn at(&self, i: usize, j: usize, k: usize) -> f64 {
        self.values[k * self.shape.layer() + self.shape.cell(i, j)]
    }
}

impl Drop for CostToGo {
    fn drop(&mut self) {
        TABLE.set((std::mem::take(&mut self.values), self.shape));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    proptest::proptest! {
        #[test]
        fn shifting_bit_rows_moves_every_bit(words in proptest::collection::vec(proptest::prelude::any::<u64>(), 1..4), shift in -300isize..300) {
            let mut shifted = vec![0u64; words.len()];
            shift_or(&mut shifted, &words, shift);
            let bits = 64 * words.len() as isize;
            for bit in 0..bits {
                let from = bit - shift;
                let expected = (0..bits).contains(&from) && words[from as usize / 64] >> (from % 64) & 1 == 1;
                proptest::prop_assert_eq!(shifted[bit as usize / 64] >> (bit % 64) & 1 == 1, expected, "bit {}", bit);
            }
        }
    }

    #[test]
    fn bit_range_finds_the_first_and_last_set_bit() {
        assert_eq!(bit_range(&[0, 0]), None);
        assert_eq!(bit_range(&[0b1010_0000, 0]), Some((5, 7)));
        assert_eq!(bit_range(&[1 << 63, 1 << 2]), Some((63, 66)));
    }

    proptest::proptest! {
        #[test]
        fn relaxing_takes_the_cheapest_move(
            next in proptest::collection::vec(proptest::option::of(0.0..50.0f64), 80),
            moves in proptest::collection::vec((-10isize..=10, 0.0..3.0f64), 1..5),
            range in (10usize..70, 10usize..70),
        ) {
            let next: Vec<f64> = next.iter().map(|v| v.unwrap_or(f64::INFINITY)).collect();
            let (lo, hi) = (range.0.min(range.1), range.0.max(range.1));
            let mut layer = vec![-1.0; next.len()];
            relax(&mut layer, &next, &moves, lo, hi);
            for (c, &value) in layer.iter().enumerate() {
                let expected = if (lo..hi).contains(&c) {
                    moves.iter().map(|&(offset, length)| next[(c as isize + offset) as usize] + length).fold(f64::INFINITY, f64::min)
                } else {
                    -1.0
                };
                proptest::prop_assert_eq!(value, expected, "cell {}", c);
            }
        }
    }
}
