//! Materials beyond Lambert: Blender's Principled BSDF (diffuse, GGX dielectric specular
//! and GGX metal), the Glossy BSDF (GGX), and the seed's Phong and Ward lobes, each with a
//! conservative bound of its material term `M = f * cos(theta_i)` over a cluster's box.
//!
//! # Model (what Cycles 4.x/5.x does, as far as determined and checked by renders)
//! * GGX: `D = a2 / (pi (1 + (a2 - 1) cos_h^2)^2)`, `a = roughness^2`, height-correlated
//!   Smith `G2 = 1 / (1 + L(wi) + L(wo))`, `L(w) = (sqrt(1 + a2 tan^2) - 1) / 2`,
//!   `f cos_i = F G2 D / (4 cos_o)`.
//! * Principled dielectric layer: `f0 = F0(ior) * 2 * specular_ior_level`, the IOR re-derived
//!   from that f0; the exact dielectric Fresnel remapped so that normal incidence gives
//!   `f0 * specular_tint` and grazing gives white.
//! * Principled diffuse (Lambert, diffuse roughness 0) below it, weighted by
//!   `1 - max_c(albedo of the specular layer seen from wo)`.
//! * Metal: F82-tint Fresnel, `F = Schlick(base_color) - b cos (1 - cos)^6`, `b` such that
//!   `F(acos(1/7)) = Schlick * specular_tint`.
//! * Mixture: `metallic * metal + (1 - metallic) * (specular + layered diffuse)`.
//! * Multiscatter GGX (Blender's default distribution): the single-scattering lobe times
//!   `1 + F_ms (1 - E(wo)) / E(wo)`, `F_ms = F_avg E_avg / (1 - F_avg (1 - E_avg))`
//!   (Kulla & Conty 2017), `E` the white GGX directional albedo. With F = 1 (Glossy BSDF)
//!   this is `1 / E(wo)`. The tables of `E` and of the Fresnel-weighted albedo are computed
//!   here once (VNDF quadrature), not taken from Cycles.
//!
//! Roughness is clamped to `[MIN_ROUGHNESS, 1]`. Cycles treats `alpha^2 <= 1e-7`
//! (roughness below about 0.018) as a perfect mirror, which point lights cannot light at
//! all; here such a surface keeps a (very sharp) GGX highlight instead.
//!
//! Everything is evaluated in f64 from the f32 inputs (renormalised), so the bounds,
//! also in f64, need only a small slack for the f32 rounding of the light directions.
//!
//! Layer 4 (see `lib.rs`): uses `vec3` and `geometry` (boxes, the min-angle bound); the
//! shading points that carry a prepared `Bsdf` are in `shading.rs`, the cluster bounds that
//! call `Bsdf::bound_box` in `bounds.rs`.

use std::f64::consts::{FRAC_1_PI, PI};
use std::sync::OnceLock;

use crate::geometry::{Aabb, AxisFrame, BoxAngle, VectorBox};
use crate::vec3::{DVec3, Rgb, Vec3};

/// Smallest roughness (Blender's slider value; GGX alpha = roughness^2 = 1e-6).
pub const MIN_ROUGHNESS: f32 = 1e-3;
/// Smallest Ward alpha.
pub const MIN_WARD_ALPHA: f32 = 1e-3;
/// Largest Phong exponent.
pub const MAX_PHONG_EXPONENT: f32 = 1e6;

/// Angular slack covering the f32 rounding of light directions: `x - p` and its
/// normalisation in f32 move a direction by a few 1e-8 rad; as `(cos, sin)` of 3e-7 rad
/// to double precision (checked by a test).
const ANGLE_SLACK_CS: (f64, f64) = (0.999_999_999_999_955, 2.999_999_999_999_955e-7);
/// Relative widening of the re-boxed intervals (f32 rounding of `x - p`, 6e-8 relative).
const BOX_REL: f64 = 2e-7;
/// Relative widening of every returned bound.
const REL_SLACK: f64 = 1e-5;

/// Blender's Principled BSDF without transmission, coat, sheen, subsurface, emission.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Principled {
    pub base_color: Rgb,
    pub metallic: f32,
    pub roughness: f32,
    pub specular_ior_level: f32,
    pub ior: f32,
    pub specular_tint: Rgb,
    /// Blender's "Multiscatter GGX" distribution (the default) instead of "GGX".
    pub multiscatter: bool,
}

/// A surface material at a shading point, in Blender's parameters.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Material {
    /// Lambert.
    Diffuse {
        albedo: Rgb,
    },
    Principled(Principled),
    /// Glossy BSDF, GGX or Multiscatter GGX (no Fresnel: `color` is the reflectance).
    Glossy {
        color: Rgb,
        roughness: f32,
        multiscatter: bool,
    },
    /// Normalised Phong: `kd / pi + ks (e + 2) / (2 pi) max(0, R.wi)^e`, R the mirror of wo.
    Phong {
        kd: Rgb,
        ks: Rgb,
        exponent: f32,
    },
    /// Isotropic Ward: `kd / pi + ks exp(-tan^2(h) / a^2) / (4 pi a^2 sqrt(cos_i cos_o))`.
    Ward {
        kd: Rgb,
        ks: Rgb,
        alpha: f32,
    },
}

impl Default for Material {
    fn default() -> Self {
        Material::Diffuse { albedo: [0.8; 3] }
    }
}

fn rgb_ok(c: &Rgb) -> bool {
    c.iter().all(|v| v.is_finite())
}
fn clamp01(c: Rgb) -> Rgb {
    [c[0].clamp(0.0, 1.0), c[1].clamp(0.0, 1.0), c[2].clamp(0.0, 1.0)]
}
fn clamp0(c: Rgb) -> Rgb {
    [c[0].max(0.0), c[1].max(0.0), c[2].max(0.0)]
}

impl Material {
    /// Rejects NaN/inf parameters; clamps the rest to the documented ranges:
    /// colours >= 0 (tints and metal colours to [0, 1]), metallic to [0, 1], roughness to
    /// [MIN_ROUGHNESS, 1], specular_ior_level >= 0, ior > 0 (below 1 it is inverted),
    /// Phong exponent to [0, MAX_PHONG_EXPONENT], Ward alpha >= MIN_WARD_ALPHA.
    pub fn sanitized(self) -> Result<Material, String> {
        let fin =
            |v: f32, name: &str| if v.is_finite() { Ok(v) } else { Err(format!("{name} must be finite, got {v}")) };
        match self {
            Material::Diffuse { albedo } => {
                if !rgb_ok(&albedo) {
                    return Err("albedo must be finite".into());
                }
                Ok(Material::Diffuse { albedo: clamp0(albedo) })
            }
            Material::Principled(p) => {
                if !rgb_ok(&p.base_color) || !rgb_ok(&p.specular_tint) {
                    return Err("base_color and specular_tint must be finite".into());
                }
                let ior = fin(p.ior, "ior")?;
                if ior <= 0.0 {
                    return Err(format!("ior must be > 0, got {ior}"));
                }
                Ok(Material::Principled(Principled {
                    base_color: clamp01(p.base_color),
                    metallic: fin(p.metallic, "metallic")?.clamp(0.0, 1.0),
                    roughness: fin(p.roughness, "roughness")?.clamp(MIN_ROUGHNESS, 1.0),
                    specular_ior_level: fin(p.specular_ior_level, "specular_ior_level")?.max(0.0),
                    ior: if ior < 1.0 { 1.0 / ior } else { ior },
                    specular_tint: clamp01(p.specular_tint),
                    multiscatter: p.multiscatter,
                }))
            }
            Material::Glossy { color, roughness, multiscatter } => {
                if !rgb_ok(&color) {
                    return Err("color must be finite".into());
                }
                Ok(Material::Glossy {
                    color: clamp0(color),
                    roughness: fin(roughness, "roughness")?.clamp(MIN_ROUGHNESS, 1.0),
                    multiscatter,
                })
            }
            Material::Phong { kd, ks, exponent } => {
                if !rgb_ok(&kd) || !rgb_ok(&ks) {
                    return Err("kd and ks must be finite".into());
                }
                Ok(Material::Phong {
                    kd: clamp0(kd),
                    ks: clamp0(ks),
                    exponent: fin(exponent, "exponent")?.clamp(0.0, MAX_PHONG_EXPONENT),
                })
            }
            Material::Ward { kd, ks, alpha } => {
                if !rgb_ok(&kd) || !rgb_ok(&ks) {
                    return Err("kd and ks must be finite".into());
                }
                Ok(Material::Ward { kd: clamp0(kd), ks: clamp0(ks), alpha: fin(alpha, "alpha")?.max(MIN_WARD_ALPHA) })
            }
        }
    }

    pub fn is_diffuse(&self) -> bool {
        matches!(self, Material::Diffuse { .. })
    }

    /// `M = f(wo, wi) cos(n, wi)` (the seed's material term), RGB. `wo`: unit vector from
    /// the point towards the eye; `wi`: towards the light; `n`: shading normal.
    pub fn eval(&self, wo: Vec3, wi: Vec3, n: Vec3) -> Rgb {
        Bsdf::new(self, wo, n).eval(wi)
    }
}

/// Number of `material_params` columns of the Python bindings (see `python/input.rs`).
pub const MATERIAL_PARAMS: usize = 11;

/// Material kind codes of the Python bindings.
pub mod kind {
    pub const DIFFUSE: u8 = 0;
    pub const PRINCIPLED: u8 = 1;
    pub const GLOSSY: u8 = 2;
    pub const PHONG: u8 = 3;
    pub const WARD: u8 = 4;
}

impl Material {
    /// From a kind code and a row of `MATERIAL_PARAMS` floats (layout in `python/input.rs`),
    /// validated and clamped (`sanitized`).
    pub fn from_params(kind_code: u8, p: &[f32]) -> Result<Material, String> {
        if p.len() < MATERIAL_PARAMS {
            return Err(format!("material_params needs {MATERIAL_PARAMS} columns, got {}", p.len()));
        }
        if let Some(v) = p.iter().find(|v| v.is_nan()) {
            return Err(format!("material_params contains {v}"));
        }
        let c = |i: usize| [p[i], p[i + 1], p[i + 2]];
        let m = match kind_code {
            kind::DIFFUSE => Material::Diffuse { albedo: c(0) },
            kind::PRINCIPLED => Material::Principled(Principled {
                base_color: c(0),
                metallic: p[3],
                roughness: p[4],
                specular_ior_level: p[5],
                ior: p[6],
                specular_tint: c(7),
                multiscatter: p[10] != 0.0,
            }),
            kind::GLOSSY => Material::Glossy { color: c(0), roughness: p[3], multiscatter: p[4] != 0.0 },
            kind::PHONG => Material::Phong { kd: c(0), ks: c(3), exponent: p[6] },
            kind::WARD => Material::Ward { kd: c(0), ks: c(3), alpha: p[6] },
            k => return Err(format!("unknown material kind {k}")),
        };
        m.sanitized()
    }
}

// ---------------------------------------------------------------------------------------
// Fresnel.

/// Exact unpolarised Fresnel reflectance of a dielectric interface, relative IOR `eta`,
/// cosine `c` of the incident angle (Cycles' `fresnel_dielectric_cos`).
pub fn fresnel_dielectric(c: f64, eta: f64) -> f64 {
    let c = c.abs().min(1.0);
    let g2 = eta * eta - 1.0 + c * c;
    if g2 <= 0.0 {
        return 1.0;
    }
    let g = g2.sqrt();
    let a = (g - c) / (g + c);
    let b = (c * (g + c) - 1.0) / (c * (g - c) + 1.0);
    (0.5 * a * a * (1.0 + b * b)).clamp(0.0, 1.0)
}

#[inline]
pub fn f0_from_ior(eta: f64) -> f64 {
    let r = (eta - 1.0) / (eta + 1.0);
    r * r
}

/// Largest f0 of the dielectric layer (keeps the IOR finite).
const MAX_F0: f64 = 0.96;

#[inline]
pub fn ior_from_f0(f0: f64) -> f64 {
    let s = f0.clamp(0.0, MAX_F0).sqrt();
    (1.0 + s) / (1.0 - s)
}

#[inline]
fn schlick(f0: f64, c: f64) -> f64 {
    let m = (1.0 - c).clamp(0.0, 1.0);
    let m2 = m * m;
    f0 + (1.0 - f0) * m2 * m2 * m
}

// ---------------------------------------------------------------------------------------
// GGX.

#[inline]
fn ggx_d(a2: f64, cos_h: f64) -> f64 {
    if cos_h <= 0.0 {
        return 0.0;
    }
    // 1 + (a2 - 1) c^2 written as a2 + (1 - c^2)(1 - a2): never below a2, so D never
    // exceeds its peak 1 / (pi a2) through rounding (a2 can be 1e-12).
    let s2 = (1.0 - cos_h * cos_h).max(0.0);
    let t = a2 + s2 * (1.0 - a2);
    a2 / (PI * t * t)
}

#[inline]
fn ggx_lambda(a2: f64, c: f64) -> f64 {
    let c2 = c * c;
    if c2 <= 0.0 {
        return f64::INFINITY;
    }
    let tan2 = ((1.0 - c2) / c2).max(0.0);
    0.5 * ((1.0 + a2 * tan2).sqrt() - 1.0)
}

/// A visible normal of the GGX distribution of roughness `alpha` seen from `wo` (local
/// frame, z the normal): Heitz 2018, "Sampling the GGX Distribution of Visible Normals":
/// stretch the view to the unit-roughness configuration, sample the projected hemisphere
/// there, unstretch.
fn ggx_visible_normal(wo: DVec3, alpha: f64, u0: f64, u1: f64) -> DVec3 {
    let v = DVec3::new(alpha * wo.x, alpha * wo.y, wo.z).normalized_recip();
    let len2 = v.x * v.x + v.y * v.y;
    let t1 = if len2 > 0.0 { DVec3::new(-v.y, v.x, 0.0) * (1.0 / len2.sqrt()) } else { DVec3::new(1.0, 0.0, 0.0) };
    let t2 = v.cross(t1);
    let r = u0.sqrt();
    let phi = std::f64::consts::TAU * u1;
    let p1 = r * phi.cos();
    let s = 0.5 * (1.0 + v.z);
    let p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * r * phi.sin();
    let nh = t1 * p1 + t2 * p2 + v * (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    DVec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(0.0)).normalized_recip()
}

/// `wo` mirrored about the unit `h`, `None` when `wo` is behind `h`'s side.
#[inline]
fn reflect(wo: DVec3, h: DVec3) -> Option<DVec3> {
    let c = wo.dot(h);
    if c > 0.0 {
        Some(h * (2.0 * c) - wo)
    } else {
        None
    }
}

/// Two unit vectors completing unit `n` to an orthonormal frame (Duff et al. 2017).
#[inline]
fn frame(n: DVec3) -> (DVec3, DVec3) {
    let s = if n.z >= 0.0 { 1.0 } else { -1.0 };
    let a = -1.0 / (s + n.z);
    let b = n.x * n.y * a;
    (DVec3::new(1.0 + s * n.x * n.x * a, s * b, -s * n.x), DVec3::new(b, s + n.y * n.y * a, -n.y))
}

// ---------------------------------------------------------------------------------------
// Albedo tables: white GGX directional albedo E(mu, r) and the Fresnel-weighted albedo
// S(mu, r, f0) = int F_dielectric(wo.h; ior(f0)) f_white cos dwi, by VNDF quadrature.

const NMU: usize = 32;
const NR: usize = 32;
const NF: usize = 17;
const NFAVG: usize = 257;
const QUAD: usize = 48;

struct Tables {
    e: Vec<f64>,
    eavg: Vec<f64>,
    s: Vec<f64>,
    favg: Vec<f64>,
}

fn grid_mu(i: usize) -> f64 {
    (i as f64 / (NMU - 1) as f64).max(1e-3)
}
fn grid_r(j: usize) -> f64 {
    (j as f64 / (NR - 1) as f64).max(MIN_ROUGHNESS as f64)
}
/// f0 grid of the dielectric table: quadratic spacing (dense where real materials are,
/// f0 = 0.02 .. 0.1), starting just above 0 where the remapped albedo has a finite limit.
fn grid_f0(k: usize) -> f64 {
    let t = k as f64 / (NF - 1) as f64;
    (t * t * MAX_F0).max(1e-4)
}
fn f0_cell(f0: f64) -> (usize, f64) {
    let t = (f0.clamp(0.0, MAX_F0) / MAX_F0).sqrt() * (NF - 1) as f64;
    let k = (t.floor() as usize).min(NF - 2);
    let (a, b) = (grid_f0(k), grid_f0(k + 1));
    (k, ((f0 - a) / (b - a)).clamp(0.0, 1.0))
}

/// Sample a visible normal (Heitz 2018) in the frame n = +z.
fn sample_vndf(wo: DVec3, alpha: f64, u1: f64, u2: f64) -> DVec3 {
    let vh = DVec3::new(alpha * wo.x, alpha * wo.y, wo.z).normalized();
    let lensq = vh.x * vh.x + vh.y * vh.y;
    let t1 = if lensq > 1e-14 {
        DVec3::new(-vh.y / lensq.sqrt(), vh.x / lensq.sqrt(), 0.0)
    } else {
        DVec3::new(1.0, 0.0, 0.0)
    };
    let t2 = vh.cross(t1);
    let r = u1.sqrt();
    let phi = 2.0 * PI * u2;
    let (p1, mut p2) = (r * phi.cos(), r * phi.sin());
    let s = 0.5 * (1.0 + vh.z);
    p2 = (1.0 - s) * (1.0 - p1 * p1).max(0.0).sqrt() + s * p2;
    let pz = (1.0 - p1 * p1 - p2 * p2).max(0.0).sqrt();
    let nh = t1 * p1 + t2 * p2 + vh * pz;
    DVec3::new(alpha * nh.x, alpha * nh.y, nh.z.max(0.0)).normalized()
}

fn build_tables() -> Tables {
    use rayon::prelude::*;
    let cells: Vec<(f64, Vec<f64>)> = (0..NR * NMU)
        .into_par_iter()
        .map(|idx| {
            let (j, i) = (idx / NMU, idx % NMU);
            let (mu, r) = (grid_mu(i), grid_r(j));
            let alpha = r * r;
            let a2 = alpha * alpha;
            let wo = DVec3::new((1.0 - mu * mu).max(0.0).sqrt(), 0.0, mu);
            let lo = ggx_lambda(a2, mu);
            let g1o = 1.0 / (1.0 + lo);
            let etas: Vec<f64> = (0..NF).map(|k| ior_from_f0(grid_f0(k))).collect();
            let mut e = 0.0;
            let mut s = vec![0.0; NF];
            for a in 0..QUAD {
                for b in 0..QUAD {
                    let h = sample_vndf(wo, alpha, (a as f64 + 0.5) / QUAD as f64, (b as f64 + 0.5) / QUAD as f64);
                    let d = wo.dot(h);
                    let wi = h * (2.0 * d) - wo;
                    if wi.z <= 0.0 {
                        continue;
                    }
                    let w = (1.0 / (1.0 + lo + ggx_lambda(a2, wi.z))) / g1o;
                    e += w;
                    for k in 0..NF {
                        // Remapped Fresnel (F - f0) / (1 - f0): smooth in f0 down to 0.
                        let f0 = grid_f0(k);
                        s[k] += w * (fresnel_dielectric(d, etas[k]) - f0) / (1.0 - f0);
                    }
                }
            }
            let q = (QUAD * QUAD) as f64;
            (e / q, s.into_iter().map(|v| v / q).collect())
        })
        .collect();
    let e: Vec<f64> = cells.iter().map(|c| c.0).collect();
    let mut s = vec![0.0; NF * NR * NMU];
    for (idx, c) in cells.iter().enumerate() {
        for k in 0..NF {
            s[k * NR * NMU + idx] = c.1[k];
        }
    }
    // E_avg(r) = 2 int E(mu) mu dmu (trapezoid on the mu grid, mu = 0 -> E = E(1e-3)).
    let eavg = (0..NR)
        .map(|j| {
            let mut acc = 0.0;
            for i in 0..NMU - 1 {
                let (m0, m1) = (i as f64 / (NMU - 1) as f64, (i + 1) as f64 / (NMU - 1) as f64);
                acc += 0.5 * (e[j * NMU + i] * m0 + e[j * NMU + i + 1] * m1) * (m1 - m0);
            }
            (2.0 * acc).clamp(1e-6, 1.0)
        })
        .collect();
    // F_avg(f0) = 2 int F(mu) mu dmu of the exact dielectric Fresnel.
    let favg = (0..NFAVG)
        .map(|k| {
            let eta = ior_from_f0(k as f64 / (NFAVG - 1) as f64 * MAX_F0);
            let n = 512;
            (0..n).map(|i| (i as f64 + 0.5) / n as f64).map(|m| 2.0 * m * fresnel_dielectric(m, eta) / n as f64).sum()
        })
        .collect();
    Tables { e, eavg, s, favg }
}

/// The tables as `build_tables` computes them, stored so that no render pays for the quadrature
/// (0.4 s on 2 cores: the viewport's first image waited for it): a header (`TABLES_MAGIC`, then
/// NMU, NR, NF, NFAVG, QUAD as u32) and e, eavg, s, favg as little-endian f64. After a change to
/// the tables' code or grids, `cargo run --release --example brdf_tables` writes the file again
/// (a test checks that it matches the code).
static STORED_TABLES: &[u8] = include_bytes!("brdf_tables.bin");
const TABLES_MAGIC: &[u8; 8] = b"LCGGXT01";

fn table_header() -> Vec<u8> {
    let mut out = TABLES_MAGIC.to_vec();
    for n in [NMU, NR, NF, NFAVG, QUAD] {
        out.extend_from_slice(&(n as u32).to_le_bytes());
    }
    out
}

/// The albedo tables computed from scratch, in the stored file's format.
pub fn computed_table_bytes() -> Vec<u8> {
    let t = build_tables();
    let mut out = table_header();
    for v in t.e.iter().chain(&t.eavg).chain(&t.s).chain(&t.favg) {
        out.extend_from_slice(&v.to_le_bytes());
    }
    out
}

/// Tables from the stored bytes; None when they are not for this code's grids.
fn decode_tables(bytes: &[u8]) -> Option<Tables> {
    let header = table_header();
    let body = bytes.strip_prefix(header.as_slice())?;
    let sizes = [NMU * NR, NR, NF * NR * NMU, NFAVG];
    if body.len() != 8 * sizes.iter().sum::<usize>() {
        return None;
    }
    let mut values = body.chunks_exact(8).map(|c| f64::from_le_bytes(c.try_into().unwrap_or([0; 8])));
    let mut take = |n: usize| -> Vec<f64> { values.by_ref().take(n).collect() };
    Some(Tables { e: take(sizes[0]), eavg: take(sizes[1]), s: take(sizes[2]), favg: take(sizes[3]) })
}

fn tables() -> &'static Tables {
    static T: OnceLock<Tables> = OnceLock::new();
    // A stale file (grids changed, not regenerated) costs time, not correctness; the test fails.
    T.get_or_init(|| decode_tables(STORED_TABLES).unwrap_or_else(build_tables))
}

/// (index, fraction) of `x` on a uniform grid of `n` points over [0, max].
#[inline]
fn cell(x: f64, max: f64, n: usize) -> (usize, f64) {
    let t = (x / max).clamp(0.0, 1.0) * (n - 1) as f64;
    let i = (t.floor() as usize).min(n - 2);
    (i, t - i as f64)
}

fn lerp2(tab: &[f64], mu: f64, r: f64) -> f64 {
    let (i, fi) = cell(mu, 1.0, NMU);
    let (j, fj) = cell(r, 1.0, NR);
    let at = |j: usize, i: usize| tab[j * NMU + i];
    let a = at(j, i) * (1.0 - fi) + at(j, i + 1) * fi;
    let b = at(j + 1, i) * (1.0 - fi) + at(j + 1, i + 1) * fi;
    a * (1.0 - fj) + b * fj
}

/// White GGX directional albedo (single scattering) seen from cosine `mu`.
pub fn ggx_albedo(mu: f64, roughness: f64) -> f64 {
    lerp2(&tables().e, mu, roughness).clamp(1e-6, 1.0)
}

/// Cosine-weighted average over directions of `ggx_albedo`.
pub fn ggx_albedo_avg(roughness: f64) -> f64 {
    let t = tables();
    let (j, fj) = cell(roughness, 1.0, NR);
    t.eavg[j] * (1.0 - fj) + t.eavg[j + 1] * fj
}

/// Single-scattering albedo of GGX with the remapped dielectric Fresnel
/// `(F(wo.h; ior_from_f0(f0)) - f0) / (1 - f0)` (0 at normal incidence, 1 at grazing).
pub fn ggx_dielectric_albedo_remapped(mu: f64, roughness: f64, f0: f64) -> f64 {
    let t = tables();
    let (k, fk) = f0_cell(f0);
    let sl = NR * NMU;
    let a = lerp2(&t.s[k * sl..(k + 1) * sl], mu, roughness);
    let b = lerp2(&t.s[(k + 1) * sl..(k + 2) * sl], mu, roughness);
    (a * (1.0 - fk) + b * fk).max(0.0)
}

/// Cosine-weighted hemispherical average of the exact dielectric Fresnel.
pub fn dielectric_fresnel_avg(f0: f64) -> f64 {
    let t = tables();
    let (k, fk) = cell(f0, MAX_F0, NFAVG);
    t.favg[k] * (1.0 - fk) + t.favg[k + 1] * fk
}

/// Kulla-Conty multiscatter factor of a lobe whose single-scattering Fresnel average is `fss`.
fn ms_factor(fss: f64, e: f64, eavg: f64) -> f64 {
    let fms = fss * eavg / (1.0 - fss * (1.0 - eavg)).max(1e-12);
    1.0 + fms * (1.0 - e) / e
}

// ---------------------------------------------------------------------------------------
// Prepared material: everything that depends on (material, wo, n) only.

#[derive(Clone, Copy, Debug)]
struct Dielectric {
    eta: f64,
    /// f0 of the exact Fresnel (`F0(eta)`), and the tinted f0 it is remapped to.
    f0r: f64,
    f0: [f64; 3],
    /// Mixture weight times multiscatter factor, per channel.
    w: [f64; 3],
}

impl Dielectric {
    /// Adds `w_c F_c(cos) common` to `out`, `F_c` the exact Fresnel at `cos` remapped to
    /// `[f0_c, 1]` (the estimate at `cos = wo.h`, the bound at its lower bound: the exact
    /// Fresnel decreases with the cosine and the remap is increasing).
    #[inline]
    fn add(&self, out: &mut [f64; 3], cos: f64, common: f64) {
        let fr = fresnel_dielectric(cos, self.eta);
        let s = ((fr - self.f0r) / (1.0 - self.f0r)).clamp(0.0, 1.0);
        for c in 0..3 {
            out[c] += self.w[c] * (self.f0[c] + (1.0 - self.f0[c]) * s) * common;
        }
    }
}

/// Ward's `exp(-tan^2(h) / a^2) sqrt(cos_i / cos_o)` for `ch = cos(n, h) > 0`.
#[inline]
fn ward_lobe(a2: f64, ch: f64, cos_i: f64, cos_o: f64) -> f64 {
    let tan2 = (1.0 / (ch * ch) - 1.0).max(0.0);
    (-tan2 / a2).exp() * (cos_i / cos_o).sqrt()
}

#[derive(Clone, Copy, Debug)]
struct Metal {
    f0: [f64; 3],
    b: [f64; 3],
    w: [f64; 3],
}

#[derive(Clone, Copy, Debug)]
struct Ggx {
    a2: f64,
    lambda_o: f64,
    diel: Option<Dielectric>,
    metal: Option<Metal>,
    /// Fresnel-free lobe (Glossy BSDF): reflectance times multiscatter factor.
    plain: Option<[f64; 3]>,
}

#[derive(Clone, Copy, Debug)]
enum Lobe {
    None,
    Ggx(Ggx),
    Phong { ks: [f64; 3], e: f64, r: DVec3 },
    Ward { ks: [f64; 3], a2: f64 },
}

/// Mirror direction of `wo` about the unit normal `n`, `cos_o = n.wo`.
#[inline]
fn mirror(n: DVec3, wo: DVec3, cos_o: f64) -> DVec3 {
    (n * (2.0 * cos_o) - wo).normalized()
}

/// Upper bound of `cos(axis, wi)` over the box: the cosine of the smallest angle minus the
/// slack (exact to ~1e-8 rad near 0, where sharp lobes need it); 0 at or beyond a right angle.
#[inline]
fn max_cos(axis: &AxisFrame, bx: &VectorBox) -> f64 {
    match axis.box_angle(bx, BOX_REL) {
        BoxAngle::Behind => 0.0,
        a => a.cos_widened(ANGLE_SLACK_CS),
    }
}

/// A material prepared for one view direction and normal: `eval` and `bound_rgb` are
/// then cheap.
#[derive(Clone, Copy, Debug)]
pub struct Bsdf {
    n: DVec3,
    wo: DVec3,
    cos_o: f64,
    /// Frames of `n`, `-wo` and the mirror direction for the bounds over boxes (`bound_rgb`
    /// asks each of them once per cluster); the last two only where a lobe needs them.
    n_axis: AxisFrame,
    wo_back_axis: AxisFrame,
    mirror_axis: AxisFrame,
    /// Lambert coefficient (already including layering weights), times 1/pi.
    kd: [f64; 3],
    lobe: Lobe,
    /// The material was `Diffuse`: the integrators keep their exact diffuse path.
    diffuse_only: bool,
    albedo: Rgb,
}

impl Bsdf {
    /// `material` should be `sanitized`; `wo` and `n` need not be exactly unit.
    pub fn new(material: &Material, wo: Vec3, n: Vec3) -> Bsdf {
        let n = DVec3::from(n).normalized();
        let wo = DVec3::from(wo).normalized();
        let cos_o = n.dot(wo);
        let f3 = |c: Rgb| [c[0] as f64, c[1] as f64, c[2] as f64];
        let none = AxisFrame::new(DVec3::ZERO);
        let mut b = Bsdf {
            n,
            wo,
            cos_o,
            n_axis: AxisFrame::new(n),
            wo_back_axis: none,
            mirror_axis: none,
            kd: [0.0; 3],
            lobe: Lobe::None,
            diffuse_only: false,
            albedo: [0.0; 3],
        };
        match *material {
            Material::Diffuse { albedo } => {
                b.kd = f3(albedo).map(|v| v * FRAC_1_PI);
                b.diffuse_only = true;
                b.albedo = albedo;
            }
            Material::Principled(p) => {
                let (m, r, multiscatter) = (p.metallic as f64, p.roughness as f64, p.multiscatter);
                let alpha = r * r;
                let a2 = alpha * alpha;
                let mu = cos_o.clamp(0.0, 1.0);
                let (e, eavg) = if multiscatter { (ggx_albedo(mu, r), ggx_albedo_avg(r)) } else { (1.0, 1.0) };
                let base = f3(p.base_color);
                let tint = f3(p.specular_tint);
                let mut g = Ggx { a2, lambda_o: ggx_lambda(a2, mu), diel: None, metal: None, plain: None };
                if m < 1.0 {
                    let f0r = (f0_from_ior(p.ior as f64) * 2.0 * p.specular_ior_level as f64).clamp(0.0, MAX_F0);
                    let eta = ior_from_f0(f0r);
                    let f0 = tint.map(|t| f0r * t);
                    // Albedo of the remapped Fresnel: f0 E + (1 - f0) (S - f0r E) / (1 - f0r).
                    let ew = ggx_albedo(mu, r);
                    let s_rem = ggx_dielectric_albedo_remapped(mu, r, f0r);
                    let favg = dielectric_fresnel_avg(f0r);
                    let favg_rem = ((favg - f0r) / (1.0 - f0r)).max(0.0);
                    let mut w = [0.0; 3];
                    let mut alb_max: f64 = 0.0;
                    for c in 0..3 {
                        let ms = if multiscatter { ms_factor(f0[c] + (1.0 - f0[c]) * favg_rem, e, eavg) } else { 1.0 };
                        w[c] = (1.0 - m) * ms;
                        let alb = (f0[c] * ew + (1.0 - f0[c]) * s_rem) * ms;
                        alb_max = alb_max.max(alb);
                    }
                    if f0r > 0.0 {
                        g.diel = Some(Dielectric { eta, f0r, f0, w });
                    }
                    let layer = (1.0 - alb_max).clamp(0.0, 1.0);
                    b.kd = base.map(|v| (1.0 - m) * layer * v * FRAC_1_PI);
                }
                if m > 0.0 {
                    // F82-tint: F(1/7) = Schlick(1/7) * tint.
                    let (f, f5) = (6.0f64 / 7.0, (6.0f64 / 7.0).powi(5));
                    let mut bb = [0.0; 3];
                    let mut w = [0.0; 3];
                    for c in 0..3 {
                        let fs = base[c] + (1.0 - base[c]) * f5;
                        bb[c] = fs * 7.0 / (f5 * f) * (1.0 - tint[c]);
                        let fss = (base[c] + (1.0 - base[c]) / 21.0 - bb[c] / 126.0).clamp(0.0, 1.0);
                        w[c] = m * if multiscatter { ms_factor(fss, e, eavg) } else { 1.0 };
                    }
                    g.metal = Some(Metal { f0: base, b: bb, w });
                }
                b.lobe = Lobe::Ggx(g);
            }
            Material::Glossy { color, roughness, multiscatter } => {
                let r = roughness as f64;
                let a2 = (r * r) * (r * r);
                let mu = cos_o.clamp(0.0, 1.0);
                let s = if multiscatter { 1.0 / ggx_albedo(mu, r) } else { 1.0 };
                b.lobe = Lobe::Ggx(Ggx {
                    a2,
                    lambda_o: ggx_lambda(a2, mu),
                    diel: None,
                    metal: None,
                    plain: Some(f3(color).map(|v| v * s)),
                });
            }
            Material::Phong { kd, ks, exponent } => {
                b.kd = f3(kd).map(|v| v * FRAC_1_PI);
                let e = exponent as f64;
                let r = mirror(n, wo, cos_o);
                b.lobe = Lobe::Phong { ks: f3(ks).map(|v| v * (e + 2.0) * 0.5 * FRAC_1_PI), e, r };
            }
            Material::Ward { kd, ks, alpha } => {
                b.kd = f3(kd).map(|v| v * FRAC_1_PI);
                let a2 = (alpha as f64) * (alpha as f64);
                b.lobe = Lobe::Ward { ks: f3(ks).map(|v| v / (4.0 * PI * a2)), a2 };
            }
        }
        if !matches!(b.lobe, Lobe::None) {
            b.wo_back_axis = AxisFrame::new(-wo);
            b.mirror_axis = AxisFrame::new(mirror(n, wo, cos_o));
        }
        b
    }

    /// The material has a Lambertian part (`diffuse64` not zero everywhere).
    #[inline]
    pub fn has_diffuse(&self) -> bool {
        self.kd.iter().any(|&k| k > 0.0)
    }

    /// A Lambertian material: the integrators use their original diffuse code.
    #[inline]
    pub fn is_diffuse(&self) -> bool {
        self.diffuse_only
    }
    /// Albedo of a diffuse material (zero otherwise).
    #[inline]
    pub fn albedo(&self) -> Rgb {
        self.albedo
    }

    /// Angular half-width (radians) of the glossy lobe over light directions, roughly:
    /// GGX and Ward `2 atan(alpha)` (the half-vector spread, doubled by the reflection),
    /// Phong where `cos^e` falls to a half; pi/2 without a lobe. Reconstruction cuts
    /// interpolate only clusters narrower than a fraction of it.
    pub fn lobe_half_angle(&self) -> f64 {
        match self.lobe {
            Lobe::None => std::f64::consts::FRAC_PI_2,
            Lobe::Ggx(g) => 2.0 * g.a2.sqrt().atan(),
            Lobe::Ward { a2, .. } => 2.0 * a2.sqrt().atan(),
            Lobe::Phong { e, .. } => {
                if e > 0.0 {
                    0.5f64.powf(1.0 / e).clamp(-1.0, 1.0).acos()
                } else {
                    std::f64::consts::FRAC_PI_2
                }
            }
        }
    }

    /// `f(wo, wi) cos(n, wi)` in f64; zero below the shading horizon.
    pub fn eval64(&self, wi: Vec3) -> [f64; 3] {
        let wi = DVec3::from(wi).normalized();
        let ci = self.n.dot(wi);
        if ci <= 0.0 {
            return [0.0; 3];
        }
        let mut out = self.kd.map(|k| k * ci);
        if self.cos_o <= 0.0 {
            return out;
        }
        match self.lobe {
            Lobe::None => {}
            Lobe::Ggx(g) => {
                let h = (wi + self.wo).normalized();
                let ch = self.n.dot(h);
                let common = ggx_d(g.a2, ch) / (1.0 + g.lambda_o + ggx_lambda(g.a2, ci)) / (4.0 * self.cos_o);
                if common > 0.0 {
                    let cd = self.wo.dot(h).clamp(0.0, 1.0);
                    if let Some(d) = g.diel {
                        d.add(&mut out, cd, common);
                    }
                    if let Some(m) = g.metal {
                        let x = 1.0 - cd;
                        let x6 = x * x * x * x * x * x;
                        for c in 0..3 {
                            let f = (schlick(m.f0[c], cd) - m.b[c] * cd * x6).clamp(0.0, 1.0);
                            out[c] += m.w[c] * f * common;
                        }
                    }
                    if let Some(w) = g.plain {
                        for c in 0..3 {
                            out[c] += w[c] * common;
                        }
                    }
                }
            }
            Lobe::Phong { ks, e, r } => {
                let cr = r.dot(wi);
                if cr > 0.0 {
                    let p = cr.powf(e) * ci;
                    for c in 0..3 {
                        out[c] += ks[c] * p;
                    }
                }
            }
            Lobe::Ward { ks, a2 } => {
                let h = (wi + self.wo).normalized();
                let ch = self.n.dot(h);
                if ch > 0.0 {
                    let v = ward_lobe(a2, ch, ci, self.cos_o);
                    for c in 0..3 {
                        out[c] += ks[c] * v;
                    }
                }
            }
        }
        out
    }

    /// The Lambertian part of `eval64` (`kd cos(n, wi)`, zero below the horizon): the lobe a
    /// bump's terminator term softens (`shading::bump_shadowing`).
    pub fn diffuse64(&self, wi: Vec3) -> [f64; 3] {
        let ci = self.n.dot(DVec3::from(wi).normalized());
        if ci <= 0.0 {
            return [0.0; 3];
        }
        self.kd.map(|k| k * ci)
    }

    /// The glossy part of `eval64` (`eval64 - diffuse64`): what BSDF sampling and multiple
    /// importance sampling work on (issue 14); the Lambertian part stays with the light tree.
    pub fn lobe64(&self, wi: Vec3) -> [f64; 3] {
        let (f, d) = (self.eval64(wi), self.diffuse64(wi));
        [(f[0] - d[0]).max(0.0), (f[1] - d[1]).max(0.0), (f[2] - d[2]).max(0.0)]
    }

    /// Whether the material has a glossy lobe that can reflect light towards `wo` (a lobe
    /// with some reflectance, `wo` above the surface): only then is it worth BSDF samples.
    pub fn has_lobe(&self) -> bool {
        if self.cos_o <= 0.0 {
            return false;
        }
        match self.lobe {
            Lobe::None => false,
            Lobe::Ggx(g) => {
                g.diel.is_some() || g.metal.is_some() || g.plain.is_some_and(|w| w.iter().any(|&v| v > 0.0))
            }
            Lobe::Phong { ks, .. } | Lobe::Ward { ks, .. } => ks.iter().any(|&v| v > 0.0),
        }
    }

    /// A direction drawn from the glossy lobe with uniforms `u` (visible normals for GGX,
    /// Heitz 2018; `cos^e` around the mirror direction for Phong; Walter's half-vector
    /// sampling for Ward), or `None` when the lobe has none. The density is `lobe_pdf`,
    /// evaluated by the caller at the returned (f32) direction together with `lobe64`, so
    /// that the two always describe the same direction.
    pub fn sample_lobe(&self, u: [f64; 2]) -> Option<Vec3> {
        if !self.has_lobe() {
            return None;
        }
        let (t, b) = frame(self.n);
        let local = |v: DVec3| DVec3::new(v.dot(t), v.dot(b), v.dot(self.n));
        let world = |v: DVec3| t * v.x + b * v.y + self.n * v.z;
        let (u0, u1) = (u[0].clamp(0.0, 1.0 - f64::EPSILON), u[1].clamp(0.0, 1.0));
        let wi = match self.lobe {
            Lobe::None => return None,
            Lobe::Ggx(g) => {
                let alpha = g.a2.sqrt();
                let h = world(ggx_visible_normal(local(self.wo), alpha, u0, u1));
                reflect(self.wo, h)?
            }
            Lobe::Phong { e, r, .. } => {
                let (rt, rb) = frame(r);
                let c = u0.powf(1.0 / (e + 1.0));
                let s = ((1.0 - c) * (1.0 + c)).max(0.0).sqrt();
                let phi = std::f64::consts::TAU * u1;
                rt * (s * phi.cos()) + rb * (s * phi.sin()) + r * c
            }
            Lobe::Ward { a2, .. } => {
                let tan2 = -a2 * (1.0 - u0).ln();
                let c = 1.0 / (1.0 + tan2).sqrt();
                let s = (tan2 / (1.0 + tan2)).sqrt();
                let phi = std::f64::consts::TAU * u1;
                reflect(self.wo, world(DVec3::new(s * phi.cos(), s * phi.sin(), c)))?
            }
        };
        let w = wi.normalized_recip().to_f32();
        if w.is_finite() && w.length_squared() > 0.0 {
            Some(w)
        } else {
            None
        }
    }

    /// The solid-angle density with which `sample_lobe` draws `wi` (0 where it never does).
    pub fn lobe_pdf(&self, wi: Vec3) -> f64 {
        if !self.has_lobe() {
            return 0.0;
        }
        let wi = DVec3::from(wi).normalized_recip();
        let pdf = match self.lobe {
            Lobe::None => 0.0,
            Lobe::Ggx(g) => {
                // D_wo(h) / (4 wo.h) with D_wo = G1(wo) max(0, wo.h) D(h) / cos_o (Heitz 2018).
                let h = (wi + self.wo).normalized_recip();
                if self.wo.dot(h) <= 0.0 {
                    return 0.0;
                }
                ggx_d(g.a2, self.n.dot(h)) / ((1.0 + g.lambda_o) * 4.0 * self.cos_o)
            }
            Lobe::Phong { e, r, .. } => {
                let c = r.dot(wi);
                if c <= 0.0 {
                    return 0.0;
                }
                (e + 1.0) * 0.5 * FRAC_1_PI * c.powf(e)
            }
            Lobe::Ward { a2, .. } => {
                let h = (wi + self.wo).normalized_recip();
                let (ch, oh) = (self.n.dot(h), self.wo.dot(h));
                if ch <= 0.0 || oh <= 0.0 {
                    return 0.0;
                }
                let tan2 = (1.0 / (ch * ch) - 1.0).max(0.0);
                (-tan2 / a2).exp() / (PI * a2 * ch * ch * ch) / (4.0 * oh)
            }
        };
        if pdf.is_finite() && pdf > 0.0 {
            pdf
        } else {
            0.0
        }
    }

    /// `f(wo, wi) cos(n, wi)`, RGB f32.
    #[inline]
    pub fn eval(&self, wi: Vec3) -> Rgb {
        let v = self.eval64(wi);
        [v[0] as f32, v[1] as f32, v[2] as f32]
    }

    /// Per-channel upper bound of `eval(wi)` over every direction `wi = v / |v|`, `v` in
    /// the box `[lo, hi]` of vectors from the shading point (for directional clusters the
    /// box of directions itself). Widened for the f32 rounding of directions and values.
    pub fn bound_rgb(&self, lo: DVec3, hi: DVec3) -> [f64; 3] {
        let bx = VectorBox::new(lo, hi);
        // Upper bound of cos(n, wi): 0 means the whole box is below the horizon.
        let cn = max_cos(&self.n_axis, &bx);
        if cn <= 0.0 {
            return [0.0; 3];
        }
        let mut out = self.kd.map(|k| k * cn);
        if self.cos_o > 0.0 {
            match self.lobe {
                Lobe::None => {}
                Lobe::Ggx(g) => {
                    let (ch, cd_min) = self.half_vector_bounds(cn, &bx);
                    let d = ggx_d(g.a2, ch.min(1.0)).max(if ch >= 1.0 { 1.0 / (PI * g.a2) } else { 0.0 });
                    let common = d / (1.0 + g.lambda_o + ggx_lambda(g.a2, cn)) / (4.0 * self.cos_o);
                    if let Some(d) = g.diel {
                        d.add(&mut out, cd_min, common);
                    }
                    if let Some(m) = g.metal {
                        // F82-tint <= Schlick (b >= 0 as tint <= 1), decreasing in the cosine.
                        for c in 0..3 {
                            out[c] += m.w[c] * schlick(m.f0[c], cd_min).min(1.0) * common;
                        }
                    }
                    if let Some(w) = g.plain {
                        for c in 0..3 {
                            out[c] += w[c] * common;
                        }
                    }
                }
                Lobe::Phong { ks, e, .. } => {
                    // Phong's r is the mirror direction.
                    let cr = max_cos(&self.mirror_axis, &bx);
                    if cr > 0.0 {
                        let p = cr.powf(e) * cn;
                        for c in 0..3 {
                            out[c] += ks[c] * p;
                        }
                    }
                }
                Lobe::Ward { ks, a2 } => {
                    let (ch, _) = self.half_vector_bounds(cn, &bx);
                    if ch > 0.0 {
                        let v = ward_lobe(a2, ch.min(1.0), cn, self.cos_o);
                        for c in 0..3 {
                            out[c] += ks[c] * v;
                        }
                    }
                }
            }
        }
        out.map(|v| if v.is_finite() { v * (1.0 + REL_SLACK) } else { f64::MAX })
    }

    /// Upper bound of `cos(n, h)` and lower bound of `cos(wo, h)`, `h = (wo + wi)/|wo + wi|`,
    /// over the box: with `c = n.wi <= cn` and `t = wo.wi >= t_min`,
    /// `n.h = (n.wo + c) / sqrt(2 + 2t)` and `wo.h = sqrt((1 + t) / 2)`.
    fn half_vector_bounds(&self, cn: f64, bx: &VectorBox) -> (f64, f64) {
        let t_min = -max_cos(&self.wo_back_axis, bx);
        let num = self.cos_o + cn;
        let den2 = 2.0 + 2.0 * t_min;
        let ch = if num <= 0.0 {
            0.0
        } else if den2 <= 0.0 {
            1.0
        } else {
            (num / den2.sqrt()).min(1.0)
        };
        // Second bound, tight near the highlight: wi is wo turned by a half-turn about h, and
        // half-turns about axes delta apart differ by a rotation of 2 delta, so
        // angle(h, n) >= angle(wi, r) / 2 with r the mirror direction (h = n). With
        // psi = max(0, min(angle(wi, r), pi/2) - slack): cos(psi / 2) = sqrt((1 + cos psi) / 2).
        let cos_psi = self.mirror_axis.box_angle(bx, BOX_REL).cos_widened(ANGLE_SLACK_CS);
        let ch = ch.min((0.5 * (1.0 + cos_psi)).sqrt());
        let cd_min = (0.5 * (1.0 + t_min)).max(0.0).sqrt();
        (ch, cd_min)
    }

    /// Max over channels of `bound_rgb` for a cluster box; `p = None` for directional
    /// clusters (the box holds directions).
    pub fn bound_box(&self, bbox: &Aabb, p: Option<Vec3>) -> [f64; 3] {
        let (lo, hi) = bbox.vectors_from(p);
        self.bound_rgb(lo, hi)
    }
}

/// Upper bound, as the max over RGB channels, of `Material::eval(wo, wi, n)` over every
/// `wi` from `p` towards a point of `bbox` (`p = None`: `bbox` is a box of directions).
pub fn material_bound(m: &Material, wo: Vec3, n: Vec3, bbox: &Aabb, p: Option<Vec3>) -> f64 {
    let b = Bsdf::new(m, wo, n).bound_box(bbox, p);
    b[0].max(b[1]).max(b[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stored_albedo_tables_are_the_computed_ones() {
        // Regenerate with `cargo run --release --example brdf_tables` when this fails.
        let stored = decode_tables(STORED_TABLES).expect("brdf_tables.bin is not for these grids: regenerate it");
        let computed = build_tables();
        let pairs = [
            (&stored.e, &computed.e),
            (&stored.eavg, &computed.eavg),
            (&stored.s, &computed.s),
            (&stored.favg, &computed.favg),
        ];
        for (a, b) in pairs {
            assert_eq!(a.len(), b.len());
            // Bit for bit where the file was written; other machines' libm may differ in the last bits.
            let worst = a.iter().zip(b.iter()).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
            assert!(worst <= 1e-12, "stored tables differ from the code's by {worst:e}: regenerate them");
        }
        assert!(decode_tables(&STORED_TABLES[..STORED_TABLES.len() - 8]).is_none());
        assert!(decode_tables(b"LCGGXT00").is_none());
    }

    fn dir(theta: f64, phi: f64) -> Vec3 {
        Vec3::new((theta.sin() * phi.cos()) as f32, (theta.sin() * phi.sin()) as f32, theta.cos() as f32)
    }

    /// Cosine-weighted hemisphere integral of eval (the directional albedo) by midpoint rule.
    fn albedo(m: &Material, wo: Vec3) -> [f64; 3] {
        let b = Bsdf::new(m, wo, Vec3::new(0.0, 0.0, 1.0));
        let (nt, np) = (400, 200);
        let mut acc = [0.0; 3];
        for i in 0..nt {
            let t = (i as f64 + 0.5) / nt as f64 * 0.5 * PI;
            for j in 0..np {
                let p = (j as f64 + 0.5) / np as f64 * 2.0 * PI;
                let v = b.eval64(dir(t, p));
                let dw = t.sin() * (0.5 * PI / nt as f64) * (2.0 * PI / np as f64);
                for c in 0..3 {
                    acc[c] += v[c] * dw;
                }
            }
        }
        acc
    }

    #[test]
    fn angle_slack_cos_sin_are_those_of_the_slack() {
        assert_eq!(ANGLE_SLACK_CS, (3e-7f64.cos(), 3e-7f64.sin()));
    }

    #[test]
    fn fresnel_limits() {
        assert!((fresnel_dielectric(1.0, 1.5) - 0.04).abs() < 1e-12);
        assert!((fresnel_dielectric(0.0, 1.5) - 1.0).abs() < 1e-12);
        assert!((ior_from_f0(f0_from_ior(1.45)) - 1.45).abs() < 1e-12);
    }

    #[test]
    fn white_ggx_albedo_table_matches_brute_force_and_multiscatter_conserves_energy() {
        for &r in &[0.3f32, 0.7, 1.0] {
            for &t in &[0.2f64, 0.8, 1.3] {
                let wo = dir(t, 0.0);
                let ss = albedo(&Material::Glossy { color: [1.0; 3], roughness: r, multiscatter: false }, wo)[0];
                let e = ggx_albedo(t.cos(), r as f64);
                assert!((ss - e).abs() < 6e-3, "r {r} t {t}: {ss} vs table {e}");
                let ms = albedo(&Material::Glossy { color: [1.0; 3], roughness: r, multiscatter: true }, wo)[0];
                assert!((ms - 1.0).abs() < 6e-3, "multiscatter albedo {ms}");
            }
        }
    }

    #[test]
    fn principled_is_energy_conserving_and_dielectric_table_matches() {
        let white = Principled {
            base_color: [1.0; 3],
            metallic: 0.0,
            roughness: 0.5,
            specular_ior_level: 0.5,
            ior: 1.5,
            specular_tint: [1.0; 3],
            multiscatter: true,
        };
        let m = Material::Principled(white);
        for &t in &[0.1f64, 0.7, 1.2] {
            let a = albedo(&m, dir(t, 0.3))[0];
            assert!(a <= 1.0 + 6e-3 && a > 0.9, "t {t} albedo {a}");
        }
        let g = Material::Principled(Principled { base_color: [0.0; 3], multiscatter: false, ..white });
        let a = albedo(&g, dir(0.7, 0.0))[0];
        let (e, f0) = (ggx_albedo(0.7f64.cos(), 0.5), 0.04);
        let want = f0 * e + (1.0 - f0) * ggx_dielectric_albedo_remapped(0.7f64.cos(), 0.5, f0);
        assert!((a - want).abs() < 3e-3, "{a} vs {want}");
    }
}
