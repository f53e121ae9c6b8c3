//! `fsto.motion`'s core: the motion of held controls, its element ends and its sample times.

use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLikeDyn};
use pyo3::prelude::*;

use super::{core_error, detached, owned, raise};
use crate::error::Error;
use crate::motion::{self, Motion};

/// Rows of `C` numbers from an array of shape (n, C), copied.
fn rows<const C: usize>(py: Python<'_>, field: &'static str, array: &PyArrayLikeDyn<'_, f64, AllowTypeChange>) -> PyResult<Vec<[f64; C]>> {
    let (values, shape) = owned(py, field, array, 2)?;
    if shape[1] != C {
        return Err(core_error(py, Error::invalid(field, format!("must have shape (n, {C}), got {shape:?}"))));
    }
    Ok(values.chunks_exact(C).map(|row| std::array::from_fn(|i| row[i])).collect())
}

fn states_array(py: Python<'_>, states: Vec<[f64; 5]>) -> PyResult<Py<PyArray2<f64>>> {
    let count = states.len();
    Array2::from_shape_vec((count, 5), states.into_iter().flatten().collect())
        .map(|array| array.into_pyarray(py).unbind())
        .map_err(|err| raise(py, "FstoError", err.to_string()))
}

/// The states (len(times), 5) of the motion from `start` (x, y, theta, v, phi at t[0]) under
/// `controls` (elements, 2) held over the elements of the node times `t`, at `times`
/// (increasing, from t[0] to t[-1], every node among them).
#[pyfunction]
fn replay(
    py: Python<'_>,
    t: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    start: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    controls: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    wheelbase: f64,
    times: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
) -> PyResult<Py<PyArray2<f64>>> {
    let (t, _) = owned(py, "t", &t, 1)?;
    let (start, _) = owned(py, "start", &start, 1)?;
    let Ok(start) = <[f64; 5]>::try_from(start.as_slice()) else {
        return Err(core_error(py, Error::invalid("start", format!("must be the 5 numbers x, y, theta, v, phi, got {}", start.len()))));
    };
    let controls = rows::<2>(py, "controls", &controls)?;
    let (times, _) = owned(py, "times", &times, 1)?;
    let states = detached(py, move || Motion::new(wheelbase)?.replay(&t, start, &controls, &times))?;
    states_array(py, states)
}

/// Where each element's motion from its own node in `states` (nodes, 5) under `controls`
/// (elements, 2) ends: (elements, 5).
#[pyfunction]
fn element_ends(
    py: Python<'_>,
    t: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    states: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    controls: PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    wheelbase: f64,
) -> PyResult<Py<PyArray2<f64>>> {
    let (t, _) = owned(py, "t", &t, 1)?;
    let states = rows::<5>(py, "states", &states)?;
    let controls = rows::<2>(py, "controls", &controls)?;
    let ends = detached(py, move || Motion::new(wheelbase)?.element_ends(&t, &states, &controls))?;
    states_array(py, ends)
}

/// Sample times at most `step` apart within every element of the node times `t`, the nodes and
/// any `extra` times strictly within the horizon included.
#[pyfunction]
#[pyo3(signature = (t, step, extra = None))]
fn sample_times<'py>(
    py: Python<'py>,
    t: PyArrayLikeDyn<'py, f64, AllowTypeChange>,
    step: f64,
    extra: Option<PyArrayLikeDyn<'py, f64, AllowTypeChange>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let (t, _) = owned(py, "t", &t, 1)?;
    let extra = extra.map(|extra| owned(py, "extra", &extra, 1)).transpose()?.map(|(values, _)| values);
    let times = detached(py, move || motion::sample_times(&t, step, extra.as_deref()))?;
    Ok(PyArray1::from_vec(py, times))
}

pub(super) fn register(module: &Bound<'_, PyModule>) -> PyResult<()> {
    module.add_function(wrap_pyfunction!(replay, module)?)?;
    module.add_function(wrap_pyfunction!(element_ends, module)?)?;
    module.add_function(wrap_pyfunction!(sample_times, module)?)?;
    Ok(())
}
