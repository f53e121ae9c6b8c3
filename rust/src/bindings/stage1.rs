//! Stage 1's bindings: the grid, the move sets, the occupancy, rasterization and the search.

use numpy::ndarray::{Array2, Array3};
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArray3, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;

use super::{convex_polygons, core_error, detached, owned, time_limit};
use crate::error::Error;
use crate::stage1::grid::{Axis, Cone, Grid, Occupancy, DEFAULT_MAX_MEMORY_BYTES};
use crate::stage1::raster::{self, Ego, Mode, Obstacles};
use crate::stage1::search::{MoveSet, SearchParams, Status};
use crate::stage1::static_layer::StaticLayer;

fn coords(py: Python<'_>, axis: Axis) -> Bound<'_, PyArray1<f64>> {
    PyArray1::from_iter(py, (0..axis.count).map(|i| axis.coord(i)))
}

/// The x-y-t grid: nodes at both ends of every range, steps no coarser than the resolution given.
#[pyclass(name = "Grid", module = "fsto._core", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyGrid {
    inner: Grid,
}

#[pymethods]
impl PyGrid {
    #[new]
    #[pyo3(signature = (x_min, x_max, y_min, y_max, horizon, dx, dy, dt, *, max_memory_bytes = DEFAULT_MAX_MEMORY_BYTES))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>,
        x_min: f64,
        x_max: f64,
        y_min: f64,
        y_max: f64,
        horizon: f64,
        dx: f64,
        dy: f64,
        dt: f64,
        max_memory_bytes: u64,
    ) -> PyResult<Self> {
        Grid::new(x_min, x_max, y_min, y_max, horizon, dx, dy, dt, max_memory_bytes)
            .map(|inner| PyGrid { inner })
            .map_err(|err| core_error(py, err))
    }

    #[getter]
    fn nx(&self) -> usize {
        self.inner.x.count
    }
    #[getter]
    fn ny(&self) -> usize {
        self.inner.y.count
    }
    #[getter]
    fn nt(&self) -> usize {
        self.inner.t.count
    }
    #[getter]
    fn dx(&self) -> f64 {
        self.inner.x.step
    }
    #[getter]
    fn dy(&self) -> f64 {
        self.inner.y.step
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.inner.t.step
    }
    #[getter]
    fn x_min(&self) -> f64 {
        self.inner.x.min
    }
    #[getter]
    fn x_max(&self) -> f64 {
        self.inner.x.max()
    }
    #[getter]
    fn y_min(&self) -> f64 {
        self.inner.y.min
    }
    #[getter]
    fn y_max(&self) -> f64 {
        self.inner.y.max()
    }
    #[getter]
    fn horizon(&self) -> f64 {
        self.inner.t.max()
    }
    #[getter]
    fn nodes(&self) -> usize {
        self.inner.nodes()
    }
    /// Bytes that rasterization and search allocate for this grid.
    #[getter]
    fn memory_bytes(&self) -> u64 {
        self.inner.memory_bytes()
    }
    fn xs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        coords(py, self.inner.x)
    }
    fn ys<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        coords(py, self.inner.y)
    }
    fn ts<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        coords(py, self.inner.t)
    }
    fn __repr__(&self) -> String {
        let g = &self.inner;
        format!(
            "Grid(x=[{}, {}] step {} ({} nodes), y=[{}, {}] step {} ({} nodes), t=[0, {}] step {} ({} nodes))",
            g.x.min,
            g.x.max(),
            g.x.step,
            g.x.count,
            g.y.min,
            g.y.max(),
            g.y.step,
            g.y.count,
            g.t.max(),
            g.t.step,
            g.t.count
        )
    }
}

/// Moves as node steps (di, dj); every move also advances one time layer.
#[pyclass(name = "MoveSet", module = "fsto._core", frozen, eq)]
#[derive(Clone, PartialEq)]
pub struct PyMoveSet {
    inner: MoveSet,
}

#[pymethods]
impl PyMoveSet {
    #[new]
    fn new(py: Python<'_>, steps: Vec<(i32, i32)>) -> PyResult<Self> {
        MoveSet::new(steps).map(|inner| PyMoveSet { inner }).map_err(|err| core_error(py, err))
    }
    /// The paper's forward moves (1,-1), (1,1), (1,0) and waiting (0,0).
    #[staticmethod]
    fn forward() -> Self {
        PyMoveSet { inner: MoveSet::forward() }
    }
    /// The eight neighbours and waiting.
    #[staticmethod]
    fn omni() -> Self {
        PyMoveSet { inner: MoveSet::omni() }
    }
    #[getter]
    fn steps(&self) -> Vec<(i32, i32)> {
        self.inner.steps().to_vec()
    }
    /// The longest move on `grid`, in metres.
    fn reach(&self, grid: &PyGrid) -> f64 {
        self.inner.reach(&grid.inner)
    }
    fn __repr__(&self) -> String {
        format!("MoveSet({:?})", self.inner.steps())
    }
}

/// One bit per node of a grid: set where the ego would touch an obstacle.
#[pyclass(name = "Occupancy", module = "fsto._core", frozen)]
pub struct PyOccupancy {
    inner: Occupancy,
}

#[pymethods]
impl PyOccupancy {
    #[getter]
    fn grid(&self) -> PyGrid {
        PyGrid { inner: *self.inner.grid() }
    }
    /// The longest move (m per step) for which free paths are safe between layers; None in point mode.
    #[getter]
    fn swept_reach(&self) -> Option<f64> {
        self.inner.swept_reach()
    }
    /// The start node (x, y) the occupancy was rasterized for, or None: with it, only nodes that
    /// paths from there can reach were rasterized, and all others read as occupied.
    #[getter]
    fn reachable_from(&self) -> Option<(f64, f64)> {
        let grid = self.inner.grid();
        self.inner.cone().map(|cone| (grid.x.coord(cone.apex[0]), grid.y.coord(cone.apex[1])))
    }
    fn is_occupied(&self, py: Python<'_>, i: usize, j: usize, k: usize) -> PyResult<bool> {
        let grid = self.inner.grid();
        if i >= grid.x.count || j >= grid.y.count || k >= grid.t.count {
            return Err(core_error(
                py,
                Error::invalid(
                    "node",
                    format!("({i}, {j}, {k}) is outside the grid of {} x {} x {} nodes", grid.x.count, grid.y.count, grid.t.count),
                ),
            ));
        }
        Ok(self.inner.is_occupied(i, j, k))
    }
    fn count_occupied(&self) -> u64 {
        self.inner.count_occupied()
    }
    /// The occupancy as a boolean array indexed [k, j, i] (time, y, x).
    fn to_numpy<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray3<bool>> {
        let grid = self.inner.grid();
        let (nx, ny, nt) = (grid.x.count, grid.y.count, grid.t.count);
        Array3::from_shape_fn((nt, ny, nx), |(k, j, i)| self.inner.is_occupied(i, j, k)).into_pyarray(py)
    }
    fn __repr__(&self) -> String {
        let grid = self.inner.grid();
        let reach = self.inner.swept_reach().map_or("None".to_string(), |r| r.to_string());
        let from = self.reachable_from().map_or("None".to_string(), |(x, y)| format!("({x}, {y})"));
        format!("Occupancy({} of {} nodes occupied, swept_reach={reach}, reachable_from={from})", self.inner.count_occupied(), grid.nodes())
    }
}

fn parse_mode(py: Python<'_>, mode: &str) -> PyResult<Mode> {
    match mode {
        "swept" => Ok(Mode::Swept),
        "point" => Ok(Mode::Point),
        other => Err(core_error(py, Error::invalid("mode", format!("must be 'swept' or 'point', got {other:?}")))),
    }
}

/// Static geometry rasterized for the x-y nodes of a grid (one bit per node), which
/// `rasterize(..., static_layer=)` takes into every time layer.
#[pyclass(name = "StaticLayer", module = "fsto._core", frozen)]
pub struct PyStaticLayer {
    inner: StaticLayer,
}

#[pymethods]
impl PyStaticLayer {
    /// How far from a polygon nodes are occupied (m): the ego radius and offset, and in swept mode
    /// half the longest move.
    #[getter]
    fn growth(&self) -> f64 {
        self.inner.growth()
    }
    fn count_occupied(&self) -> u64 {
        self.inner.count_occupied()
    }
    fn __repr__(&self) -> String {
        format!("StaticLayer({} nodes occupied, growth={})", self.inner.count_occupied(), self.inner.growth())
    }
}

/// Rasterizes convex polygons, given as their `vertices` (n, 2) one polygon after another with
/// `counts` vertices each, for the x-y nodes of `grid`: a node is occupied within the ego's radius
/// and offset of a polygon, and in swept mode half the longest of `moves` more.
#[pyfunction]
#[pyo3(signature = (grid, vertices, counts, *, ego_radius, ego_offset = 0.0, moves, mode = "swept"))]
#[allow(clippy::too_many_arguments)]
fn rasterize_static(
    py: Python<'_>,
    grid: &PyGrid,
    vertices: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    counts: Vec<usize>,
    ego_radius: f64,
    ego_offset: f64,
    moves: &PyMoveSet,
    mode: &str,
) -> PyResult<PyStaticLayer> {
    let mode = parse_mode(py, mode)?;
    let polygons = convex_polygons(py, "vertices", Some(&vertices), &counts)?;
    let grid = grid.inner;
    let reach = moves.inner.reach(&grid);
    detached(py, move || StaticLayer::new(&grid, &polygons, Ego::new(ego_radius, ego_offset)?, reach, mode))
        .map(|inner| PyStaticLayer { inner })
}

/// Rasterizes obstacle circles, sampled at shared times and linear between samples, into a grid,
/// with the `static_layer` of the walls and maps, if any, in every time layer; with
/// `reachable_from`, only the nodes that paths from that start can reach with `moves`.
#[pyfunction]
#[pyo3(signature = (grid, times, obstacle_x, obstacle_y, radii, *, ego_radius, ego_offset = 0.0, moves, mode = "swept", reachable_from = None, static_layer = None))]
#[allow(clippy::too_many_arguments)]
fn rasterize(
    py: Python<'_>,
    grid: &PyGrid,
    times: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    obstacle_x: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    obstacle_y: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    radii: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ego_radius: f64,
    ego_offset: f64,
    moves: &PyMoveSet,
    mode: &str,
    reachable_from: Option<(f64, f64)>,
    static_layer: Option<&Bound<'_, PyStaticLayer>>,
) -> PyResult<PyOccupancy> {
    let mode = parse_mode(py, mode)?;
    let fixed = static_layer.map(|layer| &layer.get().inner);
    let (times, _) = owned(py, "times", &times, 1)?;
    let (x, x_shape) = owned(py, "obstacle_x", &obstacle_x, 2)?;
    let (y, y_shape) = owned(py, "obstacle_y", &obstacle_y, 2)?;
    let (radii, _) = owned(py, "radii", &radii, 1)?;
    if x_shape != y_shape || x_shape.first() != Some(&radii.len()) {
        return Err(core_error(
            py,
            Error::invalid(
                "obstacle_x",
                format!(
                    "obstacle_x {x_shape:?} and obstacle_y {y_shape:?} must both have shape (len(radii), len(times)) = ({}, {})",
                    radii.len(),
                    times.len()
                ),
            ),
        ));
    }
    let grid = grid.inner;
    let reach = moves.inner.reach(&grid);
    let cone = match reachable_from {
        None => None,
        Some((x, y)) => match (grid.x.nearest(x), grid.y.nearest(y)) {
            (Some(i), Some(j)) => Some(Cone::new([i, j], moves.inner.steps())),
            _ => {
                let bounds = format!("x in [{}, {}], y in [{}, {}]", grid.x.min, grid.x.max(), grid.y.min, grid.y.max());
                return Err(core_error(py, Error::invalid("reachable_from", format!("({x}, {y}) lies outside the grid {bounds}"))));
            }
        },
    };
    detached(py, move || {
        let obstacles = Obstacles::new(times, x, y, radii)?;
        let ego = Ego::new(ego_radius, ego_offset)?;
        raster::rasterize(&grid, &obstacles, ego, reach, mode, cone, fixed)
    })
    .map(|inner| PyOccupancy { inner })
}

#[pyclass(name = "SearchStatus", module = "fsto._core", frozen, eq, eq_int)]
#[derive(Clone, Copy, PartialEq)]
pub enum PySearchStatus {
    #[pyo3(name = "FOUND")]
    Found,
    #[pyo3(name = "NO_PATH")]
    NoPath,
    #[pyo3(name = "EXPANSION_LIMIT")]
    ExpansionLimit,
    #[pyo3(name = "TIME_LIMIT")]
    TimeLimit,
}

/// The outcome of one 3D A* search.
#[pyclass(name = "SearchResult", module = "fsto._core", frozen, get_all)]
pub struct PySearchResult {
    status: PySearchStatus,
    /// Node times, x and y of the path (empty unless found).
    t: Py<PyArray1<f64>>,
    x: Py<PyArray1<f64>>,
    y: Py<PyArray1<f64>>,
    /// Node indices (i, j, k) of the path, shape (n, 3).
    nodes: Py<PyArray2<i64>>,
    cost: f64,
    expanded: u64,
    deepest_layer: usize,
    time_s: f64,
}

#[pymethods]
impl PySearchResult {
    #[getter]
    fn found(&self) -> bool {
        self.status == PySearchStatus::Found
    }
    fn __repr__(&self, py: Python<'_>) -> String {
        let status = match self.status {
            PySearchStatus::Found => "FOUND",
            PySearchStatus::NoPath => "NO_PATH",
            PySearchStatus::ExpansionLimit => "EXPANSION_LIMIT",
            PySearchStatus::TimeLimit => "TIME_LIMIT",
        };
        format!(
            "SearchResult(status={status}, nodes={}, cost={}, expanded={}, deepest_layer={}, time_s={:.6})",
            self.t.bind(py).len(),
            self.cost,
            self.expanded,
            self.deepest_layer,
            self.time_s
        )
    }
}

/// Runs the 3D A* from the node nearest to `start`, waiting there until layer `start_layer`, to any
/// node of the last layer. `start_moves` (one flag per move) lets the caller vouch for the start
/// node and restrict the moves out of it.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (occupancy, moves, start, goal, *, goal_weight = SearchParams::default().goal_weight, max_expansions = None, start_layer = 0, start_moves = None, time_limit_s = None))]
fn search(
    py: Python<'_>,
    occupancy: &Bound<'_, PyOccupancy>,
    moves: &PyMoveSet,
    start: (f64, f64),
    goal: (f64, f64),
    goal_weight: f64,
    max_expansions: Option<u64>,
    start_layer: usize,
    start_moves: Option<Vec<bool>>,
    time_limit_s: Option<f64>,
) -> PyResult<PySearchResult> {
    let occupancy = &occupancy.get().inner;
    let moves = moves.inner.clone();
    let time_limit = time_limit(py, "time_limit_s", time_limit_s)?;
    let params = SearchParams { goal_weight, max_expansions, start_layer, start_moves, time_limit };
    let outcome = detached(py, || crate::stage1::search::search(occupancy, &moves, start, goal, &params))?;
    let grid = occupancy.grid();
    let path = &outcome.path;
    let coords = |f: &dyn Fn(&[usize; 3]) -> f64| PyArray1::from_iter(py, path.iter().map(f)).unbind();
    let nodes = Array2::from_shape_fn((path.len(), 3), |(n, axis)| path[n][axis] as i64).into_pyarray(py).unbind();
    Ok(PySearchResult {
        status: match outcome.status {
            Status::Found => PySearchStatus::Found,
            Status::NoPath => PySearchStatus::NoPath,
            Status::ExpansionLimit => PySearchStatus::ExpansionLimit,
            Status::TimeLimit => PySearchStatus::TimeLimit,
        },
        t: coords(&|n| grid.t.coord(n[2])),
        x: coords(&|n| grid.x.coord(n[0])),
        y: coords(&|n| grid.y.coord(n[1])),
        nodes,
        cost: outcome.cost,
        expanded: outcome.expanded,
        deepest_layer: outcome.deepest_layer,
        time_s: outcome.elapsed.as_secs_f64(),
    })
}

pub(super) fn register(module: &Bound<'_, PyModule>) -> PyResult<()> {
    module.add("DEFAULT_MAX_MEMORY_BYTES", DEFAULT_MAX_MEMORY_BYTES)?;
    module.add("DEFAULT_GOAL_WEIGHT", SearchParams::default().goal_weight)?;
    module.add_class::<PyGrid>()?;
    module.add_class::<PyMoveSet>()?;
    module.add_class::<PyOccupancy>()?;
    module.add_class::<PyStaticLayer>()?;
    module.add_class::<PySearchStatus>()?;
    module.add_class::<PySearchResult>()?;
    module.add_function(wrap_pyfunction!(rasterize, module)?)?;
    module.add_function(wrap_pyfunction!(rasterize_static, module)?)?;
    module.add_function(wrap_pyfunction!(search, module)?)?;
    Ok(())
}
