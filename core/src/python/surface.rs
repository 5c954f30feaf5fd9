//! `surface_hits`: where rays traced by Embree meet the mesh (`crate::surface`), for the
//! add-on's `surface.py`, which adds materials, textures and bent normals.
//!
//! `python/` layer 2 (see `layers.rs`): uses `arrays.rs` and `pool.rs`.

use numpy::{
    PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods,
};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::python::arrays::{check_len, check_rows, flat};
use crate::python::pool::Pool;
use crate::surface::{SurfaceHit, TriangleMesh};
use crate::vec3::Vec3;

/// `(position (k,3) float64, geom_normal (k,3) float64, normal (k,3) float64, front (k,) bool,
/// flipped (k,) bool, uv (k,2) float64 or None)`.
type Hits<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<bool>>,
    Bound<'py, PyArray1<bool>>,
    Option<Bound<'py, PyArray2<f64>>>,
);

fn shape3(name: &str, a: &PyReadonlyArray3<f32>, n: usize, c: usize) -> PyResult<()> {
    let s = a.shape();
    if s[0] != n || s[1] != 3 || s[2] != c {
        return Err(PyValueError::new_err(format!("{name} must have shape ({n}, 3, {c}), got {s:?}")));
    }
    Ok(())
}

/// The hits of k rays with unit directions `directions` (k,3) float32 on triangles `prim`
/// (k,) int64 of the mesh (`vertices` (nv,3) float32, `triangles` (nt,3) int32,
/// `corner_normals` (nt,3,3) float32, `uvs` (nt,3,2) float32 or None) at Embree's
/// barycentrics `u`, `v` (k,) float32. Both normals face the ray (`crate::surface`).
/// Raises ValueError for a triangle or vertex index out of range. The GIL is released.
#[pyfunction]
#[pyo3(signature = (vertices, triangles, corner_normals, prim, u, v, directions, uvs=None, threads=0))]
#[allow(clippy::too_many_arguments)]
pub fn surface_hits<'py>(
    py: Python<'py>, vertices: PyReadonlyArray2<f32>, triangles: PyReadonlyArray2<i32>,
    corner_normals: PyReadonlyArray3<f32>, prim: PyReadonlyArray1<i64>, u: PyReadonlyArray1<f32>,
    v: PyReadonlyArray1<f32>, directions: PyReadonlyArray2<f32>, uvs: Option<PyReadonlyArray3<f32>>, threads: i64,
) -> PyResult<Hits<'py>> {
    let (nv, nt, k) = (vertices.shape()[0], triangles.shape()[0], prim.len());
    check_rows("vertices", &vertices, nv, 3)?;
    check_rows("triangles", &triangles, nt, 3)?;
    shape3("corner_normals", &corner_normals, nt, 3)?;
    if let Some(t) = &uvs {
        shape3("uvs", t, nt, 2)?;
    }
    check_len("u", &u, k)?;
    check_len("v", &v, k)?;
    check_rows("directions", &directions, k, 3)?;
    let contiguous = |name: &str| PyValueError::new_err(format!("{name} must be C-contiguous"));
    let mesh = TriangleMesh {
        vertices: flat("vertices", &vertices)?,
        triangles: flat("triangles", &triangles)?,
        corner_normals: corner_normals.as_slice().map_err(|_| contiguous("corner_normals"))?,
        uvs: match &uvs {
            Some(t) => t.as_slice().map_err(|_| contiguous("uvs"))?,
            None => &[],
        },
    };
    let (prim, u, v, d) = (prim.as_slice()?, u.as_slice()?, v.as_slice()?, flat("directions", &directions)?);
    if let Some(i) = prim.iter().position(|&p| !mesh.is_valid(p)) {
        return Err(PyValueError::new_err(format!(
            "hit {i}: triangle {} is not one of the mesh's {nt} triangles over {nv} vertices",
            prim[i]
        )));
    }
    let pool = Pool::get(threads)?;
    let hits: Vec<SurfaceHit> = py.detach(|| {
        pool.install(|| {
            (0..k)
                .into_par_iter()
                .with_min_len(4096)
                .map(|i| mesh.hit(prim[i] as usize, u[i], v[i], Vec3::from_slice(&d[3 * i..3 * i + 3])))
                .collect()
        })
    });
    let rows3 = |f: fn(&SurfaceHit) -> [f64; 3]| -> PyResult<Bound<'py, PyArray2<f64>>> {
        PyArray1::from_vec(py, hits.iter().flat_map(f).collect()).reshape([k, 3])
    };
    let position = rows3(|h| [h.position.x, h.position.y, h.position.z])?;
    let geom_normal = rows3(|h| [h.geom_normal.x, h.geom_normal.y, h.geom_normal.z])?;
    let normal = rows3(|h| [h.normal.x, h.normal.y, h.normal.z])?;
    let front = PyArray1::from_vec(py, hits.iter().map(|h| h.front).collect());
    let flipped = PyArray1::from_vec(py, hits.iter().map(|h| h.flipped).collect());
    let uv = match uvs {
        Some(_) => Some(PyArray1::from_vec(py, hits.iter().flat_map(|h| h.uv).collect()).reshape([k, 2])?),
        None => None,
    };
    Ok((position, geom_normal, normal, front, flipped, uv))
}
