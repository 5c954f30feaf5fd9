"""Stochastic lightcuts over the emitters themselves (issue 13), through the installed add-on:
unbiased against the emitter reference, error falling as 1/sqrt(samples), exact in the near
field against Lambert's closed form, deterministic per seed, and against Cycles for every
kind of emitter."""
import math

import bpy
import numpy as np
import pytest
import scenes as S


def _stochastic(sc, **settings):
    kw = dict(error_ratio=0.02, samples=1, adaptive_threshold=0.0)
    kw.update(settings)
    return S.render_lightcuts(sc, 'STOCHASTIC', **kw)


def _emissive(name, strength, colour=(1.0, 1.0, 1.0), sides=None):
    m = bpy.data.materials.new(name)
    nt = S.blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    e = nt.nodes.new('ShaderNodeEmission')
    e.inputs['Strength'].default_value = strength
    e.inputs['Color'].default_value = (*colour, 1.0)
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(e.outputs[0], out.inputs['Surface'])
    if sides is not None and hasattr(m, "cycles"):
        m.cycles.emission_sampling = sides
    return m


def _mixed_scene(res=(32, 24)):
    """A plane with a box, seen from above, under a point light, a spot, a disk light, a
    sphere light, a sun with an angle and an emissive panel (hidden from the camera): every
    kind of emitter at once, every pixel on lit geometry."""
    sc = S.new_scene(res)
    white = S.diffuse_material("White", (0.8, 0.8, 0.8))
    S.add_plane(10.0, white)
    S.add_box("Box", (0.6, 0.6, 0.6), (0.3, 0.4, 0.3), white, rz=0.4)
    S.add_camera((0.0, 0.0, 6.0), (0.0, 0.0, 0.0), ortho_scale=4.0)
    S.add_light('POINT', (1.0, -0.5, 2.0), 60.0)
    S.add_light('SPOT', (-1.0, -0.8, 2.5), 200.0, rotation=(0.3, 0, 0.2), spot_size=math.radians(60), spot_blend=0.3)
    S.add_light('AREA', (0.0, 0.8, 1.8), 80.0, shape='DISK', size=0.8)
    S.add_light('POINT', (-0.8, 0.9, 1.2), 40.0, shadow_soft_size=0.2)
    S.add_light('SUN', (0, 0, 5), 1.0, rotation=(0.5, 0, 0.3), angle=math.radians(8))
    panel = _emissive("Panel", 3.0, (1.0, 0.7, 0.4))
    ob = S.add_mesh("Panel", [(1.2, 0.6, 1.0), (1.8, 0.6, 1.0), (1.8, 1.2, 1.4)], [(0, 1, 2)], panel)
    ob.visible_camera = False
    return sc


def test_unbiased_against_the_emitter_reference(addon):
    """The mean over many seeds (independent random numbers) of the stochastic estimate equals
    the reference over the same emitters, within its standard error, per pixel."""
    sc = _mixed_scene((16, 12))
    ref = S.rgb(S.render_lightcuts(sc, 'REFERENCE', samples=1, reference_samples=256, adaptive_threshold=0.0))
    # One sample per pixel: the pixel centre, as the reference (the seed changes only the light samples).
    runs = np.stack([S.rgb(_stochastic(sc, seed=s, samples=1)) for s in range(24)])
    mean = runs.mean(0)
    stderr = runs.std(0, ddof=1) / np.sqrt(len(runs))
    # The reference's own noise (256 points per emitter) is far below the stochastic one's.
    z = np.abs(mean - ref) / np.maximum(stderr, 1e-4 * ref.mean())
    assert np.mean(z < 3.0) > 0.97, np.mean(z < 3.0)
    assert abs(mean.mean() / ref.mean() - 1.0) < 0.01, (mean.mean(), ref.mean())
    assert addon.engine.LAST_STATS["integrator"] == "STOCHASTIC"


def test_error_falls_as_one_over_sqrt_samples(addon):
    sc = _mixed_scene((24, 18))
    # Errors of the light samples only: n seeds of one pixel-centre sample, averaged (antialiasing
    # would add the pixel footprint's own variation).
    ref = S.rgb(S.render_lightcuts(sc, 'REFERENCE', samples=1, reference_samples=512, adaptive_threshold=0.0))
    runs = [S.rgb(_stochastic(sc, samples=1, seed=s)) for s in range(32)]
    rmse = {n: np.sqrt(np.mean((np.mean(runs[:n], 0) - ref) ** 2)) for n in (2, 8, 32)}
    # x4 the samples: half the error (the reference's own noise is a floor far below).
    for a, b in ((2, 8), (8, 32)):
        assert 1.5 < rmse[a] / rmse[b] < 2.7, rmse


def _lambert_irradiance(x, verts):
    """Irradiance per unit radiance at the points x (n, 3) (normal +z) from a Lambertian
    polygon (Lambert's formula): E/L = 1/2 |sum_i angle_i (z . normalize((v_i - x) x (v_{i+1} - x)))|."""
    e = np.zeros(len(x))
    k = len(verts)
    for i in range(k):
        a, b = verts[i] - x, verts[(i + 1) % k] - x
        a /= np.linalg.norm(a, axis=1, keepdims=True)
        b /= np.linalg.norm(b, axis=1, keepdims=True)
        c = np.cross(a, b)
        s = np.linalg.norm(c, axis=1)
        e += np.arctan2(s, (a * b).sum(1)) * c[:, 2] / np.maximum(s, 1e-300)
    return 0.5 * np.abs(e)


def test_near_field_emissive_triangle_matches_lamberts_formula(addon):
    """An emissive triangle 1 mm over a white plane: every pixel against the closed form
    averaged over the pixel (a single point for the triangle would give a 1/d^2 spike)."""
    n, side, sub = 24, 1.6, 32
    sc = S.new_scene((n, n))
    white = S.diffuse_material("White", (1.0, 1.0, 1.0))
    S.add_plane(4.0, white)
    h = 1e-3
    tri = np.array([(-0.6, -0.5, h), (0.7, -0.4, h), (0.0, 0.6, h)])
    # Both sides emit (as in Cycles): the upper side lights nothing, the lower one the plane.
    S.add_mesh("Lamp", [tuple(v) for v in tri], [(0, 1, 2)], _emissive("Lamp", 2.0))
    sc.objects["Lamp"].visible_camera = False
    S.add_camera((0, 0, 2.0), (0, 0, 0), ortho_scale=side)
    img = S.rgb(_stochastic(sc, samples=64, seed=1)).mean(-1)
    # The expected pixel: radiance albedo/pi * L * E/L, averaged over a sub x sub grid in the
    # pixel (our pixels are box-filtered); row 0 of the image is the top.
    t = (np.arange(n * sub) + 0.5) / (n * sub) * side - side / 2
    gx, gy = np.meshgrid(t, -t)
    pts = np.column_stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)])
    fine = (2.0 / math.pi * _lambert_irradiance(pts, tri)).reshape(n * sub, n * sub)
    want = fine.reshape(n, sub, n, sub).mean((1, 3))
    # Inside the triangle's image every pixel is exact up to noise; on its edges the sub-pixel
    # noise of 64 samples over a partly covered pixel dominates, so they are judged together.
    inner = fine.reshape(n, sub, n, sub).min((1, 3)) > 0.9 * want.max()
    edge = (want > 0.02 * want.max()) & ~inner
    rel = np.abs(img[inner] - want[inner]) / want[inner]
    assert inner.sum() > 100 and np.median(rel) < 0.01 and rel.max() < 0.05, (np.median(rel), rel.max())
    assert abs(img[edge].sum() / want[edge].sum() - 1.0) < 0.02, img[edge].sum() / want[edge].sum()
    assert img.max() < 1.1 * want.max()  # no spike


def test_deterministic_per_seed_and_finite(addon):
    sc = _mixed_scene((16, 12))
    a = _stochastic(sc, samples=2, seed=3)
    b = _stochastic(sc, samples=2, seed=3)
    c = _stochastic(sc, samples=2, seed=4)
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)
        assert np.isfinite(a[name]).all(), name
    assert not np.array_equal(a["Combined"], c["Combined"])


def test_tiles_do_not_change_the_pixels(addon):
    """The random numbers are keyed by the pixel in the whole image: any tiling, same image."""
    sc = _mixed_scene((40, 30))
    a = _stochastic(sc, samples=2, tile_size=64)
    b = _stochastic(sc, samples=2, tile_size=8)
    np.testing.assert_array_equal(S.rgb(a), S.rgb(b))


CYCLES_CASES = {
    "point": dict(ltype='POINT', location=(0.5, -0.5, 2.0), energy=200.0),
    "sphere": dict(ltype='POINT', location=(0.5, -0.5, 2.0), energy=200.0, shadow_soft_size=0.3),
    "spot_sphere": dict(ltype='SPOT', location=(-0.5, -0.8, 2.5), energy=400.0, rotation=(0.3, 0, 0.2),
                        spot_size=math.radians(70), spot_blend=0.4, shadow_soft_size=0.2),
    "area_rectangle": dict(ltype='AREA', location=(0, 0, 2.0), energy=150.0, rotation=(0.3, 0, 0),
                           shape='RECTANGLE', size=1.2, size_y=0.5),
    "area_disk": dict(ltype='AREA', location=(0, 0, 1.2), energy=150.0, shape='DISK', size=1.5),
    "sun_angle": dict(ltype='SUN', location=(0, 0, 5), energy=3.0, rotation=(0.5, 0, 0.3), angle=math.radians(20)),
}


@pytest.mark.parametrize("name", sorted(CYCLES_CASES))
def test_each_emitter_kind_matches_cycles(empty_scene, name):
    """No point discretisation any more: the converged stochastic image equals Cycles' per pixel."""
    sc = S.plane_scene()
    S.add_light(**CYCLES_CASES[name])
    # 256 samples against 1024: the noise of both stays under 2.5% at the 95th percentile
    # (measured with a third, 4096-sample Cycles image), so a 4% bound sees a real error.
    ours = S.rgb(_stochastic(sc, samples=256, seed=0))
    ref = S.rgb(S.render_cycles(sc, samples=1024, box_filter=True))
    np.testing.assert_allclose(ours.mean((0, 1)), ref.mean((0, 1)), rtol=0.01)
    rel = np.abs(ours.mean(-1) - ref.mean(-1)) / np.maximum(ref.mean(-1), 0.05 * ref.mean())
    assert np.percentile(rel, 95) < 0.04, np.percentile(rel, 95)


def test_emissive_mesh_matches_cycles(empty_scene):
    sc = S.plane_scene()
    m = _emissive("Glow", 6.0, (1.0, 0.8, 0.5))
    bpy.ops.mesh.primitive_ico_sphere_add(radius=0.3, location=(0.6, -0.4, 0.9), subdivisions=2)
    bpy.context.active_object.data.materials.append(m)
    ours = S.rgb(_stochastic(sc, samples=64, seed=0))
    ref = S.rgb(S.render_cycles(sc, samples=512, box_filter=True))
    np.testing.assert_allclose(ours.mean((0, 1)), ref.mean((0, 1)), rtol=0.015)
    rel = np.abs(ours.mean(-1) - ref.mean(-1)) / np.maximum(ref.mean(-1), 0.05 * ref.mean())
    assert np.percentile(rel, 95) < 0.06, np.percentile(rel, 95)


def test_adaptive_sampling_spends_samples_where_the_error_is(addon):
    sc = _mixed_scene((32, 24))
    p = _stochastic(sc, samples=64, adaptive_threshold=0.05, adaptive_min_samples=4)
    n = p["LC Samples"][..., 0]
    err = p["LC Error"][..., 0]
    assert n.min() >= 4 and n.max() <= 64 and n.max() > n.min()
    # Pixels that stopped early are below the threshold; the rest used every sample.
    assert (err[n < 64] <= 0.05).all()
    st = addon.engine.LAST_STATS
    assert st["samples_per_pixel"] == 64


def test_world_map_with_negative_and_nan_values_is_light_only_where_positive(addon):
    # A Cycles bake holds tiny negatives (-9e-6 on hdri_objects); the core refuses negative
    # radiance, so the export must clamp them (and NaN) to no light, as median_cut does.
    from lightcuts_addon.export.emitters import world_emitters
    from lightcuts_addon.export.world import WorldExport
    env = np.full((8, 16, 3), 0.5, np.float32)
    env[0, 0] = -9e-6
    env[1, 1] = np.nan
    out = world_emitters(WorldExport(kind='MAP', env_map=env, name="W"))
    assert out.env.shape == env.shape and np.isfinite(out.env).all() and (out.env >= 0).all()
    assert (out.env[0, 0] == 0).all() and (out.env[1, 1] == 0).all() and (out.env[2:] == 0.5).all()
    from lightcuts_addon.errors import core_module
    assert len(out.core(core_module())) > 0  # the core takes it


def test_the_report_says_what_the_emitter_integrators_sample(addon):
    """Say what was simulated: the emitters themselves (one per light, one per emitting
    triangle side), not the point lights of the 2005 integrators."""
    sc = _mixed_scene((8, 6))
    _stochastic(sc, samples=1)
    st = addon.engine.LAST_STATS
    sim = st["simulated"]
    assert sim["point lights"] == "2 emitters, sampled per shading point"  # one with a radius: a sphere
    assert sim["spot lights"] == "1 emitter, sampled per shading point"
    assert sim["area lights"] == "1 emitter, sampled per shading point"
    assert sim["sun lights"] == "1 emitter, sampled per shading point"
    assert sim["emissive meshes"] == "2 emitting triangle sides from 1 material, sampled per shading point"
    assert sim["environment"].startswith("skipped")
    assert st["emitters"] == 7
    assert " over 7 emitters, " in sim["light trees"], sim["light trees"]


def test_neighbourhood_max_against_brute_force(addon):
    from lightcuts_addon.pipeline import neighbourhood_max
    rng = np.random.default_rng(5)
    for h, w in ((1, 1), (1, 7), (5, 1), (6, 9)):
        v = rng.random(h * w)
        got = neighbourhood_max(v, w).reshape(h, w)
        g = v.reshape(h, w)
        want = np.array([[g[max(0, y - 1):y + 2, max(0, x - 1):x + 2].max() for x in range(w)] for y in range(h)])
        np.testing.assert_array_equal(got, want)



def test_lc_error_brackets_the_error_against_converged_cycles(empty_scene, addon):
    """LC Error (twice the standard error over the mean: a 95% bound) bounds the measured
    error against converged Cycles on at least 90% of the pixels, and is not useless: its
    median within 8x the median measured error. (For Gaussian errors a 2-sigma bound is 3x the
    median error. The samples of a pixel are stratified, so their mean varies less than the
    variance of independent samples over n says, and LC Error errs on the safe side: 3.8x with
    the R3 sequence, 5.5x since the light samples are Owen-scrambled Sobol pairs, whose error
    falls faster than 1/sqrt(n). An estimate that knows the stratification, such as the
    difference between two halves of the samples that Cycles' adaptive sampling uses, would be
    tighter: not done.)"""
    from lightcuts_addon.pipeline import ERROR_FLOOR
    sc = S.plane_scene()
    S.add_light('AREA', (0.0, 0.0, 1.2), 150.0, shape='DISK', size=1.5)
    S.add_light('POINT', (0.8, -0.6, 1.5), 60.0, shadow_soft_size=0.3)
    p = _stochastic(sc, samples=32, seed=1)
    ours = p["Combined"][..., :3].sum(-1).astype(np.float64)
    est = p["LC Error"][..., 0].astype(np.float64)
    ref = S.rgb(S.render_cycles(sc, samples=4096, box_filter=True)).sum(-1).astype(np.float64)
    lit = ref > 0.05 * ref.mean()
    err = np.abs(ours - ref) / np.maximum(np.abs(ref), ERROR_FLOOR)
    covered = (err <= est)[lit].mean()
    print(f"LC Error >= measured error on {100 * covered:.1f}% of the lit pixels; median LC Error "
          f"{np.median(est[lit]):.4f}, median measured {np.median(err[lit]):.4f}")
    assert covered >= 0.9
    assert np.median(est[lit]) <= 8.0 * np.median(err[lit])


def test_adaptive_sampling_keeps_every_pass(addon):
    """The adaptive path (Accumulator) gives the passes the uniform path gives: alpha with a
    transparent film, depth, normal, diffuse colour and object index of the same pixels."""
    sc = _mixed_scene((24, 18))
    sc.render.film_transparent = True
    sc.camera.data.ortho_scale = 14.0  # the 10 m plane's edges and the empty film around it in view
    S.add_box("Big", (2.5, 2.5, 1.0), (-2.5, 1.5, 0.5), S.diffuse_material("Grey", (0.5, 0.5, 0.5)))
    vl = sc.view_layers[0]
    vl.use_pass_z = vl.use_pass_normal = vl.use_pass_diffuse_color = vl.use_pass_object_index = True
    for i, ob in enumerate(o for o in sc.objects if o.type == 'MESH'):
        ob.pass_index = i + 1
    uni = _stochastic(sc, samples=32)
    ada = _stochastic(sc, samples=32, adaptive_threshold=0.05, adaptive_min_samples=8)
    assert ada["LC Samples"].min() == 8 and ada["LC Samples"].max() == 32
    np.testing.assert_allclose(ada["Combined"][..., 3].mean(), uni["Combined"][..., 3].mean(), atol=0.01)
    inner = (uni["Combined"][..., 3] == 1) & (ada["Combined"][..., 3] == 1)  # pixels wholly on geometry
    assert inner.mean() > 0.3 and (uni["Combined"][..., 3] == 0).any()
    # The two place their samples differently in a pixel (R2 sequence, jittered strata): where a
    # pixel straddles the box's edge its nearest depth or mean normal may differ; allow 3% of them.
    for name, tol in (("Depth", 0.05), ("Normal", 0.05), ("DiffCol", 0.02)):
        key = next(k for k in uni if k.startswith(name))
        off = (np.abs(ada[key] - uni[key]) > tol).any(-1)[inner] if ada[key].ndim == 3 else \
            (np.abs(ada[key] - uni[key]) > tol)[inner]
        assert off.mean() < 0.03, (name, off.mean())
    key = next(k for k in uni if k in ("IndexOB", "Object Index"))  # Blender 5 names it "Object Index"
    assert len(np.unique(uni[key][inner])) >= 2  # the plane and the box
    assert (ada[key][inner] == uni[key][inner]).mean() > 0.95


def test_each_sample_cut_is_looser_by_the_square_root_of_the_samples(addon):
    """The mean of n unbiased samples whose cuts are within e x sqrt(n) is within about e:
    the per-sample ratio follows the samples every pixel gets (measured on many_lights, 16
    samples: 8.8 s at 4.1% against 16.6 s at 3.4% with 2% cuts, a third less error^2 x time)."""
    from lightcuts_addon.settings import Settings
    s = Settings(error_ratio=0.02, samples=16, adaptive_threshold=0.0)
    assert s.sample_error_ratio == pytest.approx(0.08)
    assert Settings(error_ratio=0.02, samples=1, adaptive_threshold=0.0).sample_error_ratio == pytest.approx(0.02)
    # Adaptive sampling: the samples every pixel gets first.
    a = Settings(error_ratio=0.02, samples=128, adaptive_threshold=0.05, adaptive_min_samples=16)
    assert a.sample_error_ratio == pytest.approx(0.08)
    assert Settings(error_ratio=0.2, samples=1024, adaptive_threshold=0.0).sample_error_ratio == \
        Settings.MAX_SAMPLE_ERROR_RATIO


def test_the_visible_world_against_cycles(empty_scene):
    """The background seen by the camera (Blender's forest.exr, no geometry, about one texel per pixel): the
    world is baked at the image's own width with point-sampled pixels, so the map holds the image's texels and
    the background interpolates them bilinearly as Cycles does. Measured at 64 samples: 1.98% relative RMSE
    per pixel against 1.99% of the two renders' noise, so 0.0% beyond it, means within 0.1% (with box-filtered
    map pixels, BAKE_FORMAT 3, it was 9.3% beyond the noise: a blur)."""
    import pathlib
    sc = S.new_scene((64, 48))
    S.add_camera((0.0, 0.0, 1.0), (0.0, 5.0, 1.6), lens=32.0)
    nt = sc.world.node_tree
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = bpy.data.images.load(str(pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights"
                                         / "world" / "forest.exr"))
    nt.links.new(env.outputs['Color'], nt.nodes["Background"].inputs['Color'])
    nt.nodes["Background"].inputs['Strength'].default_value = 1.0
    o0, o1 = (S.rgb(_stochastic(sc, samples=64, seed=s)).mean(-1) for s in (0, 1))
    r0, r1 = (S.rgb(S.render_cycles(sc, samples=64, seed=s, box_filter=True)).mean(-1) for s in (0, 1))
    ours, ref = 0.5 * (o0 + o1), 0.5 * (r0 + r1)
    noise = (np.mean((o0 - o1) ** 2) + np.mean((r0 - r1) ** 2)) / 4.0
    err = np.sqrt(max(0.0, np.mean((ours - ref) ** 2) - noise)) / ref.mean()
    raw = np.sqrt(np.mean((ours - ref) ** 2)) / ref.mean()
    print(f"visible world: relative RMSE {raw:.4f} raw, noise {np.sqrt(noise) / ref.mean():.4f}, "
          f"beyond noise {err:.4f}; mean ratio {ours.mean() / ref.mean():.4f}")
    np.testing.assert_allclose(ours.mean(), ref.mean(), rtol=0.01)
    assert err < 0.01


@pytest.mark.parametrize("shape", ["faceted_sphere", "tilted_cube"])
def test_an_emissive_surface_does_not_light_itself(empty_scene, addon, shape):
    """A shading point on an emissive triangle, rounded a hair onto its emitting side, saw its
    own triangle fill half its sky at distance zero (no shadow ray can stop that): emissive
    surfaces that also reflect came out 11-13% too bright seen at an angle (found by `make
    validate` on the glowing UFO: DEFAULT 15% over Cycles on its lamps). Convex, lit only by
    itself: every pixel is its emission, as Cycles renders it."""
    sc = S.new_scene((16, 16))
    mat = bpy.data.materials.new("Glow")
    p = S.blender_env.compat.ensure_shader_tree(mat).nodes["Principled BSDF"]
    p.inputs["Base Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    p.inputs["Roughness"].default_value = 1.0
    S.blender_env.compat.node_input(p, 'Emission Color').default_value = (1.0, 1.0, 1.0, 1.0)
    p.inputs["Emission Strength"].default_value = 1.0
    if shape == "faceted_sphere":
        bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, segments=16, ring_count=8)
    else:
        bpy.ops.mesh.primitive_cube_add(size=1.5, rotation=(0.5, 0.6, 0.0))
    bpy.context.object.data.materials.append(mat)
    S.add_camera((0, 0, 5), (0, 0, 0), lens=100)
    centre = (slice(5, 11), slice(5, 11))
    cycles = S.rgb(S.render_cycles(sc, samples=16))[centre]
    assert np.abs(cycles - 1.0).max() < 1e-3  # Cycles: the emission alone
    ref = S.rgb(S.render_lightcuts(sc, 'REFERENCE', reference_samples=16))[centre]
    sto = S.rgb(_stochastic(sc, samples=4))[centre]
    print(f"{shape}: REFERENCE {ref.mean():.4f}, STOCHASTIC {sto.mean():.4f}")
    # Before 2026-12-25: REFERENCE 1.13 (sphere), 1.12 (cube).
    assert np.abs(ref - 1.0).max() < 1e-3 and np.abs(sto - 1.0).max() < 1e-3
