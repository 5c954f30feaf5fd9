//! What every integrator binding shades, validated once: `ShadingInput` (shading points
//! and optional per-point materials) and `ShadingParams` (the numerical settings), and
//! `eval_brdf`, the material term the integrators use, for tests against Cycles.
//!
//! `python/` layer 2 (see `layers.rs`): uses `arrays.rs`; `integrator.rs` and
//! `reconstruction.rs` take these objects.
//!
//! Materials: `view` (n,3) float32, unit vector from the point towards the eye;
//! `material_kind` (n,) uint8; `material_params` (n, 11) float32, columns per kind:
//!   0 diffuse:    (ignored: the `albedo` array is the reflectance)
//!   1 principled: base_color r g b, metallic, roughness, specular_ior_level, ior,
//!                 specular_tint r g b, multiscatter (0 = GGX, else Multiscatter GGX)
//!   2 glossy:     color r g b, roughness, multiscatter, (unused)
//!   3 phong:      kd r g b, ks r g b, exponent, (unused)
//!   4 ward:       kd r g b, ks r g b, alpha, (unused)
//! Roughness is clamped to [1e-3, 1], metallic to [0, 1], tints to [0, 1]; NaN anywhere
//! raises ValueError.

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::brdf::{kind, Bsdf, Material, MATERIAL_PARAMS};
use crate::python::arrays::{check_len, check_rows, flat, rows};
use crate::shading::{Receivers, ShadingParams, ShadingPoint, INV_PI};
use crate::vec3::Vec3;

/// Shading points (positions, viewer-facing shading and geometric normals, diffuse albedo)
/// and optional per-point materials (`view`, `material_kind`, `material_params`: all three
/// or none; none = every point diffuse with `albedo`). Validated and prepared once; any
/// number of integrators may shade it.
#[pyclass(name = "ShadingInput", module = "lightcuts_core", frozen)]
pub struct ShadingInput {
    pub(crate) rx: Receivers,
}

#[pymethods]
impl ShadingInput {
    #[new]
    #[pyo3(signature = (position, normal, geom_normal, albedo, *, view=None, material_kind=None, material_params=None,
                        smooth_normal=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        position: PyReadonlyArray2<f32>, normal: PyReadonlyArray2<f32>, geom_normal: PyReadonlyArray2<f32>,
        albedo: PyReadonlyArray2<f32>, view: Option<PyReadonlyArray2<f32>>,
        material_kind: Option<PyReadonlyArray1<u8>>, material_params: Option<PyReadonlyArray2<f32>>,
        smooth_normal: Option<PyReadonlyArray2<f32>>,
    ) -> PyResult<Self> {
        let mut pts = shading_points(&position, &normal, &geom_normal, &albedo)?;
        if let Some(sn) = smooth_normal {
            set_smooth_normals(&mut pts, &sn)?;
        }
        let mut rx = Receivers::diffuse(pts);
        if let Some(m) = materials(&rx.points, view, material_kind, material_params)? {
            rx.set_materials(m);
        }
        Ok(ShadingInput { rx })
    }

    fn __len__(&self) -> usize {
        self.rx.len()
    }

    /// Whether per-point materials were given.
    #[getter]
    fn has_materials(&self) -> bool {
        self.rx.bsdfs.is_some()
    }
}

fn shading_points(
    position: &PyReadonlyArray2<f32>, normal: &PyReadonlyArray2<f32>, geom_normal: &PyReadonlyArray2<f32>,
    albedo: &PyReadonlyArray2<f32>,
) -> PyResult<Vec<ShadingPoint>> {
    let n = position.shape()[0];
    check_rows("position", position, n, 3)?;
    check_rows("normal", normal, n, 3)?;
    check_rows("geom_normal", geom_normal, n, 3)?;
    check_rows("albedo", albedo, n, 3)?;
    let (p, nn, ng, a) = (rows(position)?, rows(normal)?, rows(geom_normal)?, rows(albedo)?);
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        if !p[i].is_finite() || !nn[i].is_finite() || !ng[i].is_finite() || !a[i].is_finite() {
            return Err(PyValueError::new_err(format!("shading point {i} has a non-finite value")));
        }
        let mut g = ng[i].normalized();
        let s = nn[i].normalized();
        if g == Vec3::ZERO {
            g = s;
        }
        out.push(ShadingPoint::new(
            p[i],
            if s == Vec3::ZERO { g } else { s },
            g,
            [a[i].x.max(0.0), a[i].y.max(0.0), a[i].z.max(0.0)],
        ));
    }
    Ok(out)
}

/// `smooth_normal` (n, 3): the shading normals before a normal or bump map bent them (the
/// terminator test, `shading::bump_shadowing`); a zero row means "not bent".
fn set_smooth_normals(pts: &mut [ShadingPoint], sn: &PyReadonlyArray2<f32>) -> PyResult<()> {
    check_rows("smooth_normal", sn, pts.len(), 3)?;
    for (i, (p, s)) in pts.iter_mut().zip(rows(sn)?).enumerate() {
        if !s.is_finite() {
            return Err(PyValueError::new_err(format!("shading point {i} has a non-finite smooth normal")));
        }
        let s = s.normalized();
        p.smooth_normal = if s == Vec3::ZERO { p.normal } else { s };
    }
    Ok(())
}

/// Per-point materials from the optional keyword arrays (layout in the module doc); `None`
/// when none is given.
fn materials(
    pts: &[ShadingPoint], view: Option<PyReadonlyArray2<f32>>, material_kind: Option<PyReadonlyArray1<u8>>,
    material_params: Option<PyReadonlyArray2<f32>>,
) -> PyResult<Option<Vec<Bsdf>>> {
    let n = pts.len();
    let (view, kinds, prm) = match (view, material_kind, material_params) {
        (None, None, None) => return Ok(None),
        (Some(v), Some(k), Some(p)) => (v, k, p),
        _ => {
            return Err(PyValueError::new_err(
                "view, material_kind and material_params must be given together (or none of them)",
            ))
        }
    };
    check_rows("view", &view, n, 3)?;
    check_len("material_kind", &kinds, n)?;
    check_rows("material_params", &prm, n, MATERIAL_PARAMS)?;
    let wo = rows(&view)?;
    let kinds = kinds.as_slice()?;
    let ps = flat("material_params", &prm)?;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let row = &ps[i * MATERIAL_PARAMS..(i + 1) * MATERIAL_PARAMS];
        let m = if kinds[i] == kind::DIFFUSE {
            Material::Diffuse { albedo: pts[i].albedo }
        } else {
            Material::from_params(kinds[i], row)
                .map_err(|e| PyValueError::new_err(format!("shading point {i}: {e}")))?
        };
        if !wo[i].is_finite() || wo[i] == Vec3::ZERO {
            return Err(PyValueError::new_err(format!("shading point {i}: view must be finite and non-zero")));
        }
        out.push(Bsdf::new(&m, wo[i].normalized(), pts[i].normal));
    }
    Ok(Some(out))
}

/// The numerical settings of every integrator, validated once (keyword-only): the
/// `1/d^2` clamp `min_distance` (> 0), the shadow-ray offset `ray_epsilon` (>= 0), the
/// length `far` (> 0) of rays towards directional lights, and the VPL clamps: distance
/// `vpl_clamp_distance` (>= 0, 0 = off) and glossy material term `vpl_glossy_clamp`
/// (0 = off, else at least 1/pi).
#[pyclass(name = "ShadingParams", module = "lightcuts_core", frozen)]
pub struct ShadingParamsPy {
    pub(crate) inner: ShadingParams,
    #[pyo3(get)]
    min_distance: f32,
    #[pyo3(get)]
    ray_epsilon: f32,
    #[pyo3(get)]
    far: f32,
    #[pyo3(get)]
    vpl_clamp_distance: f32,
    /// 0 when off.
    #[pyo3(get)]
    vpl_glossy_clamp: f32,
}

#[pymethods]
impl ShadingParamsPy {
    #[new]
    #[pyo3(signature = (*, min_distance, ray_epsilon, far, vpl_clamp_distance=0.0, vpl_glossy_clamp=0.0))]
    fn new(
        min_distance: f32, ray_epsilon: f32, far: f32, vpl_clamp_distance: f32, vpl_glossy_clamp: f32,
    ) -> PyResult<Self> {
        if !(min_distance > 0.0 && min_distance.is_finite()) {
            return Err(PyValueError::new_err(format!("min_distance must be positive and finite, got {min_distance}")));
        }
        if !(ray_epsilon >= 0.0 && ray_epsilon.is_finite()) {
            return Err(PyValueError::new_err(format!("ray_epsilon must be finite and >= 0, got {ray_epsilon}")));
        }
        if far.is_nan() || far <= 0.0 {
            return Err(PyValueError::new_err(format!("far must be > 0, got {far}")));
        }
        if !(vpl_clamp_distance >= 0.0 && vpl_clamp_distance.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "vpl_clamp_distance must be finite and >= 0, got {vpl_clamp_distance}"
            )));
        }
        if !(vpl_glossy_clamp == 0.0 || vpl_glossy_clamp >= INV_PI) {
            return Err(PyValueError::new_err(format!(
                "vpl_glossy_clamp must be 0 (off) or at least 1/pi (a white diffuse surface's material term), got {vpl_glossy_clamp}"
            )));
        }
        let vpl_max_material = if vpl_glossy_clamp == 0.0 { f32::INFINITY } else { vpl_glossy_clamp };
        let inner = ShadingParams {
            min_distance,
            ray_epsilon,
            far,
            vpl_min_distance: vpl_clamp_distance,
            vpl_max_material,
            ..ShadingParams::default()
        };
        Ok(ShadingParamsPy { inner, min_distance, ray_epsilon, far, vpl_clamp_distance, vpl_glossy_clamp })
    }

    fn __repr__(&self) -> String {
        format!(
            "ShadingParams(min_distance={}, ray_epsilon={}, far={}, vpl_clamp_distance={}, vpl_glossy_clamp={})",
            self.min_distance, self.ray_epsilon, self.far, self.vpl_clamp_distance, self.vpl_glossy_clamp
        )
    }
}

/// `M = f(wo, wi) cos(n, wi)` per row, (n,3) float32: the material term the integrators use.
/// `material_kind` (n,) uint8 and `material_params` (n,11) float32 as in `ShadingInput`
/// (kind 0 reads its albedo from columns 0..2); `wo`, `wi`, `n` (n,3) float32 (normalised here).
#[pyfunction]
pub fn eval_brdf<'py>(
    py: Python<'py>, material_kind: PyReadonlyArray1<u8>, material_params: PyReadonlyArray2<f32>,
    wo: PyReadonlyArray2<f32>, wi: PyReadonlyArray2<f32>, n: PyReadonlyArray2<f32>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let k = material_kind.len();
    check_rows("material_params", &material_params, k, MATERIAL_PARAMS)?;
    check_rows("wo", &wo, k, 3)?;
    check_rows("wi", &wi, k, 3)?;
    check_rows("n", &n, k, 3)?;
    let kinds = material_kind.as_slice()?;
    let ps = flat("material_params", &material_params)?;
    let (wo, wi, nn) = (rows(&wo)?, rows(&wi)?, rows(&n)?);
    let mut out = Vec::with_capacity(3 * k);
    for i in 0..k {
        if !wo[i].is_finite() || !wi[i].is_finite() || !nn[i].is_finite() {
            return Err(PyValueError::new_err(format!("row {i}: wo, wi and n must be finite")));
        }
        let m = Material::from_params(kinds[i], &ps[i * MATERIAL_PARAMS..(i + 1) * MATERIAL_PARAMS])
            .map_err(|e| PyValueError::new_err(format!("row {i}: {e}")))?;
        out.extend_from_slice(&m.eval(wo[i], wi[i], nn[i]));
    }
    PyArray1::from_vec(py, out).reshape([k, 3])
}
