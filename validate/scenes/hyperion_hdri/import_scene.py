"""Hyperion still life (GLSL-PathTracer) under Blender's city.exr HDRI.
See SOURCE for provenance and for what is changed."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
import formats  # noqa: E402
import scene_kit as kit  # noqa: E402

FOV = 24.0  # the file's 60 degrees frame the still life for 1280x720; at 320x180 it would be a few pixels

src, out = kit.start(__doc__)
blocks = formats.read_glsl_scene(src / "assets/hyperion_sphere_light.scene")
materials = {}
for b in blocks:
    if b.kind == "material":
        materials[b.name] = kit.principled(b.name, b.floats("color"), metallic=b.float("metallic", 0.0),
                                           roughness=b.float("roughness", 0.5), specular=b.float("specular", 0.5))
for b in blocks:
    if b.kind == "mesh":
        for ob in kit.import_obj(src / "assets" / b.str("file")):
            kit.assign(ob, materials[b.str("material")])
            ob.location = kit.yup(*b.floats("position", (0.0, 0.0, 0.0)))
cam = next(b for b in blocks if b.kind == "camera")
kit.camera(kit.yup(*cam.floats("position")), kit.yup(*cam.floats("lookat")), FOV)
kit.hdri_world(kit.blender_hdri("city.exr", pathlib.Path(__file__).with_name("SOURCE")))
kit.save(out, (320, 180), kind="HDRI-lit still life, glossy and diffuse", cycles_samples=1024)
