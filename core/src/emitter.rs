//! The scene's emitters themselves, as the leaves of the light tree (issue 13; Stochastic
//! Lightcuts, Yuksel 2019): Blender's point lights (radius 0), sphere lights (a point or spot
//! light with a radius), area lights (rectangles and ellipses, one-sided), emissive triangles
//! (one-sided each: a two-sided material is two emitters), suns (a cone of directions, or one
//! direction), regions of the environment map, and virtual point lights (indirect light).
//!
//! Each emitter gives the light tree its bounds (`leaf`: a box holding every point of it, a
//! cone holding its normals or spot axis, its intensity) and is sampled per shading point
//! (`sample`): a point on it chosen by solid angle where that is well conditioned (spherical
//! triangles and rectangles, the visible cap of a sphere, the sun's cone; `shapes.rs`), so
//! that a shading point close to an emitter sees it as an area, never as one point.
//!
//! Units (Cycles'): a point light of power P has intensity P / (4 pi) W/sr (`radiance` holds
//! the intensity); a sphere light has radiance I / (pi r^2); area lights and emissive
//! triangles hold their radiance; a sun holds its irradiance E at normal incidence (W/m^2),
//! spread as radiance E / (pi sin^2 a) over a cone of half-angle a; VPLs hold intensity.
//!
//! Layer 4 (see `lib.rs`): uses `vec3`, `geometry`, `shapes`, `texture`, `environment` and
//! `lights` (the light kinds and spot cones the bounds and the tree know).

// `!(x > 0.0)` is meant: it is true for NaN too, which must take the same path as zero.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

use crate::environment::{EnvMap, EnvRegion};
use crate::geometry::{Aabb, Cone};
use crate::lights::{LightKind, Spot};
use crate::shapes::{
    ellipse_pdf, rectangle_pdf, sample_cone, sample_ellipse, sample_rectangle, sample_sphere, sample_triangle,
    sphere_pdf, triangle_pdf,
};
use crate::texture::Texture;
use crate::vec3::{DVec3, Rgb, Vec3};

/// "No texture" in `Shape::Triangle::texture`.
pub const NO_TEXTURE: u32 = u32::MAX;

/// An emitter's geometry. Positions are in world space.
#[derive(Clone, Copy, Debug)]
pub enum Shape {
    /// A point light of radius 0 at `Emitter::position` (a delta light).
    Point,
    /// A point or spot light with a radius: a sphere of `radius` around `Emitter::position`,
    /// or with `soft` (Blender's Soft Falloff, on by default) a disk of that radius always
    /// facing the shading point, as Cycles renders it then (its irradiance is I / (d^2 + r^2)
    /// instead of the sphere's I / d^2: no sharp edge where geometry cuts the sphere).
    Sphere { radius: f32, soft: bool },
    /// The parallelogram `corner + s ex + t ey`, s, t in [0, 1] (ex, ey orthogonal).
    Rect { corner: Vec3, ex: Vec3, ey: Vec3 },
    /// The ellipse `position + cos(t) ax + sin(t) ay` and its inside (ax, ay orthogonal).
    Ellipse { ax: Vec3, ay: Vec3 },
    /// A triangle with its UVs and the index of its emission texture (or `NO_TEXTURE`).
    Triangle { a: Vec3, b: Vec3, c: Vec3, uv: [[f32; 2]; 3], texture: u32 },
    /// Directions within `acos(cos_half)` of `Emitter::position` (unit, towards the sun);
    /// `cos_half >= 1`: the one direction (a delta light).
    Sun { cos_half: f32 },
    /// A region (index into `EmitterSet::env_regions`) of the environment map.
    Env { region: u32 },
    /// A virtual point light: a cosine emitter at `position` around `normal`.
    Vpl,
}

#[derive(Clone, Copy, Debug)]
pub struct Emitter {
    pub shape: Shape,
    /// Point, centre, or (suns) the unit direction towards the light.
    pub position: Vec3,
    /// Emission normal (one-sided shapes, VPLs) or spot axis (points, spheres); unit.
    pub normal: Vec3,
    /// Radiance, intensity (points, VPLs) or irradiance (suns), RGB; see the module doc.
    pub radiance: Rgb,
    /// Spot cone of points and spheres (`Spot::NONE` otherwise).
    pub spot: Spot,
    pub cast_shadow: bool,
    /// Lies on geometry that is not its own (contact.py): shadow rays reach past it.
    pub touching: bool,
}

/// Where a sampled emitter point lights a shading point from.
#[derive(Clone, Copy, Debug)]
pub struct EmitterSample {
    /// Unit direction from the shading point towards the light.
    pub wi: Vec3,
    /// Distance to the sampled point (infinite for directional emitters).
    pub dist: f32,
    /// The light arriving along `wi` divided by its sampling density: the contribution is
    /// `M(wi) * value` (M the material term, cosine included). For delta lights the
    /// inverse square law and the spot cone are in it.
    pub value: Rgb,
    /// The solid-angle density of `wi` (what `Emitter::hit` returns for it); infinite for
    /// delta emitters, which no BSDF sample can find.
    pub pdf: f32,
}

/// Where a ray from a shading point meets an emitter (`Emitter::hit`).
#[derive(Clone, Copy, Debug)]
pub struct EmitterHit {
    /// Distance along the ray (infinite for directional emitters).
    pub dist: f32,
    /// The radiance arriving along the ray.
    pub radiance: Rgb,
    /// The solid-angle density with which `Emitter::sample` gives this direction.
    pub pdf: f32,
}

/// All emitters of a render and what they refer to.
#[derive(Clone, Debug, Default)]
pub struct EmitterSet {
    pub emitters: Vec<Emitter>,
    /// Light group per emitter (`shading::GROUP_*`); empty = all direct.
    pub groups: Vec<u8>,
    pub textures: Vec<Texture>,
    pub env: Option<EnvMap>,
    pub env_regions: Vec<EnvRegion>,
}

/// A light-tree leaf's bounds (`light_tree::LightTree::build_leaves`).
#[derive(Clone, Copy, Debug)]
pub struct LeafBounds {
    pub kind: LightKind,
    pub bbox: Aabb,
    pub cone: Cone,
    /// What the cluster bounds multiply: intensity (W/sr along the normal for one-sided
    /// shapes, in every direction for points and spheres) or irradiance (directional).
    pub intensity: Rgb,
}

#[inline]
fn scale(c: Rgb, s: f32) -> Rgb {
    [c[0] * s, c[1] * s, c[2] * s]
}

/// The axis-aligned box of the cap of unit directions within `cos_half` of unit `axis`: per
/// axis, the extreme of `w_k` over the cap is `cos(angle(e_k, axis) -+ a)`, or +-1 when the
/// cap holds the axis direction itself. Widened a little (f32 directions).
pub fn cap_box(axis: Vec3, cos_half: f32) -> Aabb {
    let c = (cos_half as f64).clamp(-1.0, 1.0);
    let s = (1.0 - c * c).max(0.0).sqrt();
    let a = [axis.x as f64, axis.y as f64, axis.z as f64];
    let mut lo = [0.0f32; 3];
    let mut hi = [0.0f32; 3];
    for k in 0..3 {
        let r = (1.0 - a[k] * a[k]).max(0.0).sqrt();
        let h = if a[k] >= c { 1.0 } else { a[k] * c + s * r };
        let l = if -a[k] >= c { -1.0 } else { a[k] * c - s * r };
        hi[k] = ((h + 1e-6).min(1.0)) as f32;
        lo[k] = ((l - 1e-6).max(-1.0)) as f32;
    }
    Aabb { min: Vec3::new(lo[0], lo[1], lo[2]), max: Vec3::new(hi[0], hi[1], hi[2]) }
}

impl Emitter {
    /// The kind of light-tree cluster it belongs to.
    pub fn kind(&self) -> LightKind {
        match self.shape {
            Shape::Point | Shape::Sphere { .. } => LightKind::Omni,
            Shape::Rect { .. } | Shape::Ellipse { .. } | Shape::Triangle { .. } | Shape::Vpl => LightKind::Oriented,
            Shape::Sun { .. } | Shape::Env { .. } => LightKind::Directional,
        }
    }

    /// Delta emitters are sampled exactly (one point or direction): no noise of their own.
    pub fn is_delta(&self) -> bool {
        match self.shape {
            Shape::Point | Shape::Vpl => true,
            Shape::Sun { cos_half } => cos_half >= 1.0,
            _ => false,
        }
    }

    /// Area of the emitting surface (0 for points, suns and regions).
    pub fn area(&self) -> f32 {
        match self.shape {
            Shape::Sphere { radius, .. } => 4.0 * std::f32::consts::PI * radius * radius,
            Shape::Rect { ex, ey, .. } => ex.cross(ey).length(),
            Shape::Ellipse { ax, ay } => std::f32::consts::PI * ax.length() * ay.length(),
            Shape::Triangle { a, b, c, .. } => 0.5 * (b - a).cross(c - a).length(),
            _ => 0.0,
        }
    }

    /// Bounds of the emitter as a light-tree leaf.
    pub fn leaf(&self, set: &EmitterSet) -> LeafBounds {
        let kind = self.kind();
        let spot_cone = || if self.spot.is_spot() { Cone::spot(self.normal, self.spot.cos_half) } else { Cone::FULL };
        let (bbox, cone, intensity) = match self.shape {
            Shape::Point => (Aabb::point(self.position), spot_cone(), self.radiance),
            Shape::Sphere { radius, .. } => {
                let r = Vec3::new(radius, radius, radius);
                // Seen from afar a sphere of radiance L is a disk of area pi r^2: I = L pi r^2.
                let i = scale(self.radiance, std::f32::consts::PI * radius * radius);
                (Aabb { min: self.position - r, max: self.position + r }, spot_cone(), i)
            }
            Shape::Rect { corner, ex, ey } => {
                let b = Aabb::point(corner).grow(corner + ex).grow(corner + ey).grow(corner + ex + ey);
                (b, Cone::direction(self.normal), scale(self.radiance, self.area()))
            }
            Shape::Ellipse { ax, ay } => {
                let e = Vec3::new(ax.x.hypot(ay.x), ax.y.hypot(ay.y), ax.z.hypot(ay.z));
                let b = Aabb { min: self.position - e, max: self.position + e };
                (b, Cone::direction(self.normal), scale(self.radiance, self.area()))
            }
            Shape::Triangle { a, b, c, uv, texture } => {
                let mut l = self.radiance;
                if let Some(t) = set.textures.get(texture as usize) {
                    let m = t.mean_over_triangle(uv, 4);
                    l = [l[0] * m[0], l[1] * m[1], l[2] * m[2]];
                }
                let bb = Aabb::point(a).grow(b).grow(c);
                (bb, Cone::direction(self.normal), scale(l, self.area()))
            }
            Shape::Sun { cos_half } => {
                let b = if cos_half >= 1.0 { Aabb::point(self.position) } else { cap_box(self.position, cos_half) };
                (b, Cone::FULL, self.radiance)
            }
            Shape::Env { region } => {
                let r = &set.env_regions[region as usize];
                (Aabb { min: r.dir_min, max: r.dir_max }, Cone::FULL, r.irradiance)
            }
            Shape::Vpl => (Aabb::point(self.position), Cone::direction(self.normal), self.radiance),
        };
        LeafBounds { kind, bbox, cone, intensity }
    }

    /// Whether shading point `x` may receive light from this emitter: false when `x` lies within
    /// `eps` of a one-sided planar emitter's plane (or behind it). Such a point lies on the
    /// emitter itself (a shading point on an emissive triangle, found by a ray in f32): rounded a
    /// hair onto the emitting side, it would see its own triangle fill half its sky at distance
    /// zero, where no shadow ray can stop it (emissive surfaces of a faceted sphere came out 13%
    /// too bright so). A point on the plane receives nothing from it anyway (cos = 0).
    #[inline]
    pub fn faces(&self, x: Vec3, eps: f32) -> bool {
        let o = match self.shape {
            Shape::Triangle { a, .. } => a,
            Shape::Rect { corner, .. } => corner,
            Shape::Ellipse { .. } => self.position,
            _ => return true,
        };
        self.normal.dot(x - o) > eps
    }

    /// A point of the emitter as seen from shading point `x` with uniforms `u`, or `None` when
    /// the emitter sends nothing towards x (x behind a one-sided shape, outside a spot cone,
    /// inside a sphere, a degenerate shape). `min_distance` clamps the inverse square of delta
    /// lights (VPLs: their group's clamp distance).
    pub fn sample(&self, set: &EmitterSet, x: Vec3, u: [f32; 3], min_distance: f32) -> Option<EmitterSample> {
        let uv = [u[0], u[1]];
        match self.shape {
            Shape::Point => {
                let (wi, dist) = towards(x, self.position)?;
                let att = self.spot_attenuation(-wi);
                if att <= 0.0 {
                    return None;
                }
                let dc = dist.max(min_distance);
                Some(EmitterSample { wi, dist, value: scale(self.radiance, att / (dc * dc)), pdf: f32::INFINITY })
            }
            Shape::Vpl => {
                let (wi, dist) = towards(x, self.position)?;
                let cos_e = self.normal.dot(-wi);
                if cos_e <= 0.0 {
                    return None;
                }
                let dc = dist.max(min_distance);
                Some(EmitterSample { wi, dist, value: scale(self.radiance, cos_e / (dc * dc)), pdf: f32::INFINITY })
            }
            Shape::Sphere { radius, soft } => {
                let s = if soft {
                    facing_disk(x, self.position, radius, uv)?
                } else {
                    let s = sample_sphere(x, self.position, radius, uv)?;
                    (s.point, s.pdf)
                };
                // The spot cone at the direction the light leaves the sampled point (as Cycles):
                // the cone's edge is softened by the light's size.
                let att = self.spot_attenuation((x - s.0).normalized());
                if att <= 0.0 {
                    return None;
                }
                self.finish(x, s.0, s.1, scale(self.radiance, att))
            }
            Shape::Rect { corner, ex, ey } => {
                if self.normal.dot(x - corner) <= 0.0 {
                    return None;
                }
                let s = sample_rectangle(x, corner, ex, ey, uv)?;
                self.finish(x, s.point, s.pdf, self.radiance)
            }
            Shape::Ellipse { ax, ay } => {
                if self.normal.dot(x - self.position) <= 0.0 {
                    return None;
                }
                let s = sample_ellipse(x, self.position, ax, ay, uv)?;
                self.finish(x, s.point, s.pdf, self.radiance)
            }
            Shape::Triangle { a, b, c, uv: tuv, texture } => {
                if self.normal.dot(x - a) <= 0.0 {
                    return None;
                }
                let s = sample_triangle(x, a, b, c, uv)?;
                let mut l = self.radiance;
                if let Some(t) = set.textures.get(texture as usize) {
                    let w = barycentric(a, b, c, s.point);
                    let st = [
                        w[0] * tuv[0][0] + w[1] * tuv[1][0] + w[2] * tuv[2][0],
                        w[0] * tuv[0][1] + w[1] * tuv[1][1] + w[2] * tuv[2][1],
                    ];
                    let m = t.sample(st);
                    l = [l[0] * m[0], l[1] * m[1], l[2] * m[2]];
                }
                self.finish(x, s.point, s.pdf, l)
            }
            Shape::Sun { cos_half } => {
                if cos_half >= 1.0 {
                    return Some(EmitterSample {
                        wi: self.position,
                        dist: f32::INFINITY,
                        value: self.radiance,
                        pdf: f32::INFINITY,
                    });
                }
                let (wi, pdf) = sample_cone(self.position, cos_half, uv);
                if !(pdf > 0.0) {
                    return None;
                }
                // Radiance E / (pi sin^2 a): the irradiance at normal incidence is E.
                let l = (sun_radiance_scale(cos_half) / pdf as f64) as f32;
                Some(EmitterSample { wi, dist: f32::INFINITY, value: scale(self.radiance, l), pdf })
            }
            Shape::Env { region } => {
                let env = set.env.as_ref()?;
                let (wi, pdf, l) = env.sample(&set.env_regions[region as usize], u)?;
                if !(pdf > 0.0) {
                    return None;
                }
                Some(EmitterSample { wi, dist: f32::INFINITY, value: scale(l, 1.0 / pdf), pdf })
            }
        }
    }

    /// Where the ray from `x` along unit `w` meets this emitter's emitting side, with the
    /// radiance it sends back along the ray and the density `sample` gives that direction
    /// (issue 14: BSDF samples that find an emitter). `None` for delta emitters (no ray finds
    /// them), a miss, the back of a one-sided shape, and wherever `sample` sends nothing
    /// (x inside a sphere, outside a spot cone). Environment regions answer for the
    /// directions of their own pixels.
    pub fn hit(&self, set: &EmitterSet, x: Vec3, w: Vec3) -> Option<EmitterHit> {
        let (xd, wd) = (DVec3::from(x), DVec3::from(w));
        let surface = |y: DVec3, pdf: f32, l: Rgb| -> Option<EmitterHit> {
            let dist = (y - xd).length() as f32;
            if !(dist > 0.0 && dist.is_finite()) {
                return None;
            }
            Some(EmitterHit { dist, radiance: l, pdf })
        };
        match self.shape {
            Shape::Point | Shape::Vpl => None,
            Shape::Sphere { radius, soft } => {
                let c = DVec3::from(self.position);
                let y = if soft {
                    // The disk through c facing x (`facing_disk`).
                    let to_c = c - xd;
                    let d = to_c.length();
                    if !(d > 0.0) {
                        return None;
                    }
                    let axis = to_c * (1.0 / d);
                    let cw = wd.dot(axis);
                    if !(cw > 0.0) {
                        return None;
                    }
                    let y = xd + wd * (d / cw);
                    if (y - c).length_squared() > (radius as f64) * (radius as f64) {
                        return None;
                    }
                    y
                } else {
                    xd + wd * ray_sphere(xd, wd, c, radius as f64)?
                };
                let pdf = if soft {
                    let (d, r) = ((c - xd).length(), radius as f64);
                    let cos_max = (d / (d * d + r * r).sqrt()) as f32;
                    crate::shapes::cone_pdf((c - xd).to_f32(), cos_max, w)
                } else {
                    sphere_pdf(x, self.position, radius, w)
                };
                let att = self.spot_attenuation((xd - y).normalized_recip().to_f32());
                if att <= 0.0 {
                    return None;
                }
                surface(y, pdf, scale(self.radiance, att))
            }
            Shape::Rect { corner, ex, ey } => {
                let (o, ex, ey) = (DVec3::from(corner), DVec3::from(ex), DVec3::from(ey));
                let y = self.plane_hit(xd, wd, o)?;
                let d = y - o;
                let (s, t) = (d.dot(ex) / ex.length_squared(), d.dot(ey) / ey.length_squared());
                if !((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t)) {
                    return None;
                }
                surface(y, rectangle_pdf(x, corner, ex.to_f32(), ey.to_f32(), y.to_f32()), self.radiance)
            }
            Shape::Ellipse { ax, ay } => {
                let (o, axd, ayd) = (DVec3::from(self.position), DVec3::from(ax), DVec3::from(ay));
                let y = self.plane_hit(xd, wd, o)?;
                let d = y - o;
                let (s, t) = (d.dot(axd) / axd.length_squared(), d.dot(ayd) / ayd.length_squared());
                if s * s + t * t > 1.0 {
                    return None;
                }
                surface(y, ellipse_pdf(x, self.position, ax, ay, y.to_f32()), self.radiance)
            }
            Shape::Triangle { a, b, c, uv: tuv, texture } => {
                let y = self.triangle_hit(xd, wd, a, b, c)?;
                let yf = y.to_f32();
                let mut l = self.radiance;
                if let Some(t) = set.textures.get(texture as usize) {
                    let wb = barycentric(a, b, c, yf);
                    let st = [
                        wb[0] * tuv[0][0] + wb[1] * tuv[1][0] + wb[2] * tuv[2][0],
                        wb[0] * tuv[0][1] + wb[1] * tuv[1][1] + wb[2] * tuv[2][1],
                    ];
                    let m = t.sample(st);
                    l = [l[0] * m[0], l[1] * m[1], l[2] * m[2]];
                }
                surface(y, triangle_pdf(x, a, b, c, yf), l)
            }
            Shape::Sun { cos_half } => {
                if cos_half >= 1.0 {
                    return None;
                }
                let pdf = crate::shapes::cone_pdf(self.position, cos_half, w);
                if !(pdf > 0.0) {
                    return None;
                }
                let l = sun_radiance_scale(cos_half) as f32;
                Some(EmitterHit { dist: f32::INFINITY, radiance: scale(self.radiance, l), pdf })
            }
            Shape::Env { region } => {
                let env = set.env.as_ref()?;
                let pdf = env.pdf(set.env_regions.get(region as usize)?, w);
                if !(pdf > 0.0) {
                    return None;
                }
                Some(EmitterHit { dist: f32::INFINITY, radiance: env.radiance(w), pdf })
            }
        }
    }

    /// Where the ray meets the plane through `o` of a one-sided shape from its emitting side.
    #[inline]
    fn plane_hit(&self, x: DVec3, w: DVec3, o: DVec3) -> Option<DVec3> {
        let n = DVec3::from(self.normal);
        let (h, dn) = (n.dot(x - o), n.dot(w));
        if !(h > 0.0 && dn < 0.0) {
            return None;
        }
        let t = -h / dn;
        if t.is_finite() {
            Some(x + w * t)
        } else {
            None
        }
    }

    /// Ray and one-sided triangle (Moller and Trumbore 1997, in f64), front side only.
    #[inline]
    fn triangle_hit(&self, x: DVec3, w: DVec3, a: Vec3, b: Vec3, c: Vec3) -> Option<DVec3> {
        let n = DVec3::from(self.normal);
        let (a, b, c) = (DVec3::from(a), DVec3::from(b), DVec3::from(c));
        if !(n.dot(x - a) > 0.0 && n.dot(w) < 0.0) {
            return None;
        }
        let (e1, e2) = (b - a, c - a);
        let p = w.cross(e2);
        let det = e1.dot(p);
        if det == 0.0 || !det.is_finite() {
            return None;
        }
        let inv = 1.0 / det;
        let s = x - a;
        let u = s.dot(p) * inv;
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        let q = s.cross(e1);
        let v = w.dot(q) * inv;
        if !(v >= 0.0 && u + v <= 1.0) {
            return None;
        }
        let t = e2.dot(q) * inv;
        if t > 0.0 && t.is_finite() {
            Some(x + w * t)
        } else {
            None
        }
    }

    /// Spot attenuation for a direction `w` leaving the light (1 without a spot cone).
    #[inline]
    fn spot_attenuation(&self, w: Vec3) -> f32 {
        if self.spot.is_spot() {
            self.spot.attenuation(self.normal, w)
        } else {
            1.0
        }
    }

    /// The sample of a surface point `y` with solid-angle pdf `pdf` and radiance `l`: one-sided
    /// shapes emit only on their normal's side.
    #[inline]
    fn finish(&self, x: Vec3, y: Vec3, pdf: f32, l: Rgb) -> Option<EmitterSample> {
        if !(pdf > 0.0) || !pdf.is_finite() {
            return None;
        }
        let (wi, dist) = towards(x, y)?;
        if !matches!(self.shape, Shape::Sphere { .. }) && self.normal.dot(-wi) <= 0.0 {
            return None;
        }
        let v = scale(l, 1.0 / pdf);
        if !(v[0].is_finite() && v[1].is_finite() && v[2].is_finite()) {
            return None;
        }
        Some(EmitterSample { wi, dist, value: v, pdf })
    }
}

/// A point of the disk of radius `r` around `c` facing `x` (Cycles' point light with Soft
/// Falloff), uniform in the cone the disk subtends from x: (point, solid-angle pdf). `None`
/// at the centre itself.
fn facing_disk(x: Vec3, c: Vec3, r: f32, u: [f32; 2]) -> Option<(Vec3, f32)> {
    let to_c = c - x;
    let d = to_c.length();
    if !(d > 0.0) {
        return None;
    }
    let axis = to_c / d;
    let (d64, r64) = (d as f64, r as f64);
    let cos_max = (d64 / (d64 * d64 + r64 * r64).sqrt()) as f32;
    let (w, pdf) = sample_cone(axis, cos_max, u);
    let cw = w.dot(axis);
    if !(cw > 0.0 && pdf > 0.0) {
        return None;
    }
    // Where the direction meets the disk's plane (through c, normal `axis`).
    Some((x + w * (d / cw), pdf))
}

/// A sun's radiance per unit irradiance, 1 / (pi sin^2 a), for a cone of half-angle a:
/// its irradiance at normal incidence is then the light's.
#[inline]
fn sun_radiance_scale(cos_half: f32) -> f64 {
    let sin2 = (1.0 - cos_half as f64 * cos_half as f64).max(1e-30);
    1.0 / (std::f64::consts::PI * sin2)
}

/// Distance to where the ray from `x` along unit `w` enters the sphere (c, r) from outside,
/// `None` on a miss or from inside (a point inside a sphere light gets nothing from it, as
/// `sample_sphere`).
#[inline]
fn ray_sphere(x: DVec3, w: DVec3, c: DVec3, r: f64) -> Option<f64> {
    let oc = x - c;
    let cc = oc.length_squared() - r * r;
    if !(cc > 0.0) {
        return None;
    }
    let b = oc.dot(w);
    if b >= 0.0 {
        return None;
    }
    // Distance to the line's nearest point, squared, against r^2 (no cancellation of b^2 - cc).
    let perp = oc - w * b;
    let disc = r * r - perp.length_squared();
    if disc < 0.0 {
        return None;
    }
    // The nearer root cc / (-b + sqrt(disc)), which does not cancel.
    let t = cc / (-b + disc.sqrt());
    if t > 0.0 && t.is_finite() {
        Some(t)
    } else {
        None
    }
}

/// Unit direction and distance from x to y (`None` when they coincide).
#[inline]
fn towards(x: Vec3, y: Vec3) -> Option<(Vec3, f32)> {
    let d = y - x;
    let dist = d.length();
    if dist > 0.0 && dist.is_finite() {
        Some((d / dist, dist))
    } else {
        None
    }
}

/// Barycentric coordinates of a point `p` of triangle abc (least squares, clamped).
fn barycentric(a: Vec3, b: Vec3, c: Vec3, p: Vec3) -> [f32; 3] {
    let (e1, e2, ep) = (b - a, c - a, p - a);
    let (d11, d12, d22) = (e1.dot(e1) as f64, e1.dot(e2) as f64, e2.dot(e2) as f64);
    let (dp1, dp2) = (ep.dot(e1) as f64, ep.dot(e2) as f64);
    let det = d11 * d22 - d12 * d12;
    if !(det > 0.0) {
        return [1.0, 0.0, 0.0];
    }
    let v = ((d22 * dp1 - d12 * dp2) / det).clamp(0.0, 1.0);
    let w = ((d11 * dp2 - d12 * dp1) / det).clamp(0.0, 1.0 - v);
    [(1.0 - v - w) as f32, v as f32, w as f32]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cap_box_holds_every_direction_of_the_cap() {
        let mut rng = 1u64;
        let mut next = || {
            rng = crate::sampler::splitmix64(rng);
            (rng >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..200 {
            let axis = Vec3::new(next() as f32 - 0.5, next() as f32 - 0.5, next() as f32 - 0.5).normalized();
            let cos_half = (1.0 - 2.0 * next()) as f32;
            let b = cap_box(axis, cos_half);
            for _ in 0..200 {
                let (w, _) = sample_cone(axis, cos_half, [next() as f32, next() as f32]);
                assert!(b.contains(w), "{axis:?} {cos_half}: {w:?} outside {b:?}");
            }
        }
    }

    #[test]
    fn barycentric_recovers_the_weights() {
        let (a, b, c) = (Vec3::new(0.0, 0.0, 0.0), Vec3::new(2.0, 0.0, 0.0), Vec3::new(0.0, 3.0, 1.0));
        let p = a * 0.2 + b * 0.5 + c * 0.3;
        let w = barycentric(a, b, c, p);
        assert!((w[0] - 0.2).abs() < 1e-5 && (w[1] - 0.5).abs() < 1e-5 && (w[2] - 0.3).abs() < 1e-5);
    }
}
