//! Tests of `shapes`: every sampler against ground truth. Distributions: samples binned on a
//! fine grid of directions against the bin's mass integrated from the `*_pdf` function (which
//! also checks that the pdf integrates to 1); solid angles against numerical integration and
//! closed forms; near-field irradiance against Lambert's formula for polygons; degenerate and
//! random input never gives NaN.

mod common;

use std::f64::consts::{PI, TAU};

use common::Rng;
use lightcuts_core::shapes::*;
use lightcuts_core::vec3::{DVec3, Vec3};

fn dv(v: Vec3) -> DVec3 {
    DVec3::from(v)
}

fn v(x: f64, y: f64, z: f64) -> Vec3 {
    Vec3::new(x as f32, y as f32, z as f32)
}

/// n x n jittered stratified points of the unit square.
fn stratified(n: usize, rng: &mut Rng) -> Vec<[f32; 2]> {
    let mut out = Vec::with_capacity(n * n);
    for i in 0..n {
        for j in 0..n {
            let a = ((i as f64 + rng.f()) / n as f64).min(1.0 - 1e-7) as f32;
            let b = ((j as f64 + rng.f()) / n as f64).min(1.0 - 1e-7) as f32;
            out.push([a, b]);
        }
    }
    out
}

fn frame(n: DVec3) -> (DVec3, DVec3) {
    let a = if n.x.abs() < 0.6 { DVec3::new(1.0, 0.0, 0.0) } else { DVec3::new(0.0, 1.0, 0.0) };
    let t = (a - n * a.dot(n)).normalized_recip();
    (t, n.cross(t))
}

/// Where the ray x + t d (t > 0) meets the plane through p with normal n.
fn hit_plane(x: DVec3, d: DVec3, p: DVec3, n: DVec3) -> Option<DVec3> {
    let t = (p - x).dot(n) / d.dot(n);
    (t > 0.0 && t.is_finite()).then(|| x + d * t)
}

/// Barycentrics of p (in the triangle's plane) for the triangle (a, b, c).
fn barycentrics(a: DVec3, b: DVec3, c: DVec3, p: DVec3) -> [f64; 3] {
    let (e1, e2, w) = (b - a, c - a, p - a);
    let (d11, d12, d22, w1, w2) = (e1.dot(e1), e1.dot(e2), e2.dot(e2), w.dot(e1), w.dot(e2));
    let det = d11 * d22 - d12 * d12;
    let b1 = (d22 * w1 - d12 * w2) / det;
    let b2 = (d11 * w2 - d12 * w1) / det;
    [1.0 - b1 - b2, b1, b2]
}

/// A sampler as a function of the unit square: a unit direction and its pdf, or None.
type DirSampler<'a> = Box<dyn Fn([f32; 2]) -> Option<(DVec3, f32)> + 'a>;

/// One sampler under test, seen as a distribution of directions from a point.
struct Dist<'a> {
    name: String,
    /// Unit axis and half-angle of a cone holding every direction the sampler can return.
    axis: DVec3,
    theta_max: f64,
    /// A sample: its direction (unit) and pdf, or None.
    sample: DirSampler<'a>,
    /// The pdf of a unit direction (0 where the sampler never goes).
    pdf: Box<dyn Fn(DVec3) -> f64 + 'a>,
}

/// Samples binned by (1 - cos theta, phi) around the axis against each bin's mass from the
/// pdf (midpoint quadrature, finer where the shape's edge crosses). Checks every bin within
/// 5 sigma (+2% of the bin for the quadrature of the edge), the total mass against the fraction of
/// samples returned (1 but for the near-field ellipse), and that no sample leaves the grid.
fn check_distribution(d: &Dist, seed: u64) {
    const NT: usize = 16;
    const NP: usize = 32;
    const Q: usize = 16;
    let (axis, theta_max) = (d.axis, d.theta_max);
    let h_max = 1.0 - theta_max.min(PI).cos();
    // The azimuths start 0.7 rad off the frame's tangent, so that no straight edge through
    // the axis (x above an edge) runs along a bin boundary, leaving slivers the quadrature misses.
    let (t0, b0) = frame(axis);
    let (t, b) = (t0 * 0.7f64.cos() + b0 * 0.7f64.sin(), b0 * 0.7f64.cos() - t0 * 0.7f64.sin());
    let dir = |h: f64, phi: f64| {
        let s = (h * (2.0 - h)).max(0.0).sqrt();
        axis * (1.0 - h) + (t * phi.cos() + b * phi.sin()) * s
    };
    // Midpoint quadrature of each bin; bins the shape's edge crosses (values not all equal,
    // or a neighbour's not) and the wedges at the apex again on a 4x finer grid.
    let (dh, dp) = (h_max / NT as f64, TAU / NP as f64);
    let bin_mass = |i: usize, j: usize, q: usize| {
        let mut m = 0.0;
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for a in 0..q {
            for c in 0..q {
                let h = (i as f64 + (a as f64 + 0.5) / q as f64) * dh;
                let phi = (j as f64 + (c as f64 + 0.5) / q as f64) * dp;
                let p = (d.pdf)(dir(h, phi));
                (lo, hi) = (lo.min(p), hi.max(p));
                m += p;
            }
        }
        (m * dh * dp / (q * q) as f64, lo, hi)
    };
    let coarse: Vec<(f64, f64, f64)> = (0..NT * NP).map(|k| bin_mass(k / NP, k % NP, Q)).collect();
    let expected: Vec<f64> = (0..NT * NP)
        .map(|k| {
            let (i, j) = (k / NP, k % NP);
            let near = [(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1)].iter().any(|&(di, dj): &(i64, i64)| {
                let ii = i as i64 + di;
                let jj = (j as i64 + dj).rem_euclid(NP as i64) as usize;
                (0..NT as i64).contains(&ii) && {
                    let (_, lo, hi) = coarse[ii as usize * NP + jj];
                    lo != hi
                }
            });
            if near || i == 0 {
                bin_mass(i, j, 4 * Q).0
            } else {
                coarse[k].0
            }
        })
        .collect();
    let mut rng = Rng(seed);
    let us = stratified(384, &mut rng);
    let n = us.len() as f64;
    let mut counts = vec![0.0f64; NT * NP];
    let (mut got, mut outside) = (0usize, 0usize);
    for u in &us {
        let Some((w, _)) = (d.sample)(*u) else { continue };
        got += 1;
        let h = 0.5 * (w - axis).length_squared();
        let phi = w.dot(b).atan2(w.dot(t)).rem_euclid(TAU);
        let i = (h / dh) as usize;
        let j = ((phi / dp) as usize).min(NP - 1);
        if i >= NT {
            outside += 1;
        } else {
            counts[i * NP + j] += 1.0;
            if expected[i * NP + j] == 0.0 && std::env::var("DBG").is_ok() {
                println!(
                    "DBG {} bin {} h {h} phi {phi} w {w:?} pdf(w) {} axis {:?} hmax {h_max}",
                    d.name,
                    i * NP + j,
                    (d.pdf)(w),
                    d.axis
                );
            }
        }
    }
    assert_eq!(outside, 0, "{}: samples outside the cone of the shape", d.name);
    let total: f64 = expected.iter().sum();
    let frac = got as f64 / n;
    assert!(
        (total - frac).abs() < 0.01 * frac + 1e-3,
        "{}: pdf integrates to {total}, samples returned {frac}",
        d.name
    );
    let mut worst = 0.0f64;
    for k in 0..NT * NP {
        let e = expected[k] * n;
        let dev = (counts[k] - e).abs() / (5.0 * e.sqrt() + 0.02 * e + 5.0);
        worst = worst.max(dev);
        assert!(dev <= 1.0, "{}: bin {k}: {} samples, expected {e:.1} (total mass {total})", d.name, counts[k]);
    }
    println!("{}: mass {total:.5}, returned {frac:.5}, worst bin at {worst:.2} of its tolerance", d.name);
}

/// Checks common to every sampler: the point is finite, the pdf positive and finite and
/// equal (bitwise) to `pdf_at(point)`, the point on the shape (`on_shape`).
fn check_samples(
    name: &str, us: &[[f32; 2]], sample: impl Fn([f32; 2]) -> Option<ShapeSample>, pdf_at: impl Fn(Vec3) -> f32,
    on_shape: impl Fn(Vec3) -> bool,
) -> usize {
    let mut got = 0;
    for u in us {
        let Some(s) = sample(*u) else { continue };
        got += 1;
        assert!(s.point.is_finite() && s.pdf.is_finite() && s.pdf > 0.0, "{name}: {s:?} for {u:?}");
        assert_eq!(pdf_at(s.point), s.pdf, "{name}: pdf of the sampled point {:?} (u {u:?})", s.point);
        assert!(on_shape(s.point), "{name}: {:?} is not on the shape (u {u:?})", s.point);
    }
    got
}

struct Tri {
    a: Vec3,
    b: Vec3,
    c: Vec3,
}

impl Tri {
    fn on(&self, p: Vec3, tol: f64) -> bool {
        let (a, b, c) = (dv(self.a), dv(self.b), dv(self.c));
        let n = (b - a).cross(c - a).normalized_recip();
        let size = (b - a).length().max((c - a).length());
        let off = (dv(p) - a).dot(n).abs();
        let bc = barycentrics(a, b, c, dv(p));
        off <= tol * size && bc.iter().all(|&x| x >= -tol && x <= 1.0 + tol)
    }
    fn hit(&self, x: DVec3, d: DVec3) -> Option<DVec3> {
        let (a, b, c) = (dv(self.a), dv(self.b), dv(self.c));
        let p = hit_plane(x, d, a, (b - a).cross(c - a))?;
        barycentrics(a, b, c, p).iter().all(|&t| t >= 0.0).then_some(p)
    }
    fn cone(&self, x: DVec3) -> (DVec3, f64) {
        let (a, b, c) = (dv(self.a), dv(self.b), dv(self.c));
        let mut inner = grid(a, b - a, c - a, true);
        let n = (b - a).cross(c - a).normalized_recip();
        let foot = x - n * (x - a).dot(n);
        if barycentrics(a, b, c, foot).iter().all(|&t| t >= 0.0) {
            inner.push(foot);
        }
        cone_of(x, &polygon_boundary(&[a, b, c]), &inner)
    }
    /// The triangle moved by -x (and x to the origin).
    fn from(&self, x: Vec3) -> Tri {
        Tri { a: self.a - x, b: self.b - x, c: self.c - x }
    }
}

/// 256 points along each edge of a polygon.
fn polygon_boundary(verts: &[DVec3]) -> Vec<DVec3> {
    let mut out = Vec::new();
    for i in 0..verts.len() {
        let (p, q) = (verts[i], verts[(i + 1) % verts.len()]);
        out.extend((0..256).map(|k| p + (q - p) * (k as f64 / 256.0)));
    }
    out
}

/// A cone holding the directions from x to every boundary point, widened by 2% and 1e-3 rad
/// for the arcs between them. Its axis is the direction to the deepest of the `interior`
/// points (farthest in angle from the outline), so that no edge passes near the apex of the
/// bins, where their wedges are too thin for the quadrature of `check_distribution`. The
/// callers add the foot of x on the shape's plane when it lies in the shape: seen from close,
/// every grid point is near the horizon.
fn cone_of(x: DVec3, boundary: &[DVec3], interior: &[DVec3]) -> (DVec3, f64) {
    let edge: Vec<DVec3> = boundary.iter().map(|&p| (p - x).normalized_recip()).collect();
    let angle = |a: DVec3, b: DVec3| a.cross(b).length().atan2(a.dot(b));
    let depth = |a: DVec3| edge.iter().map(|&e| angle(a, e)).fold(f64::INFINITY, f64::min);
    let axis = interior
        .iter()
        .map(|&p| (p - x).normalized_recip())
        .max_by(|&a, &b| depth(a).total_cmp(&depth(b)))
        .expect("interior points");
    let th = edge.iter().map(|&e| angle(axis, e)).fold(0.0, f64::max);
    (axis, (th * 1.02 + 1e-3).min(PI))
}

/// Points of the parallelogram (or, with `triangle`, the triangle) o + s e1 + t e2 on a grid.
fn grid(o: DVec3, e1: DVec3, e2: DVec3, triangle: bool) -> Vec<DVec3> {
    let mut out = Vec::new();
    for i in 0..24 {
        for j in 0..24 {
            let (s, t) = ((i as f64 + 0.5) / 24.0, (j as f64 + 0.5) / 24.0);
            if !triangle || s + t < 1.0 {
                out.push(o + e1 * s + e2 * t);
            }
        }
    }
    out
}

/// The two triangle samplers seen from x. The directions of the distribution tests are taken
/// from x at the origin: a point returned in f32 carries ~6e-8 of its coordinates, which seen
/// from 1e-3 away would blur the directions more than the test resolves.
fn triangle_dists<'a>(x: Vec3, t: &'a Tri, label: &str) -> Vec<Dist<'a>> {
    let xd = dv(x);
    let (axis, theta_max) = t.cone(xd);
    let to_dir = move |p: Vec3| (dv(p) - xd).normalized_recip();
    let pdf_sph = move |w: DVec3| t.hit(xd, w).map_or(0.0, |_| 1.0 / triangle_solid_angle(x, t.a, t.b, t.c) as f64);
    let pdf_mixed = move |w: DVec3| t.hit(xd, w).map_or(0.0, |p| triangle_pdf(x, t.a, t.b, t.c, p.to_f32()) as f64);
    vec![
        Dist {
            name: format!("spherical triangle {label}"),
            axis,
            theta_max,
            sample: Box::new(move |u| sample_spherical_triangle(x, t.a, t.b, t.c, u).map(|s| (to_dir(s.point), s.pdf))),
            pdf: Box::new(pdf_sph),
        },
        Dist {
            name: format!("triangle {label}"),
            axis,
            theta_max,
            sample: Box::new(move |u| sample_triangle(x, t.a, t.b, t.c, u).map(|s| (to_dir(s.point), s.pdf))),
            pdf: Box::new(pdf_mixed),
        },
    ]
}

fn unit_triangle() -> Tri {
    Tri { a: v(0.0, 0.0, 0.0), b: v(1.0, 0.0, 0.0), c: v(0.3, 0.9, 0.0) }
}

/// Shading points over the unit triangle (above its centroid, an edge and a vertex, beside
/// it, far) at heights from 1 to 1e-6 of its size.
fn triangle_points() -> Vec<(Vec3, String)> {
    let mut out = Vec::new();
    for &h in &[1.0, 0.1, 1e-3, 1e-6] {
        out.push((v(0.433, 0.3, h), format!("above centroid at {h}")));
        out.push((v(0.5, 0.0, h), format!("above edge at {h}")));
        out.push((v(0.3, 0.9, h), format!("above vertex at {h}")));
        out.push((v(-0.2, 0.4, h), format!("beside at {h}")));
    }
    out.push((v(0.433, 0.3, -0.01), "below (back side)".into()));
    out.push((v(0.5, 4.0, 6.0), "far".into()));
    out.push((v(20.0, 30.0, 60.0), "very far (area sampling)".into()));
    out
}

/// Within 1e-3 of a shape's plane, its edges (seen at grazing angles or passing under x)
/// leave slivers of directions thinner than the bins of `check_distribution` resolve: those
/// points are covered by `check_near_shares` (an exact partition around the foot point),
/// `check_samples` and the irradiance tests instead.
fn too_close_for_bins(label: &str) -> bool {
    label.contains("at 0.001") || label.contains("at 0.000001")
}

#[test]
fn triangle_samples_follow_their_pdf() {
    let t = unit_triangle();
    for (k, (x, label)) in triangle_points().into_iter().enumerate() {
        if too_close_for_bins(&label) {
            continue;
        }
        let moved = t.from(x);
        for d in triangle_dists(Vec3::ZERO, &moved, &label) {
            check_distribution(&d, 17 + k as u64);
        }
    }
}

#[test]
fn triangle_samples_lie_on_it_with_their_pdf() {
    let mut rng = Rng(5);
    let us = stratified(100, &mut rng);
    let mut tris = vec![unit_triangle()];
    for _ in 0..12 {
        let s = 10f64.powf(rng.range(-3.0, 3.0));
        tris.push(Tri { a: rng.vec(s), b: rng.vec(s), c: rng.vec(s) });
    }
    for (i, t) in tris.iter().enumerate() {
        let size = (dv(t.b) - dv(t.a)).length();
        let mut xs: Vec<Vec3> = triangle_points().into_iter().map(|(x, _)| x).collect();
        if i > 0 {
            xs = (0..8).map(|_| (dv(rng.vec(3.0 * size)) + dv(t.a)).to_f32()).collect();
        }
        for x in xs {
            let name = format!("triangle {i} from {x:?}");
            let n = check_samples(
                &name,
                &us,
                |u| sample_triangle(x, t.a, t.b, t.c, u),
                |y| triangle_pdf(x, t.a, t.b, t.c, y),
                |y| t.on(y, 1e-4),
            );
            assert!(n as f64 >= 0.9999 * us.len() as f64, "{name}: only {n} samples");
            check_samples(
                &name,
                &us,
                |u| sample_spherical_triangle(x, t.a, t.b, t.c, u),
                |_| sample_spherical_triangle(x, t.a, t.b, t.c, u_any()).map_or(0.0, |s| s.pdf),
                |y| t.on(y, 1e-4),
            );
        }
    }
}

#[test]
fn triangle_solid_angle_against_integration() {
    // The solid angle as the integral of cos_y / d^2 over the area, on 600^2 sub-triangles.
    let mut rng = Rng(9);
    for _ in 0..12 {
        let t = Tri { a: rng.vec(1.0), b: rng.vec(1.0), c: rng.vec(1.0) };
        let x = rng.vec(2.0);
        let (a, b, c, xd) = (dv(t.a), dv(t.b), dv(t.c), dv(x));
        let n = (b - a).cross(c - a);
        let (area, nh) = (0.5 * n.length(), n.normalized_recip());
        if (xd - a).dot(nh).abs() < 0.1 {
            continue; // the quadrature needs x off the plane
        }
        let m = 600;
        let mut sum = 0.0;
        for i in 0..m {
            for j in 0..m - i {
                // The two sub-triangles of cell (i, j): centroids at (i + 1/3, j + 1/3), (i + 2/3, j + 2/3).
                for &(di, dj, ok) in &[(1.0 / 3.0, 1.0 / 3.0, true), (2.0 / 3.0, 2.0 / 3.0, j + 1 < m - i)] {
                    if !ok {
                        continue;
                    }
                    let (s, r) = ((i as f64 + di) / m as f64, (j as f64 + dj) / m as f64);
                    let p = a + (b - a) * s + (c - a) * r;
                    let w = p - xd;
                    sum += w.dot(nh).abs() / w.length().powi(3);
                }
            }
        }
        let numeric = sum * area / (m * m) as f64;
        let omega = triangle_solid_angle(x, t.a, t.b, t.c) as f64;
        assert!((omega - numeric).abs() <= 1e-4 * numeric, "solid angle {omega} against {numeric}");
    }
}

#[test]
fn rectangle_solid_angle_closed_form() {
    // Seen from height h above a corner, a x b subtends atan(a b / (h sqrt(a^2 + b^2 + h^2)));
    // any other point by adding and subtracting such rectangles.
    let corner = |a: f64, b: f64, h: f64| (a * b / (h * (a * a + b * b + h * h).sqrt())).atan();
    for &(px, py, h) in &[(0.3, 0.4, 1.0), (0.5, 0.5, 1e-3), (2.0, -1.0, 0.5), (0.1, 0.9, 1e-6), (-3.0, 5.0, 40.0)] {
        let (w, l) = (1.0, 2.0);
        // Signed sum over the four rectangles from the foot point (px, py) to the corners.
        let part = |a: f64, b: f64| corner(a.abs(), b.abs(), h) * (a.signum() * b.signum());
        let exact = part(w - px, l - py) - part(-px, l - py) - part(w - px, -py) + part(-px, -py);
        for &z in &[h, -h] {
            let x = v(px, py, z);
            let (c, ex, ey) = (v(0.0, 0.0, 0.0), v(w, 0.0, 0.0), v(0.0, l, 0.0));
            let omega = rectangle_solid_angle(x, c, ex, ey) as f64;
            assert!((omega - exact).abs() <= 1e-6 * exact, "from {x:?}: {omega} against {exact}");
            if let Some(s) = sample_spherical_rectangle(x, c, ex, ey, [0.5, 0.5]) {
                let urena = 1.0 / s.pdf as f64;
                assert!((urena - exact).abs() <= 1e-5 * exact, "Urena's area {urena} against {exact}");
            }
        }
    }
}

struct Rect {
    c: Vec3,
    ex: Vec3,
    ey: Vec3,
}

impl Rect {
    fn st(&self, p: DVec3) -> (f64, f64, f64) {
        let (c, ex, ey) = (dv(self.c), dv(self.ex), dv(self.ey));
        let d = p - c;
        let off = d.dot(ex.cross(ey).normalized_recip());
        (d.dot(ex) / ex.length_squared(), d.dot(ey) / ey.length_squared(), off)
    }
    fn on(&self, p: Vec3, tol: f64) -> bool {
        let (s, t, off) = self.st(dv(p));
        let size = dv(self.ex).length().max(dv(self.ey).length());
        off.abs() <= tol * size && (-tol..=1.0 + tol).contains(&s) && (-tol..=1.0 + tol).contains(&t)
    }
    fn hit(&self, x: DVec3, d: DVec3) -> Option<DVec3> {
        let p = hit_plane(x, d, dv(self.c), dv(self.ex).cross(dv(self.ey)))?;
        let (s, t, _) = self.st(p);
        ((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t)).then_some(p)
    }
    fn corners(&self) -> [DVec3; 4] {
        let (c, ex, ey) = (dv(self.c), dv(self.ex), dv(self.ey));
        [c, c + ex, c + ex + ey, c + ey]
    }
}

fn tilted_rect() -> Rect {
    // 1 x 2, tilted, away from the origin.
    let ex = v(0.8, 0.6, 0.0);
    let ey = dv(v(-0.6, 0.8, 0.0)).cross(dv(ex)).cross(dv(ex)).normalized_recip() * -2.0;
    Rect { c: v(0.2, -0.1, 0.3), ex, ey: ey.to_f32() }
}

fn rect_points(r: &Rect) -> Vec<(Vec3, String)> {
    let (c, ex, ey) = (dv(r.c), dv(r.ex), dv(r.ey));
    let n = ex.cross(ey).normalized_recip();
    let mut out = Vec::new();
    for &h in &[1.0, 0.1, 1e-3, 1e-6] {
        for (s, t, what) in [(0.5, 0.5, "centre"), (0.0, 0.3, "edge"), (1.0, 1.0, "corner"), (1.4, 0.5, "beside")] {
            out.push(((c + ex * s + ey * t + n * h).to_f32(), format!("above {what} at {h}")));
        }
    }
    out.push(((c + ex * 0.5 + ey * 0.5 - n * 0.02).to_f32(), "back side".into()));
    out.push(((c + n * 5.0 + ex * 2.0).to_f32(), "far".into()));
    out.push(((c + n * 80.0 + ex * 30.0).to_f32(), "very far".into()));
    out
}

#[test]
fn rectangle_samples_follow_their_pdf() {
    let original = tilted_rect();
    for (k, (x0, label)) in rect_points(&original).into_iter().enumerate() {
        // x at the origin (see `triangle_dists`).
        let r = Rect { c: original.c - x0, ..original };
        let x = Vec3::ZERO;
        let xd = dv(x);
        let corners = r.corners();
        let mut inner = grid(corners[0], corners[1] - corners[0], corners[3] - corners[0], false);
        let n = dv(r.ex).cross(dv(r.ey)).normalized_recip();
        let foot = xd - n * (xd - corners[0]).dot(n);
        let (s, t, _) = r.st(foot);
        if (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t) {
            inner.push(foot);
        }
        let (axis, theta_max) = cone_of(xd, &polygon_boundary(&corners), &inner);
        let to_dir = move |p: Vec3| (dv(p) - xd).normalized_recip();
        let rr = &r;
        let dists = [
            Dist {
                name: format!("spherical rectangle {label}"),
                axis,
                theta_max,
                sample: Box::new(move |u| {
                    sample_spherical_rectangle(x, rr.c, rr.ex, rr.ey, u).map(|s| (to_dir(s.point), s.pdf))
                }),
                pdf: Box::new(move |w| {
                    rr.hit(xd, w).map_or(0.0, |_| 1.0 / rectangle_solid_angle(x, rr.c, rr.ex, rr.ey) as f64)
                }),
            },
            Dist {
                name: format!("rectangle {label}"),
                axis,
                theta_max,
                sample: Box::new(move |u| sample_rectangle(x, rr.c, rr.ex, rr.ey, u).map(|s| (to_dir(s.point), s.pdf))),
                pdf: Box::new(move |w| {
                    rr.hit(xd, w).map_or(0.0, |p| rectangle_pdf(x, rr.c, rr.ex, rr.ey, p.to_f32()) as f64)
                }),
            },
        ];
        for d in dists.iter().filter(|_| !too_close_for_bins(&label)) {
            check_distribution(d, 100 + k as u64);
        }
        let us = stratified(150, &mut Rng(k as u64));
        for (name, f) in [
            ("rectangle", &(|u| sample_rectangle(x, r.c, r.ex, r.ey, u)) as &dyn Fn([f32; 2]) -> Option<ShapeSample>),
            ("spherical rectangle", &|u| sample_spherical_rectangle(x, r.c, r.ex, r.ey, u)),
        ] {
            let pdf_at = |y: Vec3| {
                if name == "rectangle" {
                    rectangle_pdf(x, r.c, r.ex, r.ey, y)
                } else {
                    f(u_any()).map_or(0.0, |s| s.pdf)
                }
            };
            let n = check_samples(&format!("{name} {label}"), &us, f, pdf_at, |y| r.on(y, 1e-4));
            assert_eq!(n, us.len(), "{name} {label}: samples missing");
        }
    }
}

/// Any sample coordinate: the spherical samplers' pdf does not depend on it.
fn u_any() -> [f32; 2] {
    [0.25, 0.75]
}

/// Irradiance at x (unit normal n) from a Lambertian polygon of unit radiance (Lambert's
/// formula), after clipping the polygon to x's upper half-space (Sutherland-Hodgman):
/// E = 1/2 sum_i angle(v_i, v_i+1) n . normalize(v_i x v_i+1), v_i the unit vectors towards
/// the vertices, the sign taken so that E > 0.
fn lambert(x: DVec3, n: DVec3, verts: &[DVec3]) -> f64 {
    let side = |p: DVec3| (p - x).dot(n);
    let mut clipped = Vec::new();
    for i in 0..verts.len() {
        let (p, q) = (verts[i], verts[(i + 1) % verts.len()]);
        let (sp, sq) = (side(p), side(q));
        if sp >= 0.0 {
            clipped.push(p);
        }
        if (sp >= 0.0) != (sq >= 0.0) {
            clipped.push(p + (q - p) * (sp / (sp - sq)));
        }
    }
    let verts = &clipped;
    let mut e = 0.0;
    for i in 0..verts.len() {
        let (a, b) = ((verts[i] - x).normalized_recip(), (verts[(i + 1) % verts.len()] - x).normalized_recip());
        let c = a.cross(b);
        e += c.length().atan2(a.dot(b)) * n.dot(c.normalized_recip());
    }
    0.5 * e.abs()
}

/// Mean and standard error of `f` over the stratified samples (treated as independent: an
/// upper bound of the error of a stratified mean).
fn mean_se(vals: &[f64]) -> (f64, f64) {
    let n = vals.len() as f64;
    let m = vals.iter().sum::<f64>() / n;
    let var = vals.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

fn irradiance_estimate(x: Vec3, n: DVec3, us: &[[f32; 2]], f: impl Fn([f32; 2]) -> Option<ShapeSample>) -> (f64, f64) {
    let vals: Vec<f64> = us
        .iter()
        .map(|&u| {
            f(u).map_or(0.0, |s| {
                let w = (dv(s.point) - dv(x)).normalized_recip();
                w.dot(n).max(0.0) / s.pdf as f64
            })
        })
        .collect();
    mean_se(&vals)
}

#[test]
fn near_field_irradiance_matches_lambert() {
    let mut rng = Rng(77);
    let us = stratified(256, &mut rng);
    let t = unit_triangle();
    let r = Rect { c: v(0.0, 0.0, 0.0), ex: v(1.0, 0.0, 0.0), ey: v(0.0, 2.0, 0.0) };
    let tri_v = [dv(t.a), dv(t.b), dv(t.c)];
    for &h in &[0.3, 1e-3, 1e-5, 1e-6] {
        for &(px, py) in &[(0.43, 0.3), (0.5, 0.01), (0.31, 0.88)] {
            // The receiver faces the emitter (below it), straight or tilted.
            for n in [DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.2, -0.1, 1.0).normalized_recip()] {
                let x = v(px, py, -h);
                let exact = lambert(dv(x), n, &tri_v);
                let (m, se) = irradiance_estimate(x, n, &us, |u| sample_triangle(x, t.a, t.b, t.c, u));
                assert!(
                    (m - exact).abs() <= 4.0 * se + 1e-6 * exact,
                    "triangle h={h} at ({px},{py}): {m} +- {se} vs {exact}"
                );
                let (ms, ses) = irradiance_estimate(x, n, &us, |u| sample_spherical_triangle(x, t.a, t.b, t.c, u));
                assert!((ms - exact).abs() <= 4.0 * ses + 1e-6 * exact, "spherical h={h}: {ms} +- {ses} vs {exact}");
                // Solid-angle sampling keeps the near-field estimate smooth: relative error of
                // one sample at most about the variation of the cosine.
                assert!(se / exact < 0.01, "triangle h={h}: relative standard error {}", se / exact);

                let exact = lambert(dv(x), n, &r.corners());
                let (m, se) = irradiance_estimate(x, n, &us, |u| sample_rectangle(x, r.c, r.ex, r.ey, u));
                assert!((m - exact).abs() <= 4.0 * se + 1e-6 * exact, "rectangle h={h}: {m} +- {se} vs {exact}");
                assert!(se / exact < 0.01, "rectangle h={h}: relative standard error {}", se / exact);
                println!("h {h:e} ({px},{py}): triangle E {exact:.6} rel se {:.2e}", se / exact);
            }
        }
    }
}

/// Fractions of spherical samples from x = p + h n (p on the shape, on its boundary or at a
/// vertex; n its normal) against exact shares of the solid angle: the sectors of the
/// triangles from p to the outline's vertices and edge midpoints, and the disks of radius h,
/// 3h and 10h around p (the part of a disk of radius r inside the shape's angle `a` at p
/// subtends a (1 - h / sqrt(h^2 + r^2)) from h above its centre, while r stays closer to p
/// than the edges not through it).
fn check_near_shares(
    name: &str, outline: &[DVec3], p: DVec3, h: f64, sample: impl Fn([f32; 2]) -> Option<ShapeSample>,
) {
    let n = (outline[1] - outline[0]).cross(outline[2] - outline[0]).normalized_recip();
    let x = p + n * h;
    let mut pts = Vec::new();
    for i in 0..outline.len() {
        pts.push(outline[i]);
        pts.push((outline[i] + outline[(i + 1) % outline.len()]) * 0.5);
    }
    // The sectors with an angle at p (p on an edge or at a vertex makes some degenerate).
    let sectors: Vec<(DVec3, DVec3)> = (0..pts.len())
        .map(|i| (pts[i] - p, pts[(i + 1) % pts.len()] - p))
        .filter(|(a, b)| a.cross(*b).dot(n) > 1e-9 * a.length() * b.length())
        .collect();
    let sector_omega = |(a, b): (DVec3, DVec3)| {
        triangle_solid_angle(x.to_f32(), p.to_f32(), (p + a).to_f32(), (p + b).to_f32()) as f64
    };
    let omega: f64 = sectors.iter().map(|&s| sector_omega(s)).sum();
    let angle_at_p: f64 = sectors.iter().map(|(a, b)| a.cross(*b).length().atan2(a.dot(*b))).sum();
    let us = stratified(300, &mut Rng(3));
    let mut counts = vec![0usize; sectors.len()];
    let radii = [h, 3.0 * h, 10.0 * h];
    let mut within = [0usize; 3];
    for &u in &us {
        let q = dv(sample(u).unwrap_or_else(|| panic!("{name}: no sample at {h}")).point);
        let w = q - p;
        let k = sectors.iter().position(|(a, b)| a.cross(w).dot(n) >= 0.0 && w.cross(*b).dot(n) >= 0.0);
        counts[k.unwrap_or_else(|| panic!("{name}: {q:?} in no sector"))] += 1;
        for (r, c) in radii.iter().zip(within.iter_mut()) {
            *c += (w.length() < *r) as usize;
        }
    }
    let nn = us.len() as f64;
    let check = |what: String, count: usize, share: f64| {
        let frac = count as f64 / nn;
        let sigma = (share * (1.0 - share) / nn).sqrt();
        assert!((frac - share).abs() < 5.0 * sigma + 1e-4, "{name} at h {h}: {what}: {frac} against {share}");
    };
    for (k, &sec) in sectors.iter().enumerate() {
        check(format!("sector {k}"), counts[k], sector_omega(sec) / omega);
    }
    for (r, c) in radii.iter().zip(within) {
        check(format!("disk of radius {r:e}"), c, angle_at_p * (1.0 - h / h.hypot(*r)) / omega);
    }
    println!("{name} at h {h:e}: solid angle {omega:.6}, sectors {counts:?}, within h, 3h, 10h {within:?}");
}

#[test]
fn near_field_samples_have_their_exact_shares() {
    // Solid-angle sampling (as `sample_triangle` and `sample_rectangle` choose it up to 2 pi -
    // 1e-6 sr) from heights 1e-3 down to 1e-7 of the size over the inside, an edge, a vertex:
    // over the inside at 1e-7 the shape fills all but ~1e-6 sr of the hemisphere and the
    // spherical triangle's angles are within 1e-6 of pi. The foot point at the origin: the
    // samples land within ~10 h of it, and f32 points elsewhere would carry ~3e-8 of rounding,
    // a third of h = 1e-7.
    for &h in &[1e-3, 1e-4, 1e-6, 1e-7] {
        for p in [v(0.41, 0.33, 0.0), v(0.5, 0.02, 0.0), v(0.5, 0.0, 0.0), v(1.0, 0.0, 0.0)] {
            let t = unit_triangle().from(p);
            let r = Rect { c: -p, ex: v(1.0, 0.0, 0.0), ey: v(0.0, 2.0, 0.0) };
            let x = v(0.0, 0.0, h);
            let h = x.z as f64; // as rounded
            let tri = [dv(t.a), dv(t.b), dv(t.c)];
            let name = format!("triangle over {p:?}");
            check_near_shares(&name, &tri, DVec3::ZERO, h, |u| sample_triangle(x, t.a, t.b, t.c, u));
            let name = format!("rectangle over {p:?}");
            check_near_shares(&name, &r.corners(), DVec3::ZERO, h, |u| sample_rectangle(x, r.c, r.ex, r.ey, u));
        }
    }
}

#[test]
fn near_field_disk_samples_have_their_exact_shares() {
    // A unit disk seen from h on its axis: it subtends 2 pi (1 - h / sqrt(1 + h^2)); close by,
    // `sample_ellipse` samples its bounding square by solid angle (pdf 1 / S) and drops the
    // misses, so the fraction returned is the disk's solid angle over S, each of 8 equal
    // sectors an eighth of it, and the disk of radius r around the centre 2 pi (1 - h /
    // sqrt(h^2 + r^2)) / S.
    let (c, ax, ay) = (Vec3::ZERO, v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0));
    let us = stratified(300, &mut Rng(21));
    let nn = us.len() as f64;
    for &h in &[0.5, 1e-3, 1e-6] {
        let x = v(0.0, 0.0, h);
        let h = x.z as f64;
        let s = 1.0 / sample_ellipse(x, c, ax, ay, [0.5, 0.5]).expect("the centre").pdf as f64;
        let disk = |r: f64| TAU * (1.0 - h / h.hypot(r));
        let (mut got, mut sectors, mut within) = (0usize, [0usize; 8], [0usize; 3]);
        let radii = [h, 3.0 * h, 10.0 * h].map(|r| r.min(0.9));
        for &u in &us {
            let Some(smp) = sample_ellipse(x, c, ax, ay, u) else { continue };
            got += 1;
            let q = dv(smp.point);
            sectors[((q.y.atan2(q.x).rem_euclid(TAU) / TAU * 8.0) as usize).min(7)] += 1;
            for (r, k) in radii.iter().zip(within.iter_mut()) {
                *k += (q.x.hypot(q.y) < *r) as usize;
            }
        }
        let check = |what: &str, count: usize, share: f64| {
            let frac = count as f64 / nn;
            let sigma = (share * (1.0 - share) / nn).sqrt();
            assert!((frac - share).abs() < 5.0 * sigma + 1e-4, "disk at h {h}: {what}: {frac} against {share}");
        };
        check("returned", got, disk(1.0) / s);
        for (k, &n) in sectors.iter().enumerate() {
            check(&format!("sector {k}"), n, disk(1.0) / (8.0 * s));
        }
        for (r, k) in radii.iter().zip(within) {
            check(&format!("radius {r:e}"), k, disk(*r) / s);
        }
        println!("disk at h {h:e}: returned {got} of {nn}, sectors {sectors:?}, within h, 3h, 10h {within:?}");
    }
}

#[test]
fn ellipse_samples_follow_their_pdf() {
    let center0 = v(0.1, 0.2, 0.3);
    let ax = v(0.6, 0.8, 0.0) * 1.5;
    let ay = dv(v(0.0, 0.0, 1.0)).cross(dv(ax)).normalized_recip().to_f32() * 0.5;
    let (c0, axd, ayd) = (dv(center0), dv(ax), dv(ay));
    let n = axd.cross(ayd).normalized_recip();
    let mut xs = vec![];
    for &h in &[3.0, 0.5, 1e-3, 1e-6] {
        xs.push(((c0 + n * h).to_f32(), format!("above centre at {h}")));
        xs.push(((c0 + axd * 0.99 + n * h).to_f32(), format!("above rim at {h}")));
    }
    // Beside it and below its plane (closer: see `too_close_for_bins`).
    xs.push(((c0 + axd * 1.3 - n * 0.5).to_f32(), "beside, below, at 0.5".to_string()));
    xs.push(((c0 + n * 20.0 + axd * 3.0).to_f32(), "far".into()));
    for (k, (x0, label)) in xs.into_iter().enumerate() {
        // x at the origin (see `triangle_dists`).
        let center = center0 - x0;
        let (x, cd) = (Vec3::ZERO, dv(center0 - x0));
        let xd = dv(x);
        let rim: Vec<DVec3> = (0..1024)
            .map(|i| cd + axd * (i as f64 * TAU / 1024.0).cos() + ayd * (i as f64 * TAU / 1024.0).sin())
            .collect();
        let mut inner: Vec<DVec3> = grid(DVec3::ZERO, DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 1.0, 0.0), false)
            .into_iter()
            .map(|q| (q.x * 2.0 - 1.0, q.y * 2.0 - 1.0))
            .filter(|&(a, b)| a * a + b * b < 1.0)
            .map(|(a, b)| cd + axd * a + ayd * b)
            .collect();
        let foot = xd - n * (xd - cd).dot(n);
        let q = foot - cd;
        if (q.dot(axd) / axd.length_squared()).powi(2) + (q.dot(ayd) / ayd.length_squared()).powi(2) < 1.0 {
            inner.push(foot);
        }
        let (axis, theta_max) = cone_of(xd, &rim, &inner);
        let d = Dist {
            name: format!("ellipse {label}"),
            axis,
            theta_max,
            sample: Box::new(move |u| {
                sample_ellipse(x, center, ax, ay, u).map(|s| ((dv(s.point) - xd).normalized_recip(), s.pdf))
            }),
            pdf: Box::new(move |w| {
                hit_plane(xd, w, cd, n).map_or(0.0, |p| ellipse_pdf(x, center, ax, ay, p.to_f32()) as f64)
            }),
        };
        if !too_close_for_bins(&label) {
            check_distribution(&d, 300 + k as u64);
        }
        let us = stratified(150, &mut Rng(k as u64));
        let on = |y: Vec3| {
            let q = dv(y) - cd;
            let (s, t) = (q.dot(axd) / axd.length_squared(), q.dot(ayd) / ayd.length_squared());
            q.dot(n).abs() < 1e-5 && s * s + t * t <= 1.0 + 1e-5
        };
        check_samples(
            &d.name,
            &us,
            |u| sample_ellipse(x, center, ax, ay, u),
            |y| ellipse_pdf(x, center, ax, ay, y),
            on,
        );
    }
}

#[test]
fn disk_near_field_irradiance() {
    // On the axis of a disk of radius R at height h: E = pi R^2 / (R^2 + h^2) (unit radiance).
    let us = stratified(256, &mut Rng(8));
    let (center, ax, ay) = (v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0));
    for &h in &[2.0, 0.1, 1e-3, 1e-5] {
        let x = v(0.0, 0.0, -h);
        let n = DVec3::new(0.0, 0.0, 1.0);
        let exact = PI / (1.0 + h * h);
        let (m, se) = irradiance_estimate(x, n, &us, |u| sample_ellipse(x, center, ax, ay, u));
        println!("disk h {h:e}: {m:.6} +- {se:.2e} against {exact:.6}");
        assert!((m - exact).abs() <= 4.0 * se + 1e-6, "disk at {h}: {m} +- {se} against {exact}");
        assert!(se / exact < 0.01, "disk at {h}: relative standard error {}", se / exact);
    }
}

#[test]
fn sphere_samples_follow_their_pdf() {
    // The centre at the origin, so that the f32 points resolve the directions; a sphere of
    // 1e-6 rad seen from 1e4 radii is checked for its irradiance only (an f32 direction has
    // ~6e-8 rad of rounding: the cone test cannot resolve it).
    let center = Vec3::ZERO;
    for (k, &(dist, radius)) in
        [(3.0f64, 1.0f32), (1.001, 1.0), (1.0 + 1e-4, 1.0), (50.0, 0.1), (1e3, 1.0), (1e6, 0.01)].iter().enumerate()
    {
        let x = (dv(center) + DVec3::new(0.6, 0.0, 0.8) * dist).to_f32();
        let xd = dv(x);
        let axis = (dv(center) - xd).normalized_recip();
        let sin_max = (radius as f64 / (dv(center) - xd).length()).min(1.0);
        let d = Dist {
            name: format!("sphere at {dist} radii {radius}"),
            axis,
            theta_max: (sin_max.asin() * 1.05 + 1e-9).min(PI),
            sample: Box::new(move |u| {
                sample_sphere(x, center, radius, u).map(|s| ((dv(s.point) - xd).normalized_recip(), s.pdf))
            }),
            pdf: Box::new(move |w| sphere_pdf(x, center, radius, w.to_f32()) as f64),
        };
        if dist < 1e5 {
            check_distribution(&d, 400 + k as u64);
        }
        let us = stratified(150, &mut Rng(k as u64));
        let rel = 1e-5f64.max(4e-7 * (dv(center).length() + dist) / radius as f64);
        let n = check_samples(
            &d.name,
            &us,
            |u| sample_sphere(x, center, radius, u),
            |y| sphere_pdf(x, center, radius, y - x),
            |y| ((dv(y) - dv(center)).length() / radius as f64 - 1.0).abs() <= rel,
        );
        assert_eq!(n, us.len());
        // Irradiance from a unit-radiance sphere facing it: pi (r / d)^2.
        let exact = PI * (radius as f64 / (dv(center) - xd).length()).powi(2);
        let (m, se) = irradiance_estimate(x, axis, &us, |u| sample_sphere(x, center, radius, u));
        assert!((m - exact).abs() <= 4.0 * se + 1e-6 * exact, "sphere irradiance {m} +- {se} against {exact}");
    }
}

#[test]
fn cones_sample_uniformly_down_to_a_half_degree_sun() {
    for (k, &deg) in [0.5f64, 5.0, 60.0, 179.0].iter().enumerate() {
        let axis = Vec3::new(0.3, -0.5, 0.8).normalized();
        let cos_max = (deg.to_radians() * 0.5).cos() as f32; // a sun of angle `deg`: half of it
        let expect_pdf = 1.0 / (TAU * (1.0 - cos_max as f64));
        let d = Dist {
            name: format!("cone of {deg} degrees"),
            axis: dv(axis).normalized_recip(),
            theta_max: ((cos_max as f64).acos() * 1.05 + 1e-6).min(PI),
            sample: Box::new(move |u| {
                let (w, pdf) = sample_cone(axis, cos_max, u);
                Some((dv(w).normalized_recip(), pdf))
            }),
            pdf: Box::new(move |w| cone_pdf(axis, cos_max, w.to_f32()) as f64),
        };
        check_distribution(&d, 500 + k as u64);
        let us = stratified(200, &mut Rng(k as u64));
        let mut hs = Vec::new();
        for &u in &us {
            let (w, pdf) = sample_cone(axis, cos_max, u);
            assert!(((pdf as f64) - expect_pdf).abs() <= 1e-6 * expect_pdf, "pdf {pdf} against {expect_pdf}");
            assert_eq!(cone_pdf(axis, cos_max, w), pdf, "cone_pdf of a sample of the {deg} degree cone");
            assert!((w.length() - 1.0).abs() < 1e-6);
            hs.push((1.0 - dv(w).normalized_recip().dot(dv(axis).normalized_recip())) / (1.0 - cos_max as f64));
        }
        // 1 - cos is uniform: Kolmogorov-Smirnov distance of the sorted values. The sun's
        // values come from f32 directions: 1 - cos then carries ~6e-8 absolute, ~0.6% of 1e-5.
        hs.sort_by(f64::total_cmp);
        let n = hs.len() as f64;
        let ks = hs.iter().enumerate().map(|(i, &h)| (h - (i as f64 + 0.5) / n).abs()).fold(0.0, f64::max);
        assert!(ks < if deg < 1.0 { 0.02 } else { 2e-3 }, "{deg} degrees: KS distance {ks}");
        // Just outside the cone: pdf 0.
        let (t, _) = frame(dv(axis).normalized_recip());
        let out = (cos_max as f64).acos() * 1.001 + 1e-5;
        let w = (dv(axis).normalized_recip() * out.cos() + t * out.sin()).to_f32();
        assert_eq!(cone_pdf(axis, cos_max, w), 0.0, "{deg} degrees: outside");
    }
}

#[test]
fn area_maps_are_uniform() {
    // Triangle: barycentrics that reproduce the point, and (below) the fraction of samples
    // with b_k < s, 1 - (1 - s)^2 for a uniform point.
    let t = Tri { a: v(0.0, 0.0, 0.0), b: v(2.0, 0.0, 0.5), c: v(0.5, 1.0, -0.3) };
    let us = stratified(256, &mut Rng(1));
    for &u in &us {
        let (p, b) = sample_triangle_area(t.a, t.b, t.c, u);
        assert!(b.iter().all(|&x| (0.0..=1.0).contains(&x)) && ((b[0] + b[1] + b[2]) as f64 - 1.0).abs() < 1e-6);
        let q = dv(t.a) * b[0] as f64 + dv(t.b) * b[1] as f64 + dv(t.c) * b[2] as f64;
        assert!((q - dv(p)).length() < 1e-6);
    }
    for &s in &[0.1, 0.3, 0.5, 0.8] {
        for k in 0..3 {
            let frac = us.iter().filter(|&&u| (sample_triangle_area(t.a, t.b, t.c, u).1[k] as f64) < s).count() as f64
                / us.len() as f64;
            let exact = 1.0 - (1.0 - s) * (1.0 - s);
            assert!((frac - exact).abs() < 2e-3, "barycentric {k} < {s}: {frac} against {exact}");
        }
    }
    // Ellipse: fraction within radius r is r^2, within a sector of angle a is a / 2 pi.
    let (c, ax, ay) = (v(1.0, 2.0, 3.0), v(2.0, 0.0, 0.0), v(0.0, 0.0, 0.5));
    for &r in &[0.2, 0.5, 0.9] {
        let frac = us
            .iter()
            .filter(|&&u| {
                let q = dv(sample_ellipse_area(c, ax, ay, u)) - dv(c);
                (q.x / 2.0).hypot(q.z / 0.5) < r
            })
            .count() as f64
            / us.len() as f64;
        assert!((frac - r * r).abs() < 2e-3, "ellipse radius {r}: {frac}");
    }
    for &a in &[0.3, 1.0, 2.5, 5.0] {
        let frac = us
            .iter()
            .filter(|&&u| {
                let q = dv(sample_ellipse_area(c, ax, ay, u)) - dv(c);
                (q.z / 0.5).atan2(q.x / 2.0).rem_euclid(TAU) < a
            })
            .count() as f64
            / us.len() as f64;
        assert!((frac - a / TAU).abs() < 2e-3, "ellipse sector {a}: {frac}");
    }
}

#[test]
fn degenerate_shapes_give_none_not_nan() {
    let u = [0.3f32, 0.6];
    let x = v(0.2, 0.2, 1.0);
    // Collinear and zero-size triangles.
    for (a, b, c) in [(v(0., 0., 0.), v(1., 0., 0.), v(2., 0., 0.)), (v(1., 1., 1.), v(1., 1., 1.), v(1., 1., 1.))] {
        assert_eq!(triangle_solid_angle(x, a, b, c), 0.0);
        assert!(sample_triangle(x, a, b, c, u).is_none());
        assert!(sample_spherical_triangle(x, a, b, c, u).is_none());
        assert_eq!(triangle_pdf(x, a, b, c, a), 0.0);
    }
    let t = unit_triangle();
    // On the triangle's plane (inside and outside it), at a vertex.
    for x in [v(0.4, 0.3, 0.0), v(3.0, 2.0, 0.0), t.a] {
        assert_eq!(triangle_solid_angle(x, t.a, t.b, t.c), 0.0);
        assert!(sample_triangle(x, t.a, t.b, t.c, u).is_none(), "{x:?}");
        assert!(sample_spherical_triangle(x, t.a, t.b, t.c, u).is_none());
        assert_eq!(triangle_pdf(x, t.a, t.b, t.c, v(0.4, 0.3, 0.0)), 0.0);
    }
    // Zero-size rectangles, x on the plane.
    let (c, ex, ey) = (v(0., 0., 0.), v(1., 0., 0.), v(0., 1., 0.));
    for (ex, ey) in [(Vec3::ZERO, ey), (ex, Vec3::ZERO), (Vec3::ZERO, Vec3::ZERO), (ex, ex)] {
        assert_eq!(rectangle_solid_angle(x, c, ex, ey), 0.0);
        assert!(sample_rectangle(x, c, ex, ey, u).is_none());
        assert!(sample_spherical_rectangle(x, c, ex, ey, u).is_none());
        assert_eq!(rectangle_pdf(x, c, ex, ey, c), 0.0);
    }
    for x in [v(0.5, 0.5, 0.0), v(3.0, 0.5, 0.0), c] {
        assert_eq!(rectangle_solid_angle(x, c, ex, ey), 0.0);
        assert!(sample_rectangle(x, c, ex, ey, u).is_none());
        assert!(sample_spherical_rectangle(x, c, ex, ey, u).is_none());
        assert_eq!(rectangle_pdf(x, c, ex, ey, v(0.5, 0.5, 0.0)), 0.0);
        assert!(sample_ellipse(x, c, ex, ey, u).is_none());
        assert_eq!(ellipse_pdf(x, c, ex, ey, v(0.5, 0.5, 0.0)), 0.0);
    }
    for (ax, ay) in [(Vec3::ZERO, ey), (ex, Vec3::ZERO)] {
        assert!(sample_ellipse(x, c, ax, ay, u).is_none());
        assert_eq!(ellipse_pdf(x, c, ax, ay, c), 0.0);
    }
    // Spheres: x inside, on, at the centre; zero and negative radius.
    let center = v(1.0, 2.0, 3.0);
    for (x, r) in [(center, 1.0), (v(1.5, 2.0, 3.0), 1.0), (v(2.0, 2.0, 3.0), 1.0), (x, 0.0), (x, -1.0)] {
        assert!(sample_sphere(x, center, r, u).is_none(), "{x:?} {r}");
        assert_eq!(sphere_pdf(x, center, r, center - x), 0.0);
    }
    // Cones: no width, a zero axis, NaN.
    let (w, p) = sample_cone(v(0., 0., 2.), 1.0, u);
    assert_eq!((w, p), (v(0., 0., 1.), 0.0));
    assert_eq!(sample_cone(Vec3::ZERO, 0.5, u).1, 0.0);
    assert_eq!(sample_cone(v(0., 0., 1.), f32::NAN, u).1, 0.0);
    assert_eq!(cone_pdf(v(0., 0., 1.), 1.0, v(0., 0., 1.)), 0.0);
    assert_eq!(cone_pdf(Vec3::ZERO, 0.5, v(0., 0., 1.)), 0.0);
    let (w, p) = sample_cone(v(0., 0., 1.), -1.0, u);
    assert!((p as f64 - 1.0 / (4.0 * PI)).abs() < 1e-7 && w.is_finite());
    assert_eq!(cone_pdf(v(0., 0., 1.), -1.0, v(0., 0., -1.)), p);
    // Grazing directions: x barely off the plane, far beside the shape.
    let x = v(50.0, 0.5, 1e-6);
    assert!(sample_rectangle(x, c, ex, ey, u).is_none_or(|s| s.pdf.is_finite() && s.point.is_finite()));
    assert!(area_to_solid_angle(v(0., 0., 1.), v(0., 0., 0.), v(1., 0., 0.), 1.0) == 0.0);
    assert!(area_to_solid_angle(v(0., 0., 0.), v(0., 0., 0.), v(0., 0., 1.), 1.0) == 0.0);
}

#[test]
fn random_input_never_gives_nan() {
    let mut rng = Rng(2024);
    let mut some = 0usize;
    for i in 0..200_000 {
        let s = 10f64.powf(rng.range(-6.0, 6.0));
        let o = rng.vec(1e3);
        let p = |r: &mut Rng| (dv(o) + dv(r.vec(s))).to_f32();
        let (a, b, c, x) = (p(&mut rng), p(&mut rng), p(&mut rng), p(&mut rng));
        // Degenerate cases on purpose: a shared vertex, x on a vertex, u at the ends.
        let c = if i % 17 == 0 { a } else { c };
        let x = if i % 23 == 0 { b } else { x };
        let u = match i % 5 {
            0 => [0.0, 0.0],
            1 => [1.0, 1.0],
            2 => [0.0, 1.0 - f32::EPSILON],
            _ => [rng.f() as f32, rng.f() as f32],
        };
        let ok = |s: Option<ShapeSample>| s.is_none_or(|s| s.point.is_finite() && s.pdf.is_finite() && s.pdf > 0.0);
        assert!(ok(sample_triangle(x, a, b, c, u)), "triangle {a:?} {b:?} {c:?} from {x:?} u {u:?}");
        assert!(ok(sample_spherical_triangle(x, a, b, c, u)), "spherical triangle {a:?} {b:?} {c:?} from {x:?}");
        let ex = (dv(b) - dv(a)).to_f32();
        let ey0 = dv(c) - dv(a);
        let ey = (ey0 - dv(ex).normalized_recip() * dv(ex).normalized_recip().dot(ey0)).to_f32();
        assert!(ok(sample_rectangle(x, a, ex, ey, u)), "rectangle {a:?} {ex:?} {ey:?} from {x:?}");
        assert!(ok(sample_spherical_rectangle(x, a, ex, ey, u)));
        assert!(ok(sample_ellipse(x, a, ex, ey, u)), "ellipse {a:?} {ex:?} {ey:?} from {x:?}");
        let radius = (s * rng.f()) as f32;
        assert!(ok(sample_sphere(x, a, radius, u)), "sphere {a:?} {radius} from {x:?}");
        for pdf in [
            triangle_pdf(x, a, b, c, c),
            rectangle_pdf(x, a, ex, ey, c),
            ellipse_pdf(x, a, ex, ey, a),
            sphere_pdf(x, a, radius, b),
            triangle_solid_angle(x, a, b, c),
            rectangle_solid_angle(x, a, ex, ey),
        ] {
            assert!(pdf.is_finite() && pdf >= 0.0);
        }
        let (w, pc) = sample_cone(ex, rng.range(-1.2, 1.0) as f32, u);
        assert!(w.is_finite() && pc.is_finite() && pc >= 0.0);
        some += sample_triangle(x, a, b, c, u).is_some() as usize;
    }
    assert!(some > 150_000, "only {some} triangle samples");
}
