"""Export from the evaluated depsgraph: modifiers, instances, visibility; robust shadow rays."""

import sys

import bpy
import numpy as np
import pytest
import scenes as S


def test_modifiers_and_collection_instances_are_rendered(empty_scene, addon):
    sc = S.new_scene((32, 32))
    white = S.diffuse_material("W", (0.7, 0.7, 0.7))
    S.add_plane(10.0, white)
    cube = S.add_box("Cube", (0.4, 0.4, 0.4), (0, 0, 0.2), white)
    arr = cube.modifiers.new("Array", 'ARRAY')
    arr.count = 3
    arr.relative_offset_displace = (1.5, 0, 0)
    coll = bpy.data.collections.new("Props")
    prop = S.add_box("Prop", (0.3, 0.3, 0.3), (0, 0, 0.15), white)
    sc.collection.objects.unlink(prop)
    coll.objects.link(prop)
    for k in range(2):
        inst = bpy.data.objects.new(f"Inst{k}", None)
        inst.instance_type = 'COLLECTION'
        inst.instance_collection = coll
        inst.location = (-1.0 - k, 1.0, 0)
        sc.collection.objects.link(inst)
    S.add_camera((0, -4, 4), (0, 0, 0))
    S.add_light('SUN', (0, 0, 3), 2.0, rotation=(0.3, 0, 0))
    S.render_lightcuts(sc, 'POINTS_REFERENCE')
    # Plane 2 triangles, array of 3 cubes 36, two instances of the prop 24; the prop's own
    # collection is not in the scene.
    assert addon.engine.LAST_STATS["triangles"] == 2 + 36 + 24


def test_smooth_and_flat_normals_follow_blender(empty_scene):
    sc = S.new_scene((24, 24))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=1.0, location=(0, 0, 0), segments=16, ring_count=8)
    sphere = bpy.context.object
    sphere.data.materials.append(S.diffuse_material("W", (0.5, 0.5, 0.5)))
    S.add_camera((0, 0, 5), (0, 0, 0), ortho_scale=2.5)
    S.add_light('SUN', (0, 0, 3), 1.0, angle=0.0)
    sc.view_layers[0].use_pass_normal = True
    flat = S.render_lightcuts(sc, 'POINTS_REFERENCE')["Normal"]
    bpy.ops.object.shade_smooth()
    smooth = S.render_lightcuts(sc, 'POINTS_REFERENCE')["Normal"]
    hit = np.linalg.norm(flat, axis=-1) > 0.5
    # Flat shading: few distinct normals (one per face); smooth: nearly as many as pixels.
    n_flat = len(np.unique(np.round(flat[hit], 4), axis=0))
    n_smooth = len(np.unique(np.round(smooth[hit], 4), axis=0))
    assert n_flat < 0.35 * hit.sum() < n_smooth
    # Smooth normals on a sphere seen from above: close to the true sphere normal.
    assert np.percentile(np.abs(np.linalg.norm(smooth[hit], axis=-1) - 1), 99) < 1e-3


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e3])
def test_thin_wall_does_not_leak_and_lit_plane_has_no_acne(empty_scene, scale):
    """A wall 1/1000 of the scene thick between a point light and half of the plane."""
    sc = S.new_scene((32, 32))
    grey = S.diffuse_material("G", (0.5, 0.5, 0.5))
    s = scale
    S.add_plane(4.0 * s, grey)
    S.add_box("Wall", (0.001 * s, 4.0 * s, 2.0 * s), (0, 0, 1.0 * s), grey)
    S.add_camera((0, 0, 6 * s), (0, 0, 0), ortho_scale=3.8 * s)
    sc.camera.data.clip_start = 0.01 * s
    sc.camera.data.clip_end = 100 * s
    S.add_light('POINT', (-0.8 * s, 0, 0.5 * s), 100.0 * s * s, shadow_soft_size=0.0)
    img = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))[..., 0]
    left, right = img[:, :15], img[:, 17:]  # columns left and right of the wall
    assert np.all(right == 0.0), "light leaked through the wall"
    # The lit side is smooth (inverse square law): no pixel darker than its neighbours by acne.
    ratio = left[:, 1:] / left[:, :-1]
    assert left.min() > 0 and np.all(np.abs(np.log(ratio)) < 0.5)


def test_point_lights_read_fast_are_the_full_path_bit_for_bit(empty_scene, addon, monkeypatch):
    """`blender_lights` reads point and spot lights without a radius by attribute only (the
    viewport's first sync of 10,000 lights); every value must be the full path's, and every
    light the fast path cannot vouch for (non-finite transform, zero-scaled spot) must get the
    full path's verdict."""
    emitters = sys.modules[addon.__name__ + ".export.emitters"]
    rng = np.random.default_rng(3)
    for k in range(40):
        kind = 'SPOT' if k % 3 else 'POINT'
        extra = {}
        if kind == 'SPOT':
            extra = dict(spot_size=float(rng.uniform(0.3, 2.5)), spot_blend=float(rng.uniform(0, 1)))
        ob = S.add_light(kind, tuple(rng.uniform(-5, 5, 3)), float(rng.uniform(0.0, 2000.0)),
                         rotation=tuple(rng.uniform(-3, 3, 3)), color=tuple(rng.uniform(0, 1, 3)),
                         shadow_soft_size=0.0, **extra)
        ob.data.use_shadow = bool(k % 4)
        ob.scale = tuple(rng.uniform(0.1, 3.0, 3))
        if k % 5 == 0:
            ob.data.use_temperature, ob.data.temperature = True, float(rng.uniform(1500, 12000))
        if k % 7 == 0 and hasattr(ob.data, "exposure"):
            ob.data.exposure = float(rng.uniform(-3, 3))
    S.add_light('POINT', (0, 0, 1), 100.0, rotation=(float('nan'), 0, 0), shadow_soft_size=0.0)
    flat = S.add_light('SPOT', (0, 0, 1), 100.0, shadow_soft_size=0.0)
    flat.scale = (1, 1, 0)
    S.add_light('POINT', (0, 0, 1), 1e38, color=(1e38, 1, 1), shadow_soft_size=0.0)  # sums overflow: full path
    dg = bpy.context.evaluated_depsgraph_get()
    fast = emitters.blender_lights(dg)
    monkeypatch.setattr(emitters, "_add_point", lambda *a: False)
    full = emitters.blender_lights(dg)
    assert len(fast) == len(full) == 41  # the NaN point and the flat spot skipped by both
    for name in ("shape", "position", "normal", "radiance", "p", "scalar", "spot_cos_half", "spot_smooth_inv",
                 "cast_shadow", "contact", "source"):
        a, b = getattr(fast, name), getattr(full, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert fast.source_names == full.source_names and fast.counts == full.counts
    assert fast.warnings == full.warnings and len(full.warnings) == 3  # NaN, flat, saturated
