//! Deterministic random numbers for sampling at shading points: same scene, seed, pixel and
//! sample index give the same numbers, on any thread, batch or tile (a farm renders a frame
//! in pieces and must get the same pixels).
//!
//! Numbers are stratified over the samples of a pixel: stream `k` of pixel `p` is the
//! Kronecker sequence of the generalised golden ratio in 3 dimensions (Roberts 2018, the R3
//! sequence) over the sample index, shifted by a hash of (seed, pixel, stream): the samples
//! of one pixel fill [0,1)^3 evenly for every stream, and different pixels and streams are
//! decorrelated by their shifts (a Cranley-Patterson rotation).
//!
//! Layer 1 (see `lib.rs`): uses nothing else.

/// SplitMix64 (Steele et al. 2014).
#[inline]
pub fn splitmix64(mut x: u64) -> u64 {
    x = x.wrapping_add(0x9E37_79B9_7F4A_7C15);
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^ (x >> 31)
}

/// 53 random bits as a double in [0, 1).
#[inline]
fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// The R3 sequence's increments: 1 / phi3^k, phi3 the real root of x^4 = x + 1.
const PHI3: f64 = 1.220_744_084_605_759_5;
const ALPHA: [f64; 3] = [1.0 / PHI3, 1.0 / (PHI3 * PHI3), 1.0 / (PHI3 * PHI3 * PHI3)];

/// Where a shading point's randomness comes from: the render seed, the pixel (its index in
/// the whole image, not the tile), the sample of the pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SampleKey {
    pub seed: u64,
    pub pixel: u64,
    pub sample: u32,
}

impl SampleKey {
    /// Three numbers in [0, 1) of stream `stream` (f64: a light-tree descent rescales its
    /// number at every level and needs the bits).
    #[inline]
    pub fn get3(&self, stream: u64) -> [f64; 3] {
        let h = splitmix64(self.seed ^ splitmix64(self.pixel ^ splitmix64(stream.wrapping_add(0x5851_F42D_4C95_7F2D))));
        let n = self.sample as f64;
        let mut out = [0.0; 3];
        let mut hh = h;
        for (d, o) in out.iter_mut().enumerate() {
            hh = splitmix64(hh);
            let v = unit(hh) + n * ALPHA[d];
            *o = v - v.floor();
        }
        out
    }

    /// Sample `i` of `n` that one shading point takes of one stream (the reference's `n`
    /// points per emitter): index `sample * n + i` of the stream's sequence, so that all the
    /// points a pixel takes of an emitter, over its samples, are stratified together.
    #[inline]
    pub fn get3_at(&self, stream: u64, i: u32, n: u32) -> [f64; 3] {
        let k = SampleKey { sample: self.sample.wrapping_mul(n).wrapping_add(i), ..*self };
        k.get3(stream ^ 0xA24B_AED4_963E_E407)
    }
}

/// `u` in [0, 1) clamped below 1 in f32 (a double just below 1 rounds to 1.0f32).
#[inline]
pub fn to_f32_unit(u: f64) -> f32 {
    (u as f32).min(1.0 - f32::EPSILON / 2.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_in_range() {
        let k = SampleKey { seed: 3, pixel: 12345, sample: 7 };
        assert_eq!(k.get3(9), k.get3(9));
        assert_ne!(k.get3(9), k.get3(10));
        assert_ne!(k.get3(9), SampleKey { pixel: 12346, ..k }.get3(9));
        for s in 0..1000 {
            for v in (SampleKey { sample: s, ..k }).get3(s as u64 * 31) {
                assert!((0.0..1.0).contains(&v));
            }
        }
        assert!(to_f32_unit(0.999_999_999_9) < 1.0);
    }

    #[test]
    fn stratified_over_the_samples_of_a_pixel() {
        // 64 samples of one pixel and stream: every one of 8 bins of each dimension gets 8 +- 3
        // whatever the shift (the worst of each R3 projection over 2000 random shifts is 3);
        // independent uniforms would spread much more (sd ~2.6 per bin: a quarter of the 480
        // bins would be outside).
        let k = SampleKey { seed: 1, pixel: 99, sample: 0 };
        for stream in 0..20u64 {
            let mut bins = [[0u32; 8]; 3];
            for s in 0..64 {
                let u = SampleKey { sample: s, ..k }.get3(stream);
                for d in 0..3 {
                    bins[d][(u[d] * 8.0) as usize] += 1;
                }
            }
            for b in bins.iter().flatten() {
                assert!((5..=11).contains(b), "stream {stream}: {bins:?}");
            }
        }
    }

    #[test]
    fn pixels_and_streams_are_decorrelated() {
        // The mean of products of two streams' first numbers over many pixels is 1/4.
        let n = 20_000;
        let mut acc = 0.0;
        for p in 0..n {
            let k = SampleKey { seed: 0, pixel: p, sample: 0 };
            acc += k.get3(1)[0] * k.get3(2)[0];
        }
        assert!((acc / n as f64 - 0.25).abs() < 0.01);
    }
}
