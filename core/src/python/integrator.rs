//! `Integrator`: the one Python wrapper of every wavefront integrator of the core.
//! `next_rays` hands out shadow rays, `set_visibility` takes the answers, `result`,
//! `environment` and `indirect` give the per-point passes. Each object runs its parallel
//! work in the thread pool of its `threads` (see `pool.rs`); the results are the same for
//! any thread count.
//!
//! `python/` layer 4 (see `layers.rs`): takes `lights.rs`'s `Lights`, `tree.rs`'s
//! `LightTree` and `input.rs`'s `ShadingInput` and `ShadingParams`; `reconstruction.rs`'s
//! `CornerCuts` and `ReconstructionCuts` are subclasses that add their own results.

use std::any::Any;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::cut::LightcutIntegrator;
use crate::python::arrays::{rgb_array, Batch, Result4};
use crate::python::emitters::{EmitterTree, Emitters};
use crate::python::input::{ShadingInput, ShadingParamsPy};
use crate::python::lights::Lights;
use crate::python::pool::Pool;
use crate::python::tree::LightTreePy;
use crate::reference::ReferenceIntegrator;
use crate::sampler::SampleKey;
use crate::stochastic::{EmitterReference, StochasticIntegrator};
use crate::wavefront::Integrator as Wavefront;

/// A core integrator behind the wrapper, and its concrete type for the subclasses.
pub(crate) trait Inner: Wavefront + Send + Sync {
    fn as_any(&self) -> &dyn Any;
}

impl<T: Wavefront + Send + Sync + 'static> Inner for T {
    fn as_any(&self) -> &dyn Any {
        self
    }
}

/// `error_ratio` (finite, >= 0) and `max_cut_size` (>= 1) of a lightcut.
pub(crate) fn cut_settings(error_ratio: f32, max_cut_size: i64) -> PyResult<(f32, u32)> {
    if !(error_ratio >= 0.0 && error_ratio.is_finite()) {
        return Err(PyValueError::new_err(format!("error_ratio must be finite and >= 0, got {error_ratio}")));
    }
    if max_cut_size < 1 {
        return Err(PyValueError::new_err(format!("max_cut_size must be >= 1, got {max_cut_size}")));
    }
    Ok((error_ratio, max_cut_size.min(u32::MAX as i64) as u32))
}

/// One `SampleKey` per point from the `pixel` and `sample` arrays.
fn sample_keys(
    n: usize, pixel: &PyReadonlyArray1<u64>, sample: &PyReadonlyArray1<u32>, seed: u64,
) -> PyResult<Vec<SampleKey>> {
    crate::python::arrays::check_len("pixel", pixel, n)?;
    crate::python::arrays::check_len("sample", sample, n)?;
    let (px, sm) = (pixel.as_slice()?, sample.as_slice()?);
    Ok((0..n).map(|i| SampleKey { seed, pixel: px[i], sample: sm[i] }).collect())
}

/// A wavefront integrator. Create one with `Integrator.reference` or
/// `Integrator.lightcuts` (or a subclass, `CornerCuts` / `ReconstructionCuts`).
#[pyclass(module = "lightcuts_core", subclass)]
pub struct Integrator {
    inner: Box<dyn Inner>,
    pool: Pool,
    /// Rays handed out and not yet answered.
    in_flight: usize,
}

impl Integrator {
    /// Builds the core integrator in the pool of `threads`, without the GIL.
    pub(crate) fn build<T: Inner + 'static>(
        py: Python<'_>, threads: i64, make: impl FnOnce() -> T + Send,
    ) -> PyResult<Integrator> {
        let pool = Pool::get(threads)?;
        let inner = py.detach(|| pool.install(make));
        Ok(Integrator { inner: Box::new(inner), pool, in_flight: 0 })
    }

    /// The core integrator as its concrete type.
    pub(crate) fn inner<T: 'static>(&self) -> Option<&T> {
        self.inner.as_any().downcast_ref::<T>()
    }
}

#[pymethods]
impl Integrator {
    /// The exact sum over every light with one shadow ray each.
    #[staticmethod]
    #[pyo3(signature = (lights, points, params, *, threads=0))]
    fn reference(
        py: Python<'_>, lights: &Lights, points: &ShadingInput, params: &ShadingParamsPy, threads: i64,
    ) -> PyResult<Self> {
        let (ls, groups, rx, p) = (lights.inner.clone(), lights.groups.clone(), points.rx.clone(), params.inner);
        Integrator::build(py, threads, || ReferenceIntegrator::new(ls, rx, p).with_groups(groups))
    }

    /// Lightcuts (Walter et al. 2005) over a prebuilt `LightTree`: refines a cut per point
    /// until every cluster's error bound is below `error_ratio` times the point's
    /// estimate or the cut has `max_cut_size` nodes. `error_ratio=0` with a huge
    /// `max_cut_size` is the exact sum. With materials, estimates use the material and
    /// error bounds its conservative bound; the error criterion stays the sum of RGB.
    #[staticmethod]
    #[pyo3(signature = (tree, points, params, *, error_ratio, max_cut_size, threads=0))]
    fn lightcuts(
        py: Python<'_>, tree: &LightTreePy, points: &ShadingInput, params: &ShadingParamsPy, error_ratio: f32,
        max_cut_size: i64, threads: i64,
    ) -> PyResult<Self> {
        let (ratio, max_cut) = cut_settings(error_ratio, max_cut_size)?;
        let (ls, tr, rx, p) = (tree.lights.clone(), tree.tree.clone(), points.rx.clone(), params.inner);
        Integrator::build(py, threads, || LightcutIntegrator::new(ls, tr, rx, p, ratio, max_cut))
    }

    /// Stochastic lightcuts (Yuksel 2019) over an `EmitterTree`: per point a cut chosen by
    /// the error bounds under `error_ratio` (at most `max_cut_size` nodes), one emitter per
    /// cut node drawn by importance and one point on it, one shadow ray each. Unbiased;
    /// `pixel` (n,) uint64 (index in the whole image) and `sample` (n,) uint32 with `seed`
    /// key the random numbers: the same keys give the same estimate. `bsdf_sampling`: glossy
    /// points also take one direction from their lobe, combined by multiple importance
    /// sampling (sharp reflections of area lights, spheres and the world).
    #[staticmethod]
    #[pyo3(signature = (tree, points, params, *, pixel, sample, seed, error_ratio, max_cut_size, threads=0, bsdf_sampling=true))]
    #[allow(clippy::too_many_arguments)]
    fn stochastic(
        py: Python<'_>, tree: &EmitterTree, points: &ShadingInput, params: &ShadingParamsPy,
        pixel: PyReadonlyArray1<u64>, sample: PyReadonlyArray1<u32>, seed: u64, error_ratio: f32, max_cut_size: i64,
        threads: i64, bsdf_sampling: bool,
    ) -> PyResult<Self> {
        let (ratio, max_cut) = cut_settings(error_ratio, max_cut_size)?;
        let keys = sample_keys(points.rx.len(), &pixel, &sample, seed)?;
        let (set, tr, rx, p) = (tree.set.clone(), tree.tree.clone(), points.rx.clone(), params.inner);
        Integrator::build(py, threads, || {
            StochasticIntegrator::new(set, tr, rx, p, keys, ratio, max_cut, bsdf_sampling)
        })
    }

    /// Every emitter at every point with `samples` points each (delta emitters one) and a
    /// shadow ray each: the ground truth of `stochastic`, keyed like it; with `bsdf_sampling`
    /// also `samples` BSDF samples per glossy point, combined by multiple importance sampling.
    #[staticmethod]
    #[pyo3(signature = (emitters, points, params, *, pixel, sample, seed, samples=1, threads=0, bsdf_sampling=true))]
    #[allow(clippy::too_many_arguments)]
    fn emitter_reference(
        py: Python<'_>, emitters: &Emitters, points: &ShadingInput, params: &ShadingParamsPy,
        pixel: PyReadonlyArray1<u64>, sample: PyReadonlyArray1<u32>, seed: u64, samples: u32, threads: i64,
        bsdf_sampling: bool,
    ) -> PyResult<Self> {
        let keys = sample_keys(points.rx.len(), &pixel, &sample, seed)?;
        let (set, rx, p) = (emitters.set.clone(), points.rx.clone(), params.inner);
        Integrator::build(py, threads, || EmitterReference::new(set, rx, p, keys, samples, bsdf_sampling))
    }

    /// The next batch `(origins (n,3), directions (n,3), tfar (n,))` as float32, or
    /// None when finished. The GIL is released while the core works.
    fn next_rays<'py>(&mut self, py: Python<'py>, max_rays: usize) -> PyResult<Batch<'py>> {
        if self.in_flight > 0 {
            return Err(PyRuntimeError::new_err("set_visibility must answer the previous batch first"));
        }
        let (inner, pool) = (&mut self.inner, &self.pool);
        let batch = py.detach(|| pool.install(|| inner.next_rays(max_rays.max(1))));
        let Some(b) = batch else { return Ok(None) };
        let n = b.len();
        self.in_flight = n;
        let o = PyArray1::from_vec(py, b.origins).reshape([n, 3])?;
        let d = PyArray1::from_vec(py, b.directions).reshape([n, 3])?;
        let t = PyArray1::from_vec(py, b.tfar);
        Ok(Some((o, d, t)))
    }

    /// One answer per ray of the last batch: a bool array (True = unoccluded) or a float32
    /// array of transmittances (1 = unoccluded, 0 = blocked, between: transparent shadows).
    fn set_visibility(&mut self, py: Python<'_>, visibility: &Bound<'_, PyAny>) -> PyResult<()> {
        let v: Vec<f32> = if let Ok(b) = visibility.extract::<PyReadonlyArray1<bool>>() {
            b.as_slice()?.iter().map(|&x| if x { 1.0 } else { 0.0 }).collect()
        } else if let Ok(t) = visibility.extract::<PyReadonlyArray1<f32>>() {
            let t = t.as_slice()?.to_vec();
            if let Some(i) = t.iter().position(|x| !(*x >= 0.0 && *x <= 1.0)) {
                return Err(PyValueError::new_err(format!("transmittance of ray {i} must be in [0, 1], got {}", t[i])));
            }
            t
        } else {
            return Err(PyValueError::new_err("visibility must be a 1-d bool or float32 array"));
        };
        let (inner, pool) = (&mut self.inner, &self.pool);
        py.detach(|| pool.install(|| inner.set_visibility(&v))).map_err(PyValueError::new_err)?;
        self.in_flight = 0;
        Ok(())
    }

    /// Fraction of the work done, in [0, 1].
    fn progress(&self) -> f64 {
        self.inner.progress()
    }

    /// `(radiance (n,3) float32, shadow_rays (n,) uint32, lights_evaluated (n,) uint32,
    /// cut_size (n,) uint32)`.
    fn result<'py>(&self, py: Python<'py>) -> PyResult<Result4<'py>> {
        let e = self.inner.estimate();
        Ok((
            rgb_array(py, &e.radiance)?,
            PyArray1::from_slice(py, &e.shadow_rays),
            PyArray1::from_slice(py, &e.lights_evaluated),
            PyArray1::from_slice(py, &e.cut_size),
        ))
    }

    /// The directional-light (environment) part of the radiance, (n,3) float32.
    fn environment<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        rgb_array(py, &self.inner.estimate().environment)
    }

    /// The indirect (VPL, instant radiosity) part of the radiance, (n,3) float32; disjoint
    /// from `environment()`.
    fn indirect<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        rgb_array(py, &self.inner.estimate().indirect)
    }
}
