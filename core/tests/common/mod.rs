//! Shared helpers of the integration tests: a seeded RNG and random scenes.
#![allow(dead_code)]

use lightcuts_core::geometry::Aabb;
use lightcuts_core::lights::{LightKind, LightSet, PointLight, Spot};
use lightcuts_core::sampler::splitmix64;
use lightcuts_core::shading::ShadingPoint;
use lightcuts_core::vec3::Vec3;
use lightcuts_core::wavefront::RayBatch;

pub struct Rng(pub u64);

impl Rng {
    pub fn u64(&mut self) -> u64 {
        self.0 = splitmix64(self.0);
        self.0
    }
    /// Uniform in [0, 1).
    pub fn f(&mut self) -> f64 {
        (self.u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.f()
    }
    pub fn below(&mut self, n: usize) -> usize {
        (self.u64() % n as u64) as usize
    }
    pub fn chance(&mut self, p: f64) -> bool {
        self.f() < p
    }
    pub fn unit(&mut self) -> Vec3 {
        loop {
            let v = [self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0)];
            let l = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            if l > 1e-3 && l <= 1.0 {
                return Vec3::new((v[0] / l) as f32, (v[1] / l) as f32, (v[2] / l) as f32).normalized();
            }
        }
    }
    /// A unit normal, exactly +-Z a tenth of the time each way.
    pub fn normal(&mut self) -> Vec3 {
        match self.below(10) {
            0 => Vec3::new(0.0, 0.0, 1.0),
            1 => Vec3::new(0.0, 0.0, -1.0),
            _ => self.unit(),
        }
    }
    /// Unit vector within `angle` radians of `axis`.
    pub fn in_cone(&mut self, axis: Vec3, angle: f64) -> Vec3 {
        let c = 1.0 - self.f() * (1.0 - angle.cos());
        let s = (1.0 - c * c).max(0.0).sqrt();
        let phi = self.range(0.0, std::f64::consts::TAU);
        let a = [axis.x as f64, axis.y as f64, axis.z as f64];
        let sg = 1.0f64.copysign(a[2]);
        let k = -1.0 / (sg + a[2]);
        let b = a[0] * a[1] * k;
        let t = [1.0 + sg * a[0] * a[0] * k, sg * b, -sg * a[0]];
        let u = [b, sg + a[1] * a[1] * k, -a[1]];
        let (x, y) = (s * phi.cos(), s * phi.sin());
        Vec3::new(
            (x * t[0] + y * u[0] + c * a[0]) as f32,
            (x * t[1] + y * u[1] + c * a[1]) as f32,
            (x * t[2] + y * u[2] + c * a[2]) as f32,
        )
        .normalized()
    }
    pub fn vec(&mut self, s: f64) -> Vec3 {
        Vec3::new(self.range(-s, s) as f32, self.range(-s, s) as f32, self.range(-s, s) as f32)
    }
}

/// A mixed scene above the plane z = 0 with spots, shadowless and black lights.
pub fn scene(n: usize, seed: u64) -> LightSet {
    let mut r = Rng(seed);
    let mut v = Vec::with_capacity(n);
    for i in 0..n {
        let kind = match r.below(10) {
            0..=3 => LightKind::Oriented,
            4..=7 => LightKind::Omni,
            _ => LightKind::Directional,
        };
        let position = if kind == LightKind::Directional {
            let mut d = r.unit();
            d.z = d.z.abs() + 0.05;
            d.normalized()
        } else {
            Vec3::new(r.range(-5.0, 5.0) as f32, r.range(-5.0, 5.0) as f32, r.range(0.5, 4.0) as f32)
        };
        let mut normal = r.unit();
        if kind == LightKind::Oriented && normal.z > 0.0 {
            normal = -normal;
        }
        let spot = if kind == LightKind::Omni && r.chance(0.4) {
            Spot {
                cos_half: r.range(0.0, 0.95) as f32,
                smooth_inv: if r.chance(0.5) { f32::INFINITY } else { r.range(1.0, 20.0) as f32 },
            }
        } else {
            Spot::NONE
        };
        let s = if r.chance(0.03) { 0.0 } else { r.range(0.05, 2.0) as f32 };
        let scale = if kind == LightKind::Directional { 0.05 } else { 1.0 };
        let intensity =
            [s * scale, (s * r.range(0.3, 1.0) as f32) * scale, if i % 11 == 0 { 0.0 } else { s * 0.5 * scale }];
        v.push(PointLight { kind, position, normal, intensity, spot, cast_shadow: !r.chance(0.1), touching: false });
    }
    LightSet { lights: v }
}

pub fn points(n: usize, seed: u64) -> Vec<ShadingPoint> {
    let mut r = Rng(seed);
    (0..n)
        .map(|_| {
            let nrm = if r.chance(0.7) { Vec3::new(0.0, 0.0, 1.0) } else { r.in_cone(Vec3::new(0.0, 0.0, 1.0), 1.2) };
            ShadingPoint::new(
                Vec3::new(r.range(-6.0, 6.0) as f32, r.range(-6.0, 6.0) as f32, r.range(0.0, 0.3) as f32),
                nrm,
                nrm,
                [0.8, 0.6, 0.3],
            )
        })
        .collect()
}

/// A point of the box: a corner coordinate a quarter of the time per axis, else uniform.
pub fn point_in(r: &mut Rng, b: &Aabb) -> Vec3 {
    let l = |r: &mut Rng, a: f32, c: f32| match r.below(8) {
        0 => a,
        1 => c,
        _ => (a as f64 + (c as f64 - a as f64) * r.f()) as f32,
    };
    Vec3::new(l(r, b.min.x, b.max.x), l(r, b.min.y, b.max.y), l(r, b.min.z, b.max.z))
}

/// Visibility of a batch against the plane `z = z`, opaque where `blocked(x, y)`: a ray is
/// occluded when it crosses the plane before its `tfar` at a blocked point. A deterministic
/// function of the ray, so every integrator sees the same visibility for the same light.
pub fn plane_occluder(b: &RayBatch, z: f32, blocked: impl Fn(f32, f32) -> bool) -> Vec<bool> {
    (0..b.len())
        .map(|i| {
            let (o, d, t) = (&b.origins[3 * i..3 * i + 3], &b.directions[3 * i..3 * i + 3], b.tfar[i]);
            if d[2].abs() < 1e-9 {
                return true;
            }
            let s = (z - o[2]) / d[2];
            if s <= 0.0 || s >= t {
                return true;
            }
            !blocked(o[0] + s * d[0], o[1] + s * d[1])
        })
        .collect()
}
