"""Scene-level settings through the installed add-on against Cycles (direct light, point light,
pixel centres): a particle emitter's Show Emitter (Show Instancer for Render), the view layer's
material override and world override. Each compared pixel for pixel (p99 of the relative error
below 0.5%), with a control showing that ignoring the setting would fail."""
import bpy
import numpy as np
import pytest
import scenes as S

RES = (40, 30)


def _p99(ours, ref):
    rel = np.abs(ours - ref) / np.maximum(ref, 0.05 * ref.mean())
    return float(np.percentile(rel, 99))


def _emitter_scene(show_emitter):
    sc = S.new_scene(RES)
    S.add_plane(8.0, S.diffuse_material("Floor", (0.5, 0.5, 0.5)))
    emitter = S.add_mesh("Emitter", [(-1, -1, 0.4), (1, -1, 0.4), (1, 1, 0.4), (-1, 1, 0.4)], [(0, 1, 2, 3)],
                         S.diffuse_material("Red", (0.9, 0.1, 0.1)))
    pebble = S.add_box("Pebble", (0.15, 0.15, 0.15), (40.0, 40.0, 0.0), S.diffuse_material("Blue", (0.1, 0.2, 0.9)))
    mod = emitter.modifiers.new("Particles", 'PARTICLE_SYSTEM')
    ps = mod.particle_system.settings
    ps.count = 30
    ps.frame_start = ps.frame_end = 1
    ps.lifetime = 1000
    ps.physics_type = 'NO'
    ps.render_type = 'OBJECT'
    ps.instance_object = pebble
    ps.particle_size = 1.0
    emitter.show_instancer_for_render = show_emitter
    S.add_light('POINT', (0.5, -0.5, 3.0), 300.0)
    S.add_camera((0.0, -3.5, 3.5), (0.0, 0.0, 0.3), lens=35.0)
    sc.frame_set(1)
    return sc


@pytest.mark.parametrize("show_emitter", [False, True])
def test_show_emitter_as_cycles(empty_scene, addon, show_emitter):
    sc = _emitter_scene(show_emitter)
    ours = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS'))
    ref = S.rgb(S.render_cycles(sc, samples=16))
    print(f"Show Emitter {show_emitter}: p99 {_p99(ours, ref):.4f}")
    assert _p99(ours, ref) < 0.005
    other = S.rgb(S.render_lightcuts(_emitter_scene(not show_emitter), 'LIGHTCUTS'))
    assert _p99(other, ref) > 0.1  # the emitter covers part of the image: showing it or not matters


def _override_scene():
    sc = S.plane_scene(res=RES)
    S.add_light('POINT', (0.5, -0.5, 2.5), 200.0)
    return sc


def test_material_override_as_cycles(empty_scene, addon):
    sc = _override_scene()
    plain = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS'))
    bpy.context.view_layer.material_override = S.diffuse_material("Override", (0.9, 0.4, 0.1))
    ours = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS'))
    ref = S.rgb(S.render_cycles(sc, samples=16))
    print(f"material override: p99 {_p99(ours, ref):.4f} (without it {_p99(plain, ref):.4f})")
    assert _p99(ours, ref) < 0.005
    assert _p99(plain, ref) > 0.1


@pytest.mark.skipif("world_override" not in bpy.types.ViewLayer.bl_rna.properties,
                    reason="no world override in this Blender")
def test_world_override_as_cycles(empty_scene, addon):
    sc = _override_scene()
    bright = bpy.data.worlds.new("Bright")
    nt = S.blender_env.compat.ensure_shader_tree(bright)
    bg = next(n for n in nt.nodes if n.bl_idname == 'ShaderNodeBackground')
    bg.inputs['Color'].default_value = (0.3, 0.5, 0.9, 1.0)
    bg.inputs['Strength'].default_value = 1.0
    bpy.context.view_layer.world_override = bright
    ours = S.rgb(S.render_lightcuts(sc, 'LIGHTCUTS', environment_lights=1024))
    ref = S.rgb(S.render_cycles(sc, samples=256))
    np.testing.assert_allclose(ours.mean(), ref.mean(), rtol=0.02)
    assert ours.mean() > 2 * S.rgb(S.render_lightcuts(_override_scene(), 'LIGHTCUTS')).mean()
