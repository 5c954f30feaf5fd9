//! `Lights`: the point lights of one render from numpy arrays, validated light by light
//! (a bad light is named by its index).
//!
//! `python/` layer 2 (see `layers.rs`): uses `arrays.rs`; the trees built over these lights
//! are in `tree.rs`, the integrators that evaluate them in `integrator.rs`.

use std::sync::Arc;

use numpy::{PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;

use crate::lights::{LightKind, LightSet, PointLight, Spot};
use crate::python::arrays::{check_len, check_rows, rows};
use crate::shading::{GROUP_DIRECT, GROUP_INDIRECT};
use crate::vec3::Vec3;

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
    /// touching (keyword, optional): (n,) bool, the light lies on geometry that is not its own:
    /// its shadow rays reach just past it, so that the geometry blocks it as in Cycles.
    #[new]
    #[pyo3(signature = (kind, position, normal, intensity, spot_cos_half, spot_smooth_inv, cast_shadow, *, group=None, touching=None))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        kind: PyReadonlyArray1<u8>, position: PyReadonlyArray2<f32>, normal: PyReadonlyArray2<f32>,
        intensity: PyReadonlyArray2<f32>, spot_cos_half: PyReadonlyArray1<f32>, spot_smooth_inv: PyReadonlyArray1<f32>,
        cast_shadow: PyReadonlyArray1<bool>, group: Option<PyReadonlyArray1<u8>>,
        touching: Option<PyReadonlyArray1<bool>>,
    ) -> PyResult<Self> {
        let n = kind.len();
        let touch: Vec<bool> = match touching {
            None => Vec::new(),
            Some(t) => {
                check_len("touching", &t, n)?;
                t.as_slice()?.to_vec()
            }
        };
        let groups = match group {
            None => Vec::new(),
            Some(g) => {
                check_len("group", &g, n)?;
                let g = g.as_slice()?.to_vec();
                if let Some(i) = g.iter().position(|&v| v > GROUP_INDIRECT) {
                    return Err(PyValueError::new_err(format!("light {i}: group must be 0 (direct) or 1 (indirect)")));
                }
                if g.iter().all(|&v| v == GROUP_DIRECT) {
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
                touching: !touch.is_empty() && touch[i],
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
        self.groups.iter().filter(|&&g| g == GROUP_INDIRECT).count()
    }

    /// Number of lights of a kind (0 omni, 1 oriented, 2 directional).
    fn count(&self, kind: u8) -> PyResult<usize> {
        let k = LightKind::from_u8(kind).ok_or_else(|| PyValueError::new_err("unknown kind"))?;
        Ok(self.inner.count(k))
    }
}
