//! Glossy bounds benchmark: (1) tightness of the material bound per lobe, bound / max of
//! the material term sampled densely over the box (median, p99), on clusters the way a
//! light tree makes them (boxes of nearby lights seen from a point on a plane);
//! (2) shadow rays per point through the LightcutIntegrator (2%, unoccluded) for the same
//! random scene with diffuse and with glossy materials.
//!
//! `cargo run --release --example glossy_bounds`

use std::sync::Arc;

use lightcuts_core::brdf::{Bsdf, Material, Principled};
use lightcuts_core::cut::LightcutIntegrator;
use lightcuts_core::geometry::Aabb;
use lightcuts_core::lights::{LightKind, LightSet, PointLight, Spot};
use lightcuts_core::sampler::splitmix64;
use lightcuts_core::shading::{ShadingParams, ShadingPoint};
use lightcuts_core::vec3::Vec3;
use lightcuts_core::wavefront::{run_with, Integrator};

struct Rng(u64);
impl Rng {
    fn f(&mut self) -> f64 {
        self.0 = splitmix64(self.0);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    fn range(&mut self, a: f64, b: f64) -> f64 {
        a + (b - a) * self.f()
    }
}

fn principled(r: f32, metallic: f32) -> Material {
    Material::Principled(Principled {
        base_color: [0.8, 0.5, 0.3],
        metallic,
        roughness: r,
        specular_ior_level: 0.5,
        ior: 1.5,
        specular_tint: [1.0; 3],
        multiscatter: true,
    })
}

fn materials() -> Vec<(&'static str, Material)> {
    vec![
        ("diffuse", Material::Diffuse { albedo: [0.8, 0.5, 0.3] }),
        ("principled r0.1 m0", principled(0.1, 0.0)),
        ("principled r0.3 m0", principled(0.3, 0.0)),
        ("principled r0.7 m0", principled(0.7, 0.0)),
        ("principled r0.1 m1", principled(0.1, 1.0)),
        ("principled r0.3 m1", principled(0.3, 1.0)),
        ("principled r0.7 m1", principled(0.7, 1.0)),
        ("glossy r0.1", Material::Glossy { color: [0.8; 3], roughness: 0.1, multiscatter: true }),
        ("glossy r0.01", Material::Glossy { color: [0.8; 3], roughness: 0.01, multiscatter: true }),
        ("phong e100", Material::Phong { kd: [0.3; 3], ks: [0.5; 3], exponent: 100.0 }),
        ("ward a0.1", Material::Ward { kd: [0.3; 3], ks: [0.5; 3], alpha: 0.1 }),
    ]
}

fn q(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.partial_cmp(b).unwrap());
    v[((v.len() - 1) as f64 * p) as usize]
}

fn main() {
    let mut r = Rng(1);
    let eye = Vec3::new(0.0, -6.0, 4.0);
    println!("material bound tightness: bound / sampled max over the box (20000 clusters each)");
    println!("{:<22} {:>8} {:>10}", "material", "median", "p99");
    for (name, m) in materials() {
        let mut ratios = Vec::new();
        while ratios.len() < 20000 {
            let p = Vec3::new(r.range(-3.0, 3.0) as f32, r.range(-3.0, 3.0) as f32, 0.0);
            let n = Vec3::new(0.0, 0.0, 1.0);
            let wo = (eye - p).normalized();
            let b = Bsdf::new(&m, wo, n);
            let c = Vec3::new(r.range(-5.0, 5.0) as f32, r.range(-5.0, 5.0) as f32, r.range(0.5, 4.0) as f32);
            let h = 10f64.powf(r.range(-3.0, 0.0)) as f32;
            let bbox = Aabb { min: c - Vec3::new(h, h, h), max: c + Vec3::new(h, h, h) };
            let bound = b.bound_box(&bbox, Some(p));
            let mut truth: f64 = 0.0;
            for k in 0..64 {
                let x = if k < 8 {
                    Vec3::new(
                        if k & 1 == 0 { bbox.min.x } else { bbox.max.x },
                        if k & 2 == 0 { bbox.min.y } else { bbox.max.y },
                        if k & 4 == 0 { bbox.min.z } else { bbox.max.z },
                    )
                } else {
                    Vec3::new(
                        (c.x as f64 + h as f64 * r.range(-1.0, 1.0)) as f32,
                        (c.y as f64 + h as f64 * r.range(-1.0, 1.0)) as f32,
                        (c.z as f64 + h as f64 * r.range(-1.0, 1.0)) as f32,
                    )
                };
                let v = b.eval((x - p).normalized());
                truth = truth.max(v[0].max(v[1]).max(v[2]) as f64);
            }
            if truth > 0.0 {
                ratios.push(bound[0].max(bound[1]).max(bound[2]) / truth);
            }
        }
        let (med, p99) = (q(&mut ratios, 0.5), q(&mut ratios, 0.99));
        println!("{name:<22} {med:>8.3} {p99:>10.3}");
    }

    // Same random scene, diffuse vs glossy.
    let mut lights = Vec::new();
    for i in 0..20000 {
        let kind = if i % 2 == 0 { LightKind::Oriented } else { LightKind::Omni };
        lights.push(PointLight {
            kind,
            position: Vec3::new(r.range(-5.0, 5.0) as f32, r.range(-5.0, 5.0) as f32, r.range(2.0, 4.0) as f32),
            normal: Vec3::new(0.0, 0.0, -1.0),
            intensity: [r.range(0.5, 1.5) as f32; 3],
            spot: Spot::NONE,
            cast_shadow: true,
            touching: false,
        });
    }
    let lights = Arc::new(LightSet { lights });
    let pts: Vec<ShadingPoint> = (0..4000)
        .map(|_| {
            let n = Vec3::new(0.0, 0.0, 1.0);
            ShadingPoint::new(
                Vec3::new(r.range(-4.0, 4.0) as f32, r.range(-4.0, 4.0) as f32, 0.0),
                n,
                n,
                [0.8, 0.5, 0.3],
            )
        })
        .collect();
    let params = ShadingParams::default();
    let tree = Arc::new(lightcuts_core::light_tree::LightTree::build(&lights, 3));
    println!("\nshadow rays per point, 20000 lights, 4000 points, error ratio 2%, unoccluded");
    println!("{:<22} {:>10} {:>10}", "material", "rays/pt", "cut size");
    for (name, m) in materials() {
        let bsdfs: Vec<Bsdf> =
            pts.iter().map(|sp| Bsdf::new(&m, (eye - sp.position).normalized(), sp.normal)).collect();
        let mut lc = LightcutIntegrator::new(lights.clone(), tree.clone(), pts.clone(), params, 0.02, 1000)
            .with_materials(bsdfs);
        run_with(&mut lc, 1 << 16, |b| vec![true; b.len()]);
        let e = lc.estimate();
        let rays = e.shadow_rays.iter().map(|&v| v as f64).sum::<f64>() / pts.len() as f64;
        let cut = e.cut_size.iter().map(|&v| v as f64).sum::<f64>() / pts.len() as f64;
        println!("{name:<22} {rays:>10.1} {cut:>10.1}");
    }
}
