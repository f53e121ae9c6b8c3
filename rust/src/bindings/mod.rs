//! Thin PyO3 wrappers of the core, one module per stage and one for the motion: inputs are copied
//! into owned buffers, the work runs with the GIL released, and every error (panics included)
//! becomes an `fsto.errors` exception.

use std::panic::{self, AssertUnwindSafe};
use std::time::Duration;

use numpy::ndarray::{Array, ArrayView, Dimension, Ix2, Ix3};
use numpy::{AllowTypeChange, PyArrayLikeDyn, PyUntypedArrayMethods};
use pyo3::prelude::*;
use pyo3::types::PyType;

use crate::error::Error;
use crate::geometry::ConvexPolygon;

mod motion;
mod stage1;
mod stage2;
pub(super) fn raise(py: Python<'_>, class: &str, message: String) -> PyErr {
    let class = py.import("fsto.errors").and_then(|module| module.getattr(class)).and_then(|c| Ok(c.cast_into::<PyType>()?));
    match class {
        Ok(class) => PyErr::from_type(class, message),
        Err(err) => err,
    }
}

pub(super) fn core_error(py: Python<'_>, err: Error) -> PyErr {
    let class = match err {
        Error::InvalidInput { .. } => "InvalidInputError",
        Error::GridTooLarge { .. } => "GridTooLargeError",
        Error::StartBlocked { .. } => "StartBlockedError",
    };
    raise(py, class, err.to_string())
}

/// Runs core work without the GIL; a panic becomes `FstoError` instead of crossing into Python.
pub(super) fn detached<T: Send>(py: Python<'_>, work: impl FnOnce() -> crate::Result<T> + Send) -> PyResult<T> {
    match py.detach(|| panic::catch_unwind(AssertUnwindSafe(work))) {
        Ok(Ok(value)) => Ok(value),
        Ok(Err(err)) => Err(core_error(py, err)),
        Err(payload) => {
            let reason = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(raise(py, "FstoError", format!("internal error in the core ({reason}); please report it with the inputs")))
        }
    }
}

/// Copies any array-like of numbers (any dtype, any strides) into an owned row-major buffer.
pub(super) fn owned(
    py: Python<'_>,
    field: &'static str,
    array: &PyArrayLikeDyn<'_, f64, AllowTypeChange>,
    ndim: usize,
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let shape = array.shape().to_vec();
    if shape.len() != ndim {
        return Err(core_error(py, Error::invalid(field, format!("must be a {ndim}-D array, got shape {shape:?}"))));
    }
    let view = array.as_array();
    // Element by element through a dynamic-dimension view costs several times a copy, so strided
    // 2-D and 3-D input goes through ndarray's assign, which walks it with fixed strides.
    let values = match view.as_slice() {
        Some(contiguous) => contiguous.to_vec(),
        None => (view.view().into_dimensionality::<Ix2>().ok().map(fixed_stride_copy))
            .or_else(|| view.view().into_dimensionality::<Ix3>().ok().map(fixed_stride_copy))
            .unwrap_or_else(|| view.iter().copied().collect()),
    };
    Ok((values, shape))
}

fn fixed_stride_copy<D: Dimension>(view: ArrayView<'_, f64, D>) -> Vec<f64> {
    let mut copy = Array::zeros(view.raw_dim());
    copy.assign(&view);
    copy.into_raw_vec_and_offset().0
}

/// Convex polygons from their vertices one polygon after another (`field`, (sum(counts), 2)) and
/// each one's count.
pub(super) fn convex_polygons(
    py: Python<'_>,
    field: &'static str,
    vertices: Option<&PyArrayLikeDyn<'_, f64, AllowTypeChange>>,
    counts: &[usize],
) -> PyResult<Vec<ConvexPolygon>> {
    let total = counts.iter().sum::<usize>();
    let (flat, shape) = match vertices {
        Some(array) => owned(py, field, array, 2)?,
        None => (Vec::new(), vec![0, 2]),
    };
    if shape[1] != 2 || shape[0] != total {
        return Err(core_error(py, Error::invalid(field, format!("must have shape (sum(counts), 2) = ({total}, 2), got {shape:?}"))));
    }
    let mut first = 0;
    counts
        .iter()
        .map(|&count| {
            let points = flat[2 * first..2 * (first + count)].chunks_exact(2).map(|v| [v[0], v[1]]).collect();
            first += count;
            ConvexPolygon::new(points).map_err(|err| core_error(py, err))
        })
        .collect()
}

/// A time limit of `seconds` (finite, >= 0) as a `Duration`; none where it exceeds what one holds
/// (some 584 billion years), which no work here outlasts.
pub(super) fn time_limit(py: Python<'_>, field: &'static str, seconds: Option<f64>) -> PyResult<Option<Duration>> {
    match seconds {
        Some(seconds) if !(seconds >= 0.0 && seconds.is_finite()) => {
            Err(core_error(py, Error::invalid(field, format!("must be a finite number >= 0, got {seconds}"))))
        }
        Some(seconds) => Ok(Duration::try_from_secs_f64(seconds).ok()),
        None => Ok(None),
    }
}

#[pymodule]
#[pyo3(name = "_core")]
fn core_module(module: &Bound<'_, PyModule>) -> PyResult<()> {
    module.add("__version__", env!("CARGO_PKG_VERSION"))?;
    motion::register(module)?;
    stage1::register(module)?;
    stage2::register(module)?;
    Ok(())
}
