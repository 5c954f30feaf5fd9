//! The reference integrator: every point light at every shading point, with a shadow
//! ray each. Exact up to float rounding; the ground truth lightcuts are checked against.
//!
//! Layer 9 (see `lib.rs`): each light's term and ray come from `shading.rs` (the same code
//! the lightcut integrator of `cut.rs` evaluates its representatives with).

use std::sync::Arc;

use rayon::prelude::*;

use crate::brdf::Bsdf;
use crate::lights::LightSet;
use crate::shading::{sample_light_bsdf, GroupParams, Receivers, ShadingParams, GROUP_DIRECT};
use crate::vec3::{rgb_add, rgb_scale, Rgb};
use crate::wavefront::{check_answer, fraction, Component, Estimate, Integrator, RayBatch};

pub struct ReferenceIntegrator {
    lights: Arc<LightSet>,
    rx: Receivers,
    params: GroupParams,
    /// Group per light (`shading::GROUP_*`); empty = all direct. VPLs (indirect) are
    /// evaluated with `params.for_group(GROUP_INDIRECT)` (the clamp) and feed `indirect`.
    groups: Arc<Vec<u8>>,
    /// Next (point, light) pair, as `point * n_lights + light`.
    cursor: u64,
    /// For each ray of the batch in flight: its shading point, unshadowed value and
    /// the part of the estimate it feeds.
    pending: Vec<(u32, Rgb, Component)>,
    estimate: Estimate,
}

/// Pairs handled by one parallel task: large enough to amortise the task, small
/// enough to balance two to many cores.
const CHUNK: u64 = 8192;

impl ReferenceIntegrator {
    /// `points`: shading points (diffuse) or `Receivers` (with materials).
    pub fn new(lights: Arc<LightSet>, points: impl Into<Receivers>, params: ShadingParams) -> Self {
        let rx = points.into();
        let n = rx.len();
        let mut estimate = Estimate::new(n);
        let nl = lights.len() as u32;
        estimate.lights_evaluated.iter_mut().for_each(|v| *v = nl);
        estimate.cut_size.iter_mut().for_each(|v| *v = nl);
        ReferenceIntegrator {
            lights,
            rx,
            params: GroupParams::new(params),
            groups: Arc::new(Vec::new()),
            cursor: 0,
            pending: Vec::new(),
            estimate,
        }
    }

    /// A group per light (as `LightTree::build_grouped`). Panics if the length differs
    /// from the light count (an empty vector = all direct).
    pub fn with_groups(mut self, groups: Arc<Vec<u8>>) -> Self {
        assert!(groups.is_empty() || groups.len() == self.lights.len(), "one group per light");
        self.groups = groups;
        self
    }

    /// Per-point materials (`Receivers::set_materials`). Panics if the lengths differ.
    pub fn with_materials(mut self, bsdfs: Vec<Bsdf>) -> Self {
        self.rx.set_materials(bsdfs);
        self
    }

    fn accumulate(&mut self, p: u32, v: Rgb, comp: Component) {
        let r = &mut self.estimate.radiance[p as usize];
        *r = rgb_add(*r, v);
        let part = match comp {
            Component::Environment => &mut self.estimate.environment[p as usize],
            Component::Indirect => &mut self.estimate.indirect[p as usize],
            Component::Direct => return,
        };
        *part = rgb_add(*part, v);
    }

    fn total(&self) -> u64 {
        self.rx.len() as u64 * self.lights.len() as u64
    }
}

struct ChunkOut {
    rays: RayBatch,
    pending: Vec<(u32, Rgb, Component)>,
    /// Contributions of lights that cast no shadow: added without a ray.
    direct: Vec<(u32, Rgb, Component)>,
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
        let rx = &self.rx;
        let params = &self.params;
        let groups = &self.groups;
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
                    let group = groups.get(li).copied().unwrap_or(GROUP_DIRECT);
                    let prm = params.of(group);
                    if let Some(smp) = sample_light_bsdf(&lights[li], &rx.points[pi], rx.glossy(pi), prm) {
                        let comp = Component::of(lights[li].kind, group);
                        if lights[li].cast_shadow {
                            out.rays.push(&smp.ray);
                            out.pending.push((pi as u32, smp.value, comp));
                        } else {
                            out.direct.push((pi as u32, smp.value, comp));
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
            for (p, v, comp) in o.direct {
                self.accumulate(p, v, comp);
            }
        }
        for &(p, _, _) in &self.pending {
            self.estimate.shadow_rays[p as usize] += 1;
        }
        Some(batch)
    }

    fn set_visibility(&mut self, transmittance: &[f32]) -> Result<(), String> {
        check_answer(transmittance.len(), self.pending.len())?;
        let pending = std::mem::take(&mut self.pending);
        for (&(p, v, comp), &t) in pending.iter().zip(transmittance) {
            if t > 0.0 {
                self.accumulate(p, if t == 1.0 { v } else { rgb_scale(v, t) }, comp);
            }
        }
        Ok(())
    }

    fn progress(&self) -> f64 {
        fraction(self.cursor, self.total())
    }

    fn estimate(&self) -> &Estimate {
        &self.estimate
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lights::{LightKind, PointLight, Spot};
    use crate::shading::{unshadowed_sum, ShadingPoint, GROUP_INDIRECT};
    use crate::vec3::Vec3;
    use crate::wavefront::run_with;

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
                touching: false,
            });
        }
        let pts = (0..np)
            .map(|j| {
                let z = Vec3::new(0.0, 0.0, 1.0);
                ShadingPoint::new(Vec3::new(j as f32 * 0.1 - 1.0, 0.3, 0.0), z, z, [0.8, 0.5, 0.2])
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
    fn transmittance_scales_the_shadowed_part() {
        // Every shadow ray seen through an occluder of transmittance 0.25: lights that cast
        // shadows count a quarter, lights that do not count fully (they trace no ray).
        let (lights, pts) = scene(50, 9);
        let p = ShadingParams::default();
        let mut open = ReferenceIntegrator::new(lights.clone(), pts.clone(), p);
        run_with(&mut open, 64, |b| vec![true; b.len()]);
        let mut blocked = ReferenceIntegrator::new(lights.clone(), pts.clone(), p);
        run_with(&mut blocked, 64, |b| vec![false; b.len()]);
        let mut quarter = ReferenceIntegrator::new(lights.clone(), pts.clone(), p);
        while let Some(b) = quarter.next_rays(64) {
            quarter.set_visibility(&vec![0.25; b.len()]).unwrap();
        }
        for j in 0..pts.len() {
            for c in 0..3 {
                let (o, z) = (open.estimate().radiance[j][c], blocked.estimate().radiance[j][c]);
                let want = z + 0.25 * (o - z);
                let got = quarter.estimate().radiance[j][c];
                assert!((got - want).abs() <= 1e-5 * want.abs().max(1e-3), "point {j}: {got} vs {want}");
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

    /// Lights alternate between the groups; VPLs (group 1) sit close to the points so
    /// that the clamp matters.
    fn grouped(nl: usize, np: usize) -> (Arc<LightSet>, Arc<Vec<u8>>, Vec<ShadingPoint>) {
        let (lights, pts) = scene(nl, np);
        let mut ls = (*lights).clone();
        let groups: Vec<u8> = (0..nl).map(|i| (i % 2) as u8).collect();
        for (i, l) in ls.lights.iter_mut().enumerate() {
            if groups[i] == GROUP_INDIRECT {
                l.kind = LightKind::Oriented;
                let t = i as f32 * 0.61;
                l.position = Vec3::new(t.sin() * 1.2, 0.3 + t.cos() * 0.05, 0.02 + 0.03 * (t * 3.0).sin().abs());
            }
        }
        (Arc::new(ls), Arc::new(groups), pts)
    }

    fn clamped_params() -> ShadingParams {
        ShadingParams { vpl_min_distance: 0.25, ..ShadingParams::default() }
    }

    #[test]
    fn indirect_part_is_the_indirect_group_alone_with_the_clamp() {
        let (lights, groups, pts) = grouped(40, 11);
        let prm = clamped_params();
        let mut integ = ReferenceIntegrator::new(lights.clone(), pts.clone(), prm).with_groups(groups.clone());
        run_with(&mut integ, 64, |b| vec![true; b.len()]);
        let pick = |g: u8| -> Vec<PointLight> {
            lights.lights.iter().zip(groups.iter()).filter(|(_, &x)| x == g).map(|(l, _)| *l).collect()
        };
        let (ind, dir) = (pick(GROUP_INDIRECT), pick(GROUP_DIRECT));
        let env: Vec<PointLight> = dir.iter().filter(|l| l.kind == LightKind::Directional).cloned().collect();
        let mut clamped_somewhere = false;
        for (j, sp) in pts.iter().enumerate() {
            let want = unshadowed_sum(&ind, sp, &prm.for_group(GROUP_INDIRECT));
            let unclamped = unshadowed_sum(&ind, sp, &prm);
            clamped_somewhere |= unclamped[0] > want[0] * 1.01;
            let e = integ.estimate();
            let want_all = rgb_add(want, unshadowed_sum(&dir, sp, &prm));
            let want_env = unshadowed_sum(&env, sp, &prm);
            for c in 0..3 {
                assert!((e.indirect[j][c] - want[c]).abs() <= 1e-5 * want[c].abs().max(1e-3));
                assert!((e.radiance[j][c] - want_all[c]).abs() <= 1e-5 * want_all[c].abs().max(1e-3));
                assert!((e.environment[j][c] - want_env[c]).abs() <= 1e-5 * want_env[c].abs().max(1e-3));
            }
        }
        assert!(clamped_somewhere, "the test scene must exercise the clamp");
    }

    #[test]
    fn trees_never_mix_groups_and_exact_cuts_match_the_reference_split() {
        use crate::cut::LightcutIntegrator;
        use crate::light_tree::{LightTree, NONE};
        let (lights, groups, pts) = grouped(60, 9);
        let tree = Arc::new(LightTree::build_grouped(&lights, &groups, 3));
        // Direct: omni, oriented, directional; indirect: oriented.
        assert_eq!(tree.roots.len(), 4);
        fn leaves(t: &LightTree, n: u32, out: &mut Vec<u32>) {
            let node = &t.nodes[n as usize];
            if node.left == NONE {
                out.push(node.rep);
            } else {
                leaves(t, node.left, out);
                leaves(t, node.right, out);
            }
        }
        for (k, node) in tree.nodes.iter().enumerate() {
            let mut l = Vec::new();
            leaves(&tree, k as u32, &mut l);
            assert!(l.iter().all(|&i| groups[i as usize] == groups[node.rep as usize]), "node {k} mixes groups");
        }
        let prm = clamped_params();
        let mut refi = ReferenceIntegrator::new(lights.clone(), pts.clone(), prm).with_groups(groups.clone());
        run_with(&mut refi, 100, |b| vec![true; b.len()]);
        let mut cut = LightcutIntegrator::new(lights.clone(), tree.clone(), pts.clone(), prm, 0.0, u32::MAX);
        run_with(&mut cut, 100, |b| vec![true; b.len()]);
        for j in 0..pts.len() {
            for c in 0..3 {
                let (a, b) = (cut.estimate().indirect[j][c], refi.estimate().indirect[j][c]);
                assert!((a - b).abs() <= 1e-4 * b.abs().max(1e-3), "indirect {a} vs {b}");
                let (a, b) = (cut.estimate().radiance[j][c], refi.estimate().radiance[j][c]);
                assert!((a - b).abs() <= 1e-4 * b.abs().max(1e-3), "radiance {a} vs {b}");
            }
        }
        // A 2% cut keeps the split: the indirect part stays within the cut's error of the exact one.
        let mut cut2 = LightcutIntegrator::new(lights.clone(), tree, pts.clone(), prm, 0.02, 1000);
        run_with(&mut cut2, 100, |b| vec![true; b.len()]);
        for j in 0..pts.len() {
            let (a, b) = (cut2.estimate().indirect[j][0], refi.estimate().indirect[j][0]);
            let tot = refi.estimate().radiance[j][0];
            assert!((a - b).abs() <= 0.05 * tot.max(1e-6), "2% cut indirect {a} vs {b}");
        }
    }

    #[test]
    fn clamped_vpl_bounds_stay_conservative() {
        use crate::bounds::cluster_bound;
        use crate::light_tree::LightTree;
        let (lights, groups, pts) = grouped(80, 15);
        let tree = LightTree::build_grouped(&lights, &groups, 1);
        let prm = clamped_params().for_group(GROUP_INDIRECT);
        let root = *tree.roots.last().unwrap();
        // Every indirect node bounds each of its lights' clamped term at every point.
        for sp in &pts {
            let mut stack = vec![root];
            while let Some(n) = stack.pop() {
                let node = &tree.nodes[n as usize];
                let b = cluster_bound(LightKind::Oriented, &node.bbox, &node.cone, sp, &prm);
                let mut ls = Vec::new();
                let mut st = vec![n];
                while let Some(m) = st.pop() {
                    let x = &tree.nodes[m as usize];
                    if x.is_leaf() {
                        ls.push(x.rep)
                    } else {
                        st.push(x.left);
                        st.push(x.right);
                    }
                }
                for &li in &ls {
                    let l = &lights.lights[li as usize];
                    if let Some(smp) = crate::shading::sample_light(l, sp, &prm) {
                        let per = smp.value[0] / (sp.albedo[0] * l.intensity[0]);
                        assert!(b as f32 >= per * (1.0 - 1e-6), "bound {b} < term {per}");
                    }
                }
                if !node.is_leaf() {
                    stack.push(node.left);
                    stack.push(node.right);
                }
            }
        }
    }

    #[test]
    fn wrong_visibility_length_is_an_error_not_a_panic() {
        let (lights, pts) = scene(10, 3);
        let mut integ = ReferenceIntegrator::new(lights, pts, ShadingParams::default());
        let b = integ.next_rays(100).unwrap();
        assert!(integ.set_visibility(&vec![1.0; b.len() + 1]).is_err());
    }
}
