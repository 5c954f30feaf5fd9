//! The cluster error bounds of the lightcut, `M_ub G_ub` with V_ub = 1 (Walter et al. 2005,
//! section 4.1): the upper bound, over every light a cluster may hold, of the material term
//! times the geometric term at one shading point, without the cluster's intensity.
//!
//! Each bound clamps exactly as the estimate it bounds (`shading::geometry`, the material
//! clamp of `shading::clamp_material`), so it is never below what is estimated.
//!
//! Layer 6 (see `lib.rs`): the box and cone bounds come from `geometry.rs`, the glossy
//! material bounds from `brdf.rs`, the parameters and points from `shading.rs`; the
//! integrators (`cut.rs`, `reconstruction.rs`) multiply these by the cluster intensity.

use std::f64::consts::FRAC_1_PI;

use crate::brdf::Bsdf;
use crate::geometry::{
    cone_cos_bound, cos_bound_box_frame, cos_bound_box_unit, frame, spot_bound, Aabb, Cone, BOX_SLACK, REL_SLACK,
};
use crate::lights::LightKind;
use crate::shading::{ShadingParams, ShadingPoint};
use crate::vec3::{DVec3, Vec3};

/// `1 / max(d_min, min_distance)^2`, d_min the distance from `p` to the box, clamped
/// exactly as `shading::geometry` clamps the estimate (so the bound is >= every term).
pub fn inverse_square_bound(bbox: &Aabb, p: Vec3, params: &ShadingParams) -> f64 {
    let d = bbox.distance(p) * (1.0 - 4.0 * BOX_SLACK);
    let dc = d.max(params.min_distance as f64 * (1.0 - 4.0 * BOX_SLACK));
    (1.0 / (dc * dc)) * (1.0 + REL_SLACK)
}

/// A bound of the emitter's directional term over the light-to-point vectors (spot
/// cone or emitter cosine) times the inverse-square bound; the inverse square is not
/// computed when the term is 0.
#[inline]
fn emitter_bound(
    term: fn(&Cone, DVec3, DVec3) -> f64, bbox: &Aabb, cone: &Cone, p: Vec3, params: &ShadingParams,
) -> f64 {
    let (lo, hi) = bbox.vectors_to(p);
    let t = term(cone, lo, hi);
    if t == 0.0 {
        return 0.0;
    }
    t * inverse_square_bound(bbox, p, params)
}

/// Omni G bound: inverse square times the spot term (`cone` = union of the spot cones).
pub fn geometric_bound_omni(bbox: &Aabb, cone: &Cone, p: Vec3, params: &ShadingParams) -> f64 {
    emitter_bound(spot_bound, bbox, cone, p, params)
}

/// Oriented G bound: max emitter cosine over the normal cone and the box, over d_min^2.
pub fn geometric_bound_oriented(bbox: &Aabb, cone: &Cone, p: Vec3, params: &ShadingParams) -> f64 {
    emitter_bound(cone_cos_bound, bbox, cone, p, params)
}

/// Directional G: lights at infinity, G = 1.
#[inline]
pub fn geometric_bound_directional() -> f64 {
    1.0
}

/// The G bound of a cluster of `kind`.
#[inline]
fn geometric_bound(kind: LightKind, bbox: &Aabb, cone: &Cone, p: Vec3, params: &ShadingParams) -> f64 {
    match kind {
        LightKind::Omni => geometric_bound_omni(bbox, cone, p, params),
        LightKind::Oriented => geometric_bound_oriented(bbox, cone, p, params),
        LightKind::Directional => geometric_bound_directional(),
    }
}

/// Where the material bound looks from: the point for lights at a position, nowhere for
/// directional clusters (their box already holds directions).
#[inline]
fn seen_from(kind: LightKind, p: Vec3) -> Option<Vec3> {
    match kind {
        LightKind::Directional => None,
        _ => Some(p),
    }
}

/// Diffuse material bound without the albedo: `cos_ub(normal, x - p) / pi` over the
/// cluster box (for directional clusters the box is already over directions: pass
/// `p = None`).
pub fn material_bound_diffuse(normal: Vec3, bbox: &Aabb, p: Option<Vec3>) -> f64 {
    let (lo, hi) = bbox.vectors_from(p);
    cos_bound_box_unit(DVec3::from(normal).normalized_recip(), lo, hi) * FRAC_1_PI
}

/// Per-shading-point constants of the bounds: the frame of the (normalised) shading
/// normal, computed once per point instead of once per cluster bound. The bounds computed
/// with it are bit-identical to those computed from the `ShadingPoint` alone.
#[derive(Clone, Copy, Debug)]
pub struct PointFrame {
    position: Vec3,
    /// Unit normal in f64 and its frame; `zero`: the normal is the zero vector.
    n: DVec3,
    t: DVec3,
    b: DVec3,
    zero: bool,
}

impl PointFrame {
    #[inline]
    pub fn new(sp: &ShadingPoint) -> PointFrame {
        let n = DVec3::from(sp.normal).normalized_recip();
        let zero = n.dot(n) == 0.0;
        let (t, b) = if zero { (DVec3::ZERO, DVec3::ZERO) } else { frame(n) };
        PointFrame { position: sp.position, n, t, b, zero }
    }

    /// The unit shading normal in f64, `None` for a zero normal.
    #[inline]
    pub(crate) fn normal(&self) -> Option<DVec3> {
        if self.zero {
            None
        } else {
            Some(self.n)
        }
    }

    /// `material_bound_diffuse(normal, bbox, p)` with the point's normal.
    #[inline]
    fn material_bound_diffuse(&self, bbox: &Aabb, p: Option<Vec3>) -> f64 {
        if self.zero {
            return 0.0;
        }
        let (lo, hi) = bbox.vectors_from(p);
        cos_bound_box_frame(self.t, self.b, self.n, lo, hi) * FRAC_1_PI
    }
}

/// `M_ub * G_ub` of a cluster for a diffuse point, without albedo and intensity: the
/// error bound of a cluster is this times `sum_c albedo_c * I_c` (V_ub = 1).
/// The material bound is tested first, so a cluster behind the surface never
/// multiplies 0 by a huge G (0 * inf = NaN when min_distance is tiny).
pub fn cluster_bound(kind: LightKind, bbox: &Aabb, cone: &Cone, sp: &ShadingPoint, params: &ShadingParams) -> f64 {
    cluster_bound_at(kind, bbox, cone, &PointFrame::new(sp), params)
}

/// A product of bounds, `f64::MAX` instead of an overflow to infinity.
#[inline]
fn finite_or_max(v: f64) -> f64 {
    if v.is_finite() {
        v
    } else {
        f64::MAX
    }
}

/// `cluster_bound` with the point's constants precomputed (`PointFrame::new(sp)`): the
/// same value, bit for bit.
#[inline]
pub fn cluster_bound_at(kind: LightKind, bbox: &Aabb, cone: &Cone, pf: &PointFrame, params: &ShadingParams) -> f64 {
    let p = pf.position;
    let m = pf.material_bound_diffuse(bbox, seen_from(kind, p));
    if m == 0.0 {
        return 0.0;
    }
    let g = geometric_bound(kind, bbox, cone, p, params);
    if g == 0.0 {
        return 0.0;
    }
    finite_or_max(m * g)
}

/// Per-channel `M_ub * G_ub` of a cluster for a point with a prepared material (any
/// kind); the error bound is `sum_c this_c * I_c`. The material bound is tested first.
pub fn cluster_bound_bsdf(
    kind: LightKind, bbox: &Aabb, cone: &Cone, sp: &ShadingPoint, bsdf: &Bsdf, params: &ShadingParams,
) -> [f64; 3] {
    let p = sp.position;
    let m = bsdf.bound_box(bbox, seen_from(kind, p));
    // The estimate clamps M at max_material, so max(min(M, k)) = min(max M, k) bounds it.
    let k = params.max_material as f64;
    let m = m.map(|v| v.min(k));
    if m.iter().all(|&v| v <= 0.0) {
        return [0.0; 3];
    }
    let g = geometric_bound(kind, bbox, cone, p, params);
    if g == 0.0 {
        return [0.0; 3];
    }
    m.map(|v| finite_or_max(v * g))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn material_bound_is_tested_before_a_huge_geometric_bound() {
        // Light cluster behind the surface, point inside its box, tiny min_distance:
        // G is ~1e80; the result must be exactly 0, not NaN or inf.
        let params = ShadingParams { min_distance: 1e-40, ..ShadingParams::default() };
        let bbox = Aabb { min: Vec3::new(-1.0, -1.0, -2.0), max: Vec3::new(1.0, 1.0, -1e-3) };
        let sp = ShadingPoint::new(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, 1.0), [1.0; 3]);
        assert_eq!(cluster_bound(LightKind::Omni, &bbox, &Cone::FULL, &sp, &params), 0.0);
        // Inside the box: finite, and at least 1/(pi min_distance^2) in f64.
        let bbox = Aabb { min: Vec3::new(-1.0, -1.0, -1.0), max: Vec3::new(1.0, 1.0, 1.0) };
        let b = cluster_bound(LightKind::Oriented, &bbox, &Cone::direction(Vec3::new(0.0, 0.0, -1.0)), &sp, &params);
        assert!(b.is_finite() && b >= 1.0 / (PI * 1e-80));
    }
}
