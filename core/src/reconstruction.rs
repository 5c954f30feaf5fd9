//! Reconstruction cuts (Walter et al. 2005, section 5) as two wavefront integrators.
//!
//! 1. `CornerIntegrator`: a lightcut at every block-corner sample (`cut::LightcutIntegrator`
//!    with its final cuts kept, up to `RAYS_PER_WAVE` clusters refined per wave), each cut
//!    turned into **impostors**: for every
//!    node on or above the cut, a directional light that reproduces the cluster's effect at
//!    the sample. A cut node's impostor is its representative's direction `w` with the
//!    material-free irradiance `E = I_C G_j V_j` (per channel); a node above the cut sums its
//!    cut descendants `j`: `E = sum E_j` and, per channel, the vector `F = sum E_j w_j`. A
//!    diffuse receiver evaluates it as `albedo/pi * max(0, n.F)`, which is exact for the sum
//!    of its descendants as long as they are above the horizon (the cosine is linear in the
//!    direction; one vector per channel, because lights of different colours in one cluster
//!    come from different directions); a glossy receiver as `f(wo, D/|D|) |D| E` with the
//!    mean direction `D = sum_c F_c / sum_c E_c` (length <= 1, 1 when the directions agree).
//! 2. `ReconstructionIntegrator`: per eye ray a top-down walk of the light tree with the
//!    impostors of the corners of its block (bilinear weights from Python). At each node:
//!    * **discard** when the cluster's impostor is black (occluded or unlit) at every corner;
//!    * **interpolate** when it is unoccluded at every corner and the corners' intensities are
//!      within a factor `1 + similarity` (and, for a glossy eye point, the impostors' directions
//!      are coherent: `|D| >= glossy_coherence`): the weighted sum of the corners' impostors,
//!      each evaluated with the eye point's own material (so highlights move with the view),
//!      unless that sum exceeds `1 + similarity` times the cluster's unshadowed bound at the
//!      eye point (its exact value for a leaf): then the corners saw light the eye point
//!      cannot receive, and the node goes on as below;
//!    * otherwise, **shadow ray** when the node is a leaf or its lightcut error bound at the eye
//!      point is below `error_ratio` times the interpolated corner total (the lightcut estimate
//!      `M_j G_j V_j I_C` with one ray to the representative), else **recurse** into both children.
//!
//!    An interpolated cluster above `verify_fraction` of the estimate that looks like one
//!    light (`point_like`) counts only if a shadow ray from the eye point to its
//!    representative is unoccluded (thin shadows between corners). The walk's decisions
//!    depend only on the corners and bounds, never on the eye ray's own visibility, so each
//!    eye ray emits all its rays in one wave.
//!
//! Deterministic: every decision depends on the point's inputs and visibility answers only,
//! results are bit-identical for any `max_rays` and thread count.
//!
//! Top layer of the integrators (see `lib.rs`): the corner lightcuts are `cut.rs`'s
//! integrator and share its `error_bound`; each light's term comes from `shading.rs`. The
//! Python bindings `CornerCuts` and `ReconstructionCuts` are in `python/reconstruction.rs`.

use std::collections::HashMap;
use std::sync::Arc;

use rayon::prelude::*;

use crate::bounds::PointFrame;
use crate::brdf::Bsdf;
use crate::cut::{error_bound, LightcutIntegrator};
use crate::light_tree::{LightTree, Node, NONE};
use crate::lights::LightSet;
use crate::shading::{
    clamp_material, estimate, shadow_ray, unshadowed_term, GroupParams, Receivers, ShadingParams, ShadingPoint,
    ShadowRay, Term, INV_PI,
};
use crate::vec3::{Rgb, Vec3};
use crate::wavefront::{check_answer, Component, Estimate, Integrator, Parts, RayBatch};

/// Clusters a corner refines per wave (as `cut::DEFAULT_RAYS_PER_WAVE`).
pub const RAYS_PER_WAVE: usize = 8;

/// Eye rays walked at once: bounds the memory of the pending rays.
pub const EYE_CHUNK: usize = 16 * 1024;

/// The impostor of one node at one corner sample. 56 bytes.
#[derive(Clone, Copy, Debug)]
pub struct Impostor {
    pub node: u32,
    /// Material-free irradiance of the visible part of the cluster (RGB).
    pub e: Rgb,
    /// Per channel, the irradiance-weighted sum of the directions towards the cluster's
    /// visible lights (`|f[c]| <= e[c]`).
    pub f: [Vec3; 3],
    /// Some light of the cluster that could contribute is occluded at the sample.
    pub occluded: bool,
}

impl Impostor {
    /// Mean direction over all channels (length <= 1; zero when the cluster is black).
    #[inline]
    pub fn mean_direction(&self) -> Vec3 {
        let s = self.e[0] + self.e[1] + self.e[2];
        if s > 0.0 {
            (self.f[0] + self.f[1] + self.f[2]) / s
        } else {
            Vec3::ZERO
        }
    }
}

/// A corner sample after its lightcut: impostors sorted by node.
#[derive(Clone, Debug, Default)]
pub struct CornerCut {
    pub impostors: Vec<Impostor>,
    /// Sum of the channels of the corner's lightcut estimate.
    pub total: f32,
    /// Shadowed over unshadowed estimate of the cut (1 when the cut is black).
    pub visible_fraction: f32,
}

impl CornerCut {
    #[inline]
    pub fn get(&self, node: u32) -> Option<&Impostor> {
        self.impostors.binary_search_by_key(&node, |i| i.node).ok().map(|k| &self.impostors[k])
    }
}

/// Thresholds of the reconstruction walk (README: "Reconstruction cuts").
#[derive(Clone, Copy, Debug)]
pub struct ReconSettings {
    /// A cluster gets a shadow ray instead of recursion when its error bound at the eye
    /// point is below this fraction of the interpolated corner estimate (lightcut criterion).
    pub error_ratio: f32,
    /// Interpolate when the corners' impostor intensities differ by less than this factor.
    pub similarity: f32,
    /// Glossy eye points interpolate only impostors with `|D|` at least this.
    pub glossy_coherence: f32,
    /// Nodes in one reconstruction cut at most; beyond it every open node gets a ray.
    pub max_cut_size: u32,
    /// An interpolated cluster that carries more than this fraction of the interpolated
    /// corner estimate still gets one shadow ray to its representative from the eye point
    /// (interpolated value times that visibility): a shadow thinner than the block that
    /// touches none of its corners (a beam's shadow on the ground) is then kept. 0 = every
    /// interpolated cluster, >= 1 = none (the paper's plain interpolation).
    pub verify_fraction: f32,
}

impl Default for ReconSettings {
    fn default() -> Self {
        ReconSettings {
            error_ratio: 0.02,
            similarity: 0.25,
            glossy_coherence: 0.995,
            max_cut_size: 1000,
            verify_fraction: 0.1,
        }
    }
}

#[inline]
fn lum(c: Rgb) -> f64 {
    c[0] as f64 + c[1] as f64 + c[2] as f64
}

fn lum_f64(c: [f64; 3]) -> f64 {
    c[0] + c[1] + c[2]
}

#[inline]
fn component(lights: &LightSet, tree: &LightTree, light: u32) -> Component {
    Component::of(lights.lights[light as usize].kind, tree.group(light))
}

/// The parameters of the cluster represented by `light` (a cluster never mixes groups).
#[inline]
fn params_of<'a>(params: &'a GroupParams, tree: &LightTree, light: u32) -> &'a ShadingParams {
    params.of(tree.group(light))
}

/// The unshadowed term of a node's representative (`shading::unshadowed_term`).
#[inline]
fn rep_term(lights: &LightSet, sp: &ShadingPoint, b: Option<&Bsdf>, n: &Node, params: &ShadingParams) -> Term {
    unshadowed_term(&lights.lights[n.rep as usize], sp, b, params)
}

/// The lightcut error bound of a node at a point (0 for leaves), `cut.rs`'s.
#[inline]
fn node_bound(
    lights: &LightSet, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>, n: &Node, params: &ShadingParams,
) -> f32 {
    error_bound(lights.lights[n.rep as usize].kind, n, sp, pf, b, params)
}

/// The cluster looks like one light from all corners (its lit part within about 0.8
/// degrees) and the representative, seen from the eye point, lies in that direction: one
/// shadow ray then stands for the cluster's visibility without cutting a penumbra in two
/// (and never tests a representative that does not light the point).
#[inline]
fn point_like(imps: &[Option<&Impostor>], w: Vec3) -> bool {
    imps.iter().all(|i| {
        i.is_some_and(|i| {
            let d = i.mean_direction();
            let l = d.length();
            l >= POINT_LIKE && w.dot(d) >= POINT_LIKE * l
        })
    })
}

/// `|D|` of a cluster whose lights lie within about 0.8 degrees of each other.
const POINT_LIKE: f32 = 0.9999;

/// Parent of every node (`NONE` for roots).
pub fn parents(tree: &LightTree) -> Vec<u32> {
    let mut p = vec![NONE; tree.nodes.len()];
    for (i, n) in tree.nodes.iter().enumerate() {
        if !n.is_leaf() {
            p[n.left as usize] = i as u32;
            p[n.right as usize] = i as u32;
        }
    }
    p
}

// -- phase 1: lightcuts at the corners ---------------------------------------------------

#[derive(Default, Clone, Copy)]
struct Acc {
    e: [f64; 3],
    f: [[f64; 3]; 3],
    occluded: bool,
}

/// Impostors of every node on or above a corner's cut.
fn build_impostors(
    lights: &LightSet, tree: &LightTree, parent: &[u32], sp: &ShadingPoint, b: Option<&Bsdf>, params: &GroupParams,
    cut: &[(u32, Rgb)],
) -> CornerCut {
    let mut acc: HashMap<u32, Acc> = HashMap::with_capacity(cut.len() * 2);
    let (mut total, mut vis_est, mut uns_est) = (0.0f64, 0.0f64, 0.0f64);
    for &(node, mgv) in cut {
        let n = &tree.nodes[node as usize];
        let Term { w, g, mg: s, .. } = rep_term(lights, sp, b, n, params_of(params, tree, n.rep));
        let est = lum(estimate(sp, b, &n.intensity, mgv));
        let unshadowed = lum(estimate(sp, b, &n.intensity, s));
        total += est;
        vis_est += est;
        uns_est += unshadowed;
        let visible = mgv.iter().any(|&v| v > 0.0);
        let e: [f64; 3] = if visible { std::array::from_fn(|c| n.intensity[c] as f64 * g as f64) } else { [0.0; 3] };
        let occluded = !visible && unshadowed > 0.0;
        let mut k = node;
        while k != NONE {
            let a = acc.entry(k).or_default();
            for c in 0..3 {
                a.e[c] += e[c];
                a.f[c][0] += e[c] * w.x as f64;
                a.f[c][1] += e[c] * w.y as f64;
                a.f[c][2] += e[c] * w.z as f64;
            }
            a.occluded |= occluded;
            k = parent[k as usize];
        }
    }
    let mut impostors: Vec<Impostor> = acc
        .into_iter()
        .map(|(node, a)| Impostor {
            node,
            e: a.e.map(|v| v as f32),
            f: a.f.map(|v| Vec3::new(v[0] as f32, v[1] as f32, v[2] as f32)),
            occluded: a.occluded,
        })
        .collect();
    impostors.sort_unstable_by_key(|i| i.node);
    CornerCut {
        impostors,
        total: total as f32,
        visible_fraction: if uns_est > 0.0 { (vis_est / uns_est) as f32 } else { 1.0 },
    }
}

/// Lightcuts at the corner samples, keeping the impostors (`corners()` once finished):
/// the lightcut integrator of `cut.rs` with its final cuts kept, then `build_impostors`.
pub struct CornerIntegrator {
    inner: LightcutIntegrator,
    lights: Arc<LightSet>,
    corners: Option<Vec<CornerCut>>,
}

impl CornerIntegrator {
    pub fn new(
        lights: Arc<LightSet>, tree: Arc<LightTree>, points: impl Into<Receivers>, params: ShadingParams,
        error_ratio: f32, max_cut_size: u32,
    ) -> Self {
        let inner = LightcutIntegrator::new(lights.clone(), tree, points, params, error_ratio, max_cut_size.max(1))
            .with_rays_per_wave(RAYS_PER_WAVE)
            .with_kept_cuts();
        CornerIntegrator { inner, lights, corners: None }
    }

    pub fn with_materials(mut self, bsdfs: Vec<Bsdf>) -> Self {
        self.inner = self.inner.with_materials(bsdfs);
        self
    }

    /// The corners' impostors; `None` until every lightcut is finished. Taking them
    /// leaves `None` behind.
    pub fn take_corners(&mut self) -> Option<Vec<CornerCut>> {
        self.corners.take()
    }

    pub fn corners(&self) -> Option<&[CornerCut]> {
        self.corners.as_deref()
    }

    fn finish_all(&mut self) {
        let cuts = self.inner.take_cuts();
        let tree = self.inner.tree().clone();
        let parent = parents(&tree);
        let (lights, params, rx) = (&*self.lights, self.inner.params(), self.inner.receivers());
        let corners: Vec<CornerCut> = cuts
            .par_iter()
            .enumerate()
            .map(|(i, cut)| build_impostors(lights, &tree, &parent, &rx.points[i], rx.glossy(i), params, cut))
            .collect();
        self.corners = Some(corners);
    }
}

impl Integrator for CornerIntegrator {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        if self.corners.is_some() {
            return None;
        }
        let b = self.inner.next_rays(max_rays);
        if b.is_none() {
            self.finish_all();
        }
        b
    }

    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String> {
        self.inner.set_visibility(transmittance)
    }

    fn progress(&self) -> f64 {
        if self.corners.is_some() {
            1.0
        } else {
            self.inner.progress()
        }
    }

    fn estimate(&self) -> &Estimate {
        self.inner.estimate()
    }
}

// -- phase 2: reconstruction cuts at the eye rays ------------------------------------------

/// Decisions of one reconstruction cut: nodes interpolated, discarded, recursed into and
/// evaluated with a shadow ray.
pub const INTERPOLATED: usize = 0;
pub const DISCARDED: usize = 1;
pub const RECURSED: usize = 2;
pub const SHADOW_RAYED: usize = 3;

struct EyeWork {
    index: u32,
    /// What is known without the eye ray's shadow rays.
    base: Parts,
    /// (estimate without V, the part it feeds, ray)
    rays: Vec<(Rgb, Component, ShadowRay)>,
    counts: [u32; 4],
    evals: u32,
}

impl EyeWork {
    fn new(index: u32) -> Self {
        EyeWork { index, base: Parts::default(), rays: Vec::new(), counts: [0; 4], evals: 0 }
    }
}

/// Per eye ray: up to four corners (index into the corner list, -1 = none) and weights.
pub type CornerLinks = [(i32, f32); 4];

pub struct ReconstructionIntegrator {
    lights: Arc<LightSet>,
    tree: Arc<LightTree>,
    corners: Arc<Vec<CornerCut>>,
    rx: Receivers,
    links: Vec<CornerLinks>,
    params: GroupParams,
    settings: ReconSettings,
    cursor: usize,
    chunk: Vec<EyeWork>,
    chunk_pos: usize,
    in_flight: Vec<u32>,
    in_flight_rays: usize,
    estimate: Estimate,
    /// Per eye ray: [interpolated, discarded, recursed, shadow-rayed] node counts.
    pub decisions: Vec<[u32; 4]>,
}

impl ReconstructionIntegrator {
    /// Panics if `links` has another length than `points` or names a corner out of range.
    pub fn new(
        lights: Arc<LightSet>, tree: Arc<LightTree>, corners: Arc<Vec<CornerCut>>, points: impl Into<Receivers>,
        links: Vec<CornerLinks>, params: ShadingParams, settings: ReconSettings,
    ) -> Self {
        let rx: Receivers = points.into();
        assert_eq!(links.len(), rx.len(), "one corner set per eye ray");
        assert!(links.iter().flatten().all(|&(c, _)| c < corners.len() as i32), "corner index out of range");
        let n = rx.len();
        ReconstructionIntegrator {
            lights,
            tree,
            corners,
            rx,
            links,
            params: GroupParams::new(params),
            settings,
            cursor: 0,
            chunk: Vec::new(),
            chunk_pos: 0,
            in_flight: Vec::new(),
            in_flight_rays: 0,
            estimate: Estimate::new(n),
            decisions: vec![[0; 4]; n],
        }
    }

    /// Per-eye-ray materials (`Receivers::set_materials`). Panics if the lengths differ.
    pub fn with_materials(mut self, bsdfs: Vec<Bsdf>) -> Self {
        self.rx.set_materials(bsdfs);
        self
    }

    /// The impostor evaluated at the eye point with its material.
    #[inline]
    fn eval_impostor(sp: &ShadingPoint, b: Option<&Bsdf>, imp: &Impostor, params: &ShadingParams) -> [f64; 3] {
        match b {
            None => std::array::from_fn(|k| sp.albedo[k] as f64 * (sp.normal.dot(imp.f[k]).max(0.0) * INV_PI) as f64),
            Some(bsdf) => {
                let d = imp.mean_direction();
                let len = d.length();
                if len <= 0.0 {
                    return [0.0; 3];
                }
                let m = clamp_material(bsdf.eval(d / len), params);
                std::array::from_fn(|k| m[k] as f64 * len as f64 * imp.e[k] as f64)
            }
        }
    }

    /// Upper bound of a node's unshadowed contribution at a point (channel sum): the exact
    /// value for a leaf, the lightcut bound `M_ub G_ub I_C` otherwise.
    fn upper_bound(&self, sp: &ShadingPoint, pf: &PointFrame, b: Option<&Bsdf>, n: &Node) -> f64 {
        let prm = params_of(&self.params, &self.tree, n.rep);
        if n.is_leaf() {
            lum(estimate(sp, b, &n.intensity, rep_term(&self.lights, sp, b, n, prm).mg))
        } else {
            node_bound(&self.lights, sp, pf, b, n, prm) as f64
        }
    }

    fn walk(&self, i: usize) -> EyeWork {
        let sp = &self.rx.points[i];
        let pf = PointFrame::new(sp);
        let b = self.rx.glossy(i);
        let st = &self.settings;
        let mut corners: [(Option<&CornerCut>, f64); 4] = [(None, 0.0); 4];
        let mut nc = 0;
        let mut total = 0.0f64;
        for &(c, w) in &self.links[i] {
            if c >= 0 && w > 0.0 {
                let cc = &self.corners[c as usize];
                corners[nc] = (Some(cc), w as f64);
                total += w as f64 * cc.total as f64;
                nc += 1;
            }
        }
        let wsum: f64 = corners[..nc].iter().map(|c| c.1).sum();
        let mut work = EyeWork::new(i as u32);
        let threshold = st.error_ratio as f64 * total;
        let verify = st.verify_fraction.max(0.0) as f64 * total;
        let sim = 1.0 + st.similarity.max(0.0) as f64;
        // Glossy points: a cluster must be narrower than half the lobe (|D| ~ cos of its
        // spread), and never wider than `glossy_coherence` allows.
        let coherence = b.map_or(0.0, |b| st.glossy_coherence.max((0.5 * b.lobe_half_angle()).cos() as f32));
        let mut stack: Vec<u32> = self.tree.roots.iter().rev().copied().collect();
        let mut imps: [Option<&Impostor>; 4] = [None; 4];
        while let Some(node) = stack.pop() {
            let n = &self.tree.nodes[node as usize];
            let part = component(&self.lights, &self.tree, n.rep);
            let prm = params_of(&self.params, &self.tree, n.rep);
            let mut all = nc > 0;
            for k in 0..nc {
                imps[k] = corners[k].0.unwrap().get(node);
                all &= imps[k].is_some();
            }
            if all {
                let (mut lo, mut hi, mut occ, mut coherent) = (f64::INFINITY, 0.0f64, false, true);
                for imp in imps[..nc].iter().map(|x| x.unwrap()) {
                    let s = lum(imp.e);
                    lo = lo.min(s);
                    hi = hi.max(s);
                    occ |= imp.occluded;
                    coherent &= b.is_none() || imp.mean_direction().length() >= coherence;
                }
                if hi <= 0.0 {
                    work.counts[DISCARDED] += 1;
                    continue;
                }
                if !occ && lo > 0.0 && hi <= sim * lo && (b.is_none() || coherent) {
                    let mut v = [0.0f64; 3];
                    for k in 0..nc {
                        let e = Self::eval_impostor(sp, b, imps[k].unwrap(), prm);
                        for c in 0..3 {
                            v[c] += corners[k].1 / wsum * e[c];
                        }
                    }
                    // The corners cannot see what lies between them and the sample: a sample
                    // above the plane of a downward-facing area light while its corners are
                    // below it, or one extrapolated from the corners on one side of it. The
                    // cluster's unshadowed bound at the sample itself catches such cases.
                    if lum_f64(v) <= sim * self.upper_bound(sp, &pf, b, n) {
                        work.counts[INTERPOLATED] += 1;
                        let (w, dist) = if lum_f64(v) > verify && self.lights.lights[n.rep as usize].cast_shadow {
                            let t = rep_term(&self.lights, sp, b, n, prm);
                            (t.w, t.dist)
                        } else {
                            (Vec3::ZERO, 0.0)
                        };
                        if w != Vec3::ZERO && point_like(&imps[..nc], w) {
                            let touching = self.lights.lights[n.rep as usize].touching;
                            work.rays.push((v.map(|x| x as f32), part, shadow_ray(sp, w, dist, prm, touching)));
                        } else {
                            work.base.add(part, v);
                        }
                        continue;
                    }
                }
            }
            let used = work.counts[INTERPOLATED] + work.counts[DISCARDED] + work.counts[SHADOW_RAYED];
            let forced = used + stack.len() as u32 + 2 > st.max_cut_size;
            if n.is_leaf() || forced || (node_bound(&self.lights, sp, &pf, b, n, prm) as f64) <= threshold {
                work.counts[SHADOW_RAYED] += 1;
                work.evals += 1;
                let t = rep_term(&self.lights, sp, b, n, prm);
                let est = estimate(sp, b, &n.intensity, t.mg);
                if est.iter().all(|&v| v <= 0.0) {
                    continue;
                }
                if !self.lights.lights[n.rep as usize].cast_shadow {
                    work.base.add_f32(part, est);
                } else {
                    let touching = self.lights.lights[n.rep as usize].touching;
                    work.rays.push((est, part, shadow_ray(sp, t.w, t.dist, prm, touching)));
                }
            } else {
                work.counts[RECURSED] += 1;
                stack.push(n.right);
                stack.push(n.left);
            }
        }
        work
    }

    fn finalize(&mut self, w: &EyeWork, transmittance: &[f32]) {
        let mut sum = w.base;
        for (r, &t) in w.rays.iter().zip(transmittance) {
            if t > 0.0 {
                sum.add_f32(r.1, if t == 1.0 { r.0 } else { crate::vec3::rgb_scale(r.0, t) });
            }
        }
        let i = w.index as usize;
        let cut_size = w.counts[INTERPOLATED] + w.counts[DISCARDED] + w.counts[SHADOW_RAYED];
        self.estimate.store(i, &sum, w.rays.len() as u32, w.evals, cut_size);
        self.decisions[i] = w.counts;
    }
}

impl Integrator for ReconstructionIntegrator {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        assert!(self.in_flight.is_empty(), "next_rays called before set_visibility");
        let max_rays = max_rays.max(1);
        loop {
            if self.chunk_pos >= self.chunk.len() {
                if self.cursor >= self.rx.len() {
                    return None;
                }
                let end = (self.cursor + EYE_CHUNK).min(self.rx.len());
                let this = &*self;
                let chunk: Vec<EyeWork> = (this.cursor..end).into_par_iter().map(|i| this.walk(i)).collect();
                self.chunk = chunk;
                self.chunk_pos = 0;
                self.cursor = end;
            }
            let mut batch = RayBatch::with_capacity(max_rays.min(4096));
            while self.chunk_pos < self.chunk.len() {
                let np = self.chunk[self.chunk_pos].rays.len();
                if np == 0 {
                    let w = std::mem::replace(&mut self.chunk[self.chunk_pos], EyeWork::new(0));
                    self.finalize(&w, &[]);
                    self.chunk_pos += 1;
                    continue;
                }
                if !batch.is_empty() && batch.len() + np > max_rays {
                    break;
                }
                for r in &self.chunk[self.chunk_pos].rays {
                    batch.push(&r.2);
                }
                self.in_flight.push(self.chunk_pos as u32);
                self.chunk_pos += 1;
            }
            if !batch.is_empty() {
                self.in_flight_rays = batch.len();
                return Some(batch);
            }
        }
    }

    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String> {
        check_answer(transmittance.len(), self.in_flight_rays)?;
        let mut at = 0;
        let slots = std::mem::take(&mut self.in_flight);
        for slot in slots {
            let w = std::mem::replace(&mut self.chunk[slot as usize], EyeWork::new(0));
            let k = w.rays.len();
            self.finalize(&w, &transmittance[at..at + k]);
            at += k;
        }
        self.in_flight_rays = 0;
        Ok(())
    }

    fn estimate(&self) -> &Estimate {
        &self.estimate
    }
}
