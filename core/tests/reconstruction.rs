//! Reconstruction cuts: corner lightcuts equal the lightcut integrator, impostors
//! reproduce the corner estimate, interpolation between corners stays close to a lightcut
//! per eye point, results do not depend on the batch size.

mod common;

use std::sync::Arc;

use common::{plane_occluder, scene};
use lightcuts_core::cut::LightcutIntegrator;
use lightcuts_core::light_tree::LightTree;
use lightcuts_core::lights::LightSet;
use lightcuts_core::reconstruction::{CornerIntegrator, CornerLinks, ReconSettings, ReconstructionIntegrator};
use lightcuts_core::shading::{ShadingParams, ShadingPoint};
use lightcuts_core::vec3::{rgb_sum, Vec3};
use lightcuts_core::wavefront::{run_with, Integrator, RayBatch};

/// A half-plane occluder at z = 1.2 (x < 0.3 blocked): a straight shadow edge.
fn occluder(b: &RayBatch) -> Vec<bool> {
    plane_occluder(b, 1.2, |x, _| x < 0.3)
}

/// Points on the plane z = 0 on a regular grid of spacing `h` (row-major, `nx` x `ny`).
fn grid(nx: usize, ny: usize, h: f32) -> Vec<ShadingPoint> {
    let mut v = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            let z = Vec3::new(0.0, 0.0, 1.0);
            v.push(ShadingPoint::new(Vec3::new(-1.0 + i as f32 * h, -1.0 + j as f32 * h, 0.0), z, z, [0.7, 0.6, 0.5]));
        }
    }
    v
}

fn setup() -> (Arc<LightSet>, Arc<LightTree>) {
    let ls = Arc::new(scene(3000, 21));
    let tree = Arc::new(LightTree::build(&ls, 3));
    (ls, tree)
}

fn corners(ls: &Arc<LightSet>, tree: &Arc<LightTree>, pts: &[ShadingPoint], batch: usize) -> CornerIntegrator {
    let mut c = CornerIntegrator::new(ls.clone(), tree.clone(), pts.to_vec(), ShadingParams::default(), 0.02, 1000);
    run_with(&mut c, batch, occluder);
    c
}

#[test]
fn corner_lightcuts_equal_the_lightcut_integrator() {
    let (ls, tree) = setup();
    let pts = grid(9, 9, 0.25);
    let c = corners(&ls, &tree, &pts, 777);
    let mut lc = LightcutIntegrator::new(ls.clone(), tree.clone(), pts.clone(), ShadingParams::default(), 0.02, 1000);
    run_with(&mut lc, 1 << 20, occluder);
    for j in 0..pts.len() {
        let (a, b) = (c.estimate().radiance[j], lc.estimate().radiance[j]);
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() <= 1e-5 * b[k].abs().max(1e-6), "point {j}: {a:?} vs {b:?}");
        }
        assert_eq!(c.estimate().shadow_rays[j], lc.estimate().shadow_rays[j]);
    }
    let cc = c.corners().unwrap();
    assert!(cc
        .iter()
        .all(|c| !c.impostors.is_empty() && c.visible_fraction >= 0.0 && c.visible_fraction <= 1.0 + 1e-6));
}

fn recon(
    ls: &Arc<LightSet>, tree: &Arc<LightTree>, cc: Vec<lightcuts_core::reconstruction::CornerCut>,
    eyes: &[ShadingPoint], links: Vec<CornerLinks>, batch: usize,
) -> ReconstructionIntegrator {
    let mut r = ReconstructionIntegrator::new(
        ls.clone(),
        tree.clone(),
        Arc::new(cc),
        eyes.to_vec(),
        links,
        ShadingParams::default(),
        ReconSettings::default(),
    );
    run_with(&mut r, batch, occluder);
    assert_eq!(r.progress(), 1.0);
    r
}

#[test]
fn eye_at_a_corner_reproduces_the_corner_lightcut() {
    let (ls, tree) = setup();
    let pts = grid(6, 6, 0.4);
    let mut c = corners(&ls, &tree, &pts, 1 << 20);
    let cc = c.take_corners().unwrap();
    let links: Vec<CornerLinks> = (0..pts.len()).map(|i| [(i as i32, 1.0), (-1, 0.0), (-1, 0.0), (-1, 0.0)]).collect();
    let r = recon(&ls, &tree, cc, &pts, links, 1 << 20);
    for j in 0..pts.len() {
        let (a, b) = (rgb_sum(r.estimate().radiance[j]), rgb_sum(c.estimate().radiance[j]));
        // Unoccluded nodes interpolate the corner's own impostors (exact for a diffuse point
        // while the cluster is above the horizon: cos is linear in the direction); partly
        // occluded ones get a ray where their bound is below 2% of the corner total, which
        // can stop above the corner's cut: a lightcut-size error, not more.
        assert!((a - b).abs() <= 3e-2 * b.max(1e-6), "point {j}: {a} vs {b}");
        assert!(r.estimate().shadow_rays[j] <= c.estimate().shadow_rays[j]);
    }
}

#[test]
fn interpolation_between_corners_tracks_per_point_lightcuts_and_is_batch_independent() {
    let (ls, tree) = setup();
    let (n, h) = (9usize, 0.25f32);
    let pts = grid(n, n, h);
    let mut c = corners(&ls, &tree, &pts, 1 << 20);
    let cc = c.take_corners().unwrap();
    // Eye points at cell centres and at quarter offsets, linked to the four cell corners.
    let mut eyes = Vec::new();
    let mut links = Vec::new();
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            for (fx, fy) in [(0.5f32, 0.5f32), (0.25, 0.75), (0.8, 0.1)] {
                let mut p = pts[j * n + i];
                p.position = Vec3::new(p.position.x + fx * h, p.position.y + fy * h, 0.0);
                eyes.push(p);
                let k = |a: usize, b: usize| ((j + b) * n + i + a) as i32;
                links.push([
                    (k(0, 0), (1.0 - fx) * (1.0 - fy)),
                    (k(1, 0), fx * (1.0 - fy)),
                    (k(0, 1), (1.0 - fx) * fy),
                    (k(1, 1), fx * fy),
                ]);
            }
        }
    }
    let a = recon(&ls, &tree, cc.clone(), &eyes, links.clone(), 1 << 20);
    let b = recon(&ls, &tree, cc, &eyes, links, 37);
    for j in 0..eyes.len() {
        assert_eq!(a.estimate().radiance[j], b.estimate().radiance[j], "batch size changed eye {j}");
    }
    let mut lc = LightcutIntegrator::new(ls.clone(), tree.clone(), eyes.clone(), ShadingParams::default(), 0.02, 1000);
    run_with(&mut lc, 1 << 20, occluder);
    let (mut sum, mut worst, mut rays_r, mut rays_l) = (0.0f64, 0.0f64, 0u64, 0u64);
    for j in 0..eyes.len() {
        let (x, y) = (rgb_sum(a.estimate().radiance[j]) as f64, rgb_sum(lc.estimate().radiance[j]) as f64);
        assert!(x.is_finite());
        let e = (x - y).abs() / y.max(1e-9);
        sum += e;
        worst = worst.max(e);
        rays_r += a.estimate().shadow_rays[j] as u64;
        rays_l += lc.estimate().shadow_rays[j] as u64;
    }
    let mean = sum / eyes.len() as f64;
    println!("mean {mean:.4} worst {worst:.4} rays recon {rays_r} lightcuts {rays_l}");
    assert!(mean < 0.02, "mean relative error {mean}");
    assert!(worst < 0.15, "worst relative error {worst}");
    assert!(rays_r * 2 < rays_l, "reconstruction {rays_r} rays vs lightcuts {rays_l}");
}

#[test]
fn corner_and_reconstruction_cuts_are_identical_on_one_and_two_threads() {
    let (ls, tree) = setup();
    let (n, h) = (7usize, 0.3f32);
    let pts = grid(n, n, h);
    // Eye points at the cell centres, linked to the four cell corners.
    let (mut eyes, mut links) = (Vec::new(), Vec::new());
    for j in 0..n - 1 {
        for i in 0..n - 1 {
            let mut p = pts[j * n + i];
            p.position = Vec3::new(p.position.x + 0.5 * h, p.position.y + 0.5 * h, 0.0);
            eyes.push(p);
            let k = |a: usize, b: usize| ((j + b) * n + i + a) as i32;
            links.push([(k(0, 0), 0.25), (k(1, 0), 0.25), (k(0, 1), 0.25), (k(1, 1), 0.25)]);
        }
    }
    let bits = |e: &lightcuts_core::wavefront::Estimate| {
        let f = |v: &Vec<[f32; 3]>| v.iter().map(|c| c.map(f32::to_bits)).collect::<Vec<_>>();
        (f(&e.radiance), f(&e.environment), f(&e.indirect), e.shadow_rays.clone(), e.cut_size.clone())
    };
    let run = |threads: usize| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| {
            let mut c = corners(&ls, &tree, &pts, 101);
            let corner_bits = bits(c.estimate());
            let cc = c.take_corners().unwrap();
            let imps: Vec<Vec<(u32, [u32; 3])>> =
                cc.iter().map(|c| c.impostors.iter().map(|i| (i.node, i.e.map(f32::to_bits))).collect()).collect();
            let r = recon(&ls, &tree, cc, &eyes, links.clone(), 53);
            (corner_bits, imps, bits(r.estimate()), r.decisions.clone())
        })
    };
    let one = run(1);
    assert!(one.2 .3.iter().any(|&r| r > 0), "the eye points must trace rays");
    assert!(run(2) == one, "two threads changed the corner or reconstruction cuts");
}
