//! The illumination equation of the seed, `sum_i M_i G_i V_i I_i`, for one point light
//! at one shading point: the shading points and their materials (`Receivers`), the
//! numerical settings per light group, the term `M G` of one light and its shadow ray.
//! Every integrator evaluates a light through `unshadowed_term` and `estimate`, so that a
//! light's estimate is bit-identical whichever integrator computes it.
//!
//! Layer 5 (see `lib.rs`): uses `vec3`, `lights` and `brdf`; the bounds of these terms
//! are in `bounds.rs`, the integrators in `reference.rs`, `cut.rs`, `reconstruction.rs`.

use crate::brdf::Bsdf;
use crate::lights::{LightKind, PointLight};
use crate::vec3::{Rgb, Vec3};

pub const INV_PI: f32 = std::f32::consts::FRAC_1_PI;

#[derive(Clone, Copy, Debug)]
pub struct ShadingPoint {
    pub position: Vec3,
    /// Shading normal, unit length, facing the viewer.
    pub normal: Vec3,
    /// Geometric normal, unit length, same side as `normal`; used for ray offsets.
    pub geom_normal: Vec3,
    /// Diffuse reflectance.
    pub albedo: Rgb,
    /// The shading normal before a normal or bump map bent it (unit, facing the viewer); equal to
    /// `normal` when nothing bent it. A bent normal must not light the back of the surface
    /// (`bump_shadowing`).
    pub smooth_normal: Vec3,
}

impl ShadingPoint {
    /// A point whose shading normal is not bent (`smooth_normal == normal`).
    pub fn new(position: Vec3, normal: Vec3, geom_normal: Vec3, albedo: Rgb) -> ShadingPoint {
        ShadingPoint { position, normal, geom_normal, albedo, smooth_normal: normal }
    }
}

/// Cycles' `bump_shadowing_term` for a light in direction `w`: 1 for an unbent normal; 0 when
/// the light and the bent normal are on opposite sides of the smooth surface (light from behind
/// the surface); for diffuse reflection, the GGX shadowing `G1` of a microsurface as rough as the
/// bend (roughness^2 = tan^2(bend) / 8, Conty Estevez et al. 2019), so that light fades smoothly
/// towards the smooth surface's terminator. At most 1: the cluster bounds stay bounds.
#[inline]
pub fn bump_shadowing(sp: &ShadingPoint, w: Vec3, diffuse: bool) -> f32 {
    if sp.smooth_normal == sp.normal {
        return 1.0;
    }
    let cos_si = sp.smooth_normal.dot(w);
    let cos_sn = sp.smooth_normal.dot(sp.normal);
    if cos_si * cos_sn * sp.normal.dot(w) < 0.0 {
        return 0.0;
    }
    if !diffuse {
        return 1.0;
    }
    let (cos_i, cos_d) = (cos_si.abs(), cos_sn.abs());
    if cos_d >= 1.0 || cos_i >= 1.0 {
        return 1.0;
    }
    if cos_i < 1e-6 {
        return 0.0;
    }
    let alpha2 = (0.125 * (1.0 / (cos_d * cos_d) - 1.0)).clamp(0.0, 1.0);
    let tan2_i = 1.0 / (cos_i * cos_i) - 1.0;
    2.0 / (1.0 + (1.0 + alpha2 * tan2_i).sqrt())
}

/// Shading points with their optional per-point materials: what every integrator shades.
#[derive(Clone, Debug, Default)]
pub struct Receivers {
    pub points: Vec<ShadingPoint>,
    /// One prepared material per point; `None`: every point diffuse with its `albedo`.
    pub bsdfs: Option<Vec<Bsdf>>,
}

impl Receivers {
    pub fn diffuse(points: Vec<ShadingPoint>) -> Receivers {
        Receivers { points, bsdfs: None }
    }

    /// Per-point materials (prepared for each point's view direction and normal). A diffuse
    /// `Bsdf` sets its point's `albedo`: the diffuse path, which reads the albedo, stays
    /// bit-identical. Panics if the lengths differ.
    pub fn set_materials(&mut self, bsdfs: Vec<Bsdf>) {
        assert_eq!(bsdfs.len(), self.points.len(), "one material per shading point");
        for (p, b) in self.points.iter_mut().zip(&bsdfs) {
            if b.is_diffuse() {
                p.albedo = b.albedo();
            }
        }
        self.bsdfs = Some(bsdfs);
    }

    pub fn len(&self) -> usize {
        self.points.len()
    }

    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The material of point `i` when it is not diffuse; `None`: the diffuse path.
    #[inline]
    pub fn glossy(&self, i: usize) -> Option<&Bsdf> {
        self.bsdfs.as_ref().map(|v| &v[i]).filter(|b| !b.is_diffuse())
    }
}

impl From<Vec<ShadingPoint>> for Receivers {
    fn from(points: Vec<ShadingPoint>) -> Receivers {
        Receivers::diffuse(points)
    }
}

/// Numerical settings shared by every integrator.
#[derive(Clone, Copy, Debug)]
pub struct ShadingParams {
    /// Distances below this are clamped in `1/d^2` (estimate and bounds alike), so a
    /// shading point on top of a light gives a large but finite value.
    pub min_distance: f32,
    /// Absolute part of the shadow-ray origin offset (scene units).
    pub ray_epsilon: f32,
    /// Length of shadow rays towards directional lights.
    pub far: f32,
    /// Instant-radiosity clamp: for lights of the indirect group (VPLs) the distance in
    /// `1/d^2` is clamped to at least this (scene units), in the estimate and in the
    /// cluster bounds alike (`for_group`). It removes the VPL singularity near surfaces
    /// and in corners at the price of a bias (energy removed at short range); 0 = only
    /// `min_distance`.
    pub vpl_min_distance: f32,
    /// The material term `M = f cos` of a non-diffuse receiver is clamped per channel to
    /// at most this (`clamp_material`), in the estimate and the cluster bounds alike:
    /// infinite for direct lights, `vpl_max_material` for VPLs (`for_group`).
    pub max_material: f32,
    /// Instant-radiosity clamp of the material term for VPLs on glossy receivers: a VPL
    /// stands for light spread over a patch, and a lobe narrower than the patch would show
    /// the VPL itself as a highlight (a firefly). The distance clamp's counterpart for
    /// the material term; infinite = off. Diffuse receivers are never affected (their
    /// `M <= 1/pi`, and the bound `1/pi` is the smallest value accepted).
    pub vpl_max_material: f32,
}

impl Default for ShadingParams {
    fn default() -> Self {
        ShadingParams {
            min_distance: 1e-4,
            ray_epsilon: 1e-5,
            far: 1e7,
            vpl_min_distance: 0.0,
            max_material: f32::INFINITY,
            vpl_max_material: f32::INFINITY,
        }
    }
}

/// Light groups: direct (Blender lights, emissive meshes, world) and indirect (VPLs).
pub const GROUP_DIRECT: u8 = 0;
pub const GROUP_INDIRECT: u8 = 1;

impl ShadingParams {
    /// The parameters a light of `group` is evaluated and bounded with: the indirect group
    /// clamps `1/d^2` at `max(min_distance, vpl_min_distance)`. Using the same value for
    /// the estimate (`geometry`) and the bound (`bounds::inverse_square_bound`) keeps the
    /// bounds conservative for what is estimated.
    #[inline]
    pub fn for_group(&self, group: u8) -> ShadingParams {
        if group == GROUP_INDIRECT {
            ShadingParams {
                min_distance: self.min_distance.max(self.vpl_min_distance),
                max_material: self.max_material.min(self.vpl_max_material),
                ..*self
            }
        } else {
            *self
        }
    }
}

/// The parameters of each light group (`ShadingParams::for_group`), computed once.
#[derive(Clone, Copy, Debug)]
pub struct GroupParams {
    pub direct: ShadingParams,
    pub indirect: ShadingParams,
}

impl GroupParams {
    pub fn new(p: ShadingParams) -> GroupParams {
        GroupParams { direct: p, indirect: p.for_group(GROUP_INDIRECT) }
    }

    /// The parameters of a light of `group` (of a cluster: a cluster never mixes groups).
    #[inline]
    pub fn of(&self, group: u8) -> &ShadingParams {
        if group == GROUP_INDIRECT {
            &self.indirect
        } else {
            &self.direct
        }
    }
}

/// The material term `M` (per channel) clamped to `params.max_material` (a no-op for
/// direct lights, whose limit is infinite).
#[inline]
pub fn clamp_material(m: Rgb, params: &ShadingParams) -> Rgb {
    let k = params.max_material;
    [m[0].min(k), m[1].min(k), m[2].min(k)]
}

/// The material term `M(w)` of a point towards unit `w`, its Lambertian part scaled by
/// `weights[0]` and its glossy lobe by `weights[1]` (multiple-importance-sampling weights;
/// `[1, 1]` for the whole term), Cycles' bump terminator rules applied (`bump_shadowing`),
/// clamped by `clamp_material`. `None`: the Lambertian point with its albedo (`cos / pi *
/// albedo`, times `weights[0]`).
#[inline]
pub fn material_term(
    sp: &ShadingPoint, glossy: Option<&Bsdf>, w: Vec3, weights: [f64; 2], params: &ShadingParams,
) -> Rgb {
    match glossy {
        None => {
            let cos = sp.normal.dot(w);
            if cos <= 0.0 {
                return [0.0; 3];
            }
            let mut k = cos * INV_PI * bump_shadowing(sp, w, true);
            if weights[0] != 1.0 {
                k = (k as f64 * weights[0]) as f32;
            }
            [sp.albedo[0] * k, sp.albedo[1] * k, sp.albedo[2] * k]
        }
        Some(b) => {
            let soft = bump_shadowing(sp, w, true) as f64;
            if soft == 1.0 && weights == [1.0, 1.0] {
                return clamp_material(b.eval(w), params);
            }
            if soft != 1.0 && bump_shadowing(sp, w, false) == 0.0 {
                return [0.0; 3];
            }
            let (f, d) = (b.eval64(w), b.diffuse64(w));
            let m = [0, 1, 2].map(|c| (d[c] * soft * weights[0] + (f[c] - d[c]).max(0.0) * weights[1]).max(0.0) as f32);
            clamp_material(m, params)
        }
    }
}

/// A shadow ray: origin already offset off the surface, unit direction, and `tfar`.
#[derive(Clone, Copy, Debug)]
pub struct ShadowRay {
    pub origin: Vec3,
    pub direction: Vec3,
    pub tfar: f32,
}

/// The unshadowed contribution `M G I` of one light, and the ray that decides `V`.
#[derive(Clone, Copy, Debug)]
pub struct LightSample {
    pub value: Rgb,
    pub ray: ShadowRay,
}

/// How far a shading point may lie from its surface by rounding: the absolute epsilon plus a
/// few float32 ulps of its coordinates (`offset_origin`, `Emitter::faces`).
#[inline]
pub fn surface_epsilon(sp: &ShadingPoint, params: &ShadingParams) -> f32 {
    params.ray_epsilon + sp.position.abs().max_component() * 8.0 * f32::EPSILON
}

/// Offset along the geometric normal on the side of `w`: an absolute epsilon plus a
/// few float32 ulps of the coordinates, so that scenes far from the origin stay acne-free.
#[inline]
pub fn offset_origin(sp: &ShadingPoint, w: Vec3, params: &ShadingParams) -> (Vec3, f32) {
    let eps = surface_epsilon(sp, params);
    let side = if sp.geom_normal.dot(w) >= 0.0 { 1.0 } else { -1.0 };
    (sp.position + sp.geom_normal * (eps * side), eps)
}

/// Direction towards the light (unit), distance (clamped) and the geometric factor G
/// without the receiver cosine (which belongs to the material term M).
#[inline]
pub fn geometry(light: &PointLight, p: Vec3, params: &ShadingParams) -> (Vec3, f32, f32) {
    match light.kind {
        LightKind::Directional => (light.position, f32::INFINITY, 1.0),
        LightKind::Omni | LightKind::Oriented => {
            let d = light.position - p;
            let dist = d.length();
            let w = if dist > 0.0 { d / dist } else { light.normal * -1.0 };
            let dc = dist.max(params.min_distance);
            let mut g = 1.0 / (dc * dc);
            if light.kind == LightKind::Oriented {
                g *= light.normal.dot(-w).max(0.0);
            } else if light.spot.is_spot() {
                g *= light.spot.attenuation(light.normal, -w);
            }
            (w, dist, g)
        }
    }
}

/// The unshadowed `M G` of one light at one shading point, per channel, without the light's
/// intensity (and, on the diffuse path, without the albedo): the term `M_j G_j` of a
/// cluster's representative in the estimate `M_j G_j V_j I_C`.
#[derive(Clone, Copy, Debug)]
pub struct Term {
    /// Unit direction towards the light and its distance (infinite for directional lights).
    pub w: Vec3,
    pub dist: f32,
    /// The geometric factor G, without the receiver cosine.
    pub g: f32,
    /// `M G` per channel; zero when the light cannot contribute (below the horizon, outside
    /// its cone, behind an oriented emitter).
    pub mg: Rgb,
}

/// `glossy`: the point's material when it is not diffuse (`Receivers::glossy`), then
/// `M = bsdf.eval(wi)` clamped by `clamp_material`, RGB; `None`: the diffuse path
/// `M = cos / pi`, the same in every channel (the albedo enters in `estimate`).
#[inline]
pub fn unshadowed_term(light: &PointLight, sp: &ShadingPoint, glossy: Option<&Bsdf>, params: &ShadingParams) -> Term {
    let (w, dist, g) = geometry(light, sp.position, params);
    let mg = match glossy {
        None => {
            let cos = sp.normal.dot(w);
            if cos <= 0.0 || g <= 0.0 {
                [0.0; 3]
            } else {
                let s = cos * INV_PI * g * bump_shadowing(sp, w, true);
                [s, s, s]
            }
        }
        Some(b) => {
            if g <= 0.0 {
                [0.0; 3]
            } else {
                let soft = bump_shadowing(sp, w, true);
                let m = if soft == 1.0 {
                    b.eval(w)
                } else if bump_shadowing(sp, w, false) == 0.0 {
                    [0.0; 3]
                } else {
                    // A bent normal: Cycles softens the diffuse lobe only (the specular lobes get
                    // the side test).
                    let (f, d) = (b.eval64(w), b.diffuse64(w));
                    [0, 1, 2].map(|c| (f[c] - d[c] * (1.0 - soft as f64)).max(0.0) as f32)
                };
                let m = clamp_material(m, params);
                [m[0] * g, m[1] * g, m[2] * g]
            }
        }
    };
    Term { w, dist, g, mg }
}

/// The estimate of a light, or of a cluster of total intensity `intensity` whose
/// representative's term is `mg` (`Term::mg`, or zero when occluded): `albedo * I * mg` on
/// the diffuse path, `I * mg` otherwise. The one operation order of every integrator.
#[inline]
pub fn estimate(sp: &ShadingPoint, glossy: Option<&Bsdf>, intensity: &Rgb, mg: Rgb) -> Rgb {
    match glossy {
        None => [
            sp.albedo[0] * intensity[0] * mg[0],
            sp.albedo[1] * intensity[1] * mg[1],
            sp.albedo[2] * intensity[2] * mg[2],
        ],
        Some(_) => [intensity[0] * mg[0], intensity[1] * mg[1], intensity[2] * mg[2]],
    }
}

/// `M G I` for a diffuse material and the matching shadow ray; `None` when the
/// contribution is exactly zero (light below the horizon, outside a cone, black).
#[inline]
pub fn sample_light(light: &PointLight, sp: &ShadingPoint, params: &ShadingParams) -> Option<LightSample> {
    sample_light_bsdf(light, sp, None, params)
}

/// `M G I` for any material (`bsdf = None` or a diffuse `Bsdf`: `sample_light`, the point's
/// `albedo` is the diffuse reflectance) and the matching shadow ray; `None` when zero.
#[inline]
pub fn sample_light_bsdf(
    light: &PointLight, sp: &ShadingPoint, bsdf: Option<&Bsdf>, params: &ShadingParams,
) -> Option<LightSample> {
    let glossy = bsdf.filter(|b| !b.is_diffuse());
    let t = unshadowed_term(light, sp, glossy, params);
    let value = estimate(sp, glossy, &light.intensity, t.mg);
    if value[0] <= 0.0 && value[1] <= 0.0 && value[2] <= 0.0 {
        return None;
    }
    Some(LightSample { value, ray: shadow_ray(sp, t.w, t.dist, params, light.touching) })
}

/// The shadow ray towards a light in direction `w` at distance `dist` (infinite for
/// directional lights). Shared with the lightcut integrator so that both integrators
/// trace exactly the same ray for the same light.
#[inline]
pub fn shadow_ray(sp: &ShadingPoint, w: Vec3, dist: f32, params: &ShadingParams, touching: bool) -> ShadowRay {
    let (origin, eps) = offset_origin(sp, w, params);
    if !dist.is_finite() {
        return ShadowRay { origin, direction: w, tfar: params.far };
    }
    // The ray runs from the offset origin to the light's point itself: measured from the
    // shading point instead, a light close to the surface's plane would be reached after
    // up to eps / cos less, and at grazing angles the ray would run into the emitter's own
    // triangle (an emissive strip 1 mm from a ceiling lost 80% of its light so).
    let target = sp.position + w * dist;
    let d = target - origin;
    let len = d.length();
    if len.is_nan() || len <= 0.0 {
        return ShadowRay { origin, direction: w, tfar: 0.0 };
    }
    let tfar = if touching {
        // Reach just past a light that lies on other geometry, so that the geometry blocks it
        // (`PointLight::touching`).
        len * (1.0 + 1e-5) + 2.0 * eps
    } else {
        // Stop short of the light so that its own emitter geometry never occludes it.
        (len * (1.0 - 1e-5) - 2.0 * eps).max(0.0)
    };
    ShadowRay { origin, direction: d / len, tfar }
}

/// The unshadowed radiance of a whole light set (used by tests as an oracle).
pub fn unshadowed_sum(lights: &[PointLight], sp: &ShadingPoint, params: &ShadingParams) -> Rgb {
    let mut acc = [0.0f64; 3];
    for l in lights {
        if let Some(s) = sample_light(l, sp, params) {
            for c in 0..3 {
                acc[c] += s.value[c] as f64;
            }
        }
    }
    [acc[0] as f32, acc[1] as f32, acc[2] as f32]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lights::Spot;

    fn plane_point() -> ShadingPoint {
        ShadingPoint::new(Vec3::ZERO, Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, 1.0), [0.5, 0.5, 0.5])
    }

    #[test]
    fn point_light_irradiance_matches_inverse_square_cosine_law() {
        // Light at height h, horizontal offset x: E = I cos(theta) / r^2, L = albedo/pi * E.
        let (h, x, i) = (2.0f32, 1.5f32, 7.0f32);
        let light = PointLight {
            kind: LightKind::Omni,
            position: Vec3::new(x, 0.0, h),
            normal: Vec3::new(0.0, 0.0, -1.0),
            intensity: [i, i, i],
            spot: Spot::NONE,
            cast_shadow: true,
            touching: false,
        };
        let s = sample_light(&light, &plane_point(), &ShadingParams::default()).unwrap();
        let r2 = h * h + x * x;
        let expect = 0.5 / std::f32::consts::PI * i * (h / r2.sqrt()) / r2;
        assert!((s.value[0] - expect).abs() < 1e-6 * expect.max(1.0), "{} vs {}", s.value[0], expect);
        assert!((s.ray.direction.length() - 1.0).abs() < 1e-6);
        assert!(s.ray.tfar < r2.sqrt() && s.ray.tfar > 0.99 * r2.sqrt());
    }

    #[test]
    fn sun_at_known_angle() {
        let a = 0.7f32;
        let light = PointLight {
            kind: LightKind::Directional,
            position: Vec3::new(a.sin(), 0.0, a.cos()),
            normal: Vec3::ZERO,
            intensity: [3.0; 3],
            spot: Spot::NONE,
            cast_shadow: true,
            touching: false,
        };
        let s = sample_light(&light, &plane_point(), &ShadingParams::default()).unwrap();
        let expect = 0.5 / std::f32::consts::PI * 3.0 * a.cos();
        assert!((s.value[1] - expect).abs() < 1e-6);
    }

    #[test]
    fn light_below_horizon_or_outside_cone_contributes_nothing() {
        let mut light = PointLight {
            kind: LightKind::Omni,
            position: Vec3::new(0.0, 0.0, -1.0),
            normal: Vec3::new(0.0, 0.0, 1.0),
            intensity: [1.0; 3],
            spot: Spot::NONE,
            cast_shadow: true,
            touching: false,
        };
        assert!(sample_light(&light, &plane_point(), &ShadingParams::default()).is_none());
        light.position = Vec3::new(3.0, 0.0, 1.0);
        light.normal = Vec3::new(0.0, 0.0, -1.0);
        light.spot = Spot { cos_half: (0.3f32).cos(), smooth_inv: f32::INFINITY };
        assert!(sample_light(&light, &plane_point(), &ShadingParams::default()).is_none());
    }

    #[test]
    fn shadow_rays_stop_short_of_a_light_and_reach_past_one_that_touches_geometry() {
        let sp = plane_point();
        let p = ShadingParams::default();
        let w = Vec3::new(0.0, 0.0, 1.0);
        let free = shadow_ray(&sp, w, 2.0, &p, false);
        let touching = shadow_ray(&sp, w, 2.0, &p, true);
        // The origin sits eps above the point; the light is 2 - eps away along the ray.
        assert!(free.origin.z + free.tfar < 2.0, "stops short: its own emitter never occludes it");
        assert!(touching.origin.z + touching.tfar > 2.0, "reaches past: geometry at the light blocks it");
        assert!(touching.origin.z + touching.tfar < 2.0 + 1e-3, "but only just");
        let sun = shadow_ray(&sp, w, f32::INFINITY, &p, true);
        assert_eq!(sun.tfar, p.far);
    }

    #[test]
    fn light_on_the_shading_point_is_finite() {
        let light = PointLight {
            kind: LightKind::Oriented,
            position: Vec3::ZERO,
            normal: Vec3::new(0.0, 0.0, -1.0),
            intensity: [1e20; 3],
            spot: Spot::NONE,
            cast_shadow: true,
            touching: false,
        };
        // Coincident: direction falls back to -normal, i.e. straight up the surface normal.
        let s = sample_light(&light, &plane_point(), &ShadingParams::default()).unwrap();
        assert!(s.value.iter().all(|v| v.is_finite()));
        assert!(s.ray.origin.is_finite() && s.ray.direction.is_finite() && s.ray.tfar.is_finite());
    }

    fn bent(angle: f32) -> ShadingPoint {
        // Smooth normal +Z, shading normal tilted by `angle` towards +X.
        let mut sp = plane_point();
        sp.normal = Vec3::new(angle.sin(), 0.0, angle.cos());
        sp
    }

    fn dir(theta: f32) -> Vec3 {
        Vec3::new(theta.sin(), 0.0, theta.cos())
    }

    #[test]
    fn an_unbent_normal_is_not_shadowed_by_the_terminator_term() {
        let sp = plane_point();
        for t in [0.0f32, 0.5, 1.2, 1.55] {
            assert_eq!(bump_shadowing(&sp, dir(t), true), 1.0);
        }
    }

    #[test]
    fn a_bent_normal_does_not_light_the_back_of_the_surface() {
        // Tilted 40 degrees: a light 100 degrees from the smooth normal (below the surface) is
        // above the bent normal's horizon (60 degrees from it) but must not light the point.
        let sp = bent(0.7);
        let w = dir(1.75);
        assert!(sp.normal.dot(w) > 0.0 && sp.smooth_normal.dot(w) < 0.0);
        assert_eq!(bump_shadowing(&sp, w, true), 0.0);
        assert_eq!(bump_shadowing(&sp, w, false), 0.0);
        let light = PointLight {
            kind: LightKind::Directional,
            position: w,
            normal: Vec3::ZERO,
            intensity: [1.0; 3],
            spot: Spot::NONE,
            cast_shadow: true,
            touching: false,
        };
        assert!(sample_light(&light, &sp, &ShadingParams::default()).is_none());
    }

    #[test]
    fn diffuse_light_fades_towards_the_smooth_terminator_as_ggx_shadowing() {
        let sp = bent(0.5);
        let alpha2 = 0.125 * (1.0 / (0.5f64.cos().powi(2)) - 1.0);
        let mut last = 1.0f32;
        for k in 0..=20 {
            let t = 1.5 * k as f32 / 20.0;
            let g = bump_shadowing(&sp, dir(t), true);
            let ci = (t as f64).cos();
            let expect = 2.0 / (1.0 + (1.0 + alpha2 * (1.0 / (ci * ci) - 1.0)).sqrt());
            assert!((g as f64 - expect).abs() < 1e-5, "{t}: {g} vs {expect}");
            assert!(g <= last + 1e-6 && g <= 1.0 && g > 0.0, "falls off towards the horizon");
            last = g;
            assert_eq!(bump_shadowing(&sp, dir(t), false), 1.0, "glossy lobes only get the side test");
        }
    }
}
