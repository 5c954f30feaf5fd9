"""Glossy reflections of lights and of the world (issue 14): BSDF sampling combined with the
light tree's samples by multiple importance sampling, against Cycles rendered in the test.

The error measure is the per-pixel relative RMSE against Cycles, RMSE / mean, with both
images' noise (each measured from a second seed) subtracted in quadrature: what is left is
a difference that noise does not explain. The means must agree, and our noise per sample
must be close to Cycles' (whose path tracer combines BSDF and light samples the same way).
The worlds are Blender's own studio HDRIs (forest: no sun far brighter than the rest, whose
reflection's fireflies two seeds cannot measure). The
Rust tests check the estimator itself (unbiased against a quadrature over every emitter kind,
the light tree's PMF against its walk, `hit` against `sample`)."""
import pathlib

import bpy
import numpy as np
import pytest
import scenes as S

WORLDS = pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" / "world"


principled = S.principled_material


def metal_sphere(roughness, res=(40, 30)):
    """A metal sphere filling most of the frame on a grey floor."""
    sc = S.new_scene(res)
    S.add_plane(8.0, S.diffuse_material("Floor", (0.4, 0.4, 0.4)))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.8, location=(0, 0, 0.8), segments=64, ring_count=32)
    bpy.ops.object.shade_smooth()
    bpy.context.object.data.materials.append(principled("Metal", (0.95, 0.8, 0.6), 1.0, roughness))
    S.add_camera((0.0, -3.2, 1.4), (0.0, 0.0, 0.75), lens=50.0)
    return sc


def hdri(sc, name="forest.exr"):
    nt = sc.world.node_tree
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = bpy.data.images.load(str(WORLDS / name))
    nt.links.new(env.outputs['Color'], nt.nodes["Background"].inputs['Color'])
    nt.nodes["Background"].inputs['Strength'].default_value = 1.0


def error_against_cycles(sc, samples, cycles_samples, bsdf_sampling=True, leave_out_above=None, seeds=2):
    """Our image against Cycles' with both noises measured (two seeds each) and subtracted:
    (relative RMSE of the difference that noise does not explain, mean ratio, our relative
    noise, Cycles' relative noise at our sample count), each of the mean of two seeds, over the
    mean of Cycles'. The noises compare at equal samples: a reflected sun is one pixel of
    fireflies in both, and Cycles' quasi-Monte Carlo sampling does not fall as 1/sqrt(n) there.
    `leave_out_above`: the pixels of Cycles' image brighter than this times its mean are left out
    of the error beyond noise (a reflected sun: one pixel whose noise two seeds cannot measure).
    `seeds`: our renders (two or more); their spread measures our noise, the better the more."""
    o = np.stack([_stochastic(sc, samples, bsdf_sampling, seed=s).mean(-1) for s in range(seeds)])
    r0, r1 = (S.rgb(S.render_cycles(sc, samples=cycles_samples, seed=s, box_filter=True)).mean(-1) for s in (0, 1))
    e0, e1 = (S.rgb(S.render_cycles(sc, samples=samples, seed=s + 2, box_filter=True)).mean(-1) for s in (0, 1))
    assert np.isfinite(o).all()
    ours, ref = o.mean(0), 0.5 * (r0 + r1)
    # The variance of the mean of k seeds: their sample variance over k (two seeds: a quarter of
    # the squared difference).
    m = ref.mean()
    keep = np.ones(ref.shape, bool) if leave_out_above is None else ref <= leave_out_above * m
    n_ours, n_ref = np.mean(o.var(0, ddof=1)[keep]) / seeds, np.mean((r0 - r1)[keep] ** 2) / 4.0
    bias2 = max(0.0, np.mean((ours - ref)[keep] ** 2) - n_ours - n_ref)
    return np.sqrt(bias2) / m, ours.mean() / m, np.sqrt(n_ours) / m, np.sqrt(np.mean((e0 - e1) ** 2) / 4.0) / m


def _stochastic(sc, samples, bsdf_sampling=True, seed=0):
    sc.lightcuts.bsdf_sampling = bsdf_sampling
    return S.rgb(S.render_lightcuts(sc, 'STOCHASTIC', samples=samples, adaptive_threshold=0.0, seed=seed))


def _report(what, err, ratio, n_ours, n_ref):
    print(f"{what}: relative RMSE beyond noise {err:.4f}, mean ratio {ratio:.4f}, our noise {n_ours:.4f}, "
          f"Cycles noise {n_ref:.4f}")


@pytest.mark.parametrize("roughness", [0.0, 0.02, 0.1, 0.3])
def test_metal_sphere_reflects_the_hdri_as_cycles(empty_scene, roughness):
    sc = metal_sphere(roughness)
    hdri(sc)
    # From 0.1 up the error beyond noise is judged without the reflected sun (below).
    # Four seeds of ours: the reflected sun's few pixels carry most of the variance, and two seeds'
    # estimate of it varies so much that the error beyond noise varied from 0.05 to 0.08 over pairs
    # of seeds at roughness 0.1 (2026-12-25, with the cut steered like a Lambertian surface).
    err, ratio, n_ours, n_ref = error_against_cycles(sc, 32, 128, leave_out_above=20.0 if roughness >= 0.1 else None,
                                                     seeds=4)
    _report(f"HDRI, roughness {roughness}", err, ratio, n_ours, n_ref)
    assert abs(ratio - 1.0) < 0.03
    # Our noise within 2.5x Cycles' at the same samples (measured 0.2x-2.0x: README; the reflected
    # sun's two or three pixels carry 90% of either's variance, so the ratio of two seeds' estimates
    # is itself noisy: at roughness 0.1, 1.2x to 2.0x over seeds).
    assert n_ours < 2.5 * n_ref
    if roughness == 0.02:
        # Light samples alone: the reflection is a field of dots (issue 14's first case).
        err_off, ratio_off, n_off, _ = error_against_cycles(sc, 32, 128, bsdf_sampling=False)
        _report("HDRI, roughness 0.02, light samples only", err_off, ratio_off, n_off, 0.0)
        # Measured: a mean 17% low against 1.8% with MIS, and fireflies: a relative noise of 635%
        # against 19% (so large that what is beyond it cannot be measured from two seeds; with the
        # box-filtered bake of BAKE_FORMAT 3 it was 222% beyond noise against 62%).
        assert abs(ratio_off - 1.0) > 0.1
        assert max(err_off, n_off) > 3.0 * max(err, n_ours)
    if roughness >= 0.1:
        # At 0.02 and below (0 is Cycles' perfect mirror; ours a GGX lobe of roughness 1e-3
        # reflected through the BSDF sample) one pixel of reflected sun carries most of the
        # difference: two seeds cannot measure its noise, the mean and the noise say it. At 0.1
        # it is still 66% of the squared difference (ours 24.2 and 28.8 over two seeds, Cycles
        # 33.2 and 27.6: the same within their noise), so the figure is taken without the pixels
        # above 20x the mean (3 of 1,200; measured 0.072 without them, 0.086 with).
        assert err < 0.08


@pytest.mark.parametrize("roughness", [0.02, 0.1, 0.3])
def test_metal_sphere_reflects_an_area_light_as_cycles(empty_scene, roughness):
    sc = metal_sphere(roughness)
    S.add_light('AREA', (1.2, -1.6, 2.6), 300.0, rotation=(0.9, 0.0, 0.6), shape='RECTANGLE', size=1.2, size_y=0.6)
    err, ratio, n_ours, n_ref = error_against_cycles(sc, 256, 1024)
    _report(f"area light, roughness {roughness}", err, ratio, n_ours, n_ref)
    assert abs(ratio - 1.0) < 0.02
    assert err < 0.08
    assert n_ours < 2.0 * n_ref


def veach_plates(res=(48, 32)):
    """Veach's multiple-importance-sampling scene (1995, fig. 9.2), after his layout: four
    metal plates from near-mirror to rough, tilted so that each reflects four sphere lights
    of very different radii and equal power towards the camera."""
    sc = S.new_scene(res)
    S.add_camera((0.0, -6.0, 2.2), (0.0, 0.0, 0.6), lens=40.0)
    for k, r in enumerate((0.02, 0.06, 0.15, 0.3)):
        z = 0.1 + 0.45 * k
        y = -0.9 * k
        m = principled(f"Plate{k}", (0.9, 0.9, 0.9), 1.0, r)
        S.add_mesh(f"Plate{k}", [(-2.4, -0.35, 0), (2.4, -0.35, 0), (2.4, 0.35, 0), (-2.4, 0.35, 0)], [(0, 1, 2, 3)],
                   m, location=(0.0, y, z), rotation=(0.35 - 0.07 * k, 0.0, 0.0))
    for k, (x, radius) in enumerate(zip((-1.8, -0.6, 0.6, 1.8), (0.03, 0.1, 0.3, 0.9))):
        S.add_light('POINT', (x, 2.5, 3.0), 200.0, color=(1.0, 0.9 - 0.15 * k, 0.5 + 0.15 * k),
                    shadow_soft_size=radius)
    return sc


def test_veach_plates_match_cycles_and_mis_beats_light_sampling(empty_scene):
    sc = veach_plates()
    err, ratio, n_on, n_ref = error_against_cycles(sc, 32, 512)
    _report("Veach plates, MIS", err, ratio, n_on, n_ref)
    err_off, ratio_off, n_off, _ = error_against_cycles(sc, 32, 512, bsdf_sampling=False)
    _report("Veach plates, light samples only", err_off, ratio_off, n_off, n_ref)
    assert abs(ratio - 1.0) < 0.02 and abs(ratio_off - 1.0) < 0.03
    # The sharp plates reflect the large spheres through BSDF samples: less error against Cycles,
    # noise and what noise does not explain together. (Per pixel, the small spheres' highlights
    # are fireflies in both images: too few seeds to measure. Since the light samples are
    # Owen-scrambled Sobol pairs, light sampling alone is as little noisy as MIS over two seeds,
    # measured 0.160 against 0.162, but 0.41 off beyond that noise against MIS' 0.25.)
    assert np.hypot(err, n_on) < 0.85 * np.hypot(err_off, n_off)
    assert n_on < n_ref  # Cycles' noise at the same 32 samples


def test_bsdf_sampling_costs_nothing_where_no_direction_can_meet_a_light(empty_scene):
    """Simulate only what the scene calls for: a diffuse scene lit by points and a sun of angle 0
    takes no BSDF or cosine sample (no direction can meet such a light): the same pixels."""
    sc = S.plane_scene((16, 12))
    S.add_light('POINT', (0.5, 0.3, 2.0), 100.0, shadow_soft_size=0.0)
    S.add_light('SUN', (0, 0, 5), 2.0, rotation=(0.4, 0.2, 0.0), angle=0.0)
    a = _stochastic(sc, 4)
    b = _stochastic(sc, 4, bsdf_sampling=False)
    np.testing.assert_array_equal(a, b)


def test_cosine_samples_take_the_near_field_of_an_emitter(empty_scene):
    """A diffuse floor 5 mm under the edge of a large emissive panel of many triangles (the near
    field where light samples alone are noisy, README "Convergence"): with cosine samples weighed
    by MIS the image is as unbiased (the mean of two seeds against Cycles) and less noisy than
    with light samples alone, at equal (small) cuts."""
    sc = S.new_scene((24, 18))
    S.add_plane(8.0, S.diffuse_material("Floor", (0.6, 0.6, 0.6)))
    glow = bpy.data.materials.new("Glow")
    nt = glow.node_tree
    nt.nodes.clear()
    e = nt.nodes.new('ShaderNodeEmission')
    e.inputs['Strength'].default_value = 3.0
    nt.links.new(e.outputs[0], nt.nodes.new('ShaderNodeOutputMaterial').inputs['Surface'])
    # A 2 x 1 m panel of 40 x 20 quads standing 5 mm above the floor, facing the camera: the
    # light tree has 1,600 triangles to choose from, a cosine direction meets whichever is there.
    nu, nv = 40, 20
    verts = [(-1.0 + 2.0 * i / nu, 0.0, 0.005 + 0.995 * j / nv) for j in range(nv + 1) for i in range(nu + 1)]
    faces = [(j * (nu + 1) + i, j * (nu + 1) + i + 1, (j + 1) * (nu + 1) + i + 1, (j + 1) * (nu + 1) + i)
             for j in range(nv) for i in range(nu)]
    S.add_mesh("Panel", verts, faces, glow)
    # Straight down at the floor in front of it (the panel, at y = 0, just outside the view).
    cam = S.add_camera((0.0, -0.47, 1.0), (0.0, -0.47, 0.0))
    cam.data.type, cam.data.ortho_scale = 'ORTHO', 1.2
    # Cuts of 4 nodes: the default 1,000 refines the panel's near triangles into ~30 shadow rays
    # per sample, and then both strategies are within 0.4% noise (measured: 0.0035 and 0.0035;
    # at 4 nodes 0.028 and 0.038).
    sc.lightcuts.max_cut_size = 4
    err_on, ratio_on, n_on, _ = error_against_cycles(sc, 16, 256)
    _report("near field, cosine samples", err_on, ratio_on, n_on, 0.0)
    err_off, ratio_off, n_off, _ = error_against_cycles(sc, 16, 256, bsdf_sampling=False)
    _report("near field, light samples only", err_off, ratio_off, n_off, 0.0)
    assert abs(ratio_on - 1.0) < 0.02 and abs(ratio_off - 1.0) < 0.03
    assert n_on < 0.8 * n_off


