//! Cluster geometry and the pure-geometry bounds built on it: the axis-aligned box and the
//! cone of directions of a light cluster, and upper bounds of the cosine between an axis
//! (or a cone of axes) and every vector of a box of vectors (Walter et al. 2005, section 4.1).
//!
//! Every bound is computed in f64 and widened by a small slack, because the quantity it
//! bounds is evaluated in f32 (`shading::geometry`): a bound that is "exact" in real
//! arithmetic can still sit one f32 ulp below the rounded value, and a bound below the true
//! maximum silently breaks the error guarantee. The slacks are tiny (1e-5 relative, 1e-5 rad)
//! compared with 2%.
//!
//! Layer 2 (see `lib.rs`): uses `vec3` only. The cluster bounds `M_ub G_ub` that need the
//! shading parameters and materials live in `bounds.rs`; the material bounds in `brdf.rs`.

use std::f64::consts::PI;

use crate::vec3::{DVec3, Vec3};

/// Relative widening of every returned bound (covers f32 evaluation of the bounded term).
pub(crate) const REL_SLACK: f64 = 1e-5;
/// Angular widening in radians (f32 axes and normals are not exactly unit, acos near 1).
const ANGLE_SLACK: f64 = 1e-5;
/// Relative widening of re-boxed intervals (f32 rounding of `x - p`, about 6e-8 relative).
pub(crate) const BOX_SLACK: f64 = 1e-6;
/// `cos(ANGLE_SLACK)` and `sin(ANGLE_SLACK)` (to double precision) for the angle-sum form of the cone bounds.
const COS_ANGLE_SLACK: f64 = 0.999_999_999_95;
const SIN_ANGLE_SLACK: f64 = 9.999_999_999_833_333e-6;

/// acos that tolerates dots a rounding step outside [-1, 1] (never NaN).
#[inline]
fn safe_acos(c: f64) -> f64 {
    c.clamp(-1.0, 1.0).acos()
}

/// Orthonormal frame whose third axis is `n` (unit). Duff et al. 2017: no branch on a
/// "least aligned axis", and exact for n = +Z and n = -Z (copysign keeps 1/(s+z) finite).
#[inline]
pub(crate) fn frame(n: DVec3) -> (DVec3, DVec3) {
    let s = 1.0f64.copysign(n.z);
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (DVec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x), DVec3::new(b, s + n.y * n.y * a, -n.y))
}

/// Axis-aligned bounding box. A single light is a zero-size box (min == max).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    pub min: Vec3,
    pub max: Vec3,
}

impl Aabb {
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::new(f32::INFINITY, f32::INFINITY, f32::INFINITY),
        max: Vec3::new(f32::NEG_INFINITY, f32::NEG_INFINITY, f32::NEG_INFINITY),
    };

    #[inline]
    pub fn point(p: Vec3) -> Aabb {
        Aabb { min: p, max: p }
    }
    #[inline]
    pub fn union(self, o: Aabb) -> Aabb {
        Aabb { min: self.min.min(o.min), max: self.max.max(o.max) }
    }
    #[inline]
    pub fn grow(self, p: Vec3) -> Aabb {
        Aabb { min: self.min.min(p), max: self.max.max(p) }
    }
    /// The box's centre (`min + (max - min) / 2`, exact for boxes far from the origin).
    #[inline]
    pub fn center(&self) -> Vec3 {
        self.min + (self.max - self.min) * 0.5
    }
    /// Squared diagonal (the `a_C^2` of the cluster metric); 0 for an empty box.
    #[inline]
    pub fn diagonal_squared(&self) -> f32 {
        if self.min.x > self.max.x {
            return 0.0;
        }
        (self.max - self.min).length_squared()
    }
    #[inline]
    pub fn contains(&self, p: Vec3) -> bool {
        p.x >= self.min.x
            && p.x <= self.max.x
            && p.y >= self.min.y
            && p.y <= self.max.y
            && p.z >= self.min.z
            && p.z <= self.max.z
    }
    /// Distance from `p` to the closest point of the box (0 inside), in f64.
    pub fn distance(&self, p: Vec3) -> f64 {
        let (lo, hi, q) = (DVec3::from(self.min), DVec3::from(self.max), DVec3::from(p));
        let dx = (lo.x - q.x).max(0.0).max(q.x - hi.x);
        let dy = (lo.y - q.y).max(0.0).max(q.y - hi.y);
        let dz = (lo.z - q.z).max(0.0).max(q.z - hi.z);
        (dx * dx + dy * dy + dz * dz).sqrt()
    }
    /// The box of the vectors from `p` to the box's points, `[min - p, max - p]` in f64
    /// (towards the lights: material bounds); `None`: the box itself (a box of directions).
    #[inline]
    pub fn vectors_from(&self, p: Option<Vec3>) -> (DVec3, DVec3) {
        match p {
            Some(p) => {
                let q = DVec3::from(p);
                (DVec3::from(self.min) - q, DVec3::from(self.max) - q)
            }
            None => (DVec3::from(self.min), DVec3::from(self.max)),
        }
    }
    /// The box of the vectors from the box's points to `p`, `[p - max, p - min]` in f64
    /// (away from the lights: emitter cosines and spot cones).
    #[inline]
    pub fn vectors_to(&self, p: Vec3) -> (DVec3, DVec3) {
        let q = DVec3::from(p);
        (q - DVec3::from(self.max), q - DVec3::from(self.min))
    }
}

/// Cone of directions: every direction within `acos(cos_half)` of `axis`.
/// `cos_half <= -1` is the whole sphere.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cone {
    pub axis: Vec3,
    pub cos_half: f32,
}

/// f32 cosine that is never above the f64 one: the stored cone is never narrower.
#[inline]
fn cos_round_down(c: f64) -> f32 {
    let v = c as f32;
    if (v as f64) > c {
        v.next_down()
    } else {
        v
    }
}

impl Cone {
    /// The whole sphere of directions (omni lights without a spot cone).
    pub const FULL: Cone = Cone { axis: Vec3::new(0.0, 0.0, 1.0), cos_half: -1.0 };

    /// A single direction.
    #[inline]
    pub fn direction(axis: Vec3) -> Cone {
        Cone { axis, cos_half: 1.0 }
    }
    /// A cone of half-angle `acos(cos_half)` (a spot light); `cos_half <= -1` is everything.
    #[inline]
    pub fn new(axis: Vec3, cos_half: f32) -> Cone {
        if cos_half <= -1.0 || axis == Vec3::ZERO {
            Cone::FULL
        } else {
            Cone { axis, cos_half: cos_half.min(1.0) }
        }
    }
    /// The cone of a spot light, widened by 1e-6 in cosine: `Spot::attenuation` tests
    /// `axis.w - cos_half > 0` in f32, which near a narrow cone's edge can pass for
    /// directions up to ~sqrt(2 ulp) rad outside it.
    #[inline]
    pub fn spot(axis: Vec3, cos_half: f32) -> Cone {
        Cone::new(axis, if cos_half <= -1.0 { cos_half } else { cos_half.min(1.0) - 1e-6 })
    }
    #[inline]
    pub fn is_full(&self) -> bool {
        self.cos_half <= -1.0
    }
    /// Half-angle in radians, in [0, pi].
    #[inline]
    pub fn half_angle(&self) -> f64 {
        safe_acos(self.cos_half as f64)
    }

    /// Smallest cone (up to the slack) around both: the new half-angle is
    /// `(h_a + h_b + theta) / 2` when neither contains the other. The axis is found by
    /// rotating a's axis towards b's, then the half-angle is *recomputed* from the
    /// rounded f32 axis, so the result contains both cones whatever the rounding did.
    pub fn union(self, o: Cone) -> Cone {
        if self.is_full() || o.is_full() {
            return Cone::FULL;
        }
        let (ha, hb) = (self.half_angle(), o.half_angle());
        let (a, b) = (DVec3::from(self.axis).normalized_recip(), DVec3::from(o.axis).normalized_recip());
        let d = a.dot(b);
        let theta = safe_acos(d);
        if theta + hb <= ha {
            return self.widened(ANGLE_SLACK * 0.1 * (theta > 0.0) as u8 as f64);
        }
        if theta + ha <= hb {
            return o.widened(ANGLE_SLACK * 0.1 * (theta > 0.0) as u8 as f64);
        }
        let h = 0.5 * (ha + hb + theta);
        if h >= PI - 1e-6 {
            return Cone::FULL;
        }
        // Direction in the plane of a and b, perpendicular to a. For opposite (or equal)
        // axes the plane is undefined: any perpendicular works, take the frame's.
        let perp = b - a * d;
        let pl = perp.length();
        let perp = if pl > 1e-9 { perp * (1.0 / pl) } else { frame(a).0 };
        let rot = h - ha;
        let axis = (a * rot.cos() + perp * rot.sin()).to_f32().normalized();
        let ax = DVec3::from(axis).normalized_recip();
        let need = (safe_acos(ax.dot(a)) + ha).max(safe_acos(ax.dot(b)) + hb) + ANGLE_SLACK * 0.1;
        if need >= PI {
            return Cone::FULL;
        }
        Cone { axis, cos_half: cos_round_down(need.cos()) }
    }

    fn widened(self, by: f64) -> Cone {
        if by == 0.0 {
            return self;
        }
        let h = self.half_angle() + by;
        if h >= PI {
            Cone::FULL
        } else {
            Cone { axis: self.axis, cos_half: cos_round_down(h.cos()) }
        }
    }
}

/// A box of vectors `[vmin, vmax]` as centre and half-extent, for the interval of `u.v`
/// over the box along any direction `u` (the "re-boxing" of the seed in another frame).
pub(crate) struct VectorBox {
    c: DVec3,
    ca: DVec3,
    ha: DVec3,
}

impl VectorBox {
    #[inline]
    pub(crate) fn new(vmin: DVec3, vmax: DVec3) -> VectorBox {
        let c = (vmin + vmax) * 0.5;
        let h = (vmax - vmin) * 0.5;
        VectorBox { c, ca: c.abs(), ha: h.abs() }
    }
    /// Interval of `u.v` over the box: `u.c +- |u|.h`, widened by `rel` relative to the box
    /// coordinates (and a denormal, so it is never a single point) for rounding.
    #[inline]
    fn interval(&self, u: DVec3, rel: f64) -> (f64, f64) {
        let ua = u.abs();
        let mid = u.dot(self.c);
        let rad = ua.dot(self.ha);
        let e = rel * (ua.dot(self.ca) + rad) + 1e-300;
        (mid - rad - e, mid + rad + e)
    }
}

#[inline]
fn holds_zero((lo, hi): (f64, f64)) -> bool {
    lo <= 0.0 && hi >= 0.0
}

/// Smallest absolute value over an interval.
#[inline]
fn min_abs((lo, hi): (f64, f64)) -> f64 {
    if holds_zero((lo, hi)) {
        0.0
    } else {
        lo.abs().min(hi.abs())
    }
}

/// Upper bound of `cos(axis, v)` over every vector `v` in the box `[vmin, vmax]`
/// (seed: re-box in a frame whose z is `axis`; `cos <= z_max / sqrt(x_min^2 + y_min^2 + z_max^2)`,
/// 0 when z_max <= 0). A box holding the zero vector gives 1: a light on the shading
/// point has an arbitrary direction (shading.rs falls back to `-normal`).
/// The result is in [0, 1 + 1e-5]; `axis` need not be exactly unit.
pub fn cos_bound_box(axis: Vec3, vmin: Vec3, vmax: Vec3) -> f64 {
    cos_bound_box_unit(DVec3::from(axis).normalized_recip(), DVec3::from(vmin), DVec3::from(vmax))
}

/// A unit axis with its orthonormal frame, built once for many box queries against the same
/// axis (a material's normal, view and mirror directions against every cluster of a cut).
#[derive(Clone, Copy, Debug)]
pub(crate) struct AxisFrame {
    t: DVec3,
    b: DVec3,
    n: DVec3,
}

impl AxisFrame {
    /// `axis` need not be unit; a zero axis makes every box "any angle".
    #[inline]
    pub(crate) fn new(axis: DVec3) -> AxisFrame {
        let n = axis.normalized_recip();
        let (t, b) = if n.dot(n) == 0.0 { (DVec3::ZERO, DVec3::ZERO) } else { frame(n) };
        AxisFrame { t, b, n }
    }
    /// Where the box lies seen from the axis (seed: re-box in the axis' frame). Unlike
    /// `cos_bound_box` there is no slack in a cosine (which near 1 is an angular slack of
    /// ~sqrt(2 slack)); the re-boxed intervals are widened by `rel` relative to the box
    /// coordinates, i.e. about `rel` radians. For the sharp glossy lobes of `brdf.rs`.
    #[inline]
    pub(crate) fn box_angle(&self, bx: &VectorBox, rel: f64) -> BoxAngle {
        if self.n.dot(self.n) == 0.0 {
            return BoxAngle::Any;
        }
        let z = bx.interval(self.n, rel);
        let (x, y) = (bx.interval(self.t, rel), bx.interval(self.b, rel));
        if holds_zero(x) && holds_zero(y) && holds_zero(z) {
            return BoxAngle::Any;
        }
        if z.1 <= 0.0 {
            return BoxAngle::Behind;
        }
        let (xm, ym) = (min_abs(x), min_abs(y));
        BoxAngle::Within { rho: (xm * xm + ym * ym).sqrt(), z: z.1 }
    }
}

/// A box of vectors as seen from an axis (`AxisFrame::box_angle`): the smallest angle between
/// the axis and a vector of the box is at least `angle()`. The cosine forms below replace
/// `atan2` and `cos` (most of the cost of a material bound) by one square root.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum BoxAngle {
    /// The box holds the zero vector (or the axis is zero): the lower bound is 0.
    Any,
    /// Every vector is at or beyond a right angle (the lower bound reported is pi).
    Behind,
    /// The angle is at least `atan2(rho, z)`, `rho >= 0`, `z > 0`.
    Within { rho: f64, z: f64 },
}

impl BoxAngle {
    /// The lower bound of the angle itself (0; pi for `Behind`, meaning only "cos <= 0").
    #[cfg(test)]
    pub(crate) fn angle(self) -> f64 {
        match self {
            BoxAngle::Any => 0.0,
            BoxAngle::Behind => PI,
            BoxAngle::Within { rho, z } => rho.atan2(z),
        }
    }
    /// `cos(max(0, min(angle, pi/2) - slack))`, given `(cos slack, sin slack)`: the largest
    /// cosine of the box's directions to the axis after widening by `slack` (in [0, 1]).
    /// `Behind` is capped at a right angle, so it gives `sin slack`.
    #[inline]
    pub(crate) fn cos_widened(self, (cs, ss): (f64, f64)) -> f64 {
        match self {
            BoxAngle::Any => 1.0,
            BoxAngle::Behind => ss,
            // theta = atan2(rho, z) in [0, pi/2); theta <= s (tan theta <= tan s) gives 1, else
            // cos(theta - s) = cos theta cos s + sin theta sin s.
            BoxAngle::Within { rho, z } if rho * cs <= z * ss => 1.0,
            BoxAngle::Within { rho, z } => ((z * cs + rho * ss) / (rho * rho + z * z).sqrt()).min(1.0),
        }
    }
}

/// `cos_bound_box` for a unit (or zero: the bound is then 0) f64 axis.
pub(crate) fn cos_bound_box_unit(n: DVec3, vmin: DVec3, vmax: DVec3) -> f64 {
    if n.dot(n) == 0.0 {
        return 0.0;
    }
    let (t, b) = frame(n);
    cos_bound_box_frame(t, b, n, vmin, vmax)
}

/// `cos_bound_box_unit` with the frame `(t, b, n)` of the unit axis `n` given (the frame of
/// a shading normal is computed once per point, not once per cluster). The z interval is
/// computed first: a box entirely behind the plane (z_max < 0, about half of the clusters
/// a point sees) returns 0 before x and y are computed; the result is the same.
#[inline]
pub(crate) fn cos_bound_box_frame(t: DVec3, b: DVec3, n: DVec3, vmin: DVec3, vmax: DVec3) -> f64 {
    let bx = VectorBox::new(vmin, vmax);
    let z = bx.interval(n, BOX_SLACK);
    let z_max = z.1;
    if z_max < 0.0 {
        // z does not hold 0, so this is not the "box holds the zero vector" case.
        return 0.0;
    }
    let (x, y) = (bx.interval(t, BOX_SLACK), bx.interval(b, BOX_SLACK));
    if holds_zero(x) && holds_zero(y) && holds_zero(z) {
        return 1.0 + REL_SLACK;
    }
    if z_max <= 0.0 {
        return 0.0;
    }
    let (xm, ym) = (min_abs(x), min_abs(y));
    let cos = z_max / (xm * xm + ym * ym + z_max * z_max).sqrt();
    cos.min(1.0) * (1.0 + REL_SLACK)
}

/// `cos` and `sin` of `half_angle + ANGLE_SLACK` of a (non-full) cone, without acos/cos:
/// `sin(h) = sqrt(1 - cos_half^2)` (h in [0, pi], so sin h >= 0; `cos_half` is an f32, its
/// square is exact in f64) and the angle-sum formulas. `None` when `h + ANGLE_SLACK >= pi`
/// (the widened cone holds every direction).
#[inline]
fn widened_half_angle_cos_sin(cone: &Cone) -> Option<(f64, f64)> {
    let ch = (cone.cos_half as f64).clamp(-1.0, 1.0);
    if ch <= -COS_ANGLE_SLACK {
        return None;
    }
    let sh = (1.0 - ch * ch).max(0.0).sqrt();
    Some((ch * COS_ANGLE_SLACK - sh * SIN_ANGLE_SLACK, sh * COS_ANGLE_SLACK + ch * SIN_ANGLE_SLACK))
}

/// Upper bound of `max(0, cos(axis, v))` for `v` in the box *when the directions of
/// the cluster may deviate from `axis` by up to the cone's half-angle*: the emitter
/// cosine of an oriented cluster (`v` = light-to-point vectors).
pub(crate) fn cone_cos_bound(cone: &Cone, vmin: DVec3, vmax: DVec3) -> f64 {
    if cone.is_full() {
        return 1.0 + REL_SLACK;
    }
    let axis = DVec3::from(cone.axis).normalized_recip();
    if axis.dot(axis) == 0.0 {
        // cos_bound_box_unit's zero-axis case (0), then the behind-plane refinement below.
        return cone_cos_bound_from(cone, cos_bound_box_behind(axis, vmin, vmax));
    }
    // One frame of the axis for both box bounds.
    let (t, b) = frame(axis);
    let mut c = cos_bound_box_frame(t, b, axis, vmin, vmax);
    if c >= 1.0 {
        return 1.0 + REL_SLACK;
    }
    if c == 0.0 {
        // Every v is at 90 degrees or more from the axis: how much more matters once the
        // cone's half-angle is subtracted. Without this, a cluster entirely behind its
        // emitters' planes (coplanar VPLs, a wall's VPLs seen from that wall) would bound
        // at sin(half_angle) > 0 (f32 cones of equal normals keep ~3.5e-4 rad), and the
        // cut would waste its max cut size refining clusters that contribute nothing.
        c = cos_bound_box_behind_frame(t, b, axis, vmin, vmax);
    }
    cone_cos_bound_from(cone, c)
}

/// The emitter-cosine bound of `cone_cos_bound` from `c`, an upper bound of the cosine
/// between the axis and the box of vectors.
#[inline]
fn cone_cos_bound_from(cone: &Cone, c: f64) -> f64 {
    // theta_min >= acos(c) (c is an upper bound of the cosine); the closest emitter normal
    // is the half-angle h nearer, widened by ANGLE_SLACK: the bound is cos(t) with
    // t = acos(c) - (h + slack), 1 when t <= 0, 0 when t >= pi/2. Without acos/cos:
    // t <= 0 iff c >= cos(h + slack), and then (0 < t < pi)
    // cos(t) = c cos(h + slack) + sqrt(1 - c^2) sin(h + slack).
    let Some((cw, sw)) = widened_half_angle_cos_sin(cone) else { return 1.0 + REL_SLACK };
    if c >= cw {
        return 1.0 + REL_SLACK;
    }
    let v = c * cw + (1.0 - c * c).max(0.0).sqrt() * sw;
    if v <= 0.0 {
        0.0
    } else {
        v.min(1.0) * (1.0 + REL_SLACK)
    }
}

/// Upper bound (<= 0) of `cos(axis, v)` over a box of vectors that lies entirely in the
/// half-space `axis.v <= 0`: `z_max / sqrt(x_abs_max^2 + y_abs_max^2 + z_max^2)` in the
/// axis frame (z/|v| with z <= z_max < 0 is largest for the longest |v|). Returns 0 when
/// the box reaches the plane (z_max >= 0 after widening), so it is never tighter than exact.
fn cos_bound_box_behind(n: DVec3, vmin: DVec3, vmax: DVec3) -> f64 {
    let (t, b) = frame(n);
    cos_bound_box_behind_frame(t, b, n, vmin, vmax)
}

/// `cos_bound_box_behind` with the frame of `n` given.
#[inline]
fn cos_bound_box_behind_frame(t: DVec3, b: DVec3, n: DVec3, vmin: DVec3, vmax: DVec3) -> f64 {
    let bx = VectorBox::new(vmin, vmax);
    let (x, y, z) = (bx.interval(t, BOX_SLACK), bx.interval(b, BOX_SLACK), bx.interval(n, BOX_SLACK));
    let z_max = z.1;
    if z_max >= 0.0 {
        return 0.0;
    }
    let max_abs = |(lo, hi): (f64, f64)| lo.abs().max(hi.abs());
    let (xm, ym) = (max_abs(x), max_abs(y));
    let cos = z_max / (xm * xm + ym * ym + z_max * z_max).sqrt();
    // Towards 0 (looser) for rounding; never below -1. Not `clamp`: a NaN becomes -1 here.
    #[allow(clippy::manual_clamp)]
    let c = (cos * (1.0 - REL_SLACK)).max(-1.0).min(0.0);
    c
}

/// Whether some direction of the cone can fall within the box of vectors: the spot
/// term of an omni cluster whose cone is the union of its spot cones. The spot
/// attenuation is a smoothstep <= 1, so the bound is 1 inside and 0 outside.
pub(crate) fn spot_bound(cone: &Cone, vmin: DVec3, vmax: DVec3) -> f64 {
    if cone.is_full() {
        return 1.0 + REL_SLACK;
    }
    // Some direction is inside iff acos(c) - slack < h, i.e. c > cos(h + slack) (no acos).
    let Some((cw, _)) = widened_half_angle_cos_sin(cone) else { return 1.0 + REL_SLACK };
    let c = cos_bound_box_unit(DVec3::from(cone.axis).normalized_recip(), vmin, vmax);
    if c >= 1.0 || c >= cw {
        1.0 + REL_SLACK
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn box_angle_cosine_form_is_the_cosine_of_the_widened_angle() {
        // Against the atan2/cos form it replaces, over boxes near, across and behind the axis.
        let slack = 3e-7f64;
        let cs = (slack.cos(), slack.sin());
        let mut state = 7u64;
        let mut rnd = move || {
            state = crate::sampler::splitmix64(state);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut kinds = [0usize; 3];
        for _ in 0..200_000 {
            let axis = DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5);
            let scale = 10f64.powf(-6.0 * rnd());
            let c = axis * (4.0 * rnd() - 1.0) + DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * scale;
            let h = DVec3::new(rnd(), rnd(), rnd()) * (scale * 10f64.powf(-3.0 * rnd()));
            let ba = AxisFrame::new(axis).box_angle(&VectorBox::new(c - h, c + h), 2e-7);
            kinds[match ba {
                BoxAngle::Any => 0,
                BoxAngle::Behind => 1,
                BoxAngle::Within { .. } => 2,
            }] += 1;
            let want = (ba.angle().min(0.5 * PI) - slack).max(0.0).cos();
            let got = ba.cos_widened(cs);
            assert!((got - want).abs() <= 1e-14 + 1e-12 * want, "{ba:?}: {got} vs {want}");
        }
        assert!(kinds.iter().all(|&k| k > 500), "every kind of box is tried: {kinds:?}");
    }

    #[test]
    fn frame_is_orthonormal_for_plus_and_minus_z() {
        for n in [
            DVec3::new(0.0, 0.0, 1.0),
            DVec3::new(0.0, 0.0, -1.0),
            DVec3::new(0.0, 0.0, -0.0),
            DVec3::new(0.6, 0.0, 0.8),
        ] {
            let n = if n.z == 0.0 { DVec3::new(0.0, 0.0, -1.0) } else { n };
            let (t, b) = frame(n);
            for (u, v) in [(t, b), (t, n), (b, n)] {
                assert!(u.dot(v).abs() < 1e-12);
            }
            for u in [t, b] {
                assert!((u.length() - 1.0).abs() < 1e-12 && u.x.is_finite());
            }
        }
    }
    /// The acos/cos form of the cone bounds (before the angle-sum form), kept as the
    /// reference the fast form must match to rounding.
    fn cone_cos_bound_acos(cone: &Cone, vmin: DVec3, vmax: DVec3) -> f64 {
        if cone.is_full() {
            return 1.0 + REL_SLACK;
        }
        let axis = DVec3::from(cone.axis).normalized_recip();
        let mut c = cos_bound_box_unit(axis, vmin, vmax);
        if c >= 1.0 {
            return 1.0 + REL_SLACK;
        }
        if c == 0.0 {
            c = cos_bound_box_behind(axis, vmin, vmax);
        }
        let t = safe_acos(c) - cone.half_angle() - ANGLE_SLACK;
        if t <= 0.0 {
            1.0 + REL_SLACK
        } else if t >= std::f64::consts::FRAC_PI_2 {
            0.0
        } else {
            t.cos() * (1.0 + REL_SLACK)
        }
    }

    fn spot_bound_acos(cone: &Cone, vmin: DVec3, vmax: DVec3) -> f64 {
        if cone.is_full() {
            return 1.0 + REL_SLACK;
        }
        let c = cos_bound_box_unit(DVec3::from(cone.axis).normalized_recip(), vmin, vmax);
        if c >= 1.0 || safe_acos(c) - ANGLE_SLACK < cone.half_angle() {
            1.0 + REL_SLACK
        } else {
            0.0
        }
    }

    #[test]
    fn angle_sum_cone_bounds_match_the_acos_form() {
        // 2e5 random boxes of vectors and cones (half-angles 0, tiny, generic, near pi,
        // axes equal/opposite to the box direction): the acos-free bounds equal the acos
        // form up to rounding (1e-9 absolute: far below the 1e-5 slacks), so they are as
        // conservative as the property-tested originals and no looser.
        let mut st = 0x1234_5678u64;
        let mut u = || {
            st = st.wrapping_add(0x9E37_79B9_7F4A_7C15);
            (crate::sampler::splitmix64(st) >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut n, mut mid) = (0, 0);
        for _ in 0..200_000 {
            let dir = |u: &mut dyn FnMut() -> f64| {
                let z = 2.0 * u() - 1.0;
                let a = 2.0 * PI * u();
                let r = (1.0 - z * z).sqrt();
                DVec3::new(r * a.cos(), r * a.sin(), z)
            };
            let axis = dir(&mut u);
            let center = match (u() * 4.0) as u32 {
                0 => axis * (2.0 * u() + 0.1),
                1 => axis * -(2.0 * u() + 0.1),
                _ => dir(&mut u) * (3.0 * u() + 0.01),
            };
            let ext = match (u() * 3.0) as u32 {
                0 => DVec3::ZERO,
                1 => DVec3::new(u(), u(), u()) * 1e-4,
                _ => DVec3::new(u(), u(), u()) * (2.0 * u()),
            };
            let (lo, hi) = (center - ext, center + ext);
            let cos_half = match (u() * 6.0) as u32 {
                0 => 1.0,
                1 => 1.0 - 1e-7 * u() as f32,
                2 => -1.0 + 1e-5 * u() as f32,
                3 => -0.999_99,
                _ => (2.0 * u() - 1.0) as f32,
            };
            let cone = Cone { axis: axis.to_f32(), cos_half };
            let (fast, acos) = (cone_cos_bound(&cone, lo, hi), cone_cos_bound_acos(&cone, lo, hi));
            assert!(
                fast.is_finite() && (fast - acos).abs() <= 1e-9,
                "cone {cone:?} box {lo:?} {hi:?}: {fast} vs {acos}"
            );
            mid += (acos > 0.0 && acos < 1.0) as usize;
            let (a, b) = (spot_bound(&cone, lo, hi), spot_bound_acos(&cone, lo, hi));
            // The two forms may round differently exactly at the cone's edge only.
            if a != b {
                let c = cos_bound_box_unit(DVec3::from(cone.axis).normalized_recip(), lo, hi);
                assert!((safe_acos(c) - ANGLE_SLACK - cone.half_angle()).abs() < 1e-7, "spot {cone:?}: {a} vs {b}");
            }
            n += 1;
        }
        assert!(n == 200_000 && mid > 10_000, "the cases must reach the formula's middle branch ({mid})");
    }

    #[test]
    fn acos_of_rounded_dots_is_never_nan() {
        assert_eq!(safe_acos(1.0000001), 0.0);
        assert_eq!(safe_acos(-1.0000001), PI);
        let a = Cone::direction(Vec3::new(0.0, 0.0, 1.0));
        let u = a.union(a);
        assert!(!u.cos_half.is_nan() && u.cos_half > 0.9999);
        let o = a.union(Cone::direction(Vec3::new(0.0, 0.0, -1.0)));
        // Opposite axes: a cone of half-angle ~pi/2 around a perpendicular axis.
        assert!(o.is_full() || (o.cos_half.abs() < 1e-4 && o.axis.z.abs() < 1e-4), "{o:?}");
    }
}
