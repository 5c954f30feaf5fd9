//! `Emitters` (the scene's emitters, `emitter.rs`) and `EmitterTree` (the light tree whose
//! leaves they are), for the stochastic lightcut and emitter-reference integrators.
//!
//! `python/` layer 2 (see `layers.rs`), beside `lights.rs`: validated numpy arrays in; the
//! tree is built in a `pool.rs` pool; `integrator.rs` makes the integrators.

use std::sync::Arc;

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyReadonlyArray3, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::emitter::{Emitter, EmitterSet, Shape, NO_TEXTURE};
use crate::environment::EnvMap;
use crate::light_tree::LightTree;
use crate::lights::Spot;
use crate::python::arrays::{check_len, check_rows, rows};
use crate::python::pool::Pool;
use crate::shading::{GROUP_DIRECT, GROUP_INDIRECT};
use crate::texture::{Extension, Interp, Texture};
use crate::vec3::Vec3;

/// Shape codes of `Emitters(shape=...)`.
pub const POINT: u8 = 0;
pub const SPHERE: u8 = 1;
pub const RECT: u8 = 2;
pub const ELLIPSE: u8 = 3;
pub const TRIANGLE: u8 = 4;
pub const SUN: u8 = 5;
pub const VPL: u8 = 7;
pub const SOFT_SPHERE: u8 = 8;

fn err(i: usize, msg: impl std::fmt::Display) -> PyErr {
    PyValueError::new_err(format!("emitter {i}: {msg}"))
}

/// The emitters of one render.
#[pyclass(module = "lightcuts_core", frozen)]
pub struct Emitters {
    pub(crate) set: Arc<EmitterSet>,
}

fn texture_of(i: usize, t: &Bound<'_, PyAny>) -> PyResult<Texture> {
    let (pixels, interp, ext, srgb): (PyReadonlyArray3<f32>, String, String, bool) = t
        .extract()
        .or_else(|_| t.extract().map(|(p, i, e): (PyReadonlyArray3<f32>, String, String)| (p, i, e, false)))
        .map_err(|_| {
            PyValueError::new_err(format!(
                "texture {i}: expected (pixels (h,w,3) float32, interpolation, extension[, srgb])"
            ))
        })?;
    let s = pixels.shape();
    if s[2] != 3 || s[0] == 0 || s[1] == 0 {
        return Err(PyValueError::new_err(format!("texture {i}: pixels must have shape (h, w, 3), got {s:?}")));
    }
    let flat =
        pixels.as_slice().map_err(|_| PyValueError::new_err(format!("texture {i}: pixels must be C-contiguous")))?;
    if let Some(v) = flat.iter().find(|v| !v.is_finite() || **v < 0.0) {
        return Err(PyValueError::new_err(format!("texture {i}: texels must be finite and >= 0, got {v}")));
    }
    let interpolation = match interp.as_str() {
        "Closest" => Interp::Closest,
        _ => Interp::Linear,
    };
    let extension = match ext.as_str() {
        "REPEAT" => Extension::Repeat,
        "EXTEND" => Extension::Extend,
        "CLIP" => Extension::Clip,
        "MIRROR" => Extension::Mirror,
        other => return Err(PyValueError::new_err(format!("texture {i}: unknown extension {other}"))),
    };
    Ok(Texture {
        width: s[1] as u32,
        height: s[0] as u32,
        pixels: flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
        interpolation,
        extension,
        srgb,
    })
}

#[pymethods]
impl Emitters {
    /// shape (n,) uint8: 0 point (radius 0), 1 sphere (`scalar` = radius; 8: with Blender's Soft
    /// Falloff, a disk of that radius facing the shading point), 2 rectangle (`p[0]`
    /// corner, `p[1]`, `p[2]` orthogonal edges), 3 ellipse (centre `position`, `p[1]`, `p[2]`
    /// orthogonal semi-axes), 4 triangle (`p` its vertices; `uv`, `texture`), 5 sun (`position`
    /// the unit direction towards it, `scalar` the cosine of its angular radius, 1 = one
    /// direction), 7 VPL. position (n,3); normal (n,3): emission normal of one-sided shapes
    /// and VPLs, spot axis of points and spheres; radiance (n,3): radiance, or intensity for
    /// points and VPLs, irradiance for suns; p (n,3,3); scalar (n,); spot_cos_half and
    /// spot_smooth_inv (n,) (-2 and 1: no cone); cast_shadow (n,) bool.
    /// Keywords: group (n,) uint8 (1 = indirect), touching (n,) bool, uv (n,3,2) float32,
    /// texture (n,) int32 (-1 = none) into `textures` [(pixels (h,w,3) float32, 'Linear' |
    /// 'Closest', 'REPEAT' | 'EXTEND' | 'CLIP' | 'MIRROR')], env (h,w,3) float32 radiance of
    /// an equirectangular world (row 0 = top) split into regions of `env_tile` pixels, turned
    /// about +Z by `env_azimuth` radians (a bake aligned with a rotated image's texels).
    #[new]
    #[pyo3(signature = (shape, position, normal, radiance, p, scalar, spot_cos_half, spot_smooth_inv, cast_shadow, *,
                        group=None, touching=None, uv=None, texture=None, textures=Vec::new(), env=None, env_tile=16,
                        env_azimuth=0.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        py: Python<'_>, shape: PyReadonlyArray1<u8>, position: PyReadonlyArray2<f32>, normal: PyReadonlyArray2<f32>,
        radiance: PyReadonlyArray2<f32>, p: PyReadonlyArray3<f32>, scalar: PyReadonlyArray1<f32>,
        spot_cos_half: PyReadonlyArray1<f32>, spot_smooth_inv: PyReadonlyArray1<f32>,
        cast_shadow: PyReadonlyArray1<bool>, group: Option<PyReadonlyArray1<u8>>,
        touching: Option<PyReadonlyArray1<bool>>, uv: Option<PyReadonlyArray3<f32>>,
        texture: Option<PyReadonlyArray1<i32>>, textures: Vec<Bound<'_, PyAny>>, env: Option<PyReadonlyArray3<f32>>,
        env_tile: u32, env_azimuth: f64,
    ) -> PyResult<Self> {
        let n = shape.len();
        check_rows("position", &position, n, 3)?;
        check_rows("normal", &normal, n, 3)?;
        check_rows("radiance", &radiance, n, 3)?;
        let ps = p.shape();
        if ps != [n, 3, 3] {
            return Err(PyValueError::new_err(format!("p must have shape ({n}, 3, 3), got {ps:?}")));
        }
        check_len("scalar", &scalar, n)?;
        check_len("spot_cos_half", &spot_cos_half, n)?;
        check_len("spot_smooth_inv", &spot_smooth_inv, n)?;
        check_len("cast_shadow", &cast_shadow, n)?;
        let kinds = shape.as_slice()?;
        let (pos, nrm, rad) = (rows(&position)?, rows(&normal)?, rows(&radiance)?);
        let pf = p.as_slice().map_err(|_| PyValueError::new_err("p must be C-contiguous float32"))?;
        let sc = scalar.as_slice()?;
        let (spc, sps, cs) = (spot_cos_half.as_slice()?, spot_smooth_inv.as_slice()?, cast_shadow.as_slice()?);
        let groups: Vec<u8> = match &group {
            None => Vec::new(),
            Some(g) => {
                check_len("group", g, n)?;
                g.as_slice()?.to_vec()
            }
        };
        let touch: Vec<bool> = match &touching {
            None => Vec::new(),
            Some(t) => {
                check_len("touching", t, n)?;
                t.as_slice()?.to_vec()
            }
        };
        let uvs: Vec<f32> = match &uv {
            None => Vec::new(),
            Some(u) => {
                if u.shape() != [n, 3, 2] {
                    return Err(PyValueError::new_err(format!("uv must have shape ({n}, 3, 2), got {:?}", u.shape())));
                }
                u.as_slice()?.to_vec()
            }
        };
        let tex: Vec<i32> = match &texture {
            None => Vec::new(),
            Some(t) => {
                check_len("texture", t, n)?;
                t.as_slice()?.to_vec()
            }
        };
        let textures: Vec<Texture> =
            textures.iter().enumerate().map(|(i, t)| texture_of(i, t)).collect::<PyResult<_>>()?;
        let mut emitters = Vec::with_capacity(n);
        for i in 0..n {
            let v = |k: usize| Vec3::new(pf[9 * i + 3 * k], pf[9 * i + 3 * k + 1], pf[9 * i + 3 * k + 2]);
            if !(pos[i].is_finite() && nrm[i].is_finite() && (0..3).all(|k| v(k).is_finite()) && sc[i].is_finite()) {
                return Err(err(i, "position, normal, p and scalar must be finite"));
            }
            let l = rad[i];
            if !(l.is_finite() && l.x >= 0.0 && l.y >= 0.0 && l.z >= 0.0) {
                return Err(err(i, format!("radiance must be finite and >= 0, got {:?}", l.to_array())));
            }
            if !spc[i].is_finite() || sps[i].is_nan() || sps[i] <= 0.0 {
                return Err(err(i, "invalid spot cone"));
            }
            let spot = Spot { cos_half: spc[i], smooth_inv: sps[i] };
            let normal = nrm[i].normalized();
            let needs_normal = matches!(kinds[i], RECT | ELLIPSE | TRIANGLE | VPL) || spot.is_spot();
            if needs_normal && normal == Vec3::ZERO {
                return Err(err(i, "a one-sided emitter, VPL or spot needs a non-zero normal"));
            }
            let mut position = pos[i];
            let shape = match kinds[i] {
                POINT => Shape::Point,
                SPHERE | SOFT_SPHERE => {
                    if sc[i].is_nan() || sc[i] <= 0.0 {
                        return Err(err(i, format!("sphere radius must be > 0, got {}", sc[i])));
                    }
                    Shape::Sphere { radius: sc[i], soft: kinds[i] == SOFT_SPHERE }
                }
                RECT => Shape::Rect { corner: v(0), ex: v(1), ey: v(2) },
                ELLIPSE => Shape::Ellipse { ax: v(1), ay: v(2) },
                TRIANGLE => {
                    let uv = if uvs.is_empty() {
                        [[0.0; 2]; 3]
                    } else {
                        let b = 6 * i;
                        [[uvs[b], uvs[b + 1]], [uvs[b + 2], uvs[b + 3]], [uvs[b + 4], uvs[b + 5]]]
                    };
                    let t = tex.get(i).copied().unwrap_or(-1);
                    if t >= 0 && t as usize >= textures.len() {
                        return Err(err(i, format!("texture {t} does not exist ({} given)", textures.len())));
                    }
                    let texture = if t < 0 { NO_TEXTURE } else { t as u32 };
                    Shape::Triangle { a: v(0), b: v(1), c: v(2), uv, texture }
                }
                SUN => {
                    position = position.normalized();
                    if position == Vec3::ZERO {
                        return Err(err(i, "sun with zero direction"));
                    }
                    Shape::Sun { cos_half: sc[i].clamp(-1.0, 1.0) }
                }
                VPL => Shape::Vpl,
                k => return Err(err(i, format!("unknown shape {k}"))),
            };
            if let Some(&g) = groups.get(i) {
                if g > GROUP_INDIRECT {
                    return Err(err(i, "group must be 0 (direct) or 1 (indirect)"));
                }
            }
            emitters.push(Emitter {
                shape,
                position,
                normal,
                radiance: l.to_array(),
                spot,
                cast_shadow: cs[i],
                touching: touch.get(i).copied().unwrap_or(false),
            });
        }
        let mut set = EmitterSet { emitters, groups, textures, env: None, env_regions: Vec::new() };
        if let Some(e) = env {
            let s = e.shape();
            if s[2] != 3 || s[0] == 0 || s[1] == 0 {
                return Err(PyValueError::new_err(format!("env must have shape (h, w, 3), got {s:?}")));
            }
            let flat = e.as_slice().map_err(|_| PyValueError::new_err("env must be C-contiguous float32"))?;
            if let Some(v) = flat.iter().find(|v| !v.is_finite() || **v < 0.0) {
                return Err(PyValueError::new_err(format!("env: radiance must be finite and >= 0, got {v}")));
            }
            let px: Vec<[f32; 3]> = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
            let (w, h) = (s[1] as u32, s[0] as u32);
            let map = py
                .detach(|| EnvMap::new(w, h, px).and_then(|m| m.with_azimuth(env_azimuth)))
                .map_err(|e| PyValueError::new_err(format!("env: {e}")))?;
            set.env_regions = map.regions(env_tile.max(1));
            set.env = Some(map);
            if !set.groups.is_empty() {
                set.groups.extend(std::iter::repeat_n(GROUP_DIRECT, set.env_regions.len()));
            }
            for (k, r) in set.env_regions.iter().enumerate() {
                set.emitters.push(Emitter {
                    shape: Shape::Env { region: k as u32 },
                    position: r.axis,
                    normal: Vec3::ZERO,
                    radiance: r.irradiance,
                    spot: Spot::NONE,
                    cast_shadow: true,
                    touching: false,
                });
            }
        }
        Ok(Emitters { set: Arc::new(set) })
    }

    fn __len__(&self) -> usize {
        self.set.emitters.len()
    }

    /// Regions of the environment map among the emitters (appended after the given ones).
    #[getter]
    fn env_region_count(&self) -> usize {
        self.set.env_regions.len()
    }

    /// Emitters with an extent (not a point, a VPL or a sun of angle 0): what a direction drawn
    /// from a material can meet, so what BSDF and cosine samples are taken for.
    #[getter]
    fn extended_count(&self) -> usize {
        self.set.emitters.iter().filter(|e| !e.is_delta()).count()
    }
}

/// The light tree over emitters: one tree per (group, kind) present, built on `threads`
/// threads (0 = all cores), the same tree for any thread count.
#[pyclass(module = "lightcuts_core", frozen)]
pub struct EmitterTree {
    pub(crate) set: Arc<EmitterSet>,
    pub(crate) tree: Arc<LightTree>,
    #[pyo3(get)]
    build_seconds: f64,
}

#[pymethods]
impl EmitterTree {
    #[new]
    #[pyo3(signature = (emitters, *, seed, threads=0))]
    fn new(py: Python<'_>, emitters: &Emitters, seed: u64, threads: i64) -> PyResult<Self> {
        let pool = Pool::get(threads)?;
        let set = emitters.set.clone();
        let (tree, secs) = py.detach(|| {
            pool.install(|| {
                let t = std::time::Instant::now();
                let leaves: Vec<_> = set.emitters.iter().map(|e| e.leaf(&set)).collect();
                let tree = LightTree::build_leaves(&leaves, &set.groups, seed);
                (tree, t.elapsed().as_secs_f64())
            })
        });
        Ok(EmitterTree { set, tree: Arc::new(tree), build_seconds: secs })
    }

    #[getter]
    fn node_count(&self) -> usize {
        self.tree.nodes.len()
    }

    #[getter]
    fn tree_count(&self) -> usize {
        self.tree.roots.len()
    }

    /// Bytes of the tree and the emitters, per emitter.
    #[getter]
    fn bytes_per_light(&self) -> f64 {
        let n = self.set.emitters.len().max(1);
        (self.tree.memory_bytes() + self.set.emitters.len() * std::mem::size_of::<Emitter>()) as f64 / n as f64
    }
}
