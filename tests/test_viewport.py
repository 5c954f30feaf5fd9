"""Rendered viewport without a window (issue 16): the view's eye rays, the progressive schedule,
the incremental scene sync against a full export of the same state, the render thread's rebuilds
and images against the final render of the same view, abandonment, thumbnails without a child
process and the in-process world stand-in against Cycles' bake.

The depsgraph's updates are the real ones: a `depsgraph_update_post` handler records them while
the test edits the scene, and the sync reads the recording as `view_update` reads them."""
import json
import math
import pathlib
import subprocess
import sys
import tempfile
import threading
from types import SimpleNamespace

import bpy
import numpy as np
import pytest
import scenes as S

W, H = 48, 36
COLUMNS = ("kind", "position", "normal", "intensity", "spot_cos_half", "spot_smooth_inv", "cast_shadow", "contact")


@pytest.fixture
def vp(addon):
    return SimpleNamespace(sync=addon.viewport.sync, session=addon.viewport.session, camera=addon.export.camera,
                           world=addon.export.world, world_preview=addon.export.world_preview, addon=addon)


class Updates:
    """The depsgraph updates of the edits since the last `take()`, as plain records (Blender's
    update structs live only during the handler)."""

    def __init__(self):
        self.seen = []

        @bpy.app.handlers.persistent  # the scene helpers load a new file
        def handler(scene, depsgraph):
            self.seen += [SimpleNamespace(id=u.id, is_updated_transform=u.is_updated_transform,
                                          is_updated_geometry=u.is_updated_geometry,
                                          is_updated_shading=u.is_updated_shading) for u in depsgraph.updates]

        self._handler = handler
        bpy.app.handlers.depsgraph_update_post.append(handler)

    def take(self):
        bpy.context.view_layer.update()
        out, self.seen = self.seen, []
        return out

    def close(self):
        bpy.app.handlers.depsgraph_update_post.remove(self._handler)


@pytest.fixture
def updates():
    u = Updates()
    yield u
    u.close()


def depsgraph():
    return bpy.context.evaluated_depsgraph_get()


def camera_view(vp, scene, w=W, h=H):
    """The View a viewport looking through the scene camera at `w` x `h` pixels has."""
    scene.render.resolution_x, scene.render.resolution_y, scene.render.resolution_percentage = w, h, 100
    bpy.context.view_layer.update()
    dg = depsgraph()
    cam = scene.camera.evaluated_get(dg)
    return vp.session.View(tuple(map(tuple, cam.matrix_world.inverted())),
                           tuple(map(tuple, cam.calc_matrix_camera(dg, x=w, y=h))), w, h)


def light_scene():
    """Every kind of light export_lights writes: single points and spots, and the ones drawing
    from the random sequence (area, sun with an angle, point with a radius)."""
    sc = S.plane_scene((W, H))
    for i in range(12):
        a = 2 * math.pi * i / 12
        S.add_light('POINT', (2.0 * math.cos(a), 2.0 * math.sin(a), 1.5), 60.0, shadow_soft_size=0.0).name = f"P{i}"
    S.add_light('SPOT', (0.0, -1.0, 2.5), 300.0, shadow_soft_size=0.0, spot_size=1.0).name = "Spot"
    S.add_light('AREA', (-0.8, 0.6, 1.8), 80.0, shape='RECTANGLE', size=0.6, size_y=0.3).name = "Area"
    S.add_light('SUN', (0, 0, 5), 1.5, rotation=(0.4, 0.2, 0.0), angle=0.1).name = "Sun"
    S.add_light('POINT', (0.9, 0.9, 1.2), 50.0, shadow_soft_size=0.2).name = "SoftBulb"
    sc.lightcuts.area_light_samples = 8
    sc.lightcuts.soft_light_samples = 4
    return sc


class Watched:
    """A render session and the event its images set."""

    def __init__(self, vp):
        self.ready = threading.Event()
        self.session = vp.session.Session(self.ready.set)

    def final(self, snap=None, view=None, timeout=300):
        """Post `snap` and/or `view`; the final Frame of that change."""
        s = self.session
        s.post(snapshot=snap, view=view)
        gen = s.generation
        while True:
            assert self.ready.wait(timeout), "no image within the timeout"
            self.ready.clear()
            f = s.frame
            if s.error:
                raise AssertionError(s.error)
            if f is not None and f.generation == gen and f.final:
                return f

    def close(self):
        self.session.close()


def run_to_final(vp, snap, view):
    w = Watched(vp)
    try:
        return w.final(snap, view), w.session
    finally:
        w.close()


def assert_lights_equal(a, b):
    assert len(a) == len(b)
    for k in COLUMNS:
        if getattr(b, k, None) is not None:
            np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.source_names == b.source_names


def fresh(vp):
    s = vp.sync.SceneSync()
    s.full(depsgraph())
    return s


# -- the view -------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", ["PERSP", "ORTHO"])
def test_view_rays_are_the_cameras_rays(vp, empty_scene, kind):
    """A viewport looking through a camera traces the camera's own rays (camera_rays), at full
    resolution with jittered samples and at a coarse level (pixels of 4 screen pixels)."""
    sc = S.plane_scene((64, 40))
    sc.camera.data.type = kind
    sc.camera.data.shift_x, sc.camera.data.shift_y = 0.07, -0.04
    view = camera_view(vp, sc, 64, 40)
    a = vp.camera.camera_rays(sc, sc.camera, 64, 40, (3, 5, 20, 9), spp=4, seed=2)
    b = vp.camera.view_rays(view.view_matrix, view.window_matrix, 64, 40, (3, 5, 20, 9), spp=4, seed=2)
    np.testing.assert_allclose(b.directions, a.directions, atol=2e-6)
    np.testing.assert_allclose(b.origins, a.origins, atol=1e-4)
    np.testing.assert_allclose(b.view_z, a.view_z, atol=2e-6)
    # A coarse pixel of 4x4 screen pixels is a pixel of the same camera at a quarter of the resolution.
    c = vp.camera.camera_rays(sc, sc.camera, 16, 10, (0, 0, 16, 10))
    d = vp.camera.view_rays(view.view_matrix, view.window_matrix, 64, 40, (0, 0, 16, 10), pixel_size=4)
    np.testing.assert_allclose(d.directions, c.directions, atol=2e-6)
    np.testing.assert_allclose(d.origins, c.origins, atol=1e-4)


def test_progressive_schedule(vp):
    from_settings = vp.addon.settings.DEFAULTS.with_(samples=4, error_ratio=0.02)
    lv = vp.session.levels(vp.session.View((), (), 640, 400), from_settings)
    first = lv[0].size(vp.session.View((), (), 640, 400))
    assert first[0] * first[1] <= vp.session.FIRST_PIXELS and lv[0].pixel_size == 16
    assert [x.pixel_size for x in lv] == [16, 8, 4, 2, 1, 1]
    assert all(x.error_ratio == vp.session.COARSE_ERROR_RATIO and x.spp == 1 and not x.final for x in lv[:-1])
    assert lv[-1] == vp.session.Level(1, 0.02, 4, True)
    # Blender's Viewport > Pixel Size scales every level; a tiny region starts at full resolution.
    assert [x.pixel_size for x in vp.session.levels(vp.session.View((), (), 640, 400, 2), from_settings)] == \
        [16, 8, 4, 2, 2]
    assert [x.pixel_size for x in vp.session.levels(vp.session.View((), (), 30, 20), from_settings)] == [1, 1]
    # A coarse ratio no finer than the scene's own, and no duplicate final level.
    lv = vp.session.levels(vp.session.View((), (), 30, 20), from_settings.with_(samples=1, error_ratio=0.2))
    assert lv == [vp.session.Level(1, 0.2, 1, True)]


# -- images ---------------------------------------------------------------------------------

@pytest.mark.parametrize("integrator", ["LIGHTCUTS", "STOCHASTIC"])
def test_final_viewport_image_is_the_final_render(vp, empty_scene, integrator):
    """Through the scene camera, the refined viewport image is the F12 render (same rays, same
    lights or emitters, same trees, same random numbers per pixel); the first image is coarser
    and came first."""
    sc = light_scene()
    sc.lightcuts.integrator = integrator
    view = camera_view(vp, sc)
    frame, s = run_to_final(vp, fresh(vp).snapshot(), view)
    ref = S.rgb(S.render_lightcuts(sc, integrator))[::-1]  # rows bottom to top, as the viewport's
    img = frame.rgba[..., :3]
    assert frame.pixel_size == 1 and img.shape == ref.shape
    np.testing.assert_allclose(img, ref, rtol=1e-4, atol=1e-5 * ref.max())
    t = s.timings[frame.generation]
    sizes = [lv[1] for lv in t.levels]
    assert sizes[0] > 1 and sizes[-1] == 1 and t.first_image <= t.final_image


def test_a_change_abandons_the_image_in_progress(vp, empty_scene):
    """A new view posted while an image renders: the old one never completes its last level,
    the new view's final image is the final render of the new view."""
    sc = light_scene()
    sc.lightcuts.integrator = 'REFERENCE'
    sc.lightcuts.samples = 16
    snap = fresh(vp).snapshot()
    view_a = camera_view(vp, sc, 128, 96)
    w = Watched(vp)
    s = w.session
    try:
        s.post(snapshot=snap, view=view_a)
        gen_a = s.generation
        assert w.ready.wait(120)
        sc.camera.location.x += 0.7
        frame = w.final(view=camera_view(vp, sc, 128, 96))
        assert s.timings[gen_a].final_image is None, "the abandoned view still finished"
        ref = S.rgb(S.render_lightcuts(sc, 'REFERENCE', samples=16))[::-1]
        np.testing.assert_allclose(frame.rgba[..., :3], ref, rtol=1e-4, atol=1e-5 * ref.max())
    finally:
        w.close()


# -- incremental updates --------------------------------------------------------------------

def test_moved_and_edited_lights_are_exported_alone(vp, empty_scene, updates):
    """Each light change re-exports that light only (area lights and suns: the few that share the
    random sequence), written in place: the arrays equal a full export of the same state."""
    light_scene()
    sy = fresh(vp)
    updates.take()
    base = dict(sy.work)
    ob = bpy.data.objects
    edits = [
        ("single point moved", lambda: setattr(ob["P3"], "location", (0.3, -0.2, 2.2))),
        ("spot turned", lambda: setattr(ob["Spot"], "rotation_euler", (0.3, 0.0, 0.5))),
        ("point power (light data)", lambda: setattr(ob["P7"].data, "energy", 250.0)),
        ("area light moved", lambda: setattr(ob["Area"], "location", (0.4, 0.4, 2.0))),
        ("sun angle", lambda: setattr(ob["Sun"].data, "angle", 0.2)),
        ("two singles at once", lambda: (setattr(ob["P0"], "location", (1, 1, 1)),
                                         setattr(ob["P1"].data, "color", (1.0, 0.2, 0.2)))),
    ]
    for what, edit in edits:
        edit()
        full_before = sy.work["light_exports_full"]
        versions = dict(sy.versions)
        assert sy.update(depsgraph(), updates.take()), what
        assert sy.work["light_exports_full"] == full_before, f"{what}: exported all lights"
        assert_lights_equal(sy.blender_lights, fresh(vp).blender_lights)
        assert sy.versions["lights"] == versions["lights"] + 1, what
        assert all(sy.versions[k] == versions[k] for k in ("geometry", "materials", "world", "settings")), what
        assert sy.work["mesh_exports"] == base["mesh_exports"], f"{what}: exported the meshes"
    assert sy.work["light_exports_partial"] == len(edits)
    # The sequenced lights re-export as a block; singles alone: far fewer points than full exports.
    per_full = len(sy.blender_lights)
    assert sy.work["light_points_exported"] - base["light_points_exported"] < len(edits) * per_full / 2

    # A point light gaining a radius becomes a sequenced light: the layout changes, full export.
    ob["P5"].data.shadow_soft_size = 0.1
    assert sy.update(depsgraph(), updates.take())
    assert sy.work["light_exports_full"] == base["light_exports_full"] + 1
    assert_lights_equal(sy.blender_lights, fresh(vp).blender_lights)


def test_light_change_rebuilds_only_lights_and_trees(vp, empty_scene, updates):
    """The render thread rebuilds only the lights (Renderer.rebuild_lights) and its image equals
    a renderer built from scratch for the new state."""
    sc = light_scene()
    view = camera_view(vp, sc)
    updates.take()
    sy = fresh(vp)
    w = Watched(vp)
    s = w.session
    try:
        w.final(sy.snapshot(), view)
        bpy.data.objects["P2"].location = (0.5, 0.5, 1.0)
        bpy.data.objects["Area"].data.energy = 200.0
        sy.update(depsgraph(), updates.take())
        frame = w.final(sy.snapshot())
        assert s.rebuilds["renderer"] == 1 and s.rebuilds["lights"] == 1 and s.rebuilds["materials"] == 0
        ref, _ = run_to_final(vp, fresh(vp).snapshot(), view)
        np.testing.assert_array_equal(frame.rgba, ref.rgba)
        # The view alone re-traces: nothing rebuilt.
        sc.camera.location.z += 0.3
        w.final(view=camera_view(vp, sc))
        assert s.rebuilds["renderer"] == 1 and s.rebuilds["lights"] == 1
    finally:
        w.close()


def test_objects_and_materials_read_only_what_changed(vp, empty_scene, updates):
    """A moved object is transformed again from its cached geometry (nothing read); an edited
    one is read again alone; a material edit reads materials, not geometry, and the render
    thread keeps its Embree scenes. Each state equals a full export."""
    sc = light_scene()
    box = bpy.data.objects["Box"]
    view = camera_view(vp, sc)
    updates.take()
    sy = fresh(vp)
    w = Watched(vp)
    s = w.session
    try:
        w.final(sy.snapshot(), view)
        read0 = sy.work["objects_read"]
        box.location.x -= 0.4
        sy.update(depsgraph(), updates.take())
        assert sy.work["objects_read"] == read0, "a move read the geometry again"
        np.testing.assert_array_equal(sy.mesh.vertices, fresh(vp).mesh.vertices)
        box.data.vertices[0].co.z += 0.2
        box.data.update()
        sy.update(depsgraph(), updates.take())
        assert sy.work["objects_read"] == read0 + 1, "an edit of one object read more (or nothing)"
        np.testing.assert_array_equal(sy.mesh.vertices, fresh(vp).mesh.vertices)
        w.final(sy.snapshot())
        lights_exported = sy.work["light_exports_full"] + sy.work["light_exports_partial"]
        geometry = sy.versions["geometry"]
        mat = bpy.data.materials["White"]
        mat.node_tree.nodes["Diffuse BSDF"].inputs["Color"].default_value = (0.2, 0.7, 0.3, 1.0)
        sy.update(depsgraph(), updates.take())
        assert sy.versions["geometry"] == geometry and sy.work["objects_read"] == read0 + 1
        assert sy.work["light_exports_full"] + sy.work["light_exports_partial"] == lights_exported
        np.testing.assert_allclose(sy.mesh.albedo[0], (0.2, 0.7, 0.3), rtol=1e-6)
        rebuilt = dict(s.rebuilds)
        frame = w.final(sy.snapshot())
        assert s.rebuilds["materials"] == rebuilt["materials"] + 1 and s.rebuilds["renderer"] == rebuilt["renderer"]
        ref, _ = run_to_final(vp, fresh(vp).snapshot(), view)
        np.testing.assert_array_equal(frame.rgba, ref.rgba)
    finally:
        w.close()


def test_added_hidden_and_deleted_objects(vp, empty_scene, updates):
    sc = light_scene()
    updates.take()
    sy = fresh(vp)
    tris = len(sy.mesh.triangles)
    S.add_box("Extra", (0.3, 0.3, 0.3), (-1.0, -1.0, 0.15), bpy.data.materials["White"])
    sy.update(depsgraph(), updates.take())
    assert len(sy.mesh.triangles) == tris + 12
    bpy.data.objects["Extra"].hide_set(True)
    sy.update(depsgraph(), updates.take())
    assert len(sy.mesh.triangles) == tris
    n = len(sy.blender_lights)
    S.add_light('POINT', (0, 0, 3), 10.0, shadow_soft_size=0.0).name = "Late"
    sy.update(depsgraph(), updates.take())
    assert len(sy.blender_lights) == n + 1
    bpy.data.objects.remove(bpy.data.objects["Late"])
    sy.update(depsgraph(), updates.take())
    assert_lights_equal(sy.blender_lights, fresh(vp).blender_lights)
    np.testing.assert_array_equal(sy.mesh.triangles, fresh(vp).mesh.triangles)
    assert sc.lightcuts.area_light_samples == 8


def test_settings_re_export_only_what_they_feed(vp, empty_scene, updates):
    sc = light_scene()
    updates.take()
    sy = fresh(vp)
    work, versions = dict(sy.work), dict(sy.versions)
    sc.lightcuts.error_ratio = 0.05
    assert sy.update(depsgraph(), updates.take())
    assert sy.settings.error_ratio == pytest.approx(0.05)
    assert dict(sy.work) == work, "a render-only setting exported something"
    assert sy.versions["settings"] == versions["settings"] + 1 and sy.versions["lights"] == versions["lights"]
    sc.lightcuts.area_light_samples = 4
    sy.update(depsgraph(), updates.take())
    assert sy.work["light_exports_full"] == work["light_exports_full"] + 1
    assert sy.work["mesh_exports"] == work["mesh_exports"]
    assert_lights_equal(sy.blender_lights, fresh(vp).blender_lights)


def test_world_edits_and_the_baked_world_arriving(vp, empty_scene, updates, monkeypatch, tmp_path):
    """A constant world edit re-exports the world alone. A world that needs the Cycles bake gets
    the in-process stand-in at once and a bake job; the stand-in (the environment texture sampled
    in Blender's process) agrees with Cycles' bake, and once baked the world comes from the cache."""
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))  # an empty bake cache
    sc = light_scene()
    updates.take()
    sy = fresh(vp)
    w0 = sy.versions["world"]
    world = sc.world
    world.node_tree.nodes["Background"].inputs["Strength"].default_value = 0.5
    world.node_tree.nodes["Background"].inputs["Color"].default_value = (0.2, 0.3, 0.4, 1.0)
    sy.update(depsgraph(), updates.take())
    assert sy.world.kind == 'CONSTANT' and sy.versions["world"] == w0 + 1 and sy.world_job is None
    np.testing.assert_allclose(sy.world.constant, (0.1, 0.15, 0.2), rtol=1e-6)
    # An HDRI rotated by a Mapping node; a rotation no other test uses, so that the bake cache misses.
    nt = world.node_tree
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = bpy.data.images.load(str(pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" /
                                         "world" / "forest.exr"))
    coord, mapping = nt.nodes.new('ShaderNodeTexCoord'), nt.nodes.new('ShaderNodeMapping')
    mapping.inputs['Rotation'].default_value = (0.1, -0.2, 2.345678)
    nt.links.new(coord.outputs['Generated'], mapping.inputs['Vector'])
    nt.links.new(mapping.outputs['Vector'], env.inputs['Vector'])
    nt.links.new(env.outputs['Color'], nt.nodes["Background"].inputs['Color'])
    sc.lightcuts.environment_resolution = 256
    sy.update(depsgraph(), updates.take())
    assert sy.world.kind == 'MAP' and sy.world_job is not None and "until Cycles has baked it" in sy.world.warnings[0]
    stand_in = sy.world.env_map
    job = sy.world_job
    job.run()
    assert sy.world_baked(job, sy.world_from_bake(job))
    assert sy.world_job is None and not any("until" in w for w in sy.world.warnings)
    baked = sy.world.env_map
    # What the bake thread made of the bake is what a full export makes of it (from the cache now).
    we, wl = vp.world.export_world(world, sc.frame_current, sc.lightcuts.environment_lights, 256)
    assert we.cached
    np.testing.assert_array_equal(baked, we.env_map)
    assert_lights_equal(sy.world_lights, wl)
    # Cycles' bake carries its own noise (8 samples per map pixel of a leafy HDRI): measured mean
    # within 1%, correlation 0.97, median pixel 2%.
    np.testing.assert_allclose(stand_in.mean((0, 1)), baked.mean((0, 1)), rtol=0.03)
    # The bake keeps the HDRI's own width (export.world.environment_width); the stand-in is
    # narrower: compare at the stand-in's pixels (box means of the baked map).
    k = baked.shape[1] // stand_in.shape[1]
    assert k >= 1 and baked.shape[0] == k * stand_in.shape[0]
    lumb = baked.sum(-1).reshape(stand_in.shape[0], k, stand_in.shape[1], k).mean((1, 3))
    lum = stand_in.sum(-1)
    assert np.corrcoef(lum.ravel(), lumb.ravel())[0, 1] > 0.95
    rel = np.abs(lum - lumb) / np.maximum(lumb, 1e-3 * lumb.max())
    assert np.median(rel) < 0.05, f"stand-in vs Cycles: median pixel {np.median(rel):.3f}"


def test_quick_bake_never_starts_a_process(vp, empty_scene, monkeypatch):
    """Thumbnails' world evaluator: no child process for any world (sky texture included)."""
    def refuse(*a, **k):
        raise AssertionError("a child process was started")
    monkeypatch.setattr(subprocess, "run", refuse)
    monkeypatch.setattr(subprocess, "Popen", refuse)
    sc = S.plane_scene((8, 8))
    nt = sc.world.node_tree
    sky = nt.nodes.new('ShaderNodeTexSky')
    sky.sky_type = S.blender_env.compat.sky_type('SINGLE_SCATTERING')
    nt.links.new(sky.outputs['Color'], nt.nodes["Background"].inputs['Color'])
    nt.nodes["Background"].inputs["Strength"].default_value = 1.0
    sc.world.color = (0.3, 0.4, 0.5)
    we, lights = vp.world.export_world(sc.world, 1, 64, 256, bake=vp.addon.preview.bake)
    assert we.kind == 'MAP' and len(lights) and np.allclose(we.env_map.mean((0, 1)), (0.3, 0.4, 0.5), rtol=1e-3)


# -- thumbnails, through Blender's own preview render ---------------------------------------

PREVIEW_SCRIPT = r'''
import json, os, subprocess, sys, time
sys.path.insert(0, sys.argv[1])
import blender_env, bpy
import numpy as np
mod = blender_env.install_extension()
def refuse(*a, **k):
    raise AssertionError("a thumbnail started a child process")
subprocess.run = subprocess.Popen = refuse
eng = sys.modules[mod.__name__ + ".engine"]
calls = []
orig = eng.LightcutsRenderEngine._render
def spy(self, dg):
    stats = orig(self, dg)
    calls.append(dict(preview=bool(self.is_preview), size=[self.resolution_x, self.resolution_y],
                      error_ratio=stats.error_ratio, seconds=stats.render_seconds, world=stats.world))
    return stats
eng.LightcutsRenderEngine._render = spy
bpy.ops.wm.read_homefile(use_empty=True)
blender_env.install_extension()
sc = bpy.context.scene
sc.render.engine = 'LIGHTCUTS'
mat = bpy.data.materials.new("Thumb")
tree = blender_env.compat.ensure_shader_tree(mat)
tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.8, 0.2, 0.1, 1.0)
world = bpy.data.worlds.new("ThumbWorld")
nt = blender_env.compat.ensure_shader_tree(world)
env = nt.nodes.new('ShaderNodeTexEnvironment')
env.image = bpy.data.images.load(os.path.join(bpy.utils.system_resource('DATAFILES'), "studiolights", "world",
                                              "sunset.exr"))
nt.links.new(env.outputs['Color'], nt.nodes["Background"].inputs['Color'])
light = bpy.data.lights.new("ThumbLight", 'AREA')
out = {}
for idb in (mat, world, light):
    n = len(calls)
    with bpy.context.temp_override(id=idb):
        bpy.ops.ed.lib_id_generate_preview()
    t0 = time.time()
    while time.time() - t0 < 120:
        px = np.array(idb.preview.image_pixels_float[:], np.float32)
        if len(calls) > n and px.size and px.max() > 0:
            break
        time.sleep(0.2)
    out[type(idb).__name__] = dict(calls=calls[n:], mean=float(px.reshape(-1, 4)[:, :3].mean()) if px.size else 0.0,
                                   size=list(idb.preview.image_size))
json.dump(out, open(sys.argv[2], "w"))
sys.stdout.flush()
os._exit(0)  # the preview job's thread keeps a bpy module process from exiting
'''


def test_thumbnails_render_small_and_without_a_child_process(addon, tmp_path):
    """Material, world and light previews through Blender's preview render (in a process of its
    own): rendered by Lightcuts as previews with the thumbnail settings, not black, and no child
    process (subprocess is made to fail in that process)."""
    script, out = tmp_path / "preview.py", tmp_path / "preview.json"
    script.write_text(PREVIEW_SCRIPT)
    tools = pathlib.Path(__file__).resolve().parent.parent / "tools"
    r = subprocess.run([sys.executable, str(script), str(tools), str(out)], capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0 and out.exists(), r.stdout[-3000:] + r.stderr[-3000:]
    res = json.loads(out.read_text())
    for kind in ("Material", "World", "AreaLight"):
        got = res[kind]
        assert got["calls"], f"{kind}: Lightcuts rendered no preview"
        assert all(c["preview"] and c["error_ratio"] == addon.preview.THUMBNAIL["error_ratio"] for c in got["calls"])
        assert got["mean"] > 0.01, f"{kind}: the thumbnail is black"
    assert res["World"]["calls"][0]["world"]["kind"] == 'MAP'
