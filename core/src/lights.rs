//! Point lights: the single currency all illumination is converted into
//! (Walter et al. 2005, section 3: omni, oriented and directional point lights).
//!
//! Layer 3 (see `lib.rs`): uses `vec3`; Python builds these in `python/lights.rs`, the
//! trees over them are in `light_tree.rs`, one light's term at a point in `shading.rs`.

use crate::vec3::{Rgb, Vec3};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum LightKind {
    /// Emits in all directions (Blender point and spot lights; a spot is an omni light with a cone).
    Omni = 0,
    /// Cosine-weighted emitter around `normal` (area-light samples, emissive triangles, VPLs).
    Oriented = 1,
    /// At infinity; `position` holds the unit direction *towards* the light (sun, sky, environment).
    Directional = 2,
}

impl LightKind {
    pub fn from_u8(v: u8) -> Option<LightKind> {
        match v {
            0 => Some(LightKind::Omni),
            1 => Some(LightKind::Oriented),
            2 => Some(LightKind::Directional),
            _ => None,
        }
    }
}

/// Spot cone of an omni light, Cycles' convention: the attenuation is
/// `smoothstep(0, 1, (cos(angle to axis) - cos_half) * smooth_inv)` with
/// `smooth_inv = 1 / ((1 - cos_half) * blend)` (infinite for a hard edge).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spot {
    pub cos_half: f32,
    pub smooth_inv: f32,
}

impl Spot {
    /// A cone that lets every direction through: `cos - (-2) >= 1`.
    pub const NONE: Spot = Spot { cos_half: -2.0, smooth_inv: 1.0 };

    #[inline]
    pub fn is_spot(&self) -> bool {
        self.cos_half > -1.5
    }

    /// Attenuation for a unit direction `w` leaving the light.
    #[inline]
    pub fn attenuation(&self, axis: Vec3, w: Vec3) -> f32 {
        let x = axis.dot(w) - self.cos_half;
        if x <= 0.0 {
            return 0.0;
        }
        // x * inf = inf for the hard edge, clamped to 1: no NaN since x > 0.
        let t = (x * self.smooth_inv).min(1.0);
        t * t * (3.0 - 2.0 * t)
    }
}

#[derive(Clone, Copy, Debug)]
pub struct PointLight {
    pub kind: LightKind,
    /// Position (omni, oriented) or unit direction towards the light (directional).
    pub position: Vec3,
    /// Emission normal (oriented) or spot axis (omni with a cone); unit length.
    pub normal: Vec3,
    /// Radiant intensity [W/sr] along the normal (oriented) or in every direction (omni);
    /// irradiance [W/m^2] at normal incidence for directional lights.
    pub intensity: Rgb,
    pub spot: Spot,
    /// Blender's per-light "Cast Shadow": false means visibility is 1 without a ray.
    pub cast_shadow: bool,
    /// The light lies on geometry that is not its own (a point light on a mesh vertex, an
    /// area light in the plane of a ceiling). Cycles' shadow rays end exactly at the light
    /// and mostly meet that geometry there; its shadow rays then reach just past the light
    /// (`shading::shadow_ray`), so that the geometry it touches blocks it, as in Cycles.
    pub touching: bool,
}

/// All point lights of a render, indexed by a `u32`.
#[derive(Clone, Debug, Default)]
pub struct LightSet {
    pub lights: Vec<PointLight>,
}

impl LightSet {
    pub fn len(&self) -> usize {
        self.lights.len()
    }
    pub fn is_empty(&self) -> bool {
        self.lights.is_empty()
    }
    pub fn count(&self, kind: LightKind) -> usize {
        self.lights.iter().filter(|l| l.kind == kind).count()
    }
}
