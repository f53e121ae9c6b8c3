//! The A* heuristics: a free-space bound for any grid, and on small grids the exact cost-to-go.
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
//! cheapest move into a free node of layer `k + 1` plus that node's cost-to-go. It costs one pass
//! over the grid per move, vectorized along the rows, instead of a visit per expanded node, and
//! A* with it expands the nodes of one optimal path only, skipping dead ends entirely (their
//! cost-to-go is infinite). A sweep touches every node, so it pays on small grids only
//! ([`SWEEP_UP_TO`]); the searched fraction of large grids is small.

use std::cell::Cell;
use std::time::Instant;

use crate::grid::{Grid, Occupancy};

/// Grids up to this many nodes (512 KiB of cost-to-go) are swept before the search.
pub const SWEEP_UP_TO: usize = 1 << 16;

thread_local! {
    /// The last sweep's table, kept per thread: a fresh one of more than glibc's mmap threshold
    /// would cost a page fault per 4 KiB on every search.
    static TABLE: Cell<Vec<f64>> = const { Cell::new(Vec::new()) };
}

/// A lower bound on the cost from a node to the end of a path, consistent along moves.
pub(crate) trait Estimate {
    /// The bound at node `node` = `(i, j, k)`; infinite when no path goes on from it.
    fn at(&self, node: usize, i: usize, j: usize, k: usize) -> f64;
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

impl Estimate for FreeSpace {
    #[inline]
    fn at(&self, _node: usize, i: usize, j: usize, layer: usize) -> f64 {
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

/// The exact cost-to-go of every free node from `first_layer` on (module docs); infinite at
/// occupied nodes and at nodes from which every path is blocked.
pub(crate) struct CostToGo {
    values: Vec<f64>,
}

impl CostToGo {
    /// Sweeps the layers backward from the last to the start's. Only nodes a path from `start`
    /// can reach get a value: at layer `k`, the start's box grown by the moves' per-axis extremes
    /// times the layers since the start (half the grid for the paper's forward moves). `None`
    /// when `deadline` passes first (checked once per layer).
    pub(crate) fn sweep(
        occupancy: &Occupancy,
        steps: &[(i32, i32)],
        lengths: &[f64],
        terminal: &FreeSpace,
        [i0, j0, k0]: [usize; 3],
        deadline: Option<Instant>,
    ) -> Option<CostToGo> {
        let grid = occupancy.grid();
        let (nx, ny, nt) = (grid.x.count, grid.y.count, grid.t.count);
        let layer_size = nx * ny;
        let mut values = TABLE.take();
        values.clear();
        values.resize(layer_size * nt, f64::INFINITY);
        let (di_range, dj_range) = step_ranges(steps);
        // The reachable index range along an axis after `layers` moves, possibly empty.
        let span = |origin: usize, (lo, hi): (i32, i32), layers: usize, count: usize| {
            let layers = layers as i64;
            let first = (origin as i64 + lo as i64 * layers).max(0);
            let last = (origin as i64 + hi as i64 * layers).min(count as i64 - 1);
            (first as usize, (last + 1).max(first) as usize)
        };
        let last = nt - 1;
        let (xs, ys) = (span(i0, di_range, last - k0, nx), span(j0, dj_range, last - k0, ny));
        for j in ys.0..ys.1 {
            for i in xs.0..xs.1 {
                if !occupancy.is_occupied(i, j, last) {
                    values[grid.node_index(i, j, last)] = terminal.at(0, i, j, last);
                }
            }
        }
        for k in (k0..last).rev() {
            if deadline.is_some_and(|deadline| Instant::now() >= deadline) {
                return None;
            }
            let (xs, ys) = (span(i0, di_range, k - k0, nx), span(j0, dj_range, k - k0, ny));
            let (here, next) = values[k * layer_size..(k + 2) * layer_size].split_at_mut(layer_size);
            for j in ys.0..ys.1 {
                let row = &mut here[j * nx..(j + 1) * nx];
                for (&(di, dj), &length) in steps.iter().zip(lengths) {
                    let Some(nj) = j.checked_add_signed(dj as isize).filter(|&nj| nj < ny) else { continue };
                    let next_row = &next[nj * nx..(nj + 1) * nx];
                    // Node i moves to i + di: pair row[from..to] with next_row[from + di..to + di].
                    let (shift, width) = (di as isize, nx as isize);
                    let from = (-shift).clamp(0, width).max(xs.0 as isize);
                    let to = (width - shift).clamp(0, width).min(xs.1 as isize);
                    if from >= to {
                        continue;
                    }
                    let targets = &next_row[(from + shift) as usize..(to + shift) as usize];
                    for (value, &target) in row[from as usize..to as usize].iter_mut().zip(targets) {
                        let through = target + length;
                        *value = if through < *value { through } else { *value };
                    }
                }
                for i in occupancy.occupied_in_row(j, k) {
                    row[i] = f64::INFINITY;
                }
            }
        }
        Some(CostToGo { values })
    }
}

impl Drop for CostToGo {
    fn drop(&mut self) {
        TABLE.set(std::mem::take(&mut self.values));
    }
}

impl Estimate for CostToGo {
    #[inline]
    fn at(&self, node: usize, _i: usize, _j: usize, _k: usize) -> f64 {
        self.values[node]
    }
}
