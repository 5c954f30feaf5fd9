//! The illumination equation of the seed, `sum_i M_i G_i V_i I_i`, for one
//! point light at one shading point, with a diffuse (Lambertian) material.

use crate::brdf::Bsdf;
use crate::lights::{LightKind, PointLight};
use crate::vec3::{rgb_scale, Rgb, Vec3};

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

/// The material term `M` (per channel) clamped to `params.max_material` (a no-op for
/// direct lights, whose limit is infinite).
#[inline]
pub fn clamp_material(m: Rgb, params: &ShadingParams) -> Rgb {
    let k = params.max_material;
    [m[0].min(k), m[1].min(k), m[2].min(k)]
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

/// Offset along the geometric normal on the side of `w`: an absolute epsilon plus a
/// few float32 ulps of the coordinates, so that scenes far from the origin stay acne-free.
#[inline]
pub fn offset_origin(sp: &ShadingPoint, w: Vec3, params: &ShadingParams) -> (Vec3, f32) {
    let mag = sp.position.abs().max_component();
    let eps = params.ray_epsilon + mag * 8.0 * f32::EPSILON;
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

/// `M G I` for a diffuse material and the matching shadow ray; `None` when the
/// contribution is exactly zero (light below the horizon, outside a cone, black).
#[inline]
pub fn sample_light(light: &PointLight, sp: &ShadingPoint, params: &ShadingParams) -> Option<LightSample> {
    let (w, dist, g) = geometry(light, sp.position, params);
    let cos = sp.normal.dot(w);
    if cos <= 0.0 || g <= 0.0 {
        return None;
    }
    let m = cos * INV_PI;
    let s = m * g;
    let value = [
        sp.albedo[0] * light.intensity[0] * s,
        sp.albedo[1] * light.intensity[1] * s,
        sp.albedo[2] * light.intensity[2] * s,
    ];
    if value[0] <= 0.0 && value[1] <= 0.0 && value[2] <= 0.0 {
        return None;
    }
    Some(LightSample { value, ray: shadow_ray(sp, w, dist, params) })
}

/// `M G I` for any material: `bsdf = None` or a diffuse `Bsdf` is exactly `sample_light`
/// (the point's `albedo` is the diffuse reflectance); otherwise `M = bsdf.eval(wi)`,
/// RGB, and the value is `I_c * (M_c * G)`, the operation order of the lightcut estimate.
#[inline]
pub fn sample_light_bsdf(
    light: &PointLight,
    sp: &ShadingPoint,
    bsdf: Option<&Bsdf>,
    params: &ShadingParams,
) -> Option<LightSample> {
    let b = match bsdf {
        Some(b) if !b.is_diffuse() => b,
        _ => return sample_light(light, sp, params),
    };
    let (w, dist, g) = geometry(light, sp.position, params);
    if g <= 0.0 {
        return None;
    }
    let m = clamp_material(b.eval(w), params);
    let value = [light.intensity[0] * (m[0] * g), light.intensity[1] * (m[1] * g), light.intensity[2] * (m[2] * g)];
    if value[0] <= 0.0 && value[1] <= 0.0 && value[2] <= 0.0 {
        return None;
    }
    Some(LightSample { value, ray: shadow_ray(sp, w, dist, params) })
}

/// The shadow ray towards a light in direction `w` at distance `dist` (infinite for
/// directional lights). Shared with the lightcut integrator so that both integrators
/// trace exactly the same ray for the same light.
#[inline]
pub fn shadow_ray(sp: &ShadingPoint, w: Vec3, dist: f32, params: &ShadingParams) -> ShadowRay {
    let (origin, eps) = offset_origin(sp, w, params);
    let tfar = if dist.is_finite() {
        // Stop short of the light so that its own emitter geometry never occludes it.
        (dist * (1.0 - 1e-5) - 2.0 * eps).max(0.0)
    } else {
        params.far
    };
    ShadowRay { origin, direction: w, tfar }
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
    rgb_scale([acc[0] as f32, acc[1] as f32, acc[2] as f32], 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lights::Spot;

    fn plane_point() -> ShadingPoint {
        ShadingPoint {
            position: Vec3::ZERO,
            normal: Vec3::new(0.0, 0.0, 1.0),
            geom_normal: Vec3::new(0.0, 0.0, 1.0),
            albedo: [0.5, 0.5, 0.5],
        }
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
        };
        assert!(sample_light(&light, &plane_point(), &ShadingParams::default()).is_none());
        light.position = Vec3::new(3.0, 0.0, 1.0);
        light.normal = Vec3::new(0.0, 0.0, -1.0);
        light.spot = Spot { cos_half: (0.3f32).cos(), smooth_inv: f32::INFINITY };
        assert!(sample_light(&light, &plane_point(), &ShadingParams::default()).is_none());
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
        };
        // Coincident: direction falls back to -normal, i.e. straight up the surface normal.
        let s = sample_light(&light, &plane_point(), &ShadingParams::default()).unwrap();
        assert!(s.value.iter().all(|v| v.is_finite()));
        assert!(s.ray.origin.is_finite() && s.ray.direction.is_finite() && s.ray.tfar.is_finite());
    }
}
