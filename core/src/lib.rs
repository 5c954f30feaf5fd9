//! Lightcuts core: point lights, shading, integrators and the wavefront protocol.
//! Python (the Blender add-on) feeds arrays in and traces the shadow rays with Embree.

pub mod bounds;
pub mod brdf;
pub mod cut;
pub mod light_tree;
pub mod lights;
pub mod reconstruction;
pub mod reference;
pub mod shading;
pub mod vec3;
pub mod wavefront;

#[cfg(feature = "python")]
mod python;
