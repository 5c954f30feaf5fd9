"""Hostile but realistic scenes (issue 15), and a runner that renders one of them in a process
of its own, so that a crash of Blender fails a test instead of killing pytest.

    python tests/hostile.py CASE ENGINE OUT_DIR [KEY=VALUE ...]

ENGINE is LIGHTCUTS, REFERENCE, RECONSTRUCTION or CYCLES (direct light, 64 samples unless
`samples=N`). Writes OUT_DIR/result.json (`status`: 'ok' | 'error' (the render raised, with
the message Blender reported) | 'no-file', the engine's stats, the report lines printed) and,
when a frame was written, OUT_DIR/render.exr. KEY=VALUE pairs set `scene.lightcuts` options
`threads=N` sets Blender's Performance > Threads; `frame=N` or `samples=N`.
"""
import json
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "tools"))
sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import blender_env  # noqa: E402  (before bpy)
import bpy  # noqa: E402
import scenes  # noqa: E402
from scenes import add_box, add_camera, add_light, add_mesh, add_plane, diffuse_material  # noqa: E402

RES = (32, 24)


def _base(light=True, box=True):
    """A white plane with a box, seen from above, lit by a point light."""
    sc = scenes.new_scene(RES)
    white = diffuse_material("White", (0.8, 0.8, 0.8))
    add_plane(10.0, white)
    if box:
        add_box("Box", (1.0, 1.0, 1.0), (0.0, 0.0, 0.5), white)
    if light:
        add_light('POINT', (1.5, -1.5, 3.0), 800.0)
    add_camera((0.0, -5.0, 5.0), (0.0, 0.0, 0.3), lens=30.0)
    return sc


def base():
    """The plain scene every case starts from."""
    return _base()


def _principled(name, **inputs):
    m = bpy.data.materials.new(name)
    nt = blender_env.compat.ensure_shader_tree(m)
    p = next(n for n in nt.nodes if n.bl_idname == 'ShaderNodeBsdfPrincipled')
    for k, v in inputs.items():
        blender_env.compat.node_input(p, k).default_value = v
    return m, p


def _float_image(name, rgba):
    """A float image (h, w, 4) with the given pixels (may hold NaN/Inf)."""
    h, w, _ = rgba.shape
    img = bpy.data.images.new(name, w, h, alpha=True, float_buffer=True)
    img.pixels.foreach_set(rgba.astype("float32").ravel())
    img.pack()
    return img


def _textured(mat_name, img, socket):
    """Principled material whose `socket` is an Image Texture of `img`."""
    m, p = _principled(mat_name)
    nt = m.node_tree
    t = nt.nodes.new('ShaderNodeTexImage')
    t.image = img
    t.interpolation = 'Closest'
    nt.links.new(t.outputs['Color'], blender_env.compat.node_input(p, socket))
    return m, p


# -- crashes -------------------------------------------------------------------------------

def nan_vertex():
    sc = _base()
    white = bpy.data.materials["White"]
    add_mesh("Broken", [(2, 0, 0.1), (3, 0, 0.1), (float("nan"), 1, 0.1), (2, 1, 0.1)], [(0, 1, 2, 3)], white)
    add_mesh("Good", [(-3, 0, 0.1), (-2, 0, 0.1), (-2, 1, 0.1)], [(0, 1, 2)], white)
    return sc


def inf_location():
    sc = _base()
    ob = add_box("Far", (0.3, 0.3, 0.3), (0, 0, 0), bpy.data.materials["White"])
    ob.location = (float("inf"), 0.0, 0.0)
    return sc


def zero_scale_axis():
    sc = _base(box=False)
    ob = add_box("Flat", (1.0, 1.0, 1.0), (0.0, 0.0, 0.6), bpy.data.materials["White"])
    ob.scale = (1.0, 1.0, 0.0)  # a square at z = 0.6: Cycles renders it, and its shadow
    return sc


def zero_scale_instance():
    sc = _base()
    coll = bpy.data.collections.new("Src")
    src = bpy.data.objects["Box"]
    sc.collection.objects.unlink(src)
    coll.objects.link(src)
    for i, s in enumerate((1.0, 0.0)):
        inst = bpy.data.objects.new(f"Inst{i}", None)
        inst.instance_type = 'COLLECTION'
        inst.instance_collection = coll
        inst.location = (2.0 * i - 1.0, 0.0, 0.0)
        inst.scale = (s, s, s)
        sc.collection.objects.link(inst)
    return sc


def hair_curves():
    sc = _base()
    curves = bpy.data.hair_curves.new("Hair") if hasattr(bpy.data, "hair_curves") else None
    if curves is None:
        raise SystemExit("no hair curves in this Blender")
    curves.add_curves([4] * 10)
    pos = [(0.1 * (i % 10) - 0.5, -1.5, 0.3 * k) for i in range(10) for k in range(4)]
    curves.attributes["position"].data.foreach_set("vector", [c for p in pos for c in p])
    ob = bpy.data.objects.new("Hair", curves)
    sc.collection.objects.link(ob)
    return sc


def point_cloud():
    """A PointCloud object whose points come from a Geometry Nodes Points node."""
    sc = _base()
    ob = bpy.data.objects.new("Points", bpy.data.pointclouds.new("Points"))
    sc.collection.objects.link(ob)
    tree = _gn_tree("MakePoints")
    pts = tree.nodes.new('GeometryNodePoints')
    pts.inputs['Count'].default_value = 40
    pts.inputs['Radius'].default_value = 0.08
    rnd = tree.nodes.new('FunctionNodeRandomValue')
    rnd.data_type = 'FLOAT_VECTOR'
    rnd.inputs['Min'].default_value = (-1.5, -2.0, 0.1)
    rnd.inputs['Max'].default_value = (1.5, -1.0, 0.6)
    tree.links.new(rnd.outputs['Value'], pts.inputs['Position'])
    tree.links.new(pts.outputs['Points'], tree.nodes['Group Output'].inputs[0])
    ob.modifiers.new("MakePoints", 'NODES').node_group = tree
    return sc


def _gn_tree(name):
    tree = bpy.data.node_groups.new(name, 'GeometryNodeTree')
    tree.interface.new_socket("Geometry", in_out='INPUT', socket_type='NodeSocketGeometry')
    tree.interface.new_socket("Geometry", in_out='OUTPUT', socket_type='NodeSocketGeometry')
    tree.nodes.new('NodeGroupInput').name = 'Group Input'
    tree.nodes.new('NodeGroupOutput').name = 'Group Output'
    return tree


def gn_points():
    """A mesh turned into points by a Geometry Nodes modifier (Mesh to Points)."""
    sc = _base()
    tree = _gn_tree("ToPoints")
    mp = tree.nodes.new('GeometryNodeMeshToPoints')
    mp.inputs['Radius'].default_value = 0.1
    tree.links.new(tree.nodes['Group Input'].outputs[0], mp.inputs['Mesh'])
    tree.links.new(mp.outputs['Points'], tree.nodes['Group Output'].inputs[0])
    bpy.data.objects["Box"].modifiers.new("ToPoints", 'NODES').node_group = tree
    return sc


def nan_base_colour():
    sc = _base()
    m, _ = _principled("NaNColour", **{"Base Color": (float("nan"), 0.5, 0.5, 1.0)})
    bpy.data.objects["Box"].data.materials[0] = m
    return sc


def nan_texels():
    sc = _base()
    px = __import__("numpy").full((8, 8, 4), 0.5)
    px[2:4, 2:6, :3] = float("nan")
    px[5, 5, 0] = float("inf")
    img = _float_image("NaNTexels", px)
    m, _ = _textured("NaNTexture", img, "Base Color")
    bpy.data.objects["Plane"].data.materials[0] = m
    _uv(bpy.data.objects["Plane"])
    return sc


def ior_zero():
    sc = _base()
    m, _ = _principled("IOR0", IOR=0.0, Roughness=0.3)
    bpy.data.objects["Box"].data.materials[0] = m
    return sc


# -- silently wrong --------------------------------------------------------------------------

def mirrored():
    sc = _base(box=False)
    for i, sx in enumerate((1.0, -1.0)):
        ob = add_box(f"Box{i}", (1.0, 1.0, 1.0), (2.2 * i - 1.1, 0.0, 0.5), bpy.data.materials["White"])
        ob.scale = (sx, 1.0, 1.0)
    return sc


def stray_triangle():
    sc = _base()
    add_mesh("Stray", [(1e7, 0, 0), (1e7 + 0.01, 0, 0), (1e7, 0.01, 0)], [(0, 1, 2)], bpy.data.materials["White"])
    return sc


def border_1px():
    sc = _base()
    r = sc.render
    r.use_border, r.use_crop_to_border = True, False
    r.border_min_x, r.border_max_x = 16 / 32, 17 / 32
    r.border_min_y, r.border_max_y = 12 / 24, 13 / 24
    return sc


def border_float32():
    """A border whose top edge, times the height, rounds differently in float32 and float64:
    float32(14/24) * 24 is 14 in float32 arithmetic (Blender's) and 13.99999... in float64."""
    sc = _base()
    r = sc.render
    r.use_border, r.use_crop_to_border = True, False
    r.border_min_x, r.border_max_x = 0.25, 0.75
    r.border_min_y, r.border_max_y = 0.1, 0.5833333134651184
    return sc


def emission_overflow():
    sc = _base()
    m = bpy.data.materials.new("Blinding")
    nt = blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    e = nt.nodes.new('ShaderNodeEmission')
    e.inputs['Strength'].default_value = 3e38
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(e.outputs[0], out.inputs['Surface'])
    add_mesh("Lamp", [(-3, 2, 2), (-2.5, 2, 2), (-2.5, 2.5, 2), (-3, 2.5, 2)], [(3, 2, 1, 0)], m)
    return sc


def emission_overflow_hidden():
    """The 3e38 lamp inside a closed box: it lights nothing, so the image must be the image
    without it (its overflowing power must not poison the light tree or the other lamp)."""
    sc = emission_overflow()
    add_box("Cover", (1.2, 1.2, 1.2), (-2.75, 2.25, 2.0), bpy.data.materials["White"])
    return sc


def zero_scale_axis_equivalent():
    """What `zero_scale_axis` means geometrically: a 1 m square at z = 0.6."""
    sc = _base(box=False)
    add_mesh("Square", [(-0.5, -0.5, 0.6), (0.5, -0.5, 0.6), (0.5, 0.5, 0.6), (-0.5, 0.5, 0.6)], [(0, 1, 2, 3)],
             bpy.data.materials["White"])
    return sc


def coincident_lights():
    """1000 point lights at one place (a zero-size cluster, equal representatives)."""
    sc = _base(light=False)
    for _ in range(1000):
        add_light('POINT', (1.5, -1.5, 3.0), 0.8)
    return sc


def degenerate_mesh():
    """Zero-area, duplicated and non-manifold faces, an isolated vertex, a loose edge."""
    sc = _base()
    w = bpy.data.materials["White"]
    v = [(2, 0, 0.2), (3, 0, 0.2), (3, 1, 0.2), (2, 1, 0.2), (2.5, 0.5, 0.2), (2, 0, 0.2), (4, 4, 4), (2, 0, 1.2)]
    f = [(0, 1, 2, 3), (0, 1, 2, 3), (0, 4, 5), (0, 1, 7), (0, 3, 7), (1, 2, 7)]
    add_mesh("Degenerate", v, f, w)
    return sc


def many_lights():
    """100,000 point lights over the plane: one light instanced on the vertices of a mesh."""
    import numpy as np
    sc = _base(light=False)
    pts = np.random.default_rng(1).uniform((-5, -5, 0.5), (5, 5, 3.0), (100_000, 3))
    me = bpy.data.meshes.new("LightPoints")
    me.vertices.add(len(pts))
    me.vertices.foreach_set("co", pts.ravel())
    holder = bpy.data.objects.new("LightPoints", me)
    holder.instance_type = 'VERTS'
    sc.collection.objects.link(holder)
    light = bpy.data.lights.new("L", 'POINT')
    light.energy = 0.02
    ob = bpy.data.objects.new("L", light)
    ob.parent = holder
    sc.collection.objects.link(ob)
    return sc


def million_triangles():
    sc = _base()
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=708, y_subdivisions=708, size=4.0, location=(0, 0, 0.05))
    bpy.context.active_object.data.materials.append(bpy.data.materials["White"])
    return sc


def _scaled(s, power):
    """`_base` scaled by s with the point light's power scaled by power."""
    sc = _base()
    for ob in list(sc.objects):
        ob.location = tuple(s * c for c in ob.location)
        if ob.type == 'MESH':
            ob.scale = (s, s, s)
        if ob.type == 'LIGHT':
            ob.data.energy *= power
        if ob.type == 'CAMERA':
            ob.data.clip_start *= s
            ob.data.clip_end *= s
    return sc


def power_tiny():
    return _scaled(1.0, 1e-20 / 800.0)


def power_huge():
    return _scaled(1.0, 1e20 / 800.0)


def scene_scale_1e5():
    return _scaled(1e5, 1e10)  # the image stays the same: irradiance goes with power / distance^2


def scene_scale_1e_4():
    return _scaled(1e-4, 1e-8)


# -- refused ---------------------------------------------------------------------------------

def sun_zero_scale():
    sc = _base()
    ob = add_light('SUN', (0, 0, 5), 3.0, rotation=(0.3, 0.2, 0.0))
    ob.scale = (0.0, 0.0, 0.0)
    return sc


def spot_zero_scale():
    sc = _base()
    ob = add_light('SPOT', (0, 0, 4), 500.0, spot_size=0.8)
    ob.scale = (0.0, 0.0, 0.0)
    return sc


def negative_power():
    sc = _base()
    add_light('POINT', (-1.5, 1.5, 2.0), -300.0)
    return sc


def nan_emission_texels():
    import numpy as np
    sc = _base()
    px = np.full((4, 4, 4), 1.0)
    px[1, 1, :3] = float("nan")
    img = _float_image("NaNEmission", px)
    m = bpy.data.materials.new("NaNGlow")
    nt = blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    e = nt.nodes.new('ShaderNodeEmission')
    e.inputs['Strength'].default_value = 20.0
    t = nt.nodes.new('ShaderNodeTexImage')
    t.image = img
    t.interpolation = 'Closest'
    nt.links.new(t.outputs['Color'], e.inputs['Color'])
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(e.outputs[0], out.inputs['Surface'])
    ob = add_mesh("Glow", [(-3, 1, 1.5), (-2, 1, 1.5), (-2, 2, 1.5), (-3, 2, 1.5)], [(3, 2, 1, 0)], m)
    _uv(ob)
    return sc


def nan_world_strength():
    sc = _base()
    w = bpy.data.worlds.new("NaNWorld")
    bg = blender_env.compat.ensure_shader_tree(w).nodes.get("Background")
    bg.inputs["Color"].default_value = (0.2, 0.3, 0.4, 1.0)
    bg.inputs["Strength"].default_value = float("nan")
    sc.world = w
    return sc


def _uv(ob):
    me = ob.data
    if not me.uv_layers:
        me.uv_layers.new(name="UVMap")
    n = len(me.loops)
    uv = [(0, 0), (1, 0), (1, 1), (0, 1)] * (n // 4 + 1)
    me.uv_layers.active.uv.foreach_set("vector", [c for p in uv[:n] for c in p])


# -- render ----------------------------------------------------------------------------------

CASES = {f.__name__: f for f in (
    nan_vertex, inf_location, zero_scale_axis, zero_scale_instance, hair_curves, point_cloud, gn_points,
    nan_base_colour, nan_texels, ior_zero, mirrored, stray_triangle, border_1px, border_float32,
    emission_overflow, emission_overflow_hidden, zero_scale_axis_equivalent, coincident_lights, degenerate_mesh,
    many_lights, million_triangles, power_tiny, power_huge, scene_scale_1e5, scene_scale_1e_4, sun_zero_scale,
    spot_zero_scale, negative_power, nan_emission_texels, nan_world_strength, base)}


def run(case, engine, out_dir, options):
    out = pathlib.Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    addon = blender_env.install_extension()
    sc = CASES[case]()
    samples = int(options.pop("samples", 64))
    if "frame" in options:
        sc.frame_set(int(options.pop("frame")))
    if options.pop("noborder", None):
        sc.render.use_border = False
    if options.pop("break_core", None):
        sys.modules["lightcuts_core"] = None  # `import lightcuts_core` now raises ImportError
    if options.pop("inject_bug", None):
        def bug(*a, **k):
            raise ZeroDivisionError("injected")
        addon.engine.export_meshes = bug
    exr = out / "render.exr"
    result = {"case": case, "engine": engine}
    if engine == 'CYCLES':
        scenes.render_cycles_settings(sc, samples=samples)
    else:
        sc.render.engine = 'LIGHTCUTS'
        sc.lightcuts.integrator = engine
        if "threads" in options:
            scenes.set_threads(sc, int(options.pop("threads")))
        if "indirect_bounces" in options:
            options.setdefault("use_cycles_bounces", False)  # the engine's own count, as named
        for k, v in options.items():
            cur = getattr(sc.lightcuts, k)
            setattr(sc.lightcuts, k, type(cur)(v))
    blender_env.compat.set_file_format(sc.render.image_settings, 'OPEN_EXR_MULTILAYER')
    sc.render.image_settings.color_depth = '32'
    sc.render.filepath = str(exr)
    addon.engine.LAST_STATS = {}
    try:
        bpy.ops.render.render(write_still=True)
        result["status"] = "ok" if exr.exists() else "no-file"
    except RuntimeError as e:
        result["status"] = "error"
        result["message"] = str(e)
    result["stats"] = addon.engine.LAST_STATS
    (out / "result.json").write_text(json.dumps(result, default=str))


if __name__ == "__main__":
    args = sys.argv[1:]
    opts = dict(a.split("=", 1) for a in args[3:])
    run(args[0], args[1], args[2], opts)
    sys.stdout.flush()
    blender_env.shutdown()
