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
//!
//! Layer 9 (see `lib.rs`): the tree comes from `light_tree.rs`, the bounds from `bounds.rs`,
//! each light's term from `shading.rs`; `reconstruction.rs` runs this integrator at its
//! corner samples and shares `error_bound`.

use std::sync::Arc;

use rayon::prelude::*;

use crate::bounds::{cluster_bound_at, cluster_bound_bsdf, PointFrame};
use crate::brdf::Bsdf;
use crate::light_tree::{LightTree, Node};
use crate::lights::{LightKind, LightSet};
use crate::shading::{
    estimate, shadow_ray, unshadowed_term, GroupParams, Receivers, ShadingParams, ShadingPoint, ShadowRay,
};
use crate::vec3::{rgb_scale, Rgb};
use crate::wavefront::{check_answer, Component, Estimate, Integrator, Parts, RayBatch};

/// Shading points whose cuts are being refined at once: bounds the memory of the
/// per-point cuts (a cut of 1000 nodes is 16 kB) while keeping waves large enough
/// to amortise a round trip to the ray tracer.
pub const DEFAULT_MAX_ACTIVE: usize = 32 * 1024;

/// Clusters a point refines per wave; see `PointState::advance`.
pub const DEFAULT_RAYS_PER_WAVE: usize = 8;

/// A cluster in the cut: 16 bytes. The heap orders on `key`: the bound's bits (positive
/// finite floats order like their bit patterns) above the complement of the node index, so
/// ties go to the smaller node, a total and input-determined order that compares in one
/// instruction. `mgv` is the representative's `M G V` without intensity: for diffuse points
/// (all three channels equal, without albedo) the f32 bits of that value, otherwise an
/// index into `PointState::mgvs`. The cluster estimate is `albedo * I_C * mgv` (diffuse) or
/// `I_C * mgv` (other materials), and the child that shares the representative reuses it.
#[derive(Clone, Copy, Debug)]
struct Entry {
    key: u64,
    mgv: u32,
}

impl Entry {
    #[inline]
    fn new(bound: f32, node: u32, mgv: u32) -> Self {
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

/// Children per heap node.
const HEAP_D: usize = 8;

/// Max-heap of `Entry` on `key`, `HEAP_D`-ary (8): a pop walks a third of the levels of a
/// binary heap and reads the eight children of a level from two adjacent cache lines (the
/// heaps of thousands of points in flight do not stay in cache between waves, so a pop is
/// bound by cache misses, not by comparisons; measured with `examples/cut_throughput`:
/// 2-ary slowest, 8-ary a little faster than 4-ary).
/// Keys are unique (a node is at most once in a cut), so the pop order is the key order,
/// exactly as with `std::collections::BinaryHeap`.
#[derive(Default)]
struct Heap {
    v: Vec<Entry>,
}

impl Heap {
    #[inline]
    fn peek(&self) -> Option<&Entry> {
        self.v.first()
    }
    #[inline]
    fn push(&mut self, e: Entry) {
        let mut i = self.v.len();
        self.v.push(e);
        while i > 0 {
            let p = (i - 1) / HEAP_D;
            let pe = self.v[p];
            if pe.key >= e.key {
                break;
            }
            self.v[i] = pe;
            i = p;
        }
        self.v[i] = e;
    }
    #[inline]
    fn pop(&mut self) -> Option<Entry> {
        let last = self.v.pop()?;
        let n = self.v.len();
        if n == 0 {
            return Some(last);
        }
        let top = self.v[0];
        let mut i = 0;
        loop {
            let c = HEAP_D * i + 1;
            if c >= n {
                break;
            }
            let end = (c + HEAP_D).min(n);
            let mut m = c;
            let mut mk = self.v[c].key;
            for j in c + 1..end {
                let k = self.v[j].key;
                if k > mk {
                    m = j;
                    mk = k;
                }
            }
            if mk <= last.key {
                break;
            }
            self.v[i] = self.v[m];
            i = m;
        }
        self.v[i] = last;
        Some(top)
    }
    #[inline]
    fn iter(&self) -> std::slice::Iter<'_, Entry> {
        self.v.iter()
    }
}

#[derive(Clone, Copy, Debug)]
struct Pending {
    node: u32,
    /// The node's error bound, computed when the node is evaluated (it does not depend on
    /// visibility), so the answer needs no second read of the node.
    bound: f32,
    /// The node's intensity and component, for the same reason.
    intensity: Rgb,
    comp: Component,
    /// Transmittance of its shadow ray (1 = unoccluded).
    vis: f32,
    /// Unshadowed `M G` of the representative (per channel).
    s: Rgb,
    ray: ShadowRay,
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

/// The vectors of a finished point, for reuse.
struct Buffers {
    heap: Vec<Entry>,
    cold: Vec<Entry>,
    pending: Vec<Pending>,
    mgvs: Vec<Rgb>,
}

/// A hint to the CPU to fetch the cache line at `p` (no effect on the result).
#[inline(always)]
fn prefetch(p: *const u8) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetch never faults, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch::<{ std::arch::x86_64::_MM_HINT_T0 }>(p as *const i8);
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = p;
}

/// Points a rayon task advances in sequence, and how far ahead it prefetches.
const CHUNK: usize = 64;
const PREFETCH_AHEAD: usize = 3;
/// Batches at least this large are copied out by the rayon pool.
const PARALLEL_COPY_RAYS: usize = 16 * 1024;

struct PointState {
    index: u32,
    stage: Stage,
    heap: Heap,
    /// Cut nodes whose bound was already below `ratio * total` when they were inserted:
    /// most of a final cut, and most of them never refined. Kept out of the heap (an
    /// append instead of a push; the heap stays a few levels deep) and moved into it only
    /// if the threshold drops below them (see `top_above`).
    cold: Vec<Entry>,
    /// Largest key in `cold` (0: empty; valid keys are > 0).
    cold_max: u64,
    /// `M G V` of the heap's entries for a non-diffuse point (`Entry::mgv` indexes it).
    mgvs: Vec<Rgb>,
    /// Leaves and zero-bound clusters: exact, never refined.
    done: Parts,
    /// Scalar (sum of channels) of the current cut's estimate.
    total: f64,
    cut_size: u32,
    rays: u32,
    evals: u32,
    /// Index of this point's first ray in the batch handed out (while `InFlight`).
    batch_at: u32,
    /// Clusters whose representative's visibility is being traced, in evaluation order.
    pending: Vec<Pending>,
    result: Parts,
    /// With `keep_cuts`: the final cut as (node, its representative's `M G V`), the exact
    /// nodes summed into `done` included.
    cut: Vec<(u32, Rgb)>,
}

/// What a node's tree says about all its nodes: every tree holds one light kind of one
/// group, and its nodes are the index range ending at its root (`LightTree::build_*`
/// appends a tree's leaves and then its internal nodes, the root last). Looking these up
/// by node index spares a read of the representative light per node.
#[derive(Clone, Copy, Debug)]
struct TreeInfo {
    /// Last node index of the tree (its root).
    end: u32,
    kind: LightKind,
    comp: Component,
    group: u8,
}

fn tree_infos(lights: &LightSet, tree: &LightTree) -> Vec<TreeInfo> {
    let mut prev: Option<u32> = None;
    let mut out = Vec::with_capacity(tree.roots.len());
    for &r in &tree.roots {
        assert!(prev.is_none_or(|p| r > p), "light tree roots must be in increasing node order");
        prev = Some(r);
        let rep = tree.nodes[r as usize].rep;
        let kind = lights.lights[rep as usize].kind;
        let group = tree.group(rep);
        out.push(TreeInfo { end: r, kind, comp: Component::of(kind, group), group });
    }
    if let Some(&last) = tree.roots.last() {
        assert_eq!(last as usize + 1, tree.nodes.len(), "the last root must be the last node");
    }
    out
}

struct Ctx<'a> {
    lights: &'a LightSet,
    tree: &'a LightTree,
    trees: &'a [TreeInfo],
    /// Per group: VPLs get their clamps, for estimates and bounds alike.
    params: &'a GroupParams,
    rx: &'a Receivers,
    ratio: f64,
    max_cut: u32,
    rays_per_wave: usize,
    /// Record every point's final cut (`LightcutIntegrator::with_kept_cuts`).
    keep_cuts: bool,
}

impl<'a> Ctx<'a> {
    /// The tree of a node (a handful of trees at most: a short scan).
    #[inline]
    fn tree_of(&self, node: u32) -> &TreeInfo {
        let mut k = 0;
        while k + 1 < self.trees.len() && node > self.trees[k].end {
            k += 1;
        }
        &self.trees[k]
    }
    /// Parameters for a cluster of tree `t` (a cluster never mixes groups).
    #[inline]
    fn params_for(&self, t: &TreeInfo) -> &ShadingParams {
        self.params.of(t.group)
    }
}

#[inline]
fn scalar(c: Rgb) -> f64 {
    c[0] as f64 + c[1] as f64 + c[2] as f64
}

/// Error bound of a node for a point (0: exact, never refined).
#[inline]
fn bound_of(ctx: &Ctx, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>, n: &Node, t: &TreeInfo) -> f32 {
    error_bound(t.kind, n, sp, pf, b, ctx.params_for(t))
}

/// The lightcut error bound of a cluster of `kind` at a point: `sum_c M_ub,c G_ub I_c`, with
/// the albedo on the diffuse path (`glossy = None`), as f32; 0 for a leaf or a black
/// cluster (exact, never refined). `params`: the cluster's group's.
#[inline]
pub(crate) fn error_bound(
    kind: LightKind, n: &Node, sp: &ShadingPoint, pf: &PointFrame, glossy: Option<&Bsdf>, params: &ShadingParams,
) -> f32 {
    match glossy {
        None => {
            let weight = sp.albedo[0] as f64 * n.intensity[0] as f64
                + sp.albedo[1] as f64 * n.intensity[1] as f64
                + sp.albedo[2] as f64 * n.intensity[2] as f64;
            if n.is_leaf() || weight <= 0.0 {
                0.0
            } else {
                (cluster_bound_at(kind, &n.bbox, &n.cone, pf, params) * weight).min(f32::MAX as f64) as f32
            }
        }
        Some(b) => {
            if n.is_leaf() || n.intensity.iter().all(|&v| v <= 0.0) {
                0.0
            } else {
                // Scalar error criterion: sum over channels of M_ub,c G_ub I_c.
                let m = cluster_bound_bsdf(kind, &n.bbox, &n.cone, sp, b, params);
                let s = m[0] * n.intensity[0] as f64 + m[1] * n.intensity[1] as f64 + m[2] * n.intensity[2] as f64;
                if s.is_finite() {
                    s.min(f32::MAX as f64) as f32
                } else {
                    f32::MAX
                }
            }
        }
    }
}

impl PointState {
    fn new(index: u32) -> Self {
        PointState {
            index,
            stage: Stage::Fresh,
            heap: Heap::default(),
            cold: Vec::new(),
            cold_max: 0,
            mgvs: Vec::new(),
            done: Parts::default(),
            total: 0.0,
            cut_size: 0,
            rays: 0,
            evals: 0,
            batch_at: 0,
            pending: Vec::new(),
            result: Parts::default(),
            cut: Vec::new(),
        }
    }

    fn n_pending(&self) -> usize {
        self.pending.len()
    }

    /// A new point with the (empty) buffers of a finished one: a cut's vectors grow to a
    /// few kB each, and growing them anew for every point cost reallocations and page faults.
    fn with_buffers(index: u32, b: Buffers) -> Self {
        let mut p = PointState::new(index);
        p.heap.v = b.heap;
        p.cold = b.cold;
        p.pending = b.pending;
        p.mgvs = b.mgvs;
        p
    }

    fn take_buffers(&mut self) -> Buffers {
        let mut b = Buffers {
            heap: std::mem::take(&mut self.heap.v),
            cold: std::mem::take(&mut self.cold),
            pending: std::mem::take(&mut self.pending),
            mgvs: std::mem::take(&mut self.mgvs),
        };
        b.heap.clear();
        b.cold.clear();
        b.pending.clear();
        b.mgvs.clear();
        b
    }

    /// Ask for the cache lines `advance` will read first: the answered rays, the top of the
    /// heap and the end of `cold`. Issued a few points ahead, so that the misses of one
    /// point overlap the work on the previous ones instead of stalling it.
    #[inline]
    fn prefetch(&self) {
        if !matches!(self.stage, Stage::InFlight | Stage::Answered) {
            return;
        }
        let pend = self.pending.as_ptr() as *const u8;
        for k in 0..(self.pending.len() * std::mem::size_of::<Pending>()).div_ceil(64) {
            prefetch(pend.wrapping_add(64 * k));
        }
        let heap = self.heap.v.as_ptr() as *const u8;
        // The whole heap while it is small (it usually is: see `cold`), else its top levels.
        for k in 0..((self.heap.v.len() + 1).min(1 + HEAP_D + HEAP_D * HEAP_D) * std::mem::size_of::<Entry>())
            .div_ceil(64)
            .min(24)
        {
            prefetch(heap.wrapping_add(64 * k));
        }
        if !self.cold.is_empty() {
            prefetch(self.cold.as_ptr().wrapping_add(self.cold.len() - 1) as *const u8);
        }
    }

    #[inline]
    fn mgv_of(&self, b: Option<&Bsdf>, e: &Entry) -> Rgb {
        match b {
            None => {
                let s = f32::from_bits(e.mgv);
                [s, s, s]
            }
            Some(_) => self.mgvs[e.mgv as usize],
        }
    }

    /// Add a node to the cut with its representative's `M G V`.
    #[inline]
    fn insert(&mut self, ctx: &Ctx, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>, node: u32, mgv: Rgb) {
        let n = &ctx.tree.nodes[node as usize];
        let t = ctx.tree_of(node);
        let bound = bound_of(ctx, sp, pf, b, n, t);
        self.insert_known(ctx, sp, b, node, &n.intensity, t.comp, mgv, bound);
    }

    /// `insert` with the node's bound, intensity and component already known.
    #[inline]
    #[allow(clippy::too_many_arguments)]
    fn insert_known(
        &mut self, ctx: &Ctx, sp: &ShadingPoint, b: Option<&Bsdf>, node: u32, intensity: &Rgb, comp: Component,
        mgv: Rgb, bound: f32,
    ) {
        let est = estimate(sp, b, intensity, mgv);
        self.total += scalar(est);
        self.cut_size += 1;
        if bound > 0.0 {
            let m = match b {
                None => mgv[0].to_bits(),
                Some(_) => {
                    self.mgvs.push(mgv);
                    (self.mgvs.len() - 1) as u32
                }
            };
            let e = Entry::new(bound, node, m);
            if (bound as f64) <= ctx.ratio * self.total {
                self.cold.push(e);
                self.cold_max = self.cold_max.max(e.key);
            } else {
                self.heap.push(e);
            }
        } else {
            if ctx.keep_cuts {
                self.cut.push((node, mgv));
            }
            self.done.add_f32(comp, est);
        }
    }

    /// Evaluate a node's representative; queue a ray or insert the node directly.
    /// Returns true when a ray is needed.
    fn evaluate(&mut self, ctx: &Ctx, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>, node: u32) -> bool {
        self.evals += 1;
        let n = &ctx.tree.nodes[node as usize];
        let t = ctx.tree_of(node);
        let light = &ctx.lights.lights[n.rep as usize];
        let prm = ctx.params_for(t);
        // The reference integrator's term for the same light (`shading::sample_light_bsdf`).
        let term = unshadowed_term(light, sp, b, prm);
        let s = term.mg;
        let black = estimate(sp, b, &n.intensity, s).iter().all(|&v| v <= 0.0);
        if !light.cast_shadow || black || s.iter().all(|&v| v <= 0.0) {
            self.insert(ctx, sp, pf, b, node, s);
            return false;
        }
        let bound = bound_of(ctx, sp, pf, b, n, t);
        self.pending.push(Pending {
            node,
            bound,
            intensity: n.intensity,
            comp: t.comp,
            vis: 0.0,
            s,
            ray: shadow_ray(sp, term.w, term.dist, prm, light.touching),
        });
        true
    }

    /// Run until a shadow ray is needed or the cut is final.
    fn advance(&mut self, ctx: &Ctx, sp: &ShadingPoint) {
        let b = ctx.rx.glossy(self.index as usize);
        let pf = PointFrame::new(sp);
        match self.stage {
            Stage::Fresh => {
                for &r in &ctx.tree.roots {
                    self.evaluate(ctx, sp, &pf, b, r);
                }
            }
            Stage::Answered => {
                let pending = std::mem::take(&mut self.pending);
                for p in &pending {
                    self.insert_known(
                        ctx,
                        sp,
                        b,
                        p.node,
                        &p.intensity,
                        p.comp,
                        if p.vis == 1.0 { p.s } else { rgb_scale(p.s, p.vis.max(0.0)) },
                        p.bound,
                    );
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
            if self.cut_size + self.pending.len() as u32 >= ctx.max_cut {
                break;
            }
            let Some(top) = self.top_above(ctx.ratio * self.total) else { break };
            self.heap.pop();
            let nodes = &ctx.tree.nodes;
            let n = &nodes[top.node() as usize];
            // Both children are read below: start both misses now, and the other child's
            // light as soon as its node is known, so they overlap the shared child's bound.
            prefetch(&nodes[n.left as usize] as *const Node as *const u8);
            prefetch(&nodes[n.right as usize] as *const Node as *const u8);
            // The heap's new top is the likely next node to refine (unless a child beats it).
            if let Some(next) = self.heap.peek() {
                prefetch(&nodes[next.node() as usize] as *const Node as *const u8);
            }
            let mgv = self.mgv_of(b, &top);
            self.total -= scalar(estimate(sp, b, &n.intensity, mgv));
            self.cut_size -= 1;
            let (shared, other) =
                if nodes[n.left as usize].rep == n.rep { (n.left, n.right) } else { (n.right, n.left) };
            prefetch(&ctx.lights.lights[nodes[other as usize].rep as usize] as *const _ as *const u8);
            // Both children's estimates are computed; the shared one needs no ray.
            self.evals += 1;
            self.insert(ctx, sp, &pf, b, shared, mgv);
            self.evaluate(ctx, sp, &pf, b, other);
        }
        if self.pending.is_empty() {
            self.finish(sp, ctx);
        } else {
            self.stage = Stage::HasRays;
        }
    }

    /// The cut's largest-bound node (the heap's top once `cold` is merged as needed) if
    /// its bound exceeds `t`, else `None`: exactly the node a single heap over the whole
    /// cut would pop, or the same decision to stop.
    #[inline]
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn top_above(&mut self, t: f64) -> Option<Entry> {
        // The negation of the stop test `bound <= ratio * total` (also for a NaN total).
        let exceeds = |e: &Entry| !((e.bound() as f64) <= t);
        let hk = self.heap.peek().map_or(0, |e| e.key);
        if self.cold_max > hk {
            // The cut's largest bound is in `cold`.
            if !exceeds(&Entry { key: self.cold_max, mgv: 0 }) {
                return None;
            }
            // Move every cold node that would be popped before the heap's top (larger key)
            // and exceeds t. What stays is below the heap's new top or does not exceed t,
            // so the heap's top is the cut's largest bound whenever that exceeds t.
            let (mut i, mut max) = (0, 0);
            while i < self.cold.len() {
                let e = self.cold[i];
                if e.key > hk && exceeds(&e) {
                    self.heap.push(e);
                    self.cold.swap_remove(i);
                } else {
                    max = max.max(e.key);
                    i += 1;
                }
            }
            self.cold_max = max;
        }
        let top = *self.heap.peek()?;
        if exceeds(&top) {
            Some(top)
        } else {
            None
        }
    }

    fn finish(&mut self, sp: &ShadingPoint, ctx: &Ctx) {
        let b = ctx.rx.glossy(self.index as usize);
        let mut sum = self.done;
        for e in self.heap.iter().chain(self.cold.iter()) {
            let node = e.node();
            let n = &ctx.tree.nodes[node as usize];
            sum.add_f32(ctx.tree_of(node).comp, estimate(sp, b, &n.intensity, self.mgv_of(b, e)));
        }
        self.result = sum;
        if ctx.keep_cuts {
            let mut cut = std::mem::take(&mut self.cut);
            cut.extend(self.heap.iter().chain(self.cold.iter()).map(|e| (e.node(), self.mgv_of(b, e))));
            self.cut = cut;
        }
        // Emptied but kept: the integrator hands the buffers to a new point.
        self.heap.v.clear();
        self.cold.clear();
        self.cold_max = 0;
        self.mgvs.clear();
        self.stage = Stage::Finished;
    }
}

pub struct LightcutIntegrator {
    lights: Arc<LightSet>,
    tree: Arc<LightTree>,
    trees: Vec<TreeInfo>,
    rx: Receivers,
    params: GroupParams,
    error_ratio: f32,
    max_cut_size: u32,
    max_active: usize,
    /// Clusters a point may refine per wave before it waits for their shadow rays.
    rays_per_wave: usize,
    /// Next shading point to start.
    cursor: usize,
    active: Vec<PointState>,
    /// Buffers of finished points, for the next points started.
    spare: Vec<Buffers>,
    /// Slots of `active` whose rays are in the batch handed out, in batch order.
    in_flight: Vec<u32>,
    in_flight_rays: usize,
    /// The answers to the last batch, applied to its points (`InFlight`, at `batch_at`) at
    /// the start of the next wave, inside its parallel loop: no parallel region of its own.
    answers: Vec<f32>,
    /// Round-robin start of ray collection, so no point waits behind others forever.
    rr: usize,
    estimate: Estimate,
    /// Final cut per point, recorded only `with_kept_cuts`.
    keep_cuts: bool,
    cuts: Vec<Vec<(u32, Rgb)>>,
}

impl LightcutIntegrator {
    /// `points`: shading points (diffuse) or `Receivers` (with materials). `error_ratio`:
    /// the Weber fraction (0.02 in the paper); 0 refines every cluster that can contribute,
    /// i.e. the exact sum. `max_cut_size`: at least 1.
    pub fn new(
        lights: Arc<LightSet>, tree: Arc<LightTree>, points: impl Into<Receivers>, params: ShadingParams,
        error_ratio: f32, max_cut_size: u32,
    ) -> Self {
        let rx = points.into();
        let n = rx.len();
        let trees = tree_infos(&lights, &tree);
        LightcutIntegrator {
            lights,
            tree,
            trees,
            rx,
            params: GroupParams::new(params),
            error_ratio: error_ratio.max(0.0),
            max_cut_size: max_cut_size.max(1),
            max_active: DEFAULT_MAX_ACTIVE,
            rays_per_wave: DEFAULT_RAYS_PER_WAVE,
            cursor: 0,
            active: Vec::new(),
            spare: Vec::new(),
            in_flight: Vec::new(),
            in_flight_rays: 0,
            answers: Vec::new(),
            rr: 0,
            estimate: Estimate::new(n),
            keep_cuts: false,
            cuts: Vec::new(),
        }
    }

    /// Builds the light tree (PLOC, seeded representatives) and the integrator.
    pub fn with_tree_built(
        lights: Arc<LightSet>, points: Vec<ShadingPoint>, params: ShadingParams, error_ratio: f32, max_cut_size: u32,
        seed: u64,
    ) -> Self {
        let tree = Arc::new(LightTree::build(&lights, seed));
        Self::new(lights, tree, points, params, error_ratio, max_cut_size)
    }

    /// Per-point materials (`Receivers::set_materials`): estimates use `Bsdf::eval`, error
    /// bounds `Bsdf::bound_rgb`. Panics if the lengths differ.
    pub fn with_materials(mut self, bsdfs: Vec<Bsdf>) -> Self {
        self.rx.set_materials(bsdfs);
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

    /// Record every point's final cut, for `take_cuts` (the corner samples of
    /// reconstruction cuts turn them into impostors).
    pub fn with_kept_cuts(mut self) -> Self {
        self.keep_cuts = true;
        self.cuts = vec![Vec::new(); self.rx.len()];
        self
    }

    /// The final cuts as (node, representative's `M G V`), once every point is finished
    /// (`with_kept_cuts`; empty otherwise). Leaves the integrator without them.
    pub fn take_cuts(&mut self) -> Vec<Vec<(u32, Rgb)>> {
        std::mem::take(&mut self.cuts)
    }

    /// Shading points and materials as the integrator uses them (diffuse albedo applied).
    pub fn receivers(&self) -> &Receivers {
        &self.rx
    }

    /// The shading parameters per light group.
    pub fn params(&self) -> &GroupParams {
        &self.params
    }

    pub fn tree(&self) -> &Arc<LightTree> {
        &self.tree
    }

    fn retire_and_refill(&mut self) {
        let est = &mut self.estimate;
        let spare = &mut self.spare;
        let (keep, cuts) = (self.keep_cuts, &mut self.cuts);
        self.active.retain_mut(|s| {
            if s.stage == Stage::Finished {
                spare.push(s.take_buffers());
                let i = s.index as usize;
                est.store(i, &s.result, s.rays, s.evals, s.cut_size);
                if keep {
                    cuts[i] = std::mem::take(&mut s.cut);
                }
                false
            } else {
                true
            }
        });
        while self.active.len() < self.max_active && self.cursor < self.rx.len() {
            let i = self.cursor as u32;
            self.active.push(match self.spare.pop() {
                Some(b) => PointState::with_buffers(i, b),
                None => PointState::new(i),
            });
            self.cursor += 1;
        }
        if self.cursor >= self.rx.len() {
            self.spare = Vec::new();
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
                trees: &self.trees,
                params: &self.params,
                rx: &self.rx,
                ratio: self.error_ratio as f64,
                max_cut: self.max_cut_size,
                rays_per_wave: self.rays_per_wave,
                keep_cuts: self.keep_cuts,
            };
            let points = &self.rx.points;
            let answers = &self.answers;
            self.active.par_chunks_mut(CHUNK).for_each(|chunk| {
                for j in 0..chunk.len() {
                    if let Some(ahead) = chunk.get(j + PREFETCH_AHEAD) {
                        ahead.prefetch();
                    }
                    if let Some(next) = chunk.get(j + 1) {
                        // Its heap's first line was asked for PREFETCH_AHEAD points ago: the
                        // node on top is most likely the first it refines.
                        if let (Stage::InFlight | Stage::Answered, Some(e)) = (next.stage, next.heap.peek()) {
                            prefetch(&ctx.tree.nodes[e.node() as usize] as *const Node as *const u8);
                        }
                    }
                    let s = &mut chunk[j];
                    if s.stage == Stage::InFlight {
                        let at = s.batch_at as usize;
                        for (k, p) in s.pending.iter_mut().enumerate() {
                            p.vis = answers[at + k];
                        }
                        s.stage = Stage::Answered;
                    }
                    if matches!(s.stage, Stage::Fresh | Stage::Answered) {
                        s.advance(&ctx, &points[s.index as usize]);
                    }
                }
            });
            self.answers.clear();
            // Which points go into the batch (in round-robin order from `rr`) and where
            // their rays start: a pass over the point states only. The rays themselves are
            // then copied in parallel (each point's pending rays are a cache miss away).
            let n = self.active.len();
            let mut total = 0usize;
            let mut k = 0;
            while k < n {
                let slot = (self.rr + k) % n;
                let s = &mut self.active[slot];
                if s.stage == Stage::HasRays {
                    let np = s.n_pending();
                    if total > 0 && total + np > max_rays {
                        break;
                    }
                    s.batch_at = total as u32;
                    total += np;
                    s.rays += np as u32;
                    s.stage = Stage::InFlight;
                    self.in_flight.push(slot as u32);
                }
                k += 1;
            }
            self.rr = (self.rr + k) % n;
            if total > 0 {
                let mut batch = RayBatch {
                    origins: vec![0.0; 3 * total],
                    directions: vec![0.0; 3 * total],
                    tfar: vec![0.0; total],
                };
                {
                    type Work<'s, 'b> = (&'s PointState, &'b mut [f32], &'b mut [f32], &'b mut [f32]);
                    let mut work: Vec<Work> = Vec::with_capacity(self.in_flight.len());
                    let (mut o, mut d, mut t) =
                        (&mut batch.origins[..], &mut batch.directions[..], &mut batch.tfar[..]);
                    for &slot in &self.in_flight {
                        let s = &self.active[slot as usize];
                        let np = s.n_pending();
                        let (o1, o2) = std::mem::take(&mut o).split_at_mut(3 * np);
                        let (d1, d2) = std::mem::take(&mut d).split_at_mut(3 * np);
                        let (t1, t2) = std::mem::take(&mut t).split_at_mut(np);
                        (o, d, t) = (o2, d2, t2);
                        work.push((s, o1, d1, t1));
                    }
                    let copy = |(s, o, d, t): &mut Work| {
                        for (j, p) in s.pending.iter().enumerate() {
                            let r = &p.ray;
                            o[3 * j..3 * j + 3].copy_from_slice(&[r.origin.x, r.origin.y, r.origin.z]);
                            d[3 * j..3 * j + 3].copy_from_slice(&[r.direction.x, r.direction.y, r.direction.z]);
                            t[j] = r.tfar;
                        }
                    };
                    // A parallel region costs a wake-up of the pool (and idle spinning after):
                    // only for batches large enough to gain from it.
                    if total >= PARALLEL_COPY_RAYS {
                        work.par_iter_mut().with_min_len(256).for_each(copy);
                    } else {
                        work.iter_mut().for_each(copy);
                    }
                }
                self.in_flight_rays = total;
                return Some(batch);
            }
        }
    }

    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String> {
        check_answer(transmittance.len(), self.in_flight_rays)?;
        // Every point in flight is in this batch, at its `batch_at`; `next_rays` applies them.
        self.answers.clear();
        self.answers.extend_from_slice(transmittance);
        self.in_flight.clear();
        self.in_flight_rays = 0;
        Ok(())
    }

    fn estimate(&self) -> &Estimate {
        &self.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heap_pops_in_the_order_of_std_binary_heap() {
        // Interleaved pushes and pops of unique keys (as in a cut: bound bits over the node
        // complement): the d-ary heap must pop exactly the sequence BinaryHeap pops.
        let mut st = 99u64;
        let mut next = || {
            st = crate::sampler::splitmix64(st);
            st
        };
        let mut h = Heap::default();
        let mut r = std::collections::BinaryHeap::new();
        let mut node = 0u32;
        for _ in 0..200_000 {
            if next() % 3 != 0 || r.is_empty() {
                // Few distinct bounds, so equal bounds (ties on the node) are common.
                let bound = 1.0 + (next() % 64) as f32;
                node += 1 + (next() % 5) as u32;
                let e = Entry::new(bound, node, node ^ 0x55);
                h.push(e);
                r.push(e.key);
            } else {
                let (a, b) = (h.pop().unwrap(), r.pop().unwrap());
                assert_eq!(a.key, b);
                assert_eq!(a.mgv, a.node() ^ 0x55);
                assert_eq!(h.peek().map(|e| e.key), r.peek().copied());
            }
        }
        let mut keys: Vec<u64> = h.iter().map(|e| e.key).collect();
        keys.sort_unstable();
        assert_eq!(keys, r.into_sorted_vec());
    }
}
