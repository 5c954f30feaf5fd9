"""The engine as a Blender user meets it: dropdown, passes, compositor, EXR, errors,
cancellation, border, samples, determinism."""
import math

import bpy
import numpy as np
import pytest
import scenes as S


def lit_plane(res=(40, 30)):
    sc = S.plane_scene(res)
    S.add_light('POINT', (0.5, -0.5, 2.0), 200.0, shadow_soft_size=0.0)
    S.add_light('AREA', (-0.5, 0.5, 1.5), 30.0, shape='SQUARE', size=0.5)
    sc.lightcuts.area_light_samples = 16
    return sc


def test_engine_is_in_the_render_engine_dropdown(empty_scene):
    # The dropdown's items are dynamic: assigning an id that is not listed raises TypeError.
    empty_scene.render.engine = 'LIGHTCUTS'
    assert empty_scene.render.engine == 'LIGHTCUTS'
    cls = bpy.types.RenderEngine.bl_rna_get_subclass_py('LIGHTCUTS')
    assert cls is not None and cls.bl_label == "Lightcuts"
    with pytest.raises(TypeError):
        empty_scene.render.engine = 'NOT_AN_ENGINE'


def test_standard_panels_are_shown_for_the_engine(addon):
    for name in ("RENDER_PT_format", "RENDER_PT_output", "RENDER_PT_color_management",
                 "EEVEE_MATERIAL_PT_context_material", "RENDER_PT_lightcuts", "VIEWLAYER_PT_lightcuts_passes",
                 "MATERIAL_PT_lightcuts_surface", "DATA_PT_lightcuts_light", "WORLD_PT_lightcuts_surface"):
        assert 'LIGHTCUTS' in getattr(bpy.types, name).COMPAT_ENGINES, name
    # Blender's own light panel draws only the Type row for other engines: the engine's replaces it.
    assert 'LIGHTCUTS' not in bpy.types.DATA_PT_light.COMPAT_ENGINES


def test_exr_holds_every_enabled_pass(empty_scene):
    sc = lit_plane()
    vl = sc.view_layers[0]
    vl.use_pass_z = vl.use_pass_normal = vl.use_pass_diffuse_color = True
    p = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    for name in ("Combined", "Depth", "Normal", "DiffCol", "LC Shadow Rays", "LC Lights", "LC Cut Size"):
        assert name in p, name
        assert np.isfinite(p[name]).all(), name
    # 1 point light + 16 area points: the reference evaluates all 17 everywhere the plane is hit.
    assert set(np.unique(p["LC Lights"])) <= {0.0, 17.0}
    assert p["LC Lights"].max() == 17.0
    assert (p["LC Shadow Rays"] <= 17).all() and p["LC Shadow Rays"].max() > 0
    # The plane's normal is +Z, its albedo 0.8.
    plane = p["DiffCol"][..., 0] > 0
    assert np.allclose(p["Normal"][plane], np.array([0, 0, 1]), atol=1e-3) or \
        (np.abs(p["Normal"][plane][:, 2]) > 0.99).mean() > 0.6
    assert np.allclose(p["DiffCol"][plane], 0.8, atol=1e-6)


def test_disabled_passes_are_not_written(empty_scene):
    sc = lit_plane()
    vl = sc.view_layers[0]
    vl.use_pass_z = False
    vl.lightcuts.use_pass_lights = False
    p = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    assert "Depth" not in p and "LC Lights" not in p and "LC Shadow Rays" in p


def test_depth_pass_is_planar_distance(empty_scene):
    sc = S.new_scene((16, 16))
    S.add_plane(20.0, S.diffuse_material("G", (0.5, 0.5, 0.5)))
    S.add_camera((0.0, 0.0, 3.0), (0.0, 0.0, 0.0), lens=20.0)
    S.add_light('SUN', (0, 0, 3), 1.0)
    sc.view_layers[0].use_pass_z = True
    p = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    np.testing.assert_allclose(p["Depth"], 3.0, rtol=1e-4)


def test_compositor_reads_lc_shadow_rays(empty_scene):
    sc = lit_plane()
    sc.render.engine = 'LIGHTCUTS'  # the Render Layers node shows the engine's registered passes
    tree, out = S.blender_env.compat.compositor_tree(sc, create=True)  # 5.x node group, 4.x scene.node_tree
    rl = tree.nodes.new("CompositorNodeRLayers")
    assert "LC Shadow Rays" in rl.outputs and "LC Lights" in rl.outputs
    tree.links.new(rl.outputs['LC Shadow Rays'], out.inputs[0])
    ref = S.render_lightcuts(sc, 'POINTS_REFERENCE')["LC Shadow Rays"][..., 0]
    sc.render.use_compositing = True
    S.blender_env.compat.set_file_format(sc.render.image_settings, 'OPEN_EXR')
    import pathlib
    import tempfile
    path = pathlib.Path(tempfile.mkdtemp()) / "comp.exr"
    sc.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    comp = S.read_exr(path)["Combined"][..., 0]
    np.testing.assert_allclose(comp, ref)


def test_scene_without_camera_reports_an_error(empty_scene):
    sc = lit_plane()
    sc.camera = None
    sc.render.engine = 'LIGHTCUTS'
    with pytest.raises(RuntimeError, match="camera"):
        bpy.ops.render.render()


def test_unsupported_camera_is_reported_not_crashed(empty_scene, addon):
    sc = lit_plane()
    sc.camera.data.type = 'PANO'
    sc.render.engine = 'LIGHTCUTS'
    addon.engine.LAST_STATS = {}
    with pytest.raises(RuntimeError, match="Perspective or Orthographic"):
        bpy.ops.render.render()


def test_unsupported_material_gets_a_warning_and_grey(empty_scene, addon):
    sc = S.new_scene((8, 8))
    m = bpy.data.materials.new("Glassy")
    m.node_tree.nodes.clear() if m.node_tree else None
    if m.node_tree is None:
        m.use_nodes = True
    g = m.node_tree.nodes.new('ShaderNodeBsdfGlass')
    out = m.node_tree.nodes.new('ShaderNodeOutputMaterial')
    m.node_tree.links.new(g.outputs[0], out.inputs['Surface'])
    S.add_plane(10, m)
    S.add_camera((0, 0, 3), (0, 0, 0), ortho_scale=1.0)
    S.add_light('SUN', (0, 0, 3), 1.0)
    sc.view_layers[0].use_pass_diffuse_color = True
    p = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    assert any("Glassy" in w for w in addon.engine.LAST_STATS["warnings"])
    np.testing.assert_allclose(p["DiffCol"][..., :3], 0.8, atol=1e-6)


def test_cancel_returns_promptly_with_the_finished_tiles(empty_scene, addon):
    sc = lit_plane((64, 64))
    sc.lightcuts.tile_size = 16
    full = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    engine_cls = addon.engine.LightcutsRenderEngine
    calls = {"n": 0}

    # RNA's test_break cannot be overridden from Python: stand in at the engine's one call site.
    def cancel_requested(self):
        # Esc pressed during the fourth tile: the engine polls before each tile and after each batch.
        calls["n"] += 1
        return calls["n"] > 6

    original = engine_cls._cancel_requested
    engine_cls._cancel_requested = cancel_requested
    try:
        part = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    finally:
        engine_cls._cancel_requested = original
    st = addon.engine.LAST_STATS
    assert st["cancelled"] and st["tiles"] == 16
    assert st["tiles_done"] == 3, st["tiles_done"]
    # Tiles run row by row from the bottom; EXR rows run from the top.
    np.testing.assert_allclose(part[-16:, :48], full[-16:, :48])
    assert np.all(part[:48] == 0) and np.all(part[-16:, 48:] == 0)


def test_render_border_renders_only_the_region(empty_scene):
    sc = lit_plane((40, 40))
    full = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    r = sc.render
    r.use_border, r.use_crop_to_border = True, False
    r.border_min_x, r.border_max_x, r.border_min_y, r.border_max_y = 0.25, 0.75, 0.5, 1.0
    part = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    assert part.shape == full.shape
    # Top half (EXR rows 0..19), columns 10..29.
    np.testing.assert_allclose(part[:20, 10:30], full[:20, 10:30])
    assert np.all(part[20:] == 0) and np.all(part[:, :10] == 0)


def test_resolution_percentage_and_orthographic_shift(empty_scene):
    sc = lit_plane((40, 30))
    sc.render.resolution_percentage = 50
    p = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    assert S.rgb(p).shape[:2] == (15, 20)
    # A shifted orthographic view is the unshifted one moved by whole pixels.
    sc.render.resolution_percentage = 100
    sc.camera.data.type = 'ORTHO'
    sc.camera.data.ortho_scale = 4.0
    a = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    sc.camera.data.shift_x = 10 / 40  # shift is in units of the larger side
    b = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE'))
    np.testing.assert_allclose(b[:, :-10], a[:, 10:], rtol=1e-4, atol=1e-6)


def test_stratified_samples_antialias_and_are_deterministic(empty_scene):
    sc = lit_plane((32, 24))
    one = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE', samples=1))
    aa = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE', samples=9, seed=3))
    again = S.rgb(S.render_lightcuts(sc, 'POINTS_REFERENCE', samples=9, seed=3))
    assert np.array_equal(aa, again)
    # Same illumination on average; edges differ (anti-aliased).
    np.testing.assert_allclose(aa.mean(), one.mean(), rtol=0.03)
    assert np.abs(aa - one).max() > 0


def _plane_and_box(light_kw):
    sc = S.plane_scene((32, 24))
    S.add_light(**light_kw)
    sc.view_layers[0].use_pass_z = True
    return sc, bpy.data.objects["Box"]


def test_hidden_and_non_shadow_casting_objects_are_honoured(empty_scene):
    # Sun from behind the box (+Y), so its shadow falls towards the camera.
    sc, box = _plane_and_box(dict(ltype='SUN', location=(0, 0, 5), energy=3.0, rotation=(-0.6, 0, 0.2), angle=0.0))
    with_shadow = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    box.visible_shadow = False
    no_shadow = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    box.hide_render = True
    no_box = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    plane = np.isclose(no_shadow["Depth"][..., 0], no_box["Depth"][..., 0])  # pixels where the plane is seen
    assert 0.5 < plane.mean() < 1.0
    # A box that casts no shadow leaves the visible plane exactly as if the box were gone...
    np.testing.assert_allclose(S.rgb(no_shadow)[plane], S.rgb(no_box)[plane], rtol=1e-6)
    # ...and the plane without the box is uniformly lit by the sun: albedo/pi * E * cos(0.6).
    seen = no_box["Depth"][..., 0] < 1e9
    np.testing.assert_allclose(S.rgb(no_box)[seen], 0.8 / math.pi * 3.0 * math.cos(0.6), rtol=1e-5)
    # With the shadow the plane loses light somewhere, and only on the plane.
    lost = S.rgb(with_shadow)[plane].mean(-1) < S.rgb(no_box)[plane].mean(-1) * 0.5
    assert lost.sum() >= 3
    box.hide_render = False
    box.visible_camera = False
    hidden_from_camera = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    assert np.allclose(hidden_from_camera["Depth"], no_box["Depth"])


def test_light_without_shadow_passes_through_geometry(empty_scene):
    sc, box = _plane_and_box(dict(ltype='SUN', location=(0, 0, 5), energy=3.0, rotation=(0.4, 0, 0.2), angle=0.0))
    bpy.data.objects["Light"].data.use_shadow = False
    p = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    box.hide_render = True
    ref = S.render_lightcuts(sc, 'POINTS_REFERENCE')
    plane = np.isclose(p["Depth"][..., 0], ref["Depth"][..., 0])
    np.testing.assert_allclose(S.rgb(p)[plane], S.rgb(ref)[plane], rtol=1e-6)
    assert p["LC Shadow Rays"].max() == 0


def test_tiles_shrink_so_that_samples_in_flight_stay_bounded(addon):
    """1024 samples per pixel at the default tile must not need gigabytes: a tile holds at most
    MAX_SAMPLES_PER_TILE eye samples (bench/memory.py measures the peak)."""
    eng = addon.engine
    assert eng.tile_side(64, 1) == 64 and eng.tile_side(64, 16) == 64
    for spp in (64, 256, 1024, 4096, 1 << 20):
        side = eng.tile_side(64, spp)
        assert side >= 1 and (side * side * spp <= eng.MAX_SAMPLES_PER_TILE or side == 1), (spp, side)
    tiles = list(eng._tiles((0, 0, 100, 70), eng.tile_side(64, 1024)))
    assert sum(w * h for _, _, w, h in tiles) == 100 * 70


def test_threads_from_blender_and_stats_in_the_exr_metadata(empty_scene, addon):
    """Performance > Threads (which `blender -t N` sets) is what the core and Embree use, and
    the render's statistics are in the EXR header ("lightcuts.stats"), for farms and scripts."""
    import glob
    import json
    import os

    import OpenEXR
    sc = lit_plane((16, 12))
    for threads, want in ((1, 1), (0, os.cpu_count())):
        S.set_threads(sc, threads)
        S.render_lightcuts(sc, 'LIGHTCUTS')
        assert addon.engine.LAST_STATS["threads"] == want
        exr = sorted(glob.glob(os.path.join(os.path.dirname(sc.render.filepath), "*.exr")),
                     key=os.path.getmtime)[-1]
        with OpenEXR.File(exr) as f:
            meta = json.loads(f.header()["lightcuts.stats"])
        assert meta["threads"] == want and meta["shadow_rays"] == addon.engine.LAST_STATS["shadow_rays"]
