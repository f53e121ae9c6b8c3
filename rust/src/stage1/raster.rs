//! Rasterization of moving circular obstacles into the x-y-t occupancy.
//!
//! The swept mode is conservative: a node `(p, t_k)` is free only when the ego circle, centred
//! within `offset` of `p`, cannot touch any obstacle during the node's time window
//! `[t_k - dt/2, t_k + dt/2]` while the ego moves linearly towards the previous or next node of a
//! path along any move no longer than `reach`. Because each half of an edge between two layers
//! falls in the window of one of its end nodes, a path through free nodes is collision-free in
//! continuous time, not only at the layers.
//!
//! Within the window the ego is at most `reach * |t - t_k| / dt` away from `p`, so the node is
//! occupied exactly when `p` lies in the union over `t` of discs centred at the obstacle position
//! with radius `R_ego + offset + r_i + reach * |t - t_k| / dt`. Between two breakpoints (sample
//! times, window ends, `t_k`) both centre and radius are linear in `t`, and the union of such a
//! family of discs is the convex hull of its two end discs, which is rasterized row by row.

use nalgebra::Vector2;

use crate::error::{finite, Error, Result};
use crate::stage1::grid::{Cone, Grid, Occupancy};
use crate::stage1::static_layer::StaticLayer;

type Point = Vector2<f64>;

/// Obstacle circles sampled at shared, strictly increasing times. Positions are linear between
/// samples and held constant before the first and after the last sample.
#[derive(Debug, Clone)]
pub struct Obstacles {
    times: Vec<f64>,
    /// Row-major `(obstacle, sample)`.
    x: Vec<f64>,
    y: Vec<f64>,
    radii: Vec<f64>,
}

impl Obstacles {
    pub fn new(times: Vec<f64>, x: Vec<f64>, y: Vec<f64>, radii: Vec<f64>) -> Result<Obstacles> {
        if times.is_empty() {
            return Err(Error::invalid("times", "needs at least one sample time"));
        }
        for &t in &times {
            finite("times", t)?;
        }
        for (index, pair) in times.windows(2).enumerate() {
            if pair[1] <= pair[0] {
                return Err(Error::invalid(
                    "times",
                    format!("must be strictly increasing, but times[{}] = {} follows {}", index + 1, pair[1], pair[0]),
                ));
            }
        }
        let expected = radii.len() * times.len();
        if x.len() != expected || y.len() != expected {
            return Err(Error::invalid(
                "obstacle positions",
                format!(
                    "x and y must have shape (obstacles, samples) = ({}, {}), got {} and {} values",
                    radii.len(),
                    times.len(),
                    x.len(),
                    y.len()
                ),
            ));
        }
        for (field, values) in [("obstacle x", &x), ("obstacle y", &y)] {
            // A check of all values without an early exit vectorizes; the bad one is looked up after.
            if !values.iter().fold(true, |all, v| all & v.is_finite()) {
                let bad = values.iter().find(|v| !v.is_finite()).expect("a value is not finite");
                return Err(Error::invalid(field, format!("must be finite, got {bad}")));
            }
        }
        for (index, &r) in radii.iter().enumerate() {
            if !(r.is_finite() && r >= 0.0) {
                return Err(Error::invalid("radii", format!("radii[{index}] must be finite and >= 0, got {r}")));
            }
        }
        Ok(Obstacles { times, x, y, radii })
    }

    pub fn count(&self) -> usize {
        self.radii.len()
    }

    pub fn radius(&self, obstacle: usize) -> f64 {
        self.radii[obstacle]
    }

    /// Position of `obstacle` at time `t` (piecewise-linear, held outside the samples).
    pub fn position(&self, obstacle: usize, t: f64) -> Point {
        self.at(obstacle, self.locate(t))
    }

    fn locate(&self, t: f64) -> Sample {
        self.sample(self.times.partition_point(|&s| s <= t), t)
    }

    /// Where `t` falls, given `after`, the index of the first sample later than `t`.
    fn sample(&self, after: usize, t: f64) -> Sample {
        let n = self.times.len();
        if after == 0 {
            Sample { index: 0, weight: 0.0 }
        } else if after == n {
            Sample { index: n - 1, weight: 0.0 }
        } else {
            let (t0, t1) = (self.times[after - 1], self.times[after]);
            Sample { index: after - 1, weight: (t - t0) / (t1 - t0) }
        }
    }

    fn at(&self, obstacle: usize, sample: Sample) -> Point {
        let base = obstacle * self.times.len() + sample.index;
        let p0 = Point::new(self.x[base], self.y[base]);
        if sample.weight == 0.0 {
            return p0;
        }
        let p1 = Point::new(self.x[base + 1], self.y[base + 1]);
        p0 + (p1 - p0) * sample.weight
    }
}

/// Finds the first sample later than a time by walking from where the last call left off: the
/// times rasterization asks for increase, so a layer's walk is a step or two, not a search.
struct Cursor<'a> {
    times: &'a [f64],
    after: usize,
}

impl Cursor<'_> {
    /// The index of the first sample later than `t`.
    fn seek(&mut self, t: f64) -> usize {
        while self.after > 0 && self.times[self.after - 1] > t {
            self.after -= 1;
        }
        while self.after < self.times.len() && self.times[self.after] <= t {
            self.after += 1;
        }
        self.after
    }
}

/// Where a time falls among the samples: `times[index] + weight * (times[index + 1] - times[index])`.
#[derive(Debug, Clone, Copy)]
struct Sample {
    index: usize,
    weight: f64,
}

/// The ego as Stage 1 sees it: a covering circle whose centre lies within `offset` of the grid
/// node (nodes carry no heading, so the centre may be anywhere on that circle).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ego {
    pub radius: f64,
    pub offset: f64,
}

impl Ego {
    pub fn new(radius: f64, offset: f64) -> Result<Ego> {
        for (field, value) in [("ego_radius", radius), ("ego_offset", offset)] {
            if finite(field, value)? < 0.0 {
                return Err(Error::invalid(field, format!("must be >= 0, got {value}")));
            }
        }
        Ok(Ego { radius, offset })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Conservative in continuous time for moves up to the given reach (module docs).
    Swept,
    /// The paper's test: the node is occupied when the ego circle overlaps an obstacle at the
    /// layer instant only. Paths may clip obstacles between layers.
    Point,
}

/// Rasterizes the obstacles into an occupancy of `grid`, safe in swept mode for moves of at most
/// `reach` metres per time step, and takes in the static geometry's layer, if any, which must have
/// been rasterized for the same grid, ego, reach and mode. With a `cone`, only the nodes inside it
/// are rasterized and all others marked occupied: a search from its apex cannot leave it, so it
/// finds the same paths in a fraction of the work.
pub fn rasterize(
    grid: &Grid,
    obstacles: &Obstacles,
    ego: Ego,
    reach: f64,
    mode: Mode,
    cone: Option<Cone>,
    fixed: Option<&StaticLayer>,
) -> Result<Occupancy> {
    if finite("reach", reach)? < 0.0 {
        return Err(Error::invalid("reach", format!("must be >= 0, got {reach}")));
    }
    if let Some(layer) = fixed {
        let growth = StaticLayer::growth_for(ego, reach, mode);
        if (layer.growth() - growth).abs() > 1e-12 * growth.max(1.0) {
            return Err(Error::invalid(
                "static_layer",
                format!("was rasterized {} m around the polygons, this ego and these moves need {growth} m", layer.growth()),
            ));
        }
    }
    if let Some(Cone { apex: [i, j], .. }) = cone {
        if i >= grid.x.count || j >= grid.y.count {
            return Err(Error::invalid(
                "cone",
                format!("apex node ({i}, {j}) lies outside the grid of {} x {} nodes", grid.x.count, grid.y.count),
            ));
        }
    }
    let mut occupancy = Occupancy::empty(*grid, if mode == Mode::Swept { Some(reach) } else { None });
    if let Some(layer) = fixed {
        occupancy.add_static(layer)?;
    }
    fill_layers(&mut occupancy, obstacles, ego, reach, mode, cone);
    if let Some(cone) = cone {
        occupancy.restrict_to(cone);
    }
    Ok(occupancy)
}

/// Marks every layer of `occupancy`. One call for the whole grid, compiled also for wider vector
/// units and chosen at run time: the choice is paid once, and the code around the row blocks
/// uses the wider units too. AVX-512 goes first: a block's 8 lanes fill one of its registers.
#[multiversion::multiversion(targets("x86_64+avx512f+avx512vl", "x86_64+avx2+fma"))]
fn fill_layers(occupancy: &mut Occupancy, obstacles: &Obstacles, ego: Ego, reach: f64, mode: Mode, cone: Option<Cone>) {
    let grid = *occupancy.grid();
    let dt = grid.t.step;
    let horizon = grid.t.max();
    let mut breakpoints: Vec<(Sample, f64)> = Vec::new();
    let mut chain: Vec<(Point, f64)> = Vec::new();
    let mut sweep = Sweep::default();
    let times = &obstacles.times;
    let mut cursor = Cursor { times, after: 0 };
    for k in 0..grid.t.count {
        let t_k = grid.t.coord(k);
        breakpoints.clear();
        match mode {
            Mode::Point => breakpoints.push((obstacles.sample(cursor.seek(t_k), t_k), 0.0)),
            Mode::Swept => {
                let start = (t_k - 0.5 * dt).max(0.0);
                let end = (t_k + 0.5 * dt).min(horizon);
                let growth = reach / dt;
                let mut push = |t: f64| {
                    let after = cursor.seek(t);
                    breakpoints.push((obstacles.sample(after, t), growth * (t - t_k).abs()));
                    after
                };
                // Each breakpoint's `after` is the first sample past it: the next candidate.
                let mut after = push(start);
                while after < times.len() && times[after] < t_k {
                    after = push(times[after]);
                }
                if t_k > start {
                    after = push(t_k);
                }
                while after < times.len() && times[after] < end {
                    after = push(times[after]);
                }
                if end > t_k {
                    push(end);
                }
            }
        }
        let within = cone.map_or(([0, grid.x.count - 1], [0, grid.y.count - 1]), |cone| cone.bounds(&grid, k));
        for obstacle in 0..obstacles.count() {
            let base = ego.radius + ego.offset + obstacles.radius(obstacle);
            chain.clear();
            chain.extend(breakpoints.iter().map(|&(sample, extra)| (obstacles.at(obstacle, sample), base + extra)));
            sweep.fill(occupancy, k, &chain, within);
        }
    }
}

/// Slack, in node spacings, by which a boundary node counts as covered: keeps the occupancy
/// conservative under floating-point rounding.
const SLACK: f64 = 1e-9;

/// Rows whose spans are computed together, one row per lane: the loops over a block compile to
/// vector instructions.
const ROWS: usize = 8;

/// One value per row of a block.
type Lanes = [f64; ROWS];

/// Rasterizes a chain of discs: the union of the convex hulls of consecutive discs, which is
/// the set swept by a disc whose centre and radius are piecewise linear in time. Buffers are kept
/// between calls.
#[derive(Default)]
struct Sweep {
    chords: Vec<Chord>,
    /// The outer tangents of each consecutive pair of discs.
    edges: Vec<[Edge; 2]>,
    /// Per disc, its chord on the rows of the current block.
    lows: Vec<Lanes>,
    highs: Vec<Lanes>,
}

impl Sweep {
    /// Marks the nodes of layer `k` inside the swept set of `chain`, at least those within
    /// `within` (first and last column, first and last row).
    #[inline(always)]
    fn fill(
        &mut self,
        occupancy: &mut Occupancy,
        k: usize,
        chain: &[(Point, f64)],
        ([first_column, last_column], [first, last]): ([usize; 2], [usize; 2]),
    ) {
        let grid = occupancy.grid();
        let (x_axis, y_axis) = (grid.x, grid.y);
        let extent = |axis: fn(&Point) -> f64| {
            chain.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (c, r)| (lo.min(axis(c) - r), hi.max(axis(c) + r)))
        };
        let ((left, right), (low, high)) = (extent(|c| c.x), extent(|c| c.y));
        let Some((first_row, last_row)) = NodeRange::new(y_axis.min, y_axis.step, y_axis.count).of(low, high) else {
            return;
        };
        let (first_row, last_row) = (first_row.max(first), last_row.min(last));
        // Half a step of margin: a chain that ends that close to the columns is filled anyway.
        let margin = 0.5 * x_axis.step;
        if first_row > last_row || right < x_axis.coord(first_column) - margin || left > x_axis.coord(last_column) + margin {
            return;
        }
        let tolerance = SLACK * y_axis.step;
        self.chords.clear();
        self.chords.extend(chain.iter().map(|&(c, r)| Chord::new(c, r, tolerance)));
        self.edges.clear();
        self.edges.extend(chain.windows(2).map(|pair| outer_tangents(pair[0], pair[1]).map(|t| t.map_or(Edge::NONE, Edge::new))));
        self.lows.resize(chain.len(), [0.0; ROWS]);
        self.highs.resize(chain.len(), [0.0; ROWS]);
        fill_rows(occupancy, k, first_row, last_row, &self.chords, &self.edges, &mut self.lows, &mut self.highs);
    }
}

/// Marks the nodes of rows `first_row..=last_row` of layer `k` inside the hull of each pair of
/// consecutive discs (inside the disc, for a chain of one). A row meets a hull's boundary only on
/// its discs' circles and its tangents, whose end points lie on the circles, so the hull's span on
/// a row runs from the least to the greatest of those crossings.
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn fill_rows(
    occupancy: &mut Occupancy,
    k: usize,
    first_row: usize,
    last_row: usize,
    chords: &[Chord],
    edges: &[[Edge; 2]],
    lows: &mut [Lanes],
    highs: &mut [Lanes],
) {
    let grid = *occupancy.grid();
    let columns = NodeRange::new(grid.x.min, grid.x.step, grid.x.count);
    for j in (first_row..=last_row).step_by(ROWS) {
        let rows = ROWS.min(last_row + 1 - j);
        let y: Lanes = std::array::from_fn(|lane| grid.y.coord(j + lane));
        for ((chord, lo), hi) in chords.iter().zip(lows.iter_mut()).zip(highs.iter_mut()) {
            chord.at(&y, lo, hi);
        }
        if chords.len() == 1 {
            fill_block(occupancy, &columns, j, k, &lows[0], &highs[0], rows);
            continue;
        }
        // Each lane's spans of consecutive hulls usually overlap, and the union of overlapping
        // intervals is one interval: one fill for the chain. Where some lane's spans come apart
        // the block fills hull by hull.
        let mut union_lo = [f64::INFINITY; ROWS];
        let mut union_hi = [f64::NEG_INFINITY; ROWS];
        let mut gaps = [0u64; ROWS];
        for pair in 0..edges.len() {
            let (lo, hi) = hull_span(&y, lows, highs, edges, pair);
            for lane in 0..ROWS {
                // Empty spans are (inf, -inf) and come apart from nothing.
                let gap = ((lo[lane] > union_hi[lane]) | (union_lo[lane] > hi[lane]))
                    & (hi[lane] != f64::NEG_INFINITY)
                    & (union_hi[lane] != f64::NEG_INFINITY);
                gaps[lane] |= u64::from(gap);
                union_lo[lane] = lower(union_lo[lane], lo[lane]);
                union_hi[lane] = upper(union_hi[lane], hi[lane]);
            }
        }
        if gaps.iter().fold(0, |a, &b| a | b) != 0 {
            for pair in 0..edges.len() {
                let (lo, hi) = hull_span(&y, lows, highs, edges, pair);
                fill_block(occupancy, &columns, j, k, &lo, &hi, rows);
            }
        } else {
            fill_block(occupancy, &columns, j, k, &union_lo, &union_hi, rows);
        }
    }
}

/// The span of hull `pair` (of discs `pair` and `pair + 1`) on each row of the block.
#[inline(always)]
fn hull_span(y: &Lanes, lows: &[Lanes], highs: &[Lanes], edges: &[[Edge; 2]], pair: usize) -> (Lanes, Lanes) {
    let mut lo: Lanes = std::array::from_fn(|lane| lower(lows[pair][lane], lows[pair + 1][lane]));
    let mut hi: Lanes = std::array::from_fn(|lane| upper(highs[pair][lane], highs[pair + 1][lane]));
    for edge in &edges[pair] {
        edge.widen(y, &mut lo, &mut hi);
    }
    (lo, hi)
}

/// Marks the nodes in each lane's span on the `rows` rows of layer `k` from row `j` on.
#[inline(always)]
fn fill_block(occupancy: &mut Occupancy, columns: &NodeRange, j: usize, k: usize, lo: &Lanes, hi: &Lanes, rows: usize) {
    let (first, last) = columns.of_lanes(lo, hi);
    if occupancy.grid().x.count <= 64 {
        // Rows of one word take their bits as masks, lane by lane; (1, 0), no nodes, masks none.
        let masks: [u64; ROWS] = std::array::from_fn(|lane| (u64::MAX >> (63 - last[lane])) & (u64::MAX << first[lane]));
        occupancy.mark_single_word_rows(j, k, &masks[..rows]);
    } else {
        for lane in 0..rows {
            if first[lane] <= last[lane] {
                occupancy.fill_row(j + lane, k, first[lane], last[lane]);
            }
        }
    }
}

/// Plain comparisons rather than `f64::min` and `max`, whose NaN rules cost instructions: no NaN
/// gets here (the inputs are checked finite).
#[inline(always)]
fn lower(a: f64, b: f64) -> f64 {
    if b < a {
        b
    } else {
        a
    }
}

#[inline(always)]
fn upper(a: f64, b: f64) -> f64 {
    if b > a {
        b
    } else {
        a
    }
}

/// Adding 2^52 to a non-negative double below 2^52 and subtracting it again rounds it to an
/// integer without a library call (`f64::floor` and `ceil` are calls on baseline x86-64).
const ROUNDING: f64 = 4_503_599_627_370_496.0;

/// The nodes `min + i * step` (`i < count`) of one axis that lie in an interval, widened by
/// [`SLACK`]. Two ways to the same indices: [`NodeRange::of`] one interval at a time, whose
/// branches are cheap there, and [`NodeRange::of_lanes`] a block of them with selects, which
/// vectorize.
struct NodeRange {
    min: f64,
    per_metre: f64,
    top: f64,
}

impl NodeRange {
    fn new(min: f64, step: f64, count: usize) -> NodeRange {
        // A product is cheaper than a quotient; the slack covers the difference in rounding.
        NodeRange { min, per_metre: 1.0 / step, top: (count - 1) as f64 }
    }

    /// `[low, high]` in node units from the first node, widened by the slack.
    #[inline(always)]
    fn scaled(&self, low: f64, high: f64) -> (f64, f64) {
        ((low - self.min) * self.per_metre - SLACK, (high - self.min) * self.per_metre + SLACK)
    }

    /// The first and last index of the nodes in `[low, high]`, or `None`.
    #[inline]
    fn of(&self, low: f64, high: f64) -> Option<(usize, usize)> {
        let (a, b) = self.scaled(low, high);
        // Also rejects NaN, and keeps the casts below within range.
        if !(b >= 0.0 && a <= self.top && a <= b) {
            return None;
        }
        // Signed casts: baseline x86-64 converts between f64 and i64 in one instruction, not usize.
        let first = if a <= 0.0 {
            0
        } else {
            let truncated = a as i64;
            (truncated + i64::from((truncated as f64) < a)) as usize
        };
        let last = if b >= self.top { self.top as usize } else { b as i64 as usize };
        (first <= last).then_some((first, last))
    }

    /// Per lane what [`NodeRange::of`] gives, `(1, 0)` where it gives `None`.
    #[inline(always)]
    fn of_lanes(&self, lo: &Lanes, hi: &Lanes) -> ([usize; ROWS], [usize; ROWS]) {
        let mut first = [0.0; ROWS];
        let mut last = [0.0; ROWS];
        for lane in 0..ROWS {
            let (a, b) = self.scaled(lo[lane], hi[lane]);
            // Exact where used: a in (0, top] and b in [0, top).
            let near_a = (a + ROUNDING) - ROUNDING;
            let near_b = (b + ROUNDING) - ROUNDING;
            let up = if a <= 0.0 {
                0.0
            } else if near_a < a {
                near_a + 1.0
            } else {
                near_a
            };
            let down = if b >= self.top {
                self.top
            } else if near_b > b {
                near_b - 1.0
            } else {
                near_b
            };
            let some = b >= 0.0 && a <= self.top && a <= b && up <= down;
            first[lane] = if some { up } else { 1.0 };
            last[lane] = if some { down } else { 0.0 };
        }
        (first.map(index), last.map(index))
    }
}

/// An integer-valued double in `[0, 2^52)` as an index. Such a number plus 2^52 carries it in the
/// low bits of its mantissa: a conversion without the range checks of `as`.
#[inline(always)]
fn index(value: f64) -> usize {
    ((value + ROUNDING).to_bits() - ROUNDING.to_bits()) as usize
}

/// A disc, ready to give its chord on horizontal rows.
struct Chord {
    centre: Point,
    radius: f64,
    /// A row within this distance of the disc touches it.
    reach: f64,
}

impl Chord {
    fn new(centre: Point, radius: f64, tolerance: f64) -> Chord {
        Chord { centre, radius, reach: radius + tolerance }
    }

    /// The chord on each row `y` as `lo..=hi`; empty (`lo > hi`) on rows that miss the disc.
    #[inline(always)]
    fn at(&self, y: &Lanes, lo: &mut Lanes, hi: &mut Lanes) {
        for lane in 0..ROWS {
            let dy = y[lane] - self.centre.y;
            let half = upper(0.0, self.radius * self.radius - dy * dy).sqrt();
            // Infinities added rather than chosen: the loop then compiles to vector instructions.
            let outside = if dy.abs() <= self.reach { 0.0 } else { f64::INFINITY };
            lo[lane] = (self.centre.x - half) + outside;
            hi[lane] = (self.centre.x + half) - outside;
        }
    }
}

/// A non-horizontal segment as `x = x0 + slope * (y - y0)` for `y` in `[y0, y1]`.
struct Edge {
    y0: f64,
    y1: f64,
    x0: f64,
    slope: f64,
}

impl Edge {
    /// No segment: no row meets it.
    const NONE: Edge = Edge { y0: f64::MAX, y1: f64::MIN, x0: 0.0, slope: 0.0 };

    /// [`Edge::NONE`] for a horizontal segment: a row meets it only at its end points.
    fn new((p0, p1): (Point, Point)) -> Edge {
        let (low, high) = if p0.y <= p1.y { (p0, p1) } else { (p1, p0) };
        if high.y > low.y {
            Edge { y0: low.y, y1: high.y, x0: low.x, slope: (high.x - low.x) / (high.y - low.y) }
        } else {
            Edge::NONE
        }
    }

    /// Widens each row's span to where the row crosses the segment.
    #[inline(always)]
    fn widen(&self, y: &Lanes, lo: &mut Lanes, hi: &mut Lanes) {
        for lane in 0..ROWS {
            let x = self.x0 + self.slope * (y[lane] - self.y0);
            let outside = if y[lane] >= self.y0 && y[lane] <= self.y1 { 0.0 } else { f64::INFINITY };
            lo[lane] = lower(lo[lane], x + outside);
            hi[lane] = upper(hi[lane], x - outside);
        }
    }
}

/// The two outer common tangent segments of two discs, or `None` when one disc contains the other
/// (the hull is then the larger disc).
fn outer_tangents((c0, r0): (Point, f64), (c1, r1): (Point, f64)) -> [Option<(Point, Point)>; 2] {
    let axis = c1 - c0;
    let length = axis.norm();
    let dr = r1 - r0;
    if length <= dr.abs() || length == 0.0 {
        return [None, None];
    }
    let along = axis / length;
    let across = Point::new(-along.y, along.x);
    let cos = -dr / length;
    let sin = (1.0 - cos * cos).max(0.0).sqrt();
    [1.0, -1.0].map(|sign| {
        let normal = along * cos + across * (sign * sin);
        Some((c0 + normal * r0, c1 + normal * r1))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage1::grid::DEFAULT_MAX_MEMORY_BYTES;

    fn grid() -> Grid {
        Grid::new(0.0, 40.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap()
    }

    fn static_obstacle(x: f64, y: f64, r: f64) -> Obstacles {
        Obstacles::new(vec![0.0], vec![x], vec![y], vec![r]).unwrap()
    }

    #[test]
    fn point_mode_marks_the_disc_at_each_layer() {
        let grid = grid();
        let occupancy =
            rasterize(&grid, &static_obstacle(20.0, 5.0, 0.5), Ego::new(1.5, 0.0).unwrap(), 0.0, Mode::Point, None, None).unwrap();
        for k in [0, 17, 40] {
            for j in 0..grid.y.count {
                for i in 0..grid.x.count {
                    let d = ((i as f64 - 20.0).powi(2) + (j as f64 - 5.0).powi(2)).sqrt();
                    assert_eq!(occupancy.is_occupied(i, j, k), d <= 2.0, "node {i} {j} {k}");
                }
            }
        }
    }

    #[test]
    fn a_row_grazing_a_disc_counts_as_covered() {
        // A zero-radius disc a hair below the first row: the rows' own slack must cover it as
        // the index range does.
        let grid = Grid::new(0.0, 2.0, 1e-77, 1.0, 1.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        let obstacles = static_obstacle(0.0, 0.0, 0.0);
        let occupancy = rasterize(&grid, &obstacles, Ego::new(0.0, 0.0).unwrap(), 1.0, Mode::Point, None, None).unwrap();
        assert!(occupancy.is_occupied(0, 0, 0) && occupancy.is_occupied(0, 0, 1));
        assert!(!occupancy.is_occupied(1, 0, 0));
    }

    #[test]
    fn swept_mode_grows_the_disc_by_half_the_reach() {
        let grid = grid();
        let occupancy =
            rasterize(&grid, &static_obstacle(20.0, 5.0, 0.5), Ego::new(1.0, 0.5).unwrap(), 2.0, Mode::Swept, None, None).unwrap();
        assert!(occupancy.is_occupied(23, 5, 10), "3 m from the centre lies within 2 + 1");
        assert!(!occupancy.is_occupied(24, 5, 10));
        assert!(!occupancy.is_occupied(23, 7, 10), "sqrt(13) > 3");
    }

    #[test]
    fn swept_mode_covers_the_motion_within_the_window() {
        // One obstacle moving along x at 4 m/s: during the window of layer 9 (t in [8.5, 9.5])
        // it travels from x = 34 to x = 38.
        let obstacles = Obstacles::new(vec![0.0, 40.0], vec![0.0, 160.0], vec![5.0, 5.0], vec![0.0]).unwrap();
        let occupancy = rasterize(&grid(), &obstacles, Ego::new(0.4, 0.0).unwrap(), 0.0, Mode::Swept, None, None).unwrap();
        let row: Vec<usize> = (0..41).filter(|&i| occupancy.is_occupied(i, 5, 9)).collect();
        assert_eq!(row, (34..=38).collect::<Vec<_>>(), "layer 9 sweeps x in [34, 38]");
    }

    /// Marks of a chain of discs against dense sampling of its motion: no node strictly inside
    /// the swept set may stay free, and no node clearly outside it may be marked.
    fn assert_chain_matches_brute_force(grid: Grid, chain: &[(Point, f64)]) -> Occupancy {
        let mut occupancy = Occupancy::empty(grid, None);
        Sweep::default().fill(&mut occupancy, 0, chain, ([0, grid.x.count - 1], [0, grid.y.count - 1]));
        for j in 0..grid.y.count {
            for i in 0..grid.x.count {
                let p = Point::new(grid.x.coord(i), grid.y.coord(j));
                let gap = |margin: f64| {
                    chain.windows(2).any(|pair| {
                        let ((c0, r0), (c1, r1)) = (pair[0], pair[1]);
                        (0..=1000).any(|s| {
                            let s = s as f64 / 1000.0;
                            (p - (c0 + (c1 - c0) * s)).norm() <= r0 + (r1 - r0) * s + margin
                        })
                    })
                };
                let marked = occupancy.is_occupied(i, j, 0);
                assert!(!gap(-1e-3) || marked, "node {p:?} inside the chain is not marked");
                assert!(!marked || gap(1e-3), "node {p:?} outside the chain is marked");
            }
        }
        occupancy
    }

    #[test]
    fn hull_of_discs_matches_brute_force() {
        let grid = Grid::new(-5.0, 5.0, -5.0, 5.0, 1.0, 0.2, 0.2, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        assert_chain_matches_brute_force(grid, &[(Point::new(-2.0, -1.0), 0.5), (Point::new(2.5, 1.5), 1.5)]);
    }

    #[test]
    fn a_chain_whose_hulls_part_on_a_row_marks_both_pieces() {
        // A V: down-right, then up-right. Rows below the vertex cross the two arms apart, where
        // one span per row would fill the gap between them.
        let grid = Grid::new(-6.0, 6.0, -3.0, 5.0, 1.0, 0.25, 0.25, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        let chain = [(Point::new(-5.0, 4.0), 0.5), (Point::new(0.0, -2.0), 0.5), (Point::new(5.0, 4.0), 0.5)];
        let occupancy = assert_chain_matches_brute_force(grid, &chain);
        let row = grid.y.nearest(3.0).unwrap();
        let marked: Vec<usize> = occupancy.occupied_in_row(row, 0).collect();
        let runs = 1 + marked.windows(2).filter(|pair| pair[1] > pair[0] + 1).count();
        assert_eq!(runs, 2, "y = 3 crosses both arms apart: {marked:?}");
    }

    #[test]
    fn node_ranges_count_nodes_on_the_ends() {
        // Ends exactly on nodes 0..69 once the slack is taken off: both ways must keep them.
        let axis = NodeRange::new(0.0, 1.0, 70);
        for n in 1..60 {
            let lo: Lanes = [n as f64 + SLACK; ROWS];
            let hi: Lanes = std::array::from_fn(|lane| (n + lane) as f64 - SLACK);
            let (first, last) = axis.of_lanes(&lo, &hi);
            for lane in 0..ROWS {
                if (n as f64 + SLACK) - SLACK == n as f64 {
                    assert_eq!(axis.of(lo[lane], hi[lane]), Some((n, n + lane)), "[{}, {}]", lo[lane], hi[lane]);
                }
                assert_eq!((first[lane], last[lane]), axis.of(lo[lane], hi[lane]).unwrap(), "lane {lane} from node {n}");
            }
        }
    }

    proptest::proptest! {
        #[test]
        fn node_ranges_lane_by_lane_match_one_at_a_time(
            bounds in proptest::collection::vec((-30.0..60.0f64, 0.0..20.0f64), ROWS),
            min in -5.0..5.0f64, step in 0.1..3.0f64, count in 1usize..70,
        ) {
            let axis = NodeRange::new(min, step, count);
            // Intervals from empty ones (high < low) to ones wider than the axis, with ends on
            // nodes (and a hair off them) where the rounding decides.
            let lo: Lanes = std::array::from_fn(|lane| bounds[lane].0);
            let hi: Lanes = std::array::from_fn(|lane| if lane % 3 == 0 { min + (bounds[lane].1 * 3.0).round() * step } else { bounds[lane].0 + bounds[lane].1 - 2.0 });
            let (first, last) = axis.of_lanes(&lo, &hi);
            for lane in 0..ROWS {
                let expected = axis.of(lo[lane], hi[lane]);
                let got = (first[lane] <= last[lane]).then_some((first[lane], last[lane]));
                proptest::prop_assert_eq!(got, expected, "lane {} [{}, {}]", lane, lo[lane], hi[lane]);
            }
        }
    }

    #[test]
    fn invalid_obstacles_are_rejected() {
        assert!(Obstacles::new(vec![], vec![], vec![], vec![]).is_err());
        assert!(Obstacles::new(vec![1.0, 1.0], vec![0.0; 2], vec![0.0; 2], vec![1.0]).is_err());
        assert!(Obstacles::new(vec![0.0], vec![f64::NAN], vec![0.0], vec![1.0]).is_err());
        assert!(Obstacles::new(vec![0.0], vec![0.0], vec![0.0], vec![-1.0]).is_err());
        assert!(Obstacles::new(vec![0.0, 1.0], vec![0.0], vec![0.0], vec![1.0]).is_err());
        assert!(Ego::new(-1.0, 0.0).is_err());
    }
}
