//! Property tests of the error bounds against ground truth: for random clusters in
//! random scenes at scales 1e-4 .. 1e5, every bound must be >= the true maximum of
//! the term it bounds, evaluated with the very code the integrators use
//! (`shading::geometry`), over every light of the cluster and over dense samples of
//! lights moved anywhere inside the cluster's box (what the bound promises).

mod common;

use common::{point_in, Rng};
use lightcuts_core::bounds::{cluster_bound, geometric_bound_omni, geometric_bound_oriented, material_bound_diffuse};
use lightcuts_core::geometry::{cos_bound_box, Aabb, Cone};
use lightcuts_core::lights::{LightKind, PointLight, Spot};
use lightcuts_core::shading::{geometry, unshadowed_term, ShadingParams, ShadingPoint, INV_PI};
use lightcuts_core::vec3::Vec3;

const CASES: usize = 100_000;
/// Dense samples per case (lights moved to random points and corners of the box).
const SAMPLES: usize = 12;

struct Case {
    lights: Vec<PointLight>,
    bbox: Aabb,
    cone: Cone,
    sp: ShadingPoint,
    params: ShadingParams,
}

/// A random cluster of one kind with its box and cone built by the tree's unions.
fn case(r: &mut Rng, kind: LightKind, spots: bool) -> Case {
    let scale = 10f64.powf(r.range(-4.0, 5.0));
    let center = r.vec(scale * 10.0);
    let spread = match r.below(6) {
        0 => 0.0, // co-located lights / zero-size box
        _ => scale * 10f64.powf(r.range(-3.0, 0.5)),
    };
    let k = if r.chance(0.2) { 1 } else { 1 + r.below(8) };
    let axis = r.normal();
    let angle = match r.below(5) {
        0 => 0.0,
        1 => std::f64::consts::PI, // anything, incl. opposite axes
        _ => r.range(0.0, 1.5),
    };
    let mut lights: Vec<PointLight> = Vec::with_capacity(k);
    for j in 0..k {
        let position = if kind == LightKind::Directional {
            r.in_cone(axis, angle)
        } else {
            Vec3::new(
                (center.x as f64 + spread * r.range(-1.0, 1.0)) as f32,
                (center.y as f64 + spread * r.range(-1.0, 1.0)) as f32,
                (center.z as f64 + spread * r.range(-1.0, 1.0)) as f32,
            )
        };
        let normal = if j == 1 && r.chance(0.3) { -lights[0].normal } else { r.in_cone(axis, angle) };
        let spot = if spots {
            Spot {
                cos_half: match r.below(6) {
                    0 => 1.0,
                    1 => -1.0,
                    2 => r.range(0.999, 1.0) as f32,
                    _ => r.range(-1.0, 1.0) as f32,
                },
                smooth_inv: if r.chance(0.5) { f32::INFINITY } else { 10f64.powf(r.range(-1.0, 3.0)) as f32 },
            }
        } else {
            Spot::NONE
        };
        lights.push(PointLight {
            kind,
            position,
            normal,
            intensity: [1.0; 3],
            spot,
            cast_shadow: true,
            touching: false,
        });
    }
    let leaf_cone = |l: &PointLight| match kind {
        LightKind::Oriented => Cone::direction(l.normal),
        LightKind::Omni if l.spot.is_spot() => Cone::spot(l.normal, l.spot.cos_half),
        _ => Cone::FULL,
    };
    let mut bbox = Aabb::point(lights[0].position);
    let mut cone = leaf_cone(&lights[0]);
    for l in &lights[1..] {
        bbox = bbox.grow(l.position);
        cone = if r.chance(0.5) { cone.union(leaf_cone(l)) } else { leaf_cone(l).union(cone) };
    }
    // Shading point: far, near, inside the box, or exactly on a light.
    let position = match r.below(8) {
        0 => point_in(r, &bbox),
        1 => lights[r.below(k)].position,
        2 => {
            let l = lights[0].position;
            l + r.unit() * (scale * 10f64.powf(r.range(-6.0, -2.0))) as f32
        }
        _ => center + r.unit() * (scale * 10f64.powf(r.range(-2.0, 1.5))) as f32,
    };
    let normal = match r.below(4) {
        0 => {
            // Grazing: perpendicular to the direction towards the cluster.
            let d = (center - position).normalized();
            let n = d.cross(r.unit()).normalized();
            if n == Vec3::ZERO {
                Vec3::new(0.0, 0.0, 1.0)
            } else {
                n
            }
        }
        _ => r.normal(),
    };
    let sp = ShadingPoint::new(position, normal, normal, [1.0; 3]);
    let md = if r.chance(0.5) { 1e-4 } else { (scale * 10f64.powf(r.range(-7.0, -1.0))) as f32 };
    let params = ShadingParams { min_distance: md.max(f32::MIN_POSITIVE * 1e10), ..ShadingParams::default() };
    Case { lights, bbox, cone, sp, params }
}

/// Every light of the cluster plus `SAMPLES` copies moved to random points of the box.
fn members(r: &mut Rng, c: &Case) -> Vec<PointLight> {
    let mut v = c.lights.clone();
    for _ in 0..SAMPLES {
        let mut l = c.lights[r.below(c.lights.len())];
        l.position = point_in(r, &c.bbox);
        if l.kind == LightKind::Directional {
            l.position = l.position.normalized();
            if l.position == Vec3::ZERO {
                continue;
            }
        }
        v.push(l);
    }
    v
}

fn check(name: &str, bound: f64, truth: f32, c: &Case) {
    assert!(!bound.is_nan() && bound >= 0.0, "{name}: bound {bound}");
    assert!(
        bound >= truth as f64,
        "{name}: bound {bound:e} < true {truth:e}\n p={:?} n={:?} box={:?} cone={:?} md={}",
        c.sp.position,
        c.sp.normal,
        c.bbox,
        c.cone,
        c.params.min_distance
    );
}

/// A G bound against the G of sampled members of the cluster.
fn check_g(r: &mut Rng, c: &Case, name: &str, b: f64) {
    for l in members(r, c) {
        let (_, _, g) = geometry(&l, c.sp.position, &c.params);
        check(name, b, g, c);
    }
}

/// The cluster's `M G` bound against each of its lights.
fn check_mg(c: &Case, kind: LightKind, name: &str) {
    let cb = cluster_bound(kind, &c.bbox, &c.cone, &c.sp, &c.params);
    for l in &c.lights {
        check(name, cb, mg(l, c), c);
    }
}

#[test]
fn omni_geometric_bound_is_conservative() {
    let mut r = Rng(1);
    for _ in 0..CASES {
        let c = case(&mut r, LightKind::Omni, false);
        check_g(&mut r, &c, "omni G", geometric_bound_omni(&c.bbox, &Cone::FULL, c.sp.position, &c.params));
    }
}

#[test]
fn spot_bound_is_conservative() {
    let mut r = Rng(2);
    let mut zero = 0;
    for _ in 0..CASES {
        let c = case(&mut r, LightKind::Omni, true);
        let b = geometric_bound_omni(&c.bbox, &c.cone, c.sp.position, &c.params);
        zero += (b == 0.0) as usize;
        check_g(&mut r, &c, "spot G", b);
        check_mg(&c, LightKind::Omni, "spot M*G");
    }
    // The spot term must also be useful: some clusters are provably dark.
    assert!(zero > CASES / 50, "spot bound never culls ({zero})");
}

#[test]
fn oriented_geometric_bound_is_conservative() {
    let mut r = Rng(3);
    for _ in 0..CASES {
        let c = case(&mut r, LightKind::Oriented, false);
        check_g(&mut r, &c, "oriented G", geometric_bound_oriented(&c.bbox, &c.cone, c.sp.position, &c.params));
        check_mg(&c, LightKind::Oriented, "oriented M*G");
    }
}

/// `M G` of one light exactly as the integrators compute it (diffuse, without albedo and I).
fn mg(l: &PointLight, c: &Case) -> f32 {
    unshadowed_term(l, &c.sp, None, &c.params).mg[0]
}

#[test]
fn directional_bound_is_conservative() {
    let mut r = Rng(4);
    for _ in 0..CASES {
        let c = case(&mut r, LightKind::Directional, false);
        let b = cluster_bound(LightKind::Directional, &c.bbox, &c.cone, &c.sp, &c.params);
        for l in members(&mut r, &c) {
            check("directional M*G", b, mg(&l, &c), &c);
        }
    }
}

#[test]
fn diffuse_material_bound_is_conservative() {
    let mut r = Rng(5);
    for _ in 0..CASES {
        let kind = if r.chance(0.5) { LightKind::Omni } else { LightKind::Oriented };
        let c = case(&mut r, kind, false);
        let b = material_bound_diffuse(c.sp.normal, &c.bbox, Some(c.sp.position));
        for l in members(&mut r, &c) {
            let (w, _, _) = geometry(&l, c.sp.position, &c.params);
            let m = c.sp.normal.dot(w).max(0.0) * INV_PI;
            check("diffuse M", b, m, &c);
        }
        check_mg(&c, c.lights[0].kind, "M*G");
    }
}

#[test]
fn cone_union_contains_both_cones() {
    let mut r = Rng(6);
    for _ in 0..CASES {
        let mk = |r: &mut Rng| {
            let a = r.normal();
            match r.below(4) {
                0 => (a, 0.0),
                _ => (a, r.range(0.0, 3.2)),
            }
        };
        let ((a, ha), (b, hb)) = (mk(&mut r), mk(&mut r));
        let b = if r.chance(0.1) { -a } else { b };
        let ca = Cone::new(a, (ha.cos()) as f32);
        let cb = Cone::new(b, (hb.cos()) as f32);
        let u = ca.union(cb);
        assert!(!u.cos_half.is_nan() && !u.axis.x.is_nan());
        for (cone, ax) in [(ca, a), (cb, b)] {
            for _ in 0..4 {
                let t = cone.half_angle() * r.f();
                let d = r.in_cone(ax, t);
                // In f64: an f32 dot near -1 loses ~3e-4 rad of angle.
                let f = |v: Vec3| [v.x as f64, v.y as f64, v.z as f64];
                let (ua, dd) = (f(u.axis), f(d));
                let l = (ua[0] * ua[0] + ua[1] * ua[1] + ua[2] * ua[2]).sqrt()
                    * (dd[0] * dd[0] + dd[1] * dd[1] + dd[2] * dd[2]).sqrt();
                let dot = (ua[0] * dd[0] + ua[1] * dd[1] + ua[2] * dd[2]) / l;
                let ang = dot.clamp(-1.0, 1.0).acos();
                assert!(u.is_full() || ang <= u.half_angle() + 1e-6, "{ca:?} u {cb:?} = {u:?}, d {d:?}");
            }
        }
    }
}

#[test]
fn cos_box_bound_edge_cases_are_finite_and_conservative() {
    let z = Vec3::new(0.0, 0.0, 1.0);
    // Zero-size box straight up, down, on the horizon, at the origin.
    assert!(cos_bound_box(z, z, z) >= 1.0);
    assert_eq!(cos_bound_box(z, -z, -z), 0.0);
    let h = Vec3::new(1.0, 0.0, 0.0);
    let c = cos_bound_box(z, h, h);
    assert!((0.0..1e-4).contains(&c));
    assert!(cos_bound_box(z, Vec3::ZERO, Vec3::ZERO) >= 1.0);
    assert!(cos_bound_box(-z, -z, -z) >= 1.0);
    // Zero axis: no direction has a positive cosine with it.
    assert_eq!(cos_bound_box(Vec3::ZERO, z, z), 0.0);
    // Huge and tiny boxes.
    for s in [1e-30f32, 1e-4, 1.0, 1e5, 1e30] {
        let b = cos_bound_box(z, Vec3::new(-s, -s, s), Vec3::new(s, s, 2.0 * s));
        assert!(b.is_finite() && b >= 1.0);
        let b = cos_bound_box(z, Vec3::new(s, s, s), Vec3::new(2.0 * s, 2.0 * s, 2.0 * s));
        // Max at the corner (s, s, 2s): 2 / sqrt(6).
        let want = 2.0 / 6f64.sqrt();
        assert!(b.is_finite() && b >= want && b < want * (1.0 + 1e-4), "{b}");
    }
}
