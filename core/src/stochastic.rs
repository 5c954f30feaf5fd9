//! Stochastic lightcuts (Yuksel, HPG 2019) over a light tree whose leaves are the emitters
//! (`emitter.rs`), and the emitter reference: the integrators of issue 13.
//!
//! Per shading point:
//! 1. **Cut.** From the roots, the node of largest error bound `M_ub G_ub I` (Walter et al.
//!    2005, the bounds of `bounds.rs`) is replaced by its children while that bound exceeds
//!    `error_ratio` times the point's estimated total, or the cut is full. Leaves (emitters)
//!    are never refined. The estimated total is the sum of the cut nodes' importance
//!    (`importance`), so the cut depends on the bounds only, never on the random numbers or
//!    the visibility of this point: every estimate below is then unbiased whatever the cut.
//! 2. **Representatives.** For every cut node, one emitter is drawn by walking down its
//!    subtree, each child chosen with probability proportional to its importance at the
//!    point (Yuksel 2019; pbrt-v4's BVH light sampler does the same walk from the root), and
//!    one point is drawn on that emitter (`Emitter::sample`: by solid angle where it is well
//!    conditioned). The node's estimate is `M V L / (p_walk pdf)`: unbiased for the node's
//!    lights, and the sum over the cut is unbiased for all of them.
//! 3. **Visibility.** One shadow ray per sample, all in one wave (the protocol of
//!    `wavefront.rs`), scaled by the ray's transmittance.
//!
//! 4. **BSDF samples** (issue 14). A glossy point also draws one direction from its lobe
//!    (`Bsdf::sample_lobe`) and takes every emitter that direction meets (`emitter_hits.rs`):
//!    area lights, spheres, emissive triangles, suns with a cone, the world's regions. The lobe
//!    part of the material term is shared between the two strategies by the power heuristic
//!    (Veach 1995); the light strategy's density of a direction is the walk's probability of
//!    choosing its emitter (`leaf_probability`, the same arithmetic as the walk) times the
//!    emitter's own pdf.
//! 5. **Cosine samples.** A point with a Lambertian part near an emitter (`near_field`: a node
//!    of its cut is large against its distance) also draws one cosine-distributed direction,
//!    and the Lambertian part is shared the same way: a wall millimetres from an emissive tube
//!    sees the tube fill much of its hemisphere, where the walk spreads its probability over
//!    triangles facing away or hidden by the tube itself. Elsewhere diffuse points take light
//!    samples alone.
//!
//! The importance of a node at a point (the cut's estimated total) is its error bound with the
//! inverse square taken at the distance to the box centre, clamped to half the box diagonal,
//! instead of the distance to the box (the bound would give a huge weight to every box the
//! point is near or inside). The walks weigh children by a cheaper importance over the node's
//! bounding sphere, or for suns and the world's regions over the sphere of their box of
//! directions (`walk_importance`: on an emissive mesh the box bounds were three quarters of the
//! core's time). Both weigh the material as a Lambertian surface (`steer_of`: a glossy
//! lobe is left to the BSDF samples, as in Cycles' and pbrt-v4's light trees). Both are zero
//! only where no light of the node can reach the point, so no light that contributes is ever
//! skipped.
//!
//! Random numbers come from `sampler.rs`, keyed by (seed, pixel, sample) and the node: the
//! same scene and seed give the same pixels in any batch, thread or tile.
//!
//! `EmitterReference`: every emitter at every point, `samples` points each (delta emitters
//! one), with a shadow ray each, and `samples` BSDF samples per glossy point (multi-sample
//! MIS): the ground truth the stochastic cut converges to.
//!
//! Layer 9 (see `lib.rs`): the tree of `light_tree.rs` over `emitter.rs`'s leaves, the
//! bounds of `bounds.rs`, the points and materials of `shading.rs`, the protocol of
//! `wavefront.rs`, the numbers of `sampler.rs`.

// `!(x > 0.0)` is meant: it is true for NaN too, which must take the same path as zero.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::sync::Arc;

use rayon::prelude::*;

use crate::bounds::{cluster_bound_at, inverse_square_bound, PointFrame};
use crate::brdf::Bsdf;
use crate::emitter::{EmitterSample, EmitterSet};
use crate::emitter_hits::{EmitterIndex, RayHit};
use crate::geometry::frame;
use crate::light_tree::{LightTree, Node, NONE};
use crate::lights::LightKind;
use crate::sampler::{to_f32_unit, SampleKey};
use crate::shading::{
    material_term, shadow_ray, surface_epsilon, GroupParams, Receivers, ShadingParams, ShadingPoint, ShadowRay,
};
use crate::vec3::{DVec3, Rgb, Vec3};
use crate::wavefront::{check_answer, fraction, Component, Estimate, Integrator, Parts, RayBatch};

/// Points shaded per parallel task.
const CHUNK: usize = 64;

/// Per root of the tree: the kind and group of its leaves.
#[derive(Clone, Copy, Debug)]
struct TreeInfo {
    root: u32,
    kind: LightKind,
    group: u8,
}

fn tree_infos(set: &EmitterSet, tree: &LightTree) -> Vec<TreeInfo> {
    tree.roots
        .iter()
        .map(|&r| {
            let rep = tree.nodes[r as usize].rep as usize;
            TreeInfo { root: r, kind: set.emitters[rep].kind(), group: set.groups.get(rep).copied().unwrap_or(0) }
        })
        .collect()
}

/// The random-number streams of a point's BSDF samples: its glossy lobe's and its Lambertian
/// part's (node streams are below 2^32).
const BSDF_STREAM: u64 = 1 << 40;
const COSINE_STREAM: u64 = BSDF_STREAM + 1;

/// How a BSDF sample draws its direction: from the glossy lobe, or cosine-distributed about
/// the shading normal for the Lambertian part (the strategy that suits an emitter a few
/// millimetres away filling half the hemisphere, where light samples alone are noisy).
#[derive(Clone, Copy)]
enum Direction<'a> {
    Lobe(&'a Bsdf),
    Cosine,
}

/// The point's material has a Lambertian part.
#[inline]
fn has_lambert(sp: &ShadingPoint, b: Option<&Bsdf>) -> bool {
    match b {
        None => sp.albedo.iter().any(|&a| a > 0.0),
        Some(b) => b.has_diffuse(),
    }
}

/// The solid-angle density `cos / pi` of `cosine_direction` (0 below the shading horizon).
#[inline]
fn cosine_pdf(sp: &ShadingPoint, wi: Vec3) -> f64 {
    let n = DVec3::from(sp.normal).normalized_recip();
    let c = n.dot(DVec3::from(wi).normalized_recip());
    if c > 0.0 {
        c * std::f64::consts::FRAC_1_PI
    } else {
        0.0
    }
}

/// A cosine-distributed direction about the shading normal (Malley's method: a uniform point
/// of the unit disc lifted to the hemisphere).
#[inline]
fn cosine_direction(sp: &ShadingPoint, u: [f64; 2]) -> Option<Vec3> {
    let n = DVec3::from(sp.normal).normalized_recip();
    if n.dot(n) == 0.0 {
        return None;
    }
    let (t, b) = frame(n);
    let r = u[0].clamp(0.0, 1.0).sqrt();
    let phi = std::f64::consts::TAU * u[1];
    let z = (1.0 - u[0].clamp(0.0, 1.0)).max(0.0).sqrt();
    let w = (t * (r * phi.cos()) + b * (r * phi.sin()) + n * z).normalized_recip().to_f32();
    (w.is_finite() && w.length_squared() > 0.0 && cosine_pdf(sp, w) > 0.0).then_some(w)
}

/// A cut node whose box's radius is at least this fraction of its centre's distance (in direction
/// space for the world and suns) is near enough, or wide enough, that a cosine direction has a
/// fair chance to meet its emitters (a box of this size subtends about 0.2 sr).
const NEAR_FIELD_RATIO: f64 = 0.25;

/// The point takes a cosine sample (`Direction::Cosine`): some node of its cut is in its near
/// field (`NEAR_FIELD_RATIO`). Elsewhere, as on a floor under a small area light, the cosine
/// direction would almost never meet an emitter and its MIS weight would be near zero when it
/// did: a ray's cost for nothing. The choice depends on the cut only, i.e. on the point, so
/// each point's strategies and weights stay consistent (Veach 1995: MIS per point).
fn near_field(tree: &LightTree, infos: &[TreeInfo], cut: &[(u32, u16, f64)], sp: &ShadingPoint) -> bool {
    let k2 = NEAR_FIELD_RATIO * NEAR_FIELD_RATIO;
    cut.iter().any(|&(node, tk, _)| {
        let n = &tree.nodes[node as usize];
        let r2 = 0.25 * n.bbox.diagonal_squared() as f64;
        let d2 = match infos[tk as usize].kind {
            LightKind::Directional => 1.0,
            _ => {
                let c = n.bbox.center();
                (sp.position - c).length_squared() as f64
            }
        };
        r2 >= k2 * d2
    })
}

/// The power heuristic with exponent 2 (Veach 1995; what Cycles and pbrt-v4 use) for a
/// sample drawn with density `own` when the other strategy would have drawn it with density
/// `other` (each strategy's sample count folded into its density). Written as a ratio, so
/// that the densities of a near-mirror lobe (1e12) do not overflow when squared.
#[inline]
fn mis_weight(own: f64, other: f64) -> f64 {
    if !(own > 0.0) {
        return 0.0;
    }
    let r = other.max(0.0) / own;
    let w = 1.0 / (1.0 + r * r);
    if w.is_finite() {
        w
    } else {
        1.0
    }
}

/// The Lambertian reflectance that steers the cut and the walks of a point (`select_cut`,
/// `choose_leaf`, `leaf_probability`: the two walks must use the same): its albedo at a
/// diffuse point, white at a point with a glossy lobe of any width. As in the light trees of
/// Cycles (Estevez and Kulla 2018) and pbrt-v4, the material's lobe does not weigh the
/// clusters: BSDF samples with MIS take the highlights. Measured against the lobe's bound over
/// each cluster box for lobes below 0.4 rad (before 2026-12-25 13:00; README): glossy_hdri's
/// defaults 14.1% (raw) in 43 s -> 7.4% in 20 s, hdri_objects about 1.35x faster at equal
/// error, veach_plates the same; that bound was three quarters of the core on glossy scenes.
/// Not biased either way: the cut only chooses which nodes are sampled, and a Lambertian
/// weighting is zero only where the lobe is (below the shading horizon).
#[inline]
fn steer_of(sp: &ShadingPoint, b: Option<&Bsdf>) -> Rgb {
    match b {
        None => sp.albedo,
        Some(_) => [1.0; 3],
    }
}

/// (error bound, importance) of a node at a point whose material is weighed as a Lambertian
/// reflectance `albedo`; both 0 when no light of the node can reach the point (behind its
/// surface or its emitters).
#[inline]
fn steered_bound_and_importance(
    t: &TreeInfo, n: &Node, sp: &ShadingPoint, pf: &PointFrame, albedo: Rgb, prm: &ShadingParams,
) -> (f64, f64) {
    let w = albedo[0] as f64 * n.intensity[0] as f64
        + albedo[1] as f64 * n.intensity[1] as f64
        + albedo[2] as f64 * n.intensity[2] as f64;
    if w <= 0.0 {
        return (0.0, 0.0);
    }
    let bound = cluster_bound_at(t.kind, &n.bbox, &n.cone, pf, prm) * w;
    if !(bound > 0.0) {
        return (0.0, 0.0);
    }
    let bound = bound.min(f64::MAX);
    let imp = match t.kind {
        LightKind::Directional => bound,
        _ => {
            // Replace 1/d_min^2 (in the bound) by 1/d_centre^2, d_centre at least half the diagonal.
            let c = n.bbox.center();
            let d2 = (sp.position - c).length_squared() as f64;
            let r2 = 0.25 * n.bbox.diagonal_squared() as f64;
            let md = prm.min_distance as f64;
            let inv = 1.0 / d2.max(r2).max(md * md);
            bound * (inv / inverse_square_bound(&n.bbox, sp.position, prm))
        }
    };
    (bound, if imp.is_finite() { imp } else { f64::MAX })
}

/// Relative widening of a node's bounding sphere in `walk_importance`: the f32 box and the
/// f64 arithmetic round; a sphere a hair too large only makes the importance more cautious.
const SPHERE_SLACK: f64 = 1e-5;

/// `cos(max(0, a - b))` for angles `a` in [0, pi] and `b` in [0, pi] given by their cosines
/// and sines, clamped at 0 where `a - b` is beyond pi/2: the largest cosine between a
/// direction at angle `a` from an axis and any direction within `b` of that direction.
#[inline]
fn cos_reduced(cos_a: f64, sin_a: f64, cos_b: f64, sin_b: f64) -> f64 {
    if cos_a >= cos_b {
        return 1.0; // a <= b
    }
    (cos_a * cos_b + sin_a * sin_b).max(0.0)
}

/// The importance that steers the walk from a cut node down to an emitter (`choose_leaf`,
/// `leaf_probability`) at a diffuse point, for nodes of positions (omni and oriented lights):
/// the node's intensity weighed by the albedo, times the largest receiver cosine and emitter
/// cosine over the node's bounding *sphere*, over the squared distance to its centre clamped
/// to the radius, as the light trees of Cycles (Estevez and Kulla 2018) and pbrt-v4 weigh
/// their clusters. The cosines come from the angle the sphere subtends (sin = r / d) and the
/// emission cone's half-angle by angle-difference formulas: a few dot products and square
/// roots, where the box bounds of `steered_bound_and_importance` (the cut's error bound, kept for
/// the cut itself) cost about three quarters of a walk's time on an emissive mesh.
///
/// Zero only where no light of the node reaches the point: every light lies in the sphere, so
/// every direction from the point to one is within the subtended angle of the centre's, and
/// every emitter normal within the cone. A spot's cone only zeroes the points outside it
/// (its falloff is not weighed).
///
/// Directional nodes (suns, the world's regions: a box of unit directions) are weighed the
/// same way without distance: the intensity times the largest receiver cosine over the cone
/// from the origin that holds the box's bounding sphere, where the box bound cost a tenth of an
/// HDRI scene's core time in the walk (`cos_bound_box_frame`). The sphere holds the box, so this
/// is never below the box's largest cosine: zero only where every direction of the node is
/// below the horizon.
#[inline]
fn walk_importance(
    t: &TreeInfo, n: &Node, sp: &ShadingPoint, pf: &PointFrame, albedo: Rgb, prm: &ShadingParams,
) -> f64 {
    let w = albedo[0] as f64 * n.intensity[0] as f64
        + albedo[1] as f64 * n.intensity[1] as f64
        + albedo[2] as f64 * n.intensity[2] as f64;
    let normal = match pf.normal() {
        Some(v) if w > 0.0 => v,
        _ => return 0.0,
    };
    let c = DVec3::from(n.bbox.center());
    let r = 0.5 * (n.bbox.diagonal_squared() as f64).sqrt() * (1.0 + SPHERE_SLACK) + 1e-7;
    if t.kind == LightKind::Directional {
        let lc2 = c.dot(c);
        if lc2 <= r * r {
            return w; // the sphere holds the origin: directions all around
        }
        let lc = lc2.sqrt();
        let (sin_u, cos_u) = (r / lc, (1.0 - r * r / lc2).max(0.0).sqrt());
        let cos_i = normal.dot(c) / lc;
        let ci = cos_reduced(cos_i, (1.0 - cos_i * cos_i).max(0.0).sqrt(), cos_u, sin_u);
        let imp = w * ci;
        return if imp.is_finite() { imp } else { f64::MAX };
    }
    let to_c = c - DVec3::from(sp.position);
    let d2 = to_c.dot(to_c);
    let md = prm.min_distance as f64;
    let falloff = w / d2.max(r * r).max(md * md);
    if d2 <= r * r {
        return falloff; // inside the sphere: lights in every direction
    }
    let d = d2.sqrt();
    let (sin_u, cos_u) = (r / d, (1.0 - r * r / d2).max(0.0).sqrt());
    // Receiver: the normal against the directions to the sphere.
    let cos_i = normal.dot(to_c) / d;
    let ci = cos_reduced(cos_i, (1.0 - cos_i * cos_i).max(0.0).sqrt(), cos_u, sin_u);
    if !(ci > 0.0) {
        return 0.0;
    }
    // Emitter: the cone's normals against the directions from the sphere to the point.
    let ce = if n.cone.is_full() {
        1.0
    } else {
        let axis = DVec3::from(n.cone.axis);
        let len = axis.dot(axis).sqrt();
        if !(len > 0.0) {
            1.0
        } else {
            let cos_e = -axis.dot(to_c) / (len * d);
            let ch = (n.cone.cos_half as f64).clamp(-1.0, 1.0);
            let sh = (1.0 - ch * ch).max(0.0).sqrt();
            // The cone's half-angle plus the subtended angle, past pi: every direction.
            let (cos_b, sin_b) = (ch * cos_u - sh * sin_u, sh * cos_u + ch * sin_u);
            if sin_b < 0.0 {
                1.0
            } else {
                let reduced = cos_reduced(cos_e, (1.0 - cos_e * cos_e).max(0.0).sqrt(), cos_b, sin_b);
                match t.kind {
                    LightKind::Oriented => reduced,
                    // A spot: light only inside its cone (widened by the sphere), unweighted there.
                    _ => (cos_e >= cos_b - 1e-9) as u8 as f64,
                }
            }
        }
    };
    let imp = falloff * ci * ce;
    if imp.is_finite() {
        imp
    } else {
        f64::MAX
    }
}

#[derive(Clone, Copy, Debug)]
struct HeapEntry {
    bound: f64,
    node: u32,
    tree: u16,
    imp: f64,
}

impl PartialEq for HeapEntry {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for HeapEntry {}
impl PartialOrd for HeapEntry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for HeapEntry {
    /// Largest bound first; ties by node index (deterministic).
    fn cmp(&self, o: &Self) -> Ordering {
        self.bound.total_cmp(&o.bound).then_with(|| o.node.cmp(&self.node))
    }
}

/// One shading point's work: the samples that need a shadow ray, and what needed none.
#[derive(Default)]
struct PointWork {
    rays: Vec<(ShadowRay, Rgb, Component)>,
    open: Parts,
    cut_size: u32,
    evaluated: u32,
}

/// Chooses the cut of a point (step 1 of the module doc): (node, tree, importance) per cut node.
#[allow(clippy::too_many_arguments)]
fn select_cut(
    tree: &LightTree, infos: &[TreeInfo], params: &GroupParams, sp: &ShadingPoint, pf: &PointFrame, steer: Rgb,
    error_ratio: f64, max_cut: usize,
) -> Vec<(u32, u16, f64)> {
    let mut cut = Vec::new();
    let mut heap = BinaryHeap::new();
    let mut total = 0.0f64;
    for (k, t) in infos.iter().enumerate() {
        let n = &tree.nodes[t.root as usize];
        let (bound, imp) = steered_bound_and_importance(t, n, sp, pf, steer, params.of(t.group));
        if imp <= 0.0 {
            continue;
        }
        total += imp;
        let e = HeapEntry { bound, node: t.root, tree: k as u16, imp };
        if n.is_leaf() {
            cut.push((e.node, e.tree, e.imp));
        } else {
            heap.push(e);
        }
    }
    while let Some(top) = heap.peek() {
        if top.bound <= error_ratio * total || cut.len() + heap.len() + 1 > max_cut {
            break;
        }
        let e = heap.pop().unwrap();
        total -= e.imp;
        let t = &infos[e.tree as usize];
        let n = &tree.nodes[e.node as usize];
        for child in [n.left, n.right] {
            let cn = &tree.nodes[child as usize];
            let (bound, imp) = steered_bound_and_importance(t, cn, sp, pf, steer, params.of(t.group));
            if imp <= 0.0 {
                continue;
            }
            total += imp;
            let ce = HeapEntry { bound, node: child, tree: e.tree, imp };
            if cn.is_leaf() {
                cut.push((ce.node, ce.tree, ce.imp));
            } else {
                heap.push(ce);
            }
        }
        total = total.max(0.0);
    }
    cut.extend(heap.into_iter().map(|e| (e.node, e.tree, e.imp)));
    cut
}

/// Walks from `node` to a leaf, each child with probability proportional to its importance:
/// (leaf node, probability of the walk, `u` rescaled to the chosen leaf's interval: uniform
/// in [0, 1) again and independent of the choice, to be used again), or `None` when no child
/// can contribute.
#[allow(clippy::too_many_arguments)]
fn choose_leaf(
    tree: &LightTree, t: &TreeInfo, mut node: u32, mut u: f64, sp: &ShadingPoint, pf: &PointFrame, steer: Rgb,
    prm: &ShadingParams,
) -> Option<(u32, f64, f64)> {
    let mut p = 1.0f64;
    loop {
        let n = &tree.nodes[node as usize];
        if n.is_leaf() {
            return Some((node, p, u));
        }
        let ia = walk_importance(t, &tree.nodes[n.left as usize], sp, pf, steer, prm);
        let ib = walk_importance(t, &tree.nodes[n.right as usize], sp, pf, steer, prm);
        let s = ia + ib;
        if !(s > 0.0) {
            return None;
        }
        let pa = ia / s;
        if u < pa {
            node = n.left;
            p *= pa;
            u = (u / pa).min(1.0 - f64::EPSILON);
        } else {
            node = n.right;
            p *= 1.0 - pa;
            u = ((u - pa) / (1.0 - pa)).clamp(0.0, 1.0 - f64::EPSILON);
        }
        if !(p > 0.0) {
            return None;
        }
    }
}

/// Adds a sample of weight `w` (1 / the probability it was drawn with) to a point's work,
/// the material's Lambertian part and glossy lobe weighted by `weights` (`material_term`).
#[inline]
#[allow(clippy::too_many_arguments)]
fn add_sample(
    work: &mut PointWork, set: &EmitterSet, rep: usize, s: &EmitterSample, w: f64, comp: Component, sp: &ShadingPoint,
    b: Option<&Bsdf>, prm: &ShadingParams, weights: [f64; 2],
) {
    let m = material_term(sp, b, s.wi, weights, prm);
    let v: [f64; 3] = std::array::from_fn(|c| m[c] as f64 * s.value[c] as f64 * w);
    if !(v[0] > 0.0 || v[1] > 0.0 || v[2] > 0.0) || !v.iter().all(|x| x.is_finite()) {
        return;
    }
    let e = &set.emitters[rep];
    if e.cast_shadow {
        let vf = [v[0] as f32, v[1] as f32, v[2] as f32];
        work.rays.push((shadow_ray(sp, s.wi, s.dist, prm, e.touching), vf, comp));
    } else {
        work.open.add(comp, v);
    }
}

/// What every point of an integrator shares (read-only while shading).
struct Scene {
    set: Arc<EmitterSet>,
    rx: Receivers,
    params: GroupParams,
    keys: Vec<SampleKey>,
}

/// The batch in flight and the results (mutated between batches only).
struct Batches {
    cursor: usize,
    /// Per point of the batch in flight: (index, parts needing no ray, cut size, samples).
    points: Vec<(u32, Parts, u32, u32)>,
    /// Per ray of the batch in flight: (point, value, component).
    owners: Vec<(u32, Rgb, Component)>,
    estimate: Estimate,
    /// Shadow rays per point so far (sizes the next batch).
    rays_per_point: f64,
}

impl Scene {
    fn new(set: Arc<EmitterSet>, rx: Receivers, params: ShadingParams, keys: Vec<SampleKey>) -> Scene {
        assert_eq!(keys.len(), rx.len(), "one sample key per shading point");
        Scene { set, rx, params: GroupParams::new(params), keys }
    }
}

impl Batches {
    fn new(n: usize) -> Batches {
        Batches { cursor: 0, points: Vec::new(), owners: Vec::new(), estimate: Estimate::new(n), rays_per_point: 64.0 }
    }

    /// The next batch: the points from `cursor` whose rays fit about `max_rays`, shaded by
    /// `shade` in parallel. Each point is shaded in one wave.
    fn next_rays<F>(&mut self, n: usize, max_rays: usize, shade: F) -> Option<RayBatch>
    where
        F: Fn(usize) -> PointWork + Sync,
    {
        assert!(self.owners.is_empty() && self.points.is_empty(), "next_rays called before set_visibility");
        if self.cursor >= n {
            return None;
        }
        let want = ((max_rays as f64 / self.rays_per_point.max(1.0)) as usize).max(CHUNK).min(n - self.cursor);
        let range = self.cursor..self.cursor + want;
        self.cursor += want;
        let works: Vec<PointWork> = range.clone().into_par_iter().with_min_len(CHUNK).map(&shade).collect();
        let total: usize = works.iter().map(|w| w.rays.len()).sum();
        self.rays_per_point = 0.5 * self.rays_per_point + 0.5 * (total as f64 / want as f64);
        let mut batch = RayBatch::with_capacity(total);
        self.owners.reserve(total);
        for (i, w) in range.zip(works) {
            for (r, v, c) in &w.rays {
                batch.push(r);
                self.owners.push((i as u32, *v, *c));
            }
            self.points.push((i as u32, w.open, w.cut_size, w.evaluated));
        }
        Some(batch)
    }

    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String> {
        check_answer(transmittance.len(), self.owners.len())?;
        let points = std::mem::take(&mut self.points);
        let owners = std::mem::take(&mut self.owners);
        // The points of a batch are consecutive: index minus the first is their slot.
        let first = points.first().map(|p| p.0).unwrap_or(0);
        let mut parts: Vec<Parts> = points.iter().map(|p| p.1).collect();
        let mut rays = vec![0u32; points.len()];
        for ((i, v, c), &t) in owners.iter().zip(transmittance) {
            let k = (*i - first) as usize;
            rays[k] += 1;
            if t > 0.0 {
                let s = t as f64;
                parts[k].add(*c, [v[0] as f64 * s, v[1] as f64 * s, v[2] as f64 * s]);
            }
        }
        for (k, p) in points.iter().enumerate() {
            self.estimate.store(p.0 as usize, &parts[k], rays[k], p.3, p.2);
        }
        Ok(())
    }

    fn progress(&self, n: usize) -> f64 {
        fraction(self.cursor as u64, n as u64)
    }
}

/// Stochastic lightcuts (module doc).
pub struct StochasticIntegrator {
    scene: Scene,
    batches: Batches,
    tree: Arc<LightTree>,
    infos: Vec<TreeInfo>,
    error_ratio: f32,
    max_cut: u32,
    /// BSDF samples with multiple importance sampling (`None`: light samples only).
    index: Option<EmitterIndex>,
    /// Cosine samples for the Lambertian parts: only where an emitter has an extent (a delta
    /// light is never met by a direction: the samples would be wasted rays), and then only at
    /// points in the near field of their cut (`near_field`).
    cosine: bool,
}

impl StochasticIntegrator {
    /// `keys`: one per point (seed, pixel, sample); `error_ratio` and `max_cut` choose the cut;
    /// `bsdf_sampling`: one BSDF sample per glossy point and one cosine sample per point with a
    /// Lambertian part near an emitter (`near_field`), each combined with the cut's samples by
    /// multiple importance sampling (module doc).
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        set: Arc<EmitterSet>, tree: Arc<LightTree>, rx: Receivers, params: ShadingParams, keys: Vec<SampleKey>,
        error_ratio: f32, max_cut: u32, bsdf_sampling: bool,
    ) -> Self {
        let infos = tree_infos(&set, &tree);
        let cosine = bsdf_sampling && set.emitters.iter().any(|e| !e.is_delta());
        let index = (bsdf_sampling && (rx.bsdfs.is_some() || cosine)).then(|| EmitterIndex::new(&set, Some(&tree)));
        let n = rx.len();
        StochasticIntegrator {
            scene: Scene::new(set, rx, params, keys),
            batches: Batches::new(n),
            tree,
            infos,
            error_ratio,
            max_cut: max_cut.max(1),
            index,
            cosine,
        }
    }
}

/// The probability that the walk of `choose_leaf` from the cut reaches `leaf`: the product
/// of the child probabilities from the cut node above it down to it (0 when no cut node is
/// above it). `cut` is sorted by node. The same arithmetic as `choose_leaf`, so that the
/// two agree exactly (pbrt-v4's `BVHLightSampler::PMF` does the same from the root).
#[allow(clippy::too_many_arguments)]
fn leaf_probability(
    tree: &LightTree, infos: &[TreeInfo], index: &EmitterIndex, cut: &[(u32, u16)], leaf: u32, sp: &ShadingPoint,
    pf: &PointFrame, steer: Rgb, params: &GroupParams,
) -> f64 {
    let mut path: Vec<u32> = Vec::with_capacity(32);
    let mut k = leaf;
    let (top, tk) = loop {
        if k == NONE {
            return 0.0;
        }
        if let Ok(i) = cut.binary_search_by_key(&k, |c| c.0) {
            break (k, cut[i].1);
        }
        path.push(k);
        k = index.parent[k as usize];
    };
    let t = &infos[tk as usize];
    let prm = params.of(t.group);
    let mut p = 1.0f64;
    let mut node = top;
    for &child in path.iter().rev() {
        let n = &tree.nodes[node as usize];
        let ia = walk_importance(t, &tree.nodes[n.left as usize], sp, pf, steer, prm);
        let ib = walk_importance(t, &tree.nodes[n.right as usize], sp, pf, steer, prm);
        let s = ia + ib;
        if !(s > 0.0) {
            return 0.0;
        }
        let pa = ia / s;
        p *= if child == n.left { pa } else { 1.0 - pa };
        node = child;
    }
    p
}

/// Adds one BSDF sample of a glossy point (`u` its uniforms): every emitter its direction
/// meets, weighted by the power heuristic against `light_pdf(hit)` (the density with which
/// the light strategy draws the same direction, its sample count folded in), times
/// `1 / (count * pdf)`, `count` the BSDF samples the point takes.
#[allow(clippy::too_many_arguments)]
fn add_bsdf_sample<F>(
    work: &mut PointWork, set: &EmitterSet, tree: Option<&LightTree>, index: &EmitterIndex, params: &GroupParams,
    sp: &ShadingPoint, glossy: Option<&Bsdf>, how: Direction, u: [f64; 3], count: u32, light_pdf: F,
) where
    F: Fn(&RayHit) -> f64,
{
    // The stratified pair of the stream (`SampleKey::get3`).
    let drawn = match how {
        Direction::Lobe(b) => b.sample_lobe([u[1], u[2]]).map(|wi| (wi, b.lobe_pdf(wi))),
        Direction::Cosine => cosine_direction(sp, [u[1], u[2]]).map(|wi| (wi, cosine_pdf(sp, wi))),
    };
    let Some((wi, pb)) = drawn else { return };
    if !(pb > 0.0) {
        return;
    }
    let mut hits = Vec::new();
    index.hits(set, tree, sp.position, wi, &mut hits);
    let mb = pb * count as f64;
    for h in &hits {
        let e = &set.emitters[h.emitter as usize];
        let group = set.groups.get(h.emitter as usize).copied().unwrap_or(0);
        let prm = params.of(group);
        if !e.faces(sp.position, surface_epsilon(sp, prm)) {
            continue; // as the light samples: the emitter the point lies on
        }
        let w = mis_weight(mb, light_pdf(h)) / mb;
        // The part of the material this strategy estimates (the other part has its own).
        let weights = match how {
            Direction::Lobe(_) => [0.0, w],
            Direction::Cosine => [w, 0.0],
        };
        let m = material_term(sp, glossy, wi, weights, prm);
        let v: [f64; 3] = std::array::from_fn(|c| m[c] as f64 * h.radiance[c] as f64);
        if !(v[0] > 0.0 || v[1] > 0.0 || v[2] > 0.0) || !v.iter().all(|x| x.is_finite()) {
            continue;
        }
        let comp = Component::of(e.kind(), group);
        if e.cast_shadow {
            let vf = [v[0] as f32, v[1] as f32, v[2] as f32];
            work.rays.push((shadow_ray(sp, wi, h.dist, prm, e.touching), vf, comp));
        } else {
            work.open.add(comp, v);
        }
    }
}

/// The material weights of a light sample drawn with density `light` (its count folded in):
/// the lobe shares with `count` BSDF samples of the lobe, the Lambertian part with `count`
/// cosine samples where `lambert` (else it is the light tree's alone). Delta emitters (no
/// density) are the light samples' alone.
#[inline]
fn light_weights(
    lobe: Option<&Bsdf>, lambert: bool, sp: &ShadingPoint, s: &EmitterSample, light: f64, count: u32,
) -> [f64; 2] {
    if !s.pdf.is_finite() {
        return [1.0, 1.0];
    }
    let wl = if lambert { mis_weight(light, cosine_pdf(sp, s.wi) * count as f64) } else { 1.0 };
    let wg = match lobe {
        Some(b) => mis_weight(light, b.lobe_pdf(s.wi) * count as f64),
        None => 1.0,
    };
    [wl, wg]
}

#[allow(clippy::too_many_arguments)]
fn shade_stochastic(
    c: &Scene, tree: &LightTree, infos: &[TreeInfo], error_ratio: f32, max_cut: u32, index: Option<&EmitterIndex>,
    cosine: bool, i: usize,
) -> PointWork {
    let sp = &c.rx.points[i];
    let b = c.rx.glossy(i);
    let pf = PointFrame::new(sp);
    let key = c.keys[i];
    let steer = steer_of(sp, b);
    let cut = select_cut(tree, infos, &c.params, sp, &pf, steer, error_ratio as f64, max_cut as usize);
    let mut work = PointWork { cut_size: cut.len() as u32, ..PointWork::default() };
    let lobe = index.and(b).filter(|b| b.has_lobe());
    let lambert = cosine && index.is_some() && has_lambert(sp, b) && near_field(tree, infos, &cut, sp);
    for &(node, tk, _) in &cut {
        let t = &infos[tk as usize];
        let prm = c.params.of(t.group);
        let u = key.get3(node as u64);
        let Some((leaf, p, u_rest)) = choose_leaf(tree, t, node, u[0], sp, &pf, steer, prm) else { continue };
        let rep = tree.nodes[leaf as usize].rep as usize;
        work.evaluated += 1;
        let e = &c.set.emitters[rep];
        if !e.faces(sp.position, surface_epsilon(sp, prm)) {
            continue;
        }
        // The point on the emitter gets the stratified pair and, as a third number (a world
        // region's position inside its pixel), what the walk left of u[0]: u[0] itself lies in
        // the chosen leaf's interval, so it would tie that position to the choice.
        let uv = [to_f32_unit(u[1]), to_f32_unit(u[2]), to_f32_unit(u_rest)];
        let Some(s) = e.sample(&c.set, sp.position, uv, prm.min_distance) else { continue };
        let weights = light_weights(lobe, lambert, sp, &s, p * s.pdf as f64, 1);
        add_sample(&mut work, &c.set, rep, &s, 1.0 / p, Component::of(t.kind, t.group), sp, b, prm, weights);
    }
    if let Some(index) = index.filter(|_| lobe.is_some() || lambert) {
        let mut sorted: Vec<(u32, u16)> = cut.iter().map(|&(n, t, _)| (n, t)).collect();
        sorted.sort_unstable_by_key(|c| c.0);
        let light_pdf = |h: &RayHit| {
            let leaf = index.leaf_of.get(h.emitter as usize).copied().unwrap_or(NONE);
            leaf_probability(tree, infos, index, &sorted, leaf, sp, &pf, steer, &c.params) * h.pdf as f64
        };
        if let Some(bb) = lobe {
            let u = key.get3(BSDF_STREAM);
            add_bsdf_sample(
                &mut work,
                &c.set,
                Some(tree),
                index,
                &c.params,
                sp,
                b,
                Direction::Lobe(bb),
                u,
                1,
                light_pdf,
            );
        }
        if lambert {
            let u = key.get3(COSINE_STREAM);
            add_bsdf_sample(&mut work, &c.set, Some(tree), index, &c.params, sp, b, Direction::Cosine, u, 1, light_pdf);
        }
    }
    work
}

impl Integrator for StochasticIntegrator {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        let (c, tree, infos, ratio, max_cut, index, cosine) = (
            &self.scene,
            &*self.tree,
            &self.infos[..],
            self.error_ratio,
            self.max_cut,
            self.index.as_ref(),
            self.cosine,
        );
        self.batches
            .next_rays(c.rx.len(), max_rays, |i| shade_stochastic(c, tree, infos, ratio, max_cut, index, cosine, i))
    }

    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String> {
        self.batches.set_visibility(transmittance)
    }

    fn progress(&self) -> f64 {
        self.batches.progress(self.scene.rx.len())
    }

    fn estimate(&self) -> &Estimate {
        &self.batches.estimate
    }
}

/// Every emitter at every point (module doc): the ground truth of the stochastic cut.
pub struct EmitterReference {
    scene: Scene,
    batches: Batches,
    kinds_groups: Vec<(LightKind, u8)>,
    samples: u32,
    index: Option<EmitterIndex>,
}

impl EmitterReference {
    /// `samples`: points per emitter per shading point (delta emitters take one), and with
    /// `bsdf_sampling` as many BSDF samples per glossy point, combined by multiple importance
    /// sampling.
    pub fn new(
        set: Arc<EmitterSet>, rx: Receivers, params: ShadingParams, keys: Vec<SampleKey>, samples: u32,
        bsdf_sampling: bool,
    ) -> Self {
        let kinds_groups =
            set.emitters.iter().enumerate().map(|(i, e)| (e.kind(), set.groups.get(i).copied().unwrap_or(0))).collect();
        let index = (bsdf_sampling && rx.bsdfs.is_some()).then(|| EmitterIndex::new(&set, None));
        let n = rx.len();
        EmitterReference {
            scene: Scene::new(set, rx, params, keys),
            batches: Batches::new(n),
            kinds_groups,
            samples: samples.max(1),
            index,
        }
    }
}

fn shade_reference(
    c: &Scene, kinds_groups: &[(LightKind, u8)], samples: u32, index: Option<&EmitterIndex>, i: usize,
) -> PointWork {
    let sp = &c.rx.points[i];
    let b = c.rx.glossy(i);
    let key = c.keys[i];
    let mut work = PointWork::default();
    let lobe = index.and(b).filter(|b| b.has_lobe());
    let count = |e: &crate::emitter::Emitter| if e.is_delta() { 1 } else { samples };
    for (k, e) in c.set.emitters.iter().enumerate() {
        let (kind, group) = kinds_groups[k];
        let prm = c.params.of(group);
        let n = count(e);
        work.evaluated += 1;
        if !e.faces(sp.position, surface_epsilon(sp, prm)) {
            continue;
        }
        for j in 0..n {
            let u = key.get3_at(k as u64, j, n);
            let uv = [to_f32_unit(u[1]), to_f32_unit(u[2]), to_f32_unit(u[0])];
            if let Some(s) = e.sample(&c.set, sp.position, uv, prm.min_distance) {
                let weights = light_weights(lobe, false, sp, &s, n as f64 * s.pdf as f64, samples);
                add_sample(&mut work, &c.set, k, &s, 1.0 / n as f64, Component::of(kind, group), sp, b, prm, weights);
            }
        }
    }
    if let (Some(bb), Some(index)) = (lobe, index) {
        let light_pdf = |h: &RayHit| count(&c.set.emitters[h.emitter as usize]) as f64 * h.pdf as f64;
        for j in 0..samples {
            let u = key.get3_at(BSDF_STREAM, j, samples);
            add_bsdf_sample(
                &mut work,
                &c.set,
                None,
                index,
                &c.params,
                sp,
                b,
                Direction::Lobe(bb),
                u,
                samples,
                light_pdf,
            );
        }
    }
    work.cut_size = c.set.emitters.len() as u32;
    work
}

impl Integrator for EmitterReference {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        let (c, kg, samples, index) = (&self.scene, &self.kinds_groups[..], self.samples, self.index.as_ref());
        self.batches.next_rays(c.rx.len(), max_rays, |i| shade_reference(c, kg, samples, index, i))
    }

    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String> {
        self.batches.set_visibility(transmittance)
    }

    fn progress(&self) -> f64 {
        self.batches.progress(self.scene.rx.len())
    }

    fn estimate(&self) -> &Estimate {
        &self.batches.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::brdf::{Material, Principled};
    use crate::emitter::{Emitter, Shape};
    use crate::environment::EnvMap;
    use crate::lights::Spot;
    use crate::vec3::Vec3;
    use crate::wavefront::run_with;

    fn v(x: f32, y: f32, z: f32) -> Vec3 {
        Vec3::new(x, y, z)
    }

    fn emitter(shape: Shape, position: Vec3, normal: Vec3, radiance: Rgb) -> Emitter {
        Emitter { shape, position, normal, radiance, spot: Spot::NONE, cast_shadow: true, touching: false }
    }

    /// A rectangle, a disk, a sphere, a soft sphere, an emissive triangle, a sun with a cone
    /// and a world map: every kind a BSDF sample can meet.
    fn scene() -> EmitterSet {
        let down = v(0.0, 0.0, -1.0);
        let mut set = EmitterSet::default();
        set.emitters.push(emitter(
            Shape::Rect { corner: v(-0.6, -0.4, 2.0), ex: v(1.2, 0.0, 0.0), ey: v(0.0, 0.8, 0.0) },
            v(0.0, 0.0, 2.0),
            down,
            [4.0, 3.0, 2.0],
        ));
        set.emitters.push(emitter(
            Shape::Ellipse { ax: v(0.3, 0.0, 0.0), ay: v(0.0, 0.2, 0.0) },
            v(-1.5, 0.5, 1.2),
            down,
            [6.0; 3],
        ));
        set.emitters.push(emitter(
            Shape::Sphere { radius: 0.25, soft: false },
            v(1.4, 0.2, 1.0),
            down,
            [20.0, 10.0, 5.0],
        ));
        set.emitters.push(emitter(Shape::Sphere { radius: 0.15, soft: true }, v(-0.3, -1.6, 0.9), down, [30.0; 3]));
        let (a, b, c) = (v(0.5, 1.0, 1.5), v(1.5, 1.2, 1.6), v(0.8, 1.8, 1.4));
        let n = (b - a).cross(c - a).normalized();
        let n = if n.z > 0.0 { -n } else { n };
        let (b, c) = if (b - a).cross(c - a).dot(n) > 0.0 { (b, c) } else { (c, b) };
        set.emitters.push(emitter(
            Shape::Triangle { a, b, c, uv: [[0.0; 2]; 3], texture: crate::emitter::NO_TEXTURE },
            a,
            n,
            [3.0; 3],
        ));
        let sun = v(0.3, -0.2, 0.9).normalized();
        set.emitters.push(emitter(Shape::Sun { cos_half: 0.995 }, sun, sun, [2.0, 2.0, 1.5]));
        let (w, h) = (16u32, 8u32);
        let pixels = (0..w * h).map(|i| [0.05 + 0.02 * (i % w) as f32, 0.1, 0.02 * (i / w) as f32 + 0.01]).collect();
        let map = EnvMap::new(w, h, pixels).unwrap();
        set.env_regions = map.regions(4);
        for r in 0..set.env_regions.len() {
            set.emitters.push(emitter(Shape::Env { region: r as u32 }, v(0.0, 0.0, 1.0), v(0.0, 0.0, 1.0), [1.0; 3]));
        }
        set.env = Some(map);
        set
    }

    fn receivers() -> Receivers {
        let up = v(0.0, 0.0, 1.0);
        let principled = |base_color: [f32; 3], metallic: f32, roughness: f32| {
            Material::Principled(Principled {
                base_color,
                metallic,
                roughness,
                specular_ior_level: 0.5,
                ior: 1.5,
                specular_tint: [1.0; 3],
                multiscatter: true,
            })
        };
        let mats = [
            Material::Glossy { color: [0.9, 0.8, 0.7], roughness: 0.15, multiscatter: false },
            principled([0.8, 0.6, 0.3], 1.0, 0.3),
            principled([0.2, 0.4, 0.6], 0.0, 0.2),
            Material::Phong { kd: [0.2; 3], ks: [0.6; 3], exponent: 60.0 },
            Material::Ward { kd: [0.1; 3], ks: [0.5; 3], alpha: 0.15 },
            // A wide lobe.
            principled([0.7, 0.7, 0.2], 0.0, 0.8),
            // Lambertian only: the diffuse path, light samples and a cosine sample by MIS.
            Material::Diffuse { albedo: [0.6, 0.5, 0.4] },
        ];
        let mut points = Vec::new();
        let mut bsdfs = Vec::new();
        for (k, m) in mats.iter().enumerate() {
            let p = v(-0.4 + 0.2 * k as f32, 0.1 * k as f32 - 0.2, 0.0);
            let eye = v(2.5 - k as f32, -2.0, 1.5);
            points.push(ShadingPoint::new(p, up, up, [0.5; 3]));
            bsdfs.push(Bsdf::new(&m.sanitized().unwrap(), (eye - p).normalized(), up));
        }
        let mut rx = Receivers::diffuse(points);
        rx.set_materials(bsdfs);
        rx
    }

    fn tree_of(set: &EmitterSet) -> LightTree {
        let leaves: Vec<_> = set.emitters.iter().map(|e| e.leaf(set)).collect();
        LightTree::build_leaves(&leaves, &[], 7)
    }

    /// Per point: the mean and standard error (per channel sum) of `keys` independent
    /// estimates of an integrator built by `make(keys of one sample index)`.
    fn mean_and_error<F, I>(n: usize, runs: u32, make: F) -> Vec<(f64, f64)>
    where
        F: Fn(Vec<SampleKey>) -> I,
        I: Integrator,
    {
        let mut sum = vec![0.0f64; n];
        let mut sum2 = vec![0.0f64; n];
        for s in 0..runs {
            let keys = (0..n).map(|i| SampleKey { seed: 11, pixel: i as u64, sample: s }).collect();
            let mut integ = make(keys);
            run_with(&mut integ, 1 << 16, |b| vec![true; b.len()]);
            for (i, r) in integ.estimate().radiance.iter().enumerate() {
                let x = (r[0] + r[1] + r[2]) as f64;
                sum[i] += x;
                sum2[i] += x * x;
            }
        }
        let r = runs as f64;
        sum.iter()
            .zip(&sum2)
            .map(|(&s, &s2)| {
                let m = s / r;
                (m, ((s2 / r - m * m).max(0.0) / (r - 1.0)).sqrt())
            })
            .collect()
    }

    /// Per point, `int M(w) L(w) dw` over the upper hemisphere (every point's normal is +Z)
    /// by the midpoint rule on an equal-area grid of `m` x `2 m` cells (z, azimuth), L the
    /// radiance of every emitter the direction meets (all visible), summed over RGB.
    fn quadrature(set: &EmitterSet, tree: &LightTree, rx: &Receivers, m: usize) -> Vec<f64> {
        let index = EmitterIndex::new(set, Some(tree));
        let params = ShadingParams::default();
        (0..rx.len())
            .into_par_iter()
            .map(|i| {
                let mut hits = Vec::new();
                let mut acc = 0.0f64;
                for a in 0..m {
                    let z = (a as f64 + 0.5) / m as f64;
                    let r = (1.0 - z * z).sqrt();
                    for c in 0..2 * m {
                        let phi = std::f64::consts::PI * (c as f64 + 0.5) / m as f64;
                        let w = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
                        hits.clear();
                        index.hits(set, Some(tree), rx.points[i].position, w, &mut hits);
                        if hits.is_empty() {
                            continue;
                        }
                        let f = material_term(&rx.points[i], rx.glossy(i), w, [1.0, 1.0], &params);
                        for h in &hits {
                            acc += (0..3).map(|k| f[k] as f64 * h.radiance[k] as f64).sum::<f64>();
                        }
                    }
                }
                acc * std::f64::consts::TAU / (2 * m * m) as f64
            })
            .collect()
    }

    #[test]
    fn bsdf_sampling_with_mis_is_unbiased_for_every_emitter_kind() {
        let set = Arc::new(scene());
        let tree = Arc::new(tree_of(&set));
        let rx = receivers();
        let n = rx.len();
        let p = ShadingParams::default();
        let truth = quadrature(&set, &tree, &rx, 1024);
        let light_only = mean_and_error(n, 400, |k| EmitterReference::new(set.clone(), rx.clone(), p, k, 16, false));
        let reference_mis = mean_and_error(n, 400, |k| EmitterReference::new(set.clone(), rx.clone(), p, k, 16, true));
        let stochastic_mis = mean_and_error(n, 4000, |k| {
            StochasticIntegrator::new(set.clone(), tree.clone(), rx.clone(), p, k, 0.02, 64, true)
        });
        for i in 0..n {
            let a = truth[i];
            assert!(a > 0.0, "point {i}: no light");
            for (name, (b, sb)) in [
                ("light sampling", light_only[i]),
                ("reference+MIS", reference_mis[i]),
                ("stochastic+MIS", stochastic_mis[i]),
            ] {
                // 4 standard errors, and 0.3% for the quadrature (edges of the shapes).
                let tol = 4.0 * sb + 3e-3 * a;
                assert!((a - b).abs() <= tol, "point {i}: {name} {b} +- {sb} vs quadrature {a} (tol {tol})");
            }
        }
    }

    #[test]
    fn mis_lowers_the_noise_of_sharp_reflections() {
        let set = Arc::new(scene());
        let tree = Arc::new(tree_of(&set));
        let rx = receivers();
        let p = ShadingParams::default();
        let off = mean_and_error(rx.len(), 300, |k| {
            StochasticIntegrator::new(set.clone(), tree.clone(), rx.clone(), p, k, 0.02, 64, false)
        });
        let on = mean_and_error(rx.len(), 300, |k| {
            StochasticIntegrator::new(set.clone(), tree.clone(), rx.clone(), p, k, 0.02, 64, true)
        });
        // Point 0 is the sharpest GGX lobe (roughness 0.15) facing the rectangle and the world.
        assert!(on[0].1 < 0.7 * off[0].1, "standard error with MIS {} vs without {}", on[0].1, off[0].1);
    }

    /// An open tube of two-sided emissive triangles (the convergence benchmark's ceiling tube:
    /// radius 2 cm, 48 x 10 quads, 3 mm under a ceiling at z = 2), as emitters and as occluders.
    fn emissive_tube() -> (EmitterSet, Vec<[Vec3; 3]>) {
        let (segs, secs, r, len) = (48usize, 10usize, 0.02f32, 1.1f32);
        let c0 = v(-0.55, 0.2, 2.0 - 0.003 - r);
        let at = |k: usize, s: usize| {
            let a = std::f32::consts::TAU * s as f32 / segs as f32;
            c0 + v(len * k as f32 / secs as f32, r * a.cos(), r * a.sin())
        };
        let mut set = EmitterSet::default();
        let mut tris = Vec::new();
        for k in 0..secs {
            for s in 0..segs {
                let q = [at(k, s), at(k, (s + 1) % segs), at(k + 1, (s + 1) % segs), at(k + 1, s)];
                for t in [[q[0], q[1], q[2]], [q[0], q[2], q[3]]] {
                    tris.push(t);
                    for (a, b, c) in [(t[0], t[1], t[2]), (t[0], t[2], t[1])] {
                        let n = (b - a).cross(c - a).normalized();
                        let shape = Shape::Triangle { a, b, c, uv: [[0.0; 2]; 3], texture: crate::emitter::NO_TEXTURE };
                        set.emitters.push(emitter(shape, a, n, [15.0; 3]));
                    }
                }
            }
        }
        (set, tris)
    }

    /// Visibility of a batch against triangles (Moller-Trumbore, brute force).
    fn visible(b: &RayBatch, tris: &[[Vec3; 3]]) -> Vec<bool> {
        let hits = |o: Vec3, d: Vec3, tfar: f32, t: &[Vec3; 3]| {
            let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
            let p = d.cross(e2);
            let det = e1.dot(p);
            if det.abs() < 1e-12 {
                return false;
            }
            let s = o - t[0];
            let (u, q) = (s.dot(p) / det, s.cross(e1));
            let w = d.dot(q) / det;
            let t = e2.dot(q) / det;
            u >= 0.0 && w >= 0.0 && u + w <= 1.0 && t > 0.0 && t < tfar
        };
        (0..b.len())
            .map(|i| {
                let o = v(b.origins[3 * i], b.origins[3 * i + 1], b.origins[3 * i + 2]);
                let d = v(b.directions[3 * i], b.directions[3 * i + 1], b.directions[3 * i + 2]);
                !tris.iter().any(|t| hits(o, d, b.tfar[i], t))
            })
            .collect()
    }

    #[test]
    fn cosine_samples_tame_the_near_field_of_an_emissive_mesh() {
        // Ceiling points 1.4 cm and 28 cm from the tube, with a cut of one node (every emitter
        // drawn by the walk from the root): the tube fills 40% of the near point's cosine-weighted
        // hemisphere, but a walk spreads its probability over 1,920 triangles, most of them
        // facing away or hidden by the tube itself (README "Convergence", emissive_cornell).
        let (set, tris) = emissive_tube();
        let set = Arc::new(set);
        let tree = Arc::new(tree_of(&set));
        let down = v(0.0, 0.0, -1.0);
        let pts = [0.225f32, 0.5].map(|y| ShadingPoint::new(v(0.03, y, 2.0), down, down, [0.73; 3]));
        let rx = Receivers::diffuse(pts.to_vec());
        let p = ShadingParams::default();
        let stats = |mis: bool, runs: u32| {
            let (mut s1, mut s2) = ([0.0f64; 2], [0.0f64; 2]);
            for s in 0..runs {
                let keys = (0..2).map(|i| SampleKey { seed: 5, pixel: i, sample: s }).collect();
                let mut integ = StochasticIntegrator::new(set.clone(), tree.clone(), rx.clone(), p, keys, 0.02, 1, mis);
                run_with(&mut integ, 1 << 16, |b| visible(b, &tris));
                for (i, r) in integ.estimate().radiance.iter().enumerate() {
                    s1[i] += r[0] as f64;
                    s2[i] += (r[0] as f64).powi(2);
                }
            }
            let n = runs as f64;
            [0, 1].map(|i| (s1[i] / n, ((s2[i] / n - (s1[i] / n).powi(2)).max(0.0)).sqrt()))
        };
        let mut truth = EmitterReference::new(set.clone(), rx.clone(), p, vec![SampleKey::default(); 2], 64, false);
        run_with(&mut truth, 1 << 16, |b| visible(b, &tris));
        let truth = truth.estimate().radiance.iter().map(|r| r[0] as f64).collect::<Vec<_>>();
        let runs = 3000;
        let (off, on) = (stats(false, runs), stats(true, runs));
        for i in 0..2 {
            for (name, (m, sd)) in [("light samples", off[i]), ("with cosine samples", on[i])] {
                let tol = 4.0 * sd / (runs as f64).sqrt() + 0.01 * truth[i];
                assert!(
                    (m - truth[i]).abs() <= tol,
                    "point {i}, {name}: mean {m} vs reference {} (tol {tol})",
                    truth[i]
                );
            }
        }
        // Measured: standard deviation per sample 4.5 -> 1.1 near, 1.9 -> 1.9 far (there the
        // tube is small and the cosine directions rarely meet it).
        assert!(on[0].1 < 0.35 * off[0].1, "near point: {:?} with cosine samples vs {:?}", on[0], off[0]);
        assert!(on[1].1 < 1.1 * off[1].1, "far point: {:?} with cosine samples vs {:?}", on[1], off[1]);
    }

    #[test]
    fn no_cosine_sample_far_from_every_emitter() {
        // A 0.3 m square light 2 m over a diffuse floor: no node of any cut is in the near field
        // (`near_field`), so the floor's pixels are exactly those without BSDF sampling, while a
        // point 5 cm from the light takes the cosine sample (its estimate differs).
        let mut set = EmitterSet::default();
        let down = v(0.0, 0.0, -1.0);
        let shape = Shape::Rect { corner: v(-0.15, -0.15, 2.0), ex: v(0.3, 0.0, 0.0), ey: v(0.0, 0.3, 0.0) };
        set.emitters.push(emitter(shape, v(0.0, 0.0, 2.0), down, [10.0; 3]));
        let set = Arc::new(set);
        let tree = Arc::new(tree_of(&set));
        let up = v(0.0, 0.0, 1.0);
        let pts = vec![
            ShadingPoint::new(v(0.3, 0.2, 0.0), up, up, [0.6; 3]),
            ShadingPoint::new(v(0.25, 0.0, 1.95), up, up, [0.6; 3]),
        ];
        let rx = Receivers::diffuse(pts);
        let p = ShadingParams::default();
        let run = |mis: bool| {
            let keys = (0..2).map(|i| SampleKey { seed: 3, pixel: i, sample: 0 }).collect();
            let mut integ = StochasticIntegrator::new(set.clone(), tree.clone(), rx.clone(), p, keys, 0.02, 8, mis);
            run_with(&mut integ, 1 << 16, |b| vec![true; b.len()]);
            integ.estimate().radiance.clone()
        };
        let (on, off) = (run(true), run(false));
        assert_eq!(on[0], off[0], "the floor took a cosine sample");
        assert_ne!(on[1], off[1], "the point by the light took none");
    }

    /// `walk_importance` is zero only where no light of the node reaches the point: over random
    /// triangles, rectangles, spheres, spot lights and suns (up to a few millimetres from the
    /// points, some grazing), for every node and point whose walk weight is zero, no sample of
    /// any emitter below the node lights the point (`Emitter::sample`, 256 stratified points
    /// each, receiver cosine included). And it is positive for a node of lights that do.
    #[test]
    fn walk_importance_is_zero_only_where_no_light_arrives() {
        let mut state = 0x5eed_u64;
        let mut rnd = || {
            state = crate::sampler::splitmix64(state);
            (state >> 11) as f32 / (1u64 << 53) as f32
        };
        let mut set = EmitterSet::default();
        for i in 0..48 {
            let c = v(4.0 * rnd() - 2.0, 4.0 * rnd() - 2.0, 2.0 * rnd());
            let n = v(2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0).normalized();
            let (t, b) = crate::geometry::frame(DVec3::from(n));
            let (t, b) = (t.to_f32(), b.to_f32());
            let size = 0.02 + 0.6 * rnd();
            let shape = match i % 4 {
                0 => Shape::Triangle {
                    a: c,
                    b: c + t * size,
                    c: c + b * size * (0.2 + rnd()),
                    uv: [[0.0; 2]; 3],
                    texture: crate::emitter::NO_TEXTURE,
                },
                1 => Shape::Rect { corner: c, ex: t * size, ey: b * (size * 0.3) },
                _ => Shape::Sphere { radius: 0.02 * rnd(), soft: false },
            };
            let mut e = emitter(shape, c, n, [1.0 + rnd(), 1.0, 1.0]);
            if i % 4 == 3 {
                let half = 0.1 + 1.2 * rnd();
                e.spot = Spot { cos_half: half.cos(), smooth_inv: 1.0 };
            }
            set.emitters.push(e);
        }
        // Suns, delta and with a cone: a directional tree, weighed over its boxes' spheres of directions.
        for i in 0..24 {
            let d = v(2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0).normalized();
            let cos_half = if i % 3 == 0 { 1.0 } else { (0.005 + 0.5 * rnd()).cos() };
            set.emitters.push(emitter(Shape::Sun { cos_half }, d, d, [1.0, 1.0 + rnd(), 1.0]));
        }
        let tree = tree_of(&set);
        let infos = tree_infos(&set, &tree);
        assert!(infos.iter().any(|t| t.kind == LightKind::Directional));
        let prm = ShadingParams::default();
        let mut leaves_below = vec![Vec::new(); tree.nodes.len()];
        fn collect(tree: &LightTree, node: u32, out: &mut Vec<u32>) {
            let n = &tree.nodes[node as usize];
            if n.is_leaf() {
                out.push(n.rep);
            } else {
                collect(tree, n.left, out);
                collect(tree, n.right, out);
            }
        }
        for (k, l) in leaves_below.iter_mut().enumerate() {
            collect(&tree, k as u32, l);
        }
        let root_of = |node: usize| {
            // Nodes of a root are numbered below the next root's: find the tree by walking the roots.
            infos.iter().position(|t| {
                let mut stack = vec![t.root];
                while let Some(k) = stack.pop() {
                    if k as usize == node {
                        return true;
                    }
                    let n = &tree.nodes[k as usize];
                    if !n.is_leaf() {
                        stack.push(n.left);
                        stack.push(n.right);
                    }
                }
                false
            })
        };
        let tree_index: Vec<usize> = (0..tree.nodes.len()).map(|k| root_of(k).unwrap()).collect();
        let (mut zeros, mut checked) = (0u32, 0u32);
        for _ in 0..400 {
            let p = v(4.4 * rnd() - 2.2, 4.4 * rnd() - 2.2, 2.4 * rnd() - 0.2);
            let nn = v(2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0, 2.0 * rnd() - 1.0).normalized();
            let sp = ShadingPoint::new(p, nn, nn, [1.0; 3]);
            let pf = PointFrame::new(&sp);
            for (k, node) in tree.nodes.iter().enumerate() {
                let t = &infos[tree_index[k]];
                let w = walk_importance(t, node, &sp, &pf, [1.0; 3], &prm);
                assert!(w >= 0.0 && w.is_finite());
                let lit = leaves_below[k].iter().any(|&e| {
                    (0..256u32).any(|j| {
                        let u = [((j % 16) as f32 + 0.5) / 16.0, ((j / 16) as f32 + 0.5) / 16.0, 0.5];
                        set.emitters[e as usize]
                            .sample(&set, p, u, prm.min_distance)
                            .is_some_and(|s| s.value.iter().any(|&c| c > 0.0) && s.wi.dot(nn) > 0.0)
                    })
                });
                checked += 1;
                if w == 0.0 {
                    zeros += 1;
                    assert!(!lit, "node {k} lights the point {p:?} but its walk importance is 0");
                } else if lit {
                    assert!(w > 0.0);
                }
            }
        }
        // The test means something: many nodes are zero (behind the point or its cone) and many are not.
        assert!(zeros > checked / 10 && zeros < checked * 9 / 10, "{zeros} of {checked}");
    }

    #[test]
    fn leaf_probability_matches_the_walk() {
        let set = scene();
        let tree = tree_of(&set);
        let infos = tree_infos(&set, &tree);
        let index = EmitterIndex::new(&set, Some(&tree));
        let rx = receivers();
        let params = GroupParams::new(ShadingParams::default());
        for i in 0..rx.len() {
            let (sp, b) = (&rx.points[i], rx.glossy(i));
            let pf = PointFrame::new(sp);
            let steer = steer_of(sp, b);
            // A coarse cut, so that the walks go several levels deep.
            let cut = select_cut(&tree, &infos, &params, sp, &pf, steer, 0.5, 4);
            let mut sorted: Vec<(u32, u16)> = cut.iter().map(|&(n, t, _)| (n, t)).collect();
            sorted.sort_unstable_by_key(|c| c.0);
            let mut counts = vec![0u32; set.emitters.len()];
            let walks = 20_000u32;
            for &(node, tk, _) in &cut {
                let t = &infos[tk as usize];
                for j in 0..walks {
                    let u = (j as f64 + 0.5) / walks as f64;
                    if let Some((leaf, p, _)) = choose_leaf(&tree, t, node, u, sp, &pf, steer, params.of(t.group)) {
                        let e = tree.nodes[leaf as usize].rep as usize;
                        counts[e] += 1;
                        let q = leaf_probability(&tree, &infos, &index, &sorted, leaf, sp, &pf, steer, &params);
                        assert_eq!(p, q, "point {i}: the walk's probability and the PMF differ");
                    }
                }
            }
            for (e, &c) in counts.iter().enumerate() {
                let q = leaf_probability(&tree, &infos, &index, &sorted, index.leaf_of[e], sp, &pf, steer, &params);
                let f = c as f64 / walks as f64;
                assert!((f - q).abs() <= 2.0 / walks as f64 + 1e-9, "point {i}, emitter {e}: frequency {f} vs PMF {q}");
            }
        }
    }

    #[test]
    fn the_tree_walk_of_a_ray_finds_what_brute_force_finds_among_many_triangles() {
        // 960 two-sided triangles (1,920 emitters) of a tube, with lights and the world around
        // it: the front-to-back traversal that prunes boxes behind the nearest triangle finds
        // the same emitters as testing every one, from points inside, beside and far from the tube.
        let (mut set, tris) = emissive_tube();
        let n_tube = set.emitters.len();
        assert_eq!(n_tube, 2 * tris.len());
        let mixed = scene();
        set.emitters.extend(mixed.emitters.iter().cloned());
        set.env = mixed.env.clone();
        set.env_regions = mixed.env_regions.clone();
        let tree = tree_of(&set);
        let index = EmitterIndex::new(&set, Some(&tree));
        let brute = EmitterIndex::new(&set, None);
        let (mut a, mut b) = (Vec::new(), Vec::new());
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            rng = crate::sampler::splitmix64(rng);
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut met_triangles = 0;
        for j in 0..3000u32 {
            let x = match j % 3 {
                0 => v(-0.55 + 1.1 * next(), 0.2 + 0.01 * (next() - 0.5), 2.0 - 0.023 + 0.01 * (next() - 0.5)),
                1 => v(-0.6 + 1.2 * next(), 0.2 + 0.2 * (next() - 0.5), 1.9 + 0.2 * next()),
                _ => v(2.0 * next() - 1.0, 2.0 * next() - 1.0, 2.0 * next()),
            };
            let z = 2.0 * next() - 1.0;
            let phi = std::f32::consts::TAU * next();
            let r = (1.0 - z * z).max(0.0).sqrt();
            let w = v(r * phi.cos(), r * phi.sin(), z);
            a.clear();
            b.clear();
            index.hits(&set, Some(&tree), x, w, &mut a);
            brute.hits(&set, None, x, w, &mut b);
            let key = |h: &RayHit| (h.emitter, h.dist.to_bits());
            let mut ka: Vec<(u32, u32)> = a.iter().map(key).collect();
            let mut kb: Vec<(u32, u32)> = b.iter().map(key).collect();
            ka.sort_unstable();
            kb.sort_unstable();
            assert_eq!(ka, kb, "ray {j} from {x:?} along {w:?}");
            met_triangles += a.iter().filter(|h| (h.emitter as usize) < n_tube).count();
        }
        assert!(met_triangles > 500, "the rays meet the tube ({met_triangles} times)");
    }

    #[test]
    fn a_ray_finds_what_the_light_samples_reach() {
        // Every light sample's direction, traced back, meets its own emitter with the same
        // pdf and (value * pdf) radiance: `hit` inverts `sample`.
        let set = scene();
        let tree = tree_of(&set);
        let index = EmitterIndex::new(&set, Some(&tree));
        let x = v(0.1, -0.1, 0.0);
        let mut hits = Vec::new();
        for (k, e) in set.emitters.iter().enumerate() {
            for j in 0..64u32 {
                let u = [(j as f32 + 0.5) / 64.0, ((j * 37) % 64) as f32 / 64.0 + 0.007, ((j * 11) % 64) as f32 / 64.0];
                let Some(s) = e.sample(&set, x, u, 0.0) else { continue };
                hits.clear();
                index.hits(&set, Some(&tree), x, s.wi, &mut hits);
                let Some(h) = hits.iter().find(|h| h.emitter as usize == k) else {
                    // Only the emissive triangle (emitter 4, geometry) may hide what is behind it.
                    let t = hits.iter().find(|h| h.emitter == 4 && h.dist < s.dist);
                    assert!(t.is_some(), "emitter {k} sample {j}: the ray along {:?} misses it", s.wi);
                    continue;
                };
                assert!((h.pdf - s.pdf).abs() <= 1e-3 * s.pdf, "emitter {k}: pdf {} vs {}", h.pdf, s.pdf);
                for c in 0..3 {
                    let l = s.value[c] * s.pdf;
                    assert!(
                        (h.radiance[c] - l).abs() <= 1e-3 * l.max(1e-6),
                        "emitter {k}: radiance {} vs {l}",
                        h.radiance[c]
                    );
                }
                if s.dist.is_finite() {
                    assert!((h.dist - s.dist).abs() <= 1e-4 * s.dist, "emitter {k}: distance {} vs {}", h.dist, s.dist);
                }
            }
        }
        // Brute force finds the same.
        let brute = EmitterIndex::new(&set, None);
        for j in 0..500u32 {
            let z = (j as f32 + 0.5) / 500.0;
            let phi = j as f32 * 2.399_963;
            let r = (1.0 - z * z).sqrt();
            let w = v(r * phi.cos(), r * phi.sin(), z);
            let (mut a, mut b) = (Vec::new(), Vec::new());
            index.hits(&set, Some(&tree), x, w, &mut a);
            brute.hits(&set, None, x, w, &mut b);
            let mut ea: Vec<u32> = a.iter().map(|h| h.emitter).collect();
            let mut eb: Vec<u32> = b.iter().map(|h| h.emitter).collect();
            ea.sort_unstable();
            eb.sort_unstable();
            assert_eq!(ea, eb, "direction {w:?}");
        }
    }
}
