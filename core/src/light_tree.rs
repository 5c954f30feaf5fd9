//! The light tree (Walter et al. 2005, section 4.2): one binary tree per light kind and
//! light group (direct; indirect = VPLs), so that a cluster never mixes kinds or groups
//! (the `LC Indirect` pass stays exact and VPLs get their own clamp in the bound), built bottom-up with the cluster metric `I_C * (a_C^2 + c^2 (1 - cos b_C)^2)`.
//!
//! Greedy pairing of the globally closest clusters is O(n^2) or worse; here the tree
//! is built with PLOC (Meister and Bittner 2018, "Parallel Locally-Ordered
//! Clustering"): sort the lights along a Morton curve, then repeatedly merge every
//! pair of clusters that are each other's nearest neighbour within a small window of
//! that order. Each pass is data-parallel and removes a large fraction of the
//! clusters, so the build is near-linear. `build_exact_greedy` is the slow exact
//! greedy build, kept to measure tree quality against.
//!
//! Layer 7 (see `lib.rs`): clusters are `geometry.rs`'s boxes and cones over `lights.rs`'s
//! lights; the cluster bounds are in `bounds.rs`, the cuts in `cut.rs` and
//! `reconstruction.rs`; Python builds the tree in `python/tree.rs`.

use rayon::prelude::*;

use crate::emitter::LeafBounds;
use crate::geometry::{Aabb, Cone};
use crate::lights::{LightKind, LightSet, PointLight};
use crate::sampler::splitmix64; // the mixer of every seeded decision (layer 1)
use crate::shading::{GROUP_DIRECT, GROUP_INDIRECT};
use crate::vec3::{rgb_add, rgb_sum, Rgb};

/// Child index of a leaf.
pub const NONE: u32 = u32::MAX;

/// PLOC search radius: clusters compare with `RADIUS` neighbours on each side of the
/// Morton order (Meister and Bittner report quality saturating around 8 to 16).
const RADIUS: usize = 12;

/// A cluster of lights. 64 bytes: leaves and internal nodes share one array.
#[derive(Clone, Copy, Debug)]
#[repr(C)]
pub struct Node {
    /// Box of positions (omni, oriented) or of unit directions (directional).
    pub bbox: Aabb,
    /// Oriented: cone of emission normals. Omni: union of the spot cones (the whole
    /// sphere as soon as one light has no cone). Directional: unused (`Cone::FULL`).
    pub cone: Cone,
    /// Sum of the lights' RGB intensities.
    pub intensity: Rgb,
    /// Representative light (index into the `LightSet`).
    pub rep: u32,
    /// Children (node indices), `NONE` for a leaf.
    pub left: u32,
    pub right: u32,
}

impl Node {
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.left == NONE
    }
}

/// Uniform in [0, 1) from (seed, node id): the representative choice of a node does
/// not depend on the order in which nodes are built in parallel.
#[inline]
fn uniform(seed: u64, id: u32) -> f64 {
    let h = splitmix64(seed ^ splitmix64(id as u64 ^ 0xD1B5_4A32_D192_ED03));
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

#[derive(Debug, Default)]
pub struct LightTree {
    /// All nodes of all kinds, each tree's in a range of its own ending with its root,
    /// children before their parent and siblings side by side (`lay_out`).
    pub nodes: Vec<Node>,
    /// Root node per (group, kind) present: direct omni, oriented, directional, then
    /// the indirect group in the same kind order.
    pub roots: Vec<u32>,
    /// Group per light (`shading::GROUP_*`), indexed like the `LightSet`; empty = all direct.
    pub groups: Vec<u8>,
}

/// Per-kind constants of the cluster metric.
struct Metric {
    /// `c^2`: squared diagonal of the kind's scene box (1 if degenerate).
    c2: f32,
    use_cone: bool,
    /// Intensity floor so that black lights still cluster by position instead of tying at 0.
    i_floor: f32,
}

impl Metric {
    /// Symmetric in (a, b) bit for bit, so PLOC's mutual-neighbour test is consistent.
    #[inline]
    fn eval(&self, a: &Node, ha: f32, b: &Node, hb: f32) -> f32 {
        let i = (rgb_sum(a.intensity) + rgb_sum(b.intensity)).max(self.i_floor);
        let mut m = a.bbox.union(b.bbox).diagonal_squared();
        if self.use_cone {
            let theta = a.cone.axis.dot(b.cone.axis).clamp(-1.0, 1.0).acos();
            let h = ha.max(hb).max(0.5 * (ha + hb + theta)).min(std::f32::consts::PI);
            let k = 1.0 - h.cos();
            m += self.c2 * k * k;
        }
        i * m
    }
}

#[inline]
fn expand21(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x1f_0000_0000_ffff;
    x = (x | x << 16) & 0x1f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

fn leaf(l: &PointLight, index: u32) -> Node {
    let cone = match l.kind {
        LightKind::Oriented => Cone::direction(l.normal),
        LightKind::Omni if l.spot.is_spot() => Cone::spot(l.normal, l.spot.cos_half),
        _ => Cone::FULL,
    };
    Node { bbox: Aabb::point(l.position), cone, intensity: l.intensity, rep: index, left: NONE, right: NONE }
}

/// Parent of `a` and `b`; the representative is one of the children's, chosen with
/// probability proportional to intensity (left when both are black: no 0/0).
fn parent(kind: LightKind, a: &Node, ia: u32, b: &Node, ib: u32, id: u32, seed: u64) -> Node {
    let (sa, sb) = (rgb_sum(a.intensity) as f64, rgb_sum(b.intensity) as f64);
    let rep = if sa + sb <= 0.0 || uniform(seed, id) * (sa + sb) < sa { a.rep } else { b.rep };
    let cone = match kind {
        LightKind::Directional => Cone::FULL,
        _ => a.cone.union(b.cone),
    };
    Node { bbox: a.bbox.union(b.bbox), cone, intensity: rgb_add(a.intensity, b.intensity), rep, left: ia, right: ib }
}

/// Half-angle used by the metric (build only).
#[inline]
fn metric_half(n: &Node, use_cone: bool) -> f32 {
    if use_cone {
        n.cone.half_angle() as f32
    } else {
        0.0
    }
}

impl LightTree {
    /// Near-linear parallel build (PLOC); deterministic for a given seed.
    pub fn build(lights: &LightSet, seed: u64) -> LightTree {
        Self::build_with(lights, &[], seed, false)
    }

    /// As `build`, with a group per light (`shading::GROUP_DIRECT` / `GROUP_INDIRECT`;
    /// empty = all direct): one tree per (group, kind) present. Panics if a non-empty
    /// `groups` has another length than `lights`.
    pub fn build_grouped(lights: &LightSet, groups: &[u8], seed: u64) -> LightTree {
        Self::build_with(lights, groups, seed, false)
    }

    /// Exact greedy agglomerative build (always merge the globally best pair):
    /// O(n^2) and serial, for measuring the quality of `build` on small sets.
    pub fn build_exact_greedy(lights: &LightSet, seed: u64) -> LightTree {
        Self::build_with(lights, &[], seed, true)
    }

    fn build_with(lights: &LightSet, groups: &[u8], seed: u64, exact: bool) -> LightTree {
        let leaves: Vec<(LightKind, Node)> =
            lights.lights.par_iter().enumerate().map(|(i, l)| (l.kind, leaf(l, i as u32))).collect();
        Self::build_nodes(leaves, groups, seed, exact)
    }

    /// The tree of arbitrary leaves (the emitters of `emitter.rs`): one tree per (group,
    /// kind) present, leaf `i`'s representative is `i`. Same build as `build_grouped`.
    pub fn build_leaves(leaves: &[LeafBounds], groups: &[u8], seed: u64) -> LightTree {
        let nodes: Vec<(LightKind, Node)> = leaves
            .par_iter()
            .enumerate()
            .map(|(i, b)| {
                let node =
                    Node { bbox: b.bbox, cone: b.cone, intensity: b.intensity, rep: i as u32, left: NONE, right: NONE };
                (b.kind, node)
            })
            .collect();
        Self::build_nodes(nodes, groups, seed, false)
    }

    fn build_nodes(leaves: Vec<(LightKind, Node)>, groups: &[u8], seed: u64, exact: bool) -> LightTree {
        let n = leaves.len();
        assert!(groups.is_empty() || groups.len() == n, "one group per light");
        let groups: Vec<u8> = if groups.iter().any(|&g| g != GROUP_DIRECT) { groups.to_vec() } else { Vec::new() };
        let mut tree = LightTree { nodes: Vec::with_capacity((2 * n).saturating_sub(1)), roots: Vec::new(), groups };
        let group_list: &[u8] = if tree.groups.is_empty() { &[GROUP_DIRECT] } else { &[GROUP_DIRECT, GROUP_INDIRECT] };
        for &group in group_list {
            for kind in [LightKind::Omni, LightKind::Oriented, LightKind::Directional] {
                let g = &tree.groups;
                let ids: Vec<Node> = leaves
                    .par_iter()
                    .enumerate()
                    .filter(|&(i, (k, _))| *k == kind && g.get(i).copied().unwrap_or(GROUP_DIRECT) == group)
                    .map(|(_, (_, node))| *node)
                    .collect();
                if ids.is_empty() {
                    continue;
                }
                let base = tree.nodes.len();
                let root = tree.build_kind(ids, kind, seed, exact);
                let root = tree.lay_out(base, root);
                tree.roots.push(root);
            }
        }
        tree
    }

    /// Renumbers the nodes of the tree built in `base..=root` so that siblings lie side by
    /// side and a node's first child close to it: the walk from a cut node down to a leaf
    /// reads both children at every level, and the bottom-up build leaves them far apart in
    /// memory (a cache miss per level). Pre-order with each pair of children placed
    /// together (pbrt-v4's linear BVH places a node's first child next to it), then
    /// reversed, so that, as the build left them, children come before their parent and the
    /// root last (`cut.rs` finds a node's tree by its root, the range's end). The
    /// representatives were drawn during the build and stay. Returns the root's index.
    fn lay_out(&mut self, base: usize, root: u32) -> u32 {
        let len = root as usize + 1 - base;
        debug_assert_eq!(root as usize + 1, self.nodes.len(), "the tree's root is the last node");
        let mut pre: Vec<u32> = Vec::with_capacity(len);
        let mut stack: Vec<u32> = vec![root];
        pre.push(root);
        while let Some(k) = stack.pop() {
            let n = &self.nodes[k as usize];
            if n.is_leaf() {
                continue;
            }
            pre.push(n.left);
            pre.push(n.right);
            stack.push(n.right);
            stack.push(n.left);
        }
        assert_eq!(pre.len(), len, "every node of the range is reached from its root once");
        let mut new_index = vec![NONE; len];
        for (i, &old) in pre.iter().enumerate() {
            new_index[old as usize - base] = (base + len - 1 - i) as u32;
        }
        let at = |old: u32| if old == NONE { NONE } else { new_index[old as usize - base] };
        let mut laid = vec![self.nodes[base]; len];
        for (k, n) in self.nodes[base..].iter().enumerate() {
            let mut m = *n;
            m.left = at(n.left);
            m.right = at(n.right);
            laid[new_index[k] as usize - base] = m;
        }
        self.nodes.truncate(base);
        self.nodes.extend_from_slice(&laid);
        base as u32 + len as u32 - 1
    }

    /// Group of light `light` (index into the `LightSet`).
    #[inline]
    pub fn group(&self, light: u32) -> u8 {
        self.groups.get(light as usize).copied().unwrap_or(GROUP_DIRECT)
    }

    fn build_kind(&mut self, leaves: Vec<Node>, kind: LightKind, seed: u64, exact: bool) -> u32 {
        let scene =
            leaves.par_iter().fold(|| Aabb::EMPTY, |b, n| b.union(n.bbox)).reduce(|| Aabb::EMPTY, |a, b| a.union(b));
        let total: f64 = leaves.par_iter().map(|n| rgb_sum(n.intensity) as f64).sum();
        let c2 = scene.diagonal_squared();
        let metric = Metric {
            c2: if c2 > 0.0 && c2.is_finite() { c2 } else { 1.0 },
            use_cone: kind == LightKind::Oriented,
            i_floor: if total > 0.0 { (1e-6 * total / leaves.len() as f64) as f32 } else { 1.0 },
        };

        // Morton order of the box centres (a point light's: its position), ties broken by
        // the representative's index (deterministic).
        let ext = scene.max - scene.min;
        let e = ext.x.max(ext.y).max(ext.z) as f64;
        let scale = if e > 0.0 { ((1u64 << 21) - 1) as f64 / e } else { 0.0 };
        let q = |v: f32, lo: f32| (((v as f64 - lo as f64) * scale) as u64).min((1 << 21) - 1);
        let mut keys: Vec<(u64, u32, usize)> = leaves
            .par_iter()
            .enumerate()
            .map(|(k, n)| {
                let p = n.bbox.center();
                let code = expand21(q(p.x, scene.min.x))
                    | expand21(q(p.y, scene.min.y)) << 1
                    | expand21(q(p.z, scene.min.z)) << 2;
                (code, n.rep, k)
            })
            .collect();
        keys.par_sort_unstable();

        let base = self.nodes.len();
        self.nodes.par_extend(keys.par_iter().map(|&(_, _, k)| leaves[k]));
        let m = keys.len();
        drop(keys);
        drop(leaves);
        let mut half: Vec<f32> = self.nodes[base..].par_iter().map(|n| metric_half(n, metric.use_cone)).collect();
        let clusters: Vec<u32> = (base as u32..(base + m) as u32).collect();
        if exact {
            self.greedy(clusters, &mut half, base, kind, seed, &metric)
        } else {
            self.ploc(clusters, &mut half, base, kind, seed, &metric)
        }
    }

    /// PLOC passes until one cluster is left. `half[k]` is the metric half-angle of
    /// node `base + k`.
    fn ploc(
        &mut self, mut clusters: Vec<u32>, half: &mut Vec<f32>, base: usize, kind: LightKind, seed: u64,
        metric: &Metric,
    ) -> u32 {
        let mut nn: Vec<u32> = Vec::with_capacity(clusters.len());
        let mut next: Vec<u32> = Vec::with_capacity(clusters.len());
        let mut merges: Vec<(u32, u32)> = Vec::new();
        while clusters.len() > 1 {
            let m = clusters.len();
            {
                let nodes = &self.nodes;
                let cl = &clusters;
                let hf = &*half;
                // Nearest neighbour in the window. Ties are broken by a total order on
                // pairs (metric, index gap, parity of the lower index, lower index):
                // the globally smallest pair is then mutual, so every pass merges at
                // least one pair, and equal metrics (co-located or black lights) pair up
                // as (0,1), (2,3), ... instead of chaining onto a single cluster.
                nn.clear();
                nn.par_extend((0..m).into_par_iter().map(|i| {
                    let ni = cl[i] as usize;
                    let (a, ha) = (&nodes[ni], hf[ni - base]);
                    let lo = i.saturating_sub(RADIUS);
                    let hi = (i + RADIUS).min(m - 1);
                    let mut best = (f32::INFINITY, usize::MAX, usize::MAX, usize::MAX);
                    let mut arg = i;
                    for j in lo..=hi {
                        if j == i {
                            continue;
                        }
                        let nj = cl[j] as usize;
                        let d = metric.eval(a, ha, &nodes[nj], hf[nj - base]);
                        let low = i.min(j);
                        let key = (d, i.abs_diff(j), low & 1, low);
                        if key.0 < best.0 || (key.0 == best.0 && (key.1, key.2, key.3) < (best.1, best.2, best.3)) {
                            best = key;
                            arg = j;
                        }
                    }
                    arg as u32
                }));
            }
            next.clear();
            merges.clear();
            let first = self.nodes.len() as u32;
            for i in 0..m {
                let j = nn[i] as usize;
                if nn[j] as usize == i {
                    if i < j {
                        next.push(first + merges.len() as u32);
                        merges.push((clusters[i], clusters[j]));
                    }
                } else {
                    next.push(clusters[i]);
                }
            }
            let nodes = &self.nodes;
            let parents: Vec<Node> = merges
                .par_iter()
                .enumerate()
                .map(|(k, &(a, b))| parent(kind, &nodes[a as usize], a, &nodes[b as usize], b, first + k as u32, seed))
                .collect();
            half.par_extend(parents.par_iter().map(|n| metric_half(n, metric.use_cone)));
            self.nodes.extend_from_slice(&parents);
            std::mem::swap(&mut clusters, &mut next);
        }
        clusters[0]
    }

    /// Exact greedy: keep every cluster's nearest neighbour, merge the global best.
    fn greedy(
        &mut self, mut active: Vec<u32>, half: &mut Vec<f32>, base: usize, kind: LightKind, seed: u64, metric: &Metric,
    ) -> u32 {
        let m = active.len();
        let mut alive = vec![true; m];
        let d = |nodes: &Vec<Node>, half: &Vec<f32>, a: u32, b: u32| {
            metric.eval(&nodes[a as usize], half[a as usize - base], &nodes[b as usize], half[b as usize - base])
        };
        let nearest = |nodes: &Vec<Node>, half: &Vec<f32>, active: &Vec<u32>, alive: &Vec<bool>, i: usize| {
            let mut best = (f32::INFINITY, usize::MAX);
            for j in 0..active.len() {
                if j != i && alive[j] {
                    let v = d(nodes, half, active[i], active[j]);
                    if v < best.0 || best.1 == usize::MAX {
                        best = (v, j);
                    }
                }
            }
            best
        };
        let mut nn: Vec<(f32, usize)> = (0..m).map(|i| nearest(&self.nodes, half, &active, &alive, i)).collect();
        let mut left = m;
        while left > 1 {
            let mut i = usize::MAX;
            for k in 0..m {
                if alive[k] && (i == usize::MAX || nn[k].0 < nn[i].0) {
                    i = k;
                }
            }
            let j = nn[i].1;
            let id = self.nodes.len() as u32;
            let (a, b) = (active[i], active[j]);
            let p = parent(kind, &self.nodes[a as usize], a, &self.nodes[b as usize], b, id, seed);
            half.push(metric_half(&p, metric.use_cone));
            self.nodes.push(p);
            active[i] = id;
            alive[j] = false;
            left -= 1;
            nn[i] = nearest(&self.nodes, half, &active, &alive, i);
            for k in 0..m {
                if !alive[k] || k == i {
                    continue;
                }
                if nn[k].1 == i || nn[k].1 == j {
                    nn[k] = nearest(&self.nodes, half, &active, &alive, k);
                } else {
                    let v = d(&self.nodes, half, active[k], id);
                    if v < nn[k].0 {
                        nn[k] = (v, i);
                    }
                }
            }
        }
        active[(0..m).find(|&k| alive[k]).unwrap()]
    }

    /// Kind of a node (all lights under a root share it).
    #[inline]
    pub fn kind(&self, lights: &LightSet, node: u32) -> LightKind {
        lights.lights[self.nodes[node as usize].rep as usize].kind
    }

    /// Heap bytes of the finished tree.
    pub fn memory_bytes(&self) -> usize {
        self.nodes.capacity() * std::mem::size_of::<Node>()
            + self.roots.capacity() * 4
            + self.groups.capacity()
            + std::mem::size_of::<Self>()
    }

    /// Tree plus lights, per light.
    pub fn bytes_per_light(&self, lights: &LightSet) -> f64 {
        let l = lights.lights.capacity() * std::mem::size_of::<PointLight>();
        (self.memory_bytes() + l) as f64 / lights.len().max(1) as f64
    }
}
