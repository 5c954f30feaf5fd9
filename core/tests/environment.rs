//! Tests of `environment`: region power against the map's integral, sampling against the pdf
//! (per pixel and inside a pixel), the unbiased estimate of the irradiance of a smooth
//! analytic map, and conservative cones and boxes.

mod common;

use std::f64::consts::{PI, TAU};

use common::Rng;
use lightcuts_core::environment::{EnvMap, EnvRegion};
use lightcuts_core::vec3::{DVec3, Vec3};

/// The exact bounds of pixel (c, r) of a w x h map: azimuth and sin(elevation) ranges.
fn pixel_bounds(w: u32, h: u32, c: u32, r: u32) -> ((f64, f64), (f64, f64)) {
    let (w, h) = (w as f64, h as f64);
    let phi = (TAU * (0.5 - (c as f64 + 1.0) / w), TAU * (0.5 - c as f64 / w));
    let s = ((PI * (0.5 - (r as f64 + 1.0) / h)).sin(), (PI * (0.5 - r as f64 / h)).sin());
    (phi, s)
}

fn dir(phi: f64, s: f64) -> DVec3 {
    let c = (1.0 - s * s).max(0.0).sqrt();
    DVec3::new(c * phi.cos(), c * phi.sin(), s)
}

fn omega(w: u32, h: u32, r: u32) -> f64 {
    let (_, (s0, s1)) = pixel_bounds(w, h, 0, r);
    TAU / w as f64 * (s1 - s0)
}

/// A test map: smooth sky, a black band, a hot spot of 1e5 next to dim pixels in its row.
fn test_map(w: u32, h: u32, seed: u64) -> (EnvMap, Vec<[f32; 3]>) {
    let mut rng = Rng(seed);
    let mut px = Vec::new();
    for r in 0..h {
        for c in 0..w {
            let v = if r > h / 2 && r < h / 2 + 3 {
                [0.0, 0.0, 0.0]
            } else if (r, c) == (h / 4, w / 3) {
                [1e5, 8e4, 5e4]
            } else if r == h / 4 && c > w / 3 {
                [1e-3, 0.0, 2e-3]
            } else {
                [rng.range(0.0, 2.0) as f32, rng.range(0.0, 1.0) as f32, if c % 7 == 0 { 0.0 } else { 0.5 }]
            };
            px.push(v);
        }
    }
    (EnvMap::new(w, h, px.clone()).unwrap(), px)
}

#[test]
fn bad_sizes_are_errors_and_bad_values_black() {
    assert!(EnvMap::new(4, 2, vec![[1.0; 3]; 7]).unwrap_err().contains("4 x 2"));
    assert!(EnvMap::new(0, 0, vec![]).is_err());
    let m = EnvMap::new(2, 1, vec![[f32::NAN, -1.0, f32::INFINITY], [1.0, 2.0, 3.0]]).unwrap();
    assert_eq!(m.radiance(Vec3::new(-1.0, 0.0, 0.0)), [0.0; 3], "column 0 holds azimuth pi (u = 0)");
    assert_eq!(m.radiance(Vec3::new(1.0, 0.0, 0.0)), [1.0, 2.0, 3.0]);
    assert_eq!(m.radiance(Vec3::ZERO), [0.0; 3]);
    let r = m.regions(1);
    assert_eq!(r.len(), 1, "the black pixel is left out");
    assert_eq!(m.pdf(&r[0], Vec3::ZERO), 0.0);
    let bad = EnvRegion { x0: 0, y0: 0, x1: 5, y1: 5, ..r[0] };
    assert!(m.sample(&bad, [0.5; 3]).is_none());
    assert_eq!(m.pdf(&bad, Vec3::new(1.0, 0.0, 0.0)), 0.0);
}

#[test]
fn regions_carry_the_maps_integral() {
    let (w, h) = (96u32, 48u32);
    let (m, px) = test_map(w, h, 1);
    // The integral from the closed-form pixel solid angles; a constant map integrates to 4 pi.
    let mut exact = [0.0f64; 3];
    for r in 0..h {
        for c in 0..w {
            for k in 0..3 {
                exact[k] += px[(r * w + c) as usize][k] as f64 * omega(w, h, r);
            }
        }
    }
    let total = m.total_irradiance();
    for tile in [1u32, 5, 16, 37, 96, 200] {
        let regions = m.regions(tile);
        let mut sum = [0.0f64; 3];
        for g in &regions {
            assert!(g.irradiance.iter().any(|&e| e > 0.0), "a region without power");
            for k in 0..3 {
                sum[k] += g.irradiance[k] as f64;
            }
        }
        for k in 0..3 {
            assert!(
                (sum[k] - exact[k]).abs() <= 1e-6 * exact[k],
                "tile {tile}: channel {k}: {} vs {}",
                sum[k],
                exact[k]
            );
            assert!((total[k] as f64 - exact[k]).abs() <= 1e-6 * exact[k]);
        }
        // Regions of zero power (the black band, at tile 1) are left out.
        let blocks = w.div_ceil(tile) * h.div_ceil(tile);
        if tile == 1 {
            let black = px.iter().filter(|p| p.iter().all(|&c| c == 0.0)).count() as u32;
            assert_eq!(regions.len() as u32, blocks - black);
        }
    }
    let ones = EnvMap::new(64, 32, vec![[1.0, 1.0, 1.0]; 64 * 32]).unwrap();
    assert!((ones.total_irradiance()[0] as f64 - 4.0 * PI).abs() < 1e-5);
}

#[test]
fn every_direction_of_a_region_is_in_its_cone_and_box() {
    let mut rng = Rng(4);
    for (w, h) in [(64u32, 32u32), (7, 5), (1, 1), (2, 1), (360, 180)] {
        let m = EnvMap::new(w, h, vec![[1.0, 0.5, 0.25]; (w * h) as usize]).unwrap();
        for tile in [1u32, 3, 8, 33, 64, 1000] {
            for g in m.regions(tile) {
                let (a, cos_half) = (g.axis, g.cos_half);
                for y in g.y0..g.y1 {
                    for x in g.x0..g.x1 {
                        let ((p0, p1), (s0, s1)) = pixel_bounds(w, h, x, y);
                        let mut pts = vec![(p0, s0), (p0, s1), (p1, s0), (p1, s1), (0.5 * (p0 + p1), 0.5 * (s0 + s1))];
                        pts.extend((0..6).map(|_| (rng.range(p0, p1), rng.range(s0, s1))));
                        for (p, s) in pts {
                            let d = dir(p, s).to_f32();
                            // In f32, as a consumer tests it.
                            let dot = d.x * a.x + d.y * a.y + d.z * a.z;
                            assert!(
                                dot >= cos_half,
                                "{w}x{h} tile {tile}: {d:?} outside cone {a:?} {cos_half} ({dot})"
                            );
                            let inside = (0..3).all(|k| {
                                let (v, lo, hi) = (
                                    [d.x, d.y, d.z][k],
                                    [g.dir_min.x, g.dir_min.y, g.dir_min.z][k],
                                    [g.dir_max.x, g.dir_max.y, g.dir_max.z][k],
                                );
                                lo <= v && v <= hi
                            });
                            assert!(inside, "{w}x{h} tile {tile}: {d:?} outside box {:?} {:?}", g.dir_min, g.dir_max);
                        }
                    }
                }
                // Not absurdly loose: a small block's cone is within 2x of its diagonal.
                if tile <= 8 && w >= 64 {
                    let half = (cos_half as f64).acos();
                    let diag = (tile as f64 * TAU / w as f64).hypot(tile as f64 * PI / h as f64);
                    assert!(half <= diag, "tile {tile}: half-angle {half} for a block of diagonal {diag}");
                }
            }
        }
    }
}

/// Samples of region g: per pixel, counts against pdf x solid angle (5 sigma); returned pdf
/// and radiance equal `pdf` and `radiance` of the returned direction; in the region's cone.
fn check_region_sampling(m: &EnvMap, px: &[[f32; 3]], w: u32, h: u32, g: &EnvRegion, n: usize, seed: u64) {
    let mut rng = Rng(seed);
    let mut counts = vec![0usize; ((g.x1 - g.x0) * (g.y1 - g.y0)) as usize];
    let bw = g.x1 - g.x0;
    for _ in 0..n {
        let u = [rng.f() as f32, rng.f() as f32, rng.f() as f32];
        let (d, pdf, rad) = m.sample(g, u).expect("a sample");
        assert!(pdf > 0.0 && pdf.is_finite());
        assert_eq!(m.pdf(g, d), pdf, "pdf of a sampled direction");
        assert_eq!(m.radiance(d), rad, "radiance of a sampled direction");
        let dd = DVec3::from(d).normalized_recip();
        let u = 0.5 - dd.y.atan2(dd.x) / TAU;
        let v = 0.5 + dd.z.asin() / PI;
        let (c, r) = ((u * w as f64) as u32, ((1.0 - v) * h as f64) as u32);
        assert!((g.x0..g.x1).contains(&c) && (g.y0..g.y1).contains(&r), "sample outside the region");
        assert_eq!(rad, px[(r * w + c) as usize]);
        counts[((r - g.y0) * bw + (c - g.x0)) as usize] += 1;
    }
    let mut mass = 0.0;
    for r in g.y0..g.y1 {
        for c in g.x0..g.x1 {
            let ((p0, p1), (s0, s1)) = pixel_bounds(w, h, c, r);
            let centre = dir(0.5 * (p0 + p1), 0.5 * (s0 + s1)).to_f32();
            let p = m.pdf(g, centre) as f64 * omega(w, h, r);
            // The pdf is the pixel's share of the region's power.
            let lum = px[(r * w + c) as usize].iter().map(|&x| x as f64).sum::<f64>() * omega(w, h, r);
            let share = lum / g.irradiance.iter().map(|&x| x as f64).sum::<f64>();
            assert!((p - share).abs() <= 1e-5 * share + 1e-12, "pixel ({c},{r}): pdf mass {p} against share {share}");
            mass += p;
            let e = p * n as f64;
            let got = counts[((r - g.y0) * bw + (c - g.x0)) as usize] as f64;
            assert!((got - e).abs() <= 5.0 * e.sqrt() + 1.0, "pixel ({c},{r}): {got} samples, expected {e:.1}");
        }
    }
    assert!((mass - 1.0).abs() < 1e-5, "pdf integrates to {mass}");
}

#[test]
fn sampling_follows_the_pdf() {
    let (w, h) = (48u32, 24u32);
    let (m, px) = test_map(w, h, 2);
    for tile in [6u32, 16, 48] {
        let regions = m.regions(tile);
        for (i, g) in regions.iter().enumerate().filter(|(i, _)| i % 5 == 0) {
            check_region_sampling(&m, &px, w, h, g, 60_000, 10 + i as u64);
        }
        // The region of the hot spot, with dim pixels of its row beside it.
        let hot = regions.iter().find(|g| (g.x0..g.x1).contains(&(w / 3)) && (g.y0..g.y1).contains(&(h / 4))).unwrap();
        check_region_sampling(&m, &px, w, h, hot, 60_000, 99);
    }
    // Outside the region: pdf 0.
    let regions = m.regions(6);
    let (a, b) = (&regions[0], &regions[regions.len() - 1]);
    let (d, _, _) = m.sample(b, [0.3, 0.3, 0.3]).unwrap();
    assert_eq!(m.pdf(a, d), 0.0);
    // Extreme sample coordinates still give a direction of the region.
    for u in [[0.0f32, 0.0, 0.0], [1.0, 1.0, 1.0], [1.0 - f32::EPSILON, 0.0, 1.0], [f32::NAN, 0.5, 0.5]] {
        for g in &regions {
            let (d, pdf, _) = m.sample(g, u).expect("a sample");
            assert_eq!(m.pdf(g, d), pdf);
        }
    }
}

#[test]
fn directions_are_uniform_inside_a_pixel() {
    // One pixel: azimuth and sin(elevation) uniform across it (10 x 10 sub-cells, 5 sigma).
    let (w, h) = (16u32, 8u32);
    let m = EnvMap::new(w, h, vec![[1.0; 3]; (w * h) as usize]).unwrap();
    let mut rng = Rng(6);
    for g in m.regions(1).into_iter().filter(|g| g.y0 == 0 || g.y0 == 3) {
        let ((p0, p1), (s0, s1)) = pixel_bounds(w, h, g.x0, g.y0);
        let mut cells = [0usize; 100];
        let n = 50_000;
        for _ in 0..n {
            let (d, pdf, _) = m.sample(&g, [rng.f() as f32, rng.f() as f32, rng.f() as f32]).unwrap();
            assert!((pdf as f64 - 1.0 / omega(w, h, g.y0)).abs() < 1e-6 / omega(w, h, g.y0));
            let d = DVec3::from(d).normalized_recip();
            let phi = d.y.atan2(d.x);
            let (a, b) = (((phi - p0) / (p1 - p0) * 10.0) as usize, ((d.z - s0) / (s1 - s0) * 10.0) as usize);
            cells[a.min(9) * 10 + b.min(9)] += 1;
        }
        let e = n as f64 / 100.0;
        for (k, &c) in cells.iter().enumerate() {
            assert!((c as f64 - e).abs() < 5.0 * e.sqrt(), "pixel row {}: cell {k}: {c} against {e}", g.y0);
        }
    }
}

#[test]
fn estimate_of_a_smooth_map_is_unbiased() {
    // L = 1 + z, stored per pixel as its exact mean over the pixel (1 + (s0 + s1) / 2). The
    // irradiance at a normal n is pi + (2 pi / 3) n_z (int of z cos+ over the sphere); the
    // estimate picks a region by power, a direction in it, and averages L cos+ / pdf.
    let (w, h) = (512u32, 256u32);
    let mut px = Vec::new();
    for r in 0..h {
        let (_, (s0, s1)) = pixel_bounds(w, h, 0, r);
        let l = (1.0 + 0.5 * (s0 + s1)) as f32;
        px.extend(std::iter::repeat_n([l, l, l], w as usize));
    }
    let m = EnvMap::new(w, h, px).unwrap();
    let regions = m.regions(32);
    let power: Vec<f64> = regions.iter().map(|g| g.irradiance[0] as f64).collect();
    let total: f64 = power.iter().sum();
    let mut cdf = Vec::new();
    let mut acc = 0.0;
    for p in &power {
        acc += p / total;
        cdf.push(acc);
    }
    let mut rng = Rng(12);
    for n in [DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.6, 0.0, -0.8), DVec3::new(0.3, -0.5, 0.2).normalized_recip()] {
        let exact = PI + TAU / 3.0 * n.z;
        let count = 2_000_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..count {
            let xi = rng.f();
            let k = cdf.partition_point(|&c| c < xi).min(regions.len() - 1);
            let (d, pdf, l) = m.sample(&regions[k], [rng.f() as f32, rng.f() as f32, rng.f() as f32]).unwrap();
            let cos = DVec3::from(d).dot(n).max(0.0);
            let f = l[0] as f64 * cos / (pdf as f64 * power[k] / total);
            s += f;
            s2 += f * f;
        }
        let mean = s / count as f64;
        let se = ((s2 / count as f64 - mean * mean) / count as f64).sqrt();
        println!("normal {n:?}: {mean:.5} +- {se:.5} against {exact:.5}");
        assert!((mean - exact).abs() < 4.0 * se, "irradiance {mean} +- {se} against {exact}");
    }
}

#[test]
fn a_turned_map_is_the_same_map_turned() {
    // `with_azimuth`: pixel (c, r) spans the azimuths of the unturned pixel plus the turn. Its
    // directions fall in it (pixel, radiance), its region's cone and box hold them, and samples
    // keep pdf and radiance consistent, with the same per-pixel powers as the unturned map.
    let (w, h) = (48u32, 24u32);
    let mut rng = Rng(12);
    for az in [0.3f64, -2.0, PI, 1e-3, 5.0, -TAU / w as f64 * 0.5] {
        let (plain, px) = test_map(w, h, 3);
        let m = test_map(w, h, 3).0.with_azimuth(az).unwrap();
        for r in 0..h {
            for c in 0..w {
                let ((p0, p1), (s0, s1)) = pixel_bounds(w, h, c, r);
                for _ in 0..3 {
                    let d = dir(rng.range(p0, p1) + az, rng.range(s0, s1)).to_f32();
                    if let Some((cc, rr)) = m.pixel(d) {
                        // f32 rounding may move a direction on a pixel's edge to its neighbour.
                        assert!(
                            (cc == c
                                || (cc as i64 - c as i64).rem_euclid(w as i64) <= 1
                                || (c as i64 - cc as i64).rem_euclid(w as i64) <= 1)
                                && rr.abs_diff(r) <= 1,
                            "az {az}: ({c},{r}) -> ({cc},{rr})"
                        );
                    }
                }
                let centre = dir(0.5 * (p0 + p1) + az, 0.5 * (s0 + s1)).to_f32();
                assert_eq!(m.pixel(centre), Some((c, r)), "az {az}: centre of ({c},{r})");
                assert_eq!(m.radiance(centre), px[(r * w + c) as usize]);
            }
        }
        let (turned, regions) = (m.regions(8), plain.regions(8));
        assert_eq!(turned.len(), regions.len());
        for (g, q) in turned.iter().zip(&regions) {
            assert_eq!((g.x0, g.y0, g.x1, g.y1, g.irradiance), (q.x0, q.y0, q.x1, q.y1, q.irradiance));
            for y in g.y0..g.y1 {
                for x in g.x0..g.x1 {
                    let ((p0, p1), (s0, s1)) = pixel_bounds(w, h, x, y);
                    for (p, s) in [(p0, s0), (p1, s1), (p0, s1), (p1, s0), (rng.range(p0, p1), rng.range(s0, s1))] {
                        let d = dir(p + az, s).to_f32();
                        let dot = d.x * g.axis.x + d.y * g.axis.y + d.z * g.axis.z;
                        assert!(dot >= g.cos_half, "az {az}: {d:?} outside the cone of region ({x},{y})");
                        for k in 0..3 {
                            let v = [d.x, d.y, d.z][k];
                            assert!(
                                [g.dir_min.x, g.dir_min.y, g.dir_min.z][k] <= v
                                    && v <= [g.dir_max.x, g.dir_max.y, g.dir_max.z][k],
                                "az {az}: outside the box"
                            );
                        }
                    }
                }
            }
            for _ in 0..200 {
                let u = [rng.f() as f32, rng.f() as f32, rng.f() as f32];
                let (d, pdf, rad) = m.sample(g, u).expect("a sample");
                assert_eq!(m.pdf(g, d), pdf);
                assert_eq!(m.radiance(d), rad);
                let (c, r) = m.pixel(d).unwrap();
                assert!((g.x0..g.x1).contains(&c) && (g.y0..g.y1).contains(&r));
                // The same pixel's pdf as in the unturned map (its power over the region's).
                let ((p0, p1), (s0, s1)) = pixel_bounds(w, h, c, r);
                assert_eq!(plain.pdf(q, dir(0.5 * (p0 + p1), 0.5 * (s0 + s1)).to_f32()), pdf);
            }
        }
    }
    assert!(test_map(4, 2, 1).0.with_azimuth(f64::NAN).is_err());
}

#[test]
fn a_region_moved_to_other_pixels_samples_those() {
    // A region keeps its rows' powers for its own block (`cached_for`); moved to another block,
    // it must sample and weigh that block's pixels, as the region made for it does.
    let (w, h) = (48u32, 24u32);
    let (m, _) = test_map(w, h, 5);
    let regions = m.regions(8);
    let (a, b) = (regions[0], regions[regions.len() / 2]);
    let moved = EnvRegion { x0: b.x0, y0: b.y0, x1: b.x1, y1: b.y1, ..a };
    let mut rng = Rng(8);
    for _ in 0..500 {
        let u = [rng.f() as f32, rng.f() as f32, rng.f() as f32];
        assert_eq!(m.sample(&moved, u), m.sample(&b, u));
    }
    // Tall blocks (more rows than a region keeps) sum their rows from the map.
    for g in m.regions(24) {
        let (d, pdf, _) = m.sample(&g, [0.3, 0.6, 0.2]).unwrap();
        assert_eq!(m.pdf(&g, d), pdf);
    }
}
