"""Reconstruction cuts (integrator 'RECONSTRUCTION') against lightcuts at the same eye
samples (same sub-pixel positions, same error ratio): the difference is what the
interpolation costs.

Stated tolerances (measured values in the README, "Reconstruction cuts"):
- sample scenes at 5 samples per pixel: the mean and the 99th percentile of the per-pixel
  relative error against lightcuts-only stay within BOUNDS; no NaN; fewer shadow rays;
- shadow boundaries (a box under a small area light): pixels off by more than 10% lie
  within EDGE_WIDTH pixels of an edge of the lightcuts image (no blurred shadow edges
  beyond that width);
- glossy highlights (metal plane and glossy sphere, roughness 0.2): highlight mean
  within 5%, image mean within 3%;
- a thin pole (2 cm, a shadow a pixel or two wide) keeps its shadow: at least 90% of the pixels
  that lightcuts-only shows in the pole's shadow are in shadow too;
- two lights of different colours lighting a plane from different elevations (one cluster
  of the tree) keep each channel's mean within 1% (impostors keep one direction per channel);
- the Cornell box: with samples reconstructed from a single compatible corner no pixel is
  more than 40% too bright (the cluster's bound at the sample rejects interpolation that the
  sample cannot receive: the back wall's top row above the light's plane); with the default
  four corners no pixel is 10% too bright or 30% too dark."""
import numpy as np
import pytest
import scenes as S
from test_lightcuts import open_sample, rel_error

#: scene -> (mean, p99) bound of the relative error against lightcuts-only at 5 spp.
BOUNDS = {"cornell_box": (0.01, 0.15), "spot_and_sun": (0.005, 0.04), "many_lights": (0.015, 0.12)}
SIZES = {"cornell_box": (48, 48), "spot_and_sun": (64, 40), "many_lights": (96, 64)}
EDGE_WIDTH = 2


def both(sc, samples=5, **kw):
    lc = S.render_lightcuts(sc, 'LIGHTCUTS', samples=samples, **kw)
    rc = S.render_lightcuts(sc, 'RECONSTRUCTION', samples=samples, **kw)
    return lc, rc


@pytest.mark.parametrize("name", sorted(BOUNDS))
def test_sample_scenes_within_tolerance_of_lightcuts(addon, name):
    sc = open_sample(name, SIZES[name])
    lc, rc = both(sc)
    a, b = S.rgb(rc), S.rgb(lc)
    assert np.isfinite(a).all()
    rel = rel_error(a, b)
    mean, p99 = float(rel.mean()), float(np.percentile(rel, 99))
    rays_lc, rays_rc = lc["LC Shadow Rays"].mean(), rc["LC Shadow Rays"].mean()
    print(f"{name}: mean {mean:.4f} p99 {p99:.4f} rays/pixel {rays_rc:.1f} vs {rays_lc:.1f}")
    assert mean <= BOUNDS[name][0] and p99 <= BOUNDS[name][1]
    assert rays_rc < rays_lc
    frac = rc["LC Reconstruction"]
    assert np.isfinite(frac).all() and frac.min() >= 0
    covered = frac.sum(-1) > 0
    np.testing.assert_allclose(frac.sum(-1)[covered], 1.0, atol=1e-4)


def _edges(img, ratio=0.2):
    """Pixels whose value differs from a 4-neighbour by more than `ratio` of the larger."""
    v = img.mean(-1)
    e = np.zeros(v.shape, bool)
    for ax in (0, 1):
        d = np.abs(np.diff(v, axis=ax)) > ratio * np.maximum(np.maximum(v[:-1] if ax == 0 else v[:, :-1],
                                                                        v[1:] if ax == 0 else v[:, 1:]), 1e-6)
        if ax == 0:
            e[:-1] |= d
            e[1:] |= d
        else:
            e[:, :-1] |= d
            e[:, 1:] |= d
    return e


def _dilate(m, r):
    out = m.copy()
    for _ in range(r):
        n = out.copy()
        n[1:] |= out[:-1]
        n[:-1] |= out[1:]
        n[:, 1:] |= out[:, :-1]
        n[:, :-1] |= out[:, 1:]
        out = n
    return out


def test_shadow_boundaries_stay_sharp(empty_scene):
    sc = S.plane_scene(res=(64, 48))
    S.add_light('AREA', (1.5, -1.0, 3.0), 300.0, rotation=(0.4, 0.3, 0), shape='SQUARE', size=0.3)
    lc, rc = both(sc, samples=5, area_light_samples=64)
    a, b = S.rgb(rc), S.rgb(lc)
    assert np.isfinite(a).all()
    bad = np.abs(a.mean(-1) - b.mean(-1)) > 0.1 * np.maximum(b.mean(-1), 0.05 * b.mean())
    near = _dilate(_edges(b), EDGE_WIDTH)
    print(f"pixels off by >10%: {bad.sum()}, outside {EDGE_WIDTH} px of an edge: {(bad & ~near).sum()}")
    assert (bad & ~near).sum() <= 0.002 * bad.size
    assert rc["LC Shadow Rays"].mean() < lc["LC Shadow Rays"].mean()


def test_glossy_highlights(empty_scene):
    from test_glossy_render import glossy_scene
    sc = glossy_scene(0.2, res=(48, 36))
    S.add_light('AREA', (0.8, -0.5, 2.2), 120.0, rotation=(0.3, 0.3, 0), shape='SQUARE', size=0.6)
    lc, rc = both(sc, samples=5, area_light_samples=256)
    a, b = S.rgb(rc), S.rgb(lc)
    assert np.isfinite(a).all()
    hl = b.mean(-1) > 0.5 * b.mean(-1).max()
    print(f"mean ratio {a.mean() / b.mean():.4f} highlight ratio {a[hl].mean() / b[hl].mean():.4f} ({hl.sum()} px)")
    assert hl.sum() >= 3
    np.testing.assert_allclose(a.mean(), b.mean(), rtol=0.03)
    np.testing.assert_allclose(a[hl].mean(), b[hl].mean(), rtol=0.05)


def test_thin_pole_keeps_its_shadow(empty_scene):
    sc = S.plane_scene(res=(64, 48), occluder=False)
    white = S.diffuse_material("Pole", (0.8, 0.8, 0.8))
    S.add_box("Pole", (0.02, 0.02, 1.5), (0.0, 0.3, 0.75), white)
    sun = S.add_light('SUN', (0, 0, 5), 3.0, rotation=(0.9, 0.0, 0.6))
    sun.data.angle = 0.0
    lc, rc = both(sc, samples=5)
    a, b = S.rgb(rc).mean(-1), S.rgb(lc).mean(-1)
    assert np.isfinite(a).all()
    lit = np.percentile(b, 90)
    shadow = b < 0.5 * lit
    # The pole itself is bright (lit side) or dark (unlit side); the shadow lies on the plane.
    print(f"shadow pixels {shadow.sum()}, kept {(shadow & (a < 0.5 * lit)).sum()}")
    assert shadow.sum() >= 10
    assert (shadow & (a < 0.5 * lit)).sum() >= 0.9 * shadow.sum()


def test_blackman_harris_filter_weights_samples(addon):
    import importlib
    pipeline = importlib.import_module("bl_ext.user_default.lightcuts.pipeline")
    assert pipeline.filter_weights('BOX', 1.5, 16, 0) is None
    w = pipeline.filter_weights('BLACKMAN_HARRIS', 1.5, 16, 0)
    assert w.shape == (16,) and abs(w.sum() - 1) < 1e-6 and (w > 0).all()
    assert w.max() / w.min() > 1.5  # centre samples weigh more than corner samples


def test_coloured_lights_from_different_directions(empty_scene):
    # A red light low over the horizon and a blue one overhead: a diffuse plane receives
    # them with very different cosines, so one mean direction for both would give the red
    # channel the blue light's cosine (the error was 12% per channel on spot_and_sun's block).
    sc = S.plane_scene(res=(64, 48), occluder=False)
    S.add_light('POINT', (-2.5, 0.5, 0.35), 300.0, color=(1.0, 0.05, 0.05), shadow_soft_size=0.0)
    S.add_light('POINT', (0.0, 0.5, 3.0), 300.0, color=(0.05, 0.05, 1.0), shadow_soft_size=0.0)
    lc, rc = both(sc, samples=5)
    a, b = S.rgb(rc), S.rgb(lc)
    assert np.isfinite(a).all()
    means = a.reshape(-1, 3).mean(0) / b.reshape(-1, 3).mean(0)
    frac = rc["LC Reconstruction"]
    interpolated = frac[..., 0].mean()
    print(f"channel mean ratios {means.round(4)}, interpolated {interpolated:.3f}")
    assert interpolated > 0.3  # the test is about interpolated clusters
    np.testing.assert_allclose(means, 1.0, atol=0.01)
    assert np.percentile(rel_error(a, b), 99) < 0.03


def test_no_extrapolation_beyond_what_the_sample_receives(addon):
    sc = open_sample("cornell_box", (48, 48))
    for corners in (1, 4):
        lc, rc = both(sc, recon_min_corners=corners)
        a, b = S.rgb(rc).mean(-1), S.rgb(lc).mean(-1)
        signed = (a - b) / np.maximum(b, 0.01 * b.mean())
        print(f"min corners {corners}: brighter by {signed.max():.3f}, darker by {-signed.min():.3f}")
        assert np.isfinite(signed).all()
        # One corner: the bound keeps over-estimates below 40% (without it: +117% on the
        # back wall's top row); four corners never extrapolate.
        assert signed.max() < (0.4 if corners == 1 else 0.1)
        if corners == 4:
            assert -signed.min() < 0.3


def test_indirect_light_is_clamped_and_reported_as_in_lightcuts(addon):
    # VPLs are a light group of their own: the reconstruction cuts must evaluate and bound
    # them with the same 1/d^2 clamp as the lightcuts and report them in `LC Indirect`.
    sc = open_sample("cornell_box", (40, 40))
    lc, rc = both(sc, indirect_bounces=1, vpl_count=4000, vpl_clamp_distance=0.3)
    a, b = S.rgb(rc), S.rgb(lc)
    ia, ib = rc["LC Indirect"][..., :3], lc["LC Indirect"][..., :3]
    print(f"image mean ratio {a.mean() / b.mean():.4f}, indirect mean ratio {ia.mean() / ib.mean():.4f}")
    assert np.isfinite(a).all() and ib.mean() > 0.05 * b.mean()
    np.testing.assert_allclose(a.mean(), b.mean(), rtol=0.02)
    np.testing.assert_allclose(ia.mean(), ib.mean(), rtol=0.03)


def test_thin_shadow_between_corners_is_kept(addon):
    # sun_sky at 160x100: the slab's shadow on the ground is a line a pixel or two wide that
    # passes between the corners of 4x4 blocks (the paper's known limit: with plain
    # interpolation those pixels were lit, 7.7x too bright). Interpolated clusters that carry
    # more than `recon_verify_fraction` of a sample's light and look like one light get one
    # shadow ray from the sample.
    sc = open_sample("sun_sky", (160, 100))
    b = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', samples=5)).mean(-1)
    worst = {}
    for v in (1.0, 0.1):
        a = S.rgb(S.render_lightcuts(sc, 'RECONSTRUCTION', samples=5, recon_verify_fraction=v)).mean(-1)
        assert np.isfinite(a).all()
        worst[v] = float((np.abs(a - b) / np.maximum(b, 0.01 * b.mean())).max())
    print(f"largest pixel error against lightcuts: plain interpolation {worst[1.0]:.2f}, verified {worst[0.1]:.2f}")
    assert worst[1.0] > 2.0  # the scene exercises the case
    assert worst[0.1] < 0.6
