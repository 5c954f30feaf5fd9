//! The emitters a ray from a shading point meets (issue 14): BSDF samples must find the
//! area lights, spheres, emissive triangles, suns and world regions in their direction, and
//! multiple importance sampling must know, for each, the probability that the light tree
//! picks it (`leaf_of`, `parent`: the path from its leaf up to the cut).
//!
//! The light tree is itself a bounding-volume hierarchy over the emitters (its boxes hold
//! every point of every emitter below), so the positional trees (omni, oriented) are
//! traversed as a BVH with the ray; suns with a cone are few and tested one by one; the
//! world's regions are found from the map pixel of the direction (they are the blocks of a
//! regular grid, `EnvMap::regions`).
//!
//! Which hits count, as Cycles renders them: emissive triangles are geometry, so the nearest
//! one hides everything behind it (its own shadow ray decides whether other geometry hides
//! it); lights (rectangles, ellipses, spheres) are not geometry: every light in front of the
//! nearest triangle counts, and the world counts when no triangle is in the way.
//!
//! Layer 8 (see `lib.rs`): uses `vec3`, `geometry`, `lights`, `emitter` and `light_tree`.

// `!(x > 0.0)` is meant: it is true for NaN too, which must take the same path as zero.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::collections::HashMap;

use crate::emitter::{EmitterSet, Shape};
use crate::geometry::Aabb;
use crate::light_tree::{LightTree, NONE};
use crate::lights::LightKind;
use crate::vec3::{Rgb, Vec3};

/// One emitter a ray meets.
#[derive(Clone, Copy, Debug)]
pub struct RayHit {
    /// Index into `EmitterSet::emitters`.
    pub emitter: u32,
    /// Distance along the ray (infinite for suns and the world).
    pub dist: f32,
    pub radiance: Rgb,
    /// Solid-angle density with which `Emitter::sample` draws this direction.
    pub pdf: f32,
}

/// Lookup structures over an emitter set and its light tree (built once per render).
#[derive(Debug)]
pub struct EmitterIndex {
    /// Parent of every node (`NONE` for roots).
    pub parent: Vec<u32>,
    /// Leaf node of every emitter (`NONE` if the tree does not hold it).
    pub leaf_of: Vec<u32>,
    /// Roots of the positional trees holding at least one emitter a ray can meet.
    spatial_roots: Vec<u32>,
    /// Without a tree: every emitter with a surface a ray can meet (tested one by one).
    surfaces: Vec<u32>,
    /// Roots of the directional trees holding a sun with a cone (their boxes are boxes of
    /// unit directions: a direction meets a leaf only inside its box).
    directional_roots: Vec<u32>,
    /// Without a tree: every sun with a cone (a delta sun cannot be met).
    suns: Vec<u32>,
    /// World regions by their block's top-left pixel, and the block size.
    regions: HashMap<(u32, u32), u32>,
    tile: u32,
}

impl EmitterIndex {
    /// Over the emitters of `set`, and the light tree over them when there is one (without,
    /// `hits` tests every emitter: the emitter reference's brute force).
    pub fn new(set: &EmitterSet, tree: Option<&LightTree>) -> EmitterIndex {
        let empty = LightTree::default();
        let tree_or_empty = tree.unwrap_or(&empty);
        let n = tree_or_empty.nodes.len();
        let mut parent = vec![NONE; n];
        let mut leaf_of = vec![NONE; set.emitters.len()];
        for (i, node) in tree_or_empty.nodes.iter().enumerate() {
            if node.is_leaf() {
                if let Some(l) = leaf_of.get_mut(node.rep as usize) {
                    *l = i as u32;
                }
            } else {
                parent[node.left as usize] = i as u32;
                parent[node.right as usize] = i as u32;
            }
        }
        let meetable = |e: usize| {
            let em = &set.emitters[e];
            !em.is_delta()
                && matches!(
                    em.shape,
                    Shape::Sphere { .. } | Shape::Rect { .. } | Shape::Ellipse { .. } | Shape::Triangle { .. }
                )
        };
        let tree_is_none = tree.is_none();
        let surfaces = if tree_is_none {
            (0..set.emitters.len()).filter(|&e| meetable(e)).map(|e| e as u32).collect()
        } else {
            Vec::new()
        };
        let tree = tree_or_empty;
        let spatial_roots = tree
            .roots
            .iter()
            .copied()
            .filter(|&r| {
                let rep = tree.nodes[r as usize].rep as usize;
                set.emitters[rep].kind() != LightKind::Directional && subtree_any(tree, r, &meetable)
            })
            .collect();
        let is_cone_sun = |e: usize| matches!(set.emitters[e].shape, Shape::Sun { cos_half } if cos_half < 1.0);
        let directional_roots = tree
            .roots
            .iter()
            .copied()
            .filter(|&r| {
                let rep = tree.nodes[r as usize].rep as usize;
                set.emitters[rep].kind() == LightKind::Directional && subtree_any(tree, r, &is_cone_sun)
            })
            .collect();
        let mut suns = Vec::new();
        let mut regions = HashMap::new();
        let mut tile = 0u32;
        for (i, e) in set.emitters.iter().enumerate() {
            match e.shape {
                Shape::Sun { cos_half } if cos_half < 1.0 && tree_is_none => suns.push(i as u32),
                Shape::Env { region } => {
                    if let Some(r) = set.env_regions.get(region as usize) {
                        regions.insert((r.x0, r.y0), i as u32);
                        tile = tile.max(r.x1 - r.x0).max(r.y1 - r.y0);
                    }
                }
                _ => {}
            }
        }
        EmitterIndex { parent, leaf_of, spatial_roots, surfaces, directional_roots, suns, regions, tile }
    }

    /// Every emitter the ray from `x` along unit `w` meets and that counts (module doc),
    /// appended to `out`; `tree` is the one the index was built with (or `None` likewise).
    pub fn hits(&self, set: &EmitterSet, tree: Option<&LightTree>, x: Vec3, w: Vec3, out: &mut Vec<RayHit>) {
        let start = out.len();
        let inv = Vec3::new(1.0 / w.x, 1.0 / w.y, 1.0 / w.z);
        let mut nearest_triangle: Option<RayHit> = None;
        let consider = |e: u32, out: &mut Vec<RayHit>, nearest: &mut Option<RayHit>| {
            let Some(h) = set.emitters[e as usize].hit(set, x, w) else { return };
            let hit = RayHit { emitter: e, dist: h.dist, radiance: h.radiance, pdf: h.pdf };
            if matches!(set.emitters[e as usize].shape, Shape::Triangle { .. }) {
                if h.dist < nearest.map_or(f32::INFINITY, |t| t.dist) {
                    *nearest = Some(hit);
                }
            } else {
                out.push(hit);
            }
        };
        for &e in &self.surfaces {
            consider(e, out, &mut nearest_triangle);
        }
        // Front to back (the nearer child's box first), so that the nearest triangle found
        // early prunes the boxes behind it: (node, distance at which the ray enters its box).
        let mut boxes: Vec<(u32, f32)> = Vec::with_capacity(64);
        if let Some(tree) = tree {
            for &root in &self.spatial_roots {
                if let Some(t) = slab(&tree.nodes[root as usize].bbox, x, inv, f32::INFINITY) {
                    boxes.push((root, t));
                }
                while let Some((k, entry)) = boxes.pop() {
                    let far = nearest_triangle.map_or(f32::INFINITY, |h| h.dist);
                    if entry > far {
                        continue;
                    }
                    let node = &tree.nodes[k as usize];
                    if node.is_leaf() {
                        consider(node.rep, out, &mut nearest_triangle);
                        continue;
                    }
                    let a = slab(&tree.nodes[node.left as usize].bbox, x, inv, far).map(|t| (node.left, t));
                    let b = slab(&tree.nodes[node.right as usize].bbox, x, inv, far).map(|t| (node.right, t));
                    match (a, b) {
                        (Some(a), Some(b)) => {
                            let (near, farther) = if a.1 <= b.1 { (a, b) } else { (b, a) };
                            boxes.push(farther);
                            boxes.push(near);
                        }
                        (Some(c), None) | (None, Some(c)) => boxes.push(c),
                        (None, None) => {}
                    }
                }
            }
        }
        if let Some(t) = nearest_triangle {
            // Lights behind the triangle are hidden by it; so is the world.
            let mut k = start;
            for i in start..out.len() {
                if out[i].dist < t.dist {
                    out[k] = out[i];
                    k += 1;
                }
            }
            out.truncate(k);
            out.push(t);
            return;
        }
        let sun = |s: u32, out: &mut Vec<RayHit>| {
            if let Some(h) = set.emitters[s as usize].hit(set, x, w) {
                out.push(RayHit { emitter: s, dist: h.dist, radiance: h.radiance, pdf: h.pdf });
            }
        };
        for &s in &self.suns {
            sun(s, out);
        }
        if let Some(tree) = tree {
            let mut stack: Vec<u32> = Vec::with_capacity(64);
            // A baked sun disc is thousands of small suns: only the boxes holding w are opened.
            for &root in &self.directional_roots {
                stack.push(root);
                while let Some(k) = stack.pop() {
                    let node = &tree.nodes[k as usize];
                    if !node.bbox.contains(w) {
                        continue;
                    }
                    if node.is_leaf() {
                        if matches!(set.emitters[node.rep as usize].shape, Shape::Sun { .. }) {
                            sun(node.rep, out);
                        }
                    } else {
                        stack.push(node.left);
                        stack.push(node.right);
                    }
                }
            }
        }
        if let (Some(env), true) = (set.env.as_ref(), self.tile > 0) {
            if let Some((px, py)) = env.pixel(w) {
                let key = (px / self.tile * self.tile, py / self.tile * self.tile);
                if let Some(&e) = self.regions.get(&key) {
                    if let Some(h) = set.emitters[e as usize].hit(set, x, w) {
                        out.push(RayHit { emitter: e, dist: h.dist, radiance: h.radiance, pdf: h.pdf });
                    }
                }
            }
        }
    }
}

/// Whether any leaf below `node` satisfies `f` (of its emitter).
fn subtree_any(tree: &LightTree, node: u32, f: &dyn Fn(usize) -> bool) -> bool {
    let mut stack = vec![node];
    while let Some(k) = stack.pop() {
        let n = &tree.nodes[k as usize];
        if n.is_leaf() {
            if f(n.rep as usize) {
                return true;
            }
        } else {
            stack.push(n.left);
            stack.push(n.right);
        }
    }
    false
}

/// Where the ray from `x` with inverse direction `inv` enters the box (0 from inside), if it
/// meets it before `far`. The box
/// is widened by a relative 1e-5 (plus a little absolute slack): the emitter tests are exact
/// in f64 and a point on a box face must not be lost to the f32 slab arithmetic.
#[inline]
fn slab(b: &Aabb, x: Vec3, inv: Vec3, far: f32) -> Option<f32> {
    let pad = |lo: f32, hi: f32| {
        let s = 1e-5 * (hi - lo).abs().max(lo.abs().max(hi.abs())) + 1e-6;
        (lo - s, hi + s)
    };
    let mut t0 = 0.0f32;
    let mut t1 = far;
    for (lo, hi, o, iv) in
        [(b.min.x, b.max.x, x.x, inv.x), (b.min.y, b.max.y, x.y, inv.y), (b.min.z, b.max.z, x.z, inv.z)]
    {
        let (lo, hi) = pad(lo, hi);
        if iv.is_infinite() {
            // Parallel to this slab: inside it or never.
            if o < lo || o > hi {
                return None;
            }
            continue;
        }
        let (a, c) = ((lo - o) * iv, (hi - o) * iv);
        let (near, farther) = if a <= c { (a, c) } else { (c, a) };
        t0 = t0.max(near);
        t1 = t1.min(farther);
        if !(t0 <= t1) {
            return None;
        }
    }
    Some(t0)
}
