"""Crytek Sponza with lights touching its geometry, like the issue's cathedral: two point lights
on the bottom poles of the icosphere globes, fifteen disk lights lying in the roof plane.
See SOURCE for provenance and for what is changed. For diagnosis: `--offset D` moves every
light D down (away from the geometry it touches), `--only points|disks` keeps one kind."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
import mitsuba_import  # noqa: E402  (imports scene_kit, which starts bpy with the private user directory)
import scene_kit as kit  # noqa: E402

Vector = kit.Vector

MISSING = {"Material__25": (0.47, 0.47, 0.47), "fabric_c": (0.55, 0.1, 0.08),
           "fabric_f": (0.1, 0.4, 0.12), "fabric_g": (0.08, 0.15, 0.45)}
EYE, TARGET, FOV = (-105.0, 16.0, 0.0), (60.0, 40.0, 0.0), 62.0
POINT_POWER, DISK_POWER, DISK_RADIUS = 40000.0, 6000.0, 6.0

src, out, offset, only = kit.start(__doc__, [("--offset", float, 0.0, "move every light this far down"),
                                             ("--only", str, "all", "all, points or disks")])
placed = mitsuba_import.import_scene(src / "Data/Sponza/scene.xml", MISSING)
globe = mitsuba_import.diffuse_material("Globe", (0.8, 0.8, 0.8))
down = Vector((0.0, 0.0, -offset))
for i, (ob, shape) in enumerate([p for p in placed if p[1].radiance]):
    kit.assign(ob, globe)
    pole = min(ob.data.vertices, key=lambda v: v.co.z).co  # world coordinates: transforms are applied
    if only in ("all", "points"):
        kit.point_light(f"Pole light {i}", pole + down, POINT_POWER)
roof = next(ob for ob, shape in placed if shape.filename.endswith("Plane.001.obj"))
heights = {v.co.z for v in roof.data.vertices}
assert len(heights) == 1, f"roof plane not level after import: {heights}"
z = heights.pop()
for i in range(15 if only in ("all", "disks") else 0):
    kit.disk_light(f"Roof disk {i}", Vector((-98.0 + 14.0 * i, 0.0, z)) + down, (0, 0, -1), DISK_RADIUS, DISK_POWER)
kit.camera(kit.yup(*EYE), kit.yup(*TARGET), FOV)
kit.black_world()
kit.save(out, (320, 180), kind="interior, lights touching geometry (the issue's cathedral set-up)",
         cycles_samples=1024, note=(f"lights moved {offset:g} down" if offset else "lights exactly on the geometry")
         + ("" if only == "all" else f", {only} only"))
