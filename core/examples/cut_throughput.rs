//! Core cost per shadow ray of the lightcut integrator, without any ray tracing:
//! `cargo run --release --example cut_throughput [lights] [points]`. Visibility is a
//! fixed pseudo-random function of the ray, so the run is deterministic.

use std::sync::Arc;
use std::time::Instant;

use lightcuts_core::cut::LightcutIntegrator;
use lightcuts_core::light_tree::LightTree;
use lightcuts_core::lights::{LightKind, LightSet, PointLight, Spot};
use lightcuts_core::sampler::splitmix64;
use lightcuts_core::shading::{ShadingParams, ShadingPoint};
use lightcuts_core::vec3::Vec3;
use lightcuts_core::wavefront::{run_with, Integrator};

fn uniform(state: &mut u64) -> f32 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    (splitmix64(*state) >> 40) as f32 / (1u64 << 24) as f32
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let (nl, np) = (args.first().copied().unwrap_or(100_000), args.get(1).copied().unwrap_or(20_000));
    let mut st = 7u64;
    let lights: Vec<PointLight> = (0..nl)
        .map(|i| PointLight {
            kind: if i % 4 == 0 { LightKind::Oriented } else { LightKind::Omni },
            position: Vec3::new(
                uniform(&mut st) * 20.0 - 10.0,
                uniform(&mut st) * 20.0 - 10.0,
                0.3 + 4.0 * uniform(&mut st),
            ),
            normal: Vec3::new(0.0, 0.0, -1.0),
            intensity: [uniform(&mut st), uniform(&mut st), uniform(&mut st)],
            spot: Spot::NONE,
            cast_shadow: true,
            touching: false,
        })
        .collect();
    let ls = Arc::new(LightSet { lights });
    let pts: Vec<ShadingPoint> = (0..np)
        .map(|_| {
            let z = Vec3::new(0.0, 0.0, 1.0);
            let p = Vec3::new(uniform(&mut st) * 20.0 - 10.0, uniform(&mut st) * 20.0 - 10.0, 0.0);
            ShadingPoint::new(p, z, z, [0.5, 0.5, 0.5])
        })
        .collect();
    let t = Instant::now();
    let tree = Arc::new(LightTree::build(&ls, 1));
    let build = t.elapsed().as_secs_f64();
    let mut integ = LightcutIntegrator::new(ls, tree, pts, ShadingParams::default(), 0.02, 1000);
    let t = Instant::now();
    let mut rays = 0usize;
    let mut waves = 0usize;
    run_with(&mut integ, 1 << 16, |b| {
        rays += b.len();
        waves += 1;
        // About 30% occluded, from the ray's direction bits.
        b.directions.chunks_exact(3).map(|d| (d[0].to_bits() ^ d[1].to_bits()) % 10 >= 3).collect()
    });
    let secs = t.elapsed().as_secs_f64();
    let cut: f64 = integ.estimate().cut_size.iter().map(|&c| c as f64).sum::<f64>() / np as f64;
    println!(
        "lights {nl} points {np}: build {build:.3} s; cuts {secs:.3} s, {rays} rays in {waves} waves, \
         {:.1} rays/point, mean cut {cut:.1}, {:.3} us per ray ({} threads)",
        rays as f64 / np as f64,
        secs / rays as f64 * 1e6,
        rayon::current_num_threads()
    );
}
