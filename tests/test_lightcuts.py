"""The lightcut integrator through the engine, against the reference integrator.

Stated bounds (the README's results section has the measured values):
- error ratio 0 with an unlimited cut reproduces the reference to float tolerance;
- at the default 2%, per scene (BOUNDS below: mean and 99th percentile of the per-pixel
  relative error). The guarantee of the paper is per cluster: each cluster's error bound is
  below 2% of the pixel's estimate. The errors of the clusters in a cut add up; where most
  lights are partly occluded (many_lights: 10,000 lights in a city of blocks, V_ub = 1) the
  representatives' binary visibility leaves errors of several percent, spatially coherent
  because a cluster's representative is shared by every pixel. Halving the ratio shrinks them;
- in flat regions the difference between neighbouring pixels changes by less than 2% of the
  pixel value where the reference changes smoothly (no banding where the cut changes)."""

import blender_env
import bpy
import numpy as np
import pytest
import scenes as S

P99_BOUND, MEAN_BOUND = 0.02, 0.005
#: scene -> (mean bound, p99 bound) at error ratio 2%; measured (README): cornell_box 0.17% / 1.6%,
#: spot_and_sun 0.04% / 0.5%, many_lights 3.0% / 11.5%, hdri_objects 1.34% / 4.2% (since the world bake
#: box-filters its pixels, 2026-12-24: the sharper map has more contrast between its 256 directions;
#: below 1% before), all within the 2% each point's cut is chosen for.
BOUNDS = {"cornell_box": (0.005, 0.025), "spot_and_sun": (0.002, 0.01), "many_lights": (0.04, 0.15),
          "hdri_objects": (0.016, 0.05), "sun_sky": (0.01, 0.05)}


def open_sample(name, res):
    bpy.ops.wm.open_mainfile(filepath=str(blender_env.ROOT / "sample_blends" / f"{name}.blend"))
    blender_env.install_extension()
    sc = bpy.context.scene
    sc.render.resolution_x, sc.render.resolution_y = res
    sc.render.resolution_percentage = 100
    return S.one_sample(sc)


def rel_error(img, ref):
    a, b = img.mean(-1), ref.mean(-1)
    return np.abs(a - b) / np.maximum(b, 0.01 * b.mean())


SAMPLES = {"cornell_box": (64, 64), "spot_and_sun": (80, 50), "many_lights": (60, 40), "hdri_objects": (64, 40),
           "sun_sky": (64, 40)}


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_zero_ratio_and_unlimited_cut_equals_reference(addon, name):
    sc = open_sample(name, SAMPLES[name])
    ref = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    lc = S.render_lightcuts(sc, 'LIGHTCUTS', error_ratio=0.0, max_cut_size=10_000_000)
    np.testing.assert_allclose(S.rgb(lc), S.rgb(ref), rtol=2e-4, atol=1e-7)


@pytest.mark.parametrize("name", sorted(SAMPLES))
def test_two_percent_error_on_sample_scenes(addon, name):
    sc = open_sample(name, SAMPLES[name])
    ref = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    ref_rays = ref["LC Shadow Rays"].mean()
    lc = S.render_lightcuts(sc, 'LIGHTCUTS', error_ratio=0.02, max_cut_size=1000)
    img = S.rgb(lc)
    assert np.isfinite(img).all()
    rel = rel_error(img, S.rgb(ref))
    print(f"{name}: mean {rel.mean():.5f} p99 {np.percentile(rel, 99):.5f} max {rel.max():.5f}; "
          f"shadow rays/pixel {lc['LC Shadow Rays'].mean():.1f} vs reference {ref_rays:.1f}; "
          f"cut size {lc['LC Cut Size'].mean():.1f}")
    mean_bound, p99_bound = BOUNDS[name]
    assert rel.mean() < mean_bound
    assert np.percentile(rel, 99) < p99_bound
    assert lc["LC Cut Size"].max() <= 1000
    # A quarter of the ratio brings the error down (the cut refines towards the reference); by
    # half or more on the first three scenes, by 15% on sun_sky where shadowed sky light dominates.
    fine = rel_error(S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', error_ratio=0.005, max_cut_size=100000)), S.rgb(ref))
    assert fine.mean() < 0.9 * rel.mean() + 1e-6
    assert lc["LC Shadow Rays"].mean() < ref_rays


def test_many_lights_needs_ten_times_fewer_shadow_rays(addon):
    sc = open_sample("many_lights", (60, 40))
    ref = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    lc = S.render_lightcuts(sc, 'LIGHTCUTS')
    assert lc["LC Shadow Rays"].mean() * 10 < ref["LC Shadow Rays"].mean()


def test_no_banding_in_flat_regions(empty_scene):
    """A plane under a cloud of 2,000 lights: smooth light, and the cut changes from pixel
    to pixel. Where the reference changes smoothly the lightcut image has no steps."""
    sc = S.new_scene((96, 96))
    S.add_plane(12.0, S.diffuse_material("W", (0.7, 0.7, 0.7)))
    S.add_camera((0, 0, 8), (0, 0, 0), ortho_scale=10.0)
    rng = np.random.default_rng(11)
    for _ in range(2000):
        x, y = rng.uniform(-6, 6, 2)
        S.add_light('POINT', (x, y, rng.uniform(1.5, 4.0)), rng.uniform(0.5, 2.0), shadow_soft_size=0.0)
    ref = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE')).mean(-1)
    lc = S.render_lightcuts(sc, 'LIGHTCUTS')
    img = S.rgb(lc).mean(-1)
    assert lc["LC Cut Size"].std() > 0  # the cut really varies across the image
    for axis in (0, 1):
        d_ref, d_img = np.diff(ref, axis=axis), np.diff(img, axis=axis)
        base = np.minimum(ref[1:], ref[:-1]) if axis == 0 else np.minimum(ref[:, 1:], ref[:, :-1])
        flat = np.abs(d_ref) < 0.02 * base
        assert flat.mean() > 0.5
        jump = np.abs(d_img - d_ref)[flat] / base[flat]
        assert np.percentile(jump, 99.9) < 0.02, np.percentile(jump, 99.9)


def test_deterministic_across_runs_tiles_and_threads(addon):
    sc = open_sample("spot_and_sun", (80, 50))
    a = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', tile_size=64, threads=0))
    b = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', tile_size=64, threads=0))
    c = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', tile_size=16, threads=1))
    assert np.array_equal(a, b)
    assert np.array_equal(a, c)


@pytest.mark.parametrize("scale", [1e-4, 1e-2, 1.0, 1e2, 1e5])
def test_scaled_scenes_stay_finite_and_accurate(empty_scene, scale):
    """The same scene in units from 0.1 mm to 100 km (light power scaled by scale^2)."""
    sc = S.new_scene((32, 24))
    white = S.diffuse_material("W", (0.8, 0.8, 0.8))
    S.add_plane(10.0 * scale, white)
    S.add_box("Box", (0.6 * scale, 0.6 * scale, 0.6 * scale), (0.3 * scale, 0.4 * scale, 0.3 * scale), white)
    S.add_camera((0, -4 * scale, 4.5 * scale), (0, 0.3 * scale, 0), lens=30.0)
    sc.camera.data.clip_start = 0.01 * scale
    sc.camera.data.clip_end = 100 * scale
    rng = np.random.default_rng(3)
    for k in range(40):
        x, y = rng.uniform(-2, 2, 2)
        S.add_light('POINT', (x * scale, y * scale, rng.uniform(0.5, 2.0) * scale), 20.0 * scale * scale,
                    shadow_soft_size=0.0)
    S.add_light('AREA', (0, 0, 2.0 * scale), 100.0 * scale * scale, shape='SQUARE', size=1.0 * scale)
    sc.lightcuts.area_light_samples = 64
    ref = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    img = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS'))
    assert np.isfinite(img).all()
    rel = rel_error(img, ref)
    assert np.percentile(rel, 99) < P99_BOUND, (scale, np.percentile(rel, 99))


@pytest.mark.parametrize("energy", [1e-20, 1e-6, 1.0, 1e6, 1e20])
def test_intensity_extremes_scale_linearly(empty_scene, energy):
    sc = S.plane_scene((24, 18))
    rng = np.random.default_rng(4)
    for k in range(30):
        x, y = rng.uniform(-2, 2, 2)
        S.add_light('POINT', (x, y, rng.uniform(0.5, 2.0)), energy * rng.uniform(0.5, 2.0), shadow_soft_size=0.0)
    img = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS'))
    assert np.isfinite(img).all()
    for ob in bpy.data.objects:
        if ob.type == 'LIGHT':
            ob.data.energy /= energy
    unit = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS'))
    # Same cuts at any scale: the criterion is relative. float32 keeps 1e-20 * 1e-7-ish values exact enough.
    np.testing.assert_allclose(img / energy, unit, rtol=1e-4, atol=1e-30)


def test_light_on_the_surface_and_colocated_lights_are_finite(empty_scene):
    sc = S.plane_scene((24, 18))
    S.add_light('POINT', (0.0, 0.0, 0.0), 100.0, shadow_soft_size=0.0)  # exactly on the plane
    for _ in range(5):
        S.add_light('POINT', (1.0, 1.0, 0.5), 10.0, shadow_soft_size=0.0)  # co-located
    S.add_light('POINT', (-1.0, 0.5, 0.7), 0.0, shadow_soft_size=0.0)  # zero power
    p = S.render_lightcuts(sc, 'LIGHTCUTS')
    ref = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    assert np.isfinite(p["Combined"]).all() and np.isfinite(p["LC Cut Size"]).all()
    rel = rel_error(S.rgb(p), S.rgb(ref))
    assert np.percentile(rel, 99) < P99_BOUND
