//! `CornerCuts` and `ReconstructionCuts`: the two phases of reconstruction cuts
//! (`crate::reconstruction`) as subclasses of `Integrator`, which gives them the wavefront
//! protocol and the results; here only their construction and their own outputs.
//!
//! `python/` layer 5 (see `layers.rs`): built on `integrator.rs`, with `tree.rs`'s
//! `LightTree` and `input.rs`'s `ShadingInput` and `ShadingParams`.

use std::sync::Arc;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray2};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::python::arrays::{check_rows, flat};
use crate::python::input::{ShadingInput, ShadingParamsPy};
use crate::python::integrator::{cut_settings, Integrator};
use crate::python::tree::LightTreePy;
use crate::reconstruction::{CornerCut, CornerIntegrator, CornerLinks, ReconSettings, ReconstructionIntegrator};

/// The finished corners of a `CornerCuts`.
fn corners(base: &Integrator) -> PyResult<&[CornerCut]> {
    base.inner::<CornerIntegrator>()
        .and_then(|c| c.corners())
        .ok_or_else(|| PyRuntimeError::new_err("the corner lightcuts are not finished"))
}

/// Lightcuts at block-corner samples that keep, per corner, the impostors of every node
/// on or above the cut (for `ReconstructionCuts`). Arguments as `Integrator.lightcuts`.
#[pyclass(module = "lightcuts_core", extends = Integrator)]
pub struct CornerCuts {}

#[pymethods]
impl CornerCuts {
    #[new]
    #[pyo3(signature = (tree, points, params, *, error_ratio, max_cut_size, threads=0))]
    fn new(
        py: Python<'_>, tree: &LightTreePy, points: &ShadingInput, params: &ShadingParamsPy, error_ratio: f32,
        max_cut_size: i64, threads: i64,
    ) -> PyResult<PyClassInitializer<Self>> {
        let (ratio, max_cut) = cut_settings(error_ratio, max_cut_size)?;
        let (ls, tr, rx, p) = (tree.lights.clone(), tree.tree.clone(), points.rx.clone(), params.inner);
        let base = Integrator::build(py, threads, || CornerIntegrator::new(ls, tr, rx, p, ratio, max_cut))?;
        Ok(PyClassInitializer::from(base).add_subclass(CornerCuts {}))
    }

    /// Shadowed over unshadowed cut estimate per corner (the local shadowing
    /// configuration the block subdivision compares), (n,) float32.
    fn visible_fraction<'py>(slf: PyRef<'py, Self>) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let c = corners(slf.as_super())?;
        Ok(PyArray1::from_vec(slf.py(), c.iter().map(|c| c.visible_fraction).collect()))
    }

    /// Impostors stored per corner, (n,) uint32.
    fn impostor_counts<'py>(slf: PyRef<'py, Self>) -> PyResult<Bound<'py, PyArray1<u32>>> {
        let c = corners(slf.as_super())?;
        Ok(PyArray1::from_vec(slf.py(), c.iter().map(|c| c.impostors.len() as u32).collect()))
    }
}

/// Reconstruction cuts at eye rays from the impostors of finished `CornerCuts`.
///
/// `corner_sets`: list of finished `CornerCuts`; their corners are numbered in list order.
/// `corners` (n,4) int64 (-1 = no corner) and `weights` (n,4) float32: the corners of each
/// eye ray's block and bilinear weights (renormalised here). Settings: `error_ratio`
/// (shadow ray instead of recursion below this bound / interpolated estimate),
/// `similarity`, `glossy_coherence`, `verify_fraction`, `max_cut_size` (see the README).
/// `decisions()` gives per eye ray the nodes interpolated, discarded, recursed, rayed.
#[pyclass(module = "lightcuts_core", extends = Integrator)]
pub struct ReconstructionCuts {}

#[pymethods]
impl ReconstructionCuts {
    #[new]
    #[pyo3(signature = (tree, corner_sets, points, corners, weights, params, *, error_ratio, similarity, glossy_coherence, verify_fraction, max_cut_size, threads=0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>, tree: &LightTreePy, corner_sets: Vec<PyRef<CornerCuts>>, points: &ShadingInput,
        corners: PyReadonlyArray2<i64>, weights: PyReadonlyArray2<f32>, params: &ShadingParamsPy, error_ratio: f32,
        similarity: f32, glossy_coherence: f32, verify_fraction: f32, max_cut_size: i64, threads: i64,
    ) -> PyResult<PyClassInitializer<Self>> {
        let (error_ratio, max_cut_size) = cut_settings(error_ratio, max_cut_size)?;
        for (name, v) in
            [("similarity", similarity), ("glossy_coherence", glossy_coherence), ("verify_fraction", verify_fraction)]
        {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(PyValueError::new_err(format!("{name} must be finite and >= 0, got {v}")));
            }
        }
        let n = points.rx.len();
        check_rows("corners", &corners, n, 4)?;
        check_rows("weights", &weights, n, 4)?;
        let mut all: Vec<CornerCut> = Vec::new();
        for c in &corner_sets {
            let cc =
                self::corners(c.as_super()).map_err(|_| PyRuntimeError::new_err("a CornerCuts is not finished"))?;
            all.extend_from_slice(cc);
        }
        let (ci, cw) = (flat("corners", &corners)?, flat("weights", &weights)?);
        let mut links = Vec::with_capacity(n);
        for i in 0..n {
            let mut l: CornerLinks = [(-1, 0.0); 4];
            for k in 0..4 {
                let (c, w) = (ci[4 * i + k], cw[4 * i + k]);
                if c >= all.len() as i64 || c < -1 {
                    return Err(PyValueError::new_err(format!("eye ray {i}: corner index {c} out of range")));
                }
                if !(w.is_finite() && w >= 0.0) {
                    return Err(PyValueError::new_err(format!("eye ray {i}: corner weights must be finite and >= 0")));
                }
                l[k] = (c as i32, if c >= 0 { w } else { 0.0 });
            }
            links.push(l);
        }
        let settings = ReconSettings { error_ratio, similarity, glossy_coherence, max_cut_size, verify_fraction };
        let (ls, tr, rx, p) = (tree.lights.clone(), tree.tree.clone(), points.rx.clone(), params.inner);
        let all = Arc::new(all);
        let base =
            Integrator::build(py, threads, || ReconstructionIntegrator::new(ls, tr, all, rx, links, p, settings))?;
        Ok(PyClassInitializer::from(base).add_subclass(ReconstructionCuts {}))
    }

    /// (n,4) uint32: nodes interpolated, discarded, recursed, shadow-rayed per eye ray.
    fn decisions<'py>(slf: PyRef<'py, Self>) -> PyResult<Bound<'py, PyArray2<u32>>> {
        let r = slf.as_super().inner::<ReconstructionIntegrator>().expect("a ReconstructionCuts integrator");
        let flat: Vec<u32> = r.decisions.iter().flat_map(|c| c.iter().copied()).collect();
        PyArray1::from_vec(slf.py(), flat).reshape([r.decisions.len(), 4])
    }
}
