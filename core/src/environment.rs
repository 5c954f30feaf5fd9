//! The world's environment map as light-tree leaves: the map cut into blocks of pixels
//! (`EnvRegion`), each with the irradiance it carries and a cone and a box of its directions
//! for the tree's bounds, and a direction sampled inside a region by importance: a pixel with
//! probability proportional to its power (sum of RGB times solid angle), then uniform in
//! solid angle inside the pixel. Radiance is piecewise constant per pixel, the same value for
//! `sample` and `radiance`.
//!
//! Blender's equirectangular convention (as `lightcuts_addon/export/world.py` documents):
//! u = 0.5 - atan2(y, x) / (2 pi), v = 0.5 + elevation / pi, row 0 at the top (v = 1). Pixel
//! (column c, row r) spans azimuths 2 pi (0.5 - (c + 1) / w) .. 2 pi (0.5 - c / w) and
//! elevations pi (0.5 - (r + 1) / h) .. pi (0.5 - r / h); its solid angle is
//! (2 pi / w) (sin top - sin bottom). A map may be turned about +Z by `azimuth` (radians, added to
//! every pixel's azimuths): a world whose image is rotated by a Mapping node is baked on a grid
//! turned with it, so that its pixels are the image's texels (`lightcuts_addon/export/world.py`).
//!
//! Memory: the map (12 bytes a pixel) and one f64 running sum of the pixel powers along each
//! row (8 bytes a pixel), which serves the importance sampling of any block of any size: a
//! row by the block's row sums (a scan of its rows), a pixel by binary search in the row. In
//! f64, a dim pixel next to the sun in the same row keeps its probability (in f32 it could
//! round to 0 and never be sampled). A block of up to `CACHED_ROWS` rows keeps its row sums
//! and their total in its `EnvRegion` (the same values): summing them from the running sums
//! touched two cache lines per row of a 4 MB array, per sample, most of `sample`'s time.
//!
//! Layer 2 (see `lib.rs`): uses `vec3` only.

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use crate::vec3::{rgb_sum, DVec3, Rgb, Vec3};

/// Rows of a block whose sums an `EnvRegion` keeps (the exporter's blocks are 16 pixels).
pub const CACHED_ROWS: usize = 16;

/// One block of the map: pixels [x0, x1) x [y0, y1) (row 0 at the top).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EnvRegion {
    pub x0: u32,
    pub y0: u32,
    pub x1: u32,
    pub y1: u32,
    /// Sum over its pixels of radiance times solid angle (W/m^2 at normal incidence, RGB).
    pub irradiance: [f32; 3],
    /// A cone holding every direction of the block (whole pixels, not only their centres).
    pub axis: Vec3,
    pub cos_half: f32,
    /// An axis-aligned box holding every unit direction of the block.
    pub dir_min: Vec3,
    pub dir_max: Vec3,
    /// The power of each row of the block (`sum(rgb) * solid angle` of its pixels, from the
    /// running sums) and their sum in row order, as `EnvMap::regions` made them for the block
    /// `cached_for` (x0, y0, x1, y1) of at most `CACHED_ROWS` rows; a region whose bounds are not
    /// those (edited, or taller) sums them from the map on each use.
    pub row_power: [f64; CACHED_ROWS],
    pub power: f64,
    pub cached_for: [u32; 4],
}

impl EnvRegion {
    #[inline]
    fn cached(&self) -> bool {
        self.cached_for == [self.x0, self.y0, self.x1, self.y1] && (self.y1 - self.y0) as usize <= CACHED_ROWS
    }
}

/// An equirectangular environment map ready for sampling.
#[derive(Clone, Debug)]
pub struct EnvMap {
    width: u32,
    height: u32,
    /// Radiance, row 0 at the top; non-finite and negative values read as 0.
    pixels: Vec<Rgb>,
    /// Per row, the running sum (inclusive) of the pixel powers `sum(rgb) * solid angle`.
    cum: Vec<f64>,
    /// Solid angle of a pixel of each row.
    omega: Vec<f64>,
    /// Azimuth (radians) added to every pixel's azimuth range (0: Blender's convention).
    azimuth: f64,
}

/// Widening of the region cones (in cosine) and boxes, beyond the f64 bounds: an f32
/// direction and an f32 dot carry about 1e-7.
const SLACK: f64 = 1e-6;

/// f32 not above / not below an f64.
#[inline]
fn round_down(x: f64) -> f32 {
    let v = x as f32;
    if v as f64 > x {
        v.next_down()
    } else {
        v
    }
}
#[inline]
fn round_up(x: f64) -> f32 {
    let v = x as f32;
    if (v as f64) < x {
        v.next_up()
    } else {
        v
    }
}

/// The unit direction at azimuth phi and sine of elevation s.
#[inline]
fn direction(phi: f64, s: f64) -> DVec3 {
    let c = ((1.0 - s) * (1.0 + s)).max(0.0).sqrt();
    DVec3::new(c * phi.cos(), c * phi.sin(), s)
}

/// The range of cos (or, with `shift` = pi/2, sin) over [lo, hi] (lo <= hi, within [-2 pi, 2 pi]:
/// a turned map's azimuths).
fn cos_range(lo: f64, hi: f64, shift: f64) -> (f64, f64) {
    let (a, b) = ((lo - shift).cos(), (hi - shift).cos());
    let (mut mn, mut mx) = (a.min(b), a.max(b));
    for k in -3..=3 {
        let t = k as f64 * PI;
        if (lo - shift..=hi - shift).contains(&t) {
            if k % 2 == 0 {
                mx = 1.0;
            } else {
                mn = -1.0;
            }
        }
    }
    (mn, mx)
}

/// The interval of a product a b with a in [a0, a1] (a0 >= 0) and b in [b0, b1].
#[inline]
fn product_range((a0, a1): (f64, f64), (b0, b1): (f64, f64)) -> (f64, f64) {
    (if b0 >= 0.0 { a0 * b0 } else { a1 * b0 }, if b1 >= 0.0 { a1 * b1 } else { a0 * b1 })
}

impl EnvMap {
    /// The map from its `width * height` pixels (row 0 at the top). Non-finite and negative
    /// values read as 0 (no light), as the exporter zeroes NaN and the median cut clamps.
    pub fn new(width: u32, height: u32, pixels: Vec<Rgb>) -> Result<EnvMap, String> {
        let n = width as usize * height as usize;
        if width == 0 || height == 0 || pixels.len() != n {
            return Err(format!(
                "environment map of {width} x {height} pixels needs {n} RGB values, got {}",
                pixels.len()
            ));
        }
        let pixels: Vec<Rgb> =
            pixels.into_iter().map(|p| p.map(|c| if c.is_finite() && c > 0.0 { c } else { 0.0 })).collect();
        let (w, h) = (width as usize, height as usize);
        let omega: Vec<f64> = (0..h)
            .map(|r| {
                let (top, bottom) = (PI * (0.5 - r as f64 / h as f64), PI * (0.5 - (r + 1) as f64 / h as f64));
                (TAU / w as f64) * (top.sin() - bottom.sin())
            })
            .collect();
        let mut cum = Vec::with_capacity(n);
        for r in 0..h {
            let mut acc = 0.0f64;
            for c in 0..w {
                acc += rgb_sum(pixels[r * w + c]) as f64 * omega[r];
                cum.push(acc);
            }
        }
        Ok(EnvMap { width, height, pixels, cum, omega, azimuth: 0.0 })
    }

    /// The same map turned about +Z by `azimuth` radians (column c then spans the azimuths of
    /// the module's convention plus `azimuth`). Regions must be made after the turn.
    pub fn with_azimuth(mut self, azimuth: f64) -> Result<EnvMap, String> {
        if !azimuth.is_finite() {
            return Err(format!("environment map azimuth must be finite, got {azimuth}"));
        }
        // Within half a turn either way: the azimuth ranges stay within [-2 pi, 2 pi] (`cos_range`).
        self.azimuth = azimuth.rem_euclid(TAU);
        if self.azimuth > PI {
            self.azimuth -= TAU;
        }
        Ok(self)
    }

    pub fn width(&self) -> u32 {
        self.width
    }
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Azimuth range of column c and elevation range of row r (radians).
    #[inline]
    fn phi_range(&self, c0: u32, c1: u32) -> (f64, f64) {
        let w = self.width as f64;
        (TAU * (0.5 - c1 as f64 / w) + self.azimuth, TAU * (0.5 - c0 as f64 / w) + self.azimuth)
    }
    #[inline]
    fn elevation_range(&self, r0: u32, r1: u32) -> (f64, f64) {
        let h = self.height as f64;
        (PI * (0.5 - r1 as f64 / h), PI * (0.5 - r0 as f64 / h))
    }

    /// Sum of the powers of pixels [x0, x1) of row y.
    #[inline]
    fn row_power(&self, y: u32, x0: u32, x1: u32) -> f64 {
        let row = y as usize * self.width as usize;
        let before = if x0 > 0 { self.cum[row + x0 as usize - 1] } else { 0.0 };
        self.cum[row + x1 as usize - 1] - before
    }

    /// The power of one pixel, as the sampler's binary search sees it (a difference of the
    /// running sums, so that sampling and pdf agree exactly).
    #[inline]
    fn pixel_power(&self, x: u32, y: u32) -> f64 {
        self.row_power(y, x, x + 1)
    }

    /// The region's power, its rows summed in order (the same sum in `sample` and `pdf`).
    fn region_power(&self, r: &EnvRegion) -> f64 {
        if r.cached() {
            return r.power;
        }
        (r.y0..r.y1).map(|y| self.row_power(y, r.x0, r.x1)).sum()
    }

    /// The power of row y of region r (the block's pixels of that row).
    #[inline]
    fn region_row_power(&self, r: &EnvRegion, y: u32) -> f64 {
        if r.cached() {
            r.row_power[(y - r.y0) as usize]
        } else {
            self.row_power(y, r.x0, r.x1)
        }
    }

    fn valid(&self, r: &EnvRegion) -> bool {
        r.x0 < r.x1 && r.y0 < r.y1 && r.x1 <= self.width && r.y1 <= self.height
    }

    /// The pixel (column, row) a direction falls in; `None` for a zero or non-finite one.
    fn pixel_of(&self, dir: DVec3) -> Option<(u32, u32)> {
        let d = dir.normalized_recip();
        if d == DVec3::ZERO || !d.is_finite() {
            return None;
        }
        let u = 0.5 - (d.y.atan2(d.x) - self.azimuth) / TAU;
        let u = u - u.floor(); // a turned map wraps around
        let v = 0.5 + d.z.clamp(-1.0, 1.0).asin() / PI;
        let c = ((u * self.width as f64).floor().max(0.0) as u32).min(self.width - 1);
        let r = (((1.0 - v) * self.height as f64).floor().max(0.0) as u32).min(self.height - 1);
        Some((c, r))
    }

    /// The pixel (column, row) a direction (any length) falls in; `None` for a zero or
    /// non-finite one.
    pub fn pixel(&self, dir: Vec3) -> Option<(u32, u32)> {
        self.pixel_of(DVec3::from(dir))
    }

    /// The map cut into `tile` x `tile` pixel blocks (the last column and row of blocks
    /// smaller), without the blocks that carry no power. `tile = 0` counts as 1.
    pub fn regions(&self, tile: u32) -> Vec<EnvRegion> {
        let tile = tile.max(1);
        let mut out = Vec::new();
        for y0 in (0..self.height).step_by(tile as usize) {
            for x0 in (0..self.width).step_by(tile as usize) {
                let (x1, y1) = ((x0 + tile).min(self.width), (y0 + tile).min(self.height));
                let mut irr = [0.0f64; 3];
                for y in y0..y1 {
                    for x in x0..x1 {
                        let p = self.pixels[(y * self.width + x) as usize];
                        for k in 0..3 {
                            irr[k] += p[k] as f64 * self.omega[y as usize];
                        }
                    }
                }
                if irr.iter().all(|&e| e == 0.0) {
                    continue;
                }
                let (axis, cos_half) = self.block_cone(x0, x1, y0, y1);
                let (dir_min, dir_max) = self.block_box(x0, x1, y0, y1);
                let mut row_power = [0.0; CACHED_ROWS];
                let (mut power, mut cached_for) = (0.0, [0; 4]);
                if (y1 - y0) as usize <= CACHED_ROWS {
                    for (k, y) in (y0..y1).enumerate() {
                        row_power[k] = self.row_power(y, x0, x1);
                    }
                    power = row_power[..(y1 - y0) as usize].iter().sum();
                    cached_for = [x0, y0, x1, y1];
                }
                out.push(EnvRegion {
                    x0,
                    y0,
                    x1,
                    y1,
                    irradiance: irr.map(|e| e as f32),
                    axis,
                    cos_half,
                    dir_min,
                    dir_max,
                    row_power,
                    power,
                    cached_for,
                });
            }
        }
        out
    }

    /// A cone holding the block's directions: the tighter of (a) the axis through the
    /// block's middle, with the half-angle to its farthest corner, valid when the block spans
    /// at most pi in azimuth (on each meridian edge the cosine to the axis is a sinusoid of
    /// the elevation with its maximum inside [-pi/2, pi/2], so its minimum over the edge is
    /// at an end; along a parallel it falls with the azimuth difference, so again at a
    /// corner), and (b) the cone around the nearer pole, sin(lowest elevation) for +Z. The
    /// half-angle is recomputed from the rounded f32 axis and widened by `SLACK`.
    fn block_cone(&self, x0: u32, x1: u32, y0: u32, y1: u32) -> (Vec3, f32) {
        let (p0, p1) = self.phi_range(x0, x1);
        let (e0, e1) = self.elevation_range(y0, y1);
        let corners = [(p0, e0), (p0, e1), (p1, e0), (p1, e1)].map(|(p, e)| direction(p, e.sin()));
        let mut best = if e0.sin() >= -e1.sin() {
            (Vec3::new(0.0, 0.0, 1.0), e0.sin())
        } else {
            (Vec3::new(0.0, 0.0, -1.0), -e1.sin())
        };
        if p1 - p0 <= PI {
            let axis = direction(0.5 * (p0 + p1), (0.5 * (e0 + e1)).sin()).to_f32().normalized();
            let a = DVec3::from(axis).normalized_recip();
            let cos = corners.iter().map(|c| c.dot(a)).fold(1.0, f64::min);
            if cos > best.1 {
                best = (axis, cos);
            }
        }
        let cos_half = best.1 - SLACK;
        (best.0, if cos_half <= -1.0 { -1.0 } else { round_down(cos_half) })
    }

    /// The box of the block's unit directions: z = sin(elevation), and x, y the products of
    /// the ranges of cos(elevation) (>= 0) and of cos, sin of the azimuth; widened by `SLACK`.
    fn block_box(&self, x0: u32, x1: u32, y0: u32, y1: u32) -> (Vec3, Vec3) {
        let (p0, p1) = self.phi_range(x0, x1);
        let (e0, e1) = self.elevation_range(y0, y1);
        let ce = (e0.cos().min(e1.cos()).max(0.0), if e0 <= 0.0 && e1 >= 0.0 { 1.0 } else { e0.cos().max(e1.cos()) });
        let (xl, xh) = product_range(ce, cos_range(p0, p1, 0.0));
        let (yl, yh) = product_range(ce, cos_range(p0, p1, FRAC_PI_2));
        let (zl, zh) = (e0.sin(), e1.sin());
        (
            Vec3::new(round_down(xl - SLACK), round_down(yl - SLACK), round_down(zl - SLACK)),
            Vec3::new(round_up(xh + SLACK), round_up(yh + SLACK), round_up(zh + SLACK)),
        )
    }

    /// The pdf (solid angle, relative to the region) of pixel (x, y) of region r whose
    /// power is `total`.
    #[inline]
    fn pixel_pdf(&self, x: u32, y: u32, total: f64) -> f32 {
        let p = (self.pixel_power(x, y) / (total * self.omega[y as usize])) as f32;
        if p.is_finite() && p > 0.0 {
            p
        } else {
            0.0
        }
    }

    /// A direction of region r: a pixel by power (u0: the row by the block's row sums, then
    /// the pixel by binary search in the row), then uniform in solid angle inside the pixel
    /// (u1 in azimuth, u2 in sin(elevation)). Returns the direction, its pdf in solid angle
    /// relative to the region, and the pixel's radiance; `None` for a region without power
    /// or outside the map.
    pub fn sample(&self, r: &EnvRegion, u: [f32; 3]) -> Option<(Vec3, f32, [f32; 3])> {
        if !self.valid(r) {
            return None;
        }
        let total = self.region_power(r);
        if total.is_nan() || total <= 0.0 {
            return None;
        }
        let unit = |x: f32| if x.is_nan() { 0.0 } else { (x as f64).clamp(0.0, 1.0) };
        // The row: the first whose running sum over the block passes u0 * total.
        let target = unit(u[0]) * total;
        let (mut acc, mut row, mut rest) = (0.0f64, None, 0.0);
        for y in r.y0..r.y1 {
            let p = self.region_row_power(r, y);
            if p > 0.0 {
                row = Some(y);
                rest = (target - acc).min(p);
                if target < acc + p {
                    break;
                }
            }
            acc += p;
        }
        let y = row?;
        // The pixel: the first whose running sum (from the block's left edge) passes `rest`;
        // at the end of the row (rounding) the last pixel with power.
        let base = y as usize * self.width as usize;
        let before = if r.x0 > 0 { self.cum[base + r.x0 as usize - 1] } else { 0.0 };
        let sums = &self.cum[base + r.x0 as usize..base + r.x1 as usize];
        let mut x = r.x0 + sums.partition_point(|&s| s - before <= rest) as u32;
        if x >= r.x1 {
            x = (r.x0..r.x1).rev().find(|&c| self.pixel_power(c, y) > 0.0)?;
        }
        let pdf = self.pixel_pdf(x, y, total);
        if pdf == 0.0 {
            return None;
        }
        // Inside the pixel, uniform in azimuth and in sin(elevation). A direction rounded to
        // f32 across the pixel's edge is pulled towards its centre (a set of samples of
        // measure ~1e-7), so that `pdf` and `radiance` see the pixel sampled.
        let (p0, p1) = self.phi_range(x, x + 1);
        let (e0, e1) = self.elevation_range(y, y + 1);
        let (s0, s1) = (e0.sin(), e1.sin());
        let (a, b) = (unit(u[1]), unit(u[2]));
        for shrink in [1.0, 0.999, 0.9, 0.0] {
            let (a, b) = (0.5 + (a - 0.5) * shrink, 0.5 + (b - 0.5) * shrink);
            let d = direction(p0 + a * (p1 - p0), s0 + b * (s1 - s0)).to_f32();
            if self.pixel_of(DVec3::from(d)) == Some((x, y)) {
                return Some((d, pdf, self.pixels[(y * self.width + x) as usize]));
            }
        }
        None
    }

    /// The pdf with which `sample(r, _)` returns the direction `dir` (any length): 0 outside
    /// the region.
    pub fn pdf(&self, r: &EnvRegion, dir: Vec3) -> f32 {
        if !self.valid(r) {
            return 0.0;
        }
        match self.pixel_of(DVec3::from(dir)) {
            Some((x, y)) if (r.x0..r.x1).contains(&x) && (r.y0..r.y1).contains(&y) => {
                let total = self.region_power(r);
                if total > 0.0 {
                    self.pixel_pdf(x, y, total)
                } else {
                    0.0
                }
            }
            _ => 0.0,
        }
    }

    /// The radiance seen along `dir` (any length): the value of the pixel it falls in
    /// (piecewise constant, as `sample` returns it); black for a zero direction.
    pub fn radiance(&self, dir: Vec3) -> [f32; 3] {
        self.pixel_of(DVec3::from(dir)).map_or([0.0; 3], |(x, y)| self.pixels[(y * self.width + x) as usize])
    }

    /// The map's integral: sum over all pixels of radiance times solid angle (RGB).
    pub fn total_irradiance(&self) -> [f32; 3] {
        let mut irr = [0.0f64; 3];
        for (i, p) in self.pixels.iter().enumerate() {
            let om = self.omega[i / self.width as usize];
            for k in 0..3 {
                irr[k] += p[k] as f64 * om;
            }
        }
        irr.map(|e| e as f32)
    }
}
