"""The baked-world cache is keyed on what the map depends on (export/world_key.py): an unchanged
world is not baked again on the next frame, an edit inside a node group is noticed, an animated
world is baked per frame, and images count by their file, packed data and pixels. Bakes are
64x32 maps in a cache folder of the test's own, checked against the colour the graph emits
(Cycles renders a constant background exactly)."""
import importlib
import os
import time

import blender_env
import bpy
import numpy as np
import pytest


@pytest.fixture
def world_mod(addon):
    return importlib.import_module(addon.__name__ + ".export.world")


@pytest.fixture
def key_mod(addon):
    return importlib.import_module(addon.__name__ + ".export.world_key")


def group_world(rgb=(0.2, 0.4, 0.6)):
    """A world whose Background colour comes from an RGB node inside a node group."""
    group = bpy.data.node_groups.new("Sky Group", 'ShaderNodeTree')
    if hasattr(group, "interface"):
        group.interface.new_socket("Color", in_out='OUTPUT', socket_type='NodeSocketColor')
    else:  # Blender < 4.0
        group.outputs.new('NodeSocketColor', "Color")
    col = group.nodes.new('ShaderNodeRGB')
    col.outputs[0].default_value = (*rgb, 1.0)
    out = group.nodes.new('NodeGroupOutput')
    group.links.new(col.outputs[0], out.inputs[0])
    world = bpy.data.worlds.new("Grouped")
    nt = blender_env.compat.ensure_shader_tree(world)
    bg = nt.nodes["Background"]
    g = nt.nodes.new('ShaderNodeGroup')
    g.node_tree = group
    nt.links.new(g.outputs[0], bg.inputs["Color"])
    bg.inputs["Strength"].default_value = 1.0
    bpy.context.scene.world = world
    return world, col, bg


def bake(world_mod, world, tmp_path):
    env, _patch, _secs, cached, _azimuth = world_mod.bake_world(world, bpy.context.scene.frame_current, 64, 32,
                                                                samples=1, cache_dir=str(tmp_path))
    return env.reshape(-1, 3).mean(0), cached


def test_unchanged_world_is_not_baked_again_on_the_next_frame(empty_scene, world_mod, tmp_path):
    world, _, _ = group_world()
    empty_scene.frame_set(1)
    mean, cached = bake(world_mod, world, tmp_path)
    assert not cached
    assert mean == pytest.approx([0.2, 0.4, 0.6], rel=1e-3)
    for frame in (2, 17):
        empty_scene.frame_set(frame)
        assert bake(world_mod, world, tmp_path)[1], f"frame {frame}: an unchanged world was baked again"


def test_an_edit_inside_a_node_group_is_noticed(empty_scene, world_mod, tmp_path):
    world, rgb, _ = group_world()
    bake(world_mod, world, tmp_path)
    rgb.outputs[0].default_value = (0.9, 0.1, 0.3, 1.0)
    mean, cached = bake(world_mod, world, tmp_path)
    assert not cached
    assert mean == pytest.approx([0.9, 0.1, 0.3], rel=1e-3)


def test_an_animated_world_is_baked_per_frame(empty_scene, world_mod, tmp_path):
    world, _, bg = group_world()
    strength = bg.inputs["Strength"]
    for frame, value in ((1, 1.0), (2, 3.0)):
        strength.default_value = value
        strength.keyframe_insert("default_value", frame=frame)
    means = {}
    for frame in (1, 2):
        empty_scene.frame_set(frame)
        means[frame], cached = bake(world_mod, world, tmp_path)
        assert not cached, f"frame {frame} of an animated world came from the cache"
    assert means[2] == pytest.approx(3.0 * means[1], rel=1e-3)
    empty_scene.frame_set(1)
    mean, cached = bake(world_mod, world, tmp_path)
    assert cached and mean == pytest.approx(means[1], rel=1e-6)


def test_images_count_by_file_packed_data_and_pixels(empty_scene, key_mod, tmp_path):
    path = str(tmp_path / "sky.png")
    img = bpy.data.images.new("Sky", 4, 2)
    img.pixels.foreach_set(np.full(4 * 2 * 4, 0.5, np.float32))
    img.filepath_raw, img.file_format = path, 'PNG'
    img.save()
    img.source = 'FILE'
    world = bpy.data.worlds.new("Textured")
    nt = blender_env.compat.ensure_shader_tree(world)
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = img
    nt.links.new(env.outputs[0], nt.nodes["Background"].inputs["Color"])
    k0 = key_mod.world_cache_key(world, 1)
    assert key_mod.world_cache_key(world, 5) == k0  # not animated: the frame does not count
    time.sleep(0.01)
    img2 = bpy.data.images.new("Other", 4, 2)
    img2.pixels.foreach_set(np.full(4 * 2 * 4, 0.9, np.float32))
    img2.filepath_raw, img2.file_format = path, 'PNG'
    img2.save()  # the same file rewritten: a new modification time
    os.utime(path, ns=(time.time_ns(), time.time_ns() + 10**9))
    k1 = key_mod.world_cache_key(world, 1)
    assert k1 != k0
    img.pack()
    k2 = key_mod.world_cache_key(world, 1)
    img.pixels.foreach_set(np.full(4 * 2 * 4, 0.1, np.float32))
    img.pack()
    assert key_mod.world_cache_key(world, 1) not in {k1, k2}
    # A generated (painted) image counts by its pixels.
    gen = bpy.data.images.new("Painted", 4, 2)
    env.image = gen
    k3 = key_mod.world_cache_key(world, 1)
    gen.pixels.foreach_set(np.full(4 * 2 * 4, 0.7, np.float32))
    assert key_mod.world_cache_key(world, 1) != k3


def test_the_map_is_baked_in_the_files_working_space(empty_scene, world_mod, tmp_path):
    """Blender 5.0: colours of an ACEScg file are ACEScg values; the bake must not convert them."""
    if not hasattr(bpy.data, "colorspace"):
        pytest.skip("no per-file working space before Blender 5.0")
    bpy.ops.wm.set_working_color_space(working_space='ACEScg', convert_colors=False)
    try:
        world, _, _ = group_world((0.3, 0.5, 0.7))
        mean, _ = bake(world_mod, world, tmp_path)
        assert mean == pytest.approx([0.3, 0.5, 0.7], rel=1e-3)
    finally:
        bpy.ops.wm.set_working_color_space(working_space='Linear Rec.709', convert_colors=False)
