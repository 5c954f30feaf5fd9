"""Small test scenes and render helpers shared by the tests.

Images are returned as numpy arrays read back from the EXR files Blender writes,
top row first, linear scene-referred values (never through a view transform)."""
import pathlib
import tempfile

import blender_env
import bpy
from exr_io import read_exr  # noqa: F401  (re-exported for the tests)


def diffuse_material(name, rgb):
    m = bpy.data.materials.new(name)
    nt = blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    d = nt.nodes.new('ShaderNodeBsdfDiffuse')
    d.inputs['Color'].default_value = (*rgb, 1.0)
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(d.outputs[0], out.inputs['Surface'])
    return m


def principled_material(name, base, metallic, roughness):
    """A Principled BSDF material (sample_blends/make_scenes.py's helper: one definition)."""
    import sys
    sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "sample_blends"))
    import make_scenes
    return make_scenes.principled(name, base, metallic, roughness)


def add_mesh(name, verts, faces, mat, location=(0, 0, 0), rotation=(0, 0, 0)):
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    ob = bpy.data.objects.new(name, me)
    ob.location, ob.rotation_euler = location, rotation
    if mat is not None:
        me.materials.append(mat)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def add_plane(size, mat, z=0.0):
    h = size / 2
    return add_mesh("Plane", [(-h, -h, z), (h, -h, z), (h, h, z), (-h, h, z)], [(0, 1, 2, 3)], mat)


def add_box(name, size, location, mat, rz=0.0):
    sx, sy, sz = (s / 2 for s in size)
    v = [(x, y, z) for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)]
    f = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return add_mesh(name, v, f, mat, location, (0, 0, rz))


def add_light(ltype, location, energy, rotation=(0, 0, 0), color=(1, 1, 1), **kw):
    L = bpy.data.lights.new("Light", ltype)
    L.energy = energy
    L.color = color
    for k, v in kw.items():
        setattr(L, k, v)
    ob = bpy.data.objects.new("Light", L)
    ob.location, ob.rotation_euler = location, rotation
    bpy.context.scene.collection.objects.link(ob)
    return ob


def add_camera(location, target, lens=35.0, ortho_scale=None):
    from mathutils import Vector
    cam = bpy.data.cameras.new("Camera")
    if ortho_scale is not None:
        cam.type = 'ORTHO'
        cam.ortho_scale = ortho_scale
    else:
        cam.lens = lens
    ob = bpy.data.objects.new("Camera", cam)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    ob.rotation_euler = (Vector(target) - Vector(location)).to_track_quat('-Z', 'Y').to_euler()
    bpy.context.scene.camera = ob
    return ob


def direct_light_only(scene):
    """The scene's Light Paths ask for direct light only (Max Bounces 0), as the sample scenes
    do: Lightcuts takes its bounce count from them by default, and most tests compare direct
    light with Cycles."""
    scene.cycles.max_bounces = 0
    return scene


def new_scene(res=(48, 36)):
    sc = direct_light_only(blender_env.empty_scene())
    sc.render.resolution_x, sc.render.resolution_y = res
    sc.render.resolution_percentage = 100
    blender_env.black_world(sc)
    return one_sample(sc)


def one_sample(sc):
    """Tests say how many samples they take: one, not the add-on's default of 128 with adaptive
    sampling (a test that wants more, or adaptive sampling, sets it)."""
    if hasattr(sc, "lightcuts"):
        sc.lightcuts.samples = 1
        sc.lightcuts.adaptive_threshold = 0.0
    return sc


def plane_scene(res=(48, 36), occluder=True):
    """A 10 m diffuse plane (albedo 0.8) seen from above at an angle, with a box on it."""
    sc = new_scene(res)
    white = diffuse_material("White", (0.8, 0.8, 0.8))
    add_plane(10.0, white)
    if occluder:
        add_box("Box", (0.6, 0.6, 0.6), (0.3, 0.4, 0.3), white, rz=0.4)
    add_camera((0.0, -4.0, 4.5), (0.0, 0.3, 0.0), lens=30.0)
    return sc


def render_to_exr(scene, path=None):
    path = pathlib.Path(path or tempfile.mkdtemp(prefix="lc-test-")) / "render.exr"
    blender_env.compat.set_file_format(scene.render.image_settings, 'OPEN_EXR_MULTILAYER')
    scene.render.image_settings.color_depth = '32'
    scene.render.filepath = str(path)
    bpy.ops.render.render(write_still=True)
    return read_exr(path)


def set_threads(scene, threads):
    """Blender's Performance > Threads (what the engine uses): 0 = Auto (all cores)."""
    scene.render.threads_mode = 'AUTO' if not threads else 'FIXED'
    if threads:
        scene.render.threads = int(threads)


def render_lightcuts(scene, integrator='POINTS_REFERENCE', **settings):
    scene.render.engine = 'LIGHTCUTS'
    scene.lightcuts.integrator = integrator
    if "threads" in settings:
        set_threads(scene, settings.pop("threads"))
    if "indirect_bounces" in settings:
        # A test that names a bounce count means the engine's own count (the override).
        settings.setdefault("use_cycles_bounces", False)
    for k, v in settings.items():
        setattr(scene.lightcuts, k, v)
    return render_to_exr(scene)


def render_cycles(scene, samples=256, seed=0, bounces=0, box_filter=False):
    """Direct light only (or `bounces` diffuse bounces: max_bounces = diffuse_bounces =
    bounces, the other kinds 0), point-sampled pixel centres (or, `box_filter`, the mean over
    the pixel, as Lightcuts' pixels with several samples), no denoising (NOTES.md)."""
    render_cycles_settings(scene, samples, seed, bounces)
    if box_filter:
        scene.cycles.pixel_filter_type = 'BOX'
        scene.cycles.filter_width = 1.0
    return render_to_exr(scene)


def render_cycles_settings(scene, samples=256, seed=0, bounces=0):
    """Set `scene` up for `render_cycles` without rendering."""
    scene.render.engine = 'CYCLES'
    c = scene.cycles
    c.device = 'CPU'
    c.samples = samples
    c.seed = seed
    c.use_denoising = False
    c.use_adaptive_sampling = False
    c.filter_width = 0.01
    for attr in ("max_bounces", "diffuse_bounces", "glossy_bounces", "transmission_bounces",
                 "volume_bounces", "transparent_max_bounces"):
        setattr(c, attr, 0)
    if bounces:
        c.max_bounces = c.diffuse_bounces = bounces
        # No clamping, no caustic filter: the reference must be unbiased.
        c.sample_clamp_direct = c.sample_clamp_indirect = 0.0
        c.blur_glossy = 0.0
    c.use_light_tree = True


def rgb(passes):
    return passes["Combined"][..., :3]
