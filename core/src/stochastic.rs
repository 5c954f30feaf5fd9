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
//! The importance of a node at a point is its error bound with the inverse square taken at
//! the distance to the box centre, clamped to half the box diagonal, instead of the distance
//! to the box (the bound would give a huge weight to every box the point is near or inside).
//! It is zero exactly where the bound is, i.e. only where no light of the node can reach the
//! point, so no light that contributes is ever skipped.
//!
//! Random numbers come from `sampler.rs`, keyed by (seed, pixel, sample) and the node: the
//! same scene and seed give the same pixels in any batch, thread or tile.
//!
//! `EmitterReference`: every emitter at every point, `samples` points each (delta emitters
//! one), with a shadow ray each: the ground truth the stochastic cut converges to.
//!
//! Layer 8 (see `lib.rs`): the tree of `light_tree.rs` over `emitter.rs`'s leaves, the
//! bounds of `bounds.rs`, the points and materials of `shading.rs`, the protocol of
//! `wavefront.rs`, the numbers of `sampler.rs`.

// `!(x > 0.0)` is meant: it is true for NaN too, which must take the same path as zero.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::sync::Arc;

use rayon::prelude::*;

use crate::bounds::{cluster_bound_at, cluster_bound_bsdf, inverse_square_bound, PointFrame};
use crate::brdf::Bsdf;
use crate::emitter::{EmitterSample, EmitterSet};
use crate::light_tree::{LightTree, Node};
use crate::lights::LightKind;
use crate::sampler::{to_f32_unit, SampleKey};
use crate::shading::{
    clamp_material, shadow_ray, GroupParams, Receivers, ShadingParams, ShadingPoint, ShadowRay, INV_PI,
};
use crate::vec3::Rgb;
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

/// The unshadowed material term `M(wi)` (cosine included) at a point, per channel.
#[inline]
fn material_term(sp: &ShadingPoint, b: Option<&Bsdf>, s: &EmitterSample, prm: &ShadingParams) -> Rgb {
    match b {
        None => {
            let cos = sp.normal.dot(s.wi);
            if cos <= 0.0 {
                return [0.0; 3];
            }
            let k = cos * INV_PI;
            [sp.albedo[0] * k, sp.albedo[1] * k, sp.albedo[2] * k]
        }
        Some(b) => clamp_material(b.eval(s.wi), prm),
    }
}

/// (error bound, importance) of a node at a point; both 0 when no light of it can reach the point.
#[inline]
fn bound_and_importance(
    t: &TreeInfo, n: &Node, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>, prm: &ShadingParams,
) -> (f64, f64) {
    let bound = match b {
        None => {
            let w = sp.albedo[0] as f64 * n.intensity[0] as f64
                + sp.albedo[1] as f64 * n.intensity[1] as f64
                + sp.albedo[2] as f64 * n.intensity[2] as f64;
            if w <= 0.0 {
                return (0.0, 0.0);
            }
            cluster_bound_at(t.kind, &n.bbox, &n.cone, pf, prm) * w
        }
        Some(b) => {
            let m = cluster_bound_bsdf(t.kind, &n.bbox, &n.cone, sp, b, prm);
            m[0] * n.intensity[0] as f64 + m[1] * n.intensity[1] as f64 + m[2] * n.intensity[2] as f64
        }
    };
    if !(bound > 0.0) {
        return (0.0, 0.0);
    }
    let bound = bound.min(f64::MAX);
    let imp = match t.kind {
        LightKind::Directional => bound,
        _ => {
            // Replace 1/d_min^2 (in the bound) by 1/d_centre^2, d_centre at least half the diagonal.
            let c = n.bbox.min + (n.bbox.max - n.bbox.min) * 0.5;
            let d2 = (sp.position - c).length_squared() as f64;
            let r2 = 0.25 * n.bbox.diagonal_squared() as f64;
            let md = prm.min_distance as f64;
            let inv = 1.0 / d2.max(r2).max(md * md);
            bound * (inv / inverse_square_bound(&n.bbox, sp.position, prm))
        }
    };
    (bound, if imp.is_finite() { imp } else { f64::MAX })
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
    tree: &LightTree, infos: &[TreeInfo], params: &GroupParams, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>,
    error_ratio: f64, max_cut: usize,
) -> Vec<(u32, u16, f64)> {
    let mut cut = Vec::new();
    let mut heap = BinaryHeap::new();
    let mut total = 0.0f64;
    for (k, t) in infos.iter().enumerate() {
        let n = &tree.nodes[t.root as usize];
        let (bound, imp) = bound_and_importance(t, n, sp, pf, b, params.of(t.group));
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
            let (bound, imp) = bound_and_importance(t, cn, sp, pf, b, params.of(t.group));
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
/// (leaf node, probability of the walk), or `None` when no child can contribute.
#[allow(clippy::too_many_arguments)]
fn choose_leaf(
    tree: &LightTree, t: &TreeInfo, mut node: u32, mut u: f64, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>,
    prm: &ShadingParams,
) -> Option<(u32, f64)> {
    let mut p = 1.0f64;
    loop {
        let n = &tree.nodes[node as usize];
        if n.is_leaf() {
            return Some((node, p));
        }
        let ia = bound_and_importance(t, &tree.nodes[n.left as usize], sp, pf, b, prm).1;
        let ib = bound_and_importance(t, &tree.nodes[n.right as usize], sp, pf, b, prm).1;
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

/// Adds a sample of weight `w` (1 / the probability it was drawn with) to a point's work.
#[inline]
#[allow(clippy::too_many_arguments)]
fn add_sample(
    work: &mut PointWork, set: &EmitterSet, rep: usize, s: &EmitterSample, w: f64, comp: Component, sp: &ShadingPoint,
    b: Option<&Bsdf>, prm: &ShadingParams,
) {
    let m = material_term(sp, b, s, prm);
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
}

impl StochasticIntegrator {
    /// `keys`: one per point (seed, pixel, sample); `error_ratio` and `max_cut` choose the cut.
    pub fn new(
        set: Arc<EmitterSet>, tree: Arc<LightTree>, rx: Receivers, params: ShadingParams, keys: Vec<SampleKey>,
        error_ratio: f32, max_cut: u32,
    ) -> Self {
        let infos = tree_infos(&set, &tree);
        let n = rx.len();
        StochasticIntegrator {
            scene: Scene::new(set, rx, params, keys),
            batches: Batches::new(n),
            tree,
            infos,
            error_ratio,
            max_cut: max_cut.max(1),
        }
    }
}

fn shade_stochastic(
    c: &Scene, tree: &LightTree, infos: &[TreeInfo], error_ratio: f32, max_cut: u32, i: usize,
) -> PointWork {
    let sp = &c.rx.points[i];
    let b = c.rx.glossy(i);
    let pf = PointFrame::new(sp);
    let key = c.keys[i];
    let cut = select_cut(tree, infos, &c.params, sp, &pf, b, error_ratio as f64, max_cut as usize);
    let mut work = PointWork { cut_size: cut.len() as u32, ..PointWork::default() };
    for (node, tk, _) in cut {
        let t = &infos[tk as usize];
        let prm = c.params.of(t.group);
        let u = key.get3(node as u64);
        let Some((leaf, p)) = choose_leaf(tree, t, node, u[0], sp, &pf, b, prm) else { continue };
        let rep = tree.nodes[leaf as usize].rep as usize;
        work.evaluated += 1;
        let e = &c.set.emitters[rep];
        // The walk used u[0]; the point on the emitter gets the other two (and u[0] for
        // regions, whose third number picks a pixel).
        let uv = [to_f32_unit(u[1]), to_f32_unit(u[2]), to_f32_unit(u[0])];
        let Some(s) = e.sample(&c.set, sp.position, uv, prm.min_distance) else { continue };
        add_sample(&mut work, &c.set, rep, &s, 1.0 / p, Component::of(t.kind, t.group), sp, b, prm);
    }
    work
}

impl Integrator for StochasticIntegrator {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        let (c, tree, infos, ratio, max_cut) =
            (&self.scene, &*self.tree, &self.infos[..], self.error_ratio, self.max_cut);
        self.batches.next_rays(c.rx.len(), max_rays, |i| shade_stochastic(c, tree, infos, ratio, max_cut, i))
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
}

impl EmitterReference {
    /// `samples`: points per emitter per shading point (delta emitters take one).
    pub fn new(set: Arc<EmitterSet>, rx: Receivers, params: ShadingParams, keys: Vec<SampleKey>, samples: u32) -> Self {
        let kinds_groups =
            set.emitters.iter().enumerate().map(|(i, e)| (e.kind(), set.groups.get(i).copied().unwrap_or(0))).collect();
        let n = rx.len();
        EmitterReference {
            scene: Scene::new(set, rx, params, keys),
            batches: Batches::new(n),
            kinds_groups,
            samples: samples.max(1),
        }
    }
}

fn shade_reference(c: &Scene, kinds_groups: &[(LightKind, u8)], samples: u32, i: usize) -> PointWork {
    let sp = &c.rx.points[i];
    let b = c.rx.glossy(i);
    let key = c.keys[i];
    let mut work = PointWork::default();
    for (k, e) in c.set.emitters.iter().enumerate() {
        let (kind, group) = kinds_groups[k];
        let prm = c.params.of(group);
        let n = if e.is_delta() { 1 } else { samples };
        work.evaluated += 1;
        for j in 0..n {
            let u = key.get3_at(k as u64, j, n);
            let uv = [to_f32_unit(u[0]), to_f32_unit(u[1]), to_f32_unit(u[2])];
            if let Some(s) = e.sample(&c.set, sp.position, uv, prm.min_distance) {
                add_sample(&mut work, &c.set, k, &s, 1.0 / n as f64, Component::of(kind, group), sp, b, prm);
            }
        }
    }
    work.cut_size = c.set.emitters.len() as u32;
    work
}

impl Integrator for EmitterReference {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        let (c, kg, samples) = (&self.scene, &self.kinds_groups[..], self.samples);
        self.batches.next_rays(c.rx.len(), max_rays, |i| shade_reference(c, kg, samples, i))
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
