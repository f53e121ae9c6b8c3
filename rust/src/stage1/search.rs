//! The 3D A* of the paper's Algorithm 1 over the x-y-t grid.
//!
//! Every move advances exactly one time layer, so time strictly increases, and the goal is any
//! node of the last layer. The cost of a path is the length in metres of its moves plus
//! `goal_weight` times the distance from its last node to the goal position:
//!
//! `J = sum |p_{k+1} - p_k| + goal_weight * |p_end - goal|`.
//!
//! The heuristic (module `heuristic`) is consistent, so the first last-layer node taken from OPEN
//! ends an optimal path. Ties in `f` go to the deeper node, which keeps the search narrow on open
//! maps. On small grids the heuristic is the exact cost-to-go, and A* with it would expand one
//! optimal path only: the search walks that path directly, and a forward spread of the reachable
//! nodes answers "no path" before any sweep.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::time::{Duration, Instant};

use crate::error::{finite, Error, Result};
use crate::stage1::grid::{Grid, Occupancy};
use crate::stage1::heuristic::{sweeps, CostToGo, FreeSpace, Reach};
use crate::stage1::visits::{Arrays, MapThenArrays, Visits, ARRAYS_UP_TO};

/// Moves as node steps `(di, dj)`; each also advances one time layer.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MoveSet {
    steps: Vec<(i32, i32)>,
}

/// Move indices share a byte with the closed flag in the search state.
const MAX_MOVES: usize = 126;
/// Longest allowed step along an axis, in nodes.
const MAX_STEP: i32 = 1024;

impl MoveSet {
    pub fn new(steps: Vec<(i32, i32)>) -> Result<MoveSet> {
        if steps.is_empty() || steps.len() > MAX_MOVES {
            return Err(Error::invalid("moves", format!("needs 1 to {MAX_MOVES} moves, got {}", steps.len())));
        }
        for (index, &(di, dj)) in steps.iter().enumerate() {
            if di.abs() > MAX_STEP || dj.abs() > MAX_STEP {
                return Err(Error::invalid("moves", format!("move {index} ({di}, {dj}) is longer than {MAX_STEP} nodes")));
            }
            if steps[..index].contains(&(di, dj)) {
                return Err(Error::invalid("moves", format!("move ({di}, {dj}) is listed twice")));
            }
        }
        Ok(MoveSet { steps })
    }

    /// The paper's four forward moves: (1,-1), (1,1), (1,0) and waiting (0,0).
    pub fn forward() -> MoveSet {
        MoveSet { steps: vec![(1, -1), (1, 1), (1, 0), (0, 0)] }
    }

    /// The eight neighbours and waiting, for maps where the AGV may go anywhere.
    pub fn omni() -> MoveSet {
        let mut steps: Vec<(i32, i32)> = (-1..=1).flat_map(|di| (-1..=1).map(move |dj| (di, dj))).collect();
        steps.retain(|&step| step != (0, 0));
        steps.push((0, 0));
        MoveSet { steps }
    }

    pub fn steps(&self) -> &[(i32, i32)] {
        &self.steps
    }

    fn lengths(&self, grid: &Grid) -> Vec<f64> {
        self.steps.iter().map(|&(di, dj)| (di as f64 * grid.x.step).hypot(dj as f64 * grid.y.step)).collect()
    }

    /// The longest move in metres on `grid`: what swept rasterization must cover.
    pub fn reach(&self, grid: &Grid) -> f64 {
        self.lengths(grid).into_iter().fold(0.0, f64::max)
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SearchParams {
    /// Weight of the terminal distance to the goal against path length.
    pub goal_weight: f64,
    /// Stop with [`Status::ExpansionLimit`] after this many expansions.
    pub max_expansions: Option<u64>,
    /// The path waits at the start until this layer, and only the start node of this layer is
    /// tested in the occupancy: the caller vouches for the wait before it (a vehicle starting at
    /// rest cannot follow a move from t = 0 anyway, and its stay at the start can be checked
    /// exactly).
    pub start_layer: usize,
    /// Which moves may leave the start node, one flag per move of the set. When given, the start
    /// node itself is not tested in the occupancy: the caller has checked exactly the wait and the
    /// first half of each allowed move (the second half lies in the next node's window).
    pub start_moves: Option<Vec<bool>>,
    /// Stop with [`Status::TimeLimit`] once the search has run this long (checked every
    /// [`CLOCK_EVERY`] expansions, so it overshoots by microseconds at most).
    pub time_limit: Option<Duration>,
}

/// Expansions between two looks at the clock.
pub const CLOCK_EVERY: u64 = 256;

impl Default for SearchParams {
    fn default() -> Self {
        SearchParams { goal_weight: 10.0, max_expansions: None, start_layer: 0, start_moves: None, time_limit: None }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    Found,
    /// OPEN ran empty: every path is blocked before the last layer.
    NoPath,
    ExpansionLimit,
    /// The time limit ran out first.
    TimeLimit,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    pub status: Status,
    /// Node indices `(i, j, k)` of the path, one per layer from 0; empty unless found.
    pub path: Vec<[usize; 3]>,
    /// `J` of the path; infinite unless found.
    pub cost: f64,
    pub expanded: u64,
    /// The latest layer any expanded node reached; without a path, the search got stuck between
    /// this layer and the next.
    pub deepest_layer: usize,
    pub elapsed: Duration,
}

impl Outcome {
    fn found(path: Vec<[usize; 3]>, cost: f64, expanded: u64, deepest_layer: usize, began: Instant) -> Outcome {
        Outcome { status: Status::Found, path, cost, expanded, deepest_layer, elapsed: began.elapsed() }
    }

    /// An outcome without a path.
    fn pathless(status: Status, expanded: u64, deepest_layer: usize, began: Instant) -> Outcome {
        Outcome { status, path: Vec::new(), cost: f64::INFINITY, expanded, deepest_layer, elapsed: began.elapsed() }
    }
}

/// Search state per node: 0 when unreached, else the move that reached it plus one (or
/// `START`), with `CLOSED` set once expanded.
const CLOSED: u8 = 0x80;
const START: u8 = 0x7f;

#[derive(Debug, Clone, Copy)]
struct Entry {
    /// `f` rounded down to a multiple of [`F_QUANTUM`] (see [`Entry::new`]).
    key: f64,
    layer: u32,
    node: u32,
}

/// Paths of equal cost reach the same node with `f` values that differ in the last bits, since
/// their sums run in different orders. Rounding `f` down to this quantum lets such ties go to the
/// deeper node, as exact ties do: with the exact cost-to-go, A* then walks down one optimal path
/// instead of expanding every order of the same moves. The returned path may cost up to this much
/// more than the optimum.
const F_QUANTUM: f64 = 1.0 / (1u64 << 32) as f64;

impl Entry {
    fn new(f: f64, layer: u32, node: u32) -> Entry {
        let scaled = f / F_QUANTUM;
        // Truncation is monotone, which is all the order needs; values too large to scale keep
        // their own.
        let key = if scaled.abs() < 9.0e18 { (scaled as i64) as f64 * F_QUANTUM } else { f };
        Entry { key, layer, node }
    }
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    /// The max-heap pops the smallest `f`, then the deepest layer, then the smallest node.
    fn cmp(&self, other: &Self) -> Ordering {
        other.key.total_cmp(&self.key).then(self.layer.cmp(&other.layer)).then(other.node.cmp(&self.node))
    }
}

/// Runs the 3D A* from the node nearest to `start` at t = 0; a path found is retimed ([`retime`]):
/// its moves paced evenly over the layers after the start wait, else as early as the occupancy
/// lets them, else as found.
pub fn search(occupancy: &Occupancy, moves: &MoveSet, start: (f64, f64), goal: (f64, f64), params: &SearchParams) -> Result<Outcome> {
    let mut outcome = optimal_path(occupancy, moves, start, goal, params)?;
    if outcome.status == Status::Found {
        let path = &outcome.path;
        outcome.path = retime(occupancy, moves, params, path, Timing::Paced)
            .or_else(|| retime(occupancy, moves, params, path, Timing::Early))
            .unwrap_or_else(|| path.clone());
    }
    Ok(outcome)
}

/// When [`retime`] makes a path's moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Timing {
    /// Move m of M over the L layers after the start wait is due at layer L m / M: the path keeps
    /// an even pace and arrives at the end, as a vehicle with time to spare would drive.
    Paced,
    /// Every move is due at once: the path moves first and waits at its end.
    Early,
}

/// The same moves in the same order, each made at the first layer from its due time (`timing`)
/// the occupancy allows, waiting where it is not due yet or blocked; `None` where the moves cannot
/// be so timed. Waiting costs nothing, so an optimal path may wait anywhere: A* with a heuristic
/// that ignores the obstacles waits at the start first, and a path with time to spare then rushes
/// to the goal at the end, a poor warm start; one that arrives early and waits at the goal warms
/// long plans poorly too. The cost is the same, the path ending at the same node.
fn retime(occupancy: &Occupancy, moves: &MoveSet, params: &SearchParams, path: &[[usize; 3]], timing: Timing) -> Option<Vec<[usize; 3]>> {
    let first = params.start_layer.min(path.len() - 1);
    let offset = |a: [usize; 3], b: [usize; 3]| (b[0] as i64 - a[0] as i64, b[1] as i64 - a[1] as i64);
    let steps: Vec<(i64, i64)> = path[first..].windows(2).map(|pair| offset(pair[0], pair[1])).filter(|&step| step != (0, 0)).collect();
    let layers = path.len() - 1 - first;
    let due = |made: usize| match timing {
        Timing::Paced => first + made * layers / steps.len().max(1),
        Timing::Early => first,
    };
    // Out of the start node, only the moves the caller allows (`start_moves`), waiting included.
    let allowed_at_start = |step: (i64, i64)| {
        params
            .start_moves
            .as_ref()
            .is_none_or(|flags| moves.steps.iter().position(|&(di, dj)| (i64::from(di), i64::from(dj)) == step).is_some_and(|m| flags[m]))
    };
    let mut timed = path[..=first].to_vec();
    let mut made = 0;
    for k in first..path.len() - 1 {
        let [i, j, _] = timed[k];
        let open = |(di, dj): (i64, i64)| {
            let (ni, nj) = ((i as i64 + di) as usize, (j as i64 + dj) as usize);
            ((k > first || allowed_at_start((di, dj))) && !occupancy.is_occupied(ni, nj, k + 1)).then_some([ni, nj, k + 1])
        };
        let next = steps.get(made).filter(|_| k >= due(made)).and_then(|&step| open(step));
        if let Some(node) = next {
            made += 1;
            timed.push(node);
        } else {
            timed.push(open((0, 0))?);
        }
    }
    (made == steps.len()).then_some(timed)
}

/// The 3D A* itself: an optimal path, timed as the search found it.
fn optimal_path(occupancy: &Occupancy, moves: &MoveSet, start: (f64, f64), goal: (f64, f64), params: &SearchParams) -> Result<Outcome> {
    let began = Instant::now();
    let start = validate(occupancy, moves, start, goal, params)?;
    let grid = occupancy.grid();
    let nodes = grid.nodes();
    let lengths = moves.lengths(grid);
    let free_space = FreeSpace::new(grid, &moves.steps, goal, params.goal_weight);
    let start_f = free_space.at(start[0], start[1], start[2]);
    if sweeps(grid, &moves.steps) {
        let reach = Reach::spread(occupancy, &moves.steps, params.start_moves.as_deref(), start);
        if reach.deepest_layer() < grid.t.count - 1 {
            return Ok(Outcome::pathless(Status::NoPath, 0, reach.deepest_layer(), began));
        }
        let deadline = params.time_limit.and_then(|limit| began.checked_add(limit));
        let Some(cost_to_go) = CostToGo::sweep(occupancy, &moves.steps, &lengths, &free_space, &reach, deadline) else {
            return Ok(Outcome::pathless(Status::TimeLimit, 0, start[2], began));
        };
        return Ok(descend(occupancy, moves, &lengths, params, start, &cost_to_go, start_f, began));
    }
    Ok(if nodes <= ARRAYS_UP_TO {
        astar(occupancy, moves, &lengths, params, start, Arrays::new(nodes), &free_space, start_f, began)
    } else {
        astar(occupancy, moves, &lengths, params, start, MapThenArrays::new(nodes), &free_space, start_f, began)
    })
}

/// Checks the inputs and returns the start node `[i, j, k]`.
fn validate(occupancy: &Occupancy, moves: &MoveSet, start: (f64, f64), goal: (f64, f64), params: &SearchParams) -> Result<[usize; 3]> {
    let grid = occupancy.grid();
    if let Some(reach) = occupancy.swept_reach() {
        let longest = moves.reach(grid);
        if longest > reach * (1.0 + 1e-12) {
            return Err(Error::invalid(
                "moves",
                format!("the longest move is {longest} m but the occupancy was swept for moves up to {reach} m; rasterize with the same move set"),
            ));
        }
    }
    let weight = finite("goal_weight", params.goal_weight)?;
    if weight < 0.0 {
        return Err(Error::invalid("goal_weight", format!("must be >= 0, got {weight}")));
    }
    for (field, (x, y)) in [("start", start), ("goal", goal)] {
        finite(field, x)?;
        finite(field, y)?;
    }
    let (Some(i0), Some(j0)) = (grid.x.nearest(start.0), grid.y.nearest(start.1)) else {
        return Err(Error::invalid(
            "start",
            format!(
                "({}, {}) lies outside the grid x in [{}, {}], y in [{}, {}]",
                start.0,
                start.1,
                grid.x.min,
                grid.x.max(),
                grid.y.min,
                grid.y.max()
            ),
        ));
    };
    let k0 = params.start_layer;
    if k0 >= grid.t.count {
        return Err(Error::invalid("start_layer", format!("must be below the {} time layers, got {k0}", grid.t.count)));
    }
    if let Some(cone) = occupancy.cone() {
        if !cone.holds(grid, &moves.steps, [i0, j0], k0) {
            let [ai, aj] = cone.apex;
            return Err(Error::invalid(
                "start",
                format!(
                    "the occupancy holds only for paths from ({}, {}) with the moves it was rasterized for, and paths from ({}, {}) at layer {k0} with these moves may leave that cone; rasterize from this start, or the whole grid",
                    grid.x.coord(ai),
                    grid.y.coord(aj),
                    grid.x.coord(i0),
                    grid.y.coord(j0)
                ),
            ));
        }
    }
    if let Some(allowed) = &params.start_moves {
        if allowed.len() != moves.steps.len() {
            return Err(Error::invalid("start_moves", format!("needs one flag per move ({}), got {}", moves.steps.len(), allowed.len())));
        }
    } else if occupancy.is_occupied(i0, j0, k0) {
        return Err(Error::StartBlocked { x: grid.x.coord(i0), y: grid.y.coord(j0), t: grid.t.coord(k0) });
    }
    Ok([i0, j0, k0])
}

/// A* with the exact cost-to-go expands the nodes of one optimal path only, so this walks that
/// path directly: each step takes the move with the least length plus cost-to-go, ties broken as
/// OPEN breaks them (by the rounded `f`, then the smallest node). A path is known to exist.
#[allow(clippy::too_many_arguments)]
fn descend(
    occupancy: &Occupancy,
    moves: &MoveSet,
    lengths: &[f64],
    params: &SearchParams,
    start: [usize; 3],
    cost_to_go: &CostToGo,
    start_f: f64,
    began: Instant,
) -> Outcome {
    let grid = occupancy.grid();
    let last = grid.t.count - 1;
    let [i0, j0, k0] = start;
    let mut path: Vec<[usize; 3]> = (0..k0).map(|layer| [i0, j0, layer]).collect();
    let (mut node, mut cost) = (start, 0.0);
    loop {
        let [i, j, k] = node;
        let expanded = (k - k0) as u64;
        if params.max_expansions.is_some_and(|limit| expanded >= limit) {
            return Outcome::pathless(Status::ExpansionLimit, expanded, k.saturating_sub(1).max(k0), began);
        }
        path.push(node);
        if k == last {
            // At the last layer every estimate is the terminal term (the start's too).
            let rest = if node == start { start_f } else { cost_to_go.at(i, j, k) };
            return Outcome::found(path, cost + rest, expanded + 1, k, began);
        }
        // Occupied nodes and dead ends have an infinite cost-to-go.
        let best = moves.steps.iter().zip(lengths).enumerate().filter_map(|(m, (&(di, dj), &length))| {
            if node == start && params.start_moves.as_ref().is_some_and(|allowed| !allowed[m]) {
                return None;
            }
            let (ni, nj) = (step(i, di, grid.x.count)?, step(j, dj, grid.y.count)?);
            let next = grid.node_index(ni, nj, k + 1);
            let rest = cost_to_go.at(ni, nj, k + 1);
            rest.is_finite().then(|| (Entry::new(cost + length + rest, k as u32 + 1, next as u32), length, [ni, nj, k + 1]))
        });
        // `Entry` orders as OPEN pops, the greatest first.
        let Some((_, length, next)) = best.max_by(|a, b| a.0.cmp(&b.0)) else {
            return Outcome::pathless(Status::NoPath, expanded + 1, k, began);
        };
        cost += length;
        node = next;
    }
}

/// The A* loop from the validated start node. The start is taken first whatever `start_f`, but
/// at the last layer `f` is the cost, so there it must be the terminal term: the free-space
/// estimate gives it even for a start node the caller vouched for.
#[allow(clippy::too_many_arguments)]
fn astar<V: Visits>(
    occupancy: &Occupancy,
    moves: &MoveSet,
    lengths: &[f64],
    params: &SearchParams,
    [i0, j0, k0]: [usize; 3],
    mut visits: V,
    estimate: &FreeSpace,
    start_f: f64,
    began: Instant,
) -> Outcome {
    let grid = occupancy.grid();
    let (nx, ny, nt) = (grid.x.count, grid.y.count, grid.t.count);
    let layer_size = nx * ny;
    let mut open = BinaryHeap::new();
    let start_node = grid.node_index(i0, j0, k0);
    visits.set(start_node, START, 0.0);
    open.push(Entry::new(start_f, k0 as u32, start_node as u32));

    let mut expanded = 0u64;
    let mut deepest_layer = k0;
    while let Some(Entry { layer, node, .. }) = open.pop() {
        let node = node as usize;
        if visits.state(node) & CLOSED != 0 {
            continue;
        }
        if params.max_expansions.is_some_and(|limit| expanded >= limit) {
            return Outcome::pathless(Status::ExpansionLimit, expanded, deepest_layer, began);
        }
        if expanded % CLOCK_EVERY == 0 && params.time_limit.is_some_and(|limit| began.elapsed() >= limit) {
            return Outcome::pathless(Status::TimeLimit, expanded, deepest_layer, began);
        }
        visits.mark(node, CLOSED);
        expanded += 1;
        let k = layer as usize;
        deepest_layer = deepest_layer.max(k);
        let (j, i) = ((node - k * layer_size) / nx, (node - k * layer_size) % nx);
        if k == nt - 1 {
            // At the last layer every estimate is the terminal term (the start's too).
            let rest = if node == start_node { start_f } else { estimate.at(i, j, k) };
            let cost = visits.cost(node) + rest;
            let path = backtrack(&visits, grid, moves, [i, j, k]);
            return Outcome::found(path, cost, expanded, deepest_layer, began);
        }
        for (m, &(di, dj)) in moves.steps.iter().enumerate() {
            if node == start_node && params.start_moves.as_ref().is_some_and(|allowed| !allowed[m]) {
                continue;
            }
            let (Some(ni), Some(nj)) = (step(i, di, nx), step(j, dj, ny)) else { continue };
            if occupancy.is_occupied(ni, nj, k + 1) {
                continue;
            }
            let next = grid.node_index(ni, nj, k + 1);
            let reached = visits.state(next);
            if reached & CLOSED != 0 {
                continue;
            }
            let cost = visits.cost(node) + lengths[m];
            if reached == 0 || cost < visits.cost(next) {
                let rest = estimate.at(ni, nj, k + 1);
                if rest == f64::INFINITY {
                    continue;
                }
                visits.set(next, m as u8 + 1, cost);
                open.push(Entry::new(cost + rest, layer + 1, next as u32));
            }
        }
    }
    Outcome::pathless(Status::NoPath, expanded, deepest_layer, began)
}

#[inline]
fn step(index: usize, delta: i32, count: usize) -> Option<usize> {
    let moved = index as i64 + delta as i64;
    (0..count as i64).contains(&moved).then_some(moved as usize)
}

fn backtrack(visits: &impl Visits, grid: &Grid, moves: &MoveSet, end: [usize; 3]) -> Vec<[usize; 3]> {
    let mut path = vec![end];
    let [mut i, mut j, mut k] = end;
    loop {
        let code = visits.state(grid.node_index(i, j, k)) & !CLOSED;
        if code == START {
            break;
        }
        let (di, dj) = moves.steps[code as usize - 1];
        i = (i as i64 - di as i64) as usize;
        j = (j as i64 - dj as i64) as usize;
        k -= 1;
        path.push([i, j, k]);
    }
    // The wait at the start before the start layer.
    path.extend((0..k).rev().map(|layer| [i, j, layer]));
    path.reverse();
    path
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stage1::grid::{Cone, DEFAULT_MAX_MEMORY_BYTES};
    use crate::stage1::raster::{rasterize, Ego, Mode, Obstacles};

    fn paper_grid() -> Grid {
        Grid::new(0.0, 40.0, 0.0, 10.0, 40.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap()
    }

    #[test]
    fn a_large_grid_searched_through_the_map_finds_what_the_arrays_find() {
        let grid = Grid::new(0.0, 200.0, 0.0, 50.0, 200.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        assert!(grid.nodes() > 1 << 20, "large enough to start with the map");
        let times: Vec<f64> = (0..=20).map(|n| n as f64 * 10.0).collect();
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for (centre, speed) in [(60.0, 0.1), (120.0, -0.15), (170.0, 0.05)] {
            x.extend(times.iter().map(|_| centre));
            y.extend(times.iter().map(|t| (25.0 + speed * t).rem_euclid(50.0)));
        }
        let obstacles = Obstacles::new(times, x, y, vec![12.0, 15.0, 10.0]).unwrap();
        let moves = MoveSet::forward();
        let occupancy = rasterize(&grid, &obstacles, Ego::new(2.0, 0.0).unwrap(), moves.reach(&grid), Mode::Swept, None, None).unwrap();
        let params = SearchParams::default();
        let start = validate(&occupancy, &moves, (0.0, 25.0), (200.0, 25.0), &params).unwrap();
        let free_space = FreeSpace::new(&grid, moves.steps(), (200.0, 25.0), params.goal_weight);
        let lengths = moves.lengths(&grid);
        let mapped =
            astar(&occupancy, &moves, &lengths, &params, start, MapThenArrays::new(grid.nodes()), &free_space, 0.0, Instant::now());
        let reference = astar(&occupancy, &moves, &lengths, &params, start, Arrays::new(grid.nodes()), &free_space, 0.0, Instant::now());
        assert_eq!(mapped.status, Status::Found);
        assert!(mapped.path.iter().any(|node| node[1] != 25), "the obstacles force a detour");
        assert_eq!((&mapped.path, mapped.cost, mapped.expanded), (&reference.path, reference.cost, reference.expanded));
        // The search sweeps a grid of this size, and finds a path as short.
        assert!(sweeps(&grid, moves.steps()));
        let swept = search(&occupancy, &moves, (0.0, 25.0), (200.0, 25.0), &params).unwrap();
        assert_eq!(swept.status, Status::Found);
        assert!((swept.cost - reference.cost).abs() <= 1e-9 * reference.cost, "{} against {}", swept.cost, reference.cost);
    }

    /// The free-space A* on the same inputs, without the sweep.
    fn free_space_search(occupancy: &Occupancy, moves: &MoveSet, start: (f64, f64), goal: (f64, f64), params: &SearchParams) -> Outcome {
        let grid = occupancy.grid();
        let start = validate(occupancy, moves, start, goal, params).unwrap();
        let free_space = FreeSpace::new(grid, moves.steps(), goal, params.goal_weight);
        let start_f = free_space.at(start[0], start[1], start[2]);
        astar(occupancy, moves, &moves.lengths(grid), params, start, Arrays::new(grid.nodes()), &free_space, start_f, Instant::now())
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(300))]

        #[test]
        fn the_swept_search_finds_what_the_free_space_search_finds(
            (nx, ny, nt) in (2usize..140, 2usize..8, 2usize..12),
            blocks in proptest::collection::vec((0.0..1.0f64, 0.0..1.0f64, 0.0..1.0f64, 0.0..0.6f64), 0..30),
            steps in proptest::collection::hash_set((-2..=2i32, -1..=1i32), 1..6),
            start in (0.0..1.0f64, 0.0..1.0f64),
            goal in (-0.2..1.2f64, -0.2..1.2f64),
            weight in 0.0..15.0f64,
            start_layer in 0usize..4,
            start_moves in proptest::option::of(proptest::collection::vec(proptest::prelude::any::<bool>(), 6)),
        ) {
            let grid = Grid::new(0.0, (nx - 1) as f64, 0.0, (ny - 1) as f64, (nt - 1) as f64, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
            let mut occupancy = Occupancy::empty(grid, None);
            for (x, y, t, length) in blocks {
                let (i, j, k) = ((x * nx as f64) as usize, (y * ny as f64) as usize, (t * nt as f64) as usize);
                occupancy.fill_row(j, k, i, (i + (length * nx as f64) as usize).min(nx - 1));
            }
            let moves = MoveSet::new(steps.into_iter().collect()).unwrap();
            let start_moves = start_moves.map(|flags| flags[..moves.steps().len()].to_vec());
            let params = SearchParams { goal_weight: weight, start_layer: start_layer.min(nt - 1), start_moves, ..SearchParams::default() };
            let (start, goal) = ((start.0 * (nx - 1) as f64, start.1 * (ny - 1) as f64), (goal.0 * nx as f64, goal.1 * ny as f64));
            let Ok(swept) = search(&occupancy, &moves, start, goal, &params) else { return Ok(()) };
            let reference = free_space_search(&occupancy, &moves, start, goal, &params);
            proptest::prop_assert_eq!(swept.status, reference.status);
            if swept.status == Status::Found {
                proptest::prop_assert!((swept.cost - reference.cost).abs() <= 1e-9 * reference.cost.max(1.0), "{} vs {}", swept.cost, reference.cost);
                proptest::prop_assert!(swept.expanded <= reference.expanded);
            } else {
                proptest::prop_assert_eq!(swept.deepest_layer, reference.deepest_layer);
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(300))]

        #[test]
        fn a_cone_occupancy_is_the_full_one_inside_blocked_outside_and_searched_alike(
            (nx, ny, nt) in (2usize..90, 2usize..14, 2usize..16),
            obstacles in proptest::collection::vec((0.0..1.0f64, 0.0..1.0f64, -1.5..1.5f64, -1.5..1.5f64, 0.0..2.0f64), 0..8),
            steps in proptest::collection::hash_set((-2..=2i32, -2..=2i32), 1..6),
            apex in (0.0..1.0f64, 0.0..1.0f64),
            goal in (0.0..1.0f64, 0.0..1.0f64),
            start_layer in 0usize..4,
            point_mode in proptest::prelude::any::<bool>(),
        ) {
            let grid = Grid::new(0.0, (nx - 1) as f64, 0.0, (ny - 1) as f64, (nt - 1) as f64, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
            let times = vec![0.0, grid.t.max()];
            let (x, y): (Vec<f64>, Vec<f64>) = obstacles
                .iter()
                .flat_map(|&(x, y, vx, vy, _)| {
                    let (x, y) = (x * grid.x.max(), y * grid.y.max());
                    [(x, y), (x + vx * grid.t.max(), y + vy * grid.t.max())]
                })
                .unzip();
            let obstacles = Obstacles::new(times, x, y, obstacles.iter().map(|o| o.4).collect()).unwrap();
            let moves = MoveSet::new(steps.into_iter().collect()).unwrap();
            let (ego, reach, mode) = (Ego::new(0.5, 0.2).unwrap(), moves.reach(&grid), if point_mode { Mode::Point } else { Mode::Swept });
            let full = rasterize(&grid, &obstacles, ego, reach, mode, None, None).unwrap();
            let start = (apex.0 * grid.x.max(), apex.1 * grid.y.max());
            let cone = Cone::new([grid.x.nearest(start.0).unwrap(), grid.y.nearest(start.1).unwrap()], moves.steps());
            let within = rasterize(&grid, &obstacles, ego, reach, mode, Some(cone), None).unwrap();
            for k in 0..nt {
                let ([i_lo, i_hi], [j_lo, j_hi]) = cone.bounds(&grid, k);
                for j in 0..ny {
                    for i in 0..nx {
                        let inside = (i_lo..=i_hi).contains(&i) && (j_lo..=j_hi).contains(&j);
                        proptest::prop_assert_eq!(within.is_occupied(i, j, k), !inside || full.is_occupied(i, j, k), "node {} {} {}", i, j, k);
                    }
                }
            }
            let goal = (goal.0 * grid.x.max(), goal.1 * grid.y.max());
            let params = SearchParams { start_layer: start_layer.min(nt - 1), ..SearchParams::default() };
            match (search(&full, &moves, start, goal, &params), search(&within, &moves, start, goal, &params)) {
                (Ok(a), Ok(b)) => proptest::prop_assert_eq!((a.status, a.path, a.cost, a.deepest_layer), (b.status, b.path, b.cost, b.deepest_layer)),
                (Err(a), Err(b)) => proptest::prop_assert_eq!(a.to_string(), b.to_string()),
                (a, b) => proptest::prop_assert!(false, "{:?} against {:?}", a.map(|o| o.status), b.map(|o| o.status)),
            }
        }
    }

    #[test]
    fn a_cone_occupancy_refuses_searches_that_may_leave_it() {
        let grid = paper_grid();
        let cone = Cone::new([0, 5], MoveSet::forward().steps());
        let obstacles = Obstacles::new(vec![0.0], vec![20.0], vec![5.0], vec![1.0]).unwrap();
        let occupancy = rasterize(&grid, &obstacles, Ego::new(1.0, 0.0).unwrap(), 2f64.sqrt(), Mode::Swept, Some(cone), None).unwrap();
        let params = SearchParams::default();
        assert!(search(&occupancy, &MoveSet::forward(), (0.0, 5.0), (40.0, 5.0), &params).is_ok());
        // At layer 3 the cone spans x in [0, 3] and y in [2, 8]: a start there stays inside.
        let later = SearchParams { start_layer: 3, ..SearchParams::default() };
        assert!(search(&occupancy, &MoveSet::forward(), (3.0, 2.0), (40.0, 5.0), &later).is_ok());
        for (moves, start, params) in
            [(MoveSet::forward(), (5.0, 5.0), &params), (MoveSet::omni(), (0.0, 5.0), &params), (MoveSet::forward(), (3.0, 1.0), &later)]
        {
            let err = search(&occupancy, &moves, start, (40.0, 5.0), params).unwrap_err().to_string();
            assert!(err.contains("the whole grid") && err.contains("(0, 5)"), "{err}");
        }
    }

    #[test]
    fn open_map_goes_straight_to_the_goal() {
        let grid = paper_grid();
        let occupancy = Occupancy::empty(grid, Some(2f64.sqrt()));
        let outcome = search(&occupancy, &MoveSet::forward(), (0.0, 5.0), (40.0, 5.0), &SearchParams::default()).unwrap();
        assert_eq!(outcome.status, Status::Found);
        assert_eq!(outcome.path.len(), 41);
        assert!(outcome.path.iter().enumerate().all(|(k, node)| *node == [k, 5, k]));
        assert!((outcome.cost - 40.0).abs() < 1e-9);
        assert_eq!(outcome.expanded, 41, "a perfect heuristic expands the path only");
    }

    /// The omni search over 60 one-second layers along y = 5 from x = 0 to `goal_x`, among one
    /// obstacle of radius 0.5 at the samples `(t, x, y)`, checked to be a path of the moves
    /// through free nodes, a layer a step, costing what the search found.
    fn along_the_line(t: Vec<f64>, x: Vec<f64>, y: Vec<f64>, goal_x: f64) -> (Occupancy, Outcome) {
        let grid = Grid::new(0.0, 40.0, 0.0, 10.0, 60.0, 1.0, 1.0, 1.0, DEFAULT_MAX_MEMORY_BYTES).unwrap();
        let obstacles = Obstacles::new(t, x, y, vec![0.5]).unwrap();
        let occupancy = rasterize(&grid, &obstacles, Ego::new(1.0, 0.0).unwrap(), 2f64.sqrt(), Mode::Swept, None, None).unwrap();
        let moves = MoveSet::omni();
        let outcome = search(&occupancy, &moves, (0.0, 5.0), (goal_x, 5.0), &SearchParams::default()).unwrap();
        assert_eq!(outcome.status, Status::Found);
        let path = &outcome.path;
        for (pair, k) in path.windows(2).zip(0..) {
            let step = (pair[1][0] as i32 - pair[0][0] as i32, pair[1][1] as i32 - pair[0][1] as i32);
            assert!(moves.steps().contains(&step) && pair[1][2] == k + 1, "{pair:?}");
            assert!(!occupancy.is_occupied(pair[1][0], pair[1][1], pair[1][2]));
        }
        let length: f64 = path.windows(2).map(|p| (p[1][0] as f64 - p[0][0] as f64).hypot(p[1][1] as f64 - p[0][1] as f64)).sum();
        assert!((length - outcome.cost).abs() < 1e-6, "the timed path costs what the search found");
        (occupancy, outcome)
    }

    #[test]
    fn a_path_with_time_to_spare_keeps_an_even_pace_and_waits_out_a_blocked_move() {
        // 60 layers for 12 m along a line an obstacle blocks until t = 30 s, which the optimal
        // path waits for rather than going round.
        let (_, outcome) = along_the_line(vec![0.0, 30.0, 30.5], vec![6.0, 6.0, 60.0], vec![5.0, 5.0, 5.0], 12.0);
        let path = &outcome.path;
        assert_eq!(*path.last().unwrap(), [12, 5, 60]);
        // 12 moves over 60 layers: move m is due at layer 5 m, until the obstacle holds the vehicle
        // at x = 3; once it has left, a move a layer until the moves are due again, and the last
        // at layer 55.
        let at = |x: usize| path.iter().position(|node| node[..2] == [x, 5]).unwrap();
        assert_eq!((at(1), at(2), at(3), at(4)), (1, 6, 11, 31), "{path:?}");
        assert_eq!((at(7), at(8), at(12)), (34, 36, 56), "{path:?}");
    }

    #[test]
    fn a_path_that_cannot_keep_pace_moves_as_early_as_it_can() {
        // 20 m in 60 layers; from t = 15 s an obstacle stands on the line at x = 10 for good. An
        // even pace would reach it there at t = 30 s: the moves come first instead, passing it
        // before it arrives.
        let (occupancy, outcome) = along_the_line(vec![0.0, 14.0, 15.0], vec![10.0, 10.0, 10.0], vec![40.0, 40.0, 5.0], 20.0);
        let (path, moves, params) = (&outcome.path, MoveSet::omni(), SearchParams::default());
        assert!(retime(&occupancy, &moves, &params, path, Timing::Paced).is_none());
        assert_eq!(retime(&occupancy, &moves, &params, path, Timing::Early).as_ref(), Some(path));
        assert_eq!(path.iter().position(|node| node[..2] == [20, 5]), Some(20), "{path:?}");
    }

    #[test]
    fn wall_reports_the_layer_where_the_search_got_stuck() {
        // A static disc of radius 50 centred at (60, 5) walls off x >= 10 at y = 5.
        let grid = paper_grid();
        let obstacles = Obstacles::new(vec![0.0], vec![60.0], vec![5.0], vec![50.0]).unwrap();
        let occupancy = rasterize(&grid, &obstacles, Ego::new(0.0, 0.0).unwrap(), 0.0, Mode::Point, None, None).unwrap();
        let outcome = search(&occupancy, &MoveSet::forward(), (0.0, 5.0), (40.0, 5.0), &SearchParams::default()).unwrap();
        assert_eq!(outcome.status, Status::Found, "waiting before the wall reaches the last layer");
        // Best end: (10, 4) or (10, 6), one diagonal and nine straight moves, 30.02 m short.
        let end = outcome.path.last().unwrap();
        assert!(end[0] == 10 && (end[1] == 4 || end[1] == 6), "end {end:?}");
        let expected = 2f64.sqrt() + 9.0 + 10.0 * 30f64.hypot(1.0);
        assert!((outcome.cost - expected).abs() < 1e-9, "cost {}", outcome.cost);
        let no_waiting = MoveSet::new(vec![(1, 0)]).unwrap();
        let outcome = search(&occupancy, &no_waiting, (0.0, 5.0), (40.0, 5.0), &SearchParams::default()).unwrap();
        assert_eq!(outcome.status, Status::NoPath);
        assert!(outcome.path.is_empty());
        assert!(outcome.cost.is_infinite());
        assert_eq!(outcome.deepest_layer, 9, "x = 9 is the last free node at y = 5");
    }

    #[test]
    fn detour_around_a_static_obstacle() {
        let grid = paper_grid();
        let obstacles = Obstacles::new(vec![0.0], vec![20.0], vec![5.0], vec![1.0]).unwrap();
        let moves = MoveSet::omni();
        let occupancy = rasterize(&grid, &obstacles, Ego::new(1.0, 0.0).unwrap(), moves.reach(&grid), Mode::Swept, None, None).unwrap();
        let outcome = search(&occupancy, &moves, (0.0, 5.0), (40.0, 5.0), &SearchParams::default()).unwrap();
        assert_eq!(outcome.status, Status::Found);
        for node in &outcome.path {
            assert!(!occupancy.is_occupied(node[0], node[1], node[2]));
        }
        assert!(outcome.path.iter().any(|node| node[1] != 5), "the path leaves y = 5");
        assert_eq!(outcome.path.last().unwrap()[0], 40);
    }

    #[test]
    fn expansion_limit_stops_the_search() {
        let occupancy = Occupancy::empty(paper_grid(), None);
        let params = SearchParams { max_expansions: Some(5), ..SearchParams::default() };
        let outcome = search(&occupancy, &MoveSet::forward(), (0.0, 5.0), (40.0, 5.0), &params).unwrap();
        assert_eq!(outcome.status, Status::ExpansionLimit);
        assert_eq!(outcome.expanded, 5);
        let no_time = SearchParams { time_limit: Some(Duration::ZERO), ..SearchParams::default() };
        let outcome = search(&occupancy, &MoveSet::forward(), (0.0, 5.0), (40.0, 5.0), &no_time).unwrap();
        assert_eq!((outcome.status, outcome.expanded), (Status::TimeLimit, 0));
    }

    #[test]
    fn bad_input_is_rejected() {
        let grid = paper_grid();
        let occupancy = Occupancy::empty(grid, Some(1.0));
        let params = SearchParams::default();
        let forward = MoveSet::forward();
        assert!(matches!(search(&occupancy, &forward, (0.0, 5.0), (40.0, 5.0), &params), Err(Error::InvalidInput { field: "moves", .. })));
        let straight = MoveSet::new(vec![(1, 0), (0, 0)]).unwrap();
        assert!(matches!(
            search(&occupancy, &straight, (-1.0, 5.0), (40.0, 5.0), &params),
            Err(Error::InvalidInput { field: "start", .. })
        ));
        assert!(matches!(
            search(&occupancy, &straight, (0.0, f64::NAN), (40.0, 5.0), &params),
            Err(Error::InvalidInput { field: "start", .. })
        ));
        assert!(matches!(
            search(&occupancy, &straight, (0.0, 5.0), (f64::INFINITY, 5.0), &params),
            Err(Error::InvalidInput { field: "goal", .. })
        ));
        let bad_weight = SearchParams { goal_weight: -1.0, ..params.clone() };
        assert!(search(&occupancy, &straight, (0.0, 5.0), (40.0, 5.0), &bad_weight).is_err());
        assert!(MoveSet::new(vec![]).is_err());
        assert!(MoveSet::new(vec![(1, 0), (1, 0)]).is_err());
        let obstacles = Obstacles::new(vec![0.0], vec![0.0], vec![5.0], vec![1.0]).unwrap();
        let blocked = rasterize(&grid, &obstacles, Ego::new(1.0, 0.0).unwrap(), 1.0, Mode::Swept, None, None).unwrap();
        assert!(matches!(search(&blocked, &straight, (0.0, 5.0), (40.0, 5.0), &params), Err(Error::StartBlocked { .. })));
        let too_late = SearchParams { start_layer: 41, ..params.clone() };
        let wrong_flags = SearchParams { start_moves: Some(vec![true]), ..params.clone() };
        assert!(matches!(
            search(&occupancy, &straight, (0.0, 5.0), (40.0, 5.0), &wrong_flags),
            Err(Error::InvalidInput { field: "start_moves", .. })
        ));
        assert!(matches!(
            search(&occupancy, &straight, (0.0, 5.0), (40.0, 5.0), &too_late),
            Err(Error::InvalidInput { field: "start_layer", .. })
        ));
    }

    #[test]
    fn start_layer_waits_at_the_start_and_skips_the_earlier_layers() {
        // An obstacle parked on the start until t = 2 s, then gone: blocked from layer 0, free from
        // layer 3 (the swept window of layer 2 still reaches back to t = 1.5 s).
        let grid = paper_grid();
        let obstacles = Obstacles::new(vec![0.0, 2.0, 2.0 + 1e-9], vec![0.0, 0.0, 100.0], vec![5.0, 5.0, 5.0], vec![1.0]).unwrap();
        let straight = MoveSet::new(vec![(1, 0), (0, 0)]).unwrap();
        let occupancy = rasterize(&grid, &obstacles, Ego::new(1.0, 0.0).unwrap(), 1.0, Mode::Swept, None, None).unwrap();
        let from =
            |layer| search(&occupancy, &straight, (0.0, 5.0), (40.0, 5.0), &SearchParams { start_layer: layer, ..SearchParams::default() });
        assert!(matches!(from(2), Err(Error::StartBlocked { t, .. }) if t == 2.0));
        let outcome = from(3).unwrap();
        assert_eq!(outcome.status, Status::Found);
        assert_eq!(outcome.path.len(), 41);
        assert_eq!(&outcome.path[..4], &[[0, 5, 0], [0, 5, 1], [0, 5, 2], [0, 5, 3]]);
        assert_eq!(outcome.path[40], [37, 5, 40]);
        assert!(outcome.deepest_layer == 40 && outcome.path.windows(2).all(|w| w[1][2] == w[0][2] + 1));
        // With the start vouched for by the caller, a blocked start node no longer stops the
        // search, and only the allowed first moves leave it.
        let vouched = |allowed: Vec<bool>| SearchParams { start_layer: 2, start_moves: Some(allowed), ..SearchParams::default() };
        let waiting = search(&occupancy, &straight, (0.0, 5.0), (40.0, 5.0), &vouched(vec![false, true])).unwrap();
        assert_eq!(waiting.status, Status::Found);
        assert_eq!(waiting.path[3], [0, 5, 3]);
        let moving = search(&occupancy, &straight, (0.0, 5.0), (40.0, 5.0), &vouched(vec![true, false])).unwrap();
        assert_eq!(moving.path[3], [1, 5, 3]);
    }
}
