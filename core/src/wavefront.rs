//! The wavefront protocol between the core and the ray tracer (embreex, in Python).
//!
//! An integrator hands out a batch of shadow rays for all its active shading points,
//! the caller traces them (on all cores) and hands back one visibility flag per ray.
//! Python therefore runs once per batch, never once per ray.

use crate::shading::ShadowRay;
use crate::vec3::Rgb;

/// Structure-of-arrays batch of shadow rays, flat `[x, y, z, x, y, z, ...]`.
#[derive(Default, Debug, Clone)]
pub struct RayBatch {
    pub origins: Vec<f32>,
    pub directions: Vec<f32>,
    pub tfar: Vec<f32>,
}

impl RayBatch {
    pub fn with_capacity(n: usize) -> Self {
        RayBatch {
            origins: Vec::with_capacity(3 * n),
            directions: Vec::with_capacity(3 * n),
            tfar: Vec::with_capacity(n),
        }
    }
    #[inline]
    pub fn push(&mut self, r: &ShadowRay) {
        self.origins.extend_from_slice(&[r.origin.x, r.origin.y, r.origin.z]);
        self.directions.extend_from_slice(&[r.direction.x, r.direction.y, r.direction.z]);
        self.tfar.push(r.tfar);
    }
    pub fn len(&self) -> usize {
        self.tfar.len()
    }
    pub fn is_empty(&self) -> bool {
        self.tfar.is_empty()
    }
    pub fn append(&mut self, other: &mut RayBatch) {
        self.origins.append(&mut other.origins);
        self.directions.append(&mut other.directions);
        self.tfar.append(&mut other.tfar);
    }
}

/// Which part of the estimate a light feeds: direct (omni and oriented lights of the
/// direct group), environment (directional lights of the direct group), indirect (VPLs).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Component {
    Direct,
    Environment,
    Indirect,
}

impl Component {
    #[inline]
    pub fn of(kind: crate::lights::LightKind, group: u8) -> Component {
        if group == crate::shading::GROUP_INDIRECT {
            Component::Indirect
        } else if kind == crate::lights::LightKind::Directional {
            Component::Environment
        } else {
            Component::Direct
        }
    }
}

/// Per-pixel results every integrator produces.
#[derive(Debug, Clone)]
pub struct Estimate {
    pub radiance: Vec<Rgb>,
    /// The part of `radiance` from directional lights (sun, sky, world): `LC Environment`;
    /// the rest (omni and oriented lights) is `LC Direct`. Exact for lightcuts too, since
    /// every cluster belongs to the tree of one light kind.
    pub environment: Vec<Rgb>,
    /// The part of `radiance` from lights of the indirect group (VPLs, instant radiosity):
    /// `LC Indirect`. Exact for lightcuts too: a tree (and so a cluster) never mixes groups.
    /// Disjoint from `environment`, which holds directional lights of the direct group only.
    pub indirect: Vec<Rgb>,
    /// Shadow rays traced per shading point (`LC Shadow Rays`).
    pub shadow_rays: Vec<u32>,
    /// Point lights whose contribution was evaluated per shading point (`LC Lights`).
    pub lights_evaluated: Vec<u32>,
    /// Nodes in the cut per shading point (`LC Cut Size`; equals lights for the reference).
    pub cut_size: Vec<u32>,
}

impl Estimate {
    pub fn new(n: usize) -> Self {
        Estimate {
            radiance: vec![[0.0; 3]; n],
            environment: vec![[0.0; 3]; n],
            indirect: vec![[0.0; 3]; n],
            shadow_rays: vec![0; n],
            lights_evaluated: vec![0; n],
            cut_size: vec![0; n],
        }
    }
}

pub trait Integrator {
    /// The next batch of at most about `max_rays` rays, or `None` when every shading
    /// point is finished. A batch may be empty only when it is also the last call.
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch>;
    /// Visibility for the batch last handed out: `true` = unoccluded.
    fn set_visibility(&mut self, unoccluded: &[bool]) -> Result<(), String>;
    /// Fraction of the work done, in [0, 1].
    fn progress(&self) -> f64;
    fn estimate(&self) -> &Estimate;
}
