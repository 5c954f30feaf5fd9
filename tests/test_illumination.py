"""Emissive meshes, world lighting (constant, HDRI, every sky type), textures, against
Cycles rendered inside the test; and that what a scene does not have costs nothing.

Stated tolerances: image mean within 3% of Cycles (2% where both are noise-free), and
the 95th percentile of the per-pixel relative error within the per-case bound below
(Cycles' own noise at the sample counts used is part of it)."""
import math
import pathlib

import bpy
import numpy as np
import pytest
import scenes as S

WORLDS = pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" / "world"


def relative_error(ours, ref):
    a, b = ours.mean(-1), ref.mean(-1)
    return np.abs(a - b) / np.maximum(b, 0.05 * b.mean())


def compare(sc, samples, mean_tol, p95_tol, **lc_settings):
    ours = S.render_lightcuts(sc, 'LIGHTCUTS', **lc_settings)
    ref = S.rgb(S.render_cycles(sc, samples=samples))
    img = S.rgb(ours)
    assert np.isfinite(img).all()
    np.testing.assert_allclose(img.mean((0, 1)), ref.mean((0, 1)), rtol=mean_tol)
    rel = relative_error(img, ref)
    assert np.percentile(rel, 95) < p95_tol, np.percentile(rel, 95)
    return ours, ref


def emission_material(name, rgb, strength):
    m = bpy.data.materials.new(name)
    nt = m.node_tree
    nt.nodes.clear()
    e = nt.nodes.new('ShaderNodeEmission')
    e.inputs['Color'].default_value = (*rgb, 1.0)
    e.inputs['Strength'].default_value = strength
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(e.outputs[0], out.inputs['Surface'])
    return m


def test_emissive_panel_over_a_plane(empty_scene, addon):
    sc = S.plane_scene((48, 36))
    S.add_mesh("Panel", [(-0.4, -0.3, 1.5), (0.4, -0.3, 1.5), (0.4, 0.3, 1.5), (-0.4, 0.3, 1.5)],
                       [(0, 3, 2, 1)], emission_material("Glow", (1.0, 0.8, 0.6), 20.0))
    ours, ref = compare(sc, 512, 0.03, 0.06, emission_samples=4096)
    st = addon.engine.LAST_STATS
    # 4096 samples, each emitting from both sides (Cycles' default emission sampling).
    assert "8192 points" in st["simulated"]["emissive meshes"]


def test_constant_world_lights_a_plane(empty_scene):
    sc = S.plane_scene((40, 30))
    bg = sc.world.node_tree.nodes["Background"]
    bg.inputs["Color"].default_value = (0.6, 0.7, 1.0, 1.0)
    bg.inputs["Strength"].default_value = 1.0
    ours, ref = compare(sc, 512, 0.02, 0.05, environment_lights=1024)
    # Environment light goes to its own pass; nothing is direct.
    np.testing.assert_allclose(ours["LC Environment"], ours["Combined"][..., :3], rtol=1e-5, atol=1e-6)
    assert np.abs(ours["LC Direct"]).max() < 1e-4


def hdri_world(sc, name="forest.exr", strength=1.0, rotation=0.0):
    nt = sc.world.node_tree
    bg = nt.nodes["Background"]
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = bpy.data.images.load(str(WORLDS / name))
    mapping = nt.nodes.new('ShaderNodeMapping')
    mapping.inputs['Rotation'].default_value = (0.0, 0.0, rotation)
    coord = nt.nodes.new('ShaderNodeTexCoord')
    nt.links.new(coord.outputs['Generated'], mapping.inputs['Vector'])
    nt.links.new(mapping.outputs['Vector'], env.inputs['Vector'])
    nt.links.new(env.outputs['Color'], bg.inputs['Color'])
    bg.inputs['Strength'].default_value = strength


def test_hdri_lit_diffuse_object(empty_scene, addon):
    sc = S.plane_scene((48, 36))
    hdri_world(sc, "forest.exr", strength=1.5, rotation=1.0)
    ours, ref = compare(sc, 256, 0.03, 0.08, environment_lights=1024)
    st = addon.engine.LAST_STATS
    assert st["world"]["kind"] == 'MAP' and "environment texture" in st["world"]["description"]


@pytest.mark.parametrize("sky_type", ['SINGLE_SCATTERING', 'MULTIPLE_SCATTERING', 'PREETHAM', 'HOSEK_WILKIE'])
def test_sky_lit_plane(empty_scene, sky_type):
    sc = S.plane_scene((40, 30))
    nt = sc.world.node_tree
    sky = nt.nodes.new('ShaderNodeTexSky')
    sky.sky_type = sky_type
    if hasattr(sky, "sun_elevation"):
        sky.sun_elevation = math.radians(35.0)
    nt.links.new(sky.outputs['Color'], nt.nodes["Background"].inputs['Color'])
    nt.nodes["Background"].inputs['Strength'].default_value = 1.0
    # Sun discs are tiny and bright: Cycles needs many samples, we need many directions.
    compare(sc, 512, 0.03, 0.10, environment_lights=2048)


def test_textured_plane(empty_scene, tmp_path):
    sc = S.new_scene((32, 32))
    img = bpy.data.images.new("Checker", 8, 8, alpha=False)
    px = np.zeros((8, 8, 4), np.float32)
    px[..., 3] = 1
    chk = (np.add.outer(np.arange(8), np.arange(8)) % 2).astype(bool)
    px[chk, :3] = (0.9, 0.2, 0.1)
    px[~chk, :3] = (0.1, 0.3, 0.8)
    img.pixels.foreach_set(px.ravel())
    img.filepath_raw = str(tmp_path / "checker.png")
    img.file_format = 'PNG'
    img.save()
    m = bpy.data.materials.new("Tex")
    nt = m.node_tree
    nt.nodes.clear()
    d = nt.nodes.new('ShaderNodeBsdfDiffuse')
    t = nt.nodes.new('ShaderNodeTexImage')
    t.image = bpy.data.images.load(str(tmp_path / "checker.png"))
    t.interpolation = 'Closest'
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(t.outputs['Color'], d.inputs['Color'])
    nt.links.new(d.outputs[0], out.inputs['Surface'])
    bpy.ops.mesh.primitive_plane_add(size=2.0)
    bpy.context.object.data.materials.append(m)
    S.add_camera((0, 0, 3), (0, 0, 0), ortho_scale=1.9)
    S.add_light('SUN', (0, 0, 3), 3.0, angle=0.0)
    compare(sc, 64, 0.02, 0.02)


def test_a_black_world_and_absent_light_kinds_cost_nothing(empty_scene, addon, monkeypatch):
    """Area lights only, black world: one tree (oriented), no world bake, no directional rays."""
    calls = []
    world_mod = addon.export.world
    monkeypatch.setattr(world_mod, "bake_world", lambda *a, **k: calls.append(a) or (_ for _ in ()).throw(
        AssertionError("a black world must not be baked")))
    sc = S.plane_scene((32, 24))
    S.add_light('AREA', (0, 0, 2.0), 100.0, shape='SQUARE', size=1.0)
    p = S.render_lightcuts(sc, 'LIGHTCUTS')
    st = addon.engine.LAST_STATS
    assert not calls
    assert st["simulated"]["environment"].startswith("skipped")
    assert st["simulated"]["emissive meshes"].startswith("skipped")
    assert st["simulated"]["light trees"].startswith("1 (oriented)")
    assert "sun lights" not in st["simulated"] and "point lights" not in st["simulated"]
    assert np.abs(p["LC Environment"]).max() == 0.0
    # Only the area light's points exist: the rays traced equal what the cut asked for.
    assert st["point_lights"] == sc.lightcuts.area_light_samples


def test_disabled_passes_cost_no_work(empty_scene, addon, monkeypatch):
    sc = S.plane_scene((16, 12))
    S.add_light('SUN', (0, 0, 3), 2.0)
    vl = sc.view_layers[0]
    vl.use_pass_z = vl.use_pass_normal = vl.use_pass_diffuse_color = False
    vl.lightcuts.use_pass_direct = vl.lightcuts.use_pass_environment = False
    p = S.render_lightcuts(sc, 'LIGHTCUTS')
    for name in ("Depth", "Normal", "DiffCol", "LC Direct", "LC Environment"):
        assert name not in p
    assert "Depth" not in addon.engine.LAST_STATS["simulated"]["passes"]


def test_world_bake_is_cached(empty_scene, addon, tmp_path):
    sc = S.plane_scene((16, 12))
    hdri_world(sc, "forest.exr")
    S.render_lightcuts(sc, 'LIGHTCUTS')
    S.render_lightcuts(sc, 'LIGHTCUTS')
    assert addon.engine.LAST_STATS["world"]["cached"]
    sc.world.node_tree.nodes["Background"].inputs['Strength'].default_value = 2.0
    S.render_lightcuts(sc, 'LIGHTCUTS')
    assert not addon.engine.LAST_STATS["world"]["cached"]  # a changed world is baked again
