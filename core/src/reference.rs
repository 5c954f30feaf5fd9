//! The reference integrator: every point light at every shading point, with a shadow
//! ray each. Exact up to float rounding; the ground truth lightcuts are checked against.

use std::sync::Arc;

use rayon::prelude::*;

use crate::lights::{LightKind, LightSet};
use crate::brdf::Bsdf;
use crate::shading::{sample_light_bsdf, ShadingParams, ShadingPoint};
use crate::vec3::{rgb_add, Rgb};
use crate::wavefront::{Estimate, Integrator, RayBatch};

pub struct ReferenceIntegrator {
    lights: Arc<LightSet>,
    points: Vec<ShadingPoint>,
    /// Per-point materials (`None`: every point diffuse with its `albedo`).
    bsdfs: Option<Vec<Bsdf>>,
    params: ShadingParams,
    /// Next (point, light) pair, as `point * n_lights + light`.
    cursor: u64,
    /// For each ray of the batch in flight: its shading point, unshadowed value and
    /// whether the light is directional (environment).
    pending: Vec<(u32, Rgb, bool)>,
    estimate: Estimate,
}

/// Pairs handled by one parallel task: large enough to amortise the task, small
/// enough to balance two to many cores.
const CHUNK: u64 = 8192;

impl ReferenceIntegrator {
    pub fn new(lights: Arc<LightSet>, points: Vec<ShadingPoint>, params: ShadingParams) -> Self {
        let n = points.len();
        let mut estimate = Estimate::new(n);
        let nl = lights.len() as u32;
        estimate.lights_evaluated.iter_mut().for_each(|v| *v = nl);
        estimate.cut_size.iter_mut().for_each(|v| *v = nl);
        ReferenceIntegrator { lights, points, bsdfs: None, params, cursor: 0, pending: Vec::new(), estimate }
    }

    /// Per-point materials, one per shading point (prepared for the point's view
    /// direction and normal). A diffuse `Bsdf` sets the point's `albedo` and keeps the
    /// diffuse path bit-identical. Panics if the lengths differ.
    pub fn with_materials(mut self, bsdfs: Vec<Bsdf>) -> Self {
        assert_eq!(bsdfs.len(), self.points.len(), "one material per shading point");
        crate::brdf::apply_diffuse_albedo(&mut self.points, &bsdfs);
        self.bsdfs = Some(bsdfs);
        self
    }

    fn accumulate(&mut self, p: u32, v: Rgb, env: bool) {
        let r = &mut self.estimate.radiance[p as usize];
        *r = rgb_add(*r, v);
        if env {
            let e = &mut self.estimate.environment[p as usize];
            *e = rgb_add(*e, v);
        }
    }

    fn total(&self) -> u64 {
        self.points.len() as u64 * self.lights.len() as u64
    }
}

struct ChunkOut {
    rays: RayBatch,
    pending: Vec<(u32, Rgb, bool)>,
    /// Contributions of lights that cast no shadow: added without a ray.
    direct: Vec<(u32, Rgb, bool)>,
}

impl Integrator for ReferenceIntegrator {
    fn next_rays(&mut self, max_rays: usize) -> Option<RayBatch> {
        if !self.pending.is_empty() {
            panic!("next_rays called before set_visibility for the previous batch");
        }
        let total = self.total();
        if self.cursor >= total {
            return None;
        }
        let nl = self.lights.len() as u64;
        let end = (self.cursor + max_rays.max(1) as u64).min(total);
        let starts: Vec<u64> = (self.cursor..end).step_by(CHUNK as usize).collect();
        let lights = &self.lights.lights;
        let points = &self.points;
        let bsdfs = self.bsdfs.as_deref();
        let params = &self.params;
        let outs: Vec<ChunkOut> = starts
            .par_iter()
            .map(|&s| {
                let e = (s + CHUNK).min(end);
                let mut out = ChunkOut {
                    rays: RayBatch::with_capacity((e - s) as usize),
                    pending: Vec::with_capacity((e - s) as usize),
                    direct: Vec::new(),
                };
                for k in s..e {
                    let (pi, li) = ((k / nl) as usize, (k % nl) as usize);
                    if let Some(smp) = sample_light_bsdf(&lights[li], &points[pi], bsdfs.map(|b| &b[pi]), params) {
                        let env = lights[li].kind == LightKind::Directional;
                        if lights[li].cast_shadow {
                            out.rays.push(&smp.ray);
                            out.pending.push((pi as u32, smp.value, env));
                        } else {
                            out.direct.push((pi as u32, smp.value, env));
                        }
                    }
                }
                out
            })
            .collect();
        self.cursor = end;
        let mut batch = RayBatch::default();
        for mut o in outs {
            batch.append(&mut o.rays);
            self.pending.append(&mut o.pending);
            for (p, v, env) in o.direct {
                self.accumulate(p, v, env);
            }
        }
        for &(p, _, _) in &self.pending {
            self.estimate.shadow_rays[p as usize] += 1;
        }
        Some(batch)
    }

    fn set_visibility(&mut self, unoccluded: &[bool]) -> Result<(), String> {
        if unoccluded.len() != self.pending.len() {
            return Err(format!(
                "visibility has {} entries but the batch had {} rays",
                unoccluded.len(),
                self.pending.len()
            ));
        }
        let pending = std::mem::take(&mut self.pending);
        for (&(p, v, env), &vis) in pending.iter().zip(unoccluded) {
            if vis {
                self.accumulate(p, v, env);
            }
        }
        Ok(())
    }

    fn progress(&self) -> f64 {
        let t = self.total();
        if t == 0 {
            1.0
        } else {
            self.cursor as f64 / t as f64
        }
    }

    fn estimate(&self) -> &Estimate {
        &self.estimate
    }
}

/// Drive an integrator to completion with a visibility oracle (tests, benches).
pub fn run_with<I: Integrator, F: FnMut(&RayBatch) -> Vec<bool>>(integ: &mut I, max_rays: usize, mut vis: F) {
    while let Some(batch) = integ.next_rays(max_rays) {
        let v = vis(&batch);
        integ.set_visibility(&v).expect("visibility length");
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lights::{LightKind, PointLight, Spot};
    use crate::shading::unshadowed_sum;
    use crate::vec3::Vec3;

    fn scene(nl: usize, np: usize) -> (Arc<LightSet>, Vec<ShadingPoint>) {
        let mut lights = Vec::new();
        for i in 0..nl {
            let t = i as f32 * 0.37;
            lights.push(PointLight {
                kind: match i % 3 {
                    0 => LightKind::Omni,
                    1 => LightKind::Oriented,
                    _ => LightKind::Directional,
                },
                position: if i % 3 == 2 {
                    Vec3::new(t.sin() * 0.3, t.cos() * 0.3, 1.0).normalized()
                } else {
                    Vec3::new(t.sin() * 3.0, t.cos() * 3.0, 2.0 + (t * 0.1).sin())
                },
                normal: Vec3::new(0.0, 0.0, -1.0),
                intensity: [1.0 + (i % 5) as f32, 2.0, 0.5],
                spot: Spot::NONE,
                cast_shadow: i % 7 != 0,
            });
        }
        let pts = (0..np)
            .map(|j| ShadingPoint {
                position: Vec3::new(j as f32 * 0.1 - 1.0, 0.3, 0.0),
                normal: Vec3::new(0.0, 0.0, 1.0),
                geom_normal: Vec3::new(0.0, 0.0, 1.0),
                albedo: [0.8, 0.5, 0.2],
            })
            .collect();
        (Arc::new(LightSet { lights }), pts)
    }

    #[test]
    fn unoccluded_reference_equals_the_plain_sum_for_any_batch_size() {
        let (lights, pts) = scene(50, 23);
        for &batch in &[1usize, 7, 100, 1_000_000] {
            let mut integ = ReferenceIntegrator::new(lights.clone(), pts.clone(), ShadingParams::default());
            run_with(&mut integ, batch, |b| vec![true; b.len()]);
            for (j, sp) in pts.iter().enumerate() {
                let want = unshadowed_sum(&lights.lights, sp, &ShadingParams::default());
                let got = integ.estimate().radiance[j];
                for c in 0..3 {
                    assert!((got[c] - want[c]).abs() <= 1e-5 * want[c].abs().max(1e-3), "batch {batch}");
                }
            }
        }
    }

    #[test]
    fn fully_occluded_leaves_only_lights_without_shadows() {
        let (lights, pts) = scene(50, 5);
        let mut integ = ReferenceIntegrator::new(lights.clone(), pts.clone(), ShadingParams::default());
        run_with(&mut integ, 64, |b| vec![false; b.len()]);
        let no_shadow: Vec<PointLight> = lights.lights.iter().filter(|l| !l.cast_shadow).cloned().collect();
        for (j, sp) in pts.iter().enumerate() {
            let want = unshadowed_sum(&no_shadow, sp, &ShadingParams::default());
            let got = integ.estimate().radiance[j];
            assert!((got[0] - want[0]).abs() <= 1e-5 * want[0].max(1e-3));
            // One ray per light that casts a shadow and can reach the point.
            assert!(integ.estimate().shadow_rays[j] <= 50 - no_shadow.len() as u32);
        }
        assert_eq!(integ.progress(), 1.0);
    }

    #[test]
    fn environment_part_is_the_directional_lights_alone() {
        let (lights, pts) = scene(30, 9);
        let mut integ = ReferenceIntegrator::new(lights.clone(), pts.clone(), ShadingParams::default());
        run_with(&mut integ, 50, |b| vec![true; b.len()]);
        let dir: Vec<PointLight> = lights.lights.iter().filter(|l| l.kind == LightKind::Directional).cloned().collect();
        for (j, sp) in pts.iter().enumerate() {
            let want = unshadowed_sum(&dir, sp, &ShadingParams::default());
            let got = integ.estimate().environment[j];
            for c in 0..3 {
                assert!((got[c] - want[c]).abs() <= 1e-5 * want[c].abs().max(1e-3));
            }
        }
    }

    #[test]
    fn wrong_visibility_length_is_an_error_not_a_panic() {
        let (lights, pts) = scene(10, 3);
        let mut integ = ReferenceIntegrator::new(lights, pts, ShadingParams::default());
        let b = integ.next_rays(100).unwrap();
        assert!(integ.set_visibility(&vec![true; b.len() + 1]).is_err());
    }
}
