//! PyO3 bindings: numpy arrays in, numpy arrays out. Every entry point validates
//! shapes and values and raises ValueError with a useful message instead of panicking.

use std::sync::Arc;

use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;

use crate::brdf::{Bsdf, Material, MATERIAL_PARAMS};
use crate::cut::LightcutIntegrator;
use crate::light_tree::LightTree;
use crate::lights::{LightKind, LightSet, PointLight, Spot};
use crate::reference::ReferenceIntegrator;
use crate::shading::{ShadingParams, ShadingPoint};
use crate::vec3::Vec3;
use crate::wavefront::Integrator as IntegratorTrait;

fn check_rows(name: &str, a: &PyReadonlyArray2<f32>, n: usize, cols: usize) -> PyResult<()> {
    let s = a.shape();
    if s[0] != n || s[1] != cols {
        return Err(PyValueError::new_err(format!("{name} must have shape ({n}, {cols}), got ({}, {})", s[0], s[1])));
    }
    Ok(())
}

fn check_len<T: numpy::Element>(name: &str, a: &PyReadonlyArray1<T>, n: usize) -> PyResult<()> {
    if a.len() != n {
        return Err(PyValueError::new_err(format!("{name} must have length {n}, got {}", a.len())));
    }
    Ok(())
}

fn rows(a: &PyReadonlyArray2<f32>) -> PyResult<Vec<Vec3>> {
    let s = a.as_slice().map_err(|_| PyValueError::new_err("arrays must be C-contiguous float32"))?;
    Ok(s.chunks_exact(3).map(Vec3::from_slice).collect())
}

/// The point lights of one render.
#[pyclass(module = "lightcuts_core", frozen)]
pub struct Lights {
    pub(crate) inner: Arc<LightSet>,
    /// Group per light (0 direct, 1 indirect = VPLs); empty = all direct.
    pub(crate) groups: Arc<Vec<u8>>,
}

#[pymethods]
impl Lights {
    /// kind: uint8 (0 omni, 1 oriented, 2 directional); position: (n,3) position or unit
    /// direction towards a directional light; normal: (n,3) emission normal or spot axis;
    /// intensity: (n,3) W/sr (irradiance W/m^2 for directional); spot_cos_half and
    /// spot_smooth_inv: Cycles' spot cone (-2 and 1 for no cone); cast_shadow: bool.
    /// group (keyword, optional): (n,) uint8, 0 direct, 1 indirect (VPLs: own trees, the
    /// `vpl_clamp_distance` of the integrators, the `indirect()` part of the result).
    #[new]
    #[pyo3(signature = (kind, position, normal, intensity, spot_cos_half, spot_smooth_inv, cast_shadow, *, group=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        kind: PyReadonlyArray1<u8>,
        position: PyReadonlyArray2<f32>,
        normal: PyReadonlyArray2<f32>,
        intensity: PyReadonlyArray2<f32>,
        spot_cos_half: PyReadonlyArray1<f32>,
        spot_smooth_inv: PyReadonlyArray1<f32>,
        cast_shadow: PyReadonlyArray1<bool>,
        group: Option<PyReadonlyArray1<u8>>,
    ) -> PyResult<Self> {
        let n = kind.len();
        let groups = match group {
            None => Vec::new(),
            Some(g) => {
                check_len("group", &g, n)?;
                let g = g.as_slice()?.to_vec();
                if let Some(i) = g.iter().position(|&v| v > crate::shading::GROUP_INDIRECT) {
                    return Err(PyValueError::new_err(format!("light {i}: group must be 0 (direct) or 1 (indirect)")));
                }
                if g.iter().all(|&v| v == crate::shading::GROUP_DIRECT) {
                    Vec::new()
                } else {
                    g
                }
            }
        };
        check_rows("position", &position, n, 3)?;
        check_rows("normal", &normal, n, 3)?;
        check_rows("intensity", &intensity, n, 3)?;
        check_len("spot_cos_half", &spot_cos_half, n)?;
        check_len("spot_smooth_inv", &spot_smooth_inv, n)?;
        check_len("cast_shadow", &cast_shadow, n)?;
        let kinds = kind.as_slice()?;
        let pos = rows(&position)?;
        let nrm = rows(&normal)?;
        let inten = rows(&intensity)?;
        let sc = spot_cos_half.as_slice()?;
        let ss = spot_smooth_inv.as_slice()?;
        let cs = cast_shadow.as_slice()?;
        let mut lights = Vec::with_capacity(n);
        for i in 0..n {
            let k = LightKind::from_u8(kinds[i])
                .ok_or_else(|| PyValueError::new_err(format!("light {i}: unknown kind {}", kinds[i])))?;
            let it = inten[i];
            if !it.is_finite() || it.x < 0.0 || it.y < 0.0 || it.z < 0.0 {
                return Err(PyValueError::new_err(format!(
                    "light {i}: intensity must be finite and non-negative, got {:?}",
                    it.to_array()
                )));
            }
            if !pos[i].is_finite() || !nrm[i].is_finite() {
                return Err(PyValueError::new_err(format!("light {i}: position and normal must be finite")));
            }
            let (p, nn) = match k {
                LightKind::Directional => {
                    let d = pos[i].normalized();
                    if d == Vec3::ZERO {
                        return Err(PyValueError::new_err(format!("light {i}: directional light with zero direction")));
                    }
                    (d, nrm[i].normalized())
                }
                _ => (pos[i], nrm[i].normalized()),
            };
            if (k == LightKind::Oriented || sc[i] > -1.5) && nn == Vec3::ZERO {
                return Err(PyValueError::new_err(format!(
                    "light {i}: oriented or spot light needs a non-zero normal"
                )));
            }
            if !sc[i].is_finite() || ss[i].is_nan() || ss[i] <= 0.0 {
                return Err(PyValueError::new_err(format!("light {i}: invalid spot cone")));
            }
            lights.push(PointLight {
                kind: k,
                position: p,
                normal: nn,
                intensity: it.to_array(),
                spot: Spot { cos_half: sc[i], smooth_inv: ss[i] },
                cast_shadow: cs[i],
            });
        }
        Ok(Lights { inner: Arc::new(LightSet { lights }), groups: Arc::new(groups) })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Number of lights of the indirect group (VPLs).
    #[getter]
    fn indirect_count(&self) -> usize {
        self.groups.iter().filter(|&&g| g == crate::shading::GROUP_INDIRECT).count()
    }

    /// Number of lights of a kind (0 omni, 1 oriented, 2 directional).
    fn count(&self, kind: u8) -> PyResult<usize> {
        let k = LightKind::from_u8(kind).ok_or_else(|| PyValueError::new_err("unknown kind"))?;
        Ok(self.inner.count(k))
    }
}

pub(crate) fn shading_points(
    position: &PyReadonlyArray2<f32>,
    normal: &PyReadonlyArray2<f32>,
    geom_normal: &PyReadonlyArray2<f32>,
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
        out.push(ShadingPoint {
            position: p[i],
            normal: if s == Vec3::ZERO { g } else { s },
            geom_normal: g,
            albedo: [a[i].x.max(0.0), a[i].y.max(0.0), a[i].z.max(0.0)],
        });
    }
    Ok(out)
}

/// Per-point materials from the optional keyword arrays. `None` when no material array
/// is given (every point diffuse with `albedo`, the original path).
///
/// `view` (n,3) float32: unit vector from the point towards the eye; `material_kind` (n,)
/// uint8; `material_params` (n, 11) float32, columns per kind:
///   0 diffuse:    (ignored: the `albedo` array is the reflectance)
///   1 principled: base_color r g b, metallic, roughness, specular_ior_level, ior,
///                 specular_tint r g b, multiscatter (0 = GGX, else Multiscatter GGX)
///   2 glossy:     color r g b, roughness, multiscatter, (unused)
///   3 phong:      kd r g b, ks r g b, exponent, (unused)
///   4 ward:       kd r g b, ks r g b, alpha, (unused)
/// Roughness is clamped to [1e-3, 1], metallic to [0, 1], tints to [0, 1]; NaN anywhere
/// raises ValueError.
pub(crate) fn materials(
    pts: &[ShadingPoint],
    view: Option<PyReadonlyArray2<f32>>,
    material_kind: Option<PyReadonlyArray1<u8>>,
    material_params: Option<PyReadonlyArray2<f32>>,
) -> PyResult<Option<Vec<Bsdf>>> {
    let n = pts.len();
    let (view, kind, prm) = match (view, material_kind, material_params) {
        (None, None, None) => return Ok(None),
        (Some(v), Some(k), Some(p)) => (v, k, p),
        _ => {
            return Err(PyValueError::new_err(
                "view, material_kind and material_params must be given together (or none of them)",
            ))
        }
    };
    check_rows("view", &view, n, 3)?;
    check_len("material_kind", &kind, n)?;
    check_rows("material_params", &prm, n, MATERIAL_PARAMS)?;
    let wo = rows(&view)?;
    let kinds = kind.as_slice()?;
    let ps = prm.as_slice().map_err(|_| PyValueError::new_err("material_params must be C-contiguous float32"))?;
    let mut out = Vec::with_capacity(n);
    for i in 0..n {
        let row = &ps[i * MATERIAL_PARAMS..(i + 1) * MATERIAL_PARAMS];
        let m = if kinds[i] == crate::brdf::kind::DIFFUSE {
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

/// `M = f(wo, wi) cos(n, wi)` per row, (n,3) float32: the material term the integrators use.
/// `material_kind` (n,) uint8 and `material_params` (n,11) float32 as in
/// `Integrator.reference` (kind 0 reads its albedo from columns 0..2); `wo`, `wi`, `n`
/// (n,3) float32 (normalised here).
#[pyfunction]
pub fn eval_brdf<'py>(
    py: Python<'py>,
    material_kind: PyReadonlyArray1<u8>,
    material_params: PyReadonlyArray2<f32>,
    wo: PyReadonlyArray2<f32>,
    wi: PyReadonlyArray2<f32>,
    n: PyReadonlyArray2<f32>,
) -> PyResult<Bound<'py, PyArray2<f32>>> {
    let k = material_kind.len();
    check_rows("material_params", &material_params, k, MATERIAL_PARAMS)?;
    check_rows("wo", &wo, k, 3)?;
    check_rows("wi", &wi, k, 3)?;
    check_rows("n", &n, k, 3)?;
    let kinds = material_kind.as_slice()?;
    let ps = material_params
        .as_slice()
        .map_err(|_| PyValueError::new_err("material_params must be C-contiguous float32"))?;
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
    Ok(PyArray1::from_vec(py, out).reshape([k, 3])?)
}

/// `params` plus the VPL clamps: distance (`ShadingParams::vpl_min_distance`) and the
/// glossy material term (`ShadingParams::vpl_max_material`, 0 = off).
pub(crate) fn params_with_clamp(
    min_distance: f32,
    ray_epsilon: f32,
    far: f32,
    vpl_clamp_distance: f32,
    vpl_glossy_clamp: f32,
) -> PyResult<ShadingParams> {
    if !(vpl_clamp_distance >= 0.0 && vpl_clamp_distance.is_finite()) {
        return Err(PyValueError::new_err("vpl_clamp_distance must be finite and >= 0"));
    }
    if !(vpl_glossy_clamp == 0.0 || vpl_glossy_clamp >= crate::shading::INV_PI) {
        return Err(PyValueError::new_err(format!(
            "vpl_glossy_clamp must be 0 (off) or at least 1/pi (a white diffuse surface's material term), got {vpl_glossy_clamp}"
        )));
    }
    let p = params(min_distance, ray_epsilon, far)?;
    let vpl_max_material = if vpl_glossy_clamp == 0.0 { f32::INFINITY } else { vpl_glossy_clamp };
    Ok(ShadingParams { vpl_min_distance: vpl_clamp_distance, vpl_max_material, ..p })
}

pub(crate) fn params(min_distance: f32, ray_epsilon: f32, far: f32) -> PyResult<ShadingParams> {
    if !(min_distance > 0.0 && min_distance.is_finite()) {
        return Err(PyValueError::new_err("min_distance must be positive and finite"));
    }
    if !(ray_epsilon >= 0.0 && ray_epsilon.is_finite()) || !(far > 0.0) {
        return Err(PyValueError::new_err("ray_epsilon must be >= 0 and far > 0"));
    }
    Ok(ShadingParams { min_distance, ray_epsilon, far, ..ShadingParams::default() })
}

/// A wavefront integrator: `next_rays` hands out shadow rays, `set_visibility` takes
/// the answers, `result` gives the per-point passes.
#[pyclass(module = "lightcuts_core")]
pub struct Integrator {
    inner: Box<dyn IntegratorTrait + Send + Sync>,
    /// Rays handed out and not yet answered.
    in_flight: usize,
}

#[pymethods]
impl Integrator {
    /// The exact sum over every light with one shadow ray each.
    ///
    /// Optional materials (all three or none; default: diffuse with `albedo`):
    /// `view` (n,3) float32, unit vector from the point towards the eye;
    /// `material_kind` (n,) uint8: 0 diffuse (uses `albedo`), 1 principled, 2 glossy,
    /// 3 phong, 4 ward; `material_params` (n,11) float32, columns per kind:
    /// principled: base_color rgb, metallic, roughness, specular_ior_level, ior,
    /// specular_tint rgb, multiscatter (0 GGX / 1 Multiscatter GGX);
    /// glossy: color rgb, roughness, multiscatter; phong: kd rgb, ks rgb, exponent;
    /// ward: kd rgb, ks rgb, alpha; unused columns are ignored. Roughness is clamped to
    /// [1e-3, 1]; NaN raises ValueError.
    #[staticmethod]
    #[pyo3(signature = (lights, position, normal, geom_normal, albedo, min_distance=1e-4, ray_epsilon=1e-5, far=1e7, *, view=None, material_kind=None, material_params=None, vpl_clamp_distance=0.0, vpl_glossy_clamp=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn reference(
        lights: &Lights,
        position: PyReadonlyArray2<f32>,
        normal: PyReadonlyArray2<f32>,
        geom_normal: PyReadonlyArray2<f32>,
        albedo: PyReadonlyArray2<f32>,
        min_distance: f32,
        ray_epsilon: f32,
        far: f32,
        view: Option<PyReadonlyArray2<f32>>,
        material_kind: Option<PyReadonlyArray1<u8>>,
        material_params: Option<PyReadonlyArray2<f32>>,
        vpl_clamp_distance: f32,
        vpl_glossy_clamp: f32,
    ) -> PyResult<Self> {
        let pts = shading_points(&position, &normal, &geom_normal, &albedo)?;
        let p = params_with_clamp(min_distance, ray_epsilon, far, vpl_clamp_distance, vpl_glossy_clamp)?;
        let mats = materials(&pts, view, material_kind, material_params)?;
        let mut integ = ReferenceIntegrator::new(lights.inner.clone(), pts, p).with_groups(lights.groups.clone());
        if let Some(m) = mats {
            integ = integ.with_materials(m);
        }
        Ok(Integrator { inner: Box::new(integ), in_flight: 0 })
    }

    /// Lightcuts (Walter et al. 2005) over a prebuilt `LightTree`: refines a cut per point
    /// until every cluster's error bound is below `error_ratio` times the point's
    /// estimate or the cut has `max_cut_size` nodes. `error_ratio=0` with a huge
    /// `max_cut_size` is the exact sum. `view`, `material_kind`, `material_params`: as
    /// in `reference` (estimates use the material, error bounds its conservative bound,
    /// the error criterion stays the sum of RGB).
    #[staticmethod]
    #[pyo3(signature = (tree, position, normal, geom_normal, albedo, error_ratio=0.02, max_cut_size=1000, min_distance=1e-4, ray_epsilon=1e-5, far=1e7, *, view=None, material_kind=None, material_params=None, vpl_clamp_distance=0.0, vpl_glossy_clamp=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn lightcuts(
        py: Python<'_>,
        tree: &LightTreePy,
        position: PyReadonlyArray2<f32>,
        normal: PyReadonlyArray2<f32>,
        geom_normal: PyReadonlyArray2<f32>,
        albedo: PyReadonlyArray2<f32>,
        error_ratio: f32,
        max_cut_size: i64,
        min_distance: f32,
        ray_epsilon: f32,
        far: f32,
        view: Option<PyReadonlyArray2<f32>>,
        material_kind: Option<PyReadonlyArray1<u8>>,
        material_params: Option<PyReadonlyArray2<f32>>,
        vpl_clamp_distance: f32,
        vpl_glossy_clamp: f32,
    ) -> PyResult<Self> {
        if !(error_ratio >= 0.0 && error_ratio.is_finite()) {
            return Err(PyValueError::new_err(format!("error_ratio must be finite and >= 0, got {error_ratio}")));
        }
        if max_cut_size < 1 {
            return Err(PyValueError::new_err(format!("max_cut_size must be >= 1, got {max_cut_size}")));
        }
        let pts = shading_points(&position, &normal, &geom_normal, &albedo)?;
        let p = params_with_clamp(min_distance, ray_epsilon, far, vpl_clamp_distance, vpl_glossy_clamp)?;
        let mats = materials(&pts, view, material_kind, material_params)?;
        let max_cut = max_cut_size.min(u32::MAX as i64) as u32;
        let (ls, tr) = (tree.lights.clone(), tree.tree.clone());
        let integ = py.detach(|| {
            let i = LightcutIntegrator::new(ls, tr, pts, p, error_ratio, max_cut);
            match mats {
                Some(m) => i.with_materials(m),
                None => i,
            }
        });
        Ok(Integrator { inner: Box::new(integ), in_flight: 0 })
    }

    /// The next batch `(origins (n,3), directions (n,3), tfar (n,))` as float32, or
    /// None when finished. The GIL is released while the core works.
    fn next_rays<'py>(
        &mut self,
        py: Python<'py>,
        max_rays: usize,
    ) -> PyResult<Option<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>)>> {
        if self.in_flight > 0 {
            return Err(PyRuntimeError::new_err("set_visibility must answer the previous batch first"));
        }
        let inner = &mut self.inner;
        let batch = py.detach(|| inner.next_rays(max_rays.max(1)));
        let Some(b) = batch else { return Ok(None) };
        let n = b.len();
        self.in_flight = n;
        let o = PyArray1::from_vec(py, b.origins).reshape([n, 3])?;
        let d = PyArray1::from_vec(py, b.directions).reshape([n, 3])?;
        let t = PyArray1::from_vec(py, b.tfar);
        Ok(Some((o, d, t)))
    }

    /// One flag per ray of the last batch: True = unoccluded.
    fn set_visibility(&mut self, py: Python<'_>, unoccluded: PyReadonlyArray1<bool>) -> PyResult<()> {
        let v = unoccluded.as_slice()?.to_vec();
        let inner = &mut self.inner;
        py.detach(|| inner.set_visibility(&v)).map_err(PyValueError::new_err)?;
        self.in_flight = 0;
        Ok(())
    }

    fn progress(&self) -> f64 {
        self.inner.progress()
    }

    /// The directional-light (environment) part of the radiance, (n,3) float32.
    fn environment<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let e = &self.inner.estimate().environment;
        let flat: Vec<f32> = e.iter().flat_map(|c| c.iter().copied()).collect();
        Ok(PyArray1::from_vec(py, flat).reshape([e.len(), 3])?)
    }

    /// The indirect (VPL, instant radiosity) part of the radiance, (n,3) float32; disjoint
    /// from `environment()`.
    fn indirect<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let e = &self.inner.estimate().indirect;
        let flat: Vec<f32> = e.iter().flat_map(|c| c.iter().copied()).collect();
        Ok(PyArray1::from_vec(py, flat).reshape([e.len(), 3])?)
    }

    /// `(radiance (n,3) float32, shadow_rays (n,) uint32, lights_evaluated (n,) uint32, cut_size (n,) uint32)`.
    fn result<'py>(
        &self,
        py: Python<'py>,
    ) -> PyResult<(
        Bound<'py, PyArray2<f32>>,
        Bound<'py, PyArray1<u32>>,
        Bound<'py, PyArray1<u32>>,
        Bound<'py, PyArray1<u32>>,
    )> {
        let e = self.inner.estimate();
        let n = e.radiance.len();
        let flat: Vec<f32> = e.radiance.iter().flat_map(|c| c.iter().copied()).collect();
        Ok((
            PyArray1::from_vec(py, flat).reshape([n, 3])?,
            PyArray1::from_slice(py, &e.shadow_rays),
            PyArray1::from_slice(py, &e.lights_evaluated),
            PyArray1::from_slice(py, &e.cut_size),
        ))
    }
}

/// The light trees of one render (one per light kind present), built once and shared
/// by every integrator of the render. The GIL is released while building.
#[pyclass(name = "LightTree", module = "lightcuts_core", frozen)]
pub struct LightTreePy {
    lights: Arc<LightSet>,
    tree: Arc<LightTree>,
    #[pyo3(get)]
    build_seconds: f64,
}

#[pymethods]
impl LightTreePy {
    #[new]
    #[pyo3(signature = (lights, seed=0))]
    fn new(py: Python<'_>, lights: &Lights, seed: u64) -> Self {
        let ls = lights.inner.clone();
        let groups = lights.groups.clone();
        let (tree, secs) = py.detach(|| {
            let t = std::time::Instant::now();
            let tree = LightTree::build_grouped(&ls, &groups, seed);
            (tree, t.elapsed().as_secs_f64())
        });
        LightTreePy { lights: ls, tree: Arc::new(tree), build_seconds: secs }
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
        self.tree
            .roots
            .iter()
            .filter(|&&r| self.tree.group(self.tree.nodes[r as usize].rep) == crate::shading::GROUP_INDIRECT)
            .count()
    }
}

#[pymodule]
fn lightcuts_core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Lights>()?;
    m.add_class::<Integrator>()?;
    m.add_class::<LightTreePy>()?;
    m.add_function(wrap_pyfunction!(eval_brdf, m)?)?;
    crate::reconstruction::py::register(m)?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

impl LightTreePy {
    /// The light set and tree, shared with other integrators (reconstruction cuts).
    pub(crate) fn shared(&self) -> (Arc<LightSet>, Arc<LightTree>) {
        (self.lights.clone(), self.tree.clone())
    }
}
