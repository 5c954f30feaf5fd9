//! Image textures looked up at UV coordinates, as the add-on's exporter reads them
//! (`lightcuts_addon/export/textures.py`, `Texture.sample`): the same wrap modes, the same
//! half-pixel convention (texel centres at (i + 0.5) / width) and the same bilinear weights,
//! computed in f64 in the same order, so the two agree to the last bit (an sRGB-encoded
//! texture's decode, `srgb_to_linear`, may differ from numpy's power in the last bit); and the mean of a
//! texture over a triangle of UV space (the power of a textured emissive triangle).
//!
//! Layer 2 (see `lib.rs`): uses `vec3` only.

use crate::vec3::Rgb;

/// Texel interpolation (Blender's Cubic and Smart are read as Linear, as the exporter does).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Interp {
    Linear,
    Closest,
}

/// What lies outside [0, 1]^2 (Blender's image extension modes).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Extension {
    /// Tiled.
    Repeat,
    /// The edge texels continue.
    Extend,
    /// Black outside.
    Clip,
    /// Tiled, every other tile mirrored.
    Mirror,
}

/// An RGB image in scene-linear values, row 0 at the bottom (v = 0), as Blender stores it.
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    pub width: u32,
    pub height: u32,
    /// `width * height` texels, row by row from the bottom.
    pub pixels: Vec<Rgb>,
    pub interpolation: Interp,
    pub extension: Extension,
    /// The texels are sRGB-encoded: a lookup interpolates them and decodes the result, as
    /// Cycles does for the 8-bit sRGB images it keeps encoded (`svm_image_texture`,
    /// NODE_IMAGE_COMPRESS_AS_SRGB), and as the exporter's `Texture.sample` does.
    pub srgb: bool,
}

/// The sRGB transfer function decoded (the exporter's `colour.srgb_to_linear`, in f32).
#[inline]
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// numpy's float `mod` (`np.mod(a, b)`, b > 0): fmod, moved into [0, b).
#[inline]
fn py_mod(a: f64, b: f64) -> f64 {
    let m = a % b;
    if m < 0.0 {
        m + b
    } else if m == 0.0 {
        0.0
    } else {
        m
    }
}

impl Texture {
    /// The texel index along an axis of `n` texels: modulo for Repeat, clamped otherwise
    /// (the exporter's `_wrap`).
    #[inline]
    fn wrap(&self, i: i64, n: u32) -> usize {
        let n = n as i64;
        (if self.extension == Extension::Repeat { i.rem_euclid(n) } else { i.clamp(0, n - 1) }) as usize
    }

    #[inline]
    fn texel(&self, x: usize, y: usize) -> Rgb {
        self.pixels[y * self.width as usize + x]
    }

    /// RGB at `uv`. Black for a texture without texels (or fewer than `width * height`) and
    /// for non-finite UVs (where the exporter's numpy arithmetic would give NaN).
    pub fn sample(&self, uv: [f32; 2]) -> Rgb {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || self.pixels.len() < w as usize * h as usize {
            return [0.0; 3];
        }
        let (mut u, mut v) = (uv[0] as f64, uv[1] as f64);
        if !(u.is_finite() && v.is_finite()) {
            return [0.0; 3];
        }
        match self.extension {
            Extension::Clip if !(0.0..=1.0).contains(&u) || !(0.0..=1.0).contains(&v) => return [0.0; 3],
            Extension::Repeat => {
                u -= u.floor();
                v -= v.floor();
            }
            Extension::Mirror => {
                u = 1.0 - (1.0 - py_mod(u, 2.0)).abs();
                v = 1.0 - (1.0 - py_mod(v, 2.0)).abs();
            }
            _ => {}
        }
        // Texel centres at (i + 0.5) / n.
        let (x, y) = (u * w as f64 - 0.5, v * h as f64 - 0.5);
        if self.interpolation == Interp::Closest {
            let p = self.texel(self.wrap((x + 0.5).floor() as i64, w), self.wrap((y + 0.5).floor() as i64, h));
            return if self.srgb { p.map(srgb_to_linear) } else { p };
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let (xa, xb) = (self.wrap(x0, w), self.wrap(x0 + 1, w));
        let (ya, yb) = (self.wrap(y0, h), self.wrap(y0 + 1, h));
        let (p00, p10, p01, p11) = (self.texel(xa, ya), self.texel(xb, ya), self.texel(xa, yb), self.texel(xb, yb));
        let (w00, w10, w01, w11) = ((1.0 - fx) * (1.0 - fy), fx * (1.0 - fy), (1.0 - fx) * fy, fx * fy);
        let mut out = [0.0f32; 3];
        for c in 0..3 {
            // The exporter's expression and order: ((w00 p00 + w10 p10) + w01 p01) + w11 p11.
            let s = w00 * p00[c] as f64 + w10 * p10[c] as f64 + w01 * p01[c] as f64 + w11 * p11[c] as f64;
            out[c] = if self.srgb { srgb_to_linear(s as f32) } else { s as f32 };
        }
        out
    }

    /// The mean of the texture over the triangle of UV space `uv` (its area measure), from
    /// n x n stratified points: the centres of an n x n grid of the unit square carried onto
    /// the triangle by Heitz's area-preserving map (2019, "A low-distortion map between
    /// triangle and square"), one point per cell of equal area. Piecewise affine, the map
    /// keeps the midpoint rule's O(1 / n^2) error for smooth textures (the square-root map's
    /// singular derivative at a vertex degrades it to O(n^-1.5)). `n = 0` counts as 1.
    pub fn mean_over_triangle(&self, uv: [[f32; 2]; 3], n: u32) -> Rgb {
        let n = n.max(1);
        let [a, b, c] = uv.map(|p| [p[0] as f64, p[1] as f64]);
        let mut sum = [0.0f64; 3];
        for i in 0..n {
            let s = (i as f64 + 0.5) / n as f64;
            for j in 0..n {
                let t = (j as f64 + 0.5) / n as f64;
                let (b0, b1) = if t > s { (0.5 * s, t - 0.5 * s) } else { (s - 0.5 * t, 0.5 * t) };
                let b2 = 1.0 - b0 - b1;
                let p = [b0 * a[0] + b1 * b[0] + b2 * c[0], b0 * a[1] + b1 * b[1] + b2 * c[1]];
                let rgb = self.sample([p[0] as f32, p[1] as f32]);
                for k in 0..3 {
                    sum[k] += rgb[k] as f64;
                }
            }
        }
        let count = n as f64 * n as f64;
        sum.map(|s| (s / count) as f32)
    }
}
