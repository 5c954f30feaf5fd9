"""An HDRI turned about Z by a Mapping node (the usual way to turn a world): the bake's grid turns
with it, so that map pixels are the image's texels and the background's bilinear look-up is Cycles'
own (export/world.py, `texel_azimuth`). On Blender's grid the map point-sampled the bilinear
interpolant between texels and the look-up interpolated it again: every edge of the background
blurred (hdri_objects, turned 60 degrees: 22% of its squared error against Cycles).

Checked against the image's texels themselves (the bake must reproduce them), against a rotation the
turn cannot follow (X rotation: no turn, still a valid map), and through the engine against Cycles'
background."""
import importlib
import math
import pathlib

import blender_env
import bpy
import numpy as np
import pytest
import scenes as S

COURTYARD = pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" / "world" / "courtyard.exr"


@pytest.fixture
def world_mod(addon):
    return importlib.import_module(addon.__name__ + ".export.world")


def turned_world(rotation, vector_type='POINT', strength=1.0):
    """Background <- Environment Texture (courtyard.exr) <- Mapping(rotation) <- Generated."""
    world = bpy.data.worlds.new("Turned")
    nt = blender_env.compat.ensure_shader_tree(world)
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = bpy.data.images.load(str(COURTYARD), check_existing=True)
    mapping = nt.nodes.new('ShaderNodeMapping')
    mapping.vector_type = vector_type
    mapping.inputs['Rotation'].default_value = rotation
    coord = nt.nodes.new('ShaderNodeTexCoord')
    nt.links.new(coord.outputs['Generated'], mapping.inputs['Vector'])
    nt.links.new(mapping.outputs['Vector'], env.inputs['Vector'])
    nt.links.new(env.outputs['Color'], nt.nodes["Background"].inputs['Color'])
    nt.nodes["Background"].inputs['Strength'].default_value = strength
    bpy.context.scene.world = world
    return world, env.image


def texels(image):
    w, h = image.size
    px = np.empty(w * h * 4, np.float32)
    image.pixels.foreach_get(px)
    return px.reshape(h, w, 4)[::-1, :, :3]  # row 0 = top, as the maps


@pytest.mark.parametrize("vector_type, z_degrees", [('POINT', 60.0), ('TEXTURE', -25.0), ('VECTOR', 200.0),
                                                    ('POINT', 0.0)])
def test_a_turned_hdri_bakes_to_its_own_texels(empty_scene, world_mod, tmp_path, vector_type, z_degrees):
    world, image = turned_world((0.0, 0.0, math.radians(z_degrees)), vector_type, strength=1.5)
    w, h = image.size
    env, _patch, _secs, _cached, azimuth = world_mod.bake_world(world, 1, w, h, samples=1, cache_dir=str(tmp_path))
    assert env.shape == (h, w, 3)
    assert abs(azimuth) <= math.pi / w + 1e-12  # within half a map pixel of Blender's grid
    # Map column c looks at the texture's azimuth of texel c - shift (Texture type: the inverse turn).
    turn = -math.radians(z_degrees) if vector_type == 'TEXTURE' else math.radians(z_degrees)
    shift = (azimuth + turn) * w / (2 * math.pi)
    assert abs(shift - round(shift)) < 1e-4, "pixel centres must fall on texel centres"  # rotation is float32
    want = 1.5 * np.roll(texels(image), int(round(shift)), axis=1)
    scale = float(want.max())
    diff = np.abs(env - want) / scale
    print(f"{vector_type} {z_degrees}: azimuth {azimuth:.6f}, max |map - texels| / max {diff.max():.2e}")
    # Exact to the float rounding of the bake camera's directions (bilinear weights ~1e-5 off).
    assert np.quantile(diff, 0.999) < 1e-4 and diff.max() < 2e-3


def test_a_rotation_the_grid_cannot_follow_keeps_blenders_grid(empty_scene, world_mod):
    world, image = turned_world((0.2, 0.0, 1.0))
    assert world_mod.texel_azimuth(world, image.size[0]) == 0.0
    world, image = turned_world((0.0, 0.0, 1.0))
    assert world_mod.texel_azimuth(world, image.size[0]) != 0.0
    assert world_mod.texel_azimuth(world, image.size[0] + 3) == 0.0  # not a multiple of the image's width
    assert world_mod.texel_azimuth(world, 2 * image.size[0]) != 0.0


def test_the_background_of_a_turned_hdri_matches_cycles(empty_scene, world_mod, monkeypatch):
    """Only the world in view, magnified (about 2.5 pixels a texel) where the courtyard has sharp
    edges: the pixel means of Lightcuts' eye samples against Cycles' 1-pixel box, with the turned
    bake and, for contrast, with the bake kept on Blender's grid (the turn forced to 0, a world of
    another strength so that the bake cache misses). Measured 2026-12-25: 1.0% against 8.4%;
    Cycles' own seed-to-seed noise here is 0.3%."""
    sc = S.new_scene((96, 64))
    S.add_camera((0.0, 0.0, 0.0), (1.0, -0.55, 0.12), lens=110.0)
    turned_world((0.0, 0.0, math.radians(60.0)))
    ref = S.rgb(S.render_cycles(sc, samples=64, box_filter=True))
    assert ref.mean(-1).max() > 3 * ref.mean(), "the view must hold edges for the test to mean anything"

    def error():
        ours = S.rgb(S.render_lightcuts(sc, 'STOCHASTIC', samples=16, adaptive_threshold=0.0))
        return np.sqrt(np.mean((ours - ref) ** 2)) / ref.mean(), ours.mean() / ref.mean()

    rel, ratio = error()
    monkeypatch.setattr(world_mod, "texel_azimuth", lambda world, width: 0.0)
    sc.world.node_tree.nodes["Background"].inputs['Strength'].default_value = 1.0 + 1e-6
    rel_grid, _ = error()
    print(f"background: relative RMSE {rel:.4f} (Blender's grid: {rel_grid:.4f}), mean ratio {ratio:.4f}")
    assert rel < 0.015 and rel_grid > 3 * rel


def test_a_turned_maps_lookups_and_directions_agree(world_mod):
    """The numpy side of a turned map: each pixel's centre direction looks up that pixel exactly,
    the median cut's lights keep the map's power, and a turn by one whole pixel is a relabelling."""
    rng = np.random.default_rng(3)
    h, w = 16, 32
    env = rng.random((h, w, 3)).astype(np.float32)
    for az in (0.0, 0.37, -1.9, 2 * math.pi / w):
        dirs, omega = world_mod.pixel_directions(h, w, az)
        got = world_mod.lookup(env, dirs.reshape(-1, 3), az).reshape(h, w, 3)
        np.testing.assert_allclose(got, env, rtol=1e-5, atol=1e-6)
        d, irr = world_mod.median_cut(env, 64, azimuth=az)
        np.testing.assert_allclose(irr.sum(0), (env * omega[:, None, None]).sum((0, 1)), rtol=1e-6)
        # Every light's direction lies in the turned map where its power is: looked up turned, never black.
        assert (world_mod.lookup(env, d, az).sum(-1) > 0).all()
    # Turned by one pixel: column c of the turned map looks where column c - 1 of Blender's grid does.
    turned, _ = world_mod.pixel_directions(h, w, 2 * math.pi / w)
    plain, _ = world_mod.pixel_directions(h, w)
    np.testing.assert_allclose(turned[:, 1:], plain[:, :-1], atol=1e-12)
