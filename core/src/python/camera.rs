//! `camera_rays`: the eye rays of a render tile (`crate::camera`), for the add-on's
//! `export/camera.py`, which reads the camera from Blender and adds the thin lens.
//!
//! `python/` layer 2 (see `layers.rs`): uses `arrays.rs` and `pool.rs`.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use rayon::prelude::*;

use crate::camera::{progressive_offset, EyeRay, PinholeCamera};
use crate::python::arrays::{check_len, check_rows, flat};
use crate::python::pool::Pool;
use crate::vec3::DVec3;

/// `(origins (n,3), directions (n,3), tfar (n,), t_offset (n,), view_z (n,))` float64 and
/// `(pixel_id (n,) uint64, sample (n,) uint32)`.
type Rays<'py> = (
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u64>>,
    Bound<'py, PyArray1<u32>>,
);

fn vec3(name: &str, a: &[f64]) -> PyResult<DVec3> {
    match a {
        [x, y, z] if a.iter().all(|v| v.is_finite()) => Ok(DVec3::new(*x, *y, *z)),
        _ => Err(PyValueError::new_err(format!("{name} must be 3 finite numbers, got {a:?}"))),
    }
}

/// Eye rays of the image pixels (`pixel_x`, `pixel_y`) (m,) int64 of an image of `size_x` x `size_y`,
/// `spp` samples each (contiguous per pixel, numbered from `sample_offset`), through the
/// camera's view frame (`frame` (3,3) float64: bottom-left, bottom-right, top-left corners in
/// camera space), `rotation` (3,3) float64 (camera to world, unit columns), `eye` (3,),
/// clip distances `near`, `far`. Sub-pixel positions: `strata` (spp,2) float64 for every
/// pixel, or (None) the progressive positions of `crate::camera::progressive_offset`.
/// The GIL is released.
#[pyfunction]
#[pyo3(signature = (pixel_x, pixel_y, spp, sample_offset, size_x, size_y, seed, frame, rotation, eye, near, far,
                    orthographic, strata=None, threads=0))]
#[allow(clippy::too_many_arguments)]
pub fn camera_rays<'py>(
    py: Python<'py>, pixel_x: PyReadonlyArray1<i64>, pixel_y: PyReadonlyArray1<i64>, spp: usize, sample_offset: u32,
    size_x: u64, size_y: u64, seed: i64, frame: PyReadonlyArray2<f64>, rotation: PyReadonlyArray2<f64>,
    eye: PyReadonlyArray1<f64>, near: f64, far: f64, orthographic: bool, strata: Option<PyReadonlyArray2<f64>>,
    threads: i64,
) -> PyResult<Rays<'py>> {
    let m = pixel_x.len();
    check_len("pixel_y", &pixel_y, m)?;
    check_rows("frame", &frame, 3, 3)?;
    check_rows("rotation", &rotation, 3, 3)?;
    check_len("eye", &eye, 3)?;
    if spp == 0 || size_x == 0 || size_y == 0 {
        return Err(PyValueError::new_err(format!(
            "spp, size_x and size_y must be > 0, got {spp}, {size_x}, {size_y}"
        )));
    }
    if !(near.is_finite() && far.is_finite() && far > near) {
        return Err(PyValueError::new_err(format!("clip distances must be finite with far > near, got {near}, {far}")));
    }
    let strata = match &strata {
        Some(s) => {
            check_rows("strata", s, spp, 2)?;
            Some(flat("strata", s)?)
        }
        None => None,
    };
    let (f, r) = (flat("frame", &frame)?, flat("rotation", &rotation)?);
    let cam = PinholeCamera {
        bottom_left: vec3("frame[0]", &f[0..3])?,
        bottom_right: vec3("frame[1]", &f[3..6])?,
        top_left: vec3("frame[2]", &f[6..9])?,
        rotation: [vec3("rotation[0]", &r[0..3])?, vec3("rotation[1]", &r[3..6])?, vec3("rotation[2]", &r[6..9])?],
        eye: vec3("eye", eye.as_slice()?)?,
        near,
        far,
        orthographic,
    };
    let (xs, ys) = (pixel_x.as_slice()?, pixel_y.as_slice()?);
    if let Some(i) = (0..m).find(|&i| xs[i] < 0 || ys[i] < 0 || xs[i] as u64 >= size_x || ys[i] as u64 >= size_y) {
        return Err(PyValueError::new_err(format!(
            "pixel {i} ({}, {}) is outside the {size_x} x {size_y} image",
            xs[i], ys[i]
        )));
    }
    let n = m * spp;
    let pool = Pool::get(threads)?;
    let seed = seed as u64;
    let rays: Vec<(EyeRay, u64, u32)> = py.detach(|| {
        pool.install(|| {
            (0..n)
                .into_par_iter()
                .with_min_len(4096)
                .map(|i| {
                    let (p, s) = (i / spp, i % spp);
                    let (x, y) = (xs[p] as u64, ys[p] as u64);
                    let id = y * size_x + x;
                    let sample = sample_offset + s as u32;
                    let o = match strata {
                        Some(st) => [st[2 * s], st[2 * s + 1]],
                        None => progressive_offset(id, sample, seed),
                    };
                    let u = (x as f64 + o[0]) / size_x as f64;
                    let v = (y as f64 + o[1]) / size_y as f64;
                    (cam.ray(u, v), id, sample)
                })
                .collect()
        })
    });
    let rows = |f: fn(&EyeRay) -> DVec3| -> PyResult<Bound<'py, PyArray2<f64>>> {
        PyArray1::from_vec(
            py,
            rays.iter()
                .flat_map(|r| {
                    let v = f(&r.0);
                    [v.x, v.y, v.z]
                })
                .collect(),
        )
        .reshape([n, 3])
    };
    let col = |f: fn(&EyeRay) -> f64| PyArray1::from_vec(py, rays.iter().map(|r| f(&r.0)).collect());
    Ok((
        rows(|r| r.origin)?,
        rows(|r| r.direction)?,
        col(|r| r.tfar),
        col(|r| r.t_offset),
        col(|r| r.view_z),
        PyArray1::from_vec(py, rays.iter().map(|r| r.1).collect()),
        PyArray1::from_vec(py, rays.iter().map(|r| r.2).collect()),
    ))
}
