//! The wavefront protocol between the core and the ray tracer (embreex, in Python).
//!
//! An integrator hands out a batch of shadow rays for all its active shading points,
//! the caller traces them (on all cores) and hands back one visibility flag per ray.
//! Python therefore runs once per batch, never once per ray.
//!
//! Layer 7 (see `lib.rs`): the `Integrator` trait and the per-point results every
//! integrator fills; the integrators are `reference.rs`, `cut.rs` and `reconstruction.rs`,
//! their Python wrapper is `python/integrator.rs`.

use crate::lights::LightKind;
use crate::shading::{ShadowRay, GROUP_INDIRECT};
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
    pub fn of(kind: LightKind, group: u8) -> Component {
        if group == GROUP_INDIRECT {
            Component::Indirect
        } else if kind == LightKind::Directional {
            Component::Environment
        } else {
            Component::Direct
        }
    }
}

/// Running f64 sums of one point's estimate: the radiance and its environment and
/// indirect parts (see `Estimate`).
#[derive(Clone, Copy, Debug, Default)]
pub struct Parts {
    pub radiance: [f64; 3],
    pub environment: [f64; 3],
    pub indirect: [f64; 3],
}

impl Parts {
    /// Adds `v` to the radiance and to the part it belongs to.
    #[inline]
    pub fn add(&mut self, part: Component, v: [f64; 3]) {
        for c in 0..3 {
            self.radiance[c] += v[c];
        }
        let to = match part {
            Component::Environment => &mut self.environment,
            Component::Indirect => &mut self.indirect,
            Component::Direct => return,
        };
        for c in 0..3 {
            to[c] += v[c];
        }
    }

    /// `add` of an f32 value.
    #[inline]
    pub fn add_f32(&mut self, part: Component, v: Rgb) {
        self.add(part, [v[0] as f64, v[1] as f64, v[2] as f64]);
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
    /// Points whose estimate is stored (`store`).
    finished: usize,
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
            finished: 0,
        }
    }

    /// Stores point `i`'s finished estimate (the sums rounded to f32) and its counts.
    #[inline]
    pub fn store(&mut self, i: usize, parts: &Parts, shadow_rays: u32, lights_evaluated: u32, cut_size: u32) {
        let f = |v: [f64; 3]| [v[0] as f32, v[1] as f32, v[2] as f32];
        self.radiance[i] = f(parts.radiance);
        self.environment[i] = f(parts.environment);
        self.indirect[i] = f(parts.indirect);
        self.shadow_rays[i] = shadow_rays;
        self.lights_evaluated[i] = lights_evaluated;
        self.cut_size[i] = cut_size;
        self.finished += 1;
    }

    /// Fraction of the points whose estimate is stored.
    pub fn finished_fraction(&self) -> f64 {
        fraction(self.finished as u64, self.radiance.len() as u64)
    }
}

/// The error `set_visibility` returns for an answer of the wrong length.
pub fn check_answer(answers: usize, rays: usize) -> Result<(), String> {
    if answers == rays {
        Ok(())
    } else {
        Err(format!("visibility has {answers} entries but the batch had {rays} rays"))
    }
}

/// `done / total` as `Integrator::progress` reports it (1 when there is nothing to do).
#[inline]
pub fn fraction(done: u64, total: u64) -> f64 {
    if total == 0 {
        1.0
    } else {
        done as f64 / total as f64
    }
}

pub trait Integrator {
    /// The next batch of at most about `max_rays` rays, or `None` when every shading
    /// point is finished. A batch may be empty only when it is also the last call.
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch>;
    /// Visibility for the batch last handed out, one transmittance per ray: 1 = unoccluded,
    /// 0 = blocked, in between = seen through transparent occluders (the product of their
    /// transmittance: Cycles' transparent shadows). A light's term is scaled by it.
    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String>;
    /// Fraction of the work done, in [0, 1]; by default the points finished (`Estimate::store`).
    fn progress(&self) -> f64 {
        self.estimate().finished_fraction()
    }
    fn estimate(&self) -> &Estimate;
}

/// Transmittances of opaque visibility flags (true = unoccluded).
pub fn opaque(unoccluded: &[bool]) -> Vec<f32> {
    unoccluded.iter().map(|&v| if v { 1.0 } else { 0.0 }).collect()
}

/// Drives an integrator to completion with a visibility oracle (tests, benches, examples).
pub fn run_with<I: Integrator, F: FnMut(&RayBatch) -> Vec<bool>>(integ: &mut I, max_rays: usize, mut vis: F) {
    while let Some(batch) = integ.next_rays(max_rays) {
        let v = opaque(&vis(&batch));
        integ.set_visibility(&v).expect("visibility length");
    }
}
