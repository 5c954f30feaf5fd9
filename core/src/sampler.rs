//! Deterministic random numbers for sampling at shading points: same scene, seed, pixel and
//! sample index give the same numbers, on any thread, batch or tile (a farm renders a frame
//! in pieces and must get the same pixels).
//!
//! Numbers are stratified over the samples of a pixel, as padded pairs of Owen-scrambled
//! Sobol points (Burley 2020, "Practical Hash-based Owen Scrambling"; Cycles' Sobol-Burley
//! sampler does the same): stream `k` of pixel `p` gives per sample index three numbers, a
//! pair (`[1]`, `[2]`: the first two Sobol dimensions, a (0,2)-sequence) and a single one
//! (`[0]`: van der Corput), each over its own shuffle of the sample indices. The sample index
//! is shuffled by a nested uniform scramble keyed by (seed, pixel, stream), which permutes
//! within aligned power-of-two blocks: the first 2^k samples of a pixel (adaptive sampling's
//! passes) always form a stratified set, and pixels and streams are decorrelated. Each
//! number's 32 stratified bits are completed to 53 with hashed bits (the light-tree walk
//! rescales its number at every level and needs them).
//!
//! For a pair of numbers, this converges much faster than the rank-1 lattice (R3) used
//! before: over 16-64 samples, about 2x lower error across a shadow edge and 8-11x on a
//! smooth integrand (on the unit square, 4,000 randomisations: `bench/sampler_quality.py`).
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

/// The Laine-Karras-style hash of Burley 2020 (its constants): a bijection on 32 bits in which
/// every bit depends only on the bits below it, so that on bit-reversed values it is a nested
/// uniform (Owen) scramble.
#[inline]
fn laine_karras(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Nested uniform scramble of a 32-bit fixed-point number in [0, 1) (most significant bit
/// first): the top bits decide which half, quarter, ... and are permuted within their block.
#[inline]
fn owen_scramble(x: u32, seed: u32) -> u32 {
    laine_karras(x.reverse_bits(), seed).reverse_bits()
}

/// The second dimension of the Sobol sequence (primitive polynomial x + 1): the direction
/// numbers are v_1 = 1/2, v_{k+1} = v_k xor v_k / 2.
#[inline]
fn sobol_dim1(mut i: u32) -> u32 {
    let mut v = 1u32 << 31;
    let mut r = 0u32;
    while i != 0 {
        if i & 1 != 0 {
            r ^= v;
        }
        i >>= 1;
        v ^= v >> 1;
    }
    r
}

/// 32 stratified bits and 21 hashed ones as a double in [0, 1).
#[inline]
fn unit53(hi: u32, lo: u64) -> f64 {
    ((hi as u64) << 21 | (lo >> 43)) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Where a shading point's randomness comes from: the render seed, the pixel (its index in
/// the whole image, not the tile), the sample of the pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct SampleKey {
    pub seed: u64,
    pub pixel: u64,
    pub sample: u32,
}

impl SampleKey {
    /// Three numbers in [0, 1) of stream `stream`: `[1]` and `[2]` a stratified pair (a point
    /// on an emitter, a lobe direction), `[0]` a stratified single number (the walk to a leaf).
    #[inline]
    pub fn get3(&self, stream: u64) -> [f64; 3] {
        let h = splitmix64(self.seed ^ splitmix64(self.pixel ^ splitmix64(stream.wrapping_add(0x5851_F42D_4C95_7F2D))));
        let h1 = splitmix64(h);
        let h2 = splitmix64(h1);
        let h3 = splitmix64(h2);
        let i = self.sample;
        // The pair: one shuffle of the index, both Sobol dimensions, each scrambled.
        let ip = owen_scramble(i, h as u32);
        let x = owen_scramble(ip.reverse_bits(), (h >> 32) as u32);
        let y = owen_scramble(sobol_dim1(ip), h1 as u32);
        // The single number: its own shuffle (padding), so that it is not paired with the first.
        let is = owen_scramble(i, (h1 >> 32) as u32);
        let z = owen_scramble(is.reverse_bits(), h2 as u32);
        let lo = splitmix64(h3 ^ i as u64);
        [unit53(z, lo), unit53(x, splitmix64(lo)), unit53(y, splitmix64(lo ^ 0x2545_F491_4F6C_DD1D))]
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
        // The first 2^k samples of a pixel and stream (any k: adaptive sampling adds passes):
        // the pair is a (0, m, 2)-net in base 2, one point in each elementary interval of area
        // 2^-k (every split into 2^a x 2^b cells, a + b = k), and the single number has one
        // point in each of 2^k equal intervals.
        for (pixel, stream) in [(99u64, 0u64), (7, 3), (123_456, 1 << 40), (5, 17)] {
            let k = SampleKey { seed: 1, pixel, sample: 0 };
            for m in [1u32, 2, 4, 5, 8] {
                let n = 1usize << m;
                let pts: Vec<[f64; 3]> = (0..n as u32).map(|s| SampleKey { sample: s, ..k }.get3(stream)).collect();
                let mut single = vec![0u32; n];
                for u in &pts {
                    single[(u[0] * n as f64) as usize] += 1;
                }
                assert!(single.iter().all(|&c| c == 1), "pixel {pixel} stream {stream} n {n}: {single:?}");
                for a in 0..=m {
                    let (nx, ny) = (1usize << a, 1usize << (m - a));
                    let mut cells = vec![0u32; n];
                    for u in &pts {
                        cells[(u[1] * nx as f64) as usize * ny + (u[2] * ny as f64) as usize] += 1;
                    }
                    assert!(cells.iter().all(|&c| c == 1), "pixel {pixel} stream {stream} {nx}x{ny}: {cells:?}");
                }
            }
        }
    }

    #[test]
    fn owen_scramble_permutes_within_aligned_blocks() {
        // Applied to an index (output bit b depends on the index's bits b and above only), the
        // scramble maps every aligned block of 2^k indices onto an aligned block of 2^k: a
        // prefix of 2^k samples takes an aligned block of the Sobol sequence, which is a net.
        for seed in [0u32, 1, 0xdead_beef] {
            for k in [1u32, 3, 6] {
                let n = 1u32 << k;
                for block in [0u32, 5] {
                    let mut seen: Vec<u32> = (block * n..(block + 1) * n).map(|i| owen_scramble(i, seed)).collect();
                    seen.sort_unstable();
                    let start = seen[0];
                    assert_eq!(start % n, 0, "seed {seed} k {k}: not aligned");
                    assert_eq!(seen, (start..start + n).collect::<Vec<_>>(), "seed {seed} k {k}");
                }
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
