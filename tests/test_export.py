"""Export from the evaluated depsgraph: modifiers, instances, visibility; robust shadow rays."""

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
