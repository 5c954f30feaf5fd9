//! Lightcut selection (Walter et al. 2005, section 4.3) as a wavefront integrator.
//!
//! Per shading point the cut starts at the roots of the light trees; a max-heap on
//! the clusters' error bounds `M_ub G_ub I_C` (V_ub = 1) says which cluster to
//! refine next, until the worst bound is below `error_ratio * total estimate` or
//! the cut has `max_cut_size` nodes. A cluster's estimate is `M_j G_j V_j I_C` with
//! `j` its representative. One child of a refined node shares the parent's
//! representative and so its `M G V`: refining costs at most one new shadow ray,
//! which is why each point emits at most one ray per wave (the roots: up to three).
//!
//! Each point's sequence of decisions depends only on its own inputs and the
//! visibility answers, never on batching or threads, so results are bit-identical
//! for any `max_rays`, any number of points in flight and any thread count.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::sync::Arc;

use rayon::prelude::*;

use crate::bounds::{cluster_bound, cluster_bound_bsdf};
use crate::brdf::Bsdf;
use crate::light_tree::{LightTree, Node};
use crate::lights::LightSet;
use crate::shading::{geometry, shadow_ray, ShadingParams, ShadingPoint, ShadowRay, INV_PI};
use crate::vec3::Rgb;
use crate::wavefront::{Component, Estimate, Integrator, RayBatch};

/// Shading points whose cuts are being refined at once: bounds the memory of the
/// per-point heaps (a cut of 1000 nodes is 12 kB) while keeping waves large enough
/// to amortise a round trip to the ray tracer.
pub const DEFAULT_MAX_ACTIVE: usize = 32 * 1024;

/// Clusters a point refines per wave; see `PointState::advance`.
pub const DEFAULT_RAYS_PER_WAVE: usize = 8;

/// A cluster in the cut. `mgv` is the representative's `M G V` without intensity (and,
/// for diffuse points, without albedo: then all three channels are equal), so the
/// cluster estimate is `albedo * I_C * mgv` (diffuse) or `I_C * mgv` (other materials)
/// and the child that shares the representative reuses it as is. 24 bytes.
///
/// The heap orders on one integer: the bound's bits (positive finite floats order like
/// their bit patterns) above the complement of the node index, so ties go to the
/// smaller node, a total and input-determined order that compares in one instruction.
#[derive(Clone, Copy, Debug)]
struct Entry {
    key: u64,
    mgv: Rgb,
}

impl PartialEq for Entry {
    fn eq(&self, o: &Self) -> bool {
        self.key == o.key
    }
}
impl Eq for Entry {}

impl Entry {
    #[inline]
    fn new(bound: f32, node: u32, mgv: Rgb) -> Self {
        debug_assert!(bound > 0.0 && bound.is_finite());
        Entry { key: ((bound.to_bits() as u64) << 32) | (u32::MAX - node) as u64, mgv }
    }
    #[inline]
    fn bound(&self) -> f32 {
        f32::from_bits((self.key >> 32) as u32)
    }
    #[inline]
    fn node(&self) -> u32 {
        u32::MAX - (self.key as u32)
    }
}

impl PartialOrd for Entry {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Entry {
    #[inline]
    fn cmp(&self, o: &Self) -> Ordering {
        self.key.cmp(&o.key)
    }
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    node: u32,
    /// Unshadowed `M G` of the representative (per channel).
    s: Rgb,
    ray: ShadowRay,
    vis: bool,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stage {
    Fresh,
    /// Has rays not yet handed out.
    HasRays,
    /// Rays handed out, waiting for `set_visibility`.
    InFlight,
    /// Visibility known; ready to continue.
    Answered,
    Finished,
}

struct PointState {
    index: u32,
    stage: Stage,
    heap: BinaryHeap<Entry>,
    /// Leaves and zero-bound clusters: exact, never refined.
    done: [f64; 3],
    /// The directional-light (environment) part of `done`.
    done_env: [f64; 3],
    /// The indirect (VPL) part of `done`.
    done_ind: [f64; 3],
    /// Scalar (sum of channels) of the current cut's estimate.
    total: f64,
    cut_size: u32,
    rays: u32,
    evals: u32,
    /// Clusters whose representative's visibility is being traced, in evaluation order.
    pending: Vec<Pending>,
    result: Rgb,
    result_env: Rgb,
    result_ind: Rgb,
}

struct Ctx<'a> {
    lights: &'a LightSet,
    tree: &'a LightTree,
    params: &'a ShadingParams,
    /// `params.for_group(GROUP_INDIRECT)`: the VPL clamp, for estimates and bounds alike.
    vpl_params: ShadingParams,
    /// Per-point materials; `None` or a diffuse entry: the diffuse path.
    bsdfs: Option<&'a [Bsdf]>,
    ratio: f64,
    max_cut: u32,
    rays_per_wave: usize,
}

#[inline]
fn estimate_of(sp: &ShadingPoint, b: Option<&Bsdf>, n: &Node, mgv: Rgb) -> Rgb {
    // Same operation order as `shading::sample_light` (albedo * I * s) and
    // `sample_light_bsdf` (I * s): a leaf's estimate is bit-identical to the reference
    // integrator's term.
    match b {
        None => [sp.albedo[0] * n.intensity[0] * mgv[0], sp.albedo[1] * n.intensity[1] * mgv[1], sp.albedo[2] * n.intensity[2] * mgv[2]],
        Some(_) => [n.intensity[0] * mgv[0], n.intensity[1] * mgv[1], n.intensity[2] * mgv[2]],
    }
}

/// The material of point `i` when it is not diffuse.
#[inline]
fn glossy_of<'a>(ctx: &Ctx<'a>, i: u32) -> Option<&'a Bsdf> {
    ctx.bsdfs.map(|v| &v[i as usize]).filter(|b| !b.is_diffuse())
}

impl<'a> Ctx<'a> {
    /// Parameters for the cluster whose representative is `light` (a cluster never mixes
    /// groups, so its representative's group is the cluster's).
    #[inline]
    fn params_of(&self, light: u32) -> &ShadingParams {
        if self.tree.group(light) == crate::shading::GROUP_INDIRECT {
            &self.vpl_params
        } else {
            self.params
        }
    }
    #[inline]
    fn component(&self, light: u32) -> Component {
        Component::of(self.lights.lights[light as usize].kind, self.tree.group(light))
    }
}

#[inline]
fn scalar(c: Rgb) -> f64 {
    c[0] as f64 + c[1] as f64 + c[2] as f64
}

impl PointState {
    fn new(index: u32) -> Self {
        PointState {
            index,
            stage: Stage::Fresh,
            heap: BinaryHeap::new(),
            done: [0.0; 3],
            done_env: [0.0; 3],
            done_ind: [0.0; 3],
            total: 0.0,
            cut_size: 0,
            rays: 0,
            evals: 0,
            pending: Vec::new(),
            result: [0.0; 3],
            result_env: [0.0; 3],
            result_ind: [0.0; 3],
        }
    }

    fn n_pending(&self) -> usize {
        self.pending.len()
    }

    /// Add a node to the cut with its representative's `M G V`.
    fn insert(&mut self, ctx: &Ctx, sp: &ShadingPoint, b: Option<&Bsdf>, node: u32, mgv: Rgb) {
        let n = &ctx.tree.nodes[node as usize];
        let est = estimate_of(sp, b, n, mgv);
        self.total += scalar(est);
        self.cut_size += 1;
        let bound = match b {
            None => {
                let weight = sp.albedo[0] as f64 * n.intensity[0] as f64
                    + sp.albedo[1] as f64 * n.intensity[1] as f64
                    + sp.albedo[2] as f64 * n.intensity[2] as f64;
                if n.is_leaf() || weight <= 0.0 {
                    0.0
                } else {
                    let kind = ctx.lights.lights[n.rep as usize].kind;
                    (cluster_bound(kind, &n.bbox, &n.cone, sp, ctx.params_of(n.rep)) * weight).min(f32::MAX as f64) as f32
                }
            }
            Some(b) => {
                if n.is_leaf() || n.intensity.iter().all(|&v| v <= 0.0) {
                    0.0
                } else {
                    // Scalar error criterion: sum over channels of M_ub,c G_ub I_c.
                    let kind = ctx.lights.lights[n.rep as usize].kind;
                    let m = cluster_bound_bsdf(kind, &n.bbox, &n.cone, sp, b, ctx.params_of(n.rep));
                    let s = m[0] * n.intensity[0] as f64 + m[1] * n.intensity[1] as f64 + m[2] * n.intensity[2] as f64;
                    if s.is_finite() {
                        s.min(f32::MAX as f64) as f32
                    } else {
                        f32::MAX
                    }
                }
            }
        };
        if bound > 0.0 {
            self.heap.push(Entry::new(bound, node, mgv));
        } else {
            let comp = ctx.component(n.rep);
            for c in 0..3 {
                self.done[c] += est[c] as f64;
                match comp {
                    Component::Environment => self.done_env[c] += est[c] as f64,
                    Component::Indirect => self.done_ind[c] += est[c] as f64,
                    Component::Direct => {}
                }
            }
        }
    }

    /// Evaluate a node's representative; queue a ray or insert the node directly.
    /// Returns true when a ray is needed.
    fn evaluate(&mut self, ctx: &Ctx, sp: &ShadingPoint, b: Option<&Bsdf>, node: u32) -> bool {
        self.evals += 1;
        let n = &ctx.tree.nodes[node as usize];
        let light = &ctx.lights.lights[n.rep as usize];
        let prm = ctx.params_of(n.rep);
        let (w, dist, g) = geometry(light, sp.position, prm);
        let s = match b {
            None => {
                let cos = sp.normal.dot(w);
                if cos <= 0.0 || g <= 0.0 {
                    self.insert(ctx, sp, b, node, [0.0; 3]);
                    return false;
                }
                // Same expression as sample_light: (cos / pi) * g.
                let s = cos * INV_PI * g;
                [s, s, s]
            }
            Some(bsdf) => {
                if g <= 0.0 {
                    self.insert(ctx, sp, b, node, [0.0; 3]);
                    return false;
                }
                // Same expression as sample_light_bsdf: M_c * g.
                let m = crate::shading::clamp_material(bsdf.eval(w), prm);
                [m[0] * g, m[1] * g, m[2] * g]
            }
        };
        let black = estimate_of(sp, b, n, s).iter().all(|&v| v <= 0.0);
        if !light.cast_shadow || black || s.iter().all(|&v| v <= 0.0) {
            self.insert(ctx, sp, b, node, s);
            return false;
        }
        self.pending.push(Pending { node, s, ray: shadow_ray(sp, w, dist, prm), vis: false });
        true
    }

    /// Run until a shadow ray is needed or the cut is final.
    fn advance(&mut self, ctx: &Ctx, sp: &ShadingPoint) {
        let b = glossy_of(ctx, self.index);
        match self.stage {
            Stage::Fresh => {
                for &r in &ctx.tree.roots {
                    self.evaluate(ctx, sp, b, r);
                }
            }
            Stage::Answered => {
                let pending = std::mem::take(&mut self.pending);
                for p in &pending {
                    self.insert(ctx, sp, b, p.node, if p.vis { p.s } else { [0.0; 3] });
                }
                self.pending = pending;
                self.pending.clear();
            }
            _ => return,
        }
        // Refine until the cut meets the criterion, or until `rays_per_wave` clusters wait
        // for their representative's visibility. Refining several clusters per wave can only
        // refine more than the one-at-a-time order of the paper (the pending estimates are
        // not yet in `total`, so the threshold is lower), never less: the final cut still
        // has every bound below `ratio * total`. It divides the number of waves, and with
        // it the per-wave overhead, by up to `rays_per_wave`.
        while self.pending.len() < ctx.rays_per_wave {
            let Some(&top) = self.heap.peek() else { break };
            if self.cut_size + self.pending.len() as u32 >= ctx.max_cut || (top.bound() as f64) <= ctx.ratio * self.total {
                break;
            }
            self.heap.pop();
            let n = &ctx.tree.nodes[top.node() as usize];
            self.total -= scalar(estimate_of(sp, b, n, top.mgv));
            self.cut_size -= 1;
            let (shared, other) = if ctx.tree.nodes[n.left as usize].rep == n.rep { (n.left, n.right) } else { (n.right, n.left) };
            // Both children's estimates are computed; the shared one needs no ray.
            self.evals += 1;
            self.insert(ctx, sp, b, shared, top.mgv);
            self.evaluate(ctx, sp, b, other);
        }
        if self.pending.is_empty() {
            self.finish(sp, ctx);
        } else {
            self.stage = Stage::HasRays;
        }
    }

    fn finish(&mut self, sp: &ShadingPoint, ctx: &Ctx) {
        let b = glossy_of(ctx, self.index);
        let (mut acc, mut env, mut ind) = (self.done, self.done_env, self.done_ind);
        for e in self.heap.iter() {
            let n = &ctx.tree.nodes[e.node() as usize];
            let est = estimate_of(sp, b, n, e.mgv);
            let comp = ctx.component(n.rep);
            for c in 0..3 {
                acc[c] += est[c] as f64;
                match comp {
                    Component::Environment => env[c] += est[c] as f64,
                    Component::Indirect => ind[c] += est[c] as f64,
                    Component::Direct => {}
                }
            }
        }
        self.result = [acc[0] as f32, acc[1] as f32, acc[2] as f32];
        self.result_env = [env[0] as f32, env[1] as f32, env[2] as f32];
        self.result_ind = [ind[0] as f32, ind[1] as f32, ind[2] as f32];
        self.heap = BinaryHeap::new();
        self.stage = Stage::Finished;
    }
}

pub struct LightcutIntegrator {
    lights: Arc<LightSet>,
    tree: Arc<LightTree>,
    points: Vec<ShadingPoint>,
    bsdfs: Option<Vec<Bsdf>>,
    params: ShadingParams,
    error_ratio: f32,
    max_cut_size: u32,
    max_active: usize,
    /// Clusters a point may refine per wave before it waits for their shadow rays.
    rays_per_wave: usize,
    /// Next shading point to start.
    cursor: usize,
    finished: usize,
    active: Vec<PointState>,
    /// Slots of `active` whose rays are in the batch handed out, in batch order.
    in_flight: Vec<u32>,
    in_flight_rays: usize,
    /// Round-robin start of ray collection, so no point waits behind others forever.
    rr: usize,
    estimate: Estimate,
}

impl LightcutIntegrator {
    /// `error_ratio`: the Weber fraction (0.02 in the paper); 0 refines every cluster
    /// that can contribute, i.e. the exact sum. `max_cut_size`: at least 1.
    pub fn new(
        lights: Arc<LightSet>,
        tree: Arc<LightTree>,
        points: Vec<ShadingPoint>,
        params: ShadingParams,
        error_ratio: f32,
        max_cut_size: u32,
    ) -> Self {
        let n = points.len();
        LightcutIntegrator {
            lights,
            tree,
            points,
            bsdfs: None,
            params,
            error_ratio: error_ratio.max(0.0),
            max_cut_size: max_cut_size.max(1),
            max_active: DEFAULT_MAX_ACTIVE,
            rays_per_wave: DEFAULT_RAYS_PER_WAVE,
            cursor: 0,
            finished: 0,
            active: Vec::new(),
            in_flight: Vec::new(),
            in_flight_rays: 0,
            rr: 0,
            estimate: Estimate::new(n),
        }
    }

    /// Builds the light tree (PLOC, seeded representatives) and the integrator.
    pub fn with_tree_built(
        lights: Arc<LightSet>,
        points: Vec<ShadingPoint>,
        params: ShadingParams,
        error_ratio: f32,
        max_cut_size: u32,
        seed: u64,
    ) -> Self {
        let tree = Arc::new(LightTree::build(&lights, seed));
        Self::new(lights, tree, points, params, error_ratio, max_cut_size)
    }

    /// Per-point materials (see `ReferenceIntegrator::with_materials`): estimates use
    /// `Bsdf::eval`, error bounds `Bsdf::bound_rgb`. Panics if the lengths differ.
    pub fn with_materials(mut self, bsdfs: Vec<Bsdf>) -> Self {
        assert_eq!(bsdfs.len(), self.points.len(), "one material per shading point");
        crate::brdf::apply_diffuse_albedo(&mut self.points, &bsdfs);
        self.bsdfs = Some(bsdfs);
        self
    }

    /// Clusters refined per point per wave (1 = the paper's strictly sequential order).
    pub fn with_rays_per_wave(mut self, k: usize) -> Self {
        self.rays_per_wave = k.max(1);
        self
    }

    /// Number of shading points refined concurrently (memory vs. wave size).
    pub fn with_max_active(mut self, n: usize) -> Self {
        self.max_active = n.max(1);
        self
    }

    pub fn tree(&self) -> &Arc<LightTree> {
        &self.tree
    }

    fn retire_and_refill(&mut self) {
        let est = &mut self.estimate;
        let mut fin = 0;
        self.active.retain(|s| {
            if s.stage == Stage::Finished {
                let i = s.index as usize;
                est.radiance[i] = s.result;
                est.environment[i] = s.result_env;
                est.indirect[i] = s.result_ind;
                est.shadow_rays[i] = s.rays;
                est.lights_evaluated[i] = s.evals;
                est.cut_size[i] = s.cut_size;
                fin += 1;
                false
            } else {
                true
            }
        });
        self.finished += fin;
        while self.active.len() < self.max_active && self.cursor < self.points.len() {
            self.active.push(PointState::new(self.cursor as u32));
            self.cursor += 1;
        }
        if self.rr >= self.active.len() {
            self.rr = 0;
        }
    }
}

impl Integrator for LightcutIntegrator {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        if !self.in_flight.is_empty() {
            panic!("next_rays called before set_visibility for the previous batch");
        }
        let max_rays = max_rays.max(1);
        loop {
            self.retire_and_refill();
            if self.active.is_empty() {
                return None;
            }
            let ctx = Ctx {
                lights: &self.lights,
                tree: &self.tree,
                params: &self.params,
                vpl_params: self.params.for_group(crate::shading::GROUP_INDIRECT),
                bsdfs: self.bsdfs.as_deref(),
                ratio: self.error_ratio as f64,
                max_cut: self.max_cut_size,
                rays_per_wave: self.rays_per_wave,
            };
            let points = &self.points;
            self.active.par_iter_mut().for_each(|s| {
                if matches!(s.stage, Stage::Fresh | Stage::Answered) {
                    s.advance(&ctx, &points[s.index as usize]);
                }
            });
            let n = self.active.len();
            let mut batch = RayBatch::with_capacity(max_rays.min(n * 3));
            let mut k = 0;
            while k < n {
                let slot = (self.rr + k) % n;
                let s = &mut self.active[slot];
                if s.stage == Stage::HasRays {
                    let np = s.n_pending();
                    if !batch.is_empty() && batch.len() + np > max_rays {
                        break;
                    }
                    for p in &s.pending {
                        batch.push(&p.ray);
                    }
                    s.rays += np as u32;
                    s.stage = Stage::InFlight;
                    self.in_flight.push(slot as u32);
                }
                k += 1;
            }
            self.rr = (self.rr + k) % n;
            if !batch.is_empty() {
                self.in_flight_rays = batch.len();
                return Some(batch);
            }
        }
    }

    fn set_visibility(&mut self, unoccluded: &[bool]) -> Result<(), String> {
        if unoccluded.len() != self.in_flight_rays {
            return Err(format!(
                "visibility has {} entries but the batch had {} rays",
                unoccluded.len(),
                self.in_flight_rays
            ));
        }
        let mut at = 0;
        for &slot in &self.in_flight {
            let s = &mut self.active[slot as usize];
            for p in s.pending.iter_mut() {
                p.vis = unoccluded[at];
                at += 1;
            }
            s.stage = Stage::Answered;
        }
        self.in_flight.clear();
        self.in_flight_rays = 0;
        Ok(())
    }

    fn progress(&self) -> f64 {
        let n = self.points.len();
        if n == 0 {
            1.0
        } else {
            self.finished as f64 / n as f64
        }
    }

    fn estimate(&self) -> &Estimate {
        &self.estimate
    }
}
