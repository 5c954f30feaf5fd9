//! Property tests of the glossy material bounds (`Bsdf::bound_box`) against ground truth:
//! for 1e5 random cases per lobe (roughness down to 1e-3, grazing views, normals exactly
//! +-Z, scales 1e-4 .. 1e5, boxes aimed at the mirror direction, directional boxes), the
//! bound must be >= the material term evaluated, with the integrators' own code
//! (f32 light directions, `Bsdf::eval`), at dense samples of the box: corners, random
//! points, and the point of the box nearest the mirror ray. Also checks the lightcut
//! integrator on glossy points: exact at ratio 0, and within its error bound.

mod common;

use std::sync::Arc;

use common::{point_in, Rng};
use lightcuts_core::brdf::{Bsdf, Material, Principled, MIN_ROUGHNESS};
use lightcuts_core::cut::LightcutIntegrator;
use lightcuts_core::geometry::Aabb;
use lightcuts_core::reference::ReferenceIntegrator;
use lightcuts_core::shading::ShadingParams;
use lightcuts_core::vec3::Vec3;
use lightcuts_core::wavefront::{run_with, Integrator};

const CASES: usize = 100_000;
const SAMPLES: usize = 16;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Lobe {
    Dielectric,
    Metal,
    Glossy,
    Phong,
    Ward,
}

fn roughness(r: &mut Rng) -> f32 {
    match r.below(5) {
        0 => MIN_ROUGHNESS,
        1 => 1.0,
        _ => 10f64.powf(r.range(-3.0, 0.0)) as f32,
    }
}

fn color(r: &mut Rng) -> [f32; 3] {
    [r.f() as f32, r.f() as f32, r.f() as f32]
}

fn material(r: &mut Rng, lobe: Lobe) -> Material {
    match lobe {
        Lobe::Dielectric | Lobe::Metal => Material::Principled(Principled {
            base_color: color(r),
            metallic: if lobe == Lobe::Metal {
                1.0
            } else if r.chance(0.5) {
                0.0
            } else {
                r.f() as f32
            },
            roughness: roughness(r),
            specular_ior_level: if r.chance(0.5) { 0.5 } else { r.range(0.0, 1.0) as f32 },
            ior: if r.chance(0.5) { 1.5 } else { r.range(1.0, 3.0) as f32 },
            specular_tint: if r.chance(0.5) { [1.0; 3] } else { color(r) },
            multiscatter: r.chance(0.7),
        }),
        Lobe::Glossy => Material::Glossy { color: color(r), roughness: roughness(r), multiscatter: r.chance(0.5) },
        Lobe::Phong => Material::Phong {
            kd: color(r),
            ks: color(r),
            exponent: match r.below(4) {
                0 => 1e6,
                _ => 10f64.powf(r.range(0.0, 5.0)) as f32,
            },
        },
        Lobe::Ward => Material::Ward { kd: color(r), ks: color(r), alpha: roughness(r) },
    }
    .sanitized()
    .unwrap()
}

/// A view direction in the hemisphere of `n`, grazing a fifth of the time.
fn view(r: &mut Rng, n: Vec3) -> Vec3 {
    let angle =
        if r.chance(0.2) { std::f64::consts::FRAC_PI_2 - 10f64.powf(r.range(-5.0, -1.0)) } else { r.range(0.0, 1.5) };
    // Exactly on the boundary of the cone: sample the rim.
    let mut v = r.in_cone(n, angle);
    for _ in 0..8 {
        if v.dot(n) > 0.0 {
            break;
        }
        v = r.in_cone(n, angle * 0.999);
    }
    v
}

fn reflect(wo: Vec3, n: Vec3) -> Vec3 {
    (n * (2.0 * n.dot(wo)) - wo).normalized()
}

fn clamp_box(b: &Aabb, p: Vec3) -> Vec3 {
    Vec3::new(p.x.clamp(b.min.x, b.max.x), p.y.clamp(b.min.y, b.max.y), p.z.clamp(b.min.z, b.max.z))
}

/// Parameter of the middle of the chord of the ray `o + t d`, t >= 0, through the box.
fn ray_box(o: Vec3, d: Vec3, b: &Aabb) -> Option<f32> {
    let (mut t0, mut t1) = (0.0f64, f64::INFINITY);
    for (oo, dd, lo, hi) in [(o.x, d.x, b.min.x, b.max.x), (o.y, d.y, b.min.y, b.max.y), (o.z, d.z, b.min.z, b.max.z)] {
        let (oo, dd, lo, hi) = (oo as f64, dd as f64, lo as f64, hi as f64);
        if dd == 0.0 {
            if oo < lo || oo > hi {
                return None;
            }
        } else {
            let (a, c) = ((lo - oo) / dd, (hi - oo) / dd);
            t0 = t0.max(a.min(c));
            t1 = t1.min(a.max(c));
        }
    }
    if t0 <= t1 {
        Some((0.5 * (t0 + t1)) as f32)
    } else {
        None
    }
}

struct Stats {
    ratios: Vec<f64>,
}

fn run_lobe(lobe: Lobe, seed: u64) -> Stats {
    let mut r = Rng(seed);
    let mut ratios = Vec::with_capacity(CASES);
    for case in 0..CASES {
        let m = material(&mut r, lobe);
        let n = r.normal();
        let wo = view(&mut r, n);
        let b = Bsdf::new(&m, wo, n);
        let directional = r.chance(0.15);
        let scale = 10f64.powf(r.range(-4.0, 5.0));
        let p = if directional { Vec3::ZERO } else { r.vec(scale * 10.0) };
        // Box centre: along the mirror direction (jittered by a roughness-sized angle), or anywhere.
        let refl = reflect(wo, n);
        let dir = match r.below(3) {
            0 => r.unit(),
            _ => {
                let a = 10f64.powf(r.range(-6.0, 0.0));
                r.in_cone(refl, a)
            }
        };
        let (center, half) = if directional {
            (dir, 10f64.powf(r.range(-6.0, -0.3)))
        } else {
            let dist = scale * 10f64.powf(r.range(-2.0, 1.0));
            (p + dir * dist as f32, dist * 10f64.powf(r.range(-7.0, 0.3)))
        };
        let h = Vec3::new(
            (half * r.range(0.0, 1.0)) as f32,
            (half * r.range(0.0, 1.0)) as f32,
            (half * r.range(0.0, 1.0)) as f32,
        );
        let bbox = if r.chance(0.1) { Aabb::point(center) } else { Aabb { min: center - h, max: center + h } };
        let bound = b.bound_box(&bbox, if directional { None } else { Some(p) });
        // Samples: corners, random points, the point nearest the mirror ray.
        let mut truth = [0.0f64; 3];
        let mut sample = |x: Vec3| {
            let wi = if directional { x.normalized() } else { (x - p).normalized() };
            if wi == Vec3::ZERO {
                return;
            }
            let v = b.eval(wi);
            for c in 0..3 {
                truth[c] = truth[c].max(v[c] as f64);
            }
        };
        for k in 0..8 {
            sample(Vec3::new(
                if k & 1 == 0 { bbox.min.x } else { bbox.max.x },
                if k & 2 == 0 { bbox.min.y } else { bbox.max.y },
                if k & 4 == 0 { bbox.min.z } else { bbox.max.z },
            ));
        }
        for _ in 0..SAMPLES {
            sample(point_in(&mut r, &bbox));
        }
        let c = Vec3::new(
            0.5 * (bbox.min.x + bbox.max.x),
            0.5 * (bbox.min.y + bbox.max.y),
            0.5 * (bbox.min.z + bbox.max.z),
        );
        // The mirror ray from p (or from the origin, for a box of directions): through the
        // middle of its chord of the box when it hits it (the exact peak direction).
        let o = if directional { Vec3::ZERO } else { p };
        match ray_box(o, refl, &bbox) {
            Some(t) => sample(o + refl * t),
            None => {
                let t = (c - o).dot(refl).max(0.0);
                sample(clamp_box(&bbox, o + refl * t))
            }
        }
        for ch in 0..3 {
            assert!(
                bound[ch] >= truth[ch],
                "{lobe:?} case {case} channel {ch}: bound {} < true max {} ({m:?}, n {n:?}, wo {wo:?}, box {bbox:?}, p {p:?}, directional {directional})",
                bound[ch],
                truth[ch]
            );
            assert!(bound[ch].is_finite() && bound[ch] >= 0.0);
        }
        let (bm, tm) = (bound[0].max(bound[1]).max(bound[2]), truth[0].max(truth[1]).max(truth[2]));
        if tm > 0.0 {
            ratios.push(bm / tm);
        }
    }
    Stats { ratios }
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() - 1) as f64 * q) as usize]
}

fn check(lobe: Lobe, seed: u64) {
    let mut s = run_lobe(lobe, seed);
    let (med, p99) = (quantile(&mut s.ratios, 0.5), quantile(&mut s.ratios, 0.99));
    eprintln!("{lobe:?}: bound / sampled max over {} cases: median {med:.3}, p99 {p99:.3}", s.ratios.len());
}

/// One test per lobe (they run in parallel), each with its own seed.
macro_rules! bound_holds {
    ($($name:ident: $lobe:expr, $seed:expr;)*) => {
        $(
            #[test]
            fn $name() {
                check($lobe, $seed);
            }
        )*
    };
}

bound_holds! {
    principled_dielectric_bound_holds: Lobe::Dielectric, 1;
    principled_metal_bound_holds: Lobe::Metal, 2;
    glossy_bound_holds: Lobe::Glossy, 3;
    phong_bound_holds: Lobe::Phong, 4;
    ward_bound_holds: Lobe::Ward, 5;
}

/// Glossy points through both integrators: lightcuts at ratio 0 equal the reference, and
/// at 2% stay within the error the bounds promise (unoccluded, so error <= 2% of the total
/// per point up to the cut-size limit).
#[test]
fn lightcuts_on_glossy_points_match_the_reference() {
    let lights = Arc::new(common::scene(3000, 11));
    let mut pts = common::points(300, 12);
    let mut r = Rng(13);
    let mut bsdfs = Vec::new();
    for (i, sp) in pts.iter_mut().enumerate() {
        let lobe = [Lobe::Dielectric, Lobe::Metal, Lobe::Glossy, Lobe::Phong, Lobe::Ward][i % 5];
        let m = if i % 7 == 0 { Material::Diffuse { albedo: [0.3, 0.6, 0.9] } } else { material(&mut r, lobe) };
        let wo = view(&mut r, sp.normal);
        bsdfs.push(Bsdf::new(&m, wo, sp.normal));
    }
    let params = ShadingParams::default();
    let mut refi = ReferenceIntegrator::new(lights.clone(), pts.clone(), params).with_materials(bsdfs.clone());
    run_with(&mut refi, 1 << 16, |b| vec![true; b.len()]);
    for (ratio, tol) in [(0.0f32, 1e-4f64), (0.02, 0.1)] {
        let mut lc = LightcutIntegrator::with_tree_built(lights.clone(), pts.clone(), params, ratio, 1_000_000, 7)
            .with_materials(bsdfs.clone());
        run_with(&mut lc, 1 << 16, |b| vec![true; b.len()]);
        let (mut rays, mut worst, mut mean) = (0u64, 0.0f64, 0.0f64);
        for j in 0..pts.len() {
            let a = refi.estimate().radiance[j];
            let b = lc.estimate().radiance[j];
            let ta: f64 = a.iter().map(|&v| v as f64).sum();
            let tb: f64 = b.iter().map(|&v| v as f64).sum();
            let err = (ta - tb).abs() / ta.max(1e-30);
            worst = worst.max(err);
            // Ratio 0: exact. Ratio 2%: each cluster's bound is below 2% of the total, the
            // sum over the cut is not; a regression check on the worst point.
            assert!(err <= tol, "ratio {ratio} point {j}: lightcuts {tb} vs reference {ta}");
            mean += err / pts.len() as f64;
            rays += lc.estimate().shadow_rays[j] as u64;
        }
        eprintln!(
            "ratio {ratio}: mean relative error {mean:.2e}, worst {worst:.2e}, {:.1} shadow rays per point",
            rays as f64 / pts.len() as f64
        );
        assert!(mean <= if ratio == 0.0 { 1e-5 } else { 0.025 }, "mean error {mean}");
    }
}

/// The VPL glossy clamp (`ShadingParams::vpl_max_material`): VPLs on glossy points are
/// evaluated with `M = min(f cos, k)` by the reference (checked against an independent sum),
/// the lightcuts at ratio 0 agree, and every indirect cluster's bound stays above each of
/// its lights' clamped `M G` at every point (the bound clamps at `k` too).
#[test]
fn vpl_glossy_clamp_is_applied_to_estimates_and_bounds_alike() {
    use lightcuts_core::bounds::cluster_bound_bsdf;
    use lightcuts_core::light_tree::LightTree;
    use lightcuts_core::shading::{geometry, GROUP_DIRECT, GROUP_INDIRECT};
    let lights = Arc::new(common::scene(400, 21));
    let groups: Arc<Vec<u8>> =
        Arc::new((0..lights.lights.len()).map(|i| if i % 2 == 0 { GROUP_INDIRECT } else { GROUP_DIRECT }).collect());
    let pts = common::points(200, 22);
    let mut r = Rng(23);
    let bsdfs: Vec<Bsdf> = pts
        .iter()
        .enumerate()
        .map(|(i, sp)| {
            let lobe = [Lobe::Dielectric, Lobe::Metal, Lobe::Glossy, Lobe::Phong, Lobe::Ward][i % 5];
            let m = material(&mut r, lobe);
            let wo = view(&mut r, sp.normal);
            Bsdf::new(&m, wo, sp.normal)
        })
        .collect();
    let k = 0.5f32;
    let prm = ShadingParams { vpl_max_material: k, ..ShadingParams::default() };
    let ind = prm.for_group(GROUP_INDIRECT);
    assert_eq!(prm.for_group(GROUP_DIRECT).max_material, f32::INFINITY);
    let mut refi = ReferenceIntegrator::new(lights.clone(), pts.clone(), prm)
        .with_materials(bsdfs.clone())
        .with_groups(groups.clone());
    run_with(&mut refi, 1 << 16, |b| vec![true; b.len()]);
    let mut clamped = 0;
    for (j, sp) in pts.iter().enumerate() {
        let mut want = [0.0f64; 3];
        for (l, &g) in lights.lights.iter().zip(groups.iter()) {
            if g != GROUP_INDIRECT {
                continue;
            }
            let (w, _d, gg) = geometry(l, sp.position, &ind);
            if gg <= 0.0 {
                continue;
            }
            let m = bsdfs[j].eval(w);
            for c in 0..3 {
                clamped += (m[c] > k) as usize;
                want[c] += l.intensity[c] as f64 * (m[c].min(k) * gg) as f64;
            }
        }
        for c in 0..3 {
            let got = refi.estimate().indirect[j][c] as f64;
            assert!(
                (got - want[c]).abs() <= 1e-4 * want[c].abs().max(1e-6),
                "point {j}: indirect {got} vs {}",
                want[c]
            );
        }
    }
    assert!(clamped > 100, "the test must exercise the clamp ({clamped} clamped terms)");
    let tree = Arc::new(LightTree::build_grouped(&lights, &groups, 5));
    let mut lc = LightcutIntegrator::new(lights.clone(), tree.clone(), pts.clone(), prm, 0.0, u32::MAX)
        .with_materials(bsdfs.clone());
    run_with(&mut lc, 1 << 16, |b| vec![true; b.len()]);
    for j in 0..pts.len() {
        for c in 0..3 {
            let (a, b) = (lc.estimate().indirect[j][c], refi.estimate().indirect[j][c]);
            assert!((a - b).abs() <= 1e-4 * b.abs().max(1e-6), "point {j}: lightcuts indirect {a} vs reference {b}");
        }
    }
    // Bounds: every indirect node against each of its lights.
    let mut checked = 0usize;
    for (j, sp) in pts.iter().enumerate() {
        let b = &bsdfs[j];
        for (ni, node) in tree.nodes.iter().enumerate() {
            if tree.group(node.rep) != GROUP_INDIRECT {
                continue;
            }
            let kind = lights.lights[node.rep as usize].kind;
            let bound = cluster_bound_bsdf(kind, &node.bbox, &node.cone, sp, b, &ind);
            let mut st = vec![ni as u32];
            while let Some(m) = st.pop() {
                let x = &tree.nodes[m as usize];
                if !x.is_leaf() {
                    st.push(x.left);
                    st.push(x.right);
                    continue;
                }
                let (w, _d, gg) = geometry(&lights.lights[x.rep as usize], sp.position, &ind);
                let mv = b.eval(w);
                for c in 0..3 {
                    let t = (mv[c].min(k) * gg.max(0.0)) as f64;
                    assert!(bound[c] >= t * (1.0 - 1e-5), "point {j} node {ni}: bound {} < clamped term {t}", bound[c]);
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 100_000, "{checked} cases");
}

/// BSDF sampling (issue 14): for random materials of every lobe (lobes at least a few
/// degrees wide, so that a quadrature resolves them), directions drawn by `sample_lobe` and
/// weighted by `lobe64 / lobe_pdf` integrate the lobe: their mean equals the lobe's
/// integral over the sphere by an equal-area midpoint rule, and where `lobe64` is nonzero
/// `lobe_pdf` is too (no direction the lobe reflects into is missed by the sampler).
#[test]
fn lobe_samples_integrate_the_lobe() {
    let mut r = Rng(99);
    for lobe in [Lobe::Dielectric, Lobe::Metal, Lobe::Glossy, Lobe::Phong, Lobe::Ward] {
        for case in 0..8 {
            let m = match material(&mut r, lobe) {
                Material::Principled(p) => {
                    Material::Principled(Principled { roughness: r.range(0.15, 1.0) as f32, ..p })
                }
                Material::Glossy { color, multiscatter, .. } => {
                    Material::Glossy { color, roughness: r.range(0.15, 1.0) as f32, multiscatter }
                }
                Material::Phong { kd, ks, .. } => Material::Phong { kd, ks, exponent: r.range(1.0, 150.0) as f32 },
                Material::Ward { kd, ks, .. } => Material::Ward { kd, ks, alpha: r.range(0.15, 0.8) as f32 },
                d => d,
            };
            let n = r.unit();
            let b = Bsdf::new(&m, view(&mut r, n), n);
            if !b.has_lobe() {
                continue;
            }
            // Monte Carlo over the sampler (stratified in u0).
            let k = 200_000;
            let mut mc = 0.0f64;
            for j in 0..k {
                let u = [(j as f64 + r.f()) / k as f64, r.f()];
                if let Some(w) = b.sample_lobe(u) {
                    let p = b.lobe_pdf(w);
                    assert!(p > 0.0, "{lobe:?} case {case}: a sampled direction has pdf 0");
                    mc += b.lobe64(w).iter().sum::<f64>() / p;
                }
            }
            mc /= k as f64;
            // Quadrature over the whole sphere (z, azimuth), equal-area cells.
            let (mz, mp) = (600usize, 1200usize);
            let mut q = 0.0f64;
            for a in 0..mz {
                let z = -1.0 + 2.0 * (a as f64 + 0.5) / mz as f64;
                let s = (1.0 - z * z).sqrt();
                for c in 0..mp {
                    let phi = std::f64::consts::TAU * (c as f64 + 0.5) / mp as f64;
                    let w = Vec3::new((s * phi.cos()) as f32, (s * phi.sin()) as f32, z as f32);
                    let f = b.lobe64(w).iter().sum::<f64>();
                    if f > 0.0 {
                        assert!(b.lobe_pdf(w) > 0.0, "{lobe:?} case {case}: lobe {f} where the pdf is 0");
                        q += f;
                    }
                }
            }
            q *= 4.0 * std::f64::consts::PI / (mz * mp) as f64;
            assert!((mc - q).abs() <= 0.01 * q + 1e-6, "{lobe:?} case {case}: sampled {mc} vs quadrature {q} ({m:?})");
        }
    }
}
