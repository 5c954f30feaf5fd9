"""Hard scenes for the convergence benchmark (bench/convergence.py), generated, never committed.

    .venv/bin/python bench/convergence_scenes.py [names...] --out DIR

Each is about 256x192, direct light only, the add-on's default settings (what a new user gets),
and chosen where turning emitters into a fixed set of point lights is expected to hurt, plus one
where it is expected to shine:

- emissive_cornell: a Cornell box lit only by a dozen emissive objects, about 12,000 emissive
  triangles, several a few millimetres from a wall or the floor (near-field 1/d^2 spikes);
- ceiling_strips: a room lit only by three long thin emissive strips 15 mm under its ceiling;
- area_by_wall: a large ceiling area light whose edge is 2 cm from a wall (grazing near field);
- hdri_courtyard: Blender's CC0 courtyard.exr as the world, its background filling half the
  frame, diffuse objects casting soft shadows;
- hall_4096: a hall with columns lit by 4,096 point lights of radius 0 (the Lightcuts case);
- mixed_lights: a room of soft point lights, spots with a radius and disk area lights;
- glossy_hdri, veach_plates (issue 14): sharp and blurred reflections of the world and of sphere
  lights of very different sizes, where light samples alone fail and BSDF samples must take over.

Deterministic (fixed random seeds). bench/convergence.py regenerates the files when this script
or sample_blends/make_scenes.py (its helpers) changes.
"""
import math
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tools"))
sys.path.insert(0, str(ROOT / "sample_blends"))
import blender_env  # noqa: E402, F401  (before bpy: a private user dir)
import bpy  # noqa: E402
import make_scenes as ms  # noqa: E402  (the sample scenes' helpers)
import numpy as np  # noqa: E402

RES = (256, 192)


def emission(name, rgb, strength):
    m = bpy.data.materials.new(name)
    nt = ms.blender_env.compat.ensure_shader_tree(m)
    nt.nodes.clear()
    e = nt.nodes.new('ShaderNodeEmission')
    e.inputs['Color'].default_value = (*rgb, 1.0)
    e.inputs['Strength'].default_value = float(strength)
    out = nt.nodes.new('ShaderNodeOutputMaterial')
    nt.links.new(e.outputs[0], out.inputs['Surface'])
    return m


def grid_mesh(name, u_axis, v_axis, origin, nu, nv, mat):
    """A planar nu x nv grid of quads spanning origin + [0,1] u_axis + [0,1] v_axis (2 nu nv triangles)."""
    o, u, v = (np.asarray(x, float) for x in (origin, u_axis, v_axis))
    verts = [tuple(o + u * i / nu + v * j / nv) for j in range(nv + 1) for i in range(nu + 1)]
    faces = [(j * (nu + 1) + i, j * (nu + 1) + i + 1, (j + 1) * (nu + 1) + i + 1, (j + 1) * (nu + 1) + i)
             for j in range(nv) for i in range(nu)]
    return ms.mesh_object(name, verts, faces, mat)


def sphere(name, centre, radius, mat, segments=32, rings=16):
    """UV sphere: 2 segments (rings - 1) triangles once triangulated (960 for 32 x 16)."""
    verts = [(0.0, 0.0, radius)]
    for r in range(1, rings):
        th = math.pi * r / rings
        verts += [(radius * math.sin(th) * math.cos(2 * math.pi * s / segments),
                   radius * math.sin(th) * math.sin(2 * math.pi * s / segments), radius * math.cos(th))
                  for s in range(segments)]
    verts.append((0.0, 0.0, -radius))
    faces = [(0, 1 + (s + 1) % segments, 1 + s) for s in range(segments)]
    for r in range(rings - 2):
        a, b = 1 + r * segments, 1 + (r + 1) * segments
        faces += [(a + s, a + (s + 1) % segments, b + (s + 1) % segments, b + s) for s in range(segments)]
    last, pole = 1 + (rings - 2) * segments, len(verts) - 1
    faces += [(last + s, last + (s + 1) % segments, pole) for s in range(segments)]
    ob = ms.mesh_object(name, verts, faces, mat, location=centre)
    for p in ob.data.polygons:
        p.use_smooth = True
    return ob


def tube(name, start, axis, length, radius, mat, segments=48, sections=10):
    """Open cylinder along the unit `axis` from `start` (2 segments sections triangles)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.cross(a, [0.0, 0.0, 1.0] if abs(a[2]) < 0.9 else [1.0, 0.0, 0.0])
    t /= np.linalg.norm(t)
    b = np.cross(a, t)
    verts = [tuple(np.asarray(start, float) + a * length * k / sections
                   + radius * (math.cos(2 * math.pi * s / segments) * t + math.sin(2 * math.pi * s / segments) * b))
             for k in range(sections + 1) for s in range(segments)]
    faces = [(k * segments + s, k * segments + (s + 1) % segments, (k + 1) * segments + (s + 1) % segments,
              (k + 1) * segments + s) for k in range(sections) for s in range(segments)]
    ob = ms.mesh_object(name, verts, faces, mat)
    for p in ob.data.polygons:
        p.use_smooth = True
    return ob


def room(size, mats, open_front=False):
    """Interior of a box [-x/2, x/2] x [-y/2, y/2] x [0, z], faces pointing inward. `mats`:
    floor, ceiling, back (+y), left (-x), right (+x), front (-y)."""
    x, y, z = size[0] / 2, size[1] / 2, size[2]
    floor, ceil, back, left, right, front = mats
    ms.quad("Floor", [(-x, -y, 0), (x, -y, 0), (x, y, 0), (-x, y, 0)], floor)
    ms.quad("Ceiling", [(-x, -y, z), (-x, y, z), (x, y, z), (x, -y, z)], ceil)
    ms.quad("Back", [(-x, y, 0), (x, y, 0), (x, y, z), (-x, y, z)], back)
    ms.quad("Left", [(-x, -y, 0), (-x, y, 0), (-x, y, z), (-x, -y, z)], left)
    ms.quad("Right", [(x, -y, 0), (x, -y, z), (x, y, z), (x, y, 0)], right)
    if not open_front:
        ms.quad("Front", [(-x, -y, 0), (-x, -y, z), (x, -y, z), (x, -y, 0)], front)


def emissive_cornell():
    """The Cornell box lit by 12 emissive objects, 11,552 triangles: four spheres, four tubes and
    four panels, several 2-5 mm from a wall, the floor or a box."""
    sc = ms.reset("emissive_cornell", RES)
    white = ms.diffuse("White", (0.73, 0.73, 0.73))
    red = ms.diffuse("Red", (0.63, 0.065, 0.05))
    green = ms.diffuse("Green", (0.14, 0.45, 0.09))
    room((2.0, 2.0, 2.0), (white, white, white, red, green, white), open_front=True)
    ms.box("TallBox", (0.6, 0.6, 1.2), white, (-0.33, 0.3, 0.6), math.radians(-17))
    ms.box("ShortBox", (0.6, 0.6, 0.6), white, (0.35, -0.3, 0.3), math.radians(17))
    warm, cool, pink, amber = (1.0, 0.8, 0.55), (0.6, 0.75, 1.0), (1.0, 0.5, 0.7), (1.0, 0.6, 0.2)
    # Spheres (960 triangles each): 3 mm over the floor by the left wall (3 mm from it), 2 mm over
    # the short box, 4 mm from the back wall, one in the air.
    sphere("EmSphereFloor", (-0.997 + 0.12, -0.5, 0.003 + 0.12), 0.12, emission("EmSphereFloor", warm, 8.0))
    sphere("EmSphereBox", (0.35, -0.3, 0.6 + 0.002 + 0.1), 0.1, emission("EmSphereBox", cool, 10.0))
    sphere("EmSphereBack", (0.55, 1.0 - 0.004 - 0.09, 1.5), 0.09, emission("EmSphereBack", pink, 10.0))
    sphere("EmSphereAir", (-0.2, -0.35, 1.45), 0.08, emission("EmSphereAir", warm, 14.0))
    # Tubes (960 triangles each), radius 2 cm: along the back wall 3 mm off it, under the ceiling 3 mm
    # below it, up the right wall 2 mm off it, lying on the floor 2 mm over it.
    r = 0.02
    tube("EmTubeBack", (-0.8, 1.0 - 0.003 - r, 0.9), (1, 0, 0), 1.2, r, emission("EmTubeBack", amber, 12.0))
    tube("EmTubeCeiling", (-0.6, 0.2, 2.0 - 0.003 - r), (1, 0.3, 0), 1.1, r, emission("EmTubeCeiling", warm, 15.0))
    tube("EmTubeRight", (1.0 - 0.002 - r, 0.6, 0.1), (0, 0, 1), 1.6, r, emission("EmTubeRight", cool, 12.0))
    tube("EmTubeFloor", (-0.2, -0.9, 0.002 + r), (0.2, 1, 0), 0.7, r, emission("EmTubeFloor", pink, 12.0))
    # Panels (22 x 22 quads, 968 triangles each), 0.3 m square, 5 mm in front of the left, right and
    # back walls, one flat on the tall box.
    n = 22
    grid_mesh("EmPanelLeft", (0, 0.3, 0), (0, 0, 0.3), (-1.0 + 0.005, -0.3, 1.2), n, n, emission("EmPanelL", warm, 6.0))
    grid_mesh("EmPanelRight", (0, 0, 0.3), (0, 0.3, 0), (1.0 - 0.005, -0.6, 1.1), n, n,
              emission("EmPanelR", cool, 6.0))
    grid_mesh("EmPanelBack", (0.3, 0, 0), (0, 0, 0.3), (-0.9, 1.0 - 0.005, 1.4), n, n,
              emission("EmPanelB", amber, 6.0))
    grid_mesh("EmPanelBox", (0.2, 0, 0), (0, 0.2, 0), (-0.43, 0.2, 1.2 + 0.003), n, n,
              emission("EmPanelT", pink, 8.0))
    ms.camera(sc, (0, -3.2, 1.0), (0, 0, 1.0), lens=30.0)
    return sc


def ceiling_strips():
    """A 5 x 4 x 2.6 m room lit only by three 3.6 m x 4 cm emissive strips (two-sided, 72
    triangles each) 15 mm under the ceiling; a table, a cabinet and a sphere cast shadows."""
    sc = ms.reset("ceiling_strips", RES)
    wall = ms.diffuse("Wall", (0.75, 0.73, 0.7))
    floor = ms.diffuse("Floor", (0.45, 0.35, 0.25))
    room((5.0, 4.0, 2.6), (floor, wall, wall, ms.diffuse("Blue", (0.3, 0.4, 0.6)), wall, wall))
    strip = emission("Strip", (1.0, 0.92, 0.8), 40.0)
    for i, y in enumerate((-1.2, 0.0, 1.2)):
        grid_mesh(f"Strip{i}", (3.6, 0, 0), (0, 0.04, 0), (-1.8, y - 0.02, 2.6 - 0.015), 36, 1, strip)
    wood = ms.diffuse("Wood", (0.55, 0.4, 0.25))
    ms.box("TableTop", (1.6, 0.9, 0.05), wood, (-0.4, 0.6, 0.75), 0.1)
    for k, (dx, dy) in enumerate(((-0.7, -0.38), (0.7, -0.38), (-0.7, 0.38), (0.7, 0.38))):
        c, s = math.cos(0.1), math.sin(0.1)
        ms.box(f"Leg{k}", (0.05, 0.05, 0.73), wood, (-0.4 + c * dx - s * dy, 0.6 + s * dx + c * dy, 0.365), 0.1)
    ms.box("Cabinet", (0.6, 0.5, 1.8), ms.diffuse("Cabinet", (0.7, 0.7, 0.72)), (2.1, 1.6, 0.9), 0.0)
    sphere("Ball", (1.0, -0.4, 0.35), 0.35, ms.diffuse("Ball", (0.7, 0.2, 0.15)))
    ms.camera(sc, (-0.3, -1.9, 1.3), (0.2, 1.6, 1.6), lens=18.0)
    return sc


def area_by_wall():
    """A 4 x 4 x 3 m room with one 2 x 1.2 m area light (300 W) on the ceiling, its edge 2 cm from
    the back wall: the wall under it is lit at grazing angles from centimetres away."""
    sc = ms.reset("area_by_wall", RES)
    wall = ms.diffuse("Wall", (0.75, 0.75, 0.75))
    room((4.0, 4.0, 3.0), (ms.diffuse("Floor", (0.5, 0.45, 0.4)), wall, wall, ms.diffuse("Red", (0.6, 0.2, 0.15)),
                           wall, wall))
    ms.light(sc, "BigArea", 'AREA', (0.0, 2.0 - 0.02 - 0.6, 3.0 - 0.002), 300.0, color=(1.0, 0.95, 0.88),
             shape='RECTANGLE', size=2.0, size_y=1.2)
    ms.box("Sofa", (1.8, 0.8, 0.7), ms.diffuse("Sofa", (0.3, 0.4, 0.55)), (0.3, 1.2, 0.35), 0.0)
    sphere("Ball", (-1.0, 0.2, 0.3), 0.3, ms.diffuse("Ball", (0.8, 0.75, 0.3)))
    ms.box("Pillar", (0.3, 0.3, 2.0), ms.diffuse("Pillar", (0.7, 0.7, 0.7)), (1.3, 0.0, 1.0), 0.3)
    ms.camera(sc, (0.0, -1.9, 1.5), (0.0, 2.0, 1.6), lens=20.0)
    return sc


def studio_world(sc, name):
    """One of Blender's CC0 studio-light HDRIs (packed into the file) as the world's colour."""
    nt, bg = ms._world_background(sc)
    img = bpy.data.images.load(str(pathlib.Path(bpy.utils.system_resource('DATAFILES')) / "studiolights" / "world"
                                   / name))
    img.pack()
    env = nt.nodes.new('ShaderNodeTexEnvironment')
    env.image = img
    nt.links.new(env.outputs['Color'], bg.inputs['Color'])


def hdri_courtyard():
    """Blender's CC0 courtyard.exr (packed) as the only light, its background filling the top half
    of the frame; diffuse spheres and boxes on an 8 m ground plane cast soft shadows."""
    sc = ms.reset("hdri_courtyard", RES)
    studio_world(sc, "courtyard.exr")
    ms.quad("Ground", [(-4, -4, 0), (4, -4, 0), (4, 4, 0), (-4, 4, 0)], ms.diffuse("Ground", (0.5, 0.5, 0.5)))
    rng = np.random.default_rng(7)
    for i in range(5):
        rad = float(rng.uniform(0.2, 0.4))
        sphere(f"Ball{i}", (-1.6 + 0.8 * i, float(rng.uniform(-0.3, 0.8)), rad), rad,
               ms.diffuse(f"Ball{i}", tuple(float(c) for c in rng.uniform(0.3, 0.8, 3))))
    ms.box("Wall", (2.5, 0.2, 1.0), ms.diffuse("Wall", (0.7, 0.68, 0.62)), (0.5, 1.8, 0.5), 0.2)
    ms.box("Post", (0.2, 0.2, 1.6), ms.diffuse("Post", (0.6, 0.6, 0.6)), (-1.8, 1.2, 0.8), 0.0)
    ms.camera(sc, (0.0, -4.2, 1.1), (0.0, 0.5, 0.9), lens=24.0)
    return sc


def hall_4096(n=4096):
    """A 40 x 12 x 6 m hall with two rows of columns, lit by 4,096 coloured point lights of radius
    0 on a jittered 128 x 32 grid 3.5-5.5 m up."""
    sc = ms.reset("hall_4096", RES)
    stone = ms.diffuse("Stone", (0.65, 0.62, 0.58))
    room((12.0, 40.0, 6.0), (ms.diffuse("Floor", (0.45, 0.45, 0.45)), stone, stone, stone, stone, stone),
         open_front=True)
    for k in range(10):
        for x in (-3.0, 3.0):
            ms.box(f"Column_{k}_{x:+.0f}", (0.6, 0.6, 6.0), stone, (x, -16.0 + 3.6 * k, 3.0), 0.0)
    rng = np.random.default_rng(4096)
    nx, ny = 32, n // 32
    for k in range(n):
        i, j = k % nx, k // nx
        x = -5.6 + 11.2 * (i + rng.uniform(0.2, 0.8)) / nx
        y = -19.5 + 39.0 * (j + rng.uniform(0.2, 0.8)) / ny
        col = tuple(float(c) for c in rng.uniform(0.4, 1.0, 3))
        ms.light(sc, f"P{k:04d}", 'POINT', (x, y, float(rng.uniform(3.5, 5.5))), float(rng.uniform(1.0, 4.0)), col,
                 shadow_soft_size=0.0)
    ms.camera(sc, (0.0, -19.0, 1.7), (0.0, 0.0, 2.2), lens=22.0)
    return sc


def mixed_lights():
    """A 6 x 5 x 3 m room: four point lights of radius 5-10 cm, three spots with a 3 cm radius, three
    disk area lights on the ceiling; boxes, a column and a sphere."""
    sc = ms.reset("mixed_lights", RES)
    wall = ms.diffuse("Wall", (0.72, 0.72, 0.7))
    room((6.0, 5.0, 3.0), (ms.diffuse("Floor", (0.4, 0.42, 0.45)), wall, wall, ms.diffuse("Green", (0.3, 0.5, 0.3)),
                           wall, wall))
    for i, (p, w, r, col) in enumerate((((-2.0, 1.5, 1.8), 60, 0.05, (1.0, 0.8, 0.6)),
                                        ((2.2, 1.8, 0.6), 40, 0.1, (0.6, 0.8, 1.0)),
                                        ((0.5, -1.0, 2.2), 50, 0.08, (1.0, 0.9, 0.8)),
                                        ((-1.5, -0.5, 0.4), 25, 0.06, (1.0, 0.5, 0.3)))):
        ms.light(sc, f"Point{i}", 'POINT', p, w, col, shadow_soft_size=r)
    for i, (p, rot, w, size, col) in enumerate((((-2.5, -2.0, 2.8), (0.7, 0, -0.6), 300, 0.8, (1.0, 0.85, 0.6)),
                                                ((2.5, -1.5, 2.8), (0.6, 0, 0.8), 250, 0.6, (0.7, 0.8, 1.0)),
                                                ((0.0, 2.3, 2.9), (-0.5, 0, 0), 200, 1.0, (1.0, 0.7, 0.7)))):
        ms.light(sc, f"Spot{i}", 'SPOT', p, w, col, rotation=rot, spot_size=size, spot_blend=0.25,
                 shadow_soft_size=0.03)
    for i, (x, y, size, w) in enumerate(((-1.5, 0.8, 0.5, 80), (1.2, 0.3, 0.4, 60), (0.0, -1.6, 0.6, 70))):
        ms.light(sc, f"Disk{i}", 'AREA', (x, y, 2.99), w, (1.0, 0.95, 0.9), shape='DISK', size=size)
    grey = ms.diffuse("Grey", (0.6, 0.6, 0.6))
    ms.box("Crate", (0.8, 0.8, 0.8), ms.diffuse("Crate", (0.6, 0.45, 0.3)), (-1.0, 1.0, 0.4), 0.4)
    ms.box("Shelf", (1.6, 0.4, 1.6), grey, (1.6, 2.2, 0.8), 0.0)
    ms.box("Column", (0.35, 0.35, 3.0), grey, (0.6, 0.6, 1.5), 0.2)
    sphere("Ball", (-0.3, -0.6, 0.4), 0.4, ms.diffuse("Ball", (0.75, 0.7, 0.3)))
    ms.camera(sc, (0.0, -2.4, 1.6), (0.0, 1.5, 1.2), lens=18.0)
    return sc


def glossy_hdri():
    """Issue 14: three metal spheres of roughness 0.02, 0.1 and 0.3 and a glossy dielectric one on a
    diffuse floor under Blender's CC0 forest.exr (packed), its background in the top of the frame:
    sharp and blurred reflections of the world, which light samples alone render as dots."""
    sc = ms.reset("glossy_hdri", RES)
    studio_world(sc, "forest.exr")
    ms.quad("Floor", [(-5, -5, 0), (5, -5, 0), (5, 5, 0), (-5, 5, 0)], ms.diffuse("Floor", (0.45, 0.45, 0.45)))
    for i, (r, metallic, col) in enumerate([(0.02, 1.0, (0.95, 0.8, 0.6)), (0.1, 1.0, (0.9, 0.9, 0.92)),
                                            (0.3, 1.0, (0.95, 0.6, 0.4)), (0.05, 0.0, (0.1, 0.2, 0.6))]):
        sphere(f"Ball{i}", (-1.65 + 1.1 * i, 0.0, 0.5), 0.5, ms.principled(f"Ball{i}", col, metallic, r),
               segments=64, rings=32)
    ms.camera(sc, (0.0, -4.5, 1.3), (0.0, 0.0, 0.6), lens=32.0)
    return sc


def veach_plates():
    """Issue 14: Veach's multiple-importance-sampling scene (1995, fig. 9.2) after his layout: four
    metal plates from near-mirror (roughness 0.02) to rough (0.3), each tilted to reflect four sphere
    lights of radii 0.03 to 0.9 m and equal power towards the camera, over a dark floor."""
    sc = ms.reset("veach_plates", RES)
    cam, lights = (0.0, -4.8, 4.6), (0.0, 2.6, 2.0)
    for k, r in enumerate((0.02, 0.06, 0.15, 0.3)):
        centre = np.array((0.0, -0.85 * k, 0.25 + 0.32 * k))
        # The normal halves the angle between the camera and the lights' row, seen from the plate.
        to_cam = np.subtract(cam, centre) / np.linalg.norm(np.subtract(cam, centre))
        to_light = np.subtract(lights, centre) / np.linalg.norm(np.subtract(lights, centre))
        n = to_cam + to_light
        tilt = math.atan2(-n[1], n[2])
        ms.mesh_object(f"Plate{k}", [(-2.4, -0.38, 0), (2.4, -0.38, 0), (2.4, 0.38, 0), (-2.4, 0.38, 0)],
                       [(0, 1, 2, 3)], ms.principled(f"Plate{k}", (0.9, 0.9, 0.9), 1.0, r),
                       location=tuple(centre), rotation=(tilt, 0.0, 0.0))
    ms.quad("Floor", [(-6, -6, -0.01), (6, -6, -0.01), (6, 6, -0.01), (-6, 6, -0.01)],
            ms.diffuse("Floor", (0.1, 0.1, 0.1)))
    for k, (x, radius) in enumerate(zip((-1.8, -0.6, 0.6, 1.8), (0.03, 0.1, 0.3, 0.9))):
        ms.light(sc, f"Sphere{k}", 'POINT', (x, lights[1], lights[2]), 400.0,
                 color=(1.0, 0.9 - 0.15 * k, 0.5 + 0.15 * k), shadow_soft_size=radius)
    ms.camera(sc, cam, (0.0, -1.1, 0.6), lens=35.0)
    return sc


SCENES = {"emissive_cornell": emissive_cornell, "ceiling_strips": ceiling_strips, "area_by_wall": area_by_wall,
          "hdri_courtyard": hdri_courtyard, "hall_4096": hall_4096, "mixed_lights": mixed_lights,
          "glossy_hdri": glossy_hdri, "veach_plates": veach_plates}


def main(argv):
    import argparse
    ap = argparse.ArgumentParser()
    ap.add_argument("names", nargs="*", help=" ".join(SCENES))
    ap.add_argument("--out", type=pathlib.Path, required=True, help="directory for the .blend files")
    a = ap.parse_args(argv)
    unknown = set(a.names) - set(SCENES)
    if unknown:
        ap.error(f"unknown scenes {sorted(unknown)}, choose from {list(SCENES)}")
    a.out.mkdir(parents=True, exist_ok=True)
    for name in a.names or SCENES:
        SCENES[name]()
        path = a.out / f"{name}.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=True)
        print(f"wrote {path} (Blender {bpy.app.version_string})")
    ms.blender_env.shutdown()


if __name__ == "__main__":
    main(sys.argv[1:])
