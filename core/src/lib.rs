//! Lightcuts core: point lights, shading, integrators and the wavefront protocol.
//! Python (the Blender add-on) feeds arrays in and traces the shadow rays with Embree.
//!
//! The modules form layers; a module uses only modules of lower layers (checked by the
//! test `layers::modules_use_only_lower_layers`; unit tests may use anything):
//!
//! 1. `vec3`: `Vec3` (f32), `DVec3` (f64), RGB helpers; `sampler`: deterministic random numbers.
//! 2. `geometry`: `Aabb`, `Cone`, cosine bounds over boxes of vectors; `shapes`: sampling points on
//!    emitter shapes by solid angle; `texture`: image textures; `environment`: the world map in regions;
//!    `surface`: where a ray hits the scene's triangles (point, normals, side, UV); `camera`: eye rays.
//! 3. `lights`: point lights and the light set.
//! 4. `brdf`: materials and their bounds over a box; `emitter`: the emitters, their bounds and samples.
//! 5. `shading`: shading points, parameters, one light's term and shadow ray.
//! 6. `bounds`: the cluster error bounds `M_ub G_ub`.
//! 7. `light_tree`, `wavefront`: the light tree; the ray-batch protocol and results.
//! 8. `emitter_hits`: the emitters a ray meets (BSDF samples) and the paths to their leaves.
//! 9. `cut`, `reference`: the lightcut and the reference integrators; `stochastic`: stochastic
//!    lightcuts over emitters and the emitter reference.
//! 10. `reconstruction`: reconstruction cuts (corner lightcuts, then eye rays).
//! 11. `python` (feature `python`): the PyO3 bindings, `python/mod.rs` and its files.

pub mod sampler;
pub mod vec3;

pub mod camera;
pub mod environment;
pub mod geometry;
pub mod shapes;
pub mod surface;
pub mod texture;

pub mod lights;

pub mod brdf;
pub mod emitter;

pub mod shading;

pub mod bounds;

pub mod light_tree;
pub mod wavefront;

pub mod emitter_hits;

pub mod cut;
pub mod reference;
pub mod stochastic;

pub mod reconstruction;

#[cfg(feature = "python")]
mod python;

#[cfg(test)]
mod layers;
