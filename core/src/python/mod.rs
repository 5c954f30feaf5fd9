//! PyO3 bindings: numpy arrays in, numpy arrays out. Every entry point validates shapes
//! and values and raises ValueError with a useful message instead of panicking.
//!
//! The module `lightcuts_core`, registered here, and its files (lowest first, see
//! `layers.rs`): `arrays.rs` (numpy checks), `pool.rs` (thread pools), `lights.rs`
//! (`Lights`), `emitters.rs` (`Emitters`, `EmitterTree`), `input.rs` (`ShadingInput`, `ShadingParams`, `eval_brdf`), `surface.rs` (`surface_hits`), `camera.rs` (`camera_rays`), `tree.rs`
//! (`LightTree`), `integrator.rs` (`Integrator`), `reconstruction.rs` (`CornerCuts`,
//! `ReconstructionCuts`). Top layer of the crate: uses any core module.

mod arrays;
mod camera;
mod emitters;
mod input;
mod integrator;
mod lights;
mod pool;
mod reconstruction;
mod surface;
mod tree;

use pyo3::prelude::*;

/// The number of threads a `threads` argument means (0 = all cores).
#[pyfunction]
fn thread_count(threads: i64) -> PyResult<usize> {
    pool::thread_count(threads)
}

#[pymodule]
fn lightcuts_core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<lights::Lights>()?;
    m.add_class::<tree::LightTreePy>()?;
    m.add_class::<emitters::Emitters>()?;
    m.add_class::<emitters::EmitterTree>()?;
    m.add_class::<input::ShadingInput>()?;
    m.add_class::<input::ShadingParamsPy>()?;
    m.add_class::<integrator::Integrator>()?;
    m.add_class::<reconstruction::CornerCuts>()?;
    m.add_class::<reconstruction::ReconstructionCuts>()?;
    m.add_function(wrap_pyfunction!(input::eval_brdf, m)?)?;
    m.add_function(wrap_pyfunction!(surface::surface_hits, m)?)?;
    m.add_function(wrap_pyfunction!(camera::camera_rays, m)?)?;
    m.add_function(wrap_pyfunction!(thread_count, m)?)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
