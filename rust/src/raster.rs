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
use crate::grid::{Grid, Occupancy};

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
        for (index, pair) in times.windows(2).enumerate() {
            if !(pair[1] > pair[0]) {
                return Err(Error::invalid(
                    "times",
                    format!("must be strictly increasing, but times[{}] = {} follows {}", index + 1, pair[1], pair[0]),
                ));
            }
        }
        for &t in &times {
            finite("times", t)?;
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
            if let Some(bad) = values.iter().find(|v| !v.is_finite()) {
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
        let n = self.times.len();
        let after = self.times.partition_point(|&s| s <= t);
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
            if !(finite(field, value)? >= 0.0) {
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
/// `reach` metres per time step.
pub fn rasterize(grid: &Grid, obstacles: &Obstacles, ego: Ego, reach: f64, mode: Mode) -> Result<Occupancy> {
    if !(finite("reach", reach)? >= 0.0) {
        return Err(Error::invalid("reach", format!("must be >= 0, got {reach}")));
    }
    let mut occupancy = Occupancy::empty(*grid, if mode == Mode::Swept { Some(reach) } else { None });
    let dt = grid.t.step;
    let horizon = grid.t.max();
    let mut breakpoints: Vec<(Sample, f64)> = Vec::new();
    let mut chain: Vec<(Point, f64)> = Vec::new();
    let mut sweep = Sweep::default();
    for k in 0..grid.t.count {
        let t_k = grid.t.coord(k);
        breakpoints.clear();
        match mode {
            Mode::Point => breakpoints.push((obstacles.locate(t_k), 0.0)),
            Mode::Swept => {
                let start = (t_k - 0.5 * dt).max(0.0);
                let end = (t_k + 0.5 * dt).min(horizon);
                let growth = reach / dt;
                let mut push = |t: f64| breakpoints.push((obstacles.locate(t), growth * (t - t_k).abs()));
                let times = &obstacles.times;
                let inside = |lo: f64, hi: f64| {
                    let first = times.partition_point(|&s| s <= lo);
                    &times[first..times.partition_point(|&s| s < hi).max(first)]
                };
                push(start);
                inside(start, t_k).iter().for_each(|&s| push(s));
                if t_k > start {
                    push(t_k);
                }
                inside(t_k, end).iter().for_each(|&s| push(s));
                if end > t_k {
                    push(end);
                }
            }
        }
        for obstacle in 0..obstacles.count() {
            let base = ego.radius + ego.offset + obstacles.radius(obstacle);
            chain.clear();
            chain.extend(breakpoints.iter().map(|&(sample, extra)| (obstacles.at(obstacle, sample), base + extra)));
            sweep.fill(&mut occupancy, k, &chain);
        }
    }
    Ok(occupancy)
}

/// Slack, in node spacings, by which a boundary node counts as covered: keeps the occupancy
/// conservative under floating-point rounding.
const SLACK: f64 = 1e-9;

/// Rasterizes a chain of discs: the union of the convex hulls of consecutive discs, which is
/// the set swept by a disc whose centre and radius are piecewise linear in time. Buffers are kept
/// between calls.
#[derive(Default)]
struct Sweep {
    chords: Vec<Chord>,
    /// The outer tangents of each consecutive pair of discs.
    edges: Vec<[Option<Edge>; 2]>,
}

impl Sweep {
    /// Marks every node of layer `k` inside the swept set of `chain`.
    fn fill(&mut self, occupancy: &mut Occupancy, k: usize, chain: &[(Point, f64)]) {
        let grid = *occupancy.grid();
        let y_axis = grid.y;
        let low = chain.iter().map(|&(c, r)| c.y - r).fold(f64::INFINITY, f64::min);
        let high = chain.iter().map(|&(c, r)| c.y + r).fold(f64::NEG_INFINITY, f64::max);
        let Some((first_row, last_row)) = index_range(low, high, y_axis.min, y_axis.step, y_axis.count) else {
            return;
        };
        let tolerance = SLACK * y_axis.step;
        self.chords.clear();
        self.chords.extend(chain.iter().map(|&(c, r)| Chord::new(c, r, tolerance)));
        self.edges.clear();
        self.edges.extend(chain.windows(2).map(|pair| outer_tangents(pair[0], pair[1]).map(|t| t.and_then(Edge::new))));
        for j in first_row..=last_row {
            let y = y_axis.coord(j);
            // A row meets a hull's boundary only on its discs' circles and its tangents (whose end
            // points lie on the circles, so the discs cover them). Consecutive hulls share a
            // disc, so their spans usually overlap and one fill serves both.
            let mut pending = Span::EMPTY;
            let mut previous = self.chords[0].at(y);
            if self.chords.len() == 1 {
                pending = previous;
            }
            for (chord, edges) in self.chords[1..].iter().zip(&self.edges) {
                let current = chord.at(y);
                let mut span = previous.union(current);
                for edge in edges.iter().flatten() {
                    span = span.with(edge.at(y));
                }
                previous = current;
                if span.is_empty() {
                    continue;
                }
                if !pending.is_empty() && (span.lo > pending.hi || span.hi < pending.lo) {
                    fill_span(occupancy, j, k, pending);
                    pending = span;
                } else {
                    pending = pending.union(span);
                }
            }
            fill_span(occupancy, j, k, pending);
        }
    }
}

fn fill_span(occupancy: &mut Occupancy, j: usize, k: usize, span: Span) {
    let x_axis = occupancy.grid().x;
    if let Some((first, last)) = index_range(span.lo, span.hi, x_axis.min, x_axis.step, x_axis.count) {
        occupancy.fill_row(j, k, first, last);
    }
}

/// An interval of x on one row; empty when `lo > hi`.
#[derive(Clone, Copy)]
struct Span {
    lo: f64,
    hi: f64,
}

impl Span {
    const EMPTY: Span = Span { lo: f64::INFINITY, hi: f64::NEG_INFINITY };

    fn is_empty(self) -> bool {
        self.lo > self.hi
    }

    /// Plain comparisons rather than `f64::min`, whose NaN rules cost instructions: no NaN gets
    /// here (the inputs are checked finite).
    #[inline]
    fn union(self, other: Span) -> Span {
        Span { lo: if other.lo < self.lo { other.lo } else { self.lo }, hi: if other.hi > self.hi { other.hi } else { self.hi } }
    }

    #[inline]
    fn with(self, x: Option<f64>) -> Span {
        match x {
            Some(x) => self.union(Span { lo: x, hi: x }),
            None => self,
        }
    }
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

    #[inline]
    fn at(&self, y: f64) -> Span {
        let dy = y - self.centre.y;
        if dy.abs() <= self.reach {
            let half = (self.radius * self.radius - dy * dy).max(0.0).sqrt();
            Span { lo: self.centre.x - half, hi: self.centre.x + half }
        } else {
            Span::EMPTY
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
    /// `None` for a horizontal segment: a row meets it only at its end points.
    fn new((p0, p1): (Point, Point)) -> Option<Edge> {
        let (low, high) = if p0.y <= p1.y { (p0, p1) } else { (p1, p0) };
        (high.y > low.y).then(|| Edge { y0: low.y, y1: high.y, x0: low.x, slope: (high.x - low.x) / (high.y - low.y) })
    }

    #[inline]
    fn at(&self, y: f64) -> Option<f64> {
        (y >= self.y0 && y <= self.y1).then_some(self.x0 + self.slope * (y - self.y0))
    }
}

/// Indices of the nodes `min + i * step` (`i < count`) that lie in `[low, high]`, widened by
/// [`SLACK`]. Rounds by hand: `f64::ceil` and `floor` are library calls on baseline x86-64.
#[inline]
fn index_range(low: f64, high: f64, min: f64, step: f64, count: usize) -> Option<(usize, usize)> {
    let top = (count - 1) as f64;
    // A product is cheaper than a quotient; the slack covers the difference in rounding.
    let per_metre = 1.0 / step;
    let a = (low - min) * per_metre - SLACK;
    let b = (high - min) * per_metre + SLACK;
    // Also rejects NaN, and keeps the casts below within range.
    if !(b >= 0.0 && a <= top && a <= b) {
        return None;
    }
    // Signed casts: baseline x86-64 converts between f64 and i64 in one instruction, not usize.
    let first = if a <= 0.0 {
        0
    } else {
        let truncated = a as i64;
        (truncated + i64::from((truncated as f64) < a)) as usize
    };
    let last = if b >= top { count - 1 } else { b as i64 as usize };
    (first <= last).then_some((first, last))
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
    use crate::grid::DEFAULT_MAX_MEMORY_BYTES;

    fn grid() -> Grid {
        Grid::new(0.0, 40.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap()
    }

    fn static_obstacle(x: f64, y: f64, r: f64) -> Obstacles {
        Obstacles::new(vec![0.0], vec![x], vec![y], vec![r]).unwrap()
    }

    #[test]
    fn point_mode_marks_the_disc_at_each_layer() {
        let grid = grid();
        let occupancy = rasterize(&grid, &static_obstacle(20.0, 5.0, 0.5), Ego::new(1.5, 0.0).unwrap(), 0.0, Mode::Point).unwrap();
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
        let occupancy = rasterize(&grid, &obstacles, Ego::new(0.0, 0.0).unwrap(), 1.0, Mode::Point).unwrap();
        assert!(occupancy.is_occupied(0, 0, 0) && occupancy.is_occupied(0, 0, 1));
        assert!(!occupancy.is_occupied(1, 0, 0));
    }

    #[test]
    fn swept_mode_grows_the_disc_by_half_the_reach() {
        let grid = grid();
        let occupancy = rasterize(&grid, &static_obstacle(20.0, 5.0, 0.5), Ego::new(1.0, 0.5).unwrap(), 2.0, Mode::Swept).unwrap();
        assert!(occupancy.is_occupied(23, 5, 10), "3 m from the centre lies within 2 + 1");
        assert!(!occupancy.is_occupied(24, 5, 10));
        assert!(!occupancy.is_occupied(23, 7, 10), "sqrt(13) > 3");
    }

    #[test]
    fn swept_mode_covers_the_motion_within_the_window() {
        // One obstacle moving along x at 4 m/s: during the window of layer 9 (t in [8.5, 9.5])
        // it travels from x = 34 to x = 38.
        let obstacles = Obstacles::new(vec![0.0, 40.0], vec![0.0, 160.0], vec![5.0, 5.0], vec![0.0]).unwrap();
        let occupancy = rasterize(&grid(), &obstacles, Ego::new(0.4, 0.0).unwrap(), 0.0, Mode::Swept).unwrap();
        let row: Vec<usize> = (0..41).filter(|&i| occupancy.is_occupied(i, 5, 9)).collect();
        assert_eq!(row, (34..=38).collect::<Vec<_>>(), "layer 9 sweeps x in [34, 38]");
    }

    #[test]
    fn hull_of_discs_matches_brute_force() {
        let grid = Grid::new(-5.0, 5.0, -5.0, 5.0, 1.0, 0.2, 0.2, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        let mut occupancy = Occupancy::empty(grid, None);
        let (c0, r0, c1, r1) = (Point::new(-2.0, -1.0), 0.5, Point::new(2.5, 1.5), 1.5);
        Sweep::default().fill(&mut occupancy, 0, &[(c0, r0), (c1, r1)]);
        for j in 0..grid.y.count {
            for i in 0..grid.x.count {
                let p = Point::new(grid.x.coord(i), grid.y.coord(j));
                let inside = (0..=1000).any(|s| {
                    let s = s as f64 / 1000.0;
                    (p - (c0 + (c1 - c0) * s)).norm() <= r0 + (r1 - r0) * s + 1e-3
                });
                let strictly = (0..=1000).any(|s| {
                    let s = s as f64 / 1000.0;
                    (p - (c0 + (c1 - c0) * s)).norm() <= r0 + (r1 - r0) * s - 1e-3
                });
                let marked = occupancy.is_occupied(i, j, 0);
                assert!(!strictly || marked, "node {p:?} inside the hull is not marked");
                assert!(!marked || inside, "node {p:?} outside the hull is marked");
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
