//! The uniform x-y-t grid and its flat bit-grid occupancy.

use crate::error::{finite, positive, Error, Result};
use crate::stage1::heuristic::{sweep_cells, SWEEP_BORDER, SWEEP_UP_TO};
use crate::stage1::static_layer::StaticLayer;

/// Bytes of search state per node: one byte for the parent move and closed flag, eight for g,
/// and on large grids up to one more for the hash map the search starts with (`visits`).
pub const SEARCH_BYTES_PER_NODE: u64 = 10;

/// Default for [`Grid::new`]'s memory limit: 1 GiB.
pub const DEFAULT_MAX_MEMORY_BYTES: u64 = 1 << 30;

/// Node indices are `u32` inside the search, so no grid may hold more nodes than this.
const MAX_NODES: u64 = u32::MAX as u64;

/// One uniformly discretized axis. Nodes sit at both ends of `[min, max]`; the step is the
/// requested resolution rounded down so that a whole number of steps spans the range exactly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axis {
    pub min: f64,
    pub step: f64,
    pub count: usize,
}

impl Axis {
    pub fn new(field: &'static str, min: f64, max: f64, resolution: f64) -> Result<Axis> {
        finite(field, min)?;
        finite(field, max)?;
        if max <= min {
            return Err(Error::invalid(field, format!("range is empty or inverted: min {min} >= max {max}")));
        }
        positive(field, resolution)?;
        // The small slack keeps 40 m at 1 m resolution at 40 steps despite rounding.
        let intervals = ((max - min) / resolution - 1e-9).ceil().max(1.0);
        if intervals >= MAX_NODES as f64 {
            return Err(Error::invalid(
                field,
                format!("resolution {resolution} over a range of {} gives {intervals} steps; use a coarser resolution", max - min),
            ));
        }
        let intervals = intervals as usize;
        Ok(Axis { min, step: (max - min) / intervals as f64, count: intervals + 1 })
    }

    pub fn coord(&self, index: usize) -> f64 {
        self.min + index as f64 * self.step
    }

    pub fn max(&self) -> f64 {
        self.coord(self.count - 1)
    }

    /// The index of the node nearest to `value`, or `None` when `value` lies outside the axis.
    pub fn nearest(&self, value: f64) -> Option<usize> {
        let tolerance = 1e-9 * self.step;
        if !(value >= self.min - tolerance && value <= self.max() + tolerance) {
            return None;
        }
        let index = ((value - self.min) / self.step).round().max(0.0) as usize;
        Some(index.min(self.count - 1))
    }
}

/// The discretized box `[x_min, x_max] × [y_min, y_max] × [0, horizon]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Grid {
    pub x: Axis,
    pub y: Axis,
    pub t: Axis,
}

impl Grid {
    /// Builds the grid and rejects it when occupancy and search state together would need more
    /// than `max_memory_bytes`.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        x_min: f64,
        x_max: f64,
        y_min: f64,
        y_max: f64,
        horizon: f64,
        dx: f64,
        dy: f64,
        dt: f64,
        max_memory_bytes: u64,
    ) -> Result<Grid> {
        positive("horizon", horizon)?;
        let grid =
            Grid { x: Axis::new("x", x_min, x_max, dx)?, y: Axis::new("y", y_min, y_max, dy)?, t: Axis::new("t", 0.0, horizon, dt)? };
        let nodes = grid.x.count as u64 * grid.y.count as u64 * grid.t.count as u64;
        let bytes = grid.memory_bytes();
        if nodes > MAX_NODES || bytes > max_memory_bytes {
            return Err(Error::GridTooLarge { nodes, bytes, limit: max_memory_bytes });
        }
        Ok(grid)
    }

    pub fn nodes(&self) -> usize {
        self.x.count * self.y.count * self.t.count
    }

    /// Bytes that rasterization and search allocate for this grid (without the OPEN heap, which
    /// grows with the search frontier only): the bits, the search state, and on small grids the
    /// reach bits and the cost-to-go table of the sweep.
    pub fn memory_bytes(&self) -> u64 {
        let (nx, ny, nt) = (self.x.count, self.y.count, self.t.count);
        let bits = (ny * nt * words_per_row(nx)) as u64 * 8;
        let nodes = self.nodes() as u64;
        let sweep = if self.nodes() <= SWEEP_UP_TO { bits + sweep_cells(nx, ny, nt, SWEEP_BORDER, SWEEP_BORDER) as u64 * 8 } else { 0 };
        bits + nodes * SEARCH_BYTES_PER_NODE + sweep
    }

    /// Flat node index, time-major so that a time layer is contiguous.
    #[inline]
    pub fn node_index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.y.count + j) * self.x.count + i
    }
}

fn words_per_row(nx: usize) -> usize {
    nx.div_ceil(64)
}

/// The nodes that paths from one start node can reach, whatever the layer they leave it at: at
/// layer `k`, the apex widened by `k` times the least and the greatest step of the moves along
/// each axis (0 among them, for the wait at the start), clipped to the grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cone {
    pub apex: [usize; 2],
    x_steps: (i64, i64),
    y_steps: (i64, i64),
}

impl Cone {
    pub fn new(apex: [usize; 2], steps: &[(i32, i32)]) -> Cone {
        let extremes = |pick: fn(&(i32, i32)) -> i32| {
            steps.iter().map(|s| i64::from(pick(s))).fold((0, 0), |(lo, hi), step| (lo.min(step), hi.max(step)))
        };
        Cone { apex, x_steps: extremes(|s| s.0), y_steps: extremes(|s| s.1) }
    }

    /// The first and last column, and the first and last row, of the cone at layer `k`.
    pub fn bounds(&self, grid: &Grid, k: usize) -> ([usize; 2], [usize; 2]) {
        let k = k as i64;
        let clip = |apex: usize, (lo, hi): (i64, i64), count: usize| {
            let top = count as i64 - 1;
            [(apex as i64 + k * lo).clamp(0, top) as usize, (apex as i64 + k * hi).clamp(0, top) as usize]
        };
        (clip(self.apex[0], self.x_steps, grid.x.count), clip(self.apex[1], self.y_steps, grid.y.count))
    }

    /// Whether paths from node `(i, j)` at layer `k` with these moves stay inside the cone.
    pub fn holds(&self, grid: &Grid, steps: &[(i32, i32)], [i, j]: [usize; 2], k: usize) -> bool {
        let other = Cone::new(self.apex, steps);
        let ([i_lo, i_hi], [j_lo, j_hi]) = self.bounds(grid, k);
        let within = |(lo, hi): (i64, i64), (outer_lo, outer_hi): (i64, i64)| lo >= outer_lo && hi <= outer_hi;
        (i_lo..=i_hi).contains(&i)
            && (j_lo..=j_hi).contains(&j)
            && within(other.x_steps, self.x_steps)
            && within(other.y_steps, self.y_steps)
    }
}

/// One bit per node. Rows (fixed y and t) start on a word boundary so that rasterization fills a
/// row interval with a few word operations.
#[derive(Debug, Clone, PartialEq)]
pub struct Occupancy {
    grid: Grid,
    swept_reach: Option<f64>,
    /// Set when only the nodes of this cone were rasterized: all others read as occupied.
    cone: Option<Cone>,
    words_per_row: usize,
    bits: Vec<u64>,
}

impl Occupancy {
    /// An all-free occupancy. `swept_reach` is the longest move (metres per time step) for which
    /// a path through free nodes is collision-free between the time layers too; `None` when the
    /// occupancy only holds at the layer instants.
    pub fn empty(grid: Grid, swept_reach: Option<f64>) -> Occupancy {
        let words_per_row = words_per_row(grid.x.count);
        let bits = vec![0u64; words_per_row * grid.y.count * grid.t.count];
        Occupancy { grid, swept_reach, cone: None, words_per_row, bits }
    }

    /// Marks every node outside `cone` occupied and records that only the nodes inside it hold.
    pub fn restrict_to(&mut self, cone: Cone) {
        let (nx, ny) = (self.grid.x.count, self.grid.y.count);
        for k in 0..self.grid.t.count {
            let ([i_lo, i_hi], [j_lo, j_hi]) = cone.bounds(&self.grid, k);
            for j in 0..ny {
                if !(j_lo..=j_hi).contains(&j) {
                    self.fill_row(j, k, 0, nx - 1);
                    continue;
                }
                if i_lo > 0 {
                    self.fill_row(j, k, 0, i_lo - 1);
                }
                if i_hi + 1 < nx {
                    self.fill_row(j, k, i_hi + 1, nx - 1);
                }
            }
        }
        self.cone = Some(cone);
    }

    /// ORs the static geometry's layer into every time layer.
    pub fn add_static(&mut self, layer: &StaticLayer) -> Result<()> {
        if !layer.fits(&self.grid) {
            return Err(Error::invalid("static_layer", "was rasterized for another grid's x-y nodes; rasterize it for this grid"));
        }
        let words = layer.words();
        for chunk in self.bits.chunks_exact_mut(words.len()) {
            for (word, &bits) in chunk.iter_mut().zip(words) {
                *word |= bits;
            }
        }
        Ok(())
    }

    /// The cone the occupancy was restricted to, if any.
    pub fn cone(&self) -> Option<Cone> {
        self.cone
    }

    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    pub fn swept_reach(&self) -> Option<f64> {
        self.swept_reach
    }

    #[inline]
    pub fn is_occupied(&self, i: usize, j: usize, k: usize) -> bool {
        let row = (k * self.grid.y.count + j) * self.words_per_row;
        self.bits[row + i / 64] >> (i % 64) & 1 == 1
    }

    /// Marks nodes `first..=last` of row `(j, k)` occupied.
    #[inline]
    pub fn fill_row(&mut self, j: usize, k: usize, first: usize, last: usize) {
        debug_assert!(first <= last && last < self.grid.x.count);
        let row = (k * self.grid.y.count + j) * self.words_per_row;
        let (first_word, last_word) = (first / 64, last / 64);
        for word in first_word..=last_word {
            let lo = if word == first_word { first % 64 } else { 0 };
            let hi = if word == last_word { last % 64 } else { 63 };
            let mask = (u64::MAX >> (63 - hi)) & (u64::MAX << lo);
            self.bits[row + word] |= mask;
        }
    }

    /// ORs `masks[n]` into row `j + n` of layer `k`, for a grid whose rows fit one word (at most
    /// 64 nodes along x).
    #[inline]
    pub fn mark_single_word_rows(&mut self, j: usize, k: usize, masks: &[u64]) {
        debug_assert!(self.words_per_row == 1 && j + masks.len() <= self.grid.y.count);
        debug_assert!(self.grid.x.count == 64 || masks.iter().all(|&bits| bits >> self.grid.x.count == 0));
        let first = k * self.grid.y.count + j;
        for (word, &bits) in self.bits[first..first + masks.len()].iter_mut().zip(masks) {
            *word |= bits;
        }
    }

    /// The bits of row `(j, k)`: node `i` is bit `i % 64` of word `i / 64`; bits past the
    /// row's last node are 0.
    pub fn row_words(&self, j: usize, k: usize) -> &[u64] {
        let row = (k * self.grid.y.count + j) * self.words_per_row;
        &self.bits[row..row + self.words_per_row]
    }

    /// The bits of layer `k`, row after row as [`Occupancy::row_words`] gives them.
    pub fn layer_words(&self, k: usize) -> &[u64] {
        let layer = self.grid.y.count * self.words_per_row;
        &self.bits[k * layer..(k + 1) * layer]
    }

    /// The indices `i` of the occupied nodes of row `(j, k)`, in increasing order.
    pub fn occupied_in_row(&self, j: usize, k: usize) -> impl Iterator<Item = usize> + '_ {
        self.row_words(j, k).iter().enumerate().flat_map(|(w, &word)| {
            let mut rest = word;
            std::iter::from_fn(move || {
                (rest != 0).then(|| {
                    let bit = rest.trailing_zeros() as usize;
                    rest &= rest - 1;
                    w * 64 + bit
                })
            })
        })
    }

    pub fn count_occupied(&self) -> u64 {
        self.bits.iter().map(|w| u64::from(w.count_ones())).sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_grid() -> Grid {
        Grid::new(0.0, 40.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap()
    }

    #[test]
    fn paper_grid_has_nodes_at_both_ends() {
        let grid = paper_grid();
        assert_eq!((grid.x.count, grid.y.count, grid.t.count), (41, 11, 41));
        assert_eq!(grid.x.max(), 40.0);
        assert_eq!(grid.t.step, 1.0);
    }

    #[test]
    fn resolution_is_rounded_down_to_span_the_range() {
        let axis = Axis::new("x", 0.0, 10.0, 3.0).unwrap();
        assert_eq!(axis.count, 5);
        assert!((axis.step - 2.5).abs() < 1e-12);
        assert_eq!(axis.nearest(3.7), Some(1));
        assert_eq!(axis.nearest(10.0), Some(4));
        assert_eq!(axis.nearest(10.1), None);
        assert_eq!(axis.nearest(f64::NAN), None);
    }

    #[test]
    fn bad_axes_are_rejected() {
        assert!(matches!(Axis::new("x", 1.0, 1.0, 0.1), Err(Error::InvalidInput { field: "x", .. })));
        assert!(matches!(Axis::new("x", 0.0, 1.0, 0.0), Err(Error::InvalidInput { .. })));
        assert!(matches!(Axis::new("x", f64::NAN, 1.0, 0.1), Err(Error::InvalidInput { .. })));
        assert!(matches!(Axis::new("x", 0.0, 1.0, 1e-12), Err(Error::InvalidInput { .. })));
    }

    #[test]
    fn memory_limit_is_enforced_before_allocation() {
        let err = Grid::new(0.0, 400.0, 0.0, 100.0, 400.0, 0.01, 0.01, 0.01, DEFAULT_MAX_MEMORY_BYTES);
        assert!(matches!(err, Err(Error::GridTooLarge { .. })));
        let big = Grid::new(0.0, 400.0, 0.0, 100.0, 400.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        assert!(big.memory_bytes() < 160 << 20);
    }

    #[test]
    fn fill_row_sets_exactly_the_interval() {
        let grid = Grid::new(0.0, 199.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        let mut occupancy = Occupancy::empty(grid, None);
        occupancy.fill_row(1, 1, 60, 130);
        for i in 0..grid.x.count {
            assert_eq!(occupancy.is_occupied(i, 1, 1), (60..=130).contains(&i), "node {i}");
            assert!(!occupancy.is_occupied(i, 0, 1));
        }
        assert_eq!(occupancy.count_occupied(), 71);
    }
}
