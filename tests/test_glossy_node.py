"""The Glossy BSDF node of the running Blender through the installed add-on, against Cycles.

Since Blender 4.0 `nodes.new('ShaderNodeBsdfGlossy')` returns a `ShaderNodeBsdfAnisotropic`; a
glossy sphere that rendered as grey diffuse (the node not recognised) is 3x too dark in its
highlight and has the wrong colour, far outside these tolerances: image mean within 3%,
highlight (pixels above half Cycles' maximum) within 6%, as tests/test_glossy_render.py."""
import bpy
import numpy as np
import pytest
import scenes as S


def glossy_material(name, rgb, roughness, distribution=None, anisotropy=0.0):
    m = bpy.data.materials.new(name)
    nt = S.blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    g = nt.nodes.new('ShaderNodeBsdfGlossy')
    g.inputs['Color'].default_value = (*rgb, 1.0)
    g.inputs['Roughness'].default_value = roughness
    if distribution is not None:
        g.distribution = distribution
    if 'Anisotropy' in g.inputs:
        g.inputs['Anisotropy'].default_value = anisotropy
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(g.outputs[0], out.inputs['Surface'])
    return m


def sphere_scene(make_material, res=(48, 36)):
    """`make_material()` after the new scene exists (a new scene frees the old file's data)."""
    sc = S.new_scene(res)
    mat = make_material()
    S.add_plane(6.0, S.diffuse_material("Floor", (0.0, 0.0, 0.0)))  # black: the image is the sphere
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.6, location=(0, 0.3, 0.6), segments=48, ring_count=24)
    bpy.ops.object.shade_smooth()
    bpy.context.object.data.materials.append(mat)
    S.add_camera((0.0, -3.5, 2.2), (0.0, 0.3, 0.4), lens=35.0)
    S.add_light('AREA', (0.8, -0.5, 2.2), 120.0, rotation=(0.3, 0.3, 0), shape='SQUARE', size=0.6)
    return sc


@pytest.mark.parametrize("distribution,roughness", [(None, 0.3), ('GGX', 0.5)])
def test_glossy_node_renders_glossy_as_cycles(empty_scene, addon, distribution, roughness):
    sc = sphere_scene(lambda: glossy_material("Glossy", (0.9, 0.5, 0.2), roughness, distribution))
    node = next(n for n in bpy.data.materials["Glossy"].node_tree.nodes if n.type == 'BSDF_GLOSSY')
    print(f"Blender {bpy.app.version_string}: the Glossy node is {node.bl_idname}")
    ours = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', area_light_samples=1024))
    stats = addon.engine.LAST_STATS
    assert not any("Glossy" in w for w in stats["warnings"]), stats["warnings"]
    ref = S.rgb(S.render_cycles(sc, samples=512))
    hl = ref.mean(-1) > 0.5 * ref.mean(-1).max()
    print(f"mean ratio {ours.mean() / ref.mean():.4f}, highlight ratio {ours[hl].mean() / ref[hl].mean():.4f} "
          f"over {hl.sum()} pixels")
    assert hl.sum() >= 3
    np.testing.assert_allclose(ours.mean(), ref.mean(), rtol=0.03)
    np.testing.assert_allclose(ours[hl].mean(0), ref[hl].mean(0), rtol=0.06)


def test_glossy_anisotropy_is_named(empty_scene, addon):
    sc = sphere_scene(lambda: glossy_material("Brushed", (0.8, 0.8, 0.8), 0.3, anisotropy=0.6))
    S.render_lightcuts(sc, 'LIGHTCUTS', area_light_samples=16)
    warnings = addon.engine.LAST_STATS["warnings"]
    assert "material 'Brushed': glossy anisotropy is approximated as isotropic GGX" in warnings, warnings
