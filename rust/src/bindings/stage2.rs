//! Stage 2's bindings: the problem, built once from plain arrays and solved as often as asked;
//! the solver's options; a solution with its status and the duals a later solve starts from.

use std::time::Instant;

use numpy::ndarray::{Array2, Array3};
use numpy::{AllowTypeChange, IntoPyArray, PyArray2, PyArray3, PyArrayLikeDyn, PyReadonlyArrayDyn};
use pyo3::exceptions::PyTypeError;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use super::{convex_polygons, core_error, detached, owned, raise, time_limit};
use crate::error::Error;
use crate::geometry::Pieces;
use crate::stage2::{self, Duals, MapRows, Options, Problem, Scheme, Status, WarmStart, NX};

/// The Riccati solver's slacks and multipliers at a solution, for a later solve to start from.
#[pyclass(name = "SolverDuals", module = "fsto._core", frozen)]
pub struct PySolverDuals {
    inner: Duals,
}

/// How a Stage 2 solve ended.
#[pyclass(name = "SolverStatus", module = "fsto._core", frozen, eq, eq_int)]
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum PySolverStatus {
    /// The KKT error is below the tolerance.
    #[pyo3(name = "CONVERGED")]
    Converged,
    /// Feasible to the acceptable level and nearly optimal (IPOPT's acceptable level).
    #[pyo3(name = "ACCEPTABLE")]
    Acceptable,
    /// The iteration cap was reached.
    #[pyo3(name = "MAX_ITERATIONS")]
    MaxIterations,
    /// The time limit was reached.
    #[pyo3(name = "DEADLINE")]
    Deadline,
    /// The line search found no acceptable step, or the iterates stopped being finite.
    #[pyo3(name = "STALLED")]
    Stalled,
}

#[pymethods]
impl PySolverStatus {
    /// The status's name in lower case, as results and reports spell it.
    #[getter]
    fn value(&self) -> &'static str {
        match self {
            PySolverStatus::Converged => "converged",
            PySolverStatus::Acceptable => "acceptable",
            PySolverStatus::MaxIterations => "max_iterations",
            PySolverStatus::Deadline => "deadline",
            PySolverStatus::Stalled => "stalled",
        }
    }

    /// Whether the solve ended at a solution (converged or acceptable).
    #[getter]
    fn solved(&self) -> bool {
        matches!(self, PySolverStatus::Converged | PySolverStatus::Acceptable)
    }
}

impl From<Status> for PySolverStatus {
    fn from(status: Status) -> Self {
        match status {
            Status::Converged => PySolverStatus::Converged,
            Status::Acceptable => PySolverStatus::Acceptable,
            Status::MaxIterations => PySolverStatus::MaxIterations,
            Status::Deadline => PySolverStatus::Deadline,
            Status::Stalled => PySolverStatus::Stalled,
        }
    }
}

/// Applies `name = value` pairs to the fields of [`Options`] listed here, and reads them back.
macro_rules! options_fields {
    ($($field:ident: $kind:ty),* $(,)?) => {
        fn set_option(options: &mut Options, name: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
            match name {
                $(stringify!($field) => options.$field = value.extract::<$kind>().map_err(|_| {
                    PyTypeError::new_err(format!("Stage2Options.{}: must be a {}, got {value}", name, stringify!($kind)))
                })?,)*
                other => return Err(PyTypeError::new_err(format!("Stage2Options: no option {other:?}"))),
            }
            Ok(())
        }

        #[pymethods]
        impl PyStage2Options {
            #[new]
            #[pyo3(signature = (**fields))]
            fn new(py: Python<'_>, fields: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
                let mut inner = Options::default();
                for (name, value) in fields.into_iter().flat_map(|fields| fields.iter()) {
                    set_option(&mut inner, &name.extract::<String>()?, &value)?;
                }
                inner.validate().map_err(|err| core_error(py, err))?;
                Ok(PyStage2Options { inner })
            }
            $(
                #[getter]
                fn $field(&self) -> $kind {
                    self.inner.$field
                }
            )*
        }
    };
}

options_fields!(
    max_iterations: usize, tolerance: f64, mu_init: f64, dual_tolerance_factor: f64, acceptable_primal: f64,
    acceptable_complementarity: f64, acceptable_dual: f64, short_steps: usize, short_step: f64, barrier_error_factor: f64,
    barrier_linear: f64, barrier_superlinear: f64, fraction_to_boundary: f64, multiplier_spread: f64, damping_first: f64,
    damping_decrease: f64, damping_min: f64, damping_increase: f64, damping_max: f64, proximal: f64, terminal_curvature: f64,
    gamma_theta: f64, gamma_phi: f64, armijo: f64, switching_objective: f64, switching_infeasibility: f64, theta_max_factor: f64,
    theta_min_factor: f64, second_order_corrections: usize, correction_progress: f64, backtrack: f64, min_step: f64, bound_push: f64,
    slack_init: f64, slack_floor: f64, bound_multiplier_init: f64, warm_bound_push: f64, warm_floor: f64, warm_complementarity: f64,
    warm_active: f64, warm_active_floor: f64, warm_mu_infeasible: f64,
);

/// The interior-point solver's options, every field of the core's `Options` (its documentation
/// gives each meaning and default), set by keyword: ``Stage2Options(max_iterations=100)``.
#[pyclass(name = "Stage2Options", module = "fsto._core", frozen)]
#[derive(Clone)]
pub struct PyStage2Options {
    inner: Options,
}

/// Stage 2's problem as plain data, copied and checked once: the discretization (`step`, the
/// `scheme` "rk4" with `substeps` or "euler"), the vehicle, the start `x, y, theta, v, phi, a,
/// omega` and the target `x, y, theta, v, phi`, the footprint discs' offsets ahead of P, the box G
/// keeps to at the nodes (and whether the elastic slack relaxes it), the obstacles at the nodes
/// (nodes, obstacles, 2) with the distances each disc keeps (nodes, discs, obstacles), the same at
/// the terminal-safety samples, the regularization weight and the elastic slack's price (None:
/// hard rows), and the static convex polygons (their vertices one polygon after another with
/// `polygon_counts` each) with the distance each disc keeps from them (nodes, discs), and which
/// node clearances have rows (`node_rows`, bool like `distances`; None for all), and which of the
/// caller's obstacles and pieces these are (`obstacle_keys`, `polygon_keys`, increasing; None for
/// 0, 1, 2, ...), by which a warm start matches rows. Solve it with :meth:`solve`, as often as
/// needed.
#[pyclass(name = "Stage2Problem", module = "fsto._core", frozen)]
pub struct PyStage2Problem {
    inner: Problem,
}

#[pymethods]
impl PyStage2Problem {
    #[new]
    #[allow(clippy::too_many_arguments)]
    #[pyo3(signature = (*, step, wheelbase, scheme, substeps, start, target, v_max, phi_max, a_max, omega_max, disc_offsets, centre_offset, map, map_slacked, positions, distances, terminal_positions, terminal_distances, regularization, slack_penalty, polygon_vertices = None, polygon_counts = Vec::new(), polygon_distances = None, node_rows = None, obstacle_keys = None, polygon_keys = None))]
    fn new(
        py: Python<'_>,
        step: f64,
        wheelbase: f64,
        scheme: &str,
        substeps: usize,
        start: [f64; 7],
        target: [f64; 5],
        v_max: f64,
        phi_max: f64,
        a_max: f64,
        omega_max: f64,
        disc_offsets: Vec<f64>,
        centre_offset: f64,
        map: Option<[f64; 4]>,
        map_slacked: bool,
        positions: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        distances: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        terminal_positions: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        terminal_distances: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        regularization: f64,
        slack_penalty: Option<f64>,
        polygon_vertices: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
        polygon_counts: Vec<usize>,
        polygon_distances: Option<PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
        node_rows: Option<PyReadonlyArrayDyn<'_, bool>>,
        obstacle_keys: Option<Vec<usize>>,
        polygon_keys: Option<Vec<usize>>,
    ) -> PyResult<Self> {
        let polygons = convex_polygons(py, "polygon_vertices", polygon_vertices.as_ref(), &polygon_counts)?;
        let polygon_distances = match &polygon_distances {
            Some(array) => owned(py, "polygon_distances", array, 2)?.0,
            None => Vec::new(),
        };
        let (positions, position_shape) = owned(py, "positions", &positions, 3)?;
        let (distances, distance_shape) = owned(py, "distances", &distances, 3)?;
        let node_rows = match &node_rows {
            Some(array) if array.as_array().shape() != distance_shape.as_slice() => {
                return Err(core_error(py, Error::invalid("node_rows", format!("must have the shape of distances, {distance_shape:?}"))));
            }
            Some(array) => Some(array.as_array().iter().copied().collect()),
            None => None,
        };
        let (terminal_positions, _) = owned(py, "terminal_positions", &terminal_positions, 3)?;
        let (terminal_distances, _) = owned(py, "terminal_distances", &terminal_distances, 3)?;
        let scheme = match scheme {
            "euler" => Scheme::Euler,
            "rk4" => Scheme::Rk4 { substeps },
            other => return Err(core_error(py, Error::invalid("scheme", format!("must be 'rk4' or 'euler', got {other:?}")))),
        };
        let inner = Problem {
            elements: position_shape[0].saturating_sub(1),
            step,
            wheelbase,
            scheme,
            start,
            target,
            v_max,
            phi_max,
            a_max,
            omega_max,
            disc_offsets,
            centre_offset,
            map: map.map(|area| MapRows { area, slacked: map_slacked }),
            obstacles: position_shape[1],
            positions,
            distances,
            node_rows,
            obstacle_keys,
            polygon_keys,
            terminal_positions,
            terminal_distances,
            polygons,
            polygon_distances,
            regularization,
            slack_penalty,
        };
        inner.validate().map_err(|err| core_error(py, err))?;
        Ok(PyStage2Problem { inner })
    }

    /// How many elements the problem has.
    #[getter]
    fn elements(&self) -> usize {
        self.inner.elements
    }

    /// Solves from the guess `states` ((elements + 1) x 5) and `controls` (elements x 2), within
    /// `time_limit_s` if given, from a previous solution's `warm` duals shifted by some elements.
    #[pyo3(signature = (states, controls, options, *, time_limit_s = None, warm = None))]
    fn solve(
        &self,
        py: Python<'_>,
        states: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        controls: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
        options: &PyStage2Options,
        time_limit_s: Option<f64>,
        warm: Option<(PyRef<'_, PySolverDuals>, usize)>,
    ) -> PyResult<PyStage2Solution> {
        let (states, _) = owned(py, "states", &states, 2)?;
        let (controls, _) = owned(py, "controls", &controls, 2)?;
        let started = Instant::now();
        let options = Options {
            deadline: time_limit(py, "time_limit_s", time_limit_s)?.and_then(|limit| started.checked_add(limit)),
            ..options.inner
        };
        // The duals are copied too: the solve runs without the GIL.
        let warm = warm.map(|(duals, shift)| (duals.inner.clone(), shift));
        let problem = &self.inner;
        let solution = detached(py, move || {
            let warm = warm.as_ref().map(|(duals, shift)| WarmStart { duals, shift: *shift });
            stage2::solve(problem, &states, &controls, &options, warm)
        })?;
        let n = problem.elements;
        let array = |values: Vec<f64>, columns: usize| {
            Array2::from_shape_vec((values.len() / columns, columns), values)
                .map(|array| array.into_pyarray(py).unbind())
                .map_err(|err| raise(py, "FstoError", err.to_string()))
        };
        debug_assert_eq!((solution.states.len(), solution.controls.len()), ((n + 1) * NX, 2 * n));
        Ok(PyStage2Solution {
            status: solution.status.into(),
            iterations: solution.iterations,
            cost: solution.cost,
            states: array(solution.states, NX)?,
            controls: array(solution.controls, 2)?,
            duals: Py::new(py, PySolverDuals { inner: solution.duals })?,
        })
    }
}

/// A Stage 2 solve's outcome: how it ended, after how many iterations, the cost without the
/// elastic penalty, the last iterate's states ((elements + 1) x 5) and controls (elements x 2),
/// and the duals a later solve may start from.
#[pyclass(name = "Stage2Solution", module = "fsto._core", frozen, get_all)]
pub struct PyStage2Solution {
    status: PySolverStatus,
    iterations: usize,
    cost: f64,
    states: Py<PyArray2<f64>>,
    controls: Py<PyArray2<f64>>,
    duals: Py<PySolverDuals>,
}

/// A scene's static pieces, convex polygons given by their vertices one piece after another
/// ((sum(counts), 2)) and each one's count: what Stage 2's choice of piece rows measures.
#[pyclass(name = "StaticPieces", module = "fsto._core", frozen)]
pub struct PyStaticPieces {
    inner: Pieces,
}

#[pymethods]
impl PyStaticPieces {
    #[new]
    fn new(py: Python<'_>, vertices: PyArrayLikeDyn<'_, f64, AllowTypeChange>, counts: Vec<usize>) -> PyResult<Self> {
        Ok(PyStaticPieces { inner: Pieces::new(convex_polygons(py, "vertices", Some(&vertices), &counts)?) })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Per piece, the least over the discs and nodes of its signed distance from the disc centres
    /// `x`, `y` (discs, nodes) less the distance `required` there (discs, nodes); infinite for the
    /// pieces that no disc's centre comes within `limit` of that by the piece's bounding circle.
    fn least_gaps<'py>(
        &self,
        py: Python<'py>,
        x: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        y: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        required: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
        limit: f64,
    ) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
        let (x, shape) = owned(py, "x", &x, 2)?;
        let (y, y_shape) = owned(py, "y", &y, 2)?;
        let (required, required_shape) = owned(py, "required", &required, 2)?;
        if y_shape != shape || required_shape != shape {
            return Err(core_error(
                py,
                Error::invalid("x", format!("x, y and required must share one shape, got {shape:?}, {y_shape:?} and {required_shape:?}")),
            ));
        }
        if limit.is_nan() {
            return Err(core_error(py, Error::invalid("limit", "must not be NaN")));
        }
        let pieces = &self.inner;
        // Every disc's centres at once: a piece is measured at all of them or at none, so that a
        // finite gap is always the least over every disc.
        let gaps = detached(py, move || {
            let centres: Vec<[f64; 2]> = x.iter().zip(&y).map(|(&x, &y)| [x, y]).collect();
            Ok(pieces.least_gaps(&centres, &required, limit))
        })?;
        Ok(numpy::PyArray1::from_vec(py, gaps))
    }
}

/// Per node, disc and obstacle (nodes, discs, obstacles): the distance of the disc centres `x`,
/// `y` (discs, nodes) from the obstacles at `positions` (obstacles, nodes, 2) less what the rows
/// require (`required`, discs x obstacles x nodes), the least over the disc's centres at the
/// nodes up to `window` before and after.
#[pyfunction]
#[pyo3(signature = (x, y, positions, required, window = 0))]
fn node_gaps<'py>(
    py: Python<'py>,
    x: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    y: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    positions: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    required: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    window: usize,
) -> PyResult<Bound<'py, PyArray3<f64>>> {
    let (x, shape) = owned(py, "x", &x, 2)?;
    let (y, y_shape) = owned(py, "y", &y, 2)?;
    let (positions, position_shape) = owned(py, "positions", &positions, 3)?;
    let (required, required_shape) = owned(py, "required", &required, 3)?;
    let (discs, nodes) = (shape[0], shape[1]);
    let obstacles = position_shape[0];
    if y_shape != shape || position_shape[1..] != [nodes, 2] || required_shape != [discs, obstacles, nodes] {
        return Err(core_error(
            py,
            Error::invalid(
                "positions",
                format!("x and y (discs, nodes), positions (obstacles, nodes, 2) and required (discs, obstacles, nodes) do not fit: {shape:?}, {y_shape:?}, {position_shape:?}, {required_shape:?}"),
            ),
        ));
    }
    let centres: Vec<[f64; 2]> = x.iter().zip(&y).map(|(&x, &y)| [x, y]).collect();
    let positions: Vec<[f64; 2]> = positions.chunks_exact(2).map(|p| [p[0], p[1]]).collect();
    let gaps = detached(py, move || stage2::screening::node_gaps([discs, obstacles, nodes], &centres, &positions, &required, window))?;
    Array3::from_shape_vec((nodes, discs, obstacles), gaps)
        .map(|array| array.into_pyarray(py))
        .map_err(|err| raise(py, "FstoError", err.to_string()))
}

pub(super) fn register(module: &Bound<'_, PyModule>) -> PyResult<()> {
    module.add_class::<PySolverDuals>()?;
    module.add_class::<PySolverStatus>()?;
    module.add_class::<PyStage2Options>()?;
    module.add_class::<PyStage2Problem>()?;
    module.add_class::<PyStage2Solution>()?;
    module.add_class::<PyStaticPieces>()?;
    module.add_function(wrap_pyfunction!(node_gaps, module)?)?;
    Ok(())
}
