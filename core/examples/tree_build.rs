//! Light-tree build benchmark: `cargo run --release --example tree_build [out.csv]`.
//! Builds trees for 10k, 100k and 1M random lights of mixed kinds and prints build
//! time, final and peak memory per light, and the mean cut size / shadow rays at 2%
//! for random unoccluded shading points. The CSV goes to argv[1] or stdout.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering::Relaxed};
use std::sync::Arc;
use std::time::Instant;

use lightcuts_core::cut::LightcutIntegrator;
use lightcuts_core::light_tree::LightTree;
use lightcuts_core::lights::{LightKind, LightSet, PointLight, Spot};
use lightcuts_core::shading::{ShadingParams, ShadingPoint};
use lightcuts_core::vec3::Vec3;
use lightcuts_core::wavefront::{run_with, Integrator};

/// Counts live heap bytes and their high-water mark.
struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(l) };
        if !p.is_null() {
            let now = LIVE.fetch_add(l.size(), Relaxed) + l.size();
            PEAK.fetch_max(now, Relaxed);
        }
        p
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) };
        LIVE.fetch_sub(l.size(), Relaxed);
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, new: usize) -> *mut u8 {
        let q = unsafe { System.realloc(p, l, new) };
        if !q.is_null() {
            if new > l.size() {
                let now = LIVE.fetch_add(new - l.size(), Relaxed) + new - l.size();
                PEAK.fetch_max(now, Relaxed);
            } else {
                LIVE.fetch_sub(l.size() - new, Relaxed);
            }
        }
        q
    }
}

#[global_allocator]
static A: Counting = Counting;

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f32 {
        self.0 = lightcuts_core::sampler::splitmix64(self.0);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
    fn unit(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.next() * 2.0 - 1.0, self.next() * 2.0 - 1.0, self.next() * 2.0 - 1.0);
            let l = v.length();
            if l > 0.1 && l <= 1.0 {
                return v / l;
            }
        }
    }
}

fn lights(n: usize, seed: u64) -> LightSet {
    let mut r = Rng(seed);
    let mut v = Vec::with_capacity(n);
    for i in 0..n {
        let kind = match i % 10 {
            0..=4 => LightKind::Oriented,
            5..=8 => LightKind::Omni,
            _ => LightKind::Directional,
        };
        let pos = Vec3::new(r.next() * 100.0 - 50.0, r.next() * 100.0 - 50.0, 1.0 + r.next() * 20.0);
        let mut normal = r.unit();
        if normal.z > 0.0 {
            normal = -normal;
        }
        let position = if kind == LightKind::Directional {
            let mut d = r.unit();
            d.z = d.z.abs();
            d.normalized()
        } else {
            pos
        };
        let spot =
            if kind == LightKind::Omni && i % 3 == 0 { Spot { cos_half: 0.7, smooth_inv: 5.0 } } else { Spot::NONE };
        let s = 0.1 + r.next();
        let intensity = if kind == LightKind::Directional { [s * 0.01; 3] } else { [s, s * 0.8, s * 0.6] };
        v.push(PointLight { kind, position, normal, intensity, spot, cast_shadow: true, touching: false });
    }
    LightSet { lights: v }
}

fn points(n: usize, seed: u64) -> Vec<ShadingPoint> {
    let mut r = Rng(seed);
    (0..n)
        .map(|_| {
            let z = Vec3::new(0.0, 0.0, 1.0);
            ShadingPoint::new(Vec3::new(r.next() * 100.0 - 50.0, r.next() * 100.0 - 50.0, 0.0), z, z, [0.8, 0.8, 0.8])
        })
        .collect()
}

fn main() {
    let out = std::env::args().nth(1);
    let mut csv = String::from(
        "lights,build_s,bytes_per_light,peak_bytes_per_light,points,mean_cut,mean_rays,mean_evals,cut_s\n",
    );
    for &n in &[10_000usize, 100_000, 1_000_000] {
        let ls = Arc::new(lights(n, 7 + n as u64));
        let before = LIVE.load(Relaxed);
        PEAK.store(before, Relaxed);
        let t = Instant::now();
        let tree = LightTree::build(&ls, 1);
        let build_s = t.elapsed().as_secs_f64();
        // Peak: lights plus everything live while building (the tree included).
        let peak = PEAK.load(Relaxed);
        let bpl = tree.bytes_per_light(&ls);
        let peak_bpl = peak as f64 / n as f64;
        let np = 2000;
        let pts = points(np, 99);
        let t = Instant::now();
        let mut integ = LightcutIntegrator::new(ls.clone(), Arc::new(tree), pts, ShadingParams::default(), 0.02, 1000);
        run_with(&mut integ, 1 << 20, |b| vec![true; b.len()]);
        let cut_s = t.elapsed().as_secs_f64();
        let e = integ.estimate();
        let mean = |v: &[u32]| v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64;
        let (mc, mr, me) = (mean(&e.cut_size), mean(&e.shadow_rays), mean(&e.lights_evaluated));
        eprintln!(
            "{n:>8} lights: build {build_s:.3} s, {bpl:.1} B/light final, {peak_bpl:.1} B/light peak (lights + build), \
             {np} points at 2%: cut {mc:.1}, rays {mr:.1}, evals {me:.1} ({cut_s:.3} s)"
        );
        csv += &format!("{n},{build_s:.4},{bpl:.1},{peak_bpl:.1},{np},{mc:.2},{mr:.2},{me:.2},{cut_s:.4}\n");
    }
    match out {
        Some(p) => std::fs::write(&p, csv).expect("write csv"),
        None => print!("{csv}"),
    }
}
