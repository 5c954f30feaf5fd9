"""Glossy materials through the whole engine against Cycles: a glossy sphere on a
metallic plane under an area light and under an HDRI, roughness 0.1, 0.3, 0.7.

Stated tolerances: image mean within 3%; mean of the highlight region (pixels above half
Cycles' maximum) within 6% (area-light points are discrete; at roughness 0.1 a highlight
is made of a few hundred of them)."""
import pathlib

import bpy
import numpy as np
import pytest
import scenes as S

WORLDS = pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" / "world"


principled = S.principled_material


def glossy_scene(roughness, res=(48, 36)):
    sc = S.new_scene(res)
    S.add_plane(6.0, principled("Metal", (0.9, 0.6, 0.3), 1.0, roughness))
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.6, location=(0, 0.3, 0.6), segments=48, ring_count=24)
    bpy.ops.object.shade_smooth()
    bpy.context.object.data.materials.append(principled("Glossy", (0.2, 0.3, 0.8), 0.0, roughness))
    S.add_camera((0.0, -3.5, 2.2), (0.0, 0.3, 0.4), lens=35.0)
    return sc


def check(sc, samples, **settings):
    ours = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', **settings))
    ref = S.rgb(S.render_cycles(sc, samples=samples))
    assert np.isfinite(ours).all()
    np.testing.assert_allclose(ours.mean(), ref.mean(), rtol=0.03)
    hl = ref.mean(-1) > 0.5 * ref.mean(-1).max()
    print(f"mean ratio {ours.mean() / ref.mean():.4f}, highlight ratio {ours[hl].mean() / ref[hl].mean():.4f} "
          f"over {hl.sum()} pixels")
    assert hl.sum() >= 3
    np.testing.assert_allclose(ours[hl].mean(), ref[hl].mean(), rtol=0.06)


@pytest.mark.parametrize("roughness", [0.1, 0.3, 0.7])
def test_glossy_sphere_and_metal_plane_under_an_area_light(empty_scene, roughness):
    sc = glossy_scene(roughness)
    S.add_light('AREA', (0.8, -0.5, 2.2), 120.0, rotation=(0.3, 0.3, 0), shape='SQUARE', size=0.6)
    check(sc, 512, area_light_samples=4096 if roughness < 0.2 else 1024)


@pytest.mark.parametrize("roughness", [0.1, 0.3, 0.7])
def test_glossy_sphere_and_metal_plane_under_an_hdri(empty_scene, roughness):
    sc = glossy_scene(roughness)
    nt = sc.world.node_tree
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = bpy.data.images.load(str(WORLDS / "courtyard.exr"))
    nt.links.new(env.outputs['Color'], nt.nodes["Background"].inputs['Color'])
    nt.nodes["Background"].inputs['Strength'].default_value = 1.0
    check(sc, 256, environment_lights=4096)
