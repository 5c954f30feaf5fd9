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

use std::collections::HashMap;
use std::sync::Arc;

use rayon::prelude::*;

use crate::bounds::{cluster_bound, cluster_bound_bsdf};
use crate::brdf::Bsdf;
use crate::cut::LightcutIntegrator;
use crate::light_tree::{LightTree, Node, NONE};
use crate::lights::LightSet;
use crate::shading::{geometry, shadow_ray, ShadingParams, ShadingPoint, ShadowRay, GROUP_INDIRECT, INV_PI};
use crate::vec3::{Rgb, Vec3};
use crate::wavefront::{Component, Estimate, Integrator, RayBatch};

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

/// Shading parameters per light group, as `cut.rs` uses them: VPLs (the indirect group) get
/// the instant-radiosity clamp of `ShadingParams::for_group`, in estimates and bounds alike.
#[derive(Clone, Copy, Debug)]
struct GroupParams {
    direct: ShadingParams,
    indirect: ShadingParams,
}

impl GroupParams {
    fn new(p: ShadingParams) -> Self {
        GroupParams { direct: p, indirect: p.for_group(GROUP_INDIRECT) }
    }

    /// Parameters of the cluster represented by `light` (a cluster never mixes groups).
    #[inline]
    fn of(&self, tree: &LightTree, light: u32) -> &ShadingParams {
        if tree.group(light) == GROUP_INDIRECT {
            &self.indirect
        } else {
            &self.direct
        }
    }
}

#[inline]
fn component(lights: &LightSet, tree: &LightTree, light: u32) -> Component {
    Component::of(lights.lights[light as usize].kind, tree.group(light))
}

/// Adds `v` to the radiance and to the part (environment or indirect) it belongs to.
#[inline]
fn accumulate(acc: &mut [f64; 3], env: &mut [f64; 3], ind: &mut [f64; 3], part: Component, v: [f64; 3]) {
    for c in 0..3 {
        acc[c] += v[c];
    }
    let to = match part {
        Component::Environment => env,
        Component::Indirect => ind,
        Component::Direct => return,
    };
    for c in 0..3 {
        to[c] += v[c];
    }
}

#[inline]
fn estimate_of(sp: &ShadingPoint, b: Option<&Bsdf>, n: &Node, mgv: Rgb) -> Rgb {
    match b {
        None => [
            sp.albedo[0] * n.intensity[0] * mgv[0],
            sp.albedo[1] * n.intensity[1] * mgv[1],
            sp.albedo[2] * n.intensity[2] * mgv[2],
        ],
        Some(_) => [n.intensity[0] * mgv[0], n.intensity[1] * mgv[1], n.intensity[2] * mgv[2]],
    }
}

/// Unshadowed `M G` (per channel, without albedo for diffuse points) of a node's
/// representative, its direction and the shadow ray; `None` when it is zero.
#[inline]
fn rep_term(
    lights: &LightSet,
    sp: &ShadingPoint,
    b: Option<&Bsdf>,
    n: &Node,
    params: &ShadingParams,
) -> (Vec3, f32, f32, Rgb) {
    let light = &lights.lights[n.rep as usize];
    let (w, dist, g) = geometry(light, sp.position, params);
    let s = match b {
        None => {
            let cos = sp.normal.dot(w);
            if cos <= 0.0 || g <= 0.0 {
                [0.0; 3]
            } else {
                let s = cos * INV_PI * g;
                [s, s, s]
            }
        }
        Some(bsdf) => {
            if g <= 0.0 {
                [0.0; 3]
            } else {
                let m = crate::shading::clamp_material(bsdf.eval(w), params);
                [m[0] * g, m[1] * g, m[2] * g]
            }
        }
    };
    (w, dist, g, s)
}

/// The lightcut error bound of a node at a point (0 for leaves), as `cut.rs` computes it.
fn node_bound(lights: &LightSet, sp: &ShadingPoint, b: Option<&Bsdf>, n: &Node, params: &ShadingParams) -> f32 {
    if n.is_leaf() {
        return 0.0;
    }
    let kind = lights.lights[n.rep as usize].kind;
    match b {
        None => {
            let weight = sp.albedo[0] as f64 * n.intensity[0] as f64
                + sp.albedo[1] as f64 * n.intensity[1] as f64
                + sp.albedo[2] as f64 * n.intensity[2] as f64;
            if weight <= 0.0 {
                0.0
            } else {
                (cluster_bound(kind, &n.bbox, &n.cone, sp, params) * weight).min(f32::MAX as f64) as f32
            }
        }
        Some(b) => {
            if n.intensity.iter().all(|&v| v <= 0.0) {
                return 0.0;
            }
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
    lights: &LightSet,
    tree: &LightTree,
    parent: &[u32],
    sp: &ShadingPoint,
    b: Option<&Bsdf>,
    params: &GroupParams,
    cut: &[(u32, Rgb)],
) -> CornerCut {
    let mut acc: HashMap<u32, Acc> = HashMap::with_capacity(cut.len() * 2);
    let (mut total, mut vis_est, mut uns_est) = (0.0f64, 0.0f64, 0.0f64);
    for &(node, mgv) in cut {
        let n = &tree.nodes[node as usize];
        let (w, _dist, g, s) = rep_term(lights, sp, b, n, params.of(tree, n.rep));
        let est = lum(estimate_of(sp, b, n, mgv));
        let unshadowed = lum(estimate_of(sp, b, n, s));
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
    params: GroupParams,
    corners: Option<Vec<CornerCut>>,
}

fn glossy(bsdfs: Option<&[Bsdf]>, i: usize) -> Option<&Bsdf> {
    bsdfs.map(|v| &v[i]).filter(|b| !b.is_diffuse())
}

impl CornerIntegrator {
    pub fn new(
        lights: Arc<LightSet>,
        tree: Arc<LightTree>,
        points: Vec<ShadingPoint>,
        params: ShadingParams,
        error_ratio: f32,
        max_cut_size: u32,
    ) -> Self {
        let inner = LightcutIntegrator::new(lights.clone(), tree, points, params, error_ratio, max_cut_size.max(1))
            .with_rays_per_wave(RAYS_PER_WAVE)
            .with_kept_cuts();
        CornerIntegrator { inner, lights, params: GroupParams::new(params), corners: None }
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
        let (lights, params, points, bsdfs) =
            (&*self.lights, &self.params, self.inner.points(), self.inner.materials());
        let corners: Vec<CornerCut> = cuts
            .par_iter()
            .enumerate()
            .map(|(i, cut)| build_impostors(lights, &tree, &parent, &points[i], glossy(bsdfs, i), params, cut))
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

    fn set_visibility(&mut self, unoccluded: &[bool]) -> Result<(), String> {
        self.inner.set_visibility(unoccluded)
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
    base: [f64; 3],
    base_env: [f64; 3],
    base_ind: [f64; 3],
    /// (estimate without V, the part it feeds, ray)
    rays: Vec<(Rgb, Component, ShadowRay)>,
    counts: [u32; 4],
    evals: u32,
}

impl EyeWork {
    fn new(index: u32) -> Self {
        EyeWork {
            index,
            base: [0.0; 3],
            base_env: [0.0; 3],
            base_ind: [0.0; 3],
            rays: Vec::new(),
            counts: [0; 4],
            evals: 0,
        }
    }
}

/// Per eye ray: up to four corners (index into the corner list, -1 = none) and weights.
pub type CornerLinks = [(i32, f32); 4];

pub struct ReconstructionIntegrator {
    lights: Arc<LightSet>,
    tree: Arc<LightTree>,
    corners: Arc<Vec<CornerCut>>,
    points: Vec<ShadingPoint>,
    bsdfs: Option<Vec<Bsdf>>,
    links: Vec<CornerLinks>,
    params: GroupParams,
    settings: ReconSettings,
    cursor: usize,
    chunk: Vec<EyeWork>,
    chunk_pos: usize,
    in_flight: Vec<u32>,
    in_flight_rays: usize,
    finished: usize,
    estimate: Estimate,
    /// Per eye ray: [interpolated, discarded, recursed, shadow-rayed] node counts.
    pub decisions: Vec<[u32; 4]>,
}

impl ReconstructionIntegrator {
    /// Panics if `links` has another length than `points` or names a corner out of range.
    pub fn new(
        lights: Arc<LightSet>,
        tree: Arc<LightTree>,
        corners: Arc<Vec<CornerCut>>,
        points: Vec<ShadingPoint>,
        links: Vec<CornerLinks>,
        params: ShadingParams,
        settings: ReconSettings,
    ) -> Self {
        assert_eq!(links.len(), points.len(), "one corner set per eye ray");
        assert!(links.iter().flatten().all(|&(c, _)| c < corners.len() as i32), "corner index out of range");
        let n = points.len();
        ReconstructionIntegrator {
            lights,
            tree,
            corners,
            points,
            bsdfs: None,
            links,
            params: GroupParams::new(params),
            settings,
            cursor: 0,
            chunk: Vec::new(),
            chunk_pos: 0,
            in_flight: Vec::new(),
            in_flight_rays: 0,
            finished: 0,
            estimate: Estimate::new(n),
            decisions: vec![[0; 4]; n],
        }
    }

    pub fn with_materials(mut self, bsdfs: Vec<Bsdf>) -> Self {
        assert_eq!(bsdfs.len(), self.points.len(), "one material per eye ray");
        crate::brdf::apply_diffuse_albedo(&mut self.points, &bsdfs);
        self.bsdfs = Some(bsdfs);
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
                let m = crate::shading::clamp_material(bsdf.eval(d / len), params);
                std::array::from_fn(|k| m[k] as f64 * len as f64 * imp.e[k] as f64)
            }
        }
    }

    /// Upper bound of a node's unshadowed contribution at a point (channel sum): the exact
    /// value for a leaf, the lightcut bound `M_ub G_ub I_C` otherwise.
    fn upper_bound(&self, sp: &ShadingPoint, b: Option<&Bsdf>, n: &Node) -> f64 {
        if n.is_leaf() {
            let (_w, _dist, _g, s) = rep_term(&self.lights, sp, b, n, self.params.of(&self.tree, n.rep));
            lum(estimate_of(sp, b, n, s))
        } else {
            node_bound(&self.lights, sp, b, n, self.params.of(&self.tree, n.rep)) as f64
        }
    }

    fn walk(&self, i: usize) -> EyeWork {
        let sp = &self.points[i];
        let b = glossy(self.bsdfs.as_deref(), i);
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
            let prm = self.params.of(&self.tree, n.rep);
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
                    if lum_f64(v) <= sim * self.upper_bound(sp, b, n) {
                        work.counts[INTERPOLATED] += 1;
                        let (w, dist) = if lum_f64(v) > verify && self.lights.lights[n.rep as usize].cast_shadow {
                            let (w, dist, _g, _s) = rep_term(&self.lights, sp, b, n, prm);
                            (w, dist)
                        } else {
                            (Vec3::ZERO, 0.0)
                        };
                        if w != Vec3::ZERO && point_like(&imps[..nc], w) {
                            work.rays.push((v.map(|x| x as f32), part, shadow_ray(sp, w, dist, prm)));
                        } else {
                            accumulate(&mut work.base, &mut work.base_env, &mut work.base_ind, part, v);
                        }
                        continue;
                    }
                }
            }
            let used = work.counts[INTERPOLATED] + work.counts[DISCARDED] + work.counts[SHADOW_RAYED];
            let forced = used + stack.len() as u32 + 2 > st.max_cut_size;
            if n.is_leaf() || forced || (node_bound(&self.lights, sp, b, n, prm) as f64) <= threshold {
                work.counts[SHADOW_RAYED] += 1;
                work.evals += 1;
                let (w, dist, _g, s) = rep_term(&self.lights, sp, b, n, prm);
                let est = estimate_of(sp, b, n, s);
                if est.iter().all(|&v| v <= 0.0) {
                    continue;
                }
                if !self.lights.lights[n.rep as usize].cast_shadow {
                    accumulate(&mut work.base, &mut work.base_env, &mut work.base_ind, part, est.map(|v| v as f64));
                } else {
                    work.rays.push((est, part, shadow_ray(sp, w, dist, prm)));
                }
            } else {
                work.counts[RECURSED] += 1;
                stack.push(n.right);
                stack.push(n.left);
            }
        }
        work
    }

    fn finalize(&mut self, w: &EyeWork, vis: &[bool]) {
        let (mut acc, mut env, mut ind) = (w.base, w.base_env, w.base_ind);
        for (r, &v) in w.rays.iter().zip(vis) {
            if v {
                accumulate(&mut acc, &mut env, &mut ind, r.1, r.0.map(|v| v as f64));
            }
        }
        let i = w.index as usize;
        self.estimate.radiance[i] = acc.map(|v| v as f32);
        self.estimate.environment[i] = env.map(|v| v as f32);
        self.estimate.indirect[i] = ind.map(|v| v as f32);
        self.estimate.shadow_rays[i] = w.rays.len() as u32;
        self.estimate.lights_evaluated[i] = w.evals;
        self.estimate.cut_size[i] = w.counts[INTERPOLATED] + w.counts[DISCARDED] + w.counts[SHADOW_RAYED];
        self.decisions[i] = w.counts;
        self.finished += 1;
    }
}

impl Integrator for ReconstructionIntegrator {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        assert!(self.in_flight.is_empty(), "next_rays called before set_visibility");
        let max_rays = max_rays.max(1);
        loop {
            if self.chunk_pos >= self.chunk.len() {
                if self.cursor >= self.points.len() {
                    return None;
                }
                let end = (self.cursor + EYE_CHUNK).min(self.points.len());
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

    fn set_visibility(&mut self, unoccluded: &[bool]) -> Result<(), String> {
        if unoccluded.len() != self.in_flight_rays {
            return Err(format!(
                "visibility has {} entries but the batch had {} rays",
                unoccluded.len(),
                self.in_flight_rays
            ));
        }
        let mut at = 0;
        let slots = std::mem::take(&mut self.in_flight);
        for slot in slots {
            let w = std::mem::replace(&mut self.chunk[slot as usize], EyeWork::new(0));
            let k = w.rays.len();
            self.finalize(&w, &unoccluded[at..at + k]);
            at += k;
        }
        self.in_flight_rays = 0;
        Ok(())
    }

    fn progress(&self) -> f64 {
        if self.points.is_empty() {
            1.0
        } else {
            self.finished as f64 / self.points.len() as f64
        }
    }

    fn estimate(&self) -> &Estimate {
        &self.estimate
    }
}

// -- Python bindings (registered from `python.rs`) ------------------------------------------

#[cfg(feature = "python")]
pub(crate) mod py {
    use super::*;
    use crate::python::{materials, params_with_clamp, shading_points, LightTreePy};
    use numpy::{PyArray1, PyArray2, PyArrayMethods, PyReadonlyArray1, PyReadonlyArray2, PyUntypedArrayMethods};
    use pyo3::exceptions::{PyRuntimeError, PyValueError};
    use pyo3::prelude::*;

    type Batch<'py> = Option<(Bound<'py, PyArray2<f32>>, Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<f32>>)>;

    fn next_rays<'py, I: Integrator + Send>(
        py: Python<'py>,
        inner: &mut I,
        in_flight: &mut usize,
        max_rays: usize,
    ) -> PyResult<Batch<'py>> {
        if *in_flight > 0 {
            return Err(PyRuntimeError::new_err("set_visibility must answer the previous batch first"));
        }
        let batch = py.detach(|| inner.next_rays(max_rays.max(1)));
        let Some(b) = batch else { return Ok(None) };
        let n = b.len();
        *in_flight = n;
        let o = PyArray1::from_vec(py, b.origins).reshape([n, 3])?;
        let d = PyArray1::from_vec(py, b.directions).reshape([n, 3])?;
        let t = PyArray1::from_vec(py, b.tfar);
        Ok(Some((o, d, t)))
    }

    fn set_visibility<I: Integrator + Send>(
        py: Python<'_>,
        inner: &mut I,
        in_flight: &mut usize,
        v: PyReadonlyArray1<bool>,
    ) -> PyResult<()> {
        let v = v.as_slice()?.to_vec();
        py.detach(|| inner.set_visibility(&v)).map_err(PyValueError::new_err)?;
        *in_flight = 0;
        Ok(())
    }

    type Result4<'py> =
        (Bound<'py, PyArray2<f32>>, Bound<'py, PyArray1<u32>>, Bound<'py, PyArray1<u32>>, Bound<'py, PyArray1<u32>>);

    fn result<'py>(py: Python<'py>, e: &Estimate) -> PyResult<Result4<'py>> {
        let n = e.radiance.len();
        let flat: Vec<f32> = e.radiance.iter().flat_map(|c| c.iter().copied()).collect();
        Ok((
            PyArray1::from_vec(py, flat).reshape([n, 3])?,
            PyArray1::from_slice(py, &e.shadow_rays),
            PyArray1::from_slice(py, &e.lights_evaluated),
            PyArray1::from_slice(py, &e.cut_size),
        ))
    }

    fn rgb_array<'py>(py: Python<'py>, v: &[Rgb]) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let flat: Vec<f32> = v.iter().flat_map(|c| c.iter().copied()).collect();
        PyArray1::from_vec(py, flat).reshape([v.len(), 3])
    }

    /// Lightcuts at block-corner samples that keep, per corner, the impostors of every node
    /// on or above the cut (for `ReconstructionCuts`). Same arguments as
    /// `Integrator.lightcuts`; the same wavefront protocol.
    #[pyclass(module = "lightcuts_core")]
    pub struct CornerCuts {
        inner: CornerIntegrator,
        in_flight: usize,
    }

    #[pymethods]
    impl CornerCuts {
        #[new]
        #[pyo3(signature = (tree, position, normal, geom_normal, albedo, error_ratio=0.02, max_cut_size=1000, min_distance=1e-4, ray_epsilon=1e-5, far=1e7, *, view=None, material_kind=None, material_params=None, vpl_clamp_distance=0.0, vpl_glossy_clamp=0.0))]
        #[allow(clippy::too_many_arguments)]
        fn new(
            py: Python<'_>,
            tree: &LightTreePy,
            position: PyReadonlyArray2<f32>,
            normal: PyReadonlyArray2<f32>,
            geom_normal: PyReadonlyArray2<f32>,
            albedo: PyReadonlyArray2<f32>,
            error_ratio: f32,
            max_cut_size: i64,
            min_distance: f32,
            ray_epsilon: f32,
            far: f32,
            view: Option<PyReadonlyArray2<f32>>,
            material_kind: Option<PyReadonlyArray1<u8>>,
            material_params: Option<PyReadonlyArray2<f32>>,
            vpl_clamp_distance: f32,
            vpl_glossy_clamp: f32,
        ) -> PyResult<Self> {
            if !(error_ratio >= 0.0 && error_ratio.is_finite()) || max_cut_size < 1 {
                return Err(PyValueError::new_err("error_ratio must be finite and >= 0, max_cut_size >= 1"));
            }
            let pts = shading_points(&position, &normal, &geom_normal, &albedo)?;
            let p = params_with_clamp(min_distance, ray_epsilon, far, vpl_clamp_distance, vpl_glossy_clamp)?;
            let mats = materials(&pts, view, material_kind, material_params)?;
            let (ls, tr) = tree.shared();
            let max_cut = max_cut_size.min(u32::MAX as i64) as u32;
            let inner = py.detach(|| {
                let i = CornerIntegrator::new(ls, tr, pts, p, error_ratio, max_cut);
                match mats {
                    Some(m) => i.with_materials(m),
                    None => i,
                }
            });
            Ok(CornerCuts { inner, in_flight: 0 })
        }

        fn next_rays<'py>(&mut self, py: Python<'py>, max_rays: usize) -> PyResult<Batch<'py>> {
            next_rays(py, &mut self.inner, &mut self.in_flight, max_rays)
        }

        fn set_visibility(&mut self, py: Python<'_>, unoccluded: PyReadonlyArray1<bool>) -> PyResult<()> {
            set_visibility(py, &mut self.inner, &mut self.in_flight, unoccluded)
        }

        fn progress(&self) -> f64 {
            self.inner.progress()
        }

        /// As `Integrator.result`: the corners' lightcut radiance, rays, lights, cut sizes.
        fn result<'py>(&self, py: Python<'py>) -> PyResult<Result4<'py>> {
            result(py, self.inner.estimate())
        }

        fn environment<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
            rgb_array(py, &self.inner.estimate().environment)
        }

        /// The part of the radiance from VPLs (indirect light), (n,3) float32.
        fn indirect<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
            rgb_array(py, &self.inner.estimate().indirect)
        }

        /// Shadowed over unshadowed cut estimate per corner (the local shadowing
        /// configuration the block subdivision compares), (n,) float32.
        fn visible_fraction<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<f32>>> {
            let c =
                self.inner.corners().ok_or_else(|| PyRuntimeError::new_err("the corner lightcuts are not finished"))?;
            Ok(PyArray1::from_vec(py, c.iter().map(|c| c.visible_fraction).collect()))
        }

        /// Impostors stored per corner, (n,) uint32.
        fn impostor_counts<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray1<u32>>> {
            let c =
                self.inner.corners().ok_or_else(|| PyRuntimeError::new_err("the corner lightcuts are not finished"))?;
            Ok(PyArray1::from_vec(py, c.iter().map(|c| c.impostors.len() as u32).collect()))
        }
    }

    /// Reconstruction cuts at eye rays from the impostors of finished `CornerCuts`.
    ///
    /// `corners`: list of finished `CornerCuts`; their corners are numbered in list order.
    /// `corner_index` (n,4) int64 (-1 = no corner) and `corner_weight` (n,4) float32: the
    /// corners of each eye ray's block and bilinear weights (renormalised here). Settings:
    /// `error_ratio` (shadow ray instead of recursion below this bound / interpolated
    /// estimate), `similarity`, `glossy_coherence`, `max_cut_size` (see the README).
    /// `decisions()` gives per eye ray the nodes interpolated, discarded, recursed, rayed.
    #[pyclass(module = "lightcuts_core")]
    pub struct ReconstructionCuts {
        inner: ReconstructionIntegrator,
        in_flight: usize,
    }

    #[pymethods]
    impl ReconstructionCuts {
        #[new]
        #[pyo3(signature = (tree, corners, position, normal, geom_normal, albedo, corner_index, corner_weight, error_ratio=0.02, similarity=0.25, glossy_coherence=0.995, max_cut_size=1000, verify_fraction=0.1, min_distance=1e-4, ray_epsilon=1e-5, far=1e7, *, view=None, material_kind=None, material_params=None, vpl_clamp_distance=0.0, vpl_glossy_clamp=0.0))]
        #[allow(clippy::too_many_arguments)]
        fn new(
            py: Python<'_>,
            tree: &LightTreePy,
            corners: Vec<PyRef<CornerCuts>>,
            position: PyReadonlyArray2<f32>,
            normal: PyReadonlyArray2<f32>,
            geom_normal: PyReadonlyArray2<f32>,
            albedo: PyReadonlyArray2<f32>,
            corner_index: PyReadonlyArray2<i64>,
            corner_weight: PyReadonlyArray2<f32>,
            error_ratio: f32,
            similarity: f32,
            glossy_coherence: f32,
            max_cut_size: i64,
            verify_fraction: f32,
            min_distance: f32,
            ray_epsilon: f32,
            far: f32,
            view: Option<PyReadonlyArray2<f32>>,
            material_kind: Option<PyReadonlyArray1<u8>>,
            material_params: Option<PyReadonlyArray2<f32>>,
            vpl_clamp_distance: f32,
            vpl_glossy_clamp: f32,
        ) -> PyResult<Self> {
            for (name, v) in [
                ("error_ratio", error_ratio),
                ("similarity", similarity),
                ("glossy_coherence", glossy_coherence),
                ("verify_fraction", verify_fraction),
            ] {
                if !(v >= 0.0 && v.is_finite()) {
                    return Err(PyValueError::new_err(format!("{name} must be finite and >= 0, got {v}")));
                }
            }
            if max_cut_size < 1 {
                return Err(PyValueError::new_err("max_cut_size must be >= 1"));
            }
            let pts = shading_points(&position, &normal, &geom_normal, &albedo)?;
            let n = pts.len();
            let (ci, cw) = (corner_index.shape(), corner_weight.shape());
            if ci[0] != n || ci[1] != 4 || cw[0] != n || cw[1] != 4 {
                return Err(PyValueError::new_err(format!("corner_index and corner_weight must have shape ({n}, 4)")));
            }
            let mut all: Vec<CornerCut> = Vec::new();
            for c in &corners {
                let cc = c.inner.corners().ok_or_else(|| PyRuntimeError::new_err("a CornerCuts is not finished"))?;
                all.extend_from_slice(cc);
            }
            let ci = corner_index.as_slice()?;
            let cw = corner_weight.as_slice()?;
            let mut links = Vec::with_capacity(n);
            for i in 0..n {
                let mut l: CornerLinks = [(-1, 0.0); 4];
                for k in 0..4 {
                    let (c, w) = (ci[4 * i + k], cw[4 * i + k]);
                    if c >= all.len() as i64 || c < -1 {
                        return Err(PyValueError::new_err(format!("eye ray {i}: corner index {c} out of range")));
                    }
                    if !(w.is_finite() && w >= 0.0) {
                        return Err(PyValueError::new_err(format!(
                            "eye ray {i}: corner weights must be finite and >= 0"
                        )));
                    }
                    l[k] = (c as i32, if c >= 0 { w } else { 0.0 });
                }
                links.push(l);
            }
            let p = params_with_clamp(min_distance, ray_epsilon, far, vpl_clamp_distance, vpl_glossy_clamp)?;
            let mats = materials(&pts, view, material_kind, material_params)?;
            let (ls, tr) = tree.shared();
            let settings = ReconSettings {
                error_ratio,
                similarity,
                glossy_coherence,
                max_cut_size: max_cut_size.min(u32::MAX as i64) as u32,
                verify_fraction,
            };
            let inner = py.detach(|| {
                let i = ReconstructionIntegrator::new(ls, tr, Arc::new(all), pts, links, p, settings);
                match mats {
                    Some(m) => i.with_materials(m),
                    None => i,
                }
            });
            Ok(ReconstructionCuts { inner, in_flight: 0 })
        }

        fn next_rays<'py>(&mut self, py: Python<'py>, max_rays: usize) -> PyResult<Batch<'py>> {
            next_rays(py, &mut self.inner, &mut self.in_flight, max_rays)
        }

        fn set_visibility(&mut self, py: Python<'_>, unoccluded: PyReadonlyArray1<bool>) -> PyResult<()> {
            set_visibility(py, &mut self.inner, &mut self.in_flight, unoccluded)
        }

        fn progress(&self) -> f64 {
            self.inner.progress()
        }

        /// `(radiance (n,3), shadow_rays, lights_evaluated, cut_size)`: as `Integrator.result`
        /// (cut_size = nodes interpolated + discarded + shadow-rayed).
        fn result<'py>(&self, py: Python<'py>) -> PyResult<Result4<'py>> {
            result(py, self.inner.estimate())
        }

        fn environment<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
            rgb_array(py, &self.inner.estimate().environment)
        }

        /// The part of the radiance from VPLs (indirect light), (n,3) float32.
        fn indirect<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
            rgb_array(py, &self.inner.estimate().indirect)
        }

        /// (n,4) uint32: nodes interpolated, discarded, recursed, shadow-rayed per eye ray.
        fn decisions<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<u32>>> {
            let d = &self.inner.decisions;
            let flat: Vec<u32> = d.iter().flat_map(|c| c.iter().copied()).collect();
            PyArray1::from_vec(py, flat).reshape([d.len(), 4])
        }
    }

    pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
        m.add_class::<CornerCuts>()?;
        m.add_class::<ReconstructionCuts>()?;
        Ok(())
    }
}
