//! Eye rays of a pinhole or orthographic camera, from Blender's camera conventions as the
//! add-on exports them (`export/camera.py`: the view frame, which already has sensor fit,
//! shift and aspect applied, and the camera's rotation, position and clip distances), and the
//! progressive sub-pixel positions of adaptive sampling. Per ray, in parallel in the binding;
//! the thin lens of depth of field is applied afterwards by the add-on.
//! Layer 2 (see `lib.rs`): uses only `vec3`.

use crate::vec3::DVec3;

/// Increments of the R2 sequence (Roberts 2018): powers of the reciprocal of the plastic number.
const R2: [f64; 2] = [0.7548776662466927, 0.5698402909980532];

/// The sub-pixel position in [0,1)^2 of sample `sample` of pixel `pixel_id`: the R2 sequence
/// over the sample index, rotated per pixel by a hash of (seed, pixel), so that any number of
/// samples, added pass after pass (adaptive sampling), stays well spread.
pub fn progressive_offset(pixel_id: u64, sample: u32, seed: u64) -> [f64; 2] {
    let mut h = pixel_id.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ seed.wrapping_mul(0xD1B5_4A32_D192_ED03);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    let shift = [(h & 0xFFFF_FFFF) as f64 / 4294967296.0, (h >> 32) as f64 / 4294967296.0];
    let k = sample as f64 + 1.0;
    [(shift[0] + k * R2[0]) % 1.0, (shift[1] + k * R2[1]) % 1.0]
}

/// A camera: the view frame's bottom-left, bottom-right and top-left corners in camera space
/// (Blender's `Camera.view_frame`), the camera-to-world rotation (unit columns, scale
/// stripped), the eye, and the clip distances.
#[derive(Clone, Copy, Debug)]
pub struct PinholeCamera {
    pub bottom_left: DVec3,
    pub bottom_right: DVec3,
    pub top_left: DVec3,
    /// Rows of the rotation matrix (world = rotation x camera).
    pub rotation: [DVec3; 3],
    pub eye: DVec3,
    pub near: f64,
    pub far: f64,
    pub orthographic: bool,
}

/// One eye ray: it starts on the near clip plane and ends on the far one (as Cycles clips).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EyeRay {
    pub origin: DVec3,
    pub direction: DVec3,
    /// Length to the far clip plane.
    pub tfar: f64,
    /// Distance from the eye (the image plane, orthographic) to the origin.
    pub t_offset: f64,
    /// Cosine between the ray and the view axis (planar depth = distance x this).
    pub view_z: f64,
}

impl PinholeCamera {
    fn rotate(&self, c: DVec3) -> DVec3 {
        DVec3::new(self.rotation[0].dot(c), self.rotation[1].dot(c), self.rotation[2].dot(c))
    }

    /// The view axis in world space (the camera looks down its local -z).
    pub fn forward(&self) -> DVec3 {
        -DVec3::new(self.rotation[0].z, self.rotation[1].z, self.rotation[2].z)
    }

    /// The ray through the image position (`u`, `v`) in [0,1]^2 (0,0 the bottom-left corner).
    pub fn ray(&self, u: f64, v: f64) -> EyeRay {
        let local =
            self.bottom_left + (self.bottom_right - self.bottom_left) * u + (self.top_left - self.bottom_left) * v;
        let forward = self.forward();
        if self.orthographic {
            let origin = self.rotate(DVec3::new(local.x, local.y, 0.0)) + self.eye + forward * self.near;
            return EyeRay { origin, direction: forward, tfar: self.far - self.near, t_offset: self.near, view_z: 1.0 };
        }
        let d = self.rotate(local);
        let d = d / d.length();
        let view_z = d.dot(forward);
        // Cycles clips on planes: the near distance along the ray is near / cos.
        let t_offset = self.near / view_z;
        EyeRay {
            origin: self.eye + d * t_offset,
            direction: d,
            tfar: (self.far - self.near) / view_z,
            t_offset,
            view_z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera(orthographic: bool) -> PinholeCamera {
        // Looking down world -y from (0, 5, 1): camera x = world x, camera y = world z, camera z = world y.
        PinholeCamera {
            bottom_left: DVec3::new(-0.4, -0.3, -1.0),
            bottom_right: DVec3::new(0.4, -0.3, -1.0),
            top_left: DVec3::new(-0.4, 0.3, -1.0),
            rotation: [DVec3::new(1.0, 0.0, 0.0), DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, 1.0, 0.0)],
            eye: DVec3::new(0.0, 5.0, 1.0),
            near: 0.1,
            far: 100.0,
            orthographic,
        }
    }

    fn close(a: DVec3, b: DVec3) -> bool {
        (a - b).length() < 1e-12
    }

    #[test]
    fn perspective_rays_start_and_end_on_the_clip_planes() {
        let c = camera(false);
        let centre = c.ray(0.5, 0.5);
        assert!(close(c.forward(), DVec3::new(0.0, -1.0, 0.0)) && close(centre.direction, c.forward()));
        assert!(close(centre.origin, DVec3::new(0.0, 4.9, 1.0)) && (centre.tfar - 99.9).abs() < 1e-12);
        let corner = c.ray(1.0, 1.0);
        let want = DVec3::new(0.4, -1.0, 0.3) / DVec3::new(0.4, -1.0, 0.3).length();
        assert!(close(corner.direction, want));
        // Both ends on the planes: depth along the view axis is near and far.
        let depth = |p: DVec3| (p - c.eye).dot(c.forward());
        assert!((depth(corner.origin) - 0.1).abs() < 1e-12);
        assert!((depth(corner.origin + corner.direction * corner.tfar) - 100.0).abs() < 1e-9);
        assert!((corner.view_z - want.dot(c.forward())).abs() < 1e-15);
    }

    #[test]
    fn orthographic_rays_are_parallel_and_start_on_the_near_plane() {
        let c = camera(true);
        let r = c.ray(1.0, 0.0);
        assert!(close(r.direction, c.forward()) && r.view_z == 1.0);
        assert!(close(r.origin, DVec3::new(0.4, 4.9, 0.7)) && (r.tfar - 99.9).abs() < 1e-12);
    }

    #[test]
    fn progressive_offsets_are_spread_per_pixel_and_deterministic() {
        let mut cells = [0u32; 16];
        for s in 0..256 {
            let o = progressive_offset(12345, s, 7);
            assert!((0.0..1.0).contains(&o[0]) && (0.0..1.0).contains(&o[1]));
            cells[(o[0] * 4.0) as usize * 4 + (o[1] * 4.0) as usize] += 1;
        }
        // R2 is low-discrepancy: 256 points put 16 +- a few in each of 16 cells.
        assert!(cells.iter().all(|&n| (12..=20).contains(&n)), "{cells:?}");
        assert_eq!(progressive_offset(3, 4, 5), progressive_offset(3, 4, 5));
        assert_ne!(progressive_offset(3, 4, 5), progressive_offset(4, 4, 5));
        assert_ne!(progressive_offset(3, 4, 5), progressive_offset(3, 4, 6));
    }
}
