//! The core's vectors, one type per precision, and RGB helpers: `Vec3` (f32, as Embree and
//! the stored scene are) and `DVec3` (f64: the bounds of `geometry.rs`/`bounds.rs` and the
//! materials of `brdf.rs` compute in double precision from f32 inputs).
//! Bottom layer of the crate (see `lib.rs`): uses no other module.

use std::ops::{Add, Div, Mul, Neg, Sub};

/// A 3-vector type over a float type: the struct, its algebra and its component-wise
/// `+ - * / neg`. Every operation is written out per component in the obvious order
/// (`a + b` is `(a.x + b.x, ...)`, `a * s` is `(a.x * s, ...)`), so an expression written
/// with them rounds exactly as the same expression written out per component.
macro_rules! vector3 {
    ($(#[$doc:meta])* $v:ident, $s:ty) => {
        $(#[$doc])*
        #[derive(Clone, Copy, Debug, Default, PartialEq)]
        pub struct $v {
            pub x: $s,
            pub y: $s,
            pub z: $s,
        }

        impl $v {
            pub const ZERO: $v = $v { x: 0.0, y: 0.0, z: 0.0 };

            #[inline]
            pub const fn new(x: $s, y: $s, z: $s) -> Self {
                $v { x, y, z }
            }
            #[inline]
            pub fn dot(self, o: $v) -> $s {
                self.x * o.x + self.y * o.y + self.z * o.z
            }
            #[inline]
            pub fn cross(self, o: $v) -> $v {
                $v::new(self.y * o.z - self.z * o.y, self.z * o.x - self.x * o.z, self.x * o.y - self.y * o.x)
            }
            #[inline]
            pub fn length_squared(self) -> $s {
                self.dot(self)
            }
            #[inline]
            pub fn length(self) -> $s {
                self.length_squared().sqrt()
            }
            /// Unit vector by three divisions by the length; the zero vector stays zero
            /// instead of becoming NaN.
            #[inline]
            pub fn normalized(self) -> $v {
                let l = self.length();
                if l > 0.0 {
                    self / l
                } else {
                    $v::ZERO
                }
            }
            #[inline]
            pub fn abs(self) -> $v {
                $v::new(self.x.abs(), self.y.abs(), self.z.abs())
            }
            #[inline]
            pub fn is_finite(self) -> bool {
                self.x.is_finite() && self.y.is_finite() && self.z.is_finite()
            }
        }

        impl Add for $v {
            type Output = $v;
            #[inline]
            fn add(self, o: $v) -> $v {
                $v::new(self.x + o.x, self.y + o.y, self.z + o.z)
            }
        }
        impl Sub for $v {
            type Output = $v;
            #[inline]
            fn sub(self, o: $v) -> $v {
                $v::new(self.x - o.x, self.y - o.y, self.z - o.z)
            }
        }
        impl Mul<$s> for $v {
            type Output = $v;
            #[inline]
            fn mul(self, s: $s) -> $v {
                $v::new(self.x * s, self.y * s, self.z * s)
            }
        }
        impl Div<$s> for $v {
            type Output = $v;
            #[inline]
            fn div(self, s: $s) -> $v {
                $v::new(self.x / s, self.y / s, self.z / s)
            }
        }
        impl Neg for $v {
            type Output = $v;
            #[inline]
            fn neg(self) -> $v {
                $v::new(-self.x, -self.y, -self.z)
            }
        }
    };
}

vector3!(
    /// Single-precision 3-vector: positions, normals, directions as stored and traced.
    Vec3,
    f32
);

vector3!(
    /// Double-precision 3-vector, for bounds and materials evaluated from f32 inputs.
    DVec3,
    f64
);

impl Vec3 {
    #[inline]
    pub fn from_slice(s: &[f32]) -> Self {
        Vec3::new(s[0], s[1], s[2])
    }
    #[inline]
    pub fn min(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x.min(o.x), self.y.min(o.y), self.z.min(o.z))
    }
    #[inline]
    pub fn max(self, o: Vec3) -> Vec3 {
        Vec3::new(self.x.max(o.x), self.y.max(o.y), self.z.max(o.z))
    }
    #[inline]
    pub fn max_component(self) -> f32 {
        self.x.max(self.y).max(self.z)
    }
    #[inline]
    pub fn to_array(self) -> [f32; 3] {
        [self.x, self.y, self.z]
    }
}

impl DVec3 {
    /// Unit vector by one division and three multiplications (rounds differently from
    /// `normalized`; the bounds were written, and tested, with this one); zero stays zero.
    #[inline]
    pub fn normalized_recip(self) -> DVec3 {
        let l = self.length();
        if l > 0.0 {
            self * (1.0 / l)
        } else {
            DVec3::ZERO
        }
    }
    #[inline]
    pub fn to_f32(self) -> Vec3 {
        Vec3::new(self.x as f32, self.y as f32, self.z as f32)
    }
}

impl From<Vec3> for DVec3 {
    #[inline]
    fn from(v: Vec3) -> DVec3 {
        DVec3::new(v.x as f64, v.y as f64, v.z as f64)
    }
}

/// RGB triple of radiometric quantities.
pub type Rgb = [f32; 3];

#[inline]
pub fn rgb_scale(c: Rgb, s: f32) -> Rgb {
    [c[0] * s, c[1] * s, c[2] * s]
}

#[inline]
pub fn rgb_mul(a: Rgb, b: Rgb) -> Rgb {
    [a[0] * b[0], a[1] * b[1], a[2] * b[2]]
}

#[inline]
pub fn rgb_add(a: Rgb, b: Rgb) -> Rgb {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// Scalar intensity used for clustering and representative choice (sum of channels).
#[inline]
pub fn rgb_sum(c: Rgb) -> f32 {
    c[0] + c[1] + c[2]
}
