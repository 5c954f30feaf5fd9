//! `texture::Texture::sample` against the add-on's own `Texture.sample`
//! (lightcuts_addon/export/textures.py), bit for bit, and `mean_over_triangle` against exact
//! means.

use lightcuts_core::texture::{Extension, Interp, Texture};

// The values below were printed by this script, run with the project's venv Python from the
// repository root (the exporter's numpy code on a 5 x 3 texture, 16 UVs, every mode):
//
//     import sys, numpy as np
//     sys.path.insert(0, '.')  # the repository root
//     from lightcuts_addon.export.textures import Texture
//     w, h = 5, 3
//     px = np.zeros((h, w, 3), np.float32)
//     for r in range(h):
//         for c in range(w):
//             px[r, c] = [0.1 + c + 10 * r, 1.0 / (1 + c + r), (c * 7 + r * 3) % 5 * 0.37 + 0.01]
//     uv = np.array([[0.0, 0.0], [1.0, 1.0], [0.5, 0.5], [0.1, 0.9], [0.999, 0.001], [-0.25, 0.4], [1.3, -0.7],
//                    [2.75, 3.1], [-3.6, -1.05], [0.05, 0.1666667], [0.7, 0.8333], [1.0, 0.5], [0.3, 1.0],
//                    [1.9, 1.999], [-1e-7, 1.0000001], [0.123456, 0.654321]], np.float32)
//     for interp in ['Linear', 'Closest']:
//         for ext in ['REPEAT', 'EXTEND', 'CLIP', 'MIRROR']:
//             out = Texture(px, interp, ext).sample(uv)
//             bits = out.view(np.uint32)
//             print(f"    // {interp} {ext}")
//             print("    [" + ", ".join("[" + ", ".join(f"0x{b:08x}" for b in row) + "]" for row in bits) + "],")
//     print("uv bits", [[f"0x{b:08x}" for b in r] for r in uv.view(np.uint32)])

/// The UVs (f32 bit patterns, as the script's float32 array holds them).
const UV_BITS: [[u32; 2]; 16] = [
    [0x00000000, 0x00000000],
    [0x3f800000, 0x3f800000],
    [0x3f000000, 0x3f000000],
    [0x3dcccccd, 0x3f666666],
    [0x3f7fbe77, 0x3a83126f],
    [0xbe800000, 0x3ecccccd],
    [0x3fa66666, 0xbf333333],
    [0x40300000, 0x40466666],
    [0xc0666666, 0xbf866666],
    [0x3d4ccccd, 0x3e2aaaad],
    [0x3f333333, 0x3f555326],
    [0x3f800000, 0x3f000000],
    [0x3e99999a, 0x3f800000],
    [0x3ff33333, 0x3fffdf3b],
    [0xb3d6bf95, 0x3f800001],
    [0x3dfcd680, 0x3f278195],
];

/// `Texture.sample` for Linear and Closest (outer) and Repeat, Extend, Clip, Mirror (inner),
/// per UV: RGB as f32 bit patterns.
const EXPECTED: [[[u32; 3]; 16]; 8] = [
    // Linear REPEAT
    [
        [0x4141999a, 0x3ed68d69, 0x3f400000],
        [0x4141999a, 0x3ed68d69, 0x3f400000],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x4180ccce, 0x3eeeeeee, 0x3e9cac09],
        [0x4140f5c2, 0x3ed5d5f7, 0x3f4122fa],
        [0x4125999a, 0x3e5258bf, 0x3f825604],
        [0x40a33334, 0x3edddde1, 0x3ee872af],
        [0x40eb333f, 0x3e637969, 0x3f239583],
        [0x41699997, 0x3e958bf2, 0x3f425e33],
        [0x3f8cccd5, 0x3f4ccccc, 0x3e933335],
        [0x41b8cac1, 0x3e2aab8b, 0x3f4004d9],
        [0x4141999a, 0x3eaaaaab, 0x3f400000],
        [0x4131999a, 0x3ec00000, 0x3f6f5c29],
        [0x41628f5f, 0x3e2f5e08, 0x3fa72e9d],
        [0x41419994, 0x3ed68d65, 0x3f400007],
        [0x416d8cf2, 0x3ed0cd75, 0x3f3f679c],
    ],
    // Linear EXTEND
    [
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x40e33334, 0x3f266666, 0x3f4978d5],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x3dcccd59, 0x3f7fffff, 0x3c23d786],
        [0x41b8cac1, 0x3e2aab8b, 0x3f4004d9],
        [0x4161999a, 0x3e2aaaab, 0x3ec28f5c],
        [0x41a8cccd, 0x3e800000, 0x3f8f5c28],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x416d8cf2, 0x3ed0cd75, 0x3f3f679c],
    ],
    // Linear CLIP
    [
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x3dcccd59, 0x3f7fffff, 0x3c23d786],
        [0x41b8cac1, 0x3e2aab8b, 0x3f4004d9],
        [0x4161999a, 0x3e2aaaab, 0x3ec28f5c],
        [0x41a8cccd, 0x3e800000, 0x3f8f5c28],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x416d8cf2, 0x3ed0cd75, 0x3f3f679c],
    ],
    // Linear MIRROR
    [
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x40fb3334, 0x3ee66666, 0x3ebdd2f2],
        [0x4198cccd, 0x3e3851eb, 0x3f85e354],
        [0x41bacccd, 0x3e24924a, 0x3f6f5c29],
        [0x41accccd, 0x3e666665, 0x3f10a3ce],
        [0x3dcccd59, 0x3f7fffff, 0x3c23d786],
        [0x41b8cac1, 0x3e2aab8b, 0x3f4004d9],
        [0x4161999a, 0x3e2aaaab, 0x3ec28f5c],
        [0x41a8cccd, 0x3e800000, 0x3f8f5c28],
        [0x3dccccdd, 0x3f7fffff, 0x3c23d769],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x416d8cf2, 0x3ed0cd75, 0x3f3f679c],
    ],
    // Closest REPEAT
    [
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x4151999a, 0x3e4ccccd, 0x3fbeb852],
        [0x3f8ccccd, 0x3f000000, 0x3f400000],
        [0x40466666, 0x3e800000, 0x3ec28f5c],
        [0x41b0cccd, 0x3e4ccccd, 0x3c23d70a],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41b8cccd, 0x3e2aaaab, 0x3f400000],
        [0x4121999a, 0x3f000000, 0x3f8f5c29],
        [0x3f8ccccd, 0x3f000000, 0x3f400000],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x4121999a, 0x3f000000, 0x3f8f5c29],
    ],
    // Closest EXTEND
    [
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x4121999a, 0x3f000000, 0x3f8f5c29],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41b8cccd, 0x3e2aaaab, 0x3f400000],
        [0x4161999a, 0x3e2aaaab, 0x3ec28f5c],
        [0x41a8cccd, 0x3e800000, 0x3f8f5c29],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x4121999a, 0x3f000000, 0x3f8f5c29],
    ],
    // Closest CLIP
    [
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41b8cccd, 0x3e2aaaab, 0x3f400000],
        [0x4161999a, 0x3e2aaaab, 0x3ec28f5c],
        [0x41a8cccd, 0x3e800000, 0x3f8f5c29],
        [0x00000000, 0x00000000, 0x00000000],
        [0x00000000, 0x00000000, 0x00000000],
        [0x4121999a, 0x3f000000, 0x3f8f5c29],
    ],
    // Closest MIRROR
    [
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41c0cccd, 0x3e124925, 0x3fbeb852],
        [0x4141999a, 0x3e800000, 0x3f400000],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x40833333, 0x3e4ccccd, 0x3f8f5c29],
        [0x4131999a, 0x3eaaaaab, 0x3c23d70a],
        [0x41b8cccd, 0x3e2aaaab, 0x3f400000],
        [0x41b8cccd, 0x3e2aaaab, 0x3f400000],
        [0x41b0cccd, 0x3e4ccccd, 0x3c23d70a],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41b8cccd, 0x3e2aaaab, 0x3f400000],
        [0x4161999a, 0x3e2aaaab, 0x3ec28f5c],
        [0x41a8cccd, 0x3e800000, 0x3f8f5c29],
        [0x3dcccccd, 0x3f800000, 0x3c23d70a],
        [0x41a0cccd, 0x3eaaaaab, 0x3ec28f5c],
        [0x4121999a, 0x3f000000, 0x3f8f5c29],
    ],
];

fn texture(interpolation: Interp, extension: Extension) -> Texture {
    let (w, h) = (5u32, 3u32);
    let mut pixels = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let (r, c) = (r as f64, c as f64);
            let k = ((c as u32 * 7 + r as u32 * 3) % 5) as f64;
            pixels.push([(0.1 + c + 10.0 * r) as f32, (1.0 / (1.0 + c + r)) as f32, (k * 0.37 + 0.01) as f32]);
        }
    }
    Texture { width: w, height: h, pixels, interpolation, extension, srgb: false }
}

#[test]
fn sample_matches_the_exporter_bit_for_bit() {
    let modes = [Extension::Repeat, Extension::Extend, Extension::Clip, Extension::Mirror];
    for (i, interp) in [Interp::Linear, Interp::Closest].into_iter().enumerate() {
        for (j, ext) in modes.into_iter().enumerate() {
            let t = texture(interp, ext);
            for (k, uv) in UV_BITS.iter().enumerate() {
                let uv = [f32::from_bits(uv[0]), f32::from_bits(uv[1])];
                let got = t.sample(uv).map(f32::to_bits);
                assert_eq!(got, EXPECTED[i * 4 + j][k], "{interp:?} {ext:?} at {uv:?}: {:?}", t.sample(uv));
            }
        }
    }
}

#[test]
fn sample_is_black_not_nan_for_bad_input() {
    let t = texture(Interp::Linear, Extension::Repeat);
    for uv in [[f32::NAN, 0.5], [0.5, f32::INFINITY], [f32::NEG_INFINITY, f32::NAN]] {
        assert_eq!(t.sample(uv), [0.0; 3]);
    }
    // Huge but finite UVs stay finite.
    for ext in [Extension::Repeat, Extension::Extend, Extension::Clip, Extension::Mirror] {
        let t = texture(Interp::Linear, ext);
        assert!(t.sample([3e38, -3e38]).iter().all(|c| c.is_finite()));
    }
    let empty = Texture {
        width: 0,
        height: 0,
        pixels: vec![],
        interpolation: Interp::Linear,
        extension: Extension::Repeat,
        srgb: false,
    };
    assert_eq!(empty.sample([0.5, 0.5]), [0.0; 3]);
    let short = Texture { width: 4, height: 4, pixels: vec![[1.0; 3]; 3], ..empty };
    assert_eq!(short.sample([0.5, 0.5]), [0.0; 3]);
}

#[test]
fn mean_over_triangle_is_the_area_mean() {
    // A bilinear ramp is linear between texel centres: its mean over a triangle there is its
    // value at the centroid (up to the grid's O(1 / n^2) error).
    let (w, h) = (8u32, 4u32);
    let f = |x: f64, y: f64| [1.0 + 2.0 * x, 3.0 - y, 0.5 + x + y];
    let mut pixels = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let (u, v) = ((c as f64 + 0.5) / w as f64, (r as f64 + 0.5) / h as f64);
            pixels.push(f(u, v).map(|x| x as f32));
        }
    }
    let t = Texture {
        width: w,
        height: h,
        pixels,
        interpolation: Interp::Linear,
        extension: Extension::Extend,
        srgb: false,
    };
    let tri = [[0.2f32, 0.2], [0.9, 0.3], [0.4, 0.85]];
    let (cu, cv) = ((0.2 + 0.9 + 0.4) / 3.0, (0.2 + 0.3 + 0.85) / 3.0);
    let exact = f(cu, cv);
    let got = t.mean_over_triangle(tri, 128);
    for k in 0..3 {
        assert!((got[k] as f64 - exact[k]).abs() < 1e-5, "channel {k}: {} against {}", got[k], exact[k]);
    }
    // Closest texels, repeated: the two halves of the unit square together hold every texel
    // once, so their mean is the texture's mean (up to the grid's stratification error).
    let mut pixels = Vec::new();
    for i in 0..w * h {
        let x = (i * 2654435761u32 % 1000) as f32 / 100.0;
        pixels.push([x, 10.0 - x, (x * 0.3).sin() + 1.0]);
    }
    let mean: Vec<f64> = (0..3).map(|k| pixels.iter().map(|p| p[k] as f64).sum::<f64>() / (w * h) as f64).collect();
    let t = Texture {
        width: w,
        height: h,
        pixels,
        interpolation: Interp::Closest,
        extension: Extension::Repeat,
        srgb: false,
    };
    let a = t.mean_over_triangle([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]], 512);
    let b = t.mean_over_triangle([[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]], 512);
    for k in 0..3 {
        let m = 0.5 * (a[k] as f64 + b[k] as f64);
        assert!((m - mean[k]).abs() < 2e-3 * mean[k].abs().max(1.0), "channel {k}: {m} against {}", mean[k]);
    }
    // A degenerate UV triangle is the value at its point; n = 0 counts as 1.
    let p = t.mean_over_triangle([[0.3, 0.6]; 3], 0);
    assert_eq!(p, t.sample([0.3, 0.6]));
}

#[test]
fn srgb_texels_are_interpolated_encoded_then_decoded() {
    use lightcuts_core::texture::srgb_to_linear;
    // Two texels, dark and bright in sRGB: halfway between their centres Cycles gives the decoded
    // mean of the encoded values, 0.214 here, where the mean of the decoded ones is 0.318.
    let (a, b) = (0.2f32, 0.8f32);
    let encoded = Texture {
        width: 2,
        height: 1,
        pixels: vec![[a; 3], [b; 3]],
        interpolation: Interp::Linear,
        extension: Extension::Extend,
        srgb: true,
    };
    let mid = encoded.sample([0.5, 0.5]);
    assert_eq!(mid, [srgb_to_linear(0.5); 3]);
    assert!((mid[0] - 0.21404).abs() < 1e-4, "{mid:?}");
    // At the texel centres the decoded texels themselves, with either interpolation.
    assert_eq!(encoded.sample([0.25, 0.5]), [srgb_to_linear(a); 3]);
    let closest = Texture { interpolation: Interp::Closest, ..encoded.clone() };
    assert_eq!(closest.sample([0.3, 0.5]), [srgb_to_linear(a); 3]);
    assert_eq!(closest.sample([0.7, 0.5]), [srgb_to_linear(b); 3]);
    // Everywhere: the decoded value of the plain interpolation of the encoded texels.
    let plain = Texture { srgb: false, ..encoded.clone() };
    for i in 0..=20 {
        let u = i as f32 / 20.0;
        assert_eq!(encoded.sample([u, 0.5]), plain.sample([u, 0.5]).map(srgb_to_linear));
    }
    // The curve: linear below the knee, continuous at it, 1 at 1.
    assert_eq!(srgb_to_linear(0.0), 0.0);
    assert!((srgb_to_linear(1.0) - 1.0).abs() < 1e-6);
    assert!((srgb_to_linear(0.04045) - srgb_to_linear(0.040451)).abs() < 1e-6);
}
