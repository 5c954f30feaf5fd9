"""Generate the sample scenes. Run with the project's Python (bpy module):

    .venv/bin/python sample_blends/make_scenes.py [cornell_box spot_and_sun many_lights animated]
        [--out DIR] [--percent N]
    blender -b --python sample_blends/make_scenes.py -- [names] [--out DIR] [--percent N]

Deterministic: the same script gives the same scenes. Runs in every supported Blender (4.2 LTS ..
5.3; version differences through lightcuts_addon/compat.py): Blender 4.x cannot open files saved
by 5.x, so the compatibility run (tools/compat_run.py) generates a copy per version with --out.
The committed .blend files are saved by bpy 5.0.1.
"""
import math
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent.parent / "tools"))
import blender_env  # noqa: E402  (sets up bpy with a private user dir)
import bpy  # noqa: E402
import numpy as np  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent


def reset(name, res=(256, 256)):
    sc = blender_env.empty_scene()
    sc.name = name
    sc.render.engine = 'LIGHTCUTS'
    sc.render.resolution_x, sc.render.resolution_y = res
    sc.render.resolution_percentage = 100
    blender_env.compat.set_file_format(sc.render.image_settings, 'OPEN_EXR_MULTILAYER')
    sc.view_settings.view_transform = 'AgX'
    blender_env.black_world(sc)
    # Cycles settings for a fair direct-light comparison (NOTES.md).
    sc.cycles.max_bounces = 0
    sc.cycles.use_denoising = False
    return sc


def diffuse(name, rgb):
    m = bpy.data.materials.new(name)
    nt = blender_env.compat.ensure_shader_tree(m)  # Blender < 5 creates materials without nodes
    nt.nodes.clear()
    d = nt.nodes.new('ShaderNodeBsdfDiffuse')
    d.inputs['Color'].default_value = (*rgb, 1.0)
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(d.outputs[0], out.inputs['Surface'])
    m.diffuse_color = (*rgb, 1.0)
    return m


def mesh_object(name, verts, faces, mat, location=(0, 0, 0), rotation=(0, 0, 0)):
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts, [], faces)
    me.update()
    ob = bpy.data.objects.new(name, me)
    ob.location, ob.rotation_euler = location, rotation
    me.materials.append(mat)
    bpy.context.scene.collection.objects.link(ob)
    return ob


def box(name, size, mat, location, rz=0.0):
    sx, sy, sz = (s / 2 for s in size)
    v = [(x, y, z) for z in (-sz, sz) for y in (-sy, sy) for x in (-sx, sx)]
    f = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    return mesh_object(name, v, f, mat, location, (0, 0, rz))


def quad(name, corners, mat):
    return mesh_object(name, corners, [(0, 1, 2, 3)], mat)


def camera(sc, location, target, lens=35.0):
    cam = bpy.data.cameras.new("Camera")
    cam.lens = lens
    ob = bpy.data.objects.new("Camera", cam)
    sc.collection.objects.link(ob)
    ob.location = location
    d = np.array(target, float) - np.array(location, float)
    # Point -Z at the target with +Y up.
    from mathutils import Vector
    ob.rotation_euler = Vector(d).to_track_quat('-Z', 'Y').to_euler()
    sc.camera = ob
    return ob


def light(sc, name, ltype, location, energy, color=(1, 1, 1), rotation=(0, 0, 0), **kw):
    L = bpy.data.lights.new(name, ltype)
    L.energy = energy
    L.color = color
    for k, v in kw.items():
        setattr(L, k, v)
    ob = bpy.data.objects.new(name, L)
    ob.location, ob.rotation_euler = location, rotation
    sc.collection.objects.link(ob)
    return ob


def cornell_box():
    """The classic box: 2 m cube, red/green side walls, one square area light."""
    sc = reset("cornell_box", (256, 256))
    white = diffuse("White", (0.73, 0.73, 0.73))
    red = diffuse("Red", (0.63, 0.065, 0.05))
    green = diffuse("Green", (0.14, 0.45, 0.09))
    quad("Floor", [(-1, -1, 0), (1, -1, 0), (1, 1, 0), (-1, 1, 0)], white)
    quad("Ceiling", [(-1, -1, 2), (-1, 1, 2), (1, 1, 2), (1, -1, 2)], white)
    quad("Back", [(-1, 1, 0), (1, 1, 0), (1, 1, 2), (-1, 1, 2)], white)
    quad("Left", [(-1, -1, 0), (-1, 1, 0), (-1, 1, 2), (-1, -1, 2)], red)
    quad("Right", [(1, -1, 0), (1, -1, 2), (1, 1, 2), (1, 1, 0)], green)
    box("TallBox", (0.6, 0.6, 1.2), white, (-0.33, 0.3, 0.6), math.radians(-17))
    box("ShortBox", (0.6, 0.6, 0.6), white, (0.35, -0.3, 0.3), math.radians(17))
    light(sc, "AreaLight", 'AREA', (0, 0, 1.98), 40.0, color=(1.0, 0.9, 0.75), size=0.5)
    camera(sc, (0, -3.9, 1.0), (0, 0, 1.0), lens=38.0)
    sc.lightcuts.area_light_samples = 256
    return sc


def spot_and_sun():
    """A ground plane with objects under a sun (with angle), two spots and a soft point light."""
    sc = reset("spot_and_sun", (320, 200))
    ground = diffuse("Ground", (0.6, 0.6, 0.55))
    stone = diffuse("Stone", (0.5, 0.45, 0.4))
    blue = diffuse("Blue", (0.15, 0.25, 0.6))
    quad("Ground", [(-10, -10, 0), (10, -10, 0), (10, 10, 0), (-10, 10, 0)], ground)
    box("Pillar", (0.5, 0.5, 2.0), stone, (-1.5, 0.5, 1.0), 0.3)
    box("Block", (1.2, 0.8, 0.8), blue, (1.0, 0.0, 0.4), -0.4)
    box("Slab", (2.0, 0.2, 1.0), stone, (0.0, 2.0, 0.5), 0.0)
    light(sc, "Sun", 'SUN', (0, 0, 10), 2.0, color=(1.0, 0.95, 0.85), rotation=(math.radians(50), 0, math.radians(30)),
          angle=math.radians(2.0))
    light(sc, "SpotWarm", 'SPOT', (-2.5, -2.0, 3.5), 400.0, color=(1.0, 0.7, 0.4),
          rotation=(math.radians(40), 0, math.radians(-50)), spot_size=math.radians(50), spot_blend=0.3,
          shadow_soft_size=0.0)
    light(sc, "SpotCool", 'SPOT', (2.5, -1.5, 3.0), 300.0, color=(0.5, 0.7, 1.0),
          rotation=(math.radians(35), 0, math.radians(45)), spot_size=math.radians(40), spot_blend=0.1,
          shadow_soft_size=0.0)
    light(sc, "Bulb", 'POINT', (0.2, -1.0, 1.5), 60.0, color=(1.0, 0.85, 0.6), shadow_soft_size=0.1)
    camera(sc, (0, -7, 3.2), (0, 0.3, 0.6), lens=32.0)
    return sc


def many_lights(n_point=8000, n_spot=2000):
    """A small 'city' of blocks lit by 10,000 coloured point and spot lights."""
    sc = reset("many_lights", (240, 160))
    rng = np.random.default_rng(1234)
    ground = diffuse("Ground", (0.5, 0.5, 0.5))
    walls = [diffuse(f"Wall{i}", tuple(rng.uniform(0.3, 0.8, 3))) for i in range(4)]
    quad("Ground", [(-12, -12, 0), (12, -12, 0), (12, 12, 0), (-12, 12, 0)], ground)
    for i in range(-4, 5):
        for j in range(-4, 5):
            h = float(rng.uniform(0.5, 3.0))
            box(f"Block_{i}_{j}", (1.4, 1.4, h), walls[(i + j) % 4], (i * 2.4, j * 2.4, h / 2),
                float(rng.uniform(-0.2, 0.2)))
    # Lights scattered in the streets, above the ground.
    for k in range(n_point + n_spot):
        x, y = rng.uniform(-11, 11, 2)
        # Snap onto a street (between blocks) so lights are not buried inside geometry.
        if rng.random() < 0.5:
            x = (np.round(x / 2.4 - 0.5) + 0.5) * 2.4
        else:
            y = (np.round(y / 2.4 - 0.5) + 0.5) * 2.4
        z = float(rng.uniform(0.3, 4.0))
        col = tuple(float(c) for c in rng.uniform(0.3, 1.0, 3))
        if k < n_point:
            light(sc, f"P{k:05d}", 'POINT', (x, y, z), float(rng.uniform(0.05, 0.3)), col, shadow_soft_size=0.0)
        else:
            light(sc, f"S{k:05d}", 'SPOT', (x, y, z), float(rng.uniform(0.2, 0.8)), col,
                  rotation=(float(rng.uniform(0, 0.6)), 0, float(rng.uniform(0, 6.28))),
                  spot_size=float(rng.uniform(0.5, 1.5)), spot_blend=float(rng.uniform(0, 0.5)), shadow_soft_size=0.0)
    camera(sc, (0, -16, 9), (0, 0, 0), lens=30.0)
    return sc


def animated():
    """Frames 1-10: a light, the camera and an object move (keyframes, linear), so every frame
    differs; the frames test renders -f 2 / -f 5 and -s/-e. Not committed (generated on demand)."""
    sc = reset("animated", (96, 64))
    sc.frame_start, sc.frame_end = 1, 10
    ground = diffuse("Ground", (0.6, 0.6, 0.6))
    red = diffuse("Red", (0.7, 0.1, 0.1))
    quad("Ground", [(-6, -6, 0), (6, -6, 0), (6, 6, 0), (-6, 6, 0)], ground)
    block = box("Block", (0.8, 0.8, 0.8), red, (-1.0, 0.0, 0.4))
    bulb = light(sc, "Bulb", 'POINT', (-2.0, -1.0, 2.0), 200.0, shadow_soft_size=0.0)
    cam = camera(sc, (0, -6, 3), (0, 0, 0.5), lens=35.0)
    for frame, (bx, lx, cx) in ((1, (-1.0, -2.0, -1.0)), (10, (1.5, 2.5, 1.0))):
        block.location.x, bulb.location.x, cam.location.x = bx, lx, cx
        bulb.data.energy = 200.0 if frame == 1 else 400.0
        for ob, path in ((block, "location"), (bulb, "location"), (cam, "location")):
            ob.keyframe_insert(path, frame=frame)
        bulb.data.keyframe_insert("energy", frame=frame)
    for idblock in (block, bulb, cam, bulb.data):  # linear keys in every version (compat: 4.4+ layered actions)
        blender_env.compat.set_interpolation(idblock, 'LINEAR')
    # One sample per pixel, no adaptive sampling: the farm and compatibility tests render many
    # frames of it and compare them bit for bit (the add-on's default is 128 samples, adaptive).
    sc.lightcuts.samples = 1
    sc.lightcuts.adaptive_threshold = 0.0
    sc.frame_set(1)
    return sc


def principled(name, base, metallic, roughness):
    m = bpy.data.materials.new(name)
    nt = blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    p = nt.nodes.new('ShaderNodeBsdfPrincipled')
    p.inputs['Base Color'].default_value = (*base, 1.0)
    p.inputs['Metallic'].default_value = metallic
    p.inputs['Roughness'].default_value = roughness
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(p.outputs[0], out.inputs['Surface'])
    return m


def _world_background(sc):
    nt = blender_env.compat.ensure_shader_tree(sc.world)
    bg = nt.nodes.get("Background") or nt.nodes.new('ShaderNodeBackground')
    if not bg.outputs[0].is_linked:
        out = next((n for n in nt.nodes if n.bl_idname == 'ShaderNodeOutputWorld'), None) or \
            nt.nodes.new('ShaderNodeOutputWorld')
        nt.links.new(bg.outputs[0], out.inputs['Surface'])
    bg.inputs['Strength'].default_value = 1.0
    return nt, bg


def hdri_objects():
    """Glossy and diffuse objects lit only by one of Blender's bundled HDRIs (packed into the
    file, so it opens anywhere), rotated by a Mapping node."""
    sc = reset("hdri_objects", (320, 200))
    nt, bg = _world_background(sc)
    hdri = pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" / "world" / "courtyard.exr"
    img = bpy.data.images.load(str(hdri))
    img.pack()
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = img
    coord = nt.nodes.new('ShaderNodeTexCoord')
    mapping = nt.nodes.new('ShaderNodeMapping')
    mapping.inputs['Rotation'].default_value = (0.0, 0.0, math.radians(60))
    nt.links.new(coord.outputs['Generated'], mapping.inputs['Vector'])
    nt.links.new(mapping.outputs['Vector'], env.inputs['Vector'])
    nt.links.new(env.outputs['Color'], bg.inputs['Color'])
    quad("Floor", [(-6, -6, 0), (6, -6, 0), (6, 6, 0), (-6, 6, 0)], diffuse("Floor", (0.5, 0.5, 0.5)))
    for i, (rough, metal, col) in enumerate([(0.15, 1.0, (0.95, 0.7, 0.4)), (0.4, 0.0, (0.2, 0.35, 0.8)),
                                             (0.8, 0.0, (0.8, 0.8, 0.8))]):
        bpy.ops.mesh.primitive_uv_sphere_add(radius=0.5, location=(-1.2 + 1.2 * i, 0.0, 0.5), segments=48,
                                             ring_count=24)
        bpy.ops.object.shade_smooth()
        bpy.context.object.data.materials.append(principled(f"Sphere{i}", col, metal, rough))
    box("Block", (0.6, 0.6, 1.2), diffuse("Block", (0.7, 0.3, 0.2)), (0.6, 1.2, 0.6), 0.5)
    camera(sc, (0, -5.0, 2.0), (0, 0.2, 0.45), lens=40.0)
    sc.lightcuts.environment_lights = 1024
    return sc


def sun_sky():
    """An exterior lit by a physical sky (with its sun disc) and a Blender Sun light together."""
    sc = reset("sun_sky", (320, 200))
    nt, bg = _world_background(sc)
    sky = nt.nodes.new('ShaderNodeTexSky')
    sky.sky_type = blender_env.compat.sky_type('MULTIPLE_SCATTERING')
    if hasattr(sky, "sun_elevation"):
        sky.sun_elevation = math.radians(25.0)
        sky.sun_rotation = math.radians(200.0)
    nt.links.new(sky.outputs['Color'], bg.inputs['Color'])
    bg.inputs['Strength'].default_value = 0.3
    ground = diffuse("Ground", (0.45, 0.42, 0.38))
    stone = diffuse("Stone", (0.7, 0.65, 0.55))
    quad("Ground", [(-30, -30, 0), (30, -30, 0), (30, 30, 0), (-30, 30, 0)], ground)
    for i in range(5):
        box(f"Column{i}", (0.4, 0.4, 3.0), stone, (-3.0 + 1.5 * i, 1.5, 1.5))
    box("Lintel", (7.0, 0.6, 0.4), stone, (0.0, 1.5, 3.2))
    box("Wall", (8.0, 0.3, 1.0), stone, (0.0, 4.0, 0.5))
    light(sc, "Sun", 'SUN', (0, 0, 10), 1.5, color=(1.0, 0.9, 0.8), rotation=(math.radians(60), 0, math.radians(-30)),
          angle=math.radians(0.5))
    camera(sc, (2.0, -8.0, 2.0), (0.0, 1.5, 1.4), lens=30.0)
    sc.lightcuts.environment_lights = 1024
    return sc


SCENES = {"cornell_box": cornell_box, "spot_and_sun": spot_and_sun, "many_lights": many_lights,
          "hdri_objects": hdri_objects, "sun_sky": sun_sky, "animated": animated}
COMMITTED = ("cornell_box", "spot_and_sun", "many_lights", "hdri_objects", "sun_sky")


def main(argv):
    import argparse
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*", help=" ".join(SCENES))
    ap.add_argument("--out", type=pathlib.Path, default=HERE, help="directory for the .blend files")
    ap.add_argument("--percent", type=int, help="resolution percentage saved in the files")
    a = ap.parse_args(argv)
    unknown = set(a.names) - set(SCENES)
    if unknown:
        ap.error(f"unknown scenes {sorted(unknown)}, choose from {list(SCENES)}")
    a.out.mkdir(parents=True, exist_ok=True)
    for name in a.names or COMMITTED:
        sc = SCENES[name]()
        if a.percent:
            sc.render.resolution_percentage = a.percent
        path = a.out / f"{name}.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)
        print(f"wrote {path} (Blender {bpy.app.version_string})")
    blender_env.shutdown()


if __name__ == "__main__":
    # Blender binary: arguments after "--"; bpy module: every argument.
    main(sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else sys.argv[1:])
