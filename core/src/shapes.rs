//! Points on emitter shapes as seen from a shading point `x`, with the pdf in solid angle at
//! `x` of the direction towards them: triangles, rectangles, ellipses (disks), spheres, and
//! cones of directions (the sun). A point close to a large emitter samples it by solid angle
//! (spherical triangles, Arvo 1995; spherical rectangles, Urena et al. 2013), so that no
//! single sample near the emitter carries a 1/d^2 spike; a distant emitter is sampled by area
//! and the pdf converted to solid angle, as pbrt-v4 does (its `Triangle::Sample`).
//!
//! Everything is computed in f64 from the f32 inputs and returned in f32. Degenerate input
//! (a collinear triangle, a zero-size rectangle, `x` on the shape's plane or inside a sphere)
//! gives `None` or a 0 pdf, never NaN or infinity. Every `*_pdf` function returns exactly the
//! pdf the matching `sample_*` function returns for that point (same f64 expression), so the
//! two can be used together for multiple importance sampling.
//!
//! Layer 2 (see `lib.rs`): uses `vec3` only.

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI, TAU};

use crate::vec3::{DVec3, Vec3};

/// A point on a shape and the solid-angle pdf at `x` of the direction towards it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeSample {
    pub point: Vec3,
    pub pdf: f32,
}

/// Solid angles (sr) inside which triangles and rectangles are sampled by solid angle.
/// Below the lower bound a shape is small and far: area sampling is nearly as good and the
/// spherical formulas lose precision (pbrt-v4 uses 3e-4 too). pbrt-v4's upper bound, 6.22 sr,
/// protects its f32 arithmetic; computed in f64, Arvo's and Urena's maps stay exact much
/// closer to a hemisphere (the tests measure their distribution from 1e-7 of the size above
/// the inside, an edge and a vertex; Arvo's degrades from about 1e-9), and it is precisely
/// there, a shading point on a wall next to an emitter, that area sampling spikes. Above the
/// upper bound (x within about 5e-8 of the size over the shape) area sampling takes over.
const MIN_SPHERICAL: f64 = 3e-4;
const MAX_SPHERICAL: f64 = TAU - 1e-6;

/// Angular slack (rad) of the cone tests of `cone_pdf` and `sphere_pdf`: a direction sampled
/// at the cone's edge and rounded to f32 (about 1e-7 rad) still counts as inside. At most
/// 1e-3 of the cone's half-angle, so that the pdf of a tiny cone (a far small sphere) is not
/// spread over a wider one; an f32 direction does not resolve cones below ~1e-4 rad anyway.
const CONE_SLACK: f64 = 2.5e-7;
const CONE_SLACK_REL: f64 = 1e-3;

#[inline]
fn dv(v: Vec3) -> DVec3 {
    DVec3::from(v)
}

/// A sample coordinate in [0, 1] (NaN counts as 0): samplers never propagate NaN.
#[inline]
fn unit(u: f32) -> f64 {
    if u.is_nan() {
        0.0
    } else {
        (u as f64).clamp(0.0, 1.0)
    }
}

/// Angle between two vectors of any length, accurate near 0 and pi (unlike acos of a dot).
#[inline]
fn angle_between(a: DVec3, b: DVec3) -> f64 {
    a.cross(b).length().atan2(a.dot(b))
}

/// `1 / omega` as an f32 pdf, or 0 when that is not a positive finite f32.
#[inline]
fn pdf_of(inv: f64) -> f32 {
    let p = inv as f32;
    if p.is_finite() && p > 0.0 {
        p
    } else {
        0.0
    }
}

/// `Some(sample)` when the point is finite and the pdf positive and finite.
#[inline]
fn sample_or_none(point: DVec3, pdf: f32) -> Option<ShapeSample> {
    let point = point.to_f32();
    (point.is_finite() && pdf > 0.0 && pdf.is_finite()).then_some(ShapeSample { point, pdf })
}

/// Two unit vectors completing the unit `n` to an orthonormal frame (Duff et al. 2017).
#[inline]
fn tangents(n: DVec3) -> (DVec3, DVec3) {
    let sign = 1.0f64.copysign(n.z);
    let k = -1.0 / (sign + n.z);
    let m = n.x * n.y * k;
    (DVec3::new(1.0 + sign * n.x * n.x * k, sign * m, -sign * n.x), DVec3::new(m, sign + n.y * n.y * k, -n.y))
}

// ---------------------------------------------------------------------------------------
// Triangles

/// Solid angle of the triangle (a, b, c) seen from x (Van Oosterom and Strackee 1983):
/// `tan(omega / 2) = |a.(b x c)| / (|a||b||c| + (a.b)|c| + (a.c)|b| + (b.c)|a|)` with a, b, c
/// the vectors from x. The triple product is taken over the edges (`a.((b-a) x (c-a))`, equal
/// in exact arithmetic), which does not cancel for a small far triangle. 0 on its plane.
fn solid_angle_f64(x: DVec3, a: DVec3, b: DVec3, c: DVec3) -> f64 {
    let (pa, pb, pc) = (a - x, b - x, c - x);
    let num = pa.dot((b - a).cross(c - a)).abs();
    let (la, lb, lc) = (pa.length(), pb.length(), pc.length());
    let den = la * lb * lc + pa.dot(pb) * lc + pa.dot(pc) * lb + pb.dot(pc) * la;
    let omega = 2.0 * num.atan2(den);
    if num > 0.0 && omega.is_finite() {
        omega
    } else {
        0.0
    }
}

/// Solid angle (sr) of the triangle (a, b, c) seen from x; 0 for a degenerate triangle or x
/// on its plane.
pub fn triangle_solid_angle(x: Vec3, a: Vec3, b: Vec3, c: Vec3) -> f32 {
    solid_angle_f64(dv(x), dv(a), dv(b), dv(c)) as f32
}

/// A direction uniform in the solid angle of the triangle and the point where it meets the
/// triangle's plane (Arvo 1995, "Stratified sampling of spherical triangles").
fn spherical_triangle_point(x: DVec3, a: DVec3, b: DVec3, c: DVec3, u: [f32; 2]) -> Option<DVec3> {
    let (va, vb, vc) = ((a - x).normalized_recip(), (b - x).normalized_recip(), (c - x).normalized_recip());
    // Interior angles: between the great circles through each vertex (their planes' normals).
    let alpha = angle_between(va.cross(vb), va.cross(vc));
    let beta = angle_between(vb.cross(vc), vb.cross(va));
    let gamma = angle_between(vc.cross(va), vc.cross(vb));
    let area = alpha + beta + gamma - PI;
    if area.is_nan() || area <= 0.0 {
        return None;
    }
    // Stage 1: the sub-triangle (A, B, C') of area u0 * area, C' on the arc AC; Arvo's
    // closed form for cos of the arc AC' (from Girard's formula and the cosine law for angles).
    let (s, t) = (unit(u[0]) * area - alpha).sin_cos();
    let (sin_a, cos_a) = alpha.sin_cos();
    let p = t - cos_a;
    let q = s + sin_a * va.dot(vb);
    let cos_ac = (((q * t - p * s) * cos_a - q) / ((q * s + p * t) * sin_a)).clamp(-1.0, 1.0);
    let towards_c = (vc - va * vc.dot(va)).normalized_recip();
    let c_hat = va * cos_ac + towards_c * (1.0 - cos_ac * cos_ac).max(0.0).sqrt();
    // Stage 2: uniform in 1 - cos along the arc from B to C'. `1 - B.C'` as |C' - B|^2 / 2,
    // which keeps its precision for short arcs.
    let h = unit(u[1]) * 0.5 * (c_hat - vb).length_squared();
    let towards_chat = (c_hat - vb * c_hat.dot(vb)).normalized_recip();
    let w = vb * (1.0 - h) + towards_chat * (h * (2.0 - h)).max(0.0).sqrt();
    // The point where the direction meets the plane.
    let n = (b - a).cross(c - a);
    let dist = (a - x).dot(n) / w.dot(n);
    (dist > 0.0 && dist.is_finite()).then(|| x + w * dist)
}

/// A point of the triangle in the direction of a sample uniform in its solid angle from x;
/// pdf = 1 / solid angle. `None` for a degenerate triangle or x on its plane.
pub fn sample_spherical_triangle(x: Vec3, a: Vec3, b: Vec3, c: Vec3, u: [f32; 2]) -> Option<ShapeSample> {
    let (x, a, b, c) = (dv(x), dv(a), dv(b), dv(c));
    let omega = solid_angle_f64(x, a, b, c);
    if omega.is_nan() || omega <= 0.0 {
        return None;
    }
    sample_or_none(spherical_triangle_point(x, a, b, c, u)?, pdf_of(1.0 / omega))
}

/// A point uniform in the triangle's area and its barycentrics (b0, b1, b2), point = b0 a +
/// b1 b + b2 c: Heitz 2019, "A low-distortion map between triangle and square" (the square's
/// diagonal halves are sheared onto the triangle; neighbourhoods stay compact).
pub fn sample_triangle_area(a: Vec3, b: Vec3, c: Vec3, u: [f32; 2]) -> (Vec3, [f32; 3]) {
    let (u0, u1) = (unit(u[0]), unit(u[1]));
    let (b0, b1) = if u1 > u0 { (0.5 * u0, u1 - 0.5 * u0) } else { (u0 - 0.5 * u1, 0.5 * u1) };
    let b2 = 1.0 - b0 - b1;
    let p = dv(a) * b0 + dv(b) * b1 + dv(c) * b2;
    (p.to_f32(), [b0 as f32, b1 as f32, b2 as f32])
}

/// The solid-angle pdf at x of a point y sampled uniformly on a shape of `area` with `normal`
/// (any length) at y: `d^2 / (|cos_y| area)`; 0 when cos_y = 0, x = y or the area is 0.
pub fn area_to_solid_angle(x: Vec3, y: Vec3, normal: Vec3, area: f32) -> f32 {
    let w = dv(x) - dv(y);
    let n = dv(normal);
    let cos_num = n.dot(w).abs(); // |n| d cos_y
    if area.is_nan() || area <= 0.0 || cos_num.is_nan() || cos_num <= 0.0 {
        return 0.0;
    }
    let d = w.length();
    pdf_of(d * d * d * n.length() / (cos_num * area as f64))
}

/// How `sample_*` and `*_pdf` treat a shape seen from x (one decision, used by both).
enum Strategy {
    /// Uniform in solid angle; the f32 pdf.
    Spherical(f32),
    /// Uniform in area: the unit normal and the area.
    Area(Vec3, f32),
    /// Nothing to sample (degenerate shape).
    None,
}

fn area_strategy(normal: DVec3, area: f64) -> Strategy {
    let (n, area) = (normal.normalized_recip().to_f32(), area as f32);
    if area > 0.0 && area.is_finite() && n != Vec3::ZERO {
        Strategy::Area(n, area)
    } else {
        Strategy::None
    }
}

fn triangle_strategy(x: DVec3, a: DVec3, b: DVec3, c: DVec3) -> Strategy {
    let omega = solid_angle_f64(x, a, b, c);
    if (MIN_SPHERICAL..=MAX_SPHERICAL).contains(&omega) {
        return Strategy::Spherical(pdf_of(1.0 / omega));
    }
    let n = (b - a).cross(c - a);
    area_strategy(n, 0.5 * n.length())
}

/// A point of the triangle for shading x: by solid angle when the triangle subtends between
/// 3e-4 sr and nearly a hemisphere, else by area (pbrt-v4's rule, see `MAX_SPHERICAL`).
pub fn sample_triangle(x: Vec3, a: Vec3, b: Vec3, c: Vec3, u: [f32; 2]) -> Option<ShapeSample> {
    let (xd, ad, bd, cd) = (dv(x), dv(a), dv(b), dv(c));
    match triangle_strategy(xd, ad, bd, cd) {
        Strategy::Spherical(pdf) => sample_or_none(spherical_triangle_point(xd, ad, bd, cd, u)?, pdf),
        Strategy::Area(n, area) => {
            let (y, _) = sample_triangle_area(a, b, c, u);
            sample_or_none(dv(y), area_to_solid_angle(x, y, n, area))
        }
        Strategy::None => None,
    }
}

/// The solid-angle pdf with which `sample_triangle(x, a, b, c, _)` returns the point y of the
/// triangle (y is taken to lie on it: a point the caller hit). 0 when it never would.
pub fn triangle_pdf(x: Vec3, a: Vec3, b: Vec3, c: Vec3, y: Vec3) -> f32 {
    match triangle_strategy(dv(x), dv(a), dv(b), dv(c)) {
        Strategy::Spherical(pdf) => pdf,
        Strategy::Area(n, area) => area_to_solid_angle(x, y, n, area),
        Strategy::None => 0.0,
    }
}

// ---------------------------------------------------------------------------------------
// Rectangles

/// The rectangle corner + s ex + t ey seen from x, in Urena et al.'s local frame (2013,
/// section 3): origin x, axes along ex and ey, the rectangle in the plane z = z0 < 0 spanning
/// [x0, x1] x [y0, y1]; `s` its solid angle and (b0, b1, k) the constants of the sampler.
#[derive(Clone, Copy)]
struct SphericalRectangle {
    o: DVec3,
    axes: [DVec3; 3],
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    z0: f64,
    b0: f64,
    b1: f64,
    k: f64,
    s: f64,
}

impl SphericalRectangle {
    fn new(o: DVec3, corner: DVec3, ex: DVec3, ey: DVec3) -> Option<SphericalRectangle> {
        let lx = ex.length();
        let xh = ex.normalized_recip();
        // ey made exactly orthogonal to ex (the caller's axes are, up to rounding).
        let ey = ey - xh * xh.dot(ey);
        let ly = ey.length();
        let yh = ey.normalized_recip();
        let mut zh = xh.cross(yh);
        let d = corner - o;
        let (x0, y0, mut z0) = (d.dot(xh), d.dot(yh), d.dot(zh));
        if z0 > 0.0 {
            z0 = -z0;
            zh = -zh;
        }
        if !(lx > 0.0 && ly > 0.0 && z0 < 0.0 && x0.is_finite() && y0.is_finite()) {
            return None;
        }
        let (x1, y1) = (x0 + lx, y0 + ly);
        // Normals (unnormalised) of the planes through x and each edge, in order
        // (x0,y0)-(x1,y0), (x1,y0)-(x1,y1), (x1,y1)-(x0,y1), (x0,y1)-(x0,y0).
        let n0 = DVec3::new(0.0, z0, -y0);
        let n1 = DVec3::new(-z0, 0.0, x1);
        let n2 = DVec3::new(0.0, -z0, y1);
        let n3 = DVec3::new(z0, 0.0, -x0);
        // The spherical rectangle's interior angles; its area (solid angle) by Girard.
        let g0 = angle_between(-n0, n1);
        let g1 = angle_between(-n1, n2);
        let g2 = angle_between(-n2, n3);
        let g3 = angle_between(-n3, n0);
        let s = g0 + g1 + g2 + g3 - TAU;
        let b0 = -y0 / y0.hypot(z0);
        let b1 = y1 / y1.hypot(z0);
        let k = TAU - g2 - g3;
        (s > 0.0 && s.is_finite()).then_some(SphericalRectangle {
            o,
            axes: [xh, yh, zh],
            x0,
            x1,
            y0,
            y1,
            z0,
            b0,
            b1,
            k,
            s,
        })
    }

    /// The point of the rectangle whose direction is the image of u under Urena et al.'s
    /// area-preserving map (section 4): u0 picks the abscissa x_u by the solid angle of the
    /// part of the rectangle left of it, u1 the ordinate by the cosine-like coordinate h.
    fn point(&self, u: [f32; 2]) -> Option<DVec3> {
        let au = unit(u[0]) * self.s + self.k;
        let fu = (au.cos() * self.b0 - self.b1) / au.sin();
        let cu = (1.0 / (fu * fu + self.b0 * self.b0).sqrt()).copysign(fu).clamp(-1.0, 1.0);
        let xu = (-(cu * self.z0) / (1.0 - cu * cu).max(0.0).sqrt()).clamp(self.x0, self.x1);
        let d = xu.hypot(self.z0);
        let h0 = self.y0 / self.y0.hypot(d);
        let h1 = self.y1 / self.y1.hypot(d);
        let hv = h0 + unit(u[1]) * (h1 - h0);
        let one_minus = 1.0 - hv * hv;
        let yv = if one_minus > 1e-15 {
            (hv * d / one_minus.sqrt()).clamp(self.y0, self.y1)
        } else if hv > 0.0 {
            self.y1
        } else {
            self.y0
        };
        let [xh, yh, zh] = self.axes;
        let p = self.o + xh * xu + yh * yv + zh * self.z0;
        p.is_finite().then_some(p)
    }
}

/// Solid angle (sr) of the rectangle corner + s ex + t ey (s, t in [0, 1], ex and ey
/// orthogonal) seen from x; 0 for a zero-size rectangle or x on its plane. As two triangles
/// (Van Oosterom and Strackee), which keep their relative precision for tiny far rectangles
/// where Girard's sum of angles minus 2 pi cancels.
pub fn rectangle_solid_angle(x: Vec3, corner: Vec3, ex: Vec3, ey: Vec3) -> f32 {
    let (x, c, ex, ey) = (dv(x), dv(corner), dv(ex), dv(ey));
    (solid_angle_f64(x, c, c + ex, c + ex + ey) + solid_angle_f64(x, c, c + ex + ey, c + ey)) as f32
}

/// A point of the rectangle in the direction of a sample uniform in its solid angle from x
/// (Urena, Fajardo and King 2013); pdf = 1 / solid angle. `None` when degenerate.
pub fn sample_spherical_rectangle(x: Vec3, corner: Vec3, ex: Vec3, ey: Vec3, u: [f32; 2]) -> Option<ShapeSample> {
    let r = SphericalRectangle::new(dv(x), dv(corner), dv(ex), dv(ey))?;
    sample_or_none(r.point(u)?, pdf_of(1.0 / r.s))
}

fn rectangle_strategy(x: Vec3, corner: Vec3, ex: Vec3, ey: Vec3) -> (Strategy, Option<SphericalRectangle>) {
    let r = SphericalRectangle::new(dv(x), dv(corner), dv(ex), dv(ey));
    if let Some(r) = r.filter(|r| (MIN_SPHERICAL..=MAX_SPHERICAL).contains(&r.s)) {
        return (Strategy::Spherical(pdf_of(1.0 / r.s)), Some(r));
    }
    let n = dv(ex).cross(dv(ey));
    (area_strategy(n, n.length()), None)
}

/// A point of the rectangle for shading x, with the triangles' two-strategy rule.
pub fn sample_rectangle(x: Vec3, corner: Vec3, ex: Vec3, ey: Vec3, u: [f32; 2]) -> Option<ShapeSample> {
    match rectangle_strategy(x, corner, ex, ey) {
        (Strategy::Spherical(pdf), Some(r)) => sample_or_none(r.point(u)?, pdf),
        (Strategy::Area(n, area), _) => {
            let y = (dv(corner) + dv(ex) * unit(u[0]) + dv(ey) * unit(u[1])).to_f32();
            sample_or_none(dv(y), area_to_solid_angle(x, y, n, area))
        }
        _ => None,
    }
}

/// The solid-angle pdf with which `sample_rectangle(x, corner, ex, ey, _)` returns the point
/// y of the rectangle (y taken to lie on it).
pub fn rectangle_pdf(x: Vec3, corner: Vec3, ex: Vec3, ey: Vec3, y: Vec3) -> f32 {
    match rectangle_strategy(x, corner, ex, ey).0 {
        Strategy::Spherical(pdf) => pdf,
        Strategy::Area(n, area) => area_to_solid_angle(x, y, n, area),
        Strategy::None => 0.0,
    }
}

// ---------------------------------------------------------------------------------------
// Ellipses (disks)

/// A point uniform in the area of the ellipse center + r (cos t ax + sin t ay), r <= 1 (ax,
/// ay orthogonal semi-axes): the concentric map of Shirley and Chiu 1997 (squares to rings,
/// low distortion, keeps stratification).
pub fn sample_ellipse_area(center: Vec3, ax: Vec3, ay: Vec3, u: [f32; 2]) -> Vec3 {
    let (a, b) = (2.0 * unit(u[0]) - 1.0, 2.0 * unit(u[1]) - 1.0);
    let (r, theta) = if a == 0.0 && b == 0.0 {
        (0.0, 0.0)
    } else if a.abs() > b.abs() {
        (a, FRAC_PI_4 * (b / a))
    } else {
        (b, FRAC_PI_2 - FRAC_PI_4 * (a / b))
    };
    let (s, c) = theta.sin_cos();
    (dv(center) + dv(ax) * (r * c) + dv(ay) * (r * s)).to_f32()
}

/// Whether the point y (on the ellipse's plane) lies in the ellipse, with 1e-6 of slack for
/// the rounding of hit points.
fn in_ellipse(center: DVec3, ax: DVec3, ay: DVec3, y: DVec3) -> bool {
    let d = y - center;
    let (s, t) = (d.dot(ax) / ax.length_squared(), d.dot(ay) / ay.length_squared());
    s * s + t * t <= 1.0 + 1e-6
}

/// The bounding rectangle of the ellipse seen from x, when x is close enough for area
/// sampling to spike: the solid-angle pdf of area sampling, `d^3 / (h A)` (h the height of x
/// over the plane), varies over the ellipse by at most `rho = ((d_c + R) / max(h, d_c - R))^3`
/// (d_c the distance to the centre, R the larger semi-axis), so area sampling's relative
/// variance is at most `(rho - 1)^2 / (4 rho)`; above rho = 3 (about d_c < 5.5 R) that exceeds
/// the `1 / acceptance - 1` (0.27 seen from afar, less nearby) of sampling the bounding
/// rectangle by solid angle and dropping the samples outside the ellipse.
fn ellipse_near_field(x: Vec3, center: Vec3, ax: Vec3, ay: Vec3) -> Option<SphericalRectangle> {
    let (xd, cd, axd, ayd) = (dv(x), dv(center), dv(ax), dv(ay));
    let to_c = cd - xd;
    let dc = to_c.length();
    let r = axd.length().max(ayd.length());
    let h = to_c.dot(axd.cross(ayd).normalized_recip()).abs();
    let rho = ((dc + r) / h.max(dc - r)).powi(3);
    if rho.is_nan() || rho <= 3.0 {
        return None;
    }
    // Grown by 1e-6 so that the ellipse stays inside it whatever the rounding.
    let (gx, gy) = (axd * (1.0 + 1e-6), ayd * (1.0 + 1e-6));
    let rect = SphericalRectangle::new(xd, cd - gx - gy, gx * 2.0, gy * 2.0)?;
    (MIN_SPHERICAL..=MAX_SPHERICAL).contains(&rect.s).then_some(rect)
}

fn ellipse_strategy(x: Vec3, center: Vec3, ax: Vec3, ay: Vec3) -> (Strategy, Option<SphericalRectangle>) {
    if let Some(r) = ellipse_near_field(x, center, ax, ay) {
        return (Strategy::Spherical(pdf_of(1.0 / r.s)), Some(r));
    }
    let n = dv(ax).cross(dv(ay));
    (area_strategy(n, PI * n.length()), None)
}

/// A point of the ellipse center + r (cos t ax + sin t ay), r <= 1, for shading x. Far from
/// it, uniform by area (concentric map). Close to it (see `ellipse_near_field`), uniform in
/// the solid angle of its bounding rectangle (Urena et al. 2013), and `None` when that
/// direction misses the ellipse: the pdf is then 1 / (the rectangle's solid angle) over the
/// ellipse and the samples that miss carry zero (count them, do not draw again: the estimate
/// stays unbiased only so). `None` too for a degenerate ellipse or x on its plane.
pub fn sample_ellipse(x: Vec3, center: Vec3, ax: Vec3, ay: Vec3, u: [f32; 2]) -> Option<ShapeSample> {
    let (y, pdf) = match ellipse_strategy(x, center, ax, ay) {
        (Strategy::Spherical(pdf), Some(r)) => (r.point(u)?.to_f32(), pdf),
        (Strategy::Area(n, area), _) => {
            let y = sample_ellipse_area(center, ax, ay, u);
            (y, area_to_solid_angle(x, y, n, area))
        }
        _ => return None,
    };
    // The same membership test as `ellipse_pdf`, on the rounded point.
    if !in_ellipse(dv(center), dv(ax), dv(ay), dv(y)) {
        return None;
    }
    sample_or_none(dv(y), pdf)
}

/// The solid-angle pdf with which `sample_ellipse(x, center, ax, ay, _)` returns the point y
/// (0 outside the ellipse).
pub fn ellipse_pdf(x: Vec3, center: Vec3, ax: Vec3, ay: Vec3, y: Vec3) -> f32 {
    if !in_ellipse(dv(center), dv(ax), dv(ay), dv(y)) {
        return 0.0;
    }
    match ellipse_strategy(x, center, ax, ay).0 {
        Strategy::Spherical(pdf) => pdf,
        Strategy::Area(n, area) => area_to_solid_angle(x, y, n, area),
        Strategy::None => 0.0,
    }
}

// ---------------------------------------------------------------------------------------
// Cones of directions and spheres

/// `1 - cos(theta_max + CONE_SLACK)` for a cone of `one_minus_cos = 1 - cos(theta_max)`.
fn with_slack(one_minus_cos: f64) -> f64 {
    let half = (0.5 * one_minus_cos).sqrt().min(1.0).asin();
    let half = half + 0.5 * CONE_SLACK.min(CONE_SLACK_REL * 2.0 * half);
    if half >= FRAC_PI_2 {
        2.0
    } else {
        2.0 * half.sin().powi(2)
    }
}

/// The direction at `1 - cos(theta) = h` from the unit `axis`, azimuth 2 pi u1. The sine as
/// `sqrt(h (2 - h))`, exact for tiny cones where `sqrt(1 - cos^2)` would cancel.
fn cone_direction(axis: DVec3, h: f64, u1: f64) -> DVec3 {
    let (t, b) = tangents(axis);
    let sin_theta = (h * (2.0 - h)).max(0.0).sqrt();
    let (s, c) = (TAU * u1).sin_cos();
    axis * (1.0 - h) + (t * c + b * s) * sin_theta
}

/// Whether the unit `dir` lies within the cone of unit `axis` and `1 - cos = one_minus_cos`
/// (with the slack): `1 - cos(angle)` as `|dir - axis|^2 / 2`, exact for small angles.
fn in_cone(axis: DVec3, one_minus_cos: f64, dir: DVec3) -> bool {
    0.5 * (dir - axis).length_squared() <= with_slack(one_minus_cos)
}

/// A direction uniform in solid angle within `acos(cos_max)` of `axis`, and its pdf
/// `1 / (2 pi (1 - cos_max))`. `1 - cos_max` is exact in f64 for an f32 `cos_max` and the
/// sampler never forms `1 - cos^2`, so a 0.5 degree sun (1 - cos_max ~ 1e-5) samples as well
/// as a wide cone. `cos_max >= 1` (a cone of no width) gives the axis with pdf 0: a delta,
/// which the caller treats as a directional light; a zero axis gives +Z with pdf 0.
pub fn sample_cone(axis: Vec3, cos_max: f32, u: [f32; 2]) -> (Vec3, f32) {
    let a = dv(axis).normalized_recip();
    if a == DVec3::ZERO || !a.is_finite() {
        return (Vec3::new(0.0, 0.0, 1.0), 0.0);
    }
    let h_max = 1.0 - (cos_max as f64).max(-1.0);
    if cos_max.is_nan() || h_max <= 0.0 {
        return (a.to_f32(), 0.0);
    }
    let w = cone_direction(a, unit(u[0]) * h_max, unit(u[1]));
    (w.to_f32(), pdf_of(1.0 / (TAU * h_max)))
}

/// The pdf of `sample_cone(axis, cos_max, _)` for `dir` (any length): `1 / (2 pi (1 -
/// cos_max))` inside the cone (up to 2.5e-7 rad of slack for f32 directions), else 0.
pub fn cone_pdf(axis: Vec3, cos_max: f32, dir: Vec3) -> f32 {
    let (a, w) = (dv(axis).normalized_recip(), dv(dir).normalized_recip());
    let h_max = 1.0 - (cos_max as f64).max(-1.0);
    if a == DVec3::ZERO || w == DVec3::ZERO || cos_max.is_nan() || h_max <= 0.0 || !in_cone(a, h_max, w) {
        return 0.0;
    }
    pdf_of(1.0 / (TAU * h_max))
}

/// The cone a sphere subtends from x: unit axis towards the centre, distance to it, and
/// `1 - cos(theta_max)` as `sin^2 / (1 + cos)` (no cancellation for small far spheres).
/// `None` when x is inside or on the sphere.
fn sphere_cone(x: Vec3, center: Vec3, radius: f32) -> Option<(DVec3, f64, f64)> {
    let to_c = dv(center) - dv(x);
    let (dc, r) = (to_c.length(), radius as f64);
    if !(r > 0.0 && dc > r && dc.is_finite()) {
        return None;
    }
    let sin2 = (r / dc).powi(2);
    let cos_max = ((dc - r) * (dc + r)).sqrt() / dc;
    Some((to_c * (1.0 / dc), dc, sin2 / (1.0 + cos_max)))
}

/// The point where a direction uniform in the cone the sphere subtends from x enters the
/// sphere (its visible cap, as pbrt and Cycles sample it); pdf = 1 / the cone's solid angle.
/// `None` when x is inside or on the sphere.
pub fn sample_sphere(x: Vec3, center: Vec3, radius: f32, u: [f32; 2]) -> Option<ShapeSample> {
    let (axis, dc, h_max) = sphere_cone(x, center, radius)?;
    let h = unit(u[0]) * h_max;
    let w = cone_direction(axis, h, unit(u[1]));
    // Entry distance: the nearer root of t^2 - 2 t dc cos + dc^2 - r^2, as
    // (dc^2 - r^2) / (dc cos + sqrt(r^2 - dc^2 sin^2)), which does not cancel.
    let r = radius as f64;
    let sin2_max = (r / dc).powi(2);
    let disc = dc * dc * (sin2_max - h * (2.0 - h)).max(0.0);
    let t = (dc - r) * (dc + r) / (dc * (1.0 - h) + disc.sqrt());
    sample_or_none(dv(x) + w * t, pdf_of(1.0 / (TAU * h_max)))
}

/// The pdf of `sample_sphere(x, center, radius, _)` for the direction `dir` (any length):
/// 1 / the cone's solid angle inside the cone (with the slack of `cone_pdf`), else 0.
pub fn sphere_pdf(x: Vec3, center: Vec3, radius: f32, dir: Vec3) -> f32 {
    let Some((axis, _, h_max)) = sphere_cone(x, center, radius) else { return 0.0 };
    let w = dv(dir).normalized_recip();
    if w == DVec3::ZERO || !in_cone(axis, h_max, w) {
        return 0.0;
    }
    pdf_of(1.0 / (TAU * h_max))
}
