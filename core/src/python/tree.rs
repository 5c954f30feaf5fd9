//! `LightTree`: the light trees of one render (one per light kind and group present),
//! built once and shared by every integrator of the render.
//!
//! `python/` layer 3 (see `layers.rs`): built from `lights.rs`'s `Lights` in a `pool.rs`
//! pool; `integrator.rs` and `reconstruction.rs` cut it.

use std::sync::Arc;

use pyo3::prelude::*;

use crate::light_tree::LightTree;
use crate::lights::LightSet;
use crate::python::lights::Lights;
use crate::python::pool::Pool;
use crate::shading::GROUP_INDIRECT;

/// The GIL is released while building; the build runs on `threads` threads (0 = all
/// cores) and is the same tree for any thread count.
#[pyclass(name = "LightTree", module = "lightcuts_core", frozen)]
pub struct LightTreePy {
    pub(crate) lights: Arc<LightSet>,
    pub(crate) tree: Arc<LightTree>,
    #[pyo3(get)]
    build_seconds: f64,
}

#[pymethods]
impl LightTreePy {
    #[new]
    #[pyo3(signature = (lights, *, seed, threads=0))]
    fn new(py: Python<'_>, lights: &Lights, seed: u64, threads: i64) -> PyResult<Self> {
        let pool = Pool::get(threads)?;
        let ls = lights.inner.clone();
        let groups = lights.groups.clone();
        let (tree, secs) = py.detach(|| {
            pool.install(|| {
                let t = std::time::Instant::now();
                let tree = LightTree::build_grouped(&ls, &groups, seed);
                (tree, t.elapsed().as_secs_f64())
            })
        });
        Ok(LightTreePy { lights: ls, tree: Arc::new(tree), build_seconds: secs })
    }

    /// Bytes of the finished trees plus the lights, per light.
    #[getter]
    fn bytes_per_light(&self) -> f64 {
        self.tree.bytes_per_light(&self.lights)
    }

    #[getter]
    fn node_count(&self) -> usize {
        self.tree.nodes.len()
    }

    /// Number of trees built (one per (group, kind) of light present).
    #[getter]
    fn tree_count(&self) -> usize {
        self.tree.roots.len()
    }

    /// Trees of the indirect group (VPLs): 0 or 1 (VPLs are oriented lights).
    #[getter]
    fn indirect_tree_count(&self) -> usize {
        self.tree.roots.iter().filter(|&&r| self.tree.group(self.tree.nodes[r as usize].rep) == GROUP_INDIRECT).count()
    }
}
