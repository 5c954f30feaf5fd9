"""Sascha Willems' retro UFO, glow version (glTF), its glow parts emitting over a ground plane.
See SOURCE for provenance and for what is changed. For diagnosis: `--sampling FRONT|BACK`
sets the glow materials' Emission Sampling (default AUTO), `--emitters a,b` keeps the
emission of those material indices only (0-6 in the file's order)."""
import pathlib
import sys

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[2]))
import scene_kit as kit  # noqa: E402  (first: it starts bpy with the private user directory)

bpy, Vector = kit.bpy, kit.Vector

STRENGTH = 12.0

src, out, sampling, keep = kit.start(__doc__, [("--sampling", str, "AUTO", "Emission Sampling of the glow materials"),
                                               ("--emitters", str, "", "material indices that keep emitting")])
objects = [ob for ob in kit.import_gltf(src / "models/retroufo_glow.gltf") if ob.type == 'MESH']
emissive = 0
for mat in bpy.data.materials:
    tree = kit.compat.shader_tree(mat)
    bsdf = next((n for n in tree.nodes if n.bl_idname == 'ShaderNodeBsdfPrincipled'), None) if tree else None
    if bsdf is None:
        continue
    base = tuple(bsdf.inputs['Base Color'].default_value[:3])
    if max(base) == 0.0:
        bsdf.inputs['Base Color'].default_value = (0.5, 0.5, 0.5, 1.0)
    elif not keep or str(int(mat.name.split("_")[1].split(".")[0])) in keep.split(","):
        mat.cycles.emission_sampling = sampling
        kit.compat.node_input(bsdf, 'Emission Color').default_value = (*base, 1.0)
        kit.compat.node_input(bsdf, 'Emission Strength').default_value = STRENGTH
        emissive += sum(len(ob.data.polygons) for ob in objects if mat.name in ob.data.materials)
deps = bpy.context.evaluated_depsgraph_get()
corners = [ob.matrix_world @ Vector(c) for ob in objects for c in ob.bound_box]
lo = Vector([min(c[i] for c in corners) for i in range(3)])
hi = Vector([max(c[i] for c in corners) for i in range(3)])
size, centre = max(hi - lo), (lo + hi) / 2
bpy.ops.mesh.primitive_plane_add(size=20 * size, location=(centre.x, centre.y, lo.z - 0.3 * (hi.z - lo.z)))
kit.assign(bpy.context.active_object, kit.principled("Ground", (0.5, 0.5, 0.5), roughness=0.5))
kit.camera(centre + Vector((1.2, -1.5, 0.9)) * size, centre, 40.0)
kit.black_world()
kit.save(out, (320, 240), kind="thousands of emissive triangles", cycles_samples=1024,
         note=f"{emissive} emissive triangles")
