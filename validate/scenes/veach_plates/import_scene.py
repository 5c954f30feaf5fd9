"""Veach's MIS plates (GLSL-PathTracer's scene file): four metal plates, four sphere lights.
See SOURCE for provenance and for what is changed. `--show-lights 1` makes the lights visible
to camera rays as authored, for diagnosis."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
import formats  # noqa: E402
import scene_kit as kit  # noqa: E402

src, out, show = kit.start(__doc__, [("--show-lights", int, 0, "1: lights visible to camera rays")])
blocks = formats.read_glsl_scene(src / "assets/checks/veach.scene")

materials = {}
for b in blocks:
    if b.kind == "material":
        materials[b.name] = kit.principled(b.name, b.floats("color"), metallic=b.float("metallic", 0.0),
                                           roughness=b.float("roughness", 0.5))
for b in blocks:
    if b.kind == "mesh":
        path = src / "assets" / pathlib.Path(b.str("file")).relative_to("./assets")
        for ob in kit.import_obj(path):
            kit.assign(ob, materials[b.str("material")])
lights = [b for b in blocks if b.kind == "light"]
for i, b in enumerate(lights):
    assert b.str("type").lower() == "sphere", b
    ob = kit.sphere_light(f"Sphere light {i} (r {b.float('radius'):g})", kit.yup(*b.floats("position")),
                          b.floats("emission"), b.float("radius"))
    ob.visible_camera = bool(show)
cam = next(b for b in blocks if b.kind == "camera")
kit.camera(kit.yup(*cam.floats("position")), kit.yup(*cam.floats("lookat")), cam.float("fov"))
kit.black_world()
kit.save(out, (320, 180), kind="glossy plates, small bright sphere lights", cycles_samples=1024,
         note="lights visible to the camera" if show else "")
