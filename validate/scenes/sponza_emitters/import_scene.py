"""Crytek Sponza (GPU-Raytracer's Mitsuba scene) lit by its own two emissive icospheres.
See SOURCE for provenance and for what is changed. For diagnosis: `--flat 1` drops the files'
vertex normals and shades every face flat."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
import mitsuba_import  # noqa: E402
import scene_kit as kit  # noqa: E402

#: Constant colours for the bitmaps the snapshot lacks (SOURCE says which).
MISSING = {"Material__25": (0.47, 0.47, 0.47), "fabric_c": (0.55, 0.1, 0.08),
           "fabric_f": (0.1, 0.4, 0.12), "fabric_g": (0.08, 0.15, 0.45)}
EYE, TARGET, FOV = (-105.0, 16.0, 0.0), (60.0, 40.0, 0.0), 62.0

src, out, flat = kit.start(__doc__, [("--flat", int, 0, "1: flat shading (no vertex normals)")])
placed = mitsuba_import.import_scene(src / "Data/Sponza/scene.xml", MISSING)
if flat:
    kit.shade_flat([ob for ob, _ in placed])
kit.camera(kit.yup(*EYE), kit.yup(*TARGET), FOV)
kit.black_world()
emissive = sum(len(ob.data.polygons) for ob, shape in placed if shape.radiance)
kit.save(out, (320, 180), kind="textured interior, emissive icospheres", cycles_samples=1024,
         note=f"{emissive} emissive triangles" + (", flat shading" if flat else ""))
