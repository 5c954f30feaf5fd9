"""What the import scripts of the validation scenes share: argument handling, Y-up to Z-up
coordinates, camera, lights, simple materials, world, saving.

An import script runs as `python validate/scenes/<name>/import_scene.py --src DIR --out FILE.blend`
(DIR: the scene's extracted assets, $LC_CACHE/validate/<name>/src); it imports the assets with
Blender's own importers, sets what its SOURCE says it changes, and calls `save`.
"""
import argparse
import math
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "tools"))
import blender_env  # noqa: E402,F401  (private user directory before bpy starts)
import bpy  # noqa: E402
from mathutils import Matrix, Vector  # noqa: E402

compat = blender_env.compat


def start(description, options=()):
    """(source folder, output .blend[, options...]) from the command line; an empty file to
    build in. `options`: (flag, type, default, help) of a script's own variants (for diagnosis;
    the suite builds every scene with the defaults)."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--src", required=True, type=pathlib.Path, help="the scene's extracted assets")
    ap.add_argument("--out", required=True, type=pathlib.Path, help=".blend to write")
    for flag, kind, default, text in options:
        ap.add_argument(flag, type=kind, default=default, help=text)
    a = ap.parse_args()
    bpy.ops.wm.read_factory_settings(use_empty=True)
    extra = [getattr(a, flag.lstrip("-").replace("-", "_")) for flag, *_ in options]
    return (a.src.resolve(), a.out.resolve(), *extra)


def yup(x, y, z):
    """A point of a Y-up file (OBJ/glTF/Mitsuba convention) in Blender's Z-up frame, as the
    OBJ importer's default axes (forward -Z, up Y) place it."""
    return Vector((x, -z, y))


def import_obj(path, **kw):
    """Blender's OBJ importer; returns the new objects."""
    before = set(bpy.data.objects)
    bpy.ops.wm.obj_import(filepath=str(path), **kw)
    return [o for o in bpy.data.objects if o not in before]


def apply_transforms(objects):
    """Bake the objects' transforms into their vertices (identity matrices afterwards), so
    that a vertex's coordinates are its world position, bit for bit, in every renderer."""
    bpy.ops.object.select_all(action='DESELECT')
    for ob in objects:
        ob.select_set(True)
    bpy.context.view_layer.objects.active = objects[0]
    bpy.ops.object.transform_apply(location=True, rotation=True, scale=True)
    bpy.ops.object.select_all(action='DESELECT')


def import_gltf(path, **kw):
    before = set(bpy.data.objects)
    bpy.ops.import_scene.gltf(filepath=str(path), **kw)
    return [o for o in bpy.data.objects if o not in before]


Z_UP = Vector((0, 0, 1))


def shade_flat(objects):
    """Drop custom (file) normals and shade every face flat: shading normal = geometric normal."""
    for ob in objects:
        if ob.data.has_custom_normals:
            with bpy.context.temp_override(object=ob, active_object=ob, selected_objects=[ob]):
                bpy.ops.mesh.customdata_custom_splitnormals_clear()
        ob.data.shade_flat()


def camera(eye, target, fov_deg, up=Z_UP, sensor_fit='VERTICAL', name="Camera"):
    """A perspective camera at `eye` looking at `target`; `fov_deg` along `sensor_fit`."""
    cam = bpy.data.cameras.new(name)
    cam.sensor_fit = sensor_fit
    cam.angle = math.radians(fov_deg)
    cam.clip_start = 0.01
    cam.clip_end = 1e4
    ob = bpy.data.objects.new(name, cam)
    bpy.context.scene.collection.objects.link(ob)
    eye, target = Vector(eye), Vector(target)
    forward = (target - eye).normalized()
    right = forward.cross(Vector(up)).normalized()
    true_up = right.cross(forward)
    # Blender cameras look along their local -Z with +Y up.
    rot = Matrix((right, true_up, -forward)).transposed()
    ob.matrix_world = Matrix.Translation(eye) @ rot.to_4x4()
    bpy.context.scene.camera = ob
    return ob


def point_light(name, location, power, colour=(1, 1, 1), radius=0.0):
    L = bpy.data.lights.new(name, 'POINT')
    L.energy = float(power)
    L.color = colour
    L.shadow_soft_size = float(radius)
    ob = bpy.data.objects.new(name, L)
    ob.location = location
    bpy.context.scene.collection.objects.link(ob)
    return ob


def sphere_light(name, location, radiance_rgb, radius):
    """A Blender point light of `radius` whose sphere has the given radiance (the usual
    'sphere emitter' of path tracers): power P = 4 pi^2 r^2 L, the colour the normalised RGB."""
    peak = max(radiance_rgb)
    colour = tuple(c / peak for c in radiance_rgb)
    return point_light(name, location, 4.0 * math.pi ** 2 * radius ** 2 * peak, colour, radius)


def disk_light(name, location, direction, radius, power, colour=(1, 1, 1)):
    """A disk area light of `radius` at `location` emitting along `direction`."""
    L = bpy.data.lights.new(name, 'AREA')
    L.shape = 'DISK'
    L.size = 2.0 * float(radius)
    L.energy = float(power)
    L.color = colour
    ob = bpy.data.objects.new(name, L)
    ob.location = location
    # Area lights emit along their local -Z.
    ob.rotation_euler = (-Vector(direction)).to_track_quat('Z', 'Y').to_euler()
    bpy.context.scene.collection.objects.link(ob)
    return ob


def principled(name, colour, metallic=0.0, roughness=0.5, specular=0.5, image=None):
    """A Principled BSDF material: constant base colour, or an image texture on the UV map."""
    mat = bpy.data.materials.new(name)
    tree = compat.ensure_shader_tree(mat)
    node = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeBsdfPrincipled')
    node.inputs['Base Color'].default_value = (*colour, 1.0)
    node.inputs['Metallic'].default_value = metallic
    node.inputs['Roughness'].default_value = roughness
    compat.node_input(node, 'Specular IOR Level').default_value = specular
    if image is not None:
        tex = tree.nodes.new('ShaderNodeTexImage')
        tex.image = image
        tree.links.new(tex.outputs['Color'], node.inputs['Base Color'])
    mat.diffuse_color = (*colour, 1.0)
    return mat


def emission_material(name, colour, strength):
    mat = bpy.data.materials.new(name)
    tree = compat.ensure_shader_tree(mat)
    for n in list(tree.nodes):
        if n.bl_idname != 'ShaderNodeOutputMaterial':
            tree.nodes.remove(n)
    out = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputMaterial')
    em = tree.nodes.new('ShaderNodeEmission')
    em.inputs['Color'].default_value = (*colour, 1.0)
    em.inputs['Strength'].default_value = strength
    tree.links.new(em.outputs['Emission'], out.inputs['Surface'])
    return mat


def assign(ob, mat):
    ob.data.materials.clear()
    ob.data.materials.append(mat)


def black_world():
    return blender_env.black_world(bpy.context.scene)


def blender_hdri(name, source_file):
    """Path of one of the HDRIs Blender ships (datafiles/studiolights/world, CC0), checked
    against the `blender: <sha256>  <name>` line of the scene's SOURCE."""
    import hashlib
    path = pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" / "world" / name
    want = [line.split()[1] for line in pathlib.Path(source_file).read_text().splitlines()
            if line.startswith("blender:") and line.split()[-1] == name]
    got = hashlib.sha256(path.read_bytes()).hexdigest()
    if not want or want[0] != got:
        raise SystemExit(f"{path}: sha256 {got}, SOURCE records {want[0] if want else 'nothing'}")
    return path


def hdri_world(path, strength=1.0, rotation_z=0.0):
    """An Environment Texture world (equirectangular), rotated about Z by `rotation_z` radians."""
    world = bpy.data.worlds.new("HDRI")
    tree = compat.ensure_shader_tree(world)
    bg = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeBackground')
    env = tree.nodes.new('ShaderNodeTexEnvironment')
    env.image = bpy.data.images.load(str(path), check_existing=True)
    mapping = tree.nodes.new('ShaderNodeMapping')
    mapping.inputs['Rotation'].default_value = (0.0, 0.0, rotation_z)
    coords = tree.nodes.new('ShaderNodeTexCoord')
    tree.links.new(coords.outputs['Generated'], mapping.inputs['Vector'])
    tree.links.new(mapping.outputs['Vector'], env.inputs['Vector'])
    tree.links.new(env.outputs['Color'], bg.inputs['Color'])
    bg.inputs['Strength'].default_value = strength
    bpy.context.scene.world = world
    return world


def triangles():
    """Triangles of every mesh object (after triangulation of its polygons)."""
    n = 0
    for ob in bpy.context.scene.objects:
        if ob.type == 'MESH':
            ob.data.calc_loop_triangles()
            n += len(ob.data.loop_triangles)
    return n


def save(out, resolution, kind, cycles_samples, note=""):
    """Render resolution (pixels, 100%), the suite's settings of the scene (what it tests, the
    Cycles reference's samples per pixel) as scene properties, then the .blend with paths
    relative to it."""
    sc = bpy.context.scene
    sc["validate_kind"] = kind
    sc["validate_cycles_samples"] = int(cycles_samples)
    sc["validate_triangles"] = triangles()
    sc["validate_note"] = note
    sc.render.resolution_x, sc.render.resolution_y = resolution
    sc.render.resolution_percentage = 100
    sc.render.engine = 'CYCLES'
    out.parent.mkdir(parents=True, exist_ok=True)
    bpy.context.preferences.filepaths.save_version = 0  # no .blend1 backups in the cache
    bpy.ops.wm.save_as_mainfile(filepath=str(out), compress=False)
    try:
        bpy.ops.file.make_paths_relative()
        bpy.ops.wm.save_mainfile()
    except RuntimeError as e:  # noqa: PERF203 (paths stay absolute: the file still opens here)
        print(f"paths left absolute: {e}")
    lights = sum(1 for o in sc.objects if o.type == 'LIGHT')
    print(f"saved {out}: {triangles()} triangles, {lights} lights, {resolution[0]}x{resolution[1]}"
          + (f"; {note}" if note else ""), flush=True)
