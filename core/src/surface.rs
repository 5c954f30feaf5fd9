//! Where a ray meets the scene's triangles: the hit point, the geometric and the shading
//! normal, which side was hit and the interpolated UV. The add-on (`surface.py`) asks this for
//! every eye ray, photon and corner ray and adds materials, textures and bent normals: the
//! per-ray arithmetic runs here, in parallel, instead of in numpy on Python's one thread.
//!
//! Surfaces are two-sided as in Cycles: both normals face the ray's origin. A shading normal
//! that ends up on the far side of the geometric one (strong smoothing of a coarse mesh, a
//! flipped custom normal) would light the surface from inside: the geometric normal replaces it.
//! Layer 2 (see `lib.rs`): uses only `vec3`.

use crate::vec3::{DVec3, Vec3};

/// The triangles a hit refers to, as the add-on exports them: `vertices` (x, y, z per
/// vertex), `triangles` (three vertex indices each), `corner_normals` (three normals per
/// triangle, nine floats), `uvs` (three UV pairs per triangle, six floats) or empty.
#[derive(Clone, Copy)]
pub struct TriangleMesh<'a> {
    pub vertices: &'a [f32],
    pub triangles: &'a [i32],
    pub corner_normals: &'a [f32],
    pub uvs: &'a [f32],
}

/// A ray's hit on the mesh (f64: positions are interpolated from the vertices, which is more
/// accurate far from the origin than `o + t d` from Embree's f32 distance).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceHit {
    pub position: DVec3,
    /// Unit, facing the ray's origin (zero for a degenerate triangle).
    pub geom_normal: DVec3,
    /// Unit shading normal, on the geometric normal's side.
    pub normal: DVec3,
    /// The ray hit the side Blender's (corner) normals point to.
    pub front: bool,
    /// The normals were negated to face the ray (the ray came from behind the winding).
    pub flipped: bool,
    /// The UV at the hit (zero when the mesh has no UVs).
    pub uv: [f64; 2],
}

impl TriangleMesh<'_> {
    pub fn triangle_count(&self) -> usize {
        self.triangles.len() / 3
    }

    /// Whether triangle `prim` exists and its vertex indices are in range.
    pub fn is_valid(&self, prim: i64) -> bool {
        let nv = (self.vertices.len() / 3) as i64;
        prim >= 0
            && (prim as usize) < self.triangle_count()
            && self.triangles[3 * prim as usize..3 * prim as usize + 3].iter().all(|&i| i >= 0 && (i as i64) < nv)
    }

    fn vertex(&self, i: i32) -> DVec3 {
        let k = 3 * i as usize;
        DVec3::from(Vec3::from_slice(&self.vertices[k..k + 3]))
    }

    /// The hit of a ray of unit direction `d` on triangle `prim` (`is_valid`) at barycentrics
    /// (`u`, `v`) (Embree's: the weights of the second and third vertex).
    pub fn hit(&self, prim: usize, u: f32, v: f32, d: Vec3) -> SurfaceHit {
        let t = &self.triangles[3 * prim..3 * prim + 3];
        let (v0, v1, v2) = (self.vertex(t[0]), self.vertex(t[1]), self.vertex(t[2]));
        let (uu, vv) = (u as f64, v as f64);
        let ww = 1.0 - uu - vv;
        let position = v0 * ww + v1 * uu + v2 * vv;
        let mut ng = (v1 - v0).cross(v2 - v0);
        ng = ng / ng.length().max(1e-300);
        let cn = &self.corner_normals[9 * prim..9 * prim + 9];
        let c = |k: usize| DVec3::from(Vec3::from_slice(&cn[3 * k..3 * k + 3]));
        let (c0, c1, c2) = (c(0), c(1), c(2));
        let mut ns = c0 * ww + c1 * uu + c2 * vv;
        let len = ns.length();
        ns = if len > 1e-12 { ns / len } else { ng };
        let d = DVec3::from(d);
        let front = (c0 + c1 + c2).dot(d) < 0.0;
        let flipped = ng.dot(d) > 0.0;
        if flipped {
            ng = -ng;
            ns = -ns;
        }
        if ns.dot(ng) <= 1e-6 {
            ns = ng;
        }
        let uv = if self.uvs.is_empty() {
            [0.0; 2]
        } else {
            let w = &self.uvs[6 * prim..6 * prim + 6];
            std::array::from_fn(|j| ww * w[j] as f64 + uu * w[2 + j] as f64 + vv * w[4 + j] as f64)
        };
        SurfaceHit { position, geom_normal: ng, normal: ns, front, flipped, uv }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One triangle in the z = 0 plane (winding normal +z) with the given corner normals.
    fn one(corner: [f32; 3], uvs: &[f32]) -> (Vec<f32>, Vec<i32>, Vec<f32>, Vec<f32>) {
        (
            vec![0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0],
            vec![0, 1, 2],
            corner.iter().cycle().take(9).copied().collect(),
            uvs.to_vec(),
        )
    }

    fn mesh<'a>(m: &'a (Vec<f32>, Vec<i32>, Vec<f32>, Vec<f32>)) -> TriangleMesh<'a> {
        TriangleMesh { vertices: &m.0, triangles: &m.1, corner_normals: &m.2, uvs: &m.3 }
    }

    fn close(a: DVec3, b: DVec3, tol: f64) -> bool {
        (a - b).length() <= tol
    }

    #[test]
    fn normals_face_the_ray_and_stay_on_the_geometric_side() {
        let down = Vec3::new(0.0, 0.0, -1.0);
        let m = one([0.0, 0.0, 1.0], &[]);
        let h = mesh(&m).hit(0, 0.2, 0.3, down);
        assert!(close(h.position, DVec3::new(0.2, 0.3, 0.0), 1e-7));
        assert!(h.front && !h.flipped);
        assert_eq!((h.geom_normal, h.normal), (DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, 0.0, 1.0)));
        // Seen from below: both normals flip, the back side was hit.
        let h = mesh(&m).hit(0, 0.2, 0.3, -down);
        assert!(!h.front && h.flipped);
        assert_eq!((h.geom_normal, h.normal), (DVec3::new(0.0, 0.0, -1.0), DVec3::new(0.0, 0.0, -1.0)));
        // Smooth normals twisted below the surface (a flipped custom normal) would light it from
        // inside: the geometric normal replaces them.
        let m = one([0.9, 0.0, -0.436], &[]);
        let h = mesh(&m).hit(0, 0.2, 0.3, down);
        assert_eq!(h.normal, h.geom_normal);
        // Ordinary smoothing is kept.
        let m = one([0.3, 0.0, 0.954], &[]);
        let h = mesh(&m).hit(0, 0.2, 0.3, down);
        assert!(close(h.normal, DVec3::new(0.3, 0.0, 0.954).normalized(), 1e-6));
    }

    #[test]
    fn barycentrics_interpolate_positions_normals_and_uvs_as_embree_defines_them() {
        // Embree: p = (1 - u - v) p0 + u p1 + v p2. Random triangles, corners and UVs against that.
        let mut s = 7u64;
        let mut r = || {
            s = crate::sampler::splitmix64(s);
            (s >> 40) as f32 / (1u64 << 24) as f32 * 2.0 - 1.0
        };
        for _ in 0..200 {
            let vertices: Vec<f32> = (0..9).map(|_| 10.0 * r()).collect();
            let mut corner: Vec<f32> = (0..9).map(|_| r()).collect();
            // Corner normals near the winding normal, so that none is replaced.
            let p =
                |k: usize| DVec3::new(vertices[3 * k] as f64, vertices[3 * k + 1] as f64, vertices[3 * k + 2] as f64);
            let wn = (p(1) - p(0)).cross(p(2) - p(0)).normalized();
            for k in 0..3 {
                for (j, w) in [wn.x, wn.y, wn.z].iter().enumerate() {
                    corner[3 * k + j] = 0.2 * corner[3 * k + j] + *w as f32;
                }
            }
            let uvs: Vec<f32> = (0..6).map(|_| r()).collect();
            let m = (vertices.clone(), vec![0, 1, 2], corner.clone(), uvs.clone());
            let (u, v) = (0.5 * (r() + 1.0), 0.5 * (r() + 1.0));
            let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
            let d = Vec3::new(-wn.x as f32, -wn.y as f32, -wn.z as f32);
            let h = mesh(&m).hit(0, u, v, d);
            let (uu, vv) = (u as f64, v as f64);
            let w = 1.0 - uu - vv;
            assert!(close(h.position, p(0) * w + p(1) * uu + p(2) * vv, 1e-9));
            assert!(close(h.geom_normal, wn, 1e-9) && h.front && !h.flipped);
            let c = |k: usize| DVec3::new(corner[3 * k] as f64, corner[3 * k + 1] as f64, corner[3 * k + 2] as f64);
            assert!(close(h.normal, (c(0) * w + c(1) * uu + c(2) * vv).normalized(), 1e-9));
            for j in 0..2 {
                let e = w * uvs[j] as f64 + uu * uvs[2 + j] as f64 + vv * uvs[4 + j] as f64;
                assert!((h.uv[j] - e).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn degenerate_triangles_and_bad_indices_are_told_apart() {
        let mut m = one([0.0, 0.0, 1.0], &[]);
        m.0 = vec![0.0; 9]; // all three vertices at one point: no winding normal
        let h = mesh(&m).hit(0, 0.3, 0.3, Vec3::new(0.0, 0.0, -1.0));
        assert!(h.position.is_finite() && h.normal.is_finite() && h.geom_normal == DVec3::ZERO);
        let tm = mesh(&m);
        assert!(tm.is_valid(0) && !tm.is_valid(1) && !tm.is_valid(-1));
        let bad = (m.0.clone(), vec![0, 1, 3], m.2.clone(), vec![]);
        assert!(!mesh(&bad).is_valid(0));
    }
}
