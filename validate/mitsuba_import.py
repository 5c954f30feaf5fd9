"""A Mitsuba 0.5 scene of OBJ shapes with diffuse BSDFs and area emitters, into Blender: each
OBJ through Blender's OBJ importer, each BSDF as a Diffuse BSDF (its constant reflectance, or its
bitmap as an Image Texture on the UV map), each area emitter as an Emission material."""
import pathlib

import formats
import scene_kit as kit  # first: it starts bpy with the private user directory

bpy = kit.bpy


def diffuse_material(name, colour, image=None):
    mat = bpy.data.materials.new(name)
    tree = kit.compat.ensure_shader_tree(mat)
    out = next(n for n in tree.nodes if n.bl_idname == 'ShaderNodeOutputMaterial')
    for n in list(tree.nodes):
        if n.bl_idname != "ShaderNodeOutputMaterial":
            tree.nodes.remove(n)
    bsdf = tree.nodes.new('ShaderNodeBsdfDiffuse')
    bsdf.inputs['Color'].default_value = (*colour, 1.0)
    tree.links.new(bsdf.outputs['BSDF'], out.inputs['Surface'])
    if image is not None:
        tex = tree.nodes.new('ShaderNodeTexImage')
        tex.image = image
        tree.links.new(tex.outputs['Color'], bsdf.inputs['Color'])
    mat.diffuse_color = (*colour, 1.0)
    return mat


def import_scene(xml_path, fallback_colours=None, texture_scale=False):
    """Objects of the scene, by shape: [(object, MitsubaShape)], their transforms applied
    (vertices in world coordinates). A bitmap that is not there
    becomes the constant colour `fallback_colours[bsdf id]` (a missing one raises).
    `texture_scale` False drops the bitmaps' `scale` (the engine reads an Image Texture linked
    straight to the colour, not a product of nodes)."""
    xml_path = pathlib.Path(xml_path)
    scene = formats.read_mitsuba(xml_path)
    fallback_colours = fallback_colours or {}
    materials, images, emitters = {}, {}, {}

    def material(bid):
        """The Blender material of a BSDF, made on first use (unused BSDFs need no bitmap)."""
        if bid in materials:
            return materials[bid]
        b = scene.bsdfs[bid]
        image = None
        colour = b.reflectance or (0.8, 0.8, 0.8)
        if b.texture:
            path = xml_path.parent / b.texture
            if path.exists():
                image = images.get(path) or bpy.data.images.load(str(path), check_existing=True)
                images[path] = image
                colour = b.texture_scale if texture_scale and b.texture_scale else (1.0, 1.0, 1.0)
            elif bid in fallback_colours:
                colour = fallback_colours[bid]
            else:
                raise SystemExit(f"{path} (BSDF '{bid}') is missing and no fallback colour is given")
        materials[bid] = diffuse_material(bid, colour, image)
        return materials[bid]

    placed = []
    for shape in scene.shapes:
        if shape.kind != "obj":
            raise SystemExit(f"shape type '{shape.kind}' is not imported")
        for ob in kit.import_obj(xml_path.parent / shape.filename):
            if shape.radiance is not None:
                key = shape.radiance
                if key not in emitters:
                    peak = max(key)
                    emitters[key] = kit.emission_material(f"Emitter {peak:g}", tuple(c / peak for c in key), peak)
                    emitters[key].cycles.emission_sampling = 'FRONT'  # Mitsuba's area emitters are one-sided
                kit.assign(ob, emitters[key])
            elif shape.bsdf is not None:
                kit.assign(ob, material(shape.bsdf))
            ob.location = ob.location + kit.yup(*shape.translate)
            placed.append((ob, shape))
    kit.apply_transforms([ob for ob, _ in placed])
    return placed
