//! The lightcut integrator against the exact reference integrator, plus tree
//! invariants, determinism, numerical stability and tree quality.

mod common;

use std::sync::Arc;

use common::{plane_occluder, points, scene, Rng};
use lightcuts_core::bounds::cluster_bound;
use lightcuts_core::cut::LightcutIntegrator;
use lightcuts_core::light_tree::LightTree;
use lightcuts_core::lights::{LightKind, LightSet, PointLight, Spot};
use lightcuts_core::reference::ReferenceIntegrator;
use lightcuts_core::shading::{unshadowed_sum, ShadingParams, ShadingPoint};
use lightcuts_core::vec3::{rgb_sum, Vec3};
use lightcuts_core::wavefront::{run_with, Estimate, Integrator, RayBatch};

/// A checkerboard occluder on the plane z = 1.2: a ray is blocked if it crosses the
/// plane inside its extent on a black square. A deterministic function of the ray,
/// so both integrators see the same visibility for the same light.
fn occluder(b: &RayBatch) -> Vec<bool> {
    plane_occluder(b, 1.2, |x, y| ((x * 1.3).floor() as i64 + (y * 1.3).floor() as i64) & 1 == 0)
}

fn lightcut(ls: &Arc<LightSet>, pts: &[ShadingPoint], ratio: f32, max_cut: u32, batch: usize) -> Estimate {
    let mut integ =
        LightcutIntegrator::with_tree_built(ls.clone(), pts.to_vec(), ShadingParams::default(), ratio, max_cut, 7);
    run_with(&mut integ, batch, occluder);
    assert_eq!(integ.progress(), 1.0);
    integ.estimate().clone()
}

fn reference(ls: &Arc<LightSet>, pts: &[ShadingPoint], vis: fn(&RayBatch) -> Vec<bool>) -> Estimate {
    let mut integ = ReferenceIntegrator::new(ls.clone(), pts.to_vec(), ShadingParams::default());
    run_with(&mut integ, 1 << 20, vis);
    integ.estimate().clone()
}

#[test]
fn ratio_zero_unlimited_cut_reproduces_the_reference() {
    let ls = Arc::new(scene(1500, 11));
    let pts = points(300, 12);
    let lc = lightcut(&ls, &pts, 0.0, u32::MAX, 5000);
    let rf = reference(&ls, &pts, occluder);
    let mut occluded_somewhere = false;
    for (j, sp) in pts.iter().enumerate() {
        let scale = rgb_sum(unshadowed_sum(&ls.lights, sp, &ShadingParams::default())).max(1e-30);
        let (a, b) = (lc.radiance[j], rf.radiance[j]);
        for c in 0..3 {
            assert!((a[c] - b[c]).abs() <= 1e-5 * scale, "point {j} channel {c}: {} vs {}", a[c], b[c]);
        }
        occluded_somewhere |= rgb_sum(b) < 0.99 * scale;
        // Every ray of the cut goes to a distinct light the reference also traces.
        assert!(
            lc.shadow_rays[j] <= rf.shadow_rays[j],
            "point {j}: {} rays vs {}",
            lc.shadow_rays[j],
            rf.shadow_rays[j]
        );
    }
    assert!(occluded_somewhere, "the occluder must matter for this test to mean anything");
}

/// Mean and max relative error vs the exact unoccluded sum, and mean cut size.
fn accuracy(ls: &Arc<LightSet>, pts: &[ShadingPoint], ratio: f32, seed: u64) -> (f64, f64, f64) {
    let mut integ =
        LightcutIntegrator::with_tree_built(ls.clone(), pts.to_vec(), ShadingParams::default(), ratio, 1000, seed);
    run_with(&mut integ, 1 << 16, |b| vec![true; b.len()]);
    let e = integ.estimate();
    let (mut sum, mut max, mut n, mut cut) = (0.0f64, 0.0f64, 0, 0.0f64);
    for (j, sp) in pts.iter().enumerate() {
        let r = rgb_sum(unshadowed_sum(&ls.lights, sp, &ShadingParams::default())) as f64;
        let a = rgb_sum(e.radiance[j]) as f64;
        if r <= 0.0 {
            assert_eq!(a, 0.0);
            continue;
        }
        // The guarantee: every cluster's |error| <= its bound <= ratio * E at termination
        // (estimate and truth of a cluster both lie in [0, bound] since V <= 1), so
        // |E - R| <= (clusters in the cut) * ratio * E. Weak, but it must always hold.
        let rel = (a - r).abs() / r;
        if e.cut_size[j] < 1000 {
            let guaranteed = e.cut_size[j] as f64 * ratio as f64 * a + 1e-5 * r;
            assert!((a - r).abs() <= guaranteed, "point {j}: rel {rel}");
        }
        sum += rel;
        max = max.max(rel);
        n += 1;
        cut += e.cut_size[j] as f64;
    }
    (sum / n as f64, max, cut / n as f64)
}

#[test]
fn two_percent_is_within_the_guaranteed_error_and_converges() {
    // Unoccluded. The bounds here are fairly tight (lights above a plane), so the few
    // largest clusters left in a cut each carry an error of up to about the 2% they
    // are allowed; those errors come from build-time representatives shared by all
    // points, so they do not average out over points. Expect a mean relative error
    // of the order of the ratio (measured 2-3% at 2%), well below the guarantee,
    // and shrinking with the ratio.
    let ls = Arc::new(scene(4000, 21));
    let pts = points(400, 22);
    let mut mean2 = 0.0;
    for seed in [3u64, 4] {
        let (mean, max, cut) = accuracy(&ls, &pts, 0.02, seed);
        let (mean_fine, _, cut_fine) = accuracy(&ls, &pts, 0.005, seed);
        eprintln!(
            "seed {seed}: 2%: mean relative error {mean:.4}, max {max:.4}, mean cut {cut:.1}; \
             0.5%: mean {mean_fine:.4}, cut {cut_fine:.1} (of {} lights)",
            ls.len()
        );
        assert!(mean_fine < mean, "error must shrink with the ratio");
        assert!(cut < ls.len() as f64 * 0.2, "cuts must be much smaller than the light count");
        mean2 += mean / 2.0;
    }
    assert!(mean2 < 2.5 * 0.02, "mean relative error at 2%: {mean2}");
}

#[test]
fn results_are_identical_for_any_batch_size_points_in_flight_and_thread_count() {
    let ls = Arc::new(scene(800, 31));
    let pts = points(150, 32);
    let tree = Arc::new(LightTree::build(&ls, 5));
    let run = |batch: usize, active: usize| {
        let mut integ =
            LightcutIntegrator::new(ls.clone(), tree.clone(), pts.clone(), ShadingParams::default(), 0.02, 1000)
                .with_max_active(active);
        run_with(&mut integ, batch, occluder);
        integ.estimate().clone()
    };
    let key = |e: &Estimate| {
        let r: Vec<[u32; 3]> = e.radiance.iter().map(|c| [c[0].to_bits(), c[1].to_bits(), c[2].to_bits()]).collect();
        (r, e.shadow_rays.clone(), e.lights_evaluated.clone(), e.cut_size.clone())
    };
    let base = key(&run(1 << 20, 32 * 1024));
    for (batch, active) in [(1, 32 * 1024), (2, 3), (7, 1), (100, 16), (4096, 64)] {
        assert!(key(&run(batch, active)) == base, "batch {batch} active {active}");
    }
    // One and two threads (whatever the machine's core count): the same tree and estimates.
    for threads in [1, 2] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        let (t, e) = pool.install(|| (LightTree::build(&ls, 5), key(&run(333, 50))));
        assert!(e == base, "{threads} threads");
        assert_eq!(t.nodes.len(), tree.nodes.len());
        for (a, b) in t.nodes.iter().zip(&tree.nodes) {
            assert!(a.rep == b.rep && a.left == b.left && a.right == b.right && a.bbox == b.bbox && a.cone == b.cone);
        }
    }
}

#[test]
fn batches_respect_max_rays_and_waves() {
    let ls = Arc::new(scene(500, 41));
    let pts = points(64, 42);
    let mut integ = LightcutIntegrator::with_tree_built(ls, pts, ShadingParams::default(), 0.02, 1000, 1);
    let mut waves = 0;
    while let Some(b) = integ.next_rays(40) {
        // A single point's first wave (three roots) may exceed a tiny max_rays.
        assert!(b.len() <= 40 && !b.is_empty());
        waves += 1;
        integ.set_visibility(&vec![1.0; b.len()]).unwrap();
    }
    assert!(waves > 1);
    let b = {
        let ls = Arc::new(scene(50, 1));
        let mut i = LightcutIntegrator::with_tree_built(ls, points(3, 1), ShadingParams::default(), 0.02, 10, 1);
        let b = i.next_rays(100).unwrap();
        assert!(i.set_visibility(&vec![1.0; b.len() + 1]).is_err(), "wrong length is an error");
        b.len()
    };
    let per_point = lightcuts_core::cut::DEFAULT_RAYS_PER_WAVE.max(3);
    assert!(b <= 3 * per_point, "at most max(roots, rays_per_wave) rays per point in a wave, got {b}");
}

/// Mean cut size at 2% (unoccluded) over a point set, for a given tree.
fn mean_cut(ls: &Arc<LightSet>, tree: LightTree, pts: &[ShadingPoint]) -> f64 {
    let mut integ =
        LightcutIntegrator::new(ls.clone(), Arc::new(tree), pts.to_vec(), ShadingParams::default(), 0.02, 1000);
    run_with(&mut integ, 1 << 20, |b| vec![true; b.len()]);
    let e = integ.estimate();
    e.cut_size.iter().map(|&c| c as f64).sum::<f64>() / e.cut_size.len() as f64
}

#[test]
fn ploc_tree_quality_close_to_exact_greedy() {
    let ls = Arc::new(scene(1500, 51));
    let pts = points(400, 52);
    let ploc = mean_cut(&ls, LightTree::build(&ls, 9), &pts);
    let greedy = mean_cut(&ls, LightTree::build_exact_greedy(&ls, 9), &pts);
    eprintln!(
        "tree quality, 1500 lights, 400 points at 2%: mean cut PLOC {ploc:.1}, exact greedy {greedy:.1}, ratio {:.3}",
        ploc / greedy
    );
    assert!(ploc <= greedy * 1.15, "PLOC {ploc} vs greedy {greedy}");
}

#[test]
fn tree_invariants_hold() {
    let ls = scene(3000, 61);
    let t = LightTree::build(&ls, 2);
    assert_eq!(t.nodes.len(), 2 * ls.len() - t.roots.len());
    assert_eq!(t.roots.len(), 3);
    let mut seen = vec![0u32; ls.len()];
    fn walk(t: &LightTree, ls: &LightSet, n: u32, seen: &mut [u32]) -> Vec<u32> {
        let node = &t.nodes[n as usize];
        if node.is_leaf() {
            seen[node.rep as usize] += 1;
            assert_eq!(node.intensity, ls.lights[node.rep as usize].intensity);
            return vec![node.rep];
        }
        // Layout (`LightTree::lay_out`): children before their parent, siblings side by side.
        assert!(node.left < n && node.right < n, "node {n}: children {} {} after it", node.left, node.right);
        assert_eq!(node.left.abs_diff(node.right), 1, "node {n}: siblings {} {} apart", node.left, node.right);
        let (a, b) = (walk(t, ls, node.left, seen), walk(t, ls, node.right, seen));
        let (ra, rb) = (t.nodes[node.left as usize].rep, t.nodes[node.right as usize].rep);
        assert!(node.rep == ra || node.rep == rb, "representative comes from a child");
        let all: Vec<u32> = a.into_iter().chain(b).collect();
        let mut sum = [0.0f64; 3];
        for &i in &all {
            let l = &ls.lights[i as usize];
            assert!(node.bbox.contains(l.position));
            assert_eq!(l.kind, ls.lights[node.rep as usize].kind);
            for c in 0..3 {
                sum[c] += l.intensity[c] as f64;
            }
            if l.kind == LightKind::Oriented {
                let ang = (node.cone.axis.normalized().dot(l.normal) as f64).clamp(-1.0, 1.0).acos();
                assert!(node.cone.is_full() || ang <= node.cone.half_angle() + 1e-3);
            }
        }
        for c in 0..3 {
            assert!((node.intensity[c] as f64 - sum[c]).abs() <= 1e-4 * sum[c].max(1e-6));
        }
        all
    }
    let mut start = 0u32;
    for &r in &t.roots {
        let leaves = walk(&t, &ls, r, &mut seen).len() as u32;
        // Each tree's nodes fill the range that ends with its root (`cut.rs` relies on it).
        assert_eq!(r + 1 - start, 2 * leaves - 1, "tree of root {r} starts at {start}");
        start = r + 1;
    }
    assert!(seen.iter().all(|&s| s == 1), "every light is in exactly one leaf");
    let bpl = t.bytes_per_light(&ls);
    assert!(bpl < 200.0, "{bpl} bytes per light");
}

#[test]
fn representatives_follow_intensity_and_black_pairs_pick_left() {
    let mk = |x: f32, i: f32| PointLight {
        kind: LightKind::Omni,
        position: Vec3::new(x, 0.0, 1.0),
        normal: Vec3::ZERO,
        intensity: [i; 3],
        spot: Spot::NONE,
        cast_shadow: true,
        touching: false,
    };
    // Two black lights: the left child, never 0/0.
    let ls = LightSet { lights: vec![mk(0.0, 0.0), mk(1.0, 0.0)] };
    for seed in 0..20 {
        let t = LightTree::build(&ls, seed);
        let root = &t.nodes[t.roots[0] as usize];
        assert_eq!(root.rep, t.nodes[root.left as usize].rep);
        assert_eq!(root.intensity, [0.0; 3]);
    }
    // One black, one bright: always the bright one.
    let ls = LightSet { lights: vec![mk(0.0, 0.0), mk(1.0, 1e-20)] };
    for seed in 0..20 {
        let t = LightTree::build(&ls, seed);
        assert_eq!(t.nodes[t.roots[0] as usize].rep, 1);
    }
    // 1:3 intensities: the bright one about 3/4 of the time over seeds.
    let ls = LightSet { lights: vec![mk(0.0, 1.0), mk(1.0, 3.0)] };
    let bright = (0..4000).filter(|&s| LightTree::build(&ls, s).nodes[2].rep == 1).count();
    assert!((2800..3200).contains(&bright), "{bright}");
}

#[test]
fn degenerate_scenes_are_finite_and_match_the_reference() {
    let z = Vec3::new(0.0, 0.0, 1.0);
    let p = |x: f32, y: f32, zz: f32| Vec3::new(x, y, zz);
    let mut r = Rng(71);
    let mut lights = Vec::new();
    // Co-located lights of every kind, a light exactly on a shading point, intensities
    // from 0 through 1e-20 to 1e20, normals exactly +-Z, opposite normals, grazing.
    for k in 0..60 {
        let i = match k % 6 {
            0 => 0.0,
            1 => 1e-20,
            2 => 1e20,
            3 => 1e-3,
            _ => r.range(0.1, 10.0) as f32,
        };
        let kind = [LightKind::Omni, LightKind::Oriented, LightKind::Directional][k % 3];
        let normal = match k % 4 {
            0 => z,
            1 => -z,
            2 => Vec3::new(1.0, 0.0, 0.0),
            _ => r.unit(),
        };
        let position = match kind {
            LightKind::Directional => {
                if k % 2 == 0 {
                    z
                } else {
                    Vec3::new(1.0, 0.0, 1e-7).normalized()
                }
            }
            _ if k < 30 => p(0.0, 0.0, 0.0), // on shading point 0
            _ => p(1.0, 1.0, 1.0),           // co-located cluster
        };
        let spot = if k % 5 == 0 { Spot { cos_half: 0.5, smooth_inv: f32::INFINITY } } else { Spot::NONE };
        lights.push(PointLight {
            kind,
            position,
            normal,
            intensity: [i, i * 0.5, 0.0],
            spot,
            cast_shadow: k % 7 != 0,
            touching: false,
        });
    }
    let ls = Arc::new(LightSet { lights });
    let pts: Vec<ShadingPoint> = [z, -z, Vec3::new(0.0, 1.0, 0.0), Vec3::new(1.0, 1.0, 1.0).normalized()]
        .iter()
        .flat_map(|&n| {
            [p(0.0, 0.0, 0.0), p(1.0, 1.0, 1.0), p(0.5, 0.5, 0.5), p(1e5, -1e5, 3.0), p(1e-4, 0.0, 0.0)]
                .map(|q| ShadingPoint::new(q, n, n, [0.7, 0.7, 0.7]))
        })
        .collect();
    let tree = LightTree::build(&ls, 0);
    for n in &tree.nodes {
        assert!(n.bbox.min.is_finite() && n.cone.axis.is_finite() && !n.cone.cos_half.is_nan());
        for sp in &pts {
            let b = cluster_bound(ls.lights[n.rep as usize].kind, &n.bbox, &n.cone, sp, &ShadingParams::default());
            assert!(b.is_finite() && b >= 0.0);
        }
    }
    for ratio in [0.0f32, 0.02] {
        let lc = lightcut(&ls, &pts, ratio, u32::MAX, 17);
        let rf = reference(&ls, &pts, occluder);
        for j in 0..pts.len() {
            for c in 0..3 {
                let (a, b) = (lc.radiance[j][c], rf.radiance[j][c]);
                assert!(a.is_finite() && a >= 0.0, "point {j}: {a}");
                if ratio == 0.0 {
                    assert!((a - b).abs() <= 1e-5 * b.abs().max(1e-30), "point {j} channel {c}: {a} vs {b}");
                }
            }
        }
    }
}

#[test]
fn empty_light_set_and_black_points_finish() {
    let ls = Arc::new(LightSet::default());
    let pts = points(10, 1);
    let mut integ = LightcutIntegrator::with_tree_built(ls, pts.clone(), ShadingParams::default(), 0.02, 1000, 0);
    assert!(integ.next_rays(100).is_none());
    assert!(integ.estimate().radiance.iter().all(|c| *c == [0.0; 3]));
    assert_eq!(integ.progress(), 1.0);
    let black: Vec<ShadingPoint> = pts.iter().map(|p| ShadingPoint { albedo: [0.0; 3], ..*p }).collect();
    let mut integ =
        LightcutIntegrator::with_tree_built(Arc::new(scene(100, 2)), black, ShadingParams::default(), 0.02, 1000, 0);
    assert!(integ.next_rays(100).is_none(), "black points need no rays");
}

#[test]
fn max_cut_size_caps_the_cut() {
    let ls = Arc::new(scene(2000, 81));
    let pts = points(50, 82);
    let e = lightcut(&ls, &pts, 0.0, 20, 1 << 20);
    assert!(e.cut_size.iter().all(|&c| c <= 20));
}

/// The paper's cut selection written plainly for one diffuse point: one `BinaryHeap` over
/// the whole cut, the integrator's wave order (up to `rays_per_wave` refinements between
/// visibility answers) and its operation order for the running total.
/// Returns (radiance, shadow rays, lights evaluated, cut size).
fn plain_lightcut(
    ls: &LightSet, tree: &LightTree, sp: &ShadingPoint, ratio: f64, max_cut: u32, rays_per_wave: usize,
) -> ([f64; 3], u32, u32, u32) {
    use lightcuts_core::shading::{geometry, shadow_ray, INV_PI};
    use std::collections::BinaryHeap;
    let prm = ShadingParams::default();
    struct S {
        heap: BinaryHeap<(u64, u32)>,
        done: [f64; 3],
        total: f64,
        cut: u32,
        evals: u32,
        pending: Vec<(u32, f32, lightcuts_core::shading::ShadowRay)>,
    }
    let est = |node: u32, s: f32| {
        let n = &tree.nodes[node as usize];
        [sp.albedo[0] * n.intensity[0] * s, sp.albedo[1] * n.intensity[1] * s, sp.albedo[2] * n.intensity[2] * s]
    };
    let insert = |st: &mut S, node: u32, s: f32| {
        let n = &tree.nodes[node as usize];
        let e = est(node, s);
        st.total += e[0] as f64 + e[1] as f64 + e[2] as f64;
        st.cut += 1;
        let w = sp.albedo[0] as f64 * n.intensity[0] as f64
            + sp.albedo[1] as f64 * n.intensity[1] as f64
            + sp.albedo[2] as f64 * n.intensity[2] as f64;
        let bound = if n.is_leaf() || w <= 0.0 {
            0.0
        } else {
            let kind = ls.lights[n.rep as usize].kind;
            (cluster_bound(kind, &n.bbox, &n.cone, sp, &prm) * w).min(f32::MAX as f64) as f32
        };
        if bound > 0.0 {
            st.heap.push((((bound.to_bits() as u64) << 32) | (u32::MAX - node) as u64, s.to_bits()));
        } else {
            for c in 0..3 {
                st.done[c] += e[c] as f64;
            }
        }
    };
    let evaluate = |st: &mut S, node: u32| {
        st.evals += 1;
        let n = &tree.nodes[node as usize];
        let l = &ls.lights[n.rep as usize];
        let (w, dist, g) = geometry(l, sp.position, &prm);
        let cos = sp.normal.dot(w);
        if cos <= 0.0 || g <= 0.0 {
            return insert(st, node, 0.0);
        }
        let s = cos * INV_PI * g;
        if !l.cast_shadow || est(node, s).iter().all(|&v| v <= 0.0) || s <= 0.0 {
            return insert(st, node, s);
        }
        st.pending.push((node, s, shadow_ray(sp, w, dist, &prm, l.touching)));
    };
    let mut st = S { heap: BinaryHeap::new(), done: [0.0; 3], total: 0.0, cut: 0, evals: 0, pending: Vec::new() };
    let mut rays = 0;
    for &r in &tree.roots {
        evaluate(&mut st, r);
    }
    loop {
        while st.pending.len() < rays_per_wave {
            let Some(&(key, s)) = st.heap.peek() else { break };
            let bound = f32::from_bits((key >> 32) as u32);
            if st.cut + st.pending.len() as u32 >= max_cut || (bound as f64) <= ratio * st.total {
                break;
            }
            st.heap.pop();
            let node = u32::MAX - key as u32;
            let s = f32::from_bits(s);
            let e = est(node, s);
            st.total -= e[0] as f64 + e[1] as f64 + e[2] as f64;
            st.cut -= 1;
            let n = &tree.nodes[node as usize];
            let (shared, other) =
                if tree.nodes[n.left as usize].rep == n.rep { (n.left, n.right) } else { (n.right, n.left) };
            st.evals += 1;
            insert(&mut st, shared, s);
            evaluate(&mut st, other);
        }
        if st.pending.is_empty() {
            break;
        }
        rays += st.pending.len() as u32;
        let mut b = RayBatch::default();
        for p in &st.pending {
            b.push(&p.2);
        }
        let vis = occluder(&b);
        for (p, v) in std::mem::take(&mut st.pending).into_iter().zip(vis) {
            insert(&mut st, p.0, if v { p.1 } else { 0.0 });
        }
    }
    let mut acc = st.done;
    for &(key, s) in st.heap.iter() {
        let e = est(u32::MAX - key as u32, f32::from_bits(s));
        for c in 0..3 {
            acc[c] += e[c] as f64;
        }
    }
    (acc, rays, st.evals, st.cut)
}

#[test]
fn cuts_match_a_plain_single_heap_implementation() {
    // The integrator keeps most of a cut out of its heap (`cold`), prefetches, answers
    // visibility inside the next wave: none of it may change a decision. Same rays,
    // evaluations and cut sizes as the plain version; radiance equal up to the order of
    // the final f64 sum.
    let ls = Arc::new(scene(3000, 71));
    let pts = points(400, 72);
    let tree = Arc::new(LightTree::build(&ls, 9));
    for (ratio, max_cut) in [(0.02f32, 1000u32), (0.002, 1000), (0.05, 60)] {
        let mut integ =
            LightcutIntegrator::new(ls.clone(), tree.clone(), pts.clone(), ShadingParams::default(), ratio, max_cut);
        run_with(&mut integ, 777, occluder);
        let e = integ.estimate();
        for (j, sp) in pts.iter().enumerate() {
            let (rad, rays, evals, cut) =
                plain_lightcut(&ls, &tree, sp, ratio as f64, max_cut, lightcuts_core::cut::DEFAULT_RAYS_PER_WAVE);
            assert_eq!(
                (e.shadow_rays[j], e.lights_evaluated[j], e.cut_size[j]),
                (rays, evals, cut),
                "point {j} ratio {ratio}"
            );
            for c in 0..3 {
                let want = rad[c] as f32;
                assert!(
                    (e.radiance[j][c] - want).abs() <= 1e-6 * want.abs().max(1e-30),
                    "point {j}: {} vs {want}",
                    e.radiance[j][c]
                );
            }
        }
    }
}
