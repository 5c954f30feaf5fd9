//! numpy arrays in and out: shape checks with messages that name the argument, rows of
//! float32 triples as `Vec3`, and the result arrays every binding returns.
//!
//! Bottom of `python/` (see `layers.rs`): the bindings in `lights.rs`, `input.rs`,
//! `integrator.rs` and `reconstruction.rs` validate their arrays with these.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::vec3::{Rgb, Vec3};

/// `(origins (n,3), directions (n,3), tfar (n,))` of a ray batch, or `None`.
pub(crate) type Batch<'py> = Option<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>)>;

/// `(radiance (n,3), shadow_rays (n,), lights_evaluated (n,), cut_size (n,))`.
pub(crate) type Result4<'py> =
    (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<u32>>, Bound<'py, PyArray1<u32>>, Bound<'py, PyArray1<u32>>);

pub(crate) fn check_rows<T: numpy::Element>(
    name: &str, a: &PyReadonlyArray2<T>, n: usize, cols: usize,
) -> PyResult<()> {
    let s = a.shape();
    if s[0] != n || s[1] != cols {
        return Err(PyValueError::new_err(format!("{name} must have shape ({n}, {cols}), got ({}, {})", s[0], s[1])));
    }
    Ok(())
}

pub(crate) fn check_len<T: numpy::Element>(name: &str, a: &PyReadonlyArray1<T>, n: usize) -> PyResult<()> {
    if a.len() != n {
        return Err(PyValueError::new_err(format!("{name} must have length {n}, got {}", a.len())));
    }
    Ok(())
}

/// The rows of an (n,3) float32 array.
pub(crate) fn rows(a: &PyReadonlyArray2<f32>) -> PyResult<Vec<Vec3>> {
    let s = a.as_slice().map_err(|_| PyValueError::new_err("arrays must be C-contiguous float32"))?;
    Ok(s.chunks_exact(3).map(Vec3::from_slice).collect())
}

/// The elements of a C-contiguous array, named in the error.
pub(crate) fn flat<'a, T: numpy::Element>(name: &str, a: &'a PyReadonlyArray2<T>) -> PyResult<&'a [T]> {
    a.as_slice().map_err(|_| PyValueError::new_err(format!("{name} must be C-contiguous")))
}

/// (n,3) float32 from RGB triples.
pub(crate) fn rgb_array<'py>(py: Python<'py>, v: &[Rgb]) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let flat: Vec<f32> = v.iter().flat_map(|c| c.iter().copied()).collect();
    PyArray1::from_vec(py, flat).reshape([v.len(), 3])
}
